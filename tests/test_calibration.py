"""Calibrating to the lab's own robot: train --from, evaluate --from, run over a labelled recording."""

import json
from pathlib import Path

import numpy as np
import pytest

from perception.model import TouchModel
from tests.fixtures.shared_data import shared_data
from tests.fixtures.cli import cli, journal

ROOT = Path(__file__).resolve().parents[1]
EPI = shared_data("epi-touch")
needs_epi = pytest.mark.skipif(not (EPI / "training_data_x.csv").exists(), reason=f"no Epi touch data at {EPI}")


def outcome(r):
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("sessions")
    r = cli(
        "run",
        "--trials-per-touch",
        3,
        "--threshold",
        "0.9",
        "--seed",
        5,
        "--parts",
        "left_upper_arm",
        "--quiet",
        "--json",
        "--out",
        out,
    )
    return Path(outcome(r)["session_dir"])


def test_train_from_a_session_folder_records_provenance_and_sensation(session, tmp_path):
    model_path = tmp_path / "m.json"
    r = cli("train", "--from", session, "--out", model_path, "--json")
    summary = outcome(r)
    assert summary["segmentation"]["labelled_touches"] == 12
    m = TouchModel.load(model_path)
    assert m.sensation is not None and m.sensation.rate_hz == 50.0
    src = m.provenance["sources"][0]
    assert src["name"] == session.name and len(src["sha256"]) == 64 and src["kind"] == "session"
    assert set(m.provenance["per_class"]) == {"hard", "soft", "caress", "pinch"}
    assert m.provenance["software"]["touch-emotion"]
    # the contacts are the ones the live session found: same features as its journal
    recorded = sorted((c["pressure"], c["duration"]) for row in journal(session) for c in row["contacts"])
    assert int(m.counts_.sum()) == len(recorded)
    assert "contacts per labelled touch" not in r.stderr  # no warning on a clean session


def test_replay_of_a_labelled_session_follows_its_trials_and_reproduces_decisions(session, tmp_path):
    # replayed with the model it was recorded with: every trial ends as recorded
    r = cli("run", "--source", f"recorded:{session}", "--quiet", "--json", "--out", tmp_path / "a")
    rep = outcome(r)
    assert rep["scored"] and rep["trials"] == 12
    key = lambda row: (row["trial"], row["instructed"], row["decided"], row["contacts_used"], row["confidence"])  # noqa: E731
    assert [key(x) for x in journal(rep["session_dir"])] == [key(x) for x in journal(session)]
    # trained on the session, then used live and replayed with that model: the replay reproduces it
    model = tmp_path / "m.json"
    outcome(cli("train", "--from", session, "--out", model, "--json"))
    live = outcome(
        cli(
            "run",
            "--trials-per-touch",
            2,
            "--threshold",
            "0.9",
            "--seed",
            8,
            "--parts",
            "left_upper_arm",
            "--model",
            model,
            "--quiet",
            "--json",
            "--out",
            tmp_path / "b",
        )
    )
    again = outcome(
        cli(
            "run",
            "--source",
            f"recorded:{live['session_dir']}",
            "--model",
            model,
            "--quiet",
            "--json",
            "--out",
            tmp_path / "c",
        )
    )
    assert [key(x) for x in journal(again["session_dir"])] == [key(x) for x in journal(live["session_dir"])]
    # the instructed touch of every replayed trial is the recorded one, whatever the model decides
    other = outcome(
        cli("run", "--source", f"recorded:{session}", "--model", model, "--quiet", "--json", "--out", tmp_path / "d")
    )
    assert [x["instructed"] for x in journal(other["session_dir"])] == [x["instructed"] for x in journal(session)]


def test_unlabelled_recording_runs_unscored_without_paper_or_resume_hint(tmp_path):
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    v = np.zeros((400, 768), np.float32)
    v[50:80, 100:104] = 120.0
    rec = make_recording(v, np.arange(400) / 50.0, part="left_upper_arm")
    path = save_npz(rec, tmp_path / "unlabelled.npz")
    r = cli(
        "run",
        "--source",
        f"recorded:{path}",
        "--quiet",
        "--out",
        tmp_path / "o",
        "--trials-per-touch",
        1,
        "--threshold",
        "0.9",
    )
    assert "paper" not in r.stdout and "unscored" in r.stdout
    assert "resume with" not in r.stderr and "Traceback" not in r.stderr
    # the recording's end is the session's natural end: completed, exit 0, with a note of why
    assert r.returncode == 0, r.stderr
    folder = next((tmp_path / "o").iterdir())
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "completed" and meta["participant"] == "rec01"  # not the simulated sim01
    from recorder.reader import SessionReader

    notes = [e.text for e in SessionReader(folder).events() if type(e).__name__ == "OperatorNote"]
    assert any(n.startswith("the recording ended after") for n in notes), notes


def test_grouped_cv_over_three_simulated_participants(tmp_path):
    sessions = []
    for k, who in enumerate(("p01", "p02", "p03")):
        r = cli(
            "run",
            "--participant",
            who,
            "--trials-per-touch",
            2,
            "--threshold",
            "0.9",
            "--seed",
            20 + k,
            "--parts",
            "left_upper_arm",
            "--quiet",
            "--json",
            "--out",
            tmp_path / "s",
        )
        sessions.append(outcome(r)["session_dir"])
    r = cli(
        "evaluate",
        "--from",
        *sessions,
        "--cv",
        "grouped",
        "--baselines",
        "gaussian",
        "--trials",
        300,
        "--no-plots",
        "--out",
        tmp_path / "ev",
        "--json",
    )
    res = outcome(r)
    assert res["settings"]["folds"] == 3 and res["settings"]["cv"].startswith("grouped")
    assert "p01" in res["settings"]["cv_text"] and "p03" in res["settings"]["cv_text"]
    io = res["in_order"]["both"]
    assert io["touches"] == 24 and len(io["fold_accuracy"]["0.9"]) == 3
    # in-order: one trial per recorded touch (trial); the paper protocol draws trials from the pools
    assert res["sequential"]["both"]["trials"] >= 300 - 3
    md = (tmp_path / "ev" / "evaluation.md").read_text()
    assert "grouped" in md and "in-order" in md
    # one group only: a one-line error, not a crash
    one = cli(
        "evaluate",
        "--from",
        sessions[0],
        "--cv",
        "grouped",
        "--baselines",
        "gaussian",
        "--no-plots",
        "--out",
        tmp_path / "ev1",
    )
    assert one.returncode != 0 and "Traceback" not in one.stderr and "at least two groups" in one.stderr


def test_a_fold_without_a_class_is_reported_and_handled():
    from sessions.analysis.evaluation import evaluate, fold_splits, in_order_trials

    rng = np.random.default_rng(0)
    classes = ("hard", "soft", "caress", "pinch")
    touch_class = np.repeat(np.arange(4), 6)
    touch_fold = np.tile(np.arange(3), 8)
    touch_fold[touch_class == 3] = 0  # every pinch touch in fold 0: folds 1, 2 test no pinch, fold 0 trains none
    contact_touch = np.repeat(np.arange(len(touch_class)), 2)
    centres = np.array([[0.6, 0.3], [0.2, 0.4], [0.1, 2.0], [0.4, 0.8]])
    X = centres[touch_class[contact_touch]] + rng.normal(0, 0.03, (len(contact_touch), 2))
    res = evaluate(
        X, contact_touch, touch_class, touch_fold, classes, baselines=("gaussian",), trials=300, thresholds=(0.9,)
    )
    notes = " | ".join(res.settings["fold_notes"])
    assert "fold 0: no training contacts of pinch" in notes and "fold 1: no test contacts of pinch" in notes
    io = res.in_order["both"]
    assert io.true.shape == (24,)
    # pinch touches are never decided as pinch (never trained with them), the others mostly right
    i = res._index(0.9)
    assert not np.any(io.decided[i][io.true == 3] == 3)
    assert np.mean(io.decided[i][io.true != 3] == io.true[io.true != 3]) > 0.9
    splits = list(fold_splits(touch_fold, touch_class, classes))
    assert [s.missing_test for s in splits] == [(), ("pinch",), ("pinch",)] and splits[0].missing_train == ("pinch",)
    # the in-order runner: contacts in order, without replacement, undecided when they run out
    ll = [np.log([[0.7, 0.1, 0.1, 0.1], [0.7, 0.1, 0.1, 0.1]]), np.log([[0.4, 0.3, 0.2, 0.1]]), np.zeros((0, 4))]
    r = in_order_trials(ll, [0, 0, 1], thresholds=[0.5, 0.9])
    assert r.decided.tolist() == [[0, -1, -1], [0, -1, -1]] and r.contacts.tolist() == [[1, 1, 0], [2, 1, 0]]


@needs_epi
def test_epi_through_the_generic_path_matches_the_dataset_evaluation(tmp_path):
    from sessions.sources.formats import epi_touch as epi
    from sessions.sources.formats.writers import save_npz

    npz = save_npz(epi.load_epi_touch(EPI), tmp_path / "epi.npz")  # the test helper: Epi in the import format
    sens = tmp_path / "epi_sensation.json"
    sens.write_text(json.dumps(epi.EPI_SENSATION.to_dict()))
    mapping = "press:hard,pat:soft,stroke:caress,pick:pinch"
    common = [
        "--baselines",
        "gaussian",
        "--trials",
        1000,
        "--no-plots",
        "--no-synthetic",
        "--json",
        "--threshold",
        "0.5,0.9",
    ]
    generic = outcome(
        cli(
            "evaluate", "--from", npz, "--label-mapping", mapping, "--sensation", sens, "--out", tmp_path / "g", *common
        )
    )
    dataset = outcome(cli("evaluate", "--dataset", "epi-touch", "--from", EPI, "--out", tmp_path / "d", *common))
    for fs in ("both", "pressure", "duration"):
        a, b = generic["sequential"][fs], dataset["sequential"][fs]
        for t in ("0.5", "0.9"):
            lo, hi = b["ci_folds"][t]
            assert lo - 0.02 <= a["accuracy"][t] <= hi + 0.02, (fs, t, a["accuracy"][t], b["ci_folds"][t])
    # train on the converted file: the contacts the Epi evaluation found, per touch type
    model = tmp_path / "m.json"
    summary = outcome(
        cli("train", "--from", npz, "--label-mapping", mapping, "--sensation", sens, "--out", model, "--json")
    )
    assert summary["counts"] == {"hard": 101, "soft": 164, "caress": 101, "pinch": 186}
    assert TouchModel.load(model).provenance["sources"][0]["name"] == "epi.npz"


def test_train_warns_when_spikes_merge_touches_and_the_spike_filter_fixes_it(tmp_path):
    from sessions.sources.formats.segments import Segment
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rng = np.random.default_rng(4)
    pos = np.stack(np.meshgrid(np.arange(8) * 10.0, np.arange(8) * 10.0), -1).reshape(-1, 2)
    T, segs = 6000, []
    v = np.zeros((T, 64), np.float32)
    kinds = {"hard": (200.0, 20), "soft": (60.0, 20), "caress": (90.0, 80), "pinch": (150.0, 8)}
    start = 50
    for k in range(24):
        label = list(kinds)[k % 4]
        level, n = kinds[label]
        patch = [r * 8 + c for r in range(2, 5) for c in range(2, 5)]
        v[start : start + n][:, patch] = level * rng.uniform(0.9, 1.1)
        segs.append(Segment(start / 50, (start + n - 1) / 50, label, k))
        start += n + 200
    idle = np.ones(T, bool)
    for s in segs:
        idle[int(round(s.start * 50)) : int(round(s.end * 50)) + 1] = False
    rows = np.flatnonzero(idle)
    v[rows, rng.integers(0, 64, len(rows))] = 255.0  # an isolated full-scale spike on every idle frame
    path = save_npz(
        make_recording(v, np.arange(T) / 50, positions=pos, segments=segs, metadata={"sensor": "test grid"}),
        tmp_path / "grid.npz",
    )
    r = cli("train", "--from", path, "--out", tmp_path / "m.json", "--min-frames", 1)
    assert "far fewer contacts" in r.stderr and "--spike-filter median" in r.stderr
    r = cli(
        "train", "--from", path, "--out", tmp_path / "m2.json", "--min-frames", 1, "--spike-filter", "median", "--json"
    )
    summary = outcome(r)
    assert summary["segmentation"]["contacts_per_labelled_touch"] == 1.0 and not summary["warnings"]
    assert TouchModel.load(tmp_path / "m2.json").sensation.spike_filter == "median"
