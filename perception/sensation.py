"""Sensation layer: per-taxel normalisation and contact segmentation of ``*_comp`` skin frames.

Normalisation (per taxel, only pressure taxels: thermal pads and absent slots are ignored via
``perception.layout.taxel_layout(part).taxel``)::

    x_i = max(0, v_i - deadband) / (255 - deadband)          in 0..1

The ``*_comp`` stream is already baseline-compensated by the robot's skinManager; the dead band
absorbs its residual drift and the sensor noise floor (a few raw units), so each taxel maps its
own resting level to 0 and full scale to 1. Settings: ``perception.sensation_settings``; the
per-frame filters for real sensors (settings version 2, each off by default, which is version 1
exactly) run before the dead band: ``perception.frame_filters``.

Segmentation (one contact at a time per part, hysteresis on the part's activation
``a = max_i x_i``):

- a contact starts at the first frame with ``a > onset``;
- it goes on while ``a > offset`` (``offset < onset``, so noise near a threshold cannot split it);
- it ends at the last frame with ``a > offset``; a contact shorter than ``min_frames`` is dropped
  (a spike; default 60 ms worth of frames at the stream's rate), one that reaches ``max_frames``
  (default 10 s worth) is emitted at once with ``truncated=True`` and the
  part then waits for release (``a <= offset``) before a new contact can start;
- at the end of the stream (``flush``) an open contact of at least ``min_frames`` is emitted with
  ``truncated=True`` (it was cut by the end of the data).

Features of a contact (frames ``s..e``, active taxels of a frame: ``x_i > offset``), computed at
contact end by ``perception.features`` (definitions and units there and in ``constants.FEATURE_UNITS``):

- ``pressure``: mean over the frames of the mean ``x`` of that frame's active taxels (0..1);
- ``duration``: ``t_end - t_start + 1/rate`` (s), i.e. frames x frame period on a regular stream;
- ``peak``: largest ``x`` of any taxel; ``area``: largest number of simultaneously active taxels;
- ``centroid``: ``x``-weighted mean position of the active taxels over all frames, layout units;
- beyond the paper: ``area_mm2``, centroid ``travel`` and ``speed``, ``spread``, ``peaks``, ``rise_time``.

``Sensation.update`` (one frame, for live use) keeps an open contact's pressure-taxel values only
until ``_Accumulator.BLOCK`` of them are pending, then reduces them to per-frame quantities
(pressure, area, weight sum, weighted position moments) with ``_frame_quantities``, the function
``segment`` (whole arrays) uses; closing a contact reduces at most one pending block and sums the
per-frame quantities (a 10 s caress on the torso took ~2-5 ms at the close when all its frames were
reduced there). Every sum has a fixed order, so a frame gives the same bits in any stack of
frames: a frame's sums over its taxels are sequential (``add.accumulate``; numpy's pairwise
``sum`` groups terms by memory alignment and buffer boundaries, which differ between stacks:
measured, about 1 frame in 100 differed in the last bit), and the sums over a contact's frames are
exactly rounded (``math.fsum``). The two therefore return identical contacts (tests prove it, on
long contacts too).
"""

from __future__ import annotations

import numpy as np

from .constants import SKIN_PART_SIZES
from .errors import BadInputError, ConfigError
from .events import Contact, SkinFrame
from .features import FRAME_COLUMNS, contact_features, frame_quantities
from .frame_filters import FramePrefilter
from .layout import is_registered, taxel_layout
from .sensation_settings import SensationParams, active_level, estimate_rate, resolve_rate
from .skin_values import check_values


def _check_frame(values: np.ndarray, n: int, part: str, params: SensationParams) -> None:
    if values.ndim != 1 or values.shape[0] != n:
        raise BadInputError(f"skin frame for {part} has shape {values.shape}, expected ({n},)")
    check_values(values, f"skin frame for {part}", params.full_scale)


_max, _min = np.maximum.reduce, np.minimum.reduce
_UINT_VIEW: dict[np.dtype, np.dtype] = {
    np.dtype(np.float32): np.dtype(np.uint32),
    np.dtype(np.float64): np.dtype(np.uint64),
}
_U32 = np.dtype(np.uint32)


def _floor_bits(limit: float, ftype, utype):
    """Bit pattern of the largest ``ftype`` value <= ``limit`` (limit >= 0)."""
    v = ftype(limit)
    if float(v) > limit:
        v = np.nextafter(v, ftype(0))
    return int(np.array(v, dtype=ftype).view(utype)[()])


class _Accumulator:
    """One open contact: per-frame time, seq and activation, the pressure-taxel values still to
    reduce (at most ``BLOCK``), and the per-frame quantities (``features.FRAME_COLUMNS``) of the
    frames reduced so far, in arrays of ``max_frames`` rows (reused from one contact to the next)."""

    #: frames reduced together (a vectorised block costs about what 2-3 single frames would)
    BLOCK = 25

    __slots__ = ("count", "done", "quiet", "pending", "t", "seq", "a", "q")

    def __init__(self, capacity: int) -> None:
        self.count = 0  # frames in the contact (with the trailing frames below the offset)
        self.quiet = 0  # trailing frames at or below the offset (fewer than ``release_frames``)
        self.done = 0  # frames reduced
        self.pending: list[np.ndarray] = []
        self.t = np.zeros(capacity, np.float64)
        self.seq = np.zeros(capacity, np.int64)
        self.a = np.zeros(capacity, np.float64)
        self.q = np.zeros((capacity, len(FRAME_COLUMNS)), np.float64)

    def __len__(self) -> int:
        return self.count

    def reduce(self, pos: np.ndarray, params: "SensationParams") -> None:
        """Per-frame quantities of the pending frames (``_frame_quantities``, as ``segment``)."""
        if not self.pending:
            return
        i, k = self.done, self.done + len(self.pending)
        self.q[i:k] = _frame_quantities(np.stack(self.pending), pos, params)
        self.done = k
        self.pending.clear()


def _frame_quantities(values: np.ndarray, pos: np.ndarray, params: SensationParams) -> np.ndarray:
    """Per-frame contact quantities of ``values`` (F, m) raw taxel values: ``features.frame_quantities``
    (shape ``(F, len(FRAME_COLUMNS))``, raw dead-band-removed units) of the active taxels.

    A taxel is active when its raw value is above ``deadband + offset`` (compared in the values'
    own dtype, as ``Sensation.update`` does). Each sum runs along a frame's own row in sequence, so
    a frame's results do not depend on the other frames it is stacked with (``Sensation`` reduces
    blocks of an open contact).
    """
    active = values > active_level(params, values.dtype)
    w = np.where(active, values.astype(np.float64) - params.deadband, 0.0)
    return frame_quantities(w, active, pos)


def _make_contact(
    part: str,
    index: int,
    t: np.ndarray,
    seq: np.ndarray,
    a: np.ndarray,
    q: np.ndarray,
    truncated: bool,
    params: SensationParams,
    pitch: float,
) -> Contact:
    """The contact of frames with times ``t``, seqs ``seq``, activations ``a`` (raw) and per-frame
    quantities ``q`` (``_frame_quantities``); its features: ``features.contact_features``."""
    feats = contact_features(
        t,
        a,
        q,
        rate_hz=params.resolved()[0],
        scale=params.scale,
        pitch=pitch,
        floor=params.offset_raw,
        band=params.onset_raw - params.offset_raw,
    )
    return Contact(
        part=part,
        index=index,
        t_start=float(t[0]),
        t_end=float(t[-1]),
        seq_start=int(seq[0]),
        seq_end=int(seq[-1]),
        truncated=truncated,
        **feats,
    )


class _PartState:
    __slots__ = ("part", "n", "shape", "idx", "pos", "pitch", "last_t", "acc", "buffer", "waiting_release", "prefilter")

    def __init__(self, part: str, params: SensationParams) -> None:
        layout = taxel_layout(part)
        self.part = part
        self.n = layout.size
        self.shape = (layout.size,)
        self.idx = np.flatnonzero(layout.taxel)
        self.pos = layout.positions[self.idx].astype(np.float64)
        self.pitch = layout.pitch
        self.last_t = -np.inf
        self.acc: _Accumulator | None = None  # the open contact (``buffer``), None between contacts
        self.buffer: _Accumulator | None = None
        self.waiting_release = False
        self.prefilter = FramePrefilter(part, params) if params.filtered else None


class Sensation:
    """Incremental sensation over one or more skin parts.

    Args:
        parts: skin part names (keys of ``constants.SKIN_PART_SIZES``, or arrays registered with
            ``perception.layout.register_layout``).
        params: normalisation and segmentation parameters.
        rate_hz: the source's frame rate, used when ``params.rate_hz`` is None (``resolve_rate``);
            ``self.params`` holds the settings actually used.

    ``update(frame)`` takes one ``SkinFrame`` and returns the contacts that ended with it (usually
    none, at most one per part). A bad frame (unknown part, wrong length, NaN/inf, value out of
    range, time not after the part's previous frame) raises ``BadInputError`` and leaves the state
    unchanged, so the caller can record a ``BadFrame`` and go on. ``Contact.index`` numbers the
    contacts over all parts in the order they are emitted.
    """

    def __init__(self, parts, params: SensationParams = SensationParams(), rate_hz: float | None = None) -> None:
        parts = (parts,) if isinstance(parts, str) else tuple(parts)
        if not parts:
            raise ConfigError("sensation needs at least one skin part")
        for part in parts:
            if part not in SKIN_PART_SIZES and not is_registered(part):
                raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
        self.parts = parts
        self.params = params = resolve_rate(params, parts, rate_hz)
        _, self._min_frames, self._max_frames = params.resolved()
        self._release = int(params.release_frames)
        self._state = {p: _PartState(p, params) for p in parts}
        self._next_index = 0
        # hot-path constants (properties cost a call per frame)
        self._full_scale = float(params.full_scale)
        self._fast_level = float(params.deadband + params.onset_raw)
        # the same limits as bit patterns, rounded down to the float type so that the integer
        # comparison equals the float comparison exactly
        self._limit_bits, self._fast_bits = {}, {}
        for ftype, utype in ((np.float32, np.uint32), (np.float64, np.uint64)):
            self._limit_bits[np.dtype(utype)] = _floor_bits(self._full_scale, ftype, utype)
            self._fast_bits[np.dtype(utype)] = _floor_bits(self._fast_level, ftype, utype)

    @property
    def contacts_emitted(self) -> int:
        return self._next_index

    def in_contact(self, part: str) -> bool:
        """True while a contact is open on ``part``."""
        return self._state[part].acc is not None

    def open_since(self, part: str) -> float | None:
        """Time (s) of the first frame of the contact open on ``part`` (its ``t_start`` should it be
        emitted), or None when none is open."""
        acc = self._state[part].acc
        return float(acc.t[0]) if acc is not None and acc.count else None

    def update(self, frame: SkinFrame) -> list[Contact]:
        """Process one frame; returns the contacts that ended with it."""
        st = self._state.get(frame.part)
        if st is None:
            raise BadInputError(
                f"skin frame for part {frame.part!r}, which this sensation does not handle ({', '.join(self.parts)})"
            )
        values = frame.values
        if not isinstance(values, np.ndarray):
            values = np.asarray(values, dtype=np.float32)
        params = self.params
        t = frame.t
        if not t > st.last_t:  # also rejects NaN
            raise BadInputError(f"skin frame for {frame.part} at t={t} is not after the previous frame (t={st.last_t})")
        if values.shape != st.shape:
            raise BadInputError(f"skin frame for {frame.part} has shape {values.shape}, expected ({st.n},)")
        bits = _UINT_VIEW.get(values.dtype)
        if bits is not None and values.flags.c_contiguous:
            # One pass instead of min + max: as unsigned integers, non-negative IEEE floats keep
            # their order, while negatives (sign bit), NaN and inf sort above 255.0's pattern.
            hi_bits = int(_max(values.view(bits)))  # Python ints compare faster than numpy scalars
            if hi_bits > self._limit_bits[bits]:
                _check_frame(values, st.n, frame.part, params)  # raises (or passes a -0.0)
            quiet = hi_bits <= self._fast_bits[bits]
        else:
            hi = float(_max(values))
            if not (hi <= self._full_scale and _min(values) >= 0.0):  # also catches NaN
                _check_frame(values, st.n, frame.part, params)
            quiet = hi <= self._fast_level
        acc = st.acc
        if st.prefilter is not None:
            # the filters never raise a value, so a quiet float32 frame stays quiet: stateless ones
            # are skipped on it between contacts (the fast path stays fast with a gate or a floor)
            if quiet and acc is None and not st.waiting_release and st.prefilter.stateless and bits == _U32:
                st.last_t = t
                return []
            values = st.prefilter.apply(values, t)
            quiet = float(_max(values)) <= self._fast_level
        # fast path (most frames): nothing above the onset anywhere on the port, no open contact
        if quiet and acc is None and not st.waiting_release:
            st.last_t = t
            return []
        xv = values.take(st.idx)
        a = float(xv.max()) - params.deadband
        st.last_t = t
        if st.waiting_release:
            if a <= params.offset_raw:
                st.waiting_release = False  # released; the next onset starts a new contact
            return []
        if acc is None:
            if a <= params.onset_raw:
                return []
            if st.buffer is None:
                st.buffer = _Accumulator(self._max_frames)
            acc = st.acc = st.buffer
            acc.count = acc.done = acc.quiet = 0
            acc.pending.clear()
        elif a <= params.offset_raw:
            if acc.quiet + 1 >= self._release:
                return self._close(st, truncated=False)
            acc.quiet += 1  # held: the frames appended since the last one above the offset
            a = max(a, 0.0)  # a dip the contact goes on through (release_frames > 1)
        else:
            acc.quiet = 0
        i = acc.count
        acc.t[i] = float(t)
        acc.seq[i] = int(frame.seq)
        acc.a[i] = a
        acc.pending.append(xv)  # a copy (take), safe if the source reuses its buffer
        acc.count = i + 1
        if len(acc.pending) >= _Accumulator.BLOCK:
            acc.reduce(st.pos, params)
        if acc.count >= self._max_frames:
            out = self._close(st, truncated=True)
            st.waiting_release = True
            return out
        return []

    def flush(self) -> list[Contact]:
        """End of stream: emit every open contact long enough (``truncated=True``), reset."""
        out: list[Contact] = []
        for part in self.parts:
            st = self._state[part]
            if st.acc is not None:
                out += self._close(st, truncated=True)
            st.waiting_release = False
        return out

    def _close(self, st: _PartState, truncated: bool) -> list[Contact]:
        acc, st.acc = st.acc, None
        if acc is None or acc.count - acc.quiet < self._min_frames:
            return []
        acc.reduce(st.pos, self.params)
        k = acc.count - acc.quiet  # ends at its last frame above the offset
        contact = _make_contact(
            st.part, self._next_index, acc.t[:k], acc.seq[:k], acc.a[:k], acc.q[:k], truncated, self.params, st.pitch
        )
        self._next_index += 1
        return [contact]


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of the True runs of a 1-D bool array."""
    d = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def segment(
    values: np.ndarray,
    t: np.ndarray,
    part: str,
    params: SensationParams = SensationParams(),
    seq: np.ndarray | None = None,
    first_index: int = 0,
) -> list[Contact]:
    """Batch segmentation of a whole recording of one part (same contacts as ``Sensation``).

    Args:
        values: shape ``(T, n)``, ``*_comp`` values (0..255) of ``part``.
        t: shape ``(T,)``, strictly increasing source times, s.
        part: skin part name.
        params: sensation parameters.
        seq: shape ``(T,)`` frame sequence numbers (default ``0..T-1``).
        first_index: ``Contact.index`` of the first contact.

    Returns the contacts in time order; the end of the arrays acts as ``Sensation.flush()``.
    """
    layout = taxel_layout(part)
    values = np.asarray(values)
    t = np.asarray(t, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != layout.size:
        raise BadInputError(f"skin values for {part} have shape {values.shape}, expected (T, {layout.size})")
    if t.shape != (values.shape[0],):
        raise BadInputError(f"times have shape {t.shape}, expected ({values.shape[0]},)")
    seq = np.arange(len(t)) if seq is None else np.asarray(seq)
    if len(t) == 0:
        return []
    rate = estimate_rate(t) if len(t) > 1 else None  # the data's own rate: limits are counted in its frames
    params = resolve_rate(params.with_rate(rate), (part,), rate)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise BadInputError(f"times for {part} are not finite and strictly increasing")
    check_values(values, f"the skin block of {part}", params.full_scale)
    if params.filtered:  # as Sensation.update: row by row the same operations
        pre = FramePrefilter(part, params)
        values = pre.apply_block(values, t)
    idx = np.flatnonzero(layout.taxel)
    pos_xy = layout.positions[idx].astype(np.float64)
    # activation from the raw dtype (float32 -> float64 is exact, so this equals update()'s test)
    taxel_values = values[:, idx]
    a = taxel_values.max(axis=1).astype(np.float64) - params.deadband
    active = a > params.offset_raw
    starts, ends = _runs(active)
    above_onset = a > params.onset_raw
    _, min_frames, max_frames = params.resolved()
    release, n = int(params.release_frames), len(a)
    if release > 1 and len(starts) > 1:
        # runs of activity separated by fewer than ``release`` quiet frames are one stretch of a
        # contact (Sensation goes on through such a dip)
        cut = np.flatnonzero(starts[1:] - ends[:-1] >= release)
        starts, ends = starts[np.concatenate(([0], cut + 1))], ends[np.concatenate((cut, [len(ends) - 1]))]
    contacts: list[Contact] = []
    index = first_index
    for g0, g1 in zip(starts, ends):
        pos = g0
        while pos < g1:
            # a contact starts at the first onset frame of a stretch of activity (no onset: noise)
            cand = np.flatnonzero(above_onset[pos:g1])
            if len(cand) == 0:
                break
            s = pos + int(cand[0])
            # Sensation also holds up to release - 1 quiet frames after the stretch: max_frames is
            # reached when its last frame comes before the contact is released or the data end
            truncated, pos = False, g1
            if s + max_frames - 1 <= min(g1 + release - 2, n - 1):
                lit = np.flatnonzero(active[s : s + max_frames])
                e, truncated = s + int(lit[-1]) + 1, True
                # then it waits for a frame at or below the offset before a new onset
                quiet = np.flatnonzero(~active[s + max_frames : g1])
                pos = s + max_frames + int(quiet[0]) + 1 if len(quiet) else g1
            else:
                e = g1
                truncated = n - g1 < release  # cut by the end of the data (flush)
            if e - s < min_frames:
                continue
            q = _frame_quantities(taxel_values[s:e], pos_xy, params)
            contacts.append(
                _make_contact(
                    part, index, t[s:e], seq[s:e], np.maximum(a[s:e], 0.0), q, truncated, params, layout.pitch
                )
            )
            index += 1
    return contacts
