"""The recorder writes real .rrd / .mcap / trials.jsonl files that read back with the real tools."""

from __future__ import annotations

import json
import signal
import socket
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rerun.chunk import RrdReader

from perception.events import (
    BadFrame,
    Contact,
    Decision,
    FaceChange,
    PosteriorUpdate,
    SessionEnd,
    SkinFrame,
    StreamGap,
    TrialEnd,
)
from perception.constants import SKIN_PART_SIZES
from perception.errors import BadInputError, RecordingError
from recorder import SessionReader, SessionRecorder
from recorder.topics import (
    TOPIC_BAD_FRAME,
    TOPIC_CONTACT,
    TOPIC_DECISION,
    TOPIC_FACE_IMAGE,
    TOPIC_FACE_INFO,
    TOPIC_GAP,
    TOPIC_LOG,
    TOPIC_NOTE,
    TOPIC_POSTERIOR,
    TOPIC_SESSION_END,
    TOPIC_SESSION_START,
    TOPIC_TRIAL_END,
    TOPIC_TRIAL_START,
)
from fixtures.demo_session import DemoModel, demo_session
from tests.fixtures.cli import PATIENCE_S, rerun

PARTS = ("left_upper_arm", "torso")


@pytest.fixture(autouse=True)
def strict_rerun():
    rr.set_strict_mode(True)  # an SDK misuse must fail the test, not warn
    yield
    rr.set_strict_mode(False)


def bad_frames(seq: int, t: float) -> list[SkinFrame]:
    n = SKIN_PART_SIZES["torso"]
    nan = np.zeros(n, np.float32)
    nan[5] = np.nan
    high = np.zeros(n, np.float32)
    high[7] = 300.0
    return [
        SkinFrame("torso", seq, t, 1e9 + t, np.arange(10, dtype=np.float32)),  # wrong length
        SkinFrame("torso", seq + 1, t, 1e9 + t, nan),
        SkinFrame("torso", seq + 2, t, 1e9 + t, high),
        SkinFrame("elbow", seq + 3, t, 1e9 + t, np.zeros(4, np.float32)),  # unknown part
    ]


def session_events() -> list:
    """A demo session with 3 trials on two parts, plus bad frames, a gap and a rejected-frame event."""
    events = list(demo_session(n_trials=3, parts=PARTS, seed=1, t_wall0=1.8e9))
    # after trial 1 ends: four bad frames, a stream gap and sensation's BadFrame event
    i = next(k for k, e in enumerate(events) if isinstance(e, TrialEnd))
    t = events[i].t
    extra = bad_frames(events[i].seq_end + 1000, t) + [
        StreamGap("torso", 10, 15, 4, t),
        BadFrame("torso", events[i].seq_end + 1001, t, "NaN in frame"),
    ]
    return events[: i + 1] + extra + events[i + 1 :]


def record(folder: Path, events: list, **kwargs) -> SessionRecorder:
    rec = SessionRecorder(
        folder, {"participant": "P07", "protocol": {"trials_per_touch": 1}}, model=DemoModel(), parts=PARTS, **kwargs
    )
    for e in events:
        rec.record(e)
    rec.close()
    return rec


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    rr.set_strict_mode(True)
    folder = tmp_path_factory.mktemp("rec") / "session"
    model_file = folder.parent / "model.json"
    model_file.write_text(json.dumps({"format": "touch-model", "version": 1}))
    events = session_events()
    rec = record(folder, events, model_file=model_file)
    rr.set_strict_mode(False)
    return folder, events, rec


def good(e) -> bool:
    return (
        isinstance(e, SkinFrame)
        and e.part in SKIN_PART_SIZES
        and len(e.values) == SKIN_PART_SIZES[e.part]
        and np.all(np.isfinite(e.values))
        and e.values.max() <= 255
    )


def kinds(events) -> Counter:
    return Counter(type(e).__name__ for e in events)


# --- Rerun ----------------------------------------------------------------------------------------
INDEXES = {"rerun.controls.RowId", "frame", "session_time", "wall_time", "trial", "contact", "log_time"}


def rrd_rows(path: Path, component: dict[str, str] | None = None):
    """Temporal rows, timelines and component columns per entity, from the raw chunks.

    Rows are counted on one component per entity (``component[entity]``, default the entity's
    first archetype column), since a compacted file may hold an entity's components in separate
    chunks."""
    counts: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    timelines: dict[str, set[str]] = defaultdict(set)
    columns: dict[str, set[str]] = defaultdict(set)
    for c in RrdReader(str(path)).stream().to_chunks():
        rb = c.to_record_batch()
        names = [n for n in rb.schema.names if n not in INDEXES]
        columns[c.entity_path] |= set(names)
        if not c.is_static:
            timelines[c.entity_path] |= set(c.timeline_names)
            for n in names:
                counts[c.entity_path][n] += rb.num_rows - rb.column(n).null_count
    rows: dict[str, int] = defaultdict(int)
    for entity, per in counts.items():
        key = (component or {}).get(entity) or next((n for n in sorted(per) if ":" in n), sorted(per)[0])
        rows[entity] = per.get(key, 0)
    return rows, timelines, columns


def test_rrd_has_every_entity_and_timeline_with_the_right_row_counts(session):
    folder, events, rec = session
    k = kinds(events)
    rows, timelines, columns = rrd_rows(
        folder / "session.rrd",
        {
            "/action/decision": "confidence",  # the decision rows; "emotion" rows come at each trial end
            "/perception/contacts": "pressure",
            **{f"/perception/posterior/{c}": "Scalars:scalars" for c in ("hard", "soft", "caress", "pinch")},
        },
    )
    clears = rrd_rows(
        folder / "session.rrd",
        {f"/perception/posterior/{c}": "Clear:is_recursive" for c in ("hard", "soft", "caress", "pinch", "threshold")},
    )[0]
    for part in PARTS:
        n = sum(1 for e in events if good(e) and e.part == part)
        for leaf in ("taxels", "raw", "activation"):
            assert rows[f"/skin/{part}/{leaf}"] == n, leaf
            assert {"frame", "session_time", "wall_time", "trial"} <= timelines[f"/skin/{part}/{leaf}"]
        assert {"Points2D:colors", "Points2D:radii"} <= columns[f"/skin/{part}/taxels"]
        assert "Points2D:positions" in columns[f"/skin/{part}/taxels"]  # the static layout
    assert rows["/skin/torso/bad_frames"] == 3 and rows["/skin/elbow/bad_frames"] == 1
    assert rows["/perception/contacts"] == k["Contact"]
    assert rows["/perception/feature_space/contacts"] == k["Contact"]
    assert "contact" in timelines["/perception/contacts"] and "contact" in timelines["/perception/posterior/hard"]
    for cls in ("hard", "soft", "caress", "pinch"):  # one uniform prior per trial start + each update
        assert rows[f"/perception/posterior/{cls}"] == k["PosteriorUpdate"] + k["TrialStart"]
        assert clears[f"/perception/posterior/{cls}"] == k["TrialStart"]  # a trial's curve is not joined to the last
    assert clears["/perception/posterior/threshold"] == k["TrialStart"]
    assert rows["/perception/posterior/trial_start"] == k["TrialStart"]  # the trial boundaries
    assert rows["/perception/posterior_now"] == k["PosteriorUpdate"] + k["TrialStart"]
    assert {"LineStrips2D:labels", "LineStrips2D:colors"} <= columns["/perception/posterior_now"]
    assert rows["/action/decision"] == k["Decision"]
    assert rrd_rows(folder / "session.rrd", {"/action/decision": "emotion"})[0]["/action/decision"] == k["TrialEnd"]
    assert (
        rrd_rows(folder / "session.rrd", {"/action/decision": "TextLog:text"})[0]["/action/decision"] == k["Decision"]
    )
    assert rows["/environment/face"] == k["FaceChange"]
    assert "EncodedImage:blob" in columns["/environment/face"]
    assert rows["/protocol/trial"] == k["TrialStart"] + k["TrialEnd"]
    assert rows["/annotations"] == k["OperatorNote"] + k["StreamGap"] + k["BadFrame"] + 2  # + session start/end
    ellipses = [e for e in columns if e.startswith("/perception/feature_space/classes/")]
    assert len([e for e in ellipses if not e.endswith("/mean")]) == 4


def test_rrd_reads_back_with_the_catalog_reader_and_verifies(session):
    folder, events, _ = session
    path = folder / "session.rrd"
    reader = RrdReader(str(path))
    assert [r.recording_id for r in reader.recordings()] == [
        json.loads((folder / "session.json").read_text())["session_id"]
    ]
    assert len(reader.blueprints()) == 1
    store = reader.store().stream().collect()
    tbl = store.reader(index="frame", contents="/skin/left_upper_arm/raw").to_arrow_table()
    frames = [e for e in events if good(e) and e.part == "left_upper_arm"]
    assert tbl.num_rows == len(frames)
    assert tbl.column("frame").to_pylist() == [f.seq for f in frames]
    first = tbl.column("/skin/left_upper_arm/raw:Tensor:data")[0].as_py()[0]
    assert first["shape"] == [64, 12]
    props = store.reader(index=None, contents="/__properties/**").to_arrow_table()
    # the SessionStart's metadata updates the recorder's
    assert props.column("property:session:participant").to_pylist() == [["P-demo"]]
    assert props.column("property:session:protocol").to_pylist() == [['{"trials_per_touch": 1}']]
    idx = {c.name for c in reader.store().schema().index_columns()}
    assert {"frame", "session_time", "wall_time", "trial", "contact"} <= idx
    out = rerun("rrd", "verify", path)
    assert out.returncode == 0, out.stderr[-2000:]


# --- MCAP -----------------------------------------------------------------------------------------
def _check_json_schema(schema: dict, obj: dict) -> None:
    types = {
        "integer": int,
        "number": (int, float),
        "string": str,
        "boolean": bool,
        "array": list,
        "object": dict,
        "null": type(None),
    }
    assert set(schema["required"]) <= set(obj), set(schema["required"]) - set(obj)
    for key, spec in schema["properties"].items():
        if key not in obj:  # an optional property (not in "required"), e.g. TrialEnd.model_version
            continue
        allowed = spec["type"] if isinstance(spec["type"], list) else [spec["type"]]
        assert any(
            isinstance(obj[key], types[t]) and not (t in ("integer", "number") and isinstance(obj[key], bool))
            for t in allowed
        ), (schema["title"], key, obj[key])


def test_mcap_summary_has_every_topic_with_the_right_counts_and_decodes_with_its_schemas(session):
    folder, events, _ = session
    k = kinds(events)
    with open(folder / "session.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        expected = {
            TOPIC_CONTACT: k["Contact"],
            TOPIC_POSTERIOR: k["PosteriorUpdate"],
            TOPIC_DECISION: k["Decision"],
            TOPIC_FACE_INFO: k["FaceChange"],
            TOPIC_FACE_IMAGE: k["FaceChange"],
            TOPIC_TRIAL_START: k["TrialStart"],
            TOPIC_TRIAL_END: k["TrialEnd"],
            TOPIC_SESSION_START: 1,
            TOPIC_SESSION_END: 1,
            TOPIC_NOTE: k["OperatorNote"],
            TOPIC_GAP: 1,
            TOPIC_BAD_FRAME: 1,
        }
        for topic, n in expected.items():
            assert counts[topic] == n, topic
        # one log line per session mark, trial mark, decision, note, gap, flagged frame and rejected frame
        assert counts[TOPIC_LOG] == (2 + 2 * k["TrialStart"] + k["Decision"] + k["OperatorNote"] + 1 + 4 + 1)
        schemas = {summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id] for c in summary.channels}
        assert schemas[TOPIC_FACE_IMAGE].name == "foxglove.CompressedImage"
        assert schemas[TOPIC_LOG].name == "foxglove.Log"
        assert schemas["/skin/torso/raw"].name == "touch_emotion.SkinFrames"
        assert schemas["/skin/torso/raw"].encoding == "protobuf"
        # protobuf messages decoded with the schemas stored in the file (not our classes)
        frames: dict[str, int] = Counter()
        pngs = []
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=[TOPIC_FACE_IMAGE, TOPIC_LOG, "/skin/torso/raw", "/skin/left_upper_arm/raw"]
        ):
            if channel.topic.startswith("/skin/"):
                frames[decoded.part] += len(decoded.seq)
                assert len(decoded.values) == len(decoded.seq) * decoded.count * (1 if decoded.encoding == 1 else 4)
            elif channel.topic == TOPIC_FACE_IMAGE:
                assert decoded.format == "png"
                pngs.append(bytes(decoded.data))
        assert frames["left_upper_arm"] == sum(1 for e in events if good(e) and e.part == "left_upper_arm")
        assert frames["torso"] == sum(1 for e in events if isinstance(e, SkinFrame) and e.part == "torso")
        assert pngs == [e.png for e in events if isinstance(e, FaceChange)]
        # JSON messages validate against the JSON Schema in the file
        for schema, channel, message in reader.iter_messages(topics=list(expected)):
            if schema.encoding == "jsonschema":
                _check_json_schema(json.loads(schema.data), json.loads(message.data))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["session"]["participant"] == "P07"
        assert meta["session_start"]["participant"] == "P-demo" and meta["session_start"]["seed"] == "1"
        assert meta["session_end"]["status"] == "completed"
        attachments = list(reader.iter_attachments())
        assert [a.name for a in attachments] == ["model.json"]
        assert json.loads(attachments[0].data)["format"] == "touch-model"


def test_foxglove_face_image_converts_into_a_rerun_image(session, tmp_path):
    folder, events, _ = session
    out = tmp_path / "from_mcap.rrd"
    res = rerun("mcap", "convert", folder / "session.mcap", "-o", out)
    assert res.returncode == 0, res.stderr[-2000:]
    face_rows = 0
    log_rows = 0
    for c in RrdReader(str(out)).stream().to_chunks():
        names = c.to_record_batch().schema.names
        if c.entity_path == TOPIC_FACE_IMAGE and any(n.startswith("EncodedImage:") for n in names):
            face_rows += c.num_rows
        if c.entity_path == TOPIC_LOG and any(n.startswith("TextLog:") for n in names):
            log_rows += c.num_rows
    assert face_rows == kinds(events)["FaceChange"]
    assert log_rows > 0


# --- journal and reader ---------------------------------------------------------------------------
def test_journal_holds_every_trial_end_field(session):
    folder, events, _ = session
    ends = [e for e in events if isinstance(e, TrialEnd)]
    lines = [json.loads(l) for l in (folder / "trials.jsonl").read_text().splitlines()]
    assert [l["trial"] for l in lines] == [e.trial for e in ends]
    sid = json.loads((folder / "session.json").read_text())["session_id"]
    for line, e in zip(lines, ends):
        for name in ("instructed", "decided", "emotion", "correct", "forced", "contacts_used", "seq_start", "seq_end"):
            assert line[name] == getattr(e, name), name
        np.testing.assert_allclose(line["posteriors"], e.posteriors)
        assert line["contacts"] == [c.to_dict() for c in e.contacts]  # every contact field, exactly
        back = TrialEnd.from_dict(line)  # and the journal line reads back as the event
        assert [c.pressure for c in back.contacts] == [c.pressure for c in e.contacts]
        np.testing.assert_array_equal(back.posteriors, e.posteriors)
        assert line["session_id"] == sid and line["segment"] == 0 and line["t_wall"] > 1e9


def test_reader_gives_back_the_recorded_events(session):
    folder, events, rec = session
    r = SessionReader(folder)
    assert r.status == "completed" and r.metadata["participant"] == "P-demo"
    assert r.metadata["protocol"] == {"trials_per_touch": 1}
    assert len(r.trials()) == 3 and r.recovery.missing_in_mcap == [] and not r.recovery.interrupted
    got = list(r.events())
    want = [e for e in events if not isinstance(e, SkinFrame)]
    assert kinds([e for e in got if not isinstance(e, SkinFrame)]) == kinds(want)
    times = [getattr(e, "t_end", None) if isinstance(e, Contact) else getattr(e, "t", 0.0) for e in got]
    assert times == sorted(times)  # time order across kinds
    # frames: every one as received, bit-exact, including the flagged ones
    frames = list(r.frames())
    sent = [e for e in events if isinstance(e, SkinFrame)]
    key = lambda f: (f.part, f.seq)  # noqa: E731
    assert sorted(map(key, frames)) == sorted(map(key, sent))
    by_key = {key(f): f for f in frames}
    for f in sent:
        np.testing.assert_array_equal(by_key[key(f)].values, f.values)
    assert len(list(r.frames(flagged=False))) == sum(good(e) for e in events)
    seq, t, values = r.frame_arrays("torso", start=1.0, end=2.0)
    in_window = [f for f in sent if good(f) and f.part == "torso" and 1.0 <= f.t <= 2.0]
    assert values.shape == (len(in_window), 768) and list(seq) == [f.seq for f in in_window]
    np.testing.assert_array_equal(values[-1], in_window[-1].values)
    # typed values survive
    ups = list(r.events(kinds=["posterior"]))
    sent_ups = [e for e in events if isinstance(e, PosteriorUpdate)]
    for a, b in zip(ups, sent_ups):
        np.testing.assert_allclose(a.posterior, b.posterior)
        np.testing.assert_allclose(a.log_likelihood, b.log_likelihood)
    faces = list(r.events(kinds=FaceChange))
    sent_faces = [e for e in events if isinstance(e, FaceChange)]
    assert [f.png for f in faces] == [f.png for f in sent_faces]
    np.testing.assert_array_equal(faces[-1].image, sent_faces[-1].image)
    contacts = list(r.events(kinds="Contact"))
    assert [c.index for c in contacts] == [c.index for c in events if isinstance(c, Contact)]
    np.testing.assert_allclose(contacts[0].centroid, next(e for e in events if isinstance(e, Contact)).centroid)
    decisions = list(r.events(kinds=[Decision]))
    assert [d.touch for d in decisions] == [d.touch for d in events if isinstance(d, Decision)]
    # time window and kind filters
    end1 = next(e for e in events if isinstance(e, TrialEnd))
    window = list(r.events(kinds=["TrialStart", "TrialEnd"], start=0.0, end=end1.t))
    assert [(type(e).__name__, e.trial) for e in window] == [("TrialStart", 1), ("TrialEnd", 1)]
    only_torso = {f.part for f in r.events(kinds="frame", parts=["torso"], end=1.0)}
    assert only_torso == {"torso"}
    with pytest.raises(BadInputError):
        list(r.events(kinds=["nonsense"]))


def test_bad_frames_are_recorded_as_received_and_flagged(session):
    folder, events, rec = session
    assert rec.stats["bad_frames_flagged"] == 4
    r = SessionReader(folder)
    blocks = [b for b in r.frame_blocks() if b[5]]
    assert [(b[0], b[5].split(" ")[0]) for b in blocks] == [
        ("torso", "wrong"),
        ("torso", "1"),
        ("torso", "1"),
        ("elbow", "unknown"),
    ]
    assert blocks[0][4].shape == (1, 10)
    assert np.isnan(blocks[1][4][0, 5]) and "NaN/inf" in blocks[1][5]
    assert blocks[2][4][0, 7] == 300.0 and "outside 0..255" in blocks[2][5]
    assert [e.reason for e in r.events(kinds="BadFrame")] == ["NaN in frame"]
    # recording went on after them: the last trial is complete in both files
    assert r.trials()[-1]["trial"] == 3


# --- refusing to start, folder use ---------------------------------------------------------------
def test_unwritable_folder_or_no_space_is_refused_before_anything_is_written(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="cannot create session folder"):
        SessionRecorder(blocker / "session", {})
    with pytest.raises(RecordingError, match="not enough free space"):
        SessionRecorder(tmp_path / "s", {}, min_free_bytes=1 << 62)
    assert not (tmp_path / "s" / "session.rrd").exists() and not (tmp_path / "s" / "session.json").exists()


def test_a_folder_in_use_or_holding_a_session_is_refused(tmp_path, session):
    folder = tmp_path / "s"
    rec = SessionRecorder(folder, {}, parts=PARTS)
    with pytest.raises(RecordingError, match="being recorded by another process"):
        SessionRecorder(folder, {}, parts=PARTS)
    assert SessionReader(folder).status == "running"
    with pytest.raises(BadInputError, match="cannot record a dict"):
        rec.record({"t": 0})
    rec.close("aborted")
    assert SessionReader(folder).status == "aborted"
    with pytest.raises(RecordingError, match="already holds session"):
        SessionRecorder(folder, {}, parts=PARTS)
    with pytest.raises(RecordingError, match="completed"):
        SessionRecorder(session[0], {}, resume=True)


def test_a_viewer_that_is_down_does_not_stall_recording(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    events = list(demo_session(n_trials=2, parts=PARTS, seed=2))

    def hung(*_):
        raise AssertionError("recording stalled on a dead viewer")

    old = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    try:
        rec = record(tmp_path / "s", events, viewer=f"rerun+http://127.0.0.1:{port}/proxy")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    r = SessionReader(tmp_path / "s")
    assert r.status == "completed" and len(r.trials()) == 2
    assert rec.stats["frames"] == sum(isinstance(e, SkinFrame) for e in events)
    rows, _, _ = rrd_rows(tmp_path / "s" / "session.rrd")
    assert rows["/protocol/trial"] == 4


def test_a_served_viewer_endpoint_listens_on_localhost_while_recording(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rec = SessionRecorder(tmp_path / "s", {}, parts=PARTS, viewer=f"serve:{port}")
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=PATIENCE_S):
            pass
        for e in demo_session(n_trials=1, parts=PARTS, seed=5):
            rec.record(e)
    finally:
        rec.close()
    assert SessionReader(tmp_path / "s").trials()[0]["trial"] == 1


# --- the private Rerun entry point ---------------------------------------------------------------
def test_the_fast_log_path_is_taken_under_the_pinned_rerun_and_never_falls_back(session):
    """rerun_bindings.log_arrow_msg is private: under the pinned SDK the probe at open must select
    it and no row of a whole session may have fallen back to rec.log (else the recorder would keep
    working, only slower, and nobody would notice). Under another SDK version the probe decides,
    and session.json says which path was used."""
    from recorder.rerun_stream import FAST_PATH, PINNED_RERUN, SDK_PATH

    folder, _, _ = session
    meta = json.loads((folder / "session.json").read_text())
    used = meta["recorder"]["rerun_log_path"]
    assert used in (FAST_PATH, SDK_PATH) and meta["recorder"]["rerun_log_path_reason"]
    if rr.__version__ != PINNED_RERUN:
        pytest.skip(f"rerun-sdk {rr.__version__} is not the pinned {PINNED_RERUN}; recorded path: {used}")
    assert used == FAST_PATH, meta["recorder"]["rerun_log_path_reason"]
    assert meta["segments"][-1]["rerun_fast_log_fallbacks"] == 0


def test_the_probe_chooses_the_public_path_when_the_private_one_is_gone(monkeypatch):
    from recorder import rerun_stream

    monkeypatch.setattr(rerun_stream, "_LOG_ARROW_MSG", None)
    assert rerun_stream.probe_fast_log()[0] == rerun_stream.SDK_PATH

    def changed(*args, **kwargs):  # a changed signature
        raise TypeError("log_arrow_msg() got an unexpected keyword argument 'static_'")

    monkeypatch.setattr(rerun_stream, "_LOG_ARROW_MSG", changed)
    path, why = rerun_stream.probe_fast_log()
    assert path == rerun_stream.SDK_PATH and "TypeError" in why


def test_recording_properties_hold_the_sessions_skin_duration(session):
    folder, events, _ = session
    frames = [e.t for e in events if good(e)]
    props = (
        RrdReader(str(folder / "session.rrd"))
        .store()
        .stream()
        .collect()
        .reader(index=None, contents="/__properties/**")
        .to_arrow_table()
    )
    skin = props.column("property:duration:skin_s").to_pylist()[0][0]
    assert skin == pytest.approx(
        max(e.t for e in events if hasattr(e, "t") and isinstance(e.t, float) and np.isfinite(e.t)) - min(frames),
        abs=0.01,
    )
    assert props.column("property:duration:trials").to_pylist()[0][0] == kinds(events)["TrialEnd"]


# --- compaction at close ----------------------------------------------------------------------------
def _rows(path: Path) -> int:
    store = RrdReader(str(path)).stream().collect()  # reads a streamed file (no footer) too
    return store.reader(index="frame", contents="/skin/left_upper_arm/raw").to_arrow_table().num_rows


def test_an_aborted_close_leaves_the_rrd_streamed_and_the_completing_segment_compacts_it(tmp_path, monkeypatch):
    """Ctrl-C must end at once: an aborted segment is not compacted (it takes ~50 s for a 20-minute
    session); the segment that completes the session compacts it and itself, same data."""
    import recorder.compaction as SR

    folder = tmp_path / "s"
    rec = SessionRecorder(folder, {"participant": "P07"}, model=DemoModel(), parts=PARTS)
    for e in demo_session(n_trials=2, parts=PARTS, seed=3, t_wall0=1.8e9):
        if not isinstance(e, (SessionEnd,)):
            rec.record(e)
    rec.close("aborted")
    first = folder / "session.rrd"
    rows = _rows(first)
    with pytest.raises(RuntimeError, match="without footer"):  # still as streamed
        RrdReader(str(first)).store()
    meta = json.loads((folder / "session.json").read_text())
    assert meta["segments"][0]["rrd_compacted"] is False

    notes: list[str] = []
    monkeypatch.setattr(SR, "COMPACT_NOTICE_BYTES", 0)
    SessionRecorder(folder, {}, resume=True, parts=PARTS).close("completed", notify=notes.append)
    meta = json.loads((folder / "session.json").read_text())
    assert [s["rrd_compacted"] for s in meta["segments"]] == [True, True]
    RrdReader(str(first)).store()  # compacted: now with the footer an index-reading client needs
    assert _rows(first) == rows  # the same frames
    assert len(notes) == 1 and "session.rrd" in notes[0] and "session.resume-1.rrd" in notes[0]


def test_a_cancelled_compaction_keeps_the_streamed_file(tmp_path):
    folder = tmp_path / "s"
    rec = SessionRecorder(folder, {"participant": "P07"}, model=DemoModel(), parts=PARTS)
    for e in demo_session(n_trials=1, parts=PARTS, seed=4, t_wall0=1.8e9):
        rec.record(e)
    rec.close("completed", cancelled=lambda: True)
    meta = json.loads((folder / "session.json").read_text())
    assert meta["segments"][0]["rrd_compacted"] is False and meta["status"] == "completed"
    assert _rows(folder / "session.rrd") > 0 and not list(folder.glob(".*.tmp"))
