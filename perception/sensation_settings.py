"""Sensation settings: one documented, versioned object (``SensationParams``) for filtering,
normalisation and segmentation, stored in settings files, model files and session.json.

Normalisation (per taxel, only pressure taxels: thermal pads and absent slots are ignored via
``perception.layout.taxel_layout(part).taxel``)::

    x_i = max(0, v_i - deadband) / (255 - deadband)          in 0..1

The ``*_comp`` stream is already baseline-compensated by the robot's skinManager; the dead band
absorbs its residual drift and the sensor noise floor (a few raw units), so each taxel maps its
own resting level to 0 and full scale to 1. Segmentation itself: ``perception.sensation``; the
per-frame filters of version 2: ``perception.frame_filters``; the learnt floor:
``perception.taxel_floor``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from .constants import COMP_FULL_SCALE, SKIN_PART_SIZES, SKIN_RATE_HZ
from .errors import BadInputError, ConfigError
from .jsonfile import check_file_header, read_json_file
from .taxel_floor import TaxelFloor


#: Format name and version of a sensation settings file / dict (``SensationParams.to_dict``).
SENSATION_FORMAT = "touch-emotion/sensation"
SENSATION_VERSION = 3
#: Settings versions this software reads (version 1: no spatial gate, no taxel floor; version 2:
#: no ``baseline_mode`` / ``release_frames``, i.e. ``"idle"`` / 1).
SENSATION_READS = (1, 2, 3)
#: Default contact length limits, s (``SensationParams.min_frames`` / ``max_frames`` None): a
#: contact shorter than 60 ms is a spike (3 frames at the iCub's 50 Hz), one is cut at 10 s.
MIN_CONTACT_S = 0.06
MAX_CONTACT_S = 10.0
#: Spatial filters: none, or the median of each taxel and its layout neighbours (removes
#: isolated single-taxel spikes of arrays that are not compensated like skinManager's ports).
SPIKE_FILTERS: tuple[str, ...] = ("none", "median")
#: What the baseline tracker follows: ``"idle"`` only taxels that are not pressed (a touch never
#: raises its own baseline: the resting level of an array that drifts), ``"highpass"`` every taxel,
#: pressed or not (a pressure held still fades with the time constant: a contact is a change of
#: pressure, for arrays people lean on or hold while they touch).
BASELINE_MODES: tuple[str, ...] = ("idle", "highpass")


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
        baseline_mode: ``"idle"`` (default, the tracker above) or ``"highpass"``: the tracker
            follows every taxel, ``b += (1 - exp(-dt / tau)) * (v - b)`` on every frame, so a
            pressure held still fades with ``tau`` (a first-order high-pass filter per taxel: a
            contact is a change of pressure). For arrays that people hold or lean on while they
            touch (the held pressure would otherwise keep one contact open across many touches).
            Ignored while ``baseline_tau_s`` is 0.
        release_frames: how many frames in a row at or below the offset end a contact (hysteresis
            in time; default 1, the first such frame). With R > 1 a dip of fewer than R frames
            inside a touch (a sensor that flickers between frames, a stroke passing between
            taxels) does not split it: the contact goes on through the dip and ends at its last
            frame above the offset, emitted R - 1 frames later than with R = 1.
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
    baseline_mode: str = "idle"
    release_frames: int = 1
    min_taxels: int = 1
    floor_quantile: float | None = None
    hot_fraction: float | None = None
    taxel_floor: "TaxelFloor | None" = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.offset < self.onset < 1.0):
            raise ConfigError(
                f"sensation thresholds need 0 <= offset < onset < 1, got offset={self.offset}, onset={self.onset}"
            )
        if not (0.0 <= self.deadband < self.full_scale):
            raise ConfigError(f"sensation deadband must be in [0, {self.full_scale}), got {self.deadband}")
        for name in ("min_frames", "max_frames"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
                raise ConfigError(f"sensation {name} must be a whole number >= 1 (or null: from seconds), got {v!r}")
        if self.min_frames is not None and self.max_frames is not None and self.min_frames > self.max_frames:
            raise ConfigError(
                f"sensation needs 1 <= min_frames <= max_frames, got {self.min_frames}, {self.max_frames}"
            )
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"sensation rate_hz must be > 0, got {self.rate_hz}")
        if self.spike_filter not in SPIKE_FILTERS:
            raise ConfigError(
                f"sensation spike_filter must be one of {', '.join(SPIKE_FILTERS)}, got {self.spike_filter!r}"
            )
        if not (math.isfinite(self.baseline_tau_s) and self.baseline_tau_s >= 0):
            raise ConfigError(f"sensation baseline_tau_s must be >= 0 (0 = off), got {self.baseline_tau_s}")
        if (
            isinstance(self.release_frames, bool)
            or not isinstance(self.release_frames, (int, np.integer))
            or self.release_frames < 1
        ):
            raise ConfigError(
                f"sensation release_frames must be a whole number >= 1 (1 = end at the first frame below "
                f"the offset), got {self.release_frames!r}"
            )
        if self.baseline_mode not in BASELINE_MODES:
            raise ConfigError(
                f"sensation baseline_mode must be one of {', '.join(BASELINE_MODES)}, got {self.baseline_mode!r}"
            )
        if (
            isinstance(self.min_taxels, bool)
            or not isinstance(self.min_taxels, (int, np.integer))
            or self.min_taxels < 1
        ):
            raise ConfigError(
                f"sensation min_taxels must be a whole number >= 1 (1 = no spatial gate), got {self.min_taxels!r}"
            )
        q, h = self.floor_quantile, self.hot_fraction
        if q is not None and not (isinstance(q, (int, float)) and not isinstance(q, bool) and 0.0 <= q <= 1.0):
            raise ConfigError(f"sensation floor_quantile must be in [0, 1] (or null: no taxel floor), got {q!r}")
        if h is not None and not (isinstance(h, (int, float)) and not isinstance(h, bool) and 0.0 <= h < 1.0):
            raise ConfigError(f"sensation hot_fraction must be in [0, 1) (or null: no hot-taxel mask), got {h!r}")
        f = self.taxel_floor
        if f is not None:
            if not isinstance(f, TaxelFloor):
                raise ConfigError(
                    f"sensation taxel_floor must be a TaxelFloor (fit_taxel_floor), got {type(f).__name__}"
                )
            if (f.quantile, f.hot_fraction) != (q, h):
                raise ConfigError(
                    f"sensation taxel_floor was learnt with floor_quantile {f.quantile}, hot_fraction "
                    f"{f.hot_fraction}, not the settings' {q}, {h}: learn it again (fit_taxel_floor)"
                )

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
        return (
            self.spike_filter != "none"
            or self.baseline_tau_s > 0
            or self.min_taxels > 1
            or self.floor_quantile is not None
            or self.hot_fraction is not None
        )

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

    def resolved(self) -> tuple[float, int, int]:
        """``(rate_hz, min_frames, max_frames)`` of settings made for a stream (``resolve_rate``).

        Raises:
            ConfigError: the rate or a frame limit is still open (settings not resolved).
        """
        if self.rate_hz is None or self.min_frames is None or self.max_frames is None:
            raise ConfigError("sensation settings without a frame rate and frame limits (see resolve_rate)")
        return float(self.rate_hz), int(self.min_frames), int(self.max_frames)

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
        # a plain dict of fields (no header) is read as the current version
        check_file_header(
            data,
            SENSATION_FORMAT,
            SENSATION_READS,
            "sensation settings",
            lambda msg: ConfigError(f"{source}: {msg}"),
            missing_ok=True,
        )
        data = dict(data)
        data.pop("format", None)
        version = data.pop("version", None)
        names = {f.name for f in fields(cls)}
        names = (
            set(_V1_FIELDS) if version == 1 else names - {"baseline_mode", "release_frames"} if version == 2 else names
        )
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(
                f"{source}: unknown sensation setting(s) {', '.join(unknown)}"
                f"{f' for version {version}' if version in (1, 2) else ''}; known: {', '.join(sorted(names))}"
            )
        ints, optional = (
            ("min_frames", "max_frames", "min_taxels", "release_frames"),
            ("min_frames", "max_frames", "rate_hz", "floor_quantile", "hot_fraction"),
        )
        try:
            kw = {}
            for k, v in data.items():
                if k in ("spike_filter", "baseline_mode"):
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
        p = Path(path)
        data = read_json_file(p, "sensation settings file", ConfigError)
        if (
            isinstance(data, dict)
            and "sensation" in data
            and "format" in data
            and data.get("format") != SENSATION_FORMAT
        ):
            data = data["sensation"]  # a model file: its settings
        return cls.from_dict(data, source=str(p))

    def describe(self) -> str:
        """One line for terminals and reports."""
        rate = "from the data" if self.rate_hz is None else f"{self.rate_hz:g} Hz"
        extra = []
        if self.spike_filter != "none":
            extra.append(f"spike filter {self.spike_filter}")
        if self.baseline_tau_s > 0:
            mode = ", high-pass: follows pressed taxels too" if self.baseline_mode == "highpass" else ""
            extra.append(f"baseline tracker tau {self.baseline_tau_s:g} s{mode}")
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
        if self.release_frames > 1:
            extra.append(f"released after {self.release_frames} frames below the offset")
        lo = f"{self.min_frames}" if self.min_frames is not None else f"{MIN_CONTACT_S * 1e3:g} ms"
        hi = f"{self.max_frames}" if self.max_frames is not None else f"{MAX_CONTACT_S:g} s"
        limits = f"min {lo} / max {hi}" + (
            " frames" if self.min_frames is not None and self.max_frames is not None else ""
        )
        if self.rate_hz is not None and (self.min_frames is None or self.max_frames is None):
            r = self.with_frame_limits()
            limits += f" ({r.min_frames} / {r.max_frames} frames)"
        return (
            f"dead band {self.deadband:g}, onset {self.onset:g}, offset {self.offset:g}, {limits}, rate {rate}"
            + "".join(f", {e}" for e in extra)
        )


#: The fields of a version-1 settings file (version 2 added the gate and the taxel floor, version 3
#: ``baseline_mode`` and ``release_frames``).
_V1_FIELDS = (
    "onset",
    "offset",
    "deadband",
    "min_frames",
    "max_frames",
    "rate_hz",
    "full_scale",
    "spike_filter",
    "baseline_tau_s",
)


def resolve_rate(params: SensationParams, parts, rate_hz: float | None) -> SensationParams:
    """``params`` with its rate filled in for live use: its own, else ``rate_hz`` (the source's),
    else the iCub ports' nominal ``SKIN_RATE_HZ`` when every part is an iCub part; and the contact
    length limits left to seconds counted in frames of the stream (``rate_hz`` when given: a model
    trained at 100 Hz run on a 20 Hz stream drops contacts under 60 ms, not under 6 frames)."""
    params = params.with_rate(rate_hz)
    if params.rate_hz is None:
        if all(p in SKIN_PART_SIZES for p in parts):
            return replace(params, rate_hz=SKIN_RATE_HZ).with_frame_limits()
        raise ConfigError(
            f"the frame rate of {', '.join(parts)} is unknown: give it (sensation rate_hz) or let the source report it"
        )
    return params.with_frame_limits(rate_hz)


def active_level(params: SensationParams, dtype) -> np.floating:
    """The raw level above which a taxel is active (counts in a contact's features and lights the
    spatial gate): ``deadband + offset_raw``, in ``dtype`` (compared in the values' own dtype)."""
    return np.dtype(dtype).type(params.deadband + params.offset_raw)
