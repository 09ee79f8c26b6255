"""A yarpdatadumper folder converted to the import format (``touch-emotion import DIR -o FILE``)."""

from __future__ import annotations

import numpy as np

from .dumper import DumperRecording
from .recording import ImportRecording
from .validation import make_recording


def from_dumper(dump: DumperRecording, segments=(), allow_unknown_labels: bool = False) -> ImportRecording:
    """An ``ImportRecording`` from a ``dumper.DumperRecording``.

    Times become ``stamp - stamp[0]`` (the first stamp is kept as ``metadata["t0_unix"]``); the
    sender's sequence numbers are kept when logged (a local count where the log has -1).
    ``segments`` (``Segment`` or ``(start, end, label[, trial])``) are on that relative clock.
    """
    seq = dump.seq if dump.has_envelope else np.arange(len(dump), dtype=np.int64)
    meta = {
        "source": "yarpdatadumper",
        "folder": str(dump.path),
        "port": dump.info.port,
        "stamp": dump.info.stamp,
        "t0_unix": float(dump.stamp[0]),
        "malformed_lines": [str(i) for i in dump.issues],
    }
    return make_recording(
        dump.values,
        dump.stamp - dump.stamp[0],
        part=dump.part,
        seq=seq,
        segments=segments,
        metadata=meta,
        allow_unknown_labels=allow_unknown_labels,
    )
