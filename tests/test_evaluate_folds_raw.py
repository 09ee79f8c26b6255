"""``evaluate --from`` (issue 21 items 5 and 6): ``--sensation auto`` is chosen inside each fold on the
training touches only (it was chosen on all data, the held-out fold included), and every labelled
recording gets the raw-frame baseline (an RBF SVM on each touch's mean frame, same folds) with the
reports saying how far the Bayesian perception is from it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fixtures.array_recording import array_recording
from tests.fixtures.cli import cli


def _write(path: Path, participant: str, noise: float, seed: int) -> Path:
    """An 8 x 8 grid recording of one participant; ``noise``: uniform raw noise added everywhere
    (a noisier sensor, so ``--sensation auto`` chooses another dead band on it)."""
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rec = array_recording(rows=8, cols=8, rate_hz=25.0, touches_per_class=4, seed=seed, name="grid8folds")
    frames = np.asarray(rec.frames, np.float32)
    if noise:
        frames = np.clip(frames + np.random.default_rng(seed).uniform(0, noise, frames.shape), 0, 255).astype(
            np.float32
        )
    out = make_recording(
        frames,
        np.asarray(rec.t),
        positions=rec.taxel_positions,
        segments=rec.segments,
        metadata={**rec.metadata, "participant": participant},
    )
    return save_npz(out, path)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    base = tmp_path_factory.mktemp("folds")
    return _write(base / "a.npz", "A", 0.0, 3), _write(base / "b.npz", "B", 40.0, 4)


def test_auto_is_chosen_on_the_training_group_only(pair, tmp_path):
    from sessions.analysis.evaluation.labelled import load_labelled

    a, b = pair
    r = cli(
        "evaluate",
        "--from",
        str(a),
        str(b),
        "--cv",
        "grouped",
        "--sensation",
        "auto",
        "--no-plots",
        "--no-synthetic",
        "--trials",
        "200",
        "--baselines",
        "gaussian",
        "--out",
        str(tmp_path / "ev"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    per_fold = {row["fold"]: row["sensation"] for row in out["settings"]["sensation_per_fold"]}
    alone = {
        "A": load_labelled([a], sensation="auto").sensation_report["chosen"],
        "B": load_labelled([b], sensation="auto").sensation_report["chosen"],
    }
    every = load_labelled([a, b], sensation="auto").sensation_report["chosen"]
    assert alone["A"] != every  # the noisy group moves the all-data choice: it would leak into its own test
    # fold 0 holds out A (groups in sorted order): chosen on B alone; fold 1 on A alone
    assert per_fold == {0: alone["B"], 1: alone["A"]}
    # settings chosen on the clean group leave the noisy group's touches without contact: that fold
    # still counts (its touches undecided in the in-order protocols), it is not left out
    assert out["in_order"]["both"]["touches"] == 32


def test_raw_frame_baseline_for_an_import_file_with_the_gap_in_every_report(pair, tmp_path):
    a, b = pair
    r = cli(
        "evaluate",
        "--from",
        str(a),
        str(b),
        "--no-plots",
        "--no-synthetic",
        "--trials",
        "200",
        "--out",
        str(tmp_path / "ev"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    raw = out["baselines"]["raw-svm"]
    assert raw["unit"] == "touch" and raw["n_test"] == 32 and "mean frame" in raw["description"]
    gap = out["raw_baseline_gap"]
    assert gap["raw_frame"]["accuracy"] == pytest.approx(raw["accuracy"])
    assert gap["live"]["gap_points"] == pytest.approx(100 * (gap["live"]["accuracy"] - raw["accuracy"]))
    for name in ("evaluation.md", "evaluation.html"):
        assert "points from the raw-frame classifier" in (tmp_path / "ev" / name).read_text()
    assert json.loads((tmp_path / "ev" / "evaluation.json").read_text())["raw_baseline_gap"] == gap


def test_touch_means_are_each_labelled_windows_mean_frame(pair, tmp_path):
    """Streamed (a lazily read import file and a session folder): the same means as from the whole
    frames; a session's parts side by side."""
    from sessions.analysis.evaluation.labelled import load_labelled
    from sessions.sources.formats.reader import load_recording

    a, _ = pair
    rec = load_recording(a)
    frames, t = np.asarray(rec.frames, np.float64), np.asarray(rec.t)
    want = np.array([frames[(t >= s.start) & (t <= s.end)].mean(axis=0) for s in rec.segments])
    data = load_labelled([a], means=True)
    np.testing.assert_allclose(data.touch_means, want, rtol=1e-6)
    r = cli("run", "--source", f"recorded:{a}", "--out", str(tmp_path / "s"), "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    session = load_labelled([folder], means=True)
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    t0 = float(rec.t[0])
    for touch, m in zip(session.touches, session.touch_means):
        inside = (t - t0 >= touch.t_start) & (t - t0 <= touch.t_end)
        np.testing.assert_allclose(m, frames[inside].mean(axis=0), rtol=1e-5)
    assert len(session.touch_means) == len(rows)


def test_touch_means_of_a_streamed_dumper_folder_equal_the_whole_recording(tmp_path):
    from sessions.analysis.evaluation import labelled, labelled_touches
    from sessions.sources.formats.dumper_conversion import from_dumper
    from sessions.sources.recorded import from_import_recording
    from sessions.sources.formats.segments import read_segments_csv
    from sessions.sources.formats.dumper import read_dumper
    from test_streamed_recordings import touched_dump, write_segments

    folder, segments = touched_dump(tmp_path / "lab")
    seg_csv = write_segments(tmp_path / "labels.csv", segments)
    streamed = labelled.load_labelled([folder], segments=str(seg_csv), means=True)
    rec = from_dumper(read_dumper(folder), read_segments_csv(seg_csv), allow_unknown_labels=True)
    whole = labelled_touches.build(
        [from_import_recording(rec, folder.name, "yarpdatadumper", "x", None)], streamed.sensation, means=True
    )
    assert streamed.touch_means.shape == (5, 768)
    np.testing.assert_allclose(streamed.touch_means, whole.touch_means, rtol=1e-6)


def test_adapt_puts_the_setting_flags_on_top_of_each_folds_auto_choice(pair, tmp_path, monkeypatch):
    """``evaluate --adapt --sensation auto --max-frames N``: every fold's chosen settings carry the
    flag, as ``evaluate --from --sensation auto`` puts flags on top of its choice (they were dropped)."""
    from sessions import cli
    from sessions.analysis.evaluation import idle

    used = []
    real = idle.learn_floor

    def spy(streams, params):
        used.append(params.max_frames)
        return real(streams, params)

    monkeypatch.setattr(idle, "learn_floor", spy)
    args = ["evaluate", "--from", *map(str, pair), "--adapt", "supervised", "--sensation", "auto", "--max-frames", "77"]
    assert cli.main([*args, "--folds", "2", "--threshold", "0.9", "--no-plots", "--out", str(tmp_path / "ad")]) == 0
    assert used[-4:] == [77] * 4, used  # each of two grouped and two stratified folds


def test_adapt_chooses_auto_inside_each_fold(pair, tmp_path, monkeypatch):
    """``evaluate --adapt --sensation auto``: the settings are chosen once per fold (grouped and
    stratified) on that fold's training touches only, never on all data (the held-out participant
    would leak into them); the held-out participant's contacts come from that fold's settings."""
    from sessions import cli
    from sessions.analysis.evaluation import idle, labelled, sensation_search
    from sessions.sources.recorded import read_recordings

    a, b = pair
    seen = []
    real = sensation_search.choose_sensation

    def spy(streams):
        seen.append((sorted({s.group for s in streams}), sum(len(s.windows) for s in streams)))
        return real(streams)

    monkeypatch.setattr(sensation_search, "choose_sensation", spy)
    out = tmp_path / "ad"
    code = cli.main(
        [
            "evaluate",
            "--from",
            str(a),
            str(b),
            "--adapt",
            "supervised",
            "--sensation",
            "auto",
            "--folds",
            "2",
            "--threshold",
            "0.9",
            "--no-plots",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    # two grouped folds (one participant each, all its 16 touches) and two stratified folds (half of all)
    assert sorted(seen[:2]) == [(["A"], 16), (["B"], 16)]
    assert len(seen) == 4 and all(n < 32 for _, n in seen)
    assert json.loads((out / "adaptation.json").read_text())["settings"]["settings_chosen_per_fold"] is True
    # B (the noisy sensor) held out is segmented with the settings chosen on A alone: as evaluate's
    # cross-validation finds, those leave B's touches without contact, unlike an all-data choice
    import csv

    with open(out / "trials.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["series"] == "grouped/off" and r["participant"] == "B"]
    alone_a = labelled.load_labelled(
        [a, b], sensation=idle.learn_floor(read_recordings([a]), real(read_recordings([a]))[0])
    )
    every = labelled.load_labelled([a, b], sensation="auto")
    b_without = lambda d: sum(1 for t in d.touches if t.group == "B" and not t.contacts)  # noqa: E731
    assert b_without(alone_a) != b_without(every)
    assert sum(int(r["contacts_used"]) == 0 for r in rows) == b_without(alone_a)
