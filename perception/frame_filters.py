"""Per-frame filters of sensation settings version 2 (each off by default, which is version 1
exactly), applied before the dead band in this order (``FramePrefilter``): a per-taxel noise floor
and hot-taxel mask learnt from idle frames (``fit_taxel_floor``: ``v' = max(0, v - f_i)``, masked
taxels 0), the baseline tracker, the spatial median, and the spatial gate (``min_taxels`` K: a
taxel counts only in a connected group of >= K active neighbours on the layout, so an isolated
spike never opens or holds a contact). docs/PERCEPTION.md.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .errors import BadInputError, ConfigError
from .layout import taxel_layout
from .sensation_settings import SensationParams, active_level
from .skin_values import check_values
from .taxel_floor import PartFloor, TaxelFloor


def fit_taxel_floor(params: SensationParams, idle: dict) -> SensationParams:
    """``params`` with ``taxel_floor`` learnt from frames known to be untouched.

    Args:
        params: the settings; their ``floor_quantile`` and ``hot_fraction`` say what to learn
            (both None: ``params`` with no floor is returned).
        idle: part -> ``(T, n)`` raw frames of that part's port (every value, 0..full_scale),
            T >= 1 (cross-validation: the training groups' idle frames only).

    Per pressure taxel ``i`` (thermal pads and absent slots: floor 0, never hot):

    - floor ``f_i`` = the ``floor_quantile`` quantile of its idle values (``numpy.quantile``,
      linear), raw units; 0 when ``floor_quantile`` is None;
    - hot when, on more than ``hot_fraction`` of the idle frames, its floored value
      ``max(0, v - f_i)`` is above the onset level ``deadband + onset_raw`` (the raw level at
      which a contact opens; the level does not depend on the floor, so a taxel whose resting
      level the floor removes is not hot, one that keeps firing through it is), or *stuck*: the
      same value on every idle frame (T >= 2) above the part's resting level (the median of all
      its pressure taxels' idle values): it says nothing about touch. Masked taxels read 0
      (``FramePrefilter``).

    Raises ``BadInputError`` for frames of the wrong shape or range, ``ConfigError`` when every
    pressure taxel of a part comes out hot (raise ``hot_fraction``).
    """
    if not params.needs_floor:
        return replace(params, taxel_floor=None)
    q, hf = params.floor_quantile, params.hot_fraction
    entries = []
    for part, frames in idle.items():
        layout = taxel_layout(part)
        v = np.asarray(frames)
        if v.ndim != 2 or v.shape[1] != layout.size or len(v) < 1:
            raise BadInputError(f"idle frames of {part} have shape {v.shape}, expected (T >= 1, {layout.size})")
        check_values(v, f"the idle frames of {part}", params.full_scale)
        idx = np.flatnonzero(layout.taxel)
        x = v[:, idx].astype(np.float64)
        floor = np.zeros(layout.size)
        hot = np.zeros(layout.size, bool)
        level = None
        if q is not None:
            floor[idx] = np.quantile(x, q, axis=0)
        if hf is not None:
            level = params.deadband + params.onset_raw
            busy = np.mean(np.maximum(x - floor[idx], 0.0) > level, axis=0) > hf
            stuck = (len(x) >= 2) & (x.max(axis=0) == x.min(axis=0)) & (x[0] > float(np.median(x)))
            hot[idx] = busy | stuck
            if len(idx) and hot[idx].all():
                raise ConfigError(
                    f"every pressure taxel of {part} is hot on its {len(x)} idle frames (above {level:g} raw "
                    f"on more than {hf:g} of them): raise --hot-fraction, or check that those frames are idle"
                )
        entries.append(
            PartFloor(
                part=part,
                floor=tuple(float(f) for f in floor),
                hot=tuple(bool(h) for h in hot),
                idle_frames=int(len(x)),
                hot_level=level,
            )
        )
    return replace(params, taxel_floor=TaxelFloor(parts=tuple(entries), quantile=q, hot_fraction=hf))


class FramePrefilter:
    """The per-frame filters of ``SensationParams`` for one part, in this order: the taxel floor
    and hot mask (``v' = max(0, v - floor_i)``, masked taxels 0), the ``baseline_tau_s`` tracker,
    the ``spike_filter``, then the spatial gate (``min_taxels``). Applied frame by frame by
    ``Sensation`` (``apply``) and over blocks of frames by ``segment`` when no filter has state
    (``apply_block``: the same operations on each row, so live and batch stay identical).

    Spatial gate (``min_taxels = K > 1``): a taxel is *lit* when its filtered value is above the
    active level ``deadband + offset_raw`` (the level at which it counts in a contact's
    features); it is *gated-active* when it is lit and belongs to a connected group of at least K
    lit taxels on the layout's neighbour graph (``perception.layout``, ``neighbour_distance``).
    Every other taxel reads 0, so the part's activation (the max over its taxels) is the max over
    the gated-active ones, and an isolated spike can neither open nor hold a contact.

    Args:
        part: the part (its layout gives the neighbours of the median and of the gate).
        params: the settings.

    ``apply(values (n,), t)`` returns the filtered frame, float32 (n,), in ``0..full_scale``.
    """

    def __init__(self, part: str, params: SensationParams) -> None:
        layout = taxel_layout(part)
        self.params = params
        self.idx = idx = np.flatnonzero(layout.taxel)
        n = layout.size
        self.n = n
        self.baseline: np.ndarray | None = None
        self.last_t: float | None = None
        #: no filter with state across frames: blocks of frames may be filtered at once
        self.stateless = params.baseline_tau_s == 0
        self.floor = None
        if params.taxel_floor is not None:
            self.floor = params.taxel_floor.effective_floor(part, n)[idx]
        elif params.needs_floor:
            raise ConfigError(
                "sensation floor_quantile / hot_fraction are set but no taxel floor was learnt: it comes "
                "from idle frames (train --from with --floor-quantile/--hot-fraction, or fit_taxel_floor)"
            )
        # the layout's neighbour pairs as indices into the pressure taxels
        local = np.full(n, -1, np.int64)
        local[idx] = np.arange(len(idx))
        pairs = local[np.asarray(layout.neighbours, np.int64).reshape(-1, 2)]
        pairs = pairs[(pairs >= 0).all(axis=1)]
        self.neighbours = None
        if params.spike_filter == "median":
            nb: list[list[int]] = [[k] for k in range(len(idx))]
            for a, b in pairs.tolist():
                nb[a].append(b)
                nb[b].append(a)
            width = max(len(x) for x in nb)
            # padded with -1 (a NaN column), so the median (nanmedian_last) sees each taxel's own neighbourhood
            self.neighbours = np.array([x + [-1] * (width - len(x)) for x in nb], dtype=np.int64)
        self.min_taxels = int(params.min_taxels)
        self.edges = pairs  # (E, 2) neighbour pairs of pressure taxels (the gate's graph)
        self.lit_level = active_level(params, np.float32)

    def apply(self, values: np.ndarray, t: float) -> np.ndarray:
        return self._spatial(self._track(np.asarray(values, dtype=np.float64)[self.idx], t)[None, :])[0]

    def _track(self, x: np.ndarray, t: float) -> np.ndarray:
        """The per-taxel filters of one frame's pressure-taxel values ``x`` (m,) float64: the floor,
        then the baseline tracker (the one filter with state)."""
        p = self.params
        if self.floor is not None:
            x = np.maximum(x - self.floor, 0.0)
        if p.baseline_tau_s > 0:
            if self.baseline is None or self.last_t is None:  # the first frame (both are set together)
                self.baseline = x.copy()
            else:
                dt = max(0.0, float(t) - float(self.last_t))
                alpha = 1.0 - math.exp(-dt / p.baseline_tau_s)
                step = self.baseline + alpha * (x - self.baseline)
                if p.baseline_mode == "highpass":  # every taxel: a pressure held still fades
                    self.baseline = step
                else:  # only taxels not pressed: a touch never raises its own baseline
                    self.baseline = np.where(x <= self.baseline + (p.deadband + p.onset_raw), step, self.baseline)
            self.last_t = float(t)
            x = np.maximum(x - self.baseline, 0.0)
        return x

    def apply_block(self, values: np.ndarray, t: np.ndarray | None = None, chunk: int = 4096) -> np.ndarray:
        """``(F, n)`` frames filtered at once, float32, row for row what ``apply`` gives, in chunks of
        ``chunk`` frames. With the baseline tracker (state across frames) the frames' times ``t``
        (F,) are needed: the tracker steps frame by frame, the spatial filters (median, gate) run on
        the chunk at once."""
        if not self.stateless and t is None:
            raise ValueError("apply_block with the baseline tracker needs the frames' times")
        times = np.zeros(len(values)) if t is None else t  # stateless filters ignore the times
        out = np.empty(values.shape, np.float32)
        for i in range(0, len(values), chunk):
            x = np.asarray(values[i : i + chunk], dtype=np.float64)[:, self.idx]
            if not self.stateless:
                x = np.stack([self._track(row, ti) for row, ti in zip(x, times[i : i + chunk])]) if len(x) else x
            elif self.floor is not None:
                x = np.maximum(x - self.floor, 0.0)
            out[i : i + chunk] = self._spatial(x)
        return out

    def _spatial(self, x: np.ndarray) -> np.ndarray:
        """Spike filter, range and gate of ``x`` (F, m) float64 pressure-taxel values -> (F, n) float32."""
        if self.neighbours is not None:
            padded = np.concatenate([x, np.full((len(x), 1), np.nan)], axis=1)
            x = nanmedian_last(padded[:, self.neighbours])
        out = np.zeros((len(x), self.n), np.float64)
        out[:, self.idx] = x
        out = np.clip(out, 0.0, self.params.full_scale).astype(np.float32)
        if self.min_taxels > 1:
            xs = out[:, self.idx]
            xs[~self.gate(xs > self.lit_level)] = 0.0
            out[:, self.idx] = xs
        return out

    def gate(self, lit: np.ndarray) -> np.ndarray:
        """``(F, m)`` bool lit pressure taxels -> gated-active ones: lit and in a connected group
        of >= ``min_taxels`` lit neighbours (each frame its own graph; the groups of all frames
        are labelled at once, ``_components``)."""
        f, m = lit.shape
        ei, ej = self.edges[:, 0], self.edges[:, 1]
        fr, e = np.nonzero(lit[:, ei] & lit[:, ej])  # edges with both ends lit, per frame
        out = np.zeros(f * m, bool)
        src, dst = fr * m + ei[e], fr * m + ej[e]
        if self.min_taxels == 2:  # a lit neighbour is enough
            out[src] = out[dst] = True
        elif len(src):
            nodes, inv = np.unique(np.concatenate([src, dst]), return_inverse=True)
            labels = _components(len(nodes), inv[: len(src)], inv[len(src) :])
            out[nodes[np.bincount(labels)[labels] >= self.min_taxels]] = True
        return out.reshape(f, m)


def nanmedian_last(a: np.ndarray) -> np.ndarray:
    """``np.nanmedian(a, axis=-1)`` bit for bit, for rows with at least one number (each taxel's
    neighbourhood holds the taxel itself): sort (NaN last), then the mean of the two middle numbers,
    ``(lo + hi) / 2`` as numpy's median takes it. About 5x faster than ``np.nanmedian``, whose small
    rows go through masked arrays (the spatial median was 95 % of a calibration's segmentation)."""
    s = np.sort(a, axis=-1)
    n = a.shape[-1] - np.count_nonzero(np.isnan(a), axis=-1)
    lo = np.take_along_axis(s, ((n - 1) // 2)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(s, (n // 2)[..., None], axis=-1)[..., 0]
    return (lo + hi) / 2


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Connected-component labels (the smallest node of each) of the undirected graph on ``n``
    nodes with edges ``src[k] - dst[k]``: minimum-label propagation with pointer jumping, in numpy
    (scipy's ``connected_components`` costs ~0.3 ms of checks per call, too much per frame)."""
    labels = np.arange(n)
    while True:
        low = np.minimum(labels[src], labels[dst])
        new = labels.copy()
        np.minimum.at(new, src, low)
        np.minimum.at(new, dst, low)
        new = new[new]
        if np.array_equal(new, labels):
            return labels
        labels = new
