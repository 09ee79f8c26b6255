"""What a recorded session says the participant did: its labelled windows from an annotation set
(``touch-emotion annotate``, ``<session>/annotations/<name>.json``) or, without one, from the
operator's live labels (``perception.events.OperatorLabel`` in its MCAP).

A live label runs from its key press to the next label: a touch key starts a touch's label, the same
key again or ``none`` ends it, another key switches to that label; the last one ends with the
recording (its last message). ``other`` windows are kept (a decision in one is no touch of the four:
audit and export count it as a false alarm); training leaves them out (``TOUCH_CLASSES`` only).
Windows are ``(start, end, label, index)`` on the session clock, s, in time order.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from perception.constants import TOUCH_CLASSES
from perception.errors import ConfigError
from perception.events import NO_LABEL, OperatorLabel

from .formats.annotations import read_annotation_set, session_annotation_sets

#: ``provenance["kind"]`` of labels taken from the operator's keys during the session.
LIVE = "live"


def live_windows(marks, t_end: float) -> list[tuple[float, float, str, int]]:
    """Labelled windows from ``OperatorLabel`` events (any order) and the recording's last time ``t_end``."""
    out: list[tuple[float, float, str, int]] = []
    current: OperatorLabel | None = None
    for mark in sorted(marks, key=lambda m: m.t):
        if current is not None:
            if mark.t > current.t:
                out.append((float(current.t), float(mark.t), current.label, len(out)))
            if mark.label == current.label:  # the same key again: the touch is over
                current = None
                continue
        current = None if mark.label == NO_LABEL else mark
    if current is not None and t_end > current.t:
        out.append((float(current.t), float(t_end), current.label, len(out)))
    return out


def annotated_windows(path: str | Path) -> tuple[list[tuple[float, float, str, int]], dict[str, Any]] | None:
    """A session's stored annotation set as labelled windows, with its provenance; None without one."""
    path = Path(path)
    sets = session_annotation_sets(path)
    if not sets:
        return None
    if len(sets) > 1:
        raise ConfigError(
            f"{path}: several annotation sets ({', '.join(p.stem for p in sets)}); a session is "
            "labelled by one: move the others out of its annotations/ folder"
        )
    doc = read_annotation_set(sets[0])
    windows = [(a["start"], a["end"], a["label"], k) for k, a in enumerate(doc["annotations"])]
    return windows, {"name": doc.get("name", sets[0].stem), **(doc.get("provenance") or {})}


def recorded_live_windows(reader) -> tuple[list[tuple[float, float, str, int]], dict[str, Any]] | None:
    """The live labels a session's MCAP holds as windows (None when the operator labelled nothing)."""
    marks = list(reader.events(kinds=[OperatorLabel]))
    if not marks:
        return None
    rep = reader.recovery
    rep = rep() if callable(rep) else rep
    t_end = max((s.t_last for s in rep.segments if s.t_last is not None), default=max(m.t for m in marks))
    windows = live_windows(marks, t_end)
    return windows, {"kind": LIVE, "marks": len(marks), "session_id": reader.metadata.get("session_id")}


def session_labels(path: str | Path, reader=None) -> tuple[list[tuple[float, float, str, int]], dict[str, Any]] | None:
    """A session's labelled windows and their provenance: its annotation set, else its live labels;
    None when it has neither."""
    annotated = annotated_windows(path)
    if annotated is not None:
        return annotated
    if reader is None:
        from recorder import SessionReader  # the MCAP reader, only when the caller has none

        reader = SessionReader(path)
    return recorded_live_windows(reader)


def touch_windows(windows) -> list[tuple[float, float, str, int]]:
    """The windows labelled with a touch class (what training and evaluation learn from)."""
    return [w for w in windows if w[2] in TOUCH_CLASSES]
