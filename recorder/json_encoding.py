"""Event values as JSON on MCAP, in the journal and in session.json: ``jsonable`` maps any value to
plain JSON types (non-finite floats as the strings "NaN", "Infinity", "-Infinity", so a record keeps
them), ``dumps`` writes compact JSON text the way ``jsonable`` maps it."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON types; non-finite floats become the strings "NaN", "Infinity", "-Infinity"."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if math.isfinite(f):
            return f
        return "NaN" if math.isnan(f) else ("Infinity" if f > 0 else "-Infinity")
    if x is None or isinstance(x, str):
        return x
    return str(x)


def _json_default(x: Any) -> Any:
    """What ``jsonable`` makes of a value the json module cannot encode itself (numpy types, others)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return str(x)


def dumps(obj: dict[str, Any]) -> bytes:
    """``obj`` as compact JSON text, as ``jsonable`` maps it (non-finite numbers as strings)."""
    if _flat(obj):
        try:  # one pass in the C encoder (the per-event path); the mapping below for a non-finite number
            return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=_json_default).encode()
        except (ValueError, TypeError):
            pass
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


def _flat(obj: Any) -> bool:
    """A dict with text keys and no dict inside (where the json module's key handling and
    ``jsonable``'s could differ)."""
    if not isinstance(obj, dict):
        return False
    for k, v in obj.items():
        if (
            not isinstance(k, str)
            or isinstance(v, dict)
            or (isinstance(v, (list, tuple)) and any(isinstance(x, (dict, list, tuple)) for x in v))
        ):
            return False
    return True
