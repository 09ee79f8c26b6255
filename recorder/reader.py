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

import heapq
import json
import os
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import NonSeekingReader, SeekingReader

from perception.events import (BadFrame, Contact, Decision, FaceChange, ModelUpdate, OperatorNote,
                               PosteriorUpdate, SessionEnd, SessionStart, SkinFrame, StreamGap, TrialEnd,
                               TrialStart, unfloat)
from perception.layout import part_size, register_skin_info
from perception.errors import BadInputError, RecordingError

from . import folder as F
from . import schemas as S
from .mcap_sink import to_ns

_MAGIC = b"\x89MCAP0\r\n"

#: Accepted names of each event kind (case-insensitive), besides the class itself.
KIND_NAMES: dict[str, type] = {}
for _cls, _names in {
    SkinFrame: ("frame", "frames", "skin"), Contact: ("contact", "contacts"),
    PosteriorUpdate: ("posterior", "posteriors", "posterior_update"), Decision: ("decision", "decisions"),
    FaceChange: ("face", "faces", "face_change"), TrialStart: ("trial_start",), TrialEnd: ("trial_end",),
    SessionStart: ("session_start",), SessionEnd: ("session_end",), OperatorNote: ("note", "notes", "operator_note"),
    StreamGap: ("gap", "gaps", "stream_gap"), BadFrame: ("bad_frame", "bad_frames"),
    ModelUpdate: ("model_update", "model_updates"),
}.items():
    KIND_NAMES[_cls.__name__.lower()] = _cls
    for _n in _names:
        KIND_NAMES[_n] = _cls
ALL_KINDS: tuple[type, ...] = tuple(dict.fromkeys(KIND_NAMES.values()))
#: Topic-set marker for "the raw frames of every part, whatever its name".
ALL_FRAMES = "/skin/*/raw"


@dataclass
class SegmentReport:
    """What one MCAP segment holds.

    Attributes:
        index: segment number (0 = first run, n = n-th resume).
        mcap: path of the MCAP file; ``rrd``: path of the .rrd (None when missing).
        complete: True when the file has its summary and footer (closed normally).
        messages: messages read (the summary's count for a complete file).
        topics: messages per topic.
        trials: TrialEnd messages in the segment.
        t_first, t_last: first and last message time, s (None when empty).
        error: why reading stopped early (truncated file), else "".
        bytes: file size; ``rrd_bytes``: .rrd size.
    """

    index: int
    mcap: Path
    rrd: Path | None
    complete: bool
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    trials: int = 0
    t_first: float | None = None
    t_last: float | None = None
    error: str = ""
    bytes: int = 0
    rrd_bytes: int = 0


@dataclass
class RecoveryReport:
    """Recovery of a session folder: per-segment MCAP reports plus the journal.

    Attributes:
        status: the session's status (``interrupted`` when its writer died).
        segments: one ``SegmentReport`` per MCAP segment.
        journal_trials: complete lines in ``trials.jsonl``; ``journal_bad_lines``: lines cut by a crash.
        missing_in_mcap: journal trials whose TrialEnd is not in any MCAP segment (should be empty).
    """

    status: str
    segments: list[SegmentReport]
    journal_trials: int
    journal_bad_lines: int
    missing_in_mcap: list[int]

    @property
    def interrupted(self) -> bool:
        return self.status == "interrupted" or any(not s.complete for s in self.segments)

    @property
    def messages(self) -> int:
        return sum(s.messages for s in self.segments)

    def summary(self) -> str:
        """One line saying what was found and recovered."""
        segs = []
        for s in self.segments:
            state = "complete" if s.complete else f"truncated ({s.error or 'no summary'})"
            upto = f" up to t={s.t_last:.2f} s" if s.t_last is not None else ""
            segs.append(f"{s.mcap.name}: {state}, {s.messages} messages, {s.trials} trials{upto}")
        text = f"session {self.status}: {self.journal_trials} trials in the journal"
        if self.journal_bad_lines:
            text += f" ({self.journal_bad_lines} cut line(s) ignored)"
        text += "; " + "; ".join(segs) if segs else "; no MCAP segment"
        if self.missing_in_mcap:
            text += f"; trials {self.missing_in_mcap} are in the journal but not in the MCAP"
        return text


@dataclass
class Reconciliation:
    """The three records of a session folder checked against each other.

    ``session.json`` counts the completed trials (``trials_completed``, rewritten at open and
    close), ``trials.jsonl`` has one line per completed trial and every MCAP segment holds a
    ``TrialEnd`` per completed trial. Trials the journal lacks are recovered from the MCAP; what
    neither holds is unrecoverable.

    Attributes:
        trials: journal records plus the recovered ones (``recovered_from = "mcap"``), in
            (segment, trial) order: the trials export, audit, replay and resume work on.
        recorded_trials: ``trials_completed`` in session.json (None when absent; a lower bound
            for an interrupted session, whose session.json was last written at open).
        journal_trials, journal_bad_lines: parsed and unparseable journal lines.
        mcap_trials: distinct trials with a ``TrialEnd`` in the MCAP segments.
        recovered: trial numbers recovered from the MCAP.
        missing_in_mcap: journal trials without a ``TrialEnd`` in the MCAP.
        unrecoverable: how many trials session.json counts that neither the journal nor the MCAP holds;
            ``unrecoverable_trials``: their numbers when the numbering (1..n) shows them.
        missing_files: MCAP segment files session.json lists that are not in the folder (deleted).
    """

    trials: list[dict[str, Any]]
    recorded_trials: int | None
    journal_trials: int
    journal_bad_lines: int
    mcap_trials: int
    recovered: list[int]
    missing_in_mcap: list[int]
    unrecoverable: int
    unrecoverable_trials: list[int]
    missing_files: list[str] = field(default_factory=list)

    @property
    def agree(self) -> bool:
        """True when the three records hold the same trials (nothing recovered, nothing lost)."""
        return not (self.recovered or self.missing_in_mcap or self.unrecoverable or self.journal_bad_lines
                    or self.missing_files)

    @property
    def warnings(self) -> list[str]:
        """One line per disagreement, saying what the exported data holds."""
        out = []
        if self.missing_files:
            out.append(f"{', '.join(self.missing_files)} listed in session.json "
                       f"{'is' if len(self.missing_files) == 1 else 'are'} missing from the folder")
        if self.journal_bad_lines:
            out.append(f"{self.journal_bad_lines} line(s) of trials.jsonl could not be read")
        if self.recovered:
            out.append(f"{len(self.recovered)} trial(s) missing from trials.jsonl recovered from the MCAP: "
                       f"{_numbers(self.recovered)}")
        if self.missing_in_mcap:
            out.append(f"{len(self.missing_in_mcap)} trial(s) of trials.jsonl have no trial end in the MCAP: "
                       f"{_numbers(self.missing_in_mcap)}")
        if self.unrecoverable:
            which = f" ({_numbers(self.unrecoverable_trials)})" if self.unrecoverable_trials else ""
            out.append(f"{self.unrecoverable} trial(s) counted in session.json are in neither trials.jsonl nor the "
                       f"MCAP{which}: lost")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"agree": self.agree, "recorded_trials": self.recorded_trials, "journal_trials": self.journal_trials,
                "journal_bad_lines": self.journal_bad_lines, "mcap_trials": self.mcap_trials,
                "trials": len(self.trials), "recovered_from_mcap": list(self.recovered),
                "missing_in_mcap": list(self.missing_in_mcap), "unrecoverable": self.unrecoverable,
                "unrecoverable_trials": list(self.unrecoverable_trials), "warnings": self.warnings}


def _numbers(ns: list[int], limit: int = 12) -> str:
    text = ", ".join(str(n) for n in ns[:limit])
    return f"trials {text}" + (f", ... ({len(ns)} in all)" if len(ns) > limit else "")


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
        # written before log times were anchored, and for live epoch clocks)
        self._offset_ns = to_ns(float((self._json or {}).get("mcap_log_time_offset_s") or 0.0))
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
            skin = _mcap_session_record(self._segments[0][1]).get("skin")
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
        return F_read_journal(self.folder)[0]

    def attachments(self) -> list[tuple[str, bytes]]:
        """``(name, bytes)`` of the files attached to the MCAP segments (the model file), in segment
        order; a segment cut before its attachments (or its summary) contributes none."""
        from mcap.reader import make_reader

        out = []
        for _, path, _ in self._segments:
            try:
                with open(path, "rb") as f:
                    out += [(a.name, bytes(a.data)) for a in make_reader(f).iter_attachments()]
            except Exception:  # a cut or damaged segment: the other segments may still hold a copy
                continue
        return out

    def reconcile(self) -> Reconciliation:
        """session.json, trials.jsonl and the MCAP trial ends checked against each other (computed
        once); ``.trials`` is the list of trials to work on (see ``Reconciliation``)."""
        if self._reconciliation is None:
            from .journal import normalise_record, trial_record

            journal, bad = F_read_journal(self.folder)
            have = {(int(r.get("segment", 0)), int(r["trial"])) for r in journal}
            numbers = {int(r["trial"]) for r in journal}
            in_mcap: set[int] = set()
            recovered: list[dict[str, Any]] = []
            for index, path, _ in self._segments:
                for _, _, message in self._iter(path, {S.TOPIC_TRIAL_END}, None, None):
                    try:
                        event = S.event_from_dict(TrialEnd, json.loads(message.data))
                    except (ValueError, TypeError, KeyError):
                        continue
                    n = int(event.trial)
                    in_mcap.add(n)
                    if n in numbers or (index, n) in have:
                        continue
                    rec = normalise_record(trial_record(event, str(self.session_id or ""), index,
                                                        message.publish_time / 1e9))
                    rec["recovered_from"] = "mcap"
                    recovered.append(rec)
                    numbers.add(n)
            trials = sorted(journal + recovered, key=lambda r: (int(r.get("segment", 0)), int(r["trial"])))
            # the MCAP segments session.json lists: one deleted is a disagreement, not an agreement
            # over nothing (the journal's trials are then in no MCAP)
            listed = [str(seg.get("mcap")) for seg in (self._json or {}).get("segments") or []
                      if isinstance(seg, dict) and seg.get("mcap")]
            on_disk = {p.name for _, p, _ in self._segments}
            missing_files = [name for name in listed if name not in on_disk and "/" not in name]
            recorded = (self._json or {}).get("trials_completed")
            recorded = int(recorded) if isinstance(recorded, (int, float)) and not isinstance(recorded, bool) else None
            lost = max(0, (recorded or 0) - len(numbers))
            lost_numbers: list[int] = []
            if lost and numbers and max(numbers) <= (recorded or 0):  # trials are numbered 1..n
                lost_numbers = sorted(set(range(1, recorded + 1)) - numbers)
                lost_numbers = lost_numbers if len(lost_numbers) == lost else []
            self._reconciliation = Reconciliation(
                trials=trials, recorded_trials=recorded, journal_trials=len(journal), journal_bad_lines=bad,
                mcap_trials=len(in_mcap), recovered=sorted(int(r["trial"]) for r in recovered),
                missing_in_mcap=sorted({int(r["trial"]) for r in journal} - in_mcap)
                if self._segments or missing_files else [],
                unrecoverable=lost, unrecoverable_trials=lost_numbers, missing_files=missing_files)
        return self._reconciliation

    # -- events ---------------------------------------------------------------------------------------
    def events(self, kinds: Iterable[type | str] | type | str | None = None, start: float | None = None,
               end: float | None = None, parts: Iterable[str] | None = None,
               topics: Iterable[str] | None = None) -> Iterator[Any]:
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
        selected = self._topics(kinds, parts) if topics is None else set(topics)
        lo = None if start is None else to_ns(start)
        hi = None if end is None else to_ns(end)
        t0, t1 = self._window(start, end, frames=any(t.startswith("/skin/") for t in selected))
        t0, t1 = self._log_ns(t0), self._log_ns(t1)
        selected = set(selected)
        for _, path, _ in self._segments:
            with _corrupt_as_error(path):
                for t_ns, event in self._segment_events(path, selected, t0, t1):
                    if (lo is None or t_ns >= lo) and (hi is None or t_ns <= hi):
                        yield event

    def frames(self, parts: Iterable[str] | None = None, start: float | None = None, end: float | None = None,
               flagged: bool = True) -> Iterator[SkinFrame]:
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
                while pending and pending[0][0] < first - S.BLOCK_MAX_SPAN_S:
                    yield heapq.heappop(pending)[3]
            for frame in S.frames_of_block(part, seq, t, t_rec, values):
                last_t, last_rec = latest.get(part, (-np.inf, -np.inf))
                key = (frame.t if frame.t > last_t else last_t,  # ties across parts: the order received
                       frame.t_receive if frame.t_receive > last_rec else last_rec)
                latest[part] = key
                order += 1
                heapq.heappush(pending, (*key, order, frame))
        while pending:
            yield heapq.heappop(pending)[3]

    def frame_blocks(self, parts: Iterable[str] | None = None, start: float | None = None,
                     end: float | None = None) -> Iterator[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]]:
        """The recorded blocks as arrays: ``(part, seq (N,), t (N,), t_receive (N,), values (N, n), flag)``,
        trimmed to the time window; the fastest way to the raw data."""
        selected = self._topics([SkinFrame], parts)
        for _, path, _ in self._segments:
            t0, t1 = self._window(start, end, frames=True)
            for _, _, message in self._iter(path, selected, self._log_ns(t0), self._log_ns(t1)):
                with _corrupt_as_error(path):
                    part, seq, t, t_rec, values, flag = S.decode_frames(message.data)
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

    def frame_arrays(self, part: str, start: float | None = None,
                     end: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One part's good frames stacked: ``seq`` (N,) int64, ``t`` (N,) float64 s, ``values`` (N, n) float32."""
        n = part_size(part)
        if n is None:
            raise BadInputError(f"unknown skin part {part!r}")
        blocks = [(seq, t, v) for _, seq, t, _, v, flag in self.frame_blocks([part], start, end) if not flag]
        if not blocks:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, n), np.float32)
        return (np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks]),
                np.concatenate([b[2] for b in blocks]))

    def _log_ns(self, t_ns: int | None) -> int | None:
        """A source time (ns) as MCAP log time."""
        return None if t_ns is None else t_ns + self._offset_ns

    @staticmethod
    def _window(start: float | None, end: float | None, frames: bool = False) -> tuple[int | None, int | None]:
        """MCAP log-time bounds (ns) of a source-time window; a frame block is logged at its first
        frame, so frame reads start one block span earlier and are trimmed per frame."""
        margin = S.BLOCK_MAX_SPAN_S if frames else 0.0
        return (None if start is None else to_ns(start - margin)), (None if end is None else to_ns(end))

    # -- recovery -----------------------------------------------------------------------------------
    @property
    def recovery(self) -> RecoveryReport:
        """What the folder holds and what could be recovered from a crashed session (computed once)."""
        if self._recovery is None:
            reports = [self._segment_report(i, p, r) for i, p, r in self._segments]
            journal, bad = F_read_journal(self.folder)
            mcap_trials: set[int] = set()
            if any(not s.complete for s in reports) or journal:
                for e in self.events(kinds=[TrialEnd]):
                    mcap_trials.add(int(e.trial))
            missing = sorted({int(t["trial"]) for t in journal if "trial" in t} - mcap_trials)
            self._recovery = RecoveryReport(self.status, reports, len(journal), bad, missing)
        return self._recovery

    def _segment_report(self, index: int, path: Path, rrd: Path | None) -> SegmentReport:
        rep = SegmentReport(index=index, mcap=path, rrd=rrd, complete=self._is_complete(path),
                            bytes=path.stat().st_size, rrd_bytes=rrd.stat().st_size if rrd else 0)
        counts: Counter = Counter()
        t_first = t_last = None
        if rep.complete:
            with open(path, "rb") as fh:
                summary = SeekingReader(fh).get_summary()  # checked by _is_complete
            st = summary.statistics
            counts.update({summary.channels[c].topic: n for c, n in st.channel_message_counts.items() if n})
            if st.message_count:
                t_first = (st.message_start_time - self._offset_ns) / 1e9
                t_last = (st.message_end_time - self._offset_ns) / 1e9
        else:
            try:
                with open(path, "rb") as fh:
                    for _, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                        counts[channel.topic] += 1
                        lt = message.log_time
                        t_first = lt if t_first is None else min(t_first, lt)
                        t_last = lt if t_last is None else max(t_last, lt)
            except Exception as e:  # the cut: everything before it is kept
                rep.error = _short(e)
            t_first = None if t_first is None else (t_first - self._offset_ns) / 1e9
            t_last = None if t_last is None else (t_last - self._offset_ns) / 1e9
        rep.topics = dict(counts)
        rep.messages = sum(counts.values())
        rep.trials = counts.get(S.TOPIC_TRIAL_END, 0)
        rep.t_first, rep.t_last = t_first, t_last
        return rep

    # -- internals ----------------------------------------------------------------------------------
    def _is_complete(self, path: Path) -> bool:
        if path not in self._complete:
            ok = False
            try:
                with open(path, "rb") as fh:
                    fh.seek(0, os.SEEK_END)
                    if fh.tell() >= 2 * len(_MAGIC):
                        fh.seek(-len(_MAGIC), os.SEEK_END)
                        if fh.read(len(_MAGIC)) == _MAGIC:
                            fh.seek(0)
                            ok = SeekingReader(fh).get_summary() is not None
            except Exception:
                ok = False
            self._complete[path] = ok
        return self._complete[path]

    def _topics(self, kinds, parts) -> set[str]:
        if kinds is None:
            classes = set(ALL_KINDS)
        else:
            if isinstance(kinds, (str, type)):
                kinds = [kinds]
            classes = set()
            for k in kinds:
                if isinstance(k, type):
                    if k not in ALL_KINDS:
                        raise BadInputError(f"not an event kind: {k.__name__}")
                    classes.add(k)
                else:
                    cls = KIND_NAMES.get(str(k).lower())
                    if cls is None:
                        raise BadInputError(f"unknown event kind {k!r}; use one of "
                                            f"{', '.join(c.__name__ for c in ALL_KINDS)}")
                    classes.add(cls)
        topics = {S.JSON_TOPICS[c][0] for c in classes if c in S.JSON_TOPICS}
        if FaceChange in classes:
            topics.add(S.TOPIC_FACE_IMAGE)
        if SkinFrame in classes:
            if parts is None:
                topics.add(ALL_FRAMES)
            else:
                topics |= {S.frame_topic(p) for p in parts}
        return topics

    def _iter(self, path: Path, topics: set[str], t0: int | None, t1: int | None):
        if not topics:
            return
        all_frames = ALL_FRAMES in topics

        def wanted(topic: str) -> bool:
            return topic in topics or (all_frames and topic.startswith("/skin/") and topic.endswith("/raw"))

        with open(path, "rb") as fh:
            if self._is_complete(path):
                # a whole file (summary and footer intact) whose chunks do not decode was damaged
                # after it was written: say so in one line rather than return part of it silently
                try:
                    reader = SeekingReader(fh, validate_crcs=True)  # a damaged chunk fails its CRC
                    names = sorted(c.topic for c in reader.get_summary().channels.values() if wanted(c.topic))
                    if names:
                        yield from reader.iter_messages(topics=names, starting_at=t0, ending_at=t1)
                except (RecordingError, GeneratorExit):
                    raise
                except Exception as e:
                    raise RecordingError(f"{path} is corrupt (its data does not decode: {_short(e)}); "
                                         "restore it from a backup") from None
                return
            try:
                for item in NonSeekingReader(fh).iter_messages(log_time_order=False):
                    lt = item[2].log_time
                    if wanted(item[1].topic) and (t0 is None or lt >= t0) and (t1 is None or lt <= t1):
                        yield item
            except Exception:  # truncated: stop at the cut (reported by .recovery)
                return

    def _segment_events(self, path: Path, topics: set[str], t0: int | None,
                        t1: int | None) -> Iterator[tuple[int, Any]]:
        """``(time ns, event)`` in time order: messages come in log-time order and a frame block
        holds frames at or after its log time, so anything pending before a message's log time is final."""
        faces: dict[int, dict[str, Any]] = {}
        images: dict[int, bytes] = {}
        pending: list[tuple[int, int, Any]] = []
        order = 0
        for _, channel, message in self._iter(path, topics, t0, t1):
            lt = message.log_time - self._offset_ns  # back on the source clock
            while pending and pending[0][0] < lt:
                item = heapq.heappop(pending)
                yield item[0], item[2]
            topic = channel.topic
            new: list[tuple[int, Any]] = []
            if topic.startswith("/skin/"):
                part, seq, t, t_rec, values, _ = S.decode_frames(message.data)
                new = [(to_ns(f.t), f) for f in S.frames_of_block(part, seq, t, t_rec, values)]
            elif topic == S.TOPIC_FACE_INFO or topic == S.TOPIC_FACE_IMAGE:
                seq = message.sequence
                if topic == S.TOPIC_FACE_INFO:
                    faces[seq] = json.loads(message.data)
                else:
                    images[seq] = _face_png(message.data)
                if seq in faces and seq in images:
                    png = images.pop(seq)
                    new = [(lt, S.event_from_dict(FaceChange, faces.pop(seq), image=_decode_png(png), png=png))]
            else:
                cls = S.TOPIC_TO_CLASS.get(topic)
                if cls is not None:
                    new = [(lt, S.event_from_dict(cls, json.loads(message.data)))]
            for t_ns, e in new:
                heapq.heappush(pending, (t_ns, order, e))
                order += 1
        for d in faces.values():  # an image cut off by a crash: the face info is still an event
            heapq.heappush(pending, (to_ns(float(unfloat(d.get("t", 0.0)))), order, S.event_from_dict(FaceChange, d)))
            order += 1
        while pending:
            item = heapq.heappop(pending)
            yield item[0], item[2]


_RRD_STREAM_MAGIC = b"RRF2"
_RRD_STREAM_HEADER = 12  # magic, version, options
_RRD_MESSAGE_HEADER = 16  # kind u64 LE, payload length u64 LE
_RRD_FOOTER_TRAILER = 32  # after the End message: offset, length, checksum, b"RRF2FOOT", version
_RRD_END = 0


def rrd_readable_length(path: str | os.PathLike) -> tuple[int, int]:
    """``(readable bytes, file size)`` of an .rrd: the prefix that ends on a whole message.

    A writer killed, or stopped by a full disk, leaves the last message cut; Rerun's reader then
    refuses the whole file. Everything before the cut is intact and readable on its own (as a
    stream without footer). Only the message framing is checked, not the payloads."""
    size = os.path.getsize(path)
    good = 0
    with open(path, "rb") as f:
        off = 0
        while off < size:
            f.seek(off)
            head = f.read(_RRD_MESSAGE_HEADER)
            if head[:4] == _RRD_STREAM_MAGIC and len(head) >= _RRD_STREAM_HEADER:
                off += _RRD_STREAM_HEADER  # a stream starts (a file may hold several, one after the other)
                continue
            if off == 0 or len(head) < _RRD_MESSAGE_HEADER:
                break
            kind, length = int.from_bytes(head[:8], "little"), int.from_bytes(head[8:], "little")
            end = off + _RRD_MESSAGE_HEADER + length
            if end > size:
                break
            if kind == _RRD_END:  # the footer (the End message's payload) ends with a fixed trailer
                if end + _RRD_FOOTER_TRAILER > size:
                    break
                end += _RRD_FOOTER_TRAILER
            off = good = end
    return (size if good == size else good), size


class open_rrd:
    """``with open_rrd(path) as reader:`` a ``rerun.chunk.RrdReader`` over what of the file is
    readable: the file itself when whole, else a temporary copy of its prefix up to the cut
    (``.cut`` then says how many bytes were left out). The session folder is never modified.

    Raises:
        RecordingError: nothing of the file is readable (not an .rrd, or cut in its header).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.cut = 0
        self._tmp: Any = None

    def __enter__(self):
        import tempfile
        import warnings

        from rerun.chunk import RrdReader

        try:
            readable, size = rrd_readable_length(self.path)
        except OSError as e:
            raise RecordingError(f"cannot read {self.path}: {e.strerror or e}") from None
        if readable == 0:
            raise RecordingError(f"{self.path} holds no readable Rerun recording"
                                 + (" (empty file)" if size == 0 else ""))
        target = self.path
        if readable < size:
            self.cut = size - readable
            self._tmp = tempfile.TemporaryDirectory(prefix="touch-emotion-rrd-")
            target = Path(self._tmp.name) / self.path.name
            with open(self.path, "rb") as src, open(target, "wb") as dst:
                left = readable
                while left:
                    block = src.read(min(left, 1 << 20))
                    if not block:
                        break
                    dst.write(block)
                    left -= len(block)
        try:
            with warnings.catch_warnings():  # a footer-less (killed or cut) file is read by a full scan
                warnings.simplefilter("ignore")
                return RrdReader(str(target))
        except Exception as e:
            self.__exit__(None, None, None)
            raise RecordingError(f"cannot read {self.path}: {_short(e)}") from None

    def __exit__(self, *exc) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def F_read_journal(folder: Path) -> tuple[list[dict[str, Any]], int]:
    from .journal import read_journal

    return read_journal(folder / F.JOURNAL)


class _corrupt_as_error:
    """A message payload that does not decode (a file damaged after it was written) raised as one
    ``RecordingError`` naming the file; the reader's own errors and generator exits pass through."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is None or isinstance(exc, (RecordingError, BadInputError, GeneratorExit)) or \
                not isinstance(exc, Exception):
            return False
        raise RecordingError(f"{self.path} is corrupt (a message does not decode: {_short(exc)}); "
                             "restore it from a backup") from None


def _face_png(data: bytes) -> bytes:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    return CompressedImage.FromString(data).data


def _decode_png(png: bytes) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return np.zeros((0, 0, 3), np.uint8) if img is None else img[:, :, ::-1].copy()


def _short(e: Exception) -> str:
    text = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return f"{type(e).__name__}: {text}"[:200] if text else type(e).__name__


def _mcap_session_record(path: Path) -> dict[str, Any]:
    """The ``session`` metadata record of an MCAP segment (values JSON-decoded where they parse),
    read from the start of the file (the recorder writes it before any message), so a cut file
    still has it; {} when absent or unreadable."""
    from mcap.records import Chunk, Message, Metadata
    from mcap.stream_reader import StreamReader

    try:
        with open(path, "rb") as fh:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Metadata) and record.name == "session":
                    out = {}
                    for k, v in record.metadata.items():
                        try:
                            out[k] = json.loads(v)
                        except ValueError:
                            out[k] = v
                    return out
                if isinstance(record, (Chunk, Message)):
                    return {}
    except Exception:  # a damaged file: the reader's own checks report it
        return {}
    return {}
