"""The ``.npz`` container of the import format, read: each member's header checked against the
bytes the archive holds before anything is read, ``frames`` streamed in chunks."""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np
from numpy.lib import format as npy

from perception.errors import BadInputError
from .recording import FORMAT_NAME, FORMAT_VERSION, NPZ_KEYS, FrameChunks, ImportRecording
from .validation import Problems, check_and_build


class NpzArchive:
    """An ``.npz`` opened lazily: each member's header is checked against the bytes the archive
    holds before anything is read (a header claiming 1 TB is a problem, not an allocation), small
    members are read whole, ``frames`` in chunks (``FrameChunks``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.zf = zipfile.ZipFile(path)  # BadZipFile / OSError: the caller reports it
        self.members = {n[:-4]: n for n in self.zf.namelist() if n.endswith(".npy")}

    def close(self) -> None:
        self.zf.close()

    def _open(self, key, zf=None):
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
            raise ValueError(
                f"'{key}' header claims shape {shape} of {dtype} ({declared:,} bytes) but the archive "
                f"holds {held:,} bytes for it (truncated or corrupt file)"
            )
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
            # its own handle: the frames can be read (replayed) after the archive was closed
            with zipfile.ZipFile(self.path) as zf:
                g, *_ = self._open(key, zf)
                yield from _rows(g, rows)

        def _rows(g, rows):
            with g:
                done = 0
                while done < shape[0]:
                    k = min(rows, shape[0] - done)
                    try:
                        data = g.read(k * row_bytes)
                    except (OSError, EOFError, ValueError, zlib.error, zipfile.BadZipFile) as exc:
                        raise BadInputError(
                            f"{self.path}: 'frames' unreadable after {done} rows ({type(exc).__name__}: {exc})"
                        ) from None
                    if len(data) != k * row_bytes:
                        raise BadInputError(
                            f"{self.path}: 'frames' ends after {done} of {shape[0]} rows (truncated file)"
                        )
                    yield done, np.frombuffer(data, dtype=dtype).reshape(k, shape[1])
                    done += k

        return FrameChunks(shape, dtype, read)


def _npz_error(path: Path, exc: Exception) -> str:
    return f"not a readable .npz file ({type(exc).__name__}: {exc})"


def read_npz(path: Path, probs: Problems, allow_unknown_labels: bool, build: bool = True) -> ImportRecording | None:
    readable = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error, MemoryError)
    try:
        z = NpzArchive(path)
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


def _npz_build(path: Path, probs: Problems, arrays: dict, allow_unknown_labels: bool, build: bool):
    fmt = arrays.get("format")
    if fmt is None or str(fmt) != FORMAT_NAME:
        probs.add(f"'format' must be {FORMAT_NAME!r}, got {None if fmt is None else str(fmt)!r}")
    version = arrays.get("version")
    if version is None or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
        probs.add(f"'version' must be {FORMAT_VERSION}, got {None if version is None else version.tolist()!r}")
    unknown = sorted(set(arrays) - NPZ_KEYS)
    if unknown:
        probs.add(f"unknown keys {unknown} (known: {sorted(NPZ_KEYS)})")
    if "part" not in arrays and "positions" not in arrays:
        probs.add("give 'part' (an iCub skin part) or 'positions' (n, 2) taxel layout")
    return check_and_build(
        probs,
        arrays.get("frames"),
        arrays.get("t"),
        arrays.get("seq"),
        None if "part" not in arrays else str(arrays["part"]),
        arrays.get("positions"),
        arrays.get("full_scale"),
        arrays.get("segment_start"),
        arrays.get("segment_end"),
        arrays.get("segment_label"),
        arrays.get("segment_trial"),
        arrays.get("metadata"),
        str(path),
        allow_unknown_labels,
        build,
    )
