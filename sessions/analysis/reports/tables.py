"""Arrow tables of trials and contacts (the Parquet export), and cell formatting for text reports."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from typing import Any

from perception.constants import FEATURES, FEATURE_UNITS, TOUCH_CLASSES
from perception.events import unfloat

#: Trial columns in the Parquet table; values straight from the journal (plus session fields).
TRIAL_COLUMNS = (
    "session_id",
    "participant",
    "status",
    "segment",
    "trial",
    "threshold",
    "instructed",
    "decided",
    "emotion",
    "correct",
    "forced",
    "confidence",
    "contacts_used",
    "seconds",
    "t_start",
    "t",
    "seq_start",
    "seq_end",
    "t_wall",
)


def trials_table(records: Iterable[dict], status: str | None = None):
    """``pyarrow.Table``, one row per trial; ``seconds`` = ``t - t_start``, the rest as journalled."""
    import pyarrow as pa

    rows = list(records)
    cols: dict[str, list] = {c: [] for c in TRIAL_COLUMNS}
    for r in rows:
        for c in TRIAL_COLUMNS:
            if c == "seconds":
                cols[c].append(float(r["t"]) - float(r["t_start"]))
            elif c == "status":
                cols[c].append(r.get("status", status))
            elif c == "correct":
                # recomputed like sessions.analysis.reports.stats so the two exports agree
                ins, dec = r.get("instructed"), r.get("decided")
                cols[c].append(None if ins is None else bool(dec == ins and not r.get("forced")))
            else:
                cols[c].append(r.get(c))
    schema = pa.schema(
        [
            ("session_id", pa.string()),
            ("participant", pa.string()),
            ("status", pa.string()),
            ("segment", pa.int32()),
            ("trial", pa.int32()),
            ("threshold", pa.float64()),
            ("instructed", pa.string()),
            ("decided", pa.string()),
            ("emotion", pa.string()),
            ("correct", pa.bool_()),
            ("forced", pa.bool_()),
            ("confidence", pa.float64()),
            ("contacts_used", pa.int32()),
            ("seconds", pa.float64()),
            ("t_start", pa.float64()),
            ("t", pa.float64()),
            ("seq_start", pa.int64()),
            ("seq_end", pa.int64()),
            ("t_wall", pa.timestamp("us", tz="UTC")),
        ]
    )
    # the journal's t_wall is seconds since the Unix epoch: a timestamp column, not a float
    cols["t_wall"] = [None if v is None else int(round(float(v) * 1e6)) for v in cols["t_wall"]]
    post = {
        f"p_final_{c}": [(r.get("posteriors") or [[None] * len(TOUCH_CLASSES)])[-1][k] for r in rows]
        for k, c in enumerate(TOUCH_CLASSES)
    }
    table = pa.table(cols, schema=schema)
    for name, values in post.items():
        table = table.append_column(pa.field(name, pa.float64()), pa.array(values, pa.float64()))
    return table


#: Units and meaning of the Parquet columns (stored in the files' schema metadata, ``units``).
TRIAL_UNITS = {
    "threshold": "belief threshold (posterior probability, 0..1)",
    "confidence": "posterior of the decided class (0..1)",
    "contacts_used": "contacts",
    "seconds": "s of source time (t - t_start)",
    "t_start": "s, source clock",
    "t": "s, source clock (the trial end)",
    "t_wall": "UTC wall clock of the journal line",
    "seq_start": "skin frame sequence number",
    "seq_end": "skin frame sequence number",
    "correct": "decided == instructed and not forced (null: no instructed touch)",
    **{f"p_final_{c}": "final posterior (0..1)" for c in TOUCH_CLASSES},
}
CONTACT_UNITS = {
    "pressure": "normalised (0..1 of the 255 full scale of a *_comp taxel)",
    "duration": "s",
    "peak": "0..1",
    "area": "taxels",
    **{f: FEATURE_UNITS[f] for f in FEATURES if f not in ("pressure", "duration", "peak", "area")},
    "contact_t_start": "s, source clock",
    "contact_t_end": "s, source clock",
    "step": "contact number within the trial (1 = first)",
    **{f"p_{c}": "posterior after the contact (0..1)" for c in TOUCH_CLASSES},
}


def with_metadata(table, units: dict[str, str], provenance: dict[str, Any] | None):
    """``table`` with its schema metadata: ``units`` (JSON, column -> unit) and ``provenance`` (JSON)."""
    meta = dict(table.schema.metadata or {})
    meta[b"units"] = json.dumps({k: v for k, v in units.items() if k in table.column_names}).encode()
    if provenance is not None:
        meta[b"provenance"] = json.dumps(provenance, default=str).encode()
    return table.replace_schema_metadata(meta)


#: A contact's columns: its index and part, every feature (``perception.constants.FEATURES``, in order), its span.
CONTACT_FIELDS = ("index", "part", *FEATURES, "t_start", "t_end", "truncated")


def contacts_table(records: Iterable[dict]):
    """``pyarrow.Table``, one row per contact of every trial, with the posterior after that contact."""
    import pyarrow as pa

    out: dict[str, list] = {
        k: [] for k in ("session_id", "participant", "trial", "threshold", "instructed", "decided", "step")
    }
    out.update({f"contact_{f}" if f in ("index", "t_start", "t_end") else f: [] for f in CONTACT_FIELDS})
    post: dict[str, list] = {f"p_{c}": [] for c in TOUCH_CLASSES}
    for r in records:
        posteriors = r.get("posteriors") or []
        for step, c in enumerate(r.get("contacts") or [], start=1):
            for k in ("session_id", "participant", "trial", "threshold", "instructed", "decided"):
                out[k].append(r.get(k))
            out["step"].append(step)
            for f in CONTACT_FIELDS:
                # a non-finite feature is a JSON string in the journal ("NaN": a contact recorded before it existed)
                out[f"contact_{f}" if f in ("index", "t_start", "t_end") else f].append(unfloat(c.get(f)))
            p = posteriors[step - 1] if step - 1 < len(posteriors) else [None] * len(TOUCH_CLASSES)
            for k, cls in enumerate(TOUCH_CLASSES):
                post[f"p_{cls}"].append(p[k])
    types = {
        "session_id": pa.string(),
        "participant": pa.string(),
        "trial": pa.int32(),
        "threshold": pa.float64(),
        "instructed": pa.string(),
        "decided": pa.string(),
        "step": pa.int32(),
        "contact_index": pa.int64(),
        "part": pa.string(),
        "pressure": pa.float64(),
        "duration": pa.float64(),
        "peak": pa.float64(),
        "area": pa.int32(),
        "peaks": pa.int32(),
        **{
            f: pa.float64()
            for f in ("sustain", "area_mm2", "mean_area_mm2", "travel", "speed", "spread", "rise_time", "fall_time")
        },
        "contact_t_start": pa.float64(),
        "contact_t_end": pa.float64(),
        "truncated": pa.bool_(),
    }
    types.update({k: pa.float64() for k in post})
    out.update(post)
    return pa.table({k: pa.array(v, types[k]) for k, v in out.items()})


#: Columns holding a fraction 0..1, shown as a percentage.
FRACTION_COLUMNS = {
    "accuracy",
    "ci_low",
    "ci_high",
    "accuracy_decided",
    "paper_accuracy",
    "precision",
    "recall",
    "fraction",
    "replayed_accuracy",
    "recorded_accuracy",
    "accuracy_recorded",
    "accuracy_replayed",
}
#: Columns holding a difference of two fractions, shown in percentage points.
POINTS_COLUMNS = {"difference_vs_paper", "difference", "change"}

#: Human headers of the report tables (the CSV / JSON / Parquet keep the plain column names).
HEADERS: dict[str, str] = {
    "session_id": "session",
    "participant": "participant (pseudonym)",
    "status": "status",
    "trials_in_journal": "trials recorded",
    "threshold": "threshold",
    "trials": "trials",
    "correct": "correct",
    "accuracy": "accuracy",
    "ci_low": "95 % CI low",
    "ci_high": "95 % CI high",
    "decided": "decided",
    "forced": "forced",
    "accuracy_decided": "accuracy of decided",
    "paper_accuracy": "paper (real iCub)",
    "difference_vs_paper": "ours − paper (pp)",
    "class": "class",
    "precision": "precision",
    "recall": "recall",
    "contacts_mean": "contacts mean",
    "contacts_median": "contacts median",
    "contacts_max": "contacts max",
    "seconds_mean": "seconds mean",
    "seconds_sd": "seconds sd",
    "seconds_median": "seconds median",
    "seconds_max": "seconds max",
    "instructed": "instructed",
    "emotion": "emotion shown",
    "confidence": "confidence",
    "contacts_used": "contacts",
    "seconds": "seconds",
    "trial": "trial",
    "outcome": "outcome",
    "causes": "likely causes (audit)",
    "sessions": "sessions",
    "segment": "segment",
    "recorded_accuracy": "recorded accuracy",
    "replayed_accuracy": "replayed accuracy",
    "tp": "true positives",
    "fp": "false positives",
    "fn": "false negatives",
    "support": "instructed",
}


def header(column: str) -> str:
    return HEADERS.get(column, column.replace("_", " "))


#: Named cell styles of ``fmt`` (besides a format spec such as ``".2f"``).
STYLES = ("percent", "points", "threshold")


def fmt(value: Any, column: str = "", style: str | None = None) -> str:
    """A cell for a text table: fractions as %, differences of fractions in percentage points
    (``pp``), floats to 3 decimals, None as ``-``.

    ``style`` overrides what the column's name implies, for a number: ``"percent"`` (a fraction
    shown as %), ``"points"``, ``"threshold"`` or a format spec (``".2f"``); e.g. the columns of a
    table by threshold or by class, whose names say nothing of their values.
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)) and style is not None:
        value = float(value)
    if isinstance(value, float):
        if value != value:
            return "-"
        if style is None:
            style = (
                "percent"
                if column in FRACTION_COLUMNS
                else "points"
                if column in POINTS_COLUMNS
                else "threshold"
                if column == "threshold"
                else ".3f"
            )
        if style == "percent":
            return f"{100 * value:.1f} %"
        if style == "points":
            return f"{100 * value:+.1f} pp"
        if style == "threshold":
            return f"{value:g}"
        return format(value, style)
    return str(value)


def columns_of(rows: Sequence[dict], preferred: Sequence[str] | None = None) -> list[str]:
    cols = list(preferred or [])
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols
