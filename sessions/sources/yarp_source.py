"""Live iCub skin over YARP: ``yarp`` source (``--source yarp:<port>[,<port>...]``).

One reader thread per port; frames are handed to the iterating thread through a bounded queue
(when the session falls behind, the socket backs up and the sender's BufferedPort drops messages,
which then show up as sequence gaps instead of silently piling up).

Two interchangeable backends read the port:

* ``python``: the pure-Python client (``sessions.yarp.client``): name-server query, then the binary
  tcp carrier in reverse mode (docs/icub.md 5.0); needs no YARP installation.
* ``bindings``: the official ``yarp`` Python bindings (``BufferedPortVector`` + ``Network.connect``).

``backend="auto"`` uses the bindings when ``import yarp`` works, else pure Python.

A dropped connection (publisher stopped, robot rebooted) pauses the stream with a message
(``on_status`` callback, default: stderr), and the reader retries with exponential back-off. The
frames lost meanwhile are counted from the sender's envelope sequence (or, without an envelope,
from the time without frames) and emitted as a ``StreamGap`` before the next frame.

Times: ``SkinFrame.t`` is the sender's envelope time (s since the Unix epoch on YARP's clock), or
the receive time when the sender sets no envelope (skinManager's ``_comp`` ports);
``t_receive`` is ``time.time()`` at receipt. ``seq`` is the envelope count, else a local count.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from perception.constants import SKIN_RATE_HZ
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame, StreamGap
from perception.layout import part_size
from sessions.sources.base import IDLE_POLL_S, SourceIdle
from sessions.yarp.client import ConnectionLost, PortNotFound, VectorReader, YarpError, query_port
from sessions.yarp.config import NameServer, find_name_server
from sessions.yarp.ports import part_from_port, resolve_ports
from sessions.yarp.bindings import bindings_available, open_port, import_yarp, init_bindings

_instance = itertools.count()


@dataclass
class _Item:
    """What a reader thread hands over: a frame's raw data, a status line, or a fatal error."""

    port: str
    values: np.ndarray | None = None
    seq: int | None = None
    t_sender: float | None = None
    t_receive: float = 0.0
    status: str | None = None
    lost: bool = False
    error: BaseException | None = None


class _Reader(threading.Thread):
    """Reads one port forever (reconnecting with back-off) until ``stop`` is set."""

    def __init__(self, source: YarpSource, port: str) -> None:
        super().__init__(name=f"yarp-reader {port}", daemon=True)
        self.source, self.port = source, port
        self.stop = threading.Event()
        self._conn = None
        self._lock = threading.Lock()

    # --- backend hooks -----------------------------------------------------------------------
    def connect(self):
        raise NotImplementedError

    def read(self, conn) -> list[tuple[np.ndarray, int | None, float | None]]:
        """The messages available now (at least one, blocking a while for it; [] on a timeout)."""
        raise NotImplementedError

    def disconnect(self, conn) -> None:
        raise NotImplementedError

    # -------------------------------------------------------------------------------------------
    #: whether ``disconnect`` may be called from another thread to unblock a read
    disconnect_from_other_thread = True

    def interrupt(self) -> None:
        self.stop.set()
        if not self.disconnect_from_other_thread:
            return  # the reader thread closes it itself (it polls ``stop``)
        with self._lock:
            conn = self._conn
        if conn is not None:
            self.disconnect(conn)

    def _put(self, item: _Item) -> bool:
        while not self.stop.is_set():
            try:
                self.source._queue.put(item, timeout=0.2)
                return True
            except queue.Full:
                continue
        return False

    def run(self) -> None:
        src = self.source
        delay = src.reconnect_initial
        connected_once = False
        attempts = 0
        while not self.stop.is_set():
            try:
                attempts += 1
                conn = self.connect()
            except (PortNotFound, ConnectionLost, YarpError) as exc:
                # give up at start only after a retry: on a loaded machine one attempt may outlast the deadline
                if not connected_once and attempts > 1 and time.monotonic() > src._deadline:
                    self._put(_Item(self.port, error=exc))
                    return
                self._put(_Item(self.port, status=f"{exc}; retrying in {delay:.2g} s", lost=connected_once))
                self.stop.wait(delay)
                delay = min(delay * 2, src.reconnect_max)
                continue
            with self._lock:
                self._conn = conn
            if self.stop.is_set():
                self.disconnect(conn)
                return
            self._put(_Item(self.port, status=f"connected to {self.port} ({src.backend})"))
            connected_once = True
            delay = src.reconnect_initial
            try:
                while not self.stop.is_set():
                    msgs = self.read(conn)
                    if not msgs:
                        continue  # read timeout: still connected, nothing sent
                    now = time.time()
                    # a burst goes over as one list: one hand-over between threads, not one per frame
                    if not self._put([_Item(self.port, values, seq, t_sender, now) for values, seq, t_sender in msgs]):
                        break
            except (ConnectionLost, YarpError) as exc:
                if not self.stop.is_set():
                    self._put(_Item(self.port, status=f"lost {self.port}: {exc}; reconnecting", lost=True))
            finally:
                with self._lock:
                    self._conn = None
                self.disconnect(conn)


class _PythonReader(_Reader):
    def connect(self):
        address = query_port(self.port, self.source.name_server)
        return VectorReader(address, name=f"/touch-emotion/{os.getpid()}/reader", timeout=self.source.read_timeout)

    def read(self, conn):
        try:
            msg = conn.read()
        except TimeoutError:
            return []
        out = [(msg.values.astype(np.float32), msg.seq, msg.time)]
        while conn.has_buffered_message() and len(out) < 64:
            msg = conn.read()
            out.append((msg.values.astype(np.float32), msg.seq, msg.time))
        return out

    def disconnect(self, conn) -> None:
        conn.close()


class _BindingsReader(_Reader):
    """The same through the official bindings: a local input port connected from the skin port."""

    def __init__(self, source: YarpSource, port: str) -> None:
        super().__init__(source, port)
        self._yarp = import_yarp()
        self.local = f"/touch-emotion/{os.getpid()}-{next(_instance)}{port}:i"

    def connect(self):
        yarp = self._yarp
        if not yarp.Network.exists(self.port, True):
            raise PortNotFound(
                f"YARP port {self.port} is not registered on the name server at {self.source.name_server}"
            )
        p = yarp.BufferedPortVector()
        p.setStrict(True)  # queue every message; the default keeps only the newest and drops the rest
        if not open_port(p, self.local):
            raise YarpError(
                f"cannot open local port {self.local} (is the name server at {self.source.name_server} up?)"
            )
        if not yarp.Network.connect(self.port, self.local, "tcp", True):
            p.close()
            raise ConnectionLost(f"cannot connect {self.port} -> {self.local}")
        return (p, yarp.Stamp(), time.monotonic())

    def _take(self, conn) -> list[tuple[np.ndarray, int | None, float | None]]:
        """The messages queued in the local port now (at most 64), copied out."""
        p, stamp, _ = conn
        out = []
        while len(out) < 64:
            v = p.read(False)
            if v is None:
                break
            n = v.size()
            # view of the Vector's doubles (SWIG gives the data pointer), copied out as float32
            values = np.ctypeslib.as_array((ctypes.c_double * n).from_address(int(v.data()))).astype(np.float32)
            p.getEnvelope(stamp)
            ok = stamp.isValid()
            out.append((values, int(stamp.getCount()) if ok else None, float(stamp.getTime()) if ok else None))
        return out

    def read(self, conn):
        out = self._take(conn)
        if out:
            return out
        # BufferedPort has no read timeout: poll, and treat "no input connection" as a drop. But
        # getInputCount() is a count YARP caches (PortCore::cleanUnits refreshes it, and
        # getInputCount only when it gets the port's lock at once): right after Network.connect, on
        # a loaded machine, it can still read 0 for a live connection (issue 23: the reader then
        # closed it, the strict publisher's frames went nowhere, and those before the first one read
        # again could not even be counted). So a 0 is only a drop once the sending port, asked
        # itself, has no connection to ours either (no timeout: a starved sender answers late).
        if conn[0].getInputCount() == 0:
            if not self._yarp.Network.isConnected(self.port, self.local, True):
                # nothing can arrive after the connection ended: hand over what came before it
                out = self._take(conn)
                if out:
                    return out
                raise ConnectionLost(f"{self.port} disconnected")
            self.stop.wait(0.02)  # connected (the count lags): ask the sender again less often
            return out
        self.stop.wait(0.002)
        return out

    # A strict input port holds its connection's thread until each message is read, so closing it
    # from another thread deadlocks: the reader thread closes it, after making it drop-oldest and
    # draining what is queued.
    disconnect_from_other_thread = False

    def disconnect(self, conn) -> None:
        p = conn[0]
        p.setStrict(False)
        while p.read(False) is not None:
            pass
        p.interrupt()
        p.close()


class YarpSource:
    """Live skin frames from one or more YARP skin ports, as a ``SkinSource``.

    Args:
        ports: port names (``/icub/skin/left_arm_comp``, ``/icubSim/skin/left_hand_comp``) or part
            names, as a list or a comma-separated string.
        yarp_server: ``"host:port"`` of the name server; default from ``yarp.conf``.
        backend: ``"auto"``, ``"python"`` or ``"bindings"``.
        connect_timeout: give up (raise from iteration) if a port is not reachable this long at start, s
            (after at least one retry, so a "retrying" status always comes first).
        reconnect_initial, reconnect_max: back-off between reconnection attempts, s.
        read_timeout: socket timeout of the pure-Python reader, s (a stall longer than this is not
            an error by itself; only a closed connection is).
        on_status: called with each status line (connected, lost, retrying); default prints to stderr.
        rate_hz: nominal rate, used to count frames lost without an envelope.
        idle_ticks: also yield a ``SourceIdle`` every ``IDLE_POLL_S`` while no frame arrives
            (the session uses them to act on an abort while the stream is down).
        arrays: ``{port: array}`` for ports that are not iCub skin ports: each carries that
            registered array (``perception.layout.register_layout``, ``--layout FILE``).
    """

    def __init__(
        self,
        ports: str | Sequence[str],
        yarp_server: str | None = None,
        backend: str = "auto",
        connect_timeout: float = 10.0,
        reconnect_initial: float = 0.25,
        reconnect_max: float = 5.0,
        read_timeout: float = 1.0,
        on_status: Callable[[str], None] | None = None,
        rate_hz: float = SKIN_RATE_HZ,
        idle_ticks: bool = False,
        arrays: dict[str, str] | None = None,
    ) -> None:
        arrays = dict(arrays or {})
        self.ports = resolve_ports(ports, arrays=tuple(arrays.values()))
        unknown = [a for a in arrays.values() if part_size(a) is None]
        if unknown:
            raise ConfigError(f"array(s) {', '.join(unknown)} have no registered layout (give --layout FILE)")
        # an iCub skin port is its part; another port carries the array the caller names for it
        self.parts: tuple[str, ...] = tuple(arrays[p] if p in arrays else part_from_port(p) for p in self.ports)
        if len(set(self.parts)) != len(self.parts):
            raise ConfigError(f"two ports for the same skin part: {self.ports}")
        if backend == "auto":
            backend = "bindings" if bindings_available()[0] else "python"
        if backend not in ("python", "bindings"):
            raise ConfigError(f"YARP backend must be auto, python or bindings, got {backend!r}")
        if backend == "bindings":
            ok, why = bindings_available()
            if not ok:
                raise ConfigError(f"the official YARP bindings are not importable ({why}); use backend python")
        self.backend = backend
        self.name_server: NameServer = find_name_server(yarp_server)
        if backend == "bindings":
            init_bindings(yarp_server)  # the bindings read yarp.conf by themselves unless told otherwise
        self.rate_hz = float(rate_hz)
        self.read_timeout = read_timeout
        self.reconnect_initial, self.reconnect_max = reconnect_initial, reconnect_max
        self.on_status = on_status or (lambda text: print(f"yarp: {text}", file=sys.stderr, flush=True))
        self.description = (
            f"live YARP {', '.join(self.ports)} via {self.name_server} "
            f"({'official bindings' if backend == 'bindings' else 'pure-Python tcp carrier'})"
        )
        self.realtime = True  # a live stream: frames come at the sender's pace
        self.idle_ticks = bool(idle_ticks)
        self.status: str = "connecting"
        self.gaps = 0
        self.frames_lost = 0
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=int(4 * rate_hz) * len(self.ports) + 16)
        self.connect_timeout = connect_timeout
        self._deadline = float("inf")  # set when iteration starts the readers
        cls = _BindingsReader if backend == "bindings" else _PythonReader
        self._readers = [cls(self, p) for p in self.ports]
        self._closed = threading.Event()
        self._last_t: float | None = None
        self._last_mono = time.monotonic()
        self._started = False

    # --- SkinSource -------------------------------------------------------------------------------
    def clock(self) -> float:
        """Last frame time plus the time since it arrived (keeps advancing through a drop), s."""
        if self._last_t is None:
            return time.time()
        return self._last_t + (time.monotonic() - self._last_mono)

    def close(self) -> None:
        self._closed.set()
        for r in self._readers:
            r.interrupt()
        for r in self._readers:
            if r.is_alive() and r is not threading.current_thread():
                r.join(timeout=3.0)

    def __enter__(self) -> YarpSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]:
        if self._started:
            raise ConfigError("a live YARP source can be iterated only once")
        self._started = True
        self._deadline = time.monotonic() + self.connect_timeout
        for r in self._readers:
            r.start()
        # per port: last (seq, t, t_receive), a local counter, and whether a drop happened since
        last: dict[str, tuple[int, float, float]] = {}
        local = {p: 0 for p in self.ports}
        dropped = {p: False for p in self.ports}
        try:
            while not self._closed.is_set():
                try:
                    got = self._queue.get(timeout=IDLE_POLL_S)
                except queue.Empty:
                    if self.idle_ticks:
                        yield SourceIdle(time.monotonic() - self._last_mono)
                    continue
                for event in self._handle(got if isinstance(got, list) else [got], last, local, dropped):
                    yield event
        finally:
            self.close()

    def _handle(self, items, last, local, dropped):
        """Frames and gaps for a batch of items from the reader threads."""
        for item in items:
            if item.error is not None:
                raise item.error
            part = self.parts[self.ports.index(item.port)]
            if item.status is not None:
                if item.lost:
                    dropped[item.port] = True
                    self.status = "paused: " + item.status
                else:
                    self.status = item.status
                self.on_status(item.status)
                continue
            n, expected = int(item.values.shape[0]), part_size(part)
            if n != expected and item.port not in last:
                raise BadInputError(
                    f"YARP port {item.port} sends {n} values a frame; skin part {part} has {expected} "
                    "(wrong port for that part?)"
                )
            envelope = item.seq is not None
            t = item.t_sender if item.t_sender is not None else item.t_receive
            prev = last.get(item.port)
            if envelope:
                seq = item.seq
            else:
                seq = local[item.port]
            if prev is not None:
                gap = self._gap(part, prev, seq, t, envelope, dropped[item.port])
                if gap is not None:
                    if not envelope:
                        seq += gap.missing
                        gap = StreamGap(part, gap.seq_before, seq, gap.missing, gap.t, gap.reason)
                    self.gaps += 1
                    self.frames_lost += gap.missing
                    yield gap
            dropped[item.port] = False
            local[item.port] = seq + 1
            last[item.port] = (seq, t, item.t_receive)
            self._last_t, self._last_mono = t, time.monotonic()
            yield SkinFrame(part, int(seq), float(t), float(item.t_receive), item.values)

    def _gap(self, part, prev, seq, t, envelope, dropped) -> StreamGap | None:
        """The gap between the previous frame and this one, or None when they are consecutive."""
        seq_before, t_before, _ = prev
        reason = "connection lost" if dropped else "sequence gap"
        if envelope and seq > seq_before + 1:
            return StreamGap(part, seq_before, seq, seq - seq_before - 1, t, reason)
        if envelope and seq <= seq_before:
            # the publisher restarted and its count began again: estimate the loss from the time
            missing = max(0, round((t - t_before) * self.rate_hz) - 1)
            return StreamGap(part, seq_before, seq, missing, t, f"{reason} (sender sequence restarted)")
        if not envelope and dropped:
            missing = max(0, round((t - t_before) * self.rate_hz) - 1)
            return StreamGap(part, seq_before, seq, missing, t, reason)
        if dropped:
            return StreamGap(part, seq_before, seq, 0, t, reason)
        return None
