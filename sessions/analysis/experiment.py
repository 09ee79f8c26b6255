"""The paper's simulated experiment (III-A, Fig. 8 and 9) on the synthetic data sets.

Train one ``TouchModel`` per feature set (duration, pressure, both) on the training contacts; then,
for each belief threshold, run ``iterations`` trials: draw a class uniformly, then contacts of that
class from the test sets (with replacement) until the posterior crosses the threshold or the cap
is reached (forced, counted as not correct). The three feature sets see exactly the same drawn
contacts (common random numbers), so their differences come from the features alone.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.constants import (DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, FEATURES, PAPER_SIMULATED_ACCURACY_AT_099,
                        PAPER_SIMULATED_ITERATIONS, PAPER_THRESHOLDS, TOUCH_CLASSES)
from perception.decision import TrialDraws, TrialResults, run_trials
from perception.errors import ConfigError
from perception.model import TouchModel


def write_contacts_distribution(path: Path, by_feature_set: dict, max_contacts: int) -> Path:
    """CSV of how many trials took 1..max_contacts contacts, one row per (feature set, threshold).

    ``by_feature_set``: feature set -> threshold key -> histogram (list of ``max_contacts`` counts).
    """
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["feature_set", "threshold"] + [f"n{i}" for i in range(1, max_contacts + 1)])
        for fs, by_t in by_feature_set.items():
            for k, h in by_t.items():
                w.writerow([fs, k] + list(h))
    return path


def threshold_index(thresholds, threshold: float) -> int:
    """Position of ``threshold`` in the run's ``thresholds`` (float-tolerant); ConfigError if it was not run."""
    i = np.flatnonzero(np.isclose(thresholds, threshold))
    if len(i) == 0:
        raise ConfigError(f"threshold {threshold} was not run")
    return int(i[0])


def threshold_key(threshold: float) -> str:
    """JSON/CSV key of a threshold: ``"0.0"``, ``"0.05"``, ..., ``"0.99"``."""
    return repr(round(float(threshold), 6))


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
            "accuracy": {}, "accuracy_decided": {}, "contacts_per_decision": {}, "forced": {},
            "contacts_distribution": {}, "confusion": {},
            "paper_accuracy_at_0.99": dict(PAPER_SIMULATED_ACCURACY_AT_099),
            "models": {fs: {"features": list(m.features), "training_hash": m.training_hash,
                            "counts": m.counts_.tolist()} for fs, m in self.models.items()},
            "info": self.info,
        }
        for fs, r in self.results.items():
            out["accuracy"][fs] = dict(zip(keys, map(float, r.accuracy)))
            out["accuracy_decided"][fs] = {k: (None if np.isnan(v) else float(v)) for k, v in zip(keys, r.accuracy_decided)}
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

    # --- outputs ----------------------------------------------------------------------------------
    def write(self, out_dir, plots: bool = True) -> list[Path]:
        """Write ``experiment.json``, ``accuracy.csv``, ``confusion.csv``, ``contacts_distribution.csv``
        and PNG plots (``accuracy_vs_threshold.png``, ``confusion_<threshold>.png``) into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        data = self.to_dict()
        written = [out / "experiment.json"]
        written[0].write_text(json.dumps(data, indent=1) + "\n")
        keys = [threshold_key(t) for t in self.thresholds]
        with open(out / "accuracy.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["feature_set", "threshold", "accuracy", "accuracy_decided", "mean_contacts", "forced", "trials"])
            for fs in self.results:
                for k in keys:
                    ad = data["accuracy_decided"][fs][k]
                    w.writerow([fs, k, f"{data['accuracy'][fs][k]:.6f}", "" if ad is None else f"{ad:.6f}",
                                f"{data['contacts_per_decision'][fs][k]:.4f}", data["forced"][fs][k], self.iterations])
        written.append(out / "accuracy.csv")
        with open(out / "confusion.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["feature_set", "threshold", "instructed"] + list(TOUCH_CLASSES) + ["forced"])
            for fs, by_t in data["confusion"].items():
                for k, cm in by_t.items():
                    for c, row in zip(TOUCH_CLASSES, cm["counts"]):
                        w.writerow([fs, k, c] + row)
        written.append(out / "confusion.csv")
        written.append(write_contacts_distribution(out / "contacts_distribution.csv", data["contacts_distribution"],
                                                   self.max_contacts))
        if plots:
            written += self._plots(out, data)
        return written

    def _plots(self, out: Path, data: dict) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        paths = []
        colours = {"duration": "tab:red", "pressure": "tab:purple", "both": "tab:green"}
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        for fs, r in self.results.items():
            ax.plot(self.thresholds, 100 * r.accuracy, "o-", ms=3, color=colours.get(fs), label=fs)
            if fs in PAPER_SIMULATED_ACCURACY_AT_099:
                ax.plot([0.99], [100 * PAPER_SIMULATED_ACCURACY_AT_099[fs]], "x", ms=8, color=colours.get(fs))
        ax.set_xlabel("belief threshold")
        ax.set_ylabel("accuracy (%)")
        ax.set_ylim(0, 100)
        ax.set_title(f"Simulated touch (synthetic data), {self.iterations} trials/threshold\n(x = paper at 0.99)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        fig.tight_layout()
        paths.append(out / "accuracy_vs_threshold.png")
        fig.savefig(paths[-1])
        plt.close(fig)
        for t in self.confusion_thresholds:
            k = threshold_key(t)
            fig, axes = plt.subplots(1, len(self.results), figsize=(4.2 * len(self.results), 4.3), dpi=100)
            for ax, (fs, by_t) in zip(np.atleast_1d(axes), data["confusion"].items()):
                rate = np.array(by_t[k]["rate"])
                ax.imshow(rate, vmin=0, vmax=1, cmap="Blues")
                for i in range(rate.shape[0]):
                    for j in range(rate.shape[1]):
                        ax.text(j, i, f"{100 * rate[i, j]:.1f}", ha="center", va="center", fontsize=8,
                                color="white" if rate[i, j] > 0.6 else "black")
                ax.set_xticks(range(rate.shape[1]), by_t[k]["columns"], rotation=45)
                ax.set_yticks(range(rate.shape[0]), TOUCH_CLASSES)
                ax.set_xlabel("decided")
                ax.set_ylabel("instructed")
                ax.set_title(f"{fs}: {100 * data['accuracy'][fs][k]:.2f} %")
            fig.suptitle(f"Confusion at threshold {k} (synthetic data, % of trials)")
            fig.tight_layout()
            paths.append(out / f"confusion_{k}.png")
            fig.savefig(paths[-1])
            plt.close(fig)
        return paths


def run_experiment(train_X: np.ndarray, train_y: np.ndarray, test_X: np.ndarray, test_y: np.ndarray,
                   feature_sets=tuple(FEATURE_SETS), thresholds=PAPER_THRESHOLDS,
                   iterations: int = PAPER_SIMULATED_ITERATIONS, seed: int = 0,
                   max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL, confusion_thresholds=(0.99,),
                   regularisation: float = 1e-3) -> ExperimentResult:
    """Run the simulated experiment on given contacts.

    Args:
        train_X, test_X: shape ``(N, 2)`` features in ``constants.FEATURES`` order.
        train_y, test_y: shape ``(N,)`` class indices into ``constants.TOUCH_CLASSES``.
        feature_sets: names from ``constants.FEATURE_SETS``.
        thresholds: belief thresholds, each in [0, 1).
        iterations: trials per threshold (and per feature set).
        seed: seed of the trial draws (the same draws for every feature set).
        confusion_thresholds: thresholds whose confusion matrices are kept (each must be run).
    """
    unknown = [fs for fs in feature_sets if fs not in FEATURE_SETS]
    if unknown or not feature_sets:
        raise ConfigError(f"unknown feature set(s) {', '.join(unknown) or 'none'}; known: {', '.join(FEATURE_SETS)}")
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
        cols = [FEATURES.index(f) for f in FEATURE_SETS[fs]]
        model = TouchModel(FEATURE_SETS[fs], regularisation).fit(train_X[:, cols], train_y)
        ll = model.log_likelihood(test_X[:, cols])
        results[fs] = run_trials(ll, test_y, thresholds, int(iterations), rng, max_contacts, draws=draws)
        models[fs] = model
    timing["trials_s"] = time.perf_counter() - t0
    return ExperimentResult(thresholds, results, models, int(iterations), int(seed), int(max_contacts),
                            tuple(float(t) for t in confusion_thresholds), info={"timing": timing})


def synthetic_experiment(**kwargs) -> ExperimentResult:
    """``run_experiment`` on the ten synthetic data sets (generated and segmented on first use)."""
    from perception.synthetic import testing_set, training_set

    t0 = time.perf_counter()
    train, test = training_set(), testing_set()
    t_data = time.perf_counter() - t0
    result = run_experiment(train.X, train.y(), test.X, test.y(), **kwargs)
    result.info.update({
        "data": "synthetic (perception.synthetic); five training sets from the left upper arm, five test sets from other parts",
        "n_train": int(len(train.labels)), "n_test": int(len(test.labels)),
        "missed_touches": {"train": train.missed, "test": test.missed},
    })
    result.info["timing"]["data_s"] = t_data
    return result
