"""An ``ImportRecording`` written as an import file: the ``.npz`` or the ``.csv`` container (with
its sidecars), read back by ``npz_reader`` / ``csv_reader`` to the same recording."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE
from .recording import FORMAT_NAME, FORMAT_VERSION, ImportRecording, sidecar
from .segments import write_segments_csv


def save_npz(rec: ImportRecording, path: str | os.PathLike) -> Path:
    """Write ``rec`` as an import ``.npz`` (values stay on the 0..255 scale, ``full_scale`` 255)."""
    arrays: dict[str, Any] = dict(
        format=np.array(FORMAT_NAME),
        version=np.array(FORMAT_VERSION),
        frames=rec.frames,
        t=rec.t,
        seq=rec.seq,
        full_scale=np.array(COMP_FULL_SCALE),
        metadata=np.array(json.dumps(rec.metadata)),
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


def save_csv(rec: ImportRecording, path: str | os.PathLike) -> Path:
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
        write_segments_csv(rec.segments, sidecar(p, "segments"))
    if rec.positions is not None:
        np.savetxt(sidecar(p, "positions"), rec.positions, fmt="%.6g", delimiter=",", header="x,y", comments="")
    return p
