"""``session.json`` of the session being recorded: opened (new, or resumed as a new segment),
one entry per segment, rewritten at open, when the clock is fixed and at close (the journal is the
per-trial record). Read back by ``folder.read_session_json`` and ``reader.SessionReader``."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

from perception.constants import TOUCH_CLASSES
from perception.errors import RecordingError
from perception.version import software_versions

from . import folder as F
from .json_encoding import jsonable
from .schemas import SCHEMA_VERSION
from .session_clock import CLOCK_RULE

#: The statuses a session (and each segment) ends with.
STATUSES = ("completed", "aborted", "interrupted")
#: session.json keys the recorder owns: never taken from (or overwritten by) session metadata.
RESERVED = {
    "session_id",
    "status",
    "segments",
    "trials_completed",
    "t_start_wall",
    "t_end_wall",
    "t_origin",
    "recorder",
    "source_session_id",
    "last_t",
    "last_seq",
    "mcap_log_time_offset_s",
}


def recorder_info(parts: tuple[str, ...]) -> dict[str, Any]:
    """session.json ``recorder``: the schema, the writing software and the session's skin and clock rule."""
    v = software_versions()
    return {
        "schema_version": SCHEMA_VERSION,
        "rerun_sdk": v["rerun-sdk"],
        "mcap": v["mcap"],
        "numpy": v["numpy"],
        "python": v["python"],
        "parts": list(parts),
        "classes": list(TOUCH_CLASSES),
        "time_origin_rule": CLOCK_RULE,
    }


class SessionJson:
    """The session.json document of a session being recorded (``data``) and its folder.

    Opened with ``open``: ``segment`` is the index of the segment being recorded, ``session_id``
    the session's, ``metadata`` the session metadata (a resumed session's merged under the new),
    ``previous_status`` the status a resumed session was left with (None for a new session).
    """

    def __init__(self, folder: Path, data: dict[str, Any], segment: int, metadata: dict[str, Any]):
        self.folder, self.data, self.segment, self.metadata = folder, data, segment, metadata
        self.session_id = str(data["session_id"])
        self.previous_status: str | None = None

    @classmethod
    def open(cls, folder: Path, session_id: str | None, metadata: dict[str, Any], resume: bool) -> "SessionJson":
        """A new session in ``folder``, or (``resume``) the next segment of the one there.

        Raises:
            RecordingError: the folder holds a session (or recordings) and ``resume`` is not set,
                holds no session.json to resume, a completed session, or another ``session_id``.
        """
        existing = F.read_session_json(folder)
        segs = {i for i, _ in F.list_segments(folder, "mcap")} | {i for i, _ in F.list_segments(folder, "rrd")}
        if existing is None and not segs:
            sid = str(session_id or metadata.get("session_id") or uuid.uuid4().hex)
            return cls(folder, {"session_id": sid, "segments": [], "trials_completed": 0}, 0, metadata)
        if not resume:
            what = f"session {existing.get('session_id')} ({existing.get('status')})" if existing else "recordings"
            raise RecordingError(f"{folder} already holds {what}; resume it or choose a new folder")
        if existing is None:
            raise RecordingError(f"{folder} has recordings but no session.json; cannot resume it")
        if existing.get("status") == "completed":
            raise RecordingError(
                f"session {existing.get('session_id')} in {folder} is completed; record a new session in a new folder"
            )
        sid = str(existing["session_id"])
        if session_id is not None and str(session_id) != sid:
            raise RecordingError(f"{folder} holds session {sid}, not {session_id}")
        prev_status = existing.get("status")
        for seg in existing.get("segments", []):
            if seg.get("status") == "running":  # its writer died (we hold the lock now)
                seg["status"] = "interrupted"
        segment = max(segs | {len(existing.get("segments", [])) - 1}) + 1
        if existing.get("t_origin") is None and 0 in segs:
            # killed before session.json was rewritten at the first frame: the clock from segment 0's
            # MCAP, so the new segment continues that clock (else it would fix another one)
            from .mcap_read import clock_record  # the MCAP reader (mcap, protobuf) only here

            clock = clock_record(folder / F.segment_name(0, "mcap"))
            if clock is not None:
                existing.update(t_origin=clock["t_origin"], mcap_log_time_offset_s=clock["offset_s"])
        merged = {**{k: v for k, v in existing.items() if k not in RESERVED}, **metadata}
        doc = cls(folder, existing, segment, merged)
        doc.previous_status = "interrupted" if prev_status == "running" else str(prev_status)
        return doc

    @property
    def t_origin(self) -> float | None:
        return self.data.get("t_origin")

    @property
    def current(self) -> dict[str, Any]:
        """The entry of the segment being recorded."""
        return self.data["segments"][-1]

    def write(self) -> None:
        """Rewrite session.json; an ``OSError`` (full disk) is the caller's to handle."""
        F.write_session_json(self.folder, self.data)

    def update_metadata(self, metadata: dict[str, Any]) -> None:
        """Session metadata into the document (the recorder's own keys left alone)."""
        self.data.update({k: v for k, v in jsonable(metadata).items() if k not in RESERVED})

    def start_segment(self, rrd: str, mcap: str, t_wall_start: float, parts: tuple[str, ...]) -> None:
        """The session running with a new segment (its files' names) and the recorder's info."""
        self.update_metadata(self.metadata)
        d = self.data
        d["status"] = "running"
        d.setdefault("t_start_wall", t_wall_start)
        d["t_end_wall"] = None
        d["t_origin"] = self.t_origin
        d["segments"].append(
            {
                "index": self.segment,
                "rrd": rrd,
                "mcap": mcap,
                "status": "running",
                "t_start_wall": t_wall_start,
                "t_end_wall": None,
                "trials": 0,
            }
        )
        d["recorder"] = recorder_info(parts)

    def set_clock(self, origin: float, offset: float) -> None:
        self.data["t_origin"] = origin
        self.data["mcap_log_time_offset_s"] = offset

    def trial_completed(self, segment_trials: int) -> None:
        self.data["trials_completed"] = int(self.data.get("trials_completed", 0)) + 1
        self.current["trials"] = segment_trials

    def end(self, status: str, now: float, last_t: float, last_seq: int | None, **segment: Any) -> None:
        """The session (and its segment, with ``segment``'s fields) ended with ``status`` at ``now``."""
        self.data.update(status=status, t_end_wall=now, last_t=last_t, last_seq=last_seq)
        self.current.update(status=status, t_end_wall=now, **segment)
