"""The summary report of recorded sessions: ``build_report`` (the Markdown / HTML document: accuracy
vs the paper, confusion, per class, decision time, participants, speed-accuracy, every trial with
its audit causes, the model's feature space) and ``write_outputs`` (the summary in the requested
formats: summary.json, its CSV tables, the report). Written per session and pooled by ``export``,
for a what-if by ``replay`` and for a study by ``study.summary``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY, TOUCH_CLASSES

from .audit import audit_session
from .reports import plots
from .reports.provenance import add_provenance, provenance_of
from .reports.sections import SPEED_COLUMNS, add_speed_accuracy
from .reports.session_loader import SessionData
from .reports.stats import TrialArrays, is_flagged, target_thresholds
from .reports.writers import Report, relative_path, write_csv, write_json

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
    """Class means (K, 2) and covariances (K, 2, 2) over (pressure, duration), if the model has both
    and its Gaussians are on the features' own scale (a log-scale model's are not ellipses there:
    the plot then draws the contacts' own)."""
    if model is None or getattr(model, "transform", "none") != "none":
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
