"""What an evaluation measured: the single-decision methods' predictions and the sequential trials,
pooled over the folds, with their JSON form and the headline rows (the reports are ``report``'s job)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.constants import FEATURE_SETS
from perception.decision import TrialResults, confusion_counts

from ..reports.sequential import threshold_index, threshold_key
from ..reports.stats import wilson_interval
from .baselines import AUTHORS_RAW_SVM_ACCURACY
from .scores import balanced_accuracy, fold_interval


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
        return np.array(
            [
                balanced_accuracy(self.y_true[self.fold == f], self.y_pred[self.fold == f], k)
                for f in np.unique(self.fold)
            ]
        )

    def to_dict(self) -> dict:
        m = confusion_counts(self.y_true, self.y_pred, len(self.classes))[:, :-1]
        lo, hi = fold_interval(self.fold_accuracies)
        n_ok = int(np.sum(self.y_true == self.y_pred))
        return {
            "description": self.description,
            "features": list(self.features),
            "unit": self.unit,
            "classes": list(self.classes),
            "n_test": int(len(self.y_true)),
            "accuracy": self.accuracy,
            "ci_folds": [lo, hi],
            "fold_accuracies": self.fold_accuracies.tolist(),
            "plain_accuracy": self.plain_accuracy,
            "ci_wilson_plain": list(wilson_interval(n_ok, len(self.y_true))),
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
    #: feature set -> ``RepeatedInOrderResults`` pooled over folds (the live protocol on the recording)
    in_order_repeated: dict = field(default_factory=dict)
    #: feature set -> shape ``(k, H)`` repeated in-order accuracy per fold and threshold
    in_order_repeated_fold_accuracy: dict = field(default_factory=dict)

    def _index(self, threshold: float) -> int:
        return threshold_index(self.thresholds, threshold)

    def features_of(self, feature_set: str) -> list[str]:
        """The features of an evaluated feature set (a custom set's are in the settings)."""
        named = self.settings.get("feature_set_features") or {}
        return list(named.get(feature_set) or FEATURE_SETS[feature_set])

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
                rows.append(
                    {
                        "method": f"sequential Gaussian @{threshold_key(t)}"
                        if t > 0
                        else "single contact (trials @0.0)",
                        "features": fs,
                        "unit": "trial",
                        "classes": len(self.classes),
                        "n_test": int(r.true.shape[1]),
                        "accuracy": float(r.accuracy[i]),
                        "ci_low": lo,
                        "ci_high": hi,
                        "contacts_per_decision": float(r.mean_contacts[i]),
                        "forced": int(r.forced[i]),
                    }
                )
        # the in-order protocols: single touch (a trial is a touch), then repeated (trials span touches)
        for name, unit, results, folds in (
            ("in-order", "touch", self.in_order, self.in_order_fold_accuracy),
            ("in-order repeated", "trial", self.in_order_repeated, self.in_order_repeated_fold_accuracy),
        ):
            for fs, r in results.items():
                for t in shown:
                    if t == 0:
                        continue
                    i = self._index(t)
                    lo, hi = fold_interval(folds[fs][:, i])
                    n = int(r.true.shape[0]) if unit == "touch" else int(r.trials[i])
                    rows.append(
                        {
                            "method": f"{name} Gaussian @{threshold_key(t)}",
                            "features": fs,
                            "unit": unit,
                            "classes": len(self.classes),
                            "n_test": n,
                            "accuracy": float(r.accuracy[i]),
                            "ci_low": lo,
                            "ci_high": hi,
                            "contacts_per_decision": float(r.mean_contacts[i]),
                            "forced": int(r.forced[i]),
                        }
                    )
        for key, s in self.single.items():
            lo, hi = fold_interval(s.fold_accuracies)
            # a Gaussian row names its feature set (its features are listed with units in the report)
            shown = key.removeprefix("gaussian-") if key.startswith("gaussian-") else "+".join(s.features)
            rows.append(
                {
                    "method": s.description,
                    "features": shown,
                    "unit": s.unit,
                    "classes": len(s.classes),
                    "n_test": int(len(s.y_true)),
                    "accuracy": s.accuracy,
                    "ci_low": lo,
                    "ci_high": hi,
                    "contacts_per_decision": 1.0 if s.unit == "contact" else float("nan"),
                    "forced": 0,
                }
            )
        return rows

    def raw_gap(self, live_threshold: float = 0.9) -> dict | None:
        """How far the Bayesian perception is from the raw-frame classifier (``raw-svm``, one
        decision per touch, on the evaluated classes), in percentage points (Bayesian minus raw):
        the best feature set on one touch (in-order single touch at threshold 0: its first contact;
        a touch without contact counts wrong) and in the live protocol (in-order repeated at
        ``live_threshold``). None without a ``raw-svm`` run on these classes."""
        raw = self.single.get("raw-svm")
        if raw is None or tuple(raw.classes) != tuple(self.classes) or not self.in_order:
            return None
        out = {"raw_frame": {"description": raw.description, "accuracy": raw.accuracy, "touches": int(len(raw.y_true))}}
        for key, results, t in (("one_touch", self.in_order, 0.0), ("live", self.in_order_repeated, live_threshold)):
            if not results or not np.any(np.isclose(self.thresholds, t)):
                continue
            i = self._index(t)
            fs = max(results, key=lambda f: float(results[f].accuracy[i]))
            acc = float(results[fs].accuracy[i])
            out[key] = {
                "features": fs,
                "threshold": float(t),
                "accuracy": acc,
                "gap_points": 100.0 * (acc - raw.accuracy),
            }
        return out

    def raw_gap_text(self) -> str | None:
        """``raw_gap`` as one sentence for the reports and the terminal."""
        g = self.raw_gap()
        if g is None:
            return None
        r = g["raw_frame"]
        parts = [f"Raw-frame classifier ({r['description']}): {100 * r['accuracy']:.1f} % over {r['touches']} touches."]
        names = {
            "one_touch": "Bayesian perception on one touch (its first contact, best features {features})",
            "live": "Bayesian perception in the live protocol at {threshold:g} (best features {features})",
        }
        for key in ("one_touch", "live"):
            if key in g:
                d = g[key]
                parts.append(
                    f"{names[key].format(**d)}: {100 * d['accuracy']:.1f} %, "
                    f"{d['gap_points']:+.1f} points from the raw-frame classifier."
                )
        return " ".join(parts)

    def to_dict(self) -> dict:
        keys = [threshold_key(t) for t in self.thresholds]
        out: dict = {
            "real_data": True,
            "settings": self.settings,
            "classes": list(self.classes),
            "thresholds": [float(t) for t in self.thresholds],
            "summary": self.summary_rows(),
            "sequential": {},
            "baselines": {k: s.to_dict() for k, s in self.single.items()},
            "authors_reported_raw_svm_accuracy_11_classes": AUTHORS_RAW_SVM_ACCURACY,
            "info": self.info,
            "raw_baseline_gap": self.raw_gap(),
        }
        k = len(self.classes)
        for fs, r in self.sequential.items():
            ci = [fold_interval(self.fold_accuracy[fs][:, i]) for i in range(len(keys))]
            n = r.true.shape[1]
            d = {
                "features": self.features_of(fs),
                "accuracy": dict(zip(keys, map(float, r.accuracy))),
                "ci_folds": {kk: list(c) for kk, c in zip(keys, ci)},
                "ci_wilson_trials": {kk: list(wilson_interval(round(a * n), n)) for kk, a in zip(keys, r.accuracy)},
                "fold_accuracy": {kk: self.fold_accuracy[fs][:, i].tolist() for i, kk in enumerate(keys)},
                "accuracy_decided": {
                    kk: (None if np.isnan(v) else float(v)) for kk, v in zip(keys, r.accuracy_decided)
                },
                "contacts_per_decision": dict(zip(keys, map(float, r.mean_contacts))),
                "forced": dict(zip(keys, map(int, r.forced))),
                "trials": int(n),
                "contacts_distribution": {kk: h.tolist() for kk, h in zip(keys, r.contacts_histogram())},
                "confusion": {},
            }
            for t in self.confusion_thresholds:
                m = r.confusion(self._index(t), k)
                d["confusion"][threshold_key(t)] = {
                    "rows": "trial's true class, classes order",
                    "columns": list(self.classes) + ["forced"],
                    "counts": m.tolist(),
                    "rate": (m / np.maximum(m.sum(axis=1, keepdims=True), 1)).round(6).tolist(),
                }
            out["sequential"][fs] = d
        out["in_order"] = {
            fs: self._in_order_dict(fs, r, self.in_order_fold_accuracy[fs], "touch's true class")
            for fs, r in self.in_order.items()
        }
        out["in_order_repeated"] = {}
        for fs, r in self.in_order_repeated.items():
            d = self._in_order_dict(fs, r, self.in_order_repeated_fold_accuracy[fs], "trial's true class")
            d.update(
                {
                    "trials": dict(zip(keys, map(int, r.trials))),
                    "touches_per_decision": dict(zip(keys, map(float, r.mean_touches))),
                    "ran_out": dict(zip(keys, map(int, r.ran_out_count))),
                    "accuracy_complete": dict(zip(keys, map(float, r.accuracy_complete))),
                }
            )
            out["in_order_repeated"][fs] = d
        return out

    def _in_order_dict(self, fs: str, r, fold_accuracy: np.ndarray, rows: str) -> dict:
        """The JSON of one in-order protocol's results (``InOrderResults`` or ``RepeatedInOrderResults``)."""
        keys = [threshold_key(t) for t in self.thresholds]
        return {
            "features": self.features_of(fs),
            "touches": int(r.true.shape[0]),
            "accuracy": dict(zip(keys, map(float, r.accuracy))),
            "ci_folds": {kk: list(fold_interval(fold_accuracy[:, i])) for i, kk in enumerate(keys)},
            "fold_accuracy": {kk: fold_accuracy[:, i].tolist() for i, kk in enumerate(keys)},
            "contacts_per_decision": dict(zip(keys, map(float, r.mean_contacts))),
            "forced": dict(zip(keys, map(int, r.forced))),
            "confusion": {
                threshold_key(t): {
                    "rows": rows,
                    "columns": list(self.classes) + ["undecided"],
                    "counts": r.confusion(self._index(t)).tolist(),
                }
                for t in self.confusion_thresholds
            },
        }
