"""The one value check of skin data, shared by sensation and the recorder."""

from __future__ import annotations

import numpy as np

from .constants import COMP_FULL_SCALE
from .errors import BadInputError


def skin_value_problem(values: np.ndarray, full_scale: float = COMP_FULL_SCALE) -> str:
    """The one value check of skin data (a frame or a block of frames), shared by sensation and the
    recorder: "" when every value is finite and within ``0..full_scale``, else why not
    (e.g. ``"2 NaN/inf value(s), 1 value(s) outside 0..255 (min -3, max 300)"``)."""
    if values.size == 0:
        return ""
    lo, hi = values.min(), values.max()
    if lo >= 0.0 and hi <= full_scale:  # also False for NaN
        return ""
    finite = np.isfinite(values)
    problems = []
    nonfinite = int(values.size - np.count_nonzero(finite))
    if nonfinite:
        problems.append(f"{nonfinite} NaN/inf value(s)")
    ok = values[finite]
    out = int(np.count_nonzero((ok < 0) | (ok > full_scale)))
    if out:
        problems.append(f"{out} value(s) outside 0..{full_scale:g} (min {ok.min():g}, max {ok.max():g})")
    return ", ".join(problems)


def check_values(values: np.ndarray, what: str, full_scale: float) -> None:
    """Raise ``BadInputError`` naming ``what`` when ``values`` fail ``skin_value_problem``."""
    problem = skin_value_problem(values, full_scale)
    if problem:
        raise BadInputError(f"{what} has {problem}")
