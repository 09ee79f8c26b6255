"""End to end across two processes over REAL YARP: ``simulate-skin --yarp`` (official bindings,
BufferedPortVector with envelopes) feeds a live session through the pure-Python ``yarp`` source."""

import json

from fixtures.live_clock import assert_session_on_the_wall_clock, run_short_live_session
from fixtures.yarp_server import YarpServer, require_official_yarp, simulated_skin_on_yarp

PORT = "/icub/skin/left_arm_comp"


def test_live_yarp_session_end_to_end(tmp_path):
    require_official_yarp("real-YARP session test")
    from recorder import SessionReader
    from sessions.sources.live import live_source_config

    with YarpServer() as server:
        with simulated_skin_on_yarp(server, PORT, "--touch", "hard", "--duration", 60):
            cfg = {**live_source_config(f"yarp:{PORT}", yarp_server=server.address), "backend": "python"}
            outcome, session_dir, wall_start, wall_end = run_short_live_session(cfg, tmp_path, "yarp01")
    assert outcome.status == "completed" and len(outcome.trials) == 2
    # epoch stamps: the MCAP on the wall clock as it ran, session_time from 0 (not 1.8e9 s)
    assert_session_on_the_wall_clock(session_dir, wall_start, wall_end)
    meta = json.loads((session_dir / "session.json").read_text())
    assert meta["source"]["kind"] == "yarp" and meta["source"]["ports"] == [PORT]
    assert "pure-Python tcp carrier" in meta["source"]["description"]
    seq, t, values = SessionReader(session_dir).frame_arrays("left_upper_arm")
    assert len(t) >= 50 and values.shape[1] == 768 and values.max() > 20
    # the sender's envelope: its frame numbers and 50 Hz times
    assert (seq[1:] > seq[:-1]).all() and abs(float((t[-1] - t[0]) / (seq[-1] - seq[0])) - 0.02) < 0.002
    assert any(tr["decided"] is not None for tr in outcome.trials)
