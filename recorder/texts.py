"""The human-readable log lines of a session: one wording, used by the MCAP ``/log`` topic and the
Rerun text logs alike (the recorder builds each line once and hands it to both sinks).

Each function returns ``(text, level)`` with level one of ``debug | info | warning | error``.
"""

from __future__ import annotations

from perception.events import (
    BadFrame,
    Decision,
    ModelUpdate,
    OperatorLabel,
    OperatorNote,
    SessionEnd,
    StreamGap,
    TrialEnd,
    TrialStart,
)


def _verdict(correct: bool | None) -> str:
    return "" if correct is None else ("; correct" if correct else "; WRONG")


def _level(correct: bool | None) -> str:
    return "warning" if correct is False else "info"


def decision(d: Decision, instructed: str | None, correct: bool | None) -> tuple[str, str]:
    """``trial 3: decided soft (p=0.94, 2 contacts); instructed soft; correct``."""
    if d.touch is None:
        text = (
            f"trial {d.trial}: undecided after {d.contacts_used} contacts (max p={d.confidence:.2f} < {d.threshold:g})"
        )
    else:
        text = f"trial {d.trial}: decided {d.touch} (p={d.confidence:.2f}, {d.contacts_used} contacts)"
    if instructed is not None:
        text += f"; instructed {instructed}{_verdict(correct)}"
    return text, _level(correct)


def trial_start(e: TrialStart) -> tuple[str, str]:
    """``trial 3 start: instructed soft, threshold 0.9``; ``not instructed`` in a free session."""
    asked = f"instructed {e.instructed}" if e.instructed else "not instructed"
    return f"trial {e.trial} start: {asked}, threshold {e.threshold:g}", "info"


def trial_end(e: TrialEnd) -> tuple[str, str]:
    outcome = "forced (undecided)" if e.forced or e.decided is None else f"decided {e.decided}"
    return (
        f"trial {e.trial} end: {outcome} -> {e.emotion}{_verdict(e.correct)} "
        f"({e.contacts_used} contacts, {e.t - e.t_start:.2f} s)"
    ), _level(e.correct)


def session_start(session_id: str, resumed: bool) -> tuple[str, str]:
    return f"session {session_id} " + ("resumed" if resumed else "started"), "info"


def session_end(e: SessionEnd) -> tuple[str, str]:
    return f"session {e.status} after {e.trials_completed} trials", "info"


def note(e: OperatorNote) -> tuple[str, str]:
    return f"[{e.author}] {e.text}", "info"


def label(e: OperatorLabel) -> tuple[str, str]:
    what = "the touch is over" if e.label == "none" else f"the participant does: {e.label}"
    return f"[{e.author} label] {what}" + (f" (key {e.key})" if e.key else ""), "info"


def stream_gap(e: StreamGap) -> tuple[str, str]:
    return (
        f"{e.reason} on {e.part}: {e.missing} frames missing between seq {e.seq_before} and {e.seq_after}"
    ), "warning"


def rejected_frame(e: BadFrame) -> tuple[str, str]:
    return f"sensation rejected {e.part} seq {e.seq}: {e.reason}", "warning"


def flagged_frame(part: str, seq: int, reason: str) -> tuple[str, str]:
    return f"bad frame {part} seq {seq}: {reason}", "warning"


def model_update(e: ModelUpdate) -> tuple[str, str]:
    return (
        f"trial {e.trial}: participant model v{e.version} learnt {e.contacts_learnt} contact(s) as {e.label} ({e.mode})"
    ), "info"
