"""``touch-emotion audit``: every misclassified and forced trial of a session, explained."""
from __future__ import annotations

NAME = "audit"
HELP = ("List every misclassified and forced/undecided trial: instructed vs decided, emotion, confidence, "
        "contacts and features, posterior trajectory, timeline position, likely causes; writes an audit .rrd "
        "for the viewer and optional CSV/JSON/Markdown tables.")


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    parser.add_argument("--csv", metavar="FILE", help="flagged trials as CSV (contacts in FILE_contacts.csv)")
    parser.add_argument("--json", metavar="FILE", help="the full audit as JSON")
    parser.add_argument("--markdown", metavar="FILE", help="the audit as a Markdown report")
    parser.add_argument("--rrd", metavar="FILE", help="audit recording (default: <session_dir>/audit.rrd)")
    parser.add_argument("--no-rrd", action="store_true", help="do not write the audit recording")
    parser.add_argument("--annotations-only", action="store_true",
                        help="audit recording without a copy of the session's data (open it with the session)")
    parser.add_argument("--quiet", action="store_true", help="no listing on stdout")


def run(args) -> int:
    import os
    from pathlib import Path

    from perception.errors import ConfigError
    from sessions.analysis.audit import audit_session, format_listing, write_audit, write_audit_rrd

    rep = audit_session(args.session)
    import sys

    for note in rep.notes:  # the records disagree (reconciliation) or the session was cut: say so, as export does
        print(f"touch-emotion: warning: {rep.session_id}: {note}", file=sys.stderr)
    if not args.quiet:
        print(format_listing(rep))
    for p in write_audit(rep, csv=args.csv, json=args.json, markdown=args.markdown):
        print(f"wrote {p}")
    if not args.no_rrd:
        target = Path(args.rrd) if args.rrd else Path(rep.path) / "audit.rrd"
        if not args.rrd and not os.access(rep.path, os.W_OK):
            raise ConfigError(f"session folder {rep.path} is read-only; pass --rrd FILE or --no-rrd")
        written = write_audit_rrd(rep, target, include_session=not args.annotations_only)
        view = f"touch-emotion review {rep.path} --audit" + ("" if not args.rrd else f" {written}")
        print(f"wrote {written}  (view: {view})")
    return 0
