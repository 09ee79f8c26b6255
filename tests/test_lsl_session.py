"""End to end across two processes: ``simulate-skin --lsl`` (a real pylsl outlet) feeds a live
session (sensation -> model -> belief -> face -> recorder) through the ``lsl`` source."""

import json
import os
import signal
import uuid
from pathlib import Path

import pytest

pytest.importorskip("pylsl")
from tests.test_lsl import lsl_config  # noqa: E402
from fixtures.cli import HANG_S, PATIENCE_S, cli  # noqa: E402
from fixtures.lsl_skin import lsl_skin_publisher  # noqa: E402
from fixtures.live_clock import assert_session_on_the_wall_clock, run_short_live_session  # noqa: E402

os.environ.setdefault("LSLAPICFG", lsl_config())


def test_live_lsl_session_end_to_end(tmp_path):
    from recorder import SessionReader
    from sessions.sources.live import live_source_config

    name = f"e2e-{uuid.uuid4().hex[:8]}"
    pub = lsl_skin_publisher(name, duration=60)
    try:
        cfg = live_source_config(f"lsl:{name}")
        outcome, session_dir, wall_start, wall_end = run_short_live_session(cfg, tmp_path, "lsl01")
    finally:
        os.killpg(pub.pid, signal.SIGTERM)
        pub.wait(PATIENCE_S)
    assert outcome.status == "completed" and len(outcome.trials) == 2
    # LSL's clock counts from the machine's start: the MCAP on the wall clock all the same, and
    # session_time from 0 (not the machine's uptime)
    assert_session_on_the_wall_clock(session_dir, wall_start, wall_end)
    meta = json.loads((session_dir / "session.json").read_text())
    assert meta["source"]["kind"] == "lsl" and "live LSL stream" in meta["source"]["description"]
    assert "clock offset" in meta["source"]["description"]
    # the frames of the live stream are in the recording, at 50 Hz on the LSL clock
    seq, t, values = SessionReader(session_dir).frame_arrays("left_upper_arm")
    assert len(t) >= 50 and values.shape[1] == 768 and (values.max() > 20)
    assert abs(float((t[-1] - t[0]) / (len(t) - 1)) - 0.02) < 0.005
    # the participant pressed hard, and the session decided at least one trial
    assert any(tr["decided"] is not None for tr in outcome.trials)


def test_collect_over_a_live_lsl_stream(tmp_path):
    """``touch-emotion collect --source lsl:NAME`` records labelled windows of a live stream."""
    name = f"col-{uuid.uuid4().hex[:8]}"
    pub = lsl_skin_publisher(name, duration=60)
    try:
        r = cli(
            "collect",
            "--source",
            f"lsl:{name}",
            "--touches",
            "hard",
            "--trials-per-touch",
            2,
            "--idle-s",
            0.2,
            "--max-trial-s",
            8,
            "--pause",
            0.2,
            "--out",
            tmp_path,
            "--json",
            "--quiet",
            timeout=HANG_S,
        )
    finally:
        os.killpg(pub.pid, signal.SIGTERM)
        pub.wait(PATIENCE_S)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    folder = Path(out["session_dir"])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["kind"] == "collect" and meta["source"]["kind"] == "lsl"
    # no --participant on a live stream: filed as live01 (not as the simulated sim01), with a warning
    assert meta["participant"] == "live01" and folder.name.startswith("live01-")
    assert "no --participant given" in r.stderr
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    assert [x["instructed"] for x in rows] == ["hard", "hard"] and all(x["decided"] is None for x in rows)
    assert sum(len(x["contacts"]) for x in rows) >= 1  # the publisher pressed within the windows
