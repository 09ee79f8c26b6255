"""A block of one part's frames to the .rrd as columns (``send_columns``: one chunk per block and
entity): the heat map (``/skin/<part>/taxels`` colours and radii), the raw port vector as a tensor
(``/skin/<part>/raw``) and the activation (``/skin/<part>/activation``). ``block_sends`` returns the
three sends as separate calls, so the recorder can spread a block's sends over the following
frames (``frame_writer``); the rows are copied, so the block can be reused at once.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import pyarrow as pa
import rerun as rr

from perception.constants import SKIN_PART_SIZES, TRIANGLE_SIZE
from perception.layout import taxel_layout

from . import style
from .blocks import FrameBlock
from .rerun_stream import ArrowBatch, tensor_column

#: ``columns(entity path, indexes, columns)``: how a send reaches the recording (``RerunSink._columns``).
Columns = Callable[[str, list[Any], Any], None]


def block_sends(block: FrameBlock, columns: Columns) -> list[Callable[[], None]]:
    """The sends of one block of ``block.part``'s good frames (heat map, raw tensor, activation),
    on a copy of its first ``block.count`` rows, through ``columns``."""
    k = block.count
    part = block.part
    layout = taxel_layout(part)
    vals = block.values[:k].copy()
    idx = [
        rr.TimeColumn("frame", sequence=block.seq[:k].copy()),
        rr.TimeColumn("session_time", duration=block.session_time[:k].copy()),
        rr.TimeColumn("wall_time", timestamp=block.t_receive[:k].copy()),
        rr.TimeColumn("trial", sequence=block.trial[:k].copy()),
    ]
    base = f"/skin/{part}"
    taxel_idx = np.flatnonzero(layout.taxel)

    def taxels() -> None:
        tax = vals.take(taxel_idx, axis=1)
        level = np.clip(np.rint(tax), 0, 255).astype(np.uint8)
        lengths = np.full(k, tax.shape[1], np.int32)
        # prebuilt Arrow columns: Points2D.columns(colors=..., radii=...) is ~100x slower on 20k points
        colors = rr.ComponentColumn(
            rr.Points2D.descriptor_colors(), ArrowBatch(pa.array(style.VALUE_RGBA[level].reshape(-1), pa.uint32()))
        )
        radii = rr.ComponentColumn(
            rr.Points2D.descriptor_radii(),
            ArrowBatch(pa.array(style.VALUE_RADIUS[level].reshape(-1), pa.float32())),
        )
        columns(f"{base}/taxels", idx, [colors.partition(lengths), radii.partition(lengths)])

    # the iCub port as triangle slot x offset; another array as its values in order
    icub = part in SKIN_PART_SIZES

    def raw() -> None:
        with np.errstate(invalid="ignore"):
            u8 = vals.astype(np.uint8)
        data = u8 if np.equal(u8, vals).all() else vals
        tensor = (
            tensor_column(data.reshape(k, -1, TRIANGLE_SIZE), ("triangle", "offset"))
            if icub
            else tensor_column(data.reshape(k, -1), ("taxel",))
        )
        columns(f"{base}/raw", idx, [tensor])

    def activation() -> None:
        peak = vals.take(taxel_idx, axis=1).max(axis=1)
        col = rr.ComponentColumn(
            rr.Scalars.descriptor_scalars(), ArrowBatch(pa.array(peak.astype(np.float64) / style.FULL_SCALE))
        )
        columns(f"{base}/activation", idx, [col])

    return [taxels, raw, activation]
