"""A free session (``Protocol.name == "free"``, ``run --free``) has no plan: ``FreePlan`` gives one
uninstructed trial (a decision window) after another, each starting at the first frame after the
previous one ended (its belief from the uniform prior, or from the last posterior with
``keep_posterior``), until ``FreeLimits`` says the session is over (duration of source time,
contact cap; ``FreeLimits.end_reason``) or the operator ends it (``SessionControl.request_end``).
A resumed segment gets what the earlier ones left (``FreeLimits.of``)."""

from __future__ import annotations

from dataclasses import dataclass

from sessions.session.protocol import Protocol, TrialSpec


@dataclass(frozen=True)
class FreeLimits:
    """What ends one segment of a free session (a resumed segment gets what the earlier ones left).

    Attributes:
        first_trial: number of the first decision window of this segment (1 for a new session).
        remaining_s: source time this segment may still run, s, from its first frame (None: no limit).
        contacts_left: contacts this segment may still find (None: no cap).
        keep_posterior: a window's last posterior is the prior of the next (``Protocol.keep_posterior``).
    """

    first_trial: int = 1
    remaining_s: float | None = None
    contacts_left: int | None = None
    keep_posterior: bool = False

    @classmethod
    def of(cls, protocol: Protocol, first_trial: int = 1, elapsed_s: float = 0.0, contacts: int = 0) -> FreeLimits:
        """The limits of a free protocol after ``elapsed_s`` seconds and ``contacts`` contacts recorded."""
        dur, cap = protocol.duration_s, protocol.session_contacts
        return cls(
            first_trial=int(first_trial),
            remaining_s=None if dur is None else max(0.0, float(dur) - float(elapsed_s)),
            contacts_left=None if cap is None else max(0, int(cap) - int(contacts)),
            keep_posterior=bool(protocol.keep_posterior),
        )

    def end_reason(self, t: float, t_end: float | None, contacts: int, protocol: Protocol) -> str | None:
        """Why the segment is over at a frame of source time ``t`` with ``contacts`` found (None: it
        goes on); ``t_end``: the source time its duration ends (None: no limit)."""
        if t_end is not None and t >= t_end:
            return f"duration {protocol.duration_s:g} s reached"
        if self.contacts_left is not None and contacts >= self.contacts_left:
            return f"contact cap {protocol.session_contacts} reached"
        return None


class FreePlan:
    """The endless plan of a free session: uninstructed trials (decision windows) numbered on."""

    def __init__(self, threshold: float, first_trial: int = 1):
        self.threshold, self.next = float(threshold), int(first_trial)

    def __bool__(self) -> bool:
        return True  # never exhausted: the limits or the operator end a free session

    def pop(self, _index: int = 0) -> TrialSpec:
        spec = TrialSpec(trial=self.next, threshold=self.threshold, instructed=None)
        self.next += 1
        return spec
