"""Benchmark: export of many recorded sessions, serial vs parallel, in the same run.

Generates N sessions (default 100; 2 thresholds x 4 touches x 20 trials = 160 trials each, the
paper's protocol) with the recorder from constructed trial events (fixtures.constructed_sessions;
no skin frames), then exports them all with every format (CSV, JSON, Markdown, HTML with plots,
Parquet) plus the pooled summary: once with one process, once with one process per core.
Prints JSON: seconds per session for each, and the parallel/serial ratio.

    .venv/bin/python benchmarks/bench_export.py [--sessions 100] [--workers N] [--work DIR] [--plots all]

The machine's load average is printed too: on a shared machine the parallel figure depends on
how many cores the other processes leave free.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures package


def _make(args: tuple[str, int, int]) -> str:
    from fixtures.constructed_sessions import write_session
    from recorder.folder import SESSION_JSON

    path, seed, trials_per_touch = args
    if not (Path(path) / SESSION_JSON).exists():
        write_session(path, trials_per_touch=trials_per_touch, seed=seed, participant=f"P{seed % 10:02d}")
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=100)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--work", help="keep generated sessions here (reused on the next run)")
    ap.add_argument(
        "--trials-per-touch", type=int, default=20, help="trials per touch and threshold (default 20: 160 a session)"
    )
    ap.add_argument(
        "--plots",
        default="all",
        choices=("all", "pooled", "none"),
        help="PNG plots in every report (default), only the pooled one, or none",
    )
    a = ap.parse_args()

    from sessions.analysis.export import export_sessions
    from sessions.analysis.parallel import Engine

    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="bench_export_"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [(str(work / "sessions" / f"s{i:04d}"), i, a.trials_per_touch) for i in range(a.sessions)]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        paths = list(pool.map(_make, jobs))
    t_gen = time.perf_counter() - t0

    results = {}
    for label, workers in (("serial", 1), ("parallel", a.workers)):
        out = work / f"export_{label}"
        shutil.rmtree(out, ignore_errors=True)
        t = time.perf_counter()
        man = export_sessions(paths, out, engine=Engine(jobs=workers), plots=a.plots)
        dt = time.perf_counter() - t
        results[label] = {
            "workers": workers,
            "seconds": round(dt, 3),
            "seconds_per_session": round(dt / len(paths), 4),
            "trials": sum(s["trials_in_journal"] for s in man["sessions"]),
        }
    pooled_same = (
        json.loads((work / "export_serial/pooled/summary.json").read_text())["accuracy"]
        == json.loads((work / "export_parallel/pooled/summary.json").read_text())["accuracy"]
    )
    print(
        json.dumps(
            {
                "benchmark": "export",
                "sessions": len(paths),
                "trials_per_session": results["serial"]["trials"] // len(paths),
                "formats": ["csv", "json", "md", "html", "parquet"],
                "plots": a.plots,
                "cpu_count": os.cpu_count(),
                "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
                "generate_seconds": round(t_gen, 2),
                "serial": results["serial"],
                "parallel": results["parallel"],
                "parallel_over_serial_time": round(results["parallel"]["seconds"] / results["serial"]["seconds"], 3),
                "speedup": round(results["serial"]["seconds"] / results["parallel"]["seconds"], 3),
                "pooled_summaries_identical": pooled_same,
            },
            indent=2,
        )
    )
    if not a.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
