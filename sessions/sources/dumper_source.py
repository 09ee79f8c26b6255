"""yarpdatadumper folders' replay (``recorded_source.RecordedSource``; ``run --source recorded:DIR``,
``collect``): each folder's ``data.log`` streamed a chunk at a time (``formats.dumper.DumperLog``)."""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterator, Sequence

import numpy as np

from perception.errors import ConfigError
from perception.events import StreamGap
from .formats.dumper import DumperIssue, DumperLog


def _frames_of(dump: DumperLog, t0: float) -> Iterator[tuple[float, int, tuple | StreamGap]]:
    """Frames of one log (``(part, seq, t, t_receive, values)``) and StreamGaps where the envelope
    count jumps, keyed by time, read chunk by chunk."""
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
                yield (
                    t,
                    0,
                    StreamGap(
                        dump.part,
                        previous,
                        seq,
                        max(missing, 0),
                        t,
                        "sequence gap" if missing > 0 else "sequence went backwards",
                    ),
                )
            previous = seq
            yield t, 1, (dump.part, seq, t, float(t_rx[i]), values[i])


class DumperReplay:
    """One or more dumper folders (one per part), streamed in recorded order (replayed by
    ``RecordedSource``): each folder's ``data.log`` is parsed a chunk at a time while replaying
    (memory does not grow with the log).

    Frame times ``t`` are the logged stamps minus the earliest first stamp over all folders (so the
    session clock starts at 0 and parts stay aligned); ``t_receive`` is the logged receive stamp.
    ``seq`` is the sender's envelope count, or a local frame counter when the log has ``-1``.
    Where the envelope count jumps, a ``StreamGap`` comes before the next frame.

    Args:
        paths: dumper folder(s) (or a single path).
        parts: optional part names, one per folder (default: from each ``info.log``).
    """

    def __init__(
        self, paths: str | os.PathLike | Sequence[str | os.PathLike], parts: Sequence[str | None] | None = None
    ) -> None:
        if isinstance(paths, (str, os.PathLike)):
            paths = [paths]
        parts = list(parts) if parts is not None else [None] * len(paths)
        if len(parts) != len(paths):
            raise ConfigError(f"{len(paths)} dumper folders but {len(parts)} part names")
        self.logs = [DumperLog(p, part) for p, part in zip(paths, parts)]
        names = [d.part for d in self.logs]
        if len(set(names)) != len(names):
            raise ConfigError(f"two dumper folders of the same part: {names}")
        self.parts: tuple[str, ...] = tuple(names)
        self.rate_hz: float = float(np.median([d.rate_hz for d in self.logs]))
        self.t0: float = float(min(d.first_stamp for d in self.logs))

    def describe(self, realtime: bool) -> str:
        """The source's one-line description (session metadata)."""
        size = sum(d.size_bytes for d in self.logs)
        return (
            f"yarpdatadumper replay of {', '.join(str(d.path) for d in self.logs)} "
            f"({size / 1e6:.1f} MB of data.log, streamed; malformed lines are logged as they are met)"
        )

    @property
    def issues(self) -> tuple[DumperIssue, ...]:
        """Malformed lines met so far (all of them once the replay has run to the end)."""
        return tuple(i for d in self.logs for i in d.issues)

    def labelled_trials(self, thresholds=None, default_thresholds=None) -> list:
        """Empty: a dumper folder holds no labels (``import DIR --segments CSV`` makes a labelled import file)."""
        return []

    def items(self) -> Iterator[tuple | StreamGap]:
        merged = heapq.merge(*(_frames_of(d, self.t0) for d in self.logs), key=lambda x: (x[0], x[1]))
        for _t, _, item in merged:
            yield item
