"""Draw the iCub's classic LED face from its hardware codes (OpenCV, anti-aliased, deterministic).

Each bit of the eyebrow and mouth masks lights one LED segment drawn where that LED sits in the
iCub_SIM face texture (``Mask.ppm``, 512 x 512, y down; docs/icub.md 4.5). The robot's left
eyebrow (L) is on the right of the image, as a viewer facing the robot sees it. Unlit LEDs stay
faintly visible behind the face cover. The eyes are the robot's dark eyeballs under eyelids that
open as the ``eli`` value says (percent open, clamped to 0..100).

Geometry is kept in texture units and scaled to the requested size, so any size from 64 px up
gives the same face. Drawing is cheap (a few polylines on a cached background), and finished faces
are cached per (code, size), so logging a face at every decision costs well under a millisecond.
"""

from __future__ import annotations

from collections import OrderedDict
from functools import lru_cache

import cv2
import numpy as np

from perception.errors import ConfigError

from .expressions import EXPRESSIONS, Expression, FaceCode, find_expression, to_code

MIN_SIZE: int = 64
MAX_SIZE: int = 4096
TEXTURE: float = 512.0  # geometry below is in the 512 x 512 texture of docs/icub.md 4.5

# --- LED geometry (texture units) -----------------------------------------------------------------
# Eyebrow bar centre lines, bit 0..3 (docs/icub.md 4.5 table, measured from Mask.ppm).
LEFT_BROW: tuple[tuple[tuple[int, int], ...], ...] = (
    ((308, 178), (342, 170), (377, 162), (411, 154), (446, 154)),
    ((308, 140), (342, 137), (377, 134), (411, 136), (446, 138)),
    ((308, 109), (342, 109), (377, 112), (411, 118), (446, 122)),
    ((308, 88), (342, 84), (377, 82), (411, 87), (446, 92)),
)
RIGHT_BROW: tuple[tuple[tuple[int, int], ...], ...] = (
    ((60, 151), (94, 152), (129, 158), (163, 167), (198, 174)),
    ((60, 136), (94, 134), (129, 130), (163, 134), (198, 137)),
    ((60, 120), (94, 114), (129, 110), (163, 106), (198, 106)),
    ((60, 88), (94, 84), (129, 80), (163, 82), (198, 86)),
)
BROW_THICKNESS: float = 16.0


def _mirror(points):
    return tuple((508 - x, y) for x, y in points)  # the mouth is symmetric about x = 254


# Mouth segments, bit 0..5: each a list of polylines (a dot is a one-point polyline).
# Boxes from docs/icub.md 4.5: centre bar x 189-319 y 376-392; outline x 169-338 y 360-408;
# corner dots at (176,365)/(332,365) and (176,403)/(332,403); diagonals centred at
# (189,375)/(319,375) (upper) and (189,394)/(319,394) (lower), 29 x 17 px.
_UP_DOT = ((176, 366),)
_UP_DIAG = ((180, 370), (189, 376), (198, 381))
_LOW_DIAG = ((180, 400), (189, 394), (198, 387))
_LOW_DOT = ((176, 403),)
_TOP_BAR = ((188, 371), (206, 364), (230, 361), (254, 360), (278, 361), (302, 364), (320, 371))
_BOTTOM_BAR = ((188, 397), (206, 404), (230, 407), (254, 408), (278, 407), (302, 404), (320, 397))
_SIDE_DOT = ((174, 384),)
_CENTRE = ((198, 384), (254, 384), (310, 384))
MOUTH: tuple[tuple[tuple[tuple[int, int], ...], ...], ...] = (
    (_UP_DOT, _mirror(_UP_DOT)),  # 0x01 upper corner dots
    (_UP_DIAG, _mirror(_UP_DIAG)),  # 0x02 upper diagonals
    (_TOP_BAR, _BOTTOM_BAR, _SIDE_DOT, _mirror(_SIDE_DOT)),  # 0x04 open-mouth outline
    (_CENTRE,),  # 0x08 centre bar
    (_LOW_DIAG, _mirror(_LOW_DIAG)),  # 0x10 lower diagonals
    (_LOW_DOT, _mirror(_LOW_DOT)),  # 0x20 lower corner dots
)
MOUTH_THICKNESS: float = 14.0

# Eyeballs between brows and mouth, under each brow's centre.
EYE_CENTRES: tuple[tuple[int, int], tuple[int, int]] = ((129, 252), (377, 252))
EYE_RADIUS: float = 44.0
#: Share of the closing done by the upper lid (the lower lid does the rest).
UPPER_LID_SHARE: float = 0.7

# --- colours (RGB) --------------------------------------------------------------------------------
BACKDROP = (38, 42, 50)
SHELL = (240, 234, 222)  # the white face cover
SHELL_SHADE = (222, 214, 200)
LED_ON = (236, 38, 40)
LED_GLOW = (246, 186, 176)  # halo of a lit LED through the cover
LED_OFF = (231, 222, 210)  # an unlit LED, faintly visible
SOCKET = (70, 70, 76)
EYEBALL = (26, 27, 32)
IRIS = (62, 58, 66)
HIGHLIGHT = (214, 220, 230)
LID = (232, 225, 212)
LID_EDGE = (150, 140, 128)

_SHIFT = 4  # sub-pixel bits for cv2 drawing
_ONE = 1 << _SHIFT


def check_size(size: int) -> int:
    """Validate an output size in pixels (square image)."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ConfigError(f"face size must be an integer number of pixels, got {size!r}")
    if not MIN_SIZE <= int(size) <= MAX_SIZE:
        raise ConfigError(f"face size {size} px is out of range: {MIN_SIZE}..{MAX_SIZE} px")
    return int(size)


def _pts(points, scale: float) -> np.ndarray:
    return np.round(np.asarray(points, dtype=np.float64) * scale * _ONE).astype(np.int32)


def _outline(points, width: float, cap_points: int = 8) -> np.ndarray:
    """Closed outline (texture units) of a polyline stroked ``width`` wide with round caps.

    One filled polygon per LED draws several times faster than OpenCV's thick anti-aliased
    polylines (which draw a cap at every joint). A one-point "polyline" is a dot.
    """
    p = np.asarray(points, dtype=np.float64)
    r = width / 2.0
    if len(p) == 1:
        a = np.linspace(0.0, 2 * np.pi, 2 * cap_points + 2, endpoint=False)
        return p[0] + r * np.stack([np.cos(a), np.sin(a)], axis=1)
    d = np.diff(p, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)  # segment normals
    vn = np.vstack([n[:1], n[:-1] + n[1:], n[-1:]])  # miter direction at each vertex
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    cos = np.concatenate([[1.0], np.sum(vn[1:-1] * n[1:], axis=1), [1.0]])
    off = vn * (r / np.clip(cos, 0.5, 1.0))[:, None]
    arc = np.linspace(0.0, np.pi, cap_points + 2)[1:-1]

    def cap(centre, normal):
        a = np.arctan2(normal[1], normal[0]) - arc
        return centre + r * np.stack([np.cos(a), np.sin(a)], axis=1)

    return np.vstack([p + off, cap(p[-1], n[-1]), (p - off)[::-1], cap(p[0], -n[0])])


def _segments():
    """Every LED segment as (part, bit, polylines, thickness)."""
    for bit in range(4):
        yield "reb", bit, (RIGHT_BROW[bit],), BROW_THICKNESS
        yield "leb", bit, (LEFT_BROW[bit],), BROW_THICKNESS
    for bit, lines in enumerate(MOUTH):
        yield "mou", bit, lines, MOUTH_THICKNESS


#: (part, bit, core outlines, halo outlines) of every LED, in texture units.
_LEDS = tuple(
    (part, bit, tuple(_outline(l, thick) for l in lines), tuple(_outline(l, thick * 1.5) for l in lines))
    for part, bit, lines, thick in _segments()
)


def _slices():
    flat = [q for _p, _b, core, halo in _LEDS for q in core + halo]
    ends = np.cumsum([len(q) for q in flat]).tolist()
    spans = list(zip([0] + ends[:-1], ends))
    out, i = [], 0
    for part, bit, core, halo in _LEDS:
        out.append((part, bit, spans[i : i + len(core)], spans[i + len(core) : i + len(core) + len(halo)]))
        i += len(core) + len(halo)
    return np.concatenate(flat), tuple(out)


#: every LED outline point in one array, and (start, end) rows of each polygon in it
_LED_POINTS, _LED_SLICES = _slices()


@lru_cache(maxsize=8)
def _scaled_leds(size: int):
    # scale every outline in one numpy call, then cut the result back into polygons
    scaled = _pts(_LED_POINTS, size / TEXTURE)
    return tuple(
        (part, bit, [scaled[a:b] for a, b in core], [scaled[a:b] for a, b in halo])
        for part, bit, core, halo in _LED_SLICES
    )


def _fill(img: np.ndarray, polys, colour) -> None:
    for q in polys:
        cv2.fillPoly(img, [q], colour, cv2.LINE_AA, _SHIFT)


@lru_cache(maxsize=4)
def _background(size: int) -> np.ndarray:
    """The face without eyes' lids or lit LEDs: backdrop, shell, eye sockets, unlit LEDs."""
    s = size / TEXTURE
    img = np.empty((size, size, 3), np.uint8)
    cv2.rectangle(img, (0, 0), (size - 1, size - 1), BACKDROP, -1)  # ~20x faster than img[:] = colour
    c = (int(256 * s * _ONE), int(262 * s * _ONE))
    cv2.ellipse(img, c, (int(254 * s * _ONE), int(262 * s * _ONE)), 0, 0, 360, SHELL_SHADE, -1, cv2.LINE_AA, _SHIFT)
    cv2.ellipse(
        img,
        (c[0], c[1] - int(6 * s * _ONE)),
        (int(244 * s * _ONE), int(250 * s * _ONE)),
        0,
        0,
        360,
        SHELL,
        -1,
        cv2.LINE_AA,
        _SHIFT,
    )
    for ex, ey in EYE_CENTRES:
        centre = (int(ex * s * _ONE), int(ey * s * _ONE))
        cv2.circle(img, centre, int((EYE_RADIUS + 7) * s * _ONE), SOCKET, -1, cv2.LINE_AA, _SHIFT)
    for _part, _bit, core, _halo in _scaled_leds(size):
        _fill(img, core, LED_OFF)
    img.setflags(write=False)
    return img


_LID_POINTS = 20
_LID_T = np.linspace(0.0, 1.0, _LID_POINTS)


@lru_cache(maxsize=128)
def _lids(openness: int) -> tuple[np.ndarray, np.ndarray]:
    """Lid polygons and lid-rim bars (texture units) for an eyelid value ``openness`` % open.

    Returns:
        lids: shape ``(n, _LID_POINTS, 2)``, the part of each eye circle a lid covers;
        rims: shape ``(n, 4, 2)``, a thin bar along each lid's edge. n is 0..4 (a lid that is
        fully open is left out).
    """
    closed = 1.0 - openness / 100.0
    rr = EYE_RADIUS + 2.0  # lids cover the eyeball rim too
    edge_w = 3.0
    lids, rims = [], []
    for y_off, upper in (
        (-rr + 2 * rr * closed * UPPER_LID_SHARE, True),
        (rr - 2 * rr * closed * (1 - UPPER_LID_SHARE), False),
    ):
        if abs(y_off) >= rr - edge_w:
            continue
        a0 = np.arcsin(y_off / rr)  # angle (y down) where the lid edge meets the eye circle
        ang = (np.pi - a0) + _LID_T * (np.pi + 2 * a0) if upper else a0 + _LID_T * (np.pi - 2 * a0)
        arc = rr * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        half = rr * np.cos(a0)
        bar = np.array(
            [
                [-half, y_off - edge_w / 2],
                [half, y_off - edge_w / 2],
                [half, y_off + edge_w / 2],
                [-half, y_off + edge_w / 2],
            ]
        )
        for cx, cy in EYE_CENTRES:
            lids.append(arc + (cx, cy))
            rims.append(bar + (cx, cy))
    return np.array(lids).reshape(-1, _LID_POINTS, 2), np.array(rims).reshape(-1, 4, 2)


def _draw_eyes(img: np.ndarray, eli: int, s: float) -> None:
    r = EYE_RADIUS
    for ex, ey in EYE_CENTRES:
        for radius, colour, dx in ((r, EYEBALL, 0), (r * 0.55, IRIS, 0), (7, HIGHLIGHT, -14)):
            cv2.circle(
                img,
                (int((ex + dx) * s * _ONE), int((ey + dx) * s * _ONE)),
                int(radius * s * _ONE),
                colour,
                -1,
                cv2.LINE_AA,
                _SHIFT,
            )
    lids, rims = _lids(min(max(int(eli), 0), 100))
    if len(lids):
        _fill(img, list(_pts(lids, s)), LID)
        _fill(img, list(_pts(rims, s)), LID_EDGE)


def _draw(code: FaceCode, size: int) -> np.ndarray:
    s = size / TEXTURE
    img = _background(size).copy()
    _draw_eyes(img, code.eli, s)
    lit = [(core, halo) for part, bit, core, halo in _scaled_leds(size) if getattr(code, part) >> bit & 1]
    for _core, halo in lit:  # halos first so that no halo covers a neighbour's core
        _fill(img, halo, LED_GLOW)
    for core, _halo in lit:
        _fill(img, core, LED_ON)
    return img


class _ImageCache:
    """Least-recently-used cache of finished faces, bounded by bytes (a 4096 px face is 50 MB)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[tuple[FaceCode, int], np.ndarray] = OrderedDict()
        self._bytes = 0

    def get(self, code: FaceCode, size: int) -> np.ndarray:
        key = (code, size)
        img = self._items.get(key)
        if img is not None:
            self._items.move_to_end(key)
            return img
        img = _draw(code, size)
        img.setflags(write=False)
        if img.nbytes <= self.max_bytes:
            self._items[key] = img
            self._bytes += img.nbytes
            while self._bytes > self.max_bytes:
                self._bytes -= self._items.popitem(last=False)[1].nbytes
        return img

    def cache_clear(self) -> None:
        self._items.clear()
        self._bytes = 0


#: ~160 faces of 256 px; every expression at a few sizes stays cached.
_FACES = _ImageCache(max_bytes=32 * 1024 * 1024)


def _cached(code: FaceCode, size: int) -> np.ndarray:
    return _FACES.get(code, size)


def render_face(face: FaceCode | Expression | str, size: int = 256) -> np.ndarray:
    """Render a face.

    Args:
        face: a ``FaceCode``, an ``Expression``, an expression/emotion name (``"hap"``,
            ``"disgust"``) or a code string (``"leb=04,reb=01,mou=38,eli=38"``).
        size: output width and height, px (64..4096).

    Returns:
        shape ``(size, size, 3)`` uint8 RGB, read-only (it is shared by the cache; copy to edit).
        The same code and size always give identical bytes.
    """
    return _cached(to_code(face), check_size(size))


@lru_cache(maxsize=256)
def _cached_png(code: FaceCode, size: int) -> bytes:
    return encode_png(_cached(code, size))


def render_png(face: FaceCode | Expression | str, size: int = 256) -> bytes:
    """The face of ``render_face`` as PNG bytes (deterministic)."""
    return _cached_png(to_code(face), check_size(size))


# No PNG row filter: the flat-coloured faces compress best without one, and encode ~3x faster.
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 3, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


def clear_caches() -> None:
    """Forget every cached drawing (so that the next render is a true first render)."""
    for cache in (_background, _scaled_leds, _lids, _FACES, _cached_png):
        cache.cache_clear()


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an ``(H, W, 3)`` uint8 RGB image."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR), _PNG_PARAMS)
    if not ok:  # pragma: no cover - OpenCV failing on a valid uint8 image
        raise ConfigError("PNG encoding failed")
    return buf.tobytes()


def contact_sheet(faces=None, size: int = 256, columns: int = 3) -> np.ndarray:
    """A labelled grid of faces.

    Args:
        faces: sequence of anything ``render_face`` takes; default every expression in the table.
        size: size of each face, px.
        columns: faces per row.

    Returns:
        shape ``(H, W, 3)`` uint8 RGB: each face with its name, emotion and code under it.
    """
    faces = list(EXPRESSIONS.values()) if faces is None else list(faces)
    if not faces:
        raise ConfigError("contact sheet needs at least one face")
    size = check_size(size)
    columns = max(1, min(int(columns), len(faces)))
    rows = -(-len(faces) // columns)
    pad = max(4, size // 24)
    label_h = max(28, size // 5)
    tile_w, tile_h = size + 2 * pad, size + label_h + pad
    sheet = np.empty((rows * tile_h + pad, columns * tile_w, 3), np.uint8)
    sheet[:] = (250, 250, 248)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i, face in enumerate(faces):
        code = to_code(face)
        expr = face if isinstance(face, Expression) else find_expression(code)
        r, c = divmod(i, columns)
        x0, y0 = c * tile_w + pad, r * tile_h + pad
        sheet[y0 : y0 + size, x0 : x0 + size] = render_face(code, size)
        if expr is not None:
            title = f"{expr.name}: {expr.emotion}" + ("" if expr.stock else " (custom)")
        else:
            title = "custom code"
        lines = (title, str(code))
        scales = (size / 380.0, size / 520.0)
        y = y0 + size
        for text, fs in zip(lines, scales):
            thick = 2 if text is title and size >= 160 else 1
            (tw, th), base = cv2.getTextSize(text, font, fs, thick)
            y += th + base + pad // 2
            cv2.putText(sheet, text, (x0 + (size - tw) // 2, y), font, fs, (30, 30, 34), thick, cv2.LINE_AA)
    return sheet
