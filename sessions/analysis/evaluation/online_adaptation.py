"""Does learning the participant help? Grouped cross-validation of online adaptation, in order.

Protocol (``evaluate --adapt``; docs/PERCEPTION.md "Online adaptation"):

- **units** are recorded trials of known participants (``InOrderTrial``): the touch instructed, and
  the contacts the participant made for it, in the order they happened, with their end times;
- **in-order trials**: a trial runs a fresh belief over its own contacts, in order, without
  replacement, until the threshold is crossed, the contact cap is reached or its contacts run out
  (the last two count as forced, i.e. incorrect), which is what a live session sees;
- **grouped** (leave-one-participant-out, ``evaluation.grouped_folds``): the model is trained on
  every contact of the other participants; the held-out participant's trials are run in their
  recorded order with the fixed model (``off``, the paper) and with each adaptation mode: the
  participant's model learns each trial after it ends, from the contacts the trial used, labelled
  by the instructed touch (``supervised``) or by the decision when confident (``confident``);
  each threshold has its own learning history (its decisions and contacts differ);
- **stratified** reference (``evaluation.stratified_folds`` over trials, by class): the model is
  trained on trials of *every* participant (the held-out fold's participants included), the fixed
  model then runs the test fold's trials in order. The grouped-vs-stratified gap is what a new user
  loses against a model that has already seen them; adaptation's share of it is reported.

Per participant and threshold: accuracy (forced = incorrect), expected contacts and seconds per
trial. Pooled figures are means over participants (a participant is a fold) with a 95 %
t-interval over the folds (``evaluation.fold_interval``); adaptation's gain is the paired
per-participant difference, with its t-interval, median and worst participant.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from perception.adaptation import DEFAULT_ADAPT_CONFIDENCE, DEFAULT_PRIOR_STRENGTH
from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURES, PAPER_FEATURES, TOUCH_CLASSES
from perception.decision import check_threshold
from perception.errors import ConfigError
from perception.model import TouchModel
from perception.sensation import Sensation
from perception.synthetic_parameters import POPULATION
from sessions.session.adaptation import SessionAdaptation
from sessions.sources.simulated import SimulatedParticipant, TOUCHABLE_PARTS

from ..reports.stats import TrialArrays, speed_accuracy_rows, target_thresholds
from .folds import grouped_folds, stratified_folds
from .in_order import in_order_trial
from .scores import fold_interval

#: Thresholds of the headline table (the paper's two robot thresholds and its strictest one).
HEADLINE_THRESHOLDS: tuple[float, ...] = (0.3, 0.9, 0.99)


@dataclass(frozen=True, eq=False)
class InOrderTrial:
    """One recorded trial of a known participant.

    Attributes:
        participant: pseudonym (the group of grouped folds).
        label: instructed touch, a name from the evaluated classes.
        X: shape ``(n, d)``, the trial's contacts in the order they happened: the first d of
            ``constants.FEATURES`` (order and units), as far as the evaluated features need.
        t_end: shape ``(n,)``, s from the trial start to the end of each contact.
    """

    participant: str
    label: str
    X: np.ndarray
    t_end: np.ndarray

    @classmethod
    def from_touch(cls, touch, label: str) -> "InOrderTrial":
        """A recorded labelled touch (``labelled_touches.LabelledTouch``) as a trial: its group the
        participant, ``label`` its evaluated class, its contacts' ``constants.FEATURES`` in time order
        and their ends in s from the labelled start."""
        X = np.array([c.features(FEATURES) for c in touch.contacts]).reshape(-1, len(FEATURES))
        return cls(str(touch.group), label, X, np.array([c.t_end - touch.t_start for c in touch.contacts]))


def run_in_order(
    prior: TouchModel,
    trials: Sequence[InOrderTrial],
    threshold: float,
    *,
    mode: str = "off",
    min_confidence: float = DEFAULT_ADAPT_CONFIDENCE,
    strength: float = DEFAULT_PRIOR_STRENGTH,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    features=PAPER_FEATURES,
) -> list[dict]:
    """One participant's trials, in the given order, at one threshold, adapting per ``mode``.

    Returns one record per trial in the ``trials.jsonl`` format (``instructed``, ``decided``,
    ``forced``, ``confidence``, ``contacts_used``, ``t_start`` = 0, ``t`` = s to the decision or to
    the last contact used, ``threshold``, ``participant``) plus ``model_version`` and ``ended_by``.
    """
    threshold = check_threshold(threshold)
    if int(max_contacts) < 1:
        raise ConfigError(f"max_contacts must be >= 1, got {max_contacts}")
    max_contacts = int(max_contacts)
    cols = [FEATURES.index(f) for f in prior.features]
    hook = None if mode == "off" else SessionAdaptation.from_options(prior, mode, min_confidence, strength)
    out = []
    for i, tr in enumerate(trials):
        model = prior if hook is None else hook.model
        X = np.asarray(tr.X, dtype=np.float64)[:max_contacts][:, cols]
        ll = model.log_likelihood(X) if len(X) else np.zeros((0, len(prior.classes)))
        best, n_used, conf = in_order_trial(ll, [threshold], max_contacts)
        used, confidence = int(n_used[0]), float(conf[0])
        decided = prior.classes[int(best[0])] if best[0] >= 0 else None
        ended_by = "decision" if decided is not None else ("cap" if used >= max_contacts else "evidence_exhausted")
        seconds = float(tr.t_end[used - 1]) if used else 0.0
        out.append(
            {
                "trial": i + 1,
                "participant": tr.participant,
                "threshold": float(threshold),
                "instructed": tr.label,
                "decided": decided,
                "forced": decided is None,
                "correct": decided == tr.label,
                "confidence": confidence,
                "contacts_used": used,
                "t_start": 0.0,
                "t": seconds,
                "ended_by": ended_by,
                "model_version": None if hook is None else hook.version,
            }
        )
        if hook is not None:
            hook.learn(i + 1, seconds, tr.label, decided, confidence, X[:used])
    return out


def _fit(trials: Sequence[InOrderTrial], features, regularisation: float, classes) -> TouchModel:
    cols = [FEATURES.index(f) for f in features]
    X = np.concatenate([np.asarray(t.X, dtype=np.float64)[:, cols] for t in trials if len(t.X)])
    y = np.concatenate([[t.label] * len(t.X) for t in trials])
    return TouchModel(features, regularisation, classes).fit(X, y)


def grouped_adaptation(
    trials: Sequence[InOrderTrial],
    thresholds=HEADLINE_THRESHOLDS,
    *,
    modes: Sequence[str] = ("supervised",),
    strength: float = DEFAULT_PRIOR_STRENGTH,
    min_confidence: float = DEFAULT_ADAPT_CONFIDENCE,
    features=PAPER_FEATURES,
    regularisation: float = 1e-3,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    stratified_k: int = 5,
    seed: int = 0,
    classes=TOUCH_CLASSES,
    target_accuracy: float | None = None,
    refit_trials: Callable[[np.ndarray], Sequence[InOrderTrial]] | None = None,
) -> tuple[dict[str, Any], list[dict]]:
    """The protocol of the module docstring; returns ``(result, records)``: the JSON-ready result
    (``headline``, ``gains``, ``per_participant``, ``speed_accuracy``, ``target``, ``settings``; see
    ``summarise_adaptation``) and one record per trial, series (``grouped/<mode>``,
    ``stratified/off``) and threshold. ``classes``: the evaluated classes (the four touch types, or
    a data set's own labels).

    Args:
        trials: every participant's trials, each participant's in recorded order.
        thresholds: belief thresholds in [0, 1).
        modes: adaptation modes compared with ``off`` (the fixed model, always run).
        strength, min_confidence: ``--adapt-strength`` / ``--adapt-confidence``.
        stratified_k: folds of the stratified reference.
        target_accuracy: optional; the threshold reaching it at the least expected seconds, per
            series and participant.
        refit_trials: optional ``refit_trials(train) -> trials``: every trial again (same order and
            length), its contacts segmented with settings chosen on the trials ``train`` (bool
            ``(len(trials),)``) only; called once per fold (grouped and stratified), so settings
            learnt from the data (``--sensation auto``) never see the fold's test trials.
    """
    t0 = time.perf_counter()
    trials = list(trials)
    if not trials:
        raise ConfigError("no trials to evaluate")
    modes = [m for m in modes if m != "off"]
    thresholds = [float(t) for t in thresholds]
    groups = np.array([t.participant for t in trials])
    folds, names = grouped_folds(groups), tuple(str(n) for n in np.unique(groups))  # folds in sorted group order
    records: list[dict] = []

    def fold_trials(train: np.ndarray) -> list[InOrderTrial]:
        return trials if refit_trials is None else list(refit_trials(train))

    for f, name in enumerate(names):
        seen = fold_trials(folds != f)
        test = [t for t, g in zip(seen, folds) if g == f]
        prior = _fit([t for t, g in zip(seen, folds) if g != f], features, regularisation, classes)
        for mode in ("off", *modes):
            for th in thresholds:
                for r in run_in_order(
                    prior,
                    test,
                    th,
                    mode=mode,
                    min_confidence=min_confidence,
                    strength=strength,
                    max_contacts=max_contacts,
                    features=features,
                ):
                    records.append({**r, "series": f"grouped/{mode}"})
    labels = np.array([t.label for t in trials])
    sfold = stratified_folds(labels, stratified_k, seed, strict=False)
    for f in range(stratified_k):
        seen = fold_trials(sfold != f)
        prior = _fit([t for t, g in zip(seen, sfold) if g != f], features, regularisation, classes)
        for name in names:  # each participant's test trials, in their recorded order
            test = [t for t, g in zip(seen, sfold) if g == f and t.participant == name]
            if not test:
                continue
            for th in thresholds:
                for r in run_in_order(prior, test, th, max_contacts=max_contacts, features=features):
                    records.append({**r, "series": "stratified/off"})
    return summarise_adaptation(
        records,
        names,
        thresholds,
        modes,
        target_accuracy,
        settings={
            "participants": len(names),
            "trials": len(trials),
            "contacts": int(sum(len(t.X) for t in trials)),
            "features": list(features),
            "modes": ["off", *modes],
            "prior_strength": strength,
            "adapt_confidence": min_confidence,
            "max_contacts": max_contacts,
            "stratified_folds": stratified_k,
            "seed": seed,
            "thresholds": thresholds,
            "regularisation": regularisation,
            "settings_chosen_per_fold": refit_trials is not None,
            "seconds": time.perf_counter() - t0,
        },
        classes=classes,
    ), records


def _accuracy_by_participant(records: list[dict], series: str, th: float, names) -> np.ndarray:
    out = []
    for n in names:
        rs = [r for r in records if r["series"] == series and r["threshold"] == th and r["participant"] == n]
        out.append(np.mean([r["correct"] for r in rs]) if rs else np.nan)
    return np.array(out, dtype=np.float64)


def summarise_adaptation(
    records: list[dict],
    names,
    thresholds,
    modes,
    target_accuracy=None,
    settings: dict | None = None,
    classes=TOUCH_CLASSES,
) -> dict[str, Any]:
    """Headline rows, per-participant rows, gains, gap recovery and speed-accuracy rows (over the
    trials of ``classes``, the evaluated labels)."""
    series_all = ["grouped/off", *[f"grouped/{m}" for m in modes], "stratified/off"]
    headline, per_participant, gains = [], [], []
    for th in thresholds:
        acc = {s: _accuracy_by_participant(records, s, th, names) for s in series_all}
        for s in series_all:
            rs = [r for r in records if r["series"] == s and r["threshold"] == th]
            lo, hi = fold_interval(acc[s])
            headline.append(
                {
                    "series": s,
                    "threshold": th,
                    "accuracy": float(np.nanmean(acc[s])),
                    "ci_low": lo,
                    "ci_high": hi,
                    "trials": len(rs),
                    "forced": int(sum(r["forced"] for r in rs)),
                    "contacts_mean": float(np.mean([r["contacts_used"] for r in rs])),
                    "seconds_mean": float(np.mean([r["t"] for r in rs])),
                }
            )
        for i, n in enumerate(names):
            per_participant.append({"participant": n, "threshold": th, **{s: float(acc[s][i]) for s in series_all}})
        fixed, strat = acc["grouped/off"], acc["stratified/off"]
        for m in modes:
            d = acc[f"grouped/{m}"] - fixed
            lo, hi = _mean_interval(d)
            gap = float(np.nanmean(strat) - np.nanmean(fixed))
            gain = float(np.nanmean(d))
            worst = int(np.nanargmin(d))
            gains.append(
                {
                    "mode": m,
                    "threshold": th,
                    "gain_mean": gain,
                    "gain_ci_low": lo,
                    "gain_ci_high": hi,
                    "gain_median": float(np.nanmedian(d)),
                    "worst_participant": names[worst],
                    "worst_gain": float(d[worst]),
                    "participants_losing_over_2pt": int(np.sum(d < -0.02)),
                    "participants": len(names),
                    "grouped_vs_stratified_gap": gap,
                    "gap_recovered": gain / gap if gap > 1e-9 else None,
                }
            )
    speed = []
    for s in series_all:
        rows = speed_accuracy_rows(TrialArrays.from_records([r for r in records if r["series"] == s], classes))
        speed += [{"series": s, **r} for r in rows]
    result: dict[str, Any] = {
        "settings": settings or {},
        "headline": headline,
        "gains": gains,
        "per_participant": per_participant,
        "speed_accuracy": speed,
    }
    if target_accuracy is not None:
        result["target"] = [
            {"series": s, **t}
            for s in series_all
            for t in target_thresholds([r for r in speed if r["series"] == s], target_accuracy)
        ]
    return result


def _mean_interval(d: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval of a mean difference (may be negative; NaN with fewer than two values)."""
    from scipy import stats

    d = d[np.isfinite(d)]
    if len(d) < 2:
        return float("nan"), float("nan")
    half = stats.t.ppf(0.5 + level / 2, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
    return float(d.mean() - half), float(d.mean() + half)


# ================================================================================================
# the simulated population
# ================================================================================================
def simulated_population(
    n_participants: int = 12,
    trials_per_touch: int = 10,
    contacts_per_trial: int = 8,
    seed: int = 0,
    participant_spread: float | None = None,
) -> list[InOrderTrial]:
    """Simulated participants' trials, played by the session simulator itself
    (``sessions.sources.simulated.SimulatedParticipant`` over the touchable parts, drawn from
    ``perception.synthetic_parameters.POPULATION``: gain, tempo, footprint, preferred part, drift, per-class
    spreads, split and too-soft touches) and segmented by the live sensation stage, as in a session.

    Participant p has seed ``[seed, p]``; each gets the touches in a random order; a trial lasts
    until ``contacts_per_trial`` contacts of it were found (a split touch gives several). A trial's
    contacts are those that started after its instruction, in order, with their end times from the
    instruction. ``participant_spread`` (log-sigma of gain and tempo between participants) widens or
    narrows the population (default: ``POPULATION``'s).
    """
    if n_participants < 2 or trials_per_touch < 1 or contacts_per_trial < 1:
        raise ConfigError("a population needs >= 2 participants, >= 1 trial per touch and >= 1 contact per trial")
    pop = (
        POPULATION
        if participant_spread is None
        else dataclasses.replace(
            POPULATION, gain_spread=float(participant_spread), tempo_spread=float(participant_spread)
        )
    )
    out: list[InOrderTrial] = []
    for p in range(int(n_participants)):
        rng = np.random.default_rng([int(seed), p])
        src = SimulatedParticipant(parts=TOUCHABLE_PARTS, seed=int(rng.integers(2**31)), population=pop)
        sensation = Sensation(src.parts)
        frames = iter(src)
        order = rng.permutation(np.repeat(np.arange(len(TOUCH_CLASSES)), int(trials_per_touch)))
        for trial, k in enumerate(order, start=1):
            src.instruct(TOUCH_CLASSES[int(k)], trial)
            t0 = src.clock()
            found = []
            while len(found) < contacts_per_trial:
                for c in sensation.update(next(frames)):
                    if c.t_start >= t0:
                        found.append(c)
            src.instruct(None, None)
            pause_end = src.clock() + 1.0  # let the last touch end and the hand rest (not recorded)
            while src.clock() < pause_end or any(sensation.in_contact(q) for q in src.parts):
                sensation.update(next(frames))
            found = found[:contacts_per_trial]
            X = np.array([c.features(FEATURES) for c in found]).reshape(-1, len(FEATURES))
            t_end = np.array([c.t_end - t0 for c in found])
            out.append(InOrderTrial(f"sim{p + 1:02d}", TOUCH_CLASSES[int(k)], X, t_end))
        src.close()
    return out
