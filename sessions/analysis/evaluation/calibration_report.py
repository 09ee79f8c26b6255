"""The calibration's report (``calibrate --report DIR``): ``calibration.json`` / ``.md`` / ``.html``,
``candidates.csv`` (every candidate tried and its scores), ``nested.csv`` (the estimate per threshold,
and per outer fold) and ``candidates.png`` (match against live accuracy, per search)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..reports.formats import REPORT_FORMATS
from ..reports.writers import Report, documents, write_csv, write_json
from .calibration import CalibrationResult
from .calibration_scores import SELECTION_RULE
from .plots import _done, _pyplot

NESTED_COLUMNS = [
    "held_out",
    "threshold",
    "trials",
    "accuracy",
    "ci_low",
    "ci_high",
    "balanced_accuracy",
    "contacts_per_decision",
    "touches_per_decision",
    "forced",
]
NESTED_FORMATS = {
    "accuracy": ".4f",
    "ci_low": ".4f",
    "ci_high": ".4f",
    "balanced_accuracy": ".4f",
    "contacts_per_decision": ".3f",
    "touches_per_decision": ".3f",
}


def nested_rows(result: CalibrationResult) -> list[dict]:
    """The nested estimate (``held_out`` = "all outer folds") and each outer fold's test, per threshold."""
    rows = []

    def add(name: str, live: dict) -> None:
        for v in live.values():
            rows.append(
                {
                    "held_out": name,
                    "threshold": v["threshold"],
                    "trials": v["trials"],
                    "accuracy": v["accuracy"],
                    "ci_low": v["ci_wilson"][0],
                    "ci_high": v["ci_wilson"][1],
                    "balanced_accuracy": v["balanced_accuracy"],
                    "contacts_per_decision": v["contacts_per_decision"],
                    "touches_per_decision": v["touches_per_decision"],
                    "forced": v["forced"],
                }
            )

    add("all outer folds (nested estimate)", result.nested)
    for o in result.outer:
        add(", ".join(o["held_out"]) or f"fold {o['fold']}", o["test_live"])
    return rows


def candidate_rows(result: CalibrationResult) -> list[dict]:
    return [c.row() for c in result.candidates]


def candidates_png(result: CalibrationResult) -> bytes:
    """Every candidate: contact match (x) against inner live accuracy (y), one colour per search, the
    chosen ones ringed."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.6), dpi=100)
    searches = result.searches + ([result.final] if result.final else [])
    cmap = plt.get_cmap("tab10")
    for k, s in enumerate(searches):
        cs = [c for c in s.candidates if not c.error and np.isfinite(c.accuracy)]
        if not cs:
            continue
        x = np.array([max(c.match["match"], -1.0) for c in cs])
        y = np.array([100 * c.accuracy for c in cs])
        ax.scatter(x, y, s=14, alpha=0.6, color=cmap(k % 10), label=s.label)
        ch = s.chosen
        if np.isfinite(ch.accuracy):
            ax.scatter(
                [max(ch.match["match"], -1.0)],
                [100 * ch.accuracy],
                s=120,
                facecolors="none",
                edgecolors=cmap(k % 10),
                linewidths=2,
            )
    ax.set_xlabel("contact match (one - missed - outside), clipped at -1")
    th = ", ".join(f"{t:g}" for t in result.thresholds)
    ax.set_ylabel(f"inner live accuracy at {th} (%)")
    ax.set_title("Calibration candidates (ringed: chosen by each search)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _done(plt, fig)


def build_report(result: CalibrationResult, images=()) -> Report:
    rep = Report("Calibration: nested grouped search of sensation settings and feature set")
    s = result.settings
    rep.para(
        f"Outer loop: {s['outer']}; {s['trials_per_search']} candidates per search (Optuna, seed {s['seed']}); "
        f"thresholds {', '.join(f'{t:g}' for t in result.thresholds)}; classes {', '.join(result.classes)}."
    )
    rep.para(f"Selection: {SELECTION_RULE} (tolerance {s['tolerance']:g}).")
    rep.heading("Nested estimate (no setting chosen on the group it is tested on)")
    if not result.nested:
        rep.para("Not run (--no-nested): the final search's inner scores below are optimistic, not an estimate.")
    rep.table(
        "Live protocol in order, pooled over the outer folds and per held-out group",
        nested_rows(result),
        NESTED_COLUMNS,
        raw_headers=True,
        formats={
            "accuracy": "percent",
            "ci_low": "percent",
            "ci_high": "percent",
            "balanced_accuracy": "percent",
            "contacts_per_decision": ".2f",
            "touches_per_decision": ".2f",
        },
    )
    chosen = result.chosen_dict()
    if chosen:
        rep.heading("Chosen settings (final search on all groups)")
        sens = chosen["sensation"]
        rep.items(
            [
                f"feature set: {chosen['feature_set']} ({', '.join(chosen['features'])})",
                f"covariance: {chosen['covariance'] or 'ml (the model has no other)'}",
                "sensation: "
                + ", ".join(f"{k} {v}" for k, v in sens.items() if k not in ("format", "version", "taxel_floor")),
                f"match {chosen['match']['match']:.3f} (one {chosen['match']['one']:.3f}, missed "
                f"{chosen['match']['missed']:.3f}, outside {chosen['match']['outside']:.3f})",
            ]
        )
    for o in result.outer:
        rep.para(f"{o['search']}: candidate {o['candidate']} ({o['feature_set']}; inner folds {o['inner_folds']})")
    for title, png, name in images:
        rep.image(title, png, name)
    rows = candidate_rows(result)
    cols = [c for c in (rows[0].keys() if rows else []) if c != "error"] + ["error"]
    rep.heading("Every candidate tried")
    rep.table("Candidates (inner scores on the search's own groups)", rows, cols, raw_headers=True)
    return rep


def write_calibration(
    result: CalibrationResult, out_dir, plots: bool = True, formats: Sequence[str] = REPORT_FORMATS
) -> list[Path]:
    """Write the report files into ``out_dir``, those of ``formats`` (``calibration.json``,
    ``calibration.md`` with the plot beside it, ``calibration.html``, ``candidates.csv`` +
    ``nested.csv``); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = []
    if plots and documents(formats):
        images = [("candidates.png", "Candidates: contact match vs live accuracy", candidates_png(result))]
    rep = build_report(result, [(t, png, n) for n, t, png in images])
    written = [write_json(out / "calibration.json", result.to_dict())] if "json" in formats else []
    written += rep.save(out, formats, "calibration", image_dir=".")
    if "csv" in formats:
        rows = candidate_rows(result)
        written += [
            write_csv(out / "candidates.csv", rows, list(rows[0].keys()) if rows else None),
            write_csv(out / "nested.csv", nested_rows(result), NESTED_COLUMNS, NESTED_FORMATS),
        ]
    return written + ([out / name for name, _, _ in images] if "md" in formats else [])  # PNGs beside the .md
