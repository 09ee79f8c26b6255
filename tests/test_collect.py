"""``touch-emotion collect``: the data-collection protocol, as real subprocesses writing real folders."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from perception.events import Contact, Decision, FaceChange, OperatorNote, PosteriorUpdate, TrialEnd
from sessions.session.protocol import COLLECT_THRESHOLD, Protocol, TrialSpec
from sessions.session.trial import CollectTrial
from tests.fixtures.cli import cli, journal, wait_for_trials

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--parts", "left_upper_arm,torso", "--quiet"]


def one_line_error(r, pattern):
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("touch-emotion: error:") and pattern in lines[0], r.stderr


def test_collect_writes_a_session_folder_whose_labels_are_the_instructions(tmp_path):
    r = cli(
        "collect", "--trials-per-touch", 2, "--seed", 5, "--order", "randomised", "--out", tmp_path, "--json", *SMALL
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    folder = Path(out["session_dir"])
    assert out["protocol"] == "collect" and "accuracy" not in out
    assert {p.name for p in folder.iterdir()} >= {"session.json", "session.rrd", "session.mcap", "trials.jsonl"}
    meta = json.loads((folder / "session.json").read_text())
    assert meta["kind"] == "collect" and meta["protocol"]["name"] == "collect" and meta["status"] == "completed"
    plan = Protocol.collect(2, seed=5).trials()
    rows = journal(folder)
    assert [(x["trial"], x["instructed"]) for x in rows] == [(s.trial, s.instructed) for s in plan]
    assert sorted(x["instructed"] for x in rows) == sorted(["hard", "soft", "caress", "pinch"] * 2)
    for x in rows:  # a labelled window holding the touch, no decision
        assert x["decided"] is None and x["correct"] is None and not x["forced"] and x["posteriors"] == []
        assert x["contacts"] and x["t_start"] <= x["contacts"][0]["t_start"] and x["contacts"][-1]["t_end"] <= x["t"]
    from recorder import SessionReader

    reader = SessionReader(folder)
    assert [e.instructed for e in reader.events(TrialEnd)] == [s.instructed for s in plan]
    assert not list(reader.events(Decision)) and not list(reader.events(PosteriorUpdate))
    assert {e.emotion for e in reader.events(FaceChange)} == {"neutral"}  # the face stays neutral
    notes = [e.text for e in reader.events(OperatorNote)]
    assert sum("ended: quiet for 1 s" in n for n in notes) == len(plan)
    assert sum(1 for _ in reader.events(Contact)) >= len(plan)
    assert len(list(reader.frames(parts=["torso"]))) > 100  # the raw frames are there


def test_sigkill_mid_collect_then_resume_gives_exactly_the_remaining_touches(tmp_path):
    args = ["--trials-per-touch", 2, "--seed", 9, "--pause", 0, "--order", "blocked", *SMALL]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sessions", "collect", *map(str, args), "--pace", "realtime", "--out", str(tmp_path)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        folder = wait_for_trials(tmp_path, 2, proc)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    done = journal(folder)
    assert 2 <= len(done) < 8
    r = cli("resume", folder, "--pace", "fast", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["protocol"] == "collect"
    rows = journal(folder)
    plan = Protocol.collect(2, seed=9, order="blocked", inter_trial_pause_s=0).trials()
    assert rows[: len(done)] == done  # the collected touches untouched
    assert [(x["trial"], x["instructed"]) for x in rows] == [(s.trial, s.instructed) for s in plan]
    assert {x["segment"] for x in rows[len(done) :]} == {1} and all(x["contacts"] for x in rows)


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--trials-per-touch", "0"], "argument --trials-per-touch: must be >= 1"),
        (["--trials-per-touch", "many"], "argument --trials-per-touch: expected an integer"),
        (["--idle-s", "-1"], "argument --idle-s: must be >= 0"),
        (["--touches", "hard,tickle"], "unknown touch 'tickle'"),
        (["--participant", "Jane Doe"], "looks like a full name"),
        (["--simulated-participants", "/nonexistent/p.json"], "simulated-participants file not found"),
        (["--source", "nowhere"], "unknown source"),
    ],
)
def test_collect_bad_input_is_one_line(tmp_path, args, pattern):
    one_line_error(cli("collect", *args, "--out", tmp_path, "--quiet"), pattern)
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_the_old_participant_model_flag_still_works_with_a_one_line_deprecation_notice(tmp_path):
    r = cli("collect", "--participant-model", tmp_path / "gone.json", "--out", tmp_path, "--quiet")
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    # the alias reaches the same option (its file is checked) after one notice naming the new flag
    assert (
        lines[0].startswith("touch-emotion: warning: --participant-model is deprecated")
        and "--simulated-participants" in lines[0]
    )
    assert len(lines) == 2 and "simulated-participants file not found" in lines[1], r.stderr
    assert "--participant-model" not in cli("run", "--help").stdout  # hidden: the new name is the documented one


def test_a_session_recorded_before_the_rename_reopens_its_simulated_participants_file(tmp_path):
    from perception.population import POPULATION, save_population
    from recorder.folder import file_sha256
    from sessions.sources.config import open_source, source_config

    path = tmp_path / "pop.json"
    save_population(POPULATION, path)
    cfg = source_config(
        "simulated",
        participant_seed=1,
        realtime=False,
        wrong_rate=0.0,
        parts=("torso",),
        simulated_participants=str(path),
    )
    assert cfg["simulated_participants"] == {"file": str(path.resolve()), "sha256": file_sha256(path)}
    old = {k: v for k, v in cfg.items() if k != "simulated_participants"} | {
        "participant_model": cfg["simulated_participants"]
    }
    for c in (cfg, old):
        assert open_source(c).population == POPULATION
    path.write_text(path.read_text() + " ")  # the same population, other bytes
    with pytest.raises(Exception, match="changed since the session started"):
        open_source(old)


def _contact(t0, t1):
    return Contact(
        part="torso",
        index=0,
        t_start=t0,
        t_end=t1,
        seq_start=int(t0 * 50),
        seq_end=int(t1 * 50),
        pressure=0.1,
        duration=t1 - t0,
        peak=0.2,
        area=3,
        centroid=np.zeros(2),
        truncated=False,
    )


def test_a_collection_window_ends_at_done_quiet_or_the_cap_never_while_a_contact_is_open():
    spec = TrialSpec(trial=3, threshold=COLLECT_THRESHOLD, instructed="soft")
    presses, busy = [], [False]
    trial = CollectTrial(
        spec,
        10.0,
        500,
        max_trial_s=30.0,
        quiet_s=1.0,
        busy=lambda: busy[0],
        done=lambda: bool(presses and presses.pop()),
    )
    assert trial.check_time(15.0) is None  # no contact yet: waits
    assert trial.observe(_contact(15.0, 15.5), None) == (None, None)
    busy[0] = True
    assert trial.check_time(17.0) is None  # quiet since the last end, but a contact is open
    busy[0] = False
    d = trial.check_time(17.0)
    assert d is not None and d.touch is None and not d.forced and trial.end_reason == "quiet for 1 s"
    end = trial.end("neutral", 850)
    assert end.correct is None and end.decided is None and end.instructed == "soft" and end.contacts_used == 1

    t2 = CollectTrial(
        spec, 0.0, 0, max_trial_s=30.0, quiet_s=0.0, busy=lambda: False, done=lambda: bool(presses and presses.pop())
    )
    t2.observe(_contact(1.0, 2.0))
    assert t2.check_time(20.0) is None  # quiet_s 0: only "done" or the cap
    presses.append(True)
    assert t2.check_time(20.1) is not None and t2.end_reason == "operator done"
    t3 = CollectTrial(spec, 0.0, 0, max_trial_s=5.0, quiet_s=1.0, busy=lambda: False, done=lambda: False)
    d3 = t3.check_time(5.0)
    assert d3.forced and t3.end_reason == "time cap 5 s" and t3.end("neutral", 250).contacts == ()


def test_fit_participant_from_a_collection_then_run_and_collect_with_it(tmp_path):
    """collect -> fit-participant -> a session drawing its participant from the fitted file."""
    from perception.population import load_population

    r = cli(
        "collect",
        "--trials-per-touch",
        6,
        "--seed",
        21,
        "--parts",
        "left_upper_arm",
        "--quiet",
        "--out",
        tmp_path / "c",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    model = tmp_path / "participants.json"
    r = cli("fit-participant", "--from", tmp_path / "c", "--out", model, "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["part"] == "left_upper_arm" and rep["contacts"] >= 24 and rep["participants"] == 1
    pop = load_population(model)
    # what the fit measured is what the folder holds
    rows = journal(folder)
    hard = [c["pressure"] for x in rows if x["instructed"] == "hard" for c in x["contacts"]]
    assert rep["targets"]["hard"]["contacts"] == len(hard)
    # a run drawing its participant from the file records it, and the file changes the touches
    base = ["--trials-per-touch", 1, "--threshold", 0.5, "--seed", 3, "--parts", "left_upper_arm", "--quiet", "--json"]
    r1 = cli("run", *base, "--out", tmp_path / "r1")
    stronger = json.loads(model.read_text())
    for b in stronger["population"]["behaviour"].values():
        b["amplitude_scale"] *= 1.8
    strong = tmp_path / "strong.json"
    strong.write_text(json.dumps(stronger))
    r2 = cli("run", *base, "--out", tmp_path / "r2", "--simulated-participants", strong)
    assert r1.returncode == 0 and r2.returncode == 0, r2.stderr
    f1, f2 = Path(json.loads(r1.stdout)["session_dir"]), Path(json.loads(r2.stdout)["session_dir"])
    meta = json.loads((f2 / "session.json").read_text())
    from recorder.folder import file_sha256

    assert meta["source"]["simulated_participants"]["sha256"] == file_sha256(strong)
    p1 = np.median([c["pressure"] for x in journal(f1) for c in x["contacts"]])
    p2 = np.median([c["pressure"] for x in journal(f2) for c in x["contacts"]])
    assert p2 > 1.3 * p1
    assert pop.behaviour["hard"].amplitude_scale > 0
    one_line_error(
        cli("fit-participant", "--from", tmp_path / "nothing", "--out", tmp_path / "x.json"), "recording not found"
    )


def test_fit_participant_from_an_import_file(tmp_path):
    """A labelled import file (.npz, generic format) of an iCub part is fitted like a session folder."""
    from perception.constants import TOUCH_CLASSES
    from perception.synthetic import SyntheticSkin
    from perception.synthetic_parameters import ParticipantProfile
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rng = np.random.default_rng(4)
    skin = SyntheticSkin("left_forearm", rng, ParticipantProfile(gain=1.3))
    chunks, segments, n = [], [], 0
    for k in range(24):
        touch = TOUCH_CLASSES[k % 4]
        gap, frames = skin.idle(25), skin.touch(touch)
        chunks += [gap, frames]
        segments.append(((n + 25) / 50, (n + 25 + len(frames) - 1) / 50, touch, k))
        n += 25 + len(frames)
    frames = np.concatenate(chunks)
    rec = make_recording(
        frames, np.arange(len(frames)) / 50, part="left_forearm", segments=segments, metadata={"participant": "L07"}
    )
    path = save_npz(rec, tmp_path / "lab.npz")
    r = cli("fit-participant", "--from", path, "--out", tmp_path / "p.json", "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["part"] == "left_forearm" and rep["contacts"] == 24 and rep["participants"] == 1
    assert all(rep["targets"][c]["touches"] == 6 for c in TOUCH_CLASSES)
    saved = json.loads((tmp_path / "p.json").read_text())
    assert saved["fitted_from"][0]["file"] == "lab.npz"
