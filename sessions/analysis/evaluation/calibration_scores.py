"""Scores of a calibration candidate (contact match, live accuracy over inner folds) and the selection
rule (``choose``); definitions in ``sessions.analysis.evaluation.calibration``'s docstring and
docs/CALIBRATION.md."""

from __future__ import annotations


import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from perception.constants import FEATURE_SETS, FEATURES
from perception.errors import ConfigError
from perception.model import TouchModel, feature_set_transform
from perception.sensation_settings import SensationParams

from .folds import blocked_folds, grouped_folds
from .calibration_streams import Touches
from .in_order import RepeatedInOrderResults, repeated_in_order_trials
from ..reports.sequential import threshold_key
from ..reports.stats import wilson_interval


#: Default match tolerance of the selection rule (fraction of touches).
DEFAULT_TOLERANCE = 0.1
#: What the selection rule is, for reports and the model file.
SELECTION_RULE = (
    "candidates whose contact match (one - missed - outside) is within the tolerance of the best "
    "match of the search; on each of their segmentations every model (feature set x covariance) the "
    "space holds is scored by the one-contact class-balanced accuracy over every inner held-out "
    "contact; the best (segmentation, model) pair wins (ties: the earlier candidate, then fewer "
    "features, then ml)"
)


def match_scores(counts: np.ndarray, outside: dict, touches: Touches, units: np.ndarray) -> dict:
    """Contact match over the touches ``units`` (bool (N,)). ``outside`` is the number of false
    contacts a touch's window would hold: each stream's rate of contacts in its unlabelled time (per
    second) times the length of its touches among ``units``, per touch. In a session the robot
    listens only during trials, so contacts between touches reach a decision only as far as they
    would fall inside one; and unlabelled time may hold real, unlabelled touching (a real grid's
    hugs and grabs), which counted one for one punished every setting that saw it. Without the
    streams' unlabelled time (``touches.idle_s`` None or 0) a stream's outside contacts count in
    proportion to its touches among ``units``."""
    n = int(units.sum())
    if n == 0:
        return {"one": float("nan"), "missed": float("nan"), "outside": float("nan"), "match": -math.inf}
    c = counts[units]
    out = 0.0
    for i, k in outside.items():
        mine = units & (touches.stream == i)
        if touches.idle_s is not None and touches.seconds is not None and touches.idle_s[i] > 0:
            out += k / touches.idle_s[i] * float(touches.seconds[mine].sum())
        else:
            out += k * int(mine.sum()) / max(int(np.sum(touches.stream == i)), 1)
    one, missed, outside_rate = float(np.mean(c == 1)), float(np.mean(c == 0)), out / n
    return {"one": one, "missed": missed, "outside": outside_rate, "match": one - missed - outside_rate}


def _model(feature_set: str, covariance: str | None, classes) -> TouchModel:
    kw = {} if covariance is None else {"covariance": covariance}
    return TouchModel(
        FEATURE_SETS[feature_set], 1e-3, tuple(classes), transform=feature_set_transform(feature_set), **kw
    )


def split_trials(
    X,
    owner,
    touches: Touches,
    train: np.ndarray,
    test: np.ndarray,
    feature_set: str,
    covariance: str | None,
    thresholds,
    max_contacts: int,
) -> RepeatedInOrderResults | None:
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
    return repeated_in_order_trials(
        touch_ll, touches.cls[test_touches], thresholds, int(max_contacts), k, touches.group[test_touches]
    )


def pool(results: list[RepeatedInOrderResults]) -> RepeatedInOrderResults | None:
    """Repeated in-order trials of several folds as one result."""
    results = [r for r in results if r is not None]
    if not results:
        return None
    r0 = results[0]
    return RepeatedInOrderResults(
        thresholds=r0.thresholds,
        true=np.concatenate([r.true for r in results]),
        k=r0.k,
        **{
            a: np.concatenate([getattr(r, a) for r in results], axis=1)
            for a in ("started", "decided", "contacts", "touches", "ran_out")
        },
    )


def live_summary(rep: RepeatedInOrderResults | None, thresholds) -> dict[str, dict]:
    """Per threshold (``threshold_key``): class-balanced accuracy, plain accuracy with its Wilson
    interval, trials, contacts and touches per decision, forced trials (count and fraction)."""
    out = {}
    for h, thr in enumerate(thresholds):
        if rep is None or rep.trials[h] == 0:
            out[threshold_key(thr)] = {
                "threshold": float(thr),
                "trials": 0,
                "accuracy": float("nan"),
                "balanced_accuracy": float("nan"),
                "ci_wilson": [float("nan")] * 2,
                "contacts_per_decision": float("nan"),
                "touches_per_decision": float("nan"),
                "forced": 0,
                "forced_fraction": float("nan"),
            }
            continue
        s = rep.started[h]
        n = int(s.sum())
        ok = int(np.sum(rep.decided[h][s] == rep.true[s]))
        lo, hi = wilson_interval(ok, n)
        out[threshold_key(thr)] = {
            "threshold": float(thr),
            "trials": n,
            "correct": ok,
            "accuracy": ok / n,
            "ci_wilson": [lo, hi],
            "balanced_accuracy": float(rep.accuracy[h]),
            "contacts_per_decision": float(rep.mean_contacts[h]),
            "touches_per_decision": float(rep.mean_touches[h]),
            "forced": int(rep.forced[h]),
            "forced_fraction": int(rep.forced[h]) / n,
        }
    return out


def inner_folds(touches: Touches, units: np.ndarray, n_folds: int, seed: int) -> tuple[np.ndarray, str]:
    """Folds over the touches ``units`` (-1 elsewhere): leave one group out when they hold two or more
    groups, else stratified in recorded order (``blocked_folds``: each class's touches cut into
    contiguous runs; ``n_folds``, at most the smallest class count, at least 2). ``seed`` is unused
    by both (kept for the signature of the searches)."""
    folds = np.full(len(units), -1, np.int64)
    idx = np.flatnonzero(units & (touches.cls >= 0))
    groups = touches.group[idx]
    if len(set(groups.tolist())) >= 2:
        folds[idx] = grouped_folds(groups)
        return folds, "grouped"
    counts = np.bincount(touches.cls[idx], minlength=len(touches.classes))
    k = max(2, min(int(n_folds), int(counts[counts > 0].min()) if (counts > 0).any() else 2))
    folds[idx] = blocked_folds(touches.cls[idx], k)  # touches are in recorded order (stream, then time)
    return folds, f"stratified {k}-fold in recorded order"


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
    #: ``choose``: the inner one-contact accuracy of every model on this candidate's segmentation
    #: ({"<set>/<cov>": accuracy}; eligible candidates only); ``model_from``: the candidate whose
    #: settings it took with another model (``calibration.with_model``; None: proposed by the sampler)
    model_scores: dict | None = None
    model_from: int | None = None

    @property
    def accuracy(self) -> float:
        vals = [v["balanced_accuracy"] for v in self.live.values()]
        return float(np.mean(vals)) if vals and all(np.isfinite(vals)) else -math.inf

    def row(self) -> dict:
        """A flat row for the candidates table / CSV."""
        r = {
            "search": self.search,
            "candidate": self.number,
            "chosen": self.chosen,
            "eligible": self.eligible,
            "model_from": "" if self.model_from is None else self.model_from,
            "feature_set": self.feature_set,
            "covariance": self.covariance or "",
            "one": self.match.get("one"),
            "missed": self.match.get("missed"),
            "outside": self.match.get("outside"),
            "match": self.match.get("match"),
        }
        for key, v in self.live.items():
            r[f"accuracy@{key}"] = v["balanced_accuracy"]
            r[f"contacts@{key}"] = v["contacts_per_decision"]
            r[f"forced@{key}"] = v["forced_fraction"]
        s = self.sensation
        if s is not None:
            r.update(
                deadband=s.deadband,
                onset=s.onset,
                offset=s.offset,
                min_frames=s.min_frames,
                spike_filter=s.spike_filter,
                baseline_tau_s=s.baseline_tau_s,
            )
            for name in ("baseline_mode", "release_frames", "min_taxels", "floor_quantile", "hot_fraction"):
                if hasattr(s, name):
                    r[name] = getattr(s, name)
        r["seconds"] = self.seconds
        r["error"] = self.error
        return r

    def to_dict(self) -> dict:
        return {
            "search": self.search,
            "number": self.number,
            "params": self.params,
            "sensation": None if self.sensation is None else self.sensation.to_dict(),
            "feature_set": self.feature_set,
            "covariance": self.covariance,
            "match": self.match,
            "live": self.live,
            "seconds": self.seconds,
            "error": self.error,
            "chosen": self.chosen,
            "eligible": self.eligible,
            "model_scores": self.model_scores,
            "model_from": self.model_from,
        }


def choose(
    candidates: list[Candidate],
    tolerance: float = DEFAULT_TOLERANCE,
    model_scores: Callable[[SensationParams], list[tuple[tuple[str, str | None], float]]] | None = None,
) -> tuple[Candidate, str, str | None]:
    """The selection rule (module docstring) over one search's candidates; marks ``eligible`` and
    fills each eligible candidate's ``model_scores``.

    1. the match filter: the candidates whose match is within ``tolerance`` of the best match;
    2. on each of their segmentations (distinct settings, in candidate order) every model scored by
       ``model_scores(settings)``: ``((feature set, covariance), inner one-contact accuracy)`` pairs
       in tie-break order (fewer features first); the best (segmentation, model) pair wins, ties to
       the earlier candidate, then the earlier model. Without ``model_scores`` each candidate's own
       model is its only one, scored by its live accuracy.

    Returns ``(candidate whose settings win, feature set, covariance)``.
    """
    ok = [c for c in candidates if not c.error and np.isfinite(c.match.get("match", -math.inf))]
    if not ok:
        reasons = sorted({c.error for c in candidates if c.error})
        raise ConfigError(
            "calibrate: no candidate could be scored" + (f" ({'; '.join(reasons[:3])})" if reasons else "")
        )
    best = max(c.match["match"] for c in ok)
    eligible = [c for c in ok if c.match["match"] >= best - tolerance]
    seen: dict = {}
    options = []  # (score, -candidate order, -model order, candidate, feature set, covariance)
    for i, c in enumerate(eligible):
        c.eligible = True
        if model_scores is None:
            options.append((c.accuracy, -i, 0, c, c.feature_set, c.covariance))
            continue
        if c.sensation not in seen:
            seen[c.sensation] = (c, model_scores(c.sensation))
        first, scored = seen[c.sensation]
        c.model_scores = {f"{fs}/{cov}": v for (fs, cov), v in scored}
        if first is c:
            options += [(v, -i, -j, c, fs, cov) for j, ((fs, cov), v) in enumerate(scored)]
    if not options:
        options = [(c.accuracy, -i, 0, c, c.feature_set, c.covariance) for i, c in enumerate(eligible)]
    _, _, _, winner, fs, cov = max(options, key=lambda o: o[:3])
    return winner, fs, cov
