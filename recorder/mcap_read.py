"""Reading one MCAP segment of a session folder: whole (summary and footer intact) or cut by a crash.

A whole segment is read through its summary (CRC-checked chunks, time-indexed); a segment whose
writer was killed is read record by record up to the cut. ``SessionReader`` merges the segments.
"""

from __future__ import annotations

import heapq
import json
import os
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
from mcap.reader import NonSeekingReader, SeekingReader, make_reader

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
    unfloat,
)
from perception.errors import BadInputError, RecordingError

import cv2
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from mcap.records import Attachment, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader

from . import schemas as S
from .skin_frames import decode_frames, frames_of_block
from .topics import TOPIC_FACE_IMAGE, TOPIC_FACE_INFO, TOPIC_TRIAL_END, frame_topic
from .mcap_sink import to_ns
from .recovery import SegmentReport

_MAGIC = b"\x89MCAP0\r\n"

#: Accepted names of each event kind (case-insensitive), besides the class itself.
KIND_NAMES: dict[str, type] = {}
for _cls, _names in {
    SkinFrame: ("frame", "frames", "skin"),
    Contact: ("contact", "contacts"),
    PosteriorUpdate: ("posterior", "posteriors", "posterior_update"),
    Decision: ("decision", "decisions"),
    FaceChange: ("face", "faces", "face_change"),
    TrialStart: ("trial_start",),
    TrialEnd: ("trial_end",),
    SessionStart: ("session_start",),
    SessionEnd: ("session_end",),
    OperatorNote: ("note", "notes", "operator_note"),
    StreamGap: ("gap", "gaps", "stream_gap"),
    BadFrame: ("bad_frame", "bad_frames"),
    ModelUpdate: ("model_update", "model_updates"),
    OperatorLabel: ("label", "labels", "operator_label"),
}.items():
    KIND_NAMES[_cls.__name__.lower()] = _cls
    for _n in _names:
        KIND_NAMES[_n] = _cls
ALL_KINDS: tuple[type, ...] = tuple(dict.fromkeys(KIND_NAMES.values()))
#: Topic-set marker for "the raw frames of every part, whatever its name".
ALL_FRAMES = "/skin/*/raw"


def topics_for(kinds: Iterable[type | str] | type | str | None, parts: Iterable[str] | None) -> set[str]:
    """The MCAP topics holding the event ``kinds`` (classes or names, see ``KIND_NAMES``; None = all),
    frames restricted to ``parts`` (None = every part)."""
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
                    raise BadInputError(
                        f"unknown event kind {k!r}; use one of {', '.join(c.__name__ for c in ALL_KINDS)}"
                    )
                classes.add(cls)
    topics = {S.JSON_TOPICS[c][0] for c in classes if c in S.JSON_TOPICS}
    if FaceChange in classes:
        topics.add(TOPIC_FACE_IMAGE)
    if SkinFrame in classes:
        if parts is None:
            topics.add(ALL_FRAMES)
        else:
            topics |= {frame_topic(p) for p in parts}
    return topics


def is_complete(path: Path) -> bool:
    """True when the MCAP file ends with its magic and has a readable summary (closed normally)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() >= 2 * len(_MAGIC):
                fh.seek(-len(_MAGIC), os.SEEK_END)
                if fh.read(len(_MAGIC)) == _MAGIC:
                    fh.seek(0)
                    return SeekingReader(fh).get_summary() is not None
    except Exception:
        return False
    return False


def iter_messages(path: Path, topics: set[str], t0: int | None, t1: int | None, complete: bool) -> Iterator[Any]:
    """``(schema, channel, message)`` of ``topics`` (``ALL_FRAMES`` = every part's frames) with log
    time in [t0, t1] ns: a whole file in log-time order, a cut one in write order up to the cut."""
    if not topics:
        return
    all_frames = ALL_FRAMES in topics

    def wanted(topic: str) -> bool:
        return topic in topics or (all_frames and topic.startswith("/skin/") and topic.endswith("/raw"))

    with open(path, "rb") as fh:
        if complete:
            # a whole file (summary and footer intact) whose chunks do not decode was damaged
            # after it was written: say so in one line rather than return part of it silently
            try:
                reader = SeekingReader(fh, validate_crcs=True)  # a damaged chunk fails its CRC
                summary = reader.get_summary()
                names = sorted(c.topic for c in summary.channels.values() if wanted(c.topic)) if summary else []
                if names:
                    yield from reader.iter_messages(topics=names, starting_at=t0, ending_at=t1)
            except (RecordingError, GeneratorExit):
                raise
            except Exception as e:
                raise RecordingError(
                    f"{path} is corrupt (its data does not decode: {short_error(e)}); restore it from a backup"
                ) from None
            return
        try:
            for item in NonSeekingReader(fh).iter_messages(log_time_order=False):
                lt = item[2].log_time
                if wanted(item[1].topic) and (t0 is None or lt >= t0) and (t1 is None or lt <= t1):
                    yield item
        except Exception:  # truncated: stop at the cut (reported by SessionReader.recovery)
            return


def segment_events(
    path: Path, topics: set[str], t0: int | None, t1: int | None, offset_ns: int, complete: bool
) -> Iterator[tuple[int, Any]]:
    """``(source time ns, event)`` in time order: messages come in log-time order and a frame block
    holds frames at or after its log time, so anything pending before a message's log time is final.
    ``offset_ns`` is the segment's log-time anchor (log time = source time + offset)."""
    faces: dict[int, dict[str, Any]] = {}
    images: dict[int, bytes] = {}
    pending: list[tuple[int, int, Any]] = []
    order = 0
    for _, channel, message in iter_messages(path, topics, t0, t1, complete):
        lt = message.log_time - offset_ns  # back on the source clock
        while pending and pending[0][0] < lt:
            item = heapq.heappop(pending)
            yield item[0], item[2]
        topic = channel.topic
        new: list[tuple[int, Any]] = []
        if topic.startswith("/skin/"):
            part, seq, t, t_rec, values, _ = decode_frames(message.data)
            new = [(to_ns(f.t), f) for f in frames_of_block(part, seq, t, t_rec, values)]
        elif topic == TOPIC_FACE_INFO or topic == TOPIC_FACE_IMAGE:
            seq = message.sequence
            if topic == TOPIC_FACE_INFO:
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


def segment_report(index: int, path: Path, rrd: Path | None, offset_ns: int, complete: bool) -> SegmentReport:
    """What the segment holds: messages per topic, trials, first and last time, where a cut file stops."""
    rep = SegmentReport(
        index=index,
        mcap=path,
        rrd=rrd,
        complete=complete,
        bytes=path.stat().st_size,
        rrd_bytes=rrd.stat().st_size if rrd else 0,
    )
    counts: Counter = Counter()
    t_first: float | None = None
    t_last: float | None = None
    if complete:
        with open(path, "rb") as fh:
            summary = SeekingReader(fh).get_summary()  # checked by is_complete
        st = summary.statistics if summary is not None else None
        if summary is not None and st is not None:
            counts.update({summary.channels[c].topic: n for c, n in st.channel_message_counts.items() if n})
            if st.message_count:
                t_first = (st.message_start_time - offset_ns) / 1e9
                t_last = (st.message_end_time - offset_ns) / 1e9
    else:
        first_ns: int | None = None
        last_ns: int | None = None
        try:
            with open(path, "rb") as fh:
                for _, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                    counts[channel.topic] += 1
                    lt = message.log_time
                    first_ns = lt if first_ns is None else min(first_ns, lt)
                    last_ns = lt if last_ns is None else max(last_ns, lt)
        except Exception as e:  # the cut: everything before it is kept
            rep.error = short_error(e)
        t_first = None if first_ns is None else (first_ns - offset_ns) / 1e9
        t_last = None if last_ns is None else (last_ns - offset_ns) / 1e9
    rep.topics = dict(counts)
    rep.messages = sum(counts.values())
    rep.trials = counts.get(TOPIC_TRIAL_END, 0)
    rep.t_first, rep.t_last = t_first, t_last
    return rep


def session_record(path: Path) -> dict[str, Any]:
    """The ``session`` metadata record of an MCAP segment (values JSON-decoded where they parse),
    read from the start of the file (the recorder writes it before any message), so a cut file
    still has it; {} when absent or unreadable."""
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


def clock_record(path: Path) -> dict[str, float] | None:
    """The ``clock`` metadata record of an MCAP segment (``offset_s``, ``t_origin``: the clock the
    recorder fixed at the session's first frame, ``mcap_sink.set_clock``), read record by record up
    to a cut; None when absent or unreadable. For a session.json that lacks the clock: a session
    killed when session.json was not yet rewritten at the first frame (builds of 8053e8f..98d0197)."""
    try:
        with open(path, "rb") as fh:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Metadata) and record.name == "clock":
                    return {k: float(record.metadata[k]) for k in ("offset_s", "t_origin")}
    except Exception:  # a cut or damaged file: what was read before the cut counts
        return None
    return None


def attachments(path: Path, complete: bool) -> list[tuple[str, str, bytes]]:
    """``(name, media type, bytes)`` of the files attached to the segment. The recorder attaches
    them at open, before any message, so a segment cut by a crash still has them: a whole file is
    read through its summary, a cut one from its start up to the first chunk. [] when unreadable."""
    out: list[tuple[str, str, bytes]] = []
    try:
        with open(path, "rb") as fh:
            if complete:
                return [(a.name, a.media_type, bytes(a.data)) for a in make_reader(fh).iter_attachments()]
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Attachment):
                    out.append((record.name, record.media_type, bytes(record.data)))
                elif isinstance(record, (Chunk, Message)):
                    break
    except Exception:  # a damaged segment: the other segments may still hold a copy
        return out
    return out


class corrupt_as_error:
    """A message payload that does not decode (a file damaged after it was written) raised as one
    ``RecordingError`` naming the file; the reader's own errors and generator exits pass through."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> corrupt_as_error:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> Literal[False]:
        if (
            exc is None
            or isinstance(exc, (RecordingError, BadInputError, GeneratorExit))
            or not isinstance(exc, Exception)
        ):
            return False
        raise RecordingError(
            f"{self.path} is corrupt (a message does not decode: {short_error(exc)}); restore it from a backup"
        ) from None


def short_error(e: BaseException) -> str:
    """An exception as one short line: its type and the first line of its message."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return f"{type(e).__name__}: {text}"[:200] if text else type(e).__name__


def _face_png(data: bytes) -> bytes:
    return bytes(CompressedImage.FromString(data).data)


def _decode_png(png: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return np.zeros((0, 0, 3), np.uint8) if img is None else img[:, :, ::-1].copy()
