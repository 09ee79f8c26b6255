"""Resuming an interrupted or aborted session: what is left to run, and where its clock continues."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from perception.constants import SKIN_RATE_HZ
from perception.errors import SessionError
from recorder.folder import SESSION_JSON as METADATA
from recorder.folder import file_sha256, read_session_json
from sessions.session.lifecycle import load_model
from sessions.session.protocol import Protocol


def _session_status(session_dir: Path) -> str:
    """completed / aborted / running / interrupted (the reader knows "interrupted": running, writer gone)."""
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


def _recorded_model(session_dir: Path, model_info: dict[str, Any]):
    """The session's own model, checked against its recorded SHA-256: the shipped default model,
    else the copy attached to the session's MCAP, else (older sessions) the file at the recorded path."""
    import hashlib
    import json

    from perception.errors import ModelFileError
    from perception.model import TouchModel
    from recorder.reader import SessionReader

    want = model_info.get("sha256")
    name = str(model_info.get("file") or "model")
    if model_info.get("default"):
        model, info = load_model(None)
        if want and info["sha256"] != want:
            raise ModelFileError(f"the shipped model changed since the session started (SHA-256 {info['sha256'][:12]}, "
                                 f"recorded {str(want)[:12]}); resuming would mix two models")
        return model, {**model_info, "path": info["path"]}
    for att_name, data in SessionReader(session_dir).attachments():
        if hashlib.sha256(data).hexdigest() == want:
            try:
                model = TouchModel.from_dict(json.loads(data), source=f"{att_name} attached to {session_dir.name}")
            except (ValueError, ModelFileError):
                continue
            return model, {**model_info, "attach": (att_name, data)}
    legacy = Path(name)
    if legacy.is_absolute() and legacy.is_file():
        if file_sha256(legacy) != want:
            raise ModelFileError(f"the session's model file {legacy} changed since the session started "
                                 "(SHA-256 differs); resuming would mix two models")
        model, info = load_model(legacy)
        return model, {**model_info, "path": info["path"]}
    raise ModelFileError(f"the session's model {Path(name).name} (SHA-256 {str(want)[:12]}) is neither attached "
                         f"to {session_dir.name}'s MCAP nor on disk; it cannot be resumed with the same model")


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
    if unknown:
        raise SessionError(f"the journal holds trials {sorted(unknown)} that the recorded protocol does not plan")
    remaining = [s for s in plan if s.trial not in done]
    model, model_info = _recorded_model(session_dir, dict(meta["model"]))
    src_cfg = {k: v for k, v in meta["source"].items() if k not in ("description", "rate_hz")}
    if src_cfg.get("kind") == "recorded":
        raise SessionError(f"session {session_dir} replays a recording ({src_cfg.get('kind')}); a session over a "
                           "recording cannot continue where it stopped: run it again")
    if src_cfg.get("kind") == "simulated":
        src_cfg["parts"] = list(meta["source"]["parts"])
    t0, seq0 = _resume_clock(session_dir, trials, float(meta["source"].get("rate_hz", SKIN_RATE_HZ)))
    segments = int(meta.get("segments", 1)) if isinstance(meta.get("segments"), int) else len(meta.get("segments") or [0])
    return {
        "session_dir": session_dir, "session_id": str(meta.get("session_id") or session_dir.name),
        "metadata": {k: v for k, v in meta.items() if k not in ("status",)}, "protocol": protocol,
        "remaining": remaining, "n_done": len(done), "model": model, "model_info": model_info,
        "source_cfg": src_cfg, "t0": t0, "seq0": seq0, "segment": max(1, segments), "previous_status": status,
        "mapping": meta.get("emotion_mapping"),
        "adaptation": _resume_adaptation(meta.get("adaptation"), model, trials),
    }


def _resume_adaptation(entry, model, trials):
    """The adapted session's hook, having learnt the journal's trials in their recorded order."""
    from sessions.session.adaptation import SessionAdaptation

    return SessionAdaptation.from_metadata(entry, model, trials)

