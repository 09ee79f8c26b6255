"""What Foxglove and `rerun mcap convert` see of a recorded session's MCAP: wall-clock log times,
the skin as a heat-map image, plottable posterior / decision / trial topics, a face per trial end,
JSON messages valid against their JSON Schemas, and `rerun mcap check` without a problem."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rerun.chunk import RrdReader

from recorder.plot_messages import CORRECT_CODE
from recorder.topics import (
    TOPIC_CONTACT,
    TOPIC_DECISION,
    TOPIC_FACE_AT_TRIAL_END,
    TOPIC_HEATMAP,
    TOPIC_LOG,
    TOPIC_NOTE,
    TOPIC_PLOT_DECISION,
    TOPIC_PLOT_POSTERIOR,
    TOPIC_PLOT_TRIAL,
    TOPIC_POSTERIOR,
    TOPIC_TRIAL_END,
    TOPIC_TRIAL_START,
)
from recorder.heatmap import HEATMAP_HZ, IDLE_HZ
from tests.fixtures.cli import journal, rerun


def test_every_json_message_is_valid_against_its_json_schema(small_session):
    """Full JSON Schema validation (types, required keys, nested contacts and vectors) of every
    message of every JSON topic, with the schema stored in the file itself."""
    seen: Counter = Counter()
    with open(small_session / "session.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if schema is None or schema.encoding != "jsonschema":
                continue
            spec = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(spec)
            jsonschema.validate(json.loads(message.data), spec, cls=jsonschema.Draft202012Validator)
            seen[channel.topic] += 1
    trials = len(journal(small_session))
    assert seen[TOPIC_TRIAL_END] == trials and seen[TOPIC_TRIAL_START] == trials
    assert seen[TOPIC_POSTERIOR] > 0 and seen[TOPIC_DECISION] == trials and seen[TOPIC_CONTACT] > 0
    # and a message that breaks its schema is caught (the check can fail)
    with open(small_session / "session.mcap", "rb") as f:
        schema, _, message = next(make_reader(f).iter_messages(topics=[TOPIC_TRIAL_END]))
    bad = json.loads(message.data)
    bad["contacts"][0]["pressure"] = [1, 2]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, json.loads(schema.data), cls=jsonschema.Draft202012Validator)


def test_log_times_are_on_the_wall_clock_of_the_session_start_with_the_source_time_kept(small_session):
    meta = json.loads((small_session / "session.json").read_text())
    offset = meta["mcap_log_time_offset_s"]
    assert offset == pytest.approx(meta["t_start_wall"])  # a simulated session: anchored when it ran
    with open(small_session / "session.mcap", "rb") as f:
        reader = make_reader(f)
        st = reader.get_summary().statistics
        assert st.message_start_time / 1e9 >= meta["t_start_wall"] - 1.0
        clock = {m.name: m.metadata for m in reader.iter_metadata()}["clock"]
        assert float(clock["offset_s"]) == offset
        from recorder.mcap_sink import to_ns

        n = 0
        for _, channel, message in reader.iter_messages(
            topics=[TOPIC_TRIAL_END, TOPIC_POSTERIOR, TOPIC_DECISION, TOPIC_CONTACT]
        ):
            d = json.loads(message.data)
            t = d["t_end"] if channel.topic == TOPIC_CONTACT else d["t"]  # the sample clock stays a field
            # exactly, in integer ns: the reader maps log times back to the source clock by subtraction
            assert message.log_time == to_ns(t) + to_ns(offset), (channel.topic, t)
            assert message.publish_time == message.log_time
            n += 1
        assert n > 0


def test_the_reader_gives_source_times_and_exact_windows_on_the_anchored_log_times(small_session):
    """The reader maps the wall-clock log times back to the source clock exactly: a window that
    ends at a trial's end time holds that trial's end (no rounding across the bound)."""
    from recorder import SessionReader

    r = SessionReader(small_session)
    journal = r.trials()
    ends = list(r.events(kinds=["TrialEnd"]))
    assert [e.t for e in ends] == [j["t"] for j in journal]
    for j in journal[:3]:
        window = [
            (type(e).__name__, e.trial)
            for e in r.events(kinds=["TrialStart", "TrialEnd"], start=j["t_start"], end=j["t"])
        ]
        assert window == [("TrialStart", j["trial"]), ("TrialEnd", j["trial"])]
    assert r.recovery.segments[0].t_last == pytest.approx(
        json.loads((small_session / "session.json").read_text())["last_t"], abs=1.0
    )


def test_rerun_mcap_check_reports_no_problem(small_session):
    out = rerun("mcap", "check", small_session / "session.mcap")
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-2000:]
    assert "PROBLEM" not in text, [l for l in text.splitlines() if "PROBLEM" in l]


def test_heatmap_face_per_trial_and_plot_topics_decode_with_the_files_own_schemas(small_session):
    meta = json.loads((small_session / "session.json").read_text())
    trials = journal(small_session)
    with open(small_session / "session.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        names = {
            summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id].name for c in summary.channels
        }
        assert names[TOPIC_HEATMAP] == "foxglove.RawImage"
        assert names[TOPIC_FACE_AT_TRIAL_END] == "foxglove.CompressedImage"
        assert names[TOPIC_PLOT_POSTERIOR] == "touch_emotion.plot.Posterior"
        images, stamps, faces, decisions, posts = [], [], 0, [], []
        for _, channel, _, m in reader.iter_decoded_messages(
            topics=[TOPIC_HEATMAP, TOPIC_FACE_AT_TRIAL_END, TOPIC_PLOT_DECISION, TOPIC_PLOT_POSTERIOR]
        ):
            if channel.topic == TOPIC_HEATMAP:
                assert m.encoding == "mono8" and len(m.data) == m.height * m.step == m.height * m.width
                images.append(np.frombuffer(m.data, np.uint8).reshape(m.height, m.width))
                stamps.append(m.timestamp.seconds + m.timestamp.nanos / 1e9)
            elif channel.topic == TOPIC_FACE_AT_TRIAL_END:
                assert m.format == "png" and m.data[:4] == b"\x89PNG"
                faces += 1
            elif channel.topic == TOPIC_PLOT_DECISION:
                decisions.append(m)
            else:
                posts.append(m)
    assert faces == len(trials)  # one face per trial end, lined up with the trials
    assert [d.trial for d in decisions] == [t["trial"] for t in trials]
    assert [d.correct for d in decisions] == [CORRECT_CODE[t["correct"]] for t in trials]
    assert all(abs(p.hard + p.soft + p.caress + p.pinch - 1.0) < 1e-9 for p in posts)
    # the heat map: HEATMAP_HZ of source time while it changes, never less than IDLE_HZ; touched
    # taxels are drawn brighter than idle skin
    skin_s = meta["last_t"] - meta["t_origin"]
    assert skin_s * IDLE_HZ * 0.9 <= len(images) <= skin_s * HEATMAP_HZ + 2
    assert max(np.diff(stamps)) <= 1.0 / IDLE_HZ + 1.0 / HEATMAP_HZ + 0.05
    brightness = [int(img.max()) for img in images]
    assert max(brightness) > min(brightness) + 60


def test_rerun_mcap_convert_gives_skin_posterior_decision_and_text_entities(small_session, tmp_path):
    out = tmp_path / "converted.rrd"
    res = rerun("mcap", "convert", small_session / "session.mcap", "-o", out)
    assert res.returncode == 0, res.stderr[-2000:]
    columns: dict[str, set[str]] = {}
    rows: Counter = Counter()
    values: dict[str, list] = {}
    for c in RrdReader(str(out)).stream().to_chunks():
        rb = c.to_record_batch()
        columns.setdefault(c.entity_path, set()).update(rb.schema.names)
        for name in rb.schema.names:
            if name.endswith(":message") or name.startswith("Image:") or name.startswith("TextLog:text"):
                rows[(c.entity_path, name)] += rb.num_rows - rb.column(name).null_count
                if name.endswith(":message"):
                    values.setdefault(c.entity_path, []).extend(v[0] for v in rb.column(name).to_pylist() if v)
    trials = len(journal(small_session))
    assert any(n.startswith("Image:") for n in columns[TOPIC_HEATMAP])  # the skin as an image
    assert any(n.startswith("TextLog:") for n in columns[TOPIC_LOG])  # decisions and trial marks as text
    assert any(n.startswith("EncodedImage:") for n in columns[TOPIC_FACE_AT_TRIAL_END])
    # posteriors and decisions as decoded numeric fields, not opaque blobs
    post = values[TOPIC_PLOT_POSTERIOR]
    assert post and all(isinstance(p["hard"], float) and 0.0 <= p["max"] <= 1.0 for p in post)
    dec = values[TOPIC_PLOT_DECISION]
    assert len(dec) == trials and all(isinstance(d["confidence"], float) for d in dec)
    assert len(values[TOPIC_PLOT_TRIAL]) == 2 * trials


def test_the_shipped_foxglove_layout_is_current_and_names_only_recorded_topics(small_session):
    from recorder import foxglove_layout

    shipped = json.loads((Path(__file__).parents[1] / "docs" / "foxglove" / "touch_emotion_layout.json").read_text())
    assert shipped == foxglove_layout.layout()  # regenerate: python -m recorder.foxglove_layout FILE
    with open(small_session / "session.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    recorded = {c.topic for c in summary.channels.values()}
    assert foxglove_layout.topics(shipped) <= recorded, foxglove_layout.topics(shipped) - recorded
    panels = {k.split("!")[0] for k in shipped["configById"]}
    assert {"Image", "Plot", "RosOut"} <= panels


def test_log_times_are_exact_in_ns_for_an_offset_where_a_float_sum_rounds(tmp_path):
    """t + offset in float64 at ~1.8e9 s rounds by hundreds of ns (1.14 + 1797352612.4818497 is
    off by 256 ns); the sink adds integer ns, so the reader's subtraction gives to_ns(t) back."""
    from perception.events import OperatorNote
    from recorder.mcap_sink import McapSink, to_ns

    offset, t = 1797352612.4818497, 1.14
    assert to_ns(t + offset) != to_ns(t) + to_ns(offset)  # the case this guards against
    sink = McapSink(tmp_path / "s.mcap", ("torso",), {}, {})
    sink.set_clock(offset, 0.0)
    sink.event(OperatorNote(t=t, text="x", author="test"), t)
    sink.close()
    with open(tmp_path / "s.mcap", "rb") as f:
        _, _, message = next(make_reader(f).iter_messages(topics=[TOPIC_NOTE]))
    assert message.log_time - to_ns(offset) == to_ns(t)
