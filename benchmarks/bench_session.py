"""Real-time session: does the full pipeline keep up with the 50 Hz whole upper-body skin?

Runs ``touch-emotion run --pace realtime``'s pipeline (simulated participant on all 7 parts, 3,456
values a tick, paced at the 50 Hz wall clock; sensation, model, belief, controller and the real
``recorder.SessionRecorder`` writing .rrd + .mcap + journal to a temporary folder) for
``--seconds`` of wall time, then aborts it the way SIGINT does.

Measured: per 50 Hz tick, the lag from the tick's due time to the pipeline taking its first frame
(``RunStats.lag_s``): p50 / p99 / max, the mean over the last 10 % of the run (a backlog shows as a
lag that keeps growing), the ticks later than one frame period, and the skin seconds processed per
wall second. Baseline in the same run: the frame period itself (20 ms), as the ratio lag / period,
and the same paced source with the pipeline replaced by nothing (the pacing's own jitter).

Usage: ``.venv/bin/python benchmarks/bench_session.py [--seconds 30] [--seed 1]``
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def _summary(lag: np.ndarray, period: float) -> dict:
    tail = lag[-max(1, len(lag) // 10) :]
    return {
        "ticks": int(len(lag)),
        "lag_p50_ms": round(float(np.percentile(lag, 50)) * 1e3, 3),
        "lag_p99_ms": round(float(np.percentile(lag, 99)) * 1e3, 3),
        "lag_max_ms": round(float(lag.max()) * 1e3, 3),
        "lag_last_10pct_mean_ms": round(float(tail.mean()) * 1e3, 3),
        "ticks_later_than_one_period": int((lag > period).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    from face_renderer.controller import EmotionController
    from perception.constants import SKIN_RATE_HZ
    from perception.decision import TrialBelief
    from perception.sensation import Sensation
    from recorder import SessionRecorder
    from perception.events import SessionStart
    from sessions.session.protocol import Protocol
    from sessions.session.control import SessionControl
    from sessions.session.assembly import load_model
    from sessions.session.warmup import warm_pipeline
    from sessions.session.runner import SessionRunner
    from sessions.sources.simulated import SimulatedParticipant

    period = 1.0 / SKIN_RATE_HZ
    protocol = Protocol(seed=args.seed)
    model, info = load_model(None)

    # baseline: the paced source alone, its frames taken and dropped
    src = SimulatedParticipant(seed=args.seed, realtime=True)
    src.instruct("hard", 1)
    lags, last = [], -1
    t_end = time.time() + min(args.seconds, 10.0)
    for f in src:
        if f.seq != last:
            lags.append(time.time() - f.t_receive)
            last = f.seq
        if time.time() > t_end:
            break
    baseline = _summary(np.asarray(lags), period)

    with tempfile.TemporaryDirectory() as tmp:
        source = SimulatedParticipant(seed=args.seed, realtime=True)
        controller = EmotionController()
        warm_pipeline(model, controller)
        recorder = SessionRecorder(
            Path(tmp) / "s",
            {"participant": "bench", "protocol": protocol.to_dict()},
            model=model,
            model_file=info["path"],
            parts=source.parts,
        )
        control = SessionControl()
        threading.Timer(args.seconds, control.abort, args=("benchmark time is up",)).start()
        runner = SessionRunner(
            source,
            protocol.trials(),
            protocol,
            recorder,
            model=model,
            controller=controller,
            belief=TrialBelief,
            sensation=Sensation(source.parts),
            session_start=SessionStart("bench", time.time(), {}),
            control=control,
        )
        st = runner.run()
        lag = np.frombuffer(st.lag_s, dtype=np.float64)
        pipeline = {
            **_summary(lag, period),
            "frames": st.frames,
            "trials": st.trials_completed,
            "skin_s_per_wall_s": round(st.source_s / st.wall_s, 4),
            "files_bytes": {
                p.name: p.stat().st_size
                for p in (Path(tmp) / "s").iterdir()
                if p.is_file() and not p.name.startswith(".")
            },
        }
    out = {
        "benchmark": "real-time session, whole upper body",
        "seconds": args.seconds,
        "parts": len(source.parts),
        "frame_period_ms": period * 1e3,
        "pipeline": pipeline,
        "baseline_source_only": baseline,
        "ratios": {
            "lag_p99_over_period": round(pipeline["lag_p99_ms"] / (period * 1e3), 3),
            "lag_p99_over_baseline_p99": round(pipeline["lag_p99_ms"] / max(baseline["lag_p99_ms"], 1e-3), 2),
        },
        "platform": platform.platform(),
        "python": platform.python_version(),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
