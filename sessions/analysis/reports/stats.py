"""Summary statistics of recorded trials.

Input: trial records in the ``trials.jsonl`` format (see docs/ARCHITECTURE.md), optionally with a
``participant`` key added by the loader. Output: plain rows (lists of dicts) ready for any writer.

Conventions, stated once:
- accuracy = correct / instructed trials; a forced (undecided) trial counts as incorrect, it is
  never dropped silently. ``accuracy_decided`` gives the rate over decided trials only.
- confusion matrices: rows = instructed class, columns = decided class plus ``undecided``.
- decision time: over decided (not forced) trials, in contacts (``contacts_used``) and seconds
  (``t - t_start``, source clock).
- confidence intervals: Wilson score interval (scipy), 95 % unless told otherwise.
- speed-accuracy: accuracy against the expected cost of a trial (contacts and seconds over every
  instructed trial, forced ones included) per threshold, pooled and per participant.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math

import numpy as np

from perception.constants import N_CLASSES, PAPER_ROBOT_ACCURACY, PAPER_TRIALS_PER_TOUCH, TOUCH_CLASSES
from perception.decision import confusion_counts

UNDECIDED = "undecided"
#: Thresholds are compared after rounding to this many decimals (0.3 vs 0.30000000000000004).
THRESHOLD_DECIMALS = 6


def is_flagged(r: dict) -> str | None:
    """``"forced"``, ``"misclassified"`` or None for a journal record."""
    if r.get("forced") or r.get("decided") is None:
        return "forced"
    if r.get("instructed") is not None and r.get("decided") != r.get("instructed"):
        return "misclassified"
    return None


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``; ``(nan, nan)`` when n == 0."""
    if n == 0:
        return float("nan"), float("nan")
    # scipy.stats.binomtest(k, n).proportion_ci(confidence, method="wilson"), its arithmetic step by
    # step (scipy.stats._binomtest._binom_wilson_conf_int, two-sided, no correction): importing
    # scipy.stats cost every report, export and evaluation ~0.8 s of CPU; scipy.special is ~0.2 s.
    from scipy.special import ndtri

    k, n = int(k), int(n)
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"k ({k}) must be in 0..n ({n})")
    if not (0 <= confidence <= 1):
        raise ValueError(f"confidence_level ({confidence}) must be in the interval [0, 1].")
    p = k / n
    z = ndtri(0.5 + 0.5 * confidence)
    denom = 2 * (n + z**2)
    center = (2 * n * p + z**2) / denom
    delta = z / denom * math.sqrt(4 * n * p * (1 - p) + z**2)
    lo = 0.0 if k == 0 else center - delta
    hi = 1.0 if k == n else center + delta
    return float(lo), float(hi)


def _class_index(name: str | None, classes: Sequence[str] = TOUCH_CLASSES) -> int:
    if name is None:
        return -1
    try:
        return classes.index(name)
    except ValueError:
        return -2  # a label we do not know; kept apart from "none"


@dataclass(frozen=True, eq=False)
class TrialArrays:
    """Columns of N trials (one row per journal line).

    Attributes:
        session_id, participant: shape (N,) object (str; participant may be None).
        trial: (N,) int64 trial number. threshold: (N,) float64, rounded.
        instructed, decided: (N,) int64 class index into the classes of ``from_records``
            (``TOUCH_CLASSES`` by default); -1 = none (not instructed / undecided), -2 = a label
            outside them.
        forced, correct: (N,) bool. confidence: (N,) float64.
        contacts_used: (N,) int64. seconds: (N,) float64, ``t - t_start`` in s.
    """

    session_id: np.ndarray
    participant: np.ndarray
    trial: np.ndarray
    threshold: np.ndarray
    instructed: np.ndarray
    decided: np.ndarray
    forced: np.ndarray
    correct: np.ndarray
    confidence: np.ndarray
    contacts_used: np.ndarray
    seconds: np.ndarray

    @classmethod
    def from_records(cls, records: Iterable[dict], classes: Sequence[str] = TOUCH_CLASSES) -> "TrialArrays":
        """``classes``: the labels the class indices refer to; the four touch types of a session by
        default, a data set's own labels for an evaluation of them (``evaluate --classes all``)."""
        rows = list(records)
        classes = tuple(classes)
        instructed = np.array([_class_index(r.get("instructed"), classes) for r in rows], dtype=np.int64)
        decided = np.array([_class_index(r.get("decided"), classes) for r in rows], dtype=np.int64)
        forced = np.array([bool(r.get("forced")) for r in rows], dtype=bool)
        # correct is recomputed from the labels so a journal line and its numbers cannot disagree
        # (perception.decision.is_correct, over columns; an unknown label is never correct)
        correct = (instructed >= 0) & (decided == instructed) & ~forced
        return cls(
            session_id=np.array([r.get("session_id") for r in rows], dtype=object),
            participant=np.array([r.get("participant") for r in rows], dtype=object),
            trial=np.array([int(r["trial"]) for r in rows], dtype=np.int64),
            threshold=np.round(np.array([float(r["threshold"]) for r in rows], dtype=np.float64), THRESHOLD_DECIMALS),
            instructed=instructed,
            decided=decided,
            forced=forced,
            correct=correct,
            confidence=np.array([float(r.get("confidence", np.nan)) for r in rows], dtype=np.float64),
            contacts_used=np.array([int(r.get("contacts_used", 0)) for r in rows], dtype=np.int64),
            seconds=np.array([float(r["t"]) - float(r["t_start"]) for r in rows], dtype=np.float64),
        )

    def __len__(self) -> int:
        return len(self.trial)

    def subset(self, mask: np.ndarray) -> "TrialArrays":
        return TrialArrays(**{k: v[mask] for k, v in self.__dict__.items()})

    def thresholds(self) -> list[float]:
        return sorted({float(t) for t in self.threshold})


def _nan_to_none(x: float) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def accuracy_rows(tr: TrialArrays, confidence: float = 0.95) -> list[dict]:
    """One row per threshold: trials, correct, accuracy with Wilson CI, forced, the paper's figure."""
    rows = []
    for th in tr.thresholds():
        sel = tr.subset((tr.threshold == th) & (tr.instructed >= 0))
        n, k = len(sel), int(sel.correct.sum())
        n_dec = int((~sel.forced).sum())
        lo, hi = wilson_interval(k, n, confidence)
        paper = PAPER_ROBOT_ACCURACY.get(th)
        acc = k / n if n else float("nan")
        rows.append(
            {
                "threshold": th,
                "trials": n,
                "correct": k,
                "accuracy": _nan_to_none(acc),
                "ci_low": _nan_to_none(lo),
                "ci_high": _nan_to_none(hi),
                "ci_level": confidence,
                "decided": n_dec,
                "forced": n - n_dec,
                "accuracy_decided": _nan_to_none(k / n_dec if n_dec else float("nan")),
                "paper_accuracy": paper,
                "paper_trials": PAPER_TRIALS_PER_TOUCH * N_CLASSES if paper is not None else None,
                "difference_vs_paper": _nan_to_none(acc - paper) if paper is not None and n else None,
            }
        )
    return rows


def confusion_matrix(tr: TrialArrays, threshold: float) -> np.ndarray:
    """Counts, shape (K, K + 1): rows instructed class, columns decided class then undecided."""
    sel = tr.subset((tr.threshold == threshold) & (tr.instructed >= 0))
    return confusion_counts(sel.instructed, np.where(sel.forced, -1, sel.decided), N_CLASSES)


def confusion_fraction(counts: np.ndarray) -> np.ndarray:
    """Row-normalised fractions (0..1, like every accuracy here) of a confusion matrix (NaN for a
    class never instructed)."""
    totals = counts.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(totals > 0, counts / totals, np.nan)


def confusion_rows(tr: TrialArrays) -> list[dict]:
    """Long-format confusion: threshold, instructed, decided, count, fraction (0..1 of the instructed row)."""
    cols = list(TOUCH_CLASSES) + [UNDECIDED]
    rows = []
    for th in tr.thresholds():
        counts = confusion_matrix(tr, th)
        frac = confusion_fraction(counts)
        for i, ins in enumerate(TOUCH_CLASSES):
            for j, dec in enumerate(cols):
                rows.append(
                    {
                        "threshold": th,
                        "instructed": ins,
                        "decided": dec,
                        "count": int(counts[i, j]),
                        "fraction": _nan_to_none(frac[i, j]),
                    }
                )
    return rows


def per_class_rows(tr: TrialArrays) -> list[dict]:
    """Precision and recall per class and threshold (forced trials count against recall)."""
    rows = []
    for th in tr.thresholds():
        counts = confusion_matrix(tr, th)
        for i, cls in enumerate(TOUCH_CLASSES):
            tp = int(counts[i, i])
            instructed = int(counts[i].sum())
            decided_as = int(counts[:, i].sum())
            rows.append(
                {
                    "threshold": th,
                    "class": cls,
                    "instructed": instructed,
                    "decided_as": decided_as,
                    "true_positive": tp,
                    "forced": int(counts[i, N_CLASSES]),
                    "precision": tp / decided_as if decided_as else None,
                    "recall": tp / instructed if instructed else None,
                }
            )
    return rows


def _describe(x: np.ndarray, prefix: str) -> dict:
    if len(x) == 0:
        return {f"{prefix}_{s}": None for s in ("mean", "sd", "median", "min", "max")}
    return {
        f"{prefix}_mean": float(np.mean(x)),
        f"{prefix}_sd": float(np.std(x, ddof=1)) if len(x) > 1 else 0.0,
        f"{prefix}_median": float(np.median(x)),
        f"{prefix}_min": float(np.min(x)),
        f"{prefix}_max": float(np.max(x)),
    }


def decision_time_rows(tr: TrialArrays) -> list[dict]:
    """Decision time per threshold and instructed class (and ``all``), decided trials only."""
    rows = []
    for th in tr.thresholds():
        at = tr.subset(tr.threshold == th)
        groups: list[tuple[str, np.ndarray]] = [(c, at.instructed == i) for i, c in enumerate(TOUCH_CLASSES)]
        groups.append(("all", np.ones(len(at), dtype=bool)))
        for name, mask in groups:
            g = at.subset(mask)
            dec = g.subset(~g.forced)
            row = {"threshold": th, "class": name, "trials": len(g), "decided": len(dec), "forced": int(g.forced.sum())}
            row.update(_describe(dec.contacts_used.astype(np.float64), "contacts"))
            row.update(_describe(dec.seconds, "seconds"))
            rows.append(row)
    return rows


def _accuracy_cells(g: TrialArrays, confidence: float) -> dict:
    """A group of instructed trials' ``trials``, ``correct``, ``accuracy`` (forced = incorrect; None
    for no trial) with its Wilson interval ``ci_low`` / ``ci_high``, and ``forced``."""
    n, k = len(g), int(g.correct.sum())
    lo, hi = wilson_interval(k, n, confidence)
    return {
        "trials": n,
        "correct": k,
        "accuracy": k / n if n else None,
        "ci_low": _nan_to_none(lo),
        "ci_high": _nan_to_none(hi),
        "forced": int(g.forced.sum()),
    }


def participant_rows(tr: TrialArrays, confidence: float = 0.95) -> list[dict]:
    """Accuracy, forced trials and decision time per participant and threshold."""
    rows = []
    names = sorted({p for p in tr.participant if p is not None}) + (
        [None] if any(p is None for p in tr.participant) else []
    )
    for p in names:
        mine = tr.subset(np.array([q == p for q in tr.participant], dtype=bool))
        for th in mine.thresholds():
            g = mine.subset((mine.threshold == th) & (mine.instructed >= 0))
            dec = g.subset(~g.forced)
            rows.append(
                {
                    "participant": p if p is not None else "(unknown)",
                    "threshold": th,
                    "sessions": len(set(g.session_id)),
                    **_accuracy_cells(g, confidence),
                    "contacts_mean": float(dec.contacts_used.mean()) if len(dec) else None,
                    "seconds_mean": float(dec.seconds.mean()) if len(dec) else None,
                }
            )
    return rows


def speed_accuracy_rows(tr: TrialArrays, confidence: float = 0.95) -> list[dict]:
    """The speed-accuracy trade-off of the belief threshold, pooled and per participant.

    One row per (participant, threshold), ``participant = "all"`` for the pooled rows (first):
    accuracy (forced = incorrect) with its Wilson interval, and the *expected* cost of a trial at
    that threshold over every instructed trial, decided or forced (a forced trial costs what it
    took to give up): ``contacts_mean`` and ``seconds_mean`` (``t - t_start``, source clock).
    """
    groups: list[tuple[str, np.ndarray]] = [("all", np.ones(len(tr), dtype=bool))]
    names = sorted({p for p in tr.participant if p is not None})
    if len(names) > 1 or any(p is None for p in tr.participant):
        groups += [(p, np.array([q == p for q in tr.participant], dtype=bool)) for p in names]
    rows = []
    for name, mask in groups:
        mine = tr.subset(mask & (tr.instructed >= 0))
        for th in mine.thresholds():
            g = mine.subset(mine.threshold == th)
            rows.append(
                {
                    "participant": name,
                    "threshold": th,
                    **_accuracy_cells(g, confidence),
                    "contacts_mean": float(g.contacts_used.mean()),
                    "seconds_mean": _nan_to_none(float(np.nanmean(g.seconds))) if len(g) else None,
                }
            )
    return rows


def target_thresholds(rows: Sequence[dict], target: float, key: str = "seconds_mean") -> list[dict]:
    """Per participant (and ``all``) of ``speed_accuracy_rows``: the threshold whose accuracy
    reaches ``target`` (0..1) at the least expected ``key`` (seconds, or ``contacts_mean``); a
    participant no threshold brings to the target gets ``threshold = None`` and its best accuracy."""
    out = []
    for name in dict.fromkeys(r["participant"] for r in rows):
        mine = [r for r in rows if r["participant"] == name and r["accuracy"] is not None]
        ok = [r for r in mine if r["accuracy"] >= target and r.get(key) is not None]
        if ok:
            best = min(ok, key=lambda r: (r[key], r["threshold"]))
            out.append(
                {
                    "participant": name,
                    "target_accuracy": target,
                    "threshold": best["threshold"],
                    "accuracy": best["accuracy"],
                    "contacts_mean": best["contacts_mean"],
                    "seconds_mean": best["seconds_mean"],
                    "reached": True,
                }
            )
        elif mine:
            best = max(mine, key=lambda r: r["accuracy"])
            out.append(
                {
                    "participant": name,
                    "target_accuracy": target,
                    "threshold": None,
                    "accuracy": best["accuracy"],
                    "contacts_mean": None,
                    "seconds_mean": None,
                    "reached": False,
                    "best_threshold": best["threshold"],
                }
            )
    return out


def summarise(records: Sequence[dict], confidence: float = 0.95) -> dict:
    """Every statistic of a set of trial records, as JSON-ready rows.

    Returns a dict with ``counts`` (trials, instructed, forced, uninstructed, unknown labels),
    ``accuracy``, ``per_class``, ``confusion`` (long rows), ``confusion_matrices`` (threshold ->
    counts and row fractions, K x (K+1), rows instructed), ``decision_time`` and ``participants``.
    Every proportion is a fraction 0..1; ``difference_vs_paper`` is ours minus the paper's, a
    fraction too (shown in percentage points, ``pp``).
    """
    tr = TrialArrays.from_records(records)
    matrices = {}
    for th in tr.thresholds():
        counts = confusion_matrix(tr, th)
        matrices[f"{th:g}"] = {
            "threshold": th,
            "rows": list(TOUCH_CLASSES),
            "columns": list(TOUCH_CLASSES) + [UNDECIDED],
            "counts": counts.tolist(),
            "fraction": [[_nan_to_none(v) for v in r] for r in confusion_fraction(counts)],
        }
    return {
        "counts": {
            "trials": len(tr),
            "instructed": int((tr.instructed >= 0).sum()),
            "uninstructed": int((tr.instructed == -1).sum()),
            "unknown_labels": int(((tr.instructed == -2) | (tr.decided == -2)).sum()),
            "decided": int((~tr.forced).sum()),
            "forced": int(tr.forced.sum()),
            "correct": int(tr.correct.sum()),
        },
        "classes": list(TOUCH_CLASSES),
        "accuracy": accuracy_rows(tr, confidence),
        "per_class": per_class_rows(tr),
        "confusion": confusion_rows(tr),
        "confusion_matrices": matrices,
        "decision_time": decision_time_rows(tr),
        "participants": participant_rows(tr, confidence),
        "speed_accuracy": speed_accuracy_rows(tr, confidence),
    }
