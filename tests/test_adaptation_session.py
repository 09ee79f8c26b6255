"""``run --adapt`` / ``resume`` of an adapted session, as real subprocesses writing real folders."""

import json
import shutil
import signal
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from perception.adaptation import AdaptiveTouchModel
from perception.decision import TrialBelief
from perception.model import default_model
from recorder.topics import TOPIC_MODEL_UPDATE
from recorder.reader import SessionReader
from sessions.session.adaptation import PARTICIPANT_MODEL_FILE, SessionAdaptation
from tests.test_recorder import _check_json_schema, rrd_rows
from tests.fixtures.cli import PATIENCE_S, cli, journal, start, wait_for_trials
from tests.test_session_cli import SMALL, one_line_error


def mcap_topics(path: Path) -> dict[str, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}


def replayed_posteriors(model, row):
    """The posteriors of a journal trial recomputed with ``model`` over its observed contacts."""
    belief = TrialBelief(row["threshold"])
    feats = model.features
    return [belief.observe(model.log_likelihood(np.array([[c[f] for f in feats]]))[0]) for c in row["contacts"]]


def test_supervised_adaptation_decides_with_each_trials_model_and_records_it(tmp_path):
    r = cli(
        "run",
        "--trials-per-touch",
        2,
        "--threshold",
        0.9,
        "--seed",
        3,
        "--adapt",
        "supervised",
        "--adapt-strength",
        5,
        "--out",
        tmp_path,
        "--json",
        *SMALL,
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    rows = journal(folder)
    meta = json.loads((folder / "session.json").read_text())
    assert meta["adaptation"] == {
        "mode": "supervised",
        "min_confidence": 0.9,
        "kappa0": 5.0,
        "nu0": 8.0,
        "participant_model": PARTICIPANT_MODEL_FILE,
    }
    # every trial is decided by the model that learnt exactly the trials before it, in order
    hook = SessionAdaptation(AdaptiveTouchModel(default_model(), kappa0=5.0), "supervised")
    for row in rows:
        assert row["model_version"] == hook.version
        np.testing.assert_allclose(replayed_posteriors(hook.model, row), row["posteriors"], rtol=1e-12)
        hook.learn(row["trial"], row["t"], row["instructed"], row["decided"], row["confidence"], row["contacts"])
    assert hook.version == len(rows) == 8
    # the decisions did move away from the fixed model's (otherwise this test could not fail)
    fixed = default_model()
    assert any(not np.allclose(replayed_posteriors(fixed, row), row["posteriors"]) for row in rows)
    # the participant model file is the final state
    saved = AdaptiveTouchModel.load(folder / PARTICIPANT_MODEL_FILE)
    assert saved.version_ == 8 and saved.n_adapted_.sum() == sum(r["contacts_used"] for r in rows)
    np.testing.assert_array_equal(saved.psi_, hook.model.psi_)
    # MCAP: one model update per trial, decoding with its JSON Schema, the last equal to the file
    assert mcap_topics(folder / "session.mcap")[TOPIC_MODEL_UPDATE] == 8
    with open(folder / "session.mcap", "rb") as f:
        msgs = list(make_reader(f).iter_messages(topics=[TOPIC_MODEL_UPDATE]))
    for schema, _, message in msgs:
        _check_json_schema(json.loads(schema.data), json.loads(message.data))
    updates = list(SessionReader(folder).events(kinds=["model_update"]))
    assert [u.version for u in updates] == list(range(1, 9)) and [u.trial for u in updates] == [
        r["trial"] for r in rows
    ]
    np.testing.assert_array_equal(updates[-1].means, saved.means_)
    np.testing.assert_allclose(updates[-1].covariances, saved.covariances_)
    # Rerun: the adapted ellipses of every class move per trial, on the trial timeline
    counts, timelines, _ = rrd_rows(folder / "session.rrd")
    for cls in ("hard", "soft", "caress", "pinch"):
        assert counts[f"/perception/feature_space/adapted/{cls}"] == 8
        assert "trial" in timelines[f"/perception/feature_space/adapted/{cls}"]
    assert counts["/perception/model_update"] == 8


def test_adapt_off_is_the_fixed_model_and_leaves_the_recording_as_before(tmp_path):
    runs = {}
    for name, extra in (("plain", []), ("off", ["--adapt", "off"])):
        r = cli(
            "run",
            "--trials-per-touch",
            1,
            "--threshold",
            0.9,
            "--seed",
            3,
            "--out",
            tmp_path / name,
            "--json",
            *extra,
            *SMALL,
        )
        assert r.returncode == 0, r.stderr
        runs[name] = Path(json.loads(r.stdout)["session_dir"])
    drop = ("session_id", "t_wall")
    rows = {k: [{f: v for f, v in row.items() if f not in drop} for row in journal(d)] for k, d in runs.items()}
    assert rows["off"] == rows["plain"] and all("model_version" not in row for row in rows["off"])
    fixed = default_model()
    for row in rows["off"]:  # bit for bit the fixed model's posteriors
        np.testing.assert_array_equal(replayed_posteriors(fixed, row), row["posteriors"])
    assert TOPIC_MODEL_UPDATE not in mcap_topics(runs["off"] / "session.mcap")
    assert not (runs["off"] / PARTICIPANT_MODEL_FILE).exists()
    assert "adaptation" not in json.loads((runs["off"] / "session.json").read_text())


def test_bad_adaptation_options_are_one_line_errors(tmp_path):
    one_line_error(cli("run", "--adapt", "sometimes", "--out", tmp_path, *SMALL), "--adapt must be one of")
    one_line_error(
        cli("run", "--adapt", "confident", "--adapt-confidence", "1.5", "--out", tmp_path, *SMALL), "--adapt-confidence"
    )
    one_line_error(
        cli("run", "--adapt", "supervised", "--adapt-strength", "0", "--out", tmp_path, *SMALL), "--adapt-strength"
    )
    one_line_error(cli("run", "--adapt-strength", "4", "--out", tmp_path, *SMALL), "need --adapt")


def test_a_resumed_adapted_session_continues_from_the_recorded_state(tmp_path):
    proc = start(
        "run",
        "--pace",
        "realtime",
        "--trials-per-touch",
        2,
        "--threshold",
        0.9,
        "--pause",
        0,
        "--seed",
        11,
        "--adapt",
        "confident",
        "--adapt-confidence",
        "0.5",
        "--out",
        tmp_path,
        *SMALL,
    )
    folder = wait_for_trials(tmp_path, 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130, err
    done = journal(folder)
    assert 2 <= len(done) < 8
    # the recorded state at the abort: the participant model file and the segment's last ModelUpdate
    recorded = AdaptiveTouchModel.load(folder / PARTICIPANT_MODEL_FILE)
    shutil.copy(folder / PARTICIPANT_MODEL_FILE, tmp_path / "at_abort.json")
    last = list(SessionReader(folder).events(kinds=["model_update"]))[-1]
    assert last.version == recorded.version_ >= 1
    np.testing.assert_array_equal(last.means, recorded.means_)

    r = cli("resume", folder, "--pace", "fast", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    rows = journal(folder)
    assert rows[: len(done)] == done and len(rows) == 8
    first = rows[len(done)]
    assert first["segment"] == 1 and first["model_version"] == recorded.version_
    # the continuation's first trial was decided by exactly the recorded state
    np.testing.assert_allclose(replayed_posteriors(recorded, first), first["posteriors"], rtol=1e-12)
    # and the versions go on from there; the final file holds every learnt contact of both segments
    final = AdaptiveTouchModel.load(folder / PARTICIPANT_MODEL_FILE)
    rebuilt = SessionAdaptation.from_metadata(
        json.loads((folder / "session.json").read_text())["adaptation"], default_model(), rows
    )
    assert final.version_ == rebuilt.version >= recorded.version_
    np.testing.assert_array_equal(final.psi_, rebuilt.model.psi_)
    versions = [r["model_version"] for r in rows]
    assert versions == sorted(versions)


def test_replay_with_adaptation_reproduces_the_live_adapted_session(tmp_path):
    r = cli(
        "run",
        "--trials-per-touch",
        2,
        "--threshold",
        0.9,
        "--seed",
        4,
        "--adapt",
        "confident",
        "--adapt-confidence",
        0.6,
        "--adapt-strength",
        3,
        "--out",
        tmp_path / "s",
        "--json",
        *SMALL,
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    live = journal(folder)
    r = cli(
        "replay",
        folder,
        "--adapt",
        "confident",
        "--adapt-confidence",
        0.6,
        "--adapt-strength",
        3,
        "--out",
        tmp_path / "replay",
        "--format",
        "json",
    )
    assert r.returncode == 0, r.stderr
    assert "model version" in r.stdout
    replayed = journal(tmp_path / "replay")
    key = lambda rows: [(x["trial"], x["decided"], x["contacts_used"], x["model_version"]) for x in rows]  # noqa: E731
    assert key(replayed) == key(live)
    manifest = json.loads((tmp_path / "replay" / "replay.json").read_text())
    assert (
        manifest["adaptation"]["final_model_version"]
        == AdaptiveTouchModel.load(folder / PARTICIPANT_MODEL_FILE).version_
    )
    # without --adapt an adapted session replays as recorded (adapting); with --adapt off it is the
    # fixed model, whose decisions differ somewhere from the adapted ones
    r = cli("replay", folder, "--out", tmp_path / "recorded", "--format", "json")
    assert r.returncode == 0, r.stderr
    assert key(journal(tmp_path / "recorded")) == key(live)
    r = cli("replay", folder, "--adapt", "off", "--out", tmp_path / "fixed", "--format", "json")
    assert r.returncode == 0, r.stderr
    fixed = journal(tmp_path / "fixed")
    assert all("model_version" not in x for x in fixed)
    assert [x["posteriors"] for x in fixed] != [x["posteriors"] for x in live]
