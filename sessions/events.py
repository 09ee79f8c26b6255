"""Typed events of the participant protocol (session and trial marks, operator notes)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class SessionStart:
    """A session began (or was resumed).

    Attributes:
        session_id: unique id of the session (also the Rerun recording id).
        t_wall: wall-clock start, s since the Unix epoch.
        metadata: JSON-serialisable session metadata (pseudonym, protocol, seeds, thresholds,
            model hash, software versions, source description). Never a real name.
        resumed: True when this start continues an interrupted session.
    """

    session_id: str
    t_wall: float
    metadata: dict[str, Any]
    resumed: bool = False


@dataclass(frozen=True)
class SessionEnd:
    """A session ended. ``status`` is ``"completed"``, ``"aborted"`` or ``"interrupted"``."""

    t: float
    t_wall: float
    status: str
    trials_completed: int


@dataclass(frozen=True)
class TrialStart:
    """A trial began: the operator was shown the instructed touch.

    Attributes:
        trial: trial number, 1-based, unique within the session.
        instructed: the touch class the participant is asked to perform (None if not instructed).
        threshold: belief threshold for this trial.
        t: source time, s.
        seq: skin frame sequence number at the start (the ``frame`` timeline).
    """

    trial: int
    instructed: str | None
    threshold: float
    t: float
    seq: int


@dataclass(frozen=True, eq=False)
class TrialEnd:
    """A trial ended, with its outcome.

    Attributes:
        trial: trial number, 1-based.
        instructed: instructed touch class (None if not instructed).
        decided: decided touch class, None when forced/undecided.
        emotion: emotion shown after the trial (unchanged face when undecided).
        correct: instructed == decided (None when not instructed); False for a forced trial.
        forced: the trial hit the contact/time cap without a decision.
        confidence: max posterior at the end.
        contacts_used: number of contacts observed in the trial.
        threshold: belief threshold.
        t_start, t: source times of the trial start and end, s.
        seq_start, seq_end: skin frame sequence numbers of the trial start and end.
        posteriors: shape ``(contacts_used, K)``, posterior after each contact.
        contacts: per-contact feature dicts (index, pressure, duration, peak, area, t_start, t_end, truncated).
    """

    trial: int
    instructed: str | None
    decided: str | None
    emotion: str
    correct: bool | None
    forced: bool
    confidence: float
    contacts_used: int
    threshold: float
    t_start: float
    t: float
    seq_start: int
    seq_end: int
    posteriors: np.ndarray
    contacts: tuple[dict[str, Any], ...] = field(default=())


@dataclass(frozen=True)
class OperatorNote:
    """A free-text note by the operator (or the system, e.g. pause/resume), at source time ``t``."""

    t: float
    text: str
    author: str = "operator"
