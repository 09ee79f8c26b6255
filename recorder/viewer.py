"""Every Rerun process this project starts: the native viewer, the web viewer server, the catalog
server and the headless viewer of screenshots, on 127.0.0.1 only.

``spawn`` starts the real ``rerun`` binary (the one inside the rerun_cli package: a signal sent to
its Python wrapper does not reach the viewer, so it could not be stopped) with its output kept in
an unnamed temporary file (no pipe to fill, nothing to outlive; ``RerunProcess.reason`` reads why
it stopped) and the recordings, if any, streamed into its standard input (``rerun -``).
``open_native`` waits until a viewer window is up, ``serve_web`` until the web viewer answers,
``serve_until_closed`` blocks until the process ends or Ctrl-C/SIGTERM arrives, ``stop`` stops it
(its whole process group when it has its own), ``has_display`` says whether a window can open here.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote, urlsplit

from perception.errors import TouchEmotionError


class ViewerError(TouchEmotionError):
    """The viewer could not be started here; the message says what to run instead."""


def rerun_binary() -> str:
    """Path of the real ``rerun`` viewer binary (the one inside the rerun_cli package; its Python
    wrapper does not pass signals on to the viewer), else ``rerun`` on PATH."""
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


def has_display() -> bool:
    """Whether a native window can open here (macOS, Windows, or an X11/Wayland display)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port() -> int:
    """A TCP port that is free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def accepts(port: int, host: str = "127.0.0.1", timeout_s: float = 0.5) -> bool:
    """Whether something accepts TCP connections at ``host:port``."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def viewer_listening(url: str, timeout_s: float = 0.5) -> bool:
    """Whether something accepts TCP connections at a viewer URL's host and port
    (``rerun+http://127.0.0.1:9876/proxy``). A URL that does not parse counts as listening, so
    that the SDK reports what is wrong with it."""
    try:
        parts = urlsplit(url.split("+", 1)[1] if url.startswith("rerun+") else url)
        host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 80)
    except ValueError:
        return True
    if not host:
        return True
    return accepts(port, host, timeout_s)


def strip_ansi(text: str) -> str:
    """A line of the viewer's log without its terminal colour codes."""
    return re.sub(r"\x1b\[[0-9;]*m", "", text).strip()


def grpc_url(port: int, seconds: float | None = None) -> str:
    """The URL a viewer (or the recorder) connects to on a gRPC port of 127.0.0.1; with ``seconds``,
    opening with the time cursor there on ``session_time`` (Rerun's ``#when=`` URL fragment)."""
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    return url if seconds is None else f"{url}#when=session_time@{seconds:.3f}s"


def feed(proc: subprocess.Popen, files: Sequence[Path]) -> None:
    """Write the recordings into the viewer's stdin (``rerun -``) one after the other, then close it."""
    stdin = proc.stdin
    if stdin is None:
        return
    try:
        for f in files:
            with open(f, "rb") as fh:
                shutil.copyfileobj(fh, stdin, 1 << 20)
    except BrokenPipeError:
        pass  # the viewer went away; its exit status tells why
    finally:
        try:
            stdin.close()
        except BrokenPipeError:
            pass


class RerunProcess(subprocess.Popen):
    """A ``rerun`` binary started by ``spawn``: a ``subprocess.Popen`` whose output goes to an
    unnamed temporary file, and whose recordings are fed into its stdin by a background thread.

    Attributes:
        cmd: the command line (for the "try this to see why" hints).
        own_group: True when it leads its own process group (a Ctrl-C at the terminal does not
            reach it; ``stop`` signals the whole group).
    """

    def __init__(self, args: Sequence[str | int | Path], files: Sequence[Path] | None = None, own_group: bool = True):
        self.cmd = [rerun_binary(), *map(str, args)]
        self.own_group = own_group
        self._log = tempfile.TemporaryFile()
        super().__init__(
            self.cmd,
            stdin=subprocess.DEVNULL if files is None else subprocess.PIPE,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=own_group,
        )
        self._feeder: threading.Thread | None = None
        if files is not None:
            self._feeder = threading.Thread(target=feed, args=(self, list(files)), daemon=True)
            self._feeder.start()

    def wait_fed(self, timeout_s: float | None = None) -> None:
        """Wait until the recordings are all written into the viewer (before this process exits)."""
        if self._feeder is not None:
            self._feeder.join(timeout_s)

    def up_after(self, wait_s: float) -> bool:
        """Whether it is still running ``wait_s`` s after the start (a viewer that cannot open its
        window exits within moments)."""
        try:
            self.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            return True
        return False

    def output(self) -> list[str]:
        """Its output so far, as lines without colour codes (empty ones dropped)."""
        try:
            self._log.seek(0)
            text = self._log.read().decode(errors="replace")
        except (OSError, ValueError):
            return []
        return [strip_ansi(line) for line in text.splitlines() if strip_ansi(line)]

    def reason(self) -> str:
        """Why it stopped (or says it failed): its last output line, else its exit code."""
        lines = self.output()
        if lines:
            return lines[-1][:200]
        return "no output" if self.returncode is None else f"exit code {self.returncode}"

    def hint(self, files: Sequence[Path] | None = None) -> str:
        """The command that shows why it failed, to run by hand."""
        cmd = " ".join(self.cmd)
        return f"`cat {' '.join(map(str, files))} | {cmd}`" if files else f"`{cmd}`"


def spawn(
    args: Sequence[str | int | Path], files: Sequence[Path] | None = None, own_group: bool = True
) -> RerunProcess:
    """Start ``rerun <args>`` (``RerunProcess``); every address in ``args`` is the caller's, and the
    callers here bind 127.0.0.1 only."""
    return RerunProcess(args, files, own_group)


def open_native(
    args: Sequence[str | int | Path], files: Sequence[Path] | None = None, wait_s: float = 2.0
) -> RerunProcess:
    """Start a native viewer window in its own process group (it outlives this process) and wait
    ``wait_s`` s for it to stay up; the recordings are all written into it before this returns.

    Raises:
        ViewerError: it exited at once (no usable display, no GPU ...): its last output line.
    """
    proc = spawn(args, files, own_group=True)
    proc.wait_fed(timeout_s=None)  # local files: done in moments; the viewer keeps them after stdin closes
    if proc.up_after(wait_s):
        return proc
    raise ViewerError(f"the viewer exited at once ({proc.reason()})")


def serve_web(
    source: Sequence[Path] | str,
    grpc_port: int | None = None,
    web_port: int | None = None,
    seconds: float | None = None,
    timeout_s: float = 30.0,
) -> tuple[RerunProcess, str]:
    """Serve the web viewer on 127.0.0.1 and return the server and the URL to open.

    ``source``: the recordings to stream into it (then served over its own gRPC port, the page
    opening at ``seconds`` on ``session_time``), or the URL of data served elsewhere (a catalog
    dataset). The server is in this process's group (a Ctrl-C reaches it); it is ready when its
    ports accept connections (not a log line: the log level is the user's, RUST_LOG).

    Raises:
        ViewerError: it did not start within ``timeout_s`` (its last output line and what to try).
    """
    grpc_port = grpc_port or free_port()
    web_port = web_port or free_port()
    files = None if isinstance(source, str) else list(source)
    args: list[str | int] = ["-"] if files is not None else []
    args += ["--serve-web", "--bind", "127.0.0.1", "--port", grpc_port, "--web-viewer-port", web_port]
    proc = spawn(args, files, own_group=False)
    data_url = grpc_url(grpc_port, seconds) if files is not None else str(source)
    url = f"http://127.0.0.1:{web_port}/?url={quote(data_url, safe='')}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if accepts(web_port) and accepts(grpc_port):
            return proc, url
        time.sleep(0.1)
    stop(proc)
    raise ViewerError(f"the web viewer did not start ({proc.reason()}); try {proc.hint(files)} to see why")


def serve_until_closed(proc: subprocess.Popen, what: str = "the viewer closes") -> None:
    """Block until ``proc`` (a viewer or server started here) exits, Ctrl-C or SIGTERM arrives;
    then stop it. The caller has already printed where to connect."""

    def _term(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _term)  # SIGTERM stops the server cleanly too
    print(f"serving on 127.0.0.1 until {what} or Ctrl-C", flush=True)
    try:
        while proc.poll() is None:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop(proc)
        signal.signal(signal.SIGTERM, previous)


def stop(proc: subprocess.Popen, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> None:
    """Stop a Rerun process started here: ``sig``, then SIGKILL after ``timeout_s``; a process
    leading its own group is signalled with its whole group."""
    if proc.poll() is not None:
        return
    group = getattr(proc, "own_group", False)

    def send(s: int) -> None:
        if group:
            os.killpg(proc.pid, s)
        else:
            proc.send_signal(s)

    try:
        send(sig)
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        try:
            send(signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    except ProcessLookupError:
        proc.wait()
