"""2-D taxel layouts of the iCub skin parts, for drawing and for contact area.

Each part's port is a run of 12-value triangle slots (docs/icub.md 1.2). A present triangle has 10
pressure taxels and 2 thermal pads (offsets 6 and 10); an absent slot broadcasts zeros. Taxel
positions inside a triangle are the ``Triangle_10pad.h`` offsets scaled by 1/40 (docs/icub.md 1.6),
so one layout unit is one skinGui unit, about 1 mm on the robot (triangle side 27.5 units).

The real skinGui files place each triangle by hand; those files are not shipped here, so present
triangles are tiled in rows of alternating up/down triangles (documented approximation, same
taxel pitch and neighbour structure as the robot).

Any other tactile array is a *registered* layout (``register_layout``: its taxel positions, every
value a pressure taxel). A recording keeps its arrays' layouts (``skin_info``, in session.json
and the MCAP), and every reader registers them again (``register_skin_info``) before using the
frames, so a session of a 16 x 16 grid replays, trains and draws as that grid anywhere. Which slots are present follows the V2 counts of
docs/icub.md: upper arm 40 of 64 slots, forearm 24 of 32, torso 44 of 64; the hand has 5 fingertips
(indices 0-59) and the palm (96-143, thermal pads at palm-local 11, 23, 35, 43).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from .constants import SKIN_PART_SIZES, THERMAL_PAD_OFFSETS, TRIANGLE_SIZE
from .errors import BadInputError, ConfigError
from .jsonfile import check_file_header, read_json_file

#: Taxel offsets inside a triangle_10pad, skinGui units x40 (Triangle_10pad.h, docs/icub.md 1.6).
TRIANGLE_TAXEL_OFFSETS = (
    np.array(
        [
            [257.2, 0.0],
            [385.83, -222.83],
            [128.62, -222.83],
            [0.0, 0.0],
            [-128.62, -222.83],
            [-385.83, -222.83],
            [-256.3, -147.64],
            [-257.2, 0.0],
            [-128.62, 222.83],
            [0.0, 445.54],
            [0.0, 296.55],
            [128.62, 222.83],
        ],
        dtype=np.float64,
    )
    / 40.0
)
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
        neighbour_distance: two pressure taxels closer than this (layout units) are neighbours.
    """

    part: str
    positions: np.ndarray
    taxel: np.ndarray
    thermal: np.ndarray
    triangle: np.ndarray
    outlines: np.ndarray
    neighbours: np.ndarray
    neighbour_distance: float = NEIGHBOUR_DISTANCE

    @property
    def size(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_taxels(self) -> int:
        return int(self.taxel.sum())

    @cached_property
    def pitch(self) -> float:
        """Taxel pitch, layout units (mm): the median distance from a pressure taxel to its nearest
        other one (about 4.6 on the iCub triangles; a registered grid's spacing); ``neighbour_distance``
        for an array of a single taxel. ``Contact.area_mm2`` is active taxels x pitch^2."""
        pos = np.asarray(self.positions, dtype=np.float64)[self.taxel]
        if len(pos) < 2:
            return float(self.neighbour_distance)
        dist = _nearest_distances(pos, min(len(pos), 8))
        nearest = [row[row > 0][0] for row in dist if np.any(row > 0)]  # the first other position
        return float(np.median(nearest)) if nearest else float(self.neighbour_distance)


#: Rows of the distance matrix computed at once by the neighbour searches below (a 3,456-taxel
#: array: 512 x 3,456 float64 is 14 MB, never the whole (n, n) matrix of 95 MB).
_DISTANCE_ROWS = 512


def _squared_distances(pos: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Squared distances from positions ``start:stop`` to all of ``pos`` (shape ``(stop - start, n)``),
    each ``dx * dx + dy * dy`` as a k-d tree computes it (so comparisons and square roots agree
    with scipy's ``cKDTree`` to the bit; tests/test_layout.py checks that)."""
    dx = pos[start:stop, None, 0] - pos[None, :, 0]
    dy = pos[start:stop, None, 1] - pos[None, :, 1]
    return dx * dx + dy * dy


def _nearest_distances(pos: np.ndarray, k: int) -> np.ndarray:
    """Shape ``(n, k)``: the ``k`` smallest distances from each position to all of them (itself
    included, at 0), ascending; what ``cKDTree(pos).query(pos, k)[0]`` gives, without importing
    scipy.spatial (~0.5 s of CPU in every process that builds a segmenter)."""
    n = len(pos)
    out = np.empty((n, k))
    for start in range(0, n, _DISTANCE_ROWS):
        d2 = _squared_distances(pos, start, min(n, start + _DISTANCE_ROWS))
        smallest = np.partition(d2, k - 1, axis=1)[:, :k] if k < n else d2
        out[start : start + len(d2)] = np.sqrt(np.sort(smallest, axis=1))
    return out


def _pairs_closer_than(pos: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)``, ``i < j``, of positions closer than ``distance`` (strictly), sorted by
    ``i`` then ``j``: what ``cKDTree(pos).query_pairs(np.nextafter(distance, 0.0))`` finds (squared
    distance at most that bound squared), without the (n, n) matrix at once."""
    bound = np.nextafter(distance, 0.0)
    bound2 = bound * bound
    n = len(pos)
    rows, cols = [], []
    for start in range(0, n, _DISTANCE_ROWS):
        d2 = _squared_distances(pos, start, min(n, start + _DISTANCE_ROWS))
        close = d2 <= bound2
        close &= np.arange(n)[None, :] > np.arange(start, start + len(d2))[:, None]
        i, j = np.nonzero(close)
        rows.append(i + start)
        cols.append(j)
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)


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


#: What an array's name may be (it becomes the Rerun entity /skin/<name> and MCAP topic /skin/<name>/raw).
ARRAY_NAME = re.compile(r"[A-Za-z0-9_\-]{1,64}")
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
    if not isinstance(part, str) or not ARRAY_NAME.fullmatch(part):
        # the name becomes an entity path and an MCAP topic (/skin/<name>/...)
        raise ConfigError(f"array name {part!r} must be letters, digits, '_' or '-' (at most 64)")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) < 1 or not np.all(np.isfinite(pos)):
        raise ConfigError(f"layout positions for {part!r} must be a finite (n, 2) array, got shape {pos.shape}")
    n = len(pos)
    i, j = _pairs_closer_than(pos, float(neighbour_distance))
    layout = TaxelLayout(
        part=part,
        positions=pos.astype(np.float32),
        taxel=np.ones(n, bool),
        thermal=np.zeros(n, bool),
        triangle=np.zeros(n, np.int64),
        outlines=np.zeros((0, 3, 2), np.float32),
        neighbours=np.stack([i, j], -1).astype(np.int64),
        neighbour_distance=float(neighbour_distance),
    )
    for arr in (layout.positions, layout.taxel, layout.thermal, layout.triangle, layout.outlines, layout.neighbours):
        arr.setflags(write=False)
    _ARRAY_LAYOUTS[part] = layout
    return layout


def grid_positions(rows: int, cols: int, pitch: float = 5.0) -> np.ndarray:
    """Taxel positions of a ``rows`` x ``cols`` grid at ``pitch`` layout units, row by row from the
    bottom left: shape ``(rows * cols, 2)`` float64 (value ``r * cols + c`` at ``(c, r) * pitch``)."""
    if rows < 1 or cols < 1 or not pitch > 0:
        raise ConfigError(f"a grid needs rows, cols >= 1 and pitch > 0, got {rows} x {cols} at {pitch}")
    return np.stack(np.meshgrid(np.arange(cols) * float(pitch), np.arange(rows) * float(pitch)), -1).reshape(-1, 2)


def taxel_pitch(positions) -> float:
    """Median distance from a taxel to its nearest neighbour, layout units (1.0 for one taxel)."""
    pos = np.asarray(positions, dtype=np.float64)
    if len(pos) < 2:
        return 1.0
    d = _nearest_distances(pos, 2)
    spacing = float(np.median(d[:, 1]))
    return spacing if spacing > 0 else 1.0


# --- a layout as data: what a session records so any reader can use the array again -----------
#: Format name and version of a recorded skin description (``skin_info``).
SKIN_INFO_FORMAT = "touch-emotion/skin-layout"
SKIN_INFO_VERSION = 1


def layout_to_dict(part: str) -> dict:
    """The JSON description of one part: ``{"name", "kind": "icub", "size"}`` for an iCub part
    (its layout is fixed), or for a registered array also its ``positions`` (n x [x, y], layout
    units, about mm) and ``neighbour_distance``, enough for ``layout_from_dict`` to register it again."""
    if part in SKIN_PART_SIZES:
        return {"name": part, "kind": "icub", "size": SKIN_PART_SIZES[part]}
    lay = _ARRAY_LAYOUTS.get(part)
    if lay is None:
        raise ConfigError(
            f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)} "
            "(or an array registered with perception.layout.register_layout)"
        )
    # shortest decimal that reads back as the same float32 (5.0, not 5.000000000000001)
    pos = [[float(str(x)), float(str(y))] for x, y in lay.positions]
    return {
        "name": part,
        "kind": "array",
        "size": lay.size,
        "units": "layout units (about mm), x right, y up",
        "neighbour_distance": float(lay.neighbour_distance),
        "positions": pos,
    }


def layout_from_dict(d, source: str = "layout") -> str:
    """Register the part ``d`` (``layout_to_dict`` output) describes, if it is an array, and return
    its name. Raises ``BadInputError`` (one line) for a description that does not hold together."""
    if not isinstance(d, dict) or not isinstance(d.get("name"), str) or not d["name"]:
        raise BadInputError(f"{source}: a skin part description needs a 'name'")
    name, kind = d["name"], d.get("kind", "icub" if d.get("name") in SKIN_PART_SIZES else "array")
    if kind == "icub":
        if name not in SKIN_PART_SIZES:
            raise BadInputError(f"{source}: {name!r} is not an iCub skin part")
        if d.get("size") not in (None, SKIN_PART_SIZES[name]):
            raise BadInputError(f"{source}: iCub part {name!r} has {SKIN_PART_SIZES[name]} values, not {d.get('size')}")
        return name
    if kind != "array":
        raise BadInputError(f"{source}: part {name!r} is of unknown kind {kind!r} (icub or array)")
    if name in SKIN_PART_SIZES:
        raise BadInputError(f"{source}: an array cannot be named like the iCub part {name!r}")
    if not ARRAY_NAME.fullmatch(name):
        raise BadInputError(f"{source}: array name {name!r} must be letters, digits, '_' or '-' (at most 64)")
    try:
        pos = np.asarray(d.get("positions"), dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(f"{source}: array {name!r} positions are not numbers") from None
    if pos.ndim != 2 or pos.shape[1:] != (2,) or not len(pos) or not np.all(np.isfinite(pos)):
        raise BadInputError(f"{source}: array {name!r} needs finite positions (n, 2), got shape {pos.shape}")
    if d.get("size") is not None and d.get("size") != len(pos):
        raise BadInputError(f"{source}: array {name!r} says size {d.get('size')} but has {len(pos)} positions")
    nd = d.get("neighbour_distance")
    try:
        nd = float(nd) if nd is not None else 1.2 * taxel_pitch(pos)
    except (TypeError, ValueError):
        raise BadInputError(f"{source}: array {name!r} neighbour_distance is not a number") from None
    registered = _ARRAY_LAYOUTS.get(name)
    if (
        registered is None
        or registered.size != len(pos)
        or registered.neighbour_distance != nd
        or not np.array_equal(registered.positions, pos.astype(np.float32))
    ):
        register_layout(name, pos, neighbour_distance=nd)
    return name


def skin_info(parts, rate_hz: float | None) -> dict:
    """What a recording says about its skin (MNE-style ``info``): the frame rate and each part's
    description (``layout_to_dict``), in the order the parts stream."""
    return {
        "format": SKIN_INFO_FORMAT,
        "version": SKIN_INFO_VERSION,
        "rate_hz": None if rate_hz is None else float(rate_hz),
        "parts": [layout_to_dict(p) for p in parts],
    }


def register_skin_info(info, source: str = "skin info") -> tuple[str, ...]:
    """Register every array a ``skin_info`` describes; returns the part names in order.
    Raises ``BadInputError`` (one line) for a description this software cannot read."""
    check_file_header(
        info, SKIN_INFO_FORMAT, SKIN_INFO_VERSION, "skin description", lambda msg: BadInputError(f"{source}: {msg}")
    )
    parts = info.get("parts")
    if not isinstance(parts, list) or not parts:
        raise BadInputError(f"{source}: the skin description lists no parts")
    return tuple(layout_from_dict(d, source) for d in parts)


def load_layout(path, name: str | None = None) -> str:
    """Register the array a layout file describes and return its name (``--layout FILE``).

    The file is either JSON (a ``layout_to_dict`` description with its name, or a recording's
    ``skin_info`` of one array) or a taxel table: CSV with an ``x,y`` header and n rows (the import
    format's ``<stem>.positions.csv`` sidecar), or ``.npy`` of shape ``(n, 2)``; a table's array is
    named ``name`` or after the file (``grid16.positions.csv`` -> ``grid16``; other characters than
    letters, digits, '_' and '-' as '_'). Raises ``BadInputError`` (one line, naming the file).
    """
    p = Path(path)
    if not p.is_file():
        raise BadInputError(f"layout file not found: {p}")
    if p.suffix.lower() == ".json":
        data = read_json_file(p, "layout file", BadInputError)
        if isinstance(data, dict) and data.get("format") == SKIN_INFO_FORMAT:
            parts = register_skin_info(data, p.name)
            arrays = [q for q in parts if q not in SKIN_PART_SIZES]
            if len(arrays) != 1:
                raise BadInputError(f"{p.name}: a layout file describes one array, this one {len(arrays)}")
            return arrays[0]
        if isinstance(data, dict) and name and "name" not in data:
            data = {**data, "name": name}
        return layout_from_dict(data, p.name)
    try:
        if p.suffix.lower() == ".npy":
            pos = np.load(p, allow_pickle=False)
        else:
            pos = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise BadInputError(
            f"{p.name}: not a taxel table (x,y header and one row per taxel, or (n, 2) .npy): "
            f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
        ) from None
    stem = p.name.split(".")[0]
    array = name or (re.sub(r"[^A-Za-z0-9_\-]", "_", stem)[:64] or "array")
    return layout_from_dict({"name": array, "kind": "array", "positions": pos}, p.name)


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
        neighbour_distance=NEIGHBOUR_DISTANCE,
    )
    for arr in (layout.positions, layout.taxel, layout.thermal, layout.triangle, layout.outlines, layout.neighbours):
        arr.setflags(write=False)
    return layout
