"""Benchmark: ``study sweep`` of a study, serial vs ``--jobs 2`` (loky) vs a Dask LocalCluster of 2
workers, same run, same sweep.

Makes (once, cached under --work, default /tmp/bench_sweep) a study of N simulated sessions with the
``run`` command's own code (``benchmarks/bench_study.py``'s ``generate``: one skin part, the default
protocol unless ``--trials-per-touch``), trains a second model on the first session (``train``),
and takes the first ``--configs`` (default 10) configurations of models {the shipped default, the
trained one} x adaptation {off, supervised, confident} x features {both, pressure}, at thresholds 0.5
and 0.9. Then runs the same sweep three times into fresh folders, each in a fresh subprocess (``_measure.run_measured``: wall
time, the process's own peak RSS; the workers' CPU time and peak RSS from the sweep's per-task
figures):

- serial (``--jobs 1``), the baseline;
- ``--jobs 2``: joblib's loky processes;
- ``--dask tcp://127.0.0.1:PORT``: a ``distributed.LocalCluster`` of 2 worker processes (1 thread each)
  started by this script.

Prints JSON: per mode wall s, CPU s of the tasks, peak RSS (main process and the largest worker),
the speedup and scaling efficiency (serial wall / (mode wall x 2)), the per-task cost (segmentation
once per session, then each configuration's replay), and whether the three tables are identical.

    .venv/bin/python benchmarks/bench_sweep.py [--sessions 20] [--configs 10] [--trials-per-touch N] [--work DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


#: The measured child: the sweep's own functions (what ``study sweep`` calls), with the product of the
#: options cut to the first N configurations (the CLI runs whole products).
CHILD = """
import json, sys
from sessions.analysis.parallel import Engine
from sessions.analysis.study import sweep
a = json.loads(sys.argv[1])
plan = sweep.plan_sweep(a["study"], a["thresholds"], a["models"], a["adapts"], a["features"], a["out"])
plan.configs = plan.configs[:a["configs"]]
engine = Engine(jobs=a["jobs"], dask=a["dask"])
m = sweep.run_sweep(plan, engine)
print(json.dumps({"rows": m["rows"], "seconds": m["seconds"]}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--configs", type=int, default=10)
    ap.add_argument(
        "--trials-per-touch",
        type=int,
        default=None,
        help="trials per touch and threshold of each session (default: the default protocol's 20)",
    )
    ap.add_argument("--parts", default="left_upper_arm")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", default="/tmp/bench_sweep")
    a = ap.parse_args()

    from _measure import run_measured
    from bench_study import generate

    work = Path(a.work)
    size = f"-{a.trials_per_touch}tpt" if a.trials_per_touch else ""
    study = work / f"study-{a.sessions}-{a.parts.replace(',', '+')}{size}"
    study.parent.mkdir(parents=True, exist_ok=True)
    gen = generate(study, a.sessions, a.parts, a.trials_per_touch)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    trained = study.parent / f"{study.name}-trained.json"
    if not trained.exists():
        first = sorted(study.glob("sub-*/ses-*"))[0]
        r = run_measured(
            [sys.executable, "-m", "sessions", "train", "--from", str(first), "--out", str(trained)], env=env, cwd=ROOT
        )
        if r["exit_code"] != 0:
            raise SystemExit(f"train failed: {r['stderr'][-2000:]}")
    from perception.model import DEFAULT_MODEL_PATH

    spec = {
        "study": str(study),
        "thresholds": ["0.5", "0.9"],
        "models": [str(DEFAULT_MODEL_PATH), str(trained)],
        "adapts": ["off,supervised,confident"],
        "features": ["both", "pressure"],
        "configs": a.configs,
    }

    from distributed import LocalCluster

    results = {}
    with LocalCluster(
        n_workers=a.jobs, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        for label, jobs, dask in (
            ("serial", 1, None),
            (f"jobs_{a.jobs}", a.jobs, None),
            (f"dask_local_cluster_{a.jobs}_workers", 1, cluster.scheduler_address),
        ):
            out = work / f"sweep-{study.name}-{label}"
            shutil.rmtree(out, ignore_errors=True)
            r = run_measured(
                [sys.executable, "-c", CHILD, json.dumps({**spec, "out": str(out), "jobs": jobs, "dask": dask})],
                env=env,
                cwd=ROOT,
            )
            if r["exit_code"] != 0:
                raise SystemExit(f"sweep {label} failed: {r['stderr'][-2000:]}")
            m = json.loads((out / "sweep.json").read_text())
            per = m["tasks"]["per_task"]
            results[label] = {
                "wall_s": r["seconds"],
                "main_peak_rss_mb": r["peak_rss_MB"],
                "tasks": len(per),
                "task_cpu_s": round(sum(t["cpu_seconds"] for t in per), 2),
                "task_wall_s": round(sum(t["seconds"] for t in per), 2),
                "worker_peak_rss_mb": round(max(t["peak_rss_mb"] for t in per), 1),
                "workers_seen": len({t["worker"] for t in per}),
                "segment_s": round(sum(t["segment_seconds"] for t in per), 2),
                "replay_s": round(sum(sum(t["replay_seconds"].values()) for t in per), 2),
                "table_sha256": hashlib.sha256((out / "sweep.csv").read_bytes()).hexdigest()[:16],
            }
    base = results["serial"]["wall_s"]
    for label, v in results.items():
        v["speedup_vs_serial"] = round(base / v["wall_s"], 3)
        n = 1 if label == "serial" else a.jobs
        v["scaling_efficiency"] = round(base / (v["wall_s"] * n), 3)
    serial = results["serial"]
    n_pairs = a.sessions * len(m["configurations"])
    print(
        json.dumps(
            {
                "benchmark": "sweep",
                "sessions": a.sessions,
                "configurations": len(m["configurations"]),
                "configuration_x_session_pairs": n_pairs,
                "thresholds": [0.5, 0.9],
                "trials_per_session": sum(1 for _ in (sorted(study.glob("sub-*/ses-*"))[0] / "trials.jsonl").open()),
                "parts": a.parts,
                "cpu_count": os.cpu_count(),
                "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
                "generation": gen,
                "modes": results,
                "per_task_cost_serial": {
                    "segment_s_per_session": round(serial["segment_s"] / a.sessions, 3),
                    "replay_s_per_configuration_x_session": round(serial["replay_s"] / n_pairs, 3),
                },
                "tables_identical": len({v["table_sha256"] for v in results.values()}) == 1,
                "seconds_total": round(time.perf_counter() - T0, 1),
            },
            indent=2,
        )
    )
    return 0


T0 = time.perf_counter()

if __name__ == "__main__":
    raise SystemExit(main())
