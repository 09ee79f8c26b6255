"""The project's files on disk: the one atomic write, and reading its small JSON files (models,
participant models, settings) with the one header check.

Every file the project writes whole (JSON, reports, Parquet, caches, the audit .rrd, a compacted
.rrd) goes through ``atomic_path``: written to a temporary file beside the target and renamed over
it, so a crash or a full disk leaves the old file or the new one, never half a file, and no
temporary file. Records (session.json, the study files, models) are also fsynced, file and folder,
so they survive a power cut; outputs that can be made again from the records (reports, caches)
pass ``fsync=False``: an fsync costs ~15 ms a file here against ~1.3 ms for the write and rename
(200 files of 20 kB on this machine's ext4), which an export of hundreds of files would pay. Every read failure is one line naming the file and
what it was meant to be.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .errors import ModelFileError, TouchEmotionError

#: How a temporary file of ``atomic_path`` is named beside its target: ``.<name>.<pid>.tmp[suffix]``
#: (hidden, so folder listings and globs skip it; the suffix keeps writers that append one happy).
TMP_MARK = ".tmp"


def temporary_name(path: Path, suffix: str = "") -> Path:
    """The temporary file ``atomic_path`` writes for ``path``."""
    return path.with_name(f".{path.name}.{os.getpid()}{TMP_MARK}{suffix}")


def is_temporary(name: str) -> bool:
    """Whether a file name is a temporary file of ``atomic_path`` (left by a killed writer)."""
    return re.fullmatch(r"\..+\.\d+" + re.escape(TMP_MARK) + r".*", name) is not None


def fsync_dir(folder: str | Path) -> None:
    """fsync a directory, so a rename inside it survives a power cut (best effort where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_atomic(tmp: str | Path, path: str | Path, fsync: bool = True) -> None:
    """Make the written file ``tmp`` the file ``path``: fsync it, rename it over ``path``, fsync the
    folder (without ``fsync``: the rename only)."""
    if fsync:
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
    os.replace(tmp, path)
    if fsync:
        fsync_dir(Path(path).parent)


@contextmanager
def atomic_path(path: str | Path, suffix: str = "", fsync: bool = True) -> Iterator[Path]:
    """``with atomic_path(target) as tmp:`` write ``tmp`` any way (a file, ``np.savez``, a subprocess);
    when the block ends normally ``tmp`` replaces ``target`` (``replace_atomic``, fsynced unless
    ``fsync=False``: see the module docstring). The parents are
    created; on any exception the temporary file is removed and the exception propagates."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path, suffix)
    try:
        yield tmp
        replace_atomic(tmp, path, fsync)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: str | bytes, fsync: bool = True) -> Path:
    """Write text (UTF-8) or bytes to ``path`` atomically (``atomic_path``)."""
    path = Path(path)
    with atomic_path(path, fsync=fsync) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
    return path


def write_json_atomic(
    path: str | Path, obj: Any, default: Callable[[Any], Any] | None = None, fsync: bool = True
) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (``atomic_path``); ``default`` as for
    ``json.dumps`` (how to write what JSON has no type for)."""
    return write_atomic(path, json.dumps(obj, indent=2, default=default) + "\n", fsync)


def read_json_file(path: str | Path, what: str, error: type[TouchEmotionError] = ModelFileError) -> Any:
    """The parsed contents of the JSON file ``path``; a missing, unreadable, empty or corrupt file
    raises ``error`` with one line that names ``what`` the file should be (e.g. "model file")."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read {what} {path}: {exc}") from None
    if not text.strip():
        raise error(f"{path}: {what} is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: {what} is corrupt or truncated (JSON error at line {exc.lineno}: {exc.msg})") from None


def check_file_header(
    data: Any,
    file_format: str,
    version: int | Collection[int],
    what: str,
    error: Callable[[str], Exception],
    missing_ok: bool = False,
) -> None:
    """Raise ``error(message)`` unless ``data`` is a JSON object whose ``format`` is ``file_format``
    and whose ``version`` is ``version`` (or one of the versions this software reads): the header
    check every versioned file of the project makes.

    ``what`` names the kind of file in the message ("touch model file", "study.json", ...); ``error``
    is a callable taking the one-line message (an exception class, or a function adding the file
    name) and returning the exception to raise. ``missing_ok``: an object without ``format`` and
    ``version`` keys is taken as the current format (plain settings written by hand).
    """
    versions = (version,) if isinstance(version, int) else tuple(version)
    if not isinstance(data, dict) or data.get("format", file_format if missing_ok else None) != file_format:
        found = data.get("format") if isinstance(data, dict) else None
        raise error(
            f"not a {what} (expected format {file_format!r}" + (f", found {found!r})" if found is not None else ")")
        )
    found_version = data.get("version", versions[-1] if missing_ok else None)
    if found_version not in versions:
        reads = f"version {versions[0]}" if len(versions) == 1 else f"versions {', '.join(map(str, versions))}"
        raise error(f"{what} version {found_version!r} is not supported (this software reads {reads})")
