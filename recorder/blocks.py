"""Blocks of consecutive frames of one skin part: the unit both recordings receive frames in."""

from __future__ import annotations

import numpy as np

from perception.errors import BadInputError
from perception.layout import part_size


class FrameBlock:
    """Pre-allocated rows of one part's good frames, waiting to be written as one block.

    Attributes (valid up to ``count``): ``values`` (capacity, n) float32, ``seq`` int64, ``t``
    (source time, s), ``session_time`` (s), ``t_receive`` (Unix s), ``trial`` int64.
    """

    def __init__(self, part: str, capacity: int, first_limit: int | None = None):
        n = part_size(part)
        if n is None:
            raise BadInputError(f"unknown skin part {part!r}")
        self.part = part
        # the first block of each part is cut shorter by a different amount, so the parts' blocks
        # fall due on different frames and no single frame pays for writing all of them
        self.first_limit = capacity if first_limit is None else max(1, min(capacity, first_limit))
        self.limit = self.first_limit
        self.values = np.zeros((capacity, n), np.float32)
        self.seq = np.zeros(capacity, np.int64)
        self.t = np.zeros(capacity, np.float64)
        self.session_time = np.zeros(capacity, np.float64)
        self.t_receive = np.zeros(capacity, np.float64)
        self.trial = np.zeros(capacity, np.int64)
        self.count = 0

    def add(self, seq: int, t: float, session_time: float, t_receive: float, trial: int, values: np.ndarray) -> None:
        i = self.count
        self.values[i] = values
        self.seq[i] = seq
        self.t[i] = t
        self.session_time[i] = session_time
        self.t_receive[i] = t_receive
        self.trial[i] = trial
        self.count = i + 1

    def full(self, max_span_s: float) -> bool:
        k = self.count
        return k >= self.limit or (k > 1 and self.t[k - 1] - self.t[0] >= max_span_s)

    def reset(self, restagger: bool = False) -> None:
        """Empty the block (after it was written). The next block uses the full capacity, or the
        staggered first length again after a flush of every part at once (a trial end)."""
        self.count = 0
        self.limit = self.first_limit if restagger else self.values.shape[0]
