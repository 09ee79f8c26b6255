"""Recorder throughput and file sizes on the whole upper-body skin (7 parts, 3,456 values at 50 Hz).

Every frame is recorded to both files (session.rrd and session.mcap) plus the journal, through the
public ``SessionRecorder.record``. Two sessions of the same length are recorded:

* ``idle``: skin noise only (the ``*_comp`` convention: 0 plus occasional 1..3), no trials;
* ``touched``: a constructed session (``fixtures.demo_session``): touches, contacts, posteriors, decisions,
  faces and a trial end (a durable checkpoint) every few seconds.

Reported as JSON: recording speed as a multiple of real time (recording every event and closing
the files, the .rrd compaction at close included; opening the recorder, which imports Rerun's
blueprint module, is reported as ``open_s``); the same per CPU second of the process
(``x_realtime_per_cpu_second``: all threads, Rerun's encoder included, so it depends less on what
else the machine runs than the wall-clock figure; the load average is reported too); MB per hour
of session for each file; the resident-memory growth while recording (``rss_growth_MB``); the
cost of the ``record`` calls of one 20 ms tick of 7 frames (p50/p99/max, ms); and, in the same
run, the physical reference: writing the same raw float32 frame bytes to a file (one write per
frame, fsync at the end) as a multiple of real time. The events are generated before timing.

Usage: python benchmarks/bench_recorder.py [--seconds 60] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures package

from perception.constants import SKIN_PART_SIZES, SKIN_RATE_HZ, UPPER_BODY_PARTS  # noqa: E402
from perception.events import SkinFrame  # noqa: E402
from recorder import SessionRecorder  # noqa: E402
from fixtures.demo_session import DemoModel, demo_session  # noqa: E402


def idle_events(seconds: float, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    n = int(seconds * SKIN_RATE_HZ)
    t0 = time.time()
    out = []
    for seq in range(n):
        t = seq / SKIN_RATE_HZ
        for part in UPPER_BODY_PARTS:
            v = np.maximum(0, np.rint(rng.normal(0, 1.0, SKIN_PART_SIZES[part]))).astype(np.float32)
            out.append(SkinFrame(part=part, seq=seq, t=t, t_receive=t0 + t, values=v))
    return out


def touched_events(seconds: float, seed: int = 0) -> list:
    out = []
    trials = 1
    while True:  # enough trials to fill the duration, then cut at the last trial end inside it
        out = list(demo_session(n_trials=trials, parts=UPPER_BODY_PARTS, seed=seed))
        if out[-1].t >= seconds:
            break
        trials = max(trials + 1, int(trials * seconds / max(out[-1].t, 1e-3)) + 1)
    return out


def session_seconds(events: list) -> float:
    ts = [e.t for e in events if isinstance(e, SkinFrame)]
    return (max(ts) - min(ts)) + 1.0 / SKIN_RATE_HZ


def record(events: list, folder: Path) -> dict:
    t0 = time.perf_counter()
    rec = SessionRecorder(
        folder, {"participant": "P-bench", "benchmark": True}, model=DemoModel(), parts=UPPER_BODY_PARTS
    )
    t_open = time.perf_counter() - t0
    rss0 = psutil.Process().memory_info().rss
    t1 = time.perf_counter()
    cpu1 = time.process_time()
    tick_ms = []
    tick_start = time.perf_counter()
    last_seq = None
    for e in events:
        if isinstance(e, SkinFrame) and e.seq != last_seq:
            now = time.perf_counter()
            if last_seq is not None:
                tick_ms.append((now - tick_start) * 1e3)
            tick_start, last_seq = now, e.seq
        rec.record(e)
    t_close = time.perf_counter()
    rss1 = psutil.Process().memory_info().rss
    rec.close("completed")
    t2 = time.perf_counter()
    cpu = time.process_time() - cpu1  # all threads of the process, Rerun's encoder/writer included
    elapsed = t2 - t1
    dur = session_seconds(events)
    rrd = sum(p.stat().st_size for p in folder.glob("*.rrd"))
    mcap = sum(p.stat().st_size for p in folder.glob("*.mcap"))
    frames = sum(isinstance(e, SkinFrame) for e in events)
    ticks = np.array(tick_ms)
    return {
        "session_s": round(dur, 2),
        "frames": frames,
        "wall_s": round(elapsed, 3),
        "x_realtime": round(dur / elapsed, 1),
        "cpu_s": round(cpu, 3),
        "x_realtime_per_cpu_second": round(dur / cpu, 1),
        "open_s": round(t_open, 3),
        "close_s": round(t2 - t_close, 3),
        "rss_growth_MB": round((rss1 - rss0) / 1e6, 1),
        "rrd_MB_per_hour": round(rrd / 1e6 * 3600 / dur, 1),
        "mcap_MB_per_hour": round(mcap / 1e6 * 3600 / dur, 1),
        "rrd_MB": round(rrd / 1e6, 2),
        "mcap_MB": round(mcap / 1e6, 2),
        "tick_ms": {
            "p50": round(float(np.percentile(ticks, 50)), 3),
            "p99": round(float(np.percentile(ticks, 99)), 3),
            "max": round(float(ticks.max()), 3),
        }
        if len(ticks)
        else None,
    }


def raw_write(events: list, path: Path) -> dict:
    frames = [e for e in events if isinstance(e, SkinFrame)]
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        for fr in frames:
            f.write(fr.values.tobytes())
        f.flush()
        os.fsync(f.fileno())
    elapsed = time.perf_counter() - t0
    dur = session_seconds(events)
    size = path.stat().st_size
    return {
        "wall_s": round(elapsed, 4),
        "x_realtime": round(dur / elapsed, 1),
        "MB_per_hour": round(size / 1e6 * 3600 / dur, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="session length to record, s (default 60)")
    ap.add_argument("--out", type=Path, default=None, help="keep the recorded folders here")
    args = ap.parse_args()
    base = Path(tempfile.mkdtemp(prefix="bench_recorder_")) if args.out is None else args.out
    base.mkdir(parents=True, exist_ok=True)
    result = {
        "parts": len(UPPER_BODY_PARTS),
        "values_per_tick": sum(SKIN_PART_SIZES.values()),
        "rate_hz": SKIN_RATE_HZ,
        "target_x_realtime": 20,
        "cpus": os.cpu_count(),
        "load_average_before": [round(x, 2) for x in os.getloadavg()],
    }
    try:
        for name, gen in (("idle", idle_events), ("touched", touched_events)):
            events = gen(args.seconds)
            folder = base / name
            shutil.rmtree(folder, ignore_errors=True)
            r = record(events, folder)
            raw = raw_write(events, base / f"{name}.raw")
            r["raw_bytes_write"] = raw
            r["recorder_vs_raw_write_speed"] = round(r["x_realtime"] / raw["x_realtime"], 4)
            if name == "touched":
                r["trials"] = sum(type(e).__name__ == "TrialEnd" for e in events)
            result[name] = r
    finally:
        if args.out is None:
            shutil.rmtree(base, ignore_errors=True)
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
