"""Scores of a cross-validation: class-balanced accuracy, the interval over folds, feature percentiles."""

from __future__ import annotations

import numpy as np

from perception.constants import FEATURES
from perception.decision import confusion_counts


def fold_interval(values, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval of the mean of per-fold values (NaN when fewer than two folds)."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return float("nan"), float("nan")
    half = stats.t.ppf(0.5 + level / 2, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
    return float(max(0.0, v.mean() - half)), float(min(1.0, v.mean() + half))


def balanced_accuracy(y_true, y_pred, k: int) -> float:
    """Mean per-class recall over the classes present (undecided = wrong)."""
    m = confusion_counts(y_true, y_pred, k)
    n = m.sum(axis=1)
    present = n > 0
    return float(np.mean(np.diagonal(m)[present] / n[present])) if present.any() else float("nan")


def feature_ranges(X, y, classes, features=FEATURES) -> dict:
    """Per-class percentiles (10, 25, 50, 75, 90) and counts of contact features.

    ``X`` shape ``(N, d)`` in ``features`` order, ``y`` shape ``(N,)`` class indices.
    """
    X, y = np.asarray(X, float), np.asarray(y)
    out = {}
    for k, c in enumerate(classes):
        m = y == k
        out[c] = {"n": int(m.sum())}
        for j, f in enumerate(features):
            q = np.percentile(X[m, j], [10, 25, 50, 75, 90]) if m.any() else np.full(5, np.nan)
            out[c][f] = dict(zip(("p10", "p25", "p50", "p75", "p90"), map(float, q)))
    return out
