"""The recorder's check of a received skin frame: what is wrong with it, if anything.

A bad frame is flagged and recorded as received, never dropped (see ``frame_writer``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from perception.events import SkinFrame
from perception.layout import part_size
from perception.skin_values import skin_value_problem


def float_or_nan(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def check_frame(f: SkinFrame) -> tuple[np.ndarray, str]:
    """The frame's values as float32 (as received) and why it is bad ("" when good)."""
    try:
        values = np.asarray(f.values, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError):
        return np.zeros(0, np.float32), "values are not numeric"
    n = part_size(f.part) if isinstance(f.part, str) else None
    if n is None:
        return values, f"unknown skin part {f.part!r}"
    if values.size != n:
        return values, f"wrong length {values.size} (expected {n} for {f.part})"
    problem = skin_value_problem(values)  # the sensation's own check of the values
    if problem:
        return values, problem
    if not finite(f.t):
        return values, "non-finite time"
    return values, ""
