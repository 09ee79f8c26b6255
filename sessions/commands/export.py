"""``touch-emotion export``: per-session and pooled summaries of recorded sessions."""

from __future__ import annotations

import sys
from pathlib import Path

from sessions.analysis.reports.formats import EXPORT_FORMATS
from perception.errors import ConfigError
from sessions.analysis.parallel import add_engine_arguments, engine_from_args

from ._options import add_format_argument, report_formats
from ._deprecation import add_deprecated, DeprecatedAlias

NAME = "export"
HELP = (
    "Export recorded sessions: accuracy (Wilson CI) per threshold vs the paper, confusion matrices, "
    "precision/recall, decision time, forced trials, per-participant tables, as CSV, JSON, Markdown, "
    "HTML with plots and Parquet; a collection session (touch-emotion collect): what was collected "
    "(touches and contacts per class, windows, feature ranges)."
)


def add_arguments(parser) -> None:
    parser.add_argument("sessions", nargs="+", metavar="SESSION_DIR", help="session folder(s)")
    parser.add_argument(
        "--out", metavar="DIR", help="output folder (default with one session: <session_dir>-export beside it)"
    )
    add_format_argument(parser, "export", EXPORT_FORMATS)
    add_engine_arguments(parser)
    parser.add_argument("--no-pooled", action="store_true", help="skip the pooled summary of several sessions")
    add_deprecated(parser, "--workers", "--jobs N", "jobs", metavar="N")

    plots = parser.add_mutually_exclusive_group()
    plots.add_argument(
        "--no-plots",
        dest="plots",
        action="store_const",
        const="none",
        default="all",
        help="no PNG plots in the reports (default: in every report)",
    )
    plots.add_argument(
        "--no-session-plots",
        dest="plots",
        action="store_const",
        const="pooled",
        help="PNG plots in the pooled report only",
    )
    plots.add_argument(
        "--plots",
        dest="plots",
        action=DeprecatedAlias,
        new="--no-plots or --no-session-plots",
        choices=("all", "pooled", "none"),
    )
    parser.add_argument(
        "--target-accuracy",
        type=float,
        default=None,
        metavar="A",
        help="also give, pooled and per participant, the belief threshold reaching accuracy A "
        "(0..1, e.g. 0.85) at the least expected seconds per trial (speed_accuracy section)",
    )


def run(args) -> int:
    from sessions.analysis.export import export_sessions

    if args.out is None:
        if len(args.sessions) > 1:
            raise ConfigError("--out is required when exporting several sessions")
        src = Path(args.sessions[0]).resolve()
        out = src.with_name(src.name + "-export")
    else:
        out = Path(args.out)
    manifest = export_sessions(
        args.sessions,
        out,
        report_formats(args, EXPORT_FORMATS),
        engine=engine_from_args(args),
        pooled=False if args.no_pooled else None,
        plots=args.plots,
        target_accuracy=args.target_accuracy,
    )

    for s in manifest["sessions"]:
        if s["complete"]:
            mark = ""
        elif s["status"] == "completed":
            mark = "  [INCOMPLETE RECORDS: see the warnings]"
        else:
            mark = f"  [{s['status'].upper()}: exported with the trials it holds]"
        what = "touches (collection session)" if s["kind"] == "collect" else "trials"
        print(f"{s['session_id']}: {s['trials_in_journal']} {what} -> {out / s['folder']}{mark}")
        for w in s.get("warnings", []):
            print(f"touch-emotion: warning: {s['session_id']}: {w}", file=sys.stderr)
    n_collect = sum(s["kind"] == "collect" for s in manifest["sessions"])
    if "pooled" in manifest:
        print(f"pooled ({len(manifest['sessions']) - n_collect} sessions) -> {out / 'pooled'}")
    if "pooled_collection" in manifest:
        print(f"pooled collection ({n_collect} collection sessions) -> {out / 'pooled-collection'}")
    print(f"manifest: {out / 'manifest.json'} ({manifest['seconds']:.1f} s)")
    return 0
