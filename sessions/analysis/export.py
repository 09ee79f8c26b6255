"""Export recorded sessions: per-session and pooled summaries in CSV, JSON, Markdown, HTML, Parquet.

``export_sessions(paths, out)`` reads every session folder through the recorder's reader (in
parallel on ``sessions.analysis.parallel.Engine``'s workers when given one: ``--jobs N`` loky
processes or ``--dask`` a cluster), writes each session's outputs to
``<out>/<session_id>/`` and the pooled ones to ``<out>/pooled/``, one Parquet file of trials and
one of contacts per session under ``<out>/parquet/{trials,contacts}/`` (a directory that
pyarrow/polars/DuckDB read as one data set), and ``<out>/manifest.json`` listing what was written.
An interrupted or aborted session is exported with the trials it holds and marked as such.

A collection session (``touch-emotion collect``: labelled touches, nothing decided) gets what was
collected instead of accuracy (``sessions.analysis.collection``: touches and contacts per class,
windows, feature ranges); its trials stay out of the pooled accuracy and of the Parquet trial data
set, and several of them are pooled in ``<out>/pooled-collection/``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.errors import ConfigError, RecordingError
from recorder.folder import COLLECT, JOURNAL, read_session_json

from .agreement import agreement_tables, pool_agreement, session_agreement, write_agreement
from .collection import write_collection
from .parallel import Engine, Task
from .reports.formats import EXPORT_FORMATS
from .reports.provenance import provenance_of
from .reports.session_loader import check_session_dir, load_session
from .reports.stats import summarise
from .reports.tables import CONTACT_UNITS, TRIAL_UNITS, contacts_table, trials_table, with_metadata
from .reports.writers import relative_path, write_json, write_parquet
from .summary_report import audit_causes, session_info, write_outputs


@dataclass
class SessionExport:
    """What one worker sends back: the session block, its records and the files it wrote."""

    info: dict[str, Any]
    records: list[dict]
    files: list[str]
    seconds: float


def export_one(
    path: str | Path,
    out_dir: str | Path,
    formats: Sequence[str] = EXPORT_FORMATS,
    plots_enabled: bool = True,
    target_accuracy: float | None = None,
) -> SessionExport:
    """Export one session into ``out_dir`` (created); safe to run in a worker process."""
    t0 = time.perf_counter()
    s = load_session(path)
    out = Path(out_dir)
    info = session_info(s, out)
    records = [dict(r, status=s.status) for r in s.trials]
    if s.collection:
        files = write_collection(out, f"Collection session {s.session_id}", records, [info], formats, plots_enabled)
        return SessionExport(info, records, files, time.perf_counter() - t0)
    summary = summarise(records)
    reports = "md" in formats or "html" in formats
    labelled = session_agreement(s.path, s.trials, s.reader)  # a free session's labels (annotated or live)
    first = []
    if labelled is not None:
        info["agreement"] = labelled[0].summary()
        first = agreement_tables(*labelled)
    # the session's own model to draw (recorder.SessionReader.model), None when it is nowhere
    recorded = s.reader.model(missing_ok=True) if plots_enabled and reports and s.reader is not None else None
    model = None if recorded is None else recorded.model
    causes = audit_causes(s) if reports else None
    files = write_outputs(
        out,
        f"Session {s.session_id}",
        summary,
        records,
        [info],
        formats,
        model,
        plots_enabled,
        causes,
        per_trial=True,
        first=first,
        target_accuracy=target_accuracy,
    )
    if labelled is not None:
        files += write_agreement(out, *labelled, formats)
    if "parquet" in formats:
        root = out.parent / "parquet"
        prov = provenance_of([info])
        files.append(
            str(
                write_parquet(
                    root / "trials" / f"{out.name}.parquet",
                    with_metadata(trials_table(records, s.status), TRIAL_UNITS, prov),
                )
            )
        )
        files.append(
            str(
                write_parquet(
                    root / "contacts" / f"{out.name}.parquet",
                    with_metadata(contacts_table(records), CONTACT_UNITS, prov),
                )
            )
        )
    return SessionExport(info, records, files, time.perf_counter() - t0)


def _unique_names(sessions: Sequence[Path]) -> list[str]:
    """Output folder name per session: its session id (from session.json), de-duplicated."""
    names, seen = [], {}
    for p in sessions:
        try:
            sid = str((read_session_json(p) or {}).get("session_id") or p.name)
        except (RecordingError, AttributeError):  # unreadable, or not a JSON object
            sid = p.name
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in sid) or "session"
        n = seen.get(safe, 0)
        seen[safe] = n + 1
        names.append(safe if n == 0 else f"{safe}-{n + 1}")
    return names


PLOTS = ("all", "pooled", "none")


def _size(d: Path) -> float:
    j = d / JOURNAL
    return float(j.stat().st_size) if j.is_file() else 1.0


def export_sessions(
    paths: Sequence[str | Path],
    out: str | Path,
    formats: Sequence[str] = EXPORT_FORMATS,
    engine: Engine | None = None,
    pooled: bool | None = None,
    plots: str = "all",
    target_accuracy: float | None = None,
) -> dict[str, Any]:
    """Export many sessions (one task each on ``engine``, default this process) plus a pooled summary.

    Every path is checked before any work starts (a bad one stops the export with a one-line
    error). ``pooled`` defaults to True when there is more than one session. ``plots``: PNG plots
    in every report (``all``), only in the pooled one (``pooled``; plotting dominates the time
    per session) or ``none``. Returns the manifest written to ``<out>/manifest.json``.
    """
    if plots not in PLOTS:
        raise ConfigError(f"plots must be one of {', '.join(PLOTS)}, not {plots!r}")
    t0 = time.perf_counter()
    dirs = [check_session_dir(p).resolve() for p in paths]
    if not dirs:
        raise ConfigError("no session folder given")
    out = Path(out).resolve()
    for d in dirs:
        if out == d or d in out.parents:
            raise ConfigError(f"--out {out} is inside the session folder {d}; choose a folder outside it")
    out.mkdir(parents=True, exist_ok=True)
    names = _unique_names(dirs)
    engine = engine or Engine()
    if target_accuracy is not None and not 0.0 < float(target_accuracy) <= 1.0:
        raise ConfigError(f"--target-accuracy must be in (0, 1], got {target_accuracy}")
    jobs = [(d, out / n, tuple(formats), plots == "all", target_accuracy) for d, n in zip(dirs, names)]
    # a session's cost ~ its journal (plots and audit scale with the trials)
    tasks = [Task(n, export_one, j, cost=_size(d)) for j, n, d in zip(jobs, names, dirs)]
    results = [r.value for r in engine.map(tasks)]
    # a re-export into the same folder must not leave another export's sessions in the Parquet
    # data sets (a reader globbing parquet/trials/*.parquet would count them)
    written = {Path(f).resolve() for r in results for f in r.files}
    stale = []
    for sub in ("trials", "contacts"):
        for f in sorted((out / "parquet" / sub).glob("*.parquet")):
            if f.resolve() not in written:
                f.unlink()
                stale.append(relative_path(f, out))
    pooled = len(dirs) > 1 if pooled is None else pooled
    # paths relative to the manifest's own folder (the export moves as one folder)
    manifest: dict[str, Any] = {
        "out": out.name,
        "formats": list(formats),
        "workers": engine.workers(),
        "engine": engine.describe(),
        "plots": plots,
        "sessions": [],
    }
    for r, n, d in zip(results, names, dirs):
        manifest["sessions"].append(
            {
                **{
                    k: r.info[k]
                    for k in ("session_id", "participant", "status", "complete", "trials_in_journal", "kind")
                },
                "path": relative_path(d, out),
                "warnings": list(r.info["reconciliation"].get("warnings", [])),
                "folder": n,
                "files": [relative_path(f, out) for f in r.files],
                "seconds": r.seconds,
            }
        )
    runs = [r for r in results if r.info["kind"] != COLLECT]
    collections = [r for r in results if r.info["kind"] == COLLECT]
    if pooled and len(runs) > (0 if not collections else 1):  # one run beside collections: its own export says it
        records = [rec for r in runs for rec in r.records]
        summary = summarise(records)
        manifest["pooled"] = [
            relative_path(f, out)
            for f in write_outputs(
                out / "pooled",
                f"Pooled summary of {len(runs)} sessions",
                summary,
                records,
                [r.info for r in runs],
                formats,
                plots_enabled=plots != "none",
                target_accuracy=target_accuracy,
            )
        ]
    if pooled and len(collections) > 1:
        manifest["pooled_collection"] = [
            relative_path(f, out)
            for f in write_collection(
                out / "pooled-collection",
                f"Pooled summary of {len(collections)} collection sessions",
                [rec for r in collections for rec in r.records],
                [r.info for r in collections],
                formats,
                plots_enabled=plots != "none",
            )
        ]
    labelled = [r.info["agreement"] for r in runs if r.info.get("agreement")]
    if pooled and len(labelled) > 1:  # labelled free sessions: their agreement pooled
        manifest["pooled_agreement"] = pool_agreement(labelled)
        if "json" in formats:
            write_json(out / "pooled" / "agreement.json", manifest["pooled_agreement"])
    if stale:
        manifest["removed_stale_parquet"] = stale
    manifest["seconds"] = time.perf_counter() - t0
    write_json(out / "manifest.json", manifest)
    return manifest
