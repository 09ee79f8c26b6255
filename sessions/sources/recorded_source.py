"""Any recording replayed as a skin source: one ``RecordedSource`` for every kind
(``run / collect --source recorded:PATH``, ``resume``), opened from a path by ``open_recorded``
(the kind told by ``kinds.recording_kind``).

What differs between the kinds is a *replay* (the frames in recorded order, the parts, the rate,
the labelled trials): ``session_replay.SessionReplay`` (a session folder's MCAP),
``import_source.ImportReplay`` (an import file or an ``ImportRecording``) and
``dumper_source.DumperReplay`` (yarpdatadumper folders); ``RecordedSource`` paces (``RecordedPace``),
keeps the clock and stops when closed, the same for all of them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

from perception.errors import ConfigError
from perception.events import SkinFrame, StreamGap
from recorder.folder import SESSION_JSON
from .base import TrialWindow, RecordedPace
from .dumper_source import DumperReplay
from .import_source import ImportReplay
from .kinds import DUMPER, DUMPER_SET, FOLDER_KINDS, SESSION, dumper_folders, recording_kind
from .session_replay import SessionReplay


class RecordedSource:
    """A recording replayed as a ``SkinSource``.

    Args:
        replay: the recording's replay (a ``SessionReplay``, ``ImportReplay`` or ``DumperReplay``).
        realtime: pace the replay at the recorded spacing (``speed`` x); default as fast as possible.
        speed: replay speed factor when ``realtime`` (> 0).

    Frames carry their recorded ``t``; ``t_receive`` is the logged receive time where the recording
    has one (a dumper log), else the time the frame is delivered (its due time when paced).

    Attributes:
        parts, rate_hz, description: as every ``SkinSource``.
        recorded_metadata: the recorded ``session.json`` of a session (its ``protocol`` is the
            replay's default), else None; ``recorded_trials``: a session's recorded completed trials
            (the journal reconciled with the MCAP), else None; ``reconciliation_warnings``: where
            that journal and MCAP disagree; ``collection``: the recording is a
            collection session (labelled touches, never decided).
    """

    def __init__(self, replay, realtime: bool = False, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ConfigError(f"replay speed must be > 0, got {speed}")
        self.replay = replay
        self.parts: tuple[str, ...] = tuple(replay.parts)
        self.rate_hz = float(replay.rate_hz)
        self.realtime, self.speed = bool(realtime), float(speed)
        self.description = replay.describe(self.realtime)
        self._clock = 0.0
        self._closed = False

    @property
    def recorded_metadata(self) -> dict | None:
        return getattr(self.replay, "recorded_metadata", None)

    @property
    def recorded_trials(self) -> list | None:
        return getattr(self.replay, "recorded_trials", None)

    @property
    def reconciliation_warnings(self) -> list[str]:
        """What a replayed session's records disagree on (journal vs MCAP), for the operator."""
        return list(getattr(self.replay, "reconciliation_warnings", ()))

    @property
    def recorded_protocol(self) -> dict | None:
        return getattr(self.replay, "recorded_protocol", None)

    @property
    def collection(self) -> bool:
        return bool(getattr(self.replay, "collection", False))

    def labelled_trials(self, thresholds=None, default_thresholds=None) -> list[TrialWindow]:
        """The recording's labelled trials as ``TrialWindow`` windows on this source's clock, in
        time order (empty for an unlabelled recording), at ``thresholds`` (``run --threshold``) or,
        where the recording does not say, ``default_thresholds``; see each replay's ``labelled_trials``."""
        if default_thresholds is None:  # each replay's own default
            return list(self.replay.labelled_trials(thresholds))
        return list(self.replay.labelled_trials(thresholds, default_thresholds))

    def clock(self) -> float:
        return self._clock

    def close(self) -> None:
        self._closed = True

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]:
        pace = RecordedPace(self.speed) if self.realtime else None
        for item in self.replay.items():
            if self._closed:
                return
            if isinstance(item, StreamGap):
                if pace is not None:
                    pace.wait(item.t)
                self._clock = item.t
                yield item
                continue
            part, seq, t, t_receive, values = item
            due = pace.wait(t) if pace is not None else None
            self._clock = t
            if t_receive is None:
                t_receive = due if due is not None else time.time()
            yield SkinFrame(part, seq, t, t_receive, values)


def open_recorded(path: str | os.PathLike, realtime: bool = False, speed: float = 1.0) -> RecordedSource:
    """The recording at ``path`` replayed, whatever its kind: a session folder (or one of its
    ``.mcap`` files), a yarpdatadumper folder or a folder of them (one per part), an import file."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"recorded source not found: {p}")
    kind = recording_kind(p)
    if kind == SESSION:
        replay = SessionReplay(p)
    elif kind in (DUMPER, DUMPER_SET):
        replay = DumperReplay(p if kind == DUMPER else dumper_folders(p))
    elif kind in FOLDER_KINDS:
        raise ConfigError(f"{p} is neither a session folder ({SESSION_JSON}) nor a yarpdatadumper folder (data.log)")
    else:
        replay = ImportReplay(p)
    return RecordedSource(replay, realtime=realtime, speed=speed)
