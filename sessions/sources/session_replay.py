"""A recorded session's replay (``recorded_source.RecordedSource``): its raw frames, read back from the
session's MCAP segments.

``touch-emotion run --source recorded:<session-dir>`` runs perception again over exactly the frames
a participant produced, with this run's model and thresholds (the recorded protocol is reused
unless told otherwise, so the instructed touches line up with the replayed trials). Frames come in
recorded order through ``recorder.SessionReader.frames()``, which reads every segment of a resumed
session and recovers what it can of a truncated file. ``RecordedSource(realtime=True)`` replays at the recorded
pace (source-time differences, on the wall clock), otherwise as fast as possible.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

from perception.constants import SKIN_RATE_HZ
from perception.errors import ConfigError
from perception.layout import part_size
from recorder import SessionReader
from recorder.folder import COLLECT, session_kind
from .base import TrialWindow, balanced_thresholds, labelled_windows, window_of, window_rows
from .kinds import session_folder


class SessionReplay:
    """The frames of a recorded session, in recorded order (replayed by ``RecordedSource``).

    Args:
        path: the session folder (holding ``session.json``) or one of its ``.mcap`` files.

    Attributes:
        recorded_metadata: the recorded ``session.json`` (its ``protocol`` is the replay's default).
        recorded_trials: the recorded completed trials, for comparison: the journal reconciled with
            the MCAP (``SessionReader.reconcile``: lines lost from a cut journal are recovered).

    Raises:
        ConfigError: the session holds no skin frames to replay (its MCAP deleted, empty or not
            an MCAP), rather than a run that "completes" with no trial.
    """

    def __init__(self, path: str | Path):
        path = Path(path)
        folder = session_folder(path)
        if not folder.is_dir():
            raise ConfigError(f"recorded session not found: {folder}")
        self.reader = SessionReader(folder)
        self.recorded_metadata = dict(self.reader.metadata or {})
        reconciled = self.reader.reconcile()
        self.recorded_trials = list(reconciled.trials)
        self.reconciliation_warnings = list(reconciled.warnings)
        src = self.recorded_metadata.get("source") or {}
        # the reader registered the session's arrays from its recorded skin description
        parts = self.reader.parts
        if not parts:
            raise ConfigError(f"{folder}: the session metadata does not list its skin parts")
        unknown = [p for p in parts if part_size(p) is None]
        if unknown:
            raise ConfigError(
                f"{folder}: the session streamed {', '.join(unknown)}, which is no iCub part, and it "
                "was recorded without the array's layout (session.json 'skin'); it cannot be replayed"
            )
        self.parts = tuple(parts)
        rate = (self.reader.skin or {}).get("rate_hz") or src.get("rate_hz")
        self.rate_hz = float(rate if rate is not None else SKIN_RATE_HZ)
        self.folder = folder
        if next(iter(self.reader.frame_blocks()), None) is None:
            why = (
                "session.mcap is missing"
                if not (folder / "session.mcap").is_file()
                else "its MCAP holds no readable frame (empty, cut before the first frame, or not an MCAP file)"
            )
            raise ConfigError(f"recorded session {folder} cannot be replayed: {why}")

    def describe(self, realtime: bool) -> str:
        """The source's one-line description (session metadata)."""
        return (
            f"replay of recorded session {self.recorded_metadata.get('session_id', self.folder.name)} "
            f"({self.folder}), {'recorded pace' if realtime else 'as fast as possible'}"
        )

    @property
    def collection(self) -> bool:
        """Whether the recording is a collection session (labelled touches, never decided)."""
        return session_kind(self.recorded_metadata) == COLLECT

    @property
    def recorded_protocol(self) -> dict | None:
        """The recorded protocol (a replay's default plan); of a collection only its timing and
        instructed set: a run decides the collected touches at its own thresholds."""
        protocol = self.recorded_metadata.get("protocol")
        if isinstance(protocol, dict) and self.collection:
            return {k: v for k, v in protocol.items() if k not in ("name", "thresholds")}
        return protocol

    def labelled_trials(self, thresholds=None, default_thresholds=None):
        """The recorded completed trials as ``TrialWindow`` windows (instructed, trial start ..
        trial end), in time order; each at its recorded threshold unless ``thresholds`` is given
        (``run --threshold``; balanced within each class, ``sessions.sources.base.balanced_thresholds``).
        A collection's touches were never decided: without ``thresholds`` they take
        ``default_thresholds`` (the run's), balanced so. Trials without an instructed touch are left out.
        A run made ``until-window-ends`` gives its labelled windows again (each window's label and
        threshold those of its trials), not one window per trial."""
        if not thresholds and self.collection:
            thresholds = default_thresholds

        rows = sorted((r for r in self.recorded_trials if r.get("instructed")), key=lambda r: float(r["t_start"]))
        windows = window_rows(self.recorded_metadata)
        if windows:
            return self._recorded_windows(windows, rows, thresholds)
        # a run over a labelled recording: each trial's whole labelled window, not the stretch to its decision
        whole = labelled_windows(self.recorded_metadata)
        ends = [whole.get(int(r["trial"]), _window_end(r, self.rate_hz)) for r in rows]
        if thresholds:  # every recorded trial is one window (one instructed touch): thresholds turn within its class
            given = balanced_thresholds(
                [(str(r["instructed"]), [(float(r["t_start"]), e)]) for r, e in zip(rows, ends)], thresholds
            )
            ths = [th for _label, th, _a, _b in given]  # in time order, as rows
        else:
            ths = [float(r["threshold"]) for r in rows]
        return [
            TrialWindow(int(r["trial"]), str(r["instructed"]), th, float(r["t_start"]), e)
            for r, th, e in zip(rows, ths, ends)
        ]

    def _recorded_windows(self, windows, rows, thresholds):
        """The labelled windows of a run made ``until-window-ends`` (``window_rows``), each with the
        label and threshold of its first trial (a trial is the last window's begun by its start);
        a window without a trial (the recording ended first) is left out."""
        first: dict[int, dict] = {}
        of = window_of(windows, rows)
        for r in rows:  # in time order: the window's first trial first
            if int(r["trial"]) in of:
                first.setdefault(of[int(r["trial"])], r)
        kept = [(windows[i], first[i]) for i in sorted(first)]
        if thresholds:
            given = balanced_thresholds([(str(r["instructed"]), [w]) for w, r in kept], thresholds)
            ths = [th for _label, th, _a, _b in given]
        else:
            ths = [float(r["threshold"]) for _w, r in kept]
        return [
            TrialWindow(k + 1, str(r["instructed"]), th, a, b) for k, (((a, b), r), th) in enumerate(zip(kept, ths))
        ]

    def items(self) -> Iterator[tuple]:
        """``(part, seq, t, None, values)`` per recorded frame (delivered now: no receive time kept)."""
        for frame in self.reader.frames():
            yield frame.part, frame.seq, frame.t, None, frame.values


def _window_end(record: dict, rate_hz: float) -> float:
    """The labelled window's end for a recorded trial, so that the replayed trial ends on the frame
    (tick) the recorded one ended on (``seq_end``); a trial ends at the first frame after its window.

    - Ended at a contact (decided, or forced at the contact cap): the trial recorded that contact's
      end, but it ended at the frame that emitted the contact, ``seq_end - contact seq_end`` frames
      later; the window reaches half a frame past that tick, so every part's frame of it is inside
      (ending at the contact's end let another part's frame of the same tick end the trial first:
      of 40 trials of a 7-part session, 15 replayed as forced).
    - Forced by its window or the time cap: the trial recorded the time of the frame that ended
      it; the window ends just before it (ending at it would end the replay one frame later).
    """
    t = float(record["t"])
    contacts = record.get("contacts") or []
    last = contacts[-1] if contacts else None
    if last is not None and float(last.get("t_end", -math.inf)) >= t and "seq_end" in last and "seq_end" in record:
        return t + (int(record["seq_end"]) - int(last["seq_end"]) + 0.5) / float(rate_hz)
    if record.get("forced"):
        return math.nextafter(t, -math.inf)
    return t
