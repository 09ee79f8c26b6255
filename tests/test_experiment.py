import csv
import json
import os

import numpy as np
import pytest

from perception.constants import PAPER_THRESHOLDS, TOUCH_CLASSES
from sessions.analysis.evaluation.experiment import run_experiment
from sessions.analysis.reports.sequential import threshold_key
from perception.model import TouchModel

from tests.fixtures.cli import cli as run_cli


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    # a fresh data-set cache: the first command generates the synthetic sets, the next reuse them
    global CACHE
    CACHE = str(tmp_path_factory.mktemp("cache"))


def cli(*args, check=True):
    p = run_cli(*args, env={**os.environ, "TOUCH_EMOTION_CACHE_DIR": CACHE})
    if check:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    p = cli("experiment", "--trials", "500", "--json", "--seed", "3", "--confusion-at", "0.5", "--out", str(out))
    return json.loads(p.stdout), p.stderr, out


def test_experiment_cli_shows_the_papers_ordering(experiment):
    data, table, _ = experiment
    acc = data["accuracy"]
    key = "0.99"
    assert set(acc) == {"duration", "pressure", "both"}
    assert set(acc["both"]) == {threshold_key(t) for t in PAPER_THRESHOLDS}
    assert acc["both"][key] > acc["pressure"][key] > acc["duration"][key]
    # accumulating evidence helps: accuracy at 0.99 above the single-contact accuracy (threshold 0)
    assert acc["both"][key] > acc["both"]["0.0"] and acc["pressure"][key] > acc["pressure"]["0.0"]
    # threshold 0 decides on the first contact, 0.99 needs more on average
    assert data["contacts_per_decision"]["both"]["0.0"] == 1.0
    assert data["contacts_per_decision"]["duration"][key] > data["contacts_per_decision"]["both"][key] > 1.0
    # the paper's figures are printed next to ours, with the forced counts
    assert "53.15%" in table and "87.20%" in table and "95.00%" in table and "forced" in table
    assert data["paper_accuracy_at_0.99"] == {"duration": 0.5315, "pressure": 0.872, "both": 0.95}


def test_experiment_confusion_forced_and_distribution_are_consistent(experiment):
    data, _, _ = experiment
    for fs in ("duration", "pressure", "both"):
        for key in ("0.99", "0.5"):
            cm = np.array(data["confusion"][fs][key]["counts"])
            assert cm.shape == (4, 5) and cm.sum() == 500
            assert cm[:, 4].sum() == data["forced"][fs][key]  # forced column = forced count
            assert np.trace(cm[:, :4]) / 500 == pytest.approx(data["accuracy"][fs][key])
            hist = data["contacts_distribution"][fs][key]
            assert sum(hist) == 500
            assert np.dot(np.arange(1, len(hist) + 1), hist) / 500 == pytest.approx(
                data["contacts_per_decision"][fs][key]
            )
    # duration cannot tell hard from soft: those trials end forced at 0.99 rather than being guessed
    assert data["forced"]["duration"]["0.99"] > 100


def test_experiment_writes_csv_json_and_png(experiment):
    data, _, out = experiment
    saved = json.loads((out / "experiment.json").read_text())
    assert saved["accuracy"] == data["accuracy"]
    rows = list(csv.DictReader(open(out / "accuracy.csv")))
    assert len(rows) == 3 * 21
    row = next(r for r in rows if r["feature_set"] == "both" and r["threshold"] == "0.99")
    assert float(row["accuracy"]) == pytest.approx(data["accuracy"]["both"]["0.99"], abs=1e-6)
    assert len(list(csv.reader(open(out / "confusion.csv")))) == 1 + 3 * 2 * 4
    for png in ("accuracy_vs_threshold.png", "confusion_0.99.png", "confusion_0.5.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"](./{png})" in (out / "experiment.md").read_text()  # the report links the figure beside it
    assert "data:image/png;base64," in (out / "experiment.html").read_text()


def test_experiment_bad_arguments_are_one_line_errors(tmp_path):
    p = cli("experiment", "--threshold", "0.5,1.5", "--out", str(tmp_path), check=False)
    assert p.returncode != 0 and "Traceback" not in p.stderr and "threshold must be in [0, 1)" in p.stderr
    p = cli("experiment", "--feature-sets", "colour", "--out", str(tmp_path), check=False)
    assert p.returncode != 0 and "Traceback" not in p.stderr and "unknown feature set" in p.stderr


def test_run_experiment_on_separable_data_is_perfect_and_seeded():
    rng = np.random.default_rng(0)
    means = np.array([[0.5, 1.0], [0.1, 1.0], [0.1, 3.0], [0.8, 0.3]])
    X = np.concatenate([rng.normal(m, [0.05, 0.3], (60, 2)) for m in means])
    y = np.repeat(np.arange(4), 60)
    a = run_experiment(X, y, X, y, iterations=300, seed=1, thresholds=[0.0, 0.99])
    b = run_experiment(X, y, X, y, iterations=300, seed=1, thresholds=[0.0, 0.99])
    assert a.accuracy("both", 0.99) == b.accuracy("both", 0.99) > 0.99
    # duration alone cannot separate classes 0 and 1: about half of their trials end forced
    assert a.results["duration"].forced[1] > 0.3 * 150
    assert a.to_dict()["classes"] == list(TOUCH_CLASSES)


def test_train_cli_writes_a_loadable_model(tmp_path):
    out = tmp_path / "m.json"
    p = cli("train", "--features", "pressure", "--out", str(out), "--json")
    summary = json.loads(p.stdout)
    m = TouchModel.load(out)
    assert m.features == ("pressure",) and summary["training_hash"] == m.training_hash
    assert sum(summary["counts"].values()) == m.counts_.sum() == 500


def test_shipped_default_model_is_the_one_train_makes(tmp_path):
    from perception.model import default_model

    out = tmp_path / "both.json"
    summary = json.loads(cli("train", "--out", str(out), "--json").stdout)
    assert summary["features"] == ["pressure", "duration"]
    assert summary["training_hash"] == default_model().training_hash, (
        "perception/data/default_model.json is stale: rerun `touch-emotion train --out perception/data/default_model.json`"
    )
