"""Sensation layer: per-taxel normalisation and contact segmentation of ``*_comp`` skin frames.

Normalisation (per taxel, only pressure taxels: thermal pads and absent slots are ignored via
``perception.layout.taxel_layout(part).taxel``)::

    x_i = max(0, v_i - deadband) / (255 - deadband)          in 0..1

The ``*_comp`` stream is already baseline-compensated by the robot's skinManager; the dead band
absorbs its residual drift and the sensor noise floor (a few raw units), so each taxel maps its
own resting level to 0 and full scale to 1.

Segmentation for real sensors (settings version 2; each off by default, which is version 1
exactly), per frame before the dead band, in this order (``FramePrefilter``): a per-taxel noise
floor and hot-taxel mask learnt from idle frames (``fit_taxel_floor``: ``v' = max(0, v - f_i)``,
masked taxels 0), the baseline tracker, the spatial median, and the spatial gate
(``min_taxels`` K: a taxel counts only in a connected group of >= K active neighbours on the
layout, so an isolated spike never opens or holds a contact). Definitions in ``fit_taxel_floor``
and ``FramePrefilter``; docs/PERCEPTION.md.

Segmentation (one contact at a time per part, hysteresis on the part's activation
``a = max_i x_i``):

- a contact starts at the first frame with ``a > onset``;
- it goes on while ``a > offset`` (``offset < onset``, so noise near a threshold cannot split it);
- it ends at the last frame with ``a > offset``; a contact shorter than ``min_frames`` is dropped
  (a spike; default 60 ms worth of frames at the stream's rate), one that reaches ``max_frames``
  (default 10 s worth) is emitted at once with ``truncated=True`` and the
  part then waits for release (``a <= offset``) before a new contact can start;
- at the end of the stream (``flush``) an open contact of at least ``min_frames`` is emitted with
  ``truncated=True`` (it was cut by the end of the data).

Features of a contact (frames ``s..e``, active taxels of a frame: ``x_i > offset``), computed at
contact end by ``perception.features`` (definitions and units there and in ``constants.FEATURE_UNITS``):

- ``pressure``: mean over the frames of the mean ``x`` of that frame's active taxels (0..1);
- ``duration``: ``t_end - t_start + 1/rate`` (s), i.e. frames x frame period on a regular stream;
- ``peak``: largest ``x`` of any taxel; ``area``: largest number of simultaneously active taxels;
- ``centroid``: ``x``-weighted mean position of the active taxels over all frames, layout units;
- beyond the paper: ``area_mm2``, centroid ``travel`` and ``speed``, ``spread``, ``peaks``, ``rise_time``.

``Sensation.update`` (one frame, for live use) keeps an open contact's pressure-taxel values only
until ``_Accumulator.BLOCK`` of them are pending, then reduces them to per-frame quantities
(pressure, area, weight sum, weighted position moments) with ``_frame_quantities``, the function
``segment`` (whole arrays) uses; closing a contact reduces at most one pending block and sums the
per-frame quantities (a 10 s caress on the torso took ~2-5 ms at the close when all its frames were
reduced there). Every sum has a fixed order, so a frame gives the same bits in any stack of
frames: a frame's sums over its taxels are sequential (``add.accumulate``; numpy's pairwise
``sum`` groups terms by memory alignment and buffer boundaries, which differ between stacks:
measured, about 1 frame in 100 differed in the last bit), and the sums over a contact's frames are
exactly rounded (``math.fsum``). The two therefore return identical contacts (tests prove it, on
long contacts too).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from .constants import COMP_FULL_SCALE, SKIN_PART_SIZES, SKIN_RATE_HZ
from .errors import BadInputError, ConfigError
from .events import Contact, SkinFrame
from .features import FRAME_COLUMNS, contact_features, frame_quantities
from .layout import is_registered, taxel_layout


#: Format name and version of a sensation settings file / dict (``SensationParams.to_dict``).
SENSATION_FORMAT = "touch-emotion/sensation"
SENSATION_VERSION = 2
#: Settings versions this software reads (version 1: no spatial gate, no taxel floor).
SENSATION_READS = (1, 2)
#: Default contact length limits, s (``SensationParams.min_frames`` / ``max_frames`` None): a
#: contact shorter than 60 ms is a spike (3 frames at the iCub's 50 Hz), one is cut at 10 s.
MIN_CONTACT_S = 0.06
MAX_CONTACT_S = 10.0
#: Spatial filters: none, or the median of each taxel and its layout neighbours (removes
#: isolated single-taxel spikes of arrays that are not compensated like skinManager's ports).
SPIKE_FILTERS: tuple[str, ...] = ("none", "median")


def estimate_rate(t) -> float:
    """Frame rate from timestamps ``t`` (s): 1 / median frame interval, to 6 significant digits
    (so a regular stream gives its nominal rate exactly, e.g. 50.0 from ``arange(T) / 50``).

    Raises ``BadInputError`` with fewer than two frames or no positive interval.
    """
    t = np.asarray(t, dtype=np.float64)
    if len(t) < 2:
        raise BadInputError("the frame rate cannot be taken from fewer than two timestamps; give the rate")
    d = float(np.median(np.diff(t)))
    if not (np.isfinite(d) and d > 0):
        raise BadInputError(f"the frame rate cannot be taken from these timestamps (median interval {d} s)")
    return float(f"{1.0 / d:.6g}")


@dataclass(frozen=True)
class PartFloor:
    """The learnt floor of one part (``TaxelFloor.parts``).

    Attributes:
        part: skin part name.
        floor: ``(n,)`` raw units per value of the port (0 for thermal pads and absent slots).
        hot: ``(n,)`` True for a masked (hot or stuck) taxel.
        idle_frames: how many idle frames it was learnt from.
        hot_level: raw level a hot taxel's floored idle values exceed (``deadband + onset_raw``
            of the settings it was learnt with), None without a hot mask.
    """

    part: str
    floor: tuple[float, ...]
    hot: tuple[bool, ...]
    idle_frames: int
    hot_level: float | None = None


@dataclass(frozen=True)
class TaxelFloor:
    """Per-taxel noise floor and hot-taxel mask learnt from idle frames (``fit_taxel_floor``):
    a frozen, hashable value stored in ``SensationParams.taxel_floor`` and its settings file.

    Attributes:
        parts: one ``PartFloor`` per part, in the order they were given.
        quantile: the ``floor_quantile`` it was learnt with (None: floors are 0).
        hot_fraction: the ``hot_fraction`` it was learnt with (None: no taxel masked).
    """

    parts: tuple[PartFloor, ...]
    quantile: float | None
    hot_fraction: float | None

    def get(self, part: str) -> PartFloor | None:
        return next((p for p in self.parts if p.part == part), None)

    def effective_floor(self, part: str, size: int) -> np.ndarray:
        """``(size,)`` float64: the floor of ``part``, ``+inf`` at masked taxels (so that
        ``max(0, v - floor)`` is 0 there). Raises ``ConfigError`` for a part it was not learnt on."""
        pf = self.get(part)
        if pf is None:
            raise ConfigError(f"the taxel floor was learnt on {', '.join(p.part for p in self.parts)}, not on {part}: "
                              "learn it on this array's idle frames (train --from with --floor-quantile/--hot-fraction)")
        if len(pf.floor) != size:
            raise ConfigError(f"the taxel floor of {part} has {len(pf.floor)} values, the port {size}")
        return np.where(np.asarray(pf.hot, bool), np.inf, np.asarray(pf.floor, np.float64))

    def describe(self) -> str:
        return "; ".join(f"{p.part}: {sum(p.hot)} hot, median floor {np.median(p.floor):g} raw, from {p.idle_frames} "
                         "idle frames" for p in self.parts)

    def to_dict(self) -> dict:
        """JSON-able: per part its floor (raw units, one per port value) and hot taxels (indices)."""
        return {"quantile": self.quantile, "hot_fraction": self.hot_fraction,
                "parts": [{"part": p.part, "idle_frames": p.idle_frames, "hot_level": p.hot_level,
                           "floor": list(p.floor), "hot": [i for i, h in enumerate(p.hot) if h]} for p in self.parts]}

    @classmethod
    def from_dict(cls, d, source: str = "sensation settings") -> "TaxelFloor":
        """Read ``to_dict`` output; ``ConfigError`` (one line) for one that does not hold together."""
        try:
            entries = []
            for e in d["parts"]:
                floor = tuple(float(x) for x in e["floor"])
                if not all(math.isfinite(x) and x >= 0 for x in floor):
                    raise ValueError("floors must be finite and >= 0")
                hot = [False] * len(floor)
                for i in e["hot"]:
                    if isinstance(i, bool) or int(i) != i or not 0 <= int(i) < len(floor):
                        raise ValueError(f"hot taxel {i!r} is not a taxel index")
                    hot[int(i)] = True
                level = e.get("hot_level")
                entries.append(PartFloor(part=str(e["part"]), floor=floor, hot=tuple(hot),
                                         idle_frames=int(e["idle_frames"]),
                                         hot_level=None if level is None else float(level)))
            q, h = d["quantile"], d["hot_fraction"]
            return cls(parts=tuple(entries), quantile=None if q is None else float(q),
                       hot_fraction=None if h is None else float(h))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: bad taxel_floor ({type(exc).__name__}: {exc})") from None


@dataclass(frozen=True)
class SensationParams:
    """Sensation settings: filtering, normalisation and segmentation (one documented, versioned
    object; ``to_dict`` / ``from_dict`` / ``load``; stored in model files and session.json).

    Defaults suit the iCub ``*_comp`` ports.

    Attributes:
        onset: normalised activation above which a contact starts (0.05 = about 13 raw units
            above the dead band, a little below skinGui's display threshold of 15).
        offset: normalised activation at or below which a contact ends (hysteresis, < onset).
        deadband: raw units subtracted from every taxel before normalising (noise floor and
            residual drift of the compensated stream).
        min_frames: contacts shorter than this many frames are dropped. None (default): the frames
            of ``MIN_CONTACT_S`` (60 ms) at the rate: 3 at 50 Hz, 6 at 100 Hz, 60 at 1 kHz, 1 at 20 Hz.
        max_frames: contacts are cut (``truncated=True``) at this many frames. None (default): the
            frames of ``MAX_CONTACT_S`` (10 s) at the rate: 500 at 50 Hz, 10,000 at 1 kHz. (A frame
            count fixed for the iCub's 50 Hz would cut every touch at 0.5 s on a 1 kHz array.)
            ``resolve_rate`` fills both in once the rate is known.
        rate_hz: frame rate used for ``duration = t_end - t_start + 1/rate_hz``. None (default):
            taken from the data, never assumed: ``segment`` uses the timestamps
            (``estimate_rate``), ``Sensation`` the rate its caller gives (the source's), and only
            for iCub parts with none given the ports' nominal ``SKIN_RATE_HZ``.
        full_scale: full scale of a ``*_comp`` value; frames outside ``[0, full_scale]`` are rejected.
        spike_filter: ``"none"`` or ``"median"``: each taxel replaced by the median of itself and
            its layout neighbours (``perception.layout``) before anything else, so an isolated
            single-taxel spike (up to full scale) never starts or prolongs a contact. It also
            removes touches of a single taxel: leave it off on arrays with a coarse layout.
        baseline_tau_s: 0 (off) or the time constant (s) of a slow per-taxel baseline tracker:
            ``b += (1 - exp(-dt / tau)) * (v - b)`` on taxels not above ``b + deadband + onset``
            (a touch does not raise its own baseline), output ``max(0, v - b)``; for arrays whose
            resting level drifts (not compensated like ``*_comp``). The baseline starts at the
            first frame.
    """

    onset: float = 0.05
    offset: float = 0.025
    deadband: float = 2.0
    min_frames: int | None = None
    max_frames: int | None = None
    rate_hz: float | None = None
    full_scale: float = COMP_FULL_SCALE
    spike_filter: str = "none"
    baseline_tau_s: float = 0.0
    min_taxels: int = 1
    floor_quantile: float | None = None
    hot_fraction: float | None = None
    taxel_floor: "TaxelFloor | None" = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.offset < self.onset < 1.0):
            raise ConfigError(f"sensation thresholds need 0 <= offset < onset < 1, got offset={self.offset}, onset={self.onset}")
        if not (0.0 <= self.deadband < self.full_scale):
            raise ConfigError(f"sensation deadband must be in [0, {self.full_scale}), got {self.deadband}")
        for name in ("min_frames", "max_frames"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
                raise ConfigError(f"sensation {name} must be a whole number >= 1 (or null: from seconds), got {v!r}")
        if self.min_frames is not None and self.max_frames is not None and self.min_frames > self.max_frames:
            raise ConfigError(f"sensation needs 1 <= min_frames <= max_frames, got {self.min_frames}, {self.max_frames}")
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"sensation rate_hz must be > 0, got {self.rate_hz}")
        if self.spike_filter not in SPIKE_FILTERS:
            raise ConfigError(f"sensation spike_filter must be one of {', '.join(SPIKE_FILTERS)}, got {self.spike_filter!r}")
        if not (math.isfinite(self.baseline_tau_s) and self.baseline_tau_s >= 0):
            raise ConfigError(f"sensation baseline_tau_s must be >= 0 (0 = off), got {self.baseline_tau_s}")
        if isinstance(self.min_taxels, bool) or not isinstance(self.min_taxels, (int, np.integer)) or self.min_taxels < 1:
            raise ConfigError(f"sensation min_taxels must be a whole number >= 1 (1 = no spatial gate), got {self.min_taxels!r}")
        q, h = self.floor_quantile, self.hot_fraction
        if q is not None and not (isinstance(q, (int, float)) and not isinstance(q, bool) and 0.0 <= q <= 1.0):
            raise ConfigError(f"sensation floor_quantile must be in [0, 1] (or null: no taxel floor), got {q!r}")
        if h is not None and not (isinstance(h, (int, float)) and not isinstance(h, bool) and 0.0 <= h < 1.0):
            raise ConfigError(f"sensation hot_fraction must be in [0, 1) (or null: no hot-taxel mask), got {h!r}")
        f = self.taxel_floor
        if f is not None:
            if not isinstance(f, TaxelFloor):
                raise ConfigError(f"sensation taxel_floor must be a TaxelFloor (fit_taxel_floor), got {type(f).__name__}")
            if (f.quantile, f.hot_fraction) != (q, h):
                raise ConfigError(f"sensation taxel_floor was learnt with floor_quantile {f.quantile}, hot_fraction "
                                  f"{f.hot_fraction}, not the settings' {q}, {h}: learn it again (fit_taxel_floor)")

    @property
    def scale(self) -> float:
        """Raw units per normalised unit."""
        return self.full_scale - self.deadband

    @property
    def onset_raw(self) -> float:
        """Onset threshold in raw (dead-band removed) units."""
        return self.onset * self.scale

    @property
    def offset_raw(self) -> float:
        return self.offset * self.scale

    @property
    def filtered(self) -> bool:
        """True when a filter transforms the frames (taxel floor, baseline tracker, spike filter,
        spatial gate: ``FramePrefilter``)."""
        return (self.spike_filter != "none" or self.baseline_tau_s > 0 or self.min_taxels > 1
                or self.floor_quantile is not None or self.hot_fraction is not None)

    @property
    def needs_floor(self) -> bool:
        """True when the settings ask for a taxel floor / hot mask (``fit_taxel_floor`` learns it)."""
        return self.floor_quantile is not None or self.hot_fraction is not None

    def updated(self, **changes) -> "SensationParams":
        """These settings with ``changes`` (field values, e.g. from command-line flags); a learnt
        ``taxel_floor`` is dropped when ``floor_quantile`` or ``hot_fraction`` change (it must be
        learnt again, ``fit_taxel_floor``). ``ConfigError`` (one line) for a bad value."""
        if any(k in changes and changes[k] != getattr(self, k) for k in ("floor_quantile", "hot_fraction")):
            changes = {"taxel_floor": None, **changes}
        try:
            return replace(self, **changes)
        except TypeError as exc:
            raise ConfigError(f"bad sensation setting: {exc}") from None

    def with_frame_limits(self, rate_hz: float | None = None) -> "SensationParams":
        """These settings with ``min_frames`` / ``max_frames`` counted from ``MIN_CONTACT_S`` /
        ``MAX_CONTACT_S`` at ``rate_hz`` (the stream's; default the settings' own ``rate_hz``)
        where they are None."""
        if self.min_frames is not None and self.max_frames is not None:
            return self
        rate = rate_hz or self.rate_hz
        if rate is None:
            raise ConfigError("contact length limits in frames need the frame rate")
        lo = self.min_frames if self.min_frames is not None else max(1, int(round(MIN_CONTACT_S * rate)))
        hi = self.max_frames if self.max_frames is not None else max(lo, int(round(MAX_CONTACT_S * rate)))
        return replace(self, min_frames=lo, max_frames=max(hi, lo))

    def with_rate(self, rate_hz: float | None) -> "SensationParams":
        """These settings with ``rate_hz`` filled in (unchanged when already set or ``rate_hz`` None)."""
        if self.rate_hz is not None or rate_hz is None:
            return self
        return replace(self, rate_hz=float(rate_hz))

    def to_dict(self) -> dict:
        """The settings as a versioned JSON-able dict (``from_dict`` reads it back; the learnt
        ``taxel_floor`` included, so a model file or session.json reproduces the segmentation)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["taxel_floor"] = None if self.taxel_floor is None else self.taxel_floor.to_dict()
        return {"format": SENSATION_FORMAT, "version": SENSATION_VERSION, **d}

    @classmethod
    def from_dict(cls, data, source: str = "sensation settings") -> "SensationParams":
        """Settings from ``to_dict`` output of version 2 or 1 (or a plain dict of fields, e.g. an
        older session.json's).

        Raises ``ConfigError`` (one line) for an unknown key, a wrong version or a bad value.
        """
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: sensation settings must be a JSON object")
        data = dict(data)
        fmt, version = data.pop("format", SENSATION_FORMAT), data.pop("version", None)
        if fmt != SENSATION_FORMAT:
            raise ConfigError(f"{source}: not sensation settings (format {fmt!r}, expected {SENSATION_FORMAT!r})")
        if version is not None and version not in SENSATION_READS:
            raise ConfigError(f"{source}: sensation settings version {version!r} is not supported (this software "
                              f"reads {', '.join(map(str, SENSATION_READS))})")
        names = set(_V1_FIELDS) if version == 1 else {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"{source}: unknown sensation setting(s) {', '.join(unknown)}"
                              f"{' for version 1' if version == 1 else ''}; known: {', '.join(sorted(names))}")
        ints, optional = ("min_frames", "max_frames", "min_taxels"), ("min_frames", "max_frames", "rate_hz",
                                                                      "floor_quantile", "hot_fraction")
        try:
            kw = {}
            for k, v in data.items():
                if k == "spike_filter":
                    kw[k] = v
                elif k == "taxel_floor":
                    kw[k] = None if v is None else TaxelFloor.from_dict(v, source)
                elif v is None and k in optional:
                    kw[k] = None
                elif isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"{k} must be a number, got {v!r}")
                elif k in ints:
                    if float(v) != int(v):
                        raise ValueError(f"{k} must be a whole number, got {v!r}")
                    kw[k] = int(v)
                else:
                    kw[k] = float(v)
            return cls(**kw)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: bad sensation setting ({exc})") from None

    @classmethod
    def load(cls, path) -> "SensationParams":
        """Settings from a JSON file (``to_dict`` format); one-line ``ConfigError`` otherwise."""
        from pathlib import Path

        from .jsonfile import read_json_file

        p = Path(path)
        data = read_json_file(p, "sensation settings file", ConfigError)
        if isinstance(data, dict) and "sensation" in data and "format" in data and data.get("format") != SENSATION_FORMAT:
            data = data["sensation"]  # a model file: its settings
        return cls.from_dict(data, source=str(p))

    def describe(self) -> str:
        """One line for terminals and reports."""
        rate = "from the data" if self.rate_hz is None else f"{self.rate_hz:g} Hz"
        extra = []
        if self.spike_filter != "none":
            extra.append(f"spike filter {self.spike_filter}")
        if self.baseline_tau_s > 0:
            extra.append(f"baseline tracker tau {self.baseline_tau_s:g} s")
        if self.needs_floor:
            what = []
            if self.floor_quantile is not None:
                what.append(f"floor at idle quantile {self.floor_quantile:g}")
            if self.hot_fraction is not None:
                what.append(f"hot taxels above {self.hot_fraction:g} of idle frames masked")
            learnt = self.taxel_floor.describe() if self.taxel_floor is not None else "not learnt yet"
            extra.append(f"taxel floor ({', '.join(what)}; {learnt})")
        if self.min_taxels > 1:
            extra.append(f"spatial gate {self.min_taxels} neighbouring taxels")
        lo = f"{self.min_frames}" if self.min_frames is not None else f"{MIN_CONTACT_S * 1e3:g} ms"
        hi = f"{self.max_frames}" if self.max_frames is not None else f"{MAX_CONTACT_S:g} s"
        limits = f"min {lo} / max {hi}" + (" frames" if self.min_frames is not None and self.max_frames is not None else "")
        if self.rate_hz is not None and (self.min_frames is None or self.max_frames is None):
            r = self.with_frame_limits()
            limits += f" ({r.min_frames} / {r.max_frames} frames)"
        return (f"dead band {self.deadband:g}, onset {self.onset:g}, offset {self.offset:g}, {limits}, rate {rate}"
                + "".join(f", {e}" for e in extra))


#: The fields of a version-1 settings file (version 2 added the gate and the taxel floor).
_V1_FIELDS = ("onset", "offset", "deadband", "min_frames", "max_frames", "rate_hz", "full_scale", "spike_filter",
              "baseline_tau_s")


def fit_taxel_floor(params: SensationParams, idle: dict) -> SensationParams:
    """``params`` with ``taxel_floor`` learnt from frames known to be untouched.

    Args:
        params: the settings; their ``floor_quantile`` and ``hot_fraction`` say what to learn
            (both None: ``params`` with no floor is returned).
        idle: part -> ``(T, n)`` raw frames of that part's port (every value, 0..full_scale),
            T >= 1 (cross-validation: the training groups' idle frames only).

    Per pressure taxel ``i`` (thermal pads and absent slots: floor 0, never hot):

    - floor ``f_i`` = the ``floor_quantile`` quantile of its idle values (``numpy.quantile``,
      linear), raw units; 0 when ``floor_quantile`` is None;
    - hot when, on more than ``hot_fraction`` of the idle frames, its floored value
      ``max(0, v - f_i)`` is above the onset level ``deadband + onset_raw`` (the raw level at
      which a contact opens; the level does not depend on the floor, so a taxel whose resting
      level the floor removes is not hot, one that keeps firing through it is), or *stuck*: the
      same value on every idle frame (T >= 2) above the part's resting level (the median of all
      its pressure taxels' idle values): it says nothing about touch. Masked taxels read 0
      (``FramePrefilter``).

    Raises ``BadInputError`` for frames of the wrong shape or range, ``ConfigError`` when every
    pressure taxel of a part comes out hot (raise ``hot_fraction``).
    """
    if not params.needs_floor:
        return replace(params, taxel_floor=None)
    q, hf = params.floor_quantile, params.hot_fraction
    entries = []
    for part, frames in idle.items():
        layout = taxel_layout(part)
        v = np.asarray(frames)
        if v.ndim != 2 or v.shape[1] != layout.size or len(v) < 1:
            raise BadInputError(f"idle frames of {part} have shape {v.shape}, expected (T >= 1, {layout.size})")
        _check_values(v, f"the idle frames of {part}", params)
        idx = np.flatnonzero(layout.taxel)
        x = v[:, idx].astype(np.float64)
        floor = np.zeros(layout.size)
        hot = np.zeros(layout.size, bool)
        level = None
        if q is not None:
            floor[idx] = np.quantile(x, q, axis=0)
        if hf is not None:
            level = params.deadband + params.onset_raw
            busy = np.mean(np.maximum(x - floor[idx], 0.0) > level, axis=0) > hf
            stuck = (len(x) >= 2) & (x.max(axis=0) == x.min(axis=0)) & (x[0] > float(np.median(x)))
            hot[idx] = busy | stuck
            if len(idx) and hot[idx].all():
                raise ConfigError(f"every pressure taxel of {part} is hot on its {len(x)} idle frames (above {level:g} raw "
                                  f"on more than {hf:g} of them): raise --hot-fraction, or check that those frames are idle")
        entries.append(PartFloor(part=part, floor=tuple(float(f) for f in floor), hot=tuple(bool(h) for h in hot),
                                 idle_frames=int(len(x)), hot_level=level))
    return replace(params, taxel_floor=TaxelFloor(parts=tuple(entries), quantile=q, hot_fraction=hf))


def resolve_rate(params: SensationParams, parts, rate_hz: float | None) -> SensationParams:
    """``params`` with its rate filled in for live use: its own, else ``rate_hz`` (the source's),
    else the iCub ports' nominal ``SKIN_RATE_HZ`` when every part is an iCub part; and the contact
    length limits left to seconds counted in frames of the stream (``rate_hz`` when given: a model
    trained at 100 Hz run on a 20 Hz stream drops contacts under 60 ms, not under 6 frames)."""
    params = params.with_rate(rate_hz)
    if params.rate_hz is None:
        if all(p in SKIN_PART_SIZES for p in parts):
            return replace(params, rate_hz=SKIN_RATE_HZ).with_frame_limits()
        raise ConfigError(f"the frame rate of {', '.join(parts)} is unknown: give it (sensation rate_hz) "
                          "or let the source report it")
    return params.with_frame_limits(rate_hz)


class FramePrefilter:
    """The per-frame filters of ``SensationParams`` for one part, in this order: the taxel floor
    and hot mask (``v' = max(0, v - floor_i)``, masked taxels 0), the ``baseline_tau_s`` tracker,
    the ``spike_filter``, then the spatial gate (``min_taxels``). Applied frame by frame by
    ``Sensation`` (``apply``) and over blocks of frames by ``segment`` when no filter has state
    (``apply_block``: the same operations on each row, so live and batch stay identical).

    Spatial gate (``min_taxels = K > 1``): a taxel is *lit* when its filtered value is above the
    active level ``deadband + offset_raw`` (the level at which it counts in a contact's
    features); it is *gated-active* when it is lit and belongs to a connected group of at least K
    lit taxels on the layout's neighbour graph (``perception.layout``, ``neighbour_distance``).
    Every other taxel reads 0, so the part's activation (the max over its taxels) is the max over
    the gated-active ones, and an isolated spike can neither open nor hold a contact.

    Args:
        part: the part (its layout gives the neighbours of the median and of the gate).
        params: the settings.

    ``apply(values (n,), t)`` returns the filtered frame, float32 (n,), in ``0..full_scale``.
    """

    def __init__(self, part: str, params: SensationParams) -> None:
        layout = taxel_layout(part)
        self.params = params
        self.idx = idx = np.flatnonzero(layout.taxel)
        n = layout.size
        self.n = n
        self.baseline: np.ndarray | None = None
        self.last_t: float | None = None
        #: no filter with state across frames: blocks of frames may be filtered at once
        self.stateless = params.baseline_tau_s == 0
        self.floor = None
        if params.taxel_floor is not None:
            self.floor = params.taxel_floor.effective_floor(part, n)[idx]
        elif params.needs_floor:
            raise ConfigError("sensation floor_quantile / hot_fraction are set but no taxel floor was learnt: it comes "
                              "from idle frames (train --from with --floor-quantile/--hot-fraction, or fit_taxel_floor)")
        # the layout's neighbour pairs as indices into the pressure taxels
        local = np.full(n, -1, np.int64)
        local[idx] = np.arange(len(idx))
        pairs = local[np.asarray(layout.neighbours, np.int64).reshape(-1, 2)]
        pairs = pairs[(pairs >= 0).all(axis=1)]
        self.neighbours = None
        if params.spike_filter == "median":
            nb: list[list[int]] = [[k] for k in range(len(idx))]
            for a, b in pairs.tolist():
                nb[a].append(b)
                nb[b].append(a)
            width = max(len(x) for x in nb)
            # padded with -1 (a NaN column), so the median (nanmedian_last) sees each taxel's own neighbourhood
            self.neighbours = np.array([x + [-1] * (width - len(x)) for x in nb], dtype=np.int64)
        self.min_taxels = int(params.min_taxels)
        self.edges = pairs  # (E, 2) neighbour pairs of pressure taxels (the gate's graph)
        self.lit_level = _active_level(params, np.float32)

    def apply(self, values: np.ndarray, t: float) -> np.ndarray:
        return self._spatial(self._track(np.asarray(values, dtype=np.float64)[self.idx], t)[None, :])[0]

    def _track(self, x: np.ndarray, t: float) -> np.ndarray:
        """The per-taxel filters of one frame's pressure-taxel values ``x`` (m,) float64: the floor,
        then the baseline tracker (the one filter with state)."""
        p = self.params
        if self.floor is not None:
            x = np.maximum(x - self.floor, 0.0)
        if p.baseline_tau_s > 0:
            if self.baseline is None:
                self.baseline = x.copy()
            else:
                dt = max(0.0, float(t) - float(self.last_t))
                alpha = 1.0 - math.exp(-dt / p.baseline_tau_s)
                quiet = x <= self.baseline + (p.deadband + p.onset_raw)
                self.baseline = np.where(quiet, self.baseline + alpha * (x - self.baseline), self.baseline)
            self.last_t = float(t)
            x = np.maximum(x - self.baseline, 0.0)
        return x

    def apply_block(self, values: np.ndarray, t: np.ndarray | None = None, chunk: int = 4096) -> np.ndarray:
        """``(F, n)`` frames filtered at once, float32, row for row what ``apply`` gives, in chunks of
        ``chunk`` frames. With the baseline tracker (state across frames) the frames' times ``t``
        (F,) are needed: the tracker steps frame by frame, the spatial filters (median, gate) run on
        the chunk at once."""
        if not self.stateless and t is None:
            raise ValueError("apply_block with the baseline tracker needs the frames' times")
        out = np.empty(values.shape, np.float32)
        for i in range(0, len(values), chunk):
            x = np.asarray(values[i:i + chunk], dtype=np.float64)[:, self.idx]
            if not self.stateless:
                x = np.stack([self._track(row, ti) for row, ti in zip(x, t[i:i + chunk])]) if len(x) else x
            elif self.floor is not None:
                x = np.maximum(x - self.floor, 0.0)
            out[i:i + chunk] = self._spatial(x)
        return out

    def _spatial(self, x: np.ndarray) -> np.ndarray:
        """Spike filter, range and gate of ``x`` (F, m) float64 pressure-taxel values -> (F, n) float32."""
        if self.neighbours is not None:
            padded = np.concatenate([x, np.full((len(x), 1), np.nan)], axis=1)
            x = nanmedian_last(padded[:, self.neighbours])
        out = np.zeros((len(x), self.n), np.float64)
        out[:, self.idx] = x
        out = np.clip(out, 0.0, self.params.full_scale).astype(np.float32)
        if self.min_taxels > 1:
            xs = out[:, self.idx]
            xs[~self.gate(xs > self.lit_level)] = 0.0
            out[:, self.idx] = xs
        return out

    def gate(self, lit: np.ndarray) -> np.ndarray:
        """``(F, m)`` bool lit pressure taxels -> gated-active ones: lit and in a connected group
        of >= ``min_taxels`` lit neighbours (each frame its own graph; the groups of all frames
        are labelled at once, ``_components``)."""
        f, m = lit.shape
        ei, ej = self.edges[:, 0], self.edges[:, 1]
        fr, e = np.nonzero(lit[:, ei] & lit[:, ej])  # edges with both ends lit, per frame
        out = np.zeros(f * m, bool)
        src, dst = fr * m + ei[e], fr * m + ej[e]
        if self.min_taxels == 2:  # a lit neighbour is enough
            out[src] = out[dst] = True
        elif len(src):
            nodes, inv = np.unique(np.concatenate([src, dst]), return_inverse=True)
            labels = _components(len(nodes), inv[:len(src)], inv[len(src):])
            out[nodes[np.bincount(labels)[labels] >= self.min_taxels]] = True
        return out.reshape(f, m)


def nanmedian_last(a: np.ndarray) -> np.ndarray:
    """``np.nanmedian(a, axis=-1)`` bit for bit, for rows with at least one number (each taxel's
    neighbourhood holds the taxel itself): sort (NaN last), then the mean of the two middle numbers,
    ``(lo + hi) / 2`` as numpy's median takes it. About 5x faster than ``np.nanmedian``, whose small
    rows go through masked arrays (the spatial median was 95 % of a calibration's segmentation)."""
    s = np.sort(a, axis=-1)
    n = a.shape[-1] - np.count_nonzero(np.isnan(a), axis=-1)
    lo = np.take_along_axis(s, ((n - 1) // 2)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(s, (n // 2)[..., None], axis=-1)[..., 0]
    return (lo + hi) / 2


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Connected-component labels (the smallest node of each) of the undirected graph on ``n``
    nodes with edges ``src[k] - dst[k]``: minimum-label propagation with pointer jumping, in numpy
    (scipy's ``connected_components`` costs ~0.3 ms of checks per call, too much per frame)."""
    labels = np.arange(n)
    while True:
        low = np.minimum(labels[src], labels[dst])
        new = labels.copy()
        np.minimum.at(new, src, low)
        np.minimum.at(new, dst, low)
        new = new[new]
        if np.array_equal(new, labels):
            return labels
        labels = new


def skin_value_problem(values: np.ndarray, full_scale: float = COMP_FULL_SCALE) -> str:
    """The one value check of skin data (a frame or a block of frames), shared by sensation and the
    recorder: "" when every value is finite and within ``0..full_scale``, else why not
    (e.g. ``"2 NaN/inf value(s), 1 value(s) outside 0..255 (min -3, max 300)"``)."""
    if values.size == 0:
        return ""
    lo, hi = values.min(), values.max()
    if lo >= 0.0 and hi <= full_scale:  # also False for NaN
        return ""
    finite = np.isfinite(values)
    problems = []
    nonfinite = int(values.size - np.count_nonzero(finite))
    if nonfinite:
        problems.append(f"{nonfinite} NaN/inf value(s)")
    ok = values[finite]
    out = int(np.count_nonzero((ok < 0) | (ok > full_scale)))
    if out:
        problems.append(f"{out} value(s) outside 0..{full_scale:g} (min {ok.min():g}, max {ok.max():g})")
    return ", ".join(problems)


def _check_values(values: np.ndarray, what: str, params: SensationParams) -> None:
    problem = skin_value_problem(values, params.full_scale)
    if problem:
        raise BadInputError(f"{what} has {problem}")


def _check_frame(values: np.ndarray, n: int, part: str, params: SensationParams) -> None:
    if values.ndim != 1 or values.shape[0] != n:
        raise BadInputError(f"skin frame for {part} has shape {values.shape}, expected ({n},)")
    _check_values(values, f"skin frame for {part}", params)


_max, _min = np.maximum.reduce, np.minimum.reduce
_UINT_VIEW = {np.dtype(np.float32): np.dtype(np.uint32), np.dtype(np.float64): np.dtype(np.uint64)}
_U32 = np.dtype(np.uint32)


def _floor_bits(limit: float, ftype, utype):
    """Bit pattern of the largest ``ftype`` value <= ``limit`` (limit >= 0)."""
    v = ftype(limit)
    if float(v) > limit:
        v = np.nextafter(v, ftype(0))
    return int(np.array(v, dtype=ftype).view(utype)[()])


class _Accumulator:
    """One open contact: per-frame time, seq and activation, the pressure-taxel values still to
    reduce (at most ``BLOCK``), and the per-frame quantities (``features.FRAME_COLUMNS``) of the
    frames reduced so far, in arrays of ``max_frames`` rows (reused from one contact to the next)."""

    #: frames reduced together (a vectorised block costs about what 2-3 single frames would)
    BLOCK = 25

    __slots__ = ("count", "done", "pending", "t", "seq", "a", "q")

    def __init__(self, capacity: int) -> None:
        self.count = 0  # frames in the contact
        self.done = 0  # frames reduced
        self.pending: list[np.ndarray] = []
        self.t = np.zeros(capacity, np.float64)
        self.seq = np.zeros(capacity, np.int64)
        self.a = np.zeros(capacity, np.float64)
        self.q = np.zeros((capacity, len(FRAME_COLUMNS)), np.float64)

    def __len__(self) -> int:
        return self.count

    def reduce(self, pos: np.ndarray, params: "SensationParams") -> None:
        """Per-frame quantities of the pending frames (``_frame_quantities``, as ``segment``)."""
        if not self.pending:
            return
        i, k = self.done, self.done + len(self.pending)
        self.q[i:k] = _frame_quantities(np.stack(self.pending), pos, params)
        self.done = k
        self.pending.clear()


def _frame_quantities(values: np.ndarray, pos: np.ndarray, params: SensationParams) -> np.ndarray:
    """Per-frame contact quantities of ``values`` (F, m) raw taxel values: ``features.frame_quantities``
    (shape ``(F, len(FRAME_COLUMNS))``, raw dead-band-removed units) of the active taxels.

    A taxel is active when its raw value is above ``deadband + offset`` (compared in the values'
    own dtype, as ``Sensation.update`` does). Each sum runs along a frame's own row in sequence, so
    a frame's results do not depend on the other frames it is stacked with (``Sensation`` reduces
    blocks of an open contact).
    """
    active = values > _active_level(params, values.dtype)
    w = np.where(active, values.astype(np.float64) - params.deadband, 0.0)
    return frame_quantities(w, active, pos)


def _active_level(params: SensationParams, dtype) -> np.generic:
    return np.dtype(dtype).type(params.deadband + params.offset_raw)


def _make_contact(part: str, index: int, t: np.ndarray, seq: np.ndarray, a: np.ndarray, q: np.ndarray,
                  truncated: bool, params: SensationParams, pitch: float) -> Contact:
    """The contact of frames with times ``t``, seqs ``seq``, activations ``a`` (raw) and per-frame
    quantities ``q`` (``_frame_quantities``); its features: ``features.contact_features``."""
    feats = contact_features(t, a, q, rate_hz=params.rate_hz, scale=params.scale, pitch=pitch,
                             floor=params.offset_raw, band=params.onset_raw - params.offset_raw)
    return Contact(part=part, index=index, t_start=float(t[0]), t_end=float(t[-1]), seq_start=int(seq[0]),
                   seq_end=int(seq[-1]), truncated=truncated, **feats)


class _PartState:
    __slots__ = ("part", "n", "shape", "idx", "pos", "pitch", "last_t", "acc", "buffer", "waiting_release",
                 "prefilter")

    def __init__(self, part: str, params: SensationParams) -> None:
        layout = taxel_layout(part)
        self.part = part
        self.n = layout.size
        self.shape = (layout.size,)
        self.idx = np.flatnonzero(layout.taxel)
        self.pos = layout.positions[self.idx].astype(np.float64)
        self.pitch = layout.pitch
        self.last_t = -np.inf
        self.acc: _Accumulator | None = None  # the open contact (``buffer``), None between contacts
        self.buffer: _Accumulator | None = None
        self.waiting_release = False
        self.prefilter = FramePrefilter(part, params) if params.filtered else None


class Sensation:
    """Incremental sensation over one or more skin parts.

    Args:
        parts: skin part names (keys of ``constants.SKIN_PART_SIZES``, or arrays registered with
            ``perception.layout.register_layout``).
        params: normalisation and segmentation parameters.
        rate_hz: the source's frame rate, used when ``params.rate_hz`` is None (``resolve_rate``);
            ``self.params`` holds the settings actually used.

    ``update(frame)`` takes one ``SkinFrame`` and returns the contacts that ended with it (usually
    none, at most one per part). A bad frame (unknown part, wrong length, NaN/inf, value out of
    range, time not after the part's previous frame) raises ``BadInputError`` and leaves the state
    unchanged, so the caller can record a ``BadFrame`` and go on. ``Contact.index`` numbers the
    contacts over all parts in the order they are emitted.
    """

    def __init__(self, parts, params: SensationParams = SensationParams(), rate_hz: float | None = None) -> None:
        parts = (parts,) if isinstance(parts, str) else tuple(parts)
        if not parts:
            raise ConfigError("sensation needs at least one skin part")
        for part in parts:
            if part not in SKIN_PART_SIZES and not is_registered(part):
                raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
        self.parts = parts
        self.params = params = resolve_rate(params, parts, rate_hz)
        self._state = {p: _PartState(p, params) for p in parts}
        self._next_index = 0
        # hot-path constants (properties cost a call per frame)
        self._full_scale = float(params.full_scale)
        self._fast_level = float(params.deadband + params.onset_raw)
        # the same limits as bit patterns, rounded down to the float type so that the integer
        # comparison equals the float comparison exactly
        self._limit_bits, self._fast_bits = {}, {}
        for ftype, utype in ((np.float32, np.uint32), (np.float64, np.uint64)):
            self._limit_bits[np.dtype(utype)] = _floor_bits(self._full_scale, ftype, utype)
            self._fast_bits[np.dtype(utype)] = _floor_bits(self._fast_level, ftype, utype)

    @property
    def contacts_emitted(self) -> int:
        return self._next_index

    def in_contact(self, part: str) -> bool:
        """True while a contact is open on ``part``."""
        return self._state[part].acc is not None

    def update(self, frame: SkinFrame) -> list[Contact]:
        """Process one frame; returns the contacts that ended with it."""
        st = self._state.get(frame.part)
        if st is None:
            raise BadInputError(f"skin frame for part {frame.part!r}, which this sensation does not handle ({', '.join(self.parts)})")
        values = frame.values
        if not isinstance(values, np.ndarray):
            values = np.asarray(values, dtype=np.float32)
        params = self.params
        t = frame.t
        if not t > st.last_t:  # also rejects NaN
            raise BadInputError(f"skin frame for {frame.part} at t={t} is not after the previous frame (t={st.last_t})")
        if values.shape != st.shape:
            raise BadInputError(f"skin frame for {frame.part} has shape {values.shape}, expected ({st.n},)")
        bits = _UINT_VIEW.get(values.dtype)
        if bits is not None and values.flags.c_contiguous:
            # One pass instead of min + max: as unsigned integers, non-negative IEEE floats keep
            # their order, while negatives (sign bit), NaN and inf sort above 255.0's pattern.
            hi_bits = int(_max(values.view(bits)))  # Python ints compare faster than numpy scalars
            if hi_bits > self._limit_bits[bits]:
                _check_frame(values, st.n, frame.part, params)  # raises (or passes a -0.0)
            quiet = hi_bits <= self._fast_bits[bits]
        else:
            hi = float(_max(values))
            if not (hi <= self._full_scale and _min(values) >= 0.0):  # also catches NaN
                _check_frame(values, st.n, frame.part, params)
            quiet = hi <= self._fast_level
        acc = st.acc
        if st.prefilter is not None:
            # the filters never raise a value, so a quiet float32 frame stays quiet: stateless ones
            # are skipped on it between contacts (the fast path stays fast with a gate or a floor)
            if quiet and acc is None and not st.waiting_release and st.prefilter.stateless and bits == _U32:
                st.last_t = t
                return []
            values = st.prefilter.apply(values, t)
            quiet = float(_max(values)) <= self._fast_level
        # fast path (most frames): nothing above the onset anywhere on the port, no open contact
        if quiet and acc is None and not st.waiting_release:
            st.last_t = t
            return []
        xv = values.take(st.idx)
        a = float(xv.max()) - params.deadband
        st.last_t = t
        if st.waiting_release:
            if a <= params.offset_raw:
                st.waiting_release = False  # released; the next onset starts a new contact
            return []
        if acc is None:
            if a <= params.onset_raw:
                return []
            if st.buffer is None:
                st.buffer = _Accumulator(params.max_frames)
            acc = st.acc = st.buffer
            acc.count = acc.done = 0
            acc.pending.clear()
        elif a <= params.offset_raw:
            return self._close(st, truncated=False)
        i = acc.count
        acc.t[i] = float(t)
        acc.seq[i] = int(frame.seq)
        acc.a[i] = a
        acc.pending.append(xv)  # a copy (take), safe if the source reuses its buffer
        acc.count = i + 1
        if len(acc.pending) >= _Accumulator.BLOCK:
            acc.reduce(st.pos, params)
        if acc.count >= params.max_frames:
            out = self._close(st, truncated=True)
            st.waiting_release = True
            return out
        return []

    def flush(self) -> list[Contact]:
        """End of stream: emit every open contact long enough (``truncated=True``), reset."""
        out: list[Contact] = []
        for part in self.parts:
            st = self._state[part]
            if st.acc is not None:
                out += self._close(st, truncated=True)
            st.waiting_release = False
        return out

    def _close(self, st: _PartState, truncated: bool) -> list[Contact]:
        acc, st.acc = st.acc, None
        if acc is None or acc.count < self.params.min_frames:
            return []
        acc.reduce(st.pos, self.params)
        k = acc.count
        contact = _make_contact(st.part, self._next_index, acc.t[:k], acc.seq[:k], acc.a[:k], acc.q[:k],
                                truncated, self.params, st.pitch)
        self._next_index += 1
        return [contact]


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of the True runs of a 1-D bool array."""
    d = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def segment(values: np.ndarray, t: np.ndarray, part: str, params: SensationParams = SensationParams(),
            seq: np.ndarray | None = None, first_index: int = 0) -> list[Contact]:
    """Batch segmentation of a whole recording of one part (same contacts as ``Sensation``).

    Args:
        values: shape ``(T, n)``, ``*_comp`` values (0..255) of ``part``.
        t: shape ``(T,)``, strictly increasing source times, s.
        part: skin part name.
        params: sensation parameters.
        seq: shape ``(T,)`` frame sequence numbers (default ``0..T-1``).
        first_index: ``Contact.index`` of the first contact.

    Returns the contacts in time order; the end of the arrays acts as ``Sensation.flush()``.
    """
    layout = taxel_layout(part)
    values = np.asarray(values)
    t = np.asarray(t, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != layout.size:
        raise BadInputError(f"skin values for {part} have shape {values.shape}, expected (T, {layout.size})")
    if t.shape != (values.shape[0],):
        raise BadInputError(f"times have shape {t.shape}, expected ({values.shape[0]},)")
    seq = np.arange(len(t)) if seq is None else np.asarray(seq)
    if len(t) == 0:
        return []
    rate = estimate_rate(t) if len(t) > 1 else None  # the data's own rate: limits are counted in its frames
    params = resolve_rate(params.with_rate(rate), (part,), rate)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise BadInputError(f"times for {part} are not finite and strictly increasing")
    _check_values(values, f"the skin block of {part}", params)
    if params.filtered:  # as Sensation.update: row by row the same operations
        pre = FramePrefilter(part, params)
        values = pre.apply_block(values, t)
    idx = np.flatnonzero(layout.taxel)
    pos = layout.positions[idx].astype(np.float64)
    # activation from the raw dtype (float32 -> float64 is exact, so this equals update()'s test)
    taxel_values = values[:, idx]
    a = taxel_values.max(axis=1).astype(np.float64) - params.deadband
    starts, ends = _runs(a > params.offset_raw)
    above_onset = a > params.onset_raw
    contacts: list[Contact] = []
    index = first_index
    for s0, e in zip(starts, ends):
        # a contact starts at the first onset frame of a run of activity (no onset: noise)
        cand = np.flatnonzero(above_onset[s0:e])
        if len(cand) == 0:
            continue
        s = s0 + int(cand[0])
        truncated = False
        if e - s >= params.max_frames:
            e, truncated = s + params.max_frames, True
        elif e == len(a):
            truncated = True  # cut by the end of the data (flush)
        if e - s < params.min_frames:
            continue
        q = _frame_quantities(taxel_values[s:e], pos, params)
        contacts.append(_make_contact(part, index, t[s:e], seq[s:e], a[s:e], q, truncated, params, layout.pitch))
        index += 1
    return contacts
