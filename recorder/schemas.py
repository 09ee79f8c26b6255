"""The JSON events on MCAP: each low-rate event's topic, its JSON Schema (``touch_emotion.<Event>``)
and its conversion to and from its JSON object.

The wire format is shared by the writer (``mcap_sink``) and the reader (``mcap_read``) so they cannot
drift apart; each encoding has one module that writes and reads it (see docs/recording.md):

* the topic names: ``topics``;
* raw skin frames: protobuf ``touch_emotion.SkinFrames``, ``skin_frames``;
* the flat ``/plot/*`` views: protobuf ``touch_emotion.plot.*``, ``plot_messages``;
* the face image and the human-readable log: Foxglove well-known protobuf schemas
  (``foxglove.CompressedImage``, ``foxglove.Log``) so Foxglove and ``rerun mcap convert`` show them;
* every low-rate event: JSON with a JSON Schema, here (values as ``json_encoding`` writes them).

MCAP ``log_time`` (= ``publish_time``) is on the wall clock of the session's start: an event at
source time ``t`` is logged at ``t + offset`` (ns), where ``offset`` is the wall time the session
started for a session clock that starts near 0 (simulated or recorded sources), and 0 for a live
epoch clock, so the file lines up with video and other wall-clock streams. The offset is in
``session.json`` (``mcap_log_time_offset_s``) and the MCAP metadata record ``clock``; every
message keeps its source time ``t`` as a field. Files written before (no offset recorded) have
``log_time`` = ``t``, and the reader reads both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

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
    StreamGap,
    TrialEnd,
    TrialStart,
)

from .topics import (
    TOPIC_BAD_FRAME,
    TOPIC_CONTACT,
    TOPIC_DECISION,
    TOPIC_FACE_INFO,
    TOPIC_GAP,
    TOPIC_LABEL,
    TOPIC_MODEL_UPDATE,
    TOPIC_NOTE,
    TOPIC_POSTERIOR,
    TOPIC_SESSION_END,
    TOPIC_SESSION_START,
    TOPIC_TRIAL_END,
    TOPIC_TRIAL_START,
)

SCHEMA_VERSION = 1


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

# optional: only a model on the log scale (perception.model TRANSFORMS) writes them
JSON_SCHEMAS["ModelUpdate"]["properties"]["transform"] = {
    "type": "string",
    "description": "scale of means/covariances: 'log' = log1p(x / transform_scale) per feature",
}
JSON_SCHEMAS["ModelUpdate"]["properties"]["transform_scale"] = {"type": "array", "items": _NUM}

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
