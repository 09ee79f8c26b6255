"""The whole skin as one small heat-map image (the body map of the Rerun view), for MCAP / Foxglove.

The raw frames on ``/skin/<part>/raw`` are compact but opaque to Foxglove and ``rerun mcap
convert``; ``/skin/heatmap`` shows the skin through a well-known schema (``foxglove.RawImage``,
``mono8``) that both display: every taxel of every part drawn as a 2x2-pixel block at its place on
the body map (``style.placements``: the iCub parts at ``style.BODY_MAP_OFFSETS``, any other array
scaled to the iCub taxel pitch beside them). Grey levels, not the viewer's colours: a quarter of the
bytes of rgba8, which the recorder copies, serialises and compresses per image (rgba8 cost ~50 %
more recorder CPU on a touched session). Pixel values: 0 where there is no taxel, ``IDLE_LEVEL``
for an idle taxel (the body shows), up to 255 at full scale, on a square-root scale as in the Rerun
body map (touches are mostly 20..100 of 255); values up to ``style.NOISE_FLOOR`` draw as idle.
Sent at ``HEATMAP_HZ`` of source time while the image changes (a touch), and at ``IDLE_HZ`` while
it stays the same: not every frame, the raw topics keep those.
"""

from __future__ import annotations

import numpy as np

from perception.layout import part_size, taxel_layout

from . import style

#: Heat-map images per second of source time while the skin changes (the raw topics have every frame)...
HEATMAP_HZ = 5.0
#: ... and while it does not (the same image again, so Foxglove's panel never goes stale for long).
IDLE_HZ = 1.0
#: Pixels per layout unit (taxel pitch is ~6.4 units: ~3 px between taxels, a taxel is 2x2 px).
PIXELS_PER_UNIT = 0.5
_BLOCK = 2
ENCODING = "mono8"
IDLE_LEVEL = 48
BACKGROUND = 0


def _grey_lut() -> np.ndarray:
    v = np.arange(256, dtype=float)
    frac = np.where(v <= style.NOISE_FLOOR, 0.0, v / 255.0)
    return np.round(IDLE_LEVEL + (255 - IDLE_LEVEL) * np.sqrt(frac)).astype(np.uint8)


#: Grey level per 8-bit taxel value.
VALUE_GREY = _grey_lut()


class BodyHeatMap:
    """Renders the latest frame of each part into one ``(height, width)`` mono8 image.

    Args:
        parts: the skin parts drawn (their places are fixed, whether or not they stream).
    """

    def __init__(self, parts: tuple[str, ...]):
        parts = tuple(p for p in parts if part_size(p) is not None)
        places = style.placements(parts)
        (x0, x1), (y0, y1) = style.body_map_bounds(parts)
        self.width = int(np.ceil((x1 - x0) * PIXELS_PER_UNIT)) + _BLOCK
        self.height = int(np.ceil((y1 - y0) * PIXELS_PER_UNIT)) + _BLOCK
        self._parts = parts
        self._offsets = np.cumsum([0] + [part_size(p) for p in parts])
        dy, dx = np.meshgrid(np.arange(_BLOCK), np.arange(_BLOCK), indexing="ij")
        gather, pixels = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for k, part in enumerate(parts):
            lay = taxel_layout(part)
            ox, oy = places[part].offset
            pos = style.screen_positions(part, places[part])
            col = np.floor((pos[:, 0] + ox - x0) * PIXELS_PER_UNIT).astype(np.int64)
            row = np.floor((-pos[:, 1] + oy - y0) * PIXELS_PER_UNIT).astype(np.int64)  # y down, as drawn
            rows = np.clip(row[:, None] + dy.reshape(1, -1), 0, self.height - 1)
            cols = np.clip(col[:, None] + dx.reshape(1, -1), 0, self.width - 1)
            gather.append(np.repeat(np.flatnonzero(lay.taxel) + self._offsets[k], _BLOCK * _BLOCK))
            pixels.append((rows * self.width + cols).reshape(-1))
        # one gather of values and one scatter of pixels for the whole body (per render: ~14k pixels)
        self._gather = np.concatenate(gather)
        self._pixels = np.concatenate(pixels)
        self._values = np.zeros(int(self._offsets[-1]), np.float32)
        self._blank = np.full(self.height * self.width, BACKGROUND, np.uint8)
        self._last_level: np.ndarray | None = None
        self._pending: np.ndarray | None = None  # levels computed by changed(), reused by render()

    def changed(self, latest: dict[str, np.ndarray]) -> bool:
        """Whether ``latest`` draws a different image than the last one rendered."""
        self._pending = self._levels(latest)
        return self._last_level is None or not np.array_equal(self._pending, self._last_level)

    def _levels(self, latest: dict[str, np.ndarray]) -> np.ndarray:
        vals = self._values
        for k, part in enumerate(self._parts):
            v = latest.get(part)
            if v is not None:
                vals[self._offsets[k] : self._offsets[k + 1]] = v
        return np.clip(vals[self._gather], 0, 255).astype(np.uint8)  # truncation: as the uint8 port values

    def render(self, latest: dict[str, np.ndarray]) -> np.ndarray:
        """The ``(height, width)`` mono8 image of the latest values per part (parts without a
        frame yet are drawn idle)."""
        level = self._pending if self._pending is not None else self._levels(latest)
        self._pending = None
        self._last_level = level
        img = self._blank.copy()
        img[self._pixels] = VALUE_GREY[level]
        return img.reshape(self.height, self.width)
