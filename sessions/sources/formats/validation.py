"""Raw arrays checked into an ``ImportRecording`` (every reader of the import format and of the
files read into it ends here): each problem one line naming the file, all of them collected."""

from __future__ import annotations

import json

import numpy as np

from perception.constants import COMP_FULL_SCALE, SKIN_PART_SIZES, TOUCH_CLASSES
from perception.errors import BadInputError
from .recording import FrameChunks, ImportRecording
from .segments import Segment


class Problems:
    """Collects validation problems (file: what is wrong) instead of stopping at the first."""

    def __init__(self, name: str) -> None:
        self.name, self.items = name, []

    def add(self, text: str) -> None:
        self.items.append(f"{self.name}: {text}")


class FrameStats:
    """NaN/inf count and first position, first negative, maximum of frames seen chunk by chunk."""

    def __init__(self) -> None:
        self.out = {"bad": 0, "first_bad": None, "first_negative": None, "max": 0.0}

    def add(self, i: int, rows: np.ndarray) -> None:
        """Rows ``i, i + 1, ...`` of the frames."""
        out = self.out
        if rows.dtype.kind in "iu":  # no NaN; compare in the stored type
            if rows.dtype.kind == "i" and out["first_negative"] is None and rows.min(initial=0) < 0:
                r, c = np.argwhere(rows < 0)[0]
                out["first_negative"] = (i + int(r), int(c), float(rows[r, c]))
            out["max"] = max(out["max"], float(rows.max(initial=0)))
            return
        x = rows
        bad = ~np.isfinite(x)
        if bad.any():
            out["bad"] += int(bad.sum())
            if out["first_bad"] is None:
                r, c = np.argwhere(bad)[0]
                out["first_bad"] = (i + int(r), int(c))
        with np.errstate(invalid="ignore"):
            neg = x < 0
        if out["first_negative"] is None and neg.any():
            r, c = np.argwhere(neg)[0]
            out["first_negative"] = (i + int(r), int(c), float(x[r, c]))
        finite = np.where(bad, 0.0, x)
        out["max"] = max(out["max"], float(finite.max(initial=0.0)))


def _frame_stats(chunks: FrameChunks) -> dict:
    """One pass over the frames (none when the reader already gathered them: ``chunks.stats``)."""
    if chunks.stats is not None:
        return chunks.stats
    stats = FrameStats()
    for i, rows in chunks:
        stats.add(i, rows)
    return stats.out


def _scaled_frames(chunks: FrameChunks, full_scale: float) -> np.ndarray:
    """The frames on the ``*_comp`` scale, float32 (T, n), filled chunk by chunk (the only full copy)."""
    out = np.empty(chunks.shape, np.float32)
    k = COMP_FULL_SCALE / full_scale
    for i, rows in chunks:
        out[i : i + len(rows)] = rows.astype(np.float64) * k
    return out


def check_and_build(
    probs: Problems,
    frames,
    t,
    seq,
    part,
    positions,
    full_scale,
    seg_start,
    seg_end,
    seg_label,
    seg_trial,
    metadata,
    source,
    allow_unknown_labels: bool,
    build: bool = True,
) -> ImportRecording | None:
    """Validate the raw arrays (``frames`` an array or ``FrameChunks``); return the recording when
    there is no problem (and ``build``; ``import --check`` validates without keeping the frames)."""
    if frames is None:
        probs.add("missing 'frames' (T, n) array")
        return None
    chunks = frames if isinstance(frames, FrameChunks) else FrameChunks.of(frames)
    if len(chunks.shape) != 2 or chunks.shape[0] < 1 or chunks.shape[1] < 1:
        probs.add(f"'frames' must be a (T, n) array with T, n >= 1, got shape {chunks.shape}")
        return None
    if not (np.issubdtype(chunks.dtype, np.floating) or np.issubdtype(chunks.dtype, np.integer)):
        probs.add(f"'frames' must be numeric, got dtype {chunks.dtype}")
        return None
    T, n = chunks.shape
    stats = _frame_stats(chunks)
    if stats["bad"]:
        r, c = stats["first_bad"]
        probs.add(f"'frames' has {stats['bad']} NaN/inf values (first at frame {r}, taxel {c})")
    if stats["first_negative"] is not None:
        r, c, v = stats["first_negative"]
        probs.add(f"'frames' has negative values (first at frame {r}, taxel {c}: {v}); 0 must mean no touch")
    if t is None:
        probs.add("missing 't' (T,) timestamps in s")
    else:
        t = np.asarray(t, dtype=np.float64).reshape(-1) if np.asarray(t).dtype.kind in "fiu" else None
        if t is None:
            probs.add("'t' must be numeric seconds")
        elif t.shape[0] != T:
            probs.add(f"'t' has {t.shape[0]} timestamps for {T} frames")
        elif not np.all(np.isfinite(t)):
            probs.add("'t' has NaN/inf timestamps")
        elif T > 1 and not np.all(np.diff(t) > 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            probs.add(f"'t' must be strictly increasing (frame {k}: {t[k]} after {t[k - 1]})")
    if seq is None:
        seq = np.arange(T, dtype=np.int64)
    else:
        seq = np.asarray(seq)
        if seq.dtype.kind not in "iu" or seq.shape != (T,):
            probs.add(f"'seq' must be ({T},) integers, got {seq.dtype} {seq.shape}")
        seq = seq.astype(np.int64, copy=False) if seq.dtype.kind in "iu" else seq
    if part is not None:
        part = str(part)
        if part not in SKIN_PART_SIZES:
            probs.add(
                f"unknown part {part!r} (known: {', '.join(SKIN_PART_SIZES)}); "
                "give 'positions' instead for a non-iCub array"
            )
            part = None
        elif SKIN_PART_SIZES[part] != n:
            probs.add(f"part {part} has {SKIN_PART_SIZES[part]} values a frame, 'frames' has {n}")
    if positions is not None:
        positions = np.asarray(positions)
        if positions.shape != (n, 2) or positions.dtype.kind not in "fiu":
            probs.add(
                f"'positions' must be ({n}, 2) numbers (one x, y per taxel), got {positions.dtype} {positions.shape}"
            )
            positions = None
        elif not np.all(np.isfinite(positions)):
            probs.add("'positions' has NaN/inf")
    if full_scale is None:
        full_scale = COMP_FULL_SCALE
    try:
        full_scale = float(np.asarray(full_scale).reshape(()))
    except (TypeError, ValueError):
        probs.add(f"'full_scale' must be one number, got {full_scale!r}")
        full_scale = COMP_FULL_SCALE
    if not (np.isfinite(full_scale) and full_scale > 0):
        probs.add(f"'full_scale' must be > 0, got {full_scale}")
        full_scale = COMP_FULL_SCALE
    elif not stats["bad"] and stats["max"] > full_scale * (1 + 1e-6):
        probs.add(f"'frames' exceeds full_scale {full_scale} (max {stats['max']:g})")

    segments: list[Segment] = []
    given = [x is not None for x in (seg_start, seg_end, seg_label)]
    if any(given) and not all(given):
        probs.add("segments need all of 'segment_start', 'segment_end' and 'segment_label'")
    elif all(given):
        s0 = np.asarray(seg_start).reshape(-1)
        s1 = np.asarray(seg_end).reshape(-1)
        lab = [str(x) for x in np.asarray(seg_label).reshape(-1)]
        tr = np.full(len(lab), -1, dtype=np.int64) if seg_trial is None else np.asarray(seg_trial).reshape(-1)
        if not (len(s0) == len(s1) == len(lab) == len(tr)):
            probs.add(
                f"segment arrays differ in length: start {len(s0)}, end {len(s1)}, label {len(lab)}, trial {len(tr)}"
            )
        elif s0.dtype.kind not in "fiu" or s1.dtype.kind not in "fiu" or tr.dtype.kind not in "iu":
            probs.add("'segment_start'/'segment_end' must be numbers (s), 'segment_trial' integers")
        else:
            t_ok = t is not None and len(t) == T
            unknown: dict[str, int] = {}
            for k, (a, b, name, trial) in enumerate(zip(s0, s1, lab, tr)):
                where = f"segment {k} ({name!r}, {a}..{b} s)"
                if not (np.isfinite(a) and np.isfinite(b) and b >= a):
                    probs.add(f"{where}: end must be >= start, both finite")
                    continue
                if not name:
                    probs.add(f"{where}: empty label")
                elif not allow_unknown_labels and name not in TOUCH_CLASSES:
                    unknown[name] = unknown.get(name, 0) + 1
                if t_ok and (b < t[0] or a > t[-1]):
                    probs.add(f"{where}: outside the recording ({t[0]}..{t[-1]} s)")
                if segments and a < segments[-1].start:
                    probs.add(f"{where}: segments must be in time order")
                segments.append(Segment(float(a), float(b), name, int(trial)))
            for name, count in unknown.items():
                probs.add(
                    f"label {name!r} ({count} segment{'s' if count > 1 else ''}) is not one of "
                    f"{', '.join(TOUCH_CLASSES)}; pass --allow-unknown-labels to keep other labels "
                    "(and map them with --label-mapping when training)"
                )
    if isinstance(metadata, (bytes, np.ndarray, str)):
        try:
            text = metadata.item() if isinstance(metadata, np.ndarray) else metadata
            text = text.decode() if isinstance(text, bytes) else str(text)
            metadata = json.loads(text) if text.strip() else {}
        except (ValueError, UnicodeDecodeError) as exc:
            probs.add(f"'metadata' is not JSON: {exc}")
            metadata = {}
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, dict):
        probs.add("'metadata' must be a JSON object")
        metadata = {}
    if probs.items or not build:
        return None
    if build == "lazy":  # frames stay in the file, read (and rescaled) chunk by chunk
        k = COMP_FULL_SCALE / full_scale

        def scaled(rows, _chunks=chunks):
            for i, r in _chunks:
                yield i, (r.astype(np.float64) * k).astype(np.float32)

        values = FrameChunks(chunks.shape, np.float32, scaled)
    else:
        values = _scaled_frames(chunks, full_scale)
    return ImportRecording(
        frames=values,
        t=t,
        seq=seq,
        part=part,
        positions=None if positions is None else positions.astype(np.float32),
        segments=tuple(segments),
        full_scale=full_scale,
        metadata=metadata,
        source=source,
    )


def make_recording(
    frames,
    t,
    *,
    part: str | None = None,
    positions=None,
    seq=None,
    segments=(),
    full_scale: float = COMP_FULL_SCALE,
    metadata: dict | None = None,
    allow_unknown_labels: bool = False,
) -> ImportRecording:
    """Build a validated ``ImportRecording`` in memory (``segments``: ``Segment`` or tuples)."""
    segs = [s if isinstance(s, Segment) else Segment(*s) for s in segments]
    probs = Problems("recording")
    if part is None and positions is None:
        probs.add("give 'part' (an iCub skin part) or 'positions' (n, 2) taxel layout")
    rec = check_and_build(
        probs,
        frames,
        t,
        seq,
        part,
        positions,
        full_scale,
        np.array([s.start for s in segs], float) if segs else None,
        np.array([s.end for s in segs], float) if segs else None,
        np.array([s.label for s in segs], str) if segs else None,
        np.array([s.trial for s in segs], np.int64) if segs else None,
        metadata or {},
        None,
        allow_unknown_labels,
    )
    if probs.items:
        raise BadInputError("; ".join(probs.items))
    return rec
