"""An import file's (or an ``ImportRecording``'s) replay as one part (``recorded_source.RecordedSource``;
``run --source recorded:FILE``, ``collect``), its frames read chunk by chunk."""

from __future__ import annotations

import os
from collections.abc import Iterator

from perception.constants import SKIN_PART_SIZES
from perception.errors import ConfigError
from .base import TrialWindow, balanced_thresholds
from .formats.layout_naming import array_layout_name
from .formats.reader import load_recording
from .formats.recording import ImportRecording, frame_rows


class ImportReplay:
    """The frames of an import file (or an ``ImportRecording``) as one part (replayed by ``RecordedSource``).

    Args:
        recording: path of an import file, or a loaded ``ImportRecording``.
        part: the iCub part to present the frames as (default: the recording's ``part``). A
            non-iCub array can only be replayed as a part with the same number of values.
    """

    def __init__(self, recording: ImportRecording | str | os.PathLike, part: str | None = None) -> None:
        # from a file: frames read chunk by chunk while replaying (bounded memory)
        rec = recording if isinstance(recording, ImportRecording) else load_recording(recording, lazy=True)
        part = part or rec.part
        if part is None:
            # a non-iCub array runs as itself: its taxel positions registered as a layout
            part = array_layout_name(rec)
        elif part not in SKIN_PART_SIZES or SKIN_PART_SIZES[part] != rec.n_taxels:
            raise ConfigError(
                f"cannot replay {rec.n_taxels} taxels as part {part!r} ({SKIN_PART_SIZES.get(part, 'unknown')} values)"
            )
        self.recording = rec
        self.parts = (part,)
        self.rate_hz = rec.rate_hz
        #: recording time of the first frame; frame times are ``rec.t - t0`` (segments: subtract it too)
        self.t0 = float(rec.t[0])

    def describe(self, realtime: bool) -> str:
        """The source's one-line description (session metadata)."""
        rec = self.recording
        return (
            f"import replay of {rec.source or 'an in-memory recording'} "
            f"({len(rec.t)} frames, {len(rec.segments)} labelled segments)"
        )

    def items(self) -> Iterator[tuple]:
        """``(part, seq, t, None, values)`` per frame, ``t`` from the first frame, read chunk by chunk."""
        rec, part, t0 = self.recording, self.parts[0], self.t0
        for first, rows in frame_rows(rec.frames):
            for j, values in enumerate(rows):
                i = first + j
                yield part, int(rec.seq[i]), float(rec.t[i] - t0), None, values

    def labelled_trials(self, thresholds=None, default_thresholds=(0.9,)):
        """One ``TrialWindow`` per labelled trial (segments sharing a ``trial`` number >= 0 form one
        window, from the first start to the last end) or per segment, numbered 1.. in time order, on
        this source's clock (``t - t0``); thresholds (``thresholds`` or ``default_thresholds``)
        balanced within each class (``sessions.sources.base.balanced_thresholds``: a class with
        fewer trials than thresholds has its trial split by its touches). Empty for an unlabelled
        recording."""
        ths = tuple(thresholds or default_thresholds)
        windows: list[list] = []
        by_trial: dict[int, list] = {}
        for s in sorted(self.recording.segments, key=lambda s: s.start):
            if s.trial >= 0 and s.trial in by_trial and by_trial[s.trial][0] == s.label:
                by_trial[s.trial][1].append((s.start, s.end))
                continue
            w = [s.label, [(s.start, s.end)]]
            windows.append(w)
            if s.trial >= 0:
                by_trial[s.trial] = w
        return [
            TrialWindow(k + 1, label, th, float(a - self.t0), float(b - self.t0))
            for k, (label, th, a, b) in enumerate(balanced_thresholds(windows, ths))
        ]
