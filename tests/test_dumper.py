"""yarpdatadumper folders: the real shared sample, and generated folders with malformed lines."""

from pathlib import Path

import numpy as np
import pytest

from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame, StreamGap
from sessions.sources.base import SkinSource
from sessions.sources.dumper_source import DumperReplay
from sessions.sources.recorded_source import RecordedSource
from sessions.sources.formats.dumper import read_dumper
from tests.fixtures.shared_data import shared_data

SAMPLE = shared_data("yarpdatadumper-sample")


def _fmt(v):
    # YARP prints doubles with %g and appends .0 to integral values (docs/icub.md 3)
    s = f"{v:.17g}"
    return s + ".0" if s.lstrip("-").isdigit() else s


def write_dump(folder: Path, values, seq, stamps, stamp_kind="rx", port="/icub/skin/left_arm_comp", extra=()):
    """A dumper folder like the real yarpdatadumper writes it; ``extra`` = (after_line, raw text)."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = []
    for i, row in enumerate(values):
        st = " ".join(f"{s:.6f}" for s in np.atleast_1d(stamps[i]))
        lines.append(f"{seq[i]} {st} " + " ".join(_fmt(v) for v in row))
    for after, text in sorted(extra):  # final line = after + 1
        lines.insert(after, text)
    (folder / "data.log").write_text("\n".join(lines) + "\n")
    info = f"Type: Bottle;\nStamp: {stamp_kind};\n"
    if port:
        info += f"[{float(np.atleast_1d(stamps[0])[0]) - 0.01:.6f}] {port} [connected]\n"
    (folder / "info.log").write_text(info)
    return folder


@pytest.mark.skipif(not SAMPLE.is_dir(), reason=f"shared dumper sample not present at {SAMPLE}")
def test_real_dumper_sample_is_read_exactly():
    rec = read_dumper(SAMPLE)
    lines = (SAMPLE / "data.log").read_text().splitlines()
    assert rec.part == "left_upper_arm" and rec.info.port == "/icub/skin/left_arm_comp"
    assert rec.info.stamp == "rx" and rec.stamp_rx is None
    assert len(rec) == 292 == len(lines) and rec.values.shape == (292, 768) and rec.values.dtype == np.float32
    assert rec.issues == ()
    # every sequence number, stamp and value equals the text, line by line
    first = lines[0].split()
    assert rec.seq[0] == int(first[0]) and rec.stamp[0] == float(first[1])
    expected = np.array([[float(x) for x in ln.split()[2:]] for ln in lines])
    np.testing.assert_array_equal(rec.values, expected.astype(np.float32))
    np.testing.assert_array_equal(rec.seq, [int(ln.split()[0]) for ln in lines])
    np.testing.assert_array_equal(rec.stamp, [float(ln.split()[1]) for ln in lines])
    assert rec.has_envelope and np.all(np.diff(rec.seq) == 1)
    # the test pattern: triangles at port indices 24..59 at 80 except thermal pads (offsets 6, 10)
    on = rec.values[rec.values.max(axis=1) > 0]
    assert len(on) > 0 and set(np.unique(on)) == {0.0, 80.0}
    active = np.flatnonzero(on[0])
    assert active.min() >= 24 and active.max() <= 59 and not np.isin([30, 34, 42, 46, 54, 58], active).any()
    assert 45 < rec.rate_hz < 55


@pytest.mark.skipif(not SAMPLE.is_dir(), reason=f"shared dumper sample not present at {SAMPLE}")
def test_real_sample_replays_as_skin_source():
    src = RecordedSource(DumperReplay(SAMPLE))
    assert isinstance(src, SkinSource) and src.parts == ("left_upper_arm",)
    events = list(src)
    assert all(isinstance(e, SkinFrame) for e in events) and len(events) == 292
    assert events[0].seq == 2784 and events[0].t == 0.0
    assert events[0].t_receive == pytest.approx(1797187853.3571)
    assert src.clock() == events[-1].t and events[-1].t == pytest.approx(1797187859.33483 - 1797187853.3571)


def test_malformed_lines_reported_with_file_and_line_rest_usable(tmp_path):
    rng = np.random.default_rng(0)
    vals = rng.integers(0, 200, size=(6, 768)).astype(float)
    folder = write_dump(
        tmp_path / "d",
        vals,
        seq=list(range(10, 16)),
        stamps=1000 + 0.02 * np.arange(6),
        extra=[(2, "12 1000.040000 1.0 2.0 3.0"), (4, "13 1000.060000 " + "x " * 768), (5, "(1 2) (3 4)")],
    )
    rec = read_dumper(folder)
    assert len(rec) == 6
    np.testing.assert_array_equal(rec.values, vals.astype(np.float32))
    reported = [(Path(i.file).name, i.line) for i in rec.issues]
    assert reported == [("data.log", 3), ("data.log", 5), ("data.log", 6)]
    assert "expected 770 fields" in rec.issues[0].reason and "got 5" in rec.issues[0].reason
    assert "not a number" in rec.issues[1].reason
    assert str(rec.issues[0]).endswith("data.log:3: " + rec.issues[0].reason)
    np.testing.assert_array_equal(rec.line, [1, 2, 4, 7, 8, 9])


def test_no_envelope_minus_one_gets_local_counter_and_no_gaps(tmp_path):
    vals = np.zeros((4, 384))
    folder = write_dump(
        tmp_path / "f", vals, seq=[-1] * 4, stamps=5 + 0.02 * np.arange(4), port="/icubSim/skin/left_forearm_comp"
    )
    rec = read_dumper(folder)
    assert rec.part == "left_forearm" and not rec.has_envelope and list(rec.seq) == [-1] * 4
    events = list(RecordedSource(DumperReplay(folder)))
    assert [e.seq for e in events] == [0, 1, 2, 3]


def test_two_stamps_tx_rx(tmp_path):
    tx = 100 + 0.02 * np.arange(3)
    rx = tx + 0.005
    folder = write_dump(
        tmp_path / "g",
        np.ones((3, 192)),
        seq=[7, 8, 9],
        stamps=np.column_stack([tx, rx]),
        stamp_kind="tx+rx",
        port="/icub/skin/right_hand_comp",
    )
    rec = read_dumper(folder)
    assert rec.part == "right_hand"
    np.testing.assert_allclose(rec.stamp, tx)
    np.testing.assert_allclose(rec.stamp_rx, rx)
    frames = list(RecordedSource(DumperReplay(folder)))
    assert frames[1].t == pytest.approx(0.02) and frames[1].t_receive == pytest.approx(rx[1])


def test_sequence_gap_becomes_stream_gap_never_glued(tmp_path):
    folder = write_dump(tmp_path / "h", np.zeros((4, 768)), seq=[1, 2, 6, 7], stamps=0.02 * np.array([0, 1, 5, 6]))
    events = list(RecordedSource(DumperReplay(folder)))
    kinds = [type(e).__name__ for e in events]
    assert kinds == ["SkinFrame", "SkinFrame", "StreamGap", "SkinFrame", "SkinFrame"]
    gap = events[2]
    assert isinstance(gap, StreamGap) and (gap.seq_before, gap.seq_after, gap.missing) == (2, 6, 3)


def test_two_folders_merge_in_time_order(tmp_path):
    a = write_dump(tmp_path / "a", np.zeros((3, 768)), [0, 1, 2], 10 + 0.02 * np.arange(3))
    b = write_dump(
        tmp_path / "b", np.ones((3, 768)), [0, 1, 2], 10.01 + 0.02 * np.arange(3), port="/icub/skin/torso_comp"
    )
    src = RecordedSource(DumperReplay([a, b]))
    events = list(src)
    assert src.parts == ("left_upper_arm", "torso")
    assert [e.part for e in events] == ["left_upper_arm", "torso"] * 3
    assert all(x.t <= y.t for x, y in zip(events, events[1:]))


def test_without_info_log_part_from_length_or_error(tmp_path):
    folder = write_dump(tmp_path / "i", np.zeros((2, 768)), [0, 1], [0.0, 0.02], port=None)
    (folder / "info.log").unlink()
    with pytest.raises(ConfigError, match="could be"):
        read_dumper(folder)  # 768 values: upper arm or torso
    assert read_dumper(folder, part="torso").part == "torso"
    with pytest.raises(BadInputError, match="no data.log"):
        read_dumper(tmp_path)
    (folder / "data.log").write_text("garbage line\n")
    with pytest.raises(BadInputError, match="no usable skin frame"):
        read_dumper(folder, part="torso")


def test_fast_chunks_and_exact_fallback_agree_on_lines(tmp_path, monkeypatch):
    """Clean chunks go through numpy's parser, a chunk with a bad line line by line: same result."""
    import sessions.sources.formats.dumper as dumper

    monkeypatch.setattr(dumper, "_CHUNK_LINES", 3)
    vals = np.arange(9 * 768, dtype=float).reshape(9, 768) % 251
    folder = write_dump(
        tmp_path / "c",
        vals,
        seq=list(range(9)),
        stamps=7 + 0.02 * np.arange(9),
        extra=[(4, "4 7.080000 " + "nan " * 768), (7, "")],
    )
    rec = read_dumper(folder)
    np.testing.assert_array_equal(rec.values, vals.astype(np.float32))
    np.testing.assert_array_equal(rec.seq, np.arange(9))
    assert [(i.line, i.reason) for i in rec.issues] == [(5, "NaN or infinite value")]
    np.testing.assert_array_equal(rec.line, [1, 2, 3, 4, 6, 7, 9, 10, 11])
