"""Every script in benchmarks/ runs: a real subprocess with tiny sizes, exit 0, stdout one JSON
document holding its figure and the baseline measured beside it (positive numbers). Nothing is timed here
(the figures are the scripts' business); this only keeps them from rotting after a refactor.

A new script must be listed in ``RUNS`` (``test_every_benchmark_script_is_run`` fails otherwise).
Each script is a test of its own (no shared fixture), so the scripts spread over the workers.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fixtures.cli import HANG_S

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"

#: id -> (script, tiny arguments, JSON paths of its figures and baselines: each must be a number).
#: ``{tmp}`` in an argument is a fresh folder.
RUNS: dict[str, tuple[str, list[str], list[str]]] = {
    "calibrate": (
        "bench_calibrate.py",
        ["--minutes", "0.5", "--participants", "2", "--trials", "6", "--rows", "6", "--cols", "6", "--rate", "20"],
        [
            "calibrate.seconds",
            "calibrate.peak_rss_MB",
            "calibrate.candidates",
            "evaluate.seconds",
            "evaluate.peak_rss_MB",
            "ratio_time_calibrate_over_evaluate",
            "ratio_memory_calibrate_over_evaluate",
        ],
    ),
    "dumper": (
        "bench_dumper.py",
        ["--lines", "100", "--minutes", "0.05", "--no-whole-body-baseline"],
        [
            "parse.chunked_numpy.lines_per_s",
            "parse.exact_per_line_baseline.lines_per_s",
            "parse.speedup",
            "streaming.upper_arm_768.replay.peak_rss_MB",
            "streaming.upper_arm_768.whole_read_baseline.peak_rss_MB",
            "streaming.upper_arm_768.ratios.streamed_peak_over_whole_read_peak",
            "streaming.upper_arm_768.import_check.peak_rss_MB",
            "streaming.upper_arm_768.train_from_segments.peak_rss_MB",
            "streaming.upper_body_3456.replay.frames_per_s",
            "streaming.upper_body_3456.ratios.streamed_peak_over_data_log",
        ],
    ),
    "experiment": (
        "bench_experiment.py",
        ["--iterations", "50", "--repeat", "1", "--loop-repeat", "1"],
        ["vectorised_s", "loop_s", "speedup", "vectorised_cpu_s", "loop_cpu_s", "speedup_cpu"],
    ),
    "export": (
        "bench_export.py",
        ["--sessions", "2", "--workers", "2", "--plots", "none", "--trials-per-touch", "1"],
        ["serial.seconds_per_session", "parallel.seconds_per_session", "speedup"],
    ),
    "face": (
        "bench_face.py",
        ["--repeat", "5"],
        ["draw_cold.median_ms", "png_encode_baseline.median_ms", "draw_cold_vs_png_encode_ratio"],
    ),
    "import-npz": (
        "bench_import.py",
        ["--minutes", "0.05"],
        ["check.peak_rss_bytes", "baseline.raw_frame_bytes", "peak_rss_over_raw_frames"],
    ),
    "import-csv": (
        "bench_import.py",
        ["--minutes", "0.05", "--format", "csv"],
        ["check.peak_rss_bytes", "baseline.raw_frame_bytes", "peak_rss_over_raw_frames"],
    ),
    "latency": (
        "bench_latency.py",
        ["--trials-per-touch", "1"],
        [
            "recorded.decision_p99_ms",
            "recorded.face_p99_ms",
            "unrecorded.face_p99_ms",
            "ratios.recorded_over_unrecorded_rate",
        ],
    ),
    "long-session": (
        "bench_long_session.py",
        ["--trials-per-touch", "1", "--sample", "0.2"],
        ["rss_after_first_10pct_MB", "rss_end_MB", "rss_peak_MB", "raw_float32_frames_MB_per_hour", "x_real_time"],
    ),
    "recorder": (
        "bench_recorder.py",
        ["--seconds", "1"],
        [
            "idle.x_realtime",
            "idle.raw_bytes_write.x_realtime",
            "touched.x_realtime",
            "touched.recorder_vs_raw_write_speed",
        ],
    ),
    "sensation": (
        "bench_sensation.py",
        ["--seconds", "2", "--loop-seconds", "1", "--repeat", "1"],
        [
            "sensation_x_real_time",
            "baseline_python_loop_x_real_time",
            "speedup_vs_python_loop",
            "real_sensors.gate_cost_ratio",
            "real_sensors.floor_cost_ratio",
            "real_sensors.spiky_gate_floor_cost_ratio",
        ],
    ),
    "session": (
        "bench_session.py",
        ["--seconds", "0.5"],
        ["pipeline.lag_p99_ms", "baseline_source_only.lag_p99_ms", "ratios.lag_p99_over_baseline_p99"],
    ),
    "study": (
        "bench_study.py",
        ["--sessions", "2", "--trials-per-touch", "1", "--work", "{tmp}"],
        ["study_summary_catalog.seconds_wall", "export_pooled_per_file.seconds_wall", "ratio_time_catalog_vs_export"],
    ),
    "sweep": (
        "bench_sweep.py",
        ["--sessions", "1", "--configs", "2", "--trials-per-touch", "1", "--work", "{tmp}"],
        [
            "modes.serial.wall_s",
            "modes.jobs_2.wall_s",
            "modes.dask_local_cluster_2_workers.wall_s",
            "modes.jobs_2.scaling_efficiency",
            "modes.dask_local_cluster_2_workers.scaling_efficiency",
            "modes.jobs_2.worker_peak_rss_mb",
            "per_task_cost_serial.segment_s_per_session",
        ],
    ),
    "yarp": (
        "bench_yarp.py",
        ["--frames", "50"],
        ["yarp_python.frames_per_s", "yarp_bindings.frames_per_s", "ratio_python_over_bindings", "lsl.frames_per_s"],
    ),
}


def _run(script: str, args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    # the timeout only bounds a hang: a tiny run takes seconds even on a loaded machine
    return subprocess.run(
        [sys.executable, str(BENCH / script), *[a.replace("{tmp}", str(tmp)) for a in args]],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=HANG_S,
    )


def _at(doc: dict, path: str):
    node = doc
    for key in path.split("."):
        assert isinstance(node, dict) and key in node, f"no {path!r} in the output (missing {key!r})"
        node = node[key]
    return node


def test_every_benchmark_script_is_run():
    scripts = {p.name for p in BENCH.glob("*.py") if not p.name.startswith("_")}
    assert scripts == {script for script, _, _ in RUNS.values()}


#: a figure that needs a missing optional component: the script says so under this key instead
#: (bench_yarp without the official YARP build); the test checks the rest, then skips with the reason
SKIP_KEYS = {"yarp_skipped": ("yarp_python.", "yarp_bindings.", "ratio_python_over_bindings")}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_benchmark_runs_and_prints_its_figures(name, tmp_path):
    script, args, keys = RUNS[name]
    r = _run(script, args, tmp_path)
    assert r.returncode == 0, f"{script} {' '.join(args)} exited {r.returncode}:\n{r.stderr[-3000:]}"
    try:
        doc = json.loads(r.stdout)
    except ValueError as exc:
        raise AssertionError(f"{script} stdout is not one JSON document ({exc}):\n{r.stdout[:1000]}") from None
    assert isinstance(doc, dict)
    skipped = [(doc[k], prefixes) for k, prefixes in SKIP_KEYS.items() if k in doc]
    for key in keys:
        if any(key.startswith(prefixes) for _, prefixes in skipped):
            continue
        value = _at(doc, key)
        assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{key} = {value!r} is not a number"
        assert math.isfinite(value) and value > 0, f"{key} = {value!r}"
    if skipped:
        pytest.skip("; ".join(str(reason) for reason, _ in skipped))
