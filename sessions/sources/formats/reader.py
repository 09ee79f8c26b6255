"""Any import file opened by its suffix (``.npz``, ``.csv``, ``.xdf``) and checked into a
``ImportRecording``: ``load_recording`` (the first problem raised), ``load_checked`` /
``validate`` (every problem, one line each)."""

from __future__ import annotations

import os
from pathlib import Path

from perception.errors import BadInputError
from .csv_reader import read_csv
from .npz_reader import read_npz
from .recording import ImportRecording
from .validation import Problems
from .xdf_reader import read_xdf

#: The reader of each import file type (an ``.xdf`` is a LabRecorder file: a tactile stream and
#: touch markers), by lower-case suffix.
READERS = {".npz": read_npz, ".csv": read_csv, ".xdf": read_xdf}


def validate(path: str | os.PathLike, allow_unknown_labels: bool = False) -> list[str]:
    """Every problem of an import file (``.npz``, ``.csv`` or ``.xdf``), one line each; empty when valid."""
    return _load(path, allow_unknown_labels, build=False)[1]


def _load(path, allow_unknown_labels, build: bool | str = True):
    p = Path(path)
    probs = Problems(str(p))
    if not p.is_file():
        probs.add("no such file")
        return None, probs.items
    suffix = p.suffix.lower()
    read = READERS.get(suffix)
    if read is None:
        probs.add(f"unknown import file type {suffix!r} (expected .npz, .csv or .xdf)")
        return None, probs.items
    return read(p, probs, allow_unknown_labels, build), probs.items


def load_recording(path: str | os.PathLike, allow_unknown_labels: bool = False, lazy: bool = False) -> ImportRecording:
    """Load and validate an import file (``lazy``: ``frames`` is a ``FrameChunks`` read from the
    file on demand, float32 on the ``*_comp`` scale, instead of an array; ``.npz`` and ``.csv``).

    Raises:
        BadInputError: the file is not valid; the message names the first problem and how many more.
    """
    rec, problems = _load(path, allow_unknown_labels, build="lazy" if lazy else True)
    if problems:
        more = (
            f" (and {len(problems) - 1} more problems; run 'touch-emotion import --check')" if len(problems) > 1 else ""
        )
        raise BadInputError(problems[0] + more)
    assert rec is not None
    return rec


def load_checked(
    path: str | os.PathLike, allow_unknown_labels: bool = False
) -> tuple[ImportRecording | None, list[str]]:
    """``(recording, problems)`` in one pass of validation: the recording (frames read lazily, as
    ``load_recording(lazy=True)``) when there is no problem, else None with every problem."""
    return _load(path, allow_unknown_labels, build="lazy")
