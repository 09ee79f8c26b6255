"""What collection sessions hold (``export`` of ``touch-emotion collect`` folders): a check before training.

A collection session records labelled touches and decides nothing, so an accuracy report would be
nonsense. Its export says instead, per instructed class: touches, touches without a contact or cut
at the time cap, contacts (per touch: mean and max), the labelled windows' lengths, and the range
(min / median / max) of each contact feature as the live sensation recorded it (the journal's
contacts; ``train --from`` segments the raw frames again with its own settings). One row per touch
too, and per participant for several sessions. ``notes`` are one-line findings a researcher should
see before ``train --from`` (a class without contacts cannot be fitted).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import TOUCH_CLASSES
from sessions.session.collection_counts import ordered_classes, touch_counts, trial_contacts

from .reports import plots
from .reports.provenance import add_provenance, provenance_of
from .reports.tables import contacts_table, trials_table
from .reports.writers import Report, write_csv, write_json, write_parquet

#: Contact features whose range is reported (journal contact fields).
RANGE_FEATURES = ("pressure", "duration", "peak", "area")
CLASS_COLUMNS = [
    "class",
    "touches",
    "without_contact",
    "time_cap",
    "contacts",
    "contacts_per_touch_mean",
    "contacts_per_touch_max",
    "window_s_mean",
    "window_s_min",
    "window_s_max",
] + [f"{f}_{s}" for f in RANGE_FEATURES for s in ("min", "median", "max")]
TOUCH_COLUMNS = [
    "session_id",
    "participant",
    "trial",
    "instructed",
    "contacts",
    "window_s",
    "time_cap",
    "pressure_mean",
    "duration_total",
    "parts",
]
PARTICIPANT_COLUMNS = ["participant", "class", "touches", "without_contact", "contacts", "contacts_per_touch_mean"]


def _window_s(r: dict) -> float | None:
    try:
        return float(r["t"]) - float(r["t_start"])
    except (KeyError, TypeError, ValueError):
        return None


def class_row(label: str, records: Sequence[dict]) -> dict[str, Any]:
    """The summary row of the touches ``records`` (one class, or all: ``label``)."""
    per_touch = np.array([len(trial_contacts(r)) for r in records], dtype=float)
    windows = np.array([w for w in (_window_s(r) for r in records) if w is not None], dtype=float)
    row: dict[str, Any] = {
        "class": label,
        **touch_counts(records),
        "contacts_per_touch_mean": float(per_touch.mean()) if len(per_touch) else None,
        "contacts_per_touch_max": int(per_touch.max()) if len(per_touch) else None,
        "window_s_mean": float(windows.mean()) if len(windows) else None,
        "window_s_min": float(windows.min()) if len(windows) else None,
        "window_s_max": float(windows.max()) if len(windows) else None,
    }
    for f in RANGE_FEATURES:
        v = np.array([float(c[f]) for r in records for c in trial_contacts(r) if c.get(f) is not None], dtype=float)
        for stat, fn in (("min", np.min), ("median", np.median), ("max", np.max)):
            row[f"{f}_{stat}"] = float(fn(v)) if len(v) else None
    return row


def touch_rows(records: Sequence[dict]) -> list[dict]:
    """One row per collected touch (trial): its contacts, window and summed features."""
    rows = []
    for r in records:
        cs = trial_contacts(r)
        rows.append(
            {
                "session_id": r.get("session_id"),
                "participant": r.get("participant"),
                "trial": r.get("trial"),
                "instructed": r.get("instructed"),
                "contacts": len(cs),
                "window_s": _window_s(r),
                "time_cap": bool(r.get("forced")),
                "pressure_mean": float(np.mean([c["pressure"] for c in cs])) if cs else None,
                "duration_total": float(sum(float(c["duration"]) for c in cs)) if cs else None,
                "parts": ",".join(sorted({str(c.get("part")) for c in cs})),
            }
        )
    return rows


def collection_summary(records: Sequence[dict]) -> dict[str, Any]:
    """Everything ``export`` writes of collection sessions' journal records (``trials.jsonl`` lines).

    Returns ``classes`` (one ``CLASS_COLUMNS`` row per instructed class, then ``all``), ``touches``
    (``TOUCH_COLUMNS``), ``participants`` (per participant and class) and ``notes`` (one line each).
    """
    records = [r for r in records if r.get("instructed") is not None]
    labels = ordered_classes(r["instructed"] for r in records)
    classes = [class_row(c, [r for r in records if r["instructed"] == c]) for c in labels]
    if records:
        classes.append(class_row("all", records))
    participants = []
    for who in sorted({str(r.get("participant")) for r in records}):
        mine = [r for r in records if str(r.get("participant")) == who]
        for c in ordered_classes(r["instructed"] for r in mine):
            row = class_row(c, [r for r in mine if r["instructed"] == c])
            participants.append({"participant": who, **{k: row[k] for k in PARTICIPANT_COLUMNS[1:]}})
    notes = []
    for row in classes[:-1]:
        if row["contacts"] == 0:
            notes.append(
                f"class {row['class']!r}: {row['touches']} touch(es) and no contact: train --from cannot fit it"
            )
        elif row["without_contact"]:
            notes.append(
                f"class {row['class']!r}: {row['without_contact']} of {row['touches']} touches have no contact "
                "(too light or too short for the sensation settings)"
            )
        if row["time_cap"]:
            notes.append(f"class {row['class']!r}: {row['time_cap']} touch window(s) ended at the time cap")
    missing = [c for c in TOUCH_CLASSES if c not in labels]
    if records and missing:
        notes.append(f"no touch of {', '.join(missing)}: a model trained on these sessions lacks that class")
    return {"classes": classes, "touches": touch_rows(records), "participants": participants, "notes": notes}


def write_collection(
    out: Path,
    title: str,
    records: Sequence[dict],
    sessions: Sequence[dict],
    formats: Sequence[str],
    plots_enabled: bool = True,
) -> list[str]:
    """Write the collection summary of ``records`` into ``out`` in ``formats``; returns the files.

    ``sessions``: the export's session blocks (``summary_report.session_info``), for the provenance.
    """
    summary = collection_summary(records)
    written: list[Path] = []
    if "json" in formats:
        written.append(
            write_json(
                out / "summary.json",
                {"provenance": provenance_of(sessions), "kind": "collect", "sessions": list(sessions), **summary},
            )
        )
    if "csv" in formats:
        written.append(write_csv(out / "collection.csv", summary["classes"], CLASS_COLUMNS))
        written.append(write_csv(out / "touches.csv", summary["touches"], TOUCH_COLUMNS))
        written.append(write_csv(out / "participants.csv", summary["participants"], PARTICIPANT_COLUMNS))
    if "parquet" in formats:  # in the folder, not the export's trial data set (these trials decided nothing)
        written.append(write_parquet(out / "touches.parquet", trials_table(records)))
        written.append(write_parquet(out / "contacts.parquet", contacts_table(records)))
    if "md" in formats or "html" in formats:
        rep = Report(title)
        add_provenance(rep, provenance_of(sessions))
        rep.para(
            "Collection sessions record labelled touches and decide nothing: no accuracy here. Train a model "
            "on them with `touch-emotion train --from`, estimate its accuracy with `touch-emotion evaluate "
            "--from`, or see how a model would decide these touches with `touch-emotion replay --model`."
        )
        for n in summary["notes"]:
            rep.warn(n)
        rep.table(
            "Sessions",
            [{k: s.get(k) for k in ("session_id", "participant", "status", "trials_in_journal")} for s in sessions],
        )
        rep.heading("Collected per class")
        rep.table(
            "Touches, contacts and feature ranges per instructed class",
            summary["classes"],
            CLASS_COLUMNS,
            note="features of the contacts as the live sensation recorded them (train --from segments the "
            "raw frames again with its own settings); window: the touch's labelled window, s",
        )
        if len({r["participant"] for r in summary["participants"]}) > 1:
            rep.heading("Participants")
            rep.table("Per participant and class", summary["participants"], PARTICIPANT_COLUMNS)
        pr, du, ins = [], [], []
        for r in records:
            for c in trial_contacts(r):
                if c.get("pressure") is not None and c.get("duration") is not None:
                    pr.append(float(c["pressure"]))
                    du.append(float(c["duration"]))
                    ins.append(TOUCH_CLASSES.index(r["instructed"]) if r.get("instructed") in TOUCH_CLASSES else -1)
        if plots_enabled and pr:
            rep.heading("Feature space")
            rep.image(
                "Collected contacts in feature space",
                plots.feature_space_png(np.array(pr), np.array(du), np.array(ins)),
                "feature_space.png",
            )
        rep.heading("Every touch")
        rep.table("Touches", summary["touches"], TOUCH_COLUMNS)
        written += rep.save(out, formats)
    return [str(p) for p in written]
