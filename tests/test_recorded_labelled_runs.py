"""``run --source recorded:<labelled recording>`` (issue 21 item 6): the thresholds are balanced within
each class (handed out in file order, a recording of one class per trial gave each class one
threshold, with no warning), and session.json says so; a replayed trial keeps its whole labelled
window (it ended at the live decision, so a higher threshold ran out of evidence). Windows repeated
until they end (the default for an import file, ``--trials-per-window``): tests/test_recorded_windows_repeated.py."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from fixtures.array_recording import array_recording
from tests.fixtures.cli import cli


def one_recording_per_class(path: Path, touches_per_class: int = 4) -> Path:
    """A labelled grid recording laid out as the real grid data are: one recording per class
    (its touches one after the other, one ``trial`` number per recording), concatenated."""
    from sessions.sources.formats.segments import Segment
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rec = array_recording(
        rows=8, cols=8, rate_hz=50.0, touches_per_class=touches_per_class, seed=3, name="grid8perclass"
    )
    frames, t = np.asarray(rec.frames), np.asarray(rec.t)
    rate = 50.0
    pieces, segments, n = [], [], 0
    for trial, label in enumerate(dict.fromkeys(s.label for s in rec.segments), start=1):
        for s in (s for s in rec.segments if s.label == label):
            a, b = np.searchsorted(t, s.start), np.searchsorted(t, s.end, side="right")
            lo, hi = max(0, a - 25), min(len(t), b + 25)  # half a second of idle either side
            pieces.append(frames[lo:hi])
            segments.append(Segment((n + a - lo) / rate, (n + b - 1 - lo) / rate, label, trial))
            n += hi - lo
    out = make_recording(
        np.concatenate(pieces),
        np.arange(n) / rate,
        positions=rec.taxel_positions,
        segments=segments,
        metadata={**rec.metadata, "layout": "grid8perclass"},
    )
    return save_npz(out, path)


def run_over(recording: Path, out: Path, *options) -> Path:
    """``run --source recorded:<recording> <options>`` to its end; the session folder."""
    r = cli("run", "--source", f"recorded:{recording}", *options, "--out", out, "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    return Path(json.loads(r.stdout)["session_dir"])


@pytest.fixture(scope="module")
def per_class(tmp_path_factory) -> Path:
    return one_recording_per_class(tmp_path_factory.mktemp("perclass") / "perclass.npz")


def test_each_class_gets_every_threshold(per_class, tmp_path):
    r = cli("run", "--source", f"recorded:{per_class}", "--out", str(tmp_path / "s"), "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    by = Counter((x["instructed"], x["threshold"]) for x in rows)
    classes = {x["instructed"] for x in rows}
    assert len(classes) == 4
    for c in classes:  # a class's touches split over both thresholds (file order gave each class one)
        assert by[(c, 0.3)] >= 1 and by[(c, 0.9)] >= 1, by
    meta = json.loads((folder / "session.json").read_text())
    assert meta["threshold_assignment"]["rule"] == "balanced within classes"
    # the windows, each repeated until it ends (its trials all at its threshold): one block a threshold
    assert meta["trials_per_window"] == "until-window-ends"
    assert meta["threshold_assignment"]["windows_per_class"] == {c: {"0.3": 1, "0.9": 1} for c in classes}
    folder = run_over(per_class, tmp_path / "one", "--trials-per-window", "one")
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    by = Counter((x["instructed"], x["threshold"]) for x in rows)
    meta = json.loads((folder / "session.json").read_text())
    assert meta["threshold_assignment"]["trials_per_class"] == {
        c: {k: v for k, v in (("0.3", by[(c, 0.3)]), ("0.9", by[(c, 0.9)]))} for c in classes
    }


def test_balanced_thresholds_split_and_turn():
    from sessions.sources.base import balanced_thresholds

    # one window of 5 touches: two blocks, recorded order kept
    got = balanced_thresholds([("hard", [(0, 1), (2, 3), (4, 5), (6, 7), (8, 9)])], (0.3, 0.9))
    assert got == [("hard", 0.3, 0, 5), ("hard", 0.9, 6, 9)]
    # single-touch windows: thresholds turn within each class, continuing over the classes
    w = [("a", [(0, 1)]), ("b", [(2, 3)]), ("a", [(4, 5)]), ("a", [(6, 7)]), ("b", [(8, 9)])]
    got = balanced_thresholds(w, (0.3, 0.9))
    assert [(x[0], x[1]) for x in got] == [("a", 0.3), ("b", 0.9), ("a", 0.9), ("a", 0.3), ("b", 0.3)]
    assert Counter(x[1] for x in got if x[0] == "b") == {0.9: 1, 0.3: 1}


def test_a_replayed_trial_keeps_its_whole_labelled_window(per_class, tmp_path):
    folder = run_over(per_class, tmp_path / "s", "--threshold", "0.3", "--trials-per-window", "one")
    meta = json.loads((folder / "session.json").read_text())
    assert meta["trials_per_window"] == "one"
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    windows = {w[0]: w for w in meta["labelled_windows"]}
    assert set(windows) == {x["trial"] for x in rows}
    assert all(windows[x["trial"]][2] > x["t"] for x in rows if not x["forced"])  # decided before the window's end
    r = cli("replay", str(folder), "--threshold", "0.3", "--threshold", "0.99", "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert rep["at_recorded_threshold"]["same_outcome"] == len(rows)
    assert "evidence_exhausted" not in rep["ended_by"]["0.99"], rep["ended_by"]
    replayed = [json.loads(x) for x in (tmp_path / "r" / "trials.jsonl").read_text().splitlines()]
    high = {x["trial"]: x for x in replayed if x["threshold"] == 0.99}
    # the rest of the labelled touch was there to decide on: more contacts than the live trial used
    assert any(x["contacts_available"] > x["recorded_contacts_used"] for x in high.values())
    # run --source recorded:<that run folder> reads the same whole windows: the same decisions (its
    # trials one for one: the default for a run's folder made so)
    again = run_over(folder, tmp_path / "again", "--threshold", "0.99")
    rerun = {x["trial"]: x for x in map(json.loads, (again / "trials.jsonl").read_text().splitlines())}
    assert {t: (x["decided"], x["contacts_used"]) for t, x in rerun.items()} == {
        t: (x["decided"], x["contacts_used"]) for t, x in high.items()
    }
