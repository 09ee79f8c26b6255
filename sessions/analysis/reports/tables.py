"""Arrow tables of trials and contacts (the Parquet export), and cell formatting for text reports."""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from perception.constants import TOUCH_CLASSES

#: Trial columns in the Parquet table; values straight from the journal (plus session fields).
TRIAL_COLUMNS = ("session_id", "participant", "status", "segment", "trial", "threshold", "instructed",
                 "decided", "emotion", "correct", "forced", "confidence", "contacts_used", "seconds",
                 "t_start", "t", "seq_start", "seq_end", "t_wall")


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
    schema = pa.schema([
        ("session_id", pa.string()), ("participant", pa.string()), ("status", pa.string()),
        ("segment", pa.int32()), ("trial", pa.int32()), ("threshold", pa.float64()),
        ("instructed", pa.string()), ("decided", pa.string()), ("emotion", pa.string()),
        ("correct", pa.bool_()), ("forced", pa.bool_()), ("confidence", pa.float64()),
        ("contacts_used", pa.int32()), ("seconds", pa.float64()), ("t_start", pa.float64()),
        ("t", pa.float64()), ("seq_start", pa.int64()), ("seq_end", pa.int64()), ("t_wall", pa.float64()),
    ])
    post = {f"p_final_{c}": [(r.get("posteriors") or [[None] * len(TOUCH_CLASSES)])[-1][k] for r in rows]
            for k, c in enumerate(TOUCH_CLASSES)}
    table = pa.table(cols, schema=schema)
    for name, values in post.items():
        table = table.append_column(pa.field(name, pa.float64()), pa.array(values, pa.float64()))
    return table


CONTACT_FIELDS = ("index", "part", "pressure", "duration", "peak", "area", "t_start", "t_end", "truncated")


def contacts_table(records: Iterable[dict]):
    """``pyarrow.Table``, one row per contact of every trial, with the posterior after that contact."""
    import pyarrow as pa

    out: dict[str, list] = {k: [] for k in ("session_id", "participant", "trial", "threshold", "instructed",
                                            "decided", "step")}
    out.update({f"contact_{f}" if f in ("index", "t_start", "t_end") else f: [] for f in CONTACT_FIELDS})
    post: dict[str, list] = {f"p_{c}": [] for c in TOUCH_CLASSES}
    for r in records:
        posteriors = r.get("posteriors") or []
        for step, c in enumerate(r.get("contacts") or [], start=1):
            for k in ("session_id", "participant", "trial", "threshold", "instructed", "decided"):
                out[k].append(r.get(k))
            out["step"].append(step)
            for f in CONTACT_FIELDS:
                out[f"contact_{f}" if f in ("index", "t_start", "t_end") else f].append(c.get(f))
            p = posteriors[step - 1] if step - 1 < len(posteriors) else [None] * len(TOUCH_CLASSES)
            for k, cls in enumerate(TOUCH_CLASSES):
                post[f"p_{cls}"].append(p[k])
    types = {"session_id": pa.string(), "participant": pa.string(), "trial": pa.int32(),
             "threshold": pa.float64(), "instructed": pa.string(), "decided": pa.string(), "step": pa.int32(),
             "contact_index": pa.int64(), "part": pa.string(), "pressure": pa.float64(),
             "duration": pa.float64(), "peak": pa.float64(), "area": pa.int32(), "contact_t_start": pa.float64(),
             "contact_t_end": pa.float64(), "truncated": pa.bool_()}
    types.update({k: pa.float64() for k in post})
    out.update(post)
    return pa.table({k: pa.array(v, types[k]) for k, v in out.items()})


def fmt(value: Any, column: str = "") -> str:
    """A cell for a text table: proportions as %, floats to 3 significant decimals, None as ``-``."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if value != value:
            return "-"
        if column in ("accuracy", "ci_low", "ci_high", "accuracy_decided", "paper_accuracy", "precision",
                      "recall", "difference_vs_paper"):
            return f"{100 * value:.1f} %"
        if column == "percent":
            return f"{value:.1f} %"
        if column == "threshold":
            return f"{value:g}"
        return f"{value:.3f}"
    return str(value)


def columns_of(rows: Sequence[dict], preferred: Sequence[str] | None = None) -> list[str]:
    cols = list(preferred or [])
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols
