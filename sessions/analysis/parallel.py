"""The one parallel engine of the study-scale commands (``study sweep``, ``export``, ``study summary``,
``calibrate``): joblib's loky processes on this machine (``--jobs N``) or a Dask cluster
(``--dask tcp://HOST:PORT``, ``dask.distributed``), never a pool of our own.

A unit of work is a ``Task``: a module-level function, its arguments, a key and a relative cost.
Tasks are dispatched most expensive first (longest-processing-time first keeps the last worker
from finishing long after the others) and come back in the order they were given, each with what
it cost where it ran (``TaskResult``: wall and CPU seconds, the worker process's peak RSS, which
worker). ``jobs=1`` without ``dask`` runs every task in this process, in order: the serial
reference the parallel runs are compared with.

Crashes: on Dask a worker that dies (SIGKILL, out of memory) loses only the task it was running;
the scheduler runs that task again on another worker. A loky pool that loses a worker is broken
as a whole (joblib raises ``TerminatedWorkerError``): the engine keeps every result that came back
and runs the unfinished tasks again on a new pool, at most ``retries`` times. A task that writes
its own result to disk (``study sweep``: one file per configuration x session, written atomically)
therefore loses, on any crash, only what had not finished.

Data read once per worker: ``worker_cache`` keeps what a task loaded (a session's segmented
contacts) in the worker process for the next task that needs it, at most ``WORKER_CACHE_ENTRIES``
entries (least recently used out first), so a worker's memory is bounded by a few sessions.
"""

from __future__ import annotations

import os
import resource
import socket
import time
from collections import OrderedDict
from contextlib import contextmanager
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any
from concurrent.futures import as_completed

from perception.errors import ConfigError, TouchEmotionError

#: Entries ``worker_cache`` keeps per process (each a session's contacts: a few MB).
WORKER_CACHE_ENTRIES = 2
#: How often a task whose worker died is run again before the engine gives up.
DEFAULT_RETRIES = 2
#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT_S = 30.0


class ParallelError(TouchEmotionError):
    """The engine could not run the tasks (a scheduler that does not answer, workers that keep dying)."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args)`` in a worker.

    Attributes:
        key: unique among the tasks of one run, file-name safe (results, logs).
        fn: a module-level function (pickled by reference: the workers import its module).
        args: its positional arguments (pickled; keep them small: paths, settings).
        cost: relative cost (e.g. frames x configurations); tasks start most expensive first.
    """

    key: str
    fn: Callable[..., Any]
    args: tuple = ()
    cost: float = 1.0


@dataclass
class TaskResult:
    """What a task returned and what it cost where it ran.

    Attributes:
        key: the task's key.
        value: what ``fn`` returned.
        seconds: wall time of the task in its worker (s).
        cpu_seconds: CPU time of the worker process during the task (s).
        peak_rss_mb: the worker process's peak resident memory so far (MB, ``getrusage``).
        worker: ``host:pid`` of the process that ran it.
        attempts: 1, or more when its worker died and it was run again.
    """

    key: str
    value: Any
    seconds: float
    cpu_seconds: float
    peak_rss_mb: float
    worker: str
    attempts: int = 1

    def stats(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            "peak_rss_mb": self.peak_rss_mb,
            "worker": self.worker,
            "attempts": self.attempts,
        }


def peak_rss_mb() -> float:
    """This process's peak resident set size, MB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _execute(fn: Callable[..., Any], args: tuple, key: str) -> TaskResult:
    """Run one task and measure it (in the worker)."""
    t0, c0 = time.perf_counter(), time.process_time()
    value = fn(*args)
    return TaskResult(
        key,
        value,
        time.perf_counter() - t0,
        time.process_time() - c0,
        peak_rss_mb(),
        f"{socket.gethostname()}:{os.getpid()}",
    )


def _execute_shared(fn: Callable[..., Any], shared: Any, args: tuple, key: str) -> TaskResult:
    """``_execute`` with the scattered ``shared`` object first (Dask resolves it on the worker)."""
    return _execute(fn, (shared, *args), key)


_CACHE: OrderedDict[Any, Any] = OrderedDict()


def worker_cache(key: Any, load: Callable[[], Any], entries: int = WORKER_CACHE_ENTRIES) -> Any:
    """``load()`` once per worker process for ``key`` (hashable; include what invalidates it, e.g.
    file sizes and mtimes); the ``entries`` most recently used stay."""
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    value = load()
    _CACHE[key] = value
    while len(_CACHE) > max(1, entries):
        _CACHE.popitem(last=False)
    return value


def check_jobs(jobs: Any, option: str = "--jobs") -> int:
    """``--jobs N`` as an int >= 1 (``-1``: every core, joblib's convention)."""
    try:
        n = int(jobs)
    except (TypeError, ValueError):
        raise ConfigError(f"{option} must be a whole number, got {jobs!r}") from None
    if n == -1:
        return os.cpu_count() or 1
    if n < 1:
        raise ConfigError(f"{option} must be at least 1 (or -1 for every core), got {jobs}")
    return n


def check_dask_address(address: str | None) -> str | None:
    """``--dask tcp://HOST:PORT`` (a scheduler's address) or None."""
    if address is None:
        return None
    a = str(address).strip()
    if "://" not in a or not a.split("://", 1)[1]:
        raise ConfigError(f"--dask must be a scheduler address such as tcp://HOST:8786, got {address!r}")
    return a


@dataclass
class Engine:
    """Runs ``Task`` lists serially, on loky processes (``jobs``) or on a Dask cluster (``dask``).

    Args:
        jobs: local worker processes (1: this process, in order). Ignored with ``dask``.
        dask: a ``dask.distributed`` scheduler address (``tcp://HOST:PORT``), or a
            ``distributed.Client`` already connected.
        retries: how often the unfinished tasks are run again after a worker died (loky); on Dask
            the scheduler's own ``distributed.scheduler.allowed-failures`` applies.
    """

    jobs: int = 1
    dask: Any = None
    retries: int = DEFAULT_RETRIES
    last_run: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def backend(self) -> str:
        return "dask" if self.dask is not None else ("loky" if self.jobs > 1 else "serial")

    def describe(self) -> dict[str, Any]:
        """What ran the tasks, for manifests: backend, workers, library versions."""
        out: dict[str, Any] = {"backend": self.backend}
        if self.backend == "loky":
            import joblib

            out.update(jobs=self.jobs, joblib=joblib.__version__)
        elif self.backend == "dask":
            import distributed

            out.update(
                scheduler=self.dask if isinstance(self.dask, str) else self.dask.scheduler.address,
                distributed=distributed.__version__,
            )
        return out

    def workers(self) -> int:
        """How many tasks run at once: 1, ``jobs``, or the Dask cluster's worker count now."""
        if self.backend != "dask":
            return self.jobs if self.backend == "loky" else 1
        with self._client() as (client, _own):
            return max(1, len(client.scheduler_info().get("workers", {})))

    @contextmanager
    def _client(self):
        from distributed import Client

        if not isinstance(self.dask, str):
            yield self.dask, False
            return
        try:
            client = Client(self.dask, timeout=DASK_CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ParallelError(
                f"--dask {self.dask}: no Dask scheduler answered ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0] if str(exc) else 'timeout'})"
            ) from None
        try:
            yield client, True
        finally:
            client.close()

    def map(self, tasks: Sequence[Task], shared: Any = None) -> list[TaskResult]:
        """Every task's ``TaskResult``, in the order of ``tasks``.

        ``shared``: one object every task needs (e.g. labelled streams), passed as each ``fn``'s first
        argument: the very object in this process; pickled with each task on loky (its numpy arrays
        memory-mapped by joblib); sent once to every Dask worker (``Client.scatter(broadcast=True)``).
        """
        keys = [t.key for t in tasks]
        if len(set(keys)) != len(keys):
            raise ValueError("task keys must be unique")
        done = {r.key: r for r in self.imap(tasks, shared)}
        return [done[k] for k in keys]

    def imap(self, tasks: Sequence[Task], shared: Any = None) -> Iterator[TaskResult]:
        """``TaskResult``s as they finish (serial: in order); ``shared`` as in ``map``."""
        t0 = time.perf_counter()
        tasks = list(tasks)
        if shared is not None and self.backend != "dask":
            tasks = [Task(t.key, t.fn, (shared, *t.args), t.cost) for t in tasks]
        self.last_run = {"tasks": len(tasks), **self.describe()}
        if not tasks:
            return
        if self.backend == "serial" or (self.backend == "loky" and len(tasks) == 1):
            for t in tasks:
                yield _execute(t.fn, t.args, t.key)
        elif self.backend == "loky":
            yield from self._loky(tasks)
        else:
            yield from self._dask(tasks, shared)
        self.last_run["seconds"] = time.perf_counter() - t0

    def _loky(self, tasks: list[Task]) -> Iterator[TaskResult]:
        from joblib.externals.loky import get_reusable_executor
        from joblib.externals.loky.process_executor import BrokenProcessPool

        pending = sorted(tasks, key=lambda t: -t.cost)
        attempts = dict.fromkeys((t.key for t in tasks), 0)
        while pending:
            for t in pending:
                attempts[t.key] += 1
            finished: set[str] = set()
            broken: BaseException | None = None
            # joblib's loky executor (a new one after a broken one); each task submitted alone, so a
            # dead worker takes only what was running with it; the queue is in cost order
            executor = get_reusable_executor(max_workers=min(self.jobs, len(pending)))
            futures = [executor.submit(_execute, t.fn, t.args, t.key) for t in pending]
            for fut in as_completed(futures):
                try:
                    r = fut.result()
                except BrokenProcessPool as exc:  # TerminatedWorkerError: a worker died
                    broken = exc
                    continue
                r.attempts = attempts[r.key]
                finished.add(r.key)
                yield r
            pending = [t for t in pending if t.key not in finished]
            if broken is not None:
                over = [t.key for t in pending if attempts[t.key] > self.retries]
                if over:
                    raise ParallelError(
                        f"a worker process died {attempts[over[0]]} times while running task "
                        f"{over[0]} (and {len(over) - 1} other(s)); last: "
                        f"{str(broken).splitlines()[0]}"
                    ) from None
                self.last_run["worker_deaths"] = self.last_run.get("worker_deaths", 0) + 1

    def _dask(self, tasks: list[Task], shared: Any = None) -> Iterator[TaskResult]:
        from distributed import as_completed

        with self._client() as (client, _own):
            self.last_run["workers"] = len(client.scheduler_info().get("workers", {}))
            data = client.scatter(shared, broadcast=True, hash=False) if shared is not None else None
            # pure=False: a task's result is never shared with an equal-looking one; priority: cost first
            stamp = f"{os.getpid()}-{time.monotonic_ns()}"
            futures = [
                client.submit(
                    _execute, t.fn, t.args, t.key, key=f"touch-emotion-{t.key}-{stamp}", pure=False, priority=t.cost
                )
                if data is None
                else client.submit(
                    _execute_shared,
                    t.fn,
                    data,
                    t.args,
                    t.key,
                    key=f"touch-emotion-{t.key}-{stamp}",
                    pure=False,
                    priority=t.cost,
                )
                for t in tasks
            ]
            for fut in as_completed(futures):
                yield fut.result()


def engine_from_args(args) -> Engine:
    """The engine of a command's ``--jobs`` / ``--dask`` options (``add_engine_arguments``)."""
    dask = check_dask_address(getattr(args, "dask", None))
    return Engine(jobs=check_jobs(getattr(args, "jobs", None) or 1), dask=dask)


def add_engine_arguments(parser, default_jobs: int = 1) -> None:
    """``--jobs N`` and ``--dask tcp://HOST:PORT`` (mutually exclusive)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument(
        "--jobs",
        default=default_jobs,
        metavar="N",
        help=f"local worker processes (joblib/loky; -1: every core; default {default_jobs})",
    )
    g.add_argument(
        "--dask",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the tasks on this Dask scheduler's workers instead (dask.distributed)",
    )
