"""Memory and file growth of a long session, measured on the real command.

Runs ``touch-emotion run`` as a subprocess (simulated participant on the whole upper body, full
recording: .rrd, .mcap, journal) and samples its resident memory (``/proc/<pid>/status`` VmRSS,
via psutil) every ``--sample`` seconds. The quality bar is "memory flat over an hour-long session
(< 50 MB growth)"; ``--trials-per-touch 144`` gives about an hour of skin (1,152 trials).

Reported as JSON: the RSS once the first 10 % of the run's wall time has passed (imports, Rerun's
blueprint, the model and the first batches are in memory by then: the baseline) and at the end,
the growth between them and its ratio to the 50 MB limit; the peak; the skin seconds recorded and
the speed as a multiple of real time; each file's size in MB per hour of skin next to the raw
float32 frames' MB per hour (the physical reference measured on the same session's frame count).

Usage: python benchmarks/bench_long_session.py [--trials-per-touch 144] [--seed 2] [--sample 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
GROWTH_LIMIT_MB = 50.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials-per-touch", type=int, default=144, help="144: about an hour of skin")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--sample", type=float, default=2.0, help="seconds between RSS samples")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "sessions",
            "run",
            "--trials-per-touch",
            str(args.trials_per_touch),
            "--seed",
            str(args.seed),
            "--quiet",
            "--json",
            "--out",
            tmp,
        ]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ps = psutil.Process(proc.pid)
        samples: list[tuple[float, float]] = []
        while proc.poll() is None:
            try:
                rss = ps.memory_info().rss / 2**20
            except psutil.Error:
                break
            if rss > 0:  # 0: the process has exited (a zombie until reaped), not a measurement
                samples.append((time.monotonic() - t0, rss))
            time.sleep(args.sample)
        out, err = proc.communicate()
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            print(json.dumps({"error": err.strip().splitlines()[-1:] or [f"exit {proc.returncode}"]}))
            return 1
        outcome = json.loads(out)
        folder = Path(outcome["session_dir"])
        skin_s = float(outcome["source_s"])
        frames = int(outcome["frames"])  # frames of all parts
        sizes = {p.name: p.stat().st_size for p in folder.iterdir() if p.is_file()}

    base = next((r for t, r in samples if t >= 0.1 * wall), samples[0][1] if samples else float("nan"))
    end = samples[-1][1] if samples else float("nan")
    hours = skin_s / 3600.0 if skin_s > 0 else float("nan")
    values_per_tick = 3456  # the whole upper body: 2x192 + 2x384 + 2x768 + 768
    raw_mb = frames / 7 * values_per_tick * 4 / 2**20  # 7 part frames per tick, float32 values
    result = {
        "benchmark": "long session (real command)",
        "command": " ".join(cmd[2:]),
        "trials": int(outcome["trials"]),
        "skin_s": round(skin_s, 1),
        "wall_s": round(wall, 1),
        "x_real_time": round(skin_s / wall, 2),
        "rss_samples": len(samples),
        "rss_after_first_10pct_MB": round(base, 1),
        "rss_end_MB": round(end, 1),
        "rss_peak_MB": round(max((r for _, r in samples), default=float("nan")), 1),
        "rss_growth_MB": round(end - base, 1),
        "growth_limit_MB": GROWTH_LIMIT_MB,
        "growth_over_limit": round((end - base) / GROWTH_LIMIT_MB, 3),
        "files_MB_per_hour": {n: round(b / 2**20 / hours, 1) for n, b in sorted(sizes.items())},
        "raw_float32_frames_MB_per_hour": round(raw_mb / hours, 1) if frames else None,
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()),
    }
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
