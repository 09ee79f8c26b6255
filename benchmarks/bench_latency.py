"""Decision latency and end-to-end session rate of the session runner, on the whole upper-body skin.

One process, three passes over the same simulated session (same seeds, so the same frames and
decisions), measured side by side:

- ``recorded``: the product path, ``touch-emotion run``'s pipeline with the real
  ``recorder.SessionRecorder`` writing .rrd + .mcap + journal to a temporary folder;
- ``unrecorded``: the same pipeline with a recorder that drops every event (baseline: the cost of
  sensation + model + belief + controller alone);
- ``source_only``: the simulated participant's frames taken and dropped (baseline: frame generation).

Decision latency = wall time from taking the frame whose arrival ends a contact (the contact that
crosses the threshold) to the ``FaceChange`` event having been recorded (``RunStats.face_latency_s``;
the issue's target is p99 < 5 ms). ``face_ready`` is the same up to the ``FaceChange`` being
computed, before the recorder sees it (the action path alone: what a face sink sending the command
at once would add to); ``decision`` is up to the ``Decision`` being recorded. ``frame_ms`` (baseline) is the mean pipeline time of an ordinary
frame in the same pass. Rates are frames/s (one frame = one part's vector) and multiples of real
time (skin seconds / wall seconds; 7 parts x 50 Hz = 350 frames per skin second).
``recorder_event_ms`` (recorded pass) is the time of ``record(event)`` per event type
(p50/p99/max): what the recorder adds to the path from the deciding frame to the face.

Usage: ``.venv/bin/python benchmarks/bench_latency.py [--trials-per-touch 20] [--seed 1]``
(default: the full 160-trial protocol; about a minute on one core).
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


class _Timed:
    """The real recorder, with the time of each non-frame ``record`` call kept per event type."""

    def __init__(self, recorder):
        self.recorder = recorder
        self.times: dict[str, list[float]] = {}

    def record(self, event):
        if type(event).__name__ == "SkinFrame":
            return self.recorder.record(event)
        t0 = time.perf_counter()
        self.recorder.record(event)
        self.times.setdefault(type(event).__name__, []).append(time.perf_counter() - t0)

    def close(self, status, **kwargs):
        self.recorder.close(status, **kwargs)


class _Drop:
    def record(self, event):
        pass

    def close(self, status, **_):
        pass


def _pct(values, q):
    return round(float(np.percentile(np.asarray(values) * 1e3, q)), 3) if len(values) else None


def _pass(protocol, seed, recorder_factory):
    from face_renderer.controller import EmotionController
    from perception.decision import TrialBelief
    from perception.model import default_model
    from perception.sensation import Sensation
    from perception.events import SessionStart
    from sessions.session.runner import SessionRunner
    from sessions.sources.simulated import SimulatedParticipant

    from sessions.session.warmup import warm_pipeline

    source = SimulatedParticipant(seed=seed)
    recorder = recorder_factory()
    controller = EmotionController()
    model = default_model()
    warm_pipeline(model, controller)  # as sessions.session.assembly.execute does before a session starts
    runner = SessionRunner(
        source,
        protocol.trials(),
        protocol,
        recorder,
        model=model,
        controller=controller,
        belief=TrialBelief,
        sensation=Sensation(source.parts),
        session_start=SessionStart("bench", time.time(), {"participant": "bench"}),
    )
    st = runner.run()
    return st, source


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials-per-touch", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    from perception.constants import UPPER_BODY_PARTS, SKIN_PART_SIZES, SKIN_RATE_HZ
    from sessions.session.protocol import Protocol
    from sessions.session.assembly import load_model
    from sessions.sources.simulated import SimulatedParticipant

    protocol = Protocol(trials_per_touch=args.trials_per_touch, seed=args.seed)
    _, model_info = load_model(None)
    out = {
        "benchmark": "session latency and rate",
        "parts": len(UPPER_BODY_PARTS),
        "values_per_tick": sum(SKIN_PART_SIZES.values()),
        "trials": protocol.n_trials,
        "platform": platform.platform(),
        "python": platform.python_version(),
    }

    with tempfile.TemporaryDirectory() as tmp:
        from recorder import SessionRecorder

        folder = Path(tmp) / "bench-session"
        meta = {"participant": "bench", "protocol": protocol.to_dict(), "model": model_info}
        timed = []
        rec_stats, _ = _pass(
            protocol,
            args.seed,
            lambda: timed.append(_Timed(SessionRecorder(folder, meta, model=Path(model_info["path"])))) or timed[0],
        )
        sizes = {p.name: p.stat().st_size for p in folder.iterdir() if p.is_file()}
    drop_stats, _ = _pass(protocol, args.seed, _Drop)

    # source alone: the same number of frames, generated and dropped
    src = SimulatedParticipant(seed=args.seed)
    src.instruct("hard", 1)
    t0, n = time.perf_counter(), 0
    for _ in src:
        n += 1
        if n >= drop_stats.frames:
            break
    src_wall = time.perf_counter() - t0

    def rates(st):
        return {
            "frames": st.frames,
            "wall_s": round(st.wall_s, 3),
            "frames_per_s": round(st.frames / st.wall_s, 1),
            "x_real_time": round(st.source_s / st.wall_s, 2),
            "skin_s": round(st.source_s, 1),
        }

    def latency(st):
        ordinary = st.wall_s / max(st.frames, 1)
        return {
            "face_p50_ms": _pct(st.face_latency_s, 50),
            "face_p99_ms": _pct(st.face_latency_s, 99),
            "face_max_ms": _pct(st.face_latency_s, 100),
            "face_events": len(st.face_latency_s),
            "face_ready_p50_ms": _pct(st.face_ready_latency_s, 50),
            "face_ready_p99_ms": _pct(st.face_ready_latency_s, 99),
            "decision_p50_ms": _pct(st.decision_latency_s, 50),
            "decision_p99_ms": _pct(st.decision_latency_s, 99),
            "decisions": len(st.decision_latency_s),
            "frame_ms": round(ordinary * 1e3, 4),
        }

    out["recorded"] = {
        **rates(rec_stats),
        **latency(rec_stats),
        "file_bytes": sizes,
        "recorder_event_ms": {
            k: {"n": len(v), "p50": _pct(v, 50), "p99": _pct(v, 99), "max": _pct(v, 100)}
            for k, v in sorted(timed[0].times.items())
        },
    }
    out["unrecorded"] = {**rates(drop_stats), **latency(drop_stats)}
    out["source_only"] = {"frames": n, "wall_s": round(src_wall, 3), "frames_per_s": round(n / src_wall, 1)}
    out["real_time_frames_per_s"] = len(UPPER_BODY_PARTS) * SKIN_RATE_HZ
    out["target_face_p99_ms"] = 5.0
    out["ratios"] = {
        "face_p99_over_target": round(out["recorded"]["face_p99_ms"] / 5.0, 3) if rec_stats.face_latency_s else None,
        "recorded_over_unrecorded_rate": round(out["recorded"]["frames_per_s"] / out["unrecorded"]["frames_per_s"], 3),
        "unrecorded_over_source_rate": round(out["unrecorded"]["frames_per_s"] / out["source_only"]["frames_per_s"], 3),
        "face_p50_over_frame": round(out["recorded"]["face_p50_ms"] / out["recorded"]["frame_ms"], 2)
        if rec_stats.face_latency_s
        else None,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
