"""Long recordings are streamed: yarpdatadumper folders (replay, train --from --segments, import
--check) and import CSVs are parsed a chunk of lines at a time, with the same results as reading
them whole (sessions/sources/formats/dumper.py, sessions/sources/formats/csv_reader.py)."""

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from perception.events import SkinFrame
from sessions.analysis.evaluation import labelled, labelled_touches, sensation_search
from sessions.sources.recorded import from_import_recording, read_recordings, source_sha256
from sessions.sources.import_source import ImportReplay
from sessions.sources.formats import (
    csv_reader,
    dumper,
    dumper_conversion,
    quality,
    reader,
    recording,
    validation,
    writers,
)
from sessions.sources.formats.segments import read_segments_csv
from sessions.sources.dumper_source import DumperReplay
from sessions.sources.recorded_source import RecordedSource
from sessions.sources.formats.dumper import DumperLog, read_dumper
from tests.test_dumper import write_dump
from tests.test_session_cli import one_line_error
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]
#: port indices of pressure taxels of one left upper arm triangle block (thermal pads left out)
TOUCHED = [i for i in range(24, 60) if i not in (30, 34, 42, 46, 54, 58)]


def touched_dump(
    folder: Path,
    frames=1000,
    touches=((100, 20, 120.0), (300, 60, 40.0), (500, 12, 200.0), (700, 45, 90.0), (850, 30, 150.0)),
    seq0=0,
):
    """A 768-value dump at 50 Hz with rectangular touches (start frame, frames, value); returns the
    folder and the labelled segments (s from the first frame) around them."""
    values = np.zeros((frames, 768))
    segments = []
    for k, (start, n, v) in enumerate(touches):
        values[start : start + n, TOUCHED] = v
        segments.append((0.02 * (start - 5), 0.02 * (start + n + 5), ("hard", "soft", "caress", "pinch")[k % 4], k))
    write_dump(folder, values, seq=list(range(seq0, seq0 + frames)), stamps=1797187853.25 + 0.02 * np.arange(frames))
    return folder, segments


def write_segments(path: Path, segments) -> Path:
    path.write_text("start,end,label,trial\n" + "".join(f"{a!r},{b!r},{lab},{tr}\n" for a, b, lab, tr in segments))
    return path


def test_dumper_chunks_stream_the_same_frames_as_the_whole_read(tmp_path, monkeypatch):
    monkeypatch.setattr(dumper, "_CHUNK_LINES", 64)
    folder, _ = touched_dump(tmp_path / "d", frames=700)
    with (folder / "data.log").open("a") as fh:
        fh.write("3 1797187900.0 1.0 2.0\n")  # a cut line at the end (a killed dumper)
    whole = read_dumper(folder)
    log = DumperLog(folder)
    chunks = list(log.chunks())
    assert len(chunks) == 11 and max(len(c) for c in chunks) == 64  # never more than one chunk of lines
    np.testing.assert_array_equal(np.concatenate([c.values for c in chunks]), whole.values)
    np.testing.assert_array_equal(np.concatenate([c.line for c in chunks]), whole.line)
    assert log.frames_read == 700 and log.issue_count == 1 and log.issues == whole.issues
    assert log.first_stamp == whole.stamp[0] and log.rate_hz == pytest.approx(50.0, rel=1e-6)
    assert log.last_stamp() == whole.stamp[-1]  # from the file's tail, the cut line skipped
    frames = list(RecordedSource(DumperReplay(folder)))
    assert len(frames) == 700 and all(isinstance(f, SkinFrame) for f in frames)
    np.testing.assert_array_equal(np.stack([f.values for f in frames]), whole.values)
    assert [f.seq for f in frames] == list(range(700))


def test_dumper_replay_memory_does_not_grow_with_the_log(tmp_path, monkeypatch):
    """Replaying holds one chunk of lines: traced memory stays far below the log's frames."""
    monkeypatch.setattr(dumper, "_CHUNK_LINES", 100)
    folder, _ = touched_dump(tmp_path / "long", frames=4000, touches=[(s, 30, 100.0) for s in range(50, 3900, 200)])
    whole_bytes = 4000 * 768 * 4  # the frames as float32: 12.3 MB
    tracemalloc.start()
    try:
        n = 0
        for frame in RecordedSource(DumperReplay(folder)):
            n += 1
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n == 4000
    assert peak < whole_bytes / 4, f"peak {peak / 1e6:.1f} MB for {whole_bytes / 1e6:.1f} MB of frames"


def test_train_from_a_streamed_dumper_equals_the_whole_recording_path(tmp_path, monkeypatch):
    """The labelled touches and contacts of a dumper folder are those of its conversion to an import
    recording (the whole-array path), although the dumper is now segmented as a stream."""
    monkeypatch.setattr(dumper, "_CHUNK_LINES", 128)
    folder, segments = touched_dump(tmp_path / "lab")
    seg_csv = write_segments(tmp_path / "labels.csv", segments)
    streamed = labelled.load_labelled([folder], segments=str(seg_csv))
    rec = dumper_conversion.from_dumper(read_dumper(folder), read_segments_csv(seg_csv), allow_unknown_labels=True)
    whole_stream = from_import_recording(rec, folder.name, "yarpdatadumper", "x", None)
    whole = labelled_touches.build([whole_stream], streamed.sensation)
    assert len(streamed.touches) == 5 and [len(t.contacts) for t in streamed.touches] == [1] * 5
    for a, b in zip(streamed.touches, whole.touches):
        assert (a.label, a.t_start, a.t_end, a.truncated_window) == (b.label, b.t_start, b.t_end, b.truncated_window)
        assert [c.to_dict() for c in a.contacts] == [c.to_dict() for c in b.contacts]
    src = streamed.sources[0]
    assert src["frames"] == 1000 and src["rate_hz"] == pytest.approx(50.0) and src["part"] == "left_upper_arm"
    assert src["sha256"] == source_sha256(folder / "data.log")


def test_train_cli_from_a_dumper_folder_and_one_line_errors(tmp_path):
    folder, segments = touched_dump(tmp_path / "lab")
    seg_csv = write_segments(tmp_path / "labels.csv", segments)
    r = cli("train", "--from", folder, "--segments", seg_csv, "--out", tmp_path / "m.json", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["segmentation"]["labelled_touches"] == 5 and summary["segmentation"]["contacts_assigned"] == 5
    # a segment past the recording's end (known from the log's tail) is refused as for an import file
    write_segments(tmp_path / "late.csv", segments + [(30.0, 31.0, "hard", 9)])
    one_line_error(
        cli("train", "--from", folder, "--segments", tmp_path / "late.csv", "--out", tmp_path / "x.json"),
        "outside the recording",
    )
    # a value above 255 is not a *_comp port: refused, naming the line, while streaming
    lines = (folder / "data.log").read_text().splitlines()
    cells = lines[600].split()
    cells[2 + TOUCHED[0]] = "4000.0"
    lines[600] = " ".join(cells)
    (folder / "data.log").write_text("\n".join(lines) + "\n")
    one_line_error(
        cli("train", "--from", folder, "--segments", seg_csv, "--out", tmp_path / "y.json"), "data.log:601: value 4000"
    )
    r = cli("import", "--check", folder)
    assert r.returncode == 0 and "1000 frames of 768 values, envelope, 0 malformed lines" in r.stdout
    assert "values range 0..4000, outside 0..255" in r.stdout


def _csv_recording(path: Path, frames=3000):
    rng = np.random.default_rng(4)
    values = np.zeros((frames, 768), np.float32)
    for s in range(40, frames - 60, 300):
        values[s : s + 25, TOUCHED] = rng.uniform(60, 200)
    rec = validation.make_recording(
        values,
        0.02 * np.arange(frames),
        part="left_upper_arm",
        segments=[(0.02 * (s - 5), 0.02 * (s + 30), "hard") for s in range(40, frames - 60, 300)],
    )
    writers.save_csv(rec, path)
    return rec


def test_csv_import_is_streamed_with_the_same_recording(tmp_path, monkeypatch):
    rec = _csv_recording(tmp_path / "r.csv")
    monkeypatch.setattr(csv_reader, "_CSV_CHUNK_LINES", 100)
    monkeypatch.setattr(recording, "CHUNK_BYTES", 100 * 768 * 8)
    loaded = reader.load_recording(tmp_path / "r.csv")
    np.testing.assert_array_equal(loaded.frames, rec.frames)
    np.testing.assert_array_equal(loaded.t, np.round(rec.t, 6))
    lazy = reader.load_recording(tmp_path / "r.csv", lazy=True)
    assert isinstance(lazy.frames, recording.FrameChunks)

    def peak_of(work):
        tracemalloc.start()
        try:
            out = work()
            return out, tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    # the first check in a process allocates ~5 MB once (first use of the reading code: 9.0 MB peak
    # run alone, 2.4 MB after any earlier check), so the test failed alone and passed only after another
    # test had read a CSV: a check of another, smaller file first, untraced, leaves only this file's peak
    _csv_recording(tmp_path / "warm.csv", frames=400)
    quality.check_recording(tmp_path / "warm.csv")
    (checked, warnings), peak = peak_of(lambda: quality.check_recording(tmp_path / "r.csv"))
    _, whole_peak = peak_of(lambda: reader.load_recording(tmp_path / "r.csv"))  # the frames kept: 9.2 MB
    assert warnings == [] and sum(len(rows) for _, rows in recording.frame_rows(checked.frames)) == 3000
    assert whole_peak > rec.frames.nbytes
    assert peak < whole_peak / 3, f"check peak {peak / 1e6:.1f} MB, whole load {whole_peak / 1e6:.1f} MB"
    frames = list(RecordedSource(ImportReplay(tmp_path / "r.csv")))
    np.testing.assert_array_equal(np.stack([f.values for f in frames]), rec.frames)


def test_csv_bad_lines_named_and_capped(tmp_path):
    _csv_recording(tmp_path / "r.csv", frames=400)
    lines = (tmp_path / "r.csv").read_text().splitlines()
    body = [i for i, ln in enumerate(lines) if ln[:1].isdigit()]
    for i in body[:150]:
        lines[i] = "1,2,3"
    lines[body[200]] = lines[body[200]].replace(",0,", ",zero,", 1)
    (tmp_path / "r.csv").write_text("\n".join(lines) + "\n")
    problems = reader.validate(tmp_path / "r.csv")
    assert problems[0].endswith(f"line {body[0] + 1}: 3 cells, expected 770")
    assert len(problems) == 101 and "more than 100 bad lines" in problems[-1]


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_train_from_an_import_file_is_streamed_with_the_same_touches(tmp_path, monkeypatch, suffix):
    """train/evaluate --from an import file read its frames lazily (chunk by chunk, segmented as a
    stream): the same touches, contacts and --sensation auto choice as the whole-array path."""
    rec = _csv_recording(tmp_path / "r.csv", frames=2000)
    path = tmp_path / "r.csv"
    if suffix == ".npz":
        path = writers.save_npz(rec, tmp_path / "r.npz")
    monkeypatch.setattr(recording, "CHUNK_BYTES", 64 * 768 * 8)
    streamed = labelled.load_labelled([path])
    whole_rec = reader.load_recording(path, allow_unknown_labels=True)
    assert isinstance(whole_rec.frames, np.ndarray)
    whole = labelled_touches.build(
        [from_import_recording(whole_rec, path.name, "import", "x", None)], streamed.sensation
    )
    assert len(streamed.touches) == len(rec.segments) == 7
    assert [len(t.contacts) for t in streamed.touches] == [1] * 7
    for a, b in zip(streamed.touches, whole.touches):
        assert (a.label, a.t_start, a.t_end, a.truncated_window) == (b.label, b.t_start, b.t_end, b.truncated_window)
        assert [c.to_dict() for c in a.contacts] == [c.to_dict() for c in b.contacts]
    assert (
        streamed.sources[0]["frames"] == 2000 and streamed.sources[0]["rate_hz"] == whole.sources[0]["rate_hz"] == 50.0
    )
    auto_streamed = sensation_search.choose_sensation(read_recordings([path]))
    auto_whole = sensation_search.choose_sensation([from_import_recording(whole_rec, path.name, "import", "x", None)])
    assert auto_streamed == auto_whole


def test_sensation_auto_on_a_streamed_dumper(tmp_path, monkeypatch):
    monkeypatch.setattr(dumper, "_CHUNK_LINES", 128)
    folder, segments = touched_dump(tmp_path / "lab")
    seg_csv = write_segments(tmp_path / "labels.csv", segments)
    params, report = sensation_search.choose_sensation(read_recordings([folder], segments=str(seg_csv)))
    rec = dumper_conversion.from_dumper(read_dumper(folder), read_segments_csv(seg_csv), allow_unknown_labels=True)
    assert (params, report) == sensation_search.choose_sensation(
        [from_import_recording(rec, folder.name, "yarpdatadumper", "x", None)]
    )
