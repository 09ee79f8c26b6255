"""Evaluation of the sequential Bayesian perception on labelled recorded touches, against baselines.

Protocol (one run, one set of folds for every method):

- the touches are split by ``stratified_folds`` (stratified by native class, seeded) into k folds;
  every contact belongs to the fold of its touch, so no touch is ever both trained and tested on;
- **sequential** (the paper's III-A protocol on real data): per fold, one ``TouchModel`` per feature
  set is fitted on the training folds' contacts; then, per belief threshold, trials draw a class
  uniformly and contacts of that class from the *test fold* (with replacement, as the paper's
  simulated experiment does) until the posterior crosses the threshold or the cap is reached
  (forced = not correct). All feature sets see the same drawn contacts. Threshold 0.0 is the
  single-contact decision on the same draws;
- **single-contact baselines** on the same test contacts: the Gaussian model (one contact, i.e.
  threshold 0, evaluated on every test contact), and scikit-learn's RBF SVM and logistic regression
  on the same two features (standardised; ``class_weight="balanced"`` because the Gaussian's uniform
  prior and the trials' uniform class draw are balanced too);
- **reference**: the data set authors' setting, an RBF SVM (C = 100, gamma "scale", balanced
  weights, inputs divided by the training data's global standard deviation) on all raw values of a
  single touch (all-zero touches removed, as the authors did), on the native classes and, when a
  mapping is used, on the mapped classes too.

Accuracy is class-balanced everywhere (trials: uniform class draw; per-contact/touch methods: mean
per-class recall), with a 95 % t-interval over the k folds (the spread of real test sets; the same
kind of interval for every method). The JSON also gives Wilson intervals (over test units for the
single-contact methods; over simulated trials, i.e. Monte Carlo precision only, for the sequential
ones) and plain (unbalanced) accuracy.

scikit-learn is a test/benchmark-only dependency, imported lazily by ``sklearn_baselines``.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.constants import (CLASS_COLORS, DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, FEATURES, PAPER_THRESHOLDS,
                                 TOUCH_CLASSES, class_hex)
from perception.decision import TrialResults, check_threshold, confusion_counts, draw_trials, run_trials
from perception.errors import ConfigError

from .reports.stats import wilson_interval
from .experiment import threshold_index, threshold_key, write_contacts_distribution
from perception.model import TouchModel

#: Baseline names: Gaussian on one contact, sklearn on two features, authors' raw SVM.
BASELINES: tuple[str, ...] = ("gaussian", "svm", "logreg", "raw-svm")
SKLEARN_BASELINES: tuple[str, ...] = ("svm", "logreg", "raw-svm")
#: The data set authors' reported validation accuracy (11 classes, RBF SVM, raw values, single touch).
AUTHORS_RAW_SVM_ACCURACY: float = 0.89


# ================================================================================================
# folds, mappings, statistics
# ================================================================================================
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


def grouped_folds(groups) -> np.ndarray:
    """Leave-one-group-out: one fold per distinct group (e.g. participant), in sorted group order.

    Args:
        groups: shape ``(N,)`` group of each unit (any hashable values), at least two distinct.

    Returns shape ``(N,)`` int, the fold (0..G-1) of each unit.
    """
    groups = np.asarray(groups)
    names, folds = np.unique(groups, return_inverse=True)
    if len(names) < 2:
        raise ConfigError(f"grouped cross-validation needs at least two groups, got {len(names)} "
                          f"({', '.join(map(str, names)) or 'none'}); use stratified folds")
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


@dataclass(frozen=True, eq=False)
class InOrderResults:
    """Trials that replay recorded touches: each touch's contacts in the order they happened,
    without replacement (what a live session sees), until a decision or the contacts run out.

    Attributes:
        thresholds: shape ``(H,)``.
        true: shape ``(N,)`` int, class of each touch.
        decided: shape ``(H, N)`` int, decided class, -1 when undecided (forced: no crossing before
            the touch's contacts or the cap ran out, or no contact at all).
        contacts: shape ``(H, N)`` int, contacts used (all the touch's contacts, capped, when forced).
        k: number of classes.
    """

    thresholds: np.ndarray
    true: np.ndarray
    decided: np.ndarray
    contacts: np.ndarray
    k: int

    @property
    def accuracy(self) -> np.ndarray:
        """Class-balanced accuracy per threshold (undecided = wrong), shape ``(H,)``."""
        return np.array([balanced_accuracy(self.true, d, self.k) for d in self.decided])

    @property
    def forced(self) -> np.ndarray:
        return (self.decided < 0).sum(axis=1)

    @property
    def mean_contacts(self) -> np.ndarray:
        return self.contacts.mean(axis=1) if self.contacts.shape[1] else np.full(len(self.thresholds), np.nan)

    def confusion(self, i: int, k: int | None = None) -> np.ndarray:
        return confusion_counts(self.true, self.decided[i], self.k if k is None else k)


def in_order_trials(touch_log_likelihoods, true, thresholds, max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
                    k: int | None = None) -> InOrderResults:
    """Run one trial per recorded touch over its own contacts in recorded order (uniform prior,
    the posterior after one contact is the prior of the next, decision when the max posterior
    exceeds the threshold, paper eq. 1-5).

    Args:
        touch_log_likelihoods: list of N arrays, shape ``(n_i, K)``: log P(x | c_k) of touch i's
            contacts in time order (``n_i`` may be 0; ``-inf`` for a class the model lacks).
        true: shape ``(N,)`` int, class of each touch.
        thresholds: shape ``(H,)`` belief thresholds in [0, 1).
        max_contacts: cap per trial.
        k: number of classes (default: the arrays' width).

    Returns ``InOrderResults``.
    """
    thresholds = np.asarray(thresholds, dtype=np.float64)
    true = np.asarray(true, dtype=np.int64)
    n = len(touch_log_likelihoods)
    if k is None:
        k = next((np.shape(x)[1] for x in touch_log_likelihoods if np.ndim(x) == 2), 0)
    decided = np.full((len(thresholds), n), -1, dtype=np.int64)
    used = np.zeros((len(thresholds), n), dtype=np.int64)
    for i, ll in enumerate(touch_log_likelihoods):
        ll = np.asarray(ll, dtype=np.float64).reshape(-1, k)[: int(max_contacts)]
        if len(ll) == 0:
            continue
        cum = np.cumsum(ll, axis=0)
        top = cum.max(axis=1, keepdims=True)
        pmax = 1.0 / np.exp(cum - top).sum(axis=1)  # max posterior after each contact (eq. 4)
        best = cum.argmax(axis=1)
        for h, thr in enumerate(thresholds):
            hit = np.flatnonzero(pmax > thr)
            if len(hit):
                decided[h, i], used[h, i] = best[hit[0]], hit[0] + 1
            else:
                used[h, i] = len(ll)
    return InOrderResults(thresholds=thresholds, true=true, decided=decided, contacts=used, k=int(k))


def parse_mapping(text: str, native_classes, presets: dict[str, dict[str, str]] | None = None,
                  targets=TOUCH_CLASSES) -> dict[str, str]:
    """``"press:hard,pat:soft"`` (or a preset name) -> ``{native: target}``, validated."""
    presets = presets or {}
    if text in presets:
        mapping = dict(presets[text])
    else:
        mapping = {}
        for item in (s.strip() for s in text.split(",")):
            if not item:
                continue
            native, sep, target = (s.strip() for s in item.partition(":"))
            if not sep:
                raise ConfigError(f"mapping item {item!r} must be native:target (e.g. press:hard)"
                                  + (f", or a preset: {', '.join(presets)}" if presets else ""))
            if native in mapping:
                raise ConfigError(f"class {native!r} is mapped twice")
            mapping[native] = target
    bad_native = [n for n in mapping if n not in native_classes]
    if bad_native:
        raise ConfigError(f"unknown class(es) {', '.join(bad_native)} in mapping; known: {', '.join(native_classes)}")
    bad_target = sorted({t for t in mapping.values() if t not in targets})
    if bad_target:
        raise ConfigError(f"unknown touch type(s) {', '.join(bad_target)} in mapping; known: {', '.join(targets)}")
    if len(set(mapping.values())) < 2:
        raise ConfigError("a mapping needs at least two touch types")
    return mapping


def resolve_classes(native_classes, mapping: dict[str, str] | None):
    """The evaluated classes and the native -> evaluated index table.

    ``mapping`` None means all native classes. Returns ``(classes, table)`` with ``table`` shape
    ``(len(native_classes),)`` int, -1 for a native class left out. Mapped classes keep the order of
    ``constants.TOUCH_CLASSES``.
    """
    native_classes = tuple(native_classes)
    if mapping is None:
        return native_classes, np.arange(len(native_classes))
    classes = tuple(c for c in TOUCH_CLASSES if c in set(mapping.values()))
    table = np.array([classes.index(mapping[n]) if n in mapping else -1 for n in native_classes])
    return classes, table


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


# ================================================================================================
# results
# ================================================================================================
@dataclass(eq=False)
class SingleResult:
    """One single-decision method's predictions pooled over the folds.

    Attributes:
        name: method name (``gaussian``, ``svm``, ``logreg``, ``raw-svm``, ...).
        description: one line for tables.
        features: the inputs (feature names, or ``"raw"``).
        unit: what one prediction is about (``"contact"`` or ``"touch"``).
        classes: class names (length K).
        y_true, y_pred: shape ``(U,)`` int, true and predicted class of each test unit.
        fold: shape ``(U,)`` int, fold of each test unit.
    """

    name: str
    description: str
    features: tuple[str, ...]
    unit: str
    classes: tuple[str, ...]
    y_true: np.ndarray
    y_pred: np.ndarray
    fold: np.ndarray

    @property
    def accuracy(self) -> float:
        return balanced_accuracy(self.y_true, self.y_pred, len(self.classes))

    @property
    def plain_accuracy(self) -> float:
        return float(np.mean(self.y_true == self.y_pred)) if len(self.y_true) else float("nan")

    @property
    def fold_accuracies(self) -> np.ndarray:
        k = len(self.classes)
        return np.array([balanced_accuracy(self.y_true[self.fold == f], self.y_pred[self.fold == f], k)
                         for f in np.unique(self.fold)])

    def to_dict(self) -> dict:
        m = confusion_counts(self.y_true, self.y_pred, len(self.classes))[:, :-1]
        lo, hi = fold_interval(self.fold_accuracies)
        n_ok = int(np.sum(self.y_true == self.y_pred))
        return {
            "description": self.description, "features": list(self.features), "unit": self.unit,
            "classes": list(self.classes), "n_test": int(len(self.y_true)),
            "accuracy": self.accuracy, "ci_folds": [lo, hi],
            "fold_accuracies": self.fold_accuracies.tolist(),
            "plain_accuracy": self.plain_accuracy, "ci_wilson_plain": list(wilson_interval(n_ok, len(self.y_true))),
            "recall": dict(zip(self.classes, (np.diagonal(m) / np.maximum(m.sum(axis=1), 1)).round(6).tolist())),
            "confusion": {"rows": "true class", "columns": list(self.classes), "counts": m.tolist()},
        }


@dataclass(eq=False)
class EvaluationResult:
    """Everything one evaluation run measured.

    Attributes:
        classes: evaluated class names (K).
        thresholds: shape ``(H,)``.
        sequential: feature set -> ``TrialResults`` pooled over folds (trials of fold f are columns
            ``f * n .. (f + 1) * n``).
        fold_accuracy: feature set -> shape ``(k, H)`` accuracy per fold and threshold.
        single: method key -> ``SingleResult``.
        settings: run settings (folds, seed, trials, mapping, data set, sensation parameters, ...).
        confusion_thresholds: thresholds whose sequential confusion matrices are reported.
        info: data summary (contacts per class, feature ranges, synthetic comparison), timings.
        scatter: optional contact features for the features plot (not in ``to_dict``).
    """

    classes: tuple[str, ...]
    thresholds: np.ndarray
    sequential: dict[str, TrialResults]
    fold_accuracy: dict[str, np.ndarray]
    single: dict[str, SingleResult]
    settings: dict
    confusion_thresholds: tuple[float, ...]
    info: dict = field(default_factory=dict)
    #: optional ``{"X": (M, 2), "y": (M,), "classes": names}`` contact features for ``features.png``
    scatter: dict | None = None
    #: feature set -> ``InOrderResults`` pooled over folds (the in-order protocol)
    in_order: dict = field(default_factory=dict)
    #: feature set -> shape ``(k, H)`` in-order accuracy per fold and threshold
    in_order_fold_accuracy: dict = field(default_factory=dict)

    def _index(self, threshold: float) -> int:
        return threshold_index(self.thresholds, threshold)

    def accuracy(self, feature_set: str, threshold: float) -> float:
        return float(self.sequential[feature_set].accuracy[self._index(threshold)])

    def summary_rows(self) -> list[dict]:
        """The headline table: sequential at 0.0 / 0.99 (and 0.9) per feature set, then the baselines."""
        rows = []
        shown = [t for t in (0.0, 0.9, 0.99) if np.any(np.isclose(self.thresholds, t))]
        for fs, r in self.sequential.items():
            for t in shown:
                i = self._index(t)
                lo, hi = fold_interval(self.fold_accuracy[fs][:, i])
                rows.append({
                    "method": f"sequential Gaussian @{threshold_key(t)}" if t > 0 else "single contact (trials @0.0)",
                    "features": fs, "unit": "trial", "classes": len(self.classes), "n_test": int(r.true.shape[1]),
                    "accuracy": float(r.accuracy[i]), "ci_low": lo, "ci_high": hi,
                    "contacts_per_decision": float(r.mean_contacts[i]), "forced": int(r.forced[i]),
                })
        for fs, r in self.in_order.items():
            for t in shown:
                if t == 0:
                    continue
                i = self._index(t)
                lo, hi = fold_interval(self.in_order_fold_accuracy[fs][:, i])
                rows.append({
                    "method": f"in-order Gaussian @{threshold_key(t)}", "features": fs, "unit": "touch",
                    "classes": len(self.classes), "n_test": int(r.true.shape[0]), "accuracy": float(r.accuracy[i]),
                    "ci_low": lo, "ci_high": hi, "contacts_per_decision": float(r.mean_contacts[i]),
                    "forced": int(r.forced[i]),
                })
        for key, s in self.single.items():
            lo, hi = fold_interval(s.fold_accuracies)
            rows.append({"method": s.description, "features": "+".join(s.features), "unit": s.unit,
                         "classes": len(s.classes), "n_test": int(len(s.y_true)), "accuracy": s.accuracy,
                         "ci_low": lo, "ci_high": hi, "contacts_per_decision": 1.0 if s.unit == "contact" else float("nan"),
                         "forced": 0})
        return rows

    def to_dict(self) -> dict:
        keys = [threshold_key(t) for t in self.thresholds]
        out: dict = {
            "real_data": True, "settings": self.settings, "classes": list(self.classes),
            "thresholds": [float(t) for t in self.thresholds], "summary": self.summary_rows(),
            "sequential": {}, "baselines": {k: s.to_dict() for k, s in self.single.items()},
            "authors_reported_raw_svm_accuracy_11_classes": AUTHORS_RAW_SVM_ACCURACY, "info": self.info,
        }
        k = len(self.classes)
        for fs, r in self.sequential.items():
            ci = [fold_interval(self.fold_accuracy[fs][:, i]) for i in range(len(keys))]
            n = r.true.shape[1]
            d = {
                "features": list(FEATURE_SETS[fs]),
                "accuracy": dict(zip(keys, map(float, r.accuracy))),
                "ci_folds": {kk: list(c) for kk, c in zip(keys, ci)},
                "ci_wilson_trials": {kk: list(wilson_interval(round(a * n), n)) for kk, a in zip(keys, r.accuracy)},
                "fold_accuracy": {kk: self.fold_accuracy[fs][:, i].tolist() for i, kk in enumerate(keys)},
                "accuracy_decided": {kk: (None if np.isnan(v) else float(v)) for kk, v in zip(keys, r.accuracy_decided)},
                "contacts_per_decision": dict(zip(keys, map(float, r.mean_contacts))),
                "forced": dict(zip(keys, map(int, r.forced))),
                "trials": int(n),
                "contacts_distribution": {kk: h.tolist() for kk, h in zip(keys, r.contacts_histogram())},
                "confusion": {},
            }
            for t in self.confusion_thresholds:
                m = r.confusion(self._index(t), k)
                d["confusion"][threshold_key(t)] = {
                    "rows": "trial's true class, classes order", "columns": list(self.classes) + ["forced"],
                    "counts": m.tolist(), "rate": (m / np.maximum(m.sum(axis=1, keepdims=True), 1)).round(6).tolist(),
                }
            out["sequential"][fs] = d
        out["in_order"] = {}
        for fs, r in self.in_order.items():
            fa = self.in_order_fold_accuracy[fs]
            out["in_order"][fs] = {
                "features": list(FEATURE_SETS[fs]), "touches": int(r.true.shape[0]),
                "accuracy": dict(zip(keys, map(float, r.accuracy))),
                "ci_folds": {kk: list(fold_interval(fa[:, i])) for i, kk in enumerate(keys)},
                "fold_accuracy": {kk: fa[:, i].tolist() for i, kk in enumerate(keys)},
                "contacts_per_decision": dict(zip(keys, map(float, r.mean_contacts))),
                "forced": dict(zip(keys, map(int, r.forced))),
                "confusion": {threshold_key(t): {"rows": "touch's true class", "columns": list(self.classes) + ["undecided"],
                                                 "counts": r.confusion(self._index(t)).tolist()}
                              for t in self.confusion_thresholds},
            }
        return out

    # --- text outputs -----------------------------------------------------------------------------
    def table(self) -> str:
        """The headline table as aligned text."""
        lines = [f"{'method':<54}{'features':<18}{'unit':<8}{'K':>3}{'n':>7}{'accuracy':>10}{'95% CI (folds)':>17}{'contacts':>10}{'forced':>8}"]
        for r in self.summary_rows():
            cpd = "" if np.isnan(r["contacts_per_decision"]) else f"{r['contacts_per_decision']:.2f}"
            ci = f"{100 * r['ci_low']:.1f}-{100 * r['ci_high']:.1f}"
            lines.append(f"{r['method']:<54}{r['features']:<18}{r['unit']:<8}{r['classes']:>3}{r['n_test']:>7}"
                         f"{100 * r['accuracy']:>9.1f}%{ci:>17}{cpd:>10}{r['forced']:>8}")
        return "\n".join(lines)

    def markdown(self) -> str:
        s = self.settings
        out = [f"# Evaluation on {s.get('dataset', 'recorded data')} (real touches)", "",
               f"Classes ({len(self.classes)}): {', '.join(self.classes)}; mapping: {s.get('mapping_text', 'all classes')}.",
               f"{s['folds']}-fold {s.get('cv', 'stratified')} cross-validation, seed {s['seed']}; {s['trials_per_threshold']} trials per "
               f"threshold and feature set ({s['trials_per_fold']} per fold), cap {s['max_contacts']} contacts. "
               "Accuracy is class-balanced; 95 % CI = t-interval over the folds.", "",
               "| method | features | unit | K | n test | accuracy | 95 % CI | contacts/decision | forced |",
               "|---|---|---|---|---|---|---|---|---|"]
        for r in self.summary_rows():
            cpd = "" if np.isnan(r["contacts_per_decision"]) else f"{r['contacts_per_decision']:.2f}"
            out.append(f"| {r['method']} | {r['features']} | {r['unit']} | {r['classes']} | {r['n_test']} | "
                       f"{100 * r['accuracy']:.1f} % | {100 * r['ci_low']:.1f}-{100 * r['ci_high']:.1f} | {cpd} | {r['forced']} |")
        out += ["", "Accuracy (%) vs threshold:", "",
                "| feature set | " + " | ".join(threshold_key(t) for t in self.thresholds) + " |",
                "|---|" + "---|" * len(self.thresholds)]
        for fs, r in self.sequential.items():
            out.append(f"| {fs} | " + " | ".join(f"{100 * a:.1f}" for a in r.accuracy) + " |")
        for fs, r in self.in_order.items():
            out.append(f"| {fs}, in-order | " + " | ".join(f"{100 * a:.1f}" for a in r.accuracy) + " |")
        if s.get("fold_notes"):
            out += ["", "Folds lacking a class:", ""] + [f"- {n}" for n in s["fold_notes"]]
        out += ["", "Contacts per decision vs threshold:", "",
                "| feature set | " + " | ".join(threshold_key(t) for t in self.thresholds) + " |",
                "|---|" + "---|" * len(self.thresholds)]
        for fs, r in self.sequential.items():
            out.append(f"| {fs} | " + " | ".join(f"{c:.2f}" for c in r.mean_contacts) + " |")
        k = len(self.classes)
        out += ["", "Per-class recall (%; sequential: forced trials count as wrong):", "",
                "| method | " + " | ".join(self.classes) + " |", "|---|" + "---|" * k]
        for fs, r in self.sequential.items():
            for t in self.confusion_thresholds:
                m = r.confusion(self._index(t), k)
                rec = np.diagonal(m[:, :k]) / np.maximum(m.sum(axis=1), 1)
                out.append(f"| sequential {fs} @{threshold_key(t)} | " + " | ".join(f"{100 * v:.0f}" for v in rec) + " |")
        for key, sr in self.single.items():
            if tuple(sr.classes) == self.classes:
                m = confusion_counts(sr.y_true, sr.y_pred, k)
                rec = np.diagonal(m[:, :k]) / np.maximum(m.sum(axis=1), 1)
                out.append(f"| {sr.description} ({'+'.join(sr.features)}) | " + " | ".join(f"{100 * v:.0f}" for v in rec) + " |")
        ranges = self.info.get("evaluated_ranges")
        if ranges:
            syn = self.info.get("synthetic_ranges") or {}
            out += ["", "Contact features per class, median [10-90 %] (real data; synthetic iCub sets where the class exists):", "",
                    "| class | contacts | pressure | duration (s) | synthetic pressure | synthetic duration (s) |", "|---|---|---|---|---|---|"]
            for c, r in ranges.items():
                def fmt(x, n):
                    return f"{x['p50']:.{n}f} [{x['p10']:.{n}f}-{x['p90']:.{n}f}]"
                sy = syn.get(c)
                out.append(f"| {c} | {r['n']} | {fmt(r['pressure'], 3)} | {fmt(r['duration'], 2)} | "
                           f"{fmt(sy['pressure'], 3) if sy else ''} | {fmt(sy['duration'], 2) if sy else ''} |")
        for fs, r in self.sequential.items():
            for t in self.confusion_thresholds:
                m = r.confusion(self._index(t), k)
                rate = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
                out += ["", f"Confusion, sequential {fs} @{threshold_key(t)} (% of trials; rows true):", "",
                        "| true \\ decided | " + " | ".join(self.classes) + " | forced |", "|---|" + "---|" * (k + 1)]
                for c, row in zip(self.classes, rate):
                    out.append(f"| {c} | " + " | ".join(f"{100 * v:.1f}" for v in row) + " |")
        return "\n".join(out) + "\n"

    # --- files ------------------------------------------------------------------------------------
    def write(self, out_dir, plots: bool = True) -> list[Path]:
        """Write ``evaluation.json``, ``evaluation.md``, ``summary.csv``, ``accuracy.csv``,
        ``baselines.csv``, ``confusion.csv``, ``contacts_distribution.csv`` and (with ``plots``)
        ``accuracy_vs_threshold.png``, ``confusion_<threshold>.png``, ``confusion_baselines.png``,
        ``features.png`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        data = self.to_dict()
        written = [out / "evaluation.json", out / "evaluation.md"]
        written[0].write_text(json.dumps(data, indent=1) + "\n")
        written[1].write_text(self.markdown())
        rows = self.summary_rows()
        with open(out / "summary.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        written.append(out / "summary.csv")
        keys = [threshold_key(t) for t in self.thresholds]
        with open(out / "accuracy.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["feature_set", "threshold", "accuracy", "ci_low", "ci_high", "accuracy_decided",
                        "mean_contacts", "forced", "trials"])
            for fs, d in data["sequential"].items():
                for kk in keys:
                    ad = d["accuracy_decided"][kk]
                    w.writerow([fs, kk, f"{d['accuracy'][kk]:.6f}", f"{d['ci_folds'][kk][0]:.6f}", f"{d['ci_folds'][kk][1]:.6f}",
                                "" if ad is None else f"{ad:.6f}", f"{d['contacts_per_decision'][kk]:.4f}",
                                d["forced"][kk], d["trials"]])
        written.append(out / "accuracy.csv")
        with open(out / "baselines.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["method", "description", "features", "unit", "classes", "n_test", "accuracy", "ci_low",
                        "ci_high", "plain_accuracy"])
            for key, d in data["baselines"].items():
                w.writerow([key, d["description"], "+".join(d["features"]), d["unit"], len(d["classes"]), d["n_test"],
                            f"{d['accuracy']:.6f}", f"{d['ci_folds'][0]:.6f}", f"{d['ci_folds'][1]:.6f}",
                            f"{d['plain_accuracy']:.6f}"])
        written.append(out / "baselines.csv")
        with open(out / "confusion.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["method", "threshold", "true", "predicted", "count"])
            for fs, d in data["sequential"].items():
                for kk, cm in d["confusion"].items():
                    for c, row in zip(self.classes, cm["counts"]):
                        for p, v in zip(cm["columns"], row):
                            w.writerow([f"sequential-{fs}", kk, c, p, v])
            for key, d in data["baselines"].items():
                for c, row in zip(d["classes"], d["confusion"]["counts"]):
                    for p, v in zip(d["classes"], row):
                        w.writerow([key, "", c, p, v])
        written.append(out / "confusion.csv")
        written.append(write_contacts_distribution(
            out / "contacts_distribution.csv",
            {fs: d["contacts_distribution"] for fs, d in data["sequential"].items()}, self.settings["max_contacts"]))
        if plots:
            written += self._plots(out, data)
        return written

    def _plots(self, out: Path, data: dict) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        paths: list[Path] = []
        name = self.settings.get("dataset", "recorded data")
        colours = {"duration": "tab:red", "pressure": "tab:purple", "both": "tab:green"}
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100)
        for fs, d in data["sequential"].items():
            acc = np.array(list(d["accuracy"].values()))
            ci = np.array(list(d["ci_folds"].values()))
            ax.plot(self.thresholds, 100 * acc, "o-", ms=3, color=colours.get(fs), label=f"sequential, {fs}")
            ax.fill_between(self.thresholds, 100 * ci[:, 0], 100 * ci[:, 1], color=colours.get(fs), alpha=0.15)
            ax2.plot(self.thresholds, list(d["contacts_per_decision"].values()), "o-", ms=3, color=colours.get(fs), label=fs)
        styles = {"svm": ("tab:blue", "--"), "logreg": ("tab:orange", "--"), "raw-svm": ("black", ":")}
        for key, s in self.single.items():
            if key in styles and len(s.classes) == len(self.classes):
                ax.axhline(100 * s.accuracy, color=styles[key][0], ls=styles[key][1], lw=1.2, label=s.description)
        ax.set_xlabel("belief threshold")
        ax.set_ylabel("class-balanced accuracy (%)")
        ax.set_ylim(0, 100)
        ax.set_title(f"{name}: {len(self.classes)} classes, {self.settings['folds']}-fold CV\n(bands: 95 % CI over folds)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=7)
        ax2.set_xlabel("belief threshold")
        ax2.set_ylabel("contacts per decision")
        ax2.set_title("Evidence used per decision", fontsize=10)
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out / "accuracy_vs_threshold.png")
        fig.savefig(paths[-1])
        plt.close(fig)

        def draw(ax, rate, cols, title):
            ax.imshow(rate, vmin=0, vmax=1, cmap="Blues")
            if rate.shape[0] <= 12:
                for i in range(rate.shape[0]):
                    for j in range(rate.shape[1]):
                        ax.text(j, i, f"{100 * rate[i, j]:.0f}", ha="center", va="center", fontsize=7,
                                color="white" if rate[i, j] > 0.6 else "black")
            ax.set_xticks(range(len(cols)), cols, rotation=60, fontsize=7)
            ax.set_yticks(range(rate.shape[0]), self.classes, fontsize=7)
            ax.set_xlabel("decided")
            ax.set_ylabel("true")
            ax.set_title(title, fontsize=9)

        size = 4.2 if len(self.classes) <= 4 else 5.5
        for t in self.confusion_thresholds:
            kk = threshold_key(t)
            seq = data["sequential"]
            fig, axes = plt.subplots(1, len(seq), figsize=(size * len(seq), size + 0.3), dpi=100)
            for ax, (fs, d) in zip(np.atleast_1d(axes), seq.items()):
                draw(ax, np.array(d["confusion"][kk]["rate"]), d["confusion"][kk]["columns"],
                     f"{fs}: {100 * d['accuracy'][kk]:.1f} %")
            fig.suptitle(f"{name}: sequential decisions at threshold {kk} (% of trials)", fontsize=10)
            fig.tight_layout()
            paths.append(out / f"confusion_{kk}.png")
            fig.savefig(paths[-1])
            plt.close(fig)
        if self.single:
            ncol = min(4, len(self.single))
            nrow = -(-len(self.single) // ncol)
            fig, axes = plt.subplots(nrow, ncol, figsize=(size * ncol, (size + 0.5) * nrow), dpi=100, squeeze=False)
            for ax in axes.ravel()[len(self.single):]:
                ax.axis("off")
            for ax, (key, s) in zip(axes.ravel(), self.single.items()):
                m = confusion_counts(s.y_true, s.y_pred, len(s.classes))[:, :-1]
                rate = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
                ax.imshow(rate, vmin=0, vmax=1, cmap="Blues")
                if len(s.classes) <= 12:
                    for i in range(rate.shape[0]):
                        for j in range(rate.shape[1]):
                            ax.text(j, i, f"{100 * rate[i, j]:.0f}", ha="center", va="center", fontsize=6,
                                    color="white" if rate[i, j] > 0.6 else "black")
                ax.set_xticks(range(len(s.classes)), s.classes, rotation=60, fontsize=7)
                ax.set_yticks(range(len(s.classes)), s.classes, fontsize=7)
                units = {"touch": "touches", "contact": "contacts"}.get(s.unit, s.unit)
                ax.set_title(f"{s.description}\n[{'+'.join(s.features)}] {100 * s.accuracy:.1f} % of {len(s.y_true)} {units}", fontsize=8)
            fig.suptitle(f"{name}: single-decision baselines (% of test units)", fontsize=10)
            fig.tight_layout()
            paths.append(out / "confusion_baselines.png")
            fig.savefig(paths[-1])
            plt.close(fig)
        scatter = self.scatter
        if scatter is not None:
            paths.append(out / "features.png")
            _features_plot(paths[-1], scatter, self.info.get("synthetic_ranges"), name)
        return paths


def _features_plot(path: Path, scatter: dict, synthetic: dict | None, name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    X, y, classes = np.asarray(scatter["X"]), np.asarray(scatter["y"]), scatter["classes"]
    fig, ax = plt.subplots(figsize=(7.5, 5), dpi=100)
    cmap = plt.get_cmap("tab20" if len(classes) > 10 else "tab10")
    for k, c in enumerate(classes):
        m = y == k
        # a touch class in the project's one colour table; the data set's other labels in tab colours
        colour = class_hex(c) if c in CLASS_COLORS else cmap(k)
        ax.scatter(X[m, 1], X[m, 0], s=6, alpha=0.5, color=colour, label=scatter.get("labels", classes)[k])
    if synthetic:
        for k, (c, r) in enumerate(synthetic.items()):
            p, d = r["pressure"], r["duration"]
            ax.errorbar([d["p50"]], [p["p50"]], xerr=[[d["p50"] - d["p10"]], [d["p90"] - d["p50"]]],
                        yerr=[[p["p50"] - p["p10"]], [p["p90"] - p["p50"]]], fmt="s", ms=7, mfc="none",
                        color="black", lw=1, capsize=2)
            ax.annotate(f"iCub synthetic {c}", (d["p50"], p["p50"]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("contact duration (s, log)")
    ax.set_ylabel("contact pressure (fraction of sensor full scale)")
    ax.set_title(f"{name}: contact features per class\n(squares: synthetic iCub sets, median and 10-90 %)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ================================================================================================
# the evaluation
# ================================================================================================
def _require_sklearn():
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise ConfigError("the svm, logreg and raw-svm baselines need scikit-learn (a test/benchmark dependency: "
                          "pip install -e '.[test]'), or choose --baselines gaussian") from None


def sklearn_feature_model(kind: str):
    """A fresh scikit-learn classifier on standardised contact features (``svm`` or ``logreg``)."""
    _require_sklearn()
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    if kind == "svm":
        return make_pipeline(StandardScaler(), SVC(kernel="rbf", C=1.0, gamma="scale", class_weight="balanced"))
    if kind == "logreg":
        return make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000, class_weight="balanced"))
    raise ConfigError(f"unknown sklearn baseline {kind!r}")


def raw_svm_predictions(raw, labels, folds) -> np.ndarray:
    """The data set authors' setting per fold: RBF SVM (C = 100, gamma "scale", balanced weights) on
    raw values divided by the training folds' global standard deviation.

    Args:
        raw: shape ``(N, D)`` raw values of single touches.
        labels: shape ``(N,)`` int classes.
        folds: shape ``(N,)`` int folds.

    Returns shape ``(N,)`` predicted class of every unit (each predicted by the model that did not
    train on its fold).
    """
    _require_sklearn()
    from sklearn.svm import SVC

    raw = np.asarray(raw, dtype=np.float64)
    pred = np.empty(len(labels), dtype=np.int64)
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        scale = raw[tr].std() or 1.0
        mean = raw[tr].mean()
        clf = SVC(kernel="rbf", C=100.0, gamma="scale", class_weight="balanced")
        clf.fit((raw[tr] - mean) / scale, labels[tr])
        pred[te] = clf.predict((raw[te] - mean) / scale)
    return pred


def evaluate(contact_X, contact_touch, touch_class, touch_fold, classes, *, feature_sets=tuple(FEATURE_SETS),
             thresholds=PAPER_THRESHOLDS, trials: int = 5000, seed: int = 0,
             max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL, baselines=BASELINES, regularisation: float = 1e-3,
             confusion_thresholds=(0.0, 0.99), raw=None, raw_references=(), settings: dict | None = None) -> EvaluationResult:
    """Cross-validated evaluation (module docstring) on segmented contacts.

    Args:
        contact_X: shape ``(M, 2)`` contact features in ``constants.FEATURES`` order.
        contact_touch: shape ``(M,)`` int, the touch each contact belongs to.
        touch_class: shape ``(N,)`` int, evaluated class of each touch (index into ``classes``),
            -1 for a touch left out (a class the mapping does not use).
        touch_fold: shape ``(N,)`` int, fold of each touch (``stratified_folds``).
        classes: evaluated class names (K).
        feature_sets: names from ``constants.FEATURE_SETS``.
        thresholds: belief thresholds in [0, 1); 0.0 and the ``confusion_thresholds`` are added.
        trials: trials per threshold and feature set, split evenly over the folds.
        seed: seed of the trial draws (fold f uses ``default_rng([seed, f])``).
        max_contacts: cap per trial.
        baselines: names from ``BASELINES``.
        raw: shape ``(N, D)`` raw values per touch, for ``raw-svm``.
        raw_references: extra raw-svm runs as ``(key, description, labels (N,) int or -1, class names)``
            (e.g. the native 11 classes), on the same folds.
        settings: extra settings recorded in the result.
    """
    t_start = time.perf_counter()
    X = np.asarray(contact_X, dtype=np.float64)
    contact_touch = np.asarray(contact_touch, dtype=np.int64)
    touch_class = np.asarray(touch_class, dtype=np.int64)
    touch_fold = np.asarray(touch_fold, dtype=np.int64)
    classes = tuple(classes)
    k = len(classes)
    unknown = [fs for fs in feature_sets if fs not in FEATURE_SETS]
    if unknown or not feature_sets:
        raise ConfigError(f"unknown feature set(s) {', '.join(unknown) or 'none'}; known: {', '.join(FEATURE_SETS)}")
    bad = [b for b in baselines if b not in BASELINES]
    if bad:
        raise ConfigError(f"unknown baseline(s) {', '.join(bad)}; known: {', '.join(BASELINES)}")
    if any(b in SKLEARN_BASELINES for b in baselines):
        _require_sklearn()
    if int(trials) < 1 or int(max_contacts) < 1:
        raise ConfigError(f"trials and max_contacts must be >= 1, got {trials}, {max_contacts}")
    thresholds = np.asarray(sorted({round(float(t), 6) for t in (*thresholds, 0.0, *confusion_thresholds)}))
    for th in thresholds:
        check_threshold(th)
    folds = np.unique(touch_fold)
    per_fold = max(1, int(trials) // len(folds))
    # each test touch's contacts in recorded order (rows of contact_X are in time order per touch)
    touch_rows: dict[int, list[int]] = {}
    for row, tch in enumerate(contact_touch):
        touch_rows.setdefault(int(tch), []).append(row)
    in_parts: dict[str, list[InOrderResults]] = {fs: [] for fs in feature_sets}
    in_fold_acc: dict[str, list[np.ndarray]] = {fs: [] for fs in feature_sets}
    fold_notes: list[str] = []
    folds_run: list[int] = []

    c_class = touch_class[contact_touch]
    c_fold = touch_fold[contact_touch]
    used = c_class >= 0
    cols = {fs: [FEATURES.index(f) for f in FEATURE_SETS[fs]] for fs in feature_sets}
    parts: dict[str, list[TrialResults]] = {fs: [] for fs in feature_sets}
    fold_acc: dict[str, list[np.ndarray]] = {fs: [] for fs in feature_sets}
    single_pred: dict[str, list[np.ndarray]] = {}
    y_true, y_fold = [], []
    timing = {"fit_s": 0.0, "trials_s": 0.0, "sklearn_s": 0.0}
    for f in folds:
        tr, te = used & (c_fold != f), used & (c_fold == f)
        ytr, yte = c_class[tr], c_class[te]
        # a fold that lacks a class is reported and handled: a class without training contacts
        # cannot be decided in it (likelihood 0); trials draw only the classes it has test contacts of
        present_tr = np.flatnonzero(np.bincount(ytr, minlength=k) > 0)
        present_te = np.flatnonzero(np.bincount(yte, minlength=k) > 0)
        miss_tr = [classes[i] for i in range(k) if i not in set(present_tr)]
        miss_te = [classes[i] for i in range(k) if i not in set(present_te)]
        if miss_tr:
            fold_notes.append(f"fold {f}: no training contacts of {', '.join(miss_tr)}: not decidable in this fold")
        if miss_te:
            fold_notes.append(f"fold {f}: no test contacts of {', '.join(miss_te)}: its trials draw the other classes")
        if len(present_tr) < 2 or len(present_te) == 0:
            fold_notes.append(f"fold {f}: skipped ({len(present_tr)} trained class(es), {len(present_te)} tested)")
            continue
        folds_run.append(int(f))
        y_true.append(yte)
        y_fold.append(np.full(len(yte), f))
        rng = np.random.default_rng([int(seed), int(f)])
        te_index = {c: i for i, c in enumerate(present_te)}
        true_sub, draws = draw_trials(np.array([te_index[c] for c in yte]), len(thresholds), per_fold, rng,
                                      int(max_contacts), len(present_te))
        true = present_te[true_sub]
        tr_index = {c: i for i, c in enumerate(present_tr)}
        te_rows = np.flatnonzero(te)
        pos_in_te = {int(r): i for i, r in enumerate(te_rows)}
        fold_touches = [int(u) for u in np.flatnonzero((touch_fold == f) & (touch_class >= 0))]
        for fs in feature_sets:
            t0 = time.perf_counter()
            model = TouchModel(FEATURE_SETS[fs], regularisation, tuple(classes[i] for i in present_tr)).fit(
                X[tr][:, cols[fs]], np.array([tr_index[c] for c in ytr]))
            ll = np.full((len(te_rows), k), -np.inf)
            ll[:, present_tr] = model.log_likelihood(X[te][:, cols[fs]])
            timing["fit_s"] += time.perf_counter() - t0
            io = in_order_trials([ll[[pos_in_te[r] for r in touch_rows.get(u, [])]] for u in fold_touches],
                                 touch_class[fold_touches], thresholds, int(max_contacts), k)
            in_parts[fs].append(io)
            in_fold_acc[fs].append(io.accuracy)
            t0 = time.perf_counter()
            r = run_trials(ll, yte, thresholds, per_fold, rng, int(max_contacts), draws=draws, true=true)
            timing["trials_s"] += time.perf_counter() - t0
            parts[fs].append(r)
            fold_acc[fs].append(r.accuracy)
            if "gaussian" in baselines:
                single_pred.setdefault(f"gaussian-{fs}", []).append(np.argmax(ll, axis=1))
        t0 = time.perf_counter()
        for kind in ("svm", "logreg"):
            if kind in baselines:
                clf = sklearn_feature_model(kind).fit(X[tr], ytr)
                single_pred.setdefault(kind, []).append(np.asarray(clf.predict(X[te]), dtype=np.int64))
        timing["sklearn_s"] += time.perf_counter() - t0

    if not folds_run:
        raise ConfigError("no fold could be evaluated: " + "; ".join(fold_notes))
    in_order = {fs: InOrderResults(thresholds=thresholds, true=np.concatenate([r.true for r in rs]),
                                   decided=np.concatenate([r.decided for r in rs], axis=1),
                                   contacts=np.concatenate([r.contacts for r in rs], axis=1), k=k)
                for fs, rs in in_parts.items()}
    sequential = {}
    for fs, rs in parts.items():
        sequential[fs] = TrialResults(thresholds=thresholds, true=np.concatenate([r.true for r in rs], axis=1),
                                      decided=np.concatenate([r.decided for r in rs], axis=1),
                                      contacts=np.concatenate([r.contacts for r in rs], axis=1),
                                      max_contacts=int(max_contacts))
    yt, yf = np.concatenate(y_true), np.concatenate(y_fold)
    descriptions = {"svm": "SVM (RBF) on one contact", "logreg": "logistic regression on one contact"}
    single: dict[str, SingleResult] = {}
    for key, preds in single_pred.items():
        if key.startswith("gaussian-"):
            fs = key.removeprefix("gaussian-")
            single[key] = SingleResult(key, "Gaussian on one contact (every test contact)", FEATURE_SETS[fs],
                                       "contact", classes, yt, np.concatenate(preds), yf)
        else:
            single[key] = SingleResult(key, descriptions[key], FEATURES, "contact", classes, yt, np.concatenate(preds), yf)
    if "raw-svm" in baselines:
        if raw is None:
            raise ConfigError("the raw-svm baseline needs the raw values of the touches")
        t0 = time.perf_counter()
        runs = [("raw-svm", "RBF SVM on raw values of one touch", touch_class, classes), *raw_references]
        for key, desc, labels, names in runs:
            labels = np.asarray(labels)
            nonzero = np.asarray(raw).reshape(len(raw), -1).any(axis=1)
            sel = (labels >= 0) & nonzero  # the authors removed all-zero touches
            pred = raw_svm_predictions(np.asarray(raw)[sel], labels[sel], touch_fold[sel])
            single[key] = SingleResult(key, desc, ("raw",), "touch", tuple(names), labels[sel], pred, touch_fold[sel])
        timing["raw_svm_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    run_settings = {
        "folds": int(len(folds)), "seed": int(seed), "trials_per_threshold": per_fold * len(folds),
        "trials_per_fold": per_fold, "max_contacts": int(max_contacts), "feature_sets": list(feature_sets),
        "baselines": list(baselines), "regularisation": regularisation,
        "contacts_used": int(used.sum()), "touches_used": int(np.sum(touch_class >= 0)),
        "protocols": ["paper: contacts drawn at random from the test pool of the class, with replacement",
                      "in-order: each test touch's own contacts in recorded order, without replacement"],
        "fold_notes": fold_notes, "cv": "stratified",
    }
    run_settings.update(settings or {})
    return EvaluationResult(classes=classes, thresholds=thresholds, sequential=sequential,
                            fold_accuracy={fs: np.array(v) for fs, v in fold_acc.items()}, single=single,
                            settings=run_settings, confusion_thresholds=tuple(float(t) for t in confusion_thresholds),
                            info={"timing": timing}, in_order=in_order,
                            in_order_fold_accuracy={fs: np.array(v) for fs, v in in_fold_acc.items()})
