"""Recorded skin streams from ``yarpdatadumper`` folders (docs/icub.md 3; docs/formats.md).

A dumper folder holds ``data.log`` (one line per message: ``<seq> <stamp> [<stamp2>] v0 ... vN-1``)
and ``info.log`` (``Type:``, ``Stamp: tx; | rx; | tx+rx;`` and ``[time] <port> [connected]`` lines).
``<seq>`` is the sender's envelope count, ``-1`` when the sender set no envelope (skinManager's
``_comp`` ports). Malformed lines are skipped and reported with file and line number; the rest of
the recording stays usable.

A lab's hour-long whole-body dump is several GB of text, so nothing here holds a whole log:
``DumperLog`` reads ``data.log`` a chunk of lines at a time (numpy's C parser on a clean chunk, the
exact per-line parser on a chunk with a bad line), and ``sessions.sources.dumper_source.DumperReplay``
(``run --source recorded:DIR``, ``collect``), ``import --check DIR`` and ``train/evaluate --from DIR
--segments`` stream those chunks. ``read_dumper`` (the whole log as arrays) is for small folders and for the
conversion to an import file.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.constants import COMP_FULL_SCALE, SKIN_PART_SIZES, SKIN_RATE_HZ
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from sessions.yarp.ports import part_from_port

log = logging.getLogger(__name__)

_INFO_PORT_RE = re.compile(r"^\[(?P<time>[-0-9.eE+]+)\]\s+(?P<port>\S+)\s+\[(?P<what>[a-z]+)\]\s*$")


@dataclass(frozen=True)
class DumperIssue:
    """A line of a dumper file that could not be used: ``<file>:<line>: <reason>``."""

    file: str
    line: int
    reason: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.reason}"


@dataclass(frozen=True)
class DumperInfo:
    """What ``info.log`` says (all optional: a folder without ``info.log`` is still read).

    Attributes:
        type: the ``Type:`` value (``Bottle`` for a skin Vector).
        stamp: ``tx``, ``rx`` or ``tx+rx`` (None when not stated).
        port: the recorded port (from the first ``[connected]`` line), e.g. ``/icub/skin/left_arm_comp``.
        connections: ``(time, port, "connected" | "disconnected")`` in file order.
    """

    type: str | None = None
    stamp: str | None = None
    port: str | None = None
    connections: tuple[tuple[float, str, str], ...] = ()


@dataclass(frozen=True, eq=False)
class DumperRecording:
    """One dumper folder, parsed.

    Attributes:
        path: the folder.
        part: skin part name.
        seq: shape ``(T,)`` int64, the sender's envelope sequence per line (``-1`` = no envelope).
        stamp: shape ``(T,)`` float64, the first stamp column, s since the Unix epoch (the sender
            time with ``Stamp: tx``, else the receive time).
        stamp_rx: shape ``(T,)`` float64, the receive stamp when the log has two (``tx+rx``), else None.
        values: shape ``(T, n)`` float32, n = the part's port length.
        line: shape ``(T,)`` int64, 1-based ``data.log`` line number of each frame.
        info: the parsed ``info.log``.
        issues: malformed lines that were skipped.
    """

    path: Path
    part: str
    seq: np.ndarray
    stamp: np.ndarray
    stamp_rx: np.ndarray | None
    values: np.ndarray
    line: np.ndarray
    info: DumperInfo
    issues: tuple[DumperIssue, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.seq.shape[0])

    @property
    def has_envelope(self) -> bool:
        """True when the lines carry the sender's sequence numbers (not ``-1``)."""
        return bool(len(self) and np.all(self.seq >= 0))

    @property
    def t_receive(self) -> np.ndarray:
        """Receive time per frame, s since the Unix epoch (``stamp_rx`` if logged, else ``stamp``)."""
        return self.stamp_rx if self.stamp_rx is not None else self.stamp

    @property
    def rate_hz(self) -> float:
        """Median frame rate of the recording (``SKIN_RATE_HZ`` when fewer than two frames)."""
        if len(self) < 2:
            return SKIN_RATE_HZ
        dt = float(np.median(np.diff(self.stamp)))
        return 1.0 / dt if dt > 0 else SKIN_RATE_HZ


def read_info(path: str | os.PathLike) -> DumperInfo:
    """Parse an ``info.log`` (unknown lines are ignored; they carry nothing we need)."""
    kind = stamp = port = None
    connections = []
    for raw in Path(path).read_text(errors="replace").splitlines():
        text = raw.strip()
        if text.startswith("Type:"):
            kind = text[5:].strip().rstrip(";").strip()
        elif text.startswith("Stamp:"):
            stamp = text[6:].strip().rstrip(";").strip()
        elif m := _INFO_PORT_RE.match(text):
            connections.append((float(m["time"]), m["port"], m["what"]))
            port = port or m["port"]
    return DumperInfo(type=kind, stamp=stamp, port=port, connections=tuple(connections))


def _stamps_from_info(info: DumperInfo) -> int | None:
    if info.stamp is None:
        return None
    if info.stamp in ("tx", "rx"):
        return 1
    if info.stamp in ("tx+rx", "rx+tx"):
        return 2
    raise BadInputError(f"info.log: unknown stamp kind {info.stamp!r} (expected tx, rx or tx+rx)")


def _infer_layout(n_fields: int, part: str | None) -> tuple[int, int] | None:
    """(stamps, values) for a line of ``n_fields`` fields, or None if no part size fits."""
    sizes = [SKIN_PART_SIZES[part]] if part else sorted(set(SKIN_PART_SIZES.values()))
    for n in sizes:
        for stamps in (1, 2):
            if n_fields == 1 + stamps + n:
                return stamps, n
    return None


def _part_for_size(n: int, info: DumperInfo, path: Path) -> str:
    candidates = [p for p, size in SKIN_PART_SIZES.items() if size == n]
    if not candidates:
        raise BadInputError(f"{path}: {n} values a line match no skin part ({SKIN_PART_SIZES})")
    if len(candidates) > 1:
        raise ConfigError(
            f"{path}: {n} values a line could be {', '.join(candidates)}; say which part (info.log names no port)"
        )
    return candidates[0]


#: lines parsed together by the fast path: about 1.5 MB of text and 3 MB of float64 for 768
#: values (a replay holds one chunk per folder; 250 to 2,000 lines parse equally fast)
_CHUNK_LINES = 500
#: malformed lines kept per pass with their file, line and reason; beyond that they are only counted
MAX_ISSUES = 1000


class _Parser:
    """Turns ``data.log`` lines into arrays; learns the layout (stamps, values) from the first good line."""

    def __init__(self, name: str, data: Path, info: DumperInfo, part: str | None, stamps: int | None) -> None:
        self.name, self.data, self.info, self.part = name, data, info, part
        self.stamps = stamps
        self.n_values = SKIN_PART_SIZES[part] if part else None
        self.seq: list[np.ndarray] = []
        self.t1: list[np.ndarray] = []
        self.t2: list[np.ndarray] = []
        self.values: list[np.ndarray] = []
        self.lines: list[np.ndarray] = []
        self.issues: list[DumperIssue] = []

    def chunk(self, lines: list[str], first: int) -> None:
        """Parse ``lines`` (numbered from ``first``): all at once with numpy's C parser when the
        chunk is clean, else line by line so every bad line is found and named."""
        if self.stamps is not None and self.n_values is not None and "(" not in "".join(lines):
            numbers = [first + i for i, ln in enumerate(lines) if ln.strip()]
            try:
                a = np.loadtxt(lines, dtype=np.float64, ndmin=2, comments=None)
            except ValueError:
                a = None
            if (
                a is not None
                and a.shape == (len(numbers), 1 + self.stamps + self.n_values)
                and np.isfinite(a).all()
                and np.array_equal(a[:, 0], np.round(a[:, 0]))
            ):
                self._add(a[:, 0].astype(np.int64), a[:, 1], a[:, self.stamps], a[:, 1 + self.stamps :], numbers)
                return
        for i, raw in enumerate(lines):
            self.line(raw, first + i)

    def _add(self, seq, t1, t2, values, numbers) -> None:
        if len(numbers):
            self.seq.append(np.asarray(seq, np.int64))
            self.t1.append(np.asarray(t1, np.float64))
            self.t2.append(np.asarray(t2, np.float64))
            self.values.append(np.asarray(values, np.float32).reshape(len(numbers), -1))
            self.lines.append(np.asarray(numbers, np.int64))

    def _issue(self, number: int, reason: str) -> None:
        self.issues.append(DumperIssue(self.name, number, reason))

    def line(self, raw: str, number: int) -> None:
        """The exact path: one line, token by token, with the reason when it is unusable."""
        fields = raw.split()
        if not fields:
            return  # a blank line (e.g. the trailing newline of a killed dumper) carries nothing
        if "(" in raw:
            return self._issue(number, "nested list: not a skin vector (skin_events?)")
        if self.stamps is None or self.n_values is None:
            guess = _infer_layout(len(fields), self.part)
            if guess is None:
                return self._issue(number, f"{len(fields)} fields fit no skin port length")
            self.stamps = self.stamps or guess[0]
            if self.n_values is None:
                self.n_values = guess[1]
                self.part = _part_for_size(self.n_values, self.info, self.data)
        stamps, n_values = self.stamps, self.n_values
        expected = 1 + stamps + n_values
        if len(fields) != expected:
            return self._issue(
                number, f"expected {expected} fields (seq, {stamps} stamp(s), {n_values} values), got {len(fields)}"
            )
        try:
            seq = int(fields[0])
            ts = [float(x) for x in fields[1 : 1 + stamps]]
            row = np.array(fields[1 + stamps :], dtype=np.float64)
        except ValueError as exc:
            return self._issue(number, f"not a number: {exc}")
        if not all(math.isfinite(x) for x in ts) or not np.all(np.isfinite(row)):
            return self._issue(number, "NaN or infinite value")
        self._add([seq], [ts[0]], [ts[-1]], row[None, :], [number])

    def take(self) -> "DumperChunk | None":
        """The frames parsed since the last ``take`` (None when there are none), and forget them."""
        if not self.seq:
            return None
        join = (lambda xs: xs[0]) if len(self.seq) == 1 else np.concatenate
        out = DumperChunk(
            seq=join(self.seq),
            stamp=join(self.t1),
            stamp_rx=join(self.t2) if self.stamps == 2 else None,
            values=join(self.values),
            line=join(self.lines),
        )
        self.seq, self.t1, self.t2, self.values, self.lines = [], [], [], [], []
        return out


@dataclass(frozen=True, eq=False)
class DumperChunk:
    """Consecutive frames of a ``data.log`` (the usable lines of one chunk of lines).

    Attributes:
        seq: shape ``(k,)`` int64, the sender's envelope count per line (``-1`` = no envelope).
        stamp: shape ``(k,)`` float64, the first stamp column, s since the Unix epoch.
        stamp_rx: shape ``(k,)`` float64, the receive stamp when the log has two, else None.
        values: shape ``(k, n)`` float32.
        line: shape ``(k,)`` int64, 1-based ``data.log`` line numbers.
    """

    seq: np.ndarray
    stamp: np.ndarray
    stamp_rx: np.ndarray | None
    values: np.ndarray
    line: np.ndarray

    def __len__(self) -> int:
        return int(self.seq.shape[0])

    @property
    def t_receive(self) -> np.ndarray:
        return self.stamp_rx if self.stamp_rx is not None else self.stamp


def _resolve(path: str | os.PathLike, part: str | None) -> tuple[Path, Path, DumperInfo, str | None]:
    """(folder, data.log, info, part from the argument or the port in info.log)."""
    p = Path(path)
    folder = p.parent if p.is_file() else p
    data = p if p.is_file() else p / "data.log"
    if not data.is_file():
        raise BadInputError(f"{folder}: not a yarpdatadumper folder (no data.log)")
    info_path = folder / "info.log"
    info = read_info(info_path) if info_path.is_file() else DumperInfo()
    if part is None and info.port:
        part = part_from_port(info.port)
    elif part is not None and part not in SKIN_PART_SIZES:
        raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
    return folder, data, info, part


class DumperLog:
    """A yarpdatadumper folder read as a stream: one chunk of ``data.log`` lines in memory at a time.

    Opening reads ``info.log`` and parses ``data.log`` up to its first usable chunk, which fixes the
    layout (part, stamps and values per line), the first stamp, whether the lines carry the
    sender's envelope and the frame rate (1 / median interval of that chunk: a stream's rate is
    taken from its first ``_CHUNK_LINES`` lines, 10 s at 50 Hz). Each ``chunks()`` pass then parses
    ``data.log`` from the top; the malformed lines it meets are in ``issues`` (the first
    ``MAX_ISSUES``) and ``issue_count``, the frames it yielded in ``frames_read``.

    Args:
        path: the dumper folder holding ``data.log`` (and usually ``info.log``), or ``data.log``.
        part: skin part name; by default taken from the port in ``info.log``
            (``/icub/skin/left_arm_comp`` -> ``left_upper_arm``), else from the line length when
            that is unambiguous.

    Raises:
        BadInputError: no ``data.log``, or not one usable line.
        ConfigError: the part is unknown or cannot be told from the folder.
    """

    def __init__(self, path: str | os.PathLike, part: str | None = None) -> None:
        self.path, self.data, self.info, self._part = _resolve(path, part)
        self._stamps = _stamps_from_info(self.info)
        self.size_bytes = self.data.stat().st_size
        self.issues: tuple[DumperIssue, ...] = ()
        self.issue_count = 0
        self.frames_read = 0
        parser = self._parser()
        first = None
        for chunk in self._parse(parser):
            first = chunk
            break
        if first is None:
            detail = f" (first problem: {parser.issues[0]})" if parser.issues else ""
            raise BadInputError(f"{self.data}: no usable skin frame{detail}")
        self.part: str = parser.part
        self.n_values: int = int(parser.n_values)
        self.stamps: int = int(parser.stamps)
        self.first_stamp: float = float(first.stamp[0])
        #: decided by the first usable chunk (a log has either real counts or -1 throughout)
        self.has_envelope: bool = bool(np.all(first.seq >= 0))
        dt = np.diff(first.stamp)
        med = float(np.median(dt)) if len(dt) else 0.0
        self.rate_hz: float = 1.0 / med if med > 0 else SKIN_RATE_HZ

    def last_stamp(self, tail_bytes: int = 1 << 20) -> float | None:
        """The first stamp of the last usable line, read from the file's tail (None when its last
        ``tail_bytes`` hold no usable line): the log's extent without parsing all of it."""
        with open(self.data, "rb") as fh:
            fh.seek(max(0, self.size_bytes - tail_bytes))
            tail = fh.read().decode(errors="replace").splitlines()
        if self.size_bytes > tail_bytes:
            tail = tail[1:]  # the first line of the tail may be cut
        probe = _Parser(str(self.data), self.data, self.info, self.part, self.stamps)
        for line in reversed(tail):
            probe.line(line, 0)
            chunk = probe.take()
            if chunk is not None:
                return float(chunk.stamp[0])
        return None

    def _parser(self) -> _Parser:
        return _Parser(str(self.data), self.data, self.info, self._part, self._stamps)

    def _parse(self, parser: _Parser) -> Iterator[DumperChunk]:
        with open(self.data, "r", errors="replace") as fh:
            first = 1
            while lines := list(itertools.islice(fh, _CHUNK_LINES)):
                parser.chunk(lines, first)
                first += len(lines)
                chunk = parser.take()
                if chunk is not None:
                    yield chunk

    def chunks(self) -> Iterator[DumperChunk]:
        """Every usable frame of ``data.log``, chunk by chunk (malformed lines skipped, logged and
        listed in ``issues`` as found)."""
        parser = self._parser()
        kept: list[DumperIssue] = []
        self.issues, self.issue_count, self.frames_read = (), 0, 0

        def drain() -> None:
            for issue in parser.issues:
                if self.issue_count < 10:
                    log.warning("skipped %s", issue)
                if len(kept) < MAX_ISSUES:
                    kept.append(issue)
                self.issue_count += 1
            parser.issues.clear()
            self.issues = tuple(kept)

        for chunk in self._parse(parser):
            drain()
            self.frames_read += len(chunk)
            yield chunk
        drain()
        if self.issue_count > 10:
            log.warning("skipped %d more malformed lines in %s", self.issue_count - 10, self.data)

    def frame_numbers(self) -> Iterator[tuple[DumperChunk, np.ndarray]]:
        """``(chunk, seq)`` per chunk, ``seq`` the frame numbers a replay uses: the sender's envelope
        count, or a local count 0, 1, 2, ... over the whole log when it has none (``-1``)."""
        count = 0
        for chunk in self.chunks():
            if self.has_envelope:
                yield chunk, chunk.seq
            else:
                yield chunk, np.arange(count, count + len(chunk), dtype=np.int64)
            count += len(chunk)

    def skin_frames(self, check_range: bool = True) -> Iterator[SkinFrame]:
        """Every frame as a ``SkinFrame`` on the log's own clock (``t`` = stamp - first stamp, as
        ``dumper_conversion.from_dumper`` does, so labelled segments in s from the first frame apply).

        ``check_range``: a value outside 0..255 (not a ``*_comp`` port) is a ``BadInputError``
        naming its line.
        """
        t0 = self.first_stamp
        for chunk, seq in self.frame_numbers():
            if check_range:
                bad = (chunk.values < 0) | (chunk.values > COMP_FULL_SCALE)
                if bad.any():
                    r, c = np.argwhere(bad)[0]
                    raise BadInputError(
                        f"{self.data}:{int(chunk.line[r])}: value {float(chunk.values[r, c]):g} at index "
                        f"{int(c)} is outside 0..{COMP_FULL_SCALE:g} (not a *_comp skin port)"
                    )
            t, t_rx = chunk.stamp - t0, chunk.t_receive
            for i in range(len(chunk)):
                yield SkinFrame(self.part, int(seq[i]), float(t[i]), float(t_rx[i]), chunk.values[i])

    def read(self) -> "DumperRecording":
        """The whole log as arrays (memory: the whole log; for small folders and conversion)."""
        parts = list(self.chunks())
        cat = lambda name: np.concatenate([getattr(c, name) for c in parts])
        return DumperRecording(
            path=self.path,
            part=self.part,
            seq=cat("seq"),
            stamp=cat("stamp"),
            stamp_rx=cat("stamp_rx") if self.stamps == 2 else None,
            values=cat("values"),
            line=cat("line"),
            info=self.info,
            issues=self.issues,
        )


def read_dumper(path: str | os.PathLike, part: str | None = None) -> DumperRecording:
    """Read a yarpdatadumper folder (or its ``data.log``) into arrays: the whole log in memory (use
    ``DumperLog`` to stream a long one).

    Args:
        path: the dumper folder holding ``data.log`` (and usually ``info.log``), or ``data.log``.
        part: skin part name; by default taken from the port in ``info.log``
            (``/icub/skin/left_arm_comp`` -> ``left_upper_arm``), else from the line length when
            that is unambiguous.

    Returns:
        a ``DumperRecording``; lines that cannot be parsed are skipped and listed in ``issues``
        (``data.log:<line>: <reason>``; the first ``MAX_ISSUES``).

    Raises:
        BadInputError: no ``data.log``, or not one usable line.
        ConfigError: the part is unknown or cannot be told from the folder.
    """
    return DumperLog(path, part).read()
