"""The paper's simulated experiment (III-A, Fig. 8 and 9) on the synthetic data sets.

Train one ``TouchModel`` per feature set (duration, pressure, both) on the training contacts; then,
for each belief threshold, run ``iterations`` trials: draw a class uniformly, then contacts of that
class from the test sets (with replacement) until the posterior crosses the threshold or the cap
is reached (forced, counted as not correct). The three feature sets see exactly the same drawn
contacts (common random numbers), so their differences come from the features alone. Its files and
report are ``experiment_report``'s job.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    FEATURE_SETS,
    PAPER_FEATURE_SETS,
    PAPER_FEATURES,
    PAPER_SIMULATED_ACCURACY_AT_099,
    PAPER_SIMULATED_ITERATIONS,
    PAPER_THRESHOLDS,
    TOUCH_CLASSES,
)
from perception.decision import TrialDraws, TrialResults, run_trials
from perception.errors import ConfigError
from perception.model import TouchModel
from perception.synthetic_datasets import testing_set, training_set

from ..reports.sequential import threshold_index, threshold_key


@dataclass(eq=False)
class ExperimentResult:
    """Everything the experiment measured.

    Attributes:
        thresholds: shape ``(H,)``.
        results: feature set name -> ``TrialResults``.
        models: feature set name -> the fitted ``TouchModel``.
        iterations, seed, max_contacts: run settings.
        confusion_thresholds: thresholds whose confusion matrices are reported.
        info: data set sizes and timings.
    """

    thresholds: np.ndarray
    results: dict[str, TrialResults]
    models: dict[str, TouchModel]
    iterations: int
    seed: int
    max_contacts: int
    confusion_thresholds: tuple[float, ...]
    info: dict = field(default_factory=dict)

    def _index(self, threshold: float) -> int:
        return threshold_index(self.thresholds, threshold)

    def accuracy(self, feature_set: str, threshold: float) -> float:
        return float(self.results[feature_set].accuracy[self._index(threshold)])

    def to_dict(self) -> dict:
        keys = [threshold_key(t) for t in self.thresholds]
        out: dict = {
            "synthetic_data": True,
            "iterations": self.iterations,
            "seed": self.seed,
            "max_contacts": self.max_contacts,
            "thresholds": [float(t) for t in self.thresholds],
            "classes": list(TOUCH_CLASSES),
            "accuracy": {},
            "accuracy_decided": {},
            "contacts_per_decision": {},
            "forced": {},
            "contacts_distribution": {},
            "confusion": {},
            "paper_accuracy_at_0.99": dict(PAPER_SIMULATED_ACCURACY_AT_099),
            "models": {
                fs: {"features": list(m.features), "training_hash": m.training_hash, "counts": m.counts_.tolist()}
                for fs, m in self.models.items()
            },
            "info": self.info,
        }
        for fs, r in self.results.items():
            out["accuracy"][fs] = dict(zip(keys, map(float, r.accuracy)))
            out["accuracy_decided"][fs] = {
                k: (None if np.isnan(v) else float(v)) for k, v in zip(keys, r.accuracy_decided)
            }
            out["contacts_per_decision"][fs] = dict(zip(keys, map(float, r.mean_contacts)))
            out["forced"][fs] = dict(zip(keys, map(int, r.forced)))
            out["contacts_distribution"][fs] = {k: h.tolist() for k, h in zip(keys, r.contacts_histogram())}
            out["confusion"][fs] = {}
            for t in self.confusion_thresholds:
                m = r.confusion(self._index(t))
                out["confusion"][fs][threshold_key(t)] = {
                    "rows": "instructed (true) touch, classes order",
                    "columns": list(TOUCH_CLASSES) + ["forced"],
                    "counts": m.tolist(),
                    "rate": (m / np.maximum(m.sum(axis=1, keepdims=True), 1)).round(6).tolist(),
                }
        return out


def run_experiment(
    train_X: np.ndarray,
    train_y: np.ndarray,
    test_X: np.ndarray,
    test_y: np.ndarray,
    feature_sets=PAPER_FEATURE_SETS,
    thresholds=PAPER_THRESHOLDS,
    iterations: int = PAPER_SIMULATED_ITERATIONS,
    seed: int = 0,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    confusion_thresholds=(0.99,),
    regularisation: float = 1e-3,
) -> ExperimentResult:
    """Run the simulated experiment on given contacts.

    Args:
        train_X, test_X: shape ``(N, 2)`` features in ``constants.PAPER_FEATURES`` order.
        train_y, test_y: shape ``(N,)`` class indices into ``constants.TOUCH_CLASSES``.
        feature_sets: names from ``constants.PAPER_FEATURE_SETS`` (the synthetic sets have the paper's features).
        thresholds: belief thresholds, each in [0, 1).
        iterations: trials per threshold (and per feature set).
        seed: seed of the trial draws (the same draws for every feature set).
        confusion_thresholds: thresholds whose confusion matrices are kept (each must be run).
    """
    unknown = [fs for fs in feature_sets if fs not in PAPER_FEATURE_SETS]
    if unknown or not feature_sets:
        raise ConfigError(
            f"unknown feature set(s) {', '.join(unknown) or 'none'}; known: {', '.join(PAPER_FEATURE_SETS)}"
        )
    if int(iterations) < 1:
        raise ConfigError(f"iterations must be >= 1, got {iterations}")
    thresholds = np.asarray(sorted({round(float(t), 6) for t in thresholds}))
    for t in confusion_thresholds:
        if not np.any(np.isclose(thresholds, t)):
            thresholds = np.sort(np.append(thresholds, round(float(t), 6)))
    timing: dict = {}
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    draws = TrialDraws.draw(test_y, len(thresholds), int(iterations), rng, max_contacts)
    results, models = {}, {}
    for fs in feature_sets:
        cols = [PAPER_FEATURES.index(f) for f in FEATURE_SETS[fs]]
        model = TouchModel(FEATURE_SETS[fs], regularisation).fit(train_X[:, cols], train_y)
        ll = model.log_likelihood(test_X[:, cols])
        results[fs] = run_trials(ll, test_y, thresholds, int(iterations), rng, max_contacts, draws=draws)
        models[fs] = model
    timing["trials_s"] = time.perf_counter() - t0
    return ExperimentResult(
        thresholds,
        results,
        models,
        int(iterations),
        int(seed),
        int(max_contacts),
        tuple(float(t) for t in confusion_thresholds),
        info={"timing": timing},
    )


def synthetic_experiment(**kwargs) -> ExperimentResult:
    """``run_experiment`` on the ten synthetic data sets (generated and segmented on first use)."""
    t0 = time.perf_counter()
    train, test = training_set(), testing_set()
    t_data = time.perf_counter() - t0
    result = run_experiment(train.X, train.y(), test.X, test.y(), **kwargs)
    result.info.update(
        {
            "data": "synthetic (perception.synthetic); five training sets from the left upper arm, five test sets from other parts",
            "n_train": int(len(train.labels)),
            "n_test": int(len(test.labels)),
            "missed_touches": {"train": train.missed, "test": test.missed},
        }
    )
    result.info["timing"]["data_s"] = t_data
    return result
