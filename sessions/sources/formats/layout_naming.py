"""A recording of an array that is not an iCub part, named: its taxel positions registered as a
layout (``perception.layout``) under the name its metadata gives, so sensation can segment it."""

from __future__ import annotations

import re

import numpy as np

from perception.constants import SKIN_PART_SIZES
from perception.layout import ARRAY_NAME, register_layout, taxel_pitch
from .recording import ImportRecording


def array_layout_name(rec: ImportRecording) -> str:
    """Register a non-iCub recording's taxel positions as a layout (``perception.layout``) and
    return its name: the metadata's ``layout`` (characters other than letters, digits, '_' and '-'
    as '_') when it names no iCub part, else ``array_<n>``
    (neighbours: ``neighbour_distance``)."""
    name = re.sub(r"[^A-Za-z0-9_\-]", "_", str((rec.metadata or {}).get("layout") or ""))[:64]
    if not ARRAY_NAME.fullmatch(name) or name in SKIN_PART_SIZES:
        name = f"array_{rec.n_taxels}"
    pos = np.asarray(rec.taxel_positions, dtype=np.float64)
    register_layout(name, pos, neighbour_distance=neighbour_distance(pos))
    return name


def neighbour_distance(positions) -> float:
    """1.2 x the median nearest-neighbour spacing of a layout: a grid's 4-neighbourhood (diagonals
    are 1.41 x away), whatever its pitch or units."""
    return 1.2 * taxel_pitch(positions)
