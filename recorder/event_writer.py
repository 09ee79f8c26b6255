"""Each session event to both recordings: its MCAP topic (with plots and a log line where it has
them) and its Rerun entities, on the session's clock. What an event means for the session beyond
its records (a trial end's commit point, the session's metadata and status) is ``session_recorder``'s."""

from __future__ import annotations

from typing import Any, Callable

from perception.decision import is_correct
from perception.events import (
    BadFrame,
    Contact,
    Decision,
    FaceChange,
    ModelUpdate,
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

from .plot_messages import plot_decision, plot_posterior, plot_trial_end, plot_trial_start
from .topics import TOPIC_PLOT_DECISION, TOPIC_PLOT_POSTERIOR, TOPIC_PLOT_TRIAL
from . import texts
from .frame_writer import FrameWriter
from .mcap_sink import McapSink
from .rerun_sink import RerunSink
from .session_clock import SessionClock


class EventWriter:
    """Writes one segment's events (every type in ``HANDLERS``) to its MCAP and Rerun sinks.

    Args:
        mcap, rerun: the segment's sinks.
        clock: the session's clock; trial starts set its trial.
        frames: the writer of the segment's skin frames.
        session_id, segment: the session recorded and the segment's index (session start texts).
    """

    def __init__(
        self,
        mcap: McapSink,
        rerun: RerunSink,
        clock: SessionClock,
        frames: FrameWriter,
        session_id: str,
        segment: int,
    ):
        self.mcap, self.rerun, self.clock, self.frames = mcap, rerun, clock, frames
        self.session_id, self.segment = session_id, segment
        self._instructed: str | None = None
        self._threshold: float | None = None
        self._face_png: bytes | None = None  # the face shown now (repeated on the MCAP at each trial end)

    def write(self, event: Any) -> None:
        """Write one event; its type must be in ``HANDLERS``."""
        HANDLERS[type(event)](self, event)

    def _on_frame(self, f: SkinFrame) -> None:
        self.frames.write(f)

    def _on_contact(self, c: Contact) -> None:
        t = self.clock.source_time(c.t_end)
        self.mcap.event(c, t)
        self.rerun.contact(c, self.clock.times(t, contact=c.index), self._instructed)

    def _on_posterior(self, u: PosteriorUpdate) -> None:
        t = self.clock.source_time(u.t)
        self.mcap.event(u, t)
        self.mcap.plot(TOPIC_PLOT_POSTERIOR, plot_posterior(u, self._threshold), t)
        self.rerun.posterior(u, self.clock.times(t, contact=u.contact_index))

    def _on_decision(self, d: Decision) -> None:
        t = self.clock.source_time(d.t)
        instructed = self._instructed if d.trial == self.clock.trial else None
        correct = is_correct(instructed, d.touch, d.forced)
        self.mcap.event(d, t, extra={"instructed": instructed, "correct": correct})
        self.mcap.plot(TOPIC_PLOT_DECISION, plot_decision(d, instructed, correct), t)
        text, level = texts.decision(d, instructed, correct)
        self.mcap.log(text, level, "decision", t)
        self.rerun.decision(d, self.clock.times(t), instructed, correct, text, level)

    def _on_face(self, f: FaceChange) -> None:
        t = self.clock.source_time(f.t)
        seq = self.mcap.event(f, t)
        self.mcap.face_image(f.png, t, seq)
        self._face_png = bytes(f.png)
        self.rerun.face(f, self.clock.times(t))

    def _on_trial_start(self, e: TrialStart) -> None:
        t = self.clock.source_time(e.t)
        self.clock.trial, self._instructed, self._threshold = int(e.trial), e.instructed, float(e.threshold)
        self.mcap.event(e, t)
        self.mcap.plot(TOPIC_PLOT_TRIAL, plot_trial_start(e), t)
        text, level = texts.trial_start(e)
        self.mcap.log(text, level, "protocol", t)
        self.rerun.trial_start(e, self.clock.times(t), text, level)

    def _on_trial_end(self, e: TrialEnd) -> None:
        t = self.clock.source_time(e.t)
        self.mcap.event(e, t)
        self.mcap.plot(TOPIC_PLOT_TRIAL, plot_trial_end(e), t)
        if self._face_png is not None:  # the face shown as the trial ended: one per trial, lined up with it
            self.mcap.face_image(self._face_png, t, 0, at_trial_end=True)
        text, level = texts.trial_end(e)
        self.mcap.log(text, level, "protocol", t)
        self.rerun.trial_end(e, self.clock.times(t), text, level)

    def _on_model_update(self, e: ModelUpdate) -> None:
        t = self.clock.source_time(e.t)
        self.mcap.event(e, t)
        text, level = texts.model_update(e)
        self.mcap.log(text, level, "adaptation", t)
        self.rerun.model_update(e, self.clock.times(t), text, level)

    def _annotated(self, e: Any, t: float, text: str, level: str, author: str) -> None:
        """An event whose Rerun side is its log line only: the MCAP message, the ``/log`` line by
        ``author`` and the ``/annotations`` text, at source time ``t``."""
        self.mcap.event(e, t)
        self.mcap.log(text, level, author, t)
        self.rerun.annotation(text, level, self.clock.times(t))

    def _on_session_start(self, e: SessionStart) -> None:
        text, level = texts.session_start(self.session_id, bool(e.resumed or self.segment))
        self._annotated(e, self.clock.source_time(self.clock.last_t), text, level, "protocol")

    def _on_session_end(self, e: SessionEnd) -> None:
        self._annotated(e, self.clock.source_time(e.t), *texts.session_end(e), "protocol")

    def _on_note(self, e: OperatorNote) -> None:
        t = self.clock.source_time(e.t)
        self.mcap.event(e, t)
        self.mcap.log(e.text, "info", e.author, t)  # Foxglove's Log has its own author field
        self.rerun.annotation(*texts.note(e), self.clock.times(t))

    def _on_label(self, e: OperatorLabel) -> None:
        t = self.clock.source_time(e.t)
        self.mcap.event(e, t)
        text, level = texts.label(e)
        self.mcap.log(text, level, e.author, t)
        self.rerun.label(e, self.clock.times(t), text, level)

    def _on_gap(self, e: StreamGap) -> None:
        self._annotated(e, self.clock.source_time(e.t), *texts.stream_gap(e), "stream")

    def _on_bad_frame(self, e: BadFrame) -> None:
        self._annotated(e, self.clock.source_time(e.t), *texts.rejected_frame(e), "sensation")


#: The event types a session records, each with its writer.
HANDLERS: dict[type, Callable[[EventWriter, Any], None]] = {
    SkinFrame: EventWriter._on_frame,
    Contact: EventWriter._on_contact,
    PosteriorUpdate: EventWriter._on_posterior,
    Decision: EventWriter._on_decision,
    FaceChange: EventWriter._on_face,
    TrialStart: EventWriter._on_trial_start,
    TrialEnd: EventWriter._on_trial_end,
    SessionStart: EventWriter._on_session_start,
    SessionEnd: EventWriter._on_session_end,
    OperatorNote: EventWriter._on_note,
    OperatorLabel: EventWriter._on_label,
    StreamGap: EventWriter._on_gap,
    BadFrame: EventWriter._on_bad_frame,
    ModelUpdate: EventWriter._on_model_update,
}
