"""The simulated experiment's outputs, through the project's writers (``reports.writers``):
``experiment.json``, one ``Report`` as ``experiment.md`` and the self-contained ``experiment.html``,
the CSV tables and the PNG figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from perception.constants import PAPER_SIMULATED_ACCURACY_AT_099, TOUCH_CLASSES

from .experiment import ExperimentResult
from ..reports.plots import FEATURE_SET_COLOURS, _png, rate_heatmap
from ..reports.sequential import (
    THRESHOLD_COLUMNS,
    THRESHOLD_CSV_FORMATS,
    by_threshold_rows,
    contacts_distribution_columns,
    contacts_distribution_rows,
    threshold_key,
    threshold_rows,
)
from ..reports.formats import REPORT_FORMATS
from ..reports.writers import Report, documents, write_csv, write_json

ACCURACY_COLUMNS = [c for c in THRESHOLD_COLUMNS if c not in ("ci_low", "ci_high")]
CONFUSION_COLUMNS = ["feature_set", "threshold", "instructed", *TOUCH_CLASSES, "forced"]


def confusion_rows(data: dict) -> list[dict]:
    """Counts per (feature set, confusion threshold, instructed class): one column per decided class
    and ``forced``. ``data``: ``ExperimentResult.to_dict()``."""
    return [
        {"feature_set": fs, "threshold": key, "instructed": c, **dict(zip(cm["columns"], counts))}
        for fs, by_t in data["confusion"].items()
        for key, cm in by_t.items()
        for c, counts in zip(TOUCH_CLASSES, cm["counts"])
    ]


def paper_rows(result: ExperimentResult) -> list[dict]:
    """Ours against the paper's simulated accuracy at threshold 0.99 (when it was run)."""
    if not np.any(np.isclose(result.thresholds, 0.99)):
        return []
    i = result._index(0.99)
    rows = []
    for fs, r in result.results.items():
        paper = PAPER_SIMULATED_ACCURACY_AT_099.get(fs)
        acc = float(r.accuracy[i])
        rows.append(
            {
                "feature_set": fs,
                "accuracy": acc,
                "paper_simulated": paper,
                "difference_vs_paper": None if paper is None else acc - paper,
                "forced": int(r.forced[i]),
                "contacts_per_decision": float(r.mean_contacts[i]),
            }
        )
    return rows


def build_report(
    result: ExperimentResult, data: dict | None = None, images: list[tuple[str, str, bytes]] = ()
) -> Report:
    """The experiment as one ``Report``; ``images``: ``(file name, title, PNG)`` of ``experiment_plots``."""
    data = result.to_dict() if data is None else data
    info = result.info
    rep = Report("Simulated touch experiment (synthetic iCub skin data)")
    rep.para(
        f"Trained on {info.get('n_train', '?')} contacts, trials drawn from {info.get('n_test', '?')} test "
        f"contacts ({info.get('data', 'given contacts')}); {result.iterations} trials per threshold and feature "
        f"set, seed {result.seed}, cap {result.max_contacts} contacts; a forced trial counts as not correct."
    )
    rep.table(
        "At threshold 0.99, against the paper's simulated experiment",
        paper_rows(result),
        formats={"paper_simulated": "percent", "contacts_per_decision": ".2f"},
    )
    keys = [threshold_key(t) for t in result.thresholds]
    rep.table(
        "Accuracy vs threshold",
        by_threshold_rows({fs: r.accuracy for fs, r in result.results.items()}, result.thresholds),
        raw_headers=True,
        formats={k: "percent" for k in keys},
    )
    rep.table(
        "Contacts per decision vs threshold",
        by_threshold_rows({fs: r.mean_contacts for fs, r in result.results.items()}, result.thresholds),
        raw_headers=True,
        formats={k: ".2f" for k in keys},
    )
    columns = [*TOUCH_CLASSES, "forced"]
    for name, title, png in images:
        if name == "accuracy_vs_threshold.png":
            rep.image(title, png, name)
    for t in result.confusion_thresholds:
        key = threshold_key(t)
        for fs, by_t in data["confusion"].items():
            rows = [{"instructed": c, **dict(zip(columns, rate))} for c, rate in zip(TOUCH_CLASSES, by_t[key]["rate"])]
            rep.table(
                f"Confusion, {fs} @{key} (% of trials; rows instructed, columns decided)",
                rows,
                ["instructed", *columns],
                raw_headers=True,
                formats={c: "percent" for c in columns},
            )
        for name, title, png in images:
            if name == f"confusion_{key}.png":
                rep.image(title, png, name)
    return rep


def experiment_plots(result: ExperimentResult, data: dict) -> list[tuple[str, str, bytes]]:
    """``(file name, title, PNG)``: ``accuracy_vs_threshold.png`` and ``confusion_<threshold>.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for fs, r in result.results.items():
        colour = FEATURE_SET_COLOURS.get(fs)
        ax.plot(result.thresholds, 100 * r.accuracy, "o-", ms=3, color=colour, label=fs)
        if fs in PAPER_SIMULATED_ACCURACY_AT_099:
            ax.plot([0.99], [100 * PAPER_SIMULATED_ACCURACY_AT_099[fs]], "x", ms=8, color=colour)
    ax.set_xlabel("belief threshold")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"Simulated touch (synthetic data), {result.iterations} trials/threshold\n(x = paper at 0.99)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    out.append(("accuracy_vs_threshold.png", "Accuracy vs threshold", _png(fig)))
    plt.close(fig)
    for t in result.confusion_thresholds:
        k = threshold_key(t)
        fig, axes = plt.subplots(1, len(result.results), figsize=(4.2 * len(result.results), 4.3), dpi=100)
        for ax, (fs, by_t) in zip(np.atleast_1d(axes), data["confusion"].items()):
            rate_heatmap(
                ax,
                np.array(by_t[k]["rate"]),
                by_t[k]["columns"],
                TOUCH_CLASSES,
                f"{fs}: {100 * data['accuracy'][fs][k]:.2f} %",
                digits=1,
                fontsize=8,
                tick_fontsize=None,
                rotation=45,
                ylabel="instructed",
            )
        fig.suptitle(f"Confusion at threshold {k} (synthetic data, % of trials)")
        fig.tight_layout()
        out.append((f"confusion_{k}.png", f"Confusion at threshold {k}", _png(fig)))
        plt.close(fig)
    return out


def write_experiment(
    result: ExperimentResult, out_dir, plots: bool = True, formats: Sequence[str] = REPORT_FORMATS
) -> list[Path]:
    """Write ``experiment.json``, ``experiment.md``, ``experiment.html``, ``accuracy.csv``,
    ``confusion.csv``, ``contacts_distribution.csv`` and (with ``plots``) ``accuracy_vs_threshold.png``
    and ``confusion_<threshold>.png`` into ``out_dir``, those of ``formats`` (json, md with the PNGs,
    html, csv); returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = result.to_dict()
    images = experiment_plots(result, data) if plots and documents(formats) else []
    rep = build_report(result, data, images)
    written = [write_json(out / "experiment.json", data)] if "json" in formats else []
    written += rep.save(out, formats, "experiment", image_dir=".")
    if "csv" in formats:
        written += [
            write_csv(
                out / "accuracy.csv",
                threshold_rows(result.results, result.thresholds),
                ACCURACY_COLUMNS,
                THRESHOLD_CSV_FORMATS,
            ),
            write_csv(out / "confusion.csv", confusion_rows(data), CONFUSION_COLUMNS),
            write_csv(
                out / "contacts_distribution.csv",
                contacts_distribution_rows(result.results, result.thresholds),
                contacts_distribution_columns(result.max_contacts),
            ),
        ]
    return written + ([out / name for name, _, _ in images] if "md" in formats else [])
