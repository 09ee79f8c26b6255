"""What a trial does with its contacts, its *policy* (``trial_policy(protocol)``): one runner loop
(``sessions.session.runner.SessionRunner``) for both.

- ``DecidePolicy``: the paper's trials: each contact updates the belief, the robot decides and
  shows the emotion (``sessions.session.trial.Trial``).
- ``CollectPolicy``: the data-collection protocol (``touch-emotion collect``): the same loop,
  source, recording, pause / abort / resume, but contacts are only recorded with the instructed
  label (no likelihood, posterior, decision or face change) and a trial's window ends at the
  operator's "done", a quiet period or the time cap (``sessions.session.trial.CollectTrial``),
  recorded as an operator note.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sessions.session.protocol import Protocol, TrialSpec
from sessions.session.trial import CollectTrial, Trial

if TYPE_CHECKING:
    from sessions.session.runner import SessionRunner


class DecidePolicy:
    """The paper's trials: each contact updates the belief, the robot decides and shows the emotion."""

    decides = True

    def new_trial(self, runner: "SessionRunner", spec: TrialSpec, t: float, seq: int) -> Trial:
        cap = math.inf if runner.labelled is not None else runner.protocol.max_trial_s  # the window is the cap
        return Trial(spec, runner.belief_for(spec.threshold), t, seq, cap)


class CollectPolicy:
    """Data-collection trials (``Protocol.collect``): contacts recorded with the instructed label,
    no likelihood, no decision, the face stays neutral; a trial ends at the operator's "done", a
    quiet period or the time cap (``sessions.session.trial.CollectTrial``), or with its label's window when a
    labelled recording is collected; noted in the recording."""

    decides = False

    def new_trial(self, runner: "SessionRunner", spec: TrialSpec, t: float, seq: int) -> CollectTrial:
        sens = runner.sensation
        runner.control.take_done()  # a "done" pressed between trials does not end the next one
        # a labelled recording: the label's window alone ends the trial (no cap, no quiet period)
        labelled = runner.labelled is not None
        return CollectTrial(
            spec,
            t,
            seq,
            math.inf if labelled else runner.protocol.max_trial_s,
            0.0 if labelled else runner.protocol.quiet_s,
            busy=lambda: any(sens.in_contact(p) for p in runner.source.parts),
            done=runner.control.take_done,
        )


def trial_policy(protocol: Protocol):
    """The trial policy a protocol asks for (``Protocol.decides``)."""
    return DecidePolicy() if protocol.decides else CollectPolicy()
