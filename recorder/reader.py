"""``SessionReader``: a recorded session folder back as metadata, trials and typed events.

Events come from the MCAP segments (``session.mcap``, ``session.resume-1.mcap``, ...) in segment
order, each segment in time order (``log_time`` = source time). A segment that was not finished
(the process was killed) is read chunk by chunk up to where it was cut; what was recovered is in
``reader.recovery``. The journal ``trials.jsonl`` is the record of completed trials.

Example::

    r = SessionReader("sessions/P01-...")
    r.status, r.metadata["participant"], len(r.trials())
    for e in r.events(kinds=["Decision", "TrialEnd"]): ...
    for f in r.frames(parts=["left_upper_arm"], start=10.0, end=20.0): ...
    seq, t, values = r.frame_arrays("left_upper_arm")        # (N,), (N,), (N, 768)
"""

from __future__ import annotations

import hashlib
import heapq
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from perception.events import SkinFrame, TrialEnd
from perception.layout import part_size, register_skin_info
from perception.errors import BadInputError, ModelFileError, RecordingError
from perception.model import DEFAULT_MODEL_PATH, TouchModel

from . import folder as F
from . import mcap_read as M
from . import schemas as S
from .skin_frames import BLOCK_MAX_SPAN_S, decode_frames, frames_of_block
from .topics import TOPIC_TRIAL_END
from .journal import normalise_record, read_journal, trial_record
from .mcap_read import ALL_FRAMES, ALL_KINDS, KIND_NAMES
from .mcap_sink import to_ns
from .recovery import Reconciliation, RecoveryReport, SegmentReport

__all__ = [
    "SessionReader",
    "RecordedModel",
    "RecoveryReport",
    "SegmentReport",
    "Reconciliation",
    "KIND_NAMES",
    "ALL_KINDS",
    "ALL_FRAMES",
]


@dataclass(frozen=True)
class RecordedModel:
    """The touch model a session was recorded with, found by its recorded SHA-256.

    Attributes:
        model: the ``perception.model.TouchModel``.
        name: its file name (as attached, or the file's name on disk).
        sha256: SHA-256 of ``data``, hex.
        data: the file's bytes (what a continuing segment attaches again).
        origin: ``"attached"`` (the copy in an MCAP segment), ``"default"`` (the packaged default
            model) or ``"file"`` (the file session.json names, for sessions recorded before models
            were attached).
        path: the file it was read from (None when attached).
    """

    model: Any
    name: str
    sha256: str
    data: bytes
    origin: str
    path: Path | None = None


class SessionReader:
    """Reads a session folder written by ``SessionRecorder``.

    Raises:
        RecordingError: the folder holds no session (no ``session.json`` and no MCAP segment), or
            its ``session.json`` is corrupt.
    """

    def __init__(self, session_dir: str | os.PathLike):
        self.folder = Path(session_dir)
        if not self.folder.is_dir():
            raise RecordingError(f"session folder not found: {self.folder}")
        self._json = F.read_session_json(self.folder)
        rrds = dict(F.list_segments(self.folder, "rrd"))
        self._segments = [(i, p, rrds.get(i)) for i, p in F.list_segments(self.folder, "mcap")]
        if self._json is None and not self._segments:
            raise RecordingError(f"{self.folder} is not a session folder (no session.json, no session.mcap)")
        self._recovery: RecoveryReport | None = None
        self._reconciliation: Reconciliation | None = None
        self._complete: dict[Path, bool] = {}
        # MCAP log time = source time + this offset (the session's wall-clock start; 0 for files
        # written before log times were anchored, and for live epoch clocks); from the first
        # segment's clock record when session.json lacks it (a session killed before it was rewritten)
        offset = (self._json or {}).get("mcap_log_time_offset_s")
        if offset is None and self._segments:
            offset = (M.clock_record(self._segments[0][1]) or {}).get("offset_s")
        self._offset_ns = to_ns(float(offset or 0.0))
        self.skin = self._register_skin()

    def _register_skin(self) -> dict[str, Any] | None:
        """The recorded skin description (``perception.layout.skin_info``: rate, each part's layout)
        from session.json, else from the first MCAP segment's ``session`` metadata record; its
        arrays are registered (``perception.layout``) so frames of a non-iCub array can be segmented
        and drawn. None for a session recorded before layouts were kept (iCub parts only then)."""
        skin = (self._json or {}).get("skin")
        where = f"{self.folder.name}/{F.SESSION_JSON}"
        if skin is None and self._segments:
            where = self._segments[0][1].name
            skin = M.session_record(self._segments[0][1]).get("skin")
        if skin is None:
            return None
        try:
            register_skin_info(skin, where)
        except BadInputError as e:
            raise RecordingError(str(e)) from None
        return dict(skin)

    @property
    def parts(self) -> tuple[str, ...]:
        """The skin parts the session streamed, in order (recorded skin description, else the source's list)."""
        if self.skin:
            return tuple(d["name"] for d in self.skin["parts"])
        meta = self._json or {}
        return tuple((meta.get("source") or {}).get("parts") or meta.get("parts") or ())

    # -- session level ------------------------------------------------------------------------------
    @property
    def metadata(self) -> dict[str, Any]:
        """``session.json`` (session metadata merged with the recorder's keys), or {} when absent."""
        return dict(self._json or {})

    @property
    def session_id(self) -> str | None:
        return (self._json or {}).get("session_id")

    @property
    def status(self) -> str:
        """``running`` (a live writer holds the folder), ``completed``, ``aborted`` or ``interrupted``."""
        status = (self._json or {}).get("status", "interrupted")
        if status == "running":
            return "running" if F.writer_alive(self.folder) else "interrupted"
        return str(status)

    @property
    def segments(self) -> list[Path]:
        """MCAP segment files in order."""
        return [p for _, p, _ in self._segments]

    @property
    def rrd_segments(self) -> list[Path]:
        return [r for _, _, r in self._segments if r is not None]

    def trials(self) -> list[dict[str, Any]]:
        """Completed trials from ``trials.jsonl``, in the order they ended (see docs/ARCHITECTURE.md)."""
        return read_journal(self.folder / F.JOURNAL)[0]

    def attachments(self) -> list[tuple[str, bytes]]:
        """``(name, bytes)`` of the files attached to the MCAP segments (the model file), in segment
        order; the recorder attaches them at open, so a segment cut by a crash still has them."""
        return [
            (name, data)
            for _, path, _ in self._segments
            for name, _, data in M.attachments(path, self._is_complete(path))
        ]

    @overload
    def model(self, missing_ok: Literal[False] = ...) -> RecordedModel: ...

    @overload
    def model(self, missing_ok: bool) -> RecordedModel | None: ...

    def model(self, missing_ok: bool = False) -> RecordedModel | None:
        """The session's own touch model, the one lookup of a recorded model (replay, resume, export,
        audit): the copy attached to an MCAP segment with the recorded SHA-256, else the packaged
        default model when its SHA-256 is the recorded one (a killed session recorded before its
        attachment was readable), else the file session.json names with that SHA-256. A session
        recorded without a SHA-256 takes its first attached model, else the named file.

        Args:
            missing_ok: return None instead of raising when the model is not found (a report that
                draws the model when it can).

        Raises:
            ModelFileError: none of them holds the recorded model (one line saying why: the shipped
                model or the named file changed since, or the model is nowhere).
        """
        info = (self._json or {}).get("model")
        info = info if isinstance(info, dict) else {}
        want = info.get("sha256") or None
        name = str(info.get("file") or "model")

        def parse(data: bytes, source: str) -> Any:
            try:
                return TouchModel.from_dict(json.loads(data), source=source)
            except (ValueError, ModelFileError):
                return None

        for _, path, _ in self._segments:
            for att_name, media_type, data in M.attachments(path, self._is_complete(path)):
                digest = hashlib.sha256(data).hexdigest()
                if digest == want or (want is None and media_type == "application/json"):
                    model = parse(data, f"{att_name} attached to {path.name}")
                    if model is not None:
                        return RecordedModel(model, att_name, digest, data, "attached")
        changed = ""
        candidates = [(DEFAULT_MODEL_PATH, "default")] if want or info.get("default") else []
        candidates += [(Path(name), "file")] if info.get("file") else []
        for path, origin in candidates:
            try:
                data = path.read_bytes()
            except OSError:
                continue
            digest = hashlib.sha256(data).hexdigest()
            if want is not None and digest != want:
                if origin == "file" or info.get("default"):
                    what = "the shipped model" if origin == "default" else f"the session's model file {path}"
                    changed = f"{what} changed since the session started (SHA-256 {digest[:12]}, recorded {want[:12]})"
                continue
            model = parse(data, str(path))
            if model is not None:
                return RecordedModel(model, path.name, digest, data, origin, path)
        if missing_ok:
            return None
        raise ModelFileError(
            changed
            or f"the session's model ({info.get('file') or 'not named in session.json'}"
            f"{', SHA-256 ' + want[:12] if want else ''}) is neither attached to "
            f"{self.folder.name}'s MCAP nor on disk"
        )

    def reconcile(self) -> Reconciliation:
        """session.json, trials.jsonl and the MCAP trial ends checked against each other (computed
        once); ``.trials`` is the list of trials to work on (see ``Reconciliation``)."""
        if self._reconciliation is None:
            journal, bad = read_journal(self.folder / F.JOURNAL)
            have = {(int(r.get("segment", 0)), int(r["trial"])) for r in journal}
            numbers = {int(r["trial"]) for r in journal}
            in_mcap: set[int] = set()
            recovered: list[dict[str, Any]] = []
            for index, path, _ in self._segments:
                for _, _, message in M.iter_messages(path, {TOPIC_TRIAL_END}, None, None, self._is_complete(path)):
                    try:
                        event = S.event_from_dict(TrialEnd, json.loads(message.data))
                    except (ValueError, TypeError, KeyError):
                        continue
                    n = int(event.trial)
                    in_mcap.add(n)
                    if n in numbers or (index, n) in have:
                        continue
                    rec = normalise_record(
                        trial_record(event, str(self.session_id or ""), index, message.publish_time / 1e9)
                    )
                    rec["recovered_from"] = "mcap"
                    recovered.append(rec)
                    numbers.add(n)
            trials = sorted(journal + recovered, key=lambda r: (int(r.get("segment", 0)), int(r["trial"])))
            # the MCAP segments session.json lists: one deleted is a disagreement, not an agreement
            # over nothing (the journal's trials are then in no MCAP)
            listed = [
                str(seg.get("mcap"))
                for seg in (self._json or {}).get("segments") or []
                if isinstance(seg, dict) and seg.get("mcap")
            ]
            on_disk = {p.name for _, p, _ in self._segments}
            missing_files = [name for name in listed if name not in on_disk and "/" not in name]
            recorded = (self._json or {}).get("trials_completed")
            recorded = int(recorded) if isinstance(recorded, (int, float)) and not isinstance(recorded, bool) else None
            lost = max(0, (recorded or 0) - len(numbers))
            lost_numbers: list[int] = []
            if lost and numbers and recorded is not None and max(numbers) <= recorded:  # trials are numbered 1..n
                lost_numbers = sorted(set(range(1, recorded + 1)) - numbers)
                lost_numbers = lost_numbers if len(lost_numbers) == lost else []
            self._reconciliation = Reconciliation(
                trials=trials,
                recorded_trials=recorded,
                journal_trials=len(journal),
                journal_bad_lines=bad,
                mcap_trials=len(in_mcap),
                recovered=sorted(int(r["trial"]) for r in recovered),
                missing_in_mcap=sorted({int(r["trial"]) for r in journal} - in_mcap)
                if self._segments or missing_files
                else [],
                unrecoverable=lost,
                unrecoverable_trials=lost_numbers,
                missing_files=missing_files,
            )
        return self._reconciliation

    # -- events ---------------------------------------------------------------------------------------
    def events(
        self,
        kinds: Iterable[type | str] | type | str | None = None,
        start: float | None = None,
        end: float | None = None,
        parts: Iterable[str] | None = None,
        topics: Iterable[str] | None = None,
    ) -> Iterator[Any]:
        """Typed events in time order (segment by segment).

        Args:
            kinds: event classes or names (``"SkinFrame"``/``"frame"``, ``"Contact"``, ``"PosteriorUpdate"``,
                ``"Decision"``, ``"FaceChange"``/``"face"``, ``"TrialStart"``, ``"TrialEnd"``, ``"SessionStart"``,
                ``"SessionEnd"``, ``"OperatorNote"``, ``"StreamGap"``, ``"BadFrame"``); None = all.
            start, end: source-time window in s, both inclusive (an event's time is its ``t``; a
                contact's is ``t_end``); None = unbounded.
            parts: only frames of these skin parts (other kinds are unaffected).
            topics: explicit MCAP topics instead of ``kinds``.
        """
        selected = M.topics_for(kinds, parts) if topics is None else set(topics)
        lo = None if start is None else to_ns(start)
        hi = None if end is None else to_ns(end)
        t0, t1 = self._window(start, end, frames=any(t.startswith("/skin/") for t in selected))
        t0, t1 = self._log_ns(t0), self._log_ns(t1)
        selected = set(selected)
        for _, path, _ in self._segments:
            with M.corrupt_as_error(path):
                for t_ns, event in M.segment_events(path, selected, t0, t1, self._offset_ns, self._is_complete(path)):
                    if (lo is None or t_ns >= lo) and (hi is None or t_ns <= hi):
                        yield event

    def frames(
        self,
        parts: Iterable[str] | None = None,
        start: float | None = None,
        end: float | None = None,
        flagged: bool = True,
    ) -> Iterator[SkinFrame]:
        """Raw frames as recorded, in source-time order over all parts, as a live source delivered
        them (``flagged=False`` skips the frames the recorder flagged as bad: wrong length,
        non-finite or out of range).

        The recorder stores each part's frames in blocks of up to ``BLOCK_MAX_SPAN_S``, so blocks of
        different parts overlap in time; their frames are merged here (ties: the order received),
        holding back only the frames of about two block spans. Replay and ``run --source
        recorded:<session>`` therefore segment contacts in the live order (same contact indices).
        """
        pending: list[tuple[float, float, int, SkinFrame]] = []
        # per part, the merge key never goes back, so a part's own order is kept (a frame whose
        # time went back stays where it was, and is rejected as live)
        latest: dict[str, tuple[float, float]] = {}
        order = 0
        for part, seq, t, t_rec, values, flag in self.frame_blocks(parts, start, end):
            if not (flagged or not flag):
                continue
            # a later block (logged at its first frame; files cut by a crash are read in write
            # order) starts at most one block span before this one: older frames are final
            first = float(t[0])
            if first == first:  # not NaN
                while pending and pending[0][0] < first - BLOCK_MAX_SPAN_S:
                    yield heapq.heappop(pending)[3]
            for frame in frames_of_block(part, seq, t, t_rec, values):
                last_t, last_rec = latest.get(part, (-np.inf, -np.inf))
                key = (
                    frame.t if frame.t > last_t else last_t,  # ties across parts: the order received
                    frame.t_receive if frame.t_receive > last_rec else last_rec,
                )
                latest[part] = key
                order += 1
                heapq.heappush(pending, (*key, order, frame))
        while pending:
            yield heapq.heappop(pending)[3]

    def frame_blocks(
        self, parts: Iterable[str] | None = None, start: float | None = None, end: float | None = None
    ) -> Iterator[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]]:
        """The recorded blocks as arrays: ``(part, seq (N,), t (N,), t_receive (N,), values (N, n), flag)``,
        trimmed to the time window; the fastest way to the raw data."""
        selected = M.topics_for([SkinFrame], parts)
        for _, path, _ in self._segments:
            t0, t1 = self._window(start, end, frames=True)
            for _, _, message in M.iter_messages(
                path, selected, self._log_ns(t0), self._log_ns(t1), self._is_complete(path)
            ):
                with M.corrupt_as_error(path):
                    part, seq, t, t_rec, values, flag = decode_frames(message.data)
                if start is not None or end is not None:
                    keep = np.ones(len(t), bool)
                    if start is not None:
                        keep &= t >= start
                    if end is not None:
                        keep &= t <= end
                    if not keep.all():
                        seq, t, t_rec, values = seq[keep], t[keep], t_rec[keep], values[keep]
                if len(seq):
                    yield part, seq, t, t_rec, values, flag

    def frame_arrays(
        self, part: str, start: float | None = None, end: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One part's good frames stacked: ``seq`` (N,) int64, ``t`` (N,) float64 s, ``values`` (N, n) float32."""
        n = part_size(part)
        if n is None:
            raise BadInputError(f"unknown skin part {part!r}")
        blocks = [(seq, t, v) for _, seq, t, _, v, flag in self.frame_blocks([part], start, end) if not flag]
        if not blocks:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, n), np.float32)
        return (
            np.concatenate([b[0] for b in blocks]),
            np.concatenate([b[1] for b in blocks]),
            np.concatenate([b[2] for b in blocks]),
        )

    def _log_ns(self, t_ns: int | None) -> int | None:
        """A source time (ns) as MCAP log time."""
        return None if t_ns is None else t_ns + self._offset_ns

    @staticmethod
    def _window(start: float | None, end: float | None, frames: bool = False) -> tuple[int | None, int | None]:
        """MCAP log-time bounds (ns) of a source-time window; a frame block is logged at its first
        frame, so frame reads start one block span earlier and are trimmed per frame."""
        margin = BLOCK_MAX_SPAN_S if frames else 0.0
        return (None if start is None else to_ns(start - margin)), (None if end is None else to_ns(end))

    # -- recovery -----------------------------------------------------------------------------------
    @property
    def recovery(self) -> RecoveryReport:
        """What the folder holds and what could be recovered from a crashed session (computed once)."""
        if self._recovery is None:
            reports = [M.segment_report(i, p, r, self._offset_ns, self._is_complete(p)) for i, p, r in self._segments]
            journal, bad = read_journal(self.folder / F.JOURNAL)
            mcap_trials: set[int] = set()
            if any(not s.complete for s in reports) or journal:
                for e in self.events(kinds=[TrialEnd]):
                    mcap_trials.add(int(e.trial))
            missing = sorted({int(t["trial"]) for t in journal if "trial" in t} - mcap_trials)
            self._recovery = RecoveryReport(self.status, reports, len(journal), bad, missing)
        return self._recovery

    def _is_complete(self, path: Path) -> bool:
        """Whether the segment was closed normally (checked once per file)."""
        if path not in self._complete:
            self._complete[path] = M.is_complete(path)
        return self._complete[path]
