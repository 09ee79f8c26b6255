"""Grouped in-order evaluation of online adaptation, and the speed-accuracy trade-off."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from perception.constants import TOUCH_CLASSES
from perception.errors import ConfigError
from sessions.analysis.evaluation.online_adaptation import (
    InOrderTrial,
    grouped_adaptation,
    run_in_order,
    simulated_population,
)
from sessions.analysis.evaluation import grouped_folds
from sessions.analysis.reports.stats import TrialArrays, speed_accuracy_rows, target_thresholds
from perception.model import TouchModel
from tests.fixtures.cli import cli

MEANS = np.array([[0.5, 1.0], [0.2, 1.0], [0.15, 2.5], [0.8, 0.3]])
SD = np.array([[0.08, 0.25], [0.05, 0.25], [0.05, 0.5], [0.08, 0.08]])


def participant(rng, name, scale, n_per_class=6, contacts=6):
    """Gaussian contacts around the class means with this participant's pressure/duration scale."""
    trials = []
    for k in rng.permutation(np.repeat(np.arange(4), n_per_class)):
        X = np.abs(MEANS[k] * scale + SD[k] * rng.standard_normal((contacts, 2)))
        trials.append(InOrderTrial(name, TOUCH_CLASSES[k], X, np.cumsum(X[:, 1] + 0.5)))
    return trials


def test_speed_accuracy_rows_and_the_target_threshold():
    recs = []
    # threshold 0.3: 3 of 4 correct, 1 contact and 1 s each; 0.9: 4 of 4, 2 contacts, 3 s; participant A/B
    for th, correct, contacts, secs in ((0.3, [1, 1, 1, 0], 1, 1.0), (0.9, [1, 1, 1, 1], 2, 3.0)):
        for i, ok in enumerate(correct):
            recs.append(
                {
                    "trial": i + 1,
                    "threshold": th,
                    "instructed": "hard",
                    "decided": "hard" if ok else "soft",
                    "forced": False,
                    "contacts_used": contacts,
                    "t_start": 10.0,
                    "t": 10.0 + secs,
                    "participant": "A" if i < 2 else "B",
                }
            )
    rows = speed_accuracy_rows(TrialArrays.from_records(recs))
    pooled = {r["threshold"]: r for r in rows if r["participant"] == "all"}
    assert pooled[0.3]["accuracy"] == 0.75 and pooled[0.9]["accuracy"] == 1.0
    assert pooled[0.3]["contacts_mean"] == 1 and pooled[0.9]["seconds_mean"] == pytest.approx(3.0)
    assert {r["participant"] for r in rows} == {"all", "A", "B"}
    t = {x["participant"]: x for x in target_thresholds(rows, 0.7)}
    assert t["all"]["threshold"] == 0.3 and t["A"]["threshold"] == 0.3  # A is always right: the faster one
    assert t["B"]["threshold"] == 0.9  # B errs at 0.3 (50 %)
    t = {x["participant"]: x for x in target_thresholds(rows, 1.0)}
    assert t["all"]["threshold"] == 0.9
    none = target_thresholds([r for r in rows if r["threshold"] == 0.3], 0.99)
    assert all(not x["reached"] and x["threshold"] is None for x in none if x["participant"] in ("all", "B"))


def test_in_order_adaptation_learns_a_participant_unlike_the_training_population():
    rng = np.random.default_rng(0)
    train = [t for p in range(4) for t in participant(rng, f"p{p}", np.array([1.0, 1.0]))]
    X = np.concatenate([t.X for t in train])
    y = np.concatenate([[t.label] * len(t.X) for t in train])
    prior = TouchModel().fit(X, y)
    odd = participant(rng, "odd", np.array([0.55, 1.8]), n_per_class=8)  # presses lightly and slowly
    fixed = run_in_order(prior, odd, 0.9)
    adapted = run_in_order(prior, odd, 0.9, mode="supervised", strength=2.0)
    acc = lambda rs: np.mean([r["correct"] for r in rs])  # noqa: E731
    assert acc(fixed) < 0.8 and acc(adapted) > acc(fixed) + 0.1
    assert [r["model_version"] for r in adapted] == list(range(len(odd)))  # every trial learnt, in order
    assert all(r["model_version"] is None for r in fixed)
    # a prior strength far above the participant's contacts is the fixed model, trial for trial
    # (an infinite one is refused: it would be recorded as null and resumed at the default)
    stiff = run_in_order(prior, odd, 0.9, mode="supervised", strength=1e12)
    key = lambda rs: [(r["decided"], r["contacts_used"], r["t"]) for r in rs]  # noqa: E731
    assert key(stiff) == key(fixed)
    with pytest.raises(ConfigError, match="finite"):
        run_in_order(prior, odd, 0.9, mode="supervised", strength=float("inf"))
    # the seconds are those of the contact that decided
    r = fixed[0]
    assert r["t"] == pytest.approx(odd[0].t_end[r["contacts_used"] - 1])


def test_grouped_adaptation_result_on_a_population():
    rng = np.random.default_rng(1)
    scales = [np.array([1.0, 1.0]), np.array([1.2, 0.8]), np.array([0.8, 1.3]), np.array([0.6, 1.7])]
    trials = [t for i, s in enumerate(scales) for t in participant(rng, f"p{i}", s, n_per_class=4)]
    folds = grouped_folds([t.participant for t in trials])
    assert np.array_equal(folds, np.repeat(np.arange(4), 16))
    result, records = grouped_adaptation(
        trials, (0.3, 0.9), modes=("supervised",), strength=2.0, stratified_k=4, target_accuracy=0.5
    )
    series = {r["series"] for r in result["headline"]}
    assert series == {"grouped/off", "grouped/supervised", "stratified/off"}
    # every series runs every trial at every threshold
    for s in series:
        assert sum(r["series"] == s for r in records) == len(trials) * 2
    head = {(r["series"], r["threshold"]): r for r in result["headline"]}
    per = [r for r in result["per_participant"] if r["threshold"] == 0.9]
    assert head[("grouped/off", 0.9)]["accuracy"] == pytest.approx(np.mean([r["grouped/off"] for r in per]))
    g = next(x for x in result["gains"] if x["threshold"] == 0.9)
    assert g["gain_mean"] == pytest.approx(np.mean([r["grouped/supervised"] - r["grouped/off"] for r in per]))
    assert g["gain_ci_low"] <= g["gain_mean"] <= g["gain_ci_high"]
    # the odd participant (p3) is the one a model of the others reads worst, and adaptation helps them
    p3 = next(r for r in per if r["participant"] == "p3")
    assert p3["grouped/supervised"] > p3["grouped/off"]
    assert {t["series"] for t in result["target"]} == series


def test_evaluate_adapt_cli_on_simulated_participants(tmp_path):
    out = tmp_path / "eval"
    r = cli(
        "evaluate",
        "--dataset",
        "simulated-population",
        "--population-size",
        3,
        "--trials-per-touch",
        1,
        "--contacts-per-trial",
        3,
        "--folds",
        2,
        "--adapt",
        "supervised",
        "--adapt-strength",
        5,
        "--threshold",
        "0.3,0.9",
        "--target-accuracy",
        0.5,
        "--out",
        out,
        "--json",
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)["result"]
    assert res["settings"]["participants"] == 3 and res["settings"]["trials"] == 12
    assert "grouped-vs-stratified gap" in r.stderr and "target 50 %" in r.stderr
    for name in (
        "adaptation.json",
        "adaptation.md",
        "headline.csv",
        "gains.csv",
        "speed_accuracy.csv",
        "target_threshold.csv",
        "trials.csv",
        "plots/speed_accuracy.png",
    ):
        assert (out / name).is_file(), name
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 12 * 2  # three series, every trial, two thresholds
    # the simulated population's participants differ (their own gain and tempo)
    pop = simulated_population(3, 1, 3, seed=0)
    means = [np.mean([t.X[:, 0].mean() for t in pop if t.participant == p]) for p in ("sim01", "sim02", "sim03")]
    assert len(set(np.round(means, 4))) == 3


def test_evaluate_adapt_on_a_set_without_participants_is_one_line(tmp_path):
    r = cli("evaluate", "--dataset", "epi-touch", "--from", tmp_path, "--adapt", "supervised")
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode != 0 and len(lines) == 1 and "no participant groups" in lines[0], r.stderr


def test_export_tabulates_and_plots_speed_accuracy_with_a_target(tmp_path):
    from tests.test_session_cli import SMALL, journal

    r = cli(
        "run",
        "--trials-per-touch",
        1,
        "--threshold",
        0.3,
        "--threshold",
        0.9,
        "--seed",
        2,
        "--out",
        tmp_path / "s",
        "--json",
        *SMALL,
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    r = cli("export", folder, "--out", tmp_path / "x", "--target-accuracy", 0.5, "--format", "csv,json,md")
    assert r.returncode == 0, r.stderr
    out = next(p for p in (tmp_path / "x").iterdir() if p.is_dir() and p.name != "parquet")
    with open(out / "speed_accuracy.csv") as f:
        speed = list(csv.DictReader(f))
    with open(out / "accuracy.csv") as f:
        acc = {float(r["threshold"]): float(r["accuracy"]) for r in csv.DictReader(f)}
    rows = journal(folder)
    for s in speed:
        th = float(s["threshold"])
        mine = [x for x in rows if x["threshold"] == th]
        assert float(s["accuracy"]) == pytest.approx(acc[th])
        assert float(s["contacts_mean"]) == pytest.approx(np.mean([x["contacts_used"] for x in mine]))
        assert float(s["seconds_mean"]) == pytest.approx(np.mean([x["t"] - x["t_start"] for x in mine]))
    summary = json.loads((out / "summary.json").read_text())
    target = summary["target"][0]
    reached = [float(s["threshold"]) for s in speed if float(s["accuracy"]) >= 0.5]
    if reached:
        best = min((s for s in speed if float(s["accuracy"]) >= 0.5), key=lambda s: float(s["seconds_mean"]))
        assert target["threshold"] == float(best["threshold"])
    else:
        assert target["reached"] is False
    md = (out / "report.md").read_text()
    assert "Speed-accuracy trade-off" in md and (out / "plots" / "speed_accuracy.png").is_file()
    r = cli("export", folder, "--out", tmp_path / "y", "--target-accuracy", 1.5)
    assert r.returncode != 0 and "target-accuracy" in r.stderr and "Traceback" not in r.stderr


def test_evaluate_from_recorded_sessions_with_adaptation(tmp_path):
    """Labelled recordings of three participants (session folders): one in-order trial per recorded
    trial, grouped by pseudonym; the trials' contacts are the recorded ones."""
    from tests.test_session_cli import journal

    sessions = []
    for k, who in enumerate(("p01", "p02", "p03")):
        r = cli(
            "run",
            "--participant",
            who,
            "--trials-per-touch",
            1,
            "--threshold",
            "0.99",
            "--seed",
            30 + k,
            "--parts",
            "left_upper_arm",
            "--quiet",
            "--json",
            "--out",
            tmp_path / "s",
        )
        assert r.returncode == 0, r.stderr
        sessions.append(json.loads(r.stdout)["session_dir"])
    r = cli(
        "evaluate",
        "--from",
        *sessions,
        "--adapt",
        "supervised",
        "--adapt-strength",
        5,
        "--folds",
        2,
        "--threshold",
        "0.5,0.9",
        "--no-plots",
        "--out",
        tmp_path / "ev",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)["result"]
    assert res["settings"]["participants"] == 3 and res["settings"]["trials"] == 12
    assert {p["participant"] for p in res["per_participant"]} == {"p01", "p02", "p03"}
    with open(tmp_path / "ev" / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    recorded = sum(len(journal(s)) for s in sessions)
    assert len(rows) == 3 * recorded * 2  # three series, every recorded trial, two thresholds
    assert "labelled touches of 3 participant(s)" in r.stderr
