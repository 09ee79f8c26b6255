"""yarpdatadumper reading speed: the chunked numpy path vs the exact per-line path, same file, same run.

Writes a dumper folder of N lines of a 768-value port (the shared sample's format) to a temp dir
and reads it both ways. Run:  .venv/bin/python benchmarks/bench_dumper.py [--lines 10000]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lines", type=int, default=10000)
    args = ap.parse_args()
    import sessions.sources.dumper as dumper

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "dump"
        folder.mkdir()
        vals = np.where(rng.random((args.lines, 768)) < 0.05, rng.integers(1, 200, (args.lines, 768)), 0)
        with open(folder / "data.log", "w") as fh:
            for i, row in enumerate(vals):
                fh.write(f"{i} {1797187853.3571 + 0.02 * i:.6f} " + " ".join(f"{v}.0" for v in row) + "\n")
        (folder / "info.log").write_text("Type: Bottle;\nStamp: rx;\n[1797187853.3] /icub/skin/left_arm_comp [connected]\n")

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
    print(json.dumps({
        "lines": args.lines, "values_per_line": 768,
        "chunked_numpy": {"seconds": round(t_fast, 3), "lines_per_s": round(args.lines / t_fast)},
        "exact_per_line_baseline": {"seconds": round(t_exact, 3), "lines_per_s": round(args.lines / t_exact)},
        "speedup": round(t_exact / t_fast, 2),
        "x_realtime_at_50hz": round(args.lines / t_fast / 50.0, 1),
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
