"""Rows of sequential-trial results (``perception.decision.TrialResults`` per feature set and
belief threshold), shared by the simulated experiment and the real-data evaluation.

Thresholds are keyed by ``threshold_key`` (``"0.0"``, ``"0.05"``, ..., ``"0.99"``) in every JSON and
CSV file, so a file's threshold column reads back as the key of the JSON.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from perception.decision import TrialResults
from perception.errors import ConfigError

#: Column order of the accuracy-per-threshold CSV (``ci_low`` / ``ci_high`` only where intervals exist).
THRESHOLD_COLUMNS = [
    "feature_set",
    "threshold",
    "accuracy",
    "ci_low",
    "ci_high",
    "accuracy_decided",
    "mean_contacts",
    "forced",
    "trials",
]
#: The CSV's number formats (fractions to 6 decimals, mean contacts to 4): the files' historic cells.
THRESHOLD_CSV_FORMATS = {
    "accuracy": ".6f",
    "ci_low": ".6f",
    "ci_high": ".6f",
    "accuracy_decided": ".6f",
    "mean_contacts": ".4f",
}


def threshold_index(thresholds, threshold: float) -> int:
    """Position of ``threshold`` in the run's ``thresholds`` (float-tolerant); ConfigError if it was not run."""
    i = np.flatnonzero(np.isclose(thresholds, threshold))
    if len(i) == 0:
        raise ConfigError(f"threshold {threshold} was not run")
    return int(i[0])


def threshold_key(threshold: float) -> str:
    """JSON/CSV key of a threshold: ``"0.0"``, ``"0.05"``, ..., ``"0.99"``."""
    return repr(round(float(threshold), 6))


def threshold_rows(
    results: dict[str, TrialResults], thresholds, ci: dict[str, Sequence[tuple[float, float]]] | None = None
) -> list[dict]:
    """One row per (feature set, threshold): accuracy (forced = wrong), its interval (``ci``: feature
    set -> one ``(low, high)`` per threshold, optional), accuracy of the decided trials (None when
    none was), mean contacts per trial, forced trials and trials."""
    keys = [threshold_key(t) for t in thresholds]
    rows = []
    for fs, r in results.items():
        for i, key in enumerate(keys):
            row = {"feature_set": fs, "threshold": key, "accuracy": float(r.accuracy[i])}
            if ci is not None:
                row["ci_low"], row["ci_high"] = (float(v) for v in ci[fs][i])
            decided = float(r.accuracy_decided[i])
            row.update(
                {
                    "accuracy_decided": None if np.isnan(decided) else decided,
                    "mean_contacts": float(r.mean_contacts[i]),
                    "forced": int(r.forced[i]),
                    "trials": int(r.true.shape[1]),
                }
            )
            rows.append(row)
    return rows


def by_threshold_rows(values: dict[str, Sequence[float]], thresholds, label: str = "feature set") -> list[dict]:
    """A wide table: one row per name of ``values`` (name -> one value per threshold), one column per
    threshold key (e.g. accuracy or contacts per decision against the threshold)."""
    keys = [threshold_key(t) for t in thresholds]
    return [{label: name, **{k: float(v) for k, v in zip(keys, vs)}} for name, vs in values.items()]


def contacts_distribution_rows(results: dict[str, TrialResults], thresholds) -> list[dict]:
    """How many trials took 1..max_contacts contacts, one row per (feature set, threshold); columns
    ``feature_set``, ``threshold``, ``n1`` .. ``n<max_contacts>``."""
    keys = [threshold_key(t) for t in thresholds]
    rows = []
    for fs, r in results.items():
        for key, hist in zip(keys, r.contacts_histogram()):
            rows.append({"feature_set": fs, "threshold": key, **{f"n{i}": int(c) for i, c in enumerate(hist, start=1)}})
    return rows


def contacts_distribution_columns(max_contacts: int) -> list[str]:
    return ["feature_set", "threshold"] + [f"n{i}" for i in range(1, max_contacts + 1)]
