"""``touch-emotion review``: open a recorded session in the Rerun viewer."""

from __future__ import annotations

from recorder import viewer

from ._deprecation import add_renamed

NAME = "review"
HELP = (
    "Open a session's recording in the Rerun viewer (stored blueprint); --web serves the web viewer on "
    "127.0.0.1; --screenshot renders headless (needs apt package mesa-vulkan-drivers)."
)


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 and print its URL")
    mode.add_argument("--screenshot", metavar="PNG", help="render headless into this PNG and exit")
    parser.add_argument(
        "--audit",
        nargs="?",
        const=True,
        default=False,
        metavar="RRD",
        help="also open the audit recording made by `touch-emotion audit` (default <session_dir>/audit.rrd)",
    )
    add_renamed(
        parser,
        "--grpc-port",
        "--port",
        "port",
        type=int,
        default=None,
        metavar="PORT",
        help="gRPC port of the recording server for --web (default: a free one)",
    )
    parser.add_argument("--web-port", type=int, help="HTTP port of the web viewer (default: a free one)")
    parser.add_argument("--size", default="1600x900", help="screenshot size WxH in pixels (default 1600x900)")
    when = parser.add_mutually_exclusive_group()
    when.add_argument("--at", type=float, metavar="SECONDS", help="open with the time cursor at this session_time, s")
    when.add_argument("--trial", type=int, metavar="N", help="open at the end (decision, face) of trial N")
    when.add_argument(
        "--first-flagged",
        action="store_true",
        help="open at the end of the first misclassified or forced trial (the default with --audit)",
    )


def run(args) -> int:

    from sessions.analysis import session_viewer

    first_flagged = args.first_flagged
    if args.audit and args.at is None and args.trial is None and not first_flagged:
        first_flagged = None  # the audit view opens at its first flagged trial, if there is one
    try:
        cursor = session_viewer.cursor_time(args.session, args.at, args.trial, first_flagged is not False)
    except session_viewer.ViewerError:
        if first_flagged is not None:
            raise
        cursor = None  # --audit on a session without flagged trials: open at the end
    at = cursor[0] if cursor else None
    if cursor:
        print(f"time cursor: {cursor[1]}", flush=True)
    if args.screenshot:
        out = session_viewer.screenshot(args.session, args.screenshot, size=args.size, audit=args.audit, at=at)
        print(f"screenshot: {out}")
        return 0
    if args.web:
        proc, url = session_viewer.start_web(args.session, args.port, args.web_port, audit=args.audit, at=at)
        print(f"web viewer: {url}", flush=True)
        viewer.serve_until_closed(proc, "the server stops")
        return 0
    proc, port = session_viewer.spawn_viewer(args.session, audit=args.audit, at=at)
    files = ", ".join(str(p) for p in session_viewer.session_recordings(args.session, args.audit))
    print(f"viewer started (pid {proc.pid}, control port 127.0.0.1:{port}) on {files}")
    return 0
