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

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY, TOUCH_CLASSES
from perception.errors import ConfigError, RecordingError
from recorder.folder import COLLECT, JOURNAL, read_session_json

from .agreement import agreement_tables, pool_agreement, session_agreement, write_agreement
from .audit import audit_session
from .collection import write_collection
from .parallel import Engine, Task
from .reports import plots
from .reports.formats import EXPORT_FORMATS
from .reports.provenance import add_provenance, provenance_of
from .reports.sections import SPEED_COLUMNS, add_speed_accuracy
from .reports.session_loader import SessionData, check_session_dir, load_session
from .reports.stats import TrialArrays, is_flagged, summarise, target_thresholds
from .reports.tables import CONTACT_UNITS, TRIAL_UNITS, contacts_table, trials_table, with_metadata
from .reports.writers import Report, relative_path, write_csv, write_json, write_parquet

#: Metadata keys copied into a summary's ``session`` block when present.
METADATA_KEYS = (
    "protocol",
    "thresholds",
    "model_hash",
    "model",
    "features",
    "source",
    "seed",
    "seeds",
    "software",
    "versions",
    "started",
    "ended",
    "segments",
    "t_start_wall",
    "t_end_wall",
    "sensation",
)

ACCURACY_COLUMNS = [
    "threshold",
    "trials",
    "correct",
    "accuracy",
    "ci_low",
    "ci_high",
    "decided",
    "forced",
    "accuracy_decided",
    "paper_accuracy",
    "difference_vs_paper",
]
DECISION_COLUMNS = [
    "threshold",
    "class",
    "trials",
    "decided",
    "forced",
    "contacts_mean",
    "contacts_median",
    "contacts_max",
    "seconds_mean",
    "seconds_sd",
    "seconds_median",
    "seconds_max",
]


def session_info(s: SessionData, base: str | Path | None = None) -> dict[str, Any]:
    """The ``session`` block of a summary: identity, status and the metadata a reader needs.

    ``path``: the session folder relative to ``base`` (the folder the report is written to, or a
    study's root), else its name; never an absolute path of this machine (docs/RELIABILITY.md)."""
    info = {
        "session_id": s.session_id,
        "path": relative_path(s.path, base),
        "participant": s.participant,
        "status": s.status,
        "complete": s.complete,
        "trials_in_journal": len(s.trials),
        "kind": s.kind,
        "notes": list(s.notes),
        "reconciliation": dict(s.reconciliation),
    }
    for k in METADATA_KEYS:
        if k in s.metadata:
            info[k] = s.metadata[k]
    return info


def _status_warning(status: str, n: int) -> str | None:
    if status == "completed":
        return None
    what = {
        "interrupted": "was interrupted (the recorder did not close it)",
        "aborted": "was aborted by the operator",
        "running": "is still open (or its recorder died without closing it)",
    }.get(status, f"has status {status!r}")
    return f"This session {what}; the figures cover the {n} trials it holds."


def _model_ellipses(model) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Class means (K, 2) and covariances (K, 2, 2) over (pressure, duration), if the model has both."""
    if model is None:
        return None, None
    try:
        feats = list(model.features)
        ix = [feats.index("pressure"), feats.index("duration")]
    except (AttributeError, ValueError):
        return None, None
    order = [list(model.classes).index(c) for c in TOUCH_CLASSES]
    means = np.asarray(model.means_)[order][:, ix]
    cov = np.asarray(model.covariances_)[order][:, ix][:, :, ix]
    return means, cov


TRIAL_COLUMNS = [
    "trial",
    "threshold",
    "instructed",
    "decided",
    "emotion",
    "outcome",
    "confidence",
    "contacts_used",
    "seconds",
    "causes",
]


def trial_rows(records: Sequence[dict], causes: dict[int, tuple[str, str]] | None = None) -> list[dict]:
    """One row per trial; misclassified and forced ones highlighted, with their audit causes."""
    rows = []
    for r in records:
        kind = is_flagged(r)
        if kind == "forced":
            outcome = "forced (undecided)"
        elif kind == "misclassified":
            outcome = "misclassified"
        else:
            outcome = "correct" if r.get("instructed") is not None else "decided (no ground truth)"
        why = (causes or {}).get(int(r["trial"]), ("", ""))[1] if kind else ""
        rows.append(
            {
                "trial": r.get("trial"),
                "threshold": r.get("threshold"),
                "instructed": r.get("instructed"),
                "decided": r.get("decided") or "undecided",
                "emotion": r.get("emotion"),
                "outcome": outcome,
                "confidence": r.get("confidence"),
                "contacts_used": r.get("contacts_used"),
                "seconds": float(r["t"]) - float(r["t_start"]) if r.get("t") is not None else None,
                "causes": why or ("-" if not kind else "no cause identified from the data"),
                "_class": kind or "",
            }
        )
    return rows


def audit_causes(s: SessionData) -> dict[int, tuple[str, str]]:
    """trial -> (kind, likely causes) of the session's flagged trials (``audit``)."""
    try:
        rep = audit_session(s)
    except Exception as e:  # the table is still written, without causes
        return {-1: ("", f"audit failed: {e}")}
    return {a.trial: (a.kind, "; ".join(c.text for c in a.causes)) for a in rep.audited}


def confusion_cell(count: int, fraction: float) -> str:
    """``n (p %)`` for a non-empty cell; an empty one is a dot, so the mistakes stand out."""
    if count == 0:
        return "·"
    return f"{count} ({100 * fraction:.0f} %)" if np.isfinite(fraction) else str(count)


def build_report(
    title: str,
    summary: dict,
    records: Sequence[dict],
    sessions: Sequence[dict],
    model=None,
    plots_enabled: bool = True,
    causes: dict[int, tuple[str, str]] | None = None,
    per_trial: bool = False,
    first: Sequence[tuple[str, str, list[dict], list[str], str]] = (),
) -> Report:
    """The document shared by the Markdown and HTML writers (``per_trial``: the per-trial table;
    ``first``: ``(heading, title, rows, columns, note)`` tables placed right after the provenance)."""
    rep = Report(title)
    add_provenance(rep, provenance_of(sessions))
    for heading, table_title, rows, columns, note in first:
        rep.heading(heading)
        rep.table(table_title, rows, columns, note=note)
    for s in sessions:
        w = _status_warning(s["status"], s["trials_in_journal"])
        if w:
            rep.warn(f"{s['session_id']}: {w}")
        for n in s.get("notes", []):
            rep.warn(f"{s['session_id']}: {n}")
    c = summary["counts"]
    rep.para(
        f"{c['trials']} trials ({c['instructed']} instructed, {c['decided']} decided, {c['forced']} forced "
        f"to end undecided, {c['correct']} correct) from {len(sessions)} session(s). Accuracy counts a forced "
        "trial as incorrect; intervals are 95 % Wilson score intervals. Paper (real iCub, real participants, "
        "both features): "
        + ", ".join(f"{100 * v:.1f} % at {k:g}" for k, v in sorted(PAPER_ROBOT_ACCURACY.items()))
        + "; differences from it are in percentage points (pp)."
    )
    rep.table(
        "Sessions",
        [{k: s.get(k) for k in ("session_id", "participant", "status", "trials_in_journal")} for s in sessions],
    )
    rep.heading("Accuracy per belief threshold")
    rep.table(
        "Accuracy",
        summary["accuracy"],
        ACCURACY_COLUMNS,
        note="ours − paper: our accuracy minus the paper's real-robot figure, in percentage points",
    )
    tr = TrialArrays.from_records(records)
    if plots_enabled and len(tr):
        rep.image("Accuracy vs belief threshold", plots.accuracy_png(summary["accuracy"]), "accuracy.png")
    rep.heading("Confusion matrices")
    for key, m in summary["confusion_matrices"].items():
        counts, frac = np.array(m["counts"]), np.array(m["fraction"], dtype=float)
        rows = []
        for i, cls in enumerate(m["rows"]):
            row = {"instructed": cls}
            for j, col in enumerate(m["columns"]):
                row[col] = confusion_cell(int(counts[i, j]), frac[i, j])
            rows.append(row)
        rep.table(
            f"Threshold {key}: trials (share of the instructed row); columns: decided",
            rows,
            ["instructed"] + m["columns"],
            raw_headers=True,
        )
        if plots_enabled:
            rep.image(
                f"Confusion matrix at threshold {key}",
                plots.confusion_png(counts, 100.0 * frac, m["threshold"]),
                f"confusion_{key}.png",
            )
    rep.heading("Precision and recall per class")
    rep.table("Per class", summary["per_class"])
    rep.heading("Decision time")
    rep.table("Decision time (decided trials)", summary["decision_time"], DECISION_COLUMNS)
    if plots_enabled and len(tr):
        rep.image(
            "Decision-time distributions",
            plots.decision_time_png(tr.threshold, tr.instructed, tr.forced, tr.contacts_used.astype(float), tr.seconds),
            "decision_time.png",
        )
    rep.heading("Participants")
    rep.table("Per participant", summary["participants"])
    if per_trial:
        rep.heading("Every trial")
        rep.para(
            "Misclassified trials are highlighted red, forced (undecided) ones yellow, each with the likely "
            "causes `touch-emotion audit` finds in the data."
        )
        rep.table("Trials", trial_rows(records, causes), TRIAL_COLUMNS)
    add_speed_accuracy(rep, summary.get("speed_accuracy") or [], summary.get("target"), plots_enabled)
    if plots_enabled:
        pr, du, ins = [], [], []
        for r in records:
            k = TOUCH_CLASSES.index(r["instructed"]) if r.get("instructed") in TOUCH_CLASSES else -1
            for ct in r.get("contacts") or []:
                if ct.get("pressure") is not None and ct.get("duration") is not None:
                    pr.append(float(ct["pressure"]))
                    du.append(float(ct["duration"]))
                    ins.append(k)
        if pr:
            means, cov = _model_ellipses(model)
            rep.heading("Feature space")
            rep.image(
                "Contacts in feature space",
                plots.feature_space_png(np.array(pr), np.array(du), np.array(ins), means, cov),
                "feature_space.png",
            )
    return rep


def write_outputs(
    out: Path,
    title: str,
    summary: dict,
    records: Sequence[dict],
    sessions: Sequence[dict],
    formats: Sequence[str],
    model=None,
    plots_enabled: bool = True,
    causes: dict[int, tuple[str, str]] | None = None,
    per_trial: bool = False,
    first: Sequence[tuple[str, str, list[dict], list[str], str]] = (),
    target_accuracy: float | None = None,
) -> list[str]:
    """Write one summary in the requested formats into ``out``; returns the files written.
    ``target_accuracy`` (0..1) adds, per participant and pooled, the threshold reaching it at the
    least expected seconds (``summary["target"]``)."""
    written: list[Path] = []
    if target_accuracy is not None:
        summary = {**summary, "target": target_thresholds(summary.get("speed_accuracy") or [], target_accuracy)}
    if "json" in formats:
        written.append(
            write_json(
                out / "summary.json", {"provenance": provenance_of(sessions), "sessions": list(sessions), **summary}
            )
        )
    if "csv" in formats:
        written.append(write_csv(out / "accuracy.csv", summary["accuracy"], ACCURACY_COLUMNS))
        written.append(write_csv(out / "confusion.csv", summary["confusion"]))
        written.append(write_csv(out / "per_class.csv", summary["per_class"]))
        written.append(write_csv(out / "decision_time.csv", summary["decision_time"]))
        written.append(write_csv(out / "participants.csv", summary["participants"]))
        written.append(write_csv(out / "speed_accuracy.csv", summary["speed_accuracy"], SPEED_COLUMNS))
        if summary.get("target"):
            written.append(write_csv(out / "target_threshold.csv", summary["target"]))
        written.append(
            write_csv(
                out / "sessions.csv",
                [{k: v for k, v in s.items() if not isinstance(v, (dict, list))} for s in sessions],
            )
        )
    if "md" in formats or "html" in formats:
        rep = build_report(title, summary, records, sessions, model, plots_enabled, causes, per_trial, first)
        written += rep.save(out, formats)
    return [str(p) for p in written]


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
