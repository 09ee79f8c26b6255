"""Rendering cost of one iCub LED face (a face image is logged at every decision).

Measured side by side in one run, for a 256 px face:
- ``draw_cold``: ``render_face`` with every cache cleared first (the first render of the first
  face: background, LED outlines and lids built too);
- ``render_png_cold``: the same, to PNG bytes (``render_png``: what a first ``FaceChange`` costs);
- ``draw_warm_ms``: drawing a new code when only the per-size background is cached;
- ``cached_ms``: ``render_face`` of a code already rendered (the per-code cache lookup);
- ``png_encode_ms``: PNG-encoding the finished image (baseline: work every logged face costs anyway);
- ``controller_change_ms``: ``EmotionController.on_decision`` producing a ``FaceChange`` (cached).

Prints one JSON object; ``target_ms`` is the issue's 2 ms budget for a 256 px face.
Usage: ``.venv/bin/python benchmarks/bench_face.py [--size 256] [--repeat 200]``
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import cv2
import numpy as np


def _time(fn, repeat: int) -> dict:
    samples = []
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(i)
        samples.append((time.perf_counter() - t0) * 1e3)
    samples.sort()
    return {
        "median_ms": round(statistics.median(samples), 4),
        "p99_ms": round(samples[min(len(samples) - 1, int(0.99 * len(samples)))], 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args()

    from face_renderer import render
    from face_renderer.controller import EmotionController
    from face_renderer.expressions import EXPRESSIONS, FaceCode
    from perception.constants import TOUCH_CLASSES
    from perception.events import Decision

    size, n = args.size, args.repeat
    codes = [e.code for e in EXPRESSIONS.values()]
    # many distinct codes so that "warm" draws never hit the per-code cache
    fresh = [FaceCode(i % 16, (i // 16) % 16, (i * 7) % 64, 0x38 + i % 56) for i in range(n)]
    render.render_face(codes[0], size)  # import-time / first-call costs of OpenCV out of the way

    def cold(i):
        render.clear_caches()
        render.render_face(codes[i % len(codes)], size)

    def cold_png(i):
        render.clear_caches()
        render.render_png(codes[i % len(codes)], size)

    def warm(i):
        render._draw(fresh[i], size)

    image = render.render_face(codes[1], size)

    def cached(i):
        render.render_face(codes[i % len(codes)], size)

    def png(i):
        render.encode_png(image)

    ctrl = EmotionController(size=size)
    ctrl.start(0.0)
    for c in TOUCH_CLASSES:  # fill the caches the controller uses
        ctrl.on_decision(Decision(0, 0.0, c, 1.0, 1, 0.9, False, np.ones(4) / 4))
    decisions = [Decision(i, float(i), TOUCH_CLASSES[i % 4], 1.0, 1, 0.9, False, np.ones(4) / 4) for i in range(n)]

    def change(i):
        ctrl.on_decision(decisions[i])

    res = {
        "benchmark": "face_render",
        "size_px": size,
        "repeat": n,
        "target_ms": 2.0,
        "draw_cold": _time(cold, n),
        "render_png_cold": _time(cold_png, n),
        "draw_warm": _time(warm, n),
        "cached_lookup": _time(cached, n),
        "png_encode_baseline": _time(png, n),
        "controller_change": _time(change, n),
    }
    base = res["png_encode_baseline"]["median_ms"]
    res["draw_cold_vs_png_encode_ratio"] = round(res["draw_cold"]["median_ms"] / base, 3)
    res["draw_cold_vs_cached_ratio"] = round(res["draw_cold"]["median_ms"] / res["cached_lookup"]["median_ms"], 1)
    res["meets_target"] = res["draw_cold"]["p99_ms"] < res["target_ms"]
    res["opencv"] = cv2.__version__
    res["python"] = platform.python_version()
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
