"""The session runner: source -> sensation -> touch model -> trial belief -> emotion controller -> face,
every event handed to the recorder (``recorder.record(event)``) in the order it happens.

``SessionRunner.run()`` is the one loop of every session (a first run or a resume; deciding or
collecting, ``sessions.session.trial_policy``; planned, labelled windows or free,
``sessions.session.free_plan``) and returns its ``sessions.session.run_stats.RunStats``. Within one
frame it perceives and acts first (a changed face goes to the robot at once through
``sessions.session.face_relay.FaceRelay``), then records the frame and its events in causal order.
The protocol it runs (trials, caps, pauses, aborts, free sessions): docs/SESSIONS.md, "The live
protocol".
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np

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
from sessions.session.free_plan import FreeLimits, FreePlan
from sessions.session.trial_windows import TrialWindows
from sessions.session.run_stats import RunStats
from sessions.session.trial import Trial, TouchScorer, face_for
from sessions.session.trial_policy import trial_policy

#: A live stream silent for this long pauses the session for the operator (``--stream-timeout``), s.
DEFAULT_STREAM_TIMEOUT_S = 30.0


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
        labelled: optional ``sessions.sources.base.TrialWindow`` list, one per entry of ``trials``: the
            trials then follow the recording's labelled windows instead of the protocol's timing.
        until_window_ends: with ``labelled`` (a deciding policy): each window gives as many trials as
            decisions it holds (``sessions.sources.base.UNTIL_WINDOW_ENDS``,
            ``sessions.session.trial_windows``); ``trials`` then give the windows.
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
        #: the trials follow a labelled recording's windows (each repeated until it ends, trials numbered
        #: on, or one trial a window); None: the protocol's timing
        self.labelled = (
            TrialWindows(
                labelled, self.trials, repeat=bool(until_window_ends) and self.policy.decides, first_number=n_done + 1
            )
            if labelled
            else None
        )

    # -- helpers ------------------------------------------------------------------------------
    def belief_for(self, threshold: float):
        """The trial belief of a threshold (one a threshold, reset by each trial)."""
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
        lw = self.labelled
        try:
            it = iter(self.source)
            while pending or trial is not None or (lw is not None and lw.again is not None):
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
                        and lw is not None
                        and st.t_last is not None
                        and st.t_last >= lw.window(trial.spec.trial).t_end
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
                    over = self.free.end_reason(_float_or(frame.t, -math.inf), t_end, st.contacts, self.protocol)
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
                if lw is not None:
                    if trial is None and lw.again is not None:
                        spec = lw.next_in_window(t, (self.sensation.open_since(p) for p in self.source.parts))
                        if spec is not None:
                            trial, started = self._start_trial(spec, t, seq)
                    if trial is None and pending and lw.due(pending[0], t):
                        trial, started = self._start_trial(lw.first(pending.pop(0)), t, seq)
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
                        or (lw is not None and contact.t_end > lw.window(trial.spec.trial).t_end)
                    ):
                        observed.append((contact, None))  # finished in the pause, or begun before the trial
                        continue
                    update, decision = trial.observe(contact, self._score.one(contact) if self.policy.decides else None)
                    observed.append((contact, update))
                    at_contact = decision is not None
                if trial is not None and decision is None:
                    decision = trial.check_time(t)
                    if decision is None and lw is not None and t > lw.window(trial.spec.trial).t_end:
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
                    if lw is not None:  # repeated windows: ended at a contact, the window goes on
                        lw.trial_ended(trial.spec.trial, t, at_contact)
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
