"""yarpdatadumper logs: parsing speed, and memory / throughput of streaming an hour-long dump.

1. Parsing (``--lines``, default 10,000 lines of a 768-value port, the shared sample's format): the
   chunked numpy path vs the exact per-line path, same file, same run.
2. Streaming (``--minutes``, default 60 at 50 Hz; 0 skips it): writes
   - ``upper_arm``: one 768-value folder (left upper arm), with a 1 s touch every 10 s and their
     labelled segments (a dump shorter than 45 s: five touches spread over it);
   - ``upper_body``: seven folders, one per part (3,456 values a frame across parts),
   then runs each workload in its own process and reads that process's peak resident memory
   (``wait4`` rusage, from a bare launcher: benchmarks/_measure.py): ``RecordedSource(DumperReplay)`` replay of every frame (``run --source recorded:DIR`` /
   ``collect``), ``import --check DIR``, ``train --from DIR --segments CSV`` (768 only), and as the
   baseline in the same run the whole-log read (``read_dumper``: the whole log as arrays, what every
   one of those commands did before streaming) and the logs' size on disk. Ratios: streamed peak
   over whole-read peak, and over the data.log bytes.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_dumper.py [--lines 10000] [--minutes 60] [--no-whole-body-baseline]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from _measure import run_measured  # noqa: E402  (benchmarks/_measure.py)

RATE = 50.0
STAMP0 = 1797187853.3571
#: pressure taxels touched in each part (port indices; thermal pads at offsets 6 and 10 of each
#: 12-value triangle left out)
TOUCHED = [i for i in range(24, 60) if i % 12 not in (6, 10)]


def parse_speed(lines: int) -> dict:
    import sessions.sources.formats.dumper as dumper

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "dump"
        folder.mkdir()
        vals = np.where(rng.random((lines, 768)) < 0.05, rng.integers(1, 200, (lines, 768)), 0)
        with open(folder / "data.log", "w") as fh:
            for i, row in enumerate(vals):
                fh.write(f"{i} {STAMP0 + 0.02 * i:.6f} " + " ".join(f"{v}.0" for v in row) + "\n")
        (folder / "info.log").write_text(
            "Type: Bottle;\nStamp: rx;\n[1797187853.3] /icub/skin/left_arm_comp [connected]\n"
        )

        t0 = time.perf_counter()
        fast = dumper.read_dumper(folder)
        t_fast = time.perf_counter() - t0

        original = dumper._Parser.chunk
        dumper._Parser.chunk = lambda self, lines, first: [self.line(r, first + i) for i, r in enumerate(lines)]
        try:
            t0 = time.perf_counter()
            exact = dumper.read_dumper(folder)
            t_exact = time.perf_counter() - t0
        finally:
            dumper._Parser.chunk = original
    assert np.array_equal(fast.values, exact.values) and np.array_equal(fast.stamp, exact.stamp)
    return {
        "lines": lines,
        "values_per_line": 768,
        "chunked_numpy": {"seconds": round(t_fast, 3), "lines_per_s": round(lines / t_fast)},
        "exact_per_line_baseline": {"seconds": round(t_exact, 3), "lines_per_s": round(lines / t_exact)},
        "speedup": round(t_exact / t_fast, 2),
        "x_realtime_at_50hz": round(lines / t_fast / RATE, 1),
    }


def schedule(frames: int) -> tuple[int, int, int]:
    """(first touch, period, touch length) in frames: a 1 s touch every 10 s from 2 s; a dump
    shorter than 45 s gets five touches spread over it (so training still sees all four classes)."""
    if frames >= 45 * RATE:
        return int(2 * RATE), int(10 * RATE), int(1 * RATE)
    every = max(4, frames // 5)
    return every // 2, every, max(2, every // 3)


def write_folder(folder: Path, part: str, port: str, frames: int, touch_part: bool) -> int:
    """A dumper folder as yarpdatadumper writes it (``<seq> <stamp> v0 ... vN-1``); idle lines are
    all 0.0 (a ``*_comp`` port at rest), touched lines 120.0 on ``TOUCHED``. Returns its bytes."""
    from perception.constants import SKIN_PART_SIZES

    n = SKIN_PART_SIZES[part]
    folder.mkdir(parents=True)
    idle = " ".join(["0.0"] * n)
    touched = np.zeros(n)
    touched[[i for i in TOUCHED if i < n]] = 120.0
    touched_text = " ".join(f"{v:.1f}" for v in touched)
    first, every, length = schedule(frames)
    with open(folder / "data.log", "w", buffering=1 << 22) as fh:
        block = []
        for i in range(frames):
            on = touch_part and i >= first and (i - first) % every < length
            block.append(f"{i} {STAMP0 + i / RATE:.6f} {touched_text if on else idle}\n")
            if len(block) == 4096:
                fh.write("".join(block))
                block = []
        fh.write("".join(block))
    (folder / "info.log").write_text(f"Type: Bottle;\nStamp: rx;\n[{STAMP0 - 0.1:.6f}] {port} [connected]\n")
    return (folder / "data.log").stat().st_size


def write_segments(path: Path, frames: int) -> int:
    first, every, length = schedule(frames)
    starts = range(first, frames - length, every)
    labels = ("hard", "soft", "caress", "pinch")
    with open(path, "w") as fh:
        fh.write("start,end,label,trial\n")
        for k, s in enumerate(starts):
            margin = min(5, (every - length) // 3)
            fh.write(f"{(s - margin) / RATE!r},{(s + length + margin) / RATE!r},{labels[k % 4]},{k}\n")
    return len(starts)


def measured(argv: list[str]) -> dict:
    """Run ``argv`` in its own process: wall time, exit code, peak RSS (of that process alone), output tail."""
    r = run_measured(argv, env={**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", str(ROOT))}, cwd=ROOT)
    text, error = r.pop("stdout").strip(), r.pop("stderr").strip()
    return {**r, "stdout_tail": text.splitlines()[-1][:200] if text else "", "stderr_tail": error[-300:]}


_REPLAY = """
import sys, time
from sessions.sources.dumper_source import DumperReplay
from sessions.sources.recorded_source import RecordedSource
from perception.events import SkinFrame
src = RecordedSource(DumperReplay(sys.argv[1:]))
t0 = time.perf_counter(); frames = 0
for e in src:
    frames += isinstance(e, SkinFrame)
print(frames, time.perf_counter() - t0)
"""
_WHOLE = """
import sys, time
from sessions.sources.formats.dumper import read_dumper
t0 = time.perf_counter()
recs = [read_dumper(p) for p in sys.argv[1:]]
print(sum(len(r) for r in recs), time.perf_counter() - t0)
"""
_IDLE = (
    "import sessions.sources.formats.dumper, perception.sensation, sessions.analysis.evaluation.labelled; print(0, 0.0)"
)


def python(code: str, *args) -> dict:
    r = measured([sys.executable, "-c", code, *map(str, args)])
    if r["exit_code"] == 0:
        frames, seconds = r["stdout_tail"].split()
        r["frames"], r["work_seconds"] = int(frames), round(float(seconds), 2)
        if r["frames"]:
            r["frames_per_s"] = round(r["frames"] / float(seconds))
    return r


def streaming(minutes: float, tmp: Path, whole_body_baseline: bool) -> dict:
    from perception.constants import SKIN_PART_SIZES

    frames = max(int(minutes * 60 * RATE), 100)
    ports = {
        "left_hand": "/icub/skin/left_hand_comp",
        "left_forearm": "/icub/skin/left_forearm_comp",
        "left_upper_arm": "/icub/skin/left_arm_comp",
        "right_hand": "/icub/skin/right_hand_comp",
        "right_forearm": "/icub/skin/right_forearm_comp",
        "right_upper_arm": "/icub/skin/right_arm_comp",
        "torso": "/icub/skin/torso_comp",
    }
    assert set(ports) == set(SKIN_PART_SIZES)
    t0 = time.perf_counter()
    arm = tmp / "upper_arm" / "left_upper_arm"
    arm_bytes = write_folder(arm, "left_upper_arm", ports["left_upper_arm"], frames, True)
    segments = tmp / "segments.csv"
    n_segments = write_segments(segments, frames)
    body = []
    body_bytes = 0
    for part, port in ports.items():
        folder = tmp / "upper_body" / part
        body_bytes += write_folder(folder, part, port, frames, part == "left_upper_arm")
        body.append(folder)
    write_s = time.perf_counter() - t0
    seconds = frames / RATE
    idle = python(_IDLE)

    def summary(stream: dict, whole: dict | None, data_bytes: int) -> dict:
        out = {
            "streamed_peak_rss_MB": stream.get("peak_rss_MB"),
            "data_log_MB": round(data_bytes / 1e6, 1),
            "streamed_peak_over_data_log": round(stream["peak_rss_MB"] * 1.048576e6 / data_bytes, 4),
        }
        if whole is not None and whole.get("exit_code") == 0:
            out["whole_read_peak_rss_MB"] = whole["peak_rss_MB"]
            out["streamed_peak_over_whole_read_peak"] = round(stream["peak_rss_MB"] / whole["peak_rss_MB"], 3)
        return out

    arm_result = {
        "frames": frames,
        "values_per_frame": 768,
        "labelled_segments": n_segments,
        "replay": python(_REPLAY, arm),
        "import_check": measured([sys.executable, "-m", "sessions", "import", "--check", str(arm)]),
        "train_from_segments": measured(
            [
                sys.executable,
                "-m",
                "sessions",
                "train",
                "--from",
                str(arm),
                "--segments",
                str(segments),
                "--out",
                str(tmp / "model.json"),
                "--json",
            ]
        ),
        "whole_read_baseline": python(_WHOLE, arm),
    }
    for key in ("replay", "whole_read_baseline"):
        if "frames_per_s" in arm_result[key]:
            arm_result[key]["x_realtime"] = round(arm_result[key]["frames_per_s"] / RATE, 1)
    arm_result["ratios"] = summary(arm_result["replay"], arm_result["whole_read_baseline"], arm_bytes)
    body_result = {
        "folders": len(body),
        "frames_per_folder": frames,
        "values_per_frame": sum(SKIN_PART_SIZES.values()),
        "replay": python(_REPLAY, *body),
        "whole_read_baseline": python(_WHOLE, *body) if whole_body_baseline else None,
    }
    if "frames_per_s" in body_result["replay"]:
        # one whole-body frame = one frame of each of the seven parts
        body_result["replay"]["x_realtime"] = round(body_result["replay"]["frames_per_s"] / len(body) / RATE, 1)
    body_result["ratios"] = summary(body_result["replay"], body_result["whole_read_baseline"], body_bytes)
    return {
        "minutes": round(seconds / 60, 3),
        "rate_hz": RATE,
        "write_s": round(write_s, 1),
        "python_with_modules_rss_MB": idle.get("peak_rss_MB"),
        "upper_arm_768": arm_result,
        "upper_body_3456": body_result,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=10000, help="lines for the parsing-speed comparison")
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the generated dumps at 50 Hz (0: skip)")
    ap.add_argument(
        "--no-whole-body-baseline",
        action="store_true",
        help="skip the whole-log read of the seven upper-body folders (it holds them all: ~5 GB at 60 min)",
    )
    ap.add_argument("--keep", help="write the generated dumps into this folder and keep them")
    args = ap.parse_args()
    result = {"benchmark": "yarpdatadumper", "parse": parse_speed(args.lines)}
    if args.minutes > 0:
        if args.keep:
            tmp = Path(args.keep)
            tmp.mkdir(parents=True, exist_ok=False)
            result["streaming"] = streaming(args.minutes, tmp, not args.no_whole_body_baseline)
        else:
            with tempfile.TemporaryDirectory(prefix="bench-dumper-") as d:
                result["streaming"] = streaming(args.minutes, Path(d), not args.no_whole_body_baseline)
    result["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result, indent=1))
    runs = [
        v
        for v in result.get("streaming", {}).get("upper_arm_768", {}).values()
        if isinstance(v, dict) and "exit_code" in v
    ]
    return 0 if all(r["exit_code"] == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
