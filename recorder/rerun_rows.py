"""One-row component batches for the recorder's low-rate events, built directly as Arrow arrays.

The SDK's archetype constructors convert and check every value in Python: measured here 0.2-0.8 ms
each for ``AnyValues`` (9 values), ``LineStrips2D`` and ``Points2D``, and an event logs several of them,
all on the path from the frame that ends a contact to the face being recorded. The recorder's
events have a fixed layout, so these builders make the same arrays straight from the values, with
the descriptors and Arrow types the SDK itself produces. Each builder is checked against the SDK on
its first call (same descriptors, equal arrays; that call returns the SDK's rows) and falls back to
the SDK for good if they differ, so the recorded data is the SDK's by construction.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable

import numpy as np
import pyarrow as pa
import rerun as rr


class Row:
    """A described component batch (what ``RecordingStream.log`` takes) around a prebuilt Arrow array."""

    __slots__ = ("descriptor", "array")

    def __init__(self, descriptor: Any, array: pa.Array):
        self.descriptor = descriptor
        self.array = array

    def component_descriptor(self) -> Any:
        return self.descriptor

    def as_arrow_array(self) -> pa.Array:
        return self.array


def sdk_rows(*archetypes: Any) -> list[Row]:
    """The SDK's own component batches of ``archetypes``."""
    return [Row(b.component_descriptor(), b.as_arrow_array()) for a in archetypes for b in a.as_component_batches()]


def _key(d: Any) -> tuple:
    return (d.archetype, d.component, d.component_type)


def same_rows(a: list[Row], b: list[Row]) -> bool:
    """Same components (in any order) with equal arrays of the same type."""
    if len(a) != len(b):
        return False
    ref = {_key(r.descriptor): r.array for r in b}
    for r in a:
        other = ref.get(_key(r.descriptor))
        if other is None or r.array.type != other.type or not (r.array.equals(other) or _same_values(r.array, other)):
            return False
    return True


def _same_values(a: pa.Array, b: pa.Array) -> bool:
    """Equal values, NaN included (``equals`` says NaN != NaN); ``repr`` of a float round-trips,
    so equal texts mean equal numbers, the sign of zero too."""
    return repr(a.to_pylist()) == repr(b.to_pylist())


class Checked:
    """``fast(*args)``, verified against ``sdk(*args)`` (an archetype) on the first call."""

    def __init__(self, fast: Callable[..., list[Row]], sdk: Callable[..., Any]):
        self.fast, self.sdk = fast, sdk
        self.ok: bool | None = None

    def __call__(self, *args: Any) -> list[Row]:
        if self.ok:
            return self.fast(*args)
        ref = sdk_rows(self.sdk(*args))
        if self.ok is None:
            try:
                self.ok = same_rows(self.fast(*args), ref)
            except Exception:  # a builder that cannot make these values: the SDK it is
                self.ok = False
        return ref


# --- templates: descriptors and types as the SDK makes them ------------------------------------
@lru_cache(maxsize=None)
def _template(kind: str) -> dict[str, tuple[Any, pa.DataType]]:
    arch = {
        "scalars": lambda: rr.Scalars(0.5),
        "text": lambda: rr.TextLog("x", level=rr.TextLogLevel.INFO),
        "points": lambda: rr.Points2D([[0.0, 0.0]], colors=(1, 2, 3), radii=1.0, labels=["x"], show_labels=False),
        "image": lambda: rr.EncodedImage(contents=b"x", media_type="image/png"),
        "strips": lambda: rr.LineStrips2D(
            [[[0.0, 0.0], [1.0, 1.0]]], colors=[(1, 2, 3)], radii=[1.0], labels=["x"], show_labels=True
        ),
    }[kind]()
    return {r.descriptor.component.split(":", 1)[1]: (r.descriptor, r.array.type) for r in sdk_rows(arch)}


@lru_cache(maxsize=256)
def color_u32(color: tuple[int, ...]) -> int:
    """An RGB(A) colour as the SDK packs it (0xRRGGBBAA)."""
    return int(rr.components.ColorBatch([color]).as_arrow_array()[0].as_py())


def _one(kind: str, field: str, value: Any) -> Row:
    d, t = _template(kind)[field]
    return Row(d, pa.array([value], t))


@lru_cache(maxsize=512)
def _const(kind: str, field: str, value: Any) -> Row:
    """``_one`` for a value that recurs (radii, colours, flags, levels): built once (Arrow arrays
    are immutable, so one row can be logged any number of times)."""
    return _one(kind, field, value)


# --- fast builders ------------------------------------------------------------------------------
def _scalars(x: float) -> list[Row]:
    return [_one("scalars", "scalars", float(x))]


def _text(text: str, level: Any) -> list[Row]:
    return [_one("text", "text", text), _const("text", "level", str(getattr(level, "value", level)))]


def _points(x: float, y: float, color: tuple[int, ...], radius: float, label: str, show: bool) -> list[Row]:
    tpl = _template("points")
    d, t = tpl["positions"]
    pos = pa.FixedSizeListArray.from_arrays(pa.array(np.array([x, y], np.float32)), type=t)
    return [
        Row(d, pos),
        _const("points", "radii", float(radius)),
        _const("points", "colors", color_u32(tuple(color))),
        _one("points", "labels", label),
        _const("points", "show_labels", bool(show)),
    ]


def _image(png: bytes, media_type: str) -> list[Row]:
    d, t = _template("image")["blob"]
    data = np.frombuffer(png, np.uint8)
    blob = pa.ListArray.from_arrays(pa.array([0, data.size], pa.int32()), pa.array(data), type=t)
    return [Row(d, blob), _const("image", "media_type", media_type)]


@lru_cache(maxsize=64)
def _strip_styles(colors: tuple, radii: tuple, show: bool) -> list[Row]:
    tpl = _template("strips")
    (dc, tc), (dr, tr), (ds, ts) = tpl["colors"], tpl["radii"], tpl["show_labels"]
    return [
        Row(dc, pa.array([color_u32(tuple(c)) for c in colors], tc)),
        Row(dr, pa.array(radii, tr)),
        Row(ds, pa.array([show], ts)),
    ]


def _strips(points: np.ndarray, colors: tuple, radii: tuple, labels: tuple, show: bool) -> list[Row]:
    """``points`` (n, 2, 2): n two-point strips."""
    tpl = _template("strips")
    d, t = tpl["strips"]
    n = points.shape[0]
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
    inner = pa.FixedSizeListArray.from_arrays(flat, type=t.value_type)
    middle = pa.ListArray.from_arrays(pa.array(np.arange(0, 2 * n + 1, 2, dtype=np.int32)), inner, type=t)
    dl, tl = tpl["labels"]
    return [Row(d, middle), Row(dl, pa.array(list(labels), tl))] + _strip_styles(colors, radii, show)


scalars = Checked(_scalars, lambda x: rr.Scalars(float(x)))
text_log = Checked(_text, lambda text, level: rr.TextLog(text, level=level))
point2d = Checked(
    _points,
    lambda x, y, color, radius, label, show: rr.Points2D(
        [[x, y]], colors=color, radii=radius, labels=[label], show_labels=show
    ),
)
#: ``line_strips(points (n, 2, 2), colors, radii, labels, show)``: colours, radii and labels as tuples.
line_strips = Checked(
    _strips,
    lambda points, colors, radii, labels, show: rr.LineStrips2D(
        list(points), colors=list(colors), radii=list(radii), labels=list(labels), show_labels=show
    ),
)
encoded_image = Checked(_image, lambda png, media_type: rr.EncodedImage(contents=png, media_type=media_type))

# --- AnyValues ------------------------------------------------------------------------------------
#: (name, Python type) -> (descriptor, Arrow type) for values the fast path makes exactly as the SDK
#: does; None: always through the SDK (its type registry fixes each name's type process-wide at
#: first use, so a value of another Python type, a None or a list goes through it as before).
_ANY: dict[tuple[str, type], tuple[Any, pa.DataType] | None] = {}
_NATURAL = {str: pa.string(), bool: pa.bool_(), int: pa.int64(), float: pa.float64(), list: pa.string()}


def _natural_array(v: Any, t: pa.DataType) -> pa.Array | None:
    """``v`` as the SDK converts it for a name of type ``t`` (None: not a value the fast path takes)."""
    if isinstance(v, list):  # a list is a batch of instances (only text lists here)
        return pa.array(v, t) if v and all(type(x) is str for x in v) else None
    if type(v) in (bool, str):
        return _recurring(v, t)
    return pa.array([v], t)


@lru_cache(maxsize=1024)
def _recurring(v: Any, t: pa.DataType) -> pa.Array:
    return pa.array([v], t)


def any_values(**values: Any) -> list[Row]:
    """The rows of ``rr.AnyValues(**values)``."""
    rows: list[Row] = []
    slow: dict[str, Any] = {}
    for name, v in values.items():
        key = (name, type(v))
        if key not in _ANY:  # first of its kind: the SDK converts it (and registers its type)
            ref = sdk_rows(rr.AnyValues(**{name: v}))
            natural = _NATURAL.get(type(v))
            mine = _natural_array(v, natural) if natural is not None else None
            _ANY[key] = (
                (ref[0].descriptor, natural)
                if (len(ref) == 1 and mine is not None and ref[0].array.type == natural and ref[0].array.equals(mine))
                else None
            )
            rows += ref
        elif (spec := _ANY[key]) is None:
            slow[name] = v
        else:
            arr = _natural_array(v, spec[1])
            if arr is None:
                slow[name] = v
            else:
                rows.append(Row(spec[0], arr))
    if slow:
        rows += sdk_rows(rr.AnyValues(**slow))
    return rows
