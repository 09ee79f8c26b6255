"""Benchmark: sensation throughput on the whole upper-body iCub skin (7 parts, 3,456 values at 50 Hz).

A synthetic stream (``perception.synthetic``) of ``--seconds`` s per part, every part touched now and
then (about a quarter of the frames inside a contact), frames interleaved in time order as a live
source delivers them. Measured in the same run, as frames per second and as a multiple of real time:

- ``sensation``: ``Sensation(UPPER_BODY_PARTS).update(frame)`` for every frame, then ``flush()``;
- ``pipeline``: the same plus, for each contact, the touch model's log-likelihood and a
  ``TrialBelief`` update (sensation + perception + decision: the per-frame path of a live session);
- ``baseline_copy``: a plain ``np.copy`` of each frame's values (the floor of any per-frame work);
- ``baseline_python_loop``: the same hysteresis segmentation written as a per-taxel Python loop
  (timed on the first ``--loop-seconds`` s of the stream; rates are per frame, so comparable);
- the cost of segmentation for real sensors (``SensationParams``: ``gate`` = ``min_taxels=3``,
  ``floor`` = a taxel floor and hot mask learnt from idle frames, ``floor_quantile=0.5``,
  ``hot_fraction=0.2``, and both), each as its time over the default path's (``*_cost_ratio``),
  on the same stream and on a *spiky* copy of it (isolated full-scale spikes on ``--spike-rate``
  of the pressure taxels' values, so that most frames are not quiet and the gate runs on them:
  ``spiky_*_cost_ratio`` against the default path on the spiky stream).

All four are run interleaved ``--repeat`` times and the best kept; both wall-clock and process CPU
time are reported (the machine this was written on is shared by several jobs).

    .venv/bin/python benchmarks/bench_sensation.py [--seconds 60] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from perception.constants import SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES, UPPER_BODY_PARTS
from perception.decision import TrialBelief
from perception.events import SkinFrame
from perception.layout import taxel_layout
from perception.model import default_model
from perception.frame_filters import fit_taxel_floor
from perception.sensation import Sensation
from perception.sensation_settings import SensationParams
from perception.synthetic import SyntheticSkin
from perception.synthetic_parameters import ParticipantProfile


def make_stream(seconds: float, seed: int) -> tuple[list[SkinFrame], int]:
    rng = np.random.default_rng(seed)
    participant = ParticipantProfile.sample(rng)
    n_frames = int(seconds * SKIN_RATE_HZ)
    per_part = {}
    touches = 0
    for part in UPPER_BODY_PARTS:
        skin = SyntheticSkin(part, rng, participant)
        chunks, total = [], 0
        while total < n_frames:
            chunk = (
                skin.idle(int(rng.integers(100, 200)))
                if rng.random() < 0.6 or total == 0
                else skin.touch(TOUCH_CLASSES[int(rng.integers(4))])
            )
            touches += chunk is not None and chunk.shape[0] > 0 and total > 0
            chunks.append(chunk)
            total += len(chunk)
        per_part[part] = np.concatenate(chunks)[:n_frames]
    frames = [
        SkinFrame(part, k, k / SKIN_RATE_HZ, 0.0, per_part[part][k])
        for k in range(n_frames)
        for part in UPPER_BODY_PARTS
    ]
    return frames, n_frames


def python_loop_segmentation(frames, params: SensationParams) -> int:
    """Per-taxel Python loop: normalise each pressure taxel, hysteresis on the part maximum."""
    masks = {p: np.flatnonzero(taxel_layout(p).taxel).tolist() for p in UPPER_BODY_PARTS}
    state = {p: False for p in UPPER_BODY_PARTS}
    n_contacts = 0
    for f in frames:
        values = f.values.tolist()
        a = 0.0
        for i in masks[f.part]:
            x = values[i] - params.deadband
            if x > a:
                a = x
        if not state[f.part] and a > params.onset_raw:
            state[f.part] = True
        elif state[f.part] and a <= params.offset_raw:
            state[f.part] = False
            n_contacts += 1
    return n_contacts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="stream length per part, s")
    ap.add_argument("--loop-seconds", type=float, default=5.0, help="stream length for the Python-loop baseline, s")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--spike-rate",
        type=float,
        default=0.003,
        help="fraction of the pressure-taxel values of the spiky stream set to full scale",
    )
    args = ap.parse_args()

    frames, n_frames = make_stream(args.seconds, args.seed)
    stream_s = n_frames / SKIN_RATE_HZ
    model = default_model()

    def run_sensation():
        s = Sensation(UPPER_BODY_PARTS)
        n = 0
        for f in frames:
            n += len(s.update(f))
        return n + len(s.flush())

    def run_pipeline():
        s = Sensation(UPPER_BODY_PARTS)
        belief = TrialBelief(0.9)
        n = 0
        for f in frames:
            for c in s.update(f):
                belief.observe(model.log_likelihood(c.features(model.features)[None, :])[0])
                if belief.done:
                    belief.reset()
                n += 1
        return n

    # segmentation for real sensors: floor learnt on idle frames of each part (not the stream)
    rng = np.random.default_rng(args.seed + 1)
    idle = {p: SyntheticSkin(p, rng, ParticipantProfile.sample(rng)).idle(200) for p in UPPER_BODY_PARTS}
    variants = {
        "gate": SensationParams(min_taxels=3),
        "floor": fit_taxel_floor(SensationParams(floor_quantile=0.5, hot_fraction=0.2), idle),
        "gate_floor": fit_taxel_floor(SensationParams(min_taxels=3, floor_quantile=0.5, hot_fraction=0.2), idle),
    }
    spiky = []
    for f in frames:
        v = f.values.copy()
        hit = (rng.random(v.shape) < args.spike_rate) & taxel_layout(f.part).taxel
        v[hit] = 255.0
        spiky.append(SkinFrame(f.part, f.seq, f.t, f.t_receive, v))

    def segmenter(params, stream):
        def run():
            s = Sensation(UPPER_BODY_PARTS, params)
            n = 0
            for f in stream:
                n += len(s.update(f))
            return n + len(s.flush())

        return run

    def run_copy():
        for f in frames:
            np.copy(f.values)
        return 0

    def timed(fn):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        return time.perf_counter() - w0, time.process_time() - c0, result

    loop_frames = frames[: int(args.loop_seconds * SKIN_RATE_HZ) * len(UPPER_BODY_PARTS)]
    runs = {
        "sensation": run_sensation,
        "pipeline": run_pipeline,
        "copy": run_copy,
        "loop": lambda: python_loop_segmentation(loop_frames, SensationParams()),
        **{name: segmenter(p, frames) for name, p in variants.items()},
        "spiky_default": segmenter(SensationParams(), spiky),
        **{f"spiky_{name}": segmenter(p, spiky) for name, p in variants.items()},
    }
    wall = {k: [] for k in runs}
    cpu = {k: [] for k in runs}
    n_contacts = 0
    for fn in runs.values():  # warm-up, untimed: the first call pays one-off costs (lazy imports, layout tables)
        fn()
    for _ in range(args.repeat):  # interleaved, so that a busy moment on a shared machine hits all alike
        for name, fn in runs.items():
            w, c, result = timed(fn)
            wall[name].append(w)
            cpu[name].append(c)
            if name == "sensation":
                n_contacts = result
    sens_s, pipe_s, copy_s, loop_s = (min(wall[k]) for k in ("sensation", "pipeline", "copy", "loop"))
    sens_cpu, pipe_cpu, loop_cpu = (min(cpu[k]) for k in ("sensation", "pipeline", "loop"))

    fps = lambda secs, n=len(frames): n / secs  # noqa: E731
    best = {k: min(v) for k, v in wall.items()}
    real_sensors = {}
    for name in variants:
        real_sensors[f"{name}_x_real_time"] = round(stream_s / best[name], 1)
        real_sensors[f"{name}_cost_ratio"] = round(best[name] / sens_s, 2)
        real_sensors[f"spiky_{name}_x_real_time"] = round(stream_s / best[f"spiky_{name}"], 1)
        real_sensors[f"spiky_{name}_cost_ratio"] = round(best[f"spiky_{name}"] / best["spiky_default"], 2)
    real_sensors["spiky_default_x_real_time"] = round(stream_s / best["spiky_default"], 1)
    real_sensors["spike_rate"] = args.spike_rate
    print(
        json.dumps(
            {
                "benchmark": "sensation",
                "parts": list(UPPER_BODY_PARTS),
                "values_per_frame_set": sum(SKIN_PART_SIZES[p] for p in UPPER_BODY_PARTS),
                "rate_hz": SKIN_RATE_HZ,
                "stream_s": stream_s,
                "frames": len(frames),
                "contacts": n_contacts,
                "sensation_s": round(sens_s, 4),
                "sensation_frames_per_s": round(fps(sens_s)),
                "sensation_x_real_time": round(stream_s / sens_s, 1),
                "sensation_cpu_s": round(sens_cpu, 4),
                "sensation_x_real_time_cpu": round(stream_s / sens_cpu, 1),
                "pipeline_s": round(pipe_s, 4),
                "pipeline_x_real_time": round(stream_s / pipe_s, 1),
                "pipeline_x_real_time_cpu": round(stream_s / pipe_cpu, 1),
                "baseline_copy_x_real_time": round(stream_s / copy_s, 1),
                "baseline_python_loop_frames_per_s": round(fps(loop_s, len(loop_frames))),
                "baseline_python_loop_x_real_time": round(
                    len(loop_frames) / len(UPPER_BODY_PARTS) / SKIN_RATE_HZ / loop_s, 2
                ),
                "speedup_vs_python_loop": round(fps(sens_s) / fps(loop_s, len(loop_frames)), 1),
                "speedup_vs_python_loop_cpu": round(fps(sens_cpu) / fps(loop_cpu, len(loop_frames)), 1),
                "real_sensors": real_sensors,
                "repeats": args.repeat,
                "note": "wall = best of interleaved repeats; *_cpu = process CPU time (less sensitive to other load on a shared machine)",
                "target_x_real_time": 200,
                "meets_target": bool(stream_s / sens_s >= 200),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
