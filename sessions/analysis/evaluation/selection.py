"""Choosing a feature set and covariance estimator on training contacts only: inside each training
fold of ``evaluate --features auto``, and inside each search of ``calibrate`` (the model of the chosen
segmentation); the test touches are never seen by the choice.

The candidates are every ``constants.SEARCHED_FEATURE_SETS`` entry (each set on the log scale) x
``perception.model.COVARIANCES`` (or the ones given). Each is scored by inner folds over the *training* touches (every contact goes with its
touch; ``evaluate``: stratified k-fold, ``calibrate``: its search's inner folds): the class-balanced
accuracy of the one-contact Gaussian decision on the inner held-out contacts. Every held-out contact
counts (many more units than the trials of a threshold protocol, so the least noisy of the
accuracies at hand). The best score wins; ties go to the earlier candidate (fewer features first,
then ml), so the choice is deterministic.
"""

from __future__ import annotations

import numpy as np

from perception.constants import FEATURE_SETS, FEATURES, SEARCHED_FEATURE_SETS
from perception.errors import BadInputError, ConfigError
from perception.model import COVARIANCES, TouchModel, feature_set_transform

from .folds import stratified_folds
from .scores import balanced_accuracy

#: Inner folds of the choice.
INNER_FOLDS = 3


def candidates(feature_sets=None, covariances=None) -> list[tuple[str, str | None]]:
    """(feature set, covariance) pairs in tie-break order: fewer features first, then ``COVARIANCES``
    order (``feature_sets`` / ``covariances``: restrict them; a covariance None is the model's default)."""
    names = list(SEARCHED_FEATURE_SETS) if feature_sets is None else list(feature_sets)
    sets = sorted(names, key=lambda fs: (len(FEATURE_SETS[fs]), list(FEATURE_SETS).index(fs)))
    covs = tuple(COVARIANCES) if covariances is None else tuple(covariances)
    return [(fs, cov) for fs in sets for cov in covs]


def choose_model(
    X,
    y,
    touch,
    k: int,
    *,
    regularisation: float = 1e-3,
    seed: int = 0,
    n_folds: int = INNER_FOLDS,
    folds=None,
    models=None,
) -> tuple[str, str | None, dict[str, float]]:
    """The best (feature set, covariance) on training contacts by inner cross-validation.

    Args:
        X: shape ``(M, len(FEATURES))`` training contacts' features (``constants.FEATURES`` order).
        y: shape ``(M,)`` int class of each contact (0..k-1).
        touch: shape ``(M,)`` the touch each contact belongs to (inner folds split touches).
        k: number of classes.
        folds: shape ``(M,)`` int inner fold of each contact (all contacts of a touch in one fold);
            default ``n_folds`` stratified folds over the touches (``seed``).
        models: the (feature set, covariance) pairs to score, in tie-break order (default ``candidates()``).

    Returns ``(feature_set, covariance, scores)`` with ``scores["<set>/<cov>"]`` the inner
    balanced accuracy of every candidate.
    """
    X, y, touch = np.asarray(X, float), np.asarray(y, np.int64), np.asarray(touch)
    if folds is None:
        units, first = np.unique(touch, return_index=True)
        unit_fold = stratified_folds(y[first], n_folds, seed, strict=False)
        fold = unit_fold[np.searchsorted(units, touch)]
    else:
        fold = np.asarray(folds, np.int64)
    scores: dict[str, float] = {}
    pairs = list(models) if models is not None else candidates()
    for fs, cov in pairs:
        cols = [FEATURES.index(f) for f in FEATURE_SETS[fs]]
        pred = np.full(len(y), -1)
        for f in np.unique(fold):
            tr, te = fold != f, fold == f
            present = np.flatnonzero(np.bincount(y[tr], minlength=k) > 0)
            if len(present) < 2 or not te.any():
                continue
            index = {c: i for i, c in enumerate(present)}
            kw = {} if cov is None else {"covariance": cov}
            try:
                model = TouchModel(
                    FEATURE_SETS[fs],
                    regularisation,
                    tuple(map(str, present)),
                    transform=feature_set_transform(fs),
                    **kw,
                ).fit(X[tr][:, cols], np.array([index[c] for c in y[tr]]))
            except (BadInputError, ConfigError, np.linalg.LinAlgError):
                continue  # no model on this fold: its contacts stay unpredicted (wrong)
            pred[te] = present[np.argmax(model.log_likelihood(X[te][:, cols]), axis=1)]
        scores[f"{fs}/{cov}"] = balanced_accuracy(y, pred, k)
    best = max(scores, key=lambda key: scores[key])  # the first of equal scores: candidates() order
    return (*pairs[list(scores).index(best)], scores)
