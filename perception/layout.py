"""2-D taxel layouts of the iCub skin parts, for drawing and for contact area.

Each part's port is a run of 12-value triangle slots (docs/icub.md 1.2). A present triangle has 10
pressure taxels and 2 thermal pads (offsets 6 and 10); an absent slot broadcasts zeros. Taxel
positions inside a triangle are the ``Triangle_10pad.h`` offsets scaled by 1/40 (docs/icub.md 1.6),
so one layout unit is one skinGui unit, about 1 mm on the robot (triangle side 27.5 units).

The real skinGui files place each triangle by hand; those files are not shipped here, so present
triangles are tiled in rows of alternating up/down triangles (documented approximation, same
taxel pitch and neighbour structure as the robot). Which slots are present follows the V2 counts of
docs/icub.md: upper arm 40 of 64 slots, forearm 24 of 32, torso 44 of 64; the hand has 5 fingertips
(indices 0-59) and the palm (96-143, thermal pads at palm-local 11, 23, 35, 43).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .constants import SKIN_PART_SIZES, THERMAL_PAD_OFFSETS, TRIANGLE_SIZE
from .errors import ConfigError

#: Taxel offsets inside a triangle_10pad, skinGui units x40 (Triangle_10pad.h, docs/icub.md 1.6).
TRIANGLE_TAXEL_OFFSETS = np.array(
    [
        [257.2, 0.0], [385.83, -222.83], [128.62, -222.83], [0.0, 0.0],
        [-128.62, -222.83], [-385.83, -222.83], [-256.3, -147.64], [-257.2, 0.0],
        [-128.62, 222.83], [0.0, 445.54], [0.0, 296.55], [128.62, 222.83],
    ],
    dtype=np.float64,
) / 40.0
#: Triangle outline before rotation, skinGui units.
TRIANGLE_OUTLINE = np.array([[-55 / 4, -32.5 / 4], [55 / 4, -32.5 / 4], [0.0, 63 / 4]])
_TRI_SIDE = 55 / 2
_TRI_HEIGHT = 63 / 4 + 32.5 / 4
#: Two taxels closer than this (layout units) are neighbours (taxel pitch is about 6.4).
NEIGHBOUR_DISTANCE = 8.0

#: part kind -> (present triangle slots, columns of the tiling)
_TRIANGLE_PARTS = {
    "upper_arm": (range(40), 8),
    "forearm": (range(24), 8),
    "torso": (range(44), 11),
}
_PALM_THERMAL_LOCAL = (11, 23, 35, 43)


@dataclass(frozen=True, eq=False)
class TaxelLayout:
    """Where each value of a part's port sits, and what it is.

    Attributes:
        part: skin part name.
        positions: shape ``(n, 2)`` float32, layout units (about mm), x right, y up; zeros where absent.
        taxel: shape ``(n,)`` bool, True for a pressure taxel (not a thermal pad, not an absent slot).
        thermal: shape ``(n,)`` bool, True for a thermal pad of a present triangle.
        triangle: shape ``(n,)`` int, triangle slot of each value (index // 12).
        outlines: shape ``(T, 3, 2)`` float32, outline of each present triangle (empty for the hand).
        neighbours: shape ``(E, 2)`` int, index pairs (i < j) of neighbouring pressure taxels.
    """

    part: str
    positions: np.ndarray
    taxel: np.ndarray
    thermal: np.ndarray
    triangle: np.ndarray
    outlines: np.ndarray
    neighbours: np.ndarray

    @property
    def size(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_taxels(self) -> int:
        return int(self.taxel.sum())


def _part_kind(part: str) -> str:
    if part not in SKIN_PART_SIZES:
        raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
    return part.removeprefix("left_").removeprefix("right_")


def _tile_triangles(slots: range, columns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (T,2), orientations (T,) in radians and outlines (T,3,2) of a strip tiling."""
    k = np.arange(len(slots))
    row, col = k // columns, k % columns
    down = (row + col) % 2 == 1
    cx = col * _TRI_SIDE / 2
    # a down triangle shares its base with the strip's top edge
    cy = row * _TRI_HEIGHT + np.where(down, 63 / 4 - 32.5 / 4, 0.0)
    theta = np.where(down, np.pi, 0.0)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (T,2,2)
    centres = np.stack([cx, cy], -1)
    outlines = centres[:, None, :] + np.einsum("tij,vj->tvi", rot, TRIANGLE_OUTLINE)
    return centres, rot, outlines


#: Layouts of non-iCub tactile arrays registered by name (``register_layout``).
_ARRAY_LAYOUTS: dict[str, TaxelLayout] = {}


def register_layout(part: str, positions, neighbour_distance: float = NEIGHBOUR_DISTANCE) -> TaxelLayout:
    """Register the layout of a non-iCub tactile array, so ``taxel_layout(part)`` and
    ``perception.sensation.segment`` work on it (every value is a pressure taxel, no thermal pads).

    Args:
        part: a name that is not an iCub part (e.g. ``"epi_head"``).
        positions: shape ``(n, 2)`` taxel positions, layout units (about mm).
        neighbour_distance: two taxels closer than this are neighbours.
    """
    if part in SKIN_PART_SIZES:
        raise ConfigError(f"{part!r} is an iCub skin part; its layout is fixed")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) < 1 or not np.all(np.isfinite(pos)):
        raise ConfigError(f"layout positions for {part!r} must be a finite (n, 2) array, got shape {pos.shape}")
    n = len(pos)
    from scipy.spatial import cKDTree

    # pairs closer than the distance, without the (n, n) distance matrix (3,456 taxels: 190 MB)
    pairs = cKDTree(pos).query_pairs(np.nextafter(neighbour_distance, 0.0), output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else np.zeros((0, 2), np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    layout = TaxelLayout(
        part=part, positions=pos.astype(np.float32), taxel=np.ones(n, bool), thermal=np.zeros(n, bool),
        triangle=np.zeros(n, np.int64), outlines=np.zeros((0, 3, 2), np.float32),
        neighbours=np.stack([i, j], -1).astype(np.int64),
    )
    for arr in (layout.positions, layout.taxel, layout.thermal, layout.triangle, layout.outlines, layout.neighbours):
        arr.setflags(write=False)
    _ARRAY_LAYOUTS[part] = layout
    return layout


def is_registered(part: str) -> bool:
    """True for a non-iCub array registered with ``register_layout``."""
    return part in _ARRAY_LAYOUTS


def part_size(part) -> int | None:
    """Values per frame of an iCub part or a registered array; None for an unknown name."""
    if part in SKIN_PART_SIZES:
        return SKIN_PART_SIZES[part]
    registered = _ARRAY_LAYOUTS.get(part)
    return None if registered is None else registered.size


def taxel_layout(part: str) -> TaxelLayout:
    """The layout of ``part``: an iCub part (cached; the arrays are read-only) or a registered array."""
    registered = _ARRAY_LAYOUTS.get(part)
    return registered if registered is not None else _icub_layout(part)


@lru_cache(maxsize=None)
def _icub_layout(part: str) -> TaxelLayout:
    kind = _part_kind(part)
    n = SKIN_PART_SIZES[part]
    positions = np.zeros((n, 2))
    taxel = np.zeros(n, bool)
    thermal = np.zeros(n, bool)
    outlines = np.zeros((0, 3, 2))
    if kind in _TRIANGLE_PARTS:
        slots, columns = _TRIANGLE_PARTS[kind]
        centres, rot, outlines = _tile_triangles(slots, columns)
        local = np.einsum("tij,vj->tvi", rot, TRIANGLE_TAXEL_OFFSETS) + centres[:, None, :]
        idx = (np.asarray(slots)[:, None] * TRIANGLE_SIZE + np.arange(TRIANGLE_SIZE)).ravel()
        positions[idx] = local.reshape(-1, 2)
        taxel[idx] = True
        for off in THERMAL_PAD_OFFSETS:
            pads = np.asarray(slots) * TRIANGLE_SIZE + off
            taxel[pads] = False
            thermal[pads] = True
    else:  # hand: 5 fingertips of 12 taxels above a 48-value palm
        tip = np.arange(60)
        finger, k = tip // 12, tip % 12
        ang = 2 * np.pi * k / 12
        positions[tip] = np.stack([finger * 18.0 + 4 * np.cos(ang), 60 + 6 * np.sin(ang)], -1)
        taxel[tip] = True
        palm = np.arange(96, 144)
        j = palm - 96
        positions[palm] = np.stack([(j % 8) * 9.0, (j // 8) * 9.0], -1)
        taxel[palm] = True
        pads = 96 + np.asarray(_PALM_THERMAL_LOCAL)
        taxel[pads] = False
        thermal[pads] = True
    if part.startswith("right_"):
        positions[:, 0] *= -1
        outlines = outlines.copy()
        outlines[..., 0] *= -1
    ids = np.flatnonzero(taxel)
    d = np.linalg.norm(positions[ids, None, :] - positions[None, ids, :], axis=-1)
    i, j = np.nonzero(np.triu(d < NEIGHBOUR_DISTANCE, k=1))
    layout = TaxelLayout(
        part=part,
        positions=positions.astype(np.float32),
        taxel=taxel,
        thermal=thermal,
        triangle=np.arange(n) // TRIANGLE_SIZE,
        outlines=outlines.astype(np.float32),
        neighbours=np.stack([ids[i], ids[j]], -1).astype(np.int64),
    )
    for arr in (layout.positions, layout.taxel, layout.thermal, layout.triangle, layout.outlines, layout.neighbours):
        arr.setflags(write=False)
    return layout
