"""The iCub face over YARP: a real RpcServer (official bindings) on /icub/face/emotions/in."""

import threading
import time

import pytest

from sessions.session.face_sink import DEFAULT_FACE_PORT, FaceSink, FaceSinkError
from fixtures.yarp_server import YarpServer, yarp_bin
from tests.fixtures.cli import PATIENCE_S


@pytest.fixture(scope="module")
def server():
    from sessions.yarp.bindings import bindings_available

    ok, why = bindings_available()
    reason = None if ok and yarp_bin("yarpserver") else f"real YARP not available ({why})"
    if reason:
        print(f"SKIP real-YARP face tests: {reason}")
        pytest.skip(reason)
    with YarpServer() as s:
        yield s


def _rpc_server(server, log):
    proc = server.helper("rpc-server", "--port", DEFAULT_FACE_PORT, "--log", str(log))
    server.wait_registered(DEFAULT_FACE_PORT)
    return proc


def test_face_commands_reach_the_real_rpc_server_exactly(server, tmp_path):
    from face_renderer.controller import face_commands

    log = tmp_path / "face.log"
    proc = _rpc_server(server, log)
    # what the emotion controller sends: a stock face and a custom (raw) one
    commands = ["set all hap", *face_commands("shy"), "set raw M0B", "set raw S70"]
    try:
        with FaceSink(yarp_server=server.address, on_status=lambda s: None) as sink:
            replies = sink.send(commands)
        assert replies == ["[ok]"] * len(commands)
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline and len(log.read_text().splitlines()) < len(commands):
            time.sleep(0.05)
        assert log.read_text().splitlines() == commands
    finally:
        server.stop(proc)


def test_missing_face_port_is_a_clear_error_after_retries(server):
    statuses = []
    sink = FaceSink(
        port="/icubSim/face/emotions/in",
        yarp_server=server.address,
        attempts=3,
        retry_delay=0.05,
        on_status=statuses.append,
    )
    with pytest.raises(
        FaceSinkError, match=r"after 3 tries: .*/icubSim/face/emotions/in is not registered.*emotionInterface"
    ):
        sink.send(["set all hap"])
    assert len(statuses) == 2 and "retry 1/2" in statuses[0]


def test_face_port_appearing_during_retries_is_used(server, tmp_path):
    log = tmp_path / "late.log"
    procs = []
    starter = threading.Timer(
        0.3, lambda: procs.append(server.helper("rpc-server", "--port", DEFAULT_FACE_PORT, "--log", str(log)))
    )
    starter.start()
    try:
        sink = FaceSink(yarp_server=server.address, attempts=8, retry_delay=0.2, on_status=lambda s: None)
        assert sink.send(["set all sur"]) == ["[ok]"]
        # the face module restarts: the sink reconnects to its new address on the next command
        server.stop(procs[0])
        procs.append(_rpc_server(server, log))
        assert sink.send(["set all ang"]) == ["[ok]"]
        sink.close()
        assert log.read_text().splitlines() == ["set all sur", "set all ang"]
    finally:
        starter.cancel()
        for p in procs:
            server.stop(p)
