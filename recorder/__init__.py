"""Recording of every session event to Rerun (.rrd), MCAP and a trial journal, and reading them back.

``SessionRecorder(session_dir, metadata, model=None, viewer=None, ...)`` writes a session folder;
``SessionReader(session_dir)`` reads it back (metadata, status, trials, typed events, recovery).
The folder layout, topics, schemas and entity tree are documented in docs/recording.md.

Owns: the session folder and its files (``folder``, ``journal``, ``session_json``), the recorder
(``session_recorder`` composing ``event_writer``, ``frame_writer``, ``frame_check``, ``session_clock``,
``segment_recovery``, ``model_attachment``, ``compaction``), the Rerun and MCAP writers
(``rerun_sink``, ``mcap_sink``), the MCAP wire format (``topics``, ``skin_frames``, ``plot_messages``,
``schemas``, ``json_encoding``: one module an encoding, its writer and reader together), the readers (``reader``: the folder; ``mcap_read``: one MCAP
segment; ``rrd_read``: a cut .rrd; ``recovery``: what the records say about each other) and the viewer
tooling (``viewer``, ``screenshot``).

May import: perception (constants, errors, events, layout) and face_renderer's events via
perception.events. Nothing of sessions: the stages do not know the recorder, and the recorder
knows the stages only through the events they emit.
"""

import os as _os

# The .rrd is streamed without a footer on purpose (see rerun_stream.WRITE_FOOTER); keep the SDK's
# one-line warning about it off the terminal. Only takes effect if rerun is not imported yet, and
# never overrides a RUST_LOG the user set.
_os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")

__all__ = ["SessionRecorder", "SessionReader", "RecoveryReport"]


# imported when first used: reading a session does not pay for the Rerun SDK, nor writing for the reader
def __getattr__(name):
    if name == "SessionRecorder":
        from .session_recorder import SessionRecorder

        return SessionRecorder
    if name == "SessionReader":
        from .reader import SessionReader

        return SessionReader
    if name in ("RecoveryReport", "SegmentReport"):
        from . import recovery

        return getattr(recovery, name)
    raise AttributeError(name)
