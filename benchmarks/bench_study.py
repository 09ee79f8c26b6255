"""Benchmark: `study summary` through the Rerun catalog vs pooling with the per-file `export`, same run.

Makes (once, cached under --work, default /tmp/bench_study) a study of N simulated sessions with the
`run` command's own code path (``sessions.cli.main(["run", "--study", ...])`` in this process, so
no interpreter start per session): the default protocol (160 trials: 2 thresholds x 4 touches x
20), one participant per session, counterbalanced order from the study. Then, in one run, each in
a fresh subprocess so that peak memory (ru_maxrss of the child) and time are its own:

- ``study summary DIR --format json`` (catalog server on 127.0.0.1, DataFusion queries, journal
  cross-check, mixed-effects model);
- ``study summary DIR --format json --no-model`` (the same without the model);
- ``export <every session> --out ... --format json --no-plots`` (the existing per-file pooling:
  each session read through the recorder's reader, in parallel over the cores), and the same with
  ``--workers 1`` (one process, so its peak memory is all of it).

Prints JSON: seconds and peak RSS (MB) of each, and the ratios catalog / export.

    .venv/bin/python benchmarks/bench_study.py [--sessions 100] [--parts left_upper_arm] [--work DIR] [--trials-per-touch N]

``--parts`` (default one part, ``left_upper_arm``) is the skin streamed by the simulated participant:
the whole upper body makes 50 MB of .rrd per session and ~20 s to generate each on a 2-core
machine; the protocol and the trial count are the default either way.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def generate(study: Path, n: int, parts: str, trials_per_touch: int | None = None) -> dict:
    """Make the study and its sessions (resumes where an earlier run stopped)."""
    from sessions.cli import main as cli

    import contextlib
    import io

    t0 = time.perf_counter()
    if not (study / "study.json").exists():
        with contextlib.redirect_stdout(io.StringIO()):  # stdout is the benchmark's JSON only
            assert cli(["study", "init", str(study), "--name", f"bench-{n}"]) == 0
    made = 0

    for i in range(n):
        label = f"P{i + 1:03d}"
        if list((study / f"sub-{label}").glob("ses-*/trials.jsonl")):
            continue
        extra = ["--trials-per-touch", str(trials_per_touch)] if trials_per_touch else []
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(
                [
                    "run",
                    "--study",
                    str(study),
                    "--participant",
                    label,
                    "--seed",
                    str(i + 1),
                    "--parts",
                    parts,
                    "--quiet",
                    "--json",
                    *extra,
                ]
            )
        assert rc == 0, f"session {label} exited {rc}"
        made += 1
    return {"sessions_made_now": made, "seconds": round(time.perf_counter() - t0, 1)}


def measure(cmd: list[str]) -> dict:
    """Run ``cmd`` in a child; its wall time and peak resident memory (the child's own ru_maxrss)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    code = (
        "import resource, runpy, sys, time; t = time.perf_counter(); sys.argv = ['touch-emotion'] + sys.argv[1:]\n"
        "from sessions.cli import main\nrc = main(sys.argv[1:])\n"
        "print('BENCH', time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
        "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, rc, file=sys.stderr)"
    )
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    line = [x for x in r.stderr.splitlines() if x.startswith("BENCH")]
    if r.returncode != 0 or not line:
        raise SystemExit(f"{' '.join(cmd)} failed: {r.stderr[-2000:]}")
    _, secs, rss_self, rss_children, rc = line[-1].split()
    return {
        "seconds_in_process": round(float(secs), 2),
        "seconds_wall": round(wall, 2),
        "peak_rss_mb": round(int(rss_self) / 1024, 1),
        # the catalog server / export workers are child processes: their own peak, reported apart
        "peak_rss_children_mb": round(int(rss_children) / 1024, 1),
        "exit": int(rc),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=100)
    ap.add_argument("--parts", default="left_upper_arm")
    ap.add_argument("--work", default="/tmp/bench_study")
    ap.add_argument("--generate-only", action="store_true")
    ap.add_argument(
        "--trials-per-touch",
        type=int,
        help="trials per touch and threshold of each session (default: the default protocol's 20)",
    )
    a = ap.parse_args()
    work = Path(a.work)
    size = f"-{a.trials_per_touch}tpt" if a.trials_per_touch else ""
    study = work / f"study-{a.sessions}-{a.parts.replace(',', '+')}{size}"
    study.parent.mkdir(parents=True, exist_ok=True)
    gen = generate(study, a.sessions, a.parts, a.trials_per_touch)
    if a.generate_only:
        print(json.dumps(gen))
        return 0
    from sessions.session.study_folder import load_study

    s = load_study(study)
    dirs = [str(e.path) for e in s.sessions]
    rrd_mb = sum(f.stat().st_size for e in s.sessions for f in e.rrd_files()) / 1e6
    trials = sum(1 for e in s.sessions for line in (e.path / "trials.jsonl").read_text().splitlines() if line.strip())
    catalog = measure(["study", "summary", str(study), "--out", str(work / "summary"), "--format", "json"])
    catalog_nomodel = measure(
        ["study", "summary", str(study), "--out", str(work / "summary-nomodel"), "--format", "json", "--no-model"]
    )
    export = measure(["export", *dirs, "--out", str(work / "export"), "--format", "json", "--no-plots", "--jobs", "2"])
    export_serial = measure(
        ["export", *dirs, "--out", str(work / "export-serial"), "--format", "json", "--no-plots", "--jobs", "1"]
    )
    summary = json.loads((work / "summary" / "summary.json").read_text())
    out = {
        "sessions": len(dirs),
        "trials": trials,
        "parts": a.parts,
        "rrd_total_mb": round(rrd_mb, 1),
        "generation": gen,
        "load_average": os.getloadavg(),
        "cpus": os.cpu_count(),
        "study_summary_catalog": catalog,
        "study_summary_catalog_no_model": catalog_nomodel,
        # export --jobs 2 runs on loky worker processes
        "export_pooled_per_file": export,
        "export_pooled_per_file_one_process": export_serial,
        "study_summary_phases_s": {k: round(v, 2) for k, v in summary.get("seconds", {}).items()},
        "ratio_time_catalog_vs_export": round(catalog["seconds_wall"] / export["seconds_wall"], 3),
        "ratio_time_catalog_no_model_vs_export": round(catalog_nomodel["seconds_wall"] / export["seconds_wall"], 3),
        "ratio_time_catalog_no_model_vs_export_one_process": round(
            catalog_nomodel["seconds_wall"] / export_serial["seconds_wall"], 3
        ),
        "ratio_peak_rss_catalog_no_model_vs_export_one_process": round(
            catalog_nomodel["peak_rss_mb"] / export_serial["peak_rss_mb"], 3
        ),
        "cross_check_agrees": summary.get("cross_check", {}).get("agrees"),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
