"""The in-order protocol: each recorded touch replayed once, its contacts in the order they happened."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL
from perception.decision import confusion_counts

from .scores import balanced_accuracy


@dataclass(frozen=True, eq=False)
class InOrderResults:
    """Trials that replay recorded touches: each touch's contacts in the order they happened,
    without replacement (what a live session sees), until a decision or the contacts run out.

    Attributes:
        thresholds: shape ``(H,)``.
        true: shape ``(N,)`` int, class of each touch.
        decided: shape ``(H, N)`` int, decided class, -1 when undecided (forced: no crossing before
            the touch's contacts or the cap ran out, or no contact at all).
        contacts: shape ``(H, N)`` int, contacts used (all the touch's contacts, capped, when forced).
        k: number of classes.
    """

    thresholds: np.ndarray
    true: np.ndarray
    decided: np.ndarray
    contacts: np.ndarray
    k: int

    @property
    def accuracy(self) -> np.ndarray:
        """Class-balanced accuracy per threshold (undecided = wrong), shape ``(H,)``."""
        return np.array([balanced_accuracy(self.true, d, self.k) for d in self.decided])

    @property
    def forced(self) -> np.ndarray:
        return (self.decided < 0).sum(axis=1)

    @property
    def mean_contacts(self) -> np.ndarray:
        return self.contacts.mean(axis=1) if self.contacts.shape[1] else np.full(len(self.thresholds), np.nan)

    def confusion(self, i: int, k: int | None = None) -> np.ndarray:
        return confusion_counts(self.true, self.decided[i], self.k if k is None else k)


def in_order_trials(
    touch_log_likelihoods, true, thresholds, max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL, k: int | None = None
) -> InOrderResults:
    """Run one trial per recorded touch over its own contacts in recorded order (uniform prior,
    the posterior after one contact is the prior of the next, decision when the max posterior
    exceeds the threshold, paper eq. 1-5).

    Args:
        touch_log_likelihoods: list of N arrays, shape ``(n_i, K)``: log P(x | c_k) of touch i's
            contacts in time order (``n_i`` may be 0; ``-inf`` for a class the model lacks).
        true: shape ``(N,)`` int, class of each touch.
        thresholds: shape ``(H,)`` belief thresholds in [0, 1).
        max_contacts: cap per trial.
        k: number of classes (default: the arrays' width).

    Returns ``InOrderResults``.
    """
    thresholds = np.asarray(thresholds, dtype=np.float64)
    true = np.asarray(true, dtype=np.int64)
    n = len(touch_log_likelihoods)
    if k is None:
        k = next((np.shape(x)[1] for x in touch_log_likelihoods if np.ndim(x) == 2), 0)
    decided = np.full((len(thresholds), n), -1, dtype=np.int64)
    used = np.zeros((len(thresholds), n), dtype=np.int64)
    for i, ll in enumerate(touch_log_likelihoods):
        decided[:, i], used[:, i], _ = in_order_trial(
            np.asarray(ll, dtype=np.float64).reshape(-1, k), thresholds, max_contacts
        )
    return InOrderResults(thresholds=thresholds, true=true, decided=decided, contacts=used, k=int(k))


def in_order_trial(
    log_likelihoods: np.ndarray, thresholds, max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One trial over its contacts in the order they happened, at every threshold at once: the
    in-order trial loop of the evaluation (``in_order_trials``) and of the adaptation protocol
    (``online_adaptation.run_in_order``). Uniform prior, the posterior after one contact is the
    prior of the next, decision when the max posterior exceeds the threshold (paper eq. 1-5).

    Args:
        log_likelihoods: shape ``(n, K)``, log P(x | c_k) of the trial's contacts in time order
            (``n`` may be 0; ``-inf`` for a class the model lacks).
        thresholds: shape ``(H,)`` belief thresholds in [0, 1).
        max_contacts: cap on the contacts the trial may use.

    Returns:
        ``(decided, used, confidence)``, each shape ``(H,)``: the decided class index (-1 when the
        contacts or the cap ran out first), the contacts used (all of them, capped, when
        undecided) and the max posterior after the last one used (1/K with no contact).
    """
    thresholds = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    ll = np.asarray(log_likelihoods, dtype=np.float64)[: int(max_contacts)]
    decided = np.full(len(thresholds), -1, dtype=np.int64)
    used = np.zeros(len(thresholds), dtype=np.int64)
    confidence = np.full(len(thresholds), 1.0 / max(ll.shape[1], 1) if ll.ndim == 2 else np.nan)
    if len(ll) == 0:
        return decided, used, confidence
    cum = np.cumsum(ll, axis=0)
    top = cum.max(axis=1, keepdims=True)
    pmax = 1.0 / np.exp(cum - top).sum(axis=1)  # max posterior after each contact (eq. 4)
    best = cum.argmax(axis=1)
    for h, thr in enumerate(thresholds):
        hit = np.flatnonzero(pmax > thr)
        if len(hit):
            decided[h], used[h] = best[hit[0]], hit[0] + 1
        else:
            used[h] = len(ll)
        confidence[h] = pmax[used[h] - 1]
    return decided, used, confidence


@dataclass(frozen=True, eq=False)
class RepeatedInOrderResults:
    """Trials of the live protocol replayed on a recording: a trial starts at a touch and takes, in
    recorded order, that touch's contacts and then the following touches' of the same class and
    group (the participant repeating the instructed touch) until a decision or the contact cap.
    Trials do not overlap: the next trial starts at the touch after the one that gave the trial's
    last contact (the rest of that touch is not used), so each touch starts at most one trial.

    Attributes:
        thresholds: shape ``(H,)``.
        true: shape ``(N,)`` int, class of each touch (a trial's class is its first touch's).
        started: shape ``(H, N)`` bool, touch n starts a trial at threshold h.
        decided: shape ``(H, N)`` int, decided class of the trial starting at touch n, -1 when
            undecided (cap reached or the recording ran out) or when no trial starts there.
        contacts: shape ``(H, N)`` int, contacts the trial used (0 where no trial starts).
        touches: shape ``(H, N)`` int, touches the trial spanned, from its first touch to the one of
            its last contact (0 where no trial starts).
        ran_out: shape ``(H, N)`` bool, undecided because the recorded touches of the class and group
            ran out before the cap (a limit of the recording, not of the method).
        k: number of classes.
    """

    thresholds: np.ndarray
    true: np.ndarray
    started: np.ndarray
    decided: np.ndarray
    contacts: np.ndarray
    touches: np.ndarray
    ran_out: np.ndarray
    k: int

    @property
    def trials(self) -> np.ndarray:
        """Trials per threshold, shape ``(H,)``."""
        return self.started.sum(axis=1)

    @property
    def accuracy(self) -> np.ndarray:
        """Class-balanced accuracy over the trials per threshold (undecided = wrong), shape ``(H,)``."""
        return np.array([balanced_accuracy(self.true[s], d[s], self.k) for s, d in zip(self.started, self.decided)])

    @property
    def accuracy_complete(self) -> np.ndarray:
        """Class-balanced accuracy over the trials the recording could finish (those that ran out of
        recorded touches left out), shape ``(H,)``; NaN where none could."""
        keep = self.started & ~self.ran_out
        return np.array([balanced_accuracy(self.true[s], d[s], self.k) for s, d in zip(keep, self.decided)])

    @property
    def forced(self) -> np.ndarray:
        """Undecided trials per threshold (cap reached or recording ran out), shape ``(H,)``."""
        return ((self.decided < 0) & self.started).sum(axis=1)

    @property
    def ran_out_count(self) -> np.ndarray:
        return (self.ran_out & self.started).sum(axis=1)

    def _mean(self, values: np.ndarray) -> np.ndarray:
        n = self.trials
        return np.where(n > 0, (values * self.started).sum(axis=1) / np.maximum(n, 1), np.nan)

    @property
    def mean_contacts(self) -> np.ndarray:
        """Mean contacts per trial (decided or not), shape ``(H,)``."""
        return self._mean(self.contacts)

    @property
    def mean_touches(self) -> np.ndarray:
        """Mean touches per trial, shape ``(H,)``."""
        return self._mean(self.touches)

    def confusion(self, i: int, k: int | None = None) -> np.ndarray:
        s = self.started[i]
        return confusion_counts(self.true[s], self.decided[i][s], self.k if k is None else k)


def repeated_in_order_trials(
    touch_log_likelihoods,
    true,
    thresholds,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    k: int | None = None,
    groups=None,
) -> RepeatedInOrderResults:
    """Replay the live protocol over recorded touches (``RepeatedInOrderResults``): per stream of
    touches of one class and group, in list order (= recorded order), a trial starts at the first
    touch and accumulates contacts across the following touches of the stream (uniform prior, the
    posterior after one contact is the prior of the next, paper eq. 1-5) until the max posterior
    exceeds the threshold or ``max_contacts`` contacts; the next trial starts at the following touch.
    A touch without contacts adds nothing (the participant touches again).

    Args: as ``in_order_trials``, and ``groups``: shape ``(N,)`` group (participant) of each touch
    (default: one group).

    The windows of every possible start are evaluated at once with numpy (shape ``(S, cap, K)`` per
    stream); only the walk from one trial to the next is a loop, one step per trial.
    """
    thresholds = np.asarray(thresholds, dtype=np.float64)
    true = np.asarray(true, dtype=np.int64)
    n, h, cap = len(touch_log_likelihoods), len(thresholds), int(max_contacts)
    if k is None:
        k = next((np.shape(x)[1] for x in touch_log_likelihoods if np.ndim(x) == 2), 0)
    groups = np.zeros(n, dtype=np.int64) if groups is None else np.unique(np.asarray(groups), return_inverse=True)[1]
    started = np.zeros((h, n), dtype=bool)
    decided = np.full((h, n), -1, dtype=np.int64)
    used = np.zeros((h, n), dtype=np.int64)
    spanned = np.zeros((h, n), dtype=np.int64)
    ran_out = np.zeros((h, n), dtype=bool)
    lls = [np.asarray(x, dtype=np.float64).reshape(-1, k) for x in touch_log_likelihoods]
    keys = np.stack([groups.reshape(n), true.reshape(n)], axis=1) if n else np.zeros((0, 2), np.int64)
    for key in np.unique(keys, axis=0):
        idx = np.flatnonzero(np.all(keys == key, axis=1))  # the stream's touches, in recorded order
        counts = np.array([len(lls[i]) for i in idx])
        ll = np.concatenate([lls[i] for i in idx]) if counts.sum() else np.zeros((0, k))
        m, s_n = len(ll), len(idx)
        owner = np.repeat(np.arange(s_n), counts)  # stream position of each contact's touch
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])  # first contact at or after each touch
        rows = first[:, None] + np.arange(cap)[None, :]  # (S, cap) the contacts a trial there may use
        valid = rows < m
        if m:
            window = np.where(valid[..., None], ll[np.minimum(rows, m - 1)], 0.0)
            cum = np.cumsum(window, axis=1)
            top = cum.max(axis=2, keepdims=True)
            pmax = 1.0 / np.exp(cum - top).sum(axis=2)  # max posterior after each contact (eq. 4)
            best = cum.argmax(axis=2)
        else:
            pmax, best = np.zeros((s_n, cap)), np.zeros((s_n, cap), dtype=np.int64)
        cross = (pmax[None] > thresholds[:, None, None]) & valid[None]  # (H, S, cap)
        hit = cross.any(axis=2)
        at = cross.argmax(axis=2)
        available = np.clip(m - first, 0, cap)
        n_used = np.where(hit, at + 1, available[None, :])  # (H, S)
        last = first[None, :] + n_used - 1
        # the touch of the trial's last contact; with no contact at all the stream is used up
        last_touch = np.where(n_used > 0, owner[np.clip(last, 0, max(m - 1, 0))] if m else s_n - 1, s_n - 1)
        out = np.where(hit, best[np.arange(s_n)[None, :], at], -1)
        short = ~hit & ((m - first) < cap)[None, :]
        for j in range(h):
            s = 0
            while s < s_n:  # one step per trial: the next trial starts after this one's last touch
                i = idx[s]
                started[j, i], decided[j, i], used[j, i] = True, out[j, s], n_used[j, s]
                spanned[j, i], ran_out[j, i] = last_touch[j, s] - s + 1, short[j, s]
                s = int(last_touch[j, s]) + 1
    return RepeatedInOrderResults(
        thresholds=thresholds,
        true=true,
        started=started,
        decided=decided,
        contacts=used,
        touches=spanned,
        ran_out=ran_out,
        k=int(k),
    )
