"""The idle frames of labelled recordings: the frames outside every labelled touch (``idle_mask``),
read per part (``idle_frames``) and the taxel floor learnt from them (``learn_floor``), or a
stream's first frames with their idle mask (``full_arrays`` / ``stream_arrays``, what ``--sensation
auto`` and the segmentation check measure)."""

from __future__ import annotations

import numpy as np

from perception.errors import BadInputError
from perception.sensation_settings import SensationParams
from sessions.sources.recorded import Recording
from perception.frame_filters import fit_taxel_floor
from perception.layout import taxel_layout


def idle_mask(t: np.ndarray, windows) -> np.ndarray:
    """Shape ``(T,)`` bool: the frames at times ``t`` outside every labelled window ``(start, end, ...)``."""
    inside = np.zeros(len(t), bool)
    for a, b, *_ in windows:
        inside[np.searchsorted(t, a, "left") : np.searchsorted(t, b, "right")] = True
    return ~inside


def idle_frames(streams: list[Recording], limit: int = 200_000) -> dict[str, np.ndarray]:
    """Per part, the raw frames ``(T, n)`` (every value of the port) outside every labelled window
    of ``streams`` (the first ``limit`` frames of each stream, ``Recording.first_frames``): what
    ``fit_taxel_floor`` learns from."""
    out: dict[str, list[np.ndarray]] = {}
    for s in streams:
        for part in s.parts or (s.part,):
            t, v = s.first_frames(part, limit)
            idle = idle_mask(t, s.windows)
            if idle.any():
                out.setdefault(part, []).append(v[idle])
    return {p: np.concatenate(v) for p, v in out.items()}


def learn_floor(streams: list[Recording], params: SensationParams) -> SensationParams:
    """``params`` with its taxel floor learnt on the idle frames of ``streams`` (``idle_frames``)
    when it asks for one (``floor_quantile`` / ``hot_fraction``) and has none yet; else ``params``.
    In cross-validation give the training groups' streams only."""
    if not params.needs_floor or params.taxel_floor is not None:
        return params
    idle = idle_frames(streams)
    parts = {p for s in streams for p in (s.parts or (s.part,))}
    missing = sorted(parts - set(idle))
    if missing:
        raise BadInputError(
            f"the taxel floor (--floor-quantile / --hot-fraction) is learnt from idle frames, and "
            f"{', '.join(missing)} has none outside the labelled touches"
        )
    return fit_taxel_floor(params, idle)


def full_arrays(s: Recording, limit: int = 200_000):
    """(frames (T, n) of every port value, t, idle mask) of a stream's first part, first ``limit``
    frames (``Recording.first_frames``)."""
    t, v = s.first_frames(s.part, limit)
    return v, t, idle_mask(t, s.windows)


def stream_arrays(s: Recording, limit: int = 200_000):
    """(frames (T, n) of the pressure taxels, t, idle mask) of a stream (sessions: first part only),
    first ``limit`` frames."""
    v, t, idle = full_arrays(s, limit)
    return v[:, np.flatnonzero(taxel_layout(s.part).taxel)], t, idle
