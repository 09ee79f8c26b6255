"""The MCAP side of the recorder: one ``session[.resume-n].mcap`` per segment.

Chunks are bounded (``chunk_size``, default 256 KiB uncompressed, zstd) and closed at every trial
end, so a killed process loses only the chunk in progress (never a completed trial). A chunk is
also closed early, by ``close_chunk_if_due`` once frame blocks have brought it to 3/4 of the bound:
the recorder calls it on a frame of its choice, so that compressing the chunk (~1-2 ms for
256 KiB) does not fall on the contact, decision or face events that follow a deciding frame (the
small events between two frame blocks never reach the bound). Metadata and
attachments are written at open, outside chunks, so they survive a crash too.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from perception.constants import SKIN_PART_SIZES, TOUCH_CLASSES
from perception.layout import layout_to_dict, part_size

from .json_encoding import dumps, jsonable
from .plot_messages import plot_descriptor_set
from . import schemas as S
from .skin_frames import SKIN_FRAMES_SCHEMA_NAME, encode_frames, skin_frames_descriptor_set
from .topics import (
    TOPIC_FACE_AT_TRIAL_END,
    TOPIC_FACE_IMAGE,
    TOPIC_HEATMAP,
    TOPIC_LOG,
    TOPIC_PLOT_DECISION,
    TOPIC_PLOT_POSTERIOR,
    TOPIC_PLOT_TRIAL,
    frame_topic,
)
from .heatmap import ENCODING as HEATMAP_ENCODING
from .heatmap import HEATMAP_HZ, IDLE_HZ

LOG_LEVEL = {"debug": Log.DEBUG, "info": Log.INFO, "warning": Log.WARNING, "error": Log.ERROR}
PROFILE = ""  # custom profile (not ros1/ros2)
#: Bytes a message record adds to a chunk besides its data (opcode, length, channel, sequence, times).
_MESSAGE_OVERHEAD = 31


def to_ns(t: float) -> int:
    """Seconds -> MCAP nanoseconds (non-finite or negative times clamp to 0)."""
    if not math.isfinite(t) or t <= 0:
        return 0
    return int(round(t * 1e9))


def _stamp_ns(msg_ts, ns: int) -> None:
    msg_ts.seconds, msg_ts.nanos = divmod(int(ns), 1_000_000_000)


class McapSink:
    """Writes events to one MCAP segment.

    Args:
        path: the ``.mcap`` file to create (overwritten).
        parts: skin parts whose raw-frame channels are registered up front (others on first use).
        metadata: session metadata, written as the MCAP metadata record ``session`` (values as JSON text).
        recorder_info: written as the metadata record ``recorder``.
        model_file: ``(name, bytes)`` of the touch model file, written as an attachment.
        chunk_size: uncompressed chunk bound in bytes.
        live: optional ``foxglove_live.FoxgloveLive``: every channel and message is mirrored to it.
    """

    def __init__(
        self,
        path: Path,
        parts: tuple[str, ...],
        metadata: dict[str, Any],
        recorder_info: dict[str, Any],
        model_file: tuple[str, bytes] | None = None,
        chunk_size: int = 256 * 1024,
        live: Any = None,
    ):
        self.path = path
        self._live = live
        self._schemas: dict[int, tuple[str, str, bytes]] = {}
        self._live_channels: dict[int, Any] = {}
        self._f = open(path, "wb")
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._chunk_bytes = 0  # message bytes in the chunk in progress (as counted here)
        self._early_close = (3 * chunk_size) // 4
        self._w.start(profile=PROFILE, library=f"touch-emotion recorder (schema v{S.SCHEMA_VERSION})")
        self._frame_schema = self._schema(
            SKIN_FRAMES_SCHEMA_NAME, SchemaEncoding.Protobuf, skin_frames_descriptor_set()
        )
        self._frame_channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        for part in parts:
            self._frame_channel(part)
        self._json_channels: dict[type, int] = {}
        for cls in S.JSON_TOPICS:
            if cls not in S.LAZY_TOPICS:
                self._json_channel(cls)
        face_schema = self._proto_schema(CompressedImage)
        self._face_channel = self._channel(TOPIC_FACE_IMAGE, MessageEncoding.Protobuf, face_schema)
        self._face_end_channel = self._channel(TOPIC_FACE_AT_TRIAL_END, MessageEncoding.Protobuf, face_schema)
        self._heatmap_channel = self._channel(
            TOPIC_HEATMAP,
            MessageEncoding.Protobuf,
            self._proto_schema(RawImage),
            {"encoding": HEATMAP_ENCODING, "rate_hz": f"{HEATMAP_HZ:g} (idle: {IDLE_HZ:g})"},
        )
        plot_data = plot_descriptor_set()
        self._plot_channels = {}
        for topic, name in (
            (TOPIC_PLOT_POSTERIOR, "Posterior"),
            (TOPIC_PLOT_DECISION, "Decision"),
            (TOPIC_PLOT_TRIAL, "Trial"),
        ):
            sid = self._schema(f"touch_emotion.plot.{name}", SchemaEncoding.Protobuf, plot_data)
            self._plot_channels[topic] = self._channel(topic, MessageEncoding.Protobuf, sid)
        self._log_channel = self._channel(TOPIC_LOG, MessageEncoding.Protobuf, self._proto_schema(Log))
        now = time.time_ns()
        self.metadata("session", metadata)
        self._w.add_metadata("recorder", {k: str(v) for k, v in recorder_info.items()})
        if model_file is not None:
            name, data = model_file
            self._w.add_attachment(create_time=now, log_time=now, name=name, media_type="application/json", data=data)
        self._f.flush()
        self.closed = False
        #: Added to an event's source time for its MCAP log time, s (see schemas: the session's
        #: wall-clock start for a session clock, 0 for an epoch clock); set by the recorder.
        self.log_time_offset_s = 0.0
        self._offset_ns = 0

    def set_clock(self, offset_s: float, t_origin: float) -> None:
        """Log times from now on are ``t + offset_s``; also written as the metadata record ``clock``."""
        self.log_time_offset_s = float(offset_s)
        self._offset_ns = to_ns(self.log_time_offset_s)
        self._w.add_metadata(
            "clock",
            {
                "log_time": "source time t + offset_s (wall clock of the session start)",
                "offset_s": repr(float(offset_s)),
                "t_origin": repr(float(t_origin)),
            },
        )

    def _ns(self, t: float) -> int:
        # in integer ns, so that log_time - offset is exactly to_ns(t) (a float sum at ~1.8e9 s
        # would round by hundreds of ns and move an event across a reader's window bound)
        return to_ns(t) + self._offset_ns

    def _json_channel(self, cls: type) -> int:
        ch = self._json_channels.get(cls)
        if ch is None:
            topic, key = S.JSON_TOPICS[cls]
            sid = self._schema(
                S.JSON_SCHEMAS[key]["title"], SchemaEncoding.JSONSchema, json.dumps(S.JSON_SCHEMAS[key]).encode()
            )
            ch = self._json_channels[cls] = self._channel(
                topic, MessageEncoding.JSON, sid, metadata={"classes": json.dumps(list(TOUCH_CLASSES))}
            )
        return ch

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        """A metadata record (values as text; non-strings as JSON)."""
        self._w.add_metadata(
            name, {str(k): v if isinstance(v, str) else json.dumps(jsonable(v)) for k, v in data.items()}
        )

    # -- channels ---------------------------------------------------------------------------------
    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._w.register_schema(name, encoding, data)
        self._schemas[sid] = (name, encoding, data)
        return sid

    def _proto_schema(self, message_class: Any) -> int:
        return self._schema(
            message_class.DESCRIPTOR.full_name,
            SchemaEncoding.Protobuf,
            build_file_descriptor_set(message_class=message_class).SerializeToString(),
        )

    def _channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None
    ) -> int:
        ch = self._w.register_channel(topic, message_encoding, schema_id, metadata or {})
        if self._live is not None:
            name, encoding, data = self._schemas[schema_id]
            self._live_channels[ch] = self._live.channel(topic, message_encoding, name, encoding, data, metadata)
        return ch

    def _frame_channel(self, part: str) -> int:
        ch = self._frame_channels.get(part)
        if ch is None:
            meta = {"part": part, "port_length": str(part_size(part) or "unknown")}
            if part_size(part) is not None and part not in SKIN_PART_SIZES:
                meta["layout"] = json.dumps(layout_to_dict(part))  # the array's taxel positions travel with its topic
            ch = self._channel(frame_topic(part), MessageEncoding.Protobuf, self._frame_schema, meta)
            self._frame_channels[part] = ch
        return ch

    def _add(self, ch: int, log_time: int, sequence: int, data: bytes) -> None:
        # publish_time = log_time: both on the session's wall clock, so both are ordered per channel
        self._w.add_message(ch, log_time=log_time, publish_time=log_time, sequence=sequence, data=data)
        if self._live is not None:
            self._live.send(self._live_channels[ch], data, log_time)
        self._chunk_bytes += len(data) + _MESSAGE_OVERHEAD

    def _next_seq(self, ch: int) -> int:
        n = self._seq.get(ch, 0)
        self._seq[ch] = n + 1
        return n

    # -- writing ----------------------------------------------------------------------------------
    def frames(
        self,
        part: str,
        seq: np.ndarray,
        t: np.ndarray,
        t_receive: np.ndarray,
        values: np.ndarray,
        flag: str = "",
        log_t: float | None = None,
    ) -> None:
        """A block of consecutive raw frames of one part, as received (``flag``: why a one-frame block
        is suspect; ``log_t``: the MCAP time to file it at when its own time is unusable)."""
        part = part if isinstance(part, str) and part else "unknown"
        ch = self._frame_channel(part)
        self._add(
            ch,
            self._ns(float(t[0]) if log_t is None else log_t),
            self._next_seq(ch),
            encode_frames(part, seq, t, t_receive, values, flag),
        )

    def event(self, event: Any, t: float, extra: dict[str, Any] | None = None) -> int:
        """A JSON-encoded event; returns the MCAP sequence number used on its channel."""
        ch = self._json_channel(type(event))
        d = S.event_dict(event)
        if extra:
            d.update(extra)
        seq = self._next_seq(ch)
        self._add(ch, self._ns(t), seq, dumps(d))
        return seq

    def face_image(self, png: bytes, t: float, sequence: int, at_trial_end: bool = False) -> None:
        """The face PNG (``at_trial_end``: the face shown when a trial ended, on its own topic)."""
        msg = CompressedImage(frame_id="face", format="png", data=bytes(png))
        _stamp_ns(msg.timestamp, self._ns(t))
        ch = self._face_end_channel if at_trial_end else self._face_channel
        self._add(ch, self._ns(t), self._next_seq(ch) if at_trial_end else sequence, msg.SerializeToString())

    def heatmap(self, image: np.ndarray, t: float) -> None:
        """A ``(height, width)`` mono8 heat map of the skin (``recorder.heatmap``)."""
        h, w = image.shape[:2]
        msg = RawImage(frame_id="skin", width=w, height=h, encoding=HEATMAP_ENCODING, step=w, data=image.tobytes())
        _stamp_ns(msg.timestamp, self._ns(t))
        self._add(self._heatmap_channel, self._ns(t), self._next_seq(self._heatmap_channel), msg.SerializeToString())

    def plot(self, topic: str, data: bytes, t: float) -> None:
        """A plot message (``plot_messages.plot_*``) on one of the ``/plot/*`` topics."""
        ch = self._plot_channels[topic]
        self._add(ch, self._ns(t), self._next_seq(ch), data)

    def log(self, text: str, level: str, name: str, t: float) -> None:
        msg = Log(level=LOG_LEVEL[level], message=text, name=name)
        _stamp_ns(msg.timestamp, self._ns(t))
        self._add(self._log_channel, self._ns(t), self._next_seq(self._log_channel), msg.SerializeToString())

    @property
    def chunk_due(self) -> bool:
        """The chunk in progress has reached 3/4 of its bound."""
        return self._chunk_bytes >= self._early_close

    def close_chunk_if_due(self) -> bool:
        """Close the chunk in progress if it has reached 3/4 of its bound (True when closed)."""
        if self._chunk_bytes < self._early_close:
            return False
        self._w.flush()
        self._chunk_bytes = 0
        return True

    def checkpoint(self, fsync: bool = True) -> None:
        """Close the chunk in progress and push it to disk (a trial boundary)."""
        self._w.flush()
        self._chunk_bytes = 0
        if fsync:
            os.fsync(self._f.fileno())

    def abandon(self) -> None:
        """Close the file without the summary section (what a killed process leaves)."""
        if not self.closed:
            self.closed = True
            self._f.close()

    def close(self, summary: dict[str, Any] | None = None) -> None:
        """Write the closing metadata, the summary section and the footer."""
        if self.closed:
            return
        self.closed = True
        try:
            if summary:
                self._w.add_metadata("session_end", {k: str(v) for k, v in summary.items()})
            self._w.finish()
            self._f.flush()
            os.fsync(self._f.fileno())
        finally:
            self._f.close()
