"""Free sessions (``run --free``): no instructed touches, continuous decisions, live labels; the
simulated free participant's ground truth (ELAN, BORIS); annotate + export recover its agreement;
SIGKILL + resume. On the real sensation, model, belief, controller, recorder and CLI."""

from __future__ import annotations

import json
import signal

import numpy as np
import pytest

from face_renderer.controller import EmotionController
from perception.constants import TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.errors import ConfigError
from perception.events import OperatorLabel, OperatorNote, PosteriorUpdate, SessionStart, TrialEnd
from perception.model import default_model
from perception.sensation import Sensation
from sessions.analysis.agreement import agreement
from sessions.session.control import SessionControl
from sessions.session.protocol import Protocol
from sessions.session.free_plan import FreeLimits
from sessions.session.runner import SessionRunner
from sessions.sources.formats.annotations import read_boris, read_elan
from sessions.sources.session_labels import live_windows
from sessions.sources.simulated_free import TRUTH_BORIS, TRUTH_EAF, FreeParticipant
from tests.fixtures.cli import HANG_S, PATIENCE_S, cli, journal, start, wait_for_trials
from tests.fixtures.lsl_skin import lsl_skin_publisher

PART = ("torso",)


class ListRecorder:
    """Keeps every event in order (the runner's only view of a recorder: record + close)."""

    def __init__(self):
        self.events, self.status = [], None

    def record(self, event):
        self.events.append(event)

    def close(self, status, **_):
        self.status = status

    def of(self, kind):
        return [e for e in self.events if isinstance(e, kind)]


def run_free(protocol, control=None, seed=4, on_frame=None):
    source = FreeParticipant(parts=PART, seed=seed)
    rec = ListRecorder()
    if on_frame is not None:
        rec.record = lambda e, _r=rec.record: (_r(e), on_frame(e))
    runner = SessionRunner(
        source,
        [],
        protocol,
        rec,
        model=default_model(),
        controller=EmotionController(),
        belief=TrialBelief,
        sensation=Sensation(PART),
        session_start=SessionStart(session_id="free-test", t_wall=0.0, metadata={}),
        control=control,
        free=FreeLimits.of(protocol),
    )
    return runner.run(), rec, source


def test_free_protocol_records_only_for_free_sessions():
    paper = Protocol(seed=1).to_dict()
    assert "duration_s" not in paper and "keep_posterior" not in paper  # the paper's session.json unchanged
    free = Protocol.free(0.9, duration_s=30.0, seed=1)
    assert free.trials() == [] and free.n_trials == 0 and free.decides
    assert Protocol.from_dict(free.to_dict()) == free
    assert Protocol.from_session({"kind": "run", "protocol": free.to_dict()}).is_free
    with pytest.raises(ConfigError, match="one belief threshold"):
        Protocol(thresholds=(0.3, 0.9), name="free")
    with pytest.raises(ConfigError, match="free sessions only"):
        Protocol(duration_s=10.0)


def test_free_session_decides_continuously_until_its_duration():
    stats, rec, source = run_free(Protocol.free(0.9, duration_s=25.0, seed=1))
    ends = rec.of(TrialEnd)
    assert stats.status == "completed" and stats.end_reason == "duration 25 s reached"
    assert len(ends) >= 5 and all(e.instructed is None and e.correct is None for e in ends)
    assert [e.trial for e in ends] == list(range(1, len(ends) + 1))
    assert all(e.t < 25.0 for e in ends) and source.truth
    # each window starts from the uniform prior
    firsts = [u for u in rec.of(PosteriorUpdate) if u.step == 1]
    assert all(np.allclose(u.prior, 1 / len(TOUCH_CLASSES)) for u in firsts)
    # every decision is scored against the simulator's truth: the same function export uses
    a = agreement([e.to_dict() for e in ends], source.truth)
    assert a.scored + len(a.false_alarms) == sum(not e.forced for e in ends)


def test_keep_posterior_carries_the_belief_and_contact_cap_ends():
    stats, rec, _ = run_free(Protocol.free(0.9, session_contacts=6, keep_posterior=True, seed=1))
    assert stats.status == "completed" and stats.end_reason == "contact cap 6 reached"
    assert stats.contacts == 6
    ends = rec.of(TrialEnd)
    ups = rec.of(PosteriorUpdate)
    for prev, nxt in zip(ends, ends[1:]):
        first = next(u for u in ups if u.trial == nxt.trial and u.step == 1)
        np.testing.assert_allclose(first.prior, prev.posteriors[-1])


def test_live_labels_and_operator_end():
    control = SessionControl()
    frames = {"n": 0}

    def on_frame(e):
        if type(e).__name__ == "SkinFrame":
            frames["n"] += 1
            if frames["n"] == 100:
                control.label("hard", "1")
            elif frames["n"] == 150:
                control.label("none", "0")
            elif frames["n"] == 200:
                control.label("other", "5")
            elif frames["n"] == 300:
                control.request_end()

    stats, rec, _ = run_free(Protocol.free(0.9, seed=1), control=control, on_frame=on_frame)
    assert stats.status == "completed" and stats.end_reason == "ended by the operator"
    marks = rec.of(OperatorLabel)
    assert [(m.label, m.key) for m in marks] == [("hard", "1"), ("none", "0"), ("other", "5")]
    assert [round(m.t, 2) for m in marks] == [1.98, 2.98, 3.98]  # the frame at which the key was taken
    assert live_windows(marks, 10.0) == [(1.98, 2.98, "hard", 0), (3.98, 10.0, "other", 1)]
    assert any("free session ended: ended by the operator" in n.text for n in rec.of(OperatorNote))


def test_live_windows_toggle():
    m = [OperatorLabel(t=1.0, label="soft"), OperatorLabel(t=2.0, label="soft"), OperatorLabel(t=3.0, label="pinch")]
    assert live_windows(m, 5.0) == [(1.0, 2.0, "soft", 0), (3.0, 5.0, "pinch", 1)]
    with pytest.raises(ValueError):
        OperatorLabel(t=0.0, label="tickle")


def test_annotated_free_session_reports_the_simulated_truths_agreement(tmp_path):
    """The done-when: run --free on a simulated participant, annotate from its ELAN file, export
    reports the agreement computed from the simulator's ground truth directly, train --from fits."""
    out = tmp_path / "rec"
    r = cli("run", "--free", "--duration", 30, "--parts", "torso", "--seed", 2, "--out", out, "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["protocol"] == "free" and o["end_reason"] == "duration 30 s reached"
    folder = out / next(p.name for p in out.iterdir())
    meta = json.loads((folder / "session.json").read_text())
    assert meta["protocol"]["name"] == "free" and meta["kind"] == "run"
    truth_elan = read_elan(folder / TRUTH_EAF)[0]
    truth_boris = read_boris(folder / TRUTH_BORIS)[0]
    assert [(s.start, s.end, s.label) for s in truth_elan] == [(s.start, s.end, s.label) for s in truth_boris]
    expected = agreement(journal(folder), [(s.start, s.end, s.label) for s in truth_elan]).summary()
    assert expected["scored"] >= 3

    r = cli("annotate", folder, "--from", folder / TRUTH_EAF, "--json")
    assert r.returncode == 0, r.stderr
    r = cli("export", folder, "--out", tmp_path / "exp", "--format", "json,csv")
    assert r.returncode == 0, r.stderr
    got = json.loads((tmp_path / "exp" / folder.name / "agreement.json").read_text())
    assert {k: got[k] for k in expected} == expected
    assert got["labels"]["file"] == TRUTH_EAF and got["labels"]["format"] == "elan"

    r = cli("audit", folder, "--json", "--annotations-only", "--rrd", tmp_path / "audit.rrd")
    assert r.returncode == 0, r.stderr
    audit = json.loads(r.stdout)
    from rerun.chunk import RrdReader

    paths = {str(p) for p in RrdReader(str(tmp_path / "audit.rrd")).store().schema().entity_paths()}
    assert {"/audit/labels/track", "/audit/labels/log", "/audit/labels/correct"} <= paths  # side by side
    assert audit["agreement"]["accuracy"] == expected["accuracy"]
    assert len(audit["agreement"]["scored_decisions"]) == expected["decisions"]

    r = cli("replay", folder, "--out", tmp_path / "replay", "--format", "json")
    assert r.returncode == 0, r.stderr
    replayed = json.loads((tmp_path / "replay" / "replay.json").read_text())["agreement"]
    assert {k: replayed["recorded"][k] for k in expected} == expected
    assert replayed["replayed"]["0.9"]["accuracy"] == expected["accuracy"]  # the same decisions again

    # a free session over the recording itself: the same frames, the same decisions
    r = cli("run", "--free", "--source", f"recorded:{folder}", "--out", tmp_path / "again", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    again = json.loads(r.stdout)
    assert again["status"] == "completed" and again["decided"] == o["decided"]

    r = cli("train", "--from", folder, "--out", tmp_path / "model.json")
    assert r.returncode == 0, r.stderr
    model = json.loads((tmp_path / "model.json").read_text())
    assert TRUTH_EAF in json.dumps(model)  # the coding file is the model's provenance


def test_free_session_resumes_after_sigkill(tmp_path):
    out = tmp_path / "rec"
    # paced in real time, so 30 s of session are certainly not over when 2 decisions are journalled
    p = start(
        "run",
        "--free",
        "--duration",
        30,
        "--parts",
        "torso",
        "--seed",
        6,
        "--out",
        out,
        "--quiet",
        "--pace",
        "realtime",
    )
    try:
        folder = wait_for_trials(out, 2, p)
        p.send_signal(signal.SIGKILL)
        p.wait()
    finally:
        if p.poll() is None:
            p.kill()
    before = journal(folder)
    assert before and all(r["segment"] == 0 for r in before)
    truth_before = read_elan(folder / TRUTH_EAF)[0]
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "running"  # killed: interrupted
    r = cli("resume", folder, "--json", "--quiet", "--pace", "fast")
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["status"] == "completed" and o["end_reason"] == "duration 30 s reached"
    after = journal(folder)
    assert {r["segment"] for r in after} == {0, 1}
    trials = [r["trial"] for r in after]
    assert trials == sorted(trials) and len(set(trials)) == len(trials)
    assert trials[len(before)] == before[-1]["trial"] + 1  # numbered on
    truth = read_elan(folder / TRUTH_EAF)[0]
    assert truth[: len(truth_before)] == truth_before and len(truth) > len(truth_before)
    assert json.loads((folder / "session.json").read_text())["status"] == "completed"


def test_free_session_over_a_live_lsl_stream(tmp_path):
    """``run --free --source lsl:NAME``: a real pylsl outlet (``simulate-skin --lsl``) feeds a free
    session in another process; it decides without instructions and ends at its duration."""
    pytest.importorskip("pylsl")
    import os
    import uuid
    from pathlib import Path

    from tests.test_lsl import lsl_config

    env = {**os.environ, "LSLAPICFG": os.environ.get("LSLAPICFG") or lsl_config()}
    name = f"free-{uuid.uuid4().hex[:8]}"
    pub = lsl_skin_publisher(name, env=env)
    try:
        r = cli(
            "run",
            "--free",
            "--source",
            f"lsl:{name}",
            "--duration",
            8,
            "--participant",
            "P01",
            "--out",
            tmp_path,
            "--json",
            "--quiet",
            env=env,
            timeout=HANG_S,
        )
    finally:
        os.killpg(pub.pid, signal.SIGTERM)
        pub.wait(PATIENCE_S)
    assert r.returncode == 0, r.stderr
    o = json.loads(r.stdout)
    assert o["protocol"] == "free" and o["end_reason"] == "duration 8 s reached"
    folder = Path(o["session_dir"])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["source"]["kind"] == "lsl" and meta["protocol"]["name"] == "free"
    rows = journal(folder)
    assert o["decisions"] >= 1 and all(x["instructed"] is None for x in rows)
    assert {x["decided"] for x in rows if not x["forced"]} <= set(TOUCH_CLASSES)


def test_pooled_agreement_of_one_session_is_that_session():
    truth = [(0.0, 1.0, "hard"), (2.0, 3.0, "soft"), (4.0, 5.0, "caress"), (6.0, 7.0, "pinch"), (8.0, 9.0, "soft")]
    rows = [
        {"trial": k + 1, "t": b, "decided": d, "forced": False, "contacts": [{"t_start": a + 0.1, "t_end": b - 0.1}]}
        for k, ((a, b, _), d) in enumerate(zip(truth, ["hard", "soft", "soft", "pinch", "caress"]))
    ]
    rows.append({"trial": 6, "t": 11.0, "decided": "hard", "forced": False, "contacts": [{"t_start": 10, "t_end": 11}]})
    a = agreement(rows, truth)
    assert (a.scored, a.correct, len(a.false_alarms), len(a.misses)) == (5, 3, 1, 0)
    from sklearn.metrics import cohen_kappa_score

    assert a.kappa == pytest.approx(
        cohen_kappa_score(["hard", "soft", "caress", "pinch", "soft"], ["hard", "soft", "soft", "pinch", "caress"])
    )
    from sessions.analysis.agreement import pool_agreement

    pooled = pool_agreement([a.summary()])
    assert pooled["accuracy"] == a.accuracy and pooled["kappa"] == pytest.approx(a.kappa)


def test_live_labels_are_recorded_and_label_the_session(tmp_path):
    """The operator's keys through the real recorder: OperatorLabel in the MCAP (read back), a log
    line beside the decisions in the .rrd, and the live windows as the session's labels."""
    from recorder import SessionRecorder, SessionReader
    from sessions.analysis.agreement import session_agreement
    from sessions.sources.session_labels import session_labels

    control = SessionControl()
    frames = {"n": 0}
    presses = {50: ("pinch", "4"), 400: ("none", "0"), 450: ("soft", "2"), 700: ("soft", "2")}

    def on_frame(e):
        if type(e).__name__ == "SkinFrame":
            frames["n"] += 1
            if frames["n"] in presses:
                control.label(*presses[frames["n"]])

    protocol = Protocol.free(0.9, duration_s=16.0, seed=1)
    folder = tmp_path / "s"
    with SessionRecorder(
        folder,
        {"session_id": "lab", "protocol": protocol.to_dict(), "kind": "run", "source": {"parts": list(PART)}},
        parts=PART,
    ) as rec:
        source = FreeParticipant(parts=PART, seed=4)
        real = rec.record
        rec.record = lambda e: (real(e), on_frame(e))
        SessionRunner(
            source,
            [],
            protocol,
            rec,
            model=default_model(),
            controller=EmotionController(),
            belief=TrialBelief,
            sensation=Sensation(PART),
            session_start=SessionStart(session_id="lab", t_wall=0.0, metadata={}),
            control=control,
            free=FreeLimits.of(protocol),
        ).run()
    marks = list(SessionReader(folder).events(kinds="label"))
    assert [(m.label, m.key) for m in marks] == [("pinch", "4"), ("none", "0"), ("soft", "2"), ("soft", "2")]
    windows, provenance = session_labels(folder)
    assert provenance["kind"] == "live" and [w[2] for w in windows] == ["pinch", "soft"]
    assert windows[0][:2] == pytest.approx((marks[0].t, marks[1].t))
    a, _ = session_agreement(folder, journal(folder))
    assert a.n_windows == 2
    from sessions.sources.recorded import read_recording

    assert [w[2] for w in read_recording(folder).windows] == ["pinch", "soft"]  # train/evaluate --from


def test_study_summary_of_a_labelled_free_session(tmp_path):
    study = tmp_path / "study"
    assert cli("study", "init", study, "--name", "free").returncode == 0
    r = cli(
        "run",
        "--free",
        "--duration",
        20,
        "--parts",
        "torso",
        "--study",
        study,
        "--participant",
        "P01",
        "--json",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    folder = json.loads(r.stdout)["session_dir"]
    assert cli("annotate", folder, "--from", f"{folder}/{TRUTH_EAF}").returncode == 0
    expected = agreement(journal(folder), [(s.start, s.end, s.label) for s in read_elan(f"{folder}/{TRUTH_EAF}")[0]])
    r = cli("study", "summary", study, "--out", tmp_path / "sum", "--format", "json,csv")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "sum" / "summary.json").read_text())
    assert s["cross_check"]["agrees"]  # the catalog (uninstructed trials: correct a boolean null) and the journal
    assert s["agreement"]["accuracy"] == expected.accuracy and s["agreement"]["sessions"] == 1
    (row,) = s["session_table"]
    assert row["protocol"] == "free at 0.9, 20 s" and row["agreement accuracy"] == expected.accuracy


def test_the_terminal_shows_running_decisions_and_the_keys_label(tmp_path):
    """The operator's view of a free session (drawn, not only printed) and the keyboard thread's
    label / end keys, through a real pseudo-terminal."""
    import io
    import os
    import pty
    import time

    from rich.console import Console

    from sessions.session.terminal import LABEL_KEYS, KeyboardControl, TerminalUI

    protocol = Protocol.free(0.9, duration_s=10.0, seed=1)
    out = io.StringIO()
    ui = TerminalUI(console=Console(file=out, width=160, force_terminal=False), live=False)
    stats, rec, _ = run_free(protocol)
    ui.session_started(0, 0, protocol)
    for e in rec.of(TrialEnd):
        ui.trial_ended(e)
    ui.label(OperatorLabel(t=1.0, label="soft", key="2"))
    ui.tick(9.5)
    Console(file=out, width=160).print(ui._render())
    text = out.getvalue()
    assert "free session" in text and "t 9.5 / 10 s" in text and "live label: soft" in text
    assert f"decisions {sum(e.decided is not None for e in rec.of(TrialEnd))}" in text
    assert "decision 1 at" in text  # one line per decision when not drawn live

    control = SessionControl()
    master, slave = pty.openpty()
    try:
        with KeyboardControl(control, stream=os.fdopen(slave, "r", closefd=False)):
            os.write(master, b"20e")
            deadline = time.monotonic() + PATIENCE_S  # a hang guard only: the thread reads keys at once
            while not control.end_requested and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        os.close(master)
        os.close(slave)
    assert control.take_labels() == [(LABEL_KEYS["2"], "2"), ("none", "0")] and control.end_requested


def test_a_free_trials_log_line_says_it_was_not_instructed():
    """The session log (MCAP /log, the .rrd's text log) of a free session's trial start."""
    from perception.events import TrialStart
    from recorder import texts

    assert texts.trial_start(TrialStart(5, None, 0.9, 23.68, 1184)) == (
        "trial 5 start: not instructed, threshold 0.9",
        "info",
    )
    assert (
        texts.trial_start(TrialStart(5, "soft", 0.9, 23.68, 1184))[0] == "trial 5 start: instructed soft, threshold 0.9"
    )
