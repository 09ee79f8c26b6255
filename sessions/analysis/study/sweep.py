"""``study sweep``: every session of a study replayed under every configuration (docs/STUDY.md).

A *configuration* is one touch model (``--model``, default each session's own), one adaptation
mode (``--adapt``, default as recorded) and one feature subset (``--features``, default the
model's); the sweep runs the product of the given options. Each configuration x session is the
replay ``touch-emotion replay SESSION --threshold ... --model ... --adapt ... --features ...``
would make, through the same functions (``sessions.analysis.replay``: ``replay_inputs``,
``configured_model``, ``replay_records``): its journal (``replays/<configuration>/<session>/
trials.jsonl``) is byte for byte the one of that plain replay.

Work units (``sweep_task``, run by ``sessions.analysis.parallel.Engine``): one session with a
chunk of the configurations. Segmenting the recorded frames is most of a replay's cost and does
not depend on the configuration, so a task segments its session once (``worker_cache``: a worker
that gets another chunk of the same session does not segment it again) and replays each of its
configurations on those contacts. The configurations are split into as many chunks as keep every
worker busy (about two tasks per worker); each configuration x session result is written as soon
as it is done, atomically (``perception.jsonfile.write_json_atomic``) to ``tasks/<configuration>/
<session>.json``, and a task skips the ones already there: a crash (or a killed worker) costs only
the configuration x session pairs that had not finished, and running the same sweep again resumes.

Outputs (``--out``, default ``<study>/derivatives/touch-emotion/sweep``): ``sweep.json`` (the
plan, the engine, per-task costs), ``sweep.csv`` / ``sweep.parquet`` (one row per configuration x
participant x session x threshold: accuracy with its 95 % Wilson interval, contacts per decision,
forced trials, decision time), ``configurations.csv`` and ``report.html`` (the speed-accuracy plot
per configuration and per participant).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.errors import BadInputError, ConfigError
from perception.jsonfile import read_json_file, write_json_atomic

from ..parallel import Engine, Task, worker_cache
from ..reports.formats import SWEEP_FORMATS
from ..reports.sections import SPEED_COLUMNS

SWEEP_FORMAT = "touch-emotion/sweep"
TASK_FORMAT = "touch-emotion/sweep-task"
VERSION = 1
#: Formats ``study sweep --format`` writes.
#: The tidy table's columns: the configuration and the session, then a speed-accuracy row's
#: (``reports.sections.SPEED_COLUMNS``: threshold, then its measures).
COLUMNS = ["configuration", "model", "adapt", "features", "participant", "session", "session_id", *SPEED_COLUMNS[1:]]
#: The measures of a speed-accuracy row, copied into a tidy row.
MEASURES = SPEED_COLUMNS[2:]
#: Tasks per worker the configurations are split into (when sessions alone do not fill the workers).
TASKS_PER_WORKER = 2


@dataclass(frozen=True)
class Configuration:
    """One replay setting of the sweep. ``model``: a model file (absolute), None = each session's own;
    ``adapt``: an adaptation mode (``perception.adaptation.ADAPT_MODES``), None = as recorded;
    ``features``: a feature subset (canonical order), None = the model's."""

    model: str | None = None
    adapt: str | None = None
    features: tuple[str, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model, "adapt": self.adapt, "features": list(self.features) if self.features else None}

    @classmethod
    def from_dict(cls, d: dict) -> "Configuration":
        return cls(d.get("model"), d.get("adapt"), tuple(d["features"]) if d.get("features") else None)

    def labels(self) -> dict[str, str]:
        return {
            "model": Path(self.model).name if self.model else "recorded",
            "adapt": self.adapt or "as recorded",
            "features": ",".join(self.features) if self.features else "model's",
        }

    def label(self) -> str:
        lab = self.labels()
        return f"{lab['model']} / adapt {lab['adapt']} / {lab['features']}"

    def replay_options(self) -> list[str]:
        """The ``touch-emotion replay`` options that make the same replay."""
        out = ["--model", self.model] if self.model else []
        out += ["--adapt", self.adapt] if self.adapt else []
        out += ["--features", ",".join(self.features)] if self.features else []
        return out


def configurations(models=None, adapts=None, features=None) -> list[Configuration]:
    """The product of the options (each a list; empty or None = the one default)."""
    from perception.adaptation import ADAPT_MODES

    from ..replay import parse_features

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


def _stamp(path: Path) -> tuple:
    """What invalidates a session's cached contacts: its files' sizes and modification times."""
    return tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(path.iterdir()) if p.is_file())


def _inputs(path: str):
    from ..replay import replay_inputs
    from ..reports.session_loader import load_session

    return replay_inputs(load_session(path))


def task_file(store: Path, cid: str, skey: str) -> Path:
    return Path(store) / cid / f"{skey}.json"


def sweep_task(
    session_path: str, skey: str, configs: list[tuple[str, dict]], thresholds: list[float] | None, store: str
) -> dict[str, Any]:
    """One work unit: a session's contacts (segmented once per worker) replayed under each of
    ``configs`` ((id, ``Configuration.to_dict()``)); each result written atomically to
    ``task_file(store, id, skey)`` unless it is already there. Returns what it did."""
    from ..replay import configured_model, replay_records

    t0 = time.perf_counter()
    todo = [(cid, c) for cid, c in configs if not task_file(Path(store), cid, skey).is_file()]
    waiting = {cid for cid, _ in todo}
    out: dict[str, Any] = {
        "session": skey,
        "written": [],
        "skipped": [cid for cid, _ in configs if cid not in waiting],
        "segment_seconds": 0.0,
        "replay_seconds": {},
    }
    if not todo:
        return out
    t_seg = time.perf_counter()
    inputs = worker_cache(("replay_inputs", session_path, _stamp(Path(session_path))), lambda: _inputs(session_path))
    out["segment_seconds"] = time.perf_counter() - t_seg
    s = inputs.session
    for cid, cd in todo:
        t1 = time.perf_counter()
        c = Configuration.from_dict(cd)
        model, info = configured_model(s, c.model, c.features)
        adapt = {"mode": c.adapt, "min_confidence": None, "strength": None} if c.adapt else None
        records, runs, adapt_meta = replay_records(inputs, model, thresholds, adapt, own_model=c.model is None)
        write_json_atomic(
            task_file(Path(store), cid, skey),
            {
                "format": TASK_FORMAT,
                "version": VERSION,
                "configuration": cid,
                "session": skey,
                "session_id": s.session_id,
                "participant": s.participant,
                "model": {**info, "features": list(model.features)},
                "adaptation": adapt_meta,
                "thresholds": runs,
                "records": records,
            },
        )
        out["written"].append(cid)
        out["replay_seconds"][cid] = time.perf_counter() - t1
    out["seconds"] = time.perf_counter() - t0
    return out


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
    import dataclasses

    from perception.decision import check_threshold
    from recorder.folder import COLLECT, session_kind
    from sessions.session.study_folder import load_study
    from sessions.session.study_init import DERIVATIVES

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


def table_rows(plan: SweepPlan) -> tuple[list[dict], list[dict]]:
    """(tidy rows: configuration x participant x session x threshold, every task file read back)."""
    from ..reports.stats import TrialArrays, speed_accuracy_rows

    rows, results = [], []
    for cid, c in zip(plan.ids, plan.configs):
        lab = c.labels()
        for e, k in zip(plan.study.sessions, plan.keys()):
            res = read_json_file(task_file(plan.store, cid, k), "sweep task result", BadInputError)
            results.append(res)
            participant = e.participant or res.get("participant")
            for r in speed_accuracy_rows(TrialArrays.from_records(res["records"])):
                if r["participant"] != "all":
                    continue
                rows.append(
                    {
                        "configuration": cid,
                        **lab,
                        "participant": participant,
                        "session": e.session or k,
                        "session_id": e.session_id,
                        **{x: r[x] for x in MEASURES},
                        "threshold": r["threshold"],
                    }
                )
    return [{c: r.get(c) for c in COLUMNS} for r in rows], results


def write_journals(plan: SweepPlan, results: list[dict]) -> list[Path]:
    """Each configuration x session's journal, by the live session's writer (as ``replay`` writes it)."""
    from recorder.folder import JOURNAL
    from recorder.journal import TrialJournal

    files = []
    for res in results:
        path = plan.out / "replays" / res["configuration"] / res["session"] / JOURNAL
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)  # rebuilt from the task result, never appended twice
        journal = TrialJournal(path)
        try:
            for r in res["records"]:
                journal.append(r)
        finally:
            journal.close()
        files.append(path)
    return files


def pooled_rows(plan: SweepPlan, results: list[dict]) -> list[dict]:
    """``stats.speed_accuracy_rows`` per configuration over every session (pooled + per participant),
    with the configuration's id and label."""
    from ..reports.stats import TrialArrays, speed_accuracy_rows

    labels = {i: f"{i}: {c.label()}" for i, c in zip(plan.ids, plan.configs)}
    participant = {k: e.participant for e, k in zip(plan.study.sessions, plan.keys())}
    rows = []
    for cid in plan.ids:
        recs = [
            dict(r, participant=participant.get(res["session"]) or r.get("participant"))
            for res in results
            if res["configuration"] == cid
            for r in res["records"]
        ]
        for r in speed_accuracy_rows(TrialArrays.from_records(recs)):
            rows.append({"configuration": labels[cid], **r})
    return rows


def build_report(plan: SweepPlan, rows: list[dict], pooled: list[dict], manifest: dict):
    """The HTML report: configurations, the pooled table, the speed-accuracy plot per configuration
    and per participant (``reports.plots.speed_accuracy_png``)."""
    from ..reports import plots
    from ..reports.writers import Report

    n_s, n_c = len(plan.study.sessions), len(plan.configs)
    rep = Report(f"Sweep of study {plan.study.name}: {n_s} sessions x {n_c} configurations")
    th = "each trial's recorded threshold" if not plan.thresholds else ", ".join(f"{t:g}" for t in plan.thresholds)
    rep.para(
        f"Every session replayed over its recorded raw frames (the recorded trial boundaries and instructed "
        f"touches) under each configuration at {th}, exactly as `touch-emotion replay` does (each "
        "configuration x session's journal is in replays/). Accuracy counts a forced (undecided) trial as "
        "incorrect; intervals are 95 % Wilson score intervals; contacts and seconds are the expected cost "
        "of a trial over every instructed trial, forced ones included."
    )
    if plan.left_out:
        rep.warn(f"collection sessions left out (they decide nothing): {', '.join(plan.left_out)}")
    rep.table(
        "Configurations",
        [
            {
                "configuration": i,
                **c.labels(),
                "replay options": " ".join(Path(o).name if o == c.model else o for o in c.replay_options()) or "(none)",
            }
            for i, c in zip(plan.ids, plan.configs)
        ],
        raw_headers=True,
    )
    eng = manifest["engine"]
    rep.para(
        f"Run by {eng['backend']}"
        + (f" ({eng.get('jobs') or eng.get('workers')} workers)" if eng["backend"] != "serial" else "")
        + f": {manifest['tasks']['run']} task(s) this time, {manifest['tasks']['pairs_reused']} configuration x "
        f"session result(s) reused from an earlier run; {manifest['seconds']:.1f} s."
    )
    rep.heading("Speed-accuracy per configuration")
    all_rows = [r for r in pooled if r["participant"] == "all"]
    rep.table("Pooled over the sessions, per configuration and threshold", all_rows, ["configuration"] + SPEED_COLUMNS)

    def short(rows):  # the plots' legends name a configuration by its id (the table above has the rest)
        return [dict(r, configuration=r["configuration"].split(":")[0]) for r in rows]

    rep.image(
        "Every configuration, pooled",
        plots.speed_accuracy_png(short(all_rows), series_key="configuration", title="Speed-accuracy, pooled"),
        "speed_accuracy_all.png",
    )
    for cid, c in zip(plan.ids, plan.configs):
        mine = [r for r in pooled if r["configuration"].startswith(f"{cid}:")]
        rep.image(f"{cid}: {c.label()}", plots.speed_accuracy_png(mine, title=f"{cid}"), f"speed_accuracy_{cid}.png")
    rep.heading("Speed-accuracy per participant")
    people = sorted({r["participant"] for r in pooled if r["participant"] != "all"}, key=str)
    if not people:  # one participant: the pooled rows are theirs
        people = sorted({str(r["participant"]) for r in rows}, key=str)
    for p in people:
        mine = [dict(r, participant="all") for r in pooled if r["participant"] == p] or [
            dict(r, participant="all") for r in pooled if r["participant"] == "all"
        ]
        rep.image(
            f"Participant {p}: every configuration",
            plots.speed_accuracy_png(short(mine), series_key="configuration", title=f"Participant {p}"),
            f"speed_accuracy_{p}.png",
        )
    rep.table("Every configuration x participant x session x threshold", rows, COLUMNS)
    return rep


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


def finish(plan: SweepPlan, manifest: dict, formats, t0: float) -> dict[str, Any]:
    """The outputs from the task files on disk (whoever wrote them)."""
    from ..reports.writers import relative_path, write_csv, write_html, write_parquet

    rows, results = table_rows(plan)
    journals = write_journals(plan, results)
    files: list[Path] = []
    write_csv(
        plan.out / "configurations.csv",
        [{"configuration": i, **c.to_dict(), "label": c.label()} for i, c in zip(plan.ids, plan.configs)],
    )
    files.append(plan.out / "configurations.csv")
    if "csv" in formats:
        files.append(write_csv(plan.out / "sweep.csv", rows, COLUMNS))
    if "parquet" in formats:
        import pyarrow as pa

        files.append(write_parquet(plan.out / "sweep.parquet", pa.Table.from_pylist(rows)))
    manifest["seconds"] = time.perf_counter() - t0
    if "html" in formats:
        files.append(
            write_html(plan.out / "report.html", build_report(plan, rows, pooled_rows(plan, results), manifest))
        )
    manifest["files"] = [relative_path(f, plan.out) for f in files] + ["replays/", "tasks/"]
    manifest["journals"] = len(journals)
    manifest["rows"] = len(rows)
    write_json_atomic(plan.out / "sweep.json", manifest)
    return manifest
