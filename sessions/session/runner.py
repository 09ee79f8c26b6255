"""The session runner: source -> sensation -> touch model -> trial belief -> emotion controller -> face.

Every event of every stage is handed to the recorder (``recorder.record(event)``) in the order it
happens. The live protocol is the paper's (III-B):

- the robot starts neutral (``EmotionController.start``) with flat knowledge (uniform prior);
- within a trial the posterior after one contact is the prior of the next (``TrialBelief``);
- while the max posterior stays at or below the threshold the face is unchanged;
- above it a decision (MAP) selects the emotion, the trial ends, and the next trial starts from a
  uniform prior after the protocol's inter-trial pause;
- a trial that reaches the contact cap (``Protocol.max_contacts``) or the time cap
  (``Protocol.max_trial_s`` of source time) ends forced/undecided and is recorded as such.

Within one frame, perception and action are computed first (sensation, likelihood, belief,
decision, emotion) and a changed face is handed at once to the robot's face sink
(``sessions.session.face_relay.FaceRelay``, non-blocking); then the frame and its events are recorded in
causal order (frame, trial start, contact, posterior update, decision, face change, trial end), so
the robot's face never waits for the recorder. One trial's state is a ``sessions.session.trial.Trial``.

Contacts are counted for a trial only when they start and end inside it; contacts during the
inter-trial pause (the participant finishing a touch) are recorded but not observed. A frame that
sensation rejects becomes a ``BadFrame`` event and the session goes on.

What a trial does with its contacts is its *policy* (``trial_policy(protocol)``): ``DecidePolicy``
(the above) or ``CollectPolicy`` for the data-collection protocol (``touch-emotion collect``): the
same loop, source, recording, pause / abort / resume, but contacts are only recorded with the
instructed label (no likelihood, posterior, decision or face change) and a trial's window ends at
the operator's "done", a quiet period or the time cap (``sessions.session.trial.CollectTrial``), recorded
as an operator note.

A free session (``Protocol.name == "free"``, ``run --free``) has no plan: ``FreePlan`` gives one
uninstructed trial (a decision window) after another, each starting at the first frame after the
previous one ended (its belief from the uniform prior, or from the last posterior with
``keep_posterior``), until ``FreeLimits`` says the session is over (duration of source time, contact
cap) or the operator ends it (``SessionControl.request_end``): then the window in progress ends
undecided (recorded when it saw a contact) and the session completes. The operator's live labels
(``SessionControl.label``, any session) are recorded as ``OperatorLabel`` events at the current frame's time.

Pause / resume / abort come through a ``SessionControl`` (keyboard, SIGINT, SIGTERM): an abort
ends the session at once, discards the trial in progress (it is replayed by ``resume``), and
closes the recorder with status ``aborted`` so the folder stays valid and resumable.
"""

from __future__ import annotations

import math
import sys
import time
from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from perception.constants import TOUCH_CLASSES
from perception.errors import BadInputError
from perception.events import (
    BadFrame,
    Contact,
    Decision,
    FaceChange,
    OperatorLabel,
    OperatorNote,
    PosteriorUpdate,
    SessionEnd,
    SessionStart,
    SkinFrame,
    StreamGap,
    TrialEnd,
    TrialStart,
)
from sessions.session.control import SessionControl
from sessions.session.face_relay import FaceRelay
from sessions.session.protocol import Protocol, TrialSpec
from sessions.sources.base import SourceIdle
from sessions.session.trial import CollectTrial, Trial, TouchScorer, face_for

_K = len(TOUCH_CLASSES)
#: A live stream silent for this long pauses the session for the operator (``--stream-timeout``), s.
DEFAULT_STREAM_TIMEOUT_S = 30.0


class DecidePolicy:
    """The paper's trials: each contact updates the belief, the robot decides and shows the emotion."""

    decides = True

    def new_trial(self, runner: "SessionRunner", spec: TrialSpec, t: float, seq: int) -> Trial:
        cap = math.inf if runner.labelled is not None else runner.protocol.max_trial_s  # the window is the cap
        return Trial(spec, runner._belief(spec.threshold), t, seq, cap)


class CollectPolicy:
    """Data-collection trials (``Protocol.collect``): contacts recorded with the instructed label,
    no likelihood, no decision, the face stays neutral; a trial ends at the operator's "done", a
    quiet period or the time cap (``sessions.session.trial.CollectTrial``), or with its label's window when a
    labelled recording is collected; noted in the recording."""

    decides = False

    def new_trial(self, runner: "SessionRunner", spec: TrialSpec, t: float, seq: int) -> CollectTrial:
        sens = runner.sensation
        runner.control.take_done()  # a "done" pressed between trials does not end the next one
        # a labelled recording: the label's window alone ends the trial (no cap, no quiet period)
        labelled = runner.labelled is not None
        return CollectTrial(
            spec,
            t,
            seq,
            math.inf if labelled else runner.protocol.max_trial_s,
            0.0 if labelled else runner.protocol.quiet_s,
            busy=lambda: any(sens.in_contact(p) for p in runner.source.parts),
            done=runner.control.take_done,
        )


def trial_policy(protocol: Protocol):
    """The trial policy a protocol asks for (``Protocol.decides``)."""
    return DecidePolicy() if protocol.decides else CollectPolicy()


@dataclass(frozen=True)
class FreeLimits:
    """What ends one segment of a free session (a resumed segment gets what the earlier ones left).

    Attributes:
        first_trial: number of the first decision window of this segment (1 for a new session).
        remaining_s: source time this segment may still run, s, from its first frame (None: no limit).
        contacts_left: contacts this segment may still find (None: no cap).
        keep_posterior: a window's last posterior is the prior of the next (``Protocol.keep_posterior``).
    """

    first_trial: int = 1
    remaining_s: float | None = None
    contacts_left: int | None = None
    keep_posterior: bool = False

    @classmethod
    def of(cls, protocol: Protocol, first_trial: int = 1, elapsed_s: float = 0.0, contacts: int = 0) -> FreeLimits:
        """The limits of a free protocol after ``elapsed_s`` seconds and ``contacts`` contacts recorded."""
        dur, cap = protocol.duration_s, protocol.session_contacts
        return cls(
            first_trial=int(first_trial),
            remaining_s=None if dur is None else max(0.0, float(dur) - float(elapsed_s)),
            contacts_left=None if cap is None else max(0, int(cap) - int(contacts)),
            keep_posterior=bool(protocol.keep_posterior),
        )


class FreePlan:
    """The endless plan of a free session: uninstructed trials (decision windows) numbered on."""

    def __init__(self, threshold: float, first_trial: int = 1):
        self.threshold, self.next = float(threshold), int(first_trial)

    def __bool__(self) -> bool:
        return True  # never exhausted: the limits or the operator end a free session

    def pop(self, _index: int = 0) -> TrialSpec:
        spec = TrialSpec(trial=self.next, threshold=self.threshold, instructed=None)
        self.next += 1
        return spec


class NullUI:
    """The runner's view hooks; ``sessions.session.terminal.TerminalUI`` draws them, this one does nothing."""

    def session_started(self, n_total: int, n_done: int, protocol: Protocol) -> None: ...
    def trial_started(self, spec: TrialSpec, index: int) -> None: ...
    def posterior(self, update: PosteriorUpdate) -> None: ...
    def face(self, emotion: str) -> None: ...
    def trial_ended(self, end: TrialEnd) -> None: ...
    def paused(self, paused: bool) -> None: ...
    def tick(self, t: float) -> None: ...
    def close(self) -> None: ...
    def note(self, text: str) -> None: ...
    def label(self, label: OperatorLabel) -> None: ...


def _int_or(value, default: int) -> int:
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return default


def _float_or(value, default: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


@dataclass
class RunStats:
    """What one run of the runner measured (wall-clock figures, not part of the recording)."""

    frames: int = 0
    bad_frames: int = 0
    gaps: int = 0
    contacts: int = 0
    wall_s: float = 0.0
    t_first: float | None = None
    t_last: float | None = None
    last_seq: int = -1
    #: seconds from taking the frame that ended a deciding contact to the face event being recorded
    face_latency_s: list[float] = field(default_factory=list)
    #: seconds from taking that frame to the FaceChange being computed and handed to the robot's face
    #: sink (before any event of the frame is recorded)
    face_ready_latency_s: list[float] = field(default_factory=list)
    #: seconds from taking that frame to the Decision being recorded (also for unchanged faces)
    decision_latency_s: list[float] = field(default_factory=list)
    #: per frame tick (one sequence number), wall time when its first frame was taken minus its
    #: receive/emit time (realtime lag); 8 bytes a tick, about 1.4 MB per hour at 50 Hz
    lag_s: array = field(default_factory=lambda: array("d"))
    trials_completed: int = 0
    #: times a silent live stream paused the session (``--stream-timeout``)
    stream_timeouts: int = 0
    status: str = "running"
    #: why a free session completed (duration, contact cap, operator)
    end_reason: str | None = None
    abort_reason: str | None = None
    abort_signal: int | None = None

    def tick_lag(self, t_receive) -> None:
        try:
            lag = time.time() - float(t_receive)
        except (TypeError, ValueError):
            return
        if np.isfinite(lag):
            self.lag_s.append(lag)

    @property
    def source_s(self) -> float:
        if self.t_first is None or self.t_last is None:
            return 0.0
        return self.t_last - self.t_first

    def lag_summary(self) -> dict[str, float]:
        if not self.lag_s:
            return {}
        lag = np.frombuffer(self.lag_s, dtype=np.float64) if len(self.lag_s) else np.zeros(0)
        # backlog: lag still growing at the end means frames pile up faster than they are processed
        tail = lag[-max(1, len(lag) // 10) :]
        return {
            "p50_ms": float(np.percentile(lag, 50) * 1e3),
            "p99_ms": float(np.percentile(lag, 99) * 1e3),
            "max_ms": float(lag.max() * 1e3),
            "last_10pct_mean_ms": float(tail.mean() * 1e3),
        }


class SessionRunner:
    """Drives one segment of a session (a first run or a resume) to its end.

    Args:
        source: a ``SkinSource``; if it has ``instruct(touch, trial)`` (the simulated participant),
            it is told the instructed touch at each trial start and ``None`` at each trial end.
        trials: the trials still to run, in order (all of ``protocol.trials()`` for a new session).
        protocol: the session's protocol (pause and caps).
        recorder: anything with ``record(event)`` and ``close(status)`` (a ``SessionRecorder``).
        model: a fitted ``TouchModel`` (``log_likelihood``, ``features``, ``classes``).
        controller: an ``EmotionController``.
        belief: a ``TrialBelief`` factory ``(threshold, max_contacts) -> TrialBelief``.
        sensation: a ``Sensation`` over ``source.parts``.
        session_start: the ``SessionStart`` event to record first.
        control: pause/abort requests; ui: progress hooks (``NullUI`` by default).
        n_total, n_done: trial counts of the whole session, for the progress display.
        adaptation: optional after-trial hook (``sessions.session.adaptation.SessionAdaptation``): its
            ``model`` decides (pass it as ``model`` too), ``version`` is recorded with each trial and
            ``after_trial(end)`` learns the ended trial, returning a ``ModelUpdate`` to record (or None).
        labelled: optional ``sessions.sources.base.LabelledTrial`` list, one per entry of ``trials``: the
            trials then follow the recording's labelled windows instead of the protocol's timing.
        until_window_ends: with ``labelled`` (a deciding policy): each window gives as many trials as
            decisions it holds (``sessions.sources.base.UNTIL_WINDOW_ENDS``): after a trial ends at a
            contact (decided, or forced at the contact cap) the next trial of the window begins at
            the frame where the next contact begins (a contact begun before that ending does not
            count), and the window's last trial ends with the window; trials are numbered 1.. in
            time order (``trials`` then give the windows, numbered as ``labelled``).
        policy: what a trial does with its contacts (default ``trial_policy(protocol)``: decide, or
            collect labelled touches).
        free: the ``FreeLimits`` of a free session's segment (``trials`` is then ignored: a
            ``FreePlan`` gives the decision windows).
    """

    def __init__(
        self,
        source,
        trials: list[TrialSpec],
        protocol: Protocol,
        recorder,
        *,
        model,
        controller,
        belief,
        sensation,
        session_start: SessionStart,
        control: SessionControl | None = None,
        ui=None,
        n_total: int | None = None,
        n_done: int = 0,
        face_relay: FaceRelay | None = None,
        adaptation=None,
        labelled=None,
        policy=None,
        stream_timeout_s: float | None = DEFAULT_STREAM_TIMEOUT_S,
        ends_with_source: bool = False,
        free: FreeLimits | None = None,
        until_window_ends: bool = False,
    ):
        self.source = source
        self.free = free
        self._last_posterior: np.ndarray | None = None  # carried across windows with keep_posterior
        #: a replayed recording: its end is the session's natural end (completed), not an interruption
        self.ends_with_source = ends_with_source
        self.stream_timeout_s = stream_timeout_s if stream_timeout_s and stream_timeout_s > 0 else None
        self._silent_since = time.monotonic()  # last frame, or the operator's choice to keep waiting
        self.trials = list(trials)
        self.labelled = {lt.trial: lt for lt in labelled} if labelled else None
        if self.labelled is not None and set(self.labelled) != {t.trial for t in self.trials}:
            raise ValueError("labelled trials must match the planned trials one to one")
        self.protocol = protocol
        self.recorder = recorder
        self.model = model
        self.controller = controller
        self.make_belief = belief
        self.sensation = sensation
        self.session_start = session_start
        self.control = control or SessionControl()
        self.ui = ui or NullUI()
        self.n_total = n_total if n_total is not None else len(self.trials)
        self.n_done = n_done
        self.stats = RunStats()
        self.face_relay = face_relay
        self.adaptation = adaptation
        self._score = TouchScorer(model)
        self.policy = policy or trial_policy(protocol)
        self._beliefs: dict[float, Any] = {}
        #: each window repeated until it ends (trials numbered on), else one trial per window
        self.repeat = bool(until_window_ends) and self.labelled is not None and self.policy.decides
        self._window_of: dict[int, Any] = {}  # trial number -> its labelled window
        self._again: tuple[Any, float] | None = None  # (window, end of its last trial): the next trial's
        self._number = n_done + 1  # the next trial's number (repeat)

    # -- helpers ------------------------------------------------------------------------------
    def _belief(self, threshold: float):
        if threshold not in self._beliefs:
            self._beliefs[threshold] = self.make_belief(threshold, self.protocol.max_contacts)
        return self._beliefs[threshold]

    def _instruct(self, touch: str | None, trial: int | None) -> None:
        instruct = getattr(self.source, "instruct", None)
        if instruct is not None:
            instruct(touch, trial)

    def _now(self) -> float:
        return float(self.source.clock())

    # -- main loop ------------------------------------------------------------------------------
    def run(self) -> RunStats:
        rec, st = self.recorder, self.stats
        wall0 = time.perf_counter()
        rec.record(self.session_start)
        self.ui.session_started(self.n_total, self.n_done, self.protocol)
        pending = FreePlan(self.protocol.thresholds[0], self.free.first_trial) if self.free else list(self.trials)
        t_end: float | None = None  # a free session's end, s of source time (set at the first frame)
        trial: Trial | None = None
        next_start_t: float | None = None  # None: start the next trial at the next frame
        status = "completed"
        t, seq = self._now(), -1
        face = self.controller.start(t)
        self._show(face)
        rec.record(face)
        self.ui.face(face.emotion)
        was_paused = False
        try:
            it = iter(self.source)
            while pending or trial is not None or self._again is not None:
                if self.control.aborted:
                    status = "aborted"
                    break
                if self.free is not None and self.control.end_requested:
                    status, st.end_reason = "completed", "ended by the operator"
                    break
                if self.control.paused:
                    if not was_paused:
                        was_paused = True
                        rec.record(OperatorNote(t=t, text="session paused", author="system"))
                        self.ui.paused(True)
                    time.sleep(0.05)
                    continue
                if was_paused:
                    was_paused = False
                    self._silent_since = time.monotonic()  # the operator chose to keep waiting
                    rec.record(OperatorNote(t=t, text="session resumed", author="system"))
                    self.ui.paused(False)
                item = next(it, None)
                if item is None:
                    if (
                        trial is not None
                        and self.labelled is not None
                        and st.t_last is not None
                        and st.t_last >= self._window_of[trial.spec.trial].t_end
                    ):
                        # the recording ends with the last labelled window: that trial is over, as it
                        # would be at the next frame (undecided unless it decided already)
                        t_take = time.perf_counter()
                        decision = trial.force_end(st.t_last)
                        self._end_trial(trial, decision, self._act(decision, t_take), seq, t_take)
                        trial = None
                    status = "source_ended"
                    break
                if isinstance(item, SourceIdle):  # a live stream is silent: back here to check abort / timeout
                    self._on_silence(t)
                    continue
                self._silent_since = time.monotonic()
                t_take = time.perf_counter()
                if isinstance(item, StreamGap):
                    st.gaps += 1
                    rec.record(item)
                    continue
                frame: SkinFrame = item
                if self.free is not None:
                    if t_end is None and self.free.remaining_s is not None:
                        t_end = _float_or(frame.t, 0.0) + self.free.remaining_s
                    over = self._free_over(_float_or(frame.t, -math.inf), t_end)
                    if over is not None:  # this frame is past the session: not recorded
                        status, st.end_reason = "completed", over
                        break
                st.frames += 1
                try:
                    contacts = self.sensation.update(frame)
                except BadInputError as exc:
                    # rejected (wrong length, NaN, time going backwards, ...): recorded as received with
                    # the reason, and it moves no clock
                    st.bad_frames += 1
                    rec.record(frame)
                    rec.record(
                        BadFrame(
                            part=str(frame.part),
                            seq=_int_or(frame.seq, -1),
                            t=_float_or(frame.t, float("nan")),
                            reason=str(exc),
                        )
                    )
                    continue
                t, seq = float(frame.t), _int_or(frame.seq, seq)
                if seq != st.last_seq:
                    st.tick_lag(frame.t_receive)
                st.last_seq = seq
                if st.t_first is None:
                    st.t_first = t
                st.t_last = t
                started = None
                if self.labelled is not None:
                    if trial is None and self._again is not None:
                        trial, started = self._start_again(t, seq)
                    if trial is None and pending and t >= self.labelled[pending[0].trial].t_start:
                        self._again = None
                        trial, started = self._start_labelled(pending.pop(0), t, seq)
                elif trial is None and pending and (next_start_t is None or t >= next_start_t):
                    trial, started = self._start_trial(pending.pop(0), t, seq)
                # perceive and act first (pure computation, well under a millisecond), so the robot's
                # face is commanded before the recorder spends its time; then record in causal order
                observed: list[tuple[Contact, PosteriorUpdate | None]] = []
                decision = None
                at_contact = False  # the trial ended at a contact (decided or the contact cap)
                for contact in contacts:
                    st.contacts += 1
                    if (
                        trial is None
                        or not trial.accepts(contact)
                        or (self.labelled is not None and contact.t_end > self._window_of[trial.spec.trial].t_end)
                    ):
                        observed.append((contact, None))  # finished in the pause, or begun before the trial
                        continue
                    update, decision = trial.observe(contact, self._score.one(contact) if self.policy.decides else None)
                    observed.append((contact, update))
                    at_contact = decision is not None
                if trial is not None and decision is None:
                    decision = trial.check_time(t)
                    if decision is None and self.labelled is not None and t > self._window_of[trial.spec.trial].t_end:
                        decision = trial.force_end(t)  # the labelled window is over: undecided
                face = self._act(decision, t_take) if decision is not None else None
                rec.record(frame)
                for label, key in self.control.take_labels():
                    mark = OperatorLabel(t=t, label=label, key=key)
                    rec.record(mark)
                    self.ui.label(mark)
                if started is not None:
                    self._face_notes(t)
                    rec.record(started)
                for contact, update in observed:
                    rec.record(contact)
                    if update is not None:
                        rec.record(update)
                        self.ui.posterior(update)
                if decision is not None:
                    self._end_trial(trial, decision, face, seq, t_take)
                    if self.repeat and at_contact:  # the window goes on: its next trial at its next contact
                        self._again = (self._window_of[trial.spec.trial], t)
                    trial = None
                    next_start_t = t + self.protocol.inter_trial_pause_s
                self.ui.tick(t)
        except BaseException as exc:
            status = "aborted"
            self.control.abort(f"aborted by an error: {type(exc).__name__}: {exc}")
            raise
        finally:
            st.wall_s = time.perf_counter() - wall0
            self._finish(status, trial, bool(pending), t, seq)
        return st

    def _free_over(self, t: float, t_end: float | None) -> str | None:
        """Why a free session is over at a frame of source time ``t`` (None: it goes on)."""
        lim = self.free
        if t_end is not None and t >= t_end:
            return f"duration {self.protocol.duration_s:g} s reached"
        if lim.contacts_left is not None and self.stats.contacts >= lim.contacts_left:
            return f"contact cap {self.protocol.session_contacts} reached"
        return None

    def _on_silence(self, t: float) -> None:
        """No frame for ``stream_timeout_s``: pause the session with a message and a note in the
        recording; the operator keeps waiting (p) or aborts (q, Ctrl-C, SIGTERM)."""
        if self.stream_timeout_s is None:
            return
        silent = time.monotonic() - self._silent_since
        if silent < self.stream_timeout_s or self.control.paused:
            return
        text = (
            f"no frames from the source for {silent:.0f} s (--stream-timeout {self.stream_timeout_s:g} s): "
            "session paused; press p to keep waiting, q to abort (or Ctrl-C / SIGTERM)"
        )
        self.stats.stream_timeouts += 1
        self.recorder.record(OperatorNote(t=t, text=text, author="system"))
        print(f"touch-emotion: {text}", file=sys.stderr, flush=True)
        self.control.set_paused(True)

    def _show(self, face: FaceChange) -> None:
        if self.face_relay is not None:
            self.face_relay.show(face)

    def _face_notes(self, t: float) -> None:
        if self.face_relay is not None:
            for text in self.face_relay.problems():
                self.recorder.record(OperatorNote(t=t, text=text, author="face"))

    def _start_labelled(self, spec: TrialSpec, t: float, seq: int) -> tuple[Trial, TrialStart]:
        """The first trial of a labelled window (numbered on when windows repeat)."""
        window = self.labelled[spec.trial]
        if self.repeat:
            spec = TrialSpec(trial=self._number, threshold=spec.threshold, instructed=spec.instructed)
            self._number += 1
        self._window_of[spec.trial] = window
        return self._start_trial(spec, t, seq)

    def _start_again(self, t: float, seq: int) -> tuple[Trial | None, TrialStart | None]:
        """The next trial of a window that goes on (``until_window_ends``): started at this frame if a
        contact began in it after the window's last trial ended; none once the window is over."""
        window, t_after = self._again
        if t > window.t_end:
            self._again = None
            return None, None
        began = (self.sensation.open_since(p) for p in self.source.parts)
        if not any(b is not None and t_after < b <= t for b in began):
            return None, None
        self._again = None
        spec = TrialSpec(trial=self._number, threshold=window.threshold, instructed=window.instructed)
        self._number += 1
        self._window_of[spec.trial] = window
        return self._start_trial(spec, t, seq)

    def _start_trial(self, spec: TrialSpec, t: float, seq: int) -> tuple[Trial, TrialStart]:
        """A new trial (uniform prior) and its start event (recorded by the caller after the frame)."""
        trial = self.policy.new_trial(self, spec, t, seq)
        if self.free is not None and self.free.keep_posterior and self._last_posterior is not None:
            trial.carry(self._last_posterior)
        self._instruct(spec.instructed, spec.trial)
        self.ui.trial_started(spec, self.n_done + self.stats.trials_completed + 1)
        return trial, TrialStart(trial=spec.trial, instructed=spec.instructed, threshold=spec.threshold, t=t, seq=seq)

    def _act(self, decision: Decision, t_take: float) -> FaceChange | None:
        """The action layer: the decision selects the emotion; a changed face goes to the robot at once."""
        if not self.policy.decides:
            return None  # collecting: the face stays neutral
        face = face_for(self.controller, decision)
        if face is not None:
            self._show(face)
            self.stats.face_ready_latency_s.append(time.perf_counter() - t_take)
        return face

    def _end_trial(self, trial: Trial, decision: Decision, face: FaceChange | None, seq: int, t_take: float) -> None:
        rec = self.recorder
        if self.policy.decides:
            rec.record(decision)
            self.stats.decision_latency_s.append(time.perf_counter() - t_take)
        else:  # a collection trial: why its window ended
            rec.record(
                OperatorNote(t=decision.t, text=f"trial {trial.spec.trial} ended: {trial.end_reason}", author="system")
            )
        if face is not None:
            rec.record(face)
            self.stats.face_latency_s.append(time.perf_counter() - t_take)
            self.ui.face(face.emotion)
        adapt = self.adaptation
        end = trial.end(self.controller.emotion, seq, model_version=adapt.version if adapt is not None else None)
        rec.record(end)
        self._last_posterior = np.asarray(decision.posterior, dtype=np.float64)
        if adapt is not None:  # after the face and the journal line: learning never delays the robot
            update = adapt.after_trial(end)
            if update is not None:
                rec.record(update)
        self.stats.trials_completed += 1
        self._instruct(None, None)
        self.ui.trial_ended(end)

    def _end_free(self, trial: Trial | None, t: float, seq: int) -> None:
        """A free session's end: the window in progress ends undecided (recorded when it saw a
        contact; an empty one is dropped), and a note says why the session ended."""
        st = self.stats
        text = f"free session ended: {st.end_reason or 'the source ended'}"
        if trial is not None and trial.steps:
            t_take = time.perf_counter()
            decision = trial.force_end(t)
            self._end_trial(trial, decision, self._act(decision, t_take), seq, t_take)
            text += f"; the window in progress (trial {trial.spec.trial}, {trial.steps} contacts) ended undecided"
        self.recorder.record(OperatorNote(t=t, text=text, author="system"))

    def _finish(self, status: str, trial: Trial | None, unfinished: bool, t: float, seq: int) -> None:
        st, rec = self.stats, self.recorder
        if getattr(rec, "failure", None) is not None:
            # the recorder stopped at a write failure (disk full) and marked the session interrupted;
            # nothing more can be written: close the face relay and the view, keep its message
            st.status, st.abort_reason = "interrupted", str(rec.failure)
            try:
                if self.face_relay is not None:
                    self.face_relay.close()
            finally:
                self.ui.close()
            return
        try:
            if self.face_relay is not None:
                self.face_relay.close()
                self._face_notes(t)
            if status == "aborted":
                st.abort_reason, st.abort_signal = self.control.abort_reason, self.control.abort_signal
                text = st.abort_reason or "aborted"
                if trial is not None:
                    text += f"; trial {trial.spec.trial} in progress discarded (resume replays it)"
                rec.record(OperatorNote(t=t, text=text, author="system"))
            elif status == "source_ended":
                if (trial is not None or unfinished) and self.ends_with_source:
                    text = f"the recording ended after {st.trials_completed} trials of this run"
                    if trial is not None:
                        text += f"; trial {trial.spec.trial} in progress had no decision"
                    rec.record(OperatorNote(t=t, text=text, author="system"))
                    status = "completed"
                elif trial is not None or unfinished:
                    st.abort_reason = (
                        f"the source ended after {st.trials_completed} of {len(self.trials)} trials of this run"
                    )
                    rec.record(OperatorNote(t=t, text=st.abort_reason, author="system"))
                    status = "aborted"  # unfinished plan: leave it resumable
                else:
                    status = "completed"
            elif status != "completed":
                status = "aborted"
            if status == "completed" and self.free is not None:
                self._end_free(trial, t, seq)
            if status != "aborted":
                for contact in self.sensation.flush():
                    st.contacts += 1
                    rec.record(contact)
            rec.record(
                SessionEnd(t=t, t_wall=time.time(), status=status, trials_completed=self.n_done + st.trials_completed)
            )
        finally:
            st.status = status
            try:
                self.ui.close()  # the progress display first: the compaction notice prints below it
            finally:
                rec.close(status, notify=self.ui.note, cancelled=lambda: self.control.aborted)
