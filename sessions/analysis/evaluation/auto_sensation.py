"""``--sensation auto`` on the data a caller may look at: one recording's labelled touches and idle
frames (``auto_sensation``: ``import --check``, ``run --source recorded:``, ``replay``), or a
cross-validation fold's training side only (``training_streams``, ``fold_sensation``). The search
itself is ``sensation_search.choose_sensation``; the taxel floor ``idle.learn_floor``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from perception.errors import BadInputError, ConfigError
from perception.sensation_settings import SensationParams
from sessions.sources.kinds import SESSION, recording_kind, session_folder
from sessions.sources.recorded import Recording, read_recordings

from .idle import learn_floor, stream_arrays
from .labelled_touches import TouchSet, build
from .sensation_search import choose_sensation


#: Idle frames (outside every labelled touch) ``auto_sensation`` needs to measure a recording's noise
#: (``choose_sensation`` ignores a stream with fewer).
AUTO_MIN_IDLE_FRAMES = 10


def auto_sensation(path, *, command: str, overrides: dict | None = None) -> tuple[SensationParams, dict]:
    """``--sensation auto`` for a command that reads one recording (``import --check``, ``run --source
    recorded:``, ``replay``): ``choose_sensation`` on that recording's labelled touches and idle frames,
    then the flags given (``overrides``) on top, as ``train --from`` does.

    Raises a one-line ``ConfigError`` when the recording cannot tell: no labelled touches (an
    unlabelled recording, a dumper folder) or too few idle frames to measure the noise.
    """
    path = Path(path)
    if recording_kind(path) == SESSION:
        path = session_folder(path)  # a session's .mcap: its folder
    try:
        streams = read_recordings([path])
    except (BadInputError, ConfigError) as exc:
        raise ConfigError(
            f"{command} --sensation auto chooses from a labelled recording's touches and idle frames, "
            f"and {path.name} gives none ({exc}); choose them where the labels are "
            "(train --from REC --sensation auto writes them into the model file) or give --sensation FILE"
        ) from None
    idle = sum(int(stream_arrays(s)[2].sum()) for s in streams)
    if idle < AUTO_MIN_IDLE_FRAMES:
        raise ConfigError(
            f"{command} --sensation auto: {path.name} has {idle} idle frame(s) outside its labelled touches, "
            f"fewer than the {AUTO_MIN_IDLE_FRAMES} that measure the noise; give --sensation FILE (e.g. a "
            "model file trained with --sensation auto on a recording with idle time)"
        )
    params, report = choose_sensation(streams)
    if overrides:
        try:
            params = params.updated(**overrides)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad sensation setting: {exc}") from None
        report = {**report, "overrides": dict(overrides)}
    return learn_floor(streams, params), report


class _WithoutWindows:
    """A stream's frame reader with the frames of some labelled windows cut out (``held_out``:
    ``(start, end)`` s): what a fold's training side may look at."""

    def __init__(self, reader, held_out) -> None:
        self.reader = reader
        self.starts = np.array([a for a, _ in held_out], dtype=np.float64)
        self.ends = np.array([b for _, b in held_out], dtype=np.float64)

    def _keep(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = np.searchsorted(self.starts, t, side="right") - 1
        return ~((k >= 0) & (t <= self.ends[np.maximum(k, 0)]))

    def frames(self, flagged: bool = False):
        return (f for f in self.reader.frames(flagged=flagged) if self._keep(f.t)[0])

    def frame_arrays(self, part: str, *args, **kwargs):
        seq, t, values = self.reader.frame_arrays(part, *args, **kwargs)
        keep = self._keep(t)
        return np.asarray(seq)[keep], np.asarray(t)[keep], np.asarray(values)[keep]


def training_streams(streams: list[Recording], train_touch: np.ndarray) -> list[Recording]:
    """The streams as a fold's training side sees them: only the training touches' windows, and the
    frames of the held-out touches cut out (neither counted as touch nor as idle).

    ``train_touch``: shape ``(N,)`` bool over the touches in ``build`` order (stream, then window)."""

    out, n = [], 0
    for s in streams:
        keep = np.asarray(train_touch[n : n + len(s.windows)], dtype=bool)
        n += len(s.windows)
        if not keep.any():
            continue  # a held-out group's stream: nothing of it is seen
        held = sorted((w[0], w[1]) for w, k in zip(s.windows, keep) if not k)
        windows = [w for w, k in zip(s.windows, keep) if k]
        if not held:
            out.append(s)
        elif s.reader is None:
            cut = _WithoutWindows(None, held)._keep(s.t)
            out.append(
                replace(
                    s,
                    frames=np.asarray(s.frames)[cut],
                    t=np.asarray(s.t)[cut],
                    seq=None if s.seq is None else np.asarray(s.seq)[cut],
                    windows=windows,
                )
            )
        else:
            out.append(replace(s, reader=_WithoutWindows(s.reader, held), windows=windows))
    return out


def fold_sensation(data: TouchSet, touch_fold: np.ndarray, overrides: dict | None = None):
    """``--sensation auto`` chosen inside each fold of a cross-validation, on its training touches
    only (``training_streams``; chosen on all data, the held-out touches would leak into the settings),
    then every stream segmented with that fold's settings (a test fold's contacts come from its
    stream segmented so).

    A taxel floor the settings ask for is learnt on the training side's idle frames too.

    Yields ``(fold, params, report, TouchSet)`` per fold of ``touch_fold`` (shape ``(N,)`` int)."""
    touch_fold = np.asarray(touch_fold)
    for f in np.unique(touch_fold):
        train = training_streams(data.streams, touch_fold != f)
        params, report = choose_sensation(train)
        if overrides:
            params = params.updated(**overrides)
        params = learn_floor(train, params)
        yield int(f), params, report, build(data.streams, params, report)
