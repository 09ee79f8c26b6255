"""``study sweep``: every session of a study replayed under every configuration (docs/STUDY.md).

A *configuration* is one touch model (``--model``, default each session's own), one adaptation
mode (``--adapt``, default as recorded) and one feature subset (``--features``, default the
model's); the sweep runs the product of the given options. Each configuration x session is the
replay ``touch-emotion replay SESSION --threshold ... --model ... --adapt ... --features ...``
would make, through the same functions (``sessions.analysis.replay``: ``replay_inputs``,
``configured_model``, ``replay_records``): its journal (``replays/<configuration>/<session>/
trials.jsonl``) is byte for byte the one of that plain replay.

A work unit (one session, a chunk of configurations): ``sweep_task``; the outputs from the task
results: ``sweep_report``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any
import dataclasses

from perception.errors import BadInputError, ConfigError
from perception.jsonfile import read_json_file, write_json_atomic
from perception.adaptation import ADAPT_MODES
from perception.decision import check_threshold
from recorder.folder import COLLECT, session_kind
from sessions.session.study_folder import load_study
from sessions.session.study_init import DERIVATIVES

from ..parallel import Engine, Task
from ..reports.formats import SWEEP_FORMATS
from .sweep_report import finish
from .sweep_task import VERSION, Configuration, sweep_task, task_file

SWEEP_FORMAT = "touch-emotion/sweep"
#: Tasks per worker the configurations are split into (when sessions alone do not fill the workers).
TASKS_PER_WORKER = 2


def configurations(models=None, adapts=None, features=None) -> list[Configuration]:
    """The product of the options (each a list; empty or None = the one default)."""
    from ..replay import parse_features  # the replay pulls in the session reader (MCAP); planning does not

    ms = [str(Path(m).resolve()) for m in models] if models else [None]
    for m in ms:
        if m is not None and not Path(m).is_file():
            raise ConfigError(f"--model: model file not found: {m}")
    modes = [a.strip() for x in (adapts or []) for a in str(x).split(",") if a.strip()] or [None]
    for a in modes:
        if a is not None and a not in ADAPT_MODES:
            raise ConfigError(f"--adapt must be a list of {', '.join(ADAPT_MODES)}, got {a!r}")
    fs = [parse_features(f) for f in features] if features else [None]
    out = list(dict.fromkeys(Configuration(m, a, f) for m, a, f in itertools.product(ms, dict.fromkeys(modes), fs)))
    return out


def config_ids(configs: list[Configuration]) -> list[str]:
    width = max(2, len(str(len(configs))))
    return [f"c{i + 1:0{width}d}" for i in range(len(configs))]


def session_key(root: Path, path: Path) -> str:
    """A file-name safe key of a session folder, from its path in the study (``sub-P01_ses-01``)."""
    rel = (
        path.resolve().relative_to(root.resolve()) if path.resolve().is_relative_to(root.resolve()) else Path(path.name)
    )
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in "_".join(rel.parts)) or "session"


@dataclass
class SweepPlan:
    """The sweep to run: its sessions (study entries), configurations and thresholds, where it goes."""

    study: Any  # sessions.session.study_folder.Study (collection sessions left out)
    configs: list[Configuration]
    thresholds: list[float] | None
    out: Path
    left_out: list[str]

    @property
    def ids(self) -> list[str]:
        return config_ids(self.configs)

    @property
    def store(self) -> Path:
        return self.out / "tasks"

    def keys(self) -> list[str]:
        return [session_key(self.study.root, e.path) for e in self.study.sessions]

    def header(self) -> dict[str, Any]:
        return {
            "format": SWEEP_FORMAT,
            "version": VERSION,
            "study": self.study.name,
            "thresholds": self.thresholds if self.thresholds else "recorded",
            "configurations": [{"id": i, **c.to_dict()} for i, c in zip(self.ids, self.configs)],
            "sessions": [
                {"key": k, "session_id": e.session_id, "participant": e.participant, "session": e.session}
                for k, e in zip(self.keys(), self.study.sessions)
            ],
        }

    def missing(self) -> dict[str, list[str]]:
        """session key -> ids of the configurations whose result is not on disk yet."""
        out = {}
        for k in self.keys():
            todo = [i for i in self.ids if not task_file(self.store, i, k).is_file()]
            if todo:
                out[k] = todo
        return out

    def tasks(self, workers: int = 1) -> list[Task]:
        """The unfinished work as tasks: one per session and chunk of configurations, the chunks
        as small as keep ``workers`` busy (about ``TASKS_PER_WORKER`` tasks each), never smaller."""
        missing = self.missing()
        if not missing:
            return []
        cfg = dict(zip(self.ids, self.configs))
        n_configs = max(len(v) for v in missing.values())
        chunks = max(1, min(n_configs, math.ceil(TASKS_PER_WORKER * max(1, workers) / len(missing))))
        tasks = []
        for e, k in zip(self.study.sessions, self.keys()):
            todo = missing.get(k)
            if not todo:
                continue
            size = math.ceil(len(todo) / chunks)
            mcap = e.path / "session.mcap"
            frames_cost = mcap.stat().st_size if mcap.is_file() else 1.0
            for j in range(0, len(todo), size):
                part = todo[j : j + size]
                # the segmentation (~ recording size) once, plus each configuration's replay
                tasks.append(
                    Task(
                        f"{k}-{part[0]}",
                        sweep_task,
                        (
                            str(e.path.resolve()),
                            k,
                            [(i, cfg[i].to_dict()) for i in part],
                            self.thresholds,
                            str(self.store),
                        ),
                        cost=frames_cost * (1.0 + len(part) / max(1, len(self.ids))),
                    )
                )
        return tasks


def plan_sweep(
    study_dir: str | Path, thresholds=None, models=None, adapts=None, features=None, out: str | Path | None = None
) -> SweepPlan:
    """Check the options and the study and lay out the sweep (nothing run yet). An ``out`` that
    holds another sweep (other sessions, configurations or thresholds) is refused, not overwritten."""
    ths = None
    if thresholds:
        try:
            ths = [float(t) for x in thresholds for t in str(x).split(",") if t.strip()]
        except ValueError:
            raise ConfigError(f"--threshold must be numbers, got {thresholds}") from None
        for th in ths:
            check_threshold(th)
    configs = configurations(models, adapts, features)
    study = load_study(study_dir)
    collected = [e.session_id for e in study.sessions if session_kind(e.metadata) == COLLECT]
    study = dataclasses.replace(study, sessions=tuple(e for e in study.sessions if e.session_id not in collected))
    if not study.sessions:
        raise BadInputError(f"{study.root}: no session to sweep (collection sessions decide nothing)")
    out_dir = Path(out) if out is not None else study.root / DERIVATIVES / "sweep"
    plan = SweepPlan(study, configs, ths, out_dir.resolve(), collected)
    keys = plan.keys()
    if len(set(keys)) != len(keys):
        raise ConfigError(f"{study.root}: two session folders give the same key; rename one")
    head = out_dir / "sweep.json"
    if head.is_file():
        old = read_json_file(head, "sweep manifest", ConfigError)
        mine = plan.header()
        if not isinstance(old, dict) or any(
            old.get(k) != mine[k] for k in ("format", "version", "thresholds", "configurations", "sessions")
        ):
            raise ConfigError(
                f"--out {out_dir} holds another sweep (other sessions, configurations or thresholds); "
                "choose a new folder, or run the same sweep to resume it"
            )
    elif out_dir.exists() and any(out_dir.iterdir()):
        raise ConfigError(f"--out {out_dir} exists, is not empty and holds no sweep.json; choose a new folder")
    return plan


def run_sweep(plan: SweepPlan, engine: Engine | None = None, formats=SWEEP_FORMATS) -> dict[str, Any]:
    """Run the unfinished tasks of ``plan`` on ``engine`` and write the table, report and manifest."""
    t0 = time.perf_counter()
    engine = engine or Engine()
    plan.out.mkdir(parents=True, exist_ok=True)
    head = plan.header()
    write_json_atomic(plan.out / "sweep.json", {**head, "status": "running"})
    before = sum(len(v) for v in plan.missing().values())
    total = len(plan.ids) * len(plan.keys())
    tasks = plan.tasks(engine.workers())
    results = engine.map(tasks)
    if plan.missing():
        raise BadInputError(
            f"{plan.out}: {sum(len(v) for v in plan.missing().values())} configuration x session "
            "result(s) missing after the run"
        )
    manifest = {
        **head,
        "status": "complete",
        "engine": {
            **engine.describe(),
            **{k: v for k, v in engine.last_run.items() if k in ("workers", "worker_deaths")},
        },
        "tasks": {
            "run": len(tasks),
            "pairs": total,
            "pairs_run": before,
            "pairs_reused": total - before,
            "per_task": [
                {
                    **r.stats(),
                    "written": r.value["written"],
                    "segment_seconds": r.value["segment_seconds"],
                    "replay_seconds": r.value["replay_seconds"],
                }
                for r in results
            ],
        },
        "left_out_collection_sessions": plan.left_out,
    }
    return finish(plan, manifest, formats, t0)
