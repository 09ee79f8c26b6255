"""The generic import format for labelled touch recordings from any tactile array (docs/formats.md):
what a recording holds (``ImportRecording``) and how its frames are read in chunks.

Two containers hold the same content (readers: ``npz_reader``, ``csv_reader``; writers: ``writers``):

* ``.npz`` (``numpy.savez``): ``format`` = ``"touch-emotion-import"``, ``version`` = 1, ``frames``
  (T, n), ``t`` (T,) s, ``part`` (an iCub part name) and/or ``positions`` (n, 2) taxel layout,
  optional ``seq`` (T,), ``full_scale``, ``segment_start`` / ``segment_end`` (S,) s,
  ``segment_label`` (S,) str, ``segment_trial`` (S,) int, ``metadata`` (JSON string).
* ``.csv``: ``# key: value`` header lines (``format``, ``version``, ``part`` or ``n_taxels``,
  ``full_scale``, ``metadata``), a column header ``t,[seq,]v0,...,v<n-1>``, one row per frame; the
  labelled segments in a sidecar ``<stem>.segments.csv`` (``start,end,label[,trial]``), the taxel
  layout (if any) in a sidecar ``<stem>.positions.csv`` (``x,y``, n rows).

``reader.load_recording`` validates and returns an ``ImportRecording`` with values rescaled to the
``*_comp`` scale (0 = no touch, 255 = ``full_scale``), so the iCub thresholds apply unchanged.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE, SKIN_RATE_HZ
from perception.layout import taxel_layout
from perception.sensation_settings import estimate_rate
from .segments import Segment

FORMAT_NAME = "touch-emotion-import"
FORMAT_VERSION = 1
NPZ_KEYS = {
    "format",
    "version",
    "frames",
    "t",
    "seq",
    "part",
    "positions",
    "full_scale",
    "segment_start",
    "segment_end",
    "segment_label",
    "segment_trial",
    "metadata",
}


@dataclass(frozen=True, eq=False)
class ImportRecording:
    """What an import-format file holds (an ``.npz`` / ``.csv`` / ``.xdf``, also what the Epi reader
    and the dumper conversion build): a touch recording with labelled segments, from any tactile
    array. ``sessions.sources.recorded.Recording`` is the one type every recording kind is read
    into for training and evaluation (``from_import_recording`` makes one of this).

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


#: Working size of one chunk of frames as float64 (``import --check``, loading and replay read
#: frames in chunks of CHUNK_BYTES / (8 n) rows, so memory stays at a small multiple of this plus
#: the float32 frames actually kept).
CHUNK_BYTES = 8 << 20


class FrameChunks:
    """The ``frames`` (T, n) of an import file, read in row chunks of about ``CHUNK_BYTES``.

    Built on an in-memory array (``FrameChunks.of``), on an ``.npz`` member read straight from
    the compressed stream (``npz_reader.NpzArchive.frames``) or on a CSV body parsed a chunk of lines at a
    time (``csv_reader``). Iterating yields ``(first_row, rows)`` with ``rows`` in the stored dtype.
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
                yield i, a[i : i + rows]

        return cls(a.shape, a.dtype, read)

    @property
    def rows_per_chunk(self) -> int:
        return rows_per_chunk(self.shape[1] if len(self.shape) == 2 else 1)  # rows become float64 on the way

    def __iter__(self):
        return iter(self._reader(self.rows_per_chunk))


def rows_per_chunk(n_columns: int) -> int:
    """Rows of ``n_columns`` float64 values in one chunk of about ``CHUNK_BYTES``."""
    return max(1, CHUNK_BYTES // max(1, n_columns * 8))


def frame_rows(frames):
    """``(first_row, rows float32)`` chunks of a recording's frames (an array or ``FrameChunks``)."""
    chunks = frames if isinstance(frames, FrameChunks) else FrameChunks.of(frames)
    for i, rows in chunks:
        yield i, np.asarray(rows, dtype=np.float32)


def sidecar(path: str | os.PathLike, kind: str) -> Path:
    """``<stem>.segments.csv`` / ``<stem>.positions.csv`` beside a CSV recording."""
    p = Path(path)
    return p.with_name(f"{p.stem}.{kind}.csv")
