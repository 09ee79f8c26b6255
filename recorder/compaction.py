"""Compaction of a completed session's ``.rrd`` segments (``rerun rrd optimize``, see
``rerun_stream.finalize_rrd``): which segments, and a notice before it takes noticeable time."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from .rerun_stream import OPTIMIZE_MAX_BYTES, finalize_rrd

#: Compacting more than this says so first (notify): it takes seconds.
COMPACT_NOTICE_BYTES = 20_000_000
#: ``rerun rrd optimize`` throughput for the notice's estimate (190 MB in ~50 s, 2 loaded cores).
COMPACT_BYTES_PER_S = 4_000_000


def compact_segments(
    folder: Path,
    earlier: list[dict[str, Any]],
    current: Path,
    notify: Callable[[str], None] | None,
    cancelled: Callable[[], bool] | None,
) -> bool:
    """Compact the ``current`` segment's ``.rrd`` and the ``earlier`` segments' (session.json
    entries, marked ``rrd_compacted``) left streamed (an aborted segment); True when the current
    one was compacted. Files over ``OPTIMIZE_MAX_BYTES`` are left as streamed; ``cancelled``
    (polled) stops it, leaving the streamed file (complete and readable) in place."""
    todo: list[tuple[dict[str, Any] | None, Path]] = [
        (seg, folder / seg["rrd"]) for seg in earlier if seg.get("rrd") and not seg.get("rrd_compacted")
    ] + [(None, current)]
    todo = [(seg, p) for seg, p in todo if p.is_file() and p.stat().st_size <= OPTIMIZE_MAX_BYTES]
    total = sum(p.stat().st_size for _, p in todo)
    if notify is not None and total > COMPACT_NOTICE_BYTES:
        notify(
            f"compacting {', '.join(p.name for _, p in todo)} ({total / 1e6:.0f} MB, up to "
            f"~{total / COMPACT_BYTES_PER_S:.0f} s) for faster loading; Ctrl-C skips it "
            "(the recording is complete either way)"
        )
    compacted = False
    for seg, path in todo:
        if cancelled is not None and cancelled():
            break
        ok = finalize_rrd(path, cancelled=cancelled)
        if seg is None:
            compacted = ok
        elif ok:
            seg["rrd_compacted"] = True
    return compacted
