"""Contact features beyond the paper: what one contact's frames say about its force, shape, motion
and rhythm, computed at contact end from per-frame series (``perception.sensation`` calls these;
names and units: ``constants.FEATURES`` / ``FEATURE_UNITS``).

Two steps, both pure functions of arrays:

``frame_quantities(w, active, pos)`` reduces each frame of a contact (its pressure taxels' values
above the dead band, ``w`` shape ``(F, m)``) to the columns of ``FRAME_COLUMNS``: frame pressure
(mean ``w`` of the active taxels), active taxels, weight sum and the weighted first and second
moments of the taxel positions. Every sum runs along a frame's own row term after term
(``add.accumulate``), so a frame gives the same bits whatever frames it is stacked with: the live
``Sensation`` reduces an open contact block by block, ``segment`` reduces it at once.

``contact_features(t, a, q, ...)`` turns those series (and the frame activation ``a``, the largest
``w`` of each frame) into the contact's features. Every sum over frames is exactly rounded
(``math.fsum``) and every other step is elementwise or an order-free max, so the result does not
depend on how the series were built either. Definitions (frames ``0..F-1``, raw units divided by
the settings' ``scale`` where a feature is normalised, layout units = mm):

- ``pressure``: mean frame pressure (the paper's); ``duration``: ``t[-1] - t[0] + 1 / rate`` (the paper's);
- ``peak``: largest activation; ``sustain``: mean activation / peak (a held press is flat, near 1;
  a tap or a pat is a brief spike, near 0);
- ``area``: most taxels active at once; ``area_mm2``: ``area * pitch**2`` with ``pitch`` the
  layout's taxel pitch (``TaxelLayout.pitch``); ``mean_area_mm2``: mean active taxels x ``pitch**2``;
- ``centroid``: weighted mean taxel position over the contact; ``travel``: path length of the frame
  centroids (a caress moves, a press does not); ``speed``: ``travel / duration``;
- ``spread``: weighted RMS distance of the active taxels from their own frame's centroid, pooled
  over the frames (a pinch is small, a palm is wide; movement does not count as spread);
- ``peaks``: pressure peaks within the contact (pats, taps): local maxima of the activation that
  rise and fall by at least half the contact's peak above the offset level (the half-maximum
  convention: between two pats the pressure falls at least halfway), and never by less than the
  segmentation's hysteresis band ``onset - offset`` (sensor noise); the offset level bounds the
  contact on both sides, so every contact has at least one;
- ``rise_time``: from the first frame to the first frame of peak activation, s; ``fall_time``: from
  the last frame of peak activation to the last frame, s.
"""

from __future__ import annotations

import math

import numpy as np

#: Per-frame columns of ``frame_quantities`` (raw dead-band-removed units; positions in layout units).
FRAME_COLUMNS: tuple[str, ...] = ("pressure", "area", "wsum", "wx", "wy", "wr2")
_P, _AREA, _WSUM, _WX, _WY, _WR2 = range(len(FRAME_COLUMNS))


def row_sum(x: np.ndarray) -> np.ndarray:
    """Sum along the last axis, term after term (the order does not depend on the array's shape or
    memory layout, unlike ``np.sum``'s pairwise grouping)."""
    if x.shape[-1] == 0:
        return np.zeros(x.shape[:-1])
    return np.add.accumulate(x, axis=-1)[..., -1]  # = cumsum, with less call overhead


def frame_quantities(w: np.ndarray, active: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Per-frame quantities of a contact's frames.

    Args:
        w: shape ``(F, m)`` float64, each pressure taxel's value above the dead band, 0 where the
            taxel is not active.
        active: shape ``(F, m)`` bool, the active taxels.
        pos: shape ``(m, 2)`` float64, taxel positions, layout units.

    Returns shape ``(F, len(FRAME_COLUMNS))`` float64: frame pressure (mean ``w`` of the active
    taxels, 0 without any), active taxel count, ``sum w``, ``sum w x``, ``sum w y``,
    ``sum w (x^2 + y^2)``.
    """
    area = active.sum(axis=1)
    wsum = row_sum(w)
    out = np.empty((w.shape[0], len(FRAME_COLUMNS)), np.float64)
    out[:, _P] = np.where(area > 0, wsum / np.maximum(area, 1), 0.0)
    out[:, _AREA] = area
    out[:, _WSUM] = wsum
    out[:, _WX] = row_sum(w * pos[:, 0])
    out[:, _WY] = row_sum(w * pos[:, 1])
    out[:, _WR2] = row_sum(w * (pos[:, 0] ** 2 + pos[:, 1] ** 2))
    return out


def count_peaks(a: np.ndarray, floor: float, band: float) -> int:
    """Local maxima of ``a`` (F,) rising and falling by at least half of ``max(a) - floor`` and at
    least ``band`` (>= 0), with ``floor`` taken as the level before the first and after the last
    frame (so >= 1 when ``max(a) > floor``).

    The count ``scipy.signal.find_peaks(padded, prominence=...)`` gives, computed here with numpy
    (the same comparisons and subtractions, so the same count: tests/test_contact_fields.py): importing
    scipy.signal costs every process that segments a touch ~1.5 s of CPU."""
    x = np.concatenate(([floor], np.asarray(a, dtype=np.float64), [floor]))
    prominence = max(float(band), 0.5 * (float(np.max(a)) - floor), np.finfo(float).tiny)
    # runs of equal values; a peak is a run higher than both neighbouring runs (a plateau's peak
    # is its middle, as in find_peaks); the first and last runs have a missing side
    starts = np.flatnonzero(np.concatenate(([True], x[1:] != x[:-1])))
    ends = np.concatenate((starts[1:] - 1, [len(x) - 1]))
    v = x[starts]
    k = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] > v[2:])) + 1
    k = k[v[k] - x.min() >= prominence]  # no prominence exceeds the drop to the lowest point
    if not k.size:
        return 0
    peaks = (starts[k] + ends[k]) // 2
    h = x[peaks]
    # prominence: the peak over the higher of the lowest points on either side before a point above
    # it (or the ends); ``not <=`` so that a NaN stops the search as in scipy. All peaks at once.
    idx = np.arange(len(x))
    above = ~(x[None, :] <= h[:, None])  # (peaks, F + 2)
    left = above & (idx < peaks[:, None])
    right = above & (idx > peaks[:, None])
    lo = np.where(left.any(axis=1), len(x) - np.argmax(left[:, ::-1], axis=1), 0)
    hi = np.where(right.any(axis=1), np.argmax(right, axis=1), len(x))
    left_min = np.where((idx >= lo[:, None]) & (idx <= peaks[:, None]), x, np.inf).min(axis=1)
    right_min = np.where((idx >= peaks[:, None]) & (idx < hi[:, None]), x, np.inf).min(axis=1)
    return int(np.count_nonzero(h - np.maximum(left_min, right_min) >= prominence))


def contact_features(
    t: np.ndarray,
    a: np.ndarray,
    q: np.ndarray,
    *,
    rate_hz: float,
    scale: float,
    pitch: float,
    floor: float,
    band: float,
) -> dict:
    """The features of one contact (module docstring) from its per-frame series.

    Args:
        t: shape ``(F,)`` frame times, s.
        a: shape ``(F,)`` frame activation (largest taxel value above the dead band), raw units.
        q: shape ``(F, len(FRAME_COLUMNS))``, ``frame_quantities`` of the frames.
        rate_hz: the stream's frame rate (one frame's duration).
        scale: raw units per normalised unit (``SensationParams.scale``).
        pitch: the layout's taxel pitch, mm.
        floor, band: the segmentation's offset level and hysteresis band (onset - offset), raw units.

    Returns a dict of ``Contact`` field -> value: ``pressure``, ``duration``, ``peak``, ``area``,
    ``centroid`` ((2,) float64), ``area_mm2``, ``mean_area_mm2``, ``travel``, ``speed``, ``spread``,
    ``peaks``, ``rise_time``, ``fall_time``, ``sustain``.
    """
    n = len(t)
    wsum, wx, wy = q[:, _WSUM], q[:, _WX], q[:, _WY]
    total = math.fsum(wsum)
    centroid = np.array([math.fsum(wx), math.fsum(wy)]) / total if total > 0 else np.zeros(2)
    seen = wsum > 0
    cx, cy = wx[seen] / wsum[seen], wy[seen] / wsum[seen]
    travel = math.fsum(np.hypot(np.diff(cx), np.diff(cy))) if len(cx) > 1 else 0.0
    # sum_i w_i |p_i - c_f|^2 = sum w |p|^2 - |sum w p|^2 / sum w, per frame
    scatter = q[seen, _WR2] - (wx[seen] ** 2 + wy[seen] ** 2) / wsum[seen]
    spread = math.sqrt(max(0.0, math.fsum(scatter) / total)) if total > 0 else 0.0
    duration = float(t[-1] - t[0] + 1.0 / rate_hz)
    area = int(np.max(q[:, _AREA]))
    peak = float(np.max(a))
    at_peak = np.flatnonzero(a == peak)
    return {
        "pressure": float(math.fsum(q[:, _P]) / n / scale),
        "duration": duration,
        "peak": peak / scale,
        "area": area,
        "centroid": np.asarray(centroid, dtype=np.float64),
        "area_mm2": float(area * pitch * pitch),
        "mean_area_mm2": float(math.fsum(q[:, _AREA]) / n * pitch * pitch),
        "travel": float(travel),
        "speed": float(travel / duration),
        "spread": float(spread),
        "peaks": count_peaks(a, floor, band),
        "rise_time": float(t[at_peak[0]] - t[0]),
        "fall_time": float(t[-1] - t[at_peak[-1]]),
        "sustain": float(math.fsum(a) / n / peak) if peak > 0 else 0.0,
    }
