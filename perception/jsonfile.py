"""Reading and writing the project's small JSON files (models, participant models, settings).

One place for the two things every such file needs: an atomic write (a temporary file renamed over
the target, so a crash never leaves half a file) and a read whose every failure is one line naming
the file and what it was meant to be.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import ModelFileError, TouchEmotionError


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` (parents created); the temporary file is removed
    again when the write fails, and the ``OSError`` propagates."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(obj, indent=2) + "\n")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return path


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


def check_file_header(data: Any, file_format: str, version: int, what: str, error) -> None:
    """Raise ``error(message)`` unless ``data`` is a JSON object whose ``format`` is ``file_format``
    and whose ``version`` is ``version``: the header check every versioned file of the project makes.

    ``what`` names the kind of file in the message ("touch model file", "study.json", ...); ``error``
    is a callable taking the one-line message (an exception class, or a function adding the file
    name) and returning the exception to raise.
    """
    if not isinstance(data, dict) or data.get("format") != file_format:
        found = data.get("format") if isinstance(data, dict) else None
        raise error(f"not a {what} (expected format {file_format!r}"
                    + (f", found {found!r})" if found is not None else ")"))
    if data.get("version") != version:
        raise error(f"{what} version {data.get('version')!r} is not supported "
                    f"(this software reads version {version})")
