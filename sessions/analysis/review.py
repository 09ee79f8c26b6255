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
because a signal sent to the wrapper does not reach the binary (docs/rerun_mcap.md).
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

from recorder.viewer import ViewerError, free_port, rerun_binary

from .reports.source import check_session_dir

MESA_HINT = "apt-get install -y mesa-vulkan-drivers"


def _resume_number(p: Path) -> int:
    m = re.search(r"resume-(\d+)", p.name)
    return int(m.group(1)) if m else 0


def session_recordings(session_dir: str | Path, audit: bool | str | Path = False) -> list[Path]:
    """The .rrd files to stream: the session's segments in order; with ``audit`` (True:
    ``<session_dir>/audit.rrd``; a path: that file) the audit recording, which holds the session's
    data itself unless it was written annotations-only (then the segments are sent first)."""
    d = check_session_dir(session_dir)
    files = []
    if (d / "session.rrd").is_file():
        files.append(d / "session.rrd")
    files += sorted(d.glob("session.resume-*.rrd"), key=_resume_number)
    if not files:
        raise ViewerError(f"no Rerun recording (session.rrd) in {d}; the MCAP copy opens with "
                          f"`rerun {d / 'session.mcap'}` or in Foxglove")
    if audit:
        a = d / "audit.rrd" if audit is True else Path(audit)
        if not a.is_file():
            raise ViewerError(f"no audit recording {a}; make it with `touch-emotion audit {d}`")
        if _holds_session_data(a):
            return [a]
        files.append(a)  # last: the viewer applies the latest blueprint of an application id
    return files


def _holds_session_data(audit_rrd: Path) -> bool:
    """Whether an audit .rrd was written with the session's data inside (the default)."""
    try:
        from rerun.chunk import RrdReader

        paths = RrdReader(str(audit_rrd)).store().schema().entity_paths()
        return any(not str(p).startswith("/audit") and not str(p).startswith("/__") for p in paths)
    except Exception:
        return False


def _feed(proc: subprocess.Popen, files: list[Path]) -> None:
    """Write the recordings into the viewer's stdin one after the other, then close it."""
    try:
        for f in files:
            with open(f, "rb") as fh:
                shutil.copyfileobj(fh, proc.stdin, 1 << 20)
    except BrokenPipeError:
        pass  # the viewer went away; its exit status tells why
    finally:
        try:
            proc.stdin.close()
        except BrokenPipeError:
            pass


def _feed_in_background(proc: subprocess.Popen, files: list[Path]) -> None:
    import threading

    threading.Thread(target=_feed, args=(proc, files), daemon=True).start()


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def alternatives(session_dir: Path, files: list[Path]) -> str:
    """What to run instead when no viewer can start here."""
    names = " ".join(str(f) for f in files)
    return (f"on a machine with a display run `cat {names} | rerun -`; here run `touch-emotion review {session_dir} --web` "
            f"(open the printed URL, over ssh with -L for both ports) or `touch-emotion review {session_dir} "
            f"--screenshot shot.png` (needs `{MESA_HINT}`)")


def spawn_viewer(session_dir: str | Path, audit: bool = False, wait_s: float = 2.0) -> subprocess.Popen:
    """Start the native viewer on the session's recordings, detached; returns its process."""
    d = check_session_dir(session_dir)
    files = session_recordings(d, audit)
    if not has_display():
        raise ViewerError("no display (DISPLAY/WAYLAND_DISPLAY unset): " + alternatives(d, files))
    cmd = [rerun_binary(), "-", "--bind", "127.0.0.1", "--new"]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    _feed(proc, files)  # local files: done in moments; the viewer keeps the data after stdin closes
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
    cmd = [rerun_binary(), "-", "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
           "--web-viewer-port", str(web_port)]
    # same process group as us: Ctrl-C or a signal to our group stops the server too
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _feed_in_background(proc, files)
    # Readiness is both ports accepting connections, not a log line: the log level is the user's
    # (RUST_LOG) and a blocking readline would outlive the deadline on a silent server.
    import threading
    from collections import deque

    last_lines: deque[str] = deque(maxlen=5)
    threading.Thread(target=lambda: [last_lines.append(_strip_ansi(b.decode(errors="replace"))) for b in proc.stdout],
                     daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if _accepts(web_port) and _accepts(grpc_port):
            return proc, web_url(web_port, grpc_port)
        time.sleep(0.1)
    stop(proc)
    why = next((line for line in reversed(last_lines) if line), "no output")
    raise ViewerError(f"the web viewer did not start ({why}); try "
                      f"`cat {' '.join(map(str, files))} | {' '.join(cmd)}` to see why")


def _accepts(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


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
    cmd = [rerun_binary(), "-", "--headless", "--screenshot-to", str(out), "--window-size", size,
           "--port", str(free_port()), "--bind", "127.0.0.1"]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _feed_in_background(proc, files)
    chunks: list[bytes] = []
    import threading

    reader = threading.Thread(target=lambda: chunks.extend(iter(lambda: proc.stdout.read(65536), b"")), daemon=True)
    reader.start()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        stop(proc)
        raise ViewerError(f"the headless viewer took more than {timeout_s:.0f} s; try "
                          f"`cat {' '.join(map(str, files))} | {' '.join(cmd)}`") from None
    reader.join(timeout=5)
    log = b"".join(chunks)
    text = _strip_ansi(log.decode(errors="replace"))
    if proc.returncode != 0 or not out.is_file():
        if "render context" in text or "vulkan" in text.lower() or "adapter" in text.lower():
            raise ViewerError(f"headless rendering needs a Vulkan driver: `{MESA_HINT}` (software lavapipe), "
                              f"then run again")
        last = [l for l in text.splitlines() if l.strip()][-1:] or [f"exit code {proc.returncode}"]
        raise ViewerError(f"the headless viewer failed ({last[0]}); try `cat {' '.join(map(str, files))} | "
                          f"{' '.join(cmd)}`")
    return out
