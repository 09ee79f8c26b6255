"""Skin frames to both recordings: good frames in blocks per part, bad ones flagged one by one,
and the body heat map; the Rerun sends of a written block deferred to the following frames."""

from __future__ import annotations

import collections
import functools
import math
from typing import Any, Callable

import numpy as np

from perception.constants import SKIN_PART_SIZES
from perception.events import SkinFrame

from . import texts
from .blocks import FrameBlock
from .frame_check import check_frame, finite, float_or_nan
from .heatmap import HEATMAP_HZ, IDLE_HZ, BodyHeatMap
from .mcap_sink import McapSink
from .rerun_sink import RerunSink
from .skin_frames import BLOCK_MAX_SPAN_S
from .session_clock import SessionClock


class FrameWriter:
    """Writes one segment's skin frames to its MCAP and Rerun sinks.

    Args:
        mcap, rerun: the segment's sinks.
        clock: the session's clock (the frames move its latest time, frame and receive time).
        parts: the skin parts laid out (the heat map's).
        frame_batch: frames per part per block (at most ``BLOCK_MAX_SPAN_S`` of source time).

    Attributes: ``frames`` (frames received), ``flagged`` (bad frames flagged).
    """

    def __init__(self, mcap: McapSink, rerun: RerunSink, clock: SessionClock, parts: tuple[str, ...], frame_batch: int):
        self.mcap, self.rerun, self.clock = mcap, rerun, clock
        self.frames = 0
        self.flagged = 0
        self._blocks: dict[str, FrameBlock] = {}
        # sends of written frame blocks still to do, one per frame (see _flush_block)
        self._deferred: collections.deque[Callable[[], Any]] = collections.deque()
        self._block_frames = max(1, int(frame_batch))
        self._heatmap = BodyHeatMap(parts)
        self._latest: dict[str, np.ndarray] = {}  # latest good frame's values per part (heat map)
        self._next_heatmap_t: float | None = None
        self._last_heatmap_t = -math.inf

    def write(self, f: SkinFrame) -> None:
        clock = self.clock
        self.run_deferred()
        values, flag = check_frame(f)
        self.frames += 1
        t = clock.source_time(f.t)
        try:
            seq = int(f.seq)
        except (TypeError, ValueError, OverflowError):
            seq, flag = -1, flag or "sequence number is not an integer"
        if flag:
            # kept as received, in order: the part's pending block goes first, then a one-frame block
            part = str(f.part)
            if part in self._blocks:
                self._flush_block(self._blocks[part])
            self.flagged += 1
            t_rec = float(f.t_receive) if finite(f.t_receive) else clock.wall(t)
            self.mcap.frames(
                part,
                np.array([seq]),
                np.array([float_or_nan(f.t)]),
                np.array([t_rec]),
                values.reshape(1, -1),
                flag,
                log_t=t,
            )
            self.rerun.bad_frame(part, seq, clock.times(t), values, flag)
            self.mcap.log(*texts.flagged_frame(part, seq, flag), "recorder", t)
            return
        t_receive = float(f.t_receive) if finite(f.t_receive) else clock.wall(t)
        clock.last_seq = seq if clock.last_seq is None else max(clock.last_seq, seq)
        clock.last_frame_clock = (t, t_receive)
        if clock.first_frame_t is None:
            clock.first_frame_t = t
        block = self._blocks.get(f.part)
        if block is None:
            k = len(self._blocks)
            stagger = self._block_frames - (k * self._block_frames) // max(1, len(SKIN_PART_SIZES))
            block = self._blocks[f.part] = FrameBlock(f.part, self._block_frames, first_limit=stagger)
        block.add(seq, t, clock.session_time(t), t_receive, clock.trial, values)
        self._latest[f.part] = values
        if self._next_heatmap_t is None or t >= self._next_heatmap_t:
            # at HEATMAP_HZ while the image changes, IDLE_HZ while not; rendered and written on a
            # following frame, like a block's Rerun sends (see _flush_block)
            self._next_heatmap_t = t + 1.0 / HEATMAP_HZ
            self._deferred.append(functools.partial(self._write_heatmap, dict(self._latest), t))
        if block.full(BLOCK_MAX_SPAN_S):
            self._flush_block(block)

    def _write_heatmap(self, latest: dict[str, np.ndarray], t: float) -> None:
        if self._heatmap.changed(latest) or t >= self._last_heatmap_t + 1.0 / IDLE_HZ - 1e-9:
            self.mcap.heatmap(self._heatmap.render(latest), t)
            self._last_heatmap_t = t

    def _flush_block(self, block: FrameBlock, restagger: bool = False) -> None:
        """Write a part's block: the MCAP message now; its three Rerun sends (heat map, tensor,
        activation) and a due MCAP chunk close are deferred to the following frames, one per
        frame, so that a frame that happens to end a contact pays for at most one of them before
        its contact, decision and face are recorded (a whole block cost ~1.5-3 ms on one frame)."""
        k = block.count
        if k:
            self.mcap.frames(block.part, block.seq[:k], block.t[:k], block.t_receive[:k], block.values[:k])
            self._deferred.extend(self.rerun.frame_pieces(block))
            if self.mcap.chunk_due:
                self._deferred.append(self.mcap.close_chunk_if_due)
        block.reset(restagger)

    def run_deferred(self, all_of_them: bool = False) -> None:
        """One deferred send (two when they pile up), or all of them (commit points, close)."""
        q = self._deferred
        n = len(q) if all_of_them else (2 if len(q) > 8 else 1)
        for _ in range(min(n, len(q))):
            q.popleft()()

    def flush(self) -> None:
        """Every pending block and deferred send written (a commit point, the close)."""
        for block in self._blocks.values():
            self._flush_block(block, restagger=True)
        self.run_deferred(all_of_them=True)
