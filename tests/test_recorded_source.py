"""One recording type for every kind: ``sessions.sources.kinds.recording_kind`` tells the kinds apart
from a path, ``recorded_source.open_recorded`` replays any of them as one ``RecordedSource`` and
``recorded.read_recording`` reads any of them into one ``Recording`` (frames + labelled windows)."""

from pathlib import Path

import numpy as np
import pytest

from perception.constants import SKIN_PART_SIZES
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from sessions.sources import kinds
from sessions.sources.formats.segments import Segment, write_segments_csv
from sessions.sources.formats.validation import make_recording
from sessions.sources.formats.writers import save_npz
from sessions.sources.recorded import Recording, read_recording, read_recordings
from sessions.sources.recorded_source import RecordedSource, open_recorded
from test_dumper import write_dump

PART, PORT = "left_upper_arm", "/icub/skin/left_arm_comp"
SEGMENTS = [Segment(0.4, 1.0, "hard", 1), Segment(1.6, 2.2, "soft", 2)]


@pytest.fixture
def same_frames(tmp_path):
    """The same frames (two touches) as an import file and as a yarpdatadumper folder."""
    n, frames = SKIN_PART_SIZES[PART], 150
    values = np.zeros((frames, n), np.float32)
    values[25:45, :40] = 200.0
    values[85:105, :40] = 60.0
    t = 0.02 * np.arange(frames)
    npz = save_npz(make_recording(values, t, part=PART, segments=SEGMENTS), tmp_path / "rec.npz")
    dump = write_dump(tmp_path / "dumps" / "arm", values.astype(np.float64), np.arange(frames), t + 1000.0, port=PORT)
    write_segments_csv(SEGMENTS, tmp_path / "segments.csv")
    return {"npz": Path(npz), "dump": Path(dump), "segments": tmp_path / "segments.csv", "values": values}


def test_recording_kind_tells_every_kind_from_its_path(tmp_path, same_frames):
    session = tmp_path / "sub-p01" / "ses-1"
    session.mkdir(parents=True)
    (session / "session.json").write_text("{}")
    (session / "session.mcap").write_bytes(b"")
    (tmp_path / "empty").mkdir()
    assert kinds.recording_kind(session) == kinds.SESSION
    assert kinds.recording_kind(session / "session.mcap") == kinds.SESSION
    assert kinds.session_folder(session / "session.mcap") == session
    assert kinds.recording_kind(session.parent) == kinds.SESSION_SET
    assert kinds.session_folders(session.parent) == [session]
    assert kinds.recording_kind(same_frames["dump"]) == kinds.DUMPER
    assert kinds.recording_kind(same_frames["dump"].parent) == kinds.DUMPER_SET
    assert kinds.dumper_folders(same_frames["dump"].parent) == [same_frames["dump"]]
    assert kinds.recording_kind(same_frames["npz"]) == kinds.IMPORT
    assert kinds.recording_kind(tmp_path / "empty") == kinds.OTHER_FOLDER
    assert kinds.recording_kind(tmp_path / "nothing.npz") == kinds.MISSING


def test_every_recorded_kind_replays_as_one_source_type(same_frames, tmp_path):
    sources = [open_recorded(p) for p in (same_frames["npz"], same_frames["dump"], same_frames["dump"].parent)]
    assert all(type(s) is RecordedSource and s.parts == (PART,) for s in sources)
    runs = [[e for e in s if isinstance(e, SkinFrame)] for s in sources]
    for frames, source in zip(runs, sources):  # the same frames, from 0 s, whatever the container
        np.testing.assert_array_equal(np.array([f.values for f in frames]), same_frames["values"])
        assert frames[0].t == 0.0 and source.clock() == pytest.approx(frames[-1].t)
    # only the labelled import file has labelled trials; no kind but a session has recorded trials
    trials = sources[0].labelled_trials(None, (0.5,))
    assert [(lt.instructed, lt.threshold, lt.t_start) for lt in trials] == [("hard", 0.5, 0.4), ("soft", 0.5, 1.6)]
    assert sources[1].labelled_trials(None, (0.5,)) == []
    assert all(s.recorded_trials is None and s.recorded_protocol is None and not s.collection for s in sources)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="neither a session folder"):
        open_recorded(tmp_path / "empty")
    with pytest.raises(ConfigError, match="not found"):
        open_recorded(tmp_path / "gone.npz")
    with pytest.raises(ConfigError, match="speed must be > 0"):
        open_recorded(same_frames["npz"], realtime=True, speed=0)


def test_every_labelled_kind_reads_into_one_recording_type(same_frames):
    imported = read_recording(same_frames["npz"])
    dumped = read_recording(same_frames["dump"], segments=str(same_frames["segments"]))
    assert isinstance(imported, Recording) and isinstance(dumped, Recording)
    assert (imported.kind, dumped.kind) == (kinds.IMPORT, kinds.DUMPER)
    assert imported.windows == dumped.windows == [(0.4, 1.0, "hard", 0), (1.6, 2.2, "soft", 1)]
    a, b = imported.frame_table()[PART], dumped.frame_table()[PART]
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_allclose(a[1], b[1], atol=1e-6)
    # the labelled-data reader: every path once, every recording labelled
    with pytest.raises(ConfigError, match="give its labelled segments with --segments"):
        read_recordings([same_frames["dump"]])
    with pytest.raises(ConfigError, match="twice"):
        read_recordings([same_frames["npz"], same_frames["npz"]])
    with pytest.raises(BadInputError, match="not found"):
        read_recordings([same_frames["npz"].with_name("gone.npz")])
