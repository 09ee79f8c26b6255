"""The MCAP topics of a session's recording (docs/recording.md): one name per channel, shared by
the writers (``mcap_sink``, ``event_writer``), the readers (``mcap_read``, ``reader``) and the
Foxglove layout. What goes on each: ``skin_frames`` (raw frames), ``plot_messages`` (``/plot/*``),
``schemas`` (the JSON events)."""

from __future__ import annotations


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
