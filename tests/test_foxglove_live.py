"""`run --foxglove PORT`: the session served live on 127.0.0.1 by the foxglove-sdk WebSocket server,
read by a real WebSocket client speaking the Foxglove WebSocket protocol."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time

import pytest

websockets = pytest.importorskip("websockets")

from recorder.skin_frames import SKIN_FRAMES_SCHEMA_NAME, decode_frames  # noqa: E402
from recorder.topics import TOPIC_DECISION, TOPIC_HEATMAP, TOPIC_PLOT_DECISION  # noqa: E402
from tests.fixtures.cli import HANG_S, PATIENCE_S, cli, start  # noqa: E402

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _client(port: int, want: set[str], timeout_s: float) -> tuple[dict, dict[str, list], str]:
    """Connect (retrying until the server is up), subscribe to ``want``, collect messages until
    every wanted topic has delivered at least one; returns (advertised channels, payloads, subprotocol)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None)
            break
        except (OSError, websockets.exceptions.WebSocketException):  # not listening yet, or mid-start
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    channels: dict[int, dict] = {}
    subs: dict[int, str] = {}
    got: dict[str, list] = {t: [] for t in want}
    async with ws:
        while time.monotonic() < deadline and not all(got.values()):
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:  # the session ended (the test then says what is missing)
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    new = []
                    for ch in m["channels"]:
                        channels[ch["id"]] = ch
                        if ch["topic"] in want:
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif msg[0] == 0x01:  # message data: opcode, subscription id u32, log time u64, payload
                sid, log_time = struct.unpack_from("<IQ", msg, 1)
                got[subs[sid]].append((log_time, bytes(msg[13:])))
        proto = ws.subprotocol
    return {c["topic"]: c for c in channels.values()}, got, proto


def test_the_live_server_delivers_skin_and_decision_messages_to_a_websocket_client(tmp_path):
    port = _free_port()
    proc = start(
        "run",
        "--out",
        tmp_path,
        "--quiet",
        "--seed",
        4,
        "--pace",
        "realtime",
        "--trials-per-touch",
        2,
        "--touches",
        "hard,caress",
        "--threshold",
        0.3,
        "--parts",
        "left_forearm",
        "--foxglove",
        port,
    )
    try:
        want = {"/skin/left_forearm/raw", TOPIC_HEATMAP, TOPIC_DECISION, TOPIC_PLOT_DECISION}
        channels, got, proto = asyncio.run(_client(port, want, timeout_s=PATIENCE_S))
    finally:
        out, err = proc.communicate(timeout=HANG_S)
    assert proc.returncode == 0, err[-2000:]
    assert f"ws://127.0.0.1:{port}" in err
    assert proto in SUBPROTOCOLS
    # the same topics and schemas as the MCAP
    assert channels["/skin/left_forearm/raw"]["schemaName"] == SKIN_FRAMES_SCHEMA_NAME
    assert channels[TOPIC_HEATMAP]["schemaName"] == "foxglove.RawImage"
    assert channels[TOPIC_DECISION]["encoding"] == "json"
    for topic, messages in got.items():
        assert messages, f"no message on {topic}"
    part, seq, t, t_rec, values, flag = decode_frames(got["/skin/left_forearm/raw"][0][1])
    assert part == "left_forearm" and values.shape[1] == 384 and len(seq) >= 1
    log_time, data = got[TOPIC_DECISION][0]
    decision = json.loads(data)
    assert decision["trial"] >= 1 and decision["instructed"] in ("hard", "caress")
    # what was served is what was recorded: the same bytes at the same log time as that trial's MCAP decision
    from mcap.reader import make_reader

    session = next(tmp_path.iterdir())
    with open(session / "session.mcap", "rb") as f:
        recorded = {json.loads(m.data)["trial"]: m for _, _, m in make_reader(f).iter_messages(topics=[TOPIC_DECISION])}
    assert recorded[decision["trial"]].data == data and recorded[decision["trial"]].log_time == log_time
    # and the server is gone with the session
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()


def test_a_port_in_use_is_a_one_line_error_before_the_session_starts(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = cli(
            "run",
            "--out",
            tmp_path,
            "--quiet",
            "--trials-per-touch",
            1,
            "--touches",
            "hard",
            "--threshold",
            0.3,
            "--foxglove",
            port,
        )
    assert r.returncode != 0
    assert "cannot serve Foxglove on 127.0.0.1" in r.stderr and "Traceback" not in r.stderr


def test_which_websocket_subprotocols_the_live_server_accepts():
    """foxglove-sdk 0.30.3 speaks ``foxglove.sdk.v1`` (and ``foxglove.sdk.v1.1``) and cannot be told
    to accept more: a client offering only the older ``foxglove.websocket.v1`` (older Foxglove Studio
    and Lichtblick releases) is refused with HTTP 400 and this body (docs/recording.md says which
    clients connect)."""
    from recorder.foxglove_live import FoxgloveLive

    live = FoxgloveLive(0, name="subprotocols")

    async def attempt(protocols):
        try:
            async with websockets.connect(
                f"ws://127.0.0.1:{live.port}", subprotocols=protocols, open_timeout=PATIENCE_S
            ) as ws:
                first = json.loads(await asyncio.wait_for(ws.recv(), PATIENCE_S))
                return ws.subprotocol, first["op"]
        except websockets.exceptions.InvalidStatus as exc:
            return exc.response.status_code, bytes(exc.response.body or b"").decode()

    try:
        assert asyncio.run(attempt(["foxglove.websocket.v1"])) == (
            400,
            "Missing expected sec-websocket-protocol header",
        )
        assert asyncio.run(attempt(None))[0] == 400
        assert asyncio.run(attempt(["foxglove.sdk.v1"])) == ("foxglove.sdk.v1", "serverInfo")
        # a client offering both (newer Foxglove releases) is served the new one
        assert asyncio.run(attempt(["foxglove.websocket.v1", "foxglove.sdk.v1"])) == ("foxglove.sdk.v1", "serverInfo")
    finally:
        live.close()
