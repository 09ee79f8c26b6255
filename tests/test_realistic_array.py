"""The realistic test arrays (tests/fixtures/realistic_array.py): the defects and touch physics
they promise are really in the frames, participants differ, and the files written by the script
(a real subprocess) are accepted by ``touch-emotion import --check``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fixtures.array_recording import array_recording
from fixtures.realistic_array import ArraySpec, realistic_recording
from sessions.sources.formats.validation import make_recording
from sessions.sources.formats.writers import save_npz
from tests.fixtures.cli import HANG_S, cli

ROOT = Path(__file__).resolve().parents[1]
SPEC = ArraySpec(rows=16, cols=24, pitch_mm=10.0, rate_hz=20.0, name="grid_test")


@pytest.fixture(scope="module")
def recs():
    return [realistic_recording(p, 0, spec=SPEC, touches_per_class=6, seed=3) for p in range(3)]


def _idle(rec) -> np.ndarray:
    idle = np.ones(len(rec.t), bool)
    for a, b in rec.metadata["generator"]["contact_frames"]:
        idle[max(0, a - 2) : b + 40] = False  # the contact and its creep
    return idle


def _touch_signal(rec, seg) -> np.ndarray:
    """(m, n) frames of a segment above each taxel's idle median, hot taxels and spikes removed
    (a 3-frame temporal median per taxel: a spike lasts one or two frames)."""
    from scipy.ndimage import median_filter

    g = rec.metadata["generator"]["array"]
    rest = np.median(rec.frames[_idle(rec)], 0)
    f, _ = rec.segment_frames(seg)
    x = median_filter(f - rest, size=(3, 1), mode="nearest")
    x[:, g["hot_stuck"] + g["hot_noisy"]] = 0
    return np.where(x > 12, x, 0.0)  # above the read noise and drift


def test_raw_frames_with_a_resting_level_and_full_scale_spikes_in_idle_frames(recs):
    for rec in recs:
        assert rec.full_scale == 255 and rec.n_taxels == 16 * 24
        f = rec.frames
        assert np.all(f == np.rint(f)) and f.min() >= 0 and f.max() <= 255
        idle = f[_idle(rec)]
        hot = rec.metadata["generator"]["array"]["hot_stuck"] + rec.metadata["generator"]["array"]["hot_noisy"]
        quiet = np.delete(idle, hot, axis=1)
        assert np.median(quiet) > 1  # a resting level, not a zero baseline
        # isolated spikes: idle frames whose maximum is far above the resting level, on one taxel
        spiky = (quiet - np.median(quiet, 0)).max(1) > 25
        assert 0.02 < spiky.mean() < 0.9
        assert quiet.max() == 255
        over = (quiet - np.median(quiet, 0)) > 25
        assert np.median(over[spiky].sum(1)) <= 2


def test_hot_taxels_are_stuck_high_or_very_noisy(recs):
    rec = recs[0]
    g = rec.metadata["generator"]["array"]
    assert g["hot_stuck"] or g["hot_noisy"]
    idle = rec.frames[_idle(rec)]
    sd = np.subtract(*np.percentile(idle, [75, 25], axis=0))  # robust to the spikes
    normal = np.setdiff1d(np.arange(rec.n_taxels), g["hot_stuck"] + g["hot_noisy"])
    for i in g["hot_stuck"]:
        assert idle[:, i].mean() >= 95
    for i in g["hot_noisy"]:
        assert sd[i] > 3 * np.median(sd[normal])


def test_the_resting_level_drifts_over_a_sitting():
    rec = realistic_recording(0, 0, spec=SPEC, touches_per_class=25, seed=3)
    g = rec.metadata["generator"]["array"]
    idle = _idle(rec)
    normal = np.setdiff1d(np.arange(rec.n_taxels), g["hot_stuck"] + g["hot_noisy"])
    level = np.median(rec.frames[:, normal], 1)  # the array's median taxel: spikes do not move it
    windows = [level[i : i + 200][idle[i : i + 200]] for i in range(0, len(level) - 200, 200)]
    means = [w.mean() for w in windows if len(w) > 50]
    assert max(means) - min(means) > 0.5


def test_a_caress_moves_and_a_pinch_is_smaller_than_a_hard_touch(recs):
    pos = recs[0].positions
    travel, area = {"caress": [], "hard": [], "pinch": []}, {"hard": [], "pinch": []}
    for rec in recs:
        for seg in rec.segments:
            if seg.label not in travel:
                continue
            x = _touch_signal(rec, seg)
            w = x.sum(1)
            keep = w > 0.3 * w.max()
            if keep.sum() < 2:
                continue
            c = (x[keep] @ pos) / w[keep, None]
            travel[seg.label].append(np.linalg.norm(c.max(0) - c.min(0)))
            if seg.label in area:
                area[seg.label].append(int((x[np.argmax(w)] > 0.25 * x.max()).sum()))
    assert np.median(travel["caress"]) > 2 * max(np.median(travel["hard"]), np.median(travel["pinch"]))
    assert np.median(travel["caress"]) > 20  # mm: across several taxels
    assert np.median(area["pinch"]) < np.median(area["hard"])


def test_repeated_touches_have_several_pressure_peaks(recs):
    from scipy.signal import find_peaks

    n_rep = 0
    for rec in recs:
        rep = set(rec.metadata["generator"]["repeated_trials"])
        for seg in rec.segments:
            if seg.trial in rep:
                n_rep += 1
                # the raw frames' total over the touch (no median: a pat at 20 Hz lasts a few frames)
                g = rec.metadata["generator"]["array"]
                f, _ = rec.segment_frames(seg)
                x = np.clip(f - np.median(rec.frames[_idle(rec)], 0), 0, None)
                x[:, g["hot_stuck"] + g["hot_noisy"]] = 0
                x[x > 0.9 * 255] = 0
                s = x.sum(1)
                peaks, _ = find_peaks(np.concatenate([[0], s, [0]]), prominence=0.2 * s.max())
                assert len(peaks) >= 2, (rec.metadata["participant"], seg)
    assert n_rep >= 2


def test_participants_differ_and_everything_is_seeded(recs):
    a = [r.metadata["generator"]["person"] for r in recs]
    assert len({round(p["gain"], 6) for p in a}) == 3 and len({tuple(p["home"]) for p in a}) == 3
    assert [r.metadata["participant"] for r in recs] == ["P01", "P02", "P03"]
    assert recs[0].metadata["sitting"] == "P01-S1"
    # the same array for everyone: same hot taxels
    assert len({tuple(r.metadata["generator"]["array"]["hot_stuck"]) for r in recs}) == 1
    again = realistic_recording(1, 0, spec=SPEC, touches_per_class=6, seed=3)
    assert np.array_equal(again.frames, recs[1].frames) and again.segments == recs[1].segments
    other_sitting = realistic_recording(1, 1, spec=SPEC, touches_per_class=6, seed=3)
    assert other_sitting.metadata["sitting"] == "P02-S2" and other_sitting.metadata["participant"] == "P02"
    assert not np.array_equal(other_sitting.frames[:100], recs[1].frames[:100])
    for r in recs:
        assert sorted(r.labels) == sorted(["hard", "soft", "caress", "pinch"] * 6)
        starts = [s.start for s in r.segments]
        ends = [s.end for s in r.segments]
        assert all(e >= s for s, e in zip(starts, ends)) and all(b > a for a, b in zip(ends, starts[1:]))


def test_the_script_writes_files_that_import_check_accepts(tmp_path):
    out = tmp_path / "arrays"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "make_array_recording.py"),
            str(out),
            "--realistic",
            "--participants",
            "2",
            "--sittings",
            "2",
            "--rows",
            "16",
            "--cols",
            "24",
            "--rate",
            "15",
            "--touches-per-class",
            "3",
            "--seed",
            "5",
        ],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert r.returncode == 0, r.stderr
    made = json.loads(r.stdout)
    assert [Path(f).name for f in made["files"]] == ["P01-S1.npz", "P01-S2.npz", "P02-S1.npz", "P02-S2.npz"]
    pos = np.loadtxt(out / "P01-S1.positions.csv", delimiter=",", skiprows=1)
    assert pos.shape == (16 * 24, 2)
    for f in made["files"]:
        c = cli("import", "--check", f)
        assert c.returncode == 0, c.stderr
        text = c.stdout + c.stderr
        assert "valid, " in text and "384 values" in text and "12 labelled segments" in text and "15.0 Hz" in text
    bad = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_array_recording.py"), str(out / "P01-S1.npz"), "--realistic"],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert bad.returncode != 0 and "Traceback" not in bad.stderr and "folder" in bad.stderr


def test_perception_benchmark_prints_per_group_figures_for_each_configuration(tmp_path):
    """scripts/perception_benchmark.py on two tiny participants (a real subprocess): every
    configuration asked for is scored leave-one-group-out, per group and pooled."""
    from fixtures.realistic_array import write_realistic_recordings

    spec = ArraySpec(rows=8, cols=8, pitch_mm=10.0, rate_hz=10.0, name="grid_bench")
    files = write_realistic_recordings(tmp_path, 2, 1, spec=spec, touches_per_class=4, seed=2)
    r = perception_benchmark(files, "default,auto,grid,raw")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["groups"] == ["P01", "P02"] and out["touches"] == 32
    for name in ("default", "auto"):
        c = out["configs"][name]
        assert set(c["segmentation"]["per_group"]) == {"P01", "P02"}
        seg = c["segmentation"]["pooled"]
        assert seg["touches"] == 32 and seg["exactly_one_contact"] + seg["no_contact"] + seg["several_contacts"] == 32
        assert set(c["feature_sets"]["both"]["per_group"]) == {"P01", "P02"}
    assert set(out["configs"]["auto"]["sensation"]) == {"P01", "P02"}  # chosen inside each fold
    assert out["configs"]["grid"]["candidates"] == 2 * len(out["feature_sets"]) * len(out["covariances"])
    assert 0 <= out["configs"]["raw"]["pooled"]["accuracy"] <= 1
    assert set(out["summary"]) >= {"default", "auto", "raw"}


def _bench_recording(path: Path, participant: str, scale: float, seed: int) -> Path:
    """An 8 x 8 grid recording of one participant, its frames times ``scale`` (a weak sensor: at 0.1
    no frame reaches the tiny grid's onset, so none of its touches gets a contact)."""
    rec = array_recording(rows=8, cols=8, rate_hz=50.0, touches_per_class=4, seed=seed, name="grid8bench")
    frames = np.asarray(rec.frames, np.float32) * scale
    meta = {**rec.metadata, "participant": participant}
    return save_npz(
        make_recording(frames, np.asarray(rec.t), positions=rec.taxel_positions, segments=rec.segments, metadata=meta),
        path,
    )


def test_perception_benchmark_grid_scores_a_group_left_without_contact_as_evaluate_does(tmp_path):
    """The grid (a real subprocess) when a candidate leaves a whole group unsegmented: evaluate runs
    that fold (its trials undecided) and the script's per-fold figures are evaluate's own (it
    asserts each against evaluate's per-fold accuracy; it failed here when it left the fold out)."""
    files = [
        _bench_recording(tmp_path / "a.npz", "A", 1.0, 3),
        _bench_recording(tmp_path / "b.npz", "B", 1.0, 4),
        _bench_recording(tmp_path / "w.npz", "W", 0.1, 5),
    ]
    r = perception_benchmark(files, "grid")
    assert r.returncode == 0, r.stderr
    g = json.loads(r.stdout)["configs"]["grid"]
    assert g["segmentation"]["per_group"]["W"] == {
        "touches": 16,
        "exactly_one_contact": 0,
        "no_contact": 16,
        "several_contacts": 0,
        "idle_contacts": 0,
        "exactly_one_share": 0.0,
    }
    per = g["figures"]["per_group"]
    assert per["W"]["trials"] == per["W"]["undecided"] == 4 and per["W"]["accuracy"] == 0.0  # one trial a class
    assert per["A"]["trials"] > 0 and per["B"]["trials"] > 0
    pooled = g["figures"]["pooled"]
    assert pooled["groups_scored"] == 3 and pooled["trials"] == sum(per[x]["trials"] for x in "ABW")
    assert 0 < g["best"]["accuracy"] < 1


def perception_benchmark(files, configs: str) -> subprocess.CompletedProcess:
    """``scripts/perception_benchmark.py --from FILES --configs CONFIGS --grid tiny --trials 20``, run to its end."""
    cmd = [sys.executable, str(ROOT / "scripts" / "perception_benchmark.py"), "--from", *map(str, files)]
    cmd += ["--configs", configs, "--grid", "tiny", "--trials", "20"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=HANG_S)
