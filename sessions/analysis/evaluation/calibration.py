"""Calibration: a nested, grouped search of the sensation settings and the feature set on labelled
recordings (``touch-emotion calibrate``, ``evaluate --calibrate N``; protocol in docs/CALIBRATION.md).

A *candidate* is one set of sensation settings (``perception.sensation_settings.SensationParams``)
with one feature set (``constants.FEATURE_SETS``) and, where the model has them, one covariance estimator.
Its *scores* on a set of labelled touches:

- **contact match**: ``one`` = fraction of touches with exactly one contact, ``missed`` = fraction
  with none, ``outside`` = the false contacts a touch's window would hold (the rate of contacts in
  unlabelled time times the touch's length, ``match_scores``); ``match = one - missed - outside``
  (a split touch loses its "one", a missed touch costs twice: it gives no evidence at all);
- **live accuracy**: the live protocol in order (``repeated_in_order_trials``: the participant
  repeats the touch until the threshold) under grouped folds (leave one group out; stratified in
  recorded order, ``blocked_folds``, when the touches come from a single group), class-balanced, at
  each belief threshold, with the contacts per decision and the forced (undecided) trials.

**Selection** (one rule, ``choose``): the candidates whose match is within ``tolerance`` of the best
match of the search are eligible; on each of their segmentations every model the space holds
(feature set x covariance, ``space_models``) is scored by the one-contact class-balanced accuracy
over every contact of the inner held-out touches (``model_scores``, ``selection.choose_model`` on the
search's inner folds), and the best (segmentation, model) pair wins (ties: the earlier candidate,
then fewer features, then ml). Optuna's multi-objective TPE sampler (fixed seed) proposes the
candidates, maximising (match, live accuracy) together; a search pools ``SEARCH_RESTARTS``
independent studies (different seeds) before the choice, which one study's proposals made swing
from seed to seed. A candidate carries one model drawn with
its settings and its live accuracy rests on a few dozen trials: chosen by it, the outer folds'
picks on the realistic arrays ranged over five feature sets and the nested estimate lost 8.6 points
to the best setting set by hand; every model on the same segmentations, scored on every contact,
halves that gap (docs/CALIBRATION.md). The live protocol stays the reported estimate.

**Nesting**: the outer loop leaves one group out (stratified folds without groups); for each outer
fold a whole search runs on the remaining groups only (any fitted state, e.g. the per-taxel noise
floor ``fit_taxel_floor`` learnt from idle frames, fitted on them too) and its chosen candidate is
trained on them and tested on the held-out group. The reported estimate pools the outer folds'
trials. A last search on all groups gives the settings written out.

Modules: ``calibration_space`` (the space, from the data), ``calibration_streams`` (streams as arrays,
contacts per settings: the cost), ``calibration_scores`` (scores, selection), ``calibration_search``
(one search), this one (the nested searches, the held-out tests and the final choice).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS
from perception.errors import ConfigError
from perception.sensation_settings import SensationParams
from perception.decision import check_threshold
from sessions.analysis.evaluation.labelled_touches import default_sensation
from sessions.sources.recorded import read_recordings

from .folds import stratified_folds
from .calibration_scores import (
    DEFAULT_TOLERANCE,
    SELECTION_RULE,
    Candidate,
    live_summary,
    match_scores,
    pool,
    split_trials,
)
from .calibration_search import SEARCH_RESTARTS, SearchResult, search
from .calibration_space import SearchSpace
from .calibration_streams import StreamCache, Touches, fitted, segmented
from ..parallel import Engine, Task, worker_cache

#: Default belief thresholds of the search and of the estimate (``--threshold``).
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.9,)


def held_out_trials(
    cache: StreamCache,
    touches: Touches,
    train: np.ndarray,
    test: np.ndarray,
    sensation: SensationParams,
    feature_set: str,
    covariance: str | None,
    thresholds,
    max_contacts: int,
):
    """One choice tested as the outer loop tests it: ``sensation``'s fitted state (the taxel floor)
    learnt on the streams of the ``train`` touches only, the streams of ``train | test`` segmented
    with it, the model fitted on ``train`` and run live in order on ``test`` (bool (N,) each).
    Returns ``(split_trials report, per-touch contact counts (N,), outside contacts per stream)``."""
    sens = fitted(sensation, cache, sorted(set(touches.stream[train].tolist())))
    every = sorted(set(touches.stream[train | test].tolist()))
    X, owner, counts, outside = segmented(cache, touches, every, sens)
    rep = split_trials(X, owner, touches, train, test, feature_set, covariance, thresholds, max_contacts)
    return rep, counts, outside


@dataclass(frozen=True)
class StreamSource:
    """How a worker process reads the labelled streams itself (``sources.recorded.read_recordings``'s
    arguments; streams hold open readers, which do not travel between processes). ``cache()``
    reads them once per worker (``parallel.worker_cache``)."""

    paths: tuple[str, ...]
    dataset: str | None = None
    segments: str | None = None
    group_by: str | None = None

    def cache(self) -> "StreamCache":
        return worker_cache(
            ("calibrate-streams", self),
            lambda: StreamCache(
                read_recordings(list(self.paths), dataset=self.dataset, segments=self.segments, group_by=self.group_by)
            ),
        )


def _search_task(shared, units: np.ndarray, label: str, seed: int, opts: dict, progress=None):
    """One search as an engine task: (its ``SearchResult``, segmentations, cache hits); ``shared`` is
    (a ``StreamCache`` or the ``StreamSource`` a worker reads one from, ``Touches``, ``SearchSpace``)."""
    cache, touches, space = shared
    cache = cache.cache() if isinstance(cache, StreamSource) else cache
    m0, h0 = cache.misses, cache.hits
    total = opts["n_trials"] * opts.get("restarts", SEARCH_RESTARTS)
    total += len(space.start_points()) if opts.get("start_points") else 0
    cb = progress(label if label != "final" else "final: all groups", total) if progress else None
    res = search(cache, touches, space, units, label=label, seed=seed, progress=cb, **opts)
    return res, cache.misses - m0, cache.hits - h0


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
        return {
            "sensation": c.sensation.to_dict(),
            "feature_set": c.feature_set,
            "features": list(FEATURE_SETS[c.feature_set]),
            "covariance": c.covariance,
            "params": c.params,
            "match": c.match,
            "live": c.live,
            "candidate": c.number,
        }

    def to_dict(self, candidates: bool = True) -> dict:
        out = {
            "format": "touch-emotion/calibration",
            "thresholds": list(self.thresholds),
            "classes": list(self.classes),
            "chosen": self.chosen_dict(),
            "nested": self.nested,
            "outer_folds": self.outer,
            "selection": SELECTION_RULE,
            "space": self.space.to_dict(),
            "settings": self.settings,
            "info": self.info,
        }
        if candidates:
            out["candidates"] = [c.to_dict() for c in self.candidates]
        return out


def search_inputs(
    streams, mapping, *, cache: StreamCache | None = None, base=None, feature_sets=None, covariances=None
) -> tuple[StreamCache, Touches, SensationParams, SearchSpace]:
    """What every search over ``streams`` starts from (``calibrate`` and the scripts that study it):
    the stream cache, the labelled touches under ``mapping``, the base settings (the sources'
    default unless given) and the search space measured on the data."""
    cache = cache or StreamCache(streams)
    touches = Touches.of(cache.streams, mapping, idle_s=cache.idle_seconds())
    base = base or default_sensation(cache.streams)
    space = SearchSpace.from_data(cache.frames, [s.windows for s in cache.streams], base, feature_sets, covariances)
    return cache, touches, base, space


def calibrate(
    streams,
    *,
    mapping: dict[str, str] | None = None,
    n_trials: int = 50,
    seed: int = 0,
    thresholds=DEFAULT_THRESHOLDS,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    n_folds: int = 5,
    tolerance: float = DEFAULT_TOLERANCE,
    restarts: int = SEARCH_RESTARTS,
    start_points: bool = True,
    feature_sets=None,
    covariances=None,
    base: SensationParams | None = None,
    nested: bool = True,
    final: bool = True,
    progress=None,
    cache: StreamCache | None = None,
    engine=None,
    source: StreamSource | None = None,
) -> CalibrationResult:
    """The nested calibration (module docstring) of labelled streams (``sessions.sources.recorded.read_recordings``).

    Args:
        mapping: native label -> touch class (None: the labels are the classes).
        n_trials: candidates per study; a search (each outer fold's and the final one) pools
            ``restarts`` studies (``SEARCH_RESTARTS``), so ``restarts * n_trials`` candidates.
        seed: seed of the samplers (outer fold f: ``seed + 1 + f``; final: ``seed``) and stratified folds.
        thresholds: belief thresholds of the live protocol (scores and estimate).
        n_folds: stratified folds where there are no groups (outer and inner).
        tolerance: the match tolerance of the selection rule.
        start_points: each search also scores the space's start points (``SearchSpace.start_points``;
            on by default, docs/CALIBRATION.md "Start points").
        feature_sets, covariances: restrict the searched ones.
        base: settings the candidates start from (default: the sources' own).
        nested, final: run the nested estimate / the final search.
        progress: a ``progress(label, total)`` factory returning a per-candidate callback (used
            when the searches run in this process).
        engine: a ``sessions.analysis.parallel.Engine`` running the searches (outer folds and the
            final one, independent given their seeds) as parallel tasks; default this process, in order.
        source: where worker processes read ``streams`` from (required by a parallel ``engine``).
    """
    t0 = time.perf_counter()
    thresholds = tuple(float(t) for t in thresholds)
    for th in thresholds:
        check_threshold(th)
    if int(n_trials) < 1:
        raise ConfigError(f"--trials must be >= 1, got {n_trials}")
    cache, touches, base, space = search_inputs(
        streams, mapping, cache=cache, base=base, feature_sets=feature_sets, covariances=covariances
    )
    if int(np.sum(touches.cls >= 0)) == 0:
        raise ConfigError("calibrate: no labelled touch of an evaluated class (check --label-mapping)")
    t_space = time.perf_counter() - t0
    groups = sorted(set(touches.group.tolist()))
    used = touches.cls >= 0
    if len(groups) >= 2:
        outer_fold = np.searchsorted(groups, touches.group)
        outer_kind = f"leave one group out ({len(groups)} groups)"
    else:
        outer_fold = stratified_folds(np.where(used, touches.cls, -1), n_folds, seed, strict=False)
        outer_kind = f"stratified {n_folds}-fold (one group: {groups[0]})"
    # the searches (each outer fold's and the final one) are independent given their seeds: tasks of
    # ``engine`` (default this process, in order, with the progress bars)
    specs = []
    if nested:
        for f in np.unique(outer_fold):
            held = sorted(set(touches.group[outer_fold == f].tolist()))
            label = f"outer {int(f) + 1}: without {', '.join(held)}" if len(groups) >= 2 else f"outer fold {int(f) + 1}"
            specs.append((label, outer_fold != f, seed + 1 + int(f)))
    if final:
        specs.append(("final", np.ones(len(touches.stream), bool), seed))
    engine = engine or Engine()
    local = engine.backend == "serial"
    if not local and source is None:
        raise ConfigError("calibrate on parallel workers needs the streams' source (StreamSource) to read them there")
    opts = {
        "n_trials": n_trials,
        "thresholds": thresholds,
        "max_contacts": max_contacts,
        "n_folds": n_folds,
        "tolerance": tolerance,
        "restarts": int(restarts),
        "start_points": bool(start_points),
    }
    tasks = [
        Task(
            f"search-{i}", _search_task, (units, label, sd, opts, progress if local else None), cost=float(units.sum())
        )
        for i, (label, units, sd) in enumerate(specs)
    ]
    done = [r.value for r in engine.map(tasks, shared=(cache if local else source, touches, space))]
    if not local:  # the workers' own copies of the cache did these segmentations
        cache.misses += sum(d[1] for d in done)
        cache.hits += sum(d[2] for d in done)
    searched = [d[0] for d in done]
    final_res = searched.pop() if final else None
    searches: list[SearchResult] = []
    outer: list[dict] = []
    parts = []
    for f, res in zip(np.unique(outer_fold) if nested else [], searched):
        test = outer_fold == f
        train = ~test
        held = sorted(set(touches.group[test].tolist()))
        label = res.label
        searches.append(res)
        c = res.chosen
        rep, counts, outside = held_out_trials(
            cache, touches, train, test, c.sensation, c.feature_set, c.covariance, thresholds, max_contacts
        )
        parts.append(rep)
        test_streams = sorted(set(touches.stream[test].tolist()))
        outer.append(
            {
                "fold": int(f),
                "held_out": held,
                "search": label,
                "inner_folds": res.folds,
                "candidate": c.number,
                "sensation": c.sensation.to_dict(),
                "feature_set": c.feature_set,
                "covariance": c.covariance,
                "inner_match": c.match,
                "inner_live": c.live,
                "test_match": match_scores(counts, {i: outside[i] for i in test_streams}, touches, test),
                "test_live": live_summary(rep, thresholds),
            }
        )
    estimate = live_summary(pool(parts), thresholds) if nested else {}
    settings = {
        "trials_per_search": int(n_trials),
        "seed": int(seed),
        "sampler": "optuna TPESampler (multi-objective)",
        "restarts": int(restarts),
        "start_points": bool(start_points),
        "outer": outer_kind,
        "tolerance": float(tolerance),
        "max_contacts": int(max_contacts),
        "folds_without_groups": int(n_folds),
        "groups": groups,
        "selection": SELECTION_RULE,
    }
    info = {
        "timing": {"space_s": t_space, "total_s": time.perf_counter() - t0},
        "segmentations": cache.misses,
        "cache_hits": cache.hits,
        "touches": int(len(touches.stream)),
        "touches_used": int(used.sum()),
    }
    return CalibrationResult(thresholds, touches.classes, estimate, outer, searches, final_res, space, settings, info)


def final_sensation(result: CalibrationResult, cache: StreamCache) -> SensationParams:
    """The final search's settings with any fitted state learnt on every stream."""
    return fitted(result.final.chosen.sensation, cache, range(len(cache.streams)))
