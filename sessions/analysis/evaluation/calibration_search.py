"""One search of a calibration (``calibration``'s protocol, docs/CALIBRATION.md): Optuna's
multi-objective TPE studies propose candidates (sensation settings, feature set, covariance) scored
on given labelled touches by their contact match and their live accuracy under inner folds; a
search pools ``SEARCH_RESTARTS`` studies before the selection rule (``calibration_scores.choose``),
which compares every model of the space on the eligible segmentations (``model_scores``) and
gives the chosen candidate that model (``with_model``)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from perception.errors import BadInputError, ConfigError
from perception.sensation_settings import SensationParams

from .calibration_scores import (
    DEFAULT_TOLERANCE,
    Candidate,
    choose,
    inner_folds,
    live_summary,
    match_scores,
    pool,
    split_trials,
)
from .calibration_space import SearchSpace
from .calibration_streams import StreamCache, Touches, fitted, segmented
from .selection import candidates as model_candidates, choose_model


#: Candidates Optuna's TPE sampler draws at random before it models the scores (Optuna's default).
TPE_STARTUP = 10
#: Independent TPE studies (restart r seeded ``seed + RESTART_SEED_STEP * r``) of ``n_trials`` each
#: that one search pools before the selection rule. The choice is the best of many noisy inner
#: scores, so which candidates one study happens to propose moves the nested estimate by 15 points
#: from seed to seed; two studies pooled raised grid-touch-dev's mean over calibrate seeds 0-9 and
#: kept the realistic arrays', where one study of twice the candidates did not (docs/CALIBRATION.md,
#: "Search restarts"). Restart 0 is the single study of before (same seed, same candidates).
SEARCH_RESTARTS = 2
RESTART_SEED_STEP = 1000


@dataclass(eq=False)
class SearchResult:
    label: str
    units: np.ndarray
    candidates: list[Candidate]
    chosen: Candidate
    folds: str


def search(
    cache: StreamCache,
    touches: Touches,
    space: SearchSpace,
    units: np.ndarray,
    *,
    label: str,
    n_trials: int,
    seed: int,
    thresholds,
    max_contacts: int,
    n_folds: int = 5,
    tolerance: float = DEFAULT_TOLERANCE,
    restarts: int = SEARCH_RESTARTS,
    start_points: bool = False,
    progress: Callable[[], None] | None = None,
) -> SearchResult:
    """One search scored on the touches ``units`` only (bool (N,)): their streams are segmented, the
    fitted state learnt from those streams' idle frames, and the live accuracy measured by
    ``inner_folds`` over those touches. ``restarts`` Optuna studies (multi-objective TPE; restart r
    seeded ``seed + RESTART_SEED_STEP * r``) of ``n_trials`` candidates each are pooled (restart r's
    candidates numbered from ``r * n_trials``, in that order) before ``choose`` (``SEARCH_RESTARTS``
    says why). With ``start_points`` the space's start points (``SearchSpace.start_points``) are scored as candidates
    too, after the studies (numbered from ``restarts * n_trials``; the studies' proposals are the
    same with or without them; ``calibrate`` asks for them, docs/CALIBRATION.md "Start points")."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    streams = sorted(set(touches.stream[units].tolist()))
    folds, fold_kind = inner_folds(touches, units, n_folds, seed)
    candidates: list[Candidate] = []

    def objective(trial, first: int) -> tuple[float, float]:
        t0 = time.perf_counter()
        params = space.suggest(trial)
        sens, fs, cov = None, str(params.get("feature_set", "both")), params.get("covariance")
        try:
            sens, fs, cov = space.candidate(params)
            X, owner, counts, outside = segmented(cache, touches, streams, fitted(sens, cache, streams))
            match = match_scores(counts, outside, touches, units)
            silent = [
                touches.classes[k]
                for k in np.unique(touches.cls[units & (touches.cls >= 0)])
                if not np.any(counts[units & (touches.cls == k)] > 0)
            ]
            if silent:  # no model of every class can be trained on these settings
                raise ConfigError(f"no contact for any touch of {', '.join(silent)}")
            live = _inner_live(X, owner, touches, units, folds, fs, cov, thresholds, max_contacts)
            error = ""
        except (ConfigError, BadInputError, np.linalg.LinAlgError) as exc:
            match, live, error = {"match": -math.inf}, {}, str(exc).splitlines()[0]
        c = Candidate(
            label, first + trial.number, dict(params), sens, fs, cov, match, live, time.perf_counter() - t0, error
        )
        candidates.append(c)
        if progress:
            progress()
        acc = c.accuracy
        return (c.match["match"] if np.isfinite(c.match["match"]) else -10.0, acc if np.isfinite(acc) else 0.0)

    if int(restarts) < 1:
        raise ConfigError(f"calibrate: restarts must be >= 1, got {restarts}")
    for r in range(int(restarts)):
        sampler = optuna.samplers.TPESampler(seed=int(seed) + RESTART_SEED_STEP * r, n_startup_trials=TPE_STARTUP)
        study = optuna.create_study(directions=["maximize", "maximize"], sampler=sampler)
        first = r * int(n_trials)
        study.optimize(lambda trial, first=first: objective(trial, first), n_trials=int(n_trials), catch=())
    # the space's start points, scored as candidates beside the studies (numbered after them; the
    # studies' own proposals unchanged); their own model the space's first, the rule scores every one
    model0 = space_models(space)[0]
    for i, point in enumerate(space.start_points() if start_points else []):
        fixed = {**point, "feature_set": model0[0], **({"covariance": model0[1]} if model0[1] else {})}
        objective(optuna.trial.FixedTrial(fixed, number=i), int(restarts) * int(n_trials))
    scored = lambda sens: model_scores(cache, touches, space, units, streams, folds, sens)  # noqa: E731
    try:
        source, fs, cov = choose(candidates, tolerance, scored)
    except ConfigError as exc:
        if n_trials > TPE_STARTUP:
            raise
        raise ConfigError(
            f"{exc}; {label}: all {len(candidates)} candidates ({restarts} studies of {n_trials}) were drawn "
            f"at random over the data's ranges (each Optuna TPE study's first {TPE_STARTUP} are its random "
            f"start-up), so give calibrate more than {TPE_STARTUP} (--candidates 20 or more)"
        ) from None
    chosen = with_model(source, fs, cov, cache, touches, units, streams, folds, thresholds, max_contacts)
    chosen.chosen = True
    if chosen not in candidates:
        candidates.append(chosen)
    return SearchResult(label, units, candidates, chosen, fold_kind)


def space_models(space: SearchSpace) -> list[tuple[str, str | None]]:
    """The (feature set, covariance) pairs the space searches, in ``selection.candidates`` order."""
    dims = {d.name: d.choices for d in space.dims}
    return model_candidates(dims.get("feature_set", ("both",)), dims.get("covariance", (None,)))


def model_scores(
    cache: StreamCache,
    touches: Touches,
    space: SearchSpace,
    units: np.ndarray,
    streams: list[int],
    folds: np.ndarray,
    sens: SensationParams,
) -> list[tuple[tuple[str, str | None], float]]:
    """Every model of the space on the segmentation of ``sens``: its one-contact class-balanced
    accuracy over every contact of the inner held-out touches (``selection.choose_model`` on the
    search's inner folds), in tie-break order. A candidate carries one model drawn with its
    settings, scored by a few dozen live trials; compared on one segmentation and every contact the
    models are told apart far less noisily (docs/CALIBRATION.md, "Selection")."""
    pairs = space_models(space)
    X, owner, _, _ = segmented(cache, touches, streams, fitted(sens, cache, streams))
    c_cls = touches.cls[owner] if len(owner) else np.zeros(0, np.int64)
    keep = units[owner] & (c_cls >= 0) & (folds[owner] >= 0) if len(owner) else np.zeros(0, bool)
    if len(set(c_cls[keep].tolist())) < 2 or len(np.unique(folds[owner][keep])) < 2:
        return []
    f = folds[owner][keep]
    _, _, scores = choose_model(X[keep], c_cls[keep], owner[keep], len(touches.classes), folds=f, models=pairs)
    return [(pair, scores[f"{pair[0]}/{pair[1]}"]) for pair in pairs]


def _inner_live(X, owner, touches: Touches, units, folds, feature_set, covariance, thresholds, max_contacts) -> dict:
    """Live in-order scores per threshold of one model on one segmentation, over the inner folds of ``units``."""
    parts = [
        split_trials(
            X,
            owner,
            touches,
            units & (folds != f) & (folds >= 0),
            folds == f,
            feature_set,
            covariance,
            thresholds,
            max_contacts,
        )
        for f in np.unique(folds[folds >= 0])
    ]
    return live_summary(pool(parts), thresholds)


def with_model(
    source: Candidate,
    feature_set: str,
    covariance: str | None,
    cache: StreamCache,
    touches: Touches,
    units: np.ndarray,
    streams: list[int],
    folds: np.ndarray,
    thresholds,
    max_contacts: int,
) -> Candidate:
    """``source`` itself when it has that model, else a new ``Candidate`` with its settings and that
    model (``model_from``: ``source``'s number), its live scores measured on the same inner folds."""
    if (feature_set, covariance) == (source.feature_set, source.covariance):
        return source
    t0 = time.perf_counter()
    X, owner, _, _ = segmented(cache, touches, streams, fitted(source.sensation, cache, streams))
    params = {**source.params, "feature_set": feature_set, **({"covariance": covariance} if covariance else {})}
    return Candidate(
        source.search,
        source.number,
        params,
        source.sensation,
        feature_set,
        covariance,
        source.match,
        _inner_live(X, owner, touches, units, folds, feature_set, covariance, thresholds, max_contacts),
        time.perf_counter() - t0,
        eligible=True,
        model_scores=source.model_scores,
        model_from=source.number,
    )
