"""MCAP topics, their schemas, and the conversion of every event to and from its message.

One module owns the wire format so the writer (``mcap_sink``) and the reader (``reader``) cannot
drift apart. Three encodings are used (see docs/recording.md):

* raw skin frames: protobuf ``touch_emotion.SkinFrames`` (compact binary, schema published in the
  MCAP schema record as a FileDescriptorSet), blocks of up to 50 consecutive frames (1 s) of one
  part, values as uint8 when that is lossless, else float32 LE; a flagged frame is a block of one;
* the face image and the human-readable log: Foxglove well-known protobuf schemas
  (``foxglove.CompressedImage``, ``foxglove.Log``) so Foxglove and ``rerun mcap convert`` show them;
* every low-rate event: JSON with a JSON Schema (``touch_emotion.<Event>``).

MCAP ``log_time`` (= ``publish_time``) is on the wall clock of the session's start: an event at
source time ``t`` is logged at ``t + offset`` (ns), where ``offset`` is the wall time the session
started for a session clock that starts near 0 (simulated or recorded sources), and 0 for a live
epoch clock, so the file lines up with video and other wall-clock streams. The offset is in
``session.json`` (``mcap_log_time_offset_s``) and the MCAP metadata record ``clock``; every
message keeps its source time ``t`` as a field. Files written before (no offset recorded) have
``log_time`` = ``t``, and the reader reads both.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from perception.constants import TOUCH_CLASSES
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
#: The operator's live labels of what the participant does (perception.events.OperatorLabel).
TOPIC_LABEL = "/annotations/labels"
TOPIC_GAP = "/diagnostics/stream_gaps"
TOPIC_BAD_FRAME = "/diagnostics/bad_frames"
TOPIC_MODEL_UPDATE = "/perception/model_update"
TOPIC_LOG = "/log"
#: The skin as a heat-map image (foxglove.RawImage mono8, recorder.heatmap), HEATMAP_HZ of source time.
TOPIC_HEATMAP = "/skin/heatmap"
#: The face shown at each trial end (foxglove.CompressedImage), besides the changes on TOPIC_FACE_IMAGE.
TOPIC_FACE_AT_TRIAL_END = "/environment/face/trial_end"
#: Flat protobuf views of the posterior, decision and trial events, one numeric field per value, for
#: plotting by field in Foxglove and as decoded fields after ``rerun mcap convert`` (the JSON topics
#: above stay the events' record, read back by the recorder's reader).
TOPIC_PLOT_POSTERIOR = "/plot/posterior"
TOPIC_PLOT_DECISION = "/plot/decision"
TOPIC_PLOT_TRIAL = "/plot/trial"

# --- raw frames: protobuf touch_emotion.SkinFrames ---------------------------------------------
ENCODING_FLOAT32_LE = 0
ENCODING_UINT8 = 1
#: A block holds at most this many consecutive frames of one part, spanning at most BLOCK_MAX_SPAN_S.
BLOCK_MAX_FRAMES = 50
BLOCK_MAX_SPAN_S = 1.0

SKIN_FRAMES_PROTO = """\
syntax = "proto3";
package touch_emotion;
// A block of consecutive frames of one iCub skin part, as received (*_comp port vectors).
// MCAP log_time = t of the first frame (ns); a block spans at most 50 frames and 1 s.
message SkinFrames {
  enum Encoding { FLOAT32_LE = 0; UINT8 = 1; }
  string part = 1;                // skin part name, e.g. "left_upper_arm"
  repeated int64 seq = 2;         // per frame: source sequence number (Rerun `frame` timeline)
  repeated double t = 3;          // per frame: source time, s
  repeated double t_receive = 4;  // per frame: receive time, s since the Unix epoch
  Encoding encoding = 5;          // UINT8 when every value is an integer in 0..255 (lossless), else FLOAT32_LE
  uint32 count = 6;               // values per frame (as received)
  bytes values = 7;               // frames x count values, row-major, little-endian
  string flag = 8;                // empty for good frames; else the block is one frame the recorder flagged, and why
}
"""


def _skin_frames_file() -> descriptor_pb2.FileDescriptorProto:
    f = descriptor_pb2.FileDescriptorProto(
        name="touch_emotion/skin_frames.proto", package="touch_emotion", syntax="proto3"
    )
    m = f.message_type.add(name="SkinFrames")
    enum = m.enum_type.add(name="Encoding")
    enum.value.add(name="FLOAT32_LE", number=ENCODING_FLOAT32_LE)
    enum.value.add(name="UINT8", number=ENCODING_UINT8)
    F = descriptor_pb2.FieldDescriptorProto
    spec = [
        ("part", 1, F.TYPE_STRING, F.LABEL_OPTIONAL, None),
        ("seq", 2, F.TYPE_INT64, F.LABEL_REPEATED, None),
        ("t", 3, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
        ("t_receive", 4, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
        ("encoding", 5, F.TYPE_ENUM, F.LABEL_OPTIONAL, ".touch_emotion.SkinFrames.Encoding"),
        ("count", 6, F.TYPE_UINT32, F.LABEL_OPTIONAL, None),
        ("values", 7, F.TYPE_BYTES, F.LABEL_OPTIONAL, None),
        ("flag", 8, F.TYPE_STRING, F.LABEL_OPTIONAL, None),
    ]
    for name, number, typ, label, type_name in spec:
        fld = m.field.add(name=name, number=number, type=typ, label=label)
        if type_name:
            fld.type_name = type_name
    return f


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_skin_frames_file())
SkinFramesMessage = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.SkinFrames"))
SKIN_FRAMES_SCHEMA_NAME = "touch_emotion.SkinFrames"


def skin_frames_descriptor_set() -> bytes:
    """The FileDescriptorSet of ``touch_emotion.SkinFrames`` (the MCAP schema data)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_skin_frames_file())
    return fds.SerializeToString()


# --- plot messages: protobuf touch_emotion.plot.{Posterior,Decision,Trial} ---------------------
#: Outcome codes of the plot messages' ``correct`` field (a plot needs a number, not a null).
CORRECT_CODE = {True: 1, False: 0, None: -1}


def _plot_file() -> descriptor_pb2.FileDescriptorProto:
    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(
        name="touch_emotion/plot.proto", package="touch_emotion.plot", syntax="proto3"
    )
    specs = {
        "Posterior": [("trial", F.TYPE_INT32), ("contact_index", F.TYPE_INT32), ("step", F.TYPE_INT32)]
        + [(c, F.TYPE_DOUBLE) for c in TOUCH_CLASSES]
        + [("max", F.TYPE_DOUBLE), ("threshold", F.TYPE_DOUBLE), ("t", F.TYPE_DOUBLE)],
        "Decision": [
            ("trial", F.TYPE_INT32),
            ("touch", F.TYPE_STRING),
            ("confidence", F.TYPE_DOUBLE),
            ("contacts_used", F.TYPE_INT32),
            ("threshold", F.TYPE_DOUBLE),
            ("forced", F.TYPE_BOOL),
            ("instructed", F.TYPE_STRING),
            ("correct", F.TYPE_INT32),
            ("t", F.TYPE_DOUBLE),
        ],
        "Trial": [
            ("trial", F.TYPE_INT32),
            ("phase", F.TYPE_STRING),
            ("instructed", F.TYPE_STRING),
            ("decided", F.TYPE_STRING),
            ("emotion", F.TYPE_STRING),
            ("threshold", F.TYPE_DOUBLE),
            ("correct", F.TYPE_INT32),
            ("forced", F.TYPE_BOOL),
            ("contacts_used", F.TYPE_INT32),
            ("duration_s", F.TYPE_DOUBLE),
            ("t", F.TYPE_DOUBLE),
        ],
    }
    for name, fields in specs.items():
        m = f.message_type.add(name=name)
        for number, (field, typ) in enumerate(fields, start=1):
            m.field.add(name=field, number=number, type=typ, label=F.LABEL_OPTIONAL)
    return f


_POOL.Add(_plot_file())
PlotPosterior = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Posterior"))
PlotDecision = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Decision"))
PlotTrial = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Trial"))


def plot_descriptor_set() -> bytes:
    """The FileDescriptorSet of the plot messages (the MCAP schema data of each plot topic)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_plot_file())
    return fds.SerializeToString()


def _f(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def plot_posterior(u: PosteriorUpdate, threshold: float | None) -> bytes:
    post = np.asarray(u.posterior, dtype=float).reshape(-1)
    values = {c: float(p) for c, p in zip(TOUCH_CLASSES, post)}
    return PlotPosterior(
        trial=int(u.trial),
        contact_index=int(u.contact_index),
        step=int(u.step),
        max=float(post.max()) if post.size else math.nan,
        threshold=math.nan if threshold is None else float(threshold),
        t=_f(u.t),
        **values,
    ).SerializeToString()


def plot_decision(d: Decision, instructed: str | None, correct: bool | None) -> bytes:
    return PlotDecision(
        trial=int(d.trial),
        touch=d.touch or "undecided",
        confidence=_f(d.confidence),
        contacts_used=int(d.contacts_used),
        threshold=_f(d.threshold),
        forced=bool(d.forced),
        instructed=instructed or "none",
        correct=CORRECT_CODE[correct],
        t=_f(d.t),
    ).SerializeToString()


def plot_trial_start(e: TrialStart) -> bytes:
    return PlotTrial(
        trial=int(e.trial),
        phase="start",
        instructed=e.instructed or "none",
        threshold=_f(e.threshold),
        correct=-1,
        t=_f(e.t),
    ).SerializeToString()


def plot_trial_end(e: TrialEnd) -> bytes:
    return PlotTrial(
        trial=int(e.trial),
        phase="end",
        instructed=e.instructed or "none",
        decided=e.decided or "undecided",
        emotion=e.emotion or "",
        threshold=_f(e.threshold),
        correct=CORRECT_CODE[e.correct],
        forced=bool(e.forced),
        contacts_used=int(e.contacts_used),
        duration_s=_f(e.t) - _f(e.t_start),
        t=_f(e.t),
    ).SerializeToString()


def encode_frames(
    part: str, seq: np.ndarray, t: np.ndarray, t_receive: np.ndarray, values: np.ndarray, flag: str = ""
) -> bytes:
    """Serialise a block: ``values`` (frames, count) float32 as received, per-frame ``seq``/``t``/``t_receive``."""
    with np.errstate(invalid="ignore"):  # NaN/inf/out-of-range frames are kept as float32 below
        u8 = values.astype(np.uint8)
    if values.size and np.equal(u8, values).all():
        enc, payload = ENCODING_UINT8, u8.tobytes()
    else:
        enc, payload = ENCODING_FLOAT32_LE, values.astype("<f4", copy=False).tobytes()
    msg = SkinFramesMessage(
        part=str(part),
        seq=seq.tolist(),
        t=t.tolist(),
        t_receive=t_receive.tolist(),
        encoding=enc,
        count=int(values.shape[1]) if values.ndim == 2 else 0,
        values=payload,
        flag=flag,
    )
    return msg.SerializeToString()


def decode_frames(data: bytes) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """Inverse of :func:`encode_frames`: part, seq (N,), t (N,), t_receive (N,), values (N, count) float32, flag."""
    msg = SkinFramesMessage.FromString(data)
    n = len(msg.seq)
    dtype = np.uint8 if msg.encoding == ENCODING_UINT8 else np.dtype("<f4")
    values = np.frombuffer(msg.values, dtype).astype(np.float32).reshape(n, msg.count)
    values.setflags(write=False)
    return (
        msg.part,
        np.array(msg.seq, np.int64),
        np.array(msg.t, np.float64),
        np.array(msg.t_receive, np.float64),
        values,
        msg.flag,
    )


def frames_of_block(
    part: str, seq: np.ndarray, t: np.ndarray, t_receive: np.ndarray, values: np.ndarray
) -> list[SkinFrame]:
    """The SkinFrames of a decoded block (values are read-only views of the block)."""
    return [
        SkinFrame(part=part, seq=int(seq[i]), t=float(t[i]), t_receive=float(t_receive[i]), values=values[i])
        for i in range(len(seq))
    ]


def _int(x: Any) -> int:
    try:
        return int(x)
    except (TypeError, ValueError, OverflowError):
        return -1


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


def _json_default(x: Any) -> Any:
    """What ``jsonable`` makes of a value the json module cannot encode itself (numpy types, others)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return str(x)


def dumps(obj: dict[str, Any]) -> bytes:
    """``obj`` as compact JSON text, as ``jsonable`` maps it (non-finite numbers as strings)."""
    if _flat(obj):
        try:  # one pass in the C encoder (the per-event path); the mapping below for a non-finite number
            return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=_json_default).encode()
        except (ValueError, TypeError):
            pass
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


def _flat(obj: Any) -> bool:
    """A dict with text keys and no dict inside (where the json module's key handling and
    ``jsonable``'s could differ)."""
    if not isinstance(obj, dict):
        return False
    for k, v in obj.items():
        if (
            not isinstance(k, str)
            or isinstance(v, dict)
            or (isinstance(v, (list, tuple)) and any(isinstance(x, (dict, list, tuple)) for x in v))
        ):
            return False
    return True


# --- JSON Schemas -------------------------------------------------------------------------------
_NUM = {"type": ["number", "string"], "description": 'number; non-finite as "NaN"/"Infinity"/"-Infinity"'}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_NSTR = {"type": ["string", "null"]}
_VEC = {"type": "array", "items": _NUM}


def _obj(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": sorted(props),
    }


_CONTACT_PROPS = {
    "part": _STR,
    "index": _INT,
    "t_start": _NUM,
    "t_end": _NUM,
    "seq_start": _INT,
    "seq_end": _INT,
    "pressure": _NUM,
    "duration": _NUM,
    "peak": _NUM,
    "area": _INT,
    "centroid": {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2},
    "truncated": _BOOL,
    "area_mm2": _NUM,
    "mean_area_mm2": _NUM,
    "travel": _NUM,
    "speed": _NUM,
    "spread": _NUM,
    "peaks": _INT,
    "rise_time": _NUM,
    "fall_time": _NUM,
    "sustain": _NUM,
}
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "Contact": _obj(
        "touch_emotion.Contact", "One segmented contact with its features (perception.events.Contact)", _CONTACT_PROPS
    ),
    "PosteriorUpdate": _obj(
        "touch_emotion.PosteriorUpdate",
        "One recursive Bayes step; vectors in TOUCH_CLASSES order (channel metadata 'classes')",
        {
            "trial": _INT,
            "step": _INT,
            "contact_index": _INT,
            "t": _NUM,
            "log_likelihood": _VEC,
            "prior": _VEC,
            "posterior": _VEC,
        },
    ),
    "Decision": _obj(
        "touch_emotion.Decision",
        "A trial's decision (perception.events.Decision) plus the instructed touch and correctness",
        {
            "trial": _INT,
            "t": _NUM,
            "touch": _NSTR,
            "confidence": _NUM,
            "contacts_used": _INT,
            "threshold": _NUM,
            "forced": _BOOL,
            "posterior": _VEC,
            "instructed": _NSTR,
            "correct": {"type": ["boolean", "null"]},
        },
    ),
    "FaceChange": _obj(
        "touch_emotion.FaceChange",
        "Face shown (image on /environment/face with the same MCAP sequence number)",
        {
            "t": _NUM,
            "trial": {"type": ["integer", "null"]},
            "emotion": _STR,
            "expression": _STR,
            "leb": _INT,
            "reb": _INT,
            "mou": _INT,
            "eli": _INT,
            "commands": {"type": "array", "items": _STR},
            "width": _INT,
            "height": _INT,
        },
    ),
    "TrialStart": _obj(
        "touch_emotion.TrialStart",
        "A trial began",
        {"trial": _INT, "instructed": _NSTR, "threshold": _NUM, "t": _NUM, "seq": _INT},
    ),
    "TrialEnd": _obj(
        "touch_emotion.TrialEnd",
        "A trial ended with its outcome (same fields as trials.jsonl)",
        {
            "trial": _INT,
            "instructed": _NSTR,
            "decided": _NSTR,
            "emotion": _STR,
            "correct": {"type": ["boolean", "null"]},
            "forced": _BOOL,
            "confidence": _NUM,
            "contacts_used": _INT,
            "threshold": _NUM,
            "t_start": _NUM,
            "t": _NUM,
            "seq_start": _INT,
            "seq_end": _INT,
            "posteriors": {"type": "array", "items": _VEC},
            "contacts": {
                "type": "array",
                "items": {"type": "object", "properties": _CONTACT_PROPS, "required": sorted(_CONTACT_PROPS)},
            },
        },
    ),
    "SessionStart": _obj(
        "touch_emotion.SessionStart",
        "A session began or was resumed",
        {"session_id": _STR, "t_wall": _NUM, "metadata": {"type": "object"}, "resumed": _BOOL},
    ),
    "SessionEnd": _obj(
        "touch_emotion.SessionEnd",
        "A session ended",
        {"t": _NUM, "t_wall": _NUM, "status": _STR, "trials_completed": _INT},
    ),
    "OperatorNote": _obj(
        "touch_emotion.OperatorNote", "A note by the operator or the system", {"t": _NUM, "text": _STR, "author": _STR}
    ),
    "OperatorLabel": _obj(
        "touch_emotion.OperatorLabel",
        "The operator's live label of what the participant does, from t until the next label "
        "(a touch class, 'other', or 'none' when the touch is over)",
        {"t": _NUM, "label": _STR, "key": _STR, "author": _STR},
    ),
    "StreamGap": _obj(
        "touch_emotion.StreamGap",
        "Frames lost in a live stream",
        {"part": _STR, "seq_before": _INT, "seq_after": _INT, "missing": _INT, "t": _NUM, "reason": _STR},
    ),
    "ModelUpdate": _obj(
        "touch_emotion.ModelUpdate",
        "The participant's adapted touch model after learning one trial (perception.events."
        "ModelUpdate); arrays in the message's 'classes' order, kappa/nu null = infinite",
        {
            "trial": _INT,
            "t": _NUM,
            "version": _INT,
            "mode": _STR,
            "label": _STR,
            "contacts_learnt": _INT,
            "features": {"type": "array", "items": _STR},
            "classes": {"type": "array", "items": _STR},
            "means": {"type": "array", "items": _VEC},
            "covariances": {"type": "array", "items": {"type": "array", "items": _VEC}},
            "kappa": {"type": "array", "items": {"type": ["number", "null"]}},
            "nu": {"type": "array", "items": {"type": ["number", "null"]}},
            "n_adapted": {"type": "array", "items": _INT},
        },
    ),
    "BadFrame": _obj(
        "touch_emotion.BadFrame",
        "A frame that sensation rejected (the frame itself is on the part's raw topic)",
        {"part": _STR, "seq": _INT, "t": _NUM, "reason": _STR},
    ),
}

# optional (not in "required"): only a session that adapts (run --adapt) writes it
JSON_SCHEMAS["TrialEnd"]["properties"]["model_version"] = {
    "type": "integer",
    "description": "version of the adapted participant model that decided the trial (0 = trained)",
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
    ModelUpdate: (TOPIC_MODEL_UPDATE, "ModelUpdate"),
    OperatorLabel: (TOPIC_LABEL, "OperatorLabel"),
}
#: Channels registered at their first message only (a session that does not adapt, or that nobody
#: labelled live, has none, so its MCAP file is what it was before adaptation and live labels existed).
LAZY_TOPICS: frozenset[type] = frozenset({ModelUpdate, OperatorLabel})
TOPIC_TO_CLASS: dict[str, type] = {topic: cls for cls, (topic, _) in JSON_TOPICS.items()}


# --- event <-> JSON dict ------------------------------------------------------------------------
def event_dict(event: Any) -> dict[str, Any]:
    """The JSON object of a JSON-encoded event: the event's own ``to_dict()``."""
    return event.to_dict()


def event_from_dict(cls: type[Any], d: dict[str, Any], image: np.ndarray | None = None, png: bytes = b"") -> Any:
    """Rebuild an event of class ``cls`` from its JSON object (extra keys are ignored)."""
    if cls is FaceChange:
        return FaceChange.from_dict(d, image=image, png=png)
    return cls.from_dict(d)
