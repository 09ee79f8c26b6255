"""Reading an .rrd that a crash or a full disk cut: the readable prefix, opened with Rerun's reader."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any
import tempfile
import warnings

from perception.errors import RecordingError

from .mcap_read import short_error

_RRD_STREAM_MAGIC = b"RRF2"
_RRD_STREAM_HEADER = 12  # magic, version, options
_RRD_MESSAGE_HEADER = 16  # kind u64 LE, payload length u64 LE
_RRD_FOOTER_TRAILER = 32  # after the End message: offset, length, checksum, b"RRF2FOOT", version
_RRD_END = 0


def rrd_readable_length(path: str | os.PathLike) -> tuple[int, int]:
    """``(readable bytes, file size)`` of an .rrd: the prefix that ends on a whole message.

    A writer killed, or stopped by a full disk, leaves the last message cut; Rerun's reader then
    refuses the whole file. Everything before the cut is intact and readable on its own (as a
    stream without footer). Only the message framing is checked, not the payloads."""
    size = os.path.getsize(path)
    good = 0
    with open(path, "rb") as f:
        off = 0
        while off < size:
            f.seek(off)
            head = f.read(_RRD_MESSAGE_HEADER)
            if head[:4] == _RRD_STREAM_MAGIC and len(head) >= _RRD_STREAM_HEADER:
                off += _RRD_STREAM_HEADER  # a stream starts (a file may hold several, one after the other)
                continue
            if off == 0 or len(head) < _RRD_MESSAGE_HEADER:
                break
            kind, length = int.from_bytes(head[:8], "little"), int.from_bytes(head[8:], "little")
            end = off + _RRD_MESSAGE_HEADER + length
            if end > size:
                break
            if kind == _RRD_END:  # the footer (the End message's payload) ends with a fixed trailer
                if end + _RRD_FOOTER_TRAILER > size:
                    break
                end += _RRD_FOOTER_TRAILER
            off = good = end
    return (size if good == size else good), size


class open_rrd:
    """``with open_rrd(path) as reader:`` a ``rerun.chunk.RrdReader`` over what of the file is
    readable: the file itself when whole, else a temporary copy of its prefix up to the cut
    (``.cut`` then says how many bytes were left out). The session folder is never modified.

    Raises:
        RecordingError: nothing of the file is readable (not an .rrd, or cut in its header).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.cut = 0
        self._tmp: Any = None

    def __enter__(self):
        from rerun.chunk import RrdReader

        try:
            readable, size = rrd_readable_length(self.path)
        except OSError as e:
            raise RecordingError(f"cannot read {self.path}: {e.strerror or e}") from None
        if readable == 0:
            raise RecordingError(
                f"{self.path} holds no readable Rerun recording" + (" (empty file)" if size == 0 else "")
            )
        target = self.path
        if readable < size:
            self.cut = size - readable
            self._tmp = tempfile.TemporaryDirectory(prefix="touch-emotion-rrd-")
            target = Path(self._tmp.name) / self.path.name
            with open(self.path, "rb") as src, open(target, "wb") as dst:
                left = readable
                while left:
                    block = src.read(min(left, 1 << 20))
                    if not block:
                        break
                    dst.write(block)
                    left -= len(block)
        try:
            with warnings.catch_warnings():  # a footer-less (killed or cut) file is read by a full scan
                warnings.simplefilter("ignore")
                return RrdReader(str(target))
        except Exception as e:
            self.__exit__(None, None, None)
            raise RecordingError(f"cannot read {self.path}: {short_error(e)}") from None

    def __exit__(self, *exc) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
