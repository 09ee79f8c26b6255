"""Calibration: a nested, grouped search of the sensation settings and the feature set on labelled
recordings (``touch-emotion calibrate``, ``evaluate --calibrate N``; protocol in docs/CALIBRATION.md).

A *candidate* is one set of sensation settings (``perception.sensation_settings.SensationParams``)
with one feature set (``constants.FEATURE_SETS``) and, where the model has them, one covariance estimator.
Its *scores* on a set of labelled touches:

- **contact match**: ``one`` = fraction of touches with exactly one contact, ``missed`` = fraction
  with none, ``outside`` = contacts outside every labelled touch per touch; ``match = one - missed -
  outside`` (a split touch loses its "one", a missed touch costs twice: it gives no evidence at all,
  a contact outside the touches is a false one);
- **live accuracy**: the live protocol in order (``repeated_in_order_trials``: the participant
  repeats the touch until the threshold) under grouped folds (leave one group out; stratified folds
  when the touches come from a single group), class-balanced, at each belief threshold, with the
  contacts per decision and the forced (undecided) trials.

**Selection** (one rule, ``choose``): among the candidates whose match is within ``tolerance`` of the
best match of the search, those whose live accuracy (mean over the thresholds) is within one standard
error of the best one's (the one-standard-error rule of Breiman et al., 1984: with few groups the
best inner score is mostly luck, measured: all seven feature sets scored 76.6 % inside a search and
52.4 % held out on two sittings), and among those the simplest model (fewest features), then the
highest live accuracy; ties go to fewer contacts per decision, then fewer forced trials, then the
higher match, then the earlier candidate. Optuna's multi-objective TPE sampler (fixed seed) proposes the candidates, maximising
(match, accuracy) together; the rule above picks from everything it tried.

**Nesting**: the outer loop leaves one group out (stratified folds without groups); for each outer
fold a whole search runs on the remaining groups only (any fitted state, e.g. the per-taxel noise
floor ``fit_taxel_floor`` learnt from idle frames, fitted on them too) and its chosen candidate is
trained on them and tested on the held-out group. The reported estimate pools the outer folds'
trials. A last search on all groups gives the settings written out.

Cost: segmentation is the expensive part and does not depend on labels, so ``StreamCache`` keeps a
stream's frames as arrays (batch ``segment``) and its contacts per settings (shared by every fold of a
search; the spatial median, which depends only on the layout, is computed once per stream).
"""
from __future__ import annotations

import inspect
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, FEATURES
from perception.errors import BadInputError, ConfigError
from perception.model import TouchModel
from perception.sensation import segment
from perception.sensation_settings import SensationParams

from .folds import grouped_folds, stratified_folds
from .in_order import RepeatedInOrderResults, repeated_in_order_trials

#: Default belief thresholds of the search and of the estimate (``--threshold``).
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.9,)
#: Default match tolerance of the selection rule (fraction of touches).
DEFAULT_TOLERANCE = 0.1
#: What the selection rule is, for reports and the model file.
SELECTION_RULE = ("candidates whose contact match (one - missed - outside) is within the tolerance of the best "
                  "match of the search; among them those whose live in-order accuracy (mean over the thresholds) is "
                  "within one standard error of the best (one-standard-error rule); among those the fewest "
                  "features, then the highest accuracy; ties: fewer contacts per decision, fewer forced trials, "
                  "higher match, earlier candidate")


def _model_covariances() -> tuple[str, ...]:
    """The covariance estimators ``TouchModel`` offers (none to choose from before it has the option)."""
    if "covariance" not in inspect.signature(TouchModel.__init__).parameters:
        return ()
    import perception.model as m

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
    def from_data(cls, frames: list[dict], windows: list[list[tuple]], base: SensationParams,
                  feature_sets=None, covariances=None) -> "SearchSpace":
        """The space of one data set.

        Args:
            frames: per stream ``{part: (values (T, n), t (T,), seq)}`` (``labelled.stream_frames``).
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
        from perception.layout import taxel_layout
        from perception.sensation_settings import SPIKE_FILTERS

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
                sample = v[::max(1, len(v) // 2000)].ravel()
                u = np.unique(sample)
                if len(u) > 1:
                    resolution = min(resolution, float(np.min(np.diff(u))))
                if (~inside).sum():
                    iv = v[~inside]
                    n_idle += len(iv)
                    idle_vals.append(iv[::max(1, len(iv) // 5000)].ravel())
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
            Dimension("onset_raw", "float", onset_lo, onset_hi, log=True,
                      source="value resolution .. median labelled-touch peak minus the dead band (raw)"),
            Dimension("offset_fraction", "float", 0.1, 0.9, source="fraction of the onset"),
            Dimension("min_frames", "int", 1, rate_frames_hi, source="1 .. half the median labelled touch (frames)"),
            Dimension("spike_filter", "categorical", choices=tuple(SPIKE_FILTERS), source="SPIKE_FILTERS"),
        ]
        rate = base.rate_hz or _median_rate(frames)
        touch_s = med_frames / rate if rate else 0.0
        if touch_s > 0 and span / 4 > 10 * touch_s:
            dims += [Dimension("baseline", "categorical", choices=("off", "on"), source="tracker off / on"),
                     Dimension("baseline_tau_s", "float", 10 * touch_s, span / 4, log=True, when=("baseline", "on"),
                               source="10 median touches .. a quarter of the longest recording (s)")]
        names = _sensation_fields()
        if "min_taxels" in names:
            area = [int(np.sum(a > dead_hi + onset_lo)) for a in areas]
            hi = max(1, int(np.median(area))) if area else 1
            if hi > 1:
                dims.append(Dimension("min_taxels", "int", 1, hi, source="1 .. median active taxels at a touch's peak frame"))
        if n_idle >= 10:
            if "floor_quantile" in names:
                dims += [Dimension("floor", "categorical", choices=("off", "on"), source="per-taxel noise floor off / on"),
                         Dimension("floor_quantile", "float", 0.5, 1.0 - 1.0 / n_idle, when=("floor", "on"),
                                   source="0.5 .. 1 - 1 / idle frames")]
            if "hot_fraction" in names:
                dims += [Dimension("hot", "categorical", choices=("off", "on"), source="hot-taxel mask off / on"),
                         Dimension("hot_fraction", "float", 1.0 / n_idle, 0.5, log=True, when=("hot", "on"),
                                   source="1 / idle frames .. 0.5")]
        sets = tuple(feature_sets or FEATURE_SETS)
        unknown = [s for s in sets if s not in FEATURE_SETS]
        if unknown:
            raise ConfigError(f"unknown feature set(s) {', '.join(unknown)}; known: {', '.join(FEATURE_SETS)}")
        dims.append(Dimension("feature_set", "categorical", choices=sets, source="FEATURE_SETS"))
        covs = tuple(covariances if covariances is not None else _model_covariances())
        if len(covs) > 1:
            dims.append(Dimension("covariance", "categorical", choices=covs, source="TouchModel covariance"))
        stats = {"idle_frames": n_idle, "idle_p999_raw": dead_hi, "median_touch_peak_raw": peak_med,
                 "value_resolution_raw": resolution, "median_touch_frames": med_frames, "rate_hz": rate,
                 "longest_recording_s": span, "full_scale": fs}
        return cls(tuple(dims), base, stats)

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
        kw: dict[str, Any] = {"deadband": deadband, "onset": onset,
                              "offset": onset * float(p.get("offset_fraction", self.base.offset / self.base.onset))}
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
    from perception.sensation_settings import estimate_rate

    rates = [estimate_rate(t) for fr in frames for (_, t, _) in fr.values() if len(t) > 1]
    return float(np.median(rates)) if rates else None


# ================================================================================================
# segmentation cache
# ================================================================================================
def _median_first(params: SensationParams) -> bool:
    """True when the spike filter is the first thing done to the raw frames (no taxel floor, no
    baseline tracker before it; ``FramePrefilter``'s order is floor, baseline, median, gate), so a
    stream's median-filtered frames can be computed once and segmented with ``spike_filter="none"``
    for every candidate (the gate, if any, still applied after them)."""
    if params.spike_filter != "median" or params.baseline_tau_s > 0:
        return False
    return all(getattr(params, name, None) is None for name in ("taxel_floor", "floor_quantile", "hot_fraction"))


def median_filtered(values: np.ndarray, part: str, full_scale: float) -> np.ndarray:
    """``FramePrefilter``'s spatial median alone over a whole stream (``apply_block``: row for row
    what it does frame by frame)."""
    from perception.frame_filters import FramePrefilter

    return FramePrefilter(part, SensationParams(spike_filter="median", full_scale=full_scale)).apply_block(np.asarray(values))


class StreamCache:
    """The labelled streams as arrays, and their contacts per settings (least recently used first out).

    Args:
        streams: ``labelled.read_streams`` output.
        max_entries: contact lists kept (one per stream and settings).
    """

    def __init__(self, streams, max_entries: int = 4096) -> None:
        from sessions.analysis.labelled import stream_frames

        self.streams = list(streams)
        self.frames = [stream_frames(s) for s in self.streams]
        self._median: dict[tuple[int, str], np.ndarray] = {}
        self._idle: dict[int, dict[str, np.ndarray]] = {}
        self._contacts: OrderedDict = OrderedDict()
        self.max_entries = int(max_entries)
        self.hits = self.misses = 0

    def idle(self, indices) -> dict[str, np.ndarray]:
        """Raw frames outside every labelled window of the streams ``indices``, per part: ``(T, n)``
        (what ``fit_taxel_floor`` learns from, as ``labelled.idle_frames`` gives them)."""
        from sessions.analysis.labelled import idle_frames

        out: dict[str, list[np.ndarray]] = {}
        for i in indices:
            if i not in self._idle:
                self._idle[i] = idle_frames([self.streams[i]], limit=2 ** 62)
            for part, v in self._idle[i].items():
                out.setdefault(part, []).append(v)
        return {p: np.concatenate(v) for p, v in out.items()}

    def contacts(self, i: int, params: SensationParams):
        """Contacts of stream ``i`` with ``params`` (as ``labelled.build`` would find them)."""
        from sessions.analysis.labelled import _segment_stream, stream_params

        key = (i, params)
        if key in self._contacts:
            self._contacts.move_to_end(key)
            self.hits += 1
            return self._contacts[key]
        self.misses += 1
        s = self.streams[i]
        p = stream_params(s, params)
        found = []
        try:
            for part, (v, t, seq) in self.frames[i].items():
                if _median_first(p):
                    med = self._median.get((i, part))
                    if med is None:
                        med = self._median[(i, part)] = median_filtered(v, part, p.full_scale)
                    found += segment(med, t, part, replace(p, spike_filter="none"), seq=seq)
                else:
                    found += segment(v, t, part, p, seq=seq)
        except BadInputError:
            found = _segment_stream(s, params)  # frames the live path skips one by one
        found.sort(key=lambda c: (c.t_start, c.part))
        self._contacts[key] = found
        if len(self._contacts) > self.max_entries:
            self._contacts.popitem(last=False)
        return found


# ================================================================================================
# scores
# ================================================================================================
@dataclass(eq=False)
class Touches:
    """The labelled touches of every stream, in ``labelled.build`` order.

    Attributes: ``stream`` (N,) int, ``group`` (N,) str, ``label`` (N,) native label, ``cls`` (N,) int
    evaluated class (-1 left out), ``classes`` the evaluated class names.
    """

    stream: np.ndarray
    group: np.ndarray
    label: np.ndarray
    cls: np.ndarray
    classes: tuple[str, ...]

    @classmethod
    def of(cls, streams, mapping: dict[str, str] | None) -> "Touches":
        from .classes import resolve_classes

        stream = np.concatenate([np.full(len(s.windows), i) for i, s in enumerate(streams)]).astype(np.int64)
        group = np.concatenate([[s.group] * len(s.windows) for s in streams]).astype(str)
        label = np.concatenate([[w[2] for w in s.windows] for s in streams]).astype(str)
        native = tuple(dict.fromkeys(label.tolist()))
        classes, table = resolve_classes(native, mapping)
        return cls(stream, group, label, table[[native.index(x) for x in label]].astype(np.int64), tuple(classes))


def segmented(cache: StreamCache, touches: Touches, indices, params: SensationParams):
    """Contacts of the streams ``indices``: ``(X (M, len(FEATURES)), owner (M,) global touch index,
    per-touch contact counts (N,) (0 outside ``indices``), outside contacts per stream {i: n})``."""
    from sessions.analysis.labelled import build

    indices = sorted(indices)
    sub = [cache.streams[i] for i in indices]
    data = build(sub, params, contacts=[cache.contacts(i, params) for i in indices])
    offsets = {i: int(np.flatnonzero(touches.stream == i)[0]) for i in indices}
    X, owner_local = data.contact_arrays(FEATURES)
    local_to_global = np.concatenate([offsets[i] + np.arange(len(cache.streams[i].windows)) for i in indices])
    owner = local_to_global[owner_local] if len(owner_local) else owner_local
    counts = np.zeros(len(touches.stream), np.int64)
    counts[local_to_global] = data.contacts_per_touch
    outside = {i: int(src["idle_contacts"]) for i, src in zip(indices, data.sources)}
    return X, owner, counts, outside


def match_scores(counts: np.ndarray, outside: dict, touches: Touches, units: np.ndarray) -> dict:
    """Contact match over the touches ``units`` (bool (N,)); a stream's outside contacts count in
    proportion to its touches among them."""
    n = int(units.sum())
    if n == 0:
        return {"one": float("nan"), "missed": float("nan"), "outside": float("nan"), "match": -math.inf}
    c = counts[units]
    out = 0.0
    for i, k in outside.items():
        total = int(np.sum(touches.stream == i))
        out += k * int(np.sum(units & (touches.stream == i))) / max(total, 1)
    one, missed, outside_rate = float(np.mean(c == 1)), float(np.mean(c == 0)), out / n
    return {"one": one, "missed": missed, "outside": outside_rate, "match": one - missed - outside_rate}


def _model(feature_set: str, covariance: str | None, classes) -> TouchModel:
    kw = {} if covariance is None else {"covariance": covariance}
    return TouchModel(FEATURE_SETS[feature_set], 1e-3, tuple(classes), **kw)


def split_trials(X, owner, touches: Touches, train: np.ndarray, test: np.ndarray, feature_set: str,
                 covariance: str | None, thresholds, max_contacts: int) -> RepeatedInOrderResults | None:
    """The live protocol in order on the ``test`` touches (bool (N,)) of a model fitted on the ``train``
    touches' contacts; None when fewer than two classes have training contacts."""
    k = len(touches.classes)
    cols = [FEATURES.index(f) for f in FEATURE_SETS[feature_set]]
    c_cls = touches.cls[owner] if len(owner) else np.zeros(0, np.int64)
    tr = train[owner] & (c_cls >= 0) if len(owner) else np.zeros(0, bool)
    present = np.flatnonzero(np.bincount(c_cls[tr], minlength=k) > 0)
    if len(present) < 2:
        return None
    index = {int(c): j for j, c in enumerate(present)}
    model = _model(feature_set, covariance, [touches.classes[c] for c in present])
    model.fit(X[tr][:, cols], np.array([index[int(c)] for c in c_cls[tr]]))
    test_touches = np.flatnonzero(test & (touches.cls >= 0))
    te = np.isin(owner, test_touches)
    ll = np.full((int(te.sum()), k), -np.inf)
    if te.any():
        ll[:, present] = model.log_likelihood(X[te][:, cols])
    rows = np.flatnonzero(te)
    by_touch: dict[int, list[int]] = {}
    for j, r in enumerate(rows):
        by_touch.setdefault(int(owner[r]), []).append(j)
    touch_ll = [ll[by_touch.get(int(u), [])] for u in test_touches]
    return repeated_in_order_trials(touch_ll, touches.cls[test_touches], thresholds, int(max_contacts), k,
                                    touches.group[test_touches])


def pool(results: list[RepeatedInOrderResults]) -> RepeatedInOrderResults | None:
    """Repeated in-order trials of several folds as one result."""
    results = [r for r in results if r is not None]
    if not results:
        return None
    r0 = results[0]
    return RepeatedInOrderResults(thresholds=r0.thresholds, true=np.concatenate([r.true for r in results]), k=r0.k,
                                  **{a: np.concatenate([getattr(r, a) for r in results], axis=1)
                                     for a in ("started", "decided", "contacts", "touches", "ran_out")})


def live_summary(rep: RepeatedInOrderResults | None, thresholds) -> dict[str, dict]:
    """Per threshold (``threshold_key``): class-balanced accuracy, plain accuracy with its Wilson
    interval, trials, contacts and touches per decision, forced trials (count and fraction)."""
    from ..reports.sequential import threshold_key
    from ..reports.stats import wilson_interval

    out = {}
    for h, thr in enumerate(thresholds):
        if rep is None or rep.trials[h] == 0:
            out[threshold_key(thr)] = {"threshold": float(thr), "trials": 0, "accuracy": float("nan"),
                                       "balanced_accuracy": float("nan"), "ci_wilson": [float("nan")] * 2,
                                       "contacts_per_decision": float("nan"), "touches_per_decision": float("nan"),
                                       "forced": 0, "forced_fraction": float("nan")}
            continue
        s = rep.started[h]
        n = int(s.sum())
        ok = int(np.sum(rep.decided[h][s] == rep.true[s]))
        lo, hi = wilson_interval(ok, n)
        out[threshold_key(thr)] = {
            "threshold": float(thr), "trials": n, "correct": ok, "accuracy": ok / n, "ci_wilson": [lo, hi],
            "balanced_accuracy": float(rep.accuracy[h]), "contacts_per_decision": float(rep.mean_contacts[h]),
            "touches_per_decision": float(rep.mean_touches[h]), "forced": int(rep.forced[h]),
            "forced_fraction": int(rep.forced[h]) / n}
    return out


def inner_folds(touches: Touches, units: np.ndarray, n_folds: int, seed: int) -> tuple[np.ndarray, str]:
    """Folds over the touches ``units`` (-1 elsewhere): leave one group out when they hold two or more
    groups, else stratified (``n_folds``, at most the smallest class count, at least 2)."""
    folds = np.full(len(units), -1, np.int64)
    idx = np.flatnonzero(units & (touches.cls >= 0))
    groups = touches.group[idx]
    if len(set(groups.tolist())) >= 2:
        folds[idx] = grouped_folds(groups)
        return folds, "grouped"
    counts = np.bincount(touches.cls[idx], minlength=len(touches.classes))
    k = max(2, min(int(n_folds), int(counts[counts > 0].min()) if (counts > 0).any() else 2))
    folds[idx] = stratified_folds(touches.cls[idx], k, seed, strict=False)
    return folds, f"stratified {k}-fold"


# ================================================================================================
# the search
# ================================================================================================
@dataclass(eq=False)
class Candidate:
    """One candidate tried, with its scores on the search's touches."""

    search: str
    number: int
    params: dict
    sensation: SensationParams | None
    feature_set: str
    covariance: str | None
    match: dict
    live: dict
    seconds: float
    error: str = ""
    chosen: bool = False
    eligible: bool = False

    @property
    def accuracy(self) -> float:
        vals = [v["balanced_accuracy"] for v in self.live.values()]
        return float(np.mean(vals)) if vals and all(np.isfinite(vals)) else -math.inf

    @property
    def accuracy_se(self) -> float:
        """Binomial standard error of ``accuracy`` over the trials it was measured on (0 without trials)."""
        n = sum(int(v.get("trials", 0)) for v in self.live.values()) / max(1, len(self.live))
        a = self.accuracy
        return float(math.sqrt(a * (1 - a) / n)) if n > 0 and np.isfinite(a) else 0.0

    def _mean(self, key: str) -> float:
        vals = [v[key] for v in self.live.values()]
        return float(np.mean(vals)) if vals and all(np.isfinite(vals)) else math.inf

    def sort_key(self) -> tuple:
        """Larger is better, after the match filter (``choose``)."""
        return (self.accuracy, -self._mean("contacts_per_decision"), -self._mean("forced_fraction"),
                self.match.get("match", -math.inf), -self.number)

    def row(self) -> dict:
        """A flat row for the candidates table / CSV."""
        r = {"search": self.search, "candidate": self.number, "chosen": self.chosen, "eligible": self.eligible,
             "feature_set": self.feature_set, "covariance": self.covariance or "",
             "one": self.match.get("one"), "missed": self.match.get("missed"), "outside": self.match.get("outside"),
             "match": self.match.get("match")}
        for key, v in self.live.items():
            r[f"accuracy@{key}"] = v["balanced_accuracy"]
            r[f"contacts@{key}"] = v["contacts_per_decision"]
            r[f"forced@{key}"] = v["forced_fraction"]
        s = self.sensation
        if s is not None:
            r.update(deadband=s.deadband, onset=s.onset, offset=s.offset, min_frames=s.min_frames,
                     spike_filter=s.spike_filter, baseline_tau_s=s.baseline_tau_s)
            for name in ("min_taxels", "floor_quantile", "hot_fraction"):
                if hasattr(s, name):
                    r[name] = getattr(s, name)
        r["seconds"] = self.seconds
        r["error"] = self.error
        return r

    def to_dict(self) -> dict:
        return {"search": self.search, "number": self.number, "params": self.params,
                "sensation": None if self.sensation is None else self.sensation.to_dict(),
                "feature_set": self.feature_set, "covariance": self.covariance, "match": self.match,
                "live": self.live, "seconds": self.seconds, "error": self.error, "chosen": self.chosen,
                "eligible": self.eligible}


def choose(candidates: list[Candidate], tolerance: float = DEFAULT_TOLERANCE) -> Candidate:
    """The selection rule (module docstring) over one search's candidates; marks ``eligible``/``chosen``."""
    ok = [c for c in candidates if not c.error and np.isfinite(c.match.get("match", -math.inf))]
    if not ok:
        reasons = sorted({c.error for c in candidates if c.error})
        raise ConfigError("calibrate: no candidate could be scored" + (f" ({'; '.join(reasons[:3])})" if reasons else ""))
    best = max(c.match["match"] for c in ok)
    eligible = [c for c in ok if c.match["match"] >= best - tolerance]
    top = max(eligible, key=Candidate.sort_key)
    # one-standard-error rule: the simplest model whose accuracy is within one SE of the best
    floor = top.accuracy - top.accuracy_se if np.isfinite(top.accuracy) else -math.inf
    close = [c for c in eligible if c.accuracy >= floor]
    for c in eligible:
        c.eligible = c in close
    winner = max(close, key=lambda c: (-len(FEATURE_SETS.get(c.feature_set, FEATURES)), *c.sort_key()))
    winner.chosen = True
    return winner


def fitted(params: SensationParams, cache: StreamCache, indices) -> SensationParams:
    """``params`` with its fitted state learnt from the idle frames of the streams ``indices`` only
    (the per-taxel floor, when the settings ask for one)."""
    if not getattr(params, "needs_floor", False):
        return params
    from perception.frame_filters import fit_taxel_floor

    idle = cache.idle(indices)
    if not idle:
        raise BadInputError("the taxel floor is learnt from idle frames, and these streams have none")
    return fit_taxel_floor(replace(params, taxel_floor=None), idle)


@dataclass(eq=False)
class SearchResult:
    label: str
    units: np.ndarray
    candidates: list[Candidate]
    chosen: Candidate
    folds: str


def search(cache: StreamCache, touches: Touches, space: SearchSpace, units: np.ndarray, *, label: str,
           n_trials: int, seed: int, thresholds, max_contacts: int, n_folds: int = 5,
           tolerance: float = DEFAULT_TOLERANCE, progress: Callable[[], None] | None = None) -> SearchResult:
    """One search (Optuna, multi-objective TPE, ``seed``) scored on the touches ``units`` only (bool (N,)):
    their streams are segmented, the fitted state learnt from those streams' idle frames, and the live
    accuracy measured by ``inner_folds`` over those touches."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    streams = sorted(set(touches.stream[units].tolist()))
    folds, fold_kind = inner_folds(touches, units, n_folds, seed)
    candidates: list[Candidate] = []

    def objective(trial) -> tuple[float, float]:
        t0 = time.perf_counter()
        params = space.suggest(trial)
        sens, fs, cov = None, str(params.get("feature_set", "both")), params.get("covariance")
        try:
            sens, fs, cov = space.candidate(params)
            X, owner, counts, outside = segmented(cache, touches, streams, fitted(sens, cache, streams))
            match = match_scores(counts, outside, touches, units)
            silent = [touches.classes[k] for k in np.unique(touches.cls[units & (touches.cls >= 0)])
                      if not np.any(counts[units & (touches.cls == k)] > 0)]
            if silent:  # no model of every class can be trained on these settings
                raise ConfigError(f"no contact for any touch of {', '.join(silent)}")
            parts = [split_trials(X, owner, touches, units & (folds != f) & (folds >= 0), folds == f, fs, cov,
                                  thresholds, max_contacts) for f in np.unique(folds[folds >= 0])]
            live = live_summary(pool(parts), thresholds)
            error = ""
        except (ConfigError, BadInputError, np.linalg.LinAlgError) as exc:
            match, live, error = {"match": -math.inf}, {}, str(exc).splitlines()[0]
        c = Candidate(label, trial.number, dict(params), sens, fs, cov, match, live, time.perf_counter() - t0, error)
        candidates.append(c)
        if progress:
            progress()
        acc = c.accuracy
        return (c.match["match"] if np.isfinite(c.match["match"]) else -10.0, acc if np.isfinite(acc) else 0.0)

    sampler = optuna.samplers.TPESampler(seed=int(seed))
    study = optuna.create_study(directions=["maximize", "maximize"], sampler=sampler)
    study.optimize(objective, n_trials=int(n_trials), catch=())
    chosen = choose(candidates, tolerance)
    return SearchResult(label, units, candidates, chosen, fold_kind)


# ================================================================================================
# the nested calibration
# ================================================================================================
@dataclass(eq=False)
class CalibrationResult:
    """Everything ``calibrate`` measured: the nested estimate, its outer folds, every search's
    candidates and the final search (the settings written out)."""

    thresholds: tuple[float, ...]
    classes: tuple[str, ...]
    nested: dict
    outer: list[dict]
    searches: list[SearchResult]
    final: SearchResult | None
    space: SearchSpace
    settings: dict
    info: dict = field(default_factory=dict)

    @property
    def candidates(self) -> list[Candidate]:
        return [c for s in self.searches + ([self.final] if self.final else []) for c in s.candidates]

    def chosen_dict(self) -> dict | None:
        if self.final is None:
            return None
        c = self.final.chosen
        return {"sensation": c.sensation.to_dict(), "feature_set": c.feature_set,
                "features": list(FEATURE_SETS[c.feature_set]), "covariance": c.covariance, "params": c.params,
                "match": c.match, "live": c.live, "candidate": c.number}

    def to_dict(self, candidates: bool = True) -> dict:
        out = {"format": "touch-emotion/calibration", "thresholds": list(self.thresholds), "classes": list(self.classes),
               "chosen": self.chosen_dict(), "nested": self.nested, "outer_folds": self.outer,
               "selection": SELECTION_RULE, "space": self.space.to_dict(), "settings": self.settings, "info": self.info}
        if candidates:
            out["candidates"] = [c.to_dict() for c in self.candidates]
        return out


def calibrate(streams, *, mapping: dict[str, str] | None = None, n_trials: int = 50, seed: int = 0,
              thresholds=DEFAULT_THRESHOLDS, max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL, n_folds: int = 5,
              tolerance: float = DEFAULT_TOLERANCE, feature_sets=None, covariances=None, base: SensationParams | None = None,
              nested: bool = True, final: bool = True, progress=None, cache: StreamCache | None = None) -> CalibrationResult:
    """The nested calibration (module docstring) of labelled streams (``labelled.read_streams``).

    Args:
        mapping: native label -> touch class (None: the labels are the classes).
        n_trials: candidates per search (each outer fold's and the final one).
        seed: seed of the samplers (outer fold f: ``seed + 1 + f``; final: ``seed``) and stratified folds.
        thresholds: belief thresholds of the live protocol (scores and estimate).
        n_folds: stratified folds where there are no groups (outer and inner).
        tolerance: the match tolerance of the selection rule.
        feature_sets, covariances: restrict the searched ones.
        base: settings the candidates start from (default: the sources' own).
        nested, final: run the nested estimate / the final search.
        progress: a ``progress(label, total)`` factory returning a per-candidate callback.
    """
    from sessions.analysis.labelled import default_sensation

    t0 = time.perf_counter()
    thresholds = tuple(float(t) for t in thresholds)
    for th in thresholds:
        from perception.decision import check_threshold

        check_threshold(th)
    if int(n_trials) < 1:
        raise ConfigError(f"--trials must be >= 1, got {n_trials}")
    cache = cache or StreamCache(streams)
    touches = Touches.of(cache.streams, mapping)
    if int(np.sum(touches.cls >= 0)) == 0:
        raise ConfigError("calibrate: no labelled touch of an evaluated class (check --mapping)")
    base = base or default_sensation(cache.streams)
    space = SearchSpace.from_data(cache.frames, [s.windows for s in cache.streams], base, feature_sets, covariances)
    t_space = time.perf_counter() - t0
    groups = sorted(set(touches.group.tolist()))
    used = touches.cls >= 0
    if len(groups) >= 2:
        outer_fold = np.searchsorted(groups, touches.group)
        outer_kind = f"leave one group out ({len(groups)} groups)"
    else:
        outer_fold = stratified_folds(np.where(used, touches.cls, -1), n_folds, seed, strict=False)
        outer_kind = f"stratified {n_folds}-fold (one group: {groups[0]})"
    searches: list[SearchResult] = []
    outer: list[dict] = []
    parts = []
    if nested:
        for f in np.unique(outer_fold):
            test = outer_fold == f
            train = ~test
            held = sorted(set(touches.group[test].tolist()))
            label = f"outer {int(f) + 1}: without {', '.join(held)}" if len(groups) >= 2 else f"outer fold {int(f) + 1}"
            cb = progress(label, n_trials) if progress else None
            res = search(cache, touches, space, train, label=label, n_trials=n_trials, seed=seed + 1 + int(f),
                         thresholds=thresholds, max_contacts=max_contacts, n_folds=n_folds, tolerance=tolerance,
                         progress=cb)
            searches.append(res)
            c = res.chosen
            train_streams = sorted(set(touches.stream[train].tolist()))
            sens = fitted(c.sensation, cache, train_streams)  # learnt on the training groups only
            every = sorted(set(touches.stream[train | test].tolist()))
            X, owner, counts, outside = segmented(cache, touches, every, sens)
            rep = split_trials(X, owner, touches, train, test, c.feature_set, c.covariance, thresholds, max_contacts)
            parts.append(rep)
            test_streams = sorted(set(touches.stream[test].tolist()))
            outer.append({"fold": int(f), "held_out": held, "search": label, "inner_folds": res.folds,
                          "candidate": c.number, "sensation": c.sensation.to_dict(), "feature_set": c.feature_set,
                          "covariance": c.covariance, "inner_match": c.match, "inner_live": c.live,
                          "test_match": match_scores(counts, {i: outside[i] for i in test_streams}, touches, test),
                          "test_live": live_summary(rep, thresholds)})
    estimate = live_summary(pool(parts), thresholds) if nested else {}
    final_res = None
    if final:
        cb = progress("final: all groups", n_trials) if progress else None
        final_res = search(cache, touches, space, np.ones(len(touches.stream), bool), label="final", n_trials=n_trials,
                           seed=seed, thresholds=thresholds, max_contacts=max_contacts, n_folds=n_folds,
                           tolerance=tolerance, progress=cb)
    settings = {"trials_per_search": int(n_trials), "seed": int(seed), "sampler": "optuna TPESampler (multi-objective)",
                "outer": outer_kind, "tolerance": float(tolerance), "max_contacts": int(max_contacts),
                "folds_without_groups": int(n_folds), "groups": groups, "selection": SELECTION_RULE}
    info = {"timing": {"space_s": t_space, "total_s": time.perf_counter() - t0},
            "segmentations": cache.misses, "cache_hits": cache.hits, "touches": int(len(touches.stream)),
            "touches_used": int(used.sum())}
    return CalibrationResult(thresholds, touches.classes, estimate, outer, searches, final_res, space, settings, info)


def final_sensation(result: CalibrationResult, cache: StreamCache) -> SensationParams:
    """The final search's settings with any fitted state learnt on every stream."""
    return fitted(result.final.chosen.sensation, cache, range(len(cache.streams)))
