"""Choosing a feature set and covariance estimator inside a training fold (``evaluate --features
auto``): the outer test touches are never seen by the choice.

The candidates are every ``constants.FEATURE_SETS`` entry x ``perception.model.COVARIANCES``. Each
is scored by an inner stratified k-fold over the *training* touches (every contact goes with its
touch): the class-balanced accuracy of the one-contact Gaussian decision on the inner held-out
contacts. The best score wins; ties go to the earlier candidate (fewer features first, then ml),
so the choice is deterministic.
"""

from __future__ import annotations

import numpy as np

from perception.constants import FEATURE_SETS, FEATURES
from perception.model import COVARIANCES, TouchModel

from .folds import stratified_folds
from .scores import balanced_accuracy

#: Inner folds of the choice.
INNER_FOLDS = 3


def candidates() -> list[tuple[str, str]]:
    """(feature set, covariance) pairs in tie-break order: fewer features first, then ``COVARIANCES`` order."""
    sets = sorted(FEATURE_SETS, key=lambda fs: (len(FEATURE_SETS[fs]), list(FEATURE_SETS).index(fs)))
    return [(fs, cov) for fs in sets for cov in COVARIANCES]


def choose_model(
    X, y, touch, k: int, *, regularisation: float = 1e-3, seed: int = 0, n_folds: int = INNER_FOLDS
) -> tuple[str, str, dict[str, float]]:
    """The best (feature set, covariance) on training contacts by inner cross-validation.

    Args:
        X: shape ``(M, len(FEATURES))`` training contacts' features (``constants.FEATURES`` order).
        y: shape ``(M,)`` int class of each contact (0..k-1).
        touch: shape ``(M,)`` the touch each contact belongs to (inner folds split touches).
        k: number of classes.

    Returns ``(feature_set, covariance, scores)`` with ``scores["<set>/<cov>"]`` the inner
    balanced accuracy of every candidate.
    """
    X, y, touch = np.asarray(X, float), np.asarray(y, np.int64), np.asarray(touch)
    units, first = np.unique(touch, return_index=True)
    unit_fold = stratified_folds(y[first], n_folds, seed, strict=False)
    fold = unit_fold[np.searchsorted(units, touch)]
    scores: dict[str, float] = {}
    for fs, cov in candidates():
        cols = [FEATURES.index(f) for f in FEATURE_SETS[fs]]
        pred = np.full(len(y), -1)
        for f in range(n_folds):
            tr, te = fold != f, fold == f
            present = np.flatnonzero(np.bincount(y[tr], minlength=k) > 0)
            if len(present) < 2 or not te.any():
                continue
            index = {c: i for i, c in enumerate(present)}
            model = TouchModel(FEATURE_SETS[fs], regularisation, tuple(map(str, present)), cov).fit(
                X[tr][:, cols], np.array([index[c] for c in y[tr]])
            )
            pred[te] = present[np.argmax(model.log_likelihood(X[te][:, cols]), axis=1)]
        scores[f"{fs}/{cov}"] = balanced_accuracy(y, pred, k)
    best = max(scores, key=lambda key: scores[key])  # the first of equal scores: candidates() order
    fs, cov = best.split("/")
    return fs, cov, scores
