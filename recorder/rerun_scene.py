"""The drawings of a session's .rrd. The static scene, drawn once at the start of each segment: the
body map's skin parts, the posterior series, and the feature space with the model's class Gaussians
(``RerunSink`` logs these entities static). On the timelines: the adapted Gaussians of ``run
--adapt`` (``adapted_gaussians``, through ``class_strips`` like the trained ones) and the
"posterior now" bars (``posterior_bars``). Layout and colours: ``style``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from perception.constants import TOUCH_CLASSES
from perception.layout import taxel_layout
from perception.model import feature_units

from . import rerun_rows as R
from . import style

#: An entity to log static: ``(entity path, archetype)``.
Entity = tuple[str, Any]


def safe_name(s: Any) -> str:
    """An entity-path-safe version of a part or class name."""
    out = re.sub(r"[^A-Za-z0-9_\-]", "_", str(s))
    return out or "unknown"


@dataclass(frozen=True)
class FeatureFrame:
    """The feature space's drawing frame: x = pressure * ``scale``, y = -duration; ``pmax`` (pressure)
    and ``dmax`` (duration, s) are the axes' extents (``style.feature_extent``)."""

    scale: float
    pmax: float
    dmax: float


def posterior_series() -> list[Entity]:
    """The posterior plot's series: one line per class, the threshold, the trial-start markers."""
    out: list[Entity] = [
        (f"/perception/posterior/{cls}", rr.SeriesLines(names=cls, colors=style.class_color(cls), widths=2.0))
        for cls in TOUCH_CLASSES
    ]
    out.append(
        ("/perception/posterior/threshold", rr.SeriesLines(names="threshold", colors=style.THRESHOLD_COLOR, widths=1.0))
    )
    out.append(
        (
            "/perception/posterior/trial_start",
            rr.SeriesPoints(names="trial start", colors=(235, 235, 235), markers="down", marker_sizes=4.0),
        )
    )
    return out


#: What a label or decision is drawn as on the labels plot: the touches 1..4 (``TOUCH_CLASSES``
#: order), other 5, none (no label) 0.
LABEL_CODES: dict[str, int] = {**{c: i + 1 for i, c in enumerate(TOUCH_CLASSES)}, "other": len(TOUCH_CLASSES) + 1}
#: The labels plot's key (its view name says it).
LABEL_KEY = " ".join(f"{v} {k}" for k, v in LABEL_CODES.items()) + " 0 none"


def label_code(label: str | None) -> int:
    """A label's (or decided touch's) value on the labels plot (``LABEL_CODES``; 0: none)."""
    return LABEL_CODES.get(str(label), 0)


def label_series(path: str, name: str, color: tuple[int, int, int]) -> Entity:
    """A label track: a step line (held until the next label), never averaged when zoomed out."""
    return (
        path,
        rr.SeriesLines(names=name, colors=color, widths=2.5, interpolation_mode="StepAfter", aggregation_policy="Off"),
    )


def part_entities(part: str, place: style.Placement) -> list[Entity]:
    """The static drawing of a skin part on the body map at ``place``: its frame, taxels, outline,
    label and activation series."""
    out: list[Entity] = []
    layout = taxel_layout(part)
    ox, oy = place.offset
    base = f"/skin/{part}"
    # flip the layout's y-up into the view's y-down and place the part on the body map (an
    # array other than the iCub's: scaled to the iCub taxel pitch, beside it)
    out.append((base, rr.Transform3D(translation=[ox, oy, 0.0], mat3x3=np.diag([1.0, -1.0, 1.0]))))
    pos = style.screen_positions(part, place)
    out.append((f"{base}/taxels", rr.Points2D(pos)))
    if len(layout.outlines):
        strips = np.concatenate([layout.outlines, layout.outlines[:, :1]], axis=1) * place.scale
        out.append((f"{base}/outline", rr.LineStrips2D(strips, colors=(90, 90, 100), radii=0.25)))
    top = float(pos[:, 1].max()) + 12.0
    out.append(
        (
            f"{base}/label",
            rr.Points2D(
                [[float(pos[:, 0].mean()), top]],
                labels=[part.replace("_", " ")],
                radii=0.1,
                colors=(220, 220, 220),
                show_labels=True,
            ),
        )
    )
    out.append(
        (
            f"{base}/activation",
            rr.SeriesLines(
                names=part.replace("_", " "), widths=1.5, colors=style.PART_COLORS.get(part, style.UNKNOWN_COLOR)
            ),
        )
    )
    return out


def feature_space(model: Any) -> tuple[FeatureFrame, list[Entity]]:
    """The feature-space view of ``model`` (duck-typed ``classes``, ``features``, ``means_`` (K, d),
    ``covariances_`` (K, d, d); None: axes only): its frame, and the axes, ticks, labels and the
    class Gaussians (1 and 2 sigma ellipses, or bands for one feature) to draw once."""
    out: list[Entity] = []
    means: np.ndarray | None = None
    covs: np.ndarray | None = None
    feats: tuple[str, ...] = ()
    classes: tuple[str, ...] = ()
    if model is not None:
        try:
            feats = tuple(model.features)
            classes = tuple(model.classes)
            means = np.asarray(model.means_, dtype=float).reshape(len(classes), len(feats))
            covs = np.asarray(model.covariances_, dtype=float).reshape(len(classes), len(feats), len(feats))
        except (AttributeError, TypeError, ValueError):
            means = None
    pi = feats.index("pressure") if "pressure" in feats else None
    di = feats.index("duration") if "duration" in feats else None
    pmax, dmax, scale = style.feature_extent(model if means is not None else None)
    frame = FeatureFrame(scale, pmax, dmax)
    root = "/perception/feature_space"

    def xy(p: ArrayLike, d: ArrayLike) -> np.ndarray:
        return np.stack([np.asarray(p) * scale, -np.asarray(d)], -1)

    # axes with ticks
    axes = [xy([0, pmax], [0, 0]), xy([0, 0], [0, dmax])]
    out.append((f"{root}/axes", rr.LineStrips2D(axes, colors=(160, 160, 160), radii=0.004 * dmax)))
    pticks = _nice_ticks(pmax)
    dticks = _nice_ticks(dmax)
    tick_pos = np.concatenate(
        [xy(pticks, np.full(len(pticks), -0.04 * dmax)), xy(np.full(len(dticks), -0.06 * pmax), dticks)]
    )
    tick_lab = [f"{v:g}" for v in pticks] + [f"{v:g} s" for v in dticks]
    out.append(
        (
            f"{root}/ticks",
            rr.Points2D(tick_pos, labels=tick_lab, radii=0.002 * dmax, colors=(160, 160, 160), show_labels=True),
        )
    )
    out.append(
        (
            f"{root}/axis_labels",
            rr.Points2D(
                np.concatenate([xy([pmax * 0.5], [-0.1 * dmax]), xy([-0.16 * pmax], [dmax * 1.04])]),
                labels=["pressure (normalised)", "duration (s)"],
                radii=0.002 * dmax,
                colors=(200, 200, 200),
                show_labels=True,
            ),
        )
    )
    out.append((root, rr.AnyValues(x_scale=scale, x_feature="pressure", y_feature="duration (negated)")))
    if means is None or covs is None or (pi is None and di is None):
        return frame, out
    to_units = getattr(model, "to_feature_units", None)
    for k, cls in enumerate(classes):
        strips, centre = class_strips(
            frame,
            means[k],
            covs[k],
            pi,
            di,
            None if to_units is None else lambda z, f: to_units(z, [feats[i] for i in f]),
        )
        color = style.class_color(cls)
        out.append(
            (
                f"{root}/classes/{safe_name(cls)}",
                rr.LineStrips2D(strips, colors=color, radii=0.006 * dmax, labels=[cls] + [""] * (len(strips) - 1)),
            )
        )
        out.append(
            (
                f"{root}/classes/{safe_name(cls)}/mean",
                rr.Points2D(centre, colors=color, radii=0.012 * dmax, labels=[cls], show_labels=True),
            )
        )
    return frame, out


def class_strips(
    frame: FeatureFrame,
    mean: np.ndarray,
    cov: np.ndarray,
    pi: int | None,
    di: int | None,
    to_units: Callable[[np.ndarray, list[int]], np.ndarray] | None = None,
) -> tuple[list[np.ndarray], np.ndarray]:
    """One class Gaussian in feature-space coordinates: its 1 and 2 sigma ellipses (or bands
    for a one-feature model) and its centre. ``to_units(points, columns)`` maps points on the
    model's scale (the columns ``columns`` of its features) back to feature units (a model on the
    log scale, ``perception.model``); None: the model's scale is the features' own."""
    scale, pmax, dmax = frame.scale, frame.pmax, frame.dmax
    back = to_units or (lambda z, cols: np.asarray(z, float))

    def xy(p: ArrayLike, d: ArrayLike) -> np.ndarray:
        return np.stack([np.asarray(p) * scale, -np.asarray(d)], -1)

    strips: list[np.ndarray] = []
    if pi is not None and di is not None:
        c2 = cov[np.ix_([pi, di], [pi, di])]
        w, v = np.linalg.eigh(c2)
        ang = np.linspace(0, 2 * np.pi, 73)
        circle = np.stack([np.cos(ang), np.sin(ang)], -1)
        for n_sd in (1.0, 2.0):
            pts = back(mean[[pi, di]] + n_sd * (circle * np.sqrt(np.maximum(w, 0))) @ v.T, [pi, di])
            strips.append(xy(pts[:, 0], pts[:, 1]))
        centre_pd = back(mean[[pi, di]][None, :], [pi, di])[0]
        centre = xy([centre_pd[0]], [centre_pd[1]])
    elif pi is not None:  # pressure only: vertical bands at mean +- 1, 2 sd
        s = math.sqrt(max(float(cov[pi, pi]), 0.0))
        for n_sd in (-2, -1, 1, 2):
            p = float(back(np.array([[mean[pi] + n_sd * s]]), [pi])[0, 0])
            strips.append(xy([p, p], [0, dmax]))
        centre = xy([float(back(np.array([[mean[pi]]]), [pi])[0, 0])], [0.0])
    else:  # duration only: horizontal bands
        assert di is not None  # one of the two is there (the callers check)
        s = math.sqrt(max(float(cov[di, di]), 0.0))
        for n_sd in (-2, -1, 1, 2):
            d = float(back(np.array([[mean[di] + n_sd * s]]), [di])[0, 0])
            strips.append(xy([0, pmax], [d, d]))
        centre = xy([0.0], [float(back(np.array([[mean[di]]]), [di])[0, 0])])
    return strips, centre


def adapted_gaussians(frame: FeatureFrame, e: Any) -> list[Entity]:
    """The adapted class Gaussians of a ``ModelUpdate`` (``run --adapt``) in the feature space:
    1 and 2 sigma ellipses under ``/perception/feature_space/adapted/<class>`` and their mean
    (``/mean``), logged on the trial timeline beside the trained ones (static); none when the
    model has neither pressure nor duration."""
    feats = tuple(e.features)
    pi = feats.index("pressure") if "pressure" in feats else None
    di = feats.index("duration") if "duration" in feats else None
    out: list[Entity] = []
    if pi is not None or di is not None:
        dmax = frame.dmax
        scale = np.asarray(e.transform_scale, float)
        to_units = None if e.transform == "none" else lambda z, cols: feature_units(z, e.transform, scale[cols])
        for k, cls in enumerate(e.classes):
            strips, centre = class_strips(frame, np.asarray(e.means[k]), np.asarray(e.covariances[k]), pi, di, to_units)
            color = style.class_color(cls)
            out.append(
                (
                    f"/perception/feature_space/adapted/{safe_name(cls)}",
                    rr.LineStrips2D(
                        strips,
                        colors=color,
                        radii=0.004 * dmax,
                        labels=[f"{cls} (adapted)"] + [""] * (len(strips) - 1),
                    ),
                )
            )
            out.append(
                (
                    f"/perception/feature_space/adapted/{safe_name(cls)}/mean",
                    rr.Points2D(centre, colors=color, radii=0.008 * dmax),
                )
            )
    return out


def _nice_ticks(vmax: float) -> np.ndarray:
    step = 10 ** math.floor(math.log10(vmax / 4)) if vmax > 0 else 1.0
    for m in (1, 2, 2.5, 5, 10):
        if vmax / (step * m) <= 5:
            step *= m
            break
    return np.arange(step, vmax + 1e-9, step)


#: Posterior-now bars: half width of a bar (x units; bars at x = 0..K-1, height = p).
_BAR_HALF_WIDTH = 0.32


def posterior_bars(post: np.ndarray, threshold: float | None) -> list[Any]:
    """The "posterior now" drawing: a bar per class (x = class index, height = probability) in the
    class colour, labelled ``class p``, and a grey line at the threshold. Drawn in a 2D view since
    Rerun's BarChart has one colour and numbered bars only; each bar is a comb of thin vertical
    strips (a strip's round caps would add its radius to a single thick strip's height)."""
    k = len(TOUCH_CLASSES)
    p = np.clip(np.nan_to_num(np.asarray(post, dtype=float).reshape(-1)[:k]), 0.0, 1.0)
    tpl = _bar_template(k, threshold)
    points = tpl["x"].copy()
    points[: k * _BAR_STRIPS, 1, 1] = -np.repeat(np.maximum(p, 0.004), _BAR_STRIPS)  # a 2D view's y axis points down
    labels = [""] * len(points)
    first = k * _BAR_STRIPS  # then one label strip per class under its bar, then the threshold's
    for i, (c, v) in enumerate(zip(TOUCH_CLASSES, p)):
        labels[first + i] = f"{c} {v:.2f}"
    if threshold is not None:
        labels[-1] = f"threshold {threshold:g}"
    return R.line_strips(points, tpl["colors"], tpl["radii"], tuple(labels), True)


_BAR_STRIPS = 9


@lru_cache(maxsize=16)
def _bar_template(k: int, threshold: float | None) -> dict[str, Any]:
    offsets = np.linspace(-_BAR_HALF_WIDTH, _BAR_HALF_WIDTH, _BAR_STRIPS)
    n = k * _BAR_STRIPS
    x = np.zeros((n + k + 2 * (threshold is not None), 2, 2))
    x[:n, :, 0] = (np.arange(k)[:, None] + offsets[None, :]).reshape(-1)[:, None]
    # label strips: a hairline under each bar (y down: +0.07 is below the axis), carrying its label
    x[n : n + k, :, 0] = np.arange(k)[:, None] + np.array([-_BAR_HALF_WIDTH, _BAR_HALF_WIDTH])[None, :]
    x[n : n + k, :, 1] = 0.07
    colors = [tuple(style.class_color(c)) for c in TOUCH_CLASSES for _ in range(_BAR_STRIPS)]
    colors += [tuple(style.class_color(c)) for c in TOUCH_CLASSES]
    radii = [_BAR_HALF_WIDTH / (_BAR_STRIPS - 1)] * n + [0.004] * k
    if threshold is not None:  # a line across the bars, then a short strip right of them with the label
        x[-2] = [[-0.5, -threshold], [k - 0.5, -threshold]]
        x[-1] = [[k - 0.45, -threshold], [k + 0.75, -threshold]]
        colors += [tuple(style.THRESHOLD_COLOR)] * 2
        radii += [0.006, 0.006]
    return {"x": x, "colors": tuple(colors), "radii": tuple(radii)}
