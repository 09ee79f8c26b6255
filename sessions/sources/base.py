"""The one small interface every skin source implements."""

from __future__ import annotations

import bisect
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from perception.errors import BadInputError
from perception.events import SkinFrame, StreamGap


@runtime_checkable
class SkinSource(Protocol):
    """An iterator of skin frames with a clock, plus ``close()``.

    Attributes:
        parts: the skin parts this source streams (keys of ``constants.SKIN_PART_SIZES``).
        rate_hz: nominal frame rate per part.
        description: one line saying what the source is (recorded in the session metadata).

    Iterating yields ``SkinFrame`` objects in source-time order (frames of several parts
    interleaved) and, for live sources, ``StreamGap`` events where frames were lost and (when
    opened with ``idle_ticks``) a ``SourceIdle`` every poll interval while no frame arrives, so
    that the consumer regains control however long the stream is silent. Iteration
    ends when the source is exhausted or closed. ``clock()`` is the current source time in s
    (what a time cap or a prompt is measured against).
    """

    parts: tuple[str, ...]
    rate_hz: float
    description: str

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]: ...

    def clock(self) -> float: ...

    def close(self) -> None: ...


#: How often a live source opened with ``idle_ticks`` hands control back while no frame arrives, s.
IDLE_POLL_S = 0.2


@dataclass(frozen=True)
class SourceIdle:
    """Not an event: a live source saying that no frame has arrived for ``silent_s`` seconds
    (monotonic clock). It lets the session check for an abort or a stream timeout while the
    stream is down; nothing of it is recorded."""

    silent_s: float


class RecordedPace:
    """Realtime pacing of a recorded source: ``wait(t)`` sleeps until source time ``t`` is due on
    the wall clock (the first frame at once, the rest at their recorded spacing / ``speed``).

    Returns the wall time (``time.time()`` scale) the frame was due, its ``t_receive`` in a live run.
    Sleeps are measured on the monotonic clock, so a wall-clock step cannot stall a replay.
    """

    def __init__(self, speed: float = 1.0):
        self.speed = float(speed)
        self._start: tuple[float, float, float] | None = None  # (source t, monotonic, wall) of frame 1

    def wait(self, t: float) -> float:
        if self._start is None:
            self._start = (float(t), time.monotonic(), time.time())
        t0, mono0, wall0 = self._start
        offset = (float(t) - t0) / self.speed
        delay = mono0 + offset - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        return wall0 + offset


@dataclass(frozen=True)
class TrialWindow:
    """The window of one labelled trial of a recording replayed as a session (``run --source
    recorded:``): its number, label, threshold and time span (``sessions.session.trial_windows``
    runs a session's trials on these).

    The trial starts at the first frame at or after ``t_start``; a contact counts for it when it
    starts and ends inside ``t_start .. t_end``; at the first frame after ``t_end`` it ends
    forced/undecided if the belief has not crossed the threshold: the recording's labels decide the
    trial boundaries, not the protocol's timing.

    Attributes:
        trial: trial number (1-based, as recorded where the recording numbers its trials).
        instructed: the label (a touch class), or None for an unlabelled stretch (unscored).
        threshold: belief threshold of the trial.
        t_start, t_end: the labelled window, source time s.
    """

    trial: int
    instructed: str | None
    threshold: float
    t_start: float
    t_end: float


#: How ``run --source recorded:`` gives a labelled recording's trials their thresholds (session.json
#: ``threshold_assignment``): each class's touches split over the thresholds as evenly as possible.
BALANCED_WITHIN_CLASSES = "balanced within classes"


def balanced_thresholds(windows, thresholds) -> list[tuple[str, float, float, float]]:
    """Thresholds for a labelled recording's trial windows, balanced within each class (recorded
    order kept): handed out in file order, a recording of one class per trial gave each class one
    threshold (``hard`` all at 0.3, ``pinch`` all at 0.9).

    Args:
        windows: ``(label, touches)`` per labelled trial window in recorded order; ``touches`` the
            ``(start, end)`` s of its labelled touches in order (one for a window of one touch).
        thresholds: the thresholds to hand out (H >= 1).

    A class with at least H windows: its windows take the thresholds in turn (continuing where the
    previous class stopped, so the totals are balanced too). A class with fewer windows than
    thresholds (a recording per class, its touches one trial): its touches, in order, are split
    into H contiguous blocks of equal size (+-1), a window cut where the block changes, each block
    one trial at its threshold.

    Returns ``(label, threshold, t_start, t_end)`` per trial, in time order.
    """
    ths = tuple(float(t) for t in thresholds)
    n = len(ths)
    by_class: dict[str, list] = {}
    for label, touches in windows:
        by_class.setdefault(label, []).append(list(touches))
    out, turn = [], 0
    for label, ws in by_class.items():
        if len(ws) >= n:
            out += [(label, ths[(turn + j) % n], w[0][0], w[-1][1]) for j, w in enumerate(ws)]
            turn += len(ws)
            continue
        m = sum(len(w) for w in ws)
        j = 0
        for w in ws:
            block_of = [(turn + (j + i) * n // m) % n for i in range(len(w))]
            j += len(w)
            start = 0
            for i in range(1, len(w) + 1):
                if i == len(w) or block_of[i] != block_of[start]:
                    out.append((label, ths[block_of[start]], w[start][0], w[i - 1][1]))
                    start = i
        turn += n
    out.sort(key=lambda x: x[2])
    return out


#: How many trials a labelled window of a recording gives in ``run --source recorded:`` (session.json
#: ``trials_per_window``): ``one`` trial per window (it decides once, or ends undecided with its
#: window), or the live protocol ``until-window-ends``: after a decision (or the contact cap) the next
#: trial of the window begins at the next contact that starts in it, as a participant repeats the
#: instructed touch until the robot answers, until the window ends.
ONE_PER_WINDOW = "one"
UNTIL_WINDOW_ENDS = "until-window-ends"
TRIALS_PER_WINDOW: tuple[str, ...] = (ONE_PER_WINDOW, UNTIL_WINDOW_ENDS)


def labelled_windows(metadata: dict, trials=None) -> dict[int, float]:
    """Trial -> end of its labelled window (source s), for a run over a labelled recording
    (``session.json`` ``labelled_windows``: ``[trial, t_start, t_end]`` rows); empty otherwise.

    With ``trials_per_window`` ``until-window-ends`` the rows are the recording's windows
    (``[window, t_start, t_end]``, numbered 1.. in time order) and a trial belongs to the last window
    that starts at or before the trial's start: ``trials`` (journal records with ``trial`` and
    ``t_start``) are then needed to say which (without them: empty)."""
    rows = metadata.get("labelled_windows")
    windows = []
    for row in rows if isinstance(rows, list) else []:
        try:
            windows.append((int(row[0]), float(row[1]), float(row[2])))
        except (TypeError, ValueError, IndexError):
            raise BadInputError(f"session.json labelled_windows: bad row {row!r}") from None
    if metadata.get("trials_per_window") != UNTIL_WINDOW_ENDS:
        return {n: b for n, _a, b in windows}
    windows.sort(key=lambda w: w[1])
    of = window_of([(a, b) for _n, a, b in windows], trials or ())
    return {n: windows[i][2] for n, i in of.items()}


def window_of(windows, trials) -> dict[int, int]:
    """Trial -> index of its window in ``windows`` (``(t_start, t_end)`` in time order): the last
    window that starts at or before the trial's ``t_start`` (trials before every window: none)."""
    starts = [float(a) for a, _b in windows]
    out = {}
    for r in trials:
        i = bisect.bisect_right(starts, float(r["t_start"]) + 1e-9) - 1
        if i >= 0:
            out[int(r["trial"])] = i
    return out


def window_rows(metadata: dict) -> list[tuple[float, float]]:
    """The recording's labelled windows ``(t_start, t_end)`` (s) of a run made ``until-window-ends``
    (``session.json`` ``labelled_windows``), in time order; empty for any other session."""
    if metadata.get("trials_per_window") != UNTIL_WINDOW_ENDS:
        return []
    rows = metadata.get("labelled_windows")
    out = []
    for row in rows if isinstance(rows, list) else []:
        try:
            out.append((float(row[1]), float(row[2])))
        except (TypeError, ValueError, IndexError):
            raise BadInputError(f"session.json labelled_windows: bad row {row!r}") from None
    return sorted(out)
