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
from sessions.session.runner import FreeLimits, SessionRunner
from sessions.sources.formats.annotations import read_boris, read_elan
from sessions.sources.session_labels import live_windows
from sessions.sources.simulated_free import TRUTH_BORIS, TRUTH_EAF, FreeParticipant
from tests.fixtures.cli import cli, journal, start, wait_for_trials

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

    r = cli("audit", folder, "--no-rrd", "--json")
    assert r.returncode == 0, r.stderr
    audit = json.loads(r.stdout)
    assert audit["agreement"]["accuracy"] == expected["accuracy"]
    assert len(audit["agreement"]["scored_decisions"]) == expected["decisions"]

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
