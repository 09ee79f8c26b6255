"""The calibration search space (``SearchSpace.from_data``): each searched setting's range taken from
the labelled recordings (idle frames, touches, their lengths), never from constants that suit one
data set; ``docs/CALIBRATION.md`` lists each range and where it comes from."""

from __future__ import annotations


import inspect
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from perception.constants import FEATURE_SETS, SEARCHED_FEATURE_SETS
from perception.errors import BadInputError, ConfigError
from perception.model import TouchModel
from perception.sensation_settings import SensationParams, SPIKE_FILTERS, estimate_rate
import perception.model as m
from perception.layout import taxel_layout


def _model_covariances() -> tuple[str, ...]:
    """The covariance estimators ``TouchModel`` offers (none to choose from before it has the option)."""
    if "covariance" not in inspect.signature(TouchModel.__init__).parameters:
        return ()
    for name in ("COVARIANCES", "COVARIANCE_ESTIMATORS"):
        if hasattr(m, name):
            return tuple(getattr(m, name))
    return ("ml",)


def _sensation_fields() -> set[str]:
    return {f.name for f in fields(SensationParams)}


# ================================================================================================
# the search space, from the data
# ================================================================================================
@dataclass(frozen=True)
class Dimension:
    """One searched setting.

    Attributes:
        name: trial parameter name.
        kind: ``"float"``, ``"int"`` or ``"categorical"``.
        low, high: range (float / int); ``log``: sampled on a log scale.
        choices: the categories.
        when: ``(name, value)``: only searched when that categorical parameter has that value.
        source: where the range comes from (for the report).
    """

    name: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    log: bool = False
    choices: tuple = ()
    when: tuple | None = None
    source: str = ""

    def to_dict(self) -> dict:
        d = {"name": self.name, "kind": self.kind, "source": self.source}
        if self.kind == "categorical":
            d["choices"] = list(self.choices)
        else:
            d.update(low=self.low, high=self.high, log=self.log)
        if self.when:
            d["when"] = list(self.when)
        return d


@dataclass(frozen=True)
class SearchSpace:
    """The candidates: ranges measured on the data (``from_data``), ``base`` settings for the rest.

    Attributes:
        dims: the searched dimensions.
        base: the settings every candidate starts from (the sources' default: full scale, rate...).
        stats: the data figures the ranges came from.
    """

    dims: tuple[Dimension, ...]
    base: SensationParams
    stats: dict = field(default_factory=dict)

    @classmethod
    def from_data(
        cls, frames: list[dict], windows: list[list[tuple]], base: SensationParams, feature_sets=None, covariances=None
    ) -> "SearchSpace":
        """The space of one data set.

        Args:
            frames: per stream ``{part: (values (T, n), t (T,), seq)}`` (``Recording.frame_table``).
            windows: per stream the labelled windows ``(start, end, label, index)``.
            base: the settings the candidates start from.
            feature_sets: names to search (default: every ``FEATURE_SETS`` entry).
            covariances: estimators to search (default: every one ``TouchModel`` offers).

        Ranges (raw units are the frames' own): dead band 0 .. the 99.9th percentile of idle taxel
        values; onset (raw, above the dead band) from the data's value resolution to the median
        labelled-touch peak, log scale; offset a fraction 0.1-0.9 of the onset; min frames 1 .. half
        the median labelled touch in frames (the rate's); spike filter none / median; baseline
        tracker off, or tau from 10 median touches to a quarter of the longest recording, log scale;
        and, when the sensation stage has them, the spatial gate (1 .. the median active taxels at
        a touch's peak frame), the per-taxel floor quantile and hot-taxel fraction (from the number
        of idle frames).
        """
        idle_vals, peaks, touch_frames, areas, spans = [], [], [], [], []
        resolution = math.inf
        n_idle = 0
        for fr, win in zip(frames, windows):
            for part, (v, t, _) in fr.items():
                if len(t) < 2:
                    continue
                idx = np.flatnonzero(taxel_layout(part).taxel)
                v = np.asarray(v)[:, idx]
                spans.append(float(t[-1] - t[0]))
                inside = np.zeros(len(t), bool)
                for a, b, *_ in win:
                    i, j = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
                    inside[i:j] = True
                    if j > i:
                        seg = v[i:j]
                        top = seg.max(axis=1)
                        peaks.append(float(top.max()))
                        touch_frames.append(j - i)
                        areas.append(seg[int(np.argmax(top))])
                sample = v[:: max(1, len(v) // 2000)].ravel()
                u = np.unique(sample)
                if len(u) > 1:
                    resolution = min(resolution, float(np.min(np.diff(u))))
                if (~inside).sum():
                    iv = v[~inside]
                    n_idle += len(iv)
                    idle_vals.append(iv[:: max(1, len(iv) // 5000)].ravel())
        if not peaks:
            raise BadInputError("calibrate: no frames inside the labelled touches")
        idle = np.concatenate(idle_vals) if idle_vals else np.zeros(1)
        fs = base.full_scale
        dead_hi = float(np.percentile(idle, 99.9)) if idle_vals else 0.0
        peak_med = float(np.median(peaks))
        dead_hi = min(dead_hi, 0.5 * peak_med, 0.5 * fs)
        resolution = resolution if math.isfinite(resolution) else fs / 1000
        onset_lo = max(resolution, fs * 1e-4)
        onset_hi = max(onset_lo * 2, min(peak_med - dead_hi, 0.95 * (fs - dead_hi)))
        med_frames = float(np.median(touch_frames))
        span = max(spans) if spans else 0.0
        rate_frames_hi = max(1, int(round(med_frames / 2)))
        dims = [
            Dimension("deadband", "float", 0.0, max(dead_hi, resolution), source="0 .. idle taxel value p99.9 (raw)"),
            Dimension(
                "onset_raw",
                "float",
                onset_lo,
                onset_hi,
                log=True,
                source="value resolution .. median labelled-touch peak minus the dead band (raw)",
            ),
            Dimension("offset_fraction", "float", 0.1, 0.9, source="fraction of the onset"),
            Dimension("min_frames", "int", 1, rate_frames_hi, source="1 .. half the median labelled touch (frames)"),
            Dimension("spike_filter", "categorical", choices=tuple(SPIKE_FILTERS), source="SPIKE_FILTERS"),
        ]
        rate = base.rate_hz or _median_rate(frames)
        touch_s = med_frames / rate if rate else 0.0
        if touch_s > 0 and span / 4 > 10 * touch_s:
            dims += [
                Dimension("baseline", "categorical", choices=("off", "on"), source="tracker off / on"),
                Dimension(
                    "baseline_tau_s",
                    "float",
                    10 * touch_s,
                    span / 4,
                    log=True,
                    when=("baseline", "on"),
                    source="10 median touches .. a quarter of the longest recording (s)",
                ),
            ]
        names = _sensation_fields()
        if "min_taxels" in names:
            area = [int(np.sum(a > dead_hi + onset_lo)) for a in areas]
            hi = max(1, int(np.median(area))) if area else 1
            if hi > 1:
                dims.append(
                    Dimension("min_taxels", "int", 1, hi, source="1 .. median active taxels at a touch's peak frame")
                )
        if n_idle >= 10:
            if "floor_quantile" in names:
                dims += [
                    Dimension("floor", "categorical", choices=("off", "on"), source="per-taxel noise floor off / on"),
                    Dimension(
                        "floor_quantile",
                        "float",
                        0.5,
                        1.0 - 1.0 / n_idle,
                        when=("floor", "on"),
                        source="0.5 .. 1 - 1 / idle frames",
                    ),
                ]
            if "hot_fraction" in names:
                dims += [
                    Dimension("hot", "categorical", choices=("off", "on"), source="hot-taxel mask off / on"),
                    Dimension(
                        "hot_fraction",
                        "float",
                        1.0 / n_idle,
                        0.5,
                        log=True,
                        when=("hot", "on"),
                        source="1 / idle frames .. 0.5",
                    ),
                ]
        sets = tuple(feature_sets or SEARCHED_FEATURE_SETS)
        unknown = [s for s in sets if s not in FEATURE_SETS]
        if unknown:
            raise ConfigError(f"unknown feature set(s) {', '.join(unknown)}; known: {', '.join(FEATURE_SETS)}")
        dims.append(
            Dimension(
                "feature_set",
                "categorical",
                choices=sets,
                source="SEARCHED_FEATURE_SETS" if sets == SEARCHED_FEATURE_SETS else "--feature-sets",
            )
        )
        covs = tuple(covariances if covariances is not None else _model_covariances())
        if len(covs) > 1:
            dims.append(Dimension("covariance", "categorical", choices=covs, source="TouchModel covariance"))
        stats = {
            "idle_frames": n_idle,
            "idle_p999_raw": dead_hi,
            "median_touch_peak_raw": peak_med,
            "value_resolution_raw": resolution,
            "median_touch_frames": med_frames,
            "rate_hz": rate,
            "longest_recording_s": span,
            "full_scale": fs,
        }
        return cls(tuple(dims), base, stats)

    def start_points(self) -> list[dict]:
        """Candidates a search can score beside its TPE studies (``calibration_search.search``
        ``start_points=True``; ``calibrate`` does by default):
        the sources' default settings (``base``: its dead band, onset,
        offset fraction, minimum frames and spike filter, no floor, no hot mask) with the two
        remedies whose ranges the space derived from the touches switched on: the spatial gate at
        the top of its range (a touch's median footprint: spikes and hot taxels light one taxel) and
        the baseline tracker at the geometric middle of its tau range (the resting level and its
        drift). Only the searched settings are given (the feature set and covariance are left to the
        selection rule), each clipped to its range; none when the space searches neither remedy.

        Why (docs/CALIBRATION.md, "Start points"): with 10 random start-up draws over a dozen
        dimensions a study rarely proposes the default settings with both remedies on at once, a
        corner of the space (no floor, low dead band, gate and tracker on); on the ``--seed 8``
        realistic arrays it held out better than the choice in four of five outer folds and was
        never proposed."""
        dims = {d.name: d for d in self.dims}
        if "min_taxels" not in dims and "baseline" not in dims:
            return []
        b = self.base
        clip = lambda d, v: min(max(v, d.low), d.high)  # noqa: E731
        p: dict[str, Any] = {}
        if "deadband" in dims:
            p["deadband"] = clip(dims["deadband"], float(b.deadband))
        if "onset_raw" in dims:
            p["onset_raw"] = clip(dims["onset_raw"], float(b.onset) * (b.full_scale - p.get("deadband", b.deadband)))
        if "offset_fraction" in dims and b.onset > 0:
            p["offset_fraction"] = clip(dims["offset_fraction"], float(b.offset / b.onset))
        if "min_frames" in dims:
            rate = self.stats.get("rate_hz") or b.rate_hz
            lo = b.with_frame_limits(rate).min_frames if rate else 1
            p["min_frames"] = int(clip(dims["min_frames"], int(lo or 1)))
        if "spike_filter" in dims and b.spike_filter in dims["spike_filter"].choices:
            p["spike_filter"] = b.spike_filter
        if "baseline" in dims:
            tau = dims["baseline_tau_s"]
            p["baseline"] = "on"
            p["baseline_tau_s"] = float(math.sqrt(tau.low * tau.high))
        if "min_taxels" in dims:
            p["min_taxels"] = int(dims["min_taxels"].high)
        for name in ("floor", "hot"):
            if name in dims:
                p[name] = "off"
        return [p]

    def suggest(self, trial) -> dict:
        """The parameters of one Optuna trial (conditional dimensions only when active)."""
        params: dict[str, Any] = {}
        for d in self.dims:
            if d.when and params.get(d.when[0]) != d.when[1]:
                continue
            if d.kind == "categorical":
                params[d.name] = trial.suggest_categorical(d.name, list(d.choices))
            elif d.kind == "int":
                params[d.name] = trial.suggest_int(d.name, int(d.low), int(d.high))
            else:
                params[d.name] = trial.suggest_float(d.name, float(d.low), float(d.high), log=d.log)
        return params

    def candidate(self, params: dict) -> tuple[SensationParams, str, str | None]:
        """Trial parameters -> (settings, feature set, covariance or None). Raises ``ConfigError``."""
        p = dict(params)
        deadband = float(p.get("deadband", self.base.deadband))
        scale = self.base.full_scale - deadband
        onset = min(float(p["onset_raw"]) / scale, 0.999) if "onset_raw" in p else self.base.onset
        kw: dict[str, Any] = {
            "deadband": deadband,
            "onset": onset,
            "offset": onset * float(p.get("offset_fraction", self.base.offset / self.base.onset)),
        }
        if "min_frames" in p:
            kw["min_frames"] = int(p["min_frames"])
            if self.base.max_frames is not None:
                kw["min_frames"] = min(kw["min_frames"], self.base.max_frames)
        if "spike_filter" in p:
            kw["spike_filter"] = p["spike_filter"]
        if "baseline" in p:
            kw["baseline_tau_s"] = float(p["baseline_tau_s"]) if p["baseline"] == "on" else 0.0
        if "min_taxels" in p:
            kw["min_taxels"] = int(p["min_taxels"])
        if p.get("floor") == "on":
            kw["floor_quantile"] = float(p["floor_quantile"])
        if p.get("hot") == "on":
            kw["hot_fraction"] = float(p["hot_fraction"])
        try:
            sens = replace(self.base, **kw)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad candidate settings: {exc}") from None
        return sens, str(p.get("feature_set", "both")), p.get("covariance")

    def to_dict(self) -> dict:
        return {"dimensions": [d.to_dict() for d in self.dims], "base": self.base.to_dict(), "stats": self.stats}


def _median_rate(frames: list[dict]) -> float | None:
    rates = [estimate_rate(t) for fr in frames for (_, t, _) in fr.values() if len(t) > 1]
    return float(np.median(rates)) if rates else None
