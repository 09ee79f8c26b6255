"""``touch-emotion resume <session-dir>``: continue an interrupted or aborted session."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recorder.viewer import has_display

from ._options import add_lsl_markers_argument, add_viewer_argument, one_line_errors, add_fault_options
from ._launch import open_face_sink, open_markers

NAME = "resume"
HELP = (
    "continue an interrupted or aborted session with its remaining trials (same protocol, seeds and "
    "model), appending a continuation segment to the same session folder"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    p.add_argument("session_dir", metavar="SESSION_DIR", help="the session folder (holds session.json)")
    p.add_argument(
        "--pace",
        choices=("recorded", "realtime", "fast"),
        default="recorded",
        help="simulated source pace: as recorded (default), 50 Hz wall clock, or as fast as possible",
    )
    p.add_argument("--quiet", action="store_true", help="no progress display")
    add_viewer_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    add_lsl_markers_argument(p)
    add_fault_options(p)


def run(args) -> int:
    from sessions.session.assembly import execute
    from sessions.session.outcome import print_outcome
    from sessions.session.resume import prepare_resume
    from sessions.sources.config import open_source

    from sessions.session.terminal import TerminalUI

    plan = prepare_resume(Path(args.session_dir))
    from recorder.lsl_markers import configure_liblsl

    uses_lsl = bool(args.lsl_markers) or plan["source_cfg"].get("kind") == "lsl"
    configure_liblsl(quiet=uses_lsl and (args.quiet or args.json))  # before any LSL stream of the session opens
    viewer = args.viewer
    if viewer == "spawn" and not has_display():
        print("touch-emotion: no display, running headless (the session is recorded as usual)", file=sys.stderr)
        viewer = None
    if not args.quiet and not args.json:
        print(
            f"resuming {plan['session_id']} ({plan['previous_status']}): {plan['n_done']} of "
            f"{plan['protocol'].n_trials} trials done, {len(plan['remaining'])} to go",
            file=sys.stderr,
        )
    src_cfg = dict(plan["source_cfg"])
    if args.pace != "recorded":
        src_cfg["realtime"] = args.pace == "realtime"
    markers = open_markers(
        args, plan["session_id"], str(plan["metadata"].get("participant", "")), plan["source_cfg"].get("kind")
    )
    source = open_source(src_cfg, t0=plan["t0"], seq0=plan["seq0"])
    try:
        metadata = dict(plan["metadata"])
        metadata["source"] = {**metadata.get("source", {}), "description": source.description}
        ui = TerminalUI(
            quiet=args.quiet or args.json,
            title=f"{plan['session_id']}  participant {metadata.get('participant')}  (resumed)",
        )
        stored = metadata.get("face_sink") or {}
        face_sink = open_face_sink(stored.get("port"), stored.get("yarp_server"))
        outcome = execute(
            session_dir=plan["session_dir"],
            session_id=plan["session_id"],
            metadata=metadata,
            protocol=plan["protocol"],
            remaining=plan["remaining"],
            n_done=plan["n_done"],
            model=plan["model"],
            model_info=plan["model_info"],
            source=source,
            resumed=True,
            segment=plan["segment"],
            ui=ui,
            viewer=viewer,
            mapping=plan["mapping"],
            face_sink=face_sink,
            adaptation=plan["adaptation"],
            stream_timeout_s=args.stream_timeout,
            min_free_bytes=args.min_free,
            markers=markers,
            free_limits=plan["free_limits"],
        )
    except BaseException:
        source.close()
        raise
    return print_outcome(outcome, as_json=args.json)
