"""Typed events of the sensation and perception layers.

Every stage emits small frozen dataclasses; the recorder consumes them without the stages knowing
its internals. Times are seconds. ``t`` is the source clock (the skin stream's own time base, starting
near 0 for a simulated or replayed session); wall-clock time is kept only where stated.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class SkinFrame:
    """One frame of one skin part, as read from a ``*_comp`` port.

    Attributes:
        part: skin part name, a key of ``constants.SKIN_PART_SIZES`` (e.g. ``"left_upper_arm"``).
        seq: frame sequence number in the source (the sender's envelope count when it has one,
            otherwise a local counter); the Rerun ``frame`` timeline.
        t: source time of the frame, s (sender envelope time, or the simulated clock).
        t_receive: receive time on this machine, s since the Unix epoch (``time.time()``).
        values: shape ``(n,)`` float32, n = the part's port length; 0 = no touch, up to 255.
    """

    part: str
    seq: int
    t: float
    t_receive: float
    values: np.ndarray


@dataclass(frozen=True, eq=False)
class Contact:
    """One segmented contact on one skin part, with its features (paper Fig. 5).

    Attributes:
        part: skin part the contact was on.
        index: contact number within the session (0-based; the Rerun ``contact`` timeline).
        t_start, t_end: source time of the first and last frame of the contact, s.
        seq_start, seq_end: sequence numbers of those frames.
        pressure: mean over the contact's frames of the mean normalised value of the active
            taxels (value / 255 after baseline removal), in 0..1.
        duration: ``t_end - t_start + frame period``, s.
        peak: largest normalised value of any taxel during the contact, 0..1.
        area: largest number of simultaneously active taxels during the contact.
        centroid: shape ``(2,)``, pressure-weighted mean taxel position over the contact, in the
            part's layout units (see ``perception.layout``).
        truncated: True when the contact was cut at the maximum contact length.
    """

    part: str
    index: int
    t_start: float
    t_end: float
    seq_start: int
    seq_end: int
    pressure: float
    duration: float
    peak: float
    area: int
    centroid: np.ndarray
    truncated: bool = False

    def features(self, names: tuple[str, ...]) -> np.ndarray:
        """The named features as a float64 vector of shape ``(len(names),)``."""
        return np.array([getattr(self, n) for n in names], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PosteriorUpdate:
    """One recursive Bayes step (paper eq. 1-4) after one contact.

    Attributes:
        trial: trial number (1-based) the update belongs to.
        step: contacts used in this trial so far, including this one (1-based).
        contact_index: the ``Contact.index`` that was observed.
        t: source time of the update (the contact's end), s.
        log_likelihood: shape ``(K,)``, log P(x_t | c_k) in ``constants.TOUCH_CLASSES`` order.
        prior: shape ``(K,)``, P(c_k | x_{t-1}).
        posterior: shape ``(K,)``, P(c_k | x_t), sums to 1.
    """

    trial: int
    step: int
    contact_index: int
    t: float
    log_likelihood: np.ndarray
    prior: np.ndarray
    posterior: np.ndarray


@dataclass(frozen=True, eq=False)
class Decision:
    """The end of a trial's evidence accumulation (paper eq. 5).

    Attributes:
        trial: trial number (1-based).
        t: source time of the decision, s.
        touch: decided class (MAP), or None when the trial was forced to end undecided.
        confidence: max posterior at the decision, 0..1.
        contacts_used: number of contacts the decision took.
        threshold: belief threshold in force.
        forced: True when the trial ended at the cap without crossing the threshold.
        posterior: shape ``(K,)``, the final posterior.
    """

    trial: int
    t: float
    touch: str | None
    confidence: float
    contacts_used: int
    threshold: float
    forced: bool
    posterior: np.ndarray


@dataclass(frozen=True)
class BadFrame:
    """A frame that sensation rejected (wrong length, NaN/inf, time going backwards, out of range).

    Attributes:
        part: skin part name.
        seq: sequence number of the rejected frame.
        t: source time of the frame, s (NaN when unknown).
        reason: one-line explanation.
    """

    part: str
    seq: int
    t: float
    reason: str


@dataclass(frozen=True)
class StreamGap:
    """Frames lost in a live stream (sequence gap or dropped connection).

    Attributes:
        part: skin part name.
        seq_before, seq_after: last sequence seen before and first seen after the gap.
        missing: number of frames missing.
        t: source time at which the gap was noticed, s.
        reason: e.g. ``"sequence gap"`` or ``"connection lost"``.
    """

    part: str
    seq_before: int
    seq_after: int
    missing: int
    t: float
    reason: str = field(default="sequence gap")
