"""Why segmentation goes wrong on a recording, measured, and what to change: the hints of
``import --check``, ``train --from`` and ``evaluate --from`` (``sessions.analysis.evaluation.segmentation_check``'s
``segmentation_check``, ``sessions.sources.formats.quality.check_recording``).

A hint names the measured cause (idle frames with isolated spikes, hot taxels, a resting level,
touches below the onset or shorter than the minimum) and only the remedies the settings do not use
yet; a value shown is the one in use (the frames a length limit in seconds comes to, never None).
Idle frames (outside every labelled touch) are metered in chunks (``IdleNoiseMeter``), so a long
recording is never held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A taxel above the onset level on more than this share of the idle frames is hot (or stuck).
HOT_SHARE = 0.05
#: Idle frames with a taxel above the onset level: below this share they are not worth a hint.
SPIKY_SHARE = 0.005
#: At most this many active-taxel counts of spiky idle frames are kept (a sample, for the quantiles).
_COUNT_SAMPLE = 100_000


@dataclass(frozen=True)
class IdleNoise:
    """What the idle frames of a recording show against the onset and offset levels.

    Attributes:
        frames: idle frames metered.
        spiky: idle frames with at least one taxel above the onset level.
        active_counts: shape ``(S,)`` int, taxels above the onset level in (a sample of) those frames.
        peak: the highest idle value above the resting level, raw.
        hot_taxels: taxels above the onset level on more than ``HOT_SHARE`` of the idle frames.
        resting_taxels: taxels whose mean idle value is above the offset level (a resting level).
        onset_level, offset_level: raw values of the onset and offset (dead band included).
        full_scale: the sensor's full scale, raw.
    """

    frames: int
    spiky: int
    active_counts: np.ndarray
    peak: float
    hot_taxels: int
    resting_taxels: int
    onset_level: float
    offset_level: float
    full_scale: float

    @property
    def spiky_share(self) -> float:
        return self.spiky / self.frames if self.frames else 0.0

    @staticmethod
    def merge(parts: list["IdleNoise"]) -> "IdleNoise | None":
        """Several streams' idle frames metered with the same settings, as one."""
        if not parts:
            return None
        p = parts[0]
        return IdleNoise(
            frames=sum(x.frames for x in parts),
            spiky=sum(x.spiky for x in parts),
            active_counts=np.concatenate([x.active_counts for x in parts]),
            peak=max(x.peak for x in parts),
            hot_taxels=sum(x.hot_taxels for x in parts),
            resting_taxels=sum(x.resting_taxels for x in parts),
            onset_level=p.onset_level,
            offset_level=p.offset_level,
            full_scale=p.full_scale,
        )


class IdleNoiseMeter:
    """Meters idle frames chunk by chunk (``add``), then ``result()`` an ``IdleNoise``.

    Args:
        params: the ``perception.sensation_settings.SensationParams`` in use (onset / offset / dead band).
        n: values per frame (the hint counts taxels among them).
    """

    def __init__(self, params, n: int, rest=None) -> None:
        self.params = params
        #: shape ``(n,)`` raw: each taxel's resting level, taken off before spikes are counted (the
        #: resting level is a cause of its own); None: none
        self.rest = None if rest is None else np.asarray(rest, np.float32)
        self.onset_level = float(params.deadband + params.onset_raw)
        self.offset_level = float(params.deadband + params.offset_raw)
        self.frames = self.spiky = 0
        self.peak = 0.0
        self.above = np.zeros(n, np.int64)
        self.sums = np.zeros(n, np.float64)
        self.counts: list[np.ndarray] = []
        self._kept = 0

    def add(self, rows) -> None:
        """``rows``: shape ``(k, n)`` raw idle frames."""
        rows = np.asarray(rows, dtype=np.float32)
        if not len(rows):
            return
        self.sums += rows.sum(axis=0, dtype=np.float64)
        if self.rest is not None:
            rows = rows - self.rest
        active = rows > self.onset_level
        per_frame = active.sum(axis=1)
        self.frames += len(rows)
        self.spiky += int(np.count_nonzero(per_frame))
        self.peak = max(self.peak, float(rows.max()))
        self.above += active.sum(axis=0)
        if self._kept < _COUNT_SAMPLE:
            c = per_frame[per_frame > 0][: _COUNT_SAMPLE - self._kept]
            self.counts.append(c.astype(np.int64))
            self._kept += len(c)

    def result(self) -> IdleNoise:
        n = max(self.frames, 1)
        return IdleNoise(
            frames=self.frames,
            spiky=self.spiky,
            active_counts=np.concatenate(self.counts) if self.counts else np.zeros(0, np.int64),
            peak=self.peak,
            hot_taxels=int(np.sum(self.above / n > HOT_SHARE)),
            resting_taxels=int(np.sum(self.sums / n > self.offset_level)) if self.frames else 0,
            onset_level=self.onset_level,
            offset_level=self.offset_level,
            full_scale=float(self.params.full_scale),
        )


def idle_causes(noise: IdleNoise, params, touch_taxels: float | None = None) -> list[str]:
    """The idle frames' measured problems, each with the remedies ``params`` does not use yet
    (empty when the idle frames are quiet). ``touch_taxels``: the median number of taxels above the
    onset level at the labelled touches' strongest frame (a spatial gate is offered only below it)."""
    out = []
    if noise.frames and noise.spiky_share > SPIKY_SHARE:
        counts = noise.active_counts
        typical = int(np.median(counts)) if len(counts) else 0
        k95 = int(np.percentile(counts, 95)) if len(counts) else 0
        scale = " (full scale)" if noise.peak >= 0.99 * noise.full_scale else ""
        kind = "isolated spikes" if typical <= 2 else "active patches"
        text = (
            f"idle frames have {kind} on {100 * noise.spiky_share:.1f} % of {noise.frames} frames: median "
            f"{typical} taxel(s) above the onset level ({noise.onset_level:.3g} raw), up to {noise.peak:.3g} "
            f"raw{scale}"
        )
        fixes = []
        fits = touch_taxels is None or k95 + 1 <= touch_taxels
        if params.min_taxels <= k95 and fits:  # a gate just above what the spikes reach keeps them out
            gate = f"a spatial gate --min-taxels {k95 + 1}"
            fixes.append(f"{gate} (now {params.min_taxels})" if params.min_taxels > 1 else gate)
        elif params.min_taxels <= k95 and touch_taxels:
            text += f" (as many as a touch's {touch_taxels:g}: a spatial gate would drop touches too)"
        if params.spike_filter == "none" and typical <= 2:
            fixes.append("--spike-filter median")
        if fixes:
            text += ": " + " or ".join(fixes) + " keeps them from opening or holding contacts"
        elif kind == "active patches":
            text += (
                "; unlabelled touching, or a noise level above the onset: a higher --deadband (now "
                f"{params.deadband:g}) or --onset (now {params.onset:g})"
            )
        out.append(text)
    if noise.hot_taxels and params.hot_fraction is None:
        out.append(
            f"{noise.hot_taxels} taxel(s) are above the onset level on more than {100 * HOT_SHARE:g} % of the "
            f"idle frames (hot or stuck): --hot-fraction {HOT_SHARE:g} masks them"
        )
    if noise.resting_taxels and params.floor_quantile is None:
        remedy = "a per-taxel noise floor --floor-quantile 0.99"
        if params.baseline_tau_s <= 0:
            remedy += " (or --baseline-tau 30 for a level that drifts)"
        out.append(
            f"{noise.resting_taxels} taxel(s) rest above the offset level ({noise.offset_level:.3g} raw) when "
            f"idle, holding contacts open: {remedy}"
        )
    return out


def empty_touch_cause(peaks, above_frames, params, min_frames: int | None, held_open=None) -> str:
    """Why labelled touches got no contact: ``peaks`` shape ``(E,)`` their highest raw value,
    ``above_frames`` shape ``(E,)`` their frames with a taxel above the onset level; ``min_frames``
    the minimum contact length in use, frames (None: unknown); ``held_open`` shape ``(E,)`` bool: a
    contact begun before the touch was still open at its start."""
    peaks, above_frames = np.asarray(peaks, float), np.asarray(above_frames, int)
    held = np.zeros(len(peaks), bool) if held_open is None else np.asarray(held_open, bool)
    level = params.deadband + params.onset_raw
    parts = []
    if held.any():
        parts.append(
            f"{int(held.sum())} fall inside a contact begun before them and still open (held open across "
            "touches, see the causes above)"
        )
    peaks, above_frames = peaks[~held], above_frames[~held]
    low = int(np.sum(peaks <= level))
    short = int(np.sum((peaks > level) & (above_frames < (min_frames or 1))))
    if low:
        parts.append(
            f"{low} peak at or below the onset level ({level:.3g} raw; median peak {np.median(peaks[peaks <= level]):.3g} "
            f"raw): a lower --onset (now {params.onset:g})"
            + (f" or --deadband (now {params.deadband:g})" if params.deadband > 0 else "")
        )
    if short:
        parts.append(
            f"{short} are above it for fewer than the minimum {min_frames} frame(s): a lower --min-frames "
            f"(now {min_frames})"
        )
    rest = len(peaks) - low - short
    if rest:
        used = [
            f"the spatial gate --min-taxels {params.min_taxels}" if params.min_taxels > 1 else "",
            f"the spike filter {params.spike_filter}" if params.spike_filter != "none" else "",
            "the taxel floor" if params.needs_floor else "",
            f"the baseline tracker (tau {params.baseline_tau_s:g} s)" if params.baseline_tau_s > 0 else "",
        ]
        used = [u for u in used if u]
        parts.append(
            f"{rest} rise above the onset for long enough in the raw frames"
            + (f": {', '.join(used)} take(s) them away" if used else "")
        )
    return "; ".join(parts)
