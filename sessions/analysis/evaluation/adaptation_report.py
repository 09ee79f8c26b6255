"""What ``evaluate --adapt`` writes and prints (``online_adaptation.grouped_adaptation``'s result):
``adaptation.json``, ``adaptation.md`` / ``.html``, the CSV tables and the speed-accuracy plot
(``write_adaptation``), the headline table (``markdown_table``) and the console summary
(``summary_lines``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from ..reports.formats import REPORT_FORMATS
from ..reports.sections import add_speed_accuracy
from ..reports.writers import Report, Table, documents, markdown_grid, write_csv, write_json
from .online_adaptation import HEADLINE_THRESHOLDS

HEADLINE_COLUMNS = [
    "series",
    "threshold",
    "accuracy",
    "ci_low",
    "ci_high",
    "contacts_mean",
    "seconds_mean",
    "trials",
    "forced",
]


def markdown_table(result: dict[str, Any], thresholds=HEADLINE_THRESHOLDS) -> str:
    """The headline table (accuracy with fold CI, mean contacts) as Markdown, for docs and reports."""
    series = list(dict.fromkeys(r["series"] for r in result["headline"]))
    rows = []
    for th in thresholds:
        row: dict[str, Any] = {"threshold": float(th)}
        for s in series:
            r = next((x for x in result["headline"] if x["series"] == s and abs(x["threshold"] - th) < 1e-9), None)
            # one cell says accuracy, its interval and the evidence used; None (no such row) shows "-"
            row[s] = (
                None
                if r is None
                else (
                    f"{100 * r['accuracy']:.1f} % [{100 * r['ci_low']:.1f}-"
                    f"{100 * r['ci_high']:.1f}], {r['contacts_mean']:.2f} c"
                )
            )
        rows.append(row)
    return markdown_grid(Table("Headline by threshold", rows, ["threshold", *series], raw_headers=True))


def write_adaptation(
    result: dict[str, Any],
    records: list[dict],
    out: str | Path,
    title: str,
    plots_enabled: bool = True,
    formats: Sequence[str] = REPORT_FORMATS,
) -> list[str]:
    """``adaptation.json``, ``adaptation.md`` / ``.html``, CSV tables, ``trials.csv`` and the
    speed-accuracy plot: those of ``formats``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = [write_json(out / "adaptation.json", result)] if "json" in formats else []
    if "csv" in formats:
        files += [
            write_csv(out / "headline.csv", result["headline"], HEADLINE_COLUMNS),
            write_csv(out / "gains.csv", result["gains"]),
            write_csv(out / "per_participant.csv", result["per_participant"]),
            write_csv(out / "speed_accuracy.csv", result["speed_accuracy"]),
            write_csv(out / "trials.csv", records),
        ]
        if result.get("target"):
            files.append(write_csv(out / "target_threshold.csv", result["target"]))
    rep = Report(title)
    st = result["settings"]
    rep.para(
        f"{st.get('participants')} participants, {st.get('trials')} trials, in-order protocol; grouped = "
        "leave-one-participant-out (train on the others), stratified = trials of every participant in "
        f"training ({st.get('stratified_folds')} folds). Prior strength {st.get('prior_strength'):g} "
        "pseudo-contacts per class. Accuracy: mean over participants with a 95 % t-interval over them; "
        "forced trials count as incorrect."
    )
    rep.heading("Accuracy with and without adaptation")
    rep.table("Headline", result["headline"], HEADLINE_COLUMNS)
    rep.heading("Adaptation's gain per participant")
    rep.table("Gains (paired over participants)", result["gains"])
    rep.table("Per participant accuracy", result["per_participant"])
    add_speed_accuracy(
        rep,
        result["speed_accuracy"],
        result.get("target"),
        plots_enabled and bool(documents(formats)),
        series_key="series",
    )
    files += rep.save(out, formats, "adaptation")
    return [str(f) for f in files]


def summary_lines(result: dict[str, Any], thresholds, source_text: str) -> list[str]:
    """The console summary: what was evaluated, the headline table, adaptation's gain per mode and
    threshold, and the target threshold of every series (``target_accuracy``)."""
    st = result["settings"]
    lines = [
        f"{source_text}: {st['participants']} participants, {st['trials']} trials in order; grouped = leave one "
        f"participant out, stratified = {st['stratified_folds']} folds over every participant's trials; "
        f"prior strength {st['prior_strength']:g} pseudo-contacts; accuracy = mean over participants [95 % CI], "
        "mean contacts per trial",
        markdown_table(result, [float(t) for t in thresholds]),
    ]
    for g in result["gains"]:
        rec = "n/a (no gap)" if g["gap_recovered"] is None else f"{100 * g['gap_recovered']:.0f} %"
        lines.append(
            f"{g['mode']} at {g['threshold']:g}: gain {100 * g['gain_mean']:+.1f} pt "
            f"[{100 * g['gain_ci_low']:+.1f}, {100 * g['gain_ci_high']:+.1f}], median {100 * g['gain_median']:+.1f}, "
            f"worst {g['worst_participant']} {100 * g['worst_gain']:+.1f}; grouped-vs-stratified gap "
            f"{100 * g['grouped_vs_stratified_gap']:+.1f} pt, recovered {rec}"
        )
    for t in result.get("target", []):
        if t["participant"] == "all":
            what = (
                f"threshold {t['threshold']:g} ({100 * t['accuracy']:.1f} %, {t['seconds_mean']:.2f} s)"
                if t["reached"]
                else f"not reached (best {100 * t['accuracy']:.1f} %)"
            )
            lines.append(f"target {100 * t['target_accuracy']:.0f} % for {t['series']}: {what}")
    return lines
