"""The generic import format for labelled touch recordings from any tactile array (docs/formats.md).

Two containers hold the same content:

* ``.npz`` (``numpy.savez``): ``format`` = ``"touch-emotion-import"``, ``version`` = 1, ``frames``
  (T, n), ``t`` (T,) s, ``part`` (an iCub part name) and/or ``positions`` (n, 2) taxel layout,
  optional ``seq`` (T,), ``full_scale``, ``segment_start`` / ``segment_end`` (S,) s,
  ``segment_label`` (S,) str, ``segment_trial`` (S,) int, ``metadata`` (JSON string).
* ``.csv``: ``# key: value`` header lines (``format``, ``version``, ``part`` or ``n_taxels``,
  ``full_scale``, ``metadata``), a column header ``t,[seq,]v0,...,v<n-1>``, one row per frame; the
  labelled segments in a sidecar ``<stem>.segments.csv`` (``start,end,label[,trial]``), the taxel
  layout (if any) in a sidecar ``<stem>.positions.csv`` (``x,y``, n rows).

``load_recording`` validates and returns a ``LabelledRecording`` with values rescaled to the
``*_comp`` scale (0 = no touch, 255 = ``full_scale``), so the iCub thresholds apply unchanged.
"""
from __future__ import annotations

import csv
import io
import itertools
import json
import os
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE, SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from .base import RecordedPace

FORMAT_NAME = "touch-emotion-import"
FORMAT_VERSION = 1
_NPZ_KEYS = {
    "format", "version", "frames", "t", "seq", "part", "positions", "full_scale",
    "segment_start", "segment_end", "segment_label", "segment_trial", "metadata",
}


@dataclass(frozen=True)
class Segment:
    """One labelled stretch of a recording: a touch of class ``label`` from ``start`` to ``end`` (s).

    ``trial`` groups segments into trials (the paper's repeated contacts of one instructed touch);
    -1 when the recording has no trials.
    """

    start: float
    end: float
    label: str
    trial: int = -1


@dataclass(frozen=True, eq=False)
class LabelledRecording:
    """A touch recording with labelled segments, from any tactile array.

    Attributes:
        frames: shape ``(T, n)`` float32, taxel values on the ``*_comp`` scale (0 = no touch,
            255 = the sensor's full scale).
        t: shape ``(T,)`` float64, strictly increasing, s (recording clock).
        seq: shape ``(T,)`` int64, frame sequence numbers (``arange(T)`` when not given).
        part: iCub skin part name when the array is an iCub part (then n = its port length), else None.
        positions: shape ``(n, 2)`` float32 taxel layout in layout units (about mm), or None.
        segments: labelled segments in time order.
        full_scale: the sensor value the file gave as full scale (rescaled to 255 in ``frames``).
        metadata: free JSON metadata (sensor, rate, pseudonym, ...).
        source: the file it was loaded from (None when built in memory).
    """

    frames: np.ndarray
    t: np.ndarray
    seq: np.ndarray
    part: str | None = None
    positions: np.ndarray | None = None
    segments: tuple[Segment, ...] = ()
    full_scale: float = COMP_FULL_SCALE
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str | None = None

    @property
    def n_taxels(self) -> int:
        return int(self.frames.shape[1])

    @property
    def taxel_positions(self) -> np.ndarray | None:
        """``(n, 2)`` taxel positions: the file's ``positions``, else the iCub part's layout, else None."""
        if self.positions is not None:
            return self.positions
        if self.part is not None:
            from perception.layout import taxel_layout

            return taxel_layout(self.part).positions
        return None

    @property
    def labels(self) -> tuple[str, ...]:
        """Segment labels in segment order."""
        return tuple(s.label for s in self.segments)

    @property
    def rate_hz(self) -> float:
        """Frame rate from the timestamps (``perception.sensation_settings.estimate_rate``; ``SKIN_RATE_HZ``
        with fewer than two frames)."""
        if len(self.t) < 2:
            return SKIN_RATE_HZ
        from perception.sensation_settings import estimate_rate

        return estimate_rate(self.t)

    def segment_slice(self, segment: Segment) -> slice:
        """Frame index range ``[i, j)`` with ``segment.start <= t < =segment.end``."""
        i = int(np.searchsorted(self.t, segment.start, side="left"))
        j = int(np.searchsorted(self.t, segment.end, side="right"))
        return slice(i, j)

    def segment_frames(self, segment: Segment) -> tuple[np.ndarray, np.ndarray]:
        """``(frames (m, n) float32, t (m,))`` of one segment."""
        sl = self.segment_slice(segment)
        return self.frames[sl], self.t[sl]


class _Problems:
    """Collects validation problems (file: what is wrong) instead of stopping at the first."""

    def __init__(self, name: str) -> None:
        self.name, self.items = name, []

    def add(self, text: str) -> None:
        self.items.append(f"{self.name}: {text}")


#: Working size of one chunk of frames as float64 (``import --check``, loading and replay read
#: frames in chunks of CHUNK_BYTES / (8 n) rows, so memory stays at a small multiple of this plus
#: the float32 frames actually kept).
CHUNK_BYTES = 8 << 20


class FrameChunks:
    """The ``frames`` (T, n) of an import file, read in row chunks of about ``CHUNK_BYTES``.

    Built on an in-memory array (``FrameChunks.of``), on an ``.npz`` member read straight from
    the compressed stream (``_NpzArchive.frames``) or on a CSV body parsed a chunk of lines at a
    time (``_CsvFile``). Iterating yields ``(first_row, rows)`` with ``rows`` in the stored dtype.
    """

    def __init__(self, shape, dtype, reader, stats: dict | None = None) -> None:
        self.shape, self.dtype, self._reader = tuple(shape), np.dtype(dtype), reader
        #: ``_frame_stats`` of the frames when the reader gathered them on a first pass (CSV)
        self.stats = stats

    @classmethod
    def of(cls, array) -> "FrameChunks":
        a = np.asarray(array)

        def read(rows):
            for i in range(0, len(a), rows):
                yield i, a[i:i + rows]

        return cls(a.shape, a.dtype, read)

    @property
    def rows_per_chunk(self) -> int:
        n = self.shape[1] if len(self.shape) == 2 else 1
        return max(1, CHUNK_BYTES // max(1, n * 8))  # rows are converted to float64 on the way

    def __iter__(self):
        return iter(self._reader(self.rows_per_chunk))


class _FrameStats:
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
    stats = _FrameStats()
    for i, rows in chunks:
        stats.add(i, rows)
    return stats.out


def _scaled_frames(chunks: FrameChunks, full_scale: float) -> np.ndarray:
    """The frames on the ``*_comp`` scale, float32 (T, n), filled chunk by chunk (the only full copy)."""
    out = np.empty(chunks.shape, np.float32)
    k = COMP_FULL_SCALE / full_scale
    for i, rows in chunks:
        out[i:i + len(rows)] = rows.astype(np.float64) * k
    return out


def _check_and_build(
    probs: _Problems, frames, t, seq, part, positions, full_scale, seg_start, seg_end, seg_label,
    seg_trial, metadata, source, allow_unknown_labels: bool, build: bool = True,
) -> LabelledRecording | None:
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
        probs.add(f"'frames' has negative values (first at frame {r}, taxel {c}: {v}); "
                  "0 must mean no touch")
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
            probs.add(f"unknown part {part!r} (known: {', '.join(SKIN_PART_SIZES)}); "
                      "give 'positions' instead for a non-iCub array")
            part = None
        elif SKIN_PART_SIZES[part] != n:
            probs.add(f"part {part} has {SKIN_PART_SIZES[part]} values a frame, 'frames' has {n}")
    if positions is not None:
        positions = np.asarray(positions)
        if positions.shape != (n, 2) or positions.dtype.kind not in "fiu":
            probs.add(f"'positions' must be ({n}, 2) numbers (one x, y per taxel), got {positions.dtype} {positions.shape}")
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
            probs.add(f"segment arrays differ in length: start {len(s0)}, end {len(s1)}, "
                      f"label {len(lab)}, trial {len(tr)}")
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
                probs.add(f"label {name!r} ({count} segment{'s' if count > 1 else ''}) is not one of "
                          f"{', '.join(TOUCH_CLASSES)}; pass --allow-unknown-labels to keep other labels "
                          "(and map them with --mapping when training)")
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
    return LabelledRecording(
        frames=values, t=t, seq=seq, part=part,
        positions=None if positions is None else positions.astype(np.float32),
        segments=tuple(segments), full_scale=full_scale, metadata=metadata, source=source,
    )


class _NpzArchive:
    """An ``.npz`` opened lazily: each member's header is checked against the bytes the archive
    holds before anything is read (a header claiming 1 TB is a problem, not an allocation), small
    members are read whole, ``frames`` in chunks (``FrameChunks``)."""

    def __init__(self, path: Path) -> None:
        import zipfile

        self.path = path
        self.zf = zipfile.ZipFile(path)  # BadZipFile / OSError: the caller reports it
        self.members = {n[:-4]: n for n in self.zf.namelist() if n.endswith(".npy")}

    def close(self) -> None:
        self.zf.close()

    def _open(self, key, zf=None):
        from numpy.lib import format as npy

        zf = zf or self.zf
        info = zf.getinfo(self.members[key])
        f = zf.open(info)
        version = npy.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = npy.read_array_header_2_0(f)
        else:
            raise ValueError(f"unsupported .npy version {version}")
        if dtype.hasobject:
            raise ValueError(f"'{key}' holds Python objects (not allowed)")
        declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
        held = info.file_size - f.tell()
        if declared != held:
            raise ValueError(f"'{key}' header claims shape {shape} of {dtype} ({declared:,} bytes) but the archive "
                             f"holds {held:,} bytes for it (truncated or corrupt file)")
        return f, shape, fortran, dtype

    def array(self, key) -> np.ndarray:
        f, shape, fortran, dtype = self._open(key)
        with f:
            data = f.read()
        a = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
        return a.copy() if a.size and not a.flags.writeable else a

    def frames(self, key="frames") -> FrameChunks:
        f, shape, fortran, dtype = self._open(key)
        f.close()
        if fortran or len(shape) != 2:  # rows are not contiguous (or not a table): read it whole
            return FrameChunks.of(self.array(key))
        row_bytes = int(shape[1]) * dtype.itemsize

        def read(rows):
            import zipfile

            # its own handle: the frames can be read (replayed) after the archive was closed
            with zipfile.ZipFile(self.path) as zf:
                g, *_ = self._open(key, zf)
                yield from _rows(g, rows)

        def _rows(g, rows):
            import zipfile
            import zlib

            with g:
                done = 0
                while done < shape[0]:
                    k = min(rows, shape[0] - done)
                    try:
                        data = g.read(k * row_bytes)
                    except (OSError, EOFError, ValueError, zlib.error, zipfile.BadZipFile) as exc:
                        raise BadInputError(f"{self.path}: 'frames' unreadable after {done} rows "
                                            f"({type(exc).__name__}: {exc})") from None
                    if len(data) != k * row_bytes:
                        raise BadInputError(f"{self.path}: 'frames' ends after {done} of {shape[0]} rows (truncated file)")
                    yield done, np.frombuffer(data, dtype=dtype).reshape(k, shape[1])
                    done += k

        return FrameChunks(shape, dtype, read)


def _npz_error(path: Path, exc: Exception) -> str:
    return f"not a readable .npz file ({type(exc).__name__}: {exc})"


def _read_npz(path: Path, probs: _Problems, allow_unknown_labels: bool, build: bool = True) -> LabelledRecording | None:
    import zipfile
    import zlib

    readable = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error, MemoryError)
    try:
        z = _NpzArchive(path)
    except readable as exc:
        probs.add(_npz_error(path, exc))
        return None
    try:
        arrays = {}
        for k in z.members:
            arrays[k] = z.frames(k) if k == "frames" else z.array(k)
        return _npz_build(path, probs, arrays, allow_unknown_labels, build)
    except readable as exc:
        probs.add(_npz_error(path, exc))
        return None
    except BadInputError as exc:
        probs.add(str(exc).removeprefix(f"{path}: "))
        return None
    finally:
        z.close()


def _npz_build(path: Path, probs: _Problems, arrays: dict, allow_unknown_labels: bool, build: bool):
    fmt = arrays.get("format")
    if fmt is None or str(fmt) != FORMAT_NAME:
        probs.add(f"'format' must be {FORMAT_NAME!r}, got {None if fmt is None else str(fmt)!r}")
    version = arrays.get("version")
    if version is None or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
        probs.add(f"'version' must be {FORMAT_VERSION}, got {None if version is None else version.tolist()!r}")
    unknown = sorted(set(arrays) - _NPZ_KEYS)
    if unknown:
        probs.add(f"unknown keys {unknown} (known: {sorted(_NPZ_KEYS)})")
    if "part" not in arrays and "positions" not in arrays:
        probs.add("give 'part' (an iCub skin part) or 'positions' (n, 2) taxel layout")
    return _check_and_build(
        probs, arrays.get("frames"), arrays.get("t"), arrays.get("seq"),
        None if "part" not in arrays else str(arrays["part"]), arrays.get("positions"),
        arrays.get("full_scale"), arrays.get("segment_start"), arrays.get("segment_end"),
        arrays.get("segment_label"), arrays.get("segment_trial"), arrays.get("metadata"),
        str(path), allow_unknown_labels, build,
    )


def sidecar(path: str | os.PathLike, kind: str) -> Path:
    """``<stem>.segments.csv`` / ``<stem>.positions.csv`` beside a CSV recording."""
    p = Path(path)
    return p.with_name(f"{p.stem}.{kind}.csv")


#: CSV body lines parsed together at most (numpy's C parser on a clean chunk, the exact per-line
#: parser on a chunk holding a bad, blank or '#' line); fewer for wide rows, so that a chunk stays
#: about ``CHUNK_BYTES`` as float64
_CSV_CHUNK_LINES = 2000
#: problems of single lines listed per file; the rest are counted in one more line
_MAX_LINE_PROBLEMS = 100


def _csv_rows(lines: list[str], first: int, n_columns: int, has_seq: bool, header: dict, problems: list | None):
    """Parse CSV body lines numbered from ``first``: an ``(k, n_columns)`` float64 array of the
    good rows. ``problems`` (a list, or None to raise ``BadInputError`` at the first bad line)
    collects ``line N: ...`` texts; ``#`` lines update ``header``."""
    if not any(ln.startswith("#") for ln in lines):
        try:
            a = np.loadtxt(lines, dtype=np.float64, delimiter=",", ndmin=2, comments=None)
        except ValueError:
            a = None
        if a is not None and a.shape[1:] == (n_columns,) and (not has_seq or np.array_equal(a[:, 1], np.trunc(a[:, 1]))):
            return a
    rows = []
    for k, line in enumerate(lines):
        number = first + k
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                header[key.strip().lower()] = value.strip()
            continue
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != n_columns:
            text = f"line {number}: {len(cells)} cells, expected {n_columns}"
        else:
            try:
                row = [float(c) for c in cells]
                if has_seq:
                    int(cells[1])
                rows.append(row)
                continue
            except ValueError as exc:
                text = f"line {number}: not a number ({exc})"
        if problems is None:
            raise BadInputError(text)
        problems.append(text)
    return np.array(rows, dtype=np.float64).reshape(len(rows), n_columns)


class _CsvFile:
    """An import CSV opened for streaming: the ``#`` header and column header read at open, the
    body (one row per frame) parsed a chunk of lines at a time, as often as needed."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.header: dict[str, str] = {}
        self.columns: list[str] | None = None
        self.column_line = 0
        self.body_offset = 0
        with open(path, "r", errors="replace", newline="") as fh:
            number = 0
            while line := fh.readline():
                number += 1
                if line.startswith("#"):
                    key, sep, value = line[1:].partition(":")
                    if sep:
                        self.header[key.strip().lower()] = value.strip()
                elif line.strip():
                    self.columns = [c.strip() for c in line.split(",")]
                    self.column_line = number
                    self.body_offset = fh.tell()
                    break

    def chunks(self, lines_per_chunk: int, problems: list | None = None, n_columns: int | None = None, has_seq: bool = False):
        """``(first_row, rows (k, n_columns) float64)`` over the body (see ``_csv_rows``)."""
        n_columns = n_columns or len(self.columns)
        with open(self.path, "r", errors="replace", newline="") as fh:
            fh.seek(self.body_offset)
            number, done = self.column_line + 1, 0
            while lines := list(itertools.islice(fh, lines_per_chunk)):
                rows = _csv_rows(lines, number, n_columns, has_seq, self.header, problems)
                number += len(lines)
                if len(rows):
                    yield done, rows
                    done += len(rows)


def _read_csv(path: Path, probs: _Problems, allow_unknown_labels: bool, build=True) -> LabelledRecording | None:
    csv_file = _CsvFile(path)
    header = csv_file.header
    columns = csv_file.columns
    if columns is None:
        _csv_header_problems(header, probs)
        probs.add("no column header and no frames")
        return None
    if not columns or columns[0] != "t":
        _csv_header_problems(header, probs)
        probs.add(f"line {csv_file.column_line}: the column header must start with 't' (got {columns[0]!r})")
        return None
    has_seq = len(columns) > 1 and columns[1] == "seq"
    value_cols = columns[2 if has_seq else 1:]
    expected = [f"v{i}" for i in range(len(value_cols))]
    if value_cols != expected:
        _csv_header_problems(header, probs)
        probs.add(f"line {csv_file.column_line}: value columns must be v0..v{len(value_cols) - 1} in order")
        return None
    n = len(value_cols)
    # first pass: structure (every line a row of numbers), the times and sequence numbers (8-16
    # bytes a frame); the frames themselves are read again, chunk by chunk, when needed
    # (and the value checks of the frames, so that validating does not parse them twice)
    line_problems: list[str] = []
    ts, seqs, T = [], [], 0
    stats = _FrameStats()
    lines_per_chunk = max(1, min(_CSV_CHUNK_LINES, CHUNK_BYTES // (8 * len(columns))))
    for i, rows in csv_file.chunks(lines_per_chunk, line_problems, has_seq=has_seq):
        ts.append(rows[:, 0].copy())
        if has_seq:
            seqs.append(rows[:, 1].astype(np.int64))
        stats.add(i, rows[:, len(columns) - n:])
        T += len(rows)
        if len(line_problems) > _MAX_LINE_PROBLEMS:
            break
    _csv_header_problems(header, probs)  # '#' lines below the column header count too
    for text in line_problems[:_MAX_LINE_PROBLEMS]:
        probs.add(text)
    if len(line_problems) > _MAX_LINE_PROBLEMS:
        probs.add(f"more than {_MAX_LINE_PROBLEMS} bad lines; stopped checking")
    if probs.items:
        return None
    if not T:
        probs.add("no frames")
        return None
    t = np.concatenate(ts)
    seq = np.concatenate(seqs) if has_seq else None

    def frame_rows(rows_per_chunk):
        done = 0
        for i, rows in csv_file.chunks(rows_per_chunk, None, has_seq=has_seq):
            if i + len(rows) > T:
                break
            done = i + len(rows)
            yield i, rows[:, len(columns) - n:]
        if done != T:
            raise BadInputError(f"{path}: the file changed while it was read ({done} of {T} frames)")

    frames = FrameChunks((T, n), np.float64, frame_rows, stats=stats.out)
    n_taxels = header.get("n_taxels")
    if n_taxels is not None and n_taxels != str(n):
        probs.add(f"'# n_taxels: {n_taxels}' but {n} value columns")
    part = header.get("part")
    positions = None
    pos_path = sidecar(path, "positions")
    if pos_path.exists():
        try:
            positions = np.loadtxt(pos_path, delimiter=",", skiprows=1, ndmin=2)
        except ValueError as exc:
            probs.add(f"{pos_path.name}: not an x,y table ({exc})")
    if part is None and positions is None:
        probs.add(f"give '# part: <iCub part>' or a {pos_path.name} taxel layout")
    seg = [None] * 4
    seg_path = sidecar(path, "segments")
    if seg_path.exists():
        with open(seg_path, newline="") as fh:
            reader = csv.DictReader(fh)
            fields = reader.fieldnames or []
            if not {"start", "end", "label"} <= set(fields):
                probs.add(f"{seg_path.name}: header must be start,end,label[,trial], got {','.join(fields)}")
            else:
                s0, s1, lab, tr = [], [], [], []
                for k, row in enumerate(reader, start=2):
                    try:
                        s0.append(float(row["start"]))
                        s1.append(float(row["end"]))
                        lab.append((row["label"] or "").strip())
                        tr.append(int(row["trial"]) if row.get("trial") not in (None, "") else -1)
                    except (ValueError, TypeError) as exc:
                        probs.add(f"{seg_path.name}: line {k}: {exc}")
                seg = [np.asarray(s0, float), np.asarray(s1, float), np.asarray(lab, str), np.asarray(tr, np.int64)]
    return _check_and_build(
        probs, frames, t, seq, part,
        positions, header.get("full_scale"), *seg, header.get("metadata"), str(path), allow_unknown_labels, build,
    )


def _csv_header_problems(header: dict, probs: _Problems) -> None:
    if header.get("format") != FORMAT_NAME:
        probs.add(f"first lines must include '# format: {FORMAT_NAME}' (got {header.get('format')!r})")
    if header.get("version") != str(FORMAT_VERSION):
        probs.add(f"'# version: {FORMAT_VERSION}' missing or different (got {header.get('version')!r})")


def validate(path: str | os.PathLike, allow_unknown_labels: bool = False) -> list[str]:
    """Every problem of an import file (``.npz`` or ``.csv``), one line each; empty when valid."""
    return _load(path, allow_unknown_labels, build=False)[1]


def _load(path, allow_unknown_labels, build: bool = True):
    p = Path(path)
    probs = _Problems(str(p))
    if not p.is_file():
        probs.add("no such file")
        return None, probs.items
    suffix = p.suffix.lower()
    if suffix == ".npz":
        rec = _read_npz(p, probs, allow_unknown_labels, build)
    elif suffix == ".csv":
        rec = _read_csv(p, probs, allow_unknown_labels, build)
    elif suffix == ".xdf":  # a LabRecorder file: a tactile stream and touch markers (sessions.sources.xdf)
        from sessions.sources.xdf import read_xdf

        rec = read_xdf(p, probs, allow_unknown_labels, build)
    else:
        probs.add(f"unknown import file type {suffix!r} (expected .npz, .csv or .xdf)")
        rec = None
    return rec, probs.items


def load_recording(path: str | os.PathLike, allow_unknown_labels: bool = False, lazy: bool = False) -> LabelledRecording:
    """Load and validate an import file (``lazy``: ``frames`` is a ``FrameChunks`` read from the
    file on demand, float32 on the ``*_comp`` scale, instead of an array; ``.npz`` and ``.csv``).

    Raises:
        BadInputError: the file is not valid; the message names the first problem and how many more.
    """
    rec, problems = _load(path, allow_unknown_labels, build="lazy" if lazy else True)
    if problems:
        more = f" (and {len(problems) - 1} more problems; run 'touch-emotion import --check')" if len(problems) > 1 else ""
        raise BadInputError(problems[0] + more)
    assert rec is not None
    return rec


def frame_rows(frames):
    """``(first_row, rows float32)`` chunks of a recording's frames (an array or ``FrameChunks``)."""
    chunks = frames if isinstance(frames, FrameChunks) else FrameChunks.of(frames)
    for i, rows in chunks:
        yield i, np.asarray(rows, dtype=np.float32)


def load_checked(path: str | os.PathLike, allow_unknown_labels: bool = False) -> tuple[LabelledRecording | None, list[str]]:
    """``(recording, problems)`` in one pass of validation: the recording (frames read lazily, as
    ``load_recording(lazy=True)``) when there is no problem, else None with every problem."""
    return _load(path, allow_unknown_labels, build="lazy")


def check_recording(path, params=None, allow_unknown_labels: bool = False,
                    recording: LabelledRecording | None = None) -> tuple[LabelledRecording, list[str]]:
    """The warnings of ``import --check`` for a valid import file (one line each), frames read in
    chunks (memory: a few chunks, whatever the recording's length):

    - timestamps that look like milliseconds, a rate below 5 Hz, or an irregular rate;
    - idle frames (outside every labelled segment) with a taxel above the onset: spikes;
    - labelled segments with no contact, or with many (> 3), under the sensation settings ``params``
      (``perception.sensation_settings.SensationParams``; default: the iCub defaults).

    ``recording``: the file already loaded (``load_checked``), so it is not validated again.
    """
    from perception.sensation import Sensation
    from perception.sensation_settings import SensationParams

    rec = recording or load_recording(path, allow_unknown_labels=allow_unknown_labels, lazy=True)
    warn: list[str] = []
    t = rec.t
    if len(t) > 1:
        d = np.diff(t)
        med = float(np.median(d))
        if med >= 1.0:
            warn.append(f"timestamps look like milliseconds or frame counts (median interval {med:g} 's'); 't' must be seconds")
        elif med > 0.2:
            warn.append(f"frame rate {1 / med:.3g} Hz is below 5 Hz: contacts shorter than {2 * med:.2g} s cannot be segmented")
        irregular = float(np.mean(np.abs(d - med) > 0.5 * med))
        if irregular > 0.05:
            warn.append(f"irregular frame rate: {100 * irregular:.1f} % of intervals differ from the median "
                        f"({med * 1e3:.3g} ms) by more than half (dropped frames or a jittery clock)")
    params = params or SensationParams()
    part = rec.part or array_layout_name(rec)
    sens = Sensation([part], params, rate_hz=rec.rate_hz)
    starts = np.array([s.start for s in rec.segments])
    ends = np.array([s.end for s in rec.segments])
    per_segment = np.zeros(len(rec.segments), dtype=np.int64)
    onset_level = params.deadband + params.onset_raw
    from perception.segmentation_hints import IdleNoiseMeter, empty_touch_cause, idle_causes

    # what segmentation takes off each taxel: the learnt floor (hot taxels masked), else nothing
    seen = (params.taxel_floor.effective_floor(part, rec.n_taxels) if params.taxel_floor is not None else 0.0)
    meter = None  # spikes counted above each taxel's resting level, the first chunk's idle median
    seg_peak = np.full(len(rec.segments), -np.inf)
    seg_above = np.zeros(len(rec.segments), np.int64)
    seg_strength = np.full(len(rec.segments), -np.inf)
    seg_taxels = np.zeros(len(rec.segments), np.int64)
    contacts = []
    seq = rec.seq
    for i, rows in frame_rows(rec.frames):
        tt = t[i:i + len(rows)]
        k = np.searchsorted(starts, tt, side="right") - 1
        idle = (k < 0) | (tt > ends[np.maximum(k, 0)]) if len(starts) else np.ones(len(tt), bool)
        if meter is None and idle.sum() >= 10:
            meter = IdleNoiseMeter(params, rec.n_taxels, rest=(seen if params.taxel_floor is not None
                                                                else np.median(rows[idle], axis=0)))
        if meter is not None:
            meter.add(rows[idle])
        inside = ~idle
        if inside.any():
            peak = (rows[inside] - seen).max(axis=1)
            np.maximum.at(seg_peak, k[inside], peak)
            np.add.at(seg_above, k[inside], peak > onset_level)
            rested = rows[inside] - (meter.rest if meter is not None else 0.0)
            strength, lit = rested.max(axis=1), (rested > onset_level).sum(axis=1)
            for seg in np.unique(k[inside]):  # taxels lit at each segment's strongest frame
                m = k[inside] == seg
                j = int(np.argmax(strength[m]))
                if strength[m][j] > seg_strength[seg]:
                    seg_strength[seg], seg_taxels[seg] = strength[m][j], lit[m][j]
        for j, row in enumerate(rows):
            contacts += sens.update(SkinFrame(part, int(seq[i + j]), float(tt[j]), 0.0, row))
    contacts += sens.flush()
    held = np.zeros(len(rec.segments), bool)
    idle_contacts = 0
    for c in contacts:
        k = int(np.searchsorted(starts, c.t_start, side="right")) - 1
        if k >= 0 and c.t_start <= ends[k]:
            per_segment[k] += 1
        else:
            idle_contacts += 1
        held |= (c.t_start < starts) & (c.t_end >= starts)
    touched = np.isfinite(seg_strength)
    causes = (idle_causes(meter.result(), params, float(np.median(seg_taxels[touched])) if touched.any() else None)
              if meter is not None else [])
    harm = idle_contacts > 0.2 * max(1, len(rec.segments)) or held.any()  # the idle frames made contacts
    if causes and harm:
        warn.append(f"{idle_contacts} contacts start outside the labelled segments"
                    + (f" and {int(held.sum())} segments fall inside a contact begun before them" if held.any() else "")
                    + ": " + "; ".join(c.replace("idle frames have", "idle frames (outside the labelled segments) have", 1)
                                       for c in causes))
    elif meter is not None and meter.spiky:
        noise = meter.result()
        warn.append(f"{noise.spiky} of {noise.frames} idle frames (outside the labelled segments) have a taxel above the "
                    f"onset level ({onset_level:.3g} raw; up to {noise.peak:.3g} raw above the resting level, median "
                    f"{int(np.median(noise.active_counts))} taxel(s)): spikes or unlabelled touching; "
                    f"{idle_contacts} contact(s) start there under these settings")
    if len(rec.segments):
        empty, many = per_segment == 0, int(np.sum(per_segment > 3))
        if empty.any():
            lo = params.min_frames if params.min_frames is not None else params.with_frame_limits(rec.rate_hz).min_frames
            warn.append(f"{int(empty.sum())} of {len(rec.segments)} labelled segments have no contact under these sensation "
                        f"settings ({params.describe()}): "
                        + empty_touch_cause(seg_peak[empty], seg_above[empty], params, lo, held[empty]))
        if many:
            fix = "; ".join(causes) if causes else (
                f"touches split into pieces: a lower --offset (now {params.offset:g}) or a higher --min-frames "
                f"(now {params.min_frames if params.min_frames is not None else params.with_frame_limits(rec.rate_hz).min_frames})")
            warn.append(f"{many} of {len(rec.segments)} labelled segments have more than 3 contacts (max "
                        f"{int(per_segment.max())}): {fix}")
    return rec, warn


def make_recording(
    frames, t, *, part: str | None = None, positions=None, seq=None, segments=(),
    full_scale: float = COMP_FULL_SCALE, metadata: dict | None = None, allow_unknown_labels: bool = False,
) -> LabelledRecording:
    """Build a validated ``LabelledRecording`` in memory (``segments``: ``Segment`` or tuples)."""
    segs = [s if isinstance(s, Segment) else Segment(*s) for s in segments]
    probs = _Problems("recording")
    if part is None and positions is None:
        probs.add("give 'part' (an iCub skin part) or 'positions' (n, 2) taxel layout")
    rec = _check_and_build(
        probs, frames, t, seq, part, positions, full_scale,
        np.array([s.start for s in segs], float) if segs else None,
        np.array([s.end for s in segs], float) if segs else None,
        np.array([s.label for s in segs], str) if segs else None,
        np.array([s.trial for s in segs], np.int64) if segs else None,
        metadata or {}, None, allow_unknown_labels,
    )
    if probs.items:
        raise BadInputError("; ".join(probs.items))
    return rec


def save_npz(rec: LabelledRecording, path: str | os.PathLike) -> Path:
    """Write ``rec`` as an import ``.npz`` (values stay on the 0..255 scale, ``full_scale`` 255)."""
    arrays: dict[str, Any] = dict(
        format=np.array(FORMAT_NAME), version=np.array(FORMAT_VERSION), frames=rec.frames,
        t=rec.t, seq=rec.seq, full_scale=np.array(COMP_FULL_SCALE), metadata=np.array(json.dumps(rec.metadata)),
    )
    if rec.part is not None:
        arrays["part"] = np.array(rec.part)
    if rec.positions is not None:
        arrays["positions"] = rec.positions
    if rec.segments:
        arrays["segment_start"] = np.array([s.start for s in rec.segments])
        arrays["segment_end"] = np.array([s.end for s in rec.segments])
        arrays["segment_label"] = np.array([s.label for s in rec.segments])
        arrays["segment_trial"] = np.array([s.trial for s in rec.segments], np.int64)
    p = Path(path)
    with open(p, "wb") as fh:  # a file object keeps numpy from appending a second .npz
        np.savez_compressed(fh, **arrays)
    return p


def save_csv(rec: LabelledRecording, path: str | os.PathLike) -> Path:
    """Write ``rec`` as an import ``.csv`` plus its sidecars (segments, positions when present)."""
    p = Path(path)
    buf = io.StringIO()
    buf.write(f"# format: {FORMAT_NAME}\n# version: {FORMAT_VERSION}\n")
    if rec.part is not None:
        buf.write(f"# part: {rec.part}\n")
    buf.write(f"# n_taxels: {rec.n_taxels}\n# full_scale: {COMP_FULL_SCALE}\n")
    buf.write(f"# metadata: {json.dumps(rec.metadata)}\n")
    buf.write("t,seq," + ",".join(f"v{i}" for i in range(rec.n_taxels)) + "\n")
    body = np.column_stack([rec.t, rec.seq, rec.frames.astype(np.float64)])
    fmt = ["%.6f", "%d"] + ["%.9g"] * rec.n_taxels
    np.savetxt(buf, body, fmt=fmt, delimiter=",")
    p.write_text(buf.getvalue())
    if rec.segments:
        with open(sidecar(p, "segments"), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["start", "end", "label", "trial"])
            for s in rec.segments:
                w.writerow([repr(s.start), repr(s.end), s.label, s.trial])
    if rec.positions is not None:
        np.savetxt(sidecar(p, "positions"), rec.positions, fmt="%.6g", delimiter=",", header="x,y", comments="")
    return p


def from_dumper(dump, segments=(), allow_unknown_labels: bool = False) -> LabelledRecording:
    """A ``LabelledRecording`` from a ``sessions.sources.dumper.DumperRecording``.

    Times become ``stamp - stamp[0]`` (the first stamp is kept as ``metadata["t0_unix"]``); the
    sender's sequence numbers are kept when logged (a local count where the log has -1).
    ``segments`` (``Segment`` or ``(start, end, label[, trial])``) are on that relative clock.
    """
    seq = dump.seq if dump.has_envelope else np.arange(len(dump), dtype=np.int64)
    meta = {
        "source": "yarpdatadumper", "folder": str(dump.path), "port": dump.info.port,
        "stamp": dump.info.stamp, "t0_unix": float(dump.stamp[0]),
        "malformed_lines": [str(i) for i in dump.issues],
    }
    return make_recording(
        dump.values, dump.stamp - dump.stamp[0], part=dump.part, seq=seq, segments=segments,
        metadata=meta, allow_unknown_labels=allow_unknown_labels,
    )


def read_segments_csv(path: str | os.PathLike) -> list[Segment]:
    """Segments from a ``start,end,label[,trial]`` CSV (the CSV variant's sidecar)."""
    out = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if not {"start", "end", "label"} <= set(reader.fieldnames or []):
            raise BadInputError(f"{path}: header must be start,end,label[,trial]")
        for k, row in enumerate(reader, start=2):
            try:
                trial = int(row["trial"]) if row.get("trial") not in (None, "") else -1
                out.append(Segment(float(row["start"]), float(row["end"]), row["label"].strip(), trial))
            except (ValueError, TypeError, AttributeError) as exc:
                raise BadInputError(f"{path}:{k}: {exc}") from None
    return out


def array_layout_name(rec: LabelledRecording) -> str:
    """Register a non-iCub recording's taxel positions as a layout (``perception.layout``) and
    return its name: the metadata's ``layout`` (characters other than letters, digits, '_' and '-'
    as '_') when it names no iCub part, else ``array_<n>``
    (neighbours: ``neighbour_distance``)."""
    from perception.layout import register_layout

    from perception.layout import ARRAY_NAME

    name = re.sub(r"[^A-Za-z0-9_\-]", "_", str((rec.metadata or {}).get("layout") or ""))[:64]
    if not ARRAY_NAME.fullmatch(name) or name in SKIN_PART_SIZES:
        name = f"array_{rec.n_taxels}"
    pos = np.asarray(rec.taxel_positions, dtype=np.float64)
    register_layout(name, pos, neighbour_distance=neighbour_distance(pos))
    return name


def neighbour_distance(positions) -> float:
    """1.2 x the median nearest-neighbour spacing of a layout: a grid's 4-neighbourhood (diagonals
    are 1.41 x away), whatever its pitch or units."""
    from perception.layout import taxel_pitch

    return 1.2 * taxel_pitch(positions)


class ImportSource:
    """Replay an import file (or a ``LabelledRecording``) as a ``SkinSource`` of one part.

    Args:
        recording: path of an import file, or a loaded ``LabelledRecording``.
        part: the iCub part to present the frames as (default: the recording's ``part``). A
            non-iCub array can only be replayed as a part with the same number of values.
        realtime: pace the replay by the recorded timestamps (``speed`` x); default as fast as possible.
    """

    def __init__(self, recording: LabelledRecording | str | os.PathLike, part: str | None = None,
                 realtime: bool = False, speed: float = 1.0) -> None:
        # from a file: frames read chunk by chunk while replaying (bounded memory)
        rec = recording if isinstance(recording, LabelledRecording) else load_recording(recording, lazy=True)
        part = part or rec.part
        if part is None:
            # a non-iCub array runs as itself: its taxel positions registered as a layout
            part = array_layout_name(rec)
        elif part not in SKIN_PART_SIZES or SKIN_PART_SIZES[part] != rec.n_taxels:
            raise ConfigError(
                f"cannot replay {rec.n_taxels} taxels as part {part!r} "
                f"({SKIN_PART_SIZES.get(part, 'unknown')} values)"
            )
        if speed <= 0:
            raise ConfigError(f"replay speed must be > 0, got {speed}")
        self.recording = rec
        self.parts = (part,)
        self.rate_hz = rec.rate_hz
        self.description = (f"import replay of {rec.source or 'an in-memory recording'} "
                            f"({len(rec.t)} frames, {len(rec.segments)} labelled segments)")
        self.realtime, self.speed = realtime, speed
        #: recording time of the first frame; frame times are ``rec.t - t0`` (segments: subtract it too)
        self.t0 = float(rec.t[0])
        self._clock = 0.0
        self._closed = False

    def __iter__(self) -> Iterator[SkinFrame]:
        rec, part = self.recording, self.parts[0]
        t0 = self.t0
        pace = RecordedPace(self.speed) if self.realtime else None
        for first, rows in frame_rows(rec.frames):
            for j, values in enumerate(rows):
                i = first + j
                if self._closed:
                    return
                t = float(rec.t[i] - t0)
                if pace is not None:
                    pace.wait(t)
                self._clock = t
                yield SkinFrame(part, int(rec.seq[i]), t, time.time(), values)

    def labelled_trials(self, thresholds=None, default_thresholds=(0.9,)):
        """One ``LabelledTrial`` per labelled trial (segments sharing a ``trial`` number >= 0 form one
        window, from the first start to the last end) or per segment, numbered 1.. in time order, on
        this source's clock (``t - t0``); thresholds (``thresholds`` or ``default_thresholds``)
        balanced within each class (``sessions.sources.base.balanced_thresholds``: a class with
        fewer trials than thresholds has its trial split by its touches). Empty for an unlabelled
        recording."""
        from sessions.sources.base import LabelledTrial, balanced_thresholds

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
        return [LabelledTrial(k + 1, label, th, float(a - self.t0), float(b - self.t0))
                for k, (label, th, a, b) in enumerate(balanced_thresholds(windows, ths))]

    def clock(self) -> float:
        return self._clock

    def close(self) -> None:
        self._closed = True
