"""The parallel engine (sessions/analysis/parallel.py) under the commands that use it: calibrate's
searches on two loky worker processes give the serial result; a task that keeps killing its worker
is a one-line error, not a hang. (``study sweep`` and ``export``: tests/test_sweep.py, test_export.py.)"""

from __future__ import annotations

import json
import os
import signal
import sys

import cloudpickle
import pytest

from sessions.analysis.parallel import Engine, ParallelError, Task, check_jobs, worker_cache
from tests.fixtures.array_recording import write_array_recording

cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _comparable(result) -> str:
    d = result.to_dict()
    for c in d["candidates"]:
        c.pop("seconds")
    d.pop("info")
    return json.dumps(d, sort_keys=True, default=str)


def test_calibrate_searches_on_two_workers_equal_the_serial_run(tmp_path):
    from sessions.analysis.evaluation.calibration import StreamSource, calibrate
    from sessions.sources.recorded import read_recordings as read_streams

    paths = [
        write_array_recording(
            tmp_path / f"{p}.npz", seed=11 + k, participant=p, rows=6, cols=6, rate_hz=20.0, touches_per_class=6
        )
        for k, p in enumerate(("p1", "p2", "p3"))
    ]
    serial = calibrate(read_streams([str(p) for p in paths]), n_trials=3, seed=4)
    par = calibrate(
        read_streams([str(p) for p in paths]),
        n_trials=3,
        seed=4,
        engine=Engine(jobs=2),
        source=StreamSource(tuple(str(p) for p in paths)),
    )
    assert len(par.searches) == 3 and par.final is not None
    assert _comparable(par) == _comparable(serial)
    assert par.info["segmentations"] >= serial.info["segmentations"]  # each worker segments on its own copy


def _die():
    os.kill(os.getpid(), signal.SIGKILL)


def _square(x):
    return x * x


def test_results_come_back_in_task_order_and_a_task_that_always_kills_its_worker_is_an_error():
    tasks = [Task(f"t{i}", _square, (i,), cost=i) for i in range(6)]
    for engine in (Engine(), Engine(jobs=2)):
        assert [r.value for r in engine.map(tasks)] == [i * i for i in range(6)]
    with pytest.raises(ParallelError, match="died 3 times while running task"):
        Engine(jobs=2, retries=2).map([Task("killer", _die), Task("fine", _square, (3,))])


def test_worker_cache_loads_once_and_keeps_the_most_recent():
    loads = []
    for key in ("a", "a", "b", "c", "a"):
        worker_cache(("test", key), lambda: loads.append(key) or key, entries=2)
    assert loads == ["a", "b", "c", "a"]
    assert check_jobs("2") == 2 and check_jobs(-1) >= 1
