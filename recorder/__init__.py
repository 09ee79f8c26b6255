"""Recording of every session event to Rerun (.rrd), MCAP and a trial journal, and reading them back.

``SessionRecorder(session_dir, metadata, model=None, viewer=None, ...)`` writes a session folder;
``SessionReader(session_dir)`` reads it back (metadata, status, trials, typed events, recovery).
The folder layout, topics, schemas and entity tree are documented in docs/recording.md.
"""
from .session_recorder import SessionRecorder

__all__ = ["SessionRecorder", "SessionReader", "RecoveryReport"]


def __getattr__(name):  # the reader imports lazily so writing a session does not pay for it
    if name in ("SessionReader", "RecoveryReport", "SegmentReport"):
        from . import reader

        return getattr(reader, name)
    raise AttributeError(name)
