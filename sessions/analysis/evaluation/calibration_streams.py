"""The labelled streams of a calibration as arrays, and their contacts per sensation settings.

Segmentation is the expensive part and does not depend on labels, so ``StreamCache`` keeps a
stream's frames as arrays (batch ``segment``) and its contacts per settings (shared by every fold of a
search; the spatial median, which depends only on the layout, is computed once per stream).
``Touches`` are the labelled touches of every stream, ``segmented`` their contacts under one set of
settings, ``fitted`` the settings with their fitted state (the taxel floor) learnt on given streams.
"""

from __future__ import annotations


from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from perception.constants import FEATURES
from perception.errors import BadInputError
from perception.sensation import segment
from perception.sensation_settings import SensationParams
from sessions.sources.kinds import SESSION
from sessions.sources.recorded import READ_LIMIT
from perception.frame_filters import fit_taxel_floor, FramePrefilter
from sessions.analysis.evaluation.idle import idle_frames, idle_mask
from sessions.analysis.evaluation.labelled_touches import build, segment_stream

from .classes import resolve_classes


# ================================================================================================
# segmentation cache
# ================================================================================================
def _median_first(params: SensationParams) -> bool:
    """True when the spike filter is the first thing done to the raw frames (no taxel floor, no
    baseline tracker before it; ``FramePrefilter``'s order is floor, baseline, median, gate), so a
    stream's median-filtered frames can be computed once and segmented with ``spike_filter="none"``
    for every candidate (the gate, if any, still applied after them)."""
    if params.spike_filter != "median" or params.baseline_tau_s > 0:
        return False
    return all(getattr(params, name, None) is None for name in ("taxel_floor", "floor_quantile", "hot_fraction"))


def median_filtered(values: np.ndarray, part: str, full_scale: float) -> np.ndarray:
    """``FramePrefilter``'s spatial median alone over a whole stream (``apply_block``: row for row
    what it does frame by frame)."""
    return FramePrefilter(part, SensationParams(spike_filter="median", full_scale=full_scale)).apply_block(
        np.asarray(values)
    )


class StreamCache:
    """The labelled streams as arrays, and their contacts per settings (least recently used first out).

    Args:
        streams: ``sessions.sources.recorded.read_recordings`` output.
        max_entries: contact lists kept (one per stream and settings).
    """

    def __init__(self, streams, max_entries: int = 4096) -> None:
        self.streams = list(streams)
        self.frames = [s.frame_table() for s in self.streams]
        self._median: dict[tuple[int, str], np.ndarray] = {}
        self._idle: dict[int, dict[str, np.ndarray]] = {}
        self._contacts: OrderedDict = OrderedDict()
        self.max_entries = int(max_entries)
        self.hits = self.misses = 0

    def idle_seconds(self) -> np.ndarray:
        """``(S,)`` each stream's unlabelled time, s: its frames outside every labelled window (of its
        first part) times the median frame interval."""
        out = []
        for s, fr in zip(self.streams, self.frames):
            _, t, _ = next(iter(fr.values()))
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
            out.append(float(idle_mask(t, s.windows).sum()) * dt)
        return np.array(out)

    def idle(self, indices) -> dict[str, np.ndarray]:
        """Raw frames outside every labelled window of the streams ``indices``, per part: ``(T, n)``
        (what ``fit_taxel_floor`` learns from, as ``idle.idle_frames`` gives them)."""
        out: dict[str, list[np.ndarray]] = {}
        for i in indices:
            if i not in self._idle:
                s = self.streams[i]
                # all frames, but of a lazily read file (import, dumper) its reader's first READ_LIMIT
                lazy = s.reader is not None and s.kind != SESSION
                self._idle[i] = idle_frames([s], limit=READ_LIMIT if lazy else 2**62)
            for part, v in self._idle[i].items():
                out.setdefault(part, []).append(v)
        return {p: np.concatenate(v) for p, v in out.items()}

    def contacts(self, i: int, params: SensationParams):
        """Contacts of stream ``i`` with ``params`` (as ``labelled_touches.build`` would find them)."""
        key = (i, params)
        if key in self._contacts:
            self._contacts.move_to_end(key)
            self.hits += 1
            return self._contacts[key]
        self.misses += 1
        s = self.streams[i]
        p = s.sensation_params(params)
        found = []
        try:
            for part, (v, t, seq) in self.frames[i].items():
                if _median_first(p):
                    med = self._median.get((i, part))
                    if med is None:
                        med = self._median[(i, part)] = median_filtered(v, part, p.full_scale)
                    found += segment(med, t, part, replace(p, spike_filter="none"), seq=seq)
                else:
                    found += segment(v, t, part, p, seq=seq)
        except BadInputError:
            found = segment_stream(s, params)  # frames the live path skips one by one
        found.sort(key=lambda c: (c.t_start, c.part))
        self._contacts[key] = found
        if len(self._contacts) > self.max_entries:
            self._contacts.popitem(last=False)
        return found


# ================================================================================================
# scores
# ================================================================================================
@dataclass(eq=False)
class Touches:
    """The labelled touches of every stream, in ``labelled_touches.build`` order.

    Attributes: ``stream`` (N,) int, ``group`` (N,) str, ``label`` (N,) native label, ``cls`` (N,) int
    evaluated class (-1 left out), ``classes`` the evaluated class names, ``seconds`` (N,) each
    labelled window's length (s), ``idle_s`` (S,) each stream's unlabelled time (s; None: unknown).
    """

    stream: np.ndarray
    group: np.ndarray
    label: np.ndarray
    cls: np.ndarray
    classes: tuple[str, ...]
    seconds: np.ndarray | None = None
    idle_s: np.ndarray | None = None

    @classmethod
    def of(cls, streams, mapping: dict[str, str] | None, idle_s=None) -> "Touches":
        stream = np.concatenate([np.full(len(s.windows), i) for i, s in enumerate(streams)]).astype(np.int64)
        group = np.concatenate([[s.group] * len(s.windows) for s in streams]).astype(str)
        label = np.concatenate([[w[2] for w in s.windows] for s in streams]).astype(str)
        seconds = np.concatenate([[w[1] - w[0] for w in s.windows] for s in streams]).astype(np.float64)
        native = tuple(dict.fromkeys(label.tolist()))
        classes, table = resolve_classes(native, mapping)
        return cls(
            stream,
            group,
            label,
            table[[native.index(x) for x in label]].astype(np.int64),
            tuple(classes),
            seconds,
            None if idle_s is None else np.asarray(idle_s, np.float64),
        )


def segmented(cache: StreamCache, touches: Touches, indices, params: SensationParams):
    """Contacts of the streams ``indices``: ``(X (M, len(FEATURES)), owner (M,) global touch index,
    per-touch contact counts (N,) (0 outside ``indices``), outside contacts per stream {i: n})``."""
    indices = sorted(indices)
    sub = [cache.streams[i] for i in indices]
    data = build(sub, params, contacts=[cache.contacts(i, params) for i in indices])
    offsets = {i: int(np.flatnonzero(touches.stream == i)[0]) for i in indices}
    X, owner_local = data.contact_arrays(FEATURES)
    local_to_global = np.concatenate([offsets[i] + np.arange(len(cache.streams[i].windows)) for i in indices])
    owner = local_to_global[owner_local] if len(owner_local) else owner_local
    counts = np.zeros(len(touches.stream), np.int64)
    counts[local_to_global] = data.contacts_per_touch
    outside = {i: int(src["idle_contacts"]) for i, src in zip(indices, data.sources)}
    return X, owner, counts, outside


def fitted(params: SensationParams, cache: StreamCache, indices) -> SensationParams:
    """``params`` with its fitted state learnt from the idle frames of the streams ``indices`` only
    (the per-taxel floor, when the settings ask for one)."""
    if not getattr(params, "needs_floor", False):
        return params
    idle = cache.idle(indices)
    if not idle:
        raise BadInputError("the taxel floor is learnt from idle frames, and these streams have none")
    return fit_taxel_floor(replace(params, taxel_floor=None), idle)
