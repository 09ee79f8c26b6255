"""The session runner's trial state machine, on the real sensation, model, belief and controller."""

import time

import numpy as np
import pytest
from scipy.special import softmax

from face_renderer.controller import EmotionController
from perception.events import (
    BadFrame,
    Contact,
    Decision,
    FaceChange,
    OperatorNote,
    PosteriorUpdate,
    SessionEnd,
    SessionStart,
    SkinFrame,
    TrialEnd,
    TrialStart,
)
from perception.constants import TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.model import default_model
from perception.sensation import Sensation
from sessions.session.protocol import Protocol, TrialSpec
from sessions.session.control import SessionControl
from sessions.session.runner import SessionRunner
from sessions.session.trial import Trial
from sessions.sources.simulated import SimulatedParticipant
from tests.fixtures.cli import PATIENCE_S

K = len(TOUCH_CLASSES)
PART = ("left_upper_arm",)


class ListRecorder:
    """Keeps every event in order (the runner's only view of a recorder: record + close)."""

    def __init__(self):
        self.events, self.status = [], None

    def record(self, event):
        assert self.status is None, "event after close"
        self.events.append(event)

    def close(self, status, **_):
        self.status = status

    def of(self, kind):
        return [e for e in self.events if isinstance(e, kind)]


def contact(i, t):
    return Contact(
        part=PART[0],
        index=i,
        t_start=t - 0.5,
        t_end=t,
        seq_start=0,
        seq_end=1,
        pressure=0.2,
        duration=0.5,
        peak=0.3,
        area=5,
        centroid=np.zeros(2),
    )


def run_session(protocol, source=None, control=None, recorder=None, seed=3):
    source = source or SimulatedParticipant(parts=PART, seed=seed)
    recorder = recorder or ListRecorder()
    runner = SessionRunner(
        source,
        protocol.trials(),
        protocol,
        recorder,
        model=default_model(),
        controller=EmotionController(),
        belief=TrialBelief,
        sensation=Sensation(source.parts),
        session_start=SessionStart("test", time.time(), {}),
        control=control,
    )
    return runner.run(), recorder


# --- the Trial state machine on given log-likelihoods ---------------------------------------------


def test_posterior_of_one_contact_is_the_prior_of_the_next():
    trial = Trial(TrialSpec(1, 0.99, "hard"), TrialBelief(0.99, 20), t_start=0.0, seq_start=0, max_trial_s=60)
    lls = [np.log([0.4, 0.3, 0.2, 0.1]), np.log([0.3, 0.3, 0.3, 0.1]), np.log([0.5, 0.1, 0.2, 0.2])]
    updates = [trial.observe(contact(i, 1.0 + i), ll)[0] for i, ll in enumerate(lls)]
    np.testing.assert_allclose(updates[0].prior, np.full(K, 1 / K))
    for a, b in zip(updates, updates[1:]):
        np.testing.assert_array_equal(b.prior, a.posterior)
    # eq. 1-4 directly: posterior ~ prod of likelihoods (uniform prior)
    np.testing.assert_allclose(updates[-1].posterior, softmax(np.sum(lls, axis=0)))
    assert [u.step for u in updates] == [1, 2, 3] and trial.decision is None


def test_decision_when_the_threshold_is_crossed_and_reset_for_the_next_trial():
    belief = TrialBelief(0.9, 20)
    trial = Trial(TrialSpec(1, 0.9, "pinch"), belief, 0.0, 0, 60)
    strong = np.log([0.05, 0.05, 0.1, 0.8])
    _, d = trial.observe(contact(0, 1.0), strong)
    assert d is None  # 0.8 < 0.9: undecided, face stays
    _, d = trial.observe(contact(1, 2.0), strong)
    assert d is not None and d.touch == "pinch" and not d.forced and d.contacts_used == 2 and d.confidence > 0.9
    end = trial.end("anger", seq_end=100)
    assert end.correct and end.posteriors.shape == (2, K)
    nxt = Trial(TrialSpec(2, 0.9, "hard"), belief, 3.0, 150, 60)  # same belief object, reset to uniform
    update, _ = nxt.observe(contact(2, 4.0), np.log([0.3, 0.3, 0.2, 0.2]))
    np.testing.assert_allclose(update.prior, np.full(K, 1 / K))


def test_forced_end_at_the_contact_cap_and_at_the_time_cap():
    trial = Trial(TrialSpec(1, 0.9, "soft"), TrialBelief(0.9, 3), 0.0, 0, 60)
    flat = np.log(np.full(K, 0.25))
    decisions = [trial.observe(contact(i, 1.0 + i), flat)[1] for i in range(3)]
    assert decisions[:2] == [None, None]
    assert decisions[2].forced and decisions[2].touch is None and decisions[2].contacts_used == 3
    end = trial.end("neutral", 10)
    assert end.forced and end.decided is None and end.correct is False

    timed = Trial(TrialSpec(2, 0.9, "soft"), TrialBelief(0.9, 20), 100.0, 0, max_trial_s=5.0)
    assert timed.check_time(104.9) is None
    d = timed.check_time(105.0)
    assert d.forced and d.contacts_used == 0 and d.t == 105.0


# --- the runner, end to end on the simulated participant ------------------------------------------


def test_session_events_follow_the_live_protocol():
    protocol = Protocol(trials_per_touch=2, thresholds=(0.3, 0.99), seed=11, inter_trial_pause_s=0.5)
    stats, rec = run_session(protocol)
    assert stats.status == "completed" and rec.status == "completed"
    ev = rec.events
    assert isinstance(ev[0], SessionStart) and isinstance(ev[-1], SessionEnd)
    faces = rec.of(FaceChange)
    assert faces[0].emotion == "neutral" and faces[0].trial is None  # starts neutral
    starts, ends = rec.of(TrialStart), rec.of(TrialEnd)
    assert [s.trial for s in starts] == [e.trial for e in ends] == list(range(1, 17))
    assert [(s.instructed, s.threshold) for s in starts] == [(p.instructed, p.threshold) for p in protocol.trials()]
    # within each trial: updates chain prior <- previous posterior, first prior uniform,
    # no face change before the decision, and the face follows the decided touch
    controller = EmotionController()
    pos = {id(e): i for i, e in enumerate(ev)}
    for s, e in zip(starts, ends):
        inside = ev[pos[id(s)] : pos[id(e)] + 1]
        ups = [x for x in inside if isinstance(x, PosteriorUpdate)]
        decision = [x for x in inside if isinstance(x, Decision)]
        assert len(decision) == 1 and len(ups) == e.contacts_used >= 1
        np.testing.assert_allclose(ups[0].prior, np.full(K, 1 / K))
        for a, b in zip(ups, ups[1:]):
            np.testing.assert_array_equal(b.prior, a.posterior)
        for u in ups[:-1]:
            assert u.posterior.max() <= e.threshold  # below threshold: the trial went on
        before = inside[: inside.index(decision[0])]
        assert not any(isinstance(x, FaceChange) for x in before)
        if not e.forced:
            assert e.decided == TOUCH_CLASSES[int(np.argmax(ups[-1].posterior))]
            assert e.emotion == controller.emotion_for(e.decided)
        np.testing.assert_allclose(e.posteriors, [u.posterior for u in ups])
        assert e.correct == (e.decided == e.instructed)
    # a higher threshold needs at least as much evidence
    mean = {th: np.mean([e.contacts_used for e in ends if e.threshold == th]) for th in (0.3, 0.99)}
    assert mean[0.99] >= mean[0.3]


def test_face_unchanged_by_an_undecided_trial():
    # contact cap 1 at threshold 0.99: every trial is either decided on its single contact or forced
    protocol = Protocol(trials_per_touch=2, thresholds=(0.99,), seed=5, max_contacts=1, inter_trial_pause_s=0)
    _, rec = run_session(protocol, seed=4)
    ends = rec.of(TrialEnd)
    forced = [e for e in ends if e.forced]
    assert forced, "expected at least one forced trial at 0.99 with a one-contact cap"
    faces_by_trial = {f.trial for f in rec.of(FaceChange)}
    emotion = "neutral"
    for e in ends:
        if e.forced:
            assert e.trial not in faces_by_trial and e.emotion == emotion
        emotion = e.emotion


def test_time_cap_ends_a_trial_forced_when_nobody_touches():
    class Absent(SimulatedParticipant):
        def instruct(self, touch, trial=None):  # the participant never touches
            super().instruct(None, None)

    protocol = Protocol(trials_per_touch=1, touches=("hard",), thresholds=(0.5,), seed=1, max_trial_s=2.0)
    _, rec = run_session(protocol, source=Absent(parts=PART))
    (end,) = rec.of(TrialEnd)
    assert end.forced and end.contacts_used == 0 and end.t - end.t_start == pytest.approx(2.0, abs=0.05)


def test_bad_frames_are_recorded_and_the_session_goes_on():
    class Glitchy(SimulatedParticipant):
        def __iter__(self):
            for i, f in enumerate(super().__iter__()):
                if i == 30:
                    yield SkinFrame(f.part, f.seq, f.t, f.t_receive, f.values[:-5])  # wrong length
                elif i == 31:
                    v = f.values.copy()
                    v[3] = np.nan
                    yield SkinFrame(f.part, f.seq, f.t, f.t_receive, v)
                else:
                    yield f

    protocol = Protocol(trials_per_touch=1, thresholds=(0.5,), seed=2)
    stats, rec = run_session(protocol, source=Glitchy(parts=PART))
    bad = rec.of(BadFrame)
    assert len(bad) == 2 and stats.bad_frames == 2 and all(b.reason for b in bad)
    assert stats.status == "completed" and len(rec.of(TrialEnd)) == 4


def test_abort_discards_the_trial_in_progress_and_closes_aborted():
    control = SessionControl()

    class Rec(ListRecorder):
        def record(self, event):
            super().record(event)
            if isinstance(event, TrialEnd) and event.trial == 2:
                control.abort("test abort")

    protocol = Protocol(trials_per_touch=2, thresholds=(0.3,), seed=9)
    stats, rec = run_session(protocol, control=control, recorder=Rec())
    assert stats.status == "aborted" and rec.status == "aborted"
    assert [e.trial for e in rec.of(TrialEnd)] == [1, 2]
    assert rec.of(SessionEnd)[0].status == "aborted" and rec.of(SessionEnd)[0].trials_completed == 2
    assert any("test abort" in n.text for n in rec.of(OperatorNote))


def test_pause_stops_the_session_until_resumed():
    import threading

    control = SessionControl()
    control.set_paused(True)
    rec = ListRecorder()

    frames_while_paused: list[int] = []

    def unpause():  # no assert in the thread (it would not fail the test): it reports, the test checks
        # once the runner has seen the pause (not after a guess at how long it takes to get there on a
        # loaded machine; PATIENCE_S only bounds a runner that never starts), then 0.3 s more of it
        deadline = time.monotonic() + PATIENCE_S
        while "session paused" not in [n.text for n in rec.of(OperatorNote)] and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)
        frames_while_paused.append(len(rec.of(SkinFrame)))
        control.set_paused(False)

    worker = threading.Thread(target=unpause)
    worker.start()
    protocol = Protocol(trials_per_touch=1, thresholds=(0.5,), seed=2)
    result, _ = run_session(protocol, control=control, recorder=rec)
    worker.join()
    assert frames_while_paused == [0]  # nothing was taken from the source while paused
    notes = [n.text for n in rec.of(OperatorNote)]
    assert notes[:2] == ["session paused", "session resumed"]
    assert result.status == "completed" and result.wall_s >= 0.3
