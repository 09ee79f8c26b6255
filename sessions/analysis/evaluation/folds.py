"""Cross-validation folds: seeded stratified k-fold, stratified k-fold in recorded order (blocked) and
leave-one-group-out, and the splits they give."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.errors import ConfigError


def stratified_folds(labels, n_folds: int, seed: int = 0, strict: bool = True) -> np.ndarray:
    """Seeded stratified k-fold assignment.

    Args:
        labels: shape ``(N,)`` class of each unit (any hashable values).
        n_folds: k >= 2; every class needs at least k units.
        seed: the same seed gives the same folds.
        strict: raise ``ConfigError`` when a class has fewer than k units (otherwise such a class
            is simply missing from some folds).

    Returns shape ``(N,)`` int, the fold (0..k-1) of each unit: each class is shuffled and dealt
    round-robin (continuing where the previous class stopped), so class counts per fold differ by at
    most one and fold sizes by at most one.
    """
    labels = np.asarray(labels)
    k = int(n_folds)
    if k < 2:
        raise ConfigError(f"cross-validation needs at least 2 folds, got {n_folds}")
    classes, inverse, counts = np.unique(labels, return_inverse=True, return_counts=True)
    if len(labels) == 0:
        raise ConfigError("no units to split into folds")
    if strict and counts.min() < k:
        c = classes[int(np.argmin(counts))]
        raise ConfigError(f"class {c!r} has {counts.min()} unit(s), fewer than the {k} folds")
    rng = np.random.default_rng(seed)
    folds = np.empty(len(labels), dtype=np.int64)
    start = 0
    for ci in range(len(classes)):
        members = rng.permutation(np.flatnonzero(inverse == ci))
        folds[members] = (start + np.arange(len(members))) % k
        start = (start + len(members)) % k
    return folds


def blocked_folds(labels, n_folds: int) -> np.ndarray:
    """Stratified k-fold in recorded order: each class's units, in the order given (the order they
    were recorded in), cut into ``n_folds`` contiguous runs of near-equal size, run j in fold j.

    Where all units come from one group (one participant or sitting) a random stratified split
    puts near-repeats of the same touch, seconds apart, on both sides, so it rewards settings that
    recognise this minute of this person; a held-out run of each class is a later (or earlier)
    stretch of the recording, the nearest a single group has to another sitting.

    Args:
        labels: shape ``(N,)`` class of each unit, in recorded order.
        n_folds: k >= 2 (a class with fewer than k units is missing from some folds).

    Returns shape ``(N,)`` int, the fold (0..k-1) of each unit.
    """
    labels = np.asarray(labels)
    k = int(n_folds)
    if k < 2:
        raise ConfigError(f"cross-validation needs at least 2 folds, got {n_folds}")
    if len(labels) == 0:
        raise ConfigError("no units to split into folds")
    folds = np.empty(len(labels), dtype=np.int64)
    for c in np.unique(labels):
        members = np.flatnonzero(labels == c)
        folds[members] = np.arange(len(members)) * k // len(members)
    return folds


def grouped_folds(groups) -> np.ndarray:
    """Leave-one-group-out: one fold per distinct group (e.g. participant), in sorted group order.

    Args:
        groups: shape ``(N,)`` group of each unit (any hashable values), at least two distinct.

    Returns shape ``(N,)`` int, the fold (0..G-1) of each unit.
    """
    groups = np.asarray(groups)
    names, folds = np.unique(groups, return_inverse=True)
    if len(names) < 2:
        raise ConfigError(
            f"grouped cross-validation needs at least two groups, got {len(names)} "
            f"({', '.join(map(str, names)) or 'none'}); use stratified folds"
        )
    return folds.astype(np.int64)


@dataclass(frozen=True, eq=False)
class FoldSplit:
    """One fold of a cross-validation: which units train and which test.

    Attributes:
        fold: fold number.
        train, test: shape ``(n,)`` int, unit indices.
        test_groups: the groups of the test units (grouped folds: the one group left out).
        missing_train, missing_test: evaluated classes with no unit on that side (reported, not fatal).
    """

    fold: int
    train: np.ndarray
    test: np.ndarray
    test_groups: tuple[str, ...]
    missing_train: tuple[str, ...] = ()
    missing_test: tuple[str, ...] = ()


def fold_splits(folds, unit_class=None, classes=(), groups=None):
    """Yield a ``FoldSplit`` per fold of ``folds`` (shape ``(N,)`` int, from ``stratified_folds`` or
    ``grouped_folds``), with the groups of its test units and the classes it lacks.

    ``unit_class``: shape ``(N,)`` int class of each unit (-1 = left out), to report missing classes;
    ``groups``: shape ``(N,)`` group names (default: none).
    """
    folds = np.asarray(folds)
    uc = None if unit_class is None else np.asarray(unit_class)
    for f in np.unique(folds):
        te, tr = np.flatnonzero(folds == f), np.flatnonzero(folds != f)
        miss_tr = miss_te = ()
        if uc is not None:
            miss_tr = tuple(c for k, c in enumerate(classes) if not np.any(uc[tr] == k))
            miss_te = tuple(c for k, c in enumerate(classes) if not np.any(uc[te] == k))
        g = () if groups is None else tuple(sorted({str(x) for x in np.asarray(groups)[te]}))
        yield FoldSplit(int(f), tr, te, g, miss_tr, miss_te)
