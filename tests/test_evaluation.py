"""Cross-validated evaluation: fold logic, mappings, sequential protocol vs single contact, baselines."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from perception.errors import ConfigError
from sessions.analysis.evaluation import (
    balanced_accuracy,
    evaluate,
    fold_interval,
    parse_mapping,
    resolve_classes,
    stratified_folds,
)
from sessions.analysis.reports.stats import wilson_interval
from sessions.sources.formats.epi_touch import EPI_CLASSES, MAPPINGS


def test_folds_are_stratified_seeded_disjoint_and_covering():
    labels = np.repeat(np.arange(5), [10, 11, 12, 7, 23])
    folds = stratified_folds(labels, 5, seed=3)
    assert folds.shape == labels.shape and set(folds.tolist()) == set(range(5))  # covering, one fold each
    for c in range(5):
        per_fold = np.bincount(folds[labels == c], minlength=5)
        assert per_fold.max() - per_fold.min() <= 1  # stratified
    sizes = np.bincount(folds)
    assert sizes.max() - sizes.min() <= 1
    np.testing.assert_array_equal(folds, stratified_folds(labels, 5, seed=3))  # seeded
    assert not np.array_equal(folds, stratified_folds(labels, 5, seed=4))
    # the test sets of the folds partition the units (each unit tested once)
    tests = [set(np.flatnonzero(folds == f)) for f in range(5)]
    assert sum(map(len, tests)) == len(labels) and set().union(*tests) == set(range(len(labels)))
    with pytest.raises(ConfigError, match="fewer than the 8 folds"):
        stratified_folds(labels, 8)
    with pytest.raises(ConfigError):
        stratified_folds(labels, 1)


def test_blocked_folds_are_stratified_runs_in_recorded_order():
    from sessions.analysis.evaluation.folds import blocked_folds

    rng = np.random.default_rng(0)
    labels = rng.permutation(np.repeat(np.arange(4), [10, 7, 12, 5]))
    folds = blocked_folds(labels, 5)
    for c in range(4):
        f = folds[labels == c]
        assert np.all(np.diff(f) >= 0)  # each class's touches in order: contiguous runs
        assert set(f.tolist()) == set(range(5))  # every fold tests every class with >= 5 touches
        per_fold = np.bincount(f, minlength=5)
        assert per_fold.max() - per_fold.min() <= 1
    np.testing.assert_array_equal(folds, blocked_folds(labels, 5))  # no randomness
    with pytest.raises(ConfigError):
        blocked_folds(labels, 1)


def test_mappings():
    assert parse_mapping("default", EPI_CLASSES, MAPPINGS) == {
        "press": "hard",
        "pat": "soft",
        "stroke": "caress",
        "pick": "pinch",
    }
    m = parse_mapping("tap:soft, slap:hard, stroke:caress", EPI_CLASSES, MAPPINGS)
    classes, table = resolve_classes(EPI_CLASSES, m)
    assert classes == ("hard", "soft", "caress")  # paper order, only those used
    assert table[EPI_CLASSES.index("slap")] == 0 and table[EPI_CLASSES.index("hold")] == -1
    classes, table = resolve_classes(EPI_CLASSES, None)
    assert classes == EPI_CLASSES and table.tolist() == list(range(11))
    for bad, msg in (
        ("press:hard,press:soft", "mapped twice"),
        ("press:angry,pat:soft", "unknown touch type"),
        ("press", "native:target"),
        ("press:hard", "at least two"),
    ):
        with pytest.raises(ConfigError, match=msg):
            parse_mapping(bad, EPI_CLASSES, MAPPINGS)


def _contacts(rng, means, sds, touches_per_class=30, contacts_per_touch=(1, 3)):
    """Gaussian contacts of K classes, several per touch; returns X (M, 2), touch (M,), touch class (N,)."""
    X, touch, tclass = [], [], []
    for k, (m, s) in enumerate(zip(means, sds)):
        for _ in range(touches_per_class):
            n = rng.integers(*contacts_per_touch, endpoint=True)
            X.append(rng.normal(m, s, size=(n, 2)))
            touch += [len(tclass)] * n
            tclass.append(k)
    return np.abs(np.concatenate(X)), np.array(touch), np.array(tclass)


def test_sequential_beats_single_contact_on_overlapping_classes_and_draws_from_test_folds():
    rng = np.random.default_rng(0)
    # overlapping classes: one contact is ambiguous, several are not
    X, touch, tclass = _contacts(rng, means=[(1.0, 1.0), (1.6, 1.0), (1.0, 1.6)], sds=[(0.4, 0.4)] * 3)
    folds = stratified_folds(tclass, 4, seed=1)
    r = evaluate(
        X,
        touch,
        tclass,
        folds,
        ("a", "b", "c"),
        feature_sets=("both",),
        thresholds=(0.0, 0.9, 0.99),
        trials=2000,
        seed=2,
        baselines=("gaussian",),
    )
    seq = r.sequential["both"]
    assert seq.true.shape == (3, 2000) and r.settings["trials_per_fold"] == 500
    acc0, acc99 = r.accuracy("both", 0.0), r.accuracy("both", 0.99)
    assert acc99 > acc0 + 0.15 and seq.mean_contacts[2] > 2 * seq.mean_contacts[0] == 2.0
    # threshold 0 on the drawn contacts estimates the per-contact accuracy on the *test* contacts
    single = r.single["gaussian-both"]
    assert len(single.y_true) == len(X)  # each contact tested once
    assert abs(acc0 - single.accuracy) < 0.04
    lo, hi = fold_interval(r.fold_accuracy["both"][:, 2])
    assert lo <= acc99 <= hi
    # same seed, same result; another seed, other draws
    again = evaluate(
        X,
        touch,
        tclass,
        folds,
        ("a", "b", "c"),
        feature_sets=("both",),
        thresholds=(0.0, 0.9, 0.99),
        trials=2000,
        seed=2,
        baselines=("gaussian",),
    )
    np.testing.assert_array_equal(again.sequential["both"].decided, seq.decided)


def test_trials_use_only_the_test_fold_of_their_class():
    # the contacts of fold 0 sit at the *other* class's mean: trials of fold 0 are then almost all
    # wrong, which can only happen if they draw fold 0's own (test) contacts; the other folds'
    # trials draw their normal contacts and stay mostly right
    rng = np.random.default_rng(5)
    X, touch, tclass = _contacts(rng, means=[(1.0, 1.0), (3.0, 3.0)], sds=[(0.3, 0.3)] * 2, touches_per_class=20)
    folds = stratified_folds(tclass, 4, seed=0)
    swapped = folds[touch] == 0
    X[swapped] = np.where(tclass[touch][swapped, None] == 0, 3.0, 1.0)
    r = evaluate(
        X,
        touch,
        tclass,
        folds,
        ("a", "b"),
        feature_sets=("both",),
        thresholds=(0.0,),
        trials=4000,
        seed=0,
        baselines=("gaussian",),
        confusion_thresholds=(),
    )
    fold_acc = r.fold_accuracy["both"][:, 0]
    assert fold_acc[0] < 0.05 and fold_acc[1:].min() > 0.6


def test_labels_left_out_and_unknown_options():
    rng = np.random.default_rng(1)
    X, touch, tclass = _contacts(rng, means=[(1, 1), (3, 3), (5, 5)], sds=[(0.3, 0.3)] * 3, touches_per_class=10)
    folds = stratified_folds(tclass, 2, seed=0)
    tclass2 = np.where(tclass == 2, -1, tclass)  # class 2 unmapped: left out
    r = evaluate(
        X,
        touch,
        tclass2,
        folds,
        ("a", "b"),
        feature_sets=("pressure",),
        thresholds=(0.5,),
        trials=100,
        baselines=("gaussian",),
    )
    assert r.settings["touches_used"] == 20 and len(r.single["gaussian-pressure"].y_true) == np.sum(tclass[touch] < 2)
    with pytest.raises(ConfigError, match="unknown baseline"):
        evaluate(X, touch, tclass, folds, ("a", "b", "c"), baselines=("forest",))
    with pytest.raises(ConfigError, match="unknown feature set"):
        evaluate(X, touch, tclass, folds, ("a", "b", "c"), feature_sets=("area",))


def test_missing_sklearn_gives_a_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "sklearn", None)  # import sklearn now raises ImportError
    rng = np.random.default_rng(1)
    X, touch, tclass = _contacts(rng, means=[(1, 1), (3, 3)], sds=[(0.3, 0.3)] * 2, touches_per_class=6)
    with pytest.raises(ConfigError, match=r"need scikit-learn .*--baselines gaussian"):
        evaluate(X, touch, tclass, stratified_folds(tclass, 2), ("a", "b"), baselines=("gaussian", "svm"))


def test_statistics():
    assert balanced_accuracy([0, 0, 0, 1], [0, 0, 1, -1], 2) == pytest.approx((2 / 3 + 0) / 2)
    lo, hi = wilson_interval(90, 100)
    assert 0.82 < lo < 0.9 < hi < 0.95
    lo, hi = fold_interval([0.8, 0.9, 0.85])
    assert lo < 0.85 < hi and np.isnan(fold_interval([0.5])[0])


def test_wilson_interval_is_scipys_bit_for_bit():
    """``wilson_interval`` computes what ``scipy.stats.binomtest(k, n).proportion_ci(confidence,
    method="wilson")`` returns (without importing scipy.stats), float for float."""
    from scipy.stats import binomtest

    for n in [*range(1, 13), 37, 160, 1000]:
        for k in sorted({*range(0, n + 1, max(1, n // 8)), 1, n - 1, n}):
            for confidence in (0.95, 0.9, 0.99, 0.683):
                ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
                assert wilson_interval(k, n, confidence) == (float(ci.low), float(ci.high)), (k, n, confidence)
    assert all(np.isnan(wilson_interval(0, 0)))
    assert wilson_interval(np.int64(3), np.int64(10)) == wilson_interval(3, 10)
    with pytest.raises(ValueError):
        wilson_interval(11, 10)
