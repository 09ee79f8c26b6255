"""Labelled segments of a recording: the ``Segment`` type and its CSV (``start,end,label[,trial]``;
the CSV import file's sidecar, ``import --segments`` and ``--from DIR --segments``)."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass

from perception.errors import BadInputError

SEGMENT_COLUMNS = ("start", "end", "label", "trial")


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


def write_segments_csv(segments, path: str | os.PathLike) -> None:
    """Write ``segments`` as a ``start,end,label,trial`` CSV (``read_segments_csv`` reads it back exactly)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SEGMENT_COLUMNS)
        for s in segments:
            w.writerow([repr(s.start), repr(s.end), s.label, s.trial])
