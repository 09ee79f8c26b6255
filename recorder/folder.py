"""The session folder: file names, segments, ``session.json``, the writer lock and pre-flight checks.

Layout (docs/ARCHITECTURE.md): ``session.json``, ``session.rrd``/``session.mcap`` (segment 0),
``session.resume-<n>.rrd``/``.mcap`` (segment n), ``trials.jsonl``. A writer holds an exclusive
``flock`` on ``.session.lock`` for as long as it records; a folder whose ``session.json`` says
``running`` while nobody holds the lock was interrupted (the process died).
"""

from __future__ import annotations

import errno
import hashlib
import fcntl
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

from perception.errors import RecordingError
from perception.jsonfile import is_temporary, write_json_atomic

SESSION_JSON = "session.json"
JOURNAL = "trials.jsonl"
LOCK = ".session.lock"
#: The first segment's recordings (continuations: ``segment_name(n, ext)``).
SESSION_RRD = "session.rrd"
SESSION_MCAP = "session.mcap"
#: Refuse to start with less free space than this (an hour of whole-upper-body recording is ~1.5 GB).
DEFAULT_MIN_FREE_BYTES = 512 * 1024 * 1024

_SEGMENT_RE = re.compile(r"^session(?:\.resume-(\d+))?\.(rrd|mcap)$")


def segment_name(index: int, ext: str) -> str:
    """``session.<ext>`` for segment 0, ``session.resume-<n>.<ext>`` after."""
    return f"session.{ext}" if index == 0 else f"session.resume-{index}.{ext}"  # SESSION_RRD / SESSION_MCAP


def list_segments(folder: Path, ext: str) -> list[tuple[int, Path]]:
    """Existing segment files with extension ``ext``, in segment order."""
    out = []
    if folder.is_dir():
        for p in folder.iterdir():
            m = _SEGMENT_RE.match(p.name)
            if m and m.group(2) == ext:
                out.append((int(m.group(1) or 0), p))
    return sorted(out)


def preflight(folder: Path, min_free_bytes: int) -> bool:
    """Create ``folder`` if needed and prove it is writable with enough free space; True when it
    was created here.

    Raises:
        RecordingError: with a one-line reason, before anything of the session is written.
    """
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise RecordingError(f"cannot create session folder {folder}: a file of that name is in the way") from None
    except OSError as e:
        raise RecordingError(f"cannot create session folder {folder}: {e.strerror or e}") from None
    if not folder.is_dir():
        raise RecordingError(f"session folder {folder} is not a directory")
    try:
        _check_writable(folder, min_free_bytes)
    except RecordingError:
        if created:  # refused before anything was recorded: leave no empty session folder behind
            try:
                folder.rmdir()
            except OSError:
                pass
        raise
    return created


def discard_unstarted(folder: Path, remove_folder: bool = True) -> bool:
    """A session refused before it began (no ``session.json``): remove what its start left (the
    writer's lock file, the space reserve, the probe) and, with ``remove_folder``, the folder if
    that leaves it empty; True when the folder is gone. A folder holding a session is left alone."""
    if (folder / SESSION_JSON).exists():
        return False
    for name in (LOCK, RESERVE, ".write-probe"):
        try:
            (folder / name).unlink()
        except OSError:
            pass
    if not remove_folder:
        return False
    try:
        folder.rmdir()
        return True
    except OSError:
        return False


def _check_writable(folder: Path, min_free_bytes: int) -> None:
    probe = folder / ".write-probe"
    try:
        with open(probe, "wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        reason = "disk full" if e.errno == errno.ENOSPC else (e.strerror or str(e))
        raise RecordingError(f"session folder {folder} is not writable: {reason}") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
    free = shutil.disk_usage(folder).free
    if free < min_free_bytes:
        raise RecordingError(
            f"not enough free space in {folder}: {free / 1e6:.0f} MB free, {min_free_bytes / 1e6:.0f} MB required"
        )


class WriterLock:
    """Exclusive, non-blocking ``flock`` on the folder's lock file (released when the process dies)."""

    def __init__(self, folder: Path):
        self.path = folder / LOCK
        self._fd: int | None = None

    def acquire(self) -> None:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RecordingError(f"session folder {self.path.parent} is being recorded by another process") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def writer_alive(folder: Path) -> bool:
    """True when a live process holds the folder's writer lock."""
    path = folder / LOCK
    if not path.exists():
        return False
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


#: What a session is, ``session.json`` ``"kind"`` (docs/recording.md): ``run`` (the robot decides:
#: the paper's live protocol) or ``collect`` (labelled training touches, no decisions).
SESSION_KINDS = ("run", "collect")
RUN, COLLECT = SESSION_KINDS


def session_kind(metadata: dict[str, Any] | None) -> str:
    """The session's kind (``SESSION_KINDS``): the one field every reader asks, ``session.json``
    ``"kind"``. A folder without it (written by hand, or before the field) is a collection when its
    protocol is named ``collect``, else a run.

    Raises ``RecordingError`` (one line) for a kind this software does not know.
    """
    metadata = metadata if isinstance(metadata, dict) else {}
    kind = metadata.get("kind")
    if kind is None:
        protocol = metadata.get("protocol")
        return COLLECT if isinstance(protocol, dict) and protocol.get("name") == COLLECT else RUN
    if kind not in SESSION_KINDS:
        raise RecordingError(f"session.json: unknown session kind {kind!r} (known: {', '.join(SESSION_KINDS)})")
    return str(kind)


def read_session_json(folder: Path) -> dict[str, Any] | None:
    """``session.json`` as a dict, or None when absent."""
    path = folder / SESSION_JSON
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise RecordingError(f"{path} is unreadable or corrupt: {e}") from None
    if not isinstance(data, dict):
        raise RecordingError(f"{path} is corrupt: a JSON {type(data).__name__}, not an object")
    return data


def write_session_json(folder: Path, data: dict[str, Any]) -> None:
    """Atomically replace ``session.json`` (``perception.jsonfile.atomic_path``: write, fsync, rename,
    fsync the folder); a failed write (e.g. a full disk) leaves the previous file and no temporary one."""
    write_json_atomic(folder / SESSION_JSON, data, default=str)


#: Space set aside at the start of a segment so that ``session.json`` can still be marked
#: ``interrupted`` when the disk fills up (the file is a few kB; released just before that write).
RESERVE = ".session.json.reserve"
RESERVE_BYTES = 256 * 1024


def reserve_space(folder: Path, nbytes: int = RESERVE_BYTES) -> None:
    """Allocate ``nbytes`` on the folder's file system in ``RESERVE`` (really written, not sparse)."""
    path = folder / RESERVE
    with open(path, "wb") as f:
        try:
            os.posix_fallocate(f.fileno(), 0, nbytes)
        except (AttributeError, OSError):
            f.write(b"\0" * nbytes)
        f.flush()
        os.fsync(f.fileno())


def release_space(folder: Path) -> None:
    try:
        (folder / RESERVE).unlink()
    except OSError:
        pass


#: Temporary files of earlier versions, left behind by a killed writer (now ``jsonfile.is_temporary``).
LEGACY_TEMPORARY = (SESSION_JSON + ".tmp",)
STALE_SUFFIXES = (".optimizing",)


def remove_stale_files(folder: Path) -> list[str]:
    """Remove what a killed writer leaves that no reader uses: temporary files of an atomic write
    (``session.json``, a compacted .rrd), the space reserve and the write probe (call with the
    writer lock held)."""
    removed = []
    if folder.is_dir():
        for p in folder.iterdir():
            if (
                p.name in (*LEGACY_TEMPORARY, RESERVE, ".write-probe")
                or p.name.endswith(STALE_SUFFIXES)
                or is_temporary(p.name)
            ):
                try:
                    p.unlink()
                    removed.append(p.name)
                except OSError:
                    pass
    return removed


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
