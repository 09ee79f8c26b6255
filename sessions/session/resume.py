"""Resuming an interrupted or aborted session: what is left to run, and where its clock continues."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from perception.constants import SKIN_RATE_HZ
from perception.errors import ModelFileError, SessionError
from recorder.folder import SESSION_JSON as METADATA
from recorder.folder import read_session_json
from sessions.session.free_plan import FreeLimits
from sessions.session.protocol import Protocol
from recorder.topics import TOPIC_CONTACT
from sessions.session.adaptation import SessionAdaptation


def _session_status(session_dir: Path) -> str:
    """completed / aborted / running / interrupted (the reader knows "interrupted": running, writer gone)."""
    # the session reader (MCAP, protobuf) here and below: only when a session is resumed, not when one is run
    from recorder import SessionReader

    return str(SessionReader(session_dir).status)


def _last_recorded_time(session_dir: Path) -> float:
    """The latest source time in any MCAP segment (frames of a trial in progress included)."""
    try:
        from recorder import SessionReader

        rep = SessionReader(session_dir).recovery
        rep = rep() if callable(rep) else rep
        ts = [s.t_last for s in rep.segments if s.t_last is not None]
    except Exception:  # noqa: BLE001 - an unreadable segment: fall back on the journal
        return 0.0
    return max(ts, default=0.0)


def _resume_clock(session_dir: Path, trials: list[dict[str, Any]], rate_hz: float) -> tuple[float, int]:
    """Source time and frame sequence to continue from: past everything the folder recorded."""
    t_last = max([float(r.get("t", 0.0)) for r in trials] + [_last_recorded_time(session_dir)])
    seq_last = max([int(r.get("seq_end", -1)) for r in trials], default=-1)
    # one second of clock past the last recorded time, so segments never overlap on the timelines
    t0 = t_last + 1.0
    return t0, max(seq_last + 1, int(round(t0 * rate_hz)))


def prepare_resume(session_dir: Path) -> dict[str, Any]:
    """Everything ``execute`` needs to continue an interrupted or aborted session.

    Raises ``SessionError`` for a folder that is not a session, a completed session, or one whose
    model file changed since it started.
    """
    from recorder.reader import SessionReader

    session_dir = Path(session_dir)
    meta_path = session_dir / METADATA
    if not meta_path.is_file():
        raise SessionError(f"{session_dir} is not a session folder (no {METADATA})")
    meta = read_session_json(session_dir)  # a one-line RecordingError when corrupt or not an object
    status = _session_status(session_dir)
    if status == "completed":
        raise SessionError(f"session {session_dir} is already completed; nothing to resume")
    if status == "running":
        raise SessionError(f"session {session_dir} is still being recorded by another process")
    for key in ("protocol", "model", "source", "participant"):
        if key not in meta:
            raise SessionError(f"{meta_path} has no {key!r}; it was not written by touch-emotion run")
    protocol = Protocol.from_session(meta)
    # the journal, plus the trials whose end reached the MCAP but not the journal (killed between)
    trials = SessionReader(session_dir).reconcile().trials
    done = {int(r["trial"]) for r in trials}
    plan = protocol.trials()
    unknown = done - {s.trial for s in plan}
    if unknown and not protocol.is_free:  # a free session plans nothing: its windows are numbered on
        raise SessionError(f"the journal holds trials {sorted(unknown)} that the recorded protocol does not plan")
    remaining = [s for s in plan if s.trial not in done]
    free = _free_limits(session_dir, protocol, done) if protocol.is_free else None
    try:  # the session's own model, by its recorded SHA-256 (attached, the shipped default, or its file)
        recorded = SessionReader(session_dir).model()
    except ModelFileError as e:
        raise ModelFileError(f"{e}; it cannot be resumed with the same model") from None
    model, model_info = recorded.model, {**meta["model"], "attach": (recorded.name, recorded.data)}
    src_cfg = {k: v for k, v in meta["source"].items() if k not in ("description", "rate_hz")}
    if src_cfg.get("kind") == "recorded":
        raise SessionError(
            f"session {session_dir} replays a recording ({src_cfg.get('kind')}); a session over a "
            "recording cannot continue where it stopped: run it again"
        )
    if src_cfg.get("kind") == "simulated":
        src_cfg["parts"] = list(meta["source"]["parts"])
    t0, seq0 = _resume_clock(session_dir, trials, float(meta["source"].get("rate_hz", SKIN_RATE_HZ)))
    segments = (
        int(meta.get("segments", 1)) if isinstance(meta.get("segments"), int) else len(meta.get("segments") or [0])
    )
    return {
        "session_dir": session_dir,
        "session_id": str(meta.get("session_id") or session_dir.name),
        "metadata": {k: v for k, v in meta.items() if k not in ("status",)},
        "protocol": protocol,
        "remaining": remaining,
        "n_done": len(done),
        "model": model,
        "model_info": model_info,
        "source_cfg": src_cfg,
        "t0": t0,
        "seq0": seq0,
        "segment": max(1, segments),
        "previous_status": status,
        "mapping": meta.get("emotion_mapping"),
        "adaptation": _resume_adaptation(meta.get("adaptation"), model, trials),
        "free_limits": free,
    }


def _free_limits(session_dir: Path, protocol: Protocol, done: set[int]):
    """What a free session has left: its duration less the source time its segments ran (each
    from its first to its last message), its contact cap less the contacts recorded; the
    decision windows numbered on from the last journalled one."""
    from recorder import SessionReader

    rep = SessionReader(session_dir).recovery
    rep = rep() if callable(rep) else rep
    elapsed = sum(s.t_last - s.t_first for s in rep.segments if s.t_first is not None and s.t_last is not None)
    contacts = sum(int(s.topics.get(TOPIC_CONTACT, 0)) for s in rep.segments)
    return FreeLimits.of(protocol, first_trial=max(done, default=0) + 1, elapsed_s=elapsed, contacts=contacts)


def _resume_adaptation(entry, model, trials):
    """The adapted session's hook, having learnt the journal's trials in their recorded order."""
    return SessionAdaptation.from_metadata(entry, model, trials)
