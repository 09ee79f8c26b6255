"""``touch-emotion review``: open a recorded session in the Rerun viewer."""
from __future__ import annotations

NAME = "review"
HELP = ("Open a session's recording in the Rerun viewer (stored blueprint); --web serves the web viewer on "
        "127.0.0.1; --screenshot renders headless (needs apt package mesa-vulkan-drivers).")


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 and print its URL")
    mode.add_argument("--screenshot", metavar="PNG", help="render headless into this PNG and exit")
    parser.add_argument("--audit", nargs="?", const=True, default=False, metavar="RRD",
                        help="also open the audit recording made by `touch-emotion audit` "
                             "(default <session_dir>/audit.rrd)")
    parser.add_argument("--port", type=int, help="gRPC port for --web (default: a free one)")
    parser.add_argument("--web-port", type=int, help="HTTP port of the web viewer (default: a free one)")
    parser.add_argument("--size", default="1600x900", help="screenshot size WxH (default 1600x900)")


def run(args) -> int:
    import time

    from sessions.analysis import review

    if args.screenshot:
        out = review.screenshot(args.session, args.screenshot, size=args.size, audit=args.audit)
        print(f"screenshot: {out}")
        return 0
    if args.web:
        import signal

        def _term(signum, frame):
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _term)  # stop the server cleanly on SIGTERM too
        proc, url = review.start_web(args.session, args.port, args.web_port, audit=args.audit)
        print(f"web viewer: {url}", flush=True)
        print("serving on 127.0.0.1 until Ctrl-C", flush=True)
        try:
            while proc.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            review.stop(proc)
        return 0
    proc = review.spawn_viewer(args.session, audit=args.audit)
    print(f"viewer started (pid {proc.pid}) on {', '.join(str(p) for p in review.session_recordings(args.session, args.audit))}")
    return 0
