"""``touch-emotion run --face-port``: each face also goes to a real YARP RPC server (official bindings)."""

import json
import time
from pathlib import Path

import pytest

from sessions.session.face_sink import DEFAULT_FACE_PORT
from fixtures.yarp_server import YarpServer, yarp_bin
from tests.fixtures.cli import PATIENCE_S, cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def server():
    from sessions.yarp.bindings import bindings_available

    ok, why = bindings_available()
    if not (ok and yarp_bin("yarpserver")):
        pytest.skip(f"real YARP not available ({why})")
    with YarpServer() as s:
        yield s


def test_every_face_of_the_session_reaches_the_robot_face_port(server, tmp_path):
    from recorder import SessionReader
    from perception.events import FaceChange

    log = tmp_path / "face.log"
    proc = server.helper("rpc-server", "--port", DEFAULT_FACE_PORT, "--log", str(log))
    server.wait_registered(DEFAULT_FACE_PORT)
    try:
        r = cli(
            "run",
            "--face-port",
            DEFAULT_FACE_PORT,
            "--yarp-server",
            server.address,
            "--trials-per-touch",
            "1",
            "--threshold",
            "0.5",
            "--seed",
            "3",
            "--parts",
            "left_upper_arm",
            "--out",
            str(tmp_path / "rec"),
            "--json",
            "--quiet",
        )
        assert r.returncode == 0, r.stderr
        folder = Path(json.loads(r.stdout)["session_dir"])
        faces = list(SessionReader(folder).events(kinds=[FaceChange]))
        expected = [c for f in faces for c in f.commands]
        assert len(faces) >= 2 and faces[0].emotion == "neutral"
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline and len(log.read_text().splitlines()) < len(expected):
            time.sleep(0.05)
        assert log.read_text().splitlines() == expected
    finally:
        server.stop(proc)


def test_a_missing_robot_face_is_noted_and_the_session_goes_on(server, tmp_path):
    r = cli(
        "run",
        "--face-port",
        "/nobody/face/in",
        "--yarp-server",
        server.address,
        "--trials-per-touch",
        "1",
        "--threshold",
        "0.5",
        "--seed",
        "3",
        "--parts",
        "left_upper_arm",
        "--out",
        str(tmp_path),
        "--json",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["trials"] == 4 and "Traceback" not in r.stderr
    from recorder import SessionReader
    from perception.events import OperatorNote

    notes = [n.text for n in SessionReader(out["session_dir"]).events(kinds=[OperatorNote])]
    assert any("face not shown on the robot" in n and "/nobody/face/in" in n for n in notes)
