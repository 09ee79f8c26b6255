"""The generic import format: round trips, the validator's messages, replay, and the CLI."""

from pathlib import Path

import numpy as np
import pytest

from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from sessions.sources.base import SkinSource
from sessions.sources.formats.reader import load_recording, validate
from sessions.sources.formats.recording import FORMAT_NAME, ImportRecording
from sessions.sources.formats.segments import Segment
from sessions.sources.formats.validation import make_recording
from sessions.sources.formats.writers import save_csv, save_npz
from sessions.sources.import_source import ImportReplay
from sessions.sources.recorded_source import RecordedSource
from tests.fixtures.shared_data import shared_data
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = shared_data("yarpdatadumper-sample")


def _recording(n=768, T=50, part="left_upper_arm", positions=None):
    rng = np.random.default_rng(1)
    frames = np.zeros((T, n), np.float32)
    frames[10:20, 24:30] = rng.uniform(20, 120, size=(10, 6))
    frames[30:40, 60:70] = rng.uniform(5, 30, size=(10, 10))
    t = 3.0 + 0.02 * np.arange(T)
    segs = [Segment(t[10], t[19], "hard", 1), Segment(t[30], t[39], "soft", 2)]
    return make_recording(frames, t, part=part, positions=positions, segments=segs, metadata={"sensor": "test"})


def _npz(path, **arrays):
    base = dict(
        format=np.array(FORMAT_NAME),
        version=np.array(1),
        frames=np.zeros((5, 192)),
        t=np.arange(5) * 0.02,
        part=np.array("left_hand"),
    )
    base.update(arrays)
    for k in [k for k, v in base.items() if v is None]:
        del base[k]
    np.savez(path, **base)
    return path


@pytest.mark.parametrize("save", [save_npz, save_csv])
def test_round_trip_keeps_frames_times_segments(tmp_path, save):
    rec = _recording()
    path = save(rec, tmp_path / ("r.npz" if save is save_npz else "r.csv"))
    assert validate(path) == []
    back = load_recording(path)
    assert isinstance(back, ImportRecording) and back.part == "left_upper_arm"
    assert back.frames.dtype == np.float32 and back.frames.shape == (50, 768)
    np.testing.assert_allclose(back.frames, rec.frames, rtol=1e-6)
    np.testing.assert_allclose(back.t, rec.t, atol=1e-6)
    np.testing.assert_array_equal(back.seq, np.arange(50))
    assert back.labels == ("hard", "soft") and [s.trial for s in back.segments] == [1, 2]
    assert back.metadata == {"sensor": "test"}
    assert back.taxel_positions.shape == (768, 2)  # the iCub part's layout
    frames, t = back.segment_frames(back.segments[0])
    assert len(frames) == 10 and frames[:, 24:30].min() >= 20


def test_foreign_array_with_layout_and_full_scale_is_rescaled(tmp_path):
    pos = np.stack([np.arange(16) % 4, np.arange(16) // 4], 1).astype(float) * 5.0
    frames = np.zeros((8, 16))
    frames[2:5, 5] = 1023.0  # a 10-bit sensor at full scale
    path = _npz(
        tmp_path / "f.npz",
        part=None,
        positions=pos,
        frames=frames,
        t=np.arange(8) * 0.01,
        full_scale=np.array(1023.0),
        segment_start=np.array([0.02]),
        segment_end=np.array([0.04]),
        segment_label=np.array(["pinch"]),
    )
    rec = load_recording(path)
    assert rec.part is None and rec.positions.shape == (16, 2) and rec.full_scale == 1023.0
    np.testing.assert_array_equal(rec.taxel_positions, pos.astype(np.float32))
    assert rec.frames.max() == pytest.approx(255.0)
    assert rec.segments == (Segment(0.02, 0.04, "pinch", -1),)
    # a non-iCub array runs as itself (its positions registered as a layout), not as an iCub part
    src = RecordedSource(ImportReplay(rec))
    assert src.parts == ("array_16",) and len(list(src)) == 8
    with pytest.raises(ConfigError, match="cannot replay 16 taxels"):
        ImportReplay(rec, part="torso")


@pytest.mark.parametrize(
    "arrays, message",
    [
        (dict(format=np.array("other")), "'format' must be 'touch-emotion-import'"),
        (dict(version=np.array(2)), "'version' must be 1"),
        (dict(frames=None), "missing 'frames'"),
        (dict(frames=np.zeros((5, 100))), "part left_hand has 192 values a frame, 'frames' has 100"),
        (dict(part=np.array("left_foot")), "unknown part 'left_foot'"),
        (dict(part=None), "give 'part'"),
        (dict(t=np.arange(4) * 0.02), "'t' has 4 timestamps for 5 frames"),
        (dict(t=np.array([0, 0.02, 0.02, 0.06, 0.08])), "strictly increasing (frame 2"),
        (dict(frames=np.full((5, 192), np.nan)), "NaN/inf values"),
        (dict(frames=-np.ones((5, 192))), "negative values"),
        (dict(frames=np.full((5, 192), 300.0)), "exceeds full_scale 255"),
        (dict(segment_start=np.array([0.0]), segment_end=np.array([0.02])), "need all of"),
        (
            dict(segment_start=np.array([0.0]), segment_end=np.array([0.02]), segment_label=np.array(["tickle"])),
            "label 'tickle' (1 segment) is not one of hard, soft, caress, pinch; pass --allow-unknown-labels",
        ),
        (
            dict(segment_start=np.array([0.05]), segment_end=np.array([0.01]), segment_label=np.array(["hard"])),
            "end must be >= start",
        ),
        (
            dict(segment_start=np.array([5.0]), segment_end=np.array([6.0]), segment_label=np.array(["hard"])),
            "outside the recording",
        ),
        (dict(metadata=np.array("{not json")), "'metadata' is not JSON"),
        (dict(extra=np.zeros(3)), "unknown keys ['extra']"),
    ],
)
def test_validator_rejects_bad_npz_with_clear_message(tmp_path, arrays, message):
    path = _npz(tmp_path / "bad.npz", **arrays)
    problems = validate(path)
    assert any(message in p for p in problems), problems
    assert all(p.startswith(str(path) + ": ") for p in problems)
    with pytest.raises(BadInputError, match="bad.npz: "):
        load_recording(path)


def test_validator_unknown_labels_allowed_on_request(tmp_path):
    path = _npz(
        tmp_path / "l.npz",
        segment_start=np.array([0.0]),
        segment_end=np.array([0.02]),
        segment_label=np.array(["tickle"]),
    )
    assert validate(path) and validate(path, allow_unknown_labels=True) == []


def test_validator_bad_csv_and_bad_files(tmp_path):
    good = save_csv(_recording(n=192, part="left_hand"), tmp_path / "g.csv")
    lines = good.read_text().splitlines()
    bad = tmp_path / "b.csv"
    header_end = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    lines[header_end + 3] = lines[header_end + 3].rsplit(",", 1)[0]  # drop a cell
    lines[header_end + 5] = lines[header_end + 5].replace(",", ",abc,", 1).rsplit(",", 1)[0]
    bad.write_text("\n".join(lines) + "\n")
    problems = validate(bad)
    assert f"{bad}: line {header_end + 4}: 193 cells, expected 194" in problems
    assert any(f"line {header_end + 6}: not a number" in p for p in problems)
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    assert "not a readable .npz file" in validate(tmp_path / "x.npz")[0]
    (tmp_path / "y.txt").write_text("1")
    assert "unknown import file type '.txt'" in validate(tmp_path / "y.txt")[0]


def test_import_source_replays_frames():
    rec = _recording()
    src = RecordedSource(ImportReplay(rec))
    assert isinstance(src, SkinSource) and src.parts == ("left_upper_arm",)
    frames = list(src)
    assert len(frames) == 50 and all(isinstance(f, SkinFrame) for f in frames)
    assert frames[0].t == 0.0 and frames[-1].t == pytest.approx(0.98) and src.replay.t0 == 3.0
    np.testing.assert_array_equal(frames[15].values, rec.frames[15])
    assert src.clock() == frames[-1].t


def test_cli_check_valid_and_invalid(tmp_path):
    good = save_npz(_recording(), tmp_path / "good.npz")
    r = cli("import", "--check", str(good))
    assert r.returncode == 0 and "valid, 50 frames of 768 values (left_upper_arm), 2 labelled segments" in r.stdout
    bad = _npz(tmp_path / "bad.npz", version=np.array(9), t=np.arange(3.0))
    r = cli("import", "--check", str(bad))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "'version' must be 1" in r.stderr and "'t' has 3 timestamps for 5 frames" in r.stderr
    assert "INVALID (2 problems)" in r.stderr


def test_cli_converts_dumper_folder_with_segments(tmp_path):
    from tests.test_dumper import write_dump

    folder = write_dump(
        tmp_path / "dump",
        np.full((10, 768), 3.0),
        list(range(10)),
        50 + 0.02 * np.arange(10),
        extra=[(3, "broken line")],
    )
    segs = tmp_path / "segs.csv"
    segs.write_text("start,end,label,trial\n0.04,0.1,caress,1\n")
    out = tmp_path / "conv.npz"
    r = cli("import", str(folder), "--out", str(out), "--segments", str(segs))
    assert r.returncode == 0, r.stderr
    assert "10 frames of left_upper_arm, 1 segments, 1 malformed dumper lines skipped" in r.stdout
    rec = load_recording(out)
    assert rec.frames.shape == (10, 768) and rec.segments == (Segment(0.04, 0.1, "caress", 1),)
    assert rec.metadata["t0_unix"] == pytest.approx(50.0) and len(rec.metadata["malformed_lines"]) == 1
    r = cli("import", "--check", str(folder))
    assert r.returncode == 1 and "data.log:4:" in r.stdout
    r = cli("import", str(tmp_path / "nope"), "--out", str(out))
    assert r.returncode == 2 and r.stderr.startswith("touch-emotion: error:") and "Traceback" not in r.stderr


@pytest.mark.skipif(not SAMPLE.is_dir(), reason=f"shared dumper sample not present at {SAMPLE}")
def test_cli_converts_real_sample(tmp_path):
    out = tmp_path / "sample.csv"
    r = cli("import", str(SAMPLE), "--out", str(out))
    assert r.returncode == 0, r.stderr
    rec = load_recording(out)
    assert rec.frames.shape == (292, 768) and rec.seq[0] == 2784 and set(np.unique(rec.frames)) == {0.0, 80.0}
