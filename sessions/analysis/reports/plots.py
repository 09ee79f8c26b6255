"""PNG plots of a summary, drawn with matplotlib (Agg, no display, no global pyplot state).

Each function returns PNG bytes. Colours per class are fixed so every plot of a report agrees.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY, TOUCH_CLASSES, class_hex

#: The class colours of perception.constants.CLASS_COLORS (shared with Rerun and the HTML report).
CLASS_COLOURS = {cls: class_hex(cls) for cls in TOUCH_CLASSES}
DPI = 90
#: Colour of each feature set in the accuracy-vs-threshold plots (experiment and evaluation).
FEATURE_SET_COLOURS = {"duration": "tab:red", "pressure": "tab:purple", "both": "tab:green"}


def _figure(
    w: float,
    h: float,
    left: float = 0.14,
    bottom: float = 0.15,
    right: float = 0.97,
    top: float = 0.9,
    wspace: float = 0.3,
):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # fixed margins: a layout engine (constrained/tight) costs an extra draw per figure
    fig = Figure(figsize=(w, h), dpi=DPI)
    fig.subplots_adjust(left=left, bottom=bottom, right=right, top=top, wspace=wspace)
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def confusion_png(counts: np.ndarray, percent: np.ndarray, threshold: float, title: str = "") -> bytes:
    """Confusion matrix, shape (K, K+1) (rows instructed, last column undecided), as a heat map of %."""
    fig = _figure(4.6, 3.8, left=0.17, bottom=0.14)
    ax = fig.add_subplot()
    pct = np.nan_to_num(np.asarray(percent, dtype=float))
    ax.imshow(pct, cmap="Blues", vmin=0, vmax=100)
    cols = list(TOUCH_CLASSES) + ["undec."]
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(TOUCH_CLASSES)), TOUCH_CLASSES)
    ax.set_xlabel("decided")
    ax.set_ylabel("instructed")
    for i in range(pct.shape[0]):
        for j in range(pct.shape[1]):
            if counts[i, j] == 0:  # empty cells stay empty, so the mistakes stand out
                continue
            ax.text(
                j,
                i,
                f"{pct[i, j]:.0f}%\n({counts[i, j]})",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if pct[i, j] > 60 else "black",
            )
    ax.set_title(title or f"Confusion at threshold {threshold:g}", fontsize=9)
    return _png(fig)


def accuracy_png(accuracy_rows: Sequence[dict], title: str = "Accuracy vs belief threshold") -> bytes:
    """Accuracy per threshold with its Wilson interval, and the paper's real-robot figures."""
    fig = _figure(4.8, 3.4)
    ax = fig.add_subplot()
    rows = [r for r in accuracy_rows if r["accuracy"] is not None]
    if rows:
        th = np.array([r["threshold"] for r in rows])
        acc = 100 * np.array([r["accuracy"] for r in rows])
        lo = 100 * np.array([r["ci_low"] for r in rows])
        hi = 100 * np.array([r["ci_high"] for r in rows])
        ax.errorbar(th, acc, yerr=[acc - lo, hi - acc], fmt="o-", capsize=4, label="this data (95 % Wilson CI)")
    pth = sorted(PAPER_ROBOT_ACCURACY)
    ax.plot(pth, [100 * PAPER_ROBOT_ACCURACY[t] for t in pth], "s--", color="grey", label="paper, real robot")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(0, 105)
    ax.set_xlabel("belief threshold")
    ax.set_ylabel("accuracy (%)")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    return _png(fig)


def decision_time_png(
    thresholds: np.ndarray, instructed: np.ndarray, forced: np.ndarray, contacts: np.ndarray, seconds: np.ndarray
) -> bytes:
    """Distributions of decision time over decided trials: contacts (histogram) and seconds per class.

    All inputs shape (N,): threshold, instructed class index (-1 none), forced flag, contacts used, s.
    """
    fig = _figure(7.6, 3.2, left=0.08, bottom=0.2)
    ax_c, ax_s = fig.subplots(1, 2)
    dec = ~np.asarray(forced, dtype=bool)
    ths = sorted(set(np.asarray(thresholds)[dec].tolist()))
    if ths:
        top = int(max(1, np.max(contacts[dec])))
        bins = np.arange(0.5, top + 1.5)
        ax_c.hist([contacts[dec & (thresholds == t)] for t in ths], bins=bins, label=[f"θ={t:g}" for t in ths])
        ax_c.legend(fontsize=7)
        ax_c.xaxis.get_major_locator().set_params(integer=True)
        # seconds per class and threshold as jittered points with the median marked (a strip
        # plot: cheaper to draw than box plots and shows every trial of a small session)
        rng = np.random.default_rng(0)
        labels, pos = [], 0
        for t in ths:
            for k, cls in enumerate(TOUCH_CLASSES):
                x = seconds[dec & (thresholds == t) & (instructed == k)]
                if len(x):
                    ax_s.scatter(pos + rng.uniform(-0.25, 0.25, len(x)), x, s=8, color=CLASS_COLOURS[cls], alpha=0.6)
                    ax_s.plot([pos - 0.35, pos + 0.35], [np.median(x)] * 2, color="black", linewidth=1.5)
                    labels.append(f"{cls}\n{t:g}")
                    pos += 1
        ax_s.set_xticks(range(len(labels)), labels, fontsize=6)
    ax_c.set_xlabel("contacts to decision")
    ax_c.set_ylabel("trials")
    ax_s.set_ylabel("seconds to decision")
    ax_c.set_title("Decision time (contacts)", fontsize=9)
    ax_s.set_title("Seconds to decision (bar: median)", fontsize=9)
    return _png(fig)


def _ellipse(ax, mean: np.ndarray, cov: np.ndarray, colour: str, n_sd: float = 2.0) -> None:
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    vals = np.clip(vals, 1e-12, None)
    angle = np.degrees(np.arctan2(vecs[1, -1], vecs[0, -1]))
    ax.add_patch(
        Ellipse(
            mean,
            2 * n_sd * np.sqrt(vals[-1]),
            2 * n_sd * np.sqrt(vals[0]),
            angle=angle,
            fill=False,
            edgecolor=colour,
            linewidth=1.5,
        )
    )


def feature_space_png(
    pressure: np.ndarray,
    duration: np.ndarray,
    instructed: np.ndarray,
    means: np.ndarray | None = None,
    covariances: np.ndarray | None = None,
    title: str = "Contacts in feature space",
) -> bytes:
    """Scatter of contacts (pressure, duration) coloured by instructed class, with 2-sd class ellipses.

    Args:
        pressure, duration, instructed: shape (M,); instructed is a class index (-1 none).
        means, covariances: shapes (K, 2) and (K, 2, 2) in (pressure, duration) order, from the
            touch model; when None the ellipses come from the contacts themselves.
    """
    fig = _figure(4.8, 3.8)
    ax = fig.add_subplot()
    for k, cls in enumerate(TOUCH_CLASSES):
        m = instructed == k
        c = CLASS_COLOURS[cls]
        ax.scatter(pressure[m], duration[m], s=10, color=c, alpha=0.6, label=cls)
        if means is not None and covariances is not None:
            _ellipse(ax, means[k], covariances[k], c)
        elif m.sum() >= 3:
            _ellipse(
                ax, np.array([pressure[m].mean(), duration[m].mean()]), np.cov(np.vstack([pressure[m], duration[m]])), c
            )
    other = instructed < 0
    if other.any():
        ax.scatter(pressure[other], duration[other], s=10, color="grey", alpha=0.5, label="not instructed")
    ax.set_xlabel("pressure (normalised)")
    ax.set_ylabel("duration (s)")
    ax.legend(fontsize=7)
    src = "model" if means is not None else "contacts"
    ax.set_title(f"{title} (ellipses: 2 sd, {src})", fontsize=9)
    ax.autoscale_view()
    return _png(fig)


def speed_accuracy_png(
    rows: Sequence[dict], title: str = "Speed-accuracy trade-off of the belief threshold", series_key: str | None = None
) -> bytes:
    """Accuracy against expected contacts and seconds per trial, one point per threshold.

    ``rows``: ``stats.speed_accuracy_rows`` (optionally with a ``series_key`` column, e.g. with vs
    without adaptation, one line each). The pooled rows (``participant == "all"``) are drawn bold
    with their thresholds labelled; each participant is a thin line of the same colour.
    """
    fig = _figure(8.4, 3.5, left=0.08, bottom=0.15, wspace=0.22)
    axes = fig.subplots(1, 2)
    series = list(dict.fromkeys(r.get(series_key) if series_key else None for r in rows))
    palette = [
        "#1f77b4",
        "#d62728",
        "#2ca02c",
        "#9467bd",
        "#ff7f0e",
        "#8c564b",
        "#e377c2",
        "#7f7f7f",
        "#bcbd22",
        "#17becf",
    ]  # the first five as before; ten series (a sweep's configurations) stay apart
    for si, name in enumerate(series):
        colour = palette[si % len(palette)]
        mine = [r for r in rows if (r.get(series_key) if series_key else None) == name and r["accuracy"] is not None]
        people = list(dict.fromkeys(r["participant"] for r in mine))
        for ax, key in zip(axes, ("contacts_mean", "seconds_mean")):
            for p in people:
                pr = sorted(
                    (r for r in mine if r["participant"] == p and r.get(key) is not None), key=lambda r: r["threshold"]
                )
                if not pr:
                    continue
                x = np.array([r[key] for r in pr])
                y = 100 * np.array([r["accuracy"] for r in pr])
                if p == "all":
                    ax.plot(
                        x,
                        y,
                        "o-",
                        color=colour,
                        linewidth=2.2,
                        label=str(name) if name is not None else "pooled",
                        zorder=3,
                    )
                    for r, xi, yi in zip(pr, x, y):  # the rightmost label to the left: it stays in the axes
                        right = len(x) > 1 and xi == x.max()
                        ax.annotate(
                            f"{r['threshold']:g}",
                            (xi, yi),
                            textcoords="offset points",
                            xytext=(-3, -9) if right else (3, -9),
                            ha="right" if right else "left",
                            fontsize=6,
                            color=colour,
                        )
                else:
                    ax.plot(x, y, "-", color=colour, linewidth=0.6, alpha=0.35)
    accs = [100 * r["accuracy"] for r in rows if r["accuracy"] is not None]
    bottom = max(0.0, 5 * np.floor((min(accs) - 3) / 5)) if accs else 0.0  # room for the data, not for 0 %
    for ax, label in zip(axes, ("expected contacts per trial", "expected seconds per trial")):
        ax.set_xlabel(label)
        ax.set_ylim(bottom, 101)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("accuracy (%)")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title + " (bold: pooled, labels: threshold; thin: participants)", fontsize=9)
    return _png(fig)


def rate_heatmap(
    ax,
    rate: np.ndarray,
    columns: Sequence[str],
    rows: Sequence[str],
    title: str,
    digits: int = 0,
    fontsize: float = 7,
    tick_fontsize: float | None = 7,
    rotation: float = 60,
    max_annotated: int = 12,
    xlabel: str = "decided",
    ylabel: str = "true",
) -> None:
    """A row-normalised confusion (fractions 0..1, shape (R, C)) on ``ax`` as a blue heat map, each
    cell written as % with ``digits`` decimals (up to ``max_annotated`` rows)."""
    ax.imshow(rate, vmin=0, vmax=1, cmap="Blues")
    if rate.shape[0] <= max_annotated:
        for i in range(rate.shape[0]):
            for j in range(rate.shape[1]):
                ax.text(
                    j,
                    i,
                    f"{100 * rate[i, j]:.{digits}f}",
                    ha="center",
                    va="center",
                    fontsize=fontsize,
                    color="white" if rate[i, j] > 0.6 else "black",
                )
    ax.set_xticks(range(len(columns)), columns, rotation=rotation, fontsize=tick_fontsize)
    ax.set_yticks(range(len(rows)), rows, fontsize=tick_fontsize)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
