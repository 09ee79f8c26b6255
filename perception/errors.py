"""Errors a user can cause and fix. The CLI prints them as one line and exits non-zero."""

from __future__ import annotations


class TouchEmotionError(Exception):
    """Base of every error meant for the user (never shown as a traceback).

    Attributes:
        exit_without_cleanup: the CLI exits at once after printing it (``os._exit``), skipping
            interpreter shutdown: set by the recorder when a write failed and a flush at exit
            could hang on the full disk (``sessions.cli.main``).
    """

    exit_without_cleanup: bool = False


class BadInputError(TouchEmotionError, ValueError):
    """Input data that cannot be used: wrong frame length, NaN/inf, time going backwards, ..."""


class ModelFileError(TouchEmotionError):
    """A touch model file that is missing, corrupt, truncated or of another format version."""


class ConfigError(TouchEmotionError):
    """A configuration (mapping, protocol, CLI option) that is invalid."""


class RecordingError(TouchEmotionError):
    """A session that cannot be recorded or read: unwritable folder, full disk, folder in use, corrupt files."""


class SessionError(TouchEmotionError):
    """A session folder that cannot be resumed (missing, completed, inconsistent)."""


class StudyError(ConfigError):
    """A study folder that is not valid; the message is one line naming the file and the entry."""

    @classmethod
    def at(cls, where: str, message: str) -> StudyError:
        """``<where>: <message>``: the error of one file or entry of the study."""
        return cls(f"{where}: {message}")
