"""One trial's state: the evidence accumulated over its contacts, up to its decision or cap.

Shared by the live runner (``sessions.session.runner``) and the what-if replay (``sessions.analysis.replay``),
so both assign contacts, score them, decide and pick the face the same way.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from perception.constants import TOUCH_CLASSES
from perception.decision import is_correct
from perception.events import Contact, Decision, PosteriorUpdate, TrialEnd
from sessions.session.protocol import TrialSpec

_K = len(TOUCH_CLASSES)


class TouchScorer:
    """A model's log-likelihoods in ``TOUCH_CLASSES`` order (the order beliefs and events use).

    Args:
        model: a fitted ``TouchModel`` (``log_likelihood``, ``features``, ``classes``).
    """

    def __init__(self, model):
        self.model = model
        self.features = tuple(model.features)
        order = [list(model.classes).index(c) for c in TOUCH_CLASSES]
        self._order = None if order == list(range(_K)) else np.asarray(order)

    def __call__(self, contacts) -> np.ndarray:
        """Shape ``(len(contacts), K)`` log-likelihoods of a sequence of ``Contact``s."""
        X = np.vstack([c.features(self.features) for c in contacts])
        ll = np.asarray(self.model.log_likelihood(X))
        return ll if self._order is None else ll[:, self._order]

    def one(self, contact: Contact) -> np.ndarray:
        """Shape ``(K,)`` log-likelihood of one contact."""
        ll = np.asarray(self.model.log_likelihood(contact.features(self.features)[None, :]))[0]
        return ll if self._order is None else ll[self._order]


def face_for(controller, decision: Decision):
    """The action layer: a decided trial's touch selects the emotion (a ``FaceChange`` when the face
    changes); an undecided (forced) trial leaves the face as it is (None)."""
    if decision.forced:
        return None
    return controller.on_decision(decision, decision.t)


class Trial:
    """One trial's evidence accumulation (the action layer's memory of the interaction).

    Wraps ``perception.decision.TrialBelief``: the belief is reset to the uniform prior at the trial
    start, each observed contact's posterior becomes the prior of the next, and the trial ends at a
    decision, at the contact cap (inside ``TrialBelief``) or at the time cap (``check_time``).

    Args:
        spec: the planned trial.
        belief: a ``TrialBelief`` (reset here).
        t_start, seq_start: source time / frame sequence at the trial start.
        max_trial_s: time cap, s of source time.
    """

    def __init__(self, spec: TrialSpec, belief, t_start: float, seq_start: int, max_trial_s: float):
        self.spec = spec
        self.belief = belief
        self.belief.reset()
        self.t_start, self.seq_start = float(t_start), int(seq_start)
        self.max_trial_s = float(max_trial_s)
        self.prior = np.full(_K, 1.0 / _K)
        self.posteriors: list[np.ndarray] = []
        self.contacts: list[Contact] = []
        self.decision: Decision | None = None

    @property
    def steps(self) -> int:
        return len(self.contacts)

    def carry(self, prior) -> None:
        """Start from ``prior`` (shape ``(K,)``, a previous window's last posterior) instead of the
        uniform prior: a free session's ``keep_posterior``, the paper's accumulation across touches."""
        p = np.asarray(prior, dtype=np.float64)
        self.prior = p
        with np.errstate(divide="ignore"):
            self.belief.log_posterior = np.log(p)

    def accepts(self, contact: Contact) -> bool:
        """A contact counts for the trial while it is undecided and only if it began inside it
        (a touch begun in the inter-trial pause is recorded but not observed)."""
        return self.decision is None and contact.t_start >= self.t_start

    def observe(self, contact: Contact, log_likelihood: np.ndarray) -> tuple[PosteriorUpdate, Decision | None]:
        """Fold one contact into the belief. Returns the update and, if the trial ended, its decision."""
        if self.decision is not None:
            raise RuntimeError("trial already ended")
        ll = np.asarray(log_likelihood, dtype=np.float64)
        posterior = np.asarray(self.belief.observe(ll), dtype=np.float64)
        self.contacts.append(contact)
        self.posteriors.append(posterior)
        update = PosteriorUpdate(
            trial=self.spec.trial,
            step=self.steps,
            contact_index=contact.index,
            t=contact.t_end,
            log_likelihood=ll,
            prior=self.prior,
            posterior=posterior,
        )
        self.prior = posterior
        if self.belief.done:  # decided (eq. 5) or forced at the contact cap
            self.decision = self.belief.decision_event(self.spec.trial, contact.t_end)
        return update, self.decision

    def force_end(self, t: float) -> Decision:
        """End the trial now, forced (its labelled window is over)."""
        self.decision = self._decide(t, forced=True)
        return self.decision

    def check_time(self, t: float) -> Decision | None:
        """End the trial, forced, once ``max_trial_s`` of source time has passed since its start."""
        if self.decision is None and t - self.t_start >= self.max_trial_s:
            self.decision = self._decide(t, forced=True)
            return self.decision
        return None

    def _decide(self, t: float, forced: bool) -> Decision:
        post = self.prior  # the latest posterior (uniform when no contact came)
        touch = None if forced else TOUCH_CLASSES[int(np.argmax(post))]
        return Decision(
            trial=self.spec.trial,
            t=float(t),
            touch=touch,
            confidence=float(np.max(post)),
            contacts_used=self.steps,
            threshold=self.spec.threshold,
            forced=forced,
            posterior=post,
        )

    def end(self, emotion: str, seq_end: int, model_version: int | None = None) -> TrialEnd:
        d = self.decision
        assert d is not None
        return TrialEnd(
            trial=self.spec.trial,
            instructed=self.spec.instructed,
            decided=d.touch,
            emotion=emotion,
            correct=is_correct(self.spec.instructed, d.touch, d.forced),
            forced=d.forced,
            confidence=d.confidence,
            contacts_used=self.steps,
            threshold=self.spec.threshold,
            t_start=self.t_start,
            t=d.t,
            seq_start=self.seq_start,
            seq_end=int(seq_end),
            posteriors=np.array(self.posteriors, dtype=np.float64).reshape(-1, _K),
            contacts=tuple(self.contacts),
            model_version=model_version,
        )


class CollectTrial(Trial):
    """One data-collection trial: the contacts of one instructed touch, labelled, never decided.

    No belief and no posterior: the robot stays neutral. The trial's window ends (``check_time``)
    at the operator's "done" (``done()`` returns True once per key press), ``quiet_s`` seconds of
    source time after the last contact ended when no contact is open (``busy()`` False), or at the
    time cap, whichever comes first; ``end_reason`` says which. Its ``TrialEnd`` has
    ``decided=None``, ``correct=None``, ``forced`` only at the time cap, and the contacts.

    Args:
        spec: the planned trial (``threshold`` is ``protocol.COLLECT_THRESHOLD``).
        t_start, seq_start: source time / frame sequence at the trial start.
        max_trial_s: time cap, s of source time.
        quiet_s: quiet period, s (0: only "done" or the cap end the trial).
        busy: ``() -> bool``, a contact is open on some part (sensation).
        done: ``() -> bool``, the operator pressed "done" since the last call.
    """

    def __init__(self, spec: TrialSpec, t_start: float, seq_start: int, max_trial_s: float, quiet_s: float, busy, done):
        self.spec = spec
        self.belief = None
        self.t_start, self.seq_start = float(t_start), int(seq_start)
        self.max_trial_s, self.quiet_s = float(max_trial_s), float(quiet_s)
        self._busy, self._done = busy, done
        self.prior = np.full(_K, 1.0 / _K)  # flat knowledge throughout: nothing is inferred
        self.posteriors: list[np.ndarray] = []
        self.contacts: list[Contact] = []
        self.decision: Decision | None = None
        self.end_reason: str | None = None

    def observe(self, contact: Contact, log_likelihood=None) -> tuple[None, None]:
        if self.decision is not None:
            raise RuntimeError("trial already ended")
        self.contacts.append(contact)
        return None, None

    def check_time(self, t: float) -> Decision | None:
        if self.decision is not None:
            return None
        if self._done():
            reason = "operator done"
        elif self.quiet_s > 0 and self.contacts and not self._busy() and t - self.contacts[-1].t_end >= self.quiet_s:
            reason = f"quiet for {self.quiet_s:g} s"
        elif t - self.t_start >= self.max_trial_s:
            reason = f"time cap {self.max_trial_s:g} s"
        else:
            return None
        return self._end(t, reason, forced=reason.startswith("time cap"))

    def force_end(self, t: float) -> Decision:
        """End the trial now: its labelled window is over (a labelled recording collected)."""
        return self._end(t, "labelled window over", forced=False)

    def _end(self, t: float, reason: str, forced: bool) -> Decision:
        """The trial's decision: no touch (nothing is inferred), at the flat prior."""
        self.end_reason = reason
        self.decision = Decision(
            trial=self.spec.trial,
            t=float(t),
            touch=None,
            confidence=float(np.max(self.prior)),
            contacts_used=self.steps,
            threshold=self.spec.threshold,
            forced=forced,
            posterior=self.prior,
        )
        return self.decision

    def end(self, emotion: str, seq_end: int, **kw) -> TrialEnd:
        return replace(super().end(emotion, seq_end, **kw), correct=None)
