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


def in_order_trials(touch_log_likelihoods, true, thresholds, max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
                    k: int | None = None) -> InOrderResults:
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
        ll = np.asarray(ll, dtype=np.float64).reshape(-1, k)[: int(max_contacts)]
        if len(ll) == 0:
            continue
        cum = np.cumsum(ll, axis=0)
        top = cum.max(axis=1, keepdims=True)
        pmax = 1.0 / np.exp(cum - top).sum(axis=1)  # max posterior after each contact (eq. 4)
        best = cum.argmax(axis=1)
        for h, thr in enumerate(thresholds):
            hit = np.flatnonzero(pmax > thr)
            if len(hit):
                decided[h, i], used[h, i] = best[hit[0]], hit[0] + 1
            else:
                used[h, i] = len(ll)
    return InOrderResults(thresholds=thresholds, true=true, decided=decided, contacts=used, k=int(k))
