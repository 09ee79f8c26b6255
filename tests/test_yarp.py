"""The ``yarp`` source against REAL YARP 3.5.0: a real yarpserver on 127.0.0.1, publishers opened
with the official bindings as BufferedPortVector (with an envelope), read by both backends."""

import os
import time

import numpy as np
import pytest

from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame, StreamGap
from sessions.sources.base import SkinSource, SourceIdle
from sessions.yarp.client import ConnectionLost, PortNotFound, VectorReader, YarpError, query_port
from sessions.yarp.config import find_name_server, parse_host_port
from sessions.yarp.ports import part_from_port, skin_port
from fixtures.yarp_server import YarpServer, expected_values, yarp_bin
from tests.fixtures.cli import HANG_S, PATIENCE_S

os.environ.setdefault("YARP_IP", "127.0.0.1")  # ports the bindings open in this process: loopback only

ARM = "/icub/skin/left_arm_comp"
TORSO = "/icub/skin/torso_comp"


def _yarp_missing_reason():
    from sessions.yarp.bindings import bindings_available

    ok, why = bindings_available()
    if not ok:
        return f"official YARP bindings not importable ({why}); install ../shared/wheels and libace-7.0.8"
    if yarp_bin("yarpserver") is None:
        return "yarpserver binary not found in the yarp wheel"
    return None


@pytest.fixture(scope="module")
def server():
    reason = _yarp_missing_reason()
    if reason:
        print(f"SKIP real-YARP tests: {reason}")
        pytest.skip(reason)
    with YarpServer() as s:
        yield s


def _publisher(server, *args, port=ARM):
    # --strict: the writer waits instead of dropping, so any gap a test sees is one it made
    proc = server.helper("publish", "--port", port, "--strict", *args)
    server.wait_registered(port)
    return proc


def _collect(source, n_frames, timeout=PATIENCE_S):
    """Iterate until n_frames frames (gaps kept), closing the source afterwards. ``timeout`` only
    bounds a stream that died (checked as events come: a slow machine only makes it longer)."""
    events, frames = [], 0
    deadline = time.monotonic() + timeout
    source.idle_ticks = True  # a SourceIdle while no frame comes: the bound holds if the stream ends early
    for ev in source:
        if isinstance(ev, SourceIdle):  # no frame for a while (the stream ended early): only the bound
            if time.monotonic() > deadline:
                break
            continue
        events.append(ev)
        frames += isinstance(ev, SkinFrame)
        if frames >= n_frames or time.monotonic() > deadline:
            break
    source.close()
    return events


# --- configuration and names (no YARP needed) ------------------------------------------------------


def test_yarp_conf_discovery(tmp_path):
    home = tmp_path / "yhome"
    home.mkdir()
    (home / "yarp.conf").write_text("10.0.0.5 10123 yarp\n")
    assert str(find_name_server(env={"YARP_CONFIG_HOME": str(home)})) == "10.0.0.5:10123"
    xdg = tmp_path / "xdg"
    (xdg / "yarp").mkdir(parents=True)
    (xdg / "yarp" / "yarp.conf").write_text("127.0.0.1 10000\n")
    ns = find_name_server(env={"XDG_CONFIG_HOME": str(xdg)})
    assert (ns.host, ns.port) == ("127.0.0.1", 10000) and ns.origin.endswith("yarp/yarp.conf")
    (xdg / "yarp" / "_lab_ns.conf").write_text("127.0.0.2 10777 yarp\n")
    assert find_name_server(env={"XDG_CONFIG_HOME": str(xdg), "YARP_NAMESPACE": "/lab/ns"}).port == 10777
    (tmp_path / "h" / ".config" / "yarp").mkdir(parents=True)
    with pytest.raises(ConfigError, match=r"yarp\.conf does not exist .*--yarp-server"):
        find_name_server(env={"HOME": str(tmp_path / "h")})
    assert find_name_server("127.0.0.1:10555", env={}).port == 10555
    with pytest.raises(ConfigError, match="expected host:port"):
        parse_host_port("localhost")


def test_port_names():
    assert part_from_port("/icub/skin/left_arm_comp") == "left_upper_arm"
    assert part_from_port("/icubSim/skin/right_hand_comp") == "right_hand"
    assert skin_port("torso") == "/icub/skin/torso_comp"
    with pytest.raises(ConfigError, match="not a known skin port"):
        part_from_port("/icub/skin/left_leg_upper_comp")


def test_name_server_unreachable_is_a_clear_error():
    from recorder.viewer import free_port

    with pytest.raises(YarpError, match="cannot reach the YARP name server at 127.0.0.1:"):
        query_port(ARM, parse_host_port(f"127.0.0.1:{free_port()}"))


def _vector_message(seq: int, t: float, values) -> bytes:
    """One Vector message as YARP 3.5's BufferedPortVector sends it over tcp (docs/icub.md 5.0)."""
    import struct

    from sessions.yarp.client import MESSAGE_MAGIC

    command = struct.pack("<i", 24) + b"~\0\0\x01" + f"D {seq} {t!r}".encode().ljust(24, b"\0")
    data = np.asarray(values, dtype="<f8").tobytes()
    blocks = [command, struct.pack("<ii", 266, len(values)), data]
    index = bytes([len(blocks), 1]) + b"\xff" * 8
    return MESSAGE_MAGIC + index + struct.pack(f"<{len(blocks)}i", *map(len, blocks)) + b"\0" * 4 + b"".join(blocks)


def test_raw_reader_reads_a_message_split_by_a_stall():
    """A sender starved in the middle of a message (its second half comes after the reader's
    timeout) is a timeout, and the message is read whole afterwards: the reader used to call it a
    lost connection ('stalled in the middle of a message'), reconnect, and lose frames. The sender
    is scripted here (real YARP cannot be paused mid-message on demand; the wire bytes are YARP
    3.5's, as read back in test_name_server_query_and_raw_reader)."""
    import socket
    import threading

    from sessions.yarp.client import PortAddress, TCP_MAGIC

    first, second = _vector_message(7, 1.5, expected_values(7, 768)), _vector_message(8, 1.51, expected_values(8, 768))
    half_sent, go_on = threading.Event(), threading.Event()
    listener = socket.create_server(("127.0.0.1", 0))
    failures = []

    def sender():
        try:
            conn, _ = listener.accept()
            with conn:
                assert conn.recv(8, socket.MSG_WAITALL) == TCP_MAGIC
                n = int.from_bytes(conn.recv(4, socket.MSG_WAITALL), "little")
                conn.recv(n, socket.MSG_WAITALL)  # the reader's name
                conn.sendall(TCP_MAGIC)  # the header reply
                conn.recv(8 + 10 + 4 + 4 + 8, socket.MSG_WAITALL)  # the port command "r"
                conn.sendall(first[:1000])
                half_sent.set()
                go_on.wait(PATIENCE_S)
                conn.sendall(first[1000:] + second)
                go_on.wait(PATIENCE_S)  # keep the connection open until the reader is done
        except Exception as exc:  # reported by the test thread
            failures.append(exc)
            half_sent.set()

    thread = threading.Thread(target=sender, daemon=True)
    thread.start()
    try:
        address = PortAddress("/scripted", "127.0.0.1", listener.getsockname()[1], "tcp")
        with VectorReader(address, timeout=0.2) as reader:
            assert half_sent.wait(PATIENCE_S) and not failures, failures
            with pytest.raises(TimeoutError):
                reader.read()  # a third of the first message, then nothing for the timeout
            go_on.set()
            msgs = []
            deadline = time.monotonic() + PATIENCE_S  # a hang bound only
            while len(msgs) < 2 and time.monotonic() < deadline:
                try:
                    msgs.append(reader.read())
                except TimeoutError:
                    continue  # the scripted sender not scheduled yet
    finally:
        go_on.set()
        listener.close()
        thread.join(PATIENCE_S)
    assert not failures, failures
    assert [(m.seq, m.time) for m in msgs] == [(7, 1.5), (8, 1.51)]
    for m in msgs:
        np.testing.assert_array_equal(m.values, expected_values(m.seq, 768))


# --- real YARP ------------------------------------------------------------------------------------


def test_name_server_query_and_raw_reader(server):
    ns = parse_host_port(server.address)
    with pytest.raises(PortNotFound, match="not registered"):
        query_port("/no/such/port", ns)
    before = time.time()  # the publisher stamps its envelopes with the wall clock as it sends
    pub = _publisher(server, "--count", "0", "--rate", "200")
    try:
        # the name server may still hold the previous test's publisher of this port for a moment
        # (its unregistration races the new registration): query again until the address answers
        deadline = time.monotonic() + PATIENCE_S
        while True:
            addr = query_port(ARM, ns)
            try:
                reader = VectorReader(addr)
                break
            except ConnectionLost:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        assert addr.host == "127.0.0.1" and addr.carrier == "tcp"
        with reader:
            msgs = [reader.read() for _ in range(5)]
        after = time.time()
        for m in msgs:
            # the envelope time is the sender's wall clock: sent after we started it, before we read it
            assert m.values.shape == (768,) and m.seq is not None and before <= m.time <= after, (m.time, before, after)
            np.testing.assert_array_equal(m.values, expected_values(m.seq, 768))
        # a non-strict BufferedPort may drop a frame while a connection starts: increasing, not contiguous
        assert all(b.seq > a.seq for a, b in zip(msgs, msgs[1:]))
    finally:
        server.stop(pub)


@pytest.fixture(params=["python", "bindings"])
def backend(request, server):
    return request.param


def _source(server, ports, backend, **kw):
    from sessions.sources.yarp_source import YarpSource

    statuses = []
    src = YarpSource(
        ports,
        yarp_server=server.address,
        backend=backend,
        on_status=statuses.append,
        reconnect_initial=0.1,
        reconnect_max=0.5,
        **kw,
    )
    src.statuses = statuses
    return src


def test_reads_frames_with_values_and_envelopes(server, backend):
    before = time.time()
    pub = _publisher(server, "--count", "0", "--rate", "100", "--start", "1000")
    try:
        src = _source(server, ARM, backend)
        assert isinstance(src, SkinSource) and src.parts == ("left_upper_arm",)
        events = _collect(src, 30)
        after = time.time()
    finally:
        server.stop(pub)
    frames = [e for e in events if isinstance(e, SkinFrame)]
    assert len(frames) == 30 and not [e for e in events if isinstance(e, StreamGap)]
    seqs = [f.seq for f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + 30)) and seqs[0] >= 1000
    for f in frames:
        assert f.part == "left_upper_arm" and f.values.dtype == np.float32 and f.values.shape == (768,)
        np.testing.assert_array_equal(f.values, expected_values(f.seq, 768).astype(np.float32))
        # envelope time (the sender's wall clock as it sent) kept beside the receive time (ours, later)
        assert before <= f.t < f.t_receive <= after, (f.t - before, f.t_receive - f.t, after - f.t_receive)
    assert all(b.t > a.t for a, b in zip(frames, frames[1:]))
    assert any("connected" in s for s in src.statuses)


def test_sequence_gap_counted_never_glued(server, backend):
    pub = _publisher(server, "--count", "40", "--rate", "100", "--skip", "15:22", "--wait-reader")
    try:
        src = _source(server, ARM, backend)
        events = _collect(src, 33)
    finally:
        server.stop(pub)
    gaps = [e for e in events if isinstance(e, StreamGap)]
    assert len(gaps) == 1
    g = gaps[0]
    assert (g.seq_before, g.seq_after, g.missing, g.reason) == (14, 22, 7, "sequence gap")
    i = events.index(g)
    assert events[i - 1].seq == 14 and events[i + 1].seq == 22
    assert src.gaps == 1 and src.frames_lost == 7
    # a status is handed over in order with the frames: a 'lost' before the 33rd frame was a
    # reconnect mid-stream, which a live connection never has (the publisher's own end comes later)
    assert not [s for s in src.statuses if s.startswith("lost")], src.statuses


class _LaggingCount:
    """The bindings' local port, with the input count YARP caches still at 0 at its first reading
    (as right after Network.connect on a loaded machine: issue 23); everything else the real port."""

    def __init__(self, port, on_stale_read):
        self._port, self._on_stale_read, self._read = port, on_stale_read, False

    def getInputCount(self):
        if not self._read:
            self._read = True
            self._on_stale_read()
            return 0
        return self._port.getInputCount()

    def __getattr__(self, name):
        return getattr(self._port, name)


def test_bindings_input_count_lagging_after_connect_is_not_a_drop(server, tmp_path, monkeypatch):
    """Issue 23: under load the bindings reader took the input count's stale 0 just after connecting
    for a drop, closed the live connection, and the strict publisher's frames were lost (22 of 33).
    Planted here: the count reads 0 once, and only then does the publisher start sending."""
    from sessions.sources import yarp_source

    go = tmp_path / "go"
    connect = yarp_source._BindingsReader.connect

    def lagging(self):  # the first connection's count lags (a later one would not end the old reader's loop)
        p, stamp, t = connect(self)
        return (p if go.exists() else _LaggingCount(p, go.touch), stamp, t)

    monkeypatch.setattr(yarp_source._BindingsReader, "connect", lagging)
    pub = _publisher(server, "--count", "40", "--rate", "100", "--skip", "15:22", "--wait-reader", "--go-file", str(go))
    try:
        src = _source(server, ARM, "bindings")
        src.idle_ticks = True
        events, frames = [], 0
        deadline = time.monotonic() + PATIENCE_S  # a hang bound only
        for ev in src:
            if not isinstance(ev, SourceIdle):
                events.append(ev)
                frames += isinstance(ev, SkinFrame)
            # the old reader said 'lost' before any frame (and some frames never came): stop there
            if frames >= 33 or any(s.startswith("lost") for s in src.statuses) or time.monotonic() > deadline:
                break
        src.close()
    finally:
        server.stop(pub)
    assert go.exists()  # the stale count was read (the publisher started only then)
    # a retry before the first connection is no loss (the publisher waits for its reader); seen once
    # in 3 runs: the first Network.exists of a publisher that had just registered said no
    assert [s for s in src.statuses if "; retrying in" not in s] == [f"connected to {ARM} (bindings)"]
    seqs = [e.seq for e in events if isinstance(e, SkinFrame)]
    assert seqs == list(range(0, 15)) + list(range(22, 40))
    gaps = [e for e in events if isinstance(e, StreamGap)]
    assert [(g.seq_before, g.seq_after, g.missing, g.reason) for g in gaps] == [(14, 22, 7, "sequence gap")]


class _LateFrames:
    """The bindings' local port, whose first read finds nothing until the sender has gone and the
    input count says so: frames that came just after the reader looked, before the connection ended."""

    def __init__(self, port, sender):
        self._port, self._sender, self._read = port, sender, False

    def read(self, block):
        if not self._read:
            self._read = True
            self._sender.wait(timeout=PATIENCE_S)
            deadline = time.monotonic() + PATIENCE_S  # a hang bound only (YARP refreshes the count)
            while self._port.getInputCount() > 0 and time.monotonic() < deadline:
                time.sleep(0.01)
            return None
        return self._port.read(block)

    def __getattr__(self, name):
        return getattr(self._port, name)


def test_bindings_frames_queued_before_a_drop_are_delivered(server, monkeypatch):
    """The frames already in the local port when the connection ends are handed over before the
    'lost' status: the reader used to close the port at once, discarding them (its drain)."""
    from sessions.sources import yarp_source

    pub = _publisher(server, "--count", "10", "--rate", "0", "--wait-reader", "--linger", "0")
    connect = yarp_source._BindingsReader.connect

    def late(self):
        p, stamp, t = connect(self)
        return (_LateFrames(p, pub), stamp, t)

    monkeypatch.setattr(yarp_source._BindingsReader, "connect", late)
    try:
        src = _source(server, ARM, "bindings")
        src.idle_ticks = True
        events = []
        deadline = time.monotonic() + PATIENCE_S  # a hang bound only
        for ev in src:
            if not isinstance(ev, SourceIdle):
                events.append(ev)
            if any(s.startswith("lost") for s in src.statuses) or time.monotonic() > deadline:
                break
        src.close()
    finally:
        server.stop(pub)
    assert pub.returncode == 0  # the publisher sent its 10 frames and closed its port
    statuses = [s for s in src.statuses if "; retrying in" not in s]  # before the first connection: no loss
    assert statuses[:2] == [f"connected to {ARM} (bindings)", f"lost {ARM}: {ARM} disconnected; reconnecting"]
    frames = [e for e in events if isinstance(e, SkinFrame)]
    assert [f.seq for f in frames] == list(range(10)) and len(events) == 10
    for f in frames:
        np.testing.assert_array_equal(f.values, expected_values(f.seq, 768).astype(np.float32))


def test_reconnects_after_publisher_restart_and_counts_the_loss(server, backend):
    pub = _publisher(server, "--count", "0", "--rate", "100", "--start", "0")
    src = _source(server, ARM, backend)
    events, restarted = [], None
    try:
        deadline = time.monotonic() + PATIENCE_S
        for ev in src:
            events.append(ev)
            frames = [e for e in events if isinstance(e, SkinFrame)]
            if restarted is None and len(frames) >= 10:
                server.stop(pub)  # the robot's skin port goes away...
                restarted = server.helper(
                    "publish", "--port", ARM, "--strict", "--count", "0", "--rate", "100", "--start", "500"
                )
            if isinstance(ev, SkinFrame) and ev.seq >= 505 or time.monotonic() > deadline:
                break
    finally:
        src.close()
        server.stop(pub)
        if restarted is not None:
            server.stop(restarted)
    gaps = [e for e in events if isinstance(e, StreamGap)]
    assert len(gaps) == 1, (src.statuses, gaps)
    g = gaps[0]
    assert g.reason == "connection lost" and g.seq_after >= 500 and 9 <= g.seq_before < 500
    assert g.missing == g.seq_after - g.seq_before - 1
    after = [e for e in events[events.index(g) + 1 :] if isinstance(e, SkinFrame)]
    assert after and after[0].seq == g.seq_after
    np.testing.assert_array_equal(after[0].values, expected_values(after[0].seq, 768).astype(np.float32))
    assert any(s.startswith("lost " + ARM) or "disconnected" in s for s in src.statuses), src.statuses


def test_python_reader_retries_a_handshake_answered_late(server):
    """A publisher that answers the tcp carrier handshake later than ``read_timeout`` (starved;
    here stopped with SIGSTOP until the reader has retried) is retried: the TimeoutError used to
    escape the reader thread, which died without a word, and the source never got a frame."""
    import signal

    late = f"{ARM} did not answer the tcp carrier handshake within 0.2 s; retrying in"
    pub = _publisher(server, "--count", "0", "--rate", "100")
    os.killpg(pub.pid, signal.SIGSTOP)
    try:
        src = _source(server, ARM, "python", read_timeout=0.2, connect_timeout=PATIENCE_S)  # a hang bound only
        src.idle_ticks = True
        frames, resumed = [], False
        deadline = time.monotonic() + PATIENCE_S  # a hang bound only
        for ev in src:
            if not resumed and any(late in s for s in src.statuses):
                os.killpg(pub.pid, signal.SIGCONT)
                resumed = True
            if isinstance(ev, SkinFrame):
                frames.append(ev)
            if len(frames) >= 10 or not src._readers[0].is_alive() or time.monotonic() > deadline:
                break
        src.close()
    finally:
        os.killpg(pub.pid, signal.SIGCONT)
        server.stop(pub)
    # (another retry before it, e.g. a publisher registered but not yet listening, is no loss either)
    assert resumed, src.statuses
    assert f"connected to {ARM} (python)" in src.statuses
    assert min(i for i, s in enumerate(src.statuses) if late in s) < src.statuses.index(f"connected to {ARM} (python)")
    seqs = [f.seq for f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + 10)), seqs


def test_two_ports_interleaved(server, backend):
    a = _publisher(server, "--count", "0", "--rate", "100", port=ARM)
    b = _publisher(server, "--count", "0", "--rate", "100", "--start", "7", port=TORSO)
    try:
        src = _source(server, f"{ARM},{TORSO}", backend)
        events, count = [], {}
        deadline = time.monotonic() + PATIENCE_S
        for ev in src:
            events.append(ev)
            count[ev.part] = count.get(ev.part, 0) + 1
            if min(count.get("left_upper_arm", 0), count.get("torso", 0)) >= 10 or time.monotonic() > deadline:
                break
        src.close()
    finally:
        server.stop(a)
        server.stop(b)
    parts = {e.part for e in events if isinstance(e, SkinFrame)}
    assert src.parts == ("left_upper_arm", "torso") and parts == {"left_upper_arm", "torso"}
    for e in events:
        np.testing.assert_array_equal(e.values, expected_values(e.seq, 768).astype(np.float32))


def test_wrong_vector_length_is_a_clear_error(server, backend):
    pub = _publisher(server, "--count", "0", "--rate", "100", "--size", "100")
    try:
        src = _source(server, ARM, backend)
        with pytest.raises(BadInputError, match="sends 100 values a frame; skin part left_upper_arm has 768"):
            _collect(src, 1)
    finally:
        server.stop(pub)


def test_missing_port_at_start_gives_up_with_clear_error(server, backend):
    src = _source(server, "/icubSim/skin/left_hand_comp", backend, connect_timeout=0.5)
    with pytest.raises(PortNotFound, match="/icubSim/skin/left_hand_comp is not registered"):
        _collect(src, 1)
    assert any("retrying" in s for s in src.statuses)


def test_yarp_conf_from_environment_python_backend(server, monkeypatch):
    from sessions.sources.yarp_source import YarpSource

    monkeypatch.setenv("YARP_CONFIG_HOME", str(server.home))
    pub = _publisher(server, "--count", "0", "--rate", "100")
    try:
        src = YarpSource([ARM], backend="python", on_status=lambda s: None)
        assert src.name_server.port == server.port and src.name_server.origin.endswith("yarp.conf")
        assert len([e for e in _collect(src, 3) if isinstance(e, SkinFrame)]) == 3
    finally:
        server.stop(pub)


def test_simulate_skin_publishes_yarp_vector_ports(server):
    """``touch-emotion simulate-skin --yarp`` (official bindings) read back by the pure-Python source."""
    import subprocess
    import sys
    from pathlib import Path

    from sessions.sources.yarp_source import YarpSource

    ports = "/icubSim/skin/left_forearm_comp,/icubSim/skin/torso_comp"
    import os

    env = {k: v for k, v in os.environ.items() if k != "YARP_CONFIG_HOME"}  # the server only from --yarp-server
    env["YARP_IP"] = "127.0.0.1"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sessions",
            "simulate-skin",
            "--yarp",
            ports,
            "--touch",
            "soft",
            "--yarp-server",
            server.address,
            "--duration",
            str(HANG_S),  # only bounds a leaked process: stopped below
        ],
        cwd=Path(__file__).resolve().parents[1],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        server.wait_registered("/icubSim/skin/torso_comp")
        src = YarpSource(ports, yarp_server=server.address, backend="python", on_status=lambda s: None)
        events, count = [], {}
        deadline = time.monotonic() + PATIENCE_S
        for ev in src:
            events.append(ev)
            if isinstance(ev, SkinFrame):
                count[ev.part] = count.get(ev.part, 0) + 1
            if min(count.get("left_forearm", 0), count.get("torso", 0)) >= 100 or time.monotonic() > deadline:
                break
        src.close()
    finally:
        server.stop(proc)
    frames = [e for e in events if isinstance(e, SkinFrame)]
    assert {f.part for f in frames} == {"left_forearm", "torso"}
    fore = [f for f in frames if f.part == "left_forearm"]
    assert all(f.values.shape == (384,) for f in fore) and len(fore) >= 100
    # the simulated participant's own frame numbers arrive as the envelope, at 50 Hz of envelope time
    assert all(b.seq > a.seq for a, b in zip(fore, fore[1:]))
    assert abs(np.median(np.diff([f.t for f in fore])) - 0.02) < 0.005
    assert max(f.values.max() for f in frames) > 5  # the soft touches show up


def test_bindings_open_ports_when_the_name_servers_next_ports_are_taken(server):
    """Issue 23 flake: yarpserver hands out port numbers one by one above its own; on a busy
    machine another program may hold them ("address conflict", "cannot open local port"). The
    bindings' ports open at a free port instead: held here on purpose, the next 40 numbers."""
    import socket

    if _yarp_missing_reason():
        pytest.skip(_yarp_missing_reason())
    blockers = []
    for port in range(server.port + 1, server.port + 41):
        s = socket.socket()
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
            blockers.append(s)
        except OSError:
            s.close()
    try:
        pub = _publisher(server, "--count", "0", "--rate", "100")
        try:
            events = _collect(_source(server, ARM, "bindings"), 5)
        finally:
            server.stop(pub)
    finally:
        for s in blockers:
            s.close()
    assert len(blockers) >= 30 and sum(isinstance(e, SkinFrame) for e in events) >= 5
