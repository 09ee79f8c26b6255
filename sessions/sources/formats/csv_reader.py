"""The ``.csv`` container of the import format, read: the ``#`` header and column header at open,
the body parsed a chunk of lines at a time (first pass: structure, times and value checks; the
frames themselves again, chunk by chunk, when needed), the sidecars (segments, positions) beside it."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np

from perception.errors import BadInputError
from .recording import FORMAT_NAME, FORMAT_VERSION, FrameChunks, ImportRecording, rows_per_chunk, sidecar
from .validation import FrameStats, Problems, check_and_build


#: CSV body lines parsed together at most (numpy's C parser on a clean chunk, the exact per-line
#: parser on a chunk holding a bad, blank or '#' line); fewer for wide rows, so that a chunk stays
#: about ``recording.CHUNK_BYTES`` as float64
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
        if (
            a is not None
            and a.shape[1:] == (n_columns,)
            and (not has_seq or np.array_equal(a[:, 1], np.trunc(a[:, 1])))
        ):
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

    def chunks(
        self, lines_per_chunk: int, problems: list | None = None, n_columns: int | None = None, has_seq: bool = False
    ):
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


def read_csv(path: Path, probs: Problems, allow_unknown_labels: bool, build=True) -> ImportRecording | None:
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
    value_cols = columns[2 if has_seq else 1 :]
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
    stats = FrameStats()
    lines_per_chunk = min(_CSV_CHUNK_LINES, rows_per_chunk(len(columns)))
    for i, rows in csv_file.chunks(lines_per_chunk, line_problems, has_seq=has_seq):
        ts.append(rows[:, 0].copy())
        if has_seq:
            seqs.append(rows[:, 1].astype(np.int64))
        stats.add(i, rows[:, len(columns) - n :])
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
            yield i, rows[:, len(columns) - n :]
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
    return check_and_build(
        probs,
        frames,
        t,
        seq,
        part,
        positions,
        header.get("full_scale"),
        *seg,
        header.get("metadata"),
        str(path),
        allow_unknown_labels,
        build,
    )


def _csv_header_problems(header: dict, probs: Problems) -> None:
    if header.get("format") != FORMAT_NAME:
        probs.add(f"first lines must include '# format: {FORMAT_NAME}' (got {header.get('format')!r})")
    if header.get("version") != str(FORMAT_VERSION):
        probs.add(f"'# version: {FORMAT_VERSION}' missing or different (got {header.get('version')!r})")
