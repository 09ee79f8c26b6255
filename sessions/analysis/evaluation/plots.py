"""The evaluation's figures as PNG bytes: accuracy and evidence against the threshold, sequential and
baseline confusion matrices, and the contact features per class."""

from __future__ import annotations

import numpy as np

from perception.constants import CLASS_COLORS, class_hex
from perception.decision import confusion_counts

from ..reports.plots import FEATURE_SET_COLOURS, _png, rate_heatmap
from ..reports.sequential import threshold_key
from .results import EvaluationResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _done(plt, fig) -> bytes:
    fig.tight_layout()
    png = _png(fig)
    plt.close(fig)
    return png


def evaluation_plots(result: EvaluationResult, data: dict) -> list[tuple[str, str, bytes]]:
    """``(file name, title, PNG)`` of every figure: ``accuracy_vs_threshold.png``,
    ``confusion_<threshold>.png`` per confusion threshold, ``confusion_baselines.png`` (when there are
    baselines) and ``features.png`` (when ``result.scatter`` is set). ``data``: ``result.to_dict()``."""
    plt = _pyplot()
    out: list[tuple[str, str, bytes]] = []
    name = result.settings.get("dataset", "recorded data")
    thresholds, classes = result.thresholds, result.classes
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100)
    for fs, d in data["sequential"].items():
        colour = FEATURE_SET_COLOURS.get(fs)
        acc = np.array(list(d["accuracy"].values()))
        ci = np.array(list(d["ci_folds"].values()), dtype=np.float64)
        ax.plot(thresholds, 100 * acc, "o-", ms=3, color=colour, label=f"sequential, {fs}")
        ax.fill_between(thresholds, 100 * ci[:, 0], 100 * ci[:, 1], color=colour, alpha=0.15)
        ax2.plot(thresholds, list(d["contacts_per_decision"].values()), "o-", ms=3, color=colour, label=fs)
    styles = {"svm": ("tab:blue", "--"), "logreg": ("tab:orange", "--"), "raw-svm": ("black", ":")}
    for key, s in result.single.items():
        if key in styles and len(s.classes) == len(classes):
            ax.axhline(100 * s.accuracy, color=styles[key][0], ls=styles[key][1], lw=1.2, label=s.description)
    ax.set_xlabel("belief threshold")
    ax.set_ylabel("class-balanced accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title(
        f"{name}: {len(classes)} classes, {result.settings['folds']}-fold CV\n(bands: 95 % CI over folds)", fontsize=10
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    ax2.set_xlabel("belief threshold")
    ax2.set_ylabel("contacts per decision")
    ax2.set_title("Evidence used per decision", fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    out.append(("accuracy_vs_threshold.png", "Accuracy and contacts per decision vs threshold", _done(plt, fig)))

    size = 4.2 if len(classes) <= 4 else 5.5
    seq = data["sequential"]
    for t in result.confusion_thresholds:
        kk = threshold_key(t)
        fig, axes = plt.subplots(1, len(seq), figsize=(size * len(seq), size + 0.3), dpi=100)
        for ax, (fs, d) in zip(np.atleast_1d(axes), seq.items()):
            cm = d["confusion"][kk]
            rate_heatmap(ax, np.array(cm["rate"]), cm["columns"], classes, f"{fs}: {100 * d['accuracy'][kk]:.1f} %")
        fig.suptitle(f"{name}: sequential decisions at threshold {kk} (% of trials)", fontsize=10)
        out.append((f"confusion_{kk}.png", f"Sequential confusion at threshold {kk}", _done(plt, fig)))
    if result.single:
        ncol = min(4, len(result.single))
        nrow = -(-len(result.single) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(size * ncol, (size + 0.5) * nrow), dpi=100, squeeze=False)
        for ax in axes.ravel()[len(result.single) :]:
            ax.axis("off")
        for ax, s in zip(axes.ravel(), result.single.values()):
            m = confusion_counts(s.y_true, s.y_pred, len(s.classes))[:, :-1]
            units = {"touch": "touches", "contact": "contacts"}.get(s.unit, s.unit)
            rate_heatmap(
                ax,
                m / np.maximum(m.sum(axis=1, keepdims=True), 1),
                s.classes,
                s.classes,
                f"{s.description}\n[{'+'.join(s.features)}] {100 * s.accuracy:.1f} % of {len(s.y_true)} {units}",
                fontsize=6,
            )
        fig.suptitle(f"{name}: single-decision baselines (% of test units)", fontsize=10)
        out.append(("confusion_baselines.png", "Single-decision baselines' confusion", _done(plt, fig)))
    if result.scatter is not None:
        out.append(
            (
                "features.png",
                "Contact features per class",
                features_png(result.scatter, result.info.get("synthetic_ranges"), name),
            )
        )
    return out


def features_png(scatter: dict, synthetic: dict | None, name: str) -> bytes:
    """Pressure against duration of every contact, coloured by class; the synthetic iCub sets' medians
    and 10-90 % ranges as squares. ``scatter``: ``{"X": (M, 2), "y": (M,), "classes": names}``."""
    plt = _pyplot()
    X, y, classes = np.asarray(scatter["X"]), np.asarray(scatter["y"]), scatter["classes"]
    fig, ax = plt.subplots(figsize=(7.5, 5), dpi=100)
    cmap = plt.get_cmap("tab20" if len(classes) > 10 else "tab10")
    for k, c in enumerate(classes):
        m = y == k
        # a touch class in the project's one colour table; the data set's other labels in tab colours
        colour = class_hex(c) if c in CLASS_COLORS else cmap(k)
        ax.scatter(X[m, 1], X[m, 0], s=6, alpha=0.5, color=colour, label=scatter.get("labels", classes)[k])
    if synthetic:
        for c, r in synthetic.items():
            p, d = r["pressure"], r["duration"]
            ax.errorbar(
                [d["p50"]],
                [p["p50"]],
                xerr=[[d["p50"] - d["p10"]], [d["p90"] - d["p50"]]],
                yerr=[[p["p50"] - p["p10"]], [p["p90"] - p["p50"]]],
                fmt="s",
                ms=7,
                mfc="none",
                color="black",
                lw=1,
                capsize=2,
            )
            ax.annotate(
                f"iCub synthetic {c}", (d["p50"], p["p50"]), fontsize=7, xytext=(4, 4), textcoords="offset points"
            )
    ax.set_xscale("log")
    ax.set_xlabel("contact duration (s, log)")
    ax.set_ylabel("contact pressure (fraction of sensor full scale)")
    ax.set_title(f"{name}: contact features per class\n(squares: synthetic iCub sets, median and 10-90 %)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2, loc="upper left")
    return _done(plt, fig)
