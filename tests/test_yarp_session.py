"""End to end across two processes over REAL YARP: ``simulate-skin --yarp`` (official bindings,
BufferedPortVector with envelopes) feeds a live session through the pure-Python ``yarp`` source."""

import json
import time

from fixtures.live_clock import assert_session_on_the_wall_clock
from fixtures.yarp_server import YarpServer, require_official_yarp, simulated_skin_on_yarp

PORT = "/icub/skin/left_arm_comp"


def test_live_yarp_session_end_to_end(tmp_path):
    require_official_yarp("real-YARP session test")
    from recorder import SessionReader
    from sessions.session import assembly, ids, metadata as session_metadata
    from sessions.session.protocol import Protocol
    from sessions.sources.live import live_source_config, open_live_source

    with YarpServer() as server:
        with simulated_skin_on_yarp(server, PORT, "--touch", "hard", "--duration", 60):
            wall_start = time.time()
            cfg = {**live_source_config(f"yarp:{PORT}", yarp_server=server.address), "backend": "python"}
            source = open_live_source(cfg)
            protocol = Protocol(
                touches=("hard",),
                thresholds=(0.3,),
                trials_per_touch=2,
                order="blocked",
                seed=1,
                inter_trial_pause_s=0.2,
                max_trial_s=15.0,
            ).resolved()
            model, model_info = assembly.load_model(None)
            session_id, session_dir = ids.new_session_dir(tmp_path, "yarp01")
            metadata = session_metadata.new_metadata(
                pseudonym="yarp01",
                protocol=protocol,
                seed=protocol.seed,
                source_cfg=cfg,
                source=source,
                model_info=model_info,
                argv=["test"],
            )
            outcome = assembly.execute(
                session_dir=session_dir,
                session_id=session_id,
                metadata=metadata,
                protocol=protocol,
                remaining=protocol.trials(),
                n_done=0,
                model=model,
                model_info=model_info,
                source=source,
                resumed=False,
                segment=0,
            )
            wall_end = time.time()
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
