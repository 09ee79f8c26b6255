"""Headless screenshot of a recorded session as the Rerun viewer shows it (its stored blueprint).

Usage: python -m recorder.screenshot <session_dir | file.rrd> <out.png> [--size 1600x900] [--at SECONDS]

Runs the real viewer binary (not the ``rerun`` Python wrapper, whose signals do not reach it) in
its own process group, bound to 127.0.0.1 on a free port, and kills the group when done. Needs a
Vulkan driver (``apt-get install -y mesa-vulkan-drivers``). With ``--screenshot-to`` the headless
viewer of rerun 0.41 shoots before the file's chunks have loaded (an empty layout, or "Data source
finished without loading a recording"), so the viewer is driven over gRPC instead.
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from perception.errors import ConfigError

from .viewer import free_port, rerun_binary


def screenshot(rrd: Path, out: Path, size: str = "1600x900", at: float | None = None, settle_s: float = 6.0,
               timeout_s: float = 120.0) -> Path:
    """Render ``rrd`` headlessly into ``out`` at session time ``at`` s (default: the end of the data).

    The viewer runs as a headless gRPC server on 127.0.0.1 and is driven through
    ``rerun.experimental.ViewerClient``: open the file, wait for its chunks to load (a viewer told
    ``--screenshot-to`` shoots before the catalog has fetched them), put the time cursor, shoot.
    """
    import time

    from rerun.experimental import ViewerClient

    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    port = free_port()
    cmd = [rerun_binary(), "--headless", "--window-size", size, "--port", str(port), "--bind", "127.0.0.1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        client = None
        deadline = time.monotonic() + timeout_s
        while client is None:
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.open(str(Path(rrd).resolve()))
            except Exception:
                client = None
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise ConfigError(f"the headless viewer did not open {rrd}") from None
                time.sleep(0.5)
        time.sleep(settle_s)  # chunks are fetched on demand after the index
        if at is None:
            client.set_time("session_time", play_state="following")
        else:
            client.set_time("session_time", duration=float(at), play_state="paused")
        time.sleep(settle_s)
        client.save_screenshot(str(out))
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    if not out.exists():
        raise ConfigError(f"the headless viewer wrote no screenshot of {rrd}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path, help="session folder or .rrd file")
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--size", default="1600x900")
    ap.add_argument("--at", type=float, default=None, help="session time to show, s (default: the end)")
    args = ap.parse_args(argv)
    rrd = args.session / "session.rrd" if args.session.is_dir() else args.session
    try:
        print(screenshot(rrd, args.out, args.size, args.at))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
