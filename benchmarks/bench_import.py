"""Memory and time of ``touch-emotion import --check`` on a long recording, against the size of its raw frames.

Writes (streaming, in bounded memory) an import ``.npz`` of a whole-upper-body array (3,456 taxels,
``positions`` layout) at 50 Hz for ``--minutes`` (default 60: 180,000 frames, 622 MB of uint8 raw
frames, mostly idle with a labelled touch every 10 s and a few full-scale spikes), then runs
``import --check`` on it in a subprocess and reports its peak resident memory (``wait4`` rusage)
and wall time beside the raw frame bytes and what float32 / float64 copies of them would take.

    PYTHONPATH=$PWD python benchmarks/bench_import.py [--minutes 60] [--keep FILE]
"""
from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

TAXELS = 3456  # 2 x 192 + 2 x 384 + 3 x 768: the whole upper body
RATE = 50.0


def write_recording(path: Path, minutes: float, seed: int = 0, taxels: int = TAXELS, frames: int | None = None) -> dict:
    from numpy.lib import format as npy

    from sessions.sources.import_format import FORMAT_NAME

    T = int(frames or minutes * 60 * RATE)
    TAX = int(taxels)
    rng = np.random.default_rng(seed)
    touch_every, touch_len = int(10 * RATE), int(1.0 * RATE)
    starts = np.arange(int(2 * RATE), T - touch_len, touch_every)
    labels = np.array(["hard", "soft", "caress", "pinch"])[np.arange(len(starts)) % 4]

    def small(z, name, a):
        buf = io.BytesIO()
        np.save(buf, np.asarray(a), allow_pickle=False)
        z.writestr(name + ".npy", buf.getvalue())

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as z:
        small(z, "format", np.array(FORMAT_NAME))
        small(z, "version", np.array(1))
        small(z, "t", np.arange(T) / RATE)
        side = int(np.ceil(np.sqrt(TAX)))
        small(z, "positions", np.stack([np.arange(TAX) % side, np.arange(TAX) // side], 1) * 5.0)
        small(z, "segment_start", starts / RATE)
        small(z, "segment_end", (starts + touch_len - 1) / RATE)
        small(z, "segment_label", labels)
        small(z, "metadata", np.array(json.dumps({"sensor": "bench_import synthetic upper body"})))
        with z.open("frames.npy", "w", force_zip64=True) as f:
            npy.write_array_header_1_0(f, {"descr": "|u1", "fortran_order": False, "shape": (T, TAX)})
            block = 5000
            for i in range(0, T, block):
                rows = np.zeros((min(block, T - i), TAX), np.uint8)
                rows[rng.random(rows.shape) < 0.002] = 1  # noise floor
                for s in starts[(starts + touch_len > i) & (starts < i + len(rows))]:
                    a, b = max(s, i) - i, min(s + touch_len, i + len(rows)) - i
                    rows[a:b, 200:230] = 120
                f.write(rows.tobytes())
    return {"frames": T, "taxels": TAX, "segments": int(len(starts)), "raw_frame_bytes": T * TAX}


def run_check(path: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", str(Path(__file__).resolve().parents[1]))}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "sessions", "import", "--check", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    # communicate() reaped the child; its rusage is in RUSAGE_CHILDREN (this process has no other)
    import resource

    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"exit_code": proc.returncode, "wall_s": round(wall, 2), "peak_rss_bytes": peak_kb * 1024,
            "stdout_first_line": out.decode().splitlines()[0] if out else "", "stderr": err.decode()[-300:]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", help="write the recording here and keep it")
    ap.add_argument("--taxels", type=int, default=TAXELS, help=f"values a frame (default {TAXELS}, the whole upper body)")
    ap.add_argument("--frames", type=int, help="frames (default: --minutes at 50 Hz)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.keep) if args.keep else Path(tmp) / "upper_body.npz"
        t0 = time.perf_counter()
        info = write_recording(path, args.minutes, taxels=args.taxels, frames=args.frames)
        info["write_s"] = round(time.perf_counter() - t0, 2)
        info["file_bytes"] = path.stat().st_size
        check = run_check(path)
    raw = info["raw_frame_bytes"]
    print(json.dumps({
        "benchmark": f"import --check, {args.taxels} taxels",
        "minutes": args.minutes, **info, "check": check,
        "baseline": {"raw_frame_bytes": raw, "as_float32_bytes": raw * 4, "as_float64_bytes": raw * 8},
        "peak_rss_over_raw_frames": round(check["peak_rss_bytes"] / raw, 3),
        "peak_rss_over_float64_copy": round(check["peak_rss_bytes"] / (raw * 8), 4),
    }, indent=1))
    return 0 if check["exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
