"""MCAP topics, their schemas, and the conversion of every event to and from its message.

One module owns the wire format so the writer (``mcap_sink``) and the reader (``reader``) cannot
drift apart. Three encodings are used (see docs/recording.md):

* raw skin frames: protobuf ``touch_emotion.SkinFrame`` (compact binary, schema published in the
  MCAP schema record as a FileDescriptorSet), values as uint8 when that is lossless, else float32 LE;
* the face image and the human-readable log: Foxglove well-known protobuf schemas
  (``foxglove.CompressedImage``, ``foxglove.Log``) so Foxglove and ``rerun mcap convert`` show them;
* every low-rate event: JSON with a JSON Schema (``touch_emotion.<Event>``).

MCAP ``log_time`` is the event's source time ``t`` in ns (clamped at 0); ``publish_time`` is the
wall-clock time in ns (frames: ``t_receive``).
"""
from __future__ import annotations

import json
import math
from dataclasses import fields
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from face_renderer.events import FaceChange
from perception.constants import TOUCH_CLASSES
from perception.events import BadFrame, Contact, Decision, PosteriorUpdate, SkinFrame, StreamGap
from sessions.events import OperatorNote, SessionEnd, SessionStart, TrialEnd, TrialStart

SCHEMA_VERSION = 1

# --- topics -------------------------------------------------------------------------------------
def frame_topic(part: str) -> str:
    """Topic of the raw frames of one skin part."""
    return f"/skin/{part}/raw"


TOPIC_CONTACT = "/perception/contacts"
TOPIC_POSTERIOR = "/perception/posterior"
TOPIC_DECISION = "/action/decision"
TOPIC_FACE_IMAGE = "/environment/face"
TOPIC_FACE_INFO = "/environment/face/info"
TOPIC_TRIAL_START = "/protocol/trial_start"
TOPIC_TRIAL_END = "/protocol/trial_end"
TOPIC_SESSION_START = "/protocol/session_start"
TOPIC_SESSION_END = "/protocol/session_end"
TOPIC_NOTE = "/annotations/notes"
TOPIC_GAP = "/diagnostics/stream_gaps"
TOPIC_BAD_FRAME = "/diagnostics/bad_frames"
TOPIC_LOG = "/log"

# --- raw frames: protobuf touch_emotion.SkinFrame ----------------------------------------------
ENCODING_FLOAT32_LE = 0
ENCODING_UINT8 = 1

SKIN_FRAME_PROTO = """\
syntax = "proto3";
package touch_emotion;
// One frame of one iCub skin part as received (a *_comp port vector).
message SkinFrame {
  enum Encoding { FLOAT32_LE = 0; UINT8 = 1; }
  string part = 1;        // skin part name, e.g. "left_upper_arm"
  int64 seq = 2;          // source sequence number (Rerun `frame` timeline)
  double t = 3;           // source time, s
  double t_receive = 4;   // receive time, s since the Unix epoch
  Encoding encoding = 5;  // UINT8 when every value is an integer in 0..255 (lossless), else FLOAT32_LE
  uint32 count = 6;       // number of values as received (may differ from the port length: see flag)
  bytes values = 7;       // count values in `encoding`, little-endian
  string flag = 8;        // empty for a good frame; otherwise why the recorder flagged it
}
"""


def _skin_frame_file() -> descriptor_pb2.FileDescriptorProto:
    f = descriptor_pb2.FileDescriptorProto(name="touch_emotion/skin_frame.proto", package="touch_emotion",
                                           syntax="proto3")
    m = f.message_type.add(name="SkinFrame")
    enum = m.enum_type.add(name="Encoding")
    enum.value.add(name="FLOAT32_LE", number=ENCODING_FLOAT32_LE)
    enum.value.add(name="UINT8", number=ENCODING_UINT8)
    F = descriptor_pb2.FieldDescriptorProto
    spec = [
        ("part", 1, F.TYPE_STRING, None), ("seq", 2, F.TYPE_INT64, None), ("t", 3, F.TYPE_DOUBLE, None),
        ("t_receive", 4, F.TYPE_DOUBLE, None), ("encoding", 5, F.TYPE_ENUM, ".touch_emotion.SkinFrame.Encoding"),
        ("count", 6, F.TYPE_UINT32, None), ("values", 7, F.TYPE_BYTES, None), ("flag", 8, F.TYPE_STRING, None),
    ]
    for name, number, typ, type_name in spec:
        fld = m.field.add(name=name, number=number, type=typ, label=F.LABEL_OPTIONAL)
        if type_name:
            fld.type_name = type_name
    return f


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_skin_frame_file())
SkinFrameMessage = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.SkinFrame"))
SKIN_FRAME_SCHEMA_NAME = "touch_emotion.SkinFrame"


def skin_frame_descriptor_set() -> bytes:
    """The FileDescriptorSet of ``touch_emotion.SkinFrame`` (the MCAP schema data)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_skin_frame_file())
    return fds.SerializeToString()


def encode_frame(frame: SkinFrame, values: np.ndarray, flag: str = "") -> bytes:
    """Serialise ``frame`` with ``values`` (float32 1-D, as received) to ``touch_emotion.SkinFrame``."""
    with np.errstate(invalid="ignore"):  # NaN/inf/out-of-range frames are kept as float32 below
        u8 = values.astype(np.uint8)
    if values.size and np.array_equal(u8, values):
        enc, payload = ENCODING_UINT8, u8.tobytes()
    else:
        enc, payload = ENCODING_FLOAT32_LE, values.astype("<f4", copy=False).tobytes()
    msg = SkinFrameMessage(part=str(frame.part), seq=_int(frame.seq), t=_float(frame.t),
                           t_receive=_float(frame.t_receive), encoding=enc, count=int(values.size),
                           values=payload, flag=flag)
    return msg.SerializeToString()


def decode_frame(data: bytes) -> tuple[SkinFrame, str]:
    """Inverse of :func:`encode_frame`: the frame (values float32, read-only) and its flag."""
    msg = SkinFrameMessage.FromString(data)
    if msg.encoding == ENCODING_UINT8:
        values = np.frombuffer(msg.values, np.uint8).astype(np.float32)
    else:
        values = np.frombuffer(msg.values, "<f4").astype(np.float32)
    values.setflags(write=False)
    return SkinFrame(part=msg.part, seq=msg.seq, t=msg.t, t_receive=msg.t_receive, values=values), msg.flag


def _int(x: Any) -> int:
    try:
        return int(x)
    except (TypeError, ValueError, OverflowError):
        return -1


def _float(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


# --- JSON helpers -------------------------------------------------------------------------------
def jsonable(x: Any) -> Any:
    """``x`` as plain JSON types; non-finite floats become the strings "NaN", "Infinity", "-Infinity"."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if math.isfinite(f):
            return f
        return "NaN" if math.isnan(f) else ("Infinity" if f > 0 else "-Infinity")
    if x is None or isinstance(x, str):
        return x
    return str(x)


_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def unfloat(x: Any) -> Any:
    """Inverse of the non-finite mapping of :func:`jsonable` (recursively, for numbers only)."""
    if isinstance(x, list):
        return [unfloat(v) for v in x]
    if isinstance(x, str) and x in _NONFINITE:
        return _NONFINITE[x]
    return x


def dumps(obj: dict[str, Any]) -> bytes:
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


# --- JSON Schemas -------------------------------------------------------------------------------
_NUM = {"type": ["number", "string"], "description": "number; non-finite as \"NaN\"/\"Infinity\"/\"-Infinity\""}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_NSTR = {"type": ["string", "null"]}
_VEC = {"type": "array", "items": _NUM}


def _obj(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": description,
            "type": "object", "properties": props, "required": sorted(props)}


_CONTACT_PROPS = {"part": _STR, "index": _INT, "t_start": _NUM, "t_end": _NUM, "seq_start": _INT, "seq_end": _INT,
                  "pressure": _NUM, "duration": _NUM, "peak": _NUM, "area": _INT,
                  "centroid": {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2},
                  "truncated": _BOOL}
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "Contact": _obj("touch_emotion.Contact", "One segmented contact with its features (perception.events.Contact)",
                    _CONTACT_PROPS),
    "PosteriorUpdate": _obj("touch_emotion.PosteriorUpdate",
                            "One recursive Bayes step; vectors in TOUCH_CLASSES order (channel metadata 'classes')",
                            {"trial": _INT, "step": _INT, "contact_index": _INT, "t": _NUM,
                             "log_likelihood": _VEC, "prior": _VEC, "posterior": _VEC}),
    "Decision": _obj("touch_emotion.Decision",
                     "A trial's decision (perception.events.Decision) plus the instructed touch and correctness",
                     {"trial": _INT, "t": _NUM, "touch": _NSTR, "confidence": _NUM, "contacts_used": _INT,
                      "threshold": _NUM, "forced": _BOOL, "posterior": _VEC, "instructed": _NSTR,
                      "correct": {"type": ["boolean", "null"]}}),
    "FaceChange": _obj("touch_emotion.FaceChange",
                       "Face shown (image on /environment/face with the same MCAP sequence number)",
                       {"t": _NUM, "trial": {"type": ["integer", "null"]}, "emotion": _STR, "expression": _STR,
                        "leb": _INT, "reb": _INT, "mou": _INT, "eli": _INT,
                        "commands": {"type": "array", "items": _STR}, "width": _INT, "height": _INT}),
    "TrialStart": _obj("touch_emotion.TrialStart", "A trial began", {"trial": _INT, "instructed": _NSTR,
                                                                     "threshold": _NUM, "t": _NUM, "seq": _INT}),
    "TrialEnd": _obj("touch_emotion.TrialEnd", "A trial ended with its outcome (same fields as trials.jsonl)",
                     {"trial": _INT, "instructed": _NSTR, "decided": _NSTR, "emotion": _STR,
                      "correct": {"type": ["boolean", "null"]}, "forced": _BOOL, "confidence": _NUM,
                      "contacts_used": _INT, "threshold": _NUM, "t_start": _NUM, "t": _NUM, "seq_start": _INT,
                      "seq_end": _INT, "posteriors": {"type": "array", "items": _VEC},
                      "contacts": {"type": "array", "items": {"type": "object"}}}),
    "SessionStart": _obj("touch_emotion.SessionStart", "A session began or was resumed",
                         {"session_id": _STR, "t_wall": _NUM, "metadata": {"type": "object"}, "resumed": _BOOL}),
    "SessionEnd": _obj("touch_emotion.SessionEnd", "A session ended",
                       {"t": _NUM, "t_wall": _NUM, "status": _STR, "trials_completed": _INT}),
    "OperatorNote": _obj("touch_emotion.OperatorNote", "A note by the operator or the system",
                         {"t": _NUM, "text": _STR, "author": _STR}),
    "StreamGap": _obj("touch_emotion.StreamGap", "Frames lost in a live stream",
                      {"part": _STR, "seq_before": _INT, "seq_after": _INT, "missing": _INT, "t": _NUM,
                       "reason": _STR}),
    "BadFrame": _obj("touch_emotion.BadFrame", "A frame that sensation rejected (the frame itself is on the "
                     "part's raw topic)", {"part": _STR, "seq": _INT, "t": _NUM, "reason": _STR}),
}

#: event class -> (topic, JSON schema key) for the JSON-encoded events
JSON_TOPICS: dict[type, tuple[str, str]] = {
    Contact: (TOPIC_CONTACT, "Contact"),
    PosteriorUpdate: (TOPIC_POSTERIOR, "PosteriorUpdate"),
    Decision: (TOPIC_DECISION, "Decision"),
    FaceChange: (TOPIC_FACE_INFO, "FaceChange"),
    TrialStart: (TOPIC_TRIAL_START, "TrialStart"),
    TrialEnd: (TOPIC_TRIAL_END, "TrialEnd"),
    SessionStart: (TOPIC_SESSION_START, "SessionStart"),
    SessionEnd: (TOPIC_SESSION_END, "SessionEnd"),
    OperatorNote: (TOPIC_NOTE, "OperatorNote"),
    StreamGap: (TOPIC_GAP, "StreamGap"),
    BadFrame: (TOPIC_BAD_FRAME, "BadFrame"),
}
TOPIC_TO_CLASS: dict[str, type] = {topic: cls for cls, (topic, _) in JSON_TOPICS.items()}


# --- event <-> JSON dict ------------------------------------------------------------------------
def contact_dict(c: Contact) -> dict[str, Any]:
    return {"part": c.part, "index": c.index, "t_start": c.t_start, "t_end": c.t_end, "seq_start": c.seq_start,
            "seq_end": c.seq_end, "pressure": c.pressure, "duration": c.duration, "peak": c.peak, "area": c.area,
            "centroid": np.asarray(c.centroid, dtype=float).reshape(-1)[:2].tolist(), "truncated": bool(c.truncated)}


def event_dict(event: Any) -> dict[str, Any]:
    """The JSON object of a JSON-encoded event (all dataclass fields, arrays as lists)."""
    if isinstance(event, Contact):
        return contact_dict(event)
    if isinstance(event, FaceChange):
        d = {f.name: getattr(event, f.name) for f in fields(event) if f.name not in ("image", "png")}
        d["commands"] = list(event.commands)
        shape = np.shape(event.image)
        d["height"], d["width"] = (int(shape[0]), int(shape[1])) if len(shape) >= 2 else (0, 0)
        return d
    if isinstance(event, TrialEnd):
        d = {f.name: getattr(event, f.name) for f in fields(event)}
        d["posteriors"] = np.asarray(event.posteriors, dtype=float).reshape(-1, len(TOUCH_CLASSES)).tolist() \
            if np.size(event.posteriors) else []
        d["contacts"] = [dict(c) for c in event.contacts]
        return d
    return {f.name: getattr(event, f.name) for f in fields(event)}


def _arr(x: Any) -> np.ndarray:
    return np.asarray(unfloat(x), dtype=np.float64)


def event_from_dict(cls: type, d: dict[str, Any], image: np.ndarray | None = None, png: bytes = b"") -> Any:
    """Rebuild an event of class ``cls`` from its JSON object (extra keys are ignored)."""
    d = {k: unfloat(v) for k, v in d.items()}
    if cls is Contact:
        d["centroid"] = _arr(d["centroid"])
    elif cls is PosteriorUpdate:
        for k in ("log_likelihood", "prior", "posterior"):
            d[k] = _arr(d[k])
    elif cls is Decision:
        d["posterior"] = _arr(d["posterior"])
    elif cls is TrialEnd:
        d["posteriors"] = _arr(d["posteriors"]).reshape(-1, len(TOUCH_CLASSES))
        d["contacts"] = tuple({k: unfloat(v) for k, v in c.items()} for c in d["contacts"])
    elif cls is FaceChange:
        d["commands"] = tuple(d["commands"])
        d["image"] = image if image is not None else np.zeros((0, 0, 3), np.uint8)
        d["png"] = png
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in names})
