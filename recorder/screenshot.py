"""Headless screenshots of recordings as the Rerun viewer shows them (their stored blueprint).

Usage: python -m recorder.screenshot <session_dir | file.rrd> <out.png> [--size 1600x900] [--at SECONDS]

``headless_screenshot`` is the one implementation (``touch-emotion review --screenshot`` uses it):
the real viewer binary (not the ``rerun`` Python wrapper, whose signals do not reach it) runs
headless in its own process group, bound to 127.0.0.1 on a free port, gets the recordings on its
stdin and is driven over its gRPC control port (``rerun.experimental.ViewerClient``): wait for the
recording to load, put the time cursor, wait for the viewer's notifications to go, shoot, and
scale the PNG to the requested pixels. ``--screenshot-to`` cannot do any of it: it shoots at once,
over the notifications ("Software rasterizer detected"), at the display's scale factor (3200x1800
for 1600x900). Needs a Vulkan driver (``apt-get install -y mesa-vulkan-drivers``).
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import time
from pathlib import Path

from .folder import list_segments
from .viewer import ViewerError, free_port, spawn, stop

MESA_HINT = "apt-get install -y mesa-vulkan-drivers"
#: The viewer shows a notification for each warning it logs (e.g. "Software rasterizer detected")
#: for a few seconds over the top-right view; a screenshot waits this long after the last one.
NOTIFICATION_S = 7.0


def drive(port: int, seconds: float | None, timeout_s: float, files: list[Path]):
    """Connect to a viewer's gRPC control port, wait until the recording has loaded, and put the
    time cursor (paused) at ``seconds``; returns the client."""
    from rerun.experimental import ViewerClient

    deadline = time.monotonic() + timeout_s
    client = None
    while True:
        try:
            client = client or ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
            state = client.get_state()
            timelines = {
                t.name for r in state.recordings if r.store_id == state.active_recording for t in (r.timelines or [])
            }
            if state.active_recording and not state.loading and state.views and "session_time" in timelines:
                break
        except Exception:
            client = None
        if time.monotonic() > deadline:
            raise ViewerError(
                f"the viewer did not load the recording within {timeout_s:.0f} s; try "
                f"`cat {' '.join(map(str, files))} | rerun -`"
            )
        time.sleep(0.3)
    while True:  # the data can still be arriving over stdin: retry until the cursor is set
        try:
            if seconds is None:
                client.set_time("session_time", play_state="following")
            else:
                client.set_time("session_time", duration=float(seconds), play_state="paused")
            return client
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def cursor_seconds(client) -> float | None:
    """Where the viewer's time cursor is on ``session_time``, s (None if it cannot say)."""
    try:
        state = client.get_state()
        for r in state.recordings:
            if r.store_id == state.active_recording and r.current_timeline == "session_time":
                return r.current_time / 1e9
    except Exception:
        pass
    return None


def wait_notifications_gone(client, started: float, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    last = started
    seen = 0
    while time.monotonic() < deadline:
        try:
            logs = client.get_logs(after_sequence=seen or None)
        except Exception:
            logs = []
        for entry in logs:
            seen = max(seen, int(entry.sequence))
            if str(entry.level).upper() in ("WARN", "WARNING", "ERROR"):
                last = time.monotonic()
        if time.monotonic() - last >= NOTIFICATION_S:
            return
        time.sleep(0.5)


def open_url(port: int, url: str, timeout_s: float):
    """Connect to a viewer's gRPC control port and show ``url`` (e.g. a catalog dataset,
    ``rerun+http://127.0.0.1:<port>/dataset/<id>``: its segment table); returns the client."""
    from rerun.experimental import ViewerClient

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
            client.get_state()
            client.open(url)
            return client
        except Exception:
            if time.monotonic() > deadline:
                raise ViewerError(f"the headless viewer did not open {url} within {timeout_s:.0f} s") from None
            time.sleep(0.3)


def headless_screenshot(
    files: list[Path],
    out: str | Path,
    size: str = "1600x900",
    at: float | None = None,
    timeout_s: float = 180.0,
    url: str | None = None,
) -> tuple[Path, float | None]:
    """Render ``files`` (.rrd, streamed in order) into the PNG ``out`` of ``size`` pixels with the
    time cursor at ``session_time`` = ``at`` s (None: following the end); returns the PNG and
    where the viewer's cursor was when it shot (s, None if it could not say). With ``url`` (and no
    files) the viewer shows that location instead, e.g. a catalog dataset's segment table.

    Raises:
        ViewerError: bad size, no Vulkan driver, or the viewer failed (the message says what to try).
    """
    m = re.fullmatch(r"(\d{2,5})x(\d{2,5})", size)
    if not m:
        raise ViewerError(f"--size must look like 1600x900, not {size!r}")
    width, height = int(m.group(1)), int(m.group(2))
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    port = free_port()
    started = time.monotonic()
    proc = spawn(
        [
            *([] if url else ["-"]),
            "--headless",
            "--window-size",
            size,
            "--port",
            port,
            "--bind",
            "127.0.0.1",
            "--hide-welcome-screen",
        ],
        None if url else files,
        own_group=True,
    )
    shown = None
    try:
        try:
            client = open_url(port, url, timeout_s) if url else drive(port, at, timeout_s, files)
            wait_notifications_gone(client, started, timeout_s=30.0)
            client.save_screenshot(str(out))
            shown = cursor_seconds(client)
        except ViewerError:
            raise
        except Exception as e:
            text = "\n".join(proc.output())
            if "render context" in text or "vulkan" in text.lower() or "adapter" in text.lower():
                raise ViewerError(
                    f"headless rendering needs a Vulkan driver: `{MESA_HINT}` (software lavapipe), then run again"
                ) from None
            what = f"`{' '.join(proc.cmd)} {url}`" if url else proc.hint(files)
            raise ViewerError(f"the headless viewer failed ({type(e).__name__}: {e}); try {what}") from None
    finally:
        stop(proc, sig=signal.SIGKILL)
    if not out.is_file():
        raise ViewerError(f"the headless viewer wrote no screenshot of {url or ', '.join(map(str, files))}")
    fit_png(out, width, height)
    return out, shown


def fit_png(png: Path, width: int, height: int) -> None:
    """Make the PNG exactly ``width`` x ``height`` pixels (a viewer on a HiDPI scale factor renders
    more pixels than logical points)."""
    from PIL import Image

    with Image.open(png) as im:
        if im.size == (width, height):
            return
        fitted = im.convert("RGB").resize((width, height), Image.Resampling.LANCZOS)
    fitted.save(png)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path, help="session folder or .rrd file")
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--size", default="1600x900")
    ap.add_argument("--at", type=float, default=None, help="session time to show, s (default: the end)")
    args = ap.parse_args(argv)
    if args.session.is_dir():
        files = [p for _, p in list_segments(args.session, "rrd")]  # the recorder's segment order
    else:
        files = [args.session]
    try:
        print(headless_screenshot(files, args.out, args.size, args.at)[0])
    except ViewerError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
