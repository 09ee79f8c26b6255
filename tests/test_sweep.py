"""``study sweep`` and the parallel engine: serial == joblib (loky) == Dask (a real LocalCluster on
127.0.0.1), each configuration x session byte for byte the plain ``replay``; a SIGKILLed worker costs
only its task; a resumed sweep does not redo finished work. Real sessions, real processes."""

from __future__ import annotations

import csv
import json
import os
import signal
import sys
from pathlib import Path

import cloudpickle
import pytest

from sessions.analysis.parallel import Engine, Task
from sessions.analysis.reports.formats import SWEEP_FORMATS
from sessions.analysis.study import sweep, sweep_report

from tests.fixtures.cli import PATIENCE_S, cli

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--parts", "left_upper_arm", "--quiet", "--trials-per-touch", "1", "--threshold", "0.9"]
THRESHOLDS = ["0.5", "0.9"]

# the fault-injecting wrapper below travels to the workers by value (they cannot import this file)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Two simulated participants, one short session each."""
    root = tmp_path_factory.mktemp("sweep") / "st"
    r = cli("study", "init", root, "--name", "pilot", "--participants", "P01,P02", *SMALL[3:])
    assert r.returncode == 0, r.stderr
    for p, seed in (("P01", 1), ("P02", 2)):
        r = cli("run", "--study", root, "--participant", p, "--seed", seed, "--wrong-rate", "0.3", *SMALL)
        assert r.returncode == 0, r.stderr
    return root


def sweep_cli(study: Path, out: Path):
    """``study sweep`` through the CLI at ``THRESHOLDS``, adapt off and supervised, ``--json``."""
    return cli(
        "study",
        "sweep",
        study,
        *[x for t in THRESHOLDS for x in ("--threshold", t)],
        "--adapt",
        "off,supervised",
        "--out",
        out,
        "--json",
    )


@pytest.fixture(scope="module")
def serial(study, tmp_path_factory):
    """The reference: the sweep run serially through the CLI."""
    out = tmp_path_factory.mktemp("serial") / "sw"
    r = sweep_cli(study, out)
    assert r.returncode == 0, r.stderr
    return out


def outputs(out: Path) -> dict[str, bytes]:
    """What a sweep's result is: the tidy table and every journal (not timings)."""
    files = {
        "sweep.csv": (out / "sweep.csv").read_bytes(),
        "configurations.csv": (out / "configurations.csv").read_bytes(),
    }
    for p in sorted((out / "replays").rglob("trials.jsonl")):
        files[str(p.relative_to(out))] = p.read_bytes()
    return files


def plan_for(study, out):
    return sweep.plan_sweep(study, THRESHOLDS, None, ["off,supervised"], None, out)


def test_each_configuration_is_the_plain_replay_byte_for_byte(study, serial, tmp_path):
    m = json.loads((serial / "sweep.json").read_text())
    assert m["status"] == "complete" and len(m["configurations"]) == 2 and len(m["sessions"]) == 2
    assert m["engine"]["backend"] == "serial" and m["tasks"]["pairs_run"] == 4
    rows = list(csv.DictReader((serial / "sweep.csv").open()))
    # configuration x participant x session x threshold
    assert len(rows) == 2 * 2 * len(THRESHOLDS)
    assert {(r["configuration"], r["participant"], r["threshold"]) for r in rows} == {
        (c, p, t) for c in ("c01", "c02") for p in ("P01", "P02") for t in THRESHOLDS
    }
    for r in rows:
        assert float(r["ci_low"]) <= float(r["accuracy"]) <= float(r["ci_high"])
    import pyarrow.parquet as pq

    assert pq.read_table(serial / "sweep.parquet").num_rows == len(rows)
    html = (serial / "report.html").read_text()
    assert html.count("data:image/png;base64") >= 1 + 2 + 2  # pooled, per configuration, per participant
    # each configuration x session equals `touch-emotion replay` of it (one through the CLI, the rest its code)
    from sessions.analysis.replay_report import replay_session

    for cid, adapt in (("c01", "off"), ("c02", "supervised")):
        for s in m["sessions"]:
            folder = study / f"sub-{s['participant']}" / f"ses-{s['session']}"
            out = tmp_path / f"{cid}-{s['key']}"
            if cid == "c02" and s["participant"] == "P01":
                r = cli(
                    "replay",
                    folder,
                    *[x for t in THRESHOLDS for x in ("--threshold", t)],
                    "--adapt",
                    adapt,
                    "--out",
                    out,
                    "--format",
                    "json",
                )
                assert r.returncode == 0, r.stderr
            else:
                replay_session(
                    folder, [float(t) for t in THRESHOLDS], out=out, formats=("json",), adapt={"mode": adapt}
                )
            mine = serial / "replays" / cid / s["key"] / "trials.jsonl"
            assert mine.read_bytes() == (out / "trials.jsonl").read_bytes(), (cid, s["key"])


def test_jobs_two_equals_serial(study, serial, tmp_path):
    plan = plan_for(study, tmp_path / "j2")
    engine = Engine(jobs=2)
    m = sweep.run_sweep(plan, engine)
    assert m["engine"]["backend"] == "loky" and m["tasks"]["run"] >= 2
    assert outputs(tmp_path / "j2") == outputs(serial)
    assert all(t["peak_rss_mb"] > 0 for t in m["tasks"]["per_task"])
    assert len({t["worker"] for t in m["tasks"]["per_task"]}) >= 1


def _restore_environment(saved: dict[str, str]) -> None:
    """Dask's nanny sets its pre-spawn variables (``OMP_NUM_THREADS=1``, ``MALLOC_TRIM_THRESHOLD_``,
    ``PYTHONHASHSEED``, ...) in this process's ``os.environ`` each time it starts a worker process and
    never takes them back: every later command of this pytest worker would get them (and, as they
    differ from the launcher's, run as a fresh interpreter). They are put back as they were."""
    os.environ.clear()
    os.environ.update(saved)


@pytest.fixture(scope="module")
def cluster():
    """A real dask.distributed LocalCluster: scheduler on 127.0.0.1, two worker processes."""
    from distributed import LocalCluster

    saved = dict(os.environ)
    c = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        memory_limit="1GiB",
    )
    _restore_environment(saved)
    try:
        yield c
    finally:
        c.close(timeout=PATIENCE_S)
        _restore_environment(saved)


@pytest.fixture(autouse=True)
def _environment_kept():
    """A worker the nanny restarts during a test (the killed-worker test) sets its variables again."""
    saved = dict(os.environ)
    yield
    _restore_environment(saved)


def test_dask_local_cluster_equals_local(study, serial, cluster, tmp_path):
    out = tmp_path / "dask"
    r = cli(
        "study",
        "sweep",
        study,
        *[x for t in THRESHOLDS for x in ("--threshold", t)],
        "--adapt",
        "off,supervised",
        "--out",
        out,
        "--dask",
        cluster.scheduler_address,
        "--json",
    )
    assert r.returncode == 0, r.stderr
    head = json.loads(r.stdout)
    assert head["engine"]["backend"] == "dask" and head["engine"]["workers"] == 2
    assert outputs(out) == outputs(serial)


class KillOnce:
    """A task's function that SIGKILLs its own worker process the first time ``victim`` runs; every
    run of every task, and every configuration x session result it wrote, is logged (one file each)."""

    def __init__(self, fn, key: str, victim: str, log: Path):
        self.fn, self.key, self.victim, self.log = fn, key, victim, Path(log)

    def __call__(self, *args):
        runs = len(list(self.log.glob(f"run.{self.key}.*")))
        (self.log / f"run.{self.key}.{runs}.{os.getpid()}").touch()
        if self.key == self.victim and runs == 0:
            os.kill(os.getpid(), signal.SIGKILL)
        out = self.fn(*args)
        for cid in out["written"]:
            (self.log / f"wrote.{out['session']}-{cid}.{runs}").touch()
        for cid in out["skipped"]:  # found already written (by an earlier run of this task)
            (self.log / f"reused.{out['session']}-{cid}.{runs}").touch()
        return out


def killing(tasks: list[Task], victim: str, log: Path) -> list[Task]:
    log.mkdir(parents=True, exist_ok=True)
    return [Task(t.key, KillOnce(t.fn, t.key, victim, log), t.args, t.cost) for t in tasks]


def count(log: Path, what: str) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in log.glob(f"{what}.*"):
        out[p.name.split(".")[1]] = out.get(p.name.split(".")[1], 0) + 1
    return out


@pytest.mark.parametrize("backend", ["dask", "loky"])
def test_a_worker_killed_mid_sweep_costs_only_unfinished_work(study, serial, cluster, tmp_path, backend):
    plan = plan_for(study, tmp_path / "out")
    engine = Engine(dask=cluster.scheduler_address) if backend == "dask" else Engine(jobs=2)
    tasks = plan.tasks(2)
    assert len(tasks) == 4  # two sessions x two configurations: one pair a task
    victim = sorted(tasks, key=lambda t: -t.cost)[1].key
    plan.out.mkdir(parents=True)
    results = engine.map(killing(tasks, victim, tmp_path / "log"))
    log = tmp_path / "log"
    runs, wrote, reused = count(log, "run"), count(log, "wrote"), count(log, "reused")
    assert runs[victim] == 2  # killed, then run again
    # other tasks may run again (Dask recomputes results held by the dead worker, a broken loky pool
    # loses the other worker's running task), but no configuration x session is replayed twice: each
    # is written by one run that returned, or by a run killed just after its write (a broken loky pool
    # takes the other worker with it), which the task's next run then finds and reuses
    assert all(n == 1 for n in wrote.values()), (runs, wrote, reused)
    assert all(wrote.get(t.key) == 1 or reused.get(t.key, 0) >= 1 for t in tasks), (runs, wrote, reused)
    assert {r.key for r in results} == {t.key for t in tasks}
    m = sweep_report.finish(
        plan,
        {**plan.header(), "engine": engine.describe(), "tasks": {"run": len(tasks), "pairs_reused": 0}},
        SWEEP_FORMATS,
        0.0,
    )
    assert m["rows"] == 8
    assert outputs(plan.out) == outputs(serial)


def test_resume_redoes_only_what_is_missing(study, serial, tmp_path):
    out = tmp_path / "res"
    plan = plan_for(study, out)
    sweep.run_sweep(plan, Engine())
    done = {p: (p.stat().st_mtime_ns, p.stat().st_ino) for p in (out / "tasks").rglob("*.json")}
    lost = sorted(done)[1]
    lost.unlink()  # as if the run had died before this pair finished
    (out / "sweep.csv").unlink()
    r = sweep_cli(study, out)
    assert r.returncode == 0, r.stderr
    head = json.loads(r.stdout)
    assert head["tasks_run"] == 1 and head["pairs_reused"] == 3
    for p, stamp in done.items():
        if p != lost:
            assert (p.stat().st_mtime_ns, p.stat().st_ino) == stamp, p  # not rewritten
    assert outputs(out) == outputs(serial)
    # another sweep into the same folder is refused, nothing overwritten
    r = cli("study", "sweep", study, "--threshold", "0.7", "--out", out)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode != 0 and len(lines) == 1 and "holds another sweep" in lines[0], r.stderr
    assert outputs(out) == outputs(serial)


def test_bad_options_are_one_line_errors(study, tmp_path):
    for args, pattern in (
        (["--adapt", "sometimes"], "--adapt"),
        (["--model", tmp_path / "none.json"], "--model"),
        (["--jobs", "0"], "--jobs"),
        (["--threshold", "1.5"], "threshold"),
        (["--dask", "localhost"], "--dask"),
        (["--format", "xls"], "--format"),
    ):
        r = cli("study", "sweep", study, *args, "--out", tmp_path / "x")
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert r.returncode != 0 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
        assert lines[0].startswith("touch-emotion: error:") and pattern in lines[0], lines[0]
        assert not (tmp_path / "x").exists()
