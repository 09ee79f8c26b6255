"""``touch-emotion audit``: every misclassified and forced trial of a session, explained."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from perception.errors import ConfigError

from ._deprecation import DeprecatedAlias, warn_deprecated
from ._types import names

NAME = "audit"
HELP = (
    "List every misclassified and forced/undecided trial: instructed vs decided, emotion, confidence, "
    "contacts and features, posterior trajectory, timeline position, likely causes; writes an audit .rrd "
    "for the viewer and, with --out / --format, CSV/JSON/Markdown tables."
)

#: audit table formats -> file name in --out
FORMATS = {"csv": "audit.csv", "json": "audit.json", "md": "audit.md"}


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="write the audit tables here: audit.csv (flagged trials) + audit_contacts.csv, audit.json, "
        "audit.md (default with --format: <session_dir>-audit beside it)",
    )
    parser.add_argument(
        "--format",
        type=names(tuple(FORMATS), "audit format"),
        action="extend",
        metavar="LIST",
        help=f"comma-separated subset of {','.join(FORMATS)} (default with --out: all)",
    )
    parser.add_argument(
        "--json",
        nargs="?",
        const=True,
        default=False,
        metavar="",
        help="print the full audit as JSON on stdout (the listing goes to stderr)",
    )
    for old, dest in (("--csv", "csv_file"), ("--markdown", "markdown_file")):
        parser.add_argument(
            old,
            dest=dest,
            action=DeprecatedAlias,
            new="--out DIR --format " + old[2:].replace("markdown", "md"),
            metavar="FILE",
        )
    parser.add_argument("--rrd", metavar="FILE", help="audit recording (default: <session_dir>/audit.rrd)")
    parser.add_argument("--no-rrd", action="store_true", help="do not write the audit recording")
    parser.add_argument(
        "--annotations-only",
        action="store_true",
        help="audit recording without a copy of the session's data (open it with the session)",
    )
    parser.add_argument("--quiet", action="store_true", help="no listing")


def run(args) -> int:
    from sessions.analysis.audit import audit_session
    from sessions.analysis.audit_recording import write_audit_rrd
    from sessions.analysis.audit_report import format_listing, write_audit
    from sessions.analysis.reports.writers import json_text, versioned

    json_file = args.json if isinstance(args.json, str) else None
    if json_file is not None:  # the old --json FILE
        warn_deprecated("--json FILE", "--json (stdout) or --out DIR --format json")
    rep = audit_session(args.session)
    log = sys.stderr if args.json is True else sys.stdout
    for note in rep.notes:  # the records disagree (reconciliation) or the session was cut: say so, as export does
        print(f"touch-emotion: warning: {rep.session_id}: {note}", file=sys.stderr)
    if not args.quiet:
        print(format_listing(rep), file=log)
    files = {"csv": args.csv_file, "json": json_file, "markdown": args.markdown_file}
    if args.out or args.format:
        out = Path(args.out) if args.out else Path(rep.path).with_name(Path(rep.path).name + "-audit")
        out.mkdir(parents=True, exist_ok=True)
        for fmt in args.format or FORMATS:
            files[{"md": "markdown"}.get(fmt, fmt)] = files[{"md": "markdown"}.get(fmt, fmt)] or out / FORMATS[fmt]
    for p in write_audit(rep, **files):
        print(f"wrote {p}", file=log)
    if not args.no_rrd:
        target = Path(args.rrd) if args.rrd else Path(rep.path) / "audit.rrd"
        if not args.rrd and not os.access(rep.path, os.W_OK):
            raise ConfigError(f"session folder {rep.path} is read-only; pass --rrd FILE or --no-rrd")
        written = write_audit_rrd(rep, target, include_session=not args.annotations_only)
        view = f"touch-emotion review {rep.path} --audit" + ("" if not args.rrd else f" {written}")
        print(f"wrote {written}  (view: {view})", file=log)
    if args.json is True:
        print(json_text(versioned(rep.to_dict())))
    return 0
