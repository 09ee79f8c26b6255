"""The one event vocabulary of touch-emotion: every stage emits these, the recorder consumes them.

Small frozen dataclasses holding numpy arrays, one per thing that happens, in the paper's layer
order: sensation (``SkinFrame``, ``StreamGap``, ``BadFrame``, ``Contact``), perception
(``PosteriorUpdate``, ``ModelUpdate`` when a session adapts), action (``Decision``, ``FaceChange``) and the protocol around them
(``SessionStart``, ``TrialStart``, ``TrialEnd``, ``OperatorNote``, ``OperatorLabel``, ``SessionEnd``). This module
imports nothing of the project but the constants, so every package can import it without a cycle.

Times are seconds. ``t`` is the source clock (the skin stream's own time base, starting near 0 for a
simulated or replayed session); wall-clock time is kept only where stated.

Every event has a symmetric ``to_dict()`` / ``from_dict(d)``: ``to_dict`` gives plain Python values
(lists for arrays; non-finite floats stay floats), ``from_dict`` accepts what ``to_dict`` gave or
what a JSON reader gave back (non-finite numbers as the strings ``"NaN"``, ``"Infinity"``,
``"-Infinity"``, see ``unfloat``) and ignores unknown keys. The JSON encoding itself belongs to
``recorder.json_encoding``, the events' JSON Schemas and MCAP topics to ``recorder.schemas``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from .constants import TOUCH_CLASSES

_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def unfloat(x: Any) -> Any:
    """Non-finite numbers written as JSON strings ("NaN", "Infinity", "-Infinity") back to floats,
    recursively through lists; any other value unchanged."""
    if isinstance(x, list):
        return [unfloat(v) for v in x]
    if isinstance(x, str) and x in _NONFINITE:
        return _NONFINITE[x]
    return x


def _plain(x: Any) -> Any:
    """A field value as plain Python (arrays and numpy scalars to lists / Python numbers)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, tuple):
        return [_plain(v) for v in x]
    return x


def _vector(x: Any) -> np.ndarray:
    return np.asarray(unfloat(x), dtype=np.float64)


class _Event:
    """Default ``to_dict`` / ``from_dict``: every dataclass field under its own name."""

    __dataclass_fields__: ClassVar[dict[str, Any]]  # every event is a dataclass

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def _decode(cls, d: dict[str, Any]) -> dict[str, Any]:
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        names = {f.name for f in fields(cls)}
        d = cls._decode({k: unfloat(v) for k, v in d.items() if k in names})
        return cls(**d)


@dataclass(frozen=True, eq=False)
class SkinFrame(_Event):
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

    @classmethod
    def _decode(cls, d):
        return {**d, "values": np.asarray(d["values"], dtype=np.float32)}


@dataclass(frozen=True, eq=False)
class Contact(_Event):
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
            part's layout units (mm; see ``perception.layout``).
        truncated: True when the contact was cut at the maximum contact length.
        area_mm2, mean_area_mm2, travel, speed, spread, peaks, rise_time, fall_time, sustain: the
            features beyond the paper (``perception.features``; units in ``constants.FEATURE_UNITS``):
            largest and mean area in mm^2, path length (mm) and speed (mm/s) of the centroid, spatial
            spread (mm), pressure peaks (count), time to and from the peak (s), mean / peak activation.
            NaN (``peaks`` -1) in contacts read from journals and MCAP files written before they existed.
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
    area_mm2: float = math.nan
    mean_area_mm2: float = math.nan
    travel: float = math.nan
    speed: float = math.nan
    spread: float = math.nan
    peaks: int = -1
    rise_time: float = math.nan
    fall_time: float = math.nan
    sustain: float = math.nan

    def features(self, names: tuple[str, ...]) -> np.ndarray:
        """The named features (``constants.FEATURES``) as a float64 vector of shape ``(len(names),)``."""
        return np.array([getattr(self, n) for n in names], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {
            "part": self.part,
            "index": int(self.index),
            "t_start": float(self.t_start),
            "t_end": float(self.t_end),
            "seq_start": int(self.seq_start),
            "seq_end": int(self.seq_end),
            "pressure": float(self.pressure),
            "duration": float(self.duration),
            "peak": float(self.peak),
            "area": int(self.area),
            "centroid": np.asarray(self.centroid, dtype=float).reshape(-1)[:2].tolist(),
            "truncated": bool(self.truncated),
            "area_mm2": float(self.area_mm2),
            "mean_area_mm2": float(self.mean_area_mm2),
            "travel": float(self.travel),
            "speed": float(self.speed),
            "spread": float(self.spread),
            "peaks": int(self.peaks),
            "rise_time": float(self.rise_time),
            "fall_time": float(self.fall_time),
            "sustain": float(self.sustain),
        }

    @classmethod
    def _decode(cls, d):
        # journals written before contacts carried their frame numbers and centroid lack those keys
        # (and those written before the features beyond the paper lack them: the fields' defaults)
        return {"seq_start": -1, "seq_end": -1, **d, "centroid": _vector(d.get("centroid", [math.nan, math.nan]))}


@dataclass(frozen=True, eq=False)
class PosteriorUpdate(_Event):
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

    @classmethod
    def _decode(cls, d):
        return {**d, **{k: _vector(d[k]) for k in ("log_likelihood", "prior", "posterior")}}


@dataclass(frozen=True, eq=False)
class Decision(_Event):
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

    @classmethod
    def _decode(cls, d):
        return {**d, "posterior": _vector(d["posterior"])}


@dataclass(frozen=True)
class BadFrame(_Event):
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
class StreamGap(_Event):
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


@dataclass(frozen=True, eq=False)
class FaceChange(_Event):
    """The face shown by the robot changed (or was re-sent on request).

    Attributes:
        t: source time of the change, s.
        trial: trial whose decision caused it (None for the start state or a re-send).
        emotion: emotion name (e.g. ``"happiness"``, ``"neutral"``).
        expression: expression name in the code table (e.g. ``"hap"``).
        leb, reb, mou, eli: the iCub LED codes (left/right eyebrow, mouth masks; eyelid value), 0..255.
        commands: the RPC strings for ``/icub/face/emotions/in`` that show this expression.
        image: shape ``(H, W, 3)`` uint8 RGB rendering of the face.
        png: the same image as PNG bytes.
    """

    t: float
    trial: int | None
    emotion: str
    expression: str
    leb: int
    reb: int
    mou: int
    eli: int
    commands: tuple[str, ...]
    image: np.ndarray
    png: bytes

    def to_dict(self) -> dict[str, Any]:
        """Every field but the image itself (``image``, ``png``), plus its ``width`` and ``height``."""
        d = {f.name: _plain(getattr(self, f.name)) for f in fields(self) if f.name not in ("image", "png")}
        shape = np.shape(self.image)
        d["height"], d["width"] = (int(shape[0]), int(shape[1])) if len(shape) >= 2 else (0, 0)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], image: np.ndarray | None = None, png: bytes = b"") -> "FaceChange":
        """The event of ``to_dict``'s object, with the image given apart (an empty one when absent)."""
        names = {f.name for f in fields(cls)} - {"image", "png"}
        d = {k: unfloat(v) for k, v in d.items() if k in names}
        d["commands"] = tuple(d["commands"])
        return cls(**d, image=image if image is not None else np.zeros((0, 0, 3), np.uint8), png=png)


@dataclass(frozen=True, eq=False)
class SessionStart(_Event):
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
class SessionEnd(_Event):
    """A session ended. ``status`` is ``"completed"``, ``"aborted"`` or ``"interrupted"``."""

    t: float
    t_wall: float
    status: str
    trials_completed: int


@dataclass(frozen=True)
class TrialStart(_Event):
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
class TrialEnd(_Event):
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
        contacts: the trial's contacts, in the order they were observed (``contacts_used`` of them).
        model_version: version of the adapted participant model that decided the trial (``run --adapt``;
            0 = the trained model); None when the session does not adapt (the key is then left out of
            ``to_dict``, so the journal and MCAP of such a session are as they were before adaptation).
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
    contacts: tuple[Contact, ...] = field(default=())
    model_version: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: _plain(getattr(self, f.name)) for f in fields(self) if f.name not in ("posteriors", "contacts")}
        if self.model_version is None:
            del d["model_version"]
        d["posteriors"] = (
            np.asarray(self.posteriors, dtype=float).reshape(-1, len(TOUCH_CLASSES)).tolist()
            if np.size(self.posteriors)
            else []
        )
        d["contacts"] = [c.to_dict() for c in self.contacts]
        return d

    @classmethod
    def _decode(cls, d):
        return {
            **d,
            "posteriors": _vector(d.get("posteriors", [])).reshape(-1, len(TOUCH_CLASSES)),
            "contacts": tuple(Contact.from_dict(c) for c in d.get("contacts", ())),
        }


@dataclass(frozen=True)
class OperatorNote(_Event):
    """A free-text note by the operator (or the system, e.g. pause/resume), at source time ``t``."""

    t: float
    text: str
    author: str = "operator"


#: What an operator's live label can say (``OperatorLabel.label``): a touch class, ``"other"`` (the
#: participant does something that is none of them) or ``"none"`` (nothing: the labelled touch is over).
OTHER_LABEL, NO_LABEL = "other", "none"
LIVE_LABELS: tuple[str, ...] = (*TOUCH_CLASSES, OTHER_LABEL, NO_LABEL)


@dataclass(frozen=True)
class OperatorLabel(_Event):
    """The operator's live label of what the participant does, from source time ``t`` until the
    next label (``LIVE_LABELS``: a touch class, ``"other"``, or ``"none"`` when the touch is over).

    Attributes:
        t: source time of the key press, s (the last frame's time when it was taken).
        label: one of ``LIVE_LABELS``.
        key: the key pressed (for the record; ``""`` when not from a keyboard).
        author: who labelled (``"operator"``).
    """

    t: float
    label: str
    key: str = ""
    author: str = "operator"

    def __post_init__(self):
        if self.label not in LIVE_LABELS:
            raise ValueError(f"unknown live label {self.label!r}; known: {', '.join(LIVE_LABELS)}")


@dataclass(frozen=True, eq=False)
class ModelUpdate(_Event):
    """The participant's touch model after learning one trial's contacts (``perception.adaptation``).

    Attributes:
        trial: the trial whose contacts were learnt (1-based).
        t: source time of the update (the trial's end), s.
        version: model version after this update (1 after the first; 0 is the trained model).
        mode: ``"supervised"`` (labelled by the instructed touch) or ``"confident"`` (by the decision).
        label: the class the contacts were learnt as.
        contacts_learnt: contacts of the trial learnt.
        features: feature names, d of them (columns of ``means``).
        classes: class names, K of them (rows of every array).
        means: shape ``(K, d)``, posterior mean of each class mean (feature units).
        covariances: shape ``(K, d, d)``, posterior mean of each class covariance (what the
            feature-space ellipses draw).
        kappa: shape ``(K,)``, posterior NIW kappa (pseudo-contacts + contacts learnt).
        nu: shape ``(K,)``, posterior NIW degrees of freedom.
        n_adapted: shape ``(K,)`` int, participant contacts learnt per class so far.
        transform: the scale ``means`` and ``covariances`` are on (``perception.model.TRANSFORMS``;
            ``"none"``: feature units).
        transform_scale: the ``"log"`` transform's per-feature scale, d numbers (empty for ``"none"``).
    """

    trial: int
    t: float
    version: int
    mode: str
    label: str
    contacts_learnt: int
    features: tuple[str, ...]
    classes: tuple[str, ...]
    means: np.ndarray
    covariances: np.ndarray
    kappa: np.ndarray
    nu: np.ndarray
    n_adapted: np.ndarray
    transform: str = "none"
    transform_scale: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain Python values; an infinite kappa/nu (a prior of infinite strength) as None."""

        def nums(a) -> list:
            return [None if np.isinf(v) else float(v) for v in np.asarray(a, dtype=float).reshape(-1)]

        return {
            "trial": int(self.trial),
            "t": float(self.t),
            "version": int(self.version),
            "mode": self.mode,
            "label": self.label,
            "contacts_learnt": int(self.contacts_learnt),
            "features": list(self.features),
            "classes": list(self.classes),
            "means": np.asarray(self.means, dtype=float).tolist(),
            "covariances": np.asarray(self.covariances, dtype=float).tolist(),
            "kappa": nums(self.kappa),
            "nu": nums(self.nu),
            "n_adapted": [int(v) for v in np.asarray(self.n_adapted).reshape(-1)],
            **(
                {"transform": self.transform, "transform_scale": [float(v) for v in self.transform_scale]}
                if self.transform != "none"
                else {}
            ),
        }

    @classmethod
    def _decode(cls, d):
        def nums(a) -> np.ndarray:
            return np.array([np.inf if v is None else float(v) for v in a], dtype=np.float64)

        k, dim = len(d["classes"]), len(d["features"])
        return {
            **d,
            "features": tuple(d["features"]),
            "classes": tuple(d["classes"]),
            "means": _vector(d["means"]).reshape(k, dim),
            "covariances": _vector(d["covariances"]).reshape(k, dim, dim),
            "kappa": nums(d["kappa"]),
            "nu": nums(d["nu"]),
            "n_adapted": np.asarray(d["n_adapted"], dtype=np.int64),
            "transform_scale": tuple(float(v) for v in d.get("transform_scale", ())),
        }
