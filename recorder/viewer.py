"""Where the Rerun viewer is, and a free loopback port for it (used by review, screenshots, tests)."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import threading
from pathlib import Path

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


def free_port() -> int:
    """A TCP port that is free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def feed(proc: subprocess.Popen, files: list[Path]) -> None:
    """Write the recordings into the viewer's stdin (``rerun -``) one after the other, then close it."""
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


def feed_in_background(proc: subprocess.Popen, files: list[Path]) -> None:
    threading.Thread(target=feed, args=(proc, files), daemon=True).start()


def viewer_listening(url: str, timeout_s: float = 0.5) -> bool:
    """Whether something accepts TCP connections at a viewer URL's host and port
    (``rerun+http://127.0.0.1:9876/proxy``). A URL that does not parse counts as listening, so
    that the SDK reports what is wrong with it."""
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(url.split("+", 1)[1] if url.startswith("rerun+") else url)
        host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 80)
    except ValueError:
        return True
    if not host:
        return True
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False
