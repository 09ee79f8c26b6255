"""A labelled recording's windows as a session's trials (``SessionRunner(labelled=...)``, ``run
--source recorded:`` of a labelled recording): a trial starts at the first frame of its window and
ends with it at the latest; contacts ending after the window are not the trial's.

With ``repeat`` (``--trials-per-window until-window-ends``, a deciding policy) a window gives as many
trials as decisions it holds: after a trial ends at a contact (decided, or forced at the contact
cap) the next trial of the window begins at the frame where the next contact begins (a contact
begun before that ending does not count), and the window's last trial ends with the window; trials
are then numbered on in time order (``first_number``, ...)."""

from __future__ import annotations

from typing import Any, Iterable

from sessions.session.protocol import TrialSpec


class TrialWindows:
    """The runner's state over a recording's trial windows: the windows
    (``sessions.sources.base.TrialWindow``, one per planned trial, by trial number), the window of
    every trial started, and the window that goes on (``again``)."""

    def __init__(self, labelled, planned: Iterable[TrialSpec], *, repeat: bool = False, first_number: int = 1):
        self.windows = {lt.trial: lt for lt in labelled}
        if set(self.windows) != {t.trial for t in planned}:
            raise ValueError("labelled trials must match the planned trials one to one")
        self.repeat = bool(repeat)
        self._window_of: dict[int, Any] = {}  # trial number -> its labelled window
        #: (window, end of its last trial): the window goes on, its next trial at its next contact
        self.again: tuple[Any, float] | None = None
        self._number = int(first_number)  # the next trial's number (repeat)

    def window(self, trial: int):
        """The window of a started trial (by its number)."""
        return self._window_of[trial]

    def due(self, spec: TrialSpec, t: float) -> bool:
        """A planned window's first trial starts at this frame (its window has begun)."""
        return t >= self.windows[spec.trial].t_start

    def first(self, spec: TrialSpec) -> TrialSpec:
        """The first trial of a planned window (numbered on when windows repeat)."""
        self.again = None
        window = self.windows[spec.trial]
        if self.repeat:
            spec = TrialSpec(trial=self._number, threshold=spec.threshold, instructed=spec.instructed)
            self._number += 1
        self._window_of[spec.trial] = window
        return spec

    def next_in_window(self, t: float, began: Iterable[float | None]) -> TrialSpec | None:
        """The next trial of the window that goes on, at a frame of source time ``t`` whose parts'
        open contacts began at ``began``: started if a contact began after the window's last trial
        ended; none yet (None), or none any more once the window is over."""
        window, t_after = self.again
        if t > window.t_end:
            self.again = None
            return None
        if not any(b is not None and t_after < b <= t for b in began):
            return None
        self.again = None
        spec = TrialSpec(trial=self._number, threshold=window.threshold, instructed=window.instructed)
        self._number += 1
        self._window_of[spec.trial] = window
        return spec

    def trial_ended(self, trial: int, t: float, at_contact: bool) -> None:
        """A trial ended at ``t``; at a contact, with ``repeat``, its window goes on."""
        if self.repeat and at_contact:
            self.again = (self._window_of[trial], t)
