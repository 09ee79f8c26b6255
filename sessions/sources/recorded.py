"""Any recording read into one type, ``Recording`` (as MNE's ``read_raw_*`` return one ``Raw``):
its frames (one or more parts, in memory or streamed from the file) and its labelled windows,
whatever the kind (``kinds.recording_kind``): a session folder (``run`` or ``collect``; one window
per completed trial with an instructed touch, label = that touch, trial start .. trial end; or, when
``touch-emotion annotate`` stored an annotation set beside it, one window per annotation), an
import file (``.npz`` / ``.csv`` / ``.xdf``, its labelled segments), a yarpdatadumper folder with
``segments`` (a ``start,end,label[,trial]`` CSV), or the Epi folder (``dataset="epi-touch"``).

``read_recording(path)`` opens one; ``read_recordings(paths)`` is the labelled-data reader of
``train / evaluate / calibrate --from`` (every path once, every recording labelled). The group of a
recording (for grouped cross-validation) is the session's participant pseudonym, an import file's
``metadata["participant"]``, or the metadata key given by ``group_by``; else its file name.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE, TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from perception.sensation_settings import SensationParams, estimate_rate
from recorder import SessionReader
from recorder.folder import JOURNAL, file_sha256, session_kind
from .formats import epi_touch
from .session_labels import annotated_windows, recorded_live_windows, touch_windows
from .formats.dumper import DumperLog
from .formats.layout_naming import array_layout_name
from .formats.reader import load_recording
from .formats.recording import FrameChunks, ImportRecording, frame_rows
from .formats.segments import Segment, read_segments_csv
from .formats.validation import make_recording
from .kinds import DUMPER, DUMPER_SET, IMPORT, MISSING, SESSION, recording_kind, session_folder

EPI_TOUCH = "epi-touch"
#: The frames a lazily read recording's ``frame_arrays`` gives unless asked for another number
READ_LIMIT = 200_000


@dataclass(eq=False)
class Recording:
    """One recording before segmentation: frames of one or more parts with labelled windows.

    Attributes:
        name: the file or folder name it was read from.
        kind: ``session``, ``import``, ``yarpdatadumper`` or ``epi-touch``.
        sha256: of its file, or of a folder's recorded frames (``source_sha256``).
        part: its (first) iCub part or registered layout name.
        frames: shape ``(T, n)`` float32 when held in memory, else None (read from ``reader``).
        t, seq: shape ``(T,)`` frame times (s) and numbers when known without reading the frames.
        windows: ``(start, end, label, index)`` per labelled window, in time order for a session.
        group: participant / session group (grouped folds).
        info: what the reports say about the source (sensor, part or layout, rate, ...).
        reader: streams the frames (``frames(flagged)`` / ``frame_arrays(part, limit)``) when they
            are not held: a ``recorder.SessionReader``, a lazily read import file, a dumper log.
        parts: the parts ``reader`` streams.
        default_sensation: the settings the recording asks for (a session's recorded ones, Epi's).
        metadata: the recording's own metadata (``session.json``; an import file's ``metadata``).
    """

    name: str
    kind: str
    sha256: str
    part: str
    frames: np.ndarray | None
    t: np.ndarray | None
    seq: np.ndarray | None
    windows: list[tuple[float, float, str, int]]
    group: str
    info: dict[str, Any]
    reader: Any = None
    parts: tuple[str, ...] = ()
    default_sensation: SensationParams | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def frame_table(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Every frame as arrays, per part: ``{part: (values (T, n) float32, t (T,) s, seq (T,))}``
        (a session: its good frames, as ``Sensation`` is fed them). For searches that segment one
        recording many times (``calibrate``) with the batch ``segment``."""
        if self.reader is None:
            return {
                self.part: (
                    np.asarray(self.frames, np.float32),
                    np.asarray(self.t, np.float64),
                    np.arange(len(self.t)) if self.seq is None else np.asarray(self.seq),
                )
            }
        out = {}
        for part in self.parts:
            if self.kind == SESSION:
                seq, t, v = self.reader.frame_arrays(part)
            else:
                seq, t, v = self.reader.frame_arrays(part, limit=len(self.t) if self.t is not None else 2**62)
            out[part] = (np.asarray(v, np.float32), np.asarray(t, np.float64), np.asarray(seq))
        return out

    def first_frames(self, part: str, limit: int) -> tuple[np.ndarray, np.ndarray]:
        """``(t (m,) s, values (m, n))``: one part's first ``limit`` frames (every value of the port;
        a session's good frames). A session's reader reads the part whole; a lazily read file (an
        import file's ``FrameChunks``, a dumper log) reads no more than ``limit``."""
        if self.reader is None:
            t, v = self.t, self.frames
        elif self.kind == SESSION:
            _, t, v = self.reader.frame_arrays(part)
        else:
            _, t, v = self.reader.frame_arrays(part, limit)
        return np.asarray(t[:limit]), np.asarray(v[:limit])

    def sensation_params(self, params: SensationParams) -> SensationParams:
        """The settings a recording is segmented with: a streamed recording's known rate filled in
        (``Sensation`` is given it), so the batch ``segment`` of ``frame_table`` gives the same contacts."""
        return params.with_rate(self.info.get("rate_hz")) if self.reader is not None else params


def source_sha256(path: Path) -> str:
    """SHA-256 (hex) of a source file, or of a folder's files: their names and hashes, sorted."""
    path = Path(path)
    if not path.is_dir():
        return file_sha256(path)
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(path)).encode() + b"\0" + bytes.fromhex(file_sha256(f)))
    return h.hexdigest()


def _session_sha(path: Path) -> str:
    """SHA-256 over a session's raw-frame record (its MCAP files) and journal."""
    h = hashlib.sha256()
    for f in sorted(path.glob("*.mcap")) + [path / JOURNAL]:
        if f.is_file():
            h.update(f.name.encode() + b"\0")
            h.update(bytes.fromhex(file_sha256(f)))
    return h.hexdigest()


def _group(meta: dict, group_by: str | None, fallback: str) -> str:
    if group_by:
        if group_by not in meta:
            raise ConfigError(f"--group-by {group_by}: {fallback} has no metadata key {group_by!r}")
        return str(meta[group_by])
    return str(meta.get("participant") or fallback)


def _array_part(rec: ImportRecording, name: str) -> str:
    """The part to segment a recording as: its iCub part, else its positions registered as a layout."""
    if rec.part is not None:
        return rec.part
    if rec.taxel_positions is None:
        raise BadInputError(f"{name}: the recording names neither an iCub part nor taxel positions")
    return array_layout_name(rec)


class _RecordingFrames:
    """An import file's frames read lazily (``FrameChunks``) as a session's frames are (``frames`` /
    ``frame_arrays``): segmented chunk by chunk, never held whole."""

    def __init__(self, rec: ImportRecording, part: str) -> None:
        self.rec, self.part = rec, part

    def frames(self, flagged: bool = False):
        t, seq = self.rec.t, self.rec.seq
        for i, rows in frame_rows(self.rec.frames):
            for j, values in enumerate(rows):
                yield SkinFrame(self.part, int(seq[i + j]), float(t[i + j]), 0.0, values)

    def frame_arrays(self, part: str, limit: int = READ_LIMIT):
        """``(seq, t, values)`` of the first ``limit`` frames (``--sensation auto`` looks at those)."""
        n = min(limit, len(self.rec.t))
        values = np.empty((n, self.rec.n_taxels), np.float32)
        for i, rows in frame_rows(self.rec.frames):
            if i >= n:
                break
            values[i : i + len(rows)] = rows[: n - i]
        return self.rec.seq[:n], self.rec.t[:n], values


def from_import_recording(
    rec: ImportRecording, name: str, kind: str, sha: str, group_by: str | None, default: SensationParams | None = None
) -> Recording:
    """An ``ImportRecording`` (an import file's, Epi's) as a ``Recording``; its frames an array,
    or read lazily (``FrameChunks``: then segmented as a stream, in bounded memory)."""
    part = _array_part(rec, name)
    windows = [(s.start, s.end, s.label, k) for k, s in enumerate(rec.segments)]
    meta = rec.metadata or {}
    info = {
        "sensor": meta.get("sensor"),
        "part": rec.part,
        "layout": None if rec.part else part,
        "n_taxels": rec.n_taxels,
        "full_scale": rec.full_scale,
    }
    lazy = isinstance(rec.frames, FrameChunks)
    if lazy:
        info["rate_hz"] = estimate_rate(rec.t) if len(rec.t) > 1 else None  # what segment() takes from t
    return Recording(
        name=name,
        kind=kind,
        sha256=sha,
        part=part,
        frames=None if lazy else rec.frames,
        t=rec.t,
        seq=rec.seq,
        windows=windows,
        group=_group(meta, group_by, name),
        info=info,
        reader=_RecordingFrames(rec, part) if lazy else None,
        parts=(part,) if lazy else (),
        default_sensation=default,
        metadata=dict(meta),
    )


def session_span(reader: SessionReader) -> tuple[float, float]:
    """First and last good frame time (s, session clock) over every part of a recorded session."""
    lo, hi = np.inf, -np.inf
    for _part, _seq, t, _t_rec, _values, flag in reader.frame_blocks():
        if not flag and len(t):
            lo, hi = min(lo, float(np.min(t))), max(hi, float(np.max(t)))
    if lo > hi:
        raise BadInputError(f"{reader.folder}: no recorded frames")
    return lo, hi


def _from_session(path: Path, group_by: str | None) -> Recording:
    reader = SessionReader(path)
    meta = reader.metadata
    annotated = annotated_windows(path)
    trials = [r for r in reader.trials() if r.get("instructed")] if annotated is None else []
    if annotated is None and not trials:  # nothing instructed (a free session): the operator's live labels
        annotated = recorded_live_windows(reader)
    if annotated is None:
        windows = sorted((float(r["t_start"]), float(r["t"]), str(r["instructed"]), int(r["trial"])) for r in trials)
    else:
        windows = touch_windows(annotated[0])  # "other" windows teach no class
    src = meta.get("source") or {}
    parts = tuple(src.get("parts") or ())
    if not parts:
        raise BadInputError(f"{path}: session.json lists no skin parts")
    recorded = meta.get("sensation")
    default = SensationParams.from_dict(recorded, source=f"{path} sensation") if isinstance(recorded, dict) else None
    return Recording(
        name=path.name,
        kind=SESSION,
        sha256=_session_sha(path),
        part=parts[0],
        frames=None,
        t=None,
        seq=None,
        windows=windows,
        group=_group(meta, group_by, path.name),
        info={
            "sensor": "iCub skin (*_comp)",
            "parts": list(parts),
            "session_kind": session_kind(meta),
            "rate_hz": src.get("rate_hz"),
            "annotations": None if annotated is None else annotated[1],
        },
        reader=reader,
        parts=parts,
        default_sensation=default,
        metadata=dict(meta),
    )


class _DumperFrames:
    """A yarpdatadumper folder read like a session's frames (``frames`` / ``frame_arrays``), streamed
    from ``data.log`` a chunk at a time: an hour-long dump is segmented without holding it."""

    def __init__(self, dump: DumperLog) -> None:
        self.dump = dump

    def frames(self, flagged: bool = False):
        return self.dump.skin_frames(check_range=True)

    def frame_arrays(self, part: str, limit: int = READ_LIMIT):
        """``(seq, t, values)`` of the first ``limit`` frames (``--sensation auto`` looks at those),
        filled chunk by chunk into arrays of at most ``limit`` rows."""
        seq, t, values = [], [], []
        n = 0
        for chunk, numbers in self.dump.frame_numbers():
            k = min(len(chunk), limit - n)
            seq.append(numbers[:k])
            t.append(chunk.stamp[:k] - self.dump.first_stamp)
            values.append(chunk.values[:k])
            n += k
            if n >= limit:
                break
        return np.concatenate(seq), np.concatenate(t), np.concatenate(values)


def _from_dumper(path: Path, segments: list[Segment], group_by: str | None) -> Recording:
    """A dumper folder with its labelled segments (s from the first frame, as ``import`` converts it)."""
    dump = DumperLog(path)
    # the segments are checked as an import file's are (order, labels, inside the recording) on a
    # two-frame stand-in from the first to the last stamp: the frames themselves are only streamed
    last = dump.last_stamp()
    span = (
        last - dump.first_stamp
        if last is not None and last > dump.first_stamp
        else max([s.end for s in segments] + [1.0])
    )
    make_recording(
        np.zeros((2, dump.n_values), np.float32),
        np.array([0.0, span]),
        part=dump.part,
        segments=segments,
        allow_unknown_labels=True,
    )
    windows = [(s.start, s.end, s.label, k) for k, s in enumerate(segments)]
    meta = {
        "source": "yarpdatadumper",
        "folder": str(dump.path),
        "port": dump.info.port,
        "stamp": dump.info.stamp,
        "t0_unix": dump.first_stamp,
    }
    return Recording(
        name=path.name,
        kind=DUMPER,
        sha256=source_sha256(dump.data),
        part=dump.part,
        frames=None,
        t=None,
        seq=None,
        windows=windows,
        group=_group(meta, group_by, path.name),
        info={"part": dump.part, "n_taxels": dump.n_values, "full_scale": COMP_FULL_SCALE, "rate_hz": dump.rate_hz},
        reader=_DumperFrames(dump),
        parts=(dump.part,),
        metadata=meta,
    )


def read_recording(
    path: str | os.PathLike,
    *,
    dataset: str | None = None,
    segments: str | None = None,
    group_by: str | None = None,
    allow_unknown_labels: bool = True,
    lazy: bool = True,
) -> Recording:
    """Read the recording at ``path``, whatever its kind (module docstring; one-line errors).

    Args:
        dataset: ``"epi-touch"`` for the Epi folder.
        segments: the labelled segments CSV of a yarpdatadumper folder.
        allow_unknown_labels: an import file's labels need not be touch types.
        lazy: an import file's frames read from the file on demand (bounded memory), else loaded.
    """
    p = Path(path)
    if dataset == EPI_TOUCH:
        rec = epi_touch.load_epi_touch(p)
        return from_import_recording(
            rec, p.name, EPI_TOUCH, source_sha256(p), group_by, default=epi_touch.EPI_SENSATION
        )
    kind = recording_kind(p)
    if kind == SESSION:
        return _from_session(session_folder(p), group_by)
    if kind in (DUMPER, DUMPER_SET):
        if not segments:
            raise ConfigError(f"{p} is a yarpdatadumper folder: give its labelled segments with --segments CSV")
        out = _from_dumper(p, read_segments_csv(segments), group_by)
        out.info["segments_file"] = {"name": Path(segments).name, "sha256": source_sha256(Path(segments))}
        return out
    if kind == IMPORT:
        rec = load_recording(p, allow_unknown_labels=allow_unknown_labels, lazy=lazy)
        return from_import_recording(rec, p.name, IMPORT, source_sha256(p), group_by)
    if kind == MISSING:
        raise BadInputError(f"not found: {p}")
    raise ConfigError(f"{p} is neither a session folder (session.json) nor a yarpdatadumper folder (data.log)")


def read_recordings(
    paths,
    *,
    dataset: str | None = None,
    segments: str | None = None,
    allow_unknown_labels: bool = True,
    group_by: str | None = None,
) -> list[Recording]:
    """The labelled recordings at ``paths`` (``train / evaluate / calibrate --from``): each read by
    ``read_recording``, each path once, each with labelled windows (with ``allow_unknown_labels``
    False: only touch types); one-line ``BadInputError`` / ``ConfigError`` for a bad one."""
    out = []
    if not paths:
        raise ConfigError("--from needs at least one path")
    seen: dict[Path, str] = {}
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise BadInputError(f"--from: not found: {p}")
        if p.resolve() in seen:  # every --from adds its paths; one given twice would count twice
            raise ConfigError(
                f"--from lists {p} twice (also as {seen[p.resolve()]}): its touches would count twice "
                "and cross-validation would test on touches it trained on"
            )
        seen[p.resolve()] = str(raw)
        rec = read_recording(p, dataset=dataset, segments=segments, group_by=group_by)
        if not rec.windows and rec.kind == SESSION:
            raise BadInputError(f"{session_folder(p)}: no completed trial with an instructed touch")
        if not rec.windows:
            raise BadInputError(f"{rec.name}: no labelled segments to train or evaluate on")
        if not allow_unknown_labels:
            bad = sorted({w[2] for w in rec.windows} - set(TOUCH_CLASSES))
            if bad:
                raise BadInputError(f"{p}: labels {', '.join(bad)} are not touch types; give --label-mapping")
        out.append(rec)
    return out
