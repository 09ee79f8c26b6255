"""Action layer, decision part: recursive Bayes over contacts and the threshold decision.

Paper eq. 1-5 in log space (no underflow however many contacts):

- eq. 2, prior: ``log P(c_k | x_0) = -log K`` (uniform);
- eq. 1 and 4, update: ``log P(c_k | x_t) = log P(x_t | c_k) + log P(c_k | x_{t-1}) - logsumexp_k(...)``;
- eq. 5, decision: as soon as ``max_k P(c_k | x_t) > threshold``, decide ``argmax_k`` (MAP).

A trial that has not crossed the threshold after ``max_contacts`` contacts (default
``constants.DEFAULT_MAX_CONTACTS_PER_TRIAL`` = 20) ends *forced*: undecided, reported separately
and never counted as correct. A decision needs at least one contact (threshold 0.0 decides on the
first contact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, N_CLASSES, TOUCH_CLASSES
from .errors import BadInputError, ConfigError
from .events import Decision


def uniform_log_prior(k: int = N_CLASSES) -> np.ndarray:
    """Eq. 2: ``log(1/K)`` for every class, shape ``(K,)``."""
    return np.full(k, -np.log(k))


def update_posterior(log_prior: np.ndarray, log_likelihood: np.ndarray) -> np.ndarray:
    """One recursive Bayes step (eq. 1 with the normaliser of eq. 4), in log space.

    Args:
        log_prior: shape ``(..., K)``, log P(c_k | x_{t-1}).
        log_likelihood: shape ``(..., K)``, log P(x_t | c_k).

    Returns:
        shape ``(..., K)``, log P(c_k | x_t) (its exp sums to 1 over the last axis).
    """
    joint = np.asarray(log_prior, dtype=np.float64) + np.asarray(log_likelihood, dtype=np.float64)
    top = joint.max(axis=-1, keepdims=True)
    # log-sum-exp with the max factored out (eq. 4): exact for large |log-likelihoods|
    return joint - (top + np.log(np.exp(joint - top).sum(axis=-1, keepdims=True)))


def check_threshold(threshold) -> float:
    """A belief threshold as a float in [0, 1) (eq. 5 needs max posterior > threshold, so 1 never
    decides); the one check every command, protocol and experiment uses. Raises ``ConfigError``."""
    try:
        value = float(threshold)
    except (TypeError, ValueError):
        raise ConfigError(f"belief threshold must be a number in [0, 1), got {threshold!r}") from None
    if not 0.0 <= value < 1.0:  # also False for NaN
        raise ConfigError(f"belief threshold must be in [0, 1), got {threshold}")
    return value


def is_correct(instructed: str | None, decided: str | None, forced: bool = False) -> bool | None:
    """Whether a trial's decision is right: None when no touch was instructed; a forced (undecided)
    trial is never correct (the paper counts it as a failure)."""
    if instructed is None:
        return None
    return (not forced) and decided is not None and decided == instructed


def confusion_counts(true, decided, k: int = N_CLASSES) -> np.ndarray:
    """Confusion counts, shape ``(K, K + 1)``: rows the true (instructed) class index, columns the
    decided class index, the last column undecided (any negative ``decided``).

    Args:
        true: shape ``(N,)`` int class indices in ``0..K-1``.
        decided: shape ``(N,)`` int class indices, negative for undecided.
    """
    out = np.zeros((k, k + 1), dtype=np.int64)
    dec = np.asarray(decided)
    np.add.at(out, (np.asarray(true), np.where(dec < 0, k, dec)), 1)
    return out


class TrialBelief:
    """The belief of one live trial: observe contacts' log-likelihoods until a decision.

    Args:
        threshold: belief threshold in [0, 1) (eq. 5).
        max_contacts: cap on contacts per trial; reaching it without a decision ends the trial
            forced/undecided.
        classes: class names in likelihood order (default ``constants.TOUCH_CLASSES``).
    """

    def __init__(
        self,
        threshold: float,
        max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
        classes: tuple[str, ...] = TOUCH_CLASSES,
    ) -> None:
        self.threshold = check_threshold(threshold)
        if int(max_contacts) < 1:
            raise ConfigError(f"max_contacts must be >= 1, got {max_contacts}")
        self.max_contacts = int(max_contacts)
        self.classes = tuple(classes)
        self.reset()

    def reset(self) -> None:
        """Back to the uniform prior (a new trial)."""
        self.log_posterior = uniform_log_prior(len(self.classes))
        self.n_contacts = 0
        self.decided = False
        self.forced = False

    @property
    def posterior(self) -> np.ndarray:
        """Current P(c_k | x_t), shape ``(K,)``."""
        return np.exp(self.log_posterior)

    @property
    def confidence(self) -> float:
        return float(np.exp(self.log_posterior.max()))

    @property
    def done(self) -> bool:
        return self.decided or self.forced

    @property
    def decision(self) -> str | None:
        """The MAP class once decided; None while undecided or when forced."""
        return self.classes[int(np.argmax(self.log_posterior))] if self.decided else None

    def observe(self, log_likelihood) -> np.ndarray:
        """Fold in one contact's log-likelihood vector (shape ``(K,)``); returns the posterior."""
        if self.done:
            raise BadInputError("trial already ended (decided or forced); call reset() for the next trial")
        ll = np.asarray(log_likelihood, dtype=np.float64).reshape(-1)
        if ll.shape != (len(self.classes),):
            raise BadInputError(f"log-likelihood has shape {ll.shape}, expected ({len(self.classes)},)")
        if np.isnan(ll).any() or np.isposinf(ll).any() or np.isneginf(ll).all():
            raise BadInputError("log-likelihood holds NaN/+inf or is -inf for every class")
        self.log_posterior = update_posterior(self.log_posterior, ll)
        self.n_contacts += 1
        if self.confidence > self.threshold:
            self.decided = True
        elif self.n_contacts >= self.max_contacts:
            self.forced = True
        return self.posterior

    def decision_event(self, trial: int, t: float) -> Decision:
        """The ``Decision`` event of an ended trial."""
        if not self.done:
            raise BadInputError("trial has not ended yet")
        return Decision(
            trial=trial,
            t=float(t),
            touch=self.decision,
            confidence=self.confidence,
            contacts_used=self.n_contacts,
            threshold=self.threshold,
            forced=self.forced,
            posterior=self.posterior,
        )


@dataclass(frozen=True, eq=False)
class TrialResults:
    """Outcome of batched simulated trials (``run_trials``).

    Attributes:
        thresholds: shape ``(H,)``.
        true: shape ``(H, N)`` int, the class drawn for each trial.
        decided: shape ``(H, N)`` int, decided class, -1 for a forced (undecided) trial.
        contacts: shape ``(H, N)`` int, contacts used (``max_contacts`` for a forced trial).
        max_contacts: the cap in force.
    """

    thresholds: np.ndarray
    true: np.ndarray
    decided: np.ndarray
    contacts: np.ndarray
    max_contacts: int

    @property
    def forced(self) -> np.ndarray:
        """Forced trials per threshold, shape ``(H,)``."""
        return (self.decided < 0).sum(axis=1)

    @property
    def accuracy(self) -> np.ndarray:
        """Correct / all trials per threshold (forced trials count as not correct), shape ``(H,)``."""
        return (self.decided == self.true).mean(axis=1)

    @property
    def accuracy_decided(self) -> np.ndarray:
        """Correct / decided trials per threshold (NaN when none decided), shape ``(H,)``."""
        dec = self.decided >= 0
        with np.errstate(invalid="ignore", divide="ignore"):
            return ((self.decided == self.true) & dec).sum(axis=1) / dec.sum(axis=1)

    @property
    def mean_contacts(self) -> np.ndarray:
        """Mean contacts per trial (decided or forced), shape ``(H,)``."""
        return self.contacts.mean(axis=1)

    def contacts_histogram(self) -> np.ndarray:
        """Shape ``(H, max_contacts)``: trials that ended after 1, 2, ... contacts."""
        h = len(self.thresholds)
        out = np.zeros((h, self.max_contacts), dtype=np.int64)
        np.add.at(out, (np.repeat(np.arange(h), self.contacts.shape[1]), self.contacts.ravel() - 1), 1)
        return out

    def confusion(self, i: int, k: int = N_CLASSES) -> np.ndarray:
        """Counts at threshold index ``i``, shape ``(K, K + 1)``: rows true, columns decided, last = forced."""
        return confusion_counts(self.true[i], self.decided[i], k)


_TRIAL_BLOCK = 16384


@dataclass(frozen=True, eq=False)
class TrialDraws:
    """Random simulated trials whose pool indices are computed only where a trial is still running.

    ``TrialDraws.draw`` consumes the random stream exactly as ``draw_trials`` does (the classes,
    then one float32 uniform per trial and step, step-major), so both give the same trials for
    one seed; ``run_trials`` then turns a uniform into a pool index only for the trials alive at
    that step (most trials end after one or two contacts; the index arithmetic over all
    ``C x H x N`` slots was the largest cost of the experiment).

    Attributes:
        true: shape ``(H, N)`` int64, the class drawn for each trial.
        uniforms: shape ``(C, H * N)`` float32 in [0, 1), one per step and trial.
        size: shape ``(H * N,)`` int32, pool size of each trial's class.
        start: shape ``(H * N,)`` int32, first position of each trial's class in ``order``.
        order: shape ``(M,)`` int32, pool contact indices sorted by class.
    """

    true: np.ndarray
    uniforms: np.ndarray
    size: np.ndarray
    start: np.ndarray
    order: np.ndarray

    @classmethod
    def draw(
        cls,
        labels: np.ndarray,
        n_thresholds: int,
        n_trials: int,
        rng: np.random.Generator,
        max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
        k: int = N_CLASSES,
    ) -> "TrialDraws":
        """Classes ``(H, N)`` uniform over K, and per step a uniform that picks a contact of that class."""
        labels = np.asarray(labels)
        order = np.argsort(labels, kind="stable")
        counts = np.bincount(labels, minlength=k)
        if np.any(counts == 0):
            missing = [TOUCH_CLASSES[i] if k == N_CLASSES else str(i) for i in np.flatnonzero(counts == 0)]
            raise BadInputError(f"no test contacts for class(es) {', '.join(missing)}")
        first = np.concatenate(([0], np.cumsum(counts)[:-1]))
        true = rng.integers(0, k, size=(n_thresholds, n_trials))
        # float32 uniforms are plenty to pick among a few thousand contacts (and twice as fast);
        # drawn step-major (C, H, N) so that each step's uniforms are contiguous
        u = rng.random((max_contacts, n_thresholds, n_trials), dtype=np.float32)
        flat = true.reshape(-1)
        return cls(
            true=true,
            uniforms=u.reshape(max_contacts, -1),
            size=counts.astype(np.int32)[flat],
            start=first.astype(np.int32)[flat],
            order=order.astype(np.int32),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(H, N, C)``: thresholds, trials per threshold, cap."""
        return (*self.true.shape, self.uniforms.shape[0])

    def positions(self, c: int | slice, trials: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Positions in ``order`` (int32) drawn at step ``c`` (0-based; a slice of steps gives
        ``(steps, trials)``) for ``trials`` (flat indices into ``H * N``, or a slice of them)."""
        u, n, first = self.uniforms[c, trials], self.size[trials], self.start[trials]
        # float32 u <= 1 - 2**-24 and the product is float64 (relative error <= 2**-53), so
        # u * n < n and the offset never reaches n: no clamp needed
        offset = (u * n).astype(np.int32)
        offset += first
        return offset

    def step(self, c: int | slice, trials: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Pool indices (int32) drawn at step ``c`` for ``trials`` (as ``positions``)."""
        return self.order.take(self.positions(c, trials))

    def indices(self) -> np.ndarray:
        """Every pool index, shape ``(H, N, C)`` int32 (a view of a step-major array)."""
        h, n, cap = self.shape
        return np.moveaxis(self.step(slice(None)).reshape(cap, h, n), 0, 2)


def _run_block(
    ll_t: np.ndarray,
    pool_s: np.ndarray,
    pool_map: np.ndarray,
    pool_at,
    cap: int,
    thr: np.ndarray,
    decided: np.ndarray,
    contacts: np.ndarray,
) -> None:
    """Trials of one block, stepping through contacts and carrying only the trials still running
    (compacted), so the work is proportional to the contacts actually used, not to the cap.
    With a uniform prior the recursive posterior (eq. 1-4) is the normalised cumulative
    log-likelihood. ``pool_s``/``pool_map``: sum_k exp(ll_k - max) and argmax of each pool contact.
    ``pool_at(c, ids)``: pool indices of step ``c`` for the block's trials ``ids`` (None: all).
    Writes ``decided`` and ``contacts`` in place."""
    # first contact: the posterior depends on the pool contact alone, so decide by table lookup
    # (the same arithmetic as the general step below, on the pool instead of on the trials)
    first = pool_at(0, None)
    crossed = thr * pool_s[first] < 1.0
    ids = np.flatnonzero(crossed)
    decided[ids] = pool_map[first[ids]]
    contacts[ids] = 1
    ids = np.flatnonzero(~crossed)
    thr = thr[ids]
    cum = np.take(ll_t, first[ids], axis=1)
    for c in range(1, cap):
        if len(ids) == 0:
            break
        cum += np.take(ll_t, pool_at(c, ids), axis=1)
        top = cum.max(axis=0)
        # eq. 4 in log space: max posterior = exp(top - logsumexp) = 1 / sum_k exp(cum_k - top),
        # so eq. 5 (max posterior > threshold) is  threshold * sum_k exp(cum_k - top) < 1
        e = np.subtract(cum, top)
        np.exp(e, out=e)
        s = e.sum(axis=0)
        s *= thr
        crossed = s < 1.0
        # index arrays + take: cheaper than boolean compress along the trial axis
        ended = np.flatnonzero(crossed)
        if len(ended) == 0:
            continue
        done = ids.take(ended)
        decided[done] = cum.take(ended, axis=1).argmax(axis=0)
        contacts[done] = c + 1
        kept = np.flatnonzero(~crossed)
        ids, cum, thr = ids.take(kept), cum.take(kept, axis=1), thr.take(kept)


def run_trials(
    log_likelihoods: np.ndarray,
    labels: np.ndarray,
    thresholds,
    n_trials: int,
    rng: np.random.Generator,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    draws: "np.ndarray | TrialDraws | None" = None,
    true: np.ndarray | None = None,
) -> TrialResults:
    """Simulated trials, all at once: a class at random, then contacts of that class drawn (with
    replacement) from a pool until a decision or the cap.

    Args:
        log_likelihoods: shape ``(M, K)``, log P(x_j | c_k) of every pool contact j.
        labels: shape ``(M,)`` int, true class of each pool contact (every class present).
        thresholds: shape ``(H,)`` belief thresholds.
        n_trials: trials per threshold, N.
        rng: random generator (used unless ``draws`` is given).
        max_contacts: cap per trial, C.
        draws, true: optional pre-drawn trials, to run several feature sets on exactly the same
            contacts: a ``TrialDraws`` (``true`` then comes from it), or pool indices ``(H, N, C)``
            with their classes ``true`` ``(H, N)`` (see ``draw_trials``).

    Returns a ``TrialResults``.
    """
    ll = np.asarray(log_likelihoods, dtype=np.float64)
    thresholds = np.asarray([check_threshold(t) for t in np.atleast_1d(thresholds)])
    if draws is None or (true is None and not isinstance(draws, TrialDraws)):
        draws = TrialDraws.draw(labels, len(thresholds), n_trials, rng, max_contacts, ll.shape[1])
    if isinstance(draws, TrialDraws):
        true = draws.true if true is None else true
        h, n, cap = draws.shape

        # columns of the log-likelihood table in ``order``: a drawn position indexes it directly
        column = draws.order

        def pool_at_block(lo, hi):
            return lambda c, ids: draws.positions(c, slice(lo, hi) if ids is None else ids + lo)
    else:
        h, n, cap = draws.shape
        # (C, H*N): step c's draws contiguous (no copy for draws from draw_trials)
        by_step = np.ascontiguousarray(np.moveaxis(draws, 2, 0)).reshape(cap, h * n)

        column = None

        def pool_at_block(lo, hi):
            return lambda c, ids: by_step[c, lo:hi] if ids is None else by_step[c, lo:hi].take(ids)

    thr_all = np.repeat(thresholds, n)
    # classes on the first axis: every reduction over K is then an elementwise op on long rows
    ll_t = np.ascontiguousarray(ll.T if column is None else ll.T[:, column])  # (K, M)
    pool_s = np.exp(ll_t - ll_t.max(axis=0)).sum(axis=0)
    pool_map = ll_t.argmax(axis=0)
    decided = np.full(h * n, -1, dtype=np.int64)
    contacts = np.full(h * n, cap, dtype=np.int64)
    # blocks of trials small enough for the temporaries to stay in cache
    for lo in range(0, h * n, _TRIAL_BLOCK):
        hi = min(lo + _TRIAL_BLOCK, h * n)
        _run_block(ll_t, pool_s, pool_map, pool_at_block(lo, hi), cap, thr_all[lo:hi], decided[lo:hi], contacts[lo:hi])
    return TrialResults(
        thresholds=thresholds,
        true=np.asarray(true),
        decided=decided.reshape(h, n),
        contacts=contacts.reshape(h, n),
        max_contacts=cap,
    )


def draw_trials(
    labels: np.ndarray,
    n_thresholds: int,
    n_trials: int,
    rng: np.random.Generator,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    k: int = N_CLASSES,
):
    """Random trials: classes ``(H, N)`` uniform over K, pool indices ``(H, N, C)`` of that class
    (``TrialDraws.draw`` with every index computed)."""
    d = TrialDraws.draw(labels, n_thresholds, n_trials, rng, max_contacts, k)
    return d.true, d.indices()
