"""The append-only trial journal ``trials.jsonl``: one JSON line per completed trial, fsynced."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from perception.events import TrialEnd, unfloat

from .json_encoding import jsonable


def trial_record(event: TrialEnd, session_id: str, segment: int, t_wall: float) -> dict[str, Any]:
    """The journal line of a trial: every ``TrialEnd`` field plus ``session_id``, ``segment``, ``t_wall``."""
    d = jsonable(event.to_dict())
    d.update(session_id=session_id, segment=segment, t_wall=t_wall)
    return d


class TrialJournal:
    """Appends trial lines to ``trials.jsonl``; each line is flushed and fsynced before ``append`` returns."""

    def __init__(self, path: Path):
        self.path = path
        # a line left half-written by a crash must not glue onto the next one
        if path.exists() and path.stat().st_size:
            with open(path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                needs_newline = f.read(1) != b"\n"
        else:
            needs_newline = False
        self._f = open(path, "a", encoding="utf-8")
        if needs_newline:
            self._f.write("\n")

    def append(self, record: dict[str, Any]) -> None:
        self._f.write(json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def read_journal(path: Path) -> tuple[list[dict[str, Any]], int]:
    """All complete lines of a journal, and the number of lines that could not be parsed (a line cut
    by a crash). Non-finite numbers come back as floats."""
    trials: list[dict[str, Any]] = []
    bad = 0
    if not path.exists():
        return trials, bad
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                d = json.loads(line)
            except ValueError:
                bad += 1
                continue
            if not isinstance(d, dict) or "trial" not in d:  # valid JSON, but not a trial line
                bad += 1
                continue
            trials.append(normalise_record(d))
    return trials, bad


def normalise_record(d: dict[str, Any]) -> dict[str, Any]:
    """A journal line as read back: the non-finite numbers stored as strings become floats again."""
    for k in ("confidence", "threshold", "t_start", "t", "t_wall"):
        if k in d:
            d[k] = unfloat(d[k])
    if "posteriors" in d:
        d["posteriors"] = unfloat(d["posteriors"])
    return d
