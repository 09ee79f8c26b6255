"""Colours and placement used to draw a session (one place, shared by the Rerun sink and blueprint)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.constants import CLASS_COLORS, COMP_FULL_SCALE, NO_CLASS_COLOR, SKIN_PART_SIZES
from perception.layout import taxel_layout, taxel_pitch

UNKNOWN_COLOR = NO_CLASS_COLOR
THRESHOLD_COLOR = (150, 150, 150)
#: One colour per skin part for the activation plot (left parts warm, right parts cool, torso grey-white).
PART_COLORS: dict[str, tuple[int, int, int]] = {
    "left_upper_arm": (240, 120, 80),
    "left_forearm": (250, 180, 60),
    "left_hand": (250, 230, 120),
    "right_upper_arm": (90, 140, 250),
    "right_forearm": (80, 200, 220),
    "right_hand": (150, 230, 160),
    "torso": (220, 220, 230),
}


def class_color(name: str | None) -> tuple[int, int, int]:
    return CLASS_COLORS.get(name or "", UNKNOWN_COLOR)


#: Highest value drawn as "no touch" on the heat map (the raw values are recorded exactly regardless).
NOISE_FLOOR = 4


def _value_lut() -> tuple[np.ndarray, np.ndarray]:
    """Per 8-bit value: packed RGBA colour (uint32) and point radius (layout units).

    Inferno from its 20 % point up, so an idle taxel (0) is a visible dark purple dot rather than
    black on the viewer's dark background. Colour and radius follow the square root of the value:
    human touches mostly give 20..100 of the 255 full scale, and a linear scale would draw them
    nearly as dark as no touch (taxel pitch is about 6.4 units, the largest radius 3.6).
    """
    # values up to NOISE_FLOOR (idle skin noise of the *_comp ports) draw as 0: the heat map does
    # not flicker with noise, and rows of an idle part are identical, which Rerun's LZ4 packs well
    frac = np.where(np.arange(256) <= NOISE_FLOOR, 0, np.arange(256)) / 255.0
    idx = np.round(255 * (0.2 + 0.8 * np.sqrt(frac))).astype(np.uint8)
    rgb = cv2.applyColorMap(idx[:, None], cv2.COLORMAP_INFERNO)[:, 0, ::-1].astype(np.uint32)
    rgba = (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | np.uint32(255)
    radii = (1.4 + 2.2 * np.sqrt(frac)).astype(np.float32)
    return rgba.astype(np.uint32), radii


VALUE_RGBA, VALUE_RADIUS = _value_lut()
FULL_SCALE = COMP_FULL_SCALE

#: Where each part is drawn on the body map (robot facing the reviewer: its right arm on the left).
#: part -> (x, y) offset on screen (y down) applied after flipping the layout's y axis (y up).
BODY_MAP_OFFSETS: dict[str, tuple[float, float]] = {
    "right_upper_arm": (-130.0, 109.0),
    "right_forearm": (-130.0, 191.0),
    "right_hand": (-160.0, 278.0),
    "torso": (-68.5, 85.0),
    "left_upper_arm": (130.0, 109.0),
    "left_forearm": (130.0, 191.0),
    "left_hand": (160.0, 278.0),
}

#: Feature-space extent (pressure, duration s) drawn when there is no model to size it from.
DEFAULT_FEATURE_RANGE = (1.0, 2.0)


def feature_extent(model) -> tuple[float, float, float]:
    """``(pressure max, duration max s, x scale)`` of the feature-space drawing.

    The extent covers every class Gaussian of ``model`` to 2.5 sd (duck-typed ``features``,
    ``means_``, ``covariances_``; None -> DEFAULT_FEATURE_RANGE). Pressure is drawn multiplied by
    the scale so that both axes have the same length on screen.
    """
    pmax, dmax = DEFAULT_FEATURE_RANGE
    try:
        feats = tuple(model.features)
        means = np.asarray(model.means_, dtype=float).reshape(-1, len(feats))
        covs = np.asarray(model.covariances_, dtype=float).reshape(len(means), len(feats), len(feats))
        sd = np.sqrt(np.maximum(np.einsum("kii->ki", covs), 0))
        top = means + 2.5 * sd  # on the model's scale; a log-scale model maps it back (monotone)
        to_units = getattr(model, "to_feature_units", None)
        if to_units is not None:
            top = np.asarray(to_units(top, feats), dtype=float)
        if "pressure" in feats:
            pmax = max(0.2, float(np.max(top[:, feats.index("pressure")])))
        if "duration" in feats:
            dmax = max(0.2, float(np.max(top[:, feats.index("duration")])))
    except (AttributeError, TypeError, ValueError):
        pass
    return pmax, dmax, dmax / pmax


#: Taxel pitch of the iCub skin, layout units: another array is drawn scaled to it, so that its
#: taxels get the same dot sizes in the Rerun view and the same pixel spacing on the heat map.
ICUB_TAXEL_PITCH = 6.4
#: Space between arrays drawn side by side (and right of an iCub body map), screen units.
ARRAY_GAP = 30.0


@dataclass(frozen=True)
class Placement:
    """Where a part is drawn: layout position ``p`` (y up) -> screen ``(p.x * scale + x, -p.y * scale + y)``."""

    scale: float
    offset: tuple[float, float]


def placements(parts) -> dict[str, Placement]:
    """Placement of every part of ``parts``: iCub parts at their place on the body map
    (``BODY_MAP_OFFSETS``, scale 1), any other array (``perception.layout.register_layout``)
    scaled to the iCub taxel pitch and laid out left to right, top-aligned, to the right of the
    body map when one is drawn."""
    out: dict[str, Placement] = {
        p: Placement(1.0, BODY_MAP_OFFSETS.get(p, (0.0, 0.0))) for p in parts if p in SKIN_PART_SIZES
    }
    cursor = 0.0
    if out:
        (_, x1), _ = _bounds({p: out[p] for p in out})
        cursor = x1 + ARRAY_GAP
    for part in parts:
        if part in out:
            continue
        pos = taxel_layout(part).positions
        scale = ICUB_TAXEL_PITCH / taxel_pitch(pos)
        x_min, y_max = float(pos[:, 0].min()) * scale, float(pos[:, 1].max()) * scale
        out[part] = Placement(scale, (cursor - x_min, 22.0 + y_max))  # top edge at y = 22 (room for its label)
        cursor += float(pos[:, 0].max()) * scale - x_min + ARRAY_GAP
    return out


def screen_positions(part: str, placement: Placement) -> np.ndarray:
    """``(m, 2)`` layout positions of ``part``'s pressure taxels, scaled (still y up, before the
    offset: what ``/skin/<part>/taxels`` holds under its transform)."""
    lay = taxel_layout(part)
    return (lay.positions[lay.taxel].astype(np.float64) * placement.scale).astype(np.float32)


def _bounds(places: dict[str, Placement]) -> tuple[tuple[float, float], tuple[float, float]]:
    xs, ys = [], []
    for part, place in places.items():
        pos = screen_positions(part, place)
        ox, oy = place.offset
        xs += [float(pos[:, 0].min()) + ox, float(pos[:, 0].max()) + ox]
        ys += [-float(pos[:, 1].max()) + oy - 22.0, -float(pos[:, 1].min()) + oy]
    if not xs:
        return (-250.0, 250.0), (-30.0, 300.0)
    return (min(xs) - 12.0, max(xs) + 12.0), (min(ys) - 6.0, max(ys) + 12.0)


def body_map_bounds(parts) -> tuple[tuple[float, float], tuple[float, float]]:
    """Screen x and y ranges that frame the drawn ``parts`` (with room for the labels)."""
    return _bounds(placements(parts))
