"""The spreads of real touches that shape the simulated participants (``perception.synthetic_parameters.POPULATION``).

Reads the real, labelled Epi head touch set (``../shared/data/epi-touch``, 100 touches per class,
recorded class by class), segments it with the project's own sensation stage
(``sessions.sources.formats.epi_touch.touch_contacts``) and prints JSON, per class of the default
mapping (press -> hard, pat -> soft, stroke -> caress, pick -> pinch), computed by
``perception.population.touch_statistics`` (the same code that fits a participant model):

- ``contacts_per_touch``: mean contacts the sensation stage finds in one touch;
- ``split_share``: share of touches found as several contacts; ``contacts_per_split_touch``: mean
  contacts of those;
- ``cv_pressure`` / ``cv_duration``: coefficient of variation (SD / mean) over all contacts;
- ``log_sigma_pressure`` / ``log_sigma_duration``: robust log-normal sigma (1.4826 x MAD of the
  log) of single-contact touches: the core spread of one touch's pressure and press time;
- ``too_hard_share`` / ``too_soft_share``: single-contact touches with pressure above 2x / below
  0.5x the class median, beyond what the log-normal core predicts (observed share minus the core's
  tail probability, floored at 0): touches pressed much harder / softer than the class usually is;
- ``partial_share``: single-contact touches lasting less than 0.5x the class median, beyond the
  core's prediction: touches that stop early;
- ``drift_log_pressure`` / ``drift_log_duration`` (over all 11 classes, the set being recorded
  class block by class block): SD of the change of the mean log feature from the first to the
  second half of a class block (50 touches each), with the sampling noise of the two half means
  removed: how much one person's touches drift over 100 touches.

    PYTHONPATH=. .venv/bin/python scripts/epi_touch_spreads.py [--path ../shared/data/epi-touch]  (default: the shared folder, see tests/fixtures/shared_data.py)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from perception.population import touch_statistics  # noqa: E402
from sessions.sources.formats.epi_touch import (
    DEFAULT_MAPPING,
    EPI_CLASSES,
    read_epi_touch,
    to_recording,
    touch_contacts,
)  # noqa: E402
from tests.fixtures.shared_data import shared_data  # noqa: E402

DEFAULT_PATH = shared_data("epi-touch")


def spreads(path) -> dict:
    data = read_epi_touch(path)
    ec = touch_contacts(to_recording(data))
    X = ec.features(("pressure", "duration"))
    first = np.full(data.n_touches, -1)
    for j in range(len(ec.touch) - 1, -1, -1):
        first[ec.touch[j]] = j
    out: dict = {
        "source": "Epi head touch set (axelholmqvist/humanoid-touch-classification @ 06004d3), "
        "segmented by perception.sensation with EPI_SENSATION",
        "path": str(path),
        "mapping": DEFAULT_MAPPING,
        "classes": {},
    }
    native = np.array([EPI_CLASSES[k] for k in ec.labels[ec.touch]])
    keep = np.isin(native, list(DEFAULT_MAPPING))
    labels = np.array([DEFAULT_MAPPING.get(n, "") for n in native])
    stats = touch_statistics(labels[keep], X[keep, 0], X[keep, 1], ec.touch[keep])
    for name, touch in DEFAULT_MAPPING.items():
        rows = np.flatnonzero(ec.labels == EPI_CLASSES.index(name))
        out["classes"][touch] = {
            "native_class": name,
            **stats[touch],
            "missed_share": float(np.mean(ec.contacts_per_touch[rows] == 0)),
        }
    for k, name in enumerate(("pressure", "duration")):
        diffs, noise = [], []
        for c in range(len(EPI_CLASSES)):
            rows = np.flatnonzero(ec.labels == c)
            rows = rows[first[rows] >= 0]
            lv = np.log(X[first[rows], k])
            half = len(lv) // 2
            diffs.append(lv[half:].mean() - lv[:half].mean())
            noise.append(lv[:half].var(ddof=1) / half + lv[half:].var(ddof=1) / (len(lv) - half))
        excess = float(np.mean(np.square(diffs)) - np.mean(noise))
        out[f"drift_log_{name}"] = math.sqrt(max(0.0, excess))
        out[f"drift_log_{name}_raw_sd"] = float(np.sqrt(np.mean(np.square(diffs))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--path", default=str(DEFAULT_PATH), help="folder of the Epi touch set")
    args = ap.parse_args(argv)
    try:
        result = spreads(args.path)
    except Exception as exc:  # noqa: BLE001 - a script: one line
        print(f"epi_touch_spreads: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
