"""Review a recorded session in the Rerun viewer: native (spawned), web (served on 127.0.0.1) or a
headless screenshot.

The session's ``.rrd`` files (``session.rrd`` and any ``session.resume-<n>.rrd`` continuations,
plus ``audit.rrd`` when asked) are opened together; the viewer applies the blueprint stored in the
recording. We run the real viewer binary shipped in ``rerun_cli`` rather than the ``rerun`` Python
wrapper, because a signal sent to the wrapper does not reach the binary (docs/rerun_mcap.md).
Every server binds 127.0.0.1.

Headless screenshots need a Vulkan driver; on Debian/Ubuntu the software one is
``apt-get install -y mesa-vulkan-drivers`` (lavapipe). Without it Rerun fails with
"Failed to get render context".
"""
from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from perception.errors import TouchEmotionError

from .reports.source import check_session_dir

MESA_HINT = "apt-get install -y mesa-vulkan-drivers"


class ViewerError(TouchEmotionError):
    """The viewer could not be started here; the message says what to run instead."""


def rerun_binary() -> str:
    """Path of the real ``rerun`` viewer binary (the one inside the rerun_cli package)."""
    try:
        import rerun_cli

        p = Path(rerun_cli.__file__).parent / "rerun"
        if p.is_file() and os.access(p, os.X_OK):
            return str(p)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if not found:
        raise ViewerError("the Rerun viewer is not installed: pip install 'rerun-sdk[catalog]==0.41.0'")
    return found


def _resume_number(p: Path) -> int:
    m = re.search(r"resume-(\d+)", p.name)
    return int(m.group(1)) if m else 0


def session_recordings(session_dir: str | Path, audit: bool = False) -> list[Path]:
    """The session's .rrd files in segment order (plus ``audit.rrd`` when ``audit``)."""
    d = check_session_dir(session_dir)
    files = []
    if (d / "session.rrd").is_file():
        files.append(d / "session.rrd")
    files += sorted(d.glob("session.resume-*.rrd"), key=_resume_number)
    if not files:
        raise ViewerError(f"no Rerun recording (session.rrd) in {d}; the MCAP copy opens with "
                          f"`rerun {d / 'session.mcap'}` or in Foxglove")
    if audit:
        a = d / "audit.rrd"
        if not a.is_file():
            raise ViewerError(f"no audit recording in {d}; make it with `touch-emotion audit {d}`")
        files.append(a)
    return files


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def alternatives(session_dir: Path, files: list[Path]) -> str:
    """What to run instead when no viewer can start here."""
    names = " ".join(str(f) for f in files)
    return (f"on a machine with a display run `rerun {names}`; here run `touch-emotion review {session_dir} --web` "
            f"(open the printed URL, over ssh with -L for both ports) or `touch-emotion review {session_dir} "
            f"--screenshot shot.png` (needs `{MESA_HINT}`)")


def spawn_viewer(session_dir: str | Path, audit: bool = False, wait_s: float = 2.0) -> subprocess.Popen:
    """Start the native viewer on the session's recordings, detached; returns its process."""
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    if not has_display():
        raise ViewerError("no display (DISPLAY/WAYLAND_DISPLAY unset): " + alternatives(d, files))
    cmd = [rerun_binary(), *map(str, files), "--bind", "127.0.0.1", "--new"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        proc.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        proc.stderr.close()
        return proc  # still running: the window is up
    err = proc.stderr.read().decode(errors="replace").strip().splitlines()
    last = err[-1] if err else f"exit code {proc.returncode}"
    raise ViewerError(f"the viewer exited at once ({_strip_ansi(last)}): " + alternatives(d, files))


def _strip_ansi(s: str) -> str:
    return re.sub(r"\x1b\[[0-9;]*m", "", s).strip()


def web_url(web_port: int, grpc_port: int) -> str:
    return f"http://127.0.0.1:{web_port}/?url={quote(f'rerun+http://127.0.0.1:{grpc_port}/proxy', safe='')}"


def start_web(session_dir: str | Path, grpc_port: int | None = None, web_port: int | None = None,
              audit: bool = False, timeout_s: float = 30.0) -> tuple[subprocess.Popen, str]:
    """Serve the web viewer and the recordings on 127.0.0.1; returns the server process and the URL.

    The server is in our process group (a Ctrl-C reaches it); stop it with ``stop(proc)``.
    """
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    grpc_port = grpc_port or free_port()
    web_port = web_port or free_port()
    cmd = [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
           "--web-viewer-port", str(web_port), *map(str, files)]
    # same process group as us: Ctrl-C or a signal to our group stops the server too
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + timeout_s
    lines: list[str] = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        text = _strip_ansi(line.decode(errors="replace"))
        lines.append(text)
        if "Hosting a web-viewer" in text:
            # keep draining the pipe so the server never blocks on a full stdout
            import threading

            threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()
            return proc, web_url(web_port, grpc_port)
    stop(proc)
    raise ViewerError(f"the web viewer did not start ({lines[-1] if lines else 'no output'}); try "
                      f"`{' '.join(cmd)}` to see why")


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Stop a viewer/server started here (the real binary, so the signal reaches it)."""
    if proc.poll() is not None:
        return
    try:
        proc.terminate()
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    except ProcessLookupError:
        pass


def screenshot(session_dir: str | Path, out: str | Path, size: str = "1600x900", audit: bool = False,
               timeout_s: float = 180.0) -> Path:
    """Render the session's recordings with the stored blueprint headless into a PNG."""
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    if not re.fullmatch(r"\d{2,5}x\d{2,5}", size):
        raise ViewerError(f"--size must look like 1600x900, not {size!r}")
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    cmd = [rerun_binary(), *map(str, files), "--headless", "--screenshot-to", str(out), "--window-size", size,
           "--port", str(free_port()), "--bind", "127.0.0.1"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        log, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        stop(proc)
        raise ViewerError(f"the headless viewer took more than {timeout_s:.0f} s; try `{' '.join(cmd)}`") from None
    text = _strip_ansi(log.decode(errors="replace"))
    if proc.returncode != 0 or not out.is_file():
        if "render context" in text or "vulkan" in text.lower() or "adapter" in text.lower():
            raise ViewerError(f"headless rendering needs a Vulkan driver: `{MESA_HINT}` (software lavapipe), "
                              f"then run again")
        last = [l for l in text.splitlines() if l.strip()][-1:] or [f"exit code {proc.returncode}"]
        raise ViewerError(f"the headless viewer failed ({last[0]}); try `{' '.join(cmd)}`")
    return out
