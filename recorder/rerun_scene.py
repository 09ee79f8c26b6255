"""The static scene of a session's .rrd, drawn once at the start of each segment: the body map's
skin parts, the posterior series, and the feature space with the model's class Gaussians
(``RerunSink`` logs these entities static; ``class_strips`` also draws the adapted Gaussians of
``run --adapt`` on the trial timeline). Layout and colours: ``style``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from perception.constants import TOUCH_CLASSES
from perception.layout import taxel_layout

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
    for k, cls in enumerate(classes):
        strips, centre = class_strips(frame, means[k], covs[k], pi, di)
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
    frame: FeatureFrame, mean: np.ndarray, cov: np.ndarray, pi: int | None, di: int | None
) -> tuple[list[np.ndarray], np.ndarray]:
    """One class Gaussian in feature-space coordinates: its 1 and 2 sigma ellipses (or bands
    for a one-feature model) and its centre."""
    scale, pmax, dmax = frame.scale, frame.pmax, frame.dmax

    def xy(p: ArrayLike, d: ArrayLike) -> np.ndarray:
        return np.stack([np.asarray(p) * scale, -np.asarray(d)], -1)

    strips: list[np.ndarray] = []
    if pi is not None and di is not None:
        c2 = cov[np.ix_([pi, di], [pi, di])]
        w, v = np.linalg.eigh(c2)
        ang = np.linspace(0, 2 * np.pi, 73)
        circle = np.stack([np.cos(ang), np.sin(ang)], -1)
        for n_sd in (1.0, 2.0):
            pts = mean[[pi, di]] + n_sd * (circle * np.sqrt(np.maximum(w, 0))) @ v.T
            strips.append(xy(pts[:, 0], pts[:, 1]))
    elif pi is not None:  # pressure only: vertical bands at mean +- 1, 2 sd
        s = math.sqrt(max(float(cov[pi, pi]), 0.0))
        for n_sd in (-2, -1, 1, 2):
            p = mean[pi] + n_sd * s
            strips.append(xy([p, p], [0, dmax]))
    else:  # duration only: horizontal bands
        s = math.sqrt(max(float(cov[di, di]), 0.0))
        for n_sd in (-2, -1, 1, 2):
            d = mean[di] + n_sd * s
            strips.append(xy([0, pmax], [d, d]))
    centre = xy([mean[pi] if pi is not None else 0.0], [mean[di] if di is not None else 0.0])
    return strips, centre


def _nice_ticks(vmax: float) -> np.ndarray:
    step = 10 ** math.floor(math.log10(vmax / 4)) if vmax > 0 else 1.0
    for m in (1, 2, 2.5, 5, 10):
        if vmax / (step * m) <= 5:
            step *= m
            break
    return np.arange(step, vmax + 1e-9, step)
