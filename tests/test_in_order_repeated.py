"""The in-order protocols on recordings whose answer is known by hand: a single touch's own contacts
against the live protocol (the participant repeats the instructed touch until the robot decides),
through ``repeated_in_order_trials``, ``evaluate`` and the ``evaluate`` command on import files."""

import csv
import json
from pathlib import Path

import numpy as np

from sessions.analysis.evaluation import evaluate, in_order_trials, repeated_in_order_trials
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]
# one weak contact for class 0 of two: posterior 0.6 after one, then 0.69, 0.77, 0.84, 0.884, 0.919 (eq. 4)
WEAK = np.log([[0.6, 0.4]])


def strict_json(text: str):
    """Parse as RFC 8259 JSON: NaN / Infinity are not JSON."""

    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_weak_single_contacts_decide_only_when_the_touch_is_repeated():
    lls = [WEAK] * 14
    single = in_order_trials(lls, [0] * 14, [0.0, 0.9])
    assert single.accuracy.tolist() == [1.0, 0.0] and single.forced.tolist() == [0, 14]
    r = repeated_in_order_trials(lls, [0] * 14, [0.0, 0.9], max_contacts=20)
    # threshold 0: every touch is its own trial, decided on its contact (as the single-touch protocol)
    assert r.started[0].all() and r.decided[0].tolist() == [0] * 14 and r.contacts[0].tolist() == [1] * 14
    # 0.9: 1.5^6 / (1.5^6 + 1) = 0.919 is the first posterior above 0.9: trials start at touches 0, 6, 12;
    # the third has only two touches left: undecided because the recording ran out, not because of the cap
    assert np.flatnonzero(r.started[1]).tolist() == [0, 6, 12]
    assert r.decided[1][[0, 6, 12]].tolist() == [0, 0, -1]
    assert r.contacts[1][[0, 6, 12]].tolist() == [6, 6, 2] and r.touches[1][[0, 6, 12]].tolist() == [6, 6, 2]
    assert r.ran_out[1].tolist() == [False] * 12 + [True, False]
    assert r.trials.tolist() == [14, 3] and r.forced.tolist() == [0, 1] and r.ran_out_count.tolist() == [0, 1]
    assert r.accuracy[1] == 2 / 3 and r.accuracy_complete[1] == 1.0
    assert r.mean_contacts[1] == 14 / 3 and r.mean_touches[1] == 14 / 3


def test_the_cap_streams_of_class_and_group_empty_touches_and_the_rest_of_a_deciding_touch():
    # the cap: 4 contacts never reach 0.9 (0.835); undecided at the cap, not ran out; next trial after it
    r = repeated_in_order_trials([WEAK] * 8, [0] * 8, [0.9], max_contacts=4)
    assert np.flatnonzero(r.started[0]).tolist() == [0, 4] and r.contacts[0][[0, 4]].tolist() == [4, 4]
    assert r.forced.tolist() == [2] and r.ran_out_count.tolist() == [0]
    # touches of another class or another participant in between are not part of the stream
    flip = WEAK[:, ::-1]  # one weak contact for class 1
    lls = [WEAK, flip, WEAK, flip] * 3
    true = [0, 1] * 6
    groups = ["p1", "p1", "p2", "p2"] * 3  # each (group, class) stream: 3 touches
    r = repeated_in_order_trials(lls, true, [0.8], groups=groups)
    # 1.5^4 / (1.5^4 + 1) = 0.835 > 0.8 needs 4 contacts: every stream of 3 touches runs out
    assert r.trials.tolist() == [4] and r.ran_out_count.tolist() == [4]
    assert np.flatnonzero(r.started[0]).tolist() == [0, 1, 2, 3] and r.contacts[0][:4].tolist() == [3] * 4
    one_group = repeated_in_order_trials(lls, true, [0.8])  # one group: streams of 6 touches per class
    assert np.flatnonzero(one_group.started[0]).tolist() == [0, 1, 8, 9]
    assert one_group.decided[0][[0, 1]].tolist() == [0, 1] and one_group.contacts[0][[0, 1]].tolist() == [4, 4]
    # an empty touch adds nothing (the participant touches again); a deciding touch's later contacts are
    # not used: the next trial starts at the next touch
    strong_then_wrong = np.log([[0.95, 0.05], [0.01, 0.99], [0.01, 0.99]])
    lls = [np.zeros((0, 2)), WEAK, strong_then_wrong, WEAK, WEAK]
    r = repeated_in_order_trials(lls, [0] * 5, [0.9])
    assert np.flatnonzero(r.started[0]).tolist() == [0, 3]
    # 0.6 then 0.6 * 0.95 -> posterior 0.966: decided after 2 contacts spanning touches 0..2
    assert r.decided[0][0] == 0 and r.contacts[0][0] == 2 and r.touches[0][0] == 3
    assert r.decided[0][3] == -1 and r.ran_out[0][3] and r.contacts[0][3] == 2


def test_evaluate_reports_both_in_order_protocols_on_weak_alternating_contacts():
    # two classes, one contact per touch: pressure mu +/- 0.05 alternating by touch, class means 0.04
    # apart, duration the same for all; folds by pairs of touches, so every training set holds the pairs
    # whole and the fitted Gaussians are exact: variance 0.05^2 (+ a 1e-3 ridge of the pooled variance).
    # log LR for the touch's class: +0.04 * 0.14 / 0.005 = +1.12 (on the + side), -0.48 (on the - side);
    # one contact: at most 1 / (1 + e^-1.12) = 0.754 < 0.9, so every single-touch trial is undecided.
    # Repeated, each test stream is + - + - ... over 20 touches: cumulative 1.12, 0.64, 1.76, 1.28, 2.40 >
    # ln 9: decided after 5 touches; the next trial starts on a - touch and needs 8 (-0.48, 0.64, 0.16,
    # 1.28, 0.80, 1.92, 1.44, 2.56); the third has 7 touches left: the recording runs out.
    per = 40
    touch_class = np.repeat([0, 1], per)
    pos = np.tile(np.arange(per), 2)
    touch_fold = (pos // 2) % 2
    side = np.where(pos % 2 == 0, 1.0, -1.0)
    # the first touch of each class is on its own side (hard above its mean, soft below), the next opposite
    X = np.stack([np.where(touch_class == 0, 0.30 + 0.05 * side, 0.26 - 0.05 * side), np.full(2 * per, 0.5)], axis=1)
    res = evaluate(
        X,
        np.arange(2 * per),
        touch_class,
        touch_fold,
        ("hard", "soft"),
        feature_sets=("pressure",),
        baselines=("gaussian",),
        trials=100,
        thresholds=(0.9,),
        max_contacts=20,
    )
    i = res._index(0.9)
    single, rep = res.in_order["pressure"], res.in_order_repeated["pressure"]
    assert single.forced[i] == 2 * per and single.accuracy[i] == 0.0
    assert rep.trials[i] == 4 * 3 and rep.forced[i] == 4 and rep.ran_out_count[i] == 4
    assert sorted(rep.contacts[i][rep.started[i]].tolist()) == [5] * 4 + [7] * 4 + [8] * 4
    assert rep.accuracy[i] == 8 / 12 and rep.accuracy_complete[i] == 1.0
    assert np.array_equal(rep.touches, rep.contacts)  # one contact per touch
    data = res.to_dict()
    d = data["in_order_repeated"]["pressure"]
    assert d["trials"]["0.9"] == 12 and d["ran_out"]["0.9"] == 4 and d["touches_per_decision"]["0.9"] == 20 / 3
    # 0.99 (ln 99 = 4.595): 13 touches from the own side (1.12 + 6 x 0.64 = 4.96), then 7 left: ran out
    rows = [r for r in data["summary"] if r["method"].startswith("in-order repeated")]
    assert [(r["method"], r["n_test"], r["forced"]) for r in rows] == [
        ("in-order repeated Gaussian @0.9", 12, 4),
        ("in-order repeated Gaussian @0.99", 8, 4),
    ]
    j = res._index(0.99)
    assert sorted(rep.contacts[j][rep.started[j]].tolist()) == [7] * 4 + [13] * 4
    # threshold 0: the two in-order protocols are the same trials
    assert np.array_equal(rep.decided[0], single.decided[0]) and rep.trials[0] == 2 * per


def _weak_import(path: Path, participant: str, labels=("hard", "soft"), per: int = 40) -> Path:
    """An import file: one block per class (the participant repeats the instructed touch), each touch one
    contact on a 3 x 3 patch of an 8 x 8 grid, pressure levels alternating so one contact is weak."""
    from sessions.sources.formats.segments import Segment
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    levels = {"hard": (130.0, 110.0), "soft": (120.0, 100.0)}
    grid = np.stack(np.meshgrid(np.arange(8) * 10.0, np.arange(8) * 10.0), -1).reshape(-1, 2)
    n, gap = 10, 20
    frames = np.zeros((len(labels) * per * (n + gap) + 50, 64), np.float32)
    patch = [r * 8 + c for r in range(2, 5) for c in range(2, 5)]
    segments, start = [], 20
    for label in labels:
        for j in range(per):
            frames[start : start + n][:, patch] = levels[label][j % 2]
            segments.append(Segment(start / 50, (start + n - 1) / 50, label))
            start += n + gap
    rec = make_recording(
        frames, np.arange(len(frames)) / 50, positions=grid, segments=segments, metadata={"participant": participant}
    )
    return save_npz(rec, path)


def test_evaluate_command_on_an_import_file_reports_the_repeated_protocol(tmp_path):
    path = _weak_import(tmp_path / "weak.npz", "p01")
    r = cli(
        "evaluate",
        "--from",
        path,
        "--folds",
        2,
        "--baselines",
        "gaussian",
        "--trials",
        200,
        "--threshold",
        "0.9",
        "--no-plots",
        "--feature-sets",
        "both",
        "--out",
        tmp_path / "ev",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = strict_json(r.stdout)
    single, rep = out["in_order"]["both"], out["in_order_repeated"]["both"]
    assert single["touches"] == rep["touches"] == 80
    # one contact per touch: a single-touch trial has one contact; at 0.99 no one contact is enough
    assert single["contacts_per_decision"]["0.9"] == 1.0 and single["forced"]["0.99"] == 80
    assert rep["trials"]["0.0"] == 80 and rep["accuracy"]["0.0"] == single["accuracy"]["0.0"]
    assert rep["touches_per_decision"]["0.9"] == rep["contacts_per_decision"]["0.9"] > 1.0
    assert rep["trials"]["0.9"] < 80 and rep["forced"]["0.9"] < rep["trials"]["0.9"]
    assert rep["accuracy"]["0.9"] > single["accuracy"]["0.9"] and rep["accuracy"]["0.99"] > single["accuracy"]["0.99"]
    # every undecided trial is the end of a stream (one per class and fold) or the cap
    assert rep["ran_out"]["0.9"] <= 2 * 2
    # the table, the CSV and the Markdown say what the JSON says
    assert "in-order repeated (live protocol" in r.stderr
    with open(tmp_path / "ev" / "in_order.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    row = next(x for x in rows if x["protocol"] == "repeated" and x["features"] == "both" and x["threshold"] == "0.9")
    assert int(row["trials"]) == rep["trials"]["0.9"] and int(row["ran_out"]) == rep["ran_out"]["0.9"]
    assert float(row["accuracy"]) == round(rep["accuracy"]["0.9"], 6)
    assert len(rows) == 2 * 3  # two protocols x the run's thresholds (0.0, 0.9 and 0.99 for the confusion)
    md = (tmp_path / "ev" / "evaluation.md").read_text()
    assert "### In-order protocols at the headline thresholds" in md and "| both, in-order repeated |" in md
    summary = [x for x in out["summary"] if x["method"].startswith("in-order repeated")]
    assert [x["n_test"] for x in summary] == [rep["trials"]["0.9"], rep["trials"]["0.99"]]
    assert str(tmp_path / "ev" / "in_order.csv") in out["outputs"]


def test_evaluate_json_on_stdout_is_strict_when_a_figure_is_undefined(tmp_path):
    # grouped: p02 recorded only hard touches, so the fold testing p01 has one trained class and is
    # skipped; one fold left, its intervals are undefined (NaN inside), null on stdout as in the file
    a = _weak_import(tmp_path / "p01.npz", "p01")
    b = _weak_import(tmp_path / "p02.npz", "p02", labels=("hard",), per=20)
    r = cli(
        "evaluate",
        "--from",
        a,
        b,
        "--cv",
        "grouped",
        "--baselines",
        "gaussian",
        "--trials",
        50,
        "--threshold",
        "0.9",
        "--no-plots",
        "--feature-sets",
        "both",
        "--out",
        tmp_path / "ev",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = strict_json(r.stdout)
    assert "NaN" not in r.stdout and out["settings"]["folds"] == 2
    assert out["sequential"]["both"]["ci_folds"]["0.9"] == [None, None]
    assert out["in_order_repeated"]["both"]["ci_folds"]["0.9"] == [None, None]
    assert out == strict_json((tmp_path / "ev" / "evaluation.json").read_text()) | {"outputs": out["outputs"]}
