"""Memory and time of ``touch-emotion import --check`` on a long recording, against the size of its raw frames.

Writes (streaming, in bounded memory) an import ``.npz`` of a whole-upper-body array (3,456 taxels,
``positions`` layout) at 50 Hz for ``--minutes`` (default 60: 180,000 frames, 622 MB of uint8 raw
frames, mostly idle with a labelled touch every 10 s and a few full-scale spikes), then runs
``import --check`` on it in a subprocess and reports its peak resident memory (``wait4`` rusage,
from a bare launcher: benchmarks/_measure.py)
and wall time beside the raw frame bytes and what float32 / float64 copies of them would take.

    PYTHONPATH=$PWD python benchmarks/bench_import.py [--minutes 60] [--format npz|csv] [--keep FILE]

``--format csv`` writes the same recording as an import CSV (with its segments and positions
sidecars): its body is parsed a chunk of lines at a time as well.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import run_measured  # noqa: E402

TAXELS = 3456  # 2 x 192 + 2 x 384 + 3 x 768: the whole upper body
RATE = 50.0


def _plan(minutes: float, seed: int, taxels: int, frames: int | None):
    """``(T, TAX, rng, starts, touch_len, labels)`` of the synthetic recording: a 1 s touch every
    10 s from 2 s on, the four classes in turn."""
    T = int(frames or minutes * 60 * RATE)
    touch_every, touch_len = int(10 * RATE), int(1.0 * RATE)
    starts = np.arange(int(2 * RATE), T - touch_len, touch_every)
    labels = np.array(["hard", "soft", "caress", "pinch"])[np.arange(len(starts)) % 4]
    return T, int(taxels), np.random.default_rng(seed), starts, touch_len, labels


def write_recording(path: Path, minutes: float, seed: int = 0, taxels: int = TAXELS, frames: int | None = None) -> dict:
    from numpy.lib import format as npy

    from sessions.sources.formats.recording import FORMAT_NAME

    T, TAX, rng, starts, touch_len, labels = _plan(minutes, seed, taxels, frames)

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
            for rows in _frame_blocks(T, TAX, rng, starts, touch_len):
                f.write(rows.tobytes())
    return {"frames": T, "taxels": TAX, "segments": int(len(starts)), "raw_frame_bytes": T * TAX}


def _frame_blocks(T: int, TAX: int, rng, starts: np.ndarray, touch_len: int, block: int = 5000):
    """The synthetic frames, ``(<= block, TAX)`` uint8 at a time: a noise floor and a touch of 30
    taxels at value 120 from each start for ``touch_len`` frames."""
    for i in range(0, T, block):
        rows = np.zeros((min(block, T - i), TAX), np.uint8)
        rows[rng.random(rows.shape) < 0.002] = 1  # noise floor
        for s in starts[(starts + touch_len > i) & (starts < i + len(rows))]:
            a, b = max(s, i) - i, min(s + touch_len, i + len(rows)) - i
            rows[a:b, 200:230] = 120
        yield rows


def write_csv_recording(
    path: Path, minutes: float, seed: int = 0, taxels: int = TAXELS, frames: int | None = None
) -> dict:
    """The same recording as ``write_recording``, as an import CSV with its sidecars (written by
    blocks, bounded memory)."""
    from sessions.sources.formats.recording import FORMAT_NAME, sidecar

    T, TAX, rng, starts, touch_len, labels = _plan(minutes, seed, taxels, frames)
    side = int(np.ceil(np.sqrt(TAX)))
    with open(sidecar(path, "positions"), "w") as fh:
        fh.write("x,y\n")
        fh.writelines(f"{5.0 * (i % side)},{5.0 * (i // side)}\n" for i in range(TAX))
    with open(sidecar(path, "segments"), "w") as fh:
        fh.write("start,end,label,trial\n")
        fh.writelines(
            f"{float(s / RATE)!r},{float((s + touch_len - 1) / RATE)!r},{lab},{k}\n"
            for k, (s, lab) in enumerate(zip(starts, labels))
        )
    cell_bytes = np.frombuffer("".join(f"{v:3d}," for v in range(256)).encode(), np.uint8).reshape(256, 4)
    with open(path, "w", buffering=1 << 22) as fh:
        fh.write(f"# format: {FORMAT_NAME}\n# version: 1\n# n_taxels: {TAX}\n# full_scale: 255\n")
        fh.write('# metadata: {"sensor": "bench_import synthetic upper body"}\n')
        fh.write("t,seq," + ",".join(f"v{i}" for i in range(TAX)) + "\n")
        i = 0  # the first frame of the block
        for rows in _frame_blocks(T, TAX, rng, starts, touch_len):
            # cells of fixed width ("  0,", "120,") built as bytes by a table lookup: formatting
            # 3,456 numbers a line in Python would take longer than the check itself
            cells = cell_bytes[rows]
            cells[:, -1, 3] = ord("\n")
            body = cells.reshape(len(rows), -1)
            fh.writelines(f"{(i + j) / RATE:.6f},{i + j}," + body[j].tobytes().decode() for j in range(len(rows)))
            i += len(rows)
    return {"frames": T, "taxels": TAX, "segments": int(len(starts)), "raw_frame_bytes": T * TAX}


def run_check(path: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", str(Path(__file__).resolve().parents[1]))}
    # peak RSS of the check alone (a bare launcher starts it: benchmarks/_measure.py)
    r = run_measured([sys.executable, "-m", "sessions", "import", "--check", str(path)], env=env)
    out = r["stdout"]
    return {
        "exit_code": r["exit_code"],
        "wall_s": r["seconds"],
        "peak_rss_bytes": int(r["peak_rss_MB"] * 1024 * 1024),
        "stdout_first_line": out.splitlines()[0] if out else "",
        "stderr": r["stderr"][-300:],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", help="write the recording here and keep it")
    ap.add_argument(
        "--taxels", type=int, default=TAXELS, help=f"values a frame (default {TAXELS}, the whole upper body)"
    )
    ap.add_argument("--frames", type=int, help="frames (default: --minutes at 50 Hz)")
    ap.add_argument("--format", choices=("npz", "csv"), default="npz", help="import container to write and check")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.keep) if args.keep else Path(tmp) / f"upper_body.{args.format}"
        t0 = time.perf_counter()
        write = write_csv_recording if args.format == "csv" else write_recording
        info = write(path, args.minutes, taxels=args.taxels, frames=args.frames)
        info["write_s"] = round(time.perf_counter() - t0, 2)
        info["file_bytes"] = path.stat().st_size
        check = run_check(path)
    raw = info["raw_frame_bytes"]
    print(
        json.dumps(
            {
                "benchmark": f"import --check, {args.taxels} taxels, .{args.format}",
                "minutes": args.minutes,
                **info,
                "check": check,
                "baseline": {"raw_frame_bytes": raw, "as_float32_bytes": raw * 4, "as_float64_bytes": raw * 8},
                "peak_rss_over_raw_frames": round(check["peak_rss_bytes"] / raw, 3),
                "peak_rss_over_float64_copy": round(check["peak_rss_bytes"] / (raw * 8), 4),
            },
            indent=1,
        )
    )
    return 0 if check["exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
