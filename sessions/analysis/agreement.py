"""Agreement between a session's decisions and the labels of what the participant did (a free
session annotated from video, or labelled live by the operator; docs/ANNOTATE.md).

Each decision (a journal line that decided, forced ones left out) is scored against the label
window its *deciding contact* (the last contact it used: the one that took the belief over the
threshold) overlaps longest, as the labelled-data loader assigns contacts to windows
(``sessions.analysis.evaluation.labelled``); ties go to the earlier window. A decision whose
deciding contact overlaps no window, or only an ``other`` one, is a *false alarm*; a touch-labelled
window no decision was scored against is a *miss*. Scored decisions (a touch label and a decision)
give the accuracy, the confusion counts (rows the label, columns the decision, ``TOUCH_CLASSES``
order) and Cohen's kappa (``sklearn.metrics.cohen_kappa_score`` over the four classes: agreement
beyond what the two marginals give by chance). Decision latency: for each window with a decision,
the first decision's time minus the window's start, s.

``agreement(decisions, windows)`` is the one computation: ``audit`` lists it per decision,
``export`` reports it, and a test computes it from a simulated participant's ground truth directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any
from pathlib import Path

import numpy as np

from perception.constants import TOUCH_CLASSES
from sessions.sources.session_labels import session_labels

from .reports.writers import write_csv, write_json


@dataclass(frozen=True)
class ScoredDecision:
    """One decision against the labels.

    Attributes:
        trial: the journal's trial (decision window) number.
        t: decision time, s (session clock).
        decided: the decided touch.
        label: the overlapping window's label (None: no window).
        window: index of that window in the windows given (None: none).
        outcome: ``"correct"``, ``"wrong"`` or ``"false_alarm"``.
        latency_s: decision time minus the window's start, s (None without a window).
    """

    trial: int
    t: float
    decided: str
    label: str | None
    window: int | None
    outcome: str
    latency_s: float | None


@dataclass(frozen=True)
class Agreement:
    """The agreement of one session's decisions with its labels (see module docstring).

    Attributes:
        decisions: every decision scored, in time order.
        misses: touch-labelled windows ``(start, end, label)`` no decision was scored against.
        n_windows: touch-labelled windows.
        confusion: shape ``(K, K)`` int, rows the label, columns the decision.
        kappa: Cohen's kappa of the scored decisions (None when fewer than two scored or undefined).
        latency_s: per window with a decision, its first decision's latency, s, in window order.
        windows: the labelled windows ``(start, end, label)`` scored against, in time order.
    """

    decisions: tuple[ScoredDecision, ...]
    misses: tuple[tuple[float, float, str], ...]
    n_windows: int
    confusion: np.ndarray
    kappa: float | None
    latency_s: tuple[float, ...] = field(default_factory=tuple)
    windows: tuple[tuple[float, float, str], ...] = ()

    @property
    def scored(self) -> int:
        return int(self.confusion.sum())

    @property
    def correct(self) -> int:
        return int(np.trace(self.confusion))

    @property
    def accuracy(self) -> float | None:
        return self.correct / self.scored if self.scored else None

    @property
    def false_alarms(self) -> list[ScoredDecision]:
        return [d for d in self.decisions if d.outcome == "false_alarm"]

    def summary(self) -> dict[str, Any]:
        """Plain values for JSON (``export``'s ``agreement``)."""
        lat = np.asarray(self.latency_s, dtype=np.float64)
        return {
            "decisions": len(self.decisions),
            "scored": self.scored,
            "correct": self.correct,
            "accuracy": self.accuracy,
            "kappa": self.kappa,
            "false_alarms": len(self.false_alarms),
            "touch_windows": self.n_windows,
            "windows_decided": self.n_windows - len(self.misses),
            "misses": len(self.misses),
            "classes": list(TOUCH_CLASSES),
            "confusion": self.confusion.tolist(),
            "latency_s": {
                "n": int(lat.size),
                "median": float(np.median(lat)) if lat.size else None,
                "mean": float(lat.mean()) if lat.size else None,
                "p90": float(np.percentile(lat, 90)) if lat.size else None,
            },
        }


def _overlaps(a0: float, a1: float, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    return np.minimum(a1, ends) - np.maximum(a0, starts)


def agreement(decisions, windows) -> Agreement:
    """Score ``decisions`` against labelled ``windows``.

    Args:
        decisions: journal lines (``trials.jsonl`` dicts: ``trial``, ``t``, ``decided``, ``forced``,
            ``contacts`` with ``t_start`` / ``t_end``); forced or undecided lines are left out.
        windows: ``(start, end, label, ...)`` on the session clock, s (a touch class or ``other``).
    """
    wins = sorted((float(w[0]), float(w[1]), str(w[2])) for w in windows)
    starts = np.array([w[0] for w in wins], dtype=np.float64)
    ends = np.array([w[1] for w in wins], dtype=np.float64)
    index = {c: i for i, c in enumerate(TOUCH_CLASSES)}
    confusion = np.zeros((len(TOUCH_CLASSES), len(TOUCH_CLASSES)), dtype=np.int64)
    first: dict[int, float] = {}
    scored: list[ScoredDecision] = []
    rows = sorted(
        (r for r in decisions if not r.get("forced") and r.get("decided") is not None and r.get("contacts")),
        key=lambda r: float(r["t"]),
    )
    y_true, y_pred = [], []
    for r in rows:
        last = r["contacts"][-1]
        t, decided = float(r["t"]), str(r["decided"])
        w = None
        if wins:
            ov = _overlaps(float(last["t_start"]), float(last["t_end"]), starts, ends)
            best = int(np.argmax(ov))  # the first of equal overlaps: the earlier window
            w = best if ov[best] > 0 else None
        label = wins[w][2] if w is not None else None
        if label in index:
            outcome = "correct" if decided == label else "wrong"
            confusion[index[label], index[decided]] += 1
            y_true.append(label)
            y_pred.append(decided)
        else:
            outcome = "false_alarm"
        latency = t - wins[w][0] if w is not None else None
        if w is not None and label in index and w not in first:
            first[w] = latency
        scored.append(ScoredDecision(int(r["trial"]), t, decided, label, w, outcome, latency))
    touch = [k for k, w in enumerate(wins) if w[2] in index]
    misses = tuple(wins[k] for k in touch if k not in first)
    return Agreement(
        decisions=tuple(scored),
        misses=misses,
        n_windows=len(touch),
        confusion=confusion,
        kappa=_kappa(y_true, y_pred),
        latency_s=tuple(first[k] for k in sorted(first)),
        windows=tuple(wins),
    )


def _kappa(y_true: list[str], y_pred: list[str]) -> float | None:
    """Cohen's kappa over the four classes; None when undefined (under two decisions, or both
    raters using one and the same class, where chance agreement is 1)."""
    if len(y_true) < 2:
        return None
    from sklearn.metrics import cohen_kappa_score

    with np.errstate(invalid="ignore", divide="ignore"):
        k = float(cohen_kappa_score(y_true, y_pred, labels=list(TOUCH_CLASSES)))
    return k if np.isfinite(k) else None


def session_agreement(session_dir, trials, reader=None) -> tuple[Agreement, dict[str, Any]] | None:
    """The agreement of a session's journal ``trials`` with its labels (its annotation set, else its
    live labels: ``sessions.sources.session_labels``) and the labels' provenance; None unlabelled."""
    labels = session_labels(session_dir, reader)
    if labels is None:
        return None
    windows, provenance = labels
    return agreement(trials, windows), provenance


#: Columns of a scored decision's row.
DECISION_COLUMNS = ("trial", "t", "decided", "label", "outcome", "latency_s")


def decision_rows(a: Agreement) -> list[dict[str, Any]]:
    """One row per scored decision (``agreement.csv``, the audit's table)."""
    return [
        {
            "trial": d.trial,
            "t": d.t,
            "decided": d.decided,
            "label": d.label,
            "outcome": d.outcome,
            "latency_s": d.latency_s,
        }
        for d in a.decisions
    ]


def miss_rows(a: Agreement) -> list[dict[str, Any]]:
    return [{"start": s, "end": e, "label": label} for s, e, label in a.misses]


def agreement_document(a: Agreement, provenance: dict[str, Any]) -> dict[str, Any]:
    """Everything about one session's agreement as plain values (``agreement.json``, audit JSON)."""
    return {"labels": provenance, **a.summary(), "scored_decisions": decision_rows(a), "missed_windows": miss_rows(a)}


def agreement_lines(a: Agreement) -> list[str]:
    """The agreement as text lines (audit's listing)."""
    s = a.summary()
    acc = "-" if s["accuracy"] is None else f"{100 * s['accuracy']:.1f} %"
    kappa = "-" if s["kappa"] is None else f"{s['kappa']:.3f}"
    lat = s["latency_s"]
    lines = [
        f"agreement with the labels: {s['correct']} of {s['scored']} scored decisions correct ({acc}), "
        f"Cohen's kappa {kappa}; {s['false_alarms']} false alarm(s); {s['misses']} of {s['touch_windows']} "
        f"labelled touches missed; latency from label start median "
        + ("-" if lat["median"] is None else f"{lat['median']:.2f} s")
    ]
    for d in a.decisions:
        if d.outcome != "correct":
            where = f"label {d.label}" if d.label else "no label"
            lines.append(f"  decision {d.trial:>4} at {d.t:.2f} s: decided {d.decided}, {where} [{d.outcome}]")
    for s0, s1, label in a.misses:
        lines.append(f"  missed: {label} {s0:.2f}-{s1:.2f} s (no decision)")
    return lines


def agreement_tables(a: Agreement, provenance: dict[str, Any]) -> list[tuple[str, str, list[dict], list[str], str]]:
    """The report's agreement tables (``export``'s ``first``: heading, title, rows, columns, note)."""
    s = a.summary()
    source = provenance.get("file") or provenance.get("kind") or provenance.get("name")
    lat = s["latency_s"]
    overview = [
        {
            "labels": source,
            "decisions": s["decisions"],
            "scored": s["scored"],
            "accuracy": s["accuracy"],
            "kappa": s["kappa"],
            "false_alarms": s["false_alarms"],
            "touch_windows": s["touch_windows"],
            "misses": s["misses"],
            "latency_median_s": lat["median"],
            "latency_p90_s": lat["p90"],
        }
    ]
    confusion = [
        {"label": c, **{f"decided {d}": int(a.confusion[i, j]) for j, d in enumerate(TOUCH_CLASSES)}}
        for i, c in enumerate(TOUCH_CLASSES)
    ]
    note = (
        "each decision scored against the label its deciding contact overlaps longest; a decision on no "
        "touch label is a false alarm, a touch label without a decision a miss; latency = first decision - label start"
    )
    return [
        ("Agreement with the labels", "Agreement", overview, list(overview[0]), note),
        ("Agreement: confusion", "Confusion (rows: label, columns: decision)", confusion, list(confusion[0]), ""),
    ]


def write_agreement(out, a: Agreement, provenance: dict[str, Any], formats) -> list[str]:
    """``agreement.json`` / ``agreement.csv`` (per decision) / ``agreement_misses.csv`` in ``out``."""
    out = Path(out)
    files = []
    if "json" in formats:
        files.append(write_json(out / "agreement.json", agreement_document(a, provenance)))
    if "csv" in formats:
        files.append(write_csv(out / "agreement.csv", decision_rows(a), DECISION_COLUMNS))
        files.append(write_csv(out / "agreement_misses.csv", miss_rows(a), ("start", "end", "label")))
    return [str(p) for p in files]


def replay_agreement(labelled: tuple[Agreement, dict[str, Any]], records) -> dict[str, Any]:
    """A replay's agreement with the labels: the recorded decisions' and, per replayed threshold,
    the replayed ones' (``replay.json`` ``agreement``)."""
    recorded, provenance = labelled
    windows = recorded.windows
    replayed = {}
    for th in sorted({float(r["threshold"]) for r in records}):
        replayed[f"{th:g}"] = agreement([r for r in records if float(r["threshold"]) == th], windows).summary()
    return {"labels": provenance, "recorded": recorded.summary(), "replayed": replayed}


def pool_agreement(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Several sessions' ``Agreement.summary()`` pooled: counts and confusion summed, accuracy and
    Cohen's kappa from the pooled confusion, latency as the decision-weighted mean of the sessions' means."""
    confusion = np.sum([np.asarray(s["confusion"], dtype=np.int64) for s in summaries], axis=0)
    true = np.repeat(np.arange(len(TOUCH_CLASSES)), confusion.sum(axis=1))
    pred = np.concatenate([np.repeat(np.arange(len(TOUCH_CLASSES)), row) for row in confusion])
    names = np.asarray(TOUCH_CLASSES)
    n = [s["latency_s"]["n"] for s in summaries]
    means = [s["latency_s"]["mean"] or 0.0 for s in summaries]
    total = {
        k: int(sum(s[k] for s in summaries))
        for k in ("decisions", "scored", "correct", "false_alarms", "touch_windows", "misses")
    }
    return {
        "sessions": len(summaries),
        **total,
        "accuracy": total["correct"] / total["scored"] if total["scored"] else None,
        "kappa": _kappa(list(names[true]), list(names[pred])),
        "latency_mean_s": float(np.average(means, weights=n)) if sum(n) else None,
        "confusion": confusion.tolist(),
    }
