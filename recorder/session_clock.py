"""The session's clock: how source times map to the recordings' timelines.

Timelines: ``frame`` (the frame's sequence number; other events get the latest frame seen),
``session_time`` (source time minus the session's time origin, the first frame's time: 0 at the
first frame whatever the source's clock), ``wall_time`` (frames: receive time; other events:
mapped from the source clock through the latest frame), ``trial`` (current trial number, 0 before
the first) and ``contact`` (contact index, on contact and posterior events). How the origin and
the MCAP log-time offset are fixed: ``CLOCK_RULE`` (``SessionClock.fix``).
"""

from __future__ import annotations

import math
import time
from typing import Any, Iterable

from perception.events import SkinFrame

from .frame_check import float_or_nan

#: A source time above this is taken as seconds since the Unix epoch (live clocks), not a session clock.
EPOCH_CLOCK_THRESHOLD = 1e8
#: How a session's clock is fixed (recorded in session.json ``recorder.time_origin_rule``; see SessionClock.fix).
CLOCK_RULE = (
    "t_origin = the first frame's source time (session_time 0 there); MCAP log time = t + offset: "
    f"offset 0 for an epoch clock (t > {EPOCH_CLOCK_THRESHOLD:g} s), else the live source's clock "
    "offset (LSL: wall time - local_clock), else the segment's wall start - t_origin"
)

Times = tuple[tuple[str, str, float], ...]


class SessionClock:
    """The clock of one segment: its time origin, the latest source time, frame and trial.

    Args:
        t_origin: the session's time origin (source time of its first frame, s), None until fixed
            (a resumed session has it already).
        last_t: the latest source time known (s; a resumed session's last one).
        clock_offset: wall time minus source time (s) of a live source's clock, or None (see ``fix``).
    """

    def __init__(self, t_origin: float | None, last_t: float, clock_offset: float | None):
        self.t_origin = t_origin
        self.last_t = last_t
        self.clock_offset = None if clock_offset is None or not math.isfinite(clock_offset) else float(clock_offset)
        self.last_seq: int | None = None
        self.last_frame_clock: tuple[float, float] | None = None  # (t, t_receive) of the latest good frame
        self.first_frame_t: float | None = None
        self.trial = 0
        self.placed_at: float | None = None  # while held events are written: the time they go at

    def source_time(self, t: Any) -> float:
        """A usable source time for ``t`` (non-finite -> the latest known time)."""
        if self.placed_at is not None:
            return self.placed_at
        try:
            t = float(t)
        except (TypeError, ValueError):
            return self.last_t
        if not math.isfinite(t):
            return self.last_t
        self.last_t = t
        return t

    def fix(self, event: Any, held: Iterable[Any], wall_start: float) -> tuple[float, float]:
        """Fix the session's clock: its ``(t_origin, MCAP log-time offset)``, from ``event``.

        ``event`` is the segment's first frame with a finite time (or, with no frame, the event
        that cannot wait, or None at close); ``held`` the events recorded before it. The rule
        (``CLOCK_RULE``): ``t_origin`` = the first frame's source time, so ``session_time``
        starts at 0 whatever the clock (a simulated or replayed session clock, LSL's local clock
        since machine start, YARP's epoch stamps); MCAP log time = ``t + offset`` on the wall
        clock: offset 0 for an epoch clock (the stamps are wall times already), the source's own
        ``clock_offset`` for a live clock with another zero (LSL: wall time minus
        ``local_clock()``, measured at once rather than from a first frame that may have waited in
        a buffer), and the segment's wall start minus the first frame's time for a session clock
        (simulated, recorded: they run faster than the wall clock, so their log times are the
        session's start plus source time)."""
        t = float_or_nan(getattr(event, "t", None))
        if isinstance(event, SkinFrame):
            origin = t
            if t > EPOCH_CLOCK_THRESHOLD:
                offset = 0.0
            elif self.clock_offset is not None:
                offset = self.clock_offset
            else:
                offset = wall_start - t
        else:  # no frame first (a caller without skin data): the event times as they are
            first = next(
                (x for x in [*(float_or_nan(getattr(e, "t", None)) for e in held), t] if math.isfinite(x)),
                0.0,
            )
            origin = first if first > EPOCH_CLOCK_THRESHOLD else 0.0
            offset = 0.0 if origin else wall_start
        self.t_origin = origin
        return origin, offset

    def wall(self, t: float) -> float:
        """The wall time of source time ``t``, through the latest good frame's receive time."""
        if self.last_frame_clock is not None:
            ft, fw = self.last_frame_clock
            return fw + (t - ft)
        return time.time()

    def session_time(self, t: float) -> float:
        return t - (self.t_origin or 0.0)

    def times(self, t: float, contact: int | None = None) -> Times:
        """The timelines of an event at source time ``t`` (``rerun_sink``'s ``times``)."""
        times: list[tuple[str, str, float]] = []
        if self.last_seq is not None:
            times.append(("frame", "sequence", self.last_seq))
        times += [
            ("session_time", "duration", self.session_time(t)),
            ("wall_time", "timestamp", self.wall(t)),
            ("trial", "sequence", self.trial),
        ]
        if contact is not None:
            times.append(("contact", "sequence", int(contact)))
        return tuple(times)
