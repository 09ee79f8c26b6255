"""The evaluation's outputs, through the project's writers (``reports.writers``): ``evaluation.json``,
one ``Report`` as ``evaluation.md`` and the self-contained ``evaluation.html``, the CSV tables and the
terminal's headline table."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from perception.constants import FEATURE_UNITS, FEATURES
from perception.decision import confusion_counts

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
from .plots import evaluation_plots
from .results import EvaluationResult
from .scores import fold_interval

#: The headline table's columns (``EvaluationResult.summary_rows``), in ``summary.csv`` and the reports.
SUMMARY_COLUMNS = [
    "method",
    "features",
    "unit",
    "classes",
    "n_test",
    "accuracy",
    "ci_low",
    "ci_high",
    "contacts_per_decision",
    "forced",
]
BASELINE_COLUMNS = [
    "method",
    "description",
    "features",
    "unit",
    "classes",
    "n_test",
    "accuracy",
    "ci_low",
    "ci_high",
    "plain_accuracy",
]
BASELINE_CSV_FORMATS = {c: ".6f" for c in ("accuracy", "ci_low", "ci_high", "plain_accuracy")}
CONFUSION_COLUMNS = ["method", "threshold", "true", "predicted", "count"]
#: ``in_order.csv`` and the report's in-order table: both in-order protocols per feature set and threshold.
IN_ORDER_COLUMNS = [
    "protocol",
    "features",
    "threshold",
    "trials",
    "accuracy",
    "ci_low",
    "ci_high",
    "contacts_per_trial",
    "touches_per_trial",
    "undecided",
    "ran_out",
    "accuracy_complete",
]
IN_ORDER_CSV_FORMATS = {
    "accuracy": ".6f",
    "ci_low": ".6f",
    "ci_high": ".6f",
    "contacts_per_trial": ".4f",
    "touches_per_trial": ".4f",
    "accuracy_complete": ".6f",
}


def in_order_rows(result: EvaluationResult, thresholds=None) -> list[dict]:
    """Both in-order protocols, one row per (protocol, feature set, threshold) of ``thresholds``
    (default: all the run's): ``single touch`` (one trial per test touch, its own contacts) and
    ``repeated`` (the live protocol: the touch repeated until decided); ``ran_out`` = undecided because
    the recording's touches of the class and group ran out, ``accuracy_complete`` = accuracy over the
    trials the recording could finish (both None for single touch, whose trials end with the touch)."""
    shown = result.thresholds if thresholds is None else thresholds
    rows = []
    for protocol, results, folds in (
        ("single touch", result.in_order, result.in_order_fold_accuracy),
        ("repeated", result.in_order_repeated, result.in_order_repeated_fold_accuracy),
    ):
        for fs, r in results.items():
            for t in shown:
                i = result._index(t)
                lo, hi = fold_interval(folds[fs][:, i])
                single = protocol == "single touch"
                rows.append(
                    {
                        "protocol": protocol,
                        "features": fs,
                        "threshold": threshold_key(t),
                        "trials": int(r.true.shape[0]) if single else int(r.trials[i]),
                        "accuracy": float(r.accuracy[i]),
                        "ci_low": lo,
                        "ci_high": hi,
                        "contacts_per_trial": float(r.mean_contacts[i]),
                        "touches_per_trial": 1.0 if single else float(r.mean_touches[i]),
                        "undecided": int(r.forced[i]),
                        "ran_out": None if single else int(r.ran_out_count[i]),
                        "accuracy_complete": None if single else float(r.accuracy_complete[i]),
                    }
                )
    return rows


def baseline_rows(data: dict) -> list[dict]:
    """One row per single-decision method of ``data`` (``EvaluationResult.to_dict()``)."""
    return [
        {
            "method": key,
            "description": d["description"],
            "features": "+".join(d["features"]),
            "unit": d["unit"],
            "classes": len(d["classes"]),
            "n_test": d["n_test"],
            "accuracy": d["accuracy"],
            "ci_low": d["ci_folds"][0],
            "ci_high": d["ci_folds"][1],
            "plain_accuracy": d["plain_accuracy"],
        }
        for key, d in data["baselines"].items()
    ]


def confusion_rows(result: EvaluationResult, data: dict) -> list[dict]:
    """Long-format counts: sequential methods per confusion threshold, then the baselines (no threshold)."""
    rows = []
    for fs, d in data["sequential"].items():
        for kk, cm in d["confusion"].items():
            for c, counts in zip(result.classes, cm["counts"]):
                rows += [
                    {"method": f"sequential-{fs}", "threshold": kk, "true": c, "predicted": p, "count": v}
                    for p, v in zip(cm["columns"], counts)
                ]
    for key, d in data["baselines"].items():
        for c, counts in zip(d["classes"], d["confusion"]["counts"]):
            rows += [
                {"method": key, "threshold": "", "true": c, "predicted": p, "count": v}
                for p, v in zip(d["classes"], counts)
            ]
    return rows


def recall_rows(result: EvaluationResult) -> list[dict]:
    """Per-class recall (forced trials count as wrong) of the sequential methods at the confusion
    thresholds and of the single-decision methods on the evaluated classes."""
    k = len(result.classes)
    rows = []
    for fs, r in result.sequential.items():
        for t in result.confusion_thresholds:
            m = r.confusion(result._index(t), k)
            rows.append(
                {
                    "method": f"sequential {fs} @{threshold_key(t)}",
                    **dict(zip(result.classes, np.diagonal(m[:, :k]) / np.maximum(m.sum(axis=1), 1))),
                }
            )
    for sr in result.single.values():
        if tuple(sr.classes) == result.classes:
            m = confusion_counts(sr.y_true, sr.y_pred, k)
            rows.append(
                {
                    "method": f"{sr.description} ({'+'.join(sr.features)})",
                    **dict(zip(result.classes, np.diagonal(m[:, :k]) / np.maximum(m.sum(axis=1), 1))),
                }
            )
    return rows


def _range_text(x: dict | None, digits: int) -> str:
    return "" if x is None else f"{x['p50']:.{digits}f} [{x['p10']:.{digits}f}-{x['p90']:.{digits}f}]"


def feature_range_rows(info: dict) -> list[dict]:
    """Per evaluated class: contacts and median [10-90 %] of pressure and duration, beside the
    synthetic iCub sets' where the class exists there."""
    syn = info.get("synthetic_ranges") or {}
    rows = []
    for c, r in (info.get("evaluated_ranges") or {}).items():
        sy = syn.get(c) or {}
        rows.append(
            {
                "class": c,
                "contacts": r["n"],
                "pressure": _range_text(r["pressure"], 3),
                "duration (s)": _range_text(r["duration"], 2),
                "synthetic pressure": _range_text(sy.get("pressure"), 3),
                "synthetic duration (s)": _range_text(sy.get("duration"), 2),
            }
        )
    return rows


def feature_rows(result: EvaluationResult) -> list[dict]:
    """Every feature the evaluated sets use, in canonical order, with its unit and the sets using it."""
    sets = {fs: result.features_of(fs) for fs in result.sequential}
    return [
        {"feature": f, "unit": FEATURE_UNITS[f], "feature sets": ", ".join(fs for fs, v in sets.items() if f in v)}
        for f in FEATURES
        if any(f in v for v in sets.values())
    ]


def settings_rows(settings: dict) -> list[dict]:
    """The run's settings as ``setting`` / ``value`` rows (lists and mappings as compact JSON)."""
    return [
        {"setting": key, "value": v if isinstance(v, str) else json.dumps(v, default=str)}
        for key, v in settings.items()
        if key not in ("fold_notes", "mapping_text") and v is not None
    ]


def build_report(
    result: EvaluationResult, data: dict | None = None, images: list[tuple[str, str, bytes]] = ()
) -> Report:
    """The evaluation as one ``Report`` (Markdown and HTML say the same); ``images``: ``(file name,
    title, PNG)`` from ``plots.evaluation_plots``, each placed beside its table."""
    data = result.to_dict() if data is None else data
    s, classes, k = result.settings, result.classes, len(result.classes)
    png = {name: (title, b) for name, title, b in images}

    def image(name: str) -> None:
        if name in png:
            rep.image(png[name][0], png[name][1], name)

    rep = Report(f"Evaluation on {s.get('dataset', 'recorded data')} (real touches)")
    rep.para(f"Classes ({k}): {', '.join(classes)}; mapping: {s.get('mapping_text', 'all classes')}.")
    rep.para(
        f"{s['folds']}-fold {s.get('cv', 'stratified')} cross-validation, seed {s['seed']}; "
        f"{s['trials_per_threshold']} trials per threshold and feature set ({s['trials_per_fold']} per fold), "
        f"cap {s['max_contacts']} contacts. Accuracy is class-balanced; 95 % CI = t-interval over the folds."
    )
    rep.heading("Headline")
    gap = result.raw_gap_text()
    rep.para(gap if gap else "No raw-frame classifier on these classes (the raw-svm baseline was not run).")
    rep.table("Summary", result.summary_rows(), SUMMARY_COLUMNS, formats={"contacts_per_decision": ".2f"})
    rep.heading("Against the belief threshold")
    percent = {threshold_key(t): "percent" for t in result.thresholds}
    accuracy = {fs: r.accuracy for fs, r in result.sequential.items()}
    accuracy.update({f"{fs}, in-order": r.accuracy for fs, r in result.in_order.items()})
    accuracy.update({f"{fs}, in-order repeated": r.accuracy for fs, r in result.in_order_repeated.items()})
    rep.table(
        "Accuracy vs threshold", by_threshold_rows(accuracy, result.thresholds), raw_headers=True, formats=percent
    )
    image("accuracy_vs_threshold.png")
    if s.get("fold_notes"):
        rep.para("Folds lacking a class:")
        rep.items(s["fold_notes"])
    contacts = {fs: r.mean_contacts for fs, r in result.sequential.items()}
    contacts.update({f"{fs}, in-order": r.mean_contacts for fs, r in result.in_order.items()})
    contacts.update({f"{fs}, in-order repeated": r.mean_contacts for fs, r in result.in_order_repeated.items()})
    rep.table(
        "Contacts per decision vs threshold",
        by_threshold_rows(contacts, result.thresholds),
        raw_headers=True,
        formats={key: ".2f" for key in percent},
    )
    if result.in_order_repeated:
        rep.heading("In-order protocols")
        rep.para(
            "Single touch: one trial per test touch over its own contacts in recorded order (undecided when "
            "they run out). Repeated: the live protocol on the recording: a trial starts at a touch and goes on "
            "through the following test touches of the same class and group in recorded order until the "
            f"threshold or the cap ({s['max_contacts']} contacts); the next trial starts at the next touch, so "
            "trials do not overlap. Ran out = undecided because the recording had no more touches of the class "
            "(counted wrong in accuracy; accuracy complete leaves them out)."
        )
        shown = [t for t in (0.0, 0.9, 0.99) if np.any(np.isclose(result.thresholds, t))]
        rep.table(
            "In-order protocols at the headline thresholds",
            in_order_rows(result, shown),
            IN_ORDER_COLUMNS,
            formats={"contacts_per_trial": ".2f", "touches_per_trial": ".2f", "accuracy_complete": "percent"},
        )
    rep.heading("Per class")
    class_percent = {c: "percent" for c in classes}
    rep.table(
        "Per-class recall (sequential: forced trials count as wrong)",
        recall_rows(result),
        ["method", *classes],
        raw_headers=True,
        formats=class_percent,
    )
    image("confusion_baselines.png")
    ranges = feature_range_rows(result.info)
    if ranges:
        rep.table(
            "Contact features per class, median [10-90 %] (real data; synthetic iCub sets where the class exists)",
            ranges,
            raw_headers=True,
        )
        image("features.png")
    rep.heading("Confusion matrices")
    for fs, r in result.sequential.items():
        for t in result.confusion_thresholds:
            m = r.confusion(result._index(t), k)
            rate = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
            rows = [{"true": c, **dict(zip([*classes, "forced"], map(float, row)))} for c, row in zip(classes, rate)]
            rep.table(
                f"Confusion, sequential {fs} @{threshold_key(t)} (% of trials; rows true, columns decided)",
                rows,
                ["true", *classes, "forced"],
                raw_headers=True,
                formats={**class_percent, "forced": "percent"},
            )
    for t in result.confusion_thresholds:
        image(f"confusion_{threshold_key(t)}.png")
    rep.heading("Settings")
    rep.table(
        f"Contact features of the evaluated sets ({s.get('covariance', 'ml')} class covariances; "
        "definitions: docs/PERCEPTION.md)",
        feature_rows(result),
        ["feature", "unit", "feature sets"],
        raw_headers=True,
    )
    rep.table("Run settings", settings_rows(s), ["setting", "value"], raw_headers=True)
    return rep


def summary_text(result: EvaluationResult) -> str:
    """The headline table as aligned text, for the terminal."""
    lines = [
        f"{'method':<54}{'features':<18}{'unit':<8}{'K':>3}{'n':>7}{'accuracy':>10}{'95% CI (folds)':>17}"
        f"{'contacts':>10}{'forced':>8}"
    ]
    for r in result.summary_rows():
        cpd = "" if np.isnan(r["contacts_per_decision"]) else f"{r['contacts_per_decision']:.2f}"
        ci = f"{100 * r['ci_low']:.1f}-{100 * r['ci_high']:.1f}"
        lines.append(
            f"{r['method']:<54}{r['features']:<18}{r['unit']:<8}{r['classes']:>3}{r['n_test']:>7}"
            f"{100 * r['accuracy']:>9.1f}%{ci:>17}{cpd:>10}{r['forced']:>8}"
        )
    gap = result.raw_gap_text()
    if gap:
        lines.append(gap)
    return "\n".join(lines)


def _by_threshold(name: str, thresholds, values) -> str:
    return f"  {name:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(thresholds, values))


def console_lines(result: EvaluationResult) -> list[str]:
    """What ``evaluate`` prints after its settings: the features, the ``auto`` choices, the headline
    table (``summary_text``) and accuracy by threshold for each protocol (the live one with its
    contacts and touches per trial)."""
    cov = result.settings.get("covariance", "ml")
    features = "; ".join(
        f"{r['feature']} [{r['unit'].split(' (')[0]}] in {r['feature sets']}" for r in feature_rows(result)
    )
    lines = [f"features ({cov} class covariances): {features}"]
    for c in result.settings.get("auto_choice", []):
        lines.append(
            f"auto, fold {c['fold']}: {c['feature_set']} with {c['covariance']} covariances (inner balanced accuracy "
            f"{100 * c['inner_balanced_accuracy']:.1f} % on the training touches)"
        )
    th = result.thresholds
    lines += [summary_text(result), "sequential accuracy vs threshold (%), paper protocol:"]
    lines += [_by_threshold(fs, th, r.accuracy) for fs, r in result.sequential.items()]
    lines.append("in-order protocol (each test touch's contacts as recorded):")
    lines += [_by_threshold(fs, th, r.accuracy) for fs, r in result.in_order.items()]
    lines.append(
        "in-order repeated (live protocol: the class's next test touches in recorded order until decided; "
        "accuracy %, contacts / touches per trial, undecided of trials):"
    )
    for fs, r in result.in_order_repeated.items():
        lines.append(_by_threshold(fs, th, r.accuracy))
        lines.append(
            f"  {'':<10}"
            + " ".join(
                f"{t:g}:{c:.2f}c/{u:.2f}t/{f}of{n}"
                for t, c, u, f, n in zip(th, r.mean_contacts, r.mean_touches, r.forced, r.trials)
                if t in (0.0, 0.5, 0.9, 0.99)
            )
        )
    return lines


def write_evaluation(
    result: EvaluationResult, out_dir, plots: bool = True, formats: Sequence[str] = REPORT_FORMATS
) -> list[Path]:
    """Write ``evaluation.json``, ``evaluation.md``, ``evaluation.html``, ``summary.csv``,
    ``accuracy.csv``, ``baselines.csv``, ``confusion.csv``, ``contacts_distribution.csv``, ``in_order.csv`` and (with
    ``plots``) the PNG figures of ``plots.evaluation_plots`` into ``out_dir``, those of ``formats``
    (json, md with the PNGs, html, csv); returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = result.to_dict()
    images = []
    if plots and documents(formats):
        images = evaluation_plots(result, data)
    rep = build_report(result, data, images)
    ci = {
        fs: [fold_interval(fa[:, i]) for i in range(len(result.thresholds))] for fs, fa in result.fold_accuracy.items()
    }
    written = [write_json(out / "evaluation.json", data)] if "json" in formats else []
    written += rep.save(out, formats, "evaluation", image_dir=".")
    if "csv" in formats:
        written += [
            write_csv(out / "summary.csv", result.summary_rows(), SUMMARY_COLUMNS),
            write_csv(
                out / "accuracy.csv",
                threshold_rows(result.sequential, result.thresholds, ci),
                THRESHOLD_COLUMNS,
                THRESHOLD_CSV_FORMATS,
            ),
            write_csv(out / "baselines.csv", baseline_rows(data), BASELINE_COLUMNS, BASELINE_CSV_FORMATS),
            write_csv(out / "confusion.csv", confusion_rows(result, data), CONFUSION_COLUMNS),
            write_csv(
                out / "contacts_distribution.csv",
                contacts_distribution_rows(result.sequential, result.thresholds),
                contacts_distribution_columns(int(result.settings["max_contacts"])),
            ),
            write_csv(out / "in_order.csv", in_order_rows(result), IN_ORDER_COLUMNS, IN_ORDER_CSV_FORMATS),
        ]
    return written + ([out / name for name, _, _ in images] if "md" in formats else [])
