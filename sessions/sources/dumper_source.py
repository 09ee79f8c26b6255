"""yarpdatadumper folders replayed as a skin source (``run --source recorded:DIR``, ``collect``):
each folder's ``data.log`` streamed a chunk at a time (``formats.dumper.DumperLog``)."""
from __future__ import annotations

import heapq
import os
from collections.abc import Iterator, Sequence

import numpy as np

from perception.errors import ConfigError
from perception.events import SkinFrame, StreamGap
from .base import RecordedPace
from .formats.dumper import DumperIssue, DumperLog


def _frames_of(dump: DumperLog, t0: float) -> Iterator[tuple[float, int, SkinFrame | StreamGap]]:
    """Frames of one log (and StreamGaps where the envelope count jumps), keyed by time, read
    chunk by chunk."""
    envelope = dump.has_envelope
    previous = None
    for chunk, seqs in dump.frame_numbers():
        t_all, t_rx = chunk.stamp - t0, chunk.t_receive
        values = chunk.values
        for i in range(len(chunk)):
            t, seq = float(t_all[i]), int(seqs[i])
            if envelope and previous is not None and seq != previous + 1:
                # lost or reordered messages: say so, never glue the two sides together
                missing = seq - previous - 1
                yield t, 0, StreamGap(dump.part, previous, seq, max(missing, 0), t,
                                      "sequence gap" if missing > 0 else "sequence went backwards")
            previous = seq
            yield t, 1, SkinFrame(dump.part, seq, t, float(t_rx[i]), values[i])


class DumperSource:
    """Replay one or more dumper folders (one per part) as a ``SkinSource``, streamed: each folder's
    ``data.log`` is parsed a chunk at a time while replaying (memory does not grow with the log).

    Frame times ``t`` are the logged stamps minus the earliest first stamp over all folders (so the
    session clock starts at 0 and parts stay aligned); ``t_receive`` is the logged receive stamp.
    ``seq`` is the sender's envelope count, or a local frame counter when the log has ``-1``.
    Where the envelope count jumps, a ``StreamGap`` comes before the next frame.

    Args:
        paths: dumper folder(s) (or a single path).
        parts: optional part names, one per folder (default: from each ``info.log``).
        realtime: pace the replay at the recorded rate (``speed`` x); default as fast as possible.
        speed: replay speed factor when ``realtime``.
    """

    def __init__(
        self,
        paths: str | os.PathLike | Sequence[str | os.PathLike],
        parts: Sequence[str | None] | None = None,
        realtime: bool = False,
        speed: float = 1.0,
    ) -> None:
        if isinstance(paths, (str, os.PathLike)):
            paths = [paths]
        parts = list(parts) if parts is not None else [None] * len(paths)
        if len(parts) != len(paths):
            raise ConfigError(f"{len(paths)} dumper folders but {len(parts)} part names")
        if speed <= 0:
            raise ConfigError(f"replay speed must be > 0, got {speed}")
        self.logs = [DumperLog(p, part) for p, part in zip(paths, parts)]
        names = [d.part for d in self.logs]
        if len(set(names)) != len(names):
            raise ConfigError(f"two dumper folders of the same part: {names}")
        self.parts: tuple[str, ...] = tuple(names)
        self.rate_hz: float = float(np.median([d.rate_hz for d in self.logs]))
        self.t0: float = float(min(d.first_stamp for d in self.logs))
        size = sum(d.size_bytes for d in self.logs)
        self.description = (
            f"yarpdatadumper replay of {', '.join(str(d.path) for d in self.logs)} "
            f"({size / 1e6:.1f} MB of data.log, streamed; malformed lines are logged as they are met)"
        )
        self.realtime, self.speed = realtime, speed
        self._clock = 0.0
        self._closed = False

    @property
    def issues(self) -> tuple[DumperIssue, ...]:
        """Malformed lines met so far (all of them once the replay has run to the end)."""
        return tuple(i for d in self.logs for i in d.issues)

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]:
        merged = heapq.merge(*(_frames_of(d, self.t0) for d in self.logs), key=lambda x: (x[0], x[1]))
        pace = RecordedPace(self.speed) if self.realtime else None
        for t, _, event in merged:
            if self._closed:
                return
            if pace is not None:
                pace.wait(t)
            self._clock = t
            yield event

    def clock(self) -> float:
        return self._clock

    def close(self) -> None:
        self._closed = True
