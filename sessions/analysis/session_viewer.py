"""Review a recorded session in the Rerun viewer: native (spawned), web (served on 127.0.0.1) or a
headless screenshot.

The session's ``.rrd`` files (``session.rrd`` and any ``session.resume-<n>.rrd`` continuations)
are streamed one after the other into the viewer's standard input (``rerun -``) and shown as one
recording with its stored blueprint; ``--audit`` streams the audit recording instead (it holds the
session's data and a blueprint focused on the flagged trials; an annotations-only audit file is
streamed after the segments). We stream rather than pass paths because rerun 0.41 loads file paths
through its "Viewer catalog": on sessions recorded at 19:11 UTC that failed ("Data source finished
without loading a recording"); on later ones it loads lazily and a headless screenshot catches
every view still "Loading...". The same bytes on stdin are in the views.

We run the real viewer binary shipped in ``rerun_cli`` rather than the ``rerun`` Python wrapper,
because a signal sent to the wrapper does not reach the binary (so the viewer could not be stopped).
Every server binds 127.0.0.1.

Headless screenshots need a Vulkan driver; on Debian/Ubuntu the software one is
``apt-get install -y mesa-vulkan-drivers`` (lavapipe). Without it Rerun fails with
"Failed to get render context".
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

from recorder import folder as F
from recorder import viewer
from recorder.journal import read_journal
from recorder.rrd_read import open_rrd
from recorder.screenshot import MESA_HINT, drive, headless_screenshot
from recorder.viewer import ViewerError

from .reports.session_loader import NOTHING_FLAGGED, check_session_dir, refuse_collection, session_recordings
from .reports.stats import is_flagged


def _holds_data(rrd: Path) -> bool:
    """Whether an .rrd holds at least one chunk of logged data (read up to a cut, if it was cut)."""
    try:
        with open_rrd(rrd) as reader, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for chunk in reader.stream().to_chunks():
                if not str(chunk.entity_path).startswith("/__"):  # recording properties are not data
                    return True
    except Exception:
        return False
    return False


def alternatives(session_dir: Path, files: list[Path]) -> str:
    """What to run instead when no viewer can start here."""
    names = " ".join(str(f) for f in files)
    return (
        f"on a machine with a display run `cat {names} | rerun -`; here run `touch-emotion review {session_dir} --web` "
        f"(open the printed URL, over ssh with -L for both ports) or `touch-emotion review {session_dir} "
        f"--screenshot shot.png` (needs `{MESA_HINT}`)"
    )


def spawn_viewer(
    session_dir: str | Path, audit: bool = False, wait_s: float = 2.0, at: float | None = None
) -> tuple[subprocess.Popen, int]:
    """Start the native viewer on the session's recordings, detached; returns its process and its
    gRPC control port on 127.0.0.1. With ``at``, the time cursor is put there over that port once
    the recording has loaded."""
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    if not viewer.has_display():
        raise ViewerError("no display (DISPLAY/WAYLAND_DISPLAY unset): " + alternatives(d, files))
    port = viewer.free_port()
    try:
        proc = viewer.open_native(["-", "--bind", "127.0.0.1", "--port", port], files, wait_s)
    except ViewerError as e:
        raise ViewerError(f"{e}: " + alternatives(d, files)) from None
    if at is not None:
        try:
            drive(port, at, 60.0, files)
        except Exception:  # the window is up; only the cursor could not be placed
            print(f"note: could not move the time cursor to {at:g} s; the viewer opened at the end", file=sys.stderr)
    return proc, port


def start_web(
    session_dir: str | Path,
    grpc_port: int | None = None,
    web_port: int | None = None,
    audit: bool = False,
    timeout_s: float = 30.0,
    at: float | None = None,
) -> tuple[subprocess.Popen, str]:
    """Serve the web viewer and the session's recordings on 127.0.0.1 (``recorder.viewer.serve_web``);
    returns the server process and the URL. Stop it with ``recorder.viewer.stop``."""
    return viewer.serve_web(
        session_recordings(check_session_dir(session_dir), audit), grpc_port, web_port, seconds=at, timeout_s=timeout_s
    )


# --- where the time cursor goes ------------------------------------------------------------------
def session_end(session_dir: str | Path) -> float | None:
    """The last source time a finished session recorded, on its ``session_time`` timeline (s), or
    None while it is still running or when session.json does not say."""
    meta = F.read_session_json(check_session_dir(session_dir)) or {}
    last, origin = meta.get("last_t"), meta.get("t_origin") or 0.0
    if meta.get("status") == "running" or not isinstance(last, (int, float)) or not isinstance(origin, (int, float)):
        return None
    return float(last) - float(origin)


def cursor_time(
    session_dir: str | Path, at: float | None = None, trial: int | None = None, first_flagged: bool = False
) -> tuple[float, str] | None:
    """The ``session_time`` (s) to open at, and what it is: ``at`` as given, the end (decision and
    face) of trial ``trial``, or the end of the first flagged trial (misclassified or forced, as
    ``audit`` lists them). None when nothing was asked.

    Raises:
        ViewerError: ``at`` is past the session's end, the trial does not exist, or no trial is flagged.
    """
    if at is not None:
        if not (at >= 0.0):
            raise ViewerError(f"--at must be a time >= 0 s on the session_time timeline, not {at!r}")
        end = session_end(session_dir)
        if end is not None and at > end:
            raise ViewerError(
                f"--at {at:g} s is past the end of {Path(session_dir).name} (its session_time runs 0..{end:.1f} s)"
            )
        return float(at), f"session_time {float(at):g} s"
    if trial is None and not first_flagged:
        return None
    d = check_session_dir(session_dir)
    records = read_journal(d / F.JOURNAL)[0]
    t_origin = float((F.read_session_json(d) or {}).get("t_origin") or 0.0)
    if trial is not None:
        hit = [r for r in records if r.get("trial") == trial]
        if not hit:
            numbers = [r.get("trial") for r in records]
            span = f"{min(numbers)}-{max(numbers)}" if numbers else "none"
            raise ViewerError(f"no trial {trial} in {d} (completed trials: {span})")
        r, what = hit[-1], f"trial {trial}"
    else:
        refuse_collection(d, F.session_kind(F.read_session_json(d)), NOTHING_FLAGGED)
        flagged = [r for r in records if is_flagged(r)]
        if not flagged:
            raise ViewerError(f"no flagged (misclassified or forced) trial in {d}")
        r = flagged[0]
        what = f"first flagged trial {r.get('trial')} ({is_flagged(r)})"
    return float(r["t"]) - t_origin, f"end of {what}, session_time {float(r['t']) - t_origin:.2f} s"


def screenshot(
    session_dir: str | Path,
    out: str | Path,
    size: str = "1600x900",
    audit: bool = False,
    at: float | None = None,
    timeout_s: float = 180.0,
) -> Path:
    """Render the session's recordings with the stored blueprint headless into a PNG of ``size``
    pixels, with the time cursor at session time ``at`` s (None: the end of the data); prints
    where the viewer's cursor ended up. See ``recorder.screenshot.headless_screenshot``."""
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    if not any(_holds_data(f) for f in files):  # the viewer would picture its welcome screen
        raise ViewerError(f"{', '.join(str(f) for f in files)}: no recorded data to picture (empty recording)")
    out, shown = headless_screenshot(files, out, size, at, timeout_s)
    if shown is not None:
        print(f"viewer cursor: session_time {shown:.3f} s", flush=True)
    return out
