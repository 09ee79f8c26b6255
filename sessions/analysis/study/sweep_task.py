"""``study sweep``'s work unit and the configuration it replays (``Configuration``).

Work units (``sweep_task``, run by ``sessions.analysis.parallel.Engine``): one session with a
chunk of the configurations. Segmenting the recorded frames is most of a replay's cost and does
not depend on the configuration, so a task segments its session once (``worker_cache``: a worker
that gets another chunk of the same session does not segment it again) and replays each of its
configurations on those contacts. The configurations are split into as many chunks as keep every
worker busy (about two tasks per worker); each configuration x session result is written as soon
as it is done, atomically (``perception.jsonfile.write_json_atomic``) to ``tasks/<configuration>/
<session>.json``, and a task skips the ones already there: a crash (or a killed worker) costs only
the configuration x session pairs that had not finished, and running the same sweep again resumes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.jsonfile import write_json_atomic

from ..parallel import worker_cache

TASK_FORMAT = "touch-emotion/sweep-task"
VERSION = 1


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


def _stamp(path: Path) -> tuple:
    """What invalidates a session's cached contacts: its files' sizes and modification times."""
    return tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(path.iterdir()) if p.is_file())


def _inputs(path: str):
    # the replay and the session reader (MCAP) in the worker that runs a task, not in the planner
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
    from ..replay import configured_model, replay_records  # in the worker only (as _inputs)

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
