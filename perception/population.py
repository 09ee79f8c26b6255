"""Simulated participants fitted from real recordings: touch statistics, fitting, the simulated-participants file.

A *simulated-participants file* (``--simulated-participants FILE``; format ``touch-emotion/simulated-participants``;
not to be confused with the ``touch-emotion/participant-model`` file ``--adapt`` writes, ``perception.adaptation``)
describes the population simulated session participants are drawn from: per touch class how hard
and how long a touch is (scales of the synthetic table's amplitude and press time), how much it
varies from touch to touch, how often it splits into several contacts or is pressed much too
hard / too softly / stops early, and the between-participant spreads. ``PopulationParameters``
(``perception.synthetic``) is its in-memory form; ``POPULATION`` (the default) is the same thing
with the Epi set's figures.

``touch_statistics`` measures a labelled set of contacts (one touch = one labelled window, maybe
several contacts): per class the median and robust log-sigma (1.4826 x MAD of the log) of pressure
and duration of single-contact touches, the share of touches split into several contacts and their
mean count, and the shares pressed > 2x harder / < 0.5x softer / lasting < 0.5x the class median
*beyond* what the log-normal core predicts. ``scripts/epi_touch_spreads.py`` uses it on the Epi set.

``fit_population`` turns such statistics into a population by simulation: the features are not
linear in the generator's amplitude and press time (footprint edge, dead band, noise, clipping at
255), so it simulates touches of the median participant on the recording's part, measures them
with the default sensation stage, and corrects the amplitude / press-time scales (by the ratio of
medians) and the per-touch spreads (target variance minus the part the simulation adds by itself)
for ``iterations`` rounds. Between-participant spreads of gain and tempo are estimated from the
per-participant means when the recordings hold at least ``MIN_GROUPS`` participants, otherwise the
defaults are kept (and the file says so).
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .constants import TOUCH_CLASSES, TRAINING_PART
from .errors import ConfigError, ModelFileError
from .jsonfile import check_file_header, read_json_file, write_json_atomic
from .synthetic import SyntheticSkin
from .synthetic_parameters import POPULATION, PopulationParameters, TouchBehaviour, ParticipantProfile
from .sensation import segment

FORMAT = "touch-emotion/simulated-participants"
VERSION = 1
#: Participants needed in the recordings to estimate between-participant spreads.
MIN_GROUPS: int = 3
#: Touches simulated per class and round when fitting.
FIT_TOUCHES: int = 80


def _phi(z: float) -> float:
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


def robust_log_sigma(v) -> float:
    """1.4826 x the median absolute deviation of ``log(v)`` (a log-normal sigma robust to outliers)."""
    lv = np.log(np.asarray(v, dtype=float))
    return float(1.4826 * np.median(np.abs(lv - np.median(lv))))


def tail_excess(observed: float, sigma: float, factor: float) -> float:
    """Observed share beyond ``factor`` x median minus the log-normal core's tail probability (>= 0)."""
    predicted = _phi(-abs(math.log(factor)) / sigma) if sigma > 0 else 0.0
    return max(0.0, float(observed) - predicted)


def touch_statistics(labels, pressure, duration, touch) -> dict[str, dict]:
    """Per class statistics of labelled contacts.

    Args:
        labels: shape ``(M,)`` class of each contact (the touch's label).
        pressure, duration: shape ``(M,)`` the contacts' features (raw scale units, s).
        touch: shape ``(M,)`` id of the touch each contact belongs to (contacts in time order).

    Returns ``{class: {...}}`` with ``touches``, ``contacts``, ``contacts_per_touch``,
    ``split_share``, ``contacts_per_split_touch``, ``median_pressure``, ``median_duration``,
    ``log_sigma_pressure``, ``log_sigma_duration`` (single-contact touches), ``cv_pressure``,
    ``cv_duration`` (all contacts), ``too_hard_share``, ``too_soft_share``, ``partial_share``.
    Touches without contact are not seen here (count them where the windows are known).
    """
    labels, touch = np.asarray(labels).astype(str), np.asarray(touch)
    pressure, duration = np.asarray(pressure, dtype=float), np.asarray(duration, dtype=float)
    out: dict[str, dict] = {}
    for c in sorted(
        set(labels.tolist()),
        key=lambda x: (x not in TOUCH_CLASSES, TOUCH_CLASSES.index(x) if x in TOUCH_CLASSES else 0, x),
    ):
        m = labels == c
        ids, counts = np.unique(touch[m], return_counts=True)
        single = np.isin(touch, ids[counts == 1]) & m
        p1, d1 = pressure[single], duration[single]
        row = {
            "touches": int(len(ids)),
            "contacts": int(m.sum()),
            "contacts_per_touch": float(counts.mean()),
            "split_share": float(np.mean(counts > 1)),
            "contacts_per_split_touch": float(counts[counts > 1].mean()) if np.any(counts > 1) else 2.0,
            "cv_pressure": float(np.std(pressure[m], ddof=1) / np.mean(pressure[m])) if m.sum() > 1 else 0.0,
            "cv_duration": float(np.std(duration[m], ddof=1) / np.mean(duration[m])) if m.sum() > 1 else 0.0,
        }
        if len(p1) >= 2:
            sp, sd = robust_log_sigma(p1), robust_log_sigma(d1)
            mp, md = float(np.median(p1)), float(np.median(d1))
            row.update(
                {
                    "median_pressure": mp,
                    "median_duration": md,
                    "log_sigma_pressure": sp,
                    "log_sigma_duration": sd,
                    "too_hard_share": tail_excess(float(np.mean(p1 > 2 * mp)), sp, 2.0),
                    "too_soft_share": tail_excess(float(np.mean(p1 < 0.5 * mp)), sp, 0.5),
                    "partial_share": tail_excess(float(np.mean(d1 < 0.5 * md)), sd, 0.5),
                }
            )
        out[c] = row
    return out


# --- the file --------------------------------------------------------------------------------------


def population_to_dict(pop: PopulationParameters, **extra) -> dict:
    d = asdict(pop)
    d["behaviour"] = {c: asdict(b) for c, b in pop.behaviour.items()}
    d["lift_s"] = list(pop.lift_s)
    return {"format": FORMAT, "version": VERSION, "population": d, **extra}


def population_from_dict(data, source: str = "simulated-participants file") -> PopulationParameters:
    def bad(why: str) -> ModelFileError:
        return ModelFileError(f"{source}: {why}")

    check_file_header(data, FORMAT, VERSION, "simulated-participants file", bad)
    p = data.get("population")
    if not isinstance(p, dict):
        raise bad("no 'population' object")
    try:
        behaviour = {}
        for c, b in (p.get("behaviour") or {}).items():
            if c not in TOUCH_CLASSES:
                raise bad(f"unknown touch class {c!r}")
            behaviour[c] = TouchBehaviour(**{k: float(v) for k, v in b.items()})
        missing = [c for c in TOUCH_CLASSES if c not in behaviour]
        if missing:
            raise bad(f"no behaviour for class {missing[0]!r}")
        scalars = {
            k: float(p[k])
            for k in (
                "gain_spread",
                "tempo_spread",
                "footprint_spread",
                "part_preference",
                "drift_gain_sd",
                "drift_tempo_sd",
            )
        }
        lift = tuple(float(x) for x in p.get("lift_s", POPULATION.lift_s))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise bad(f"invalid field ({type(exc).__name__}: {exc})") from None
    values = [*scalars.values(), *lift] + [v for b in behaviour.values() for v in asdict(b).values()]
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise bad("every spread, rate and scale must be a finite number >= 0")
    for c, b in behaviour.items():
        if b.amplitude_scale <= 0 or b.press_scale <= 0:
            raise bad(f"class {c!r}: amplitude and press-time scales must be > 0")
        if max(b.split_share, b.too_hard + b.too_soft, b.partial, scalars["part_preference"]) > 1:
            raise bad(f"class {c!r}: a rate is above 1")
    if len(lift) != 2 or lift[0] > lift[1]:
        raise bad("lift_s must be a range [low, high]")
    return PopulationParameters(**scalars, behaviour=behaviour, lift_s=lift)


def save_population(pop: PopulationParameters, path, **extra) -> None:
    """Write the simulated-participants file (atomically: a temporary file renamed over it)."""
    try:
        write_json_atomic(path, population_to_dict(pop, **extra))
    except OSError as exc:
        raise ConfigError(f"cannot write simulated-participants file {path}: {exc.strerror or exc}") from None


def load_population(path) -> PopulationParameters:
    """Read a simulated-participants file; any problem is a one-line ``ModelFileError``."""
    path = Path(path)
    data = read_json_file(path, "simulated-participants file")
    return population_from_dict(data, str(path))


# --- fitting ---------------------------------------------------------------------------------------


def simulate_touches(
    pop: PopulationParameters, touch: str, n: int, seed: int, part: str = TRAINING_PART, with_variants: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` touches of the population's median participant on ``part``, segmented by the default
    sensation stage. Returns ``(pressure, duration, touch_index)`` of the contacts found.

    ``with_variants``: also play the split / too hard / too soft / partial touches at their rates
    (as a session does); otherwise every touch is one plain press (what the fit calibrates).
    """
    rng = np.random.default_rng([seed, TOUCH_CLASSES.index(touch)])
    who = ParticipantProfile(behaviour=dict(pop.behaviour))
    skin = SyntheticSkin(part, rng, who)
    b = pop.behaviour[touch]
    chunks, windows, frame = [], [], 0
    for _ in range(n):
        gap = skin.idle(int(round(rng.uniform(0.3, 0.9) * skin.params.rate_hz)))
        kwargs: dict[str, Any] = {}
        if with_variants:
            u = rng.random()
            if u < b.too_hard:
                kwargs["amplitude_factor"] = rng.uniform(2.0, 3.0)
            elif u < b.too_hard + b.too_soft:
                kwargs["amplitude_factor"] = 1.0 / rng.uniform(2.0, 3.0)
            if rng.random() < b.partial:
                kwargs["press_factor"] = rng.uniform(0.25, 0.5)
            if rng.random() < b.split_share:
                kwargs["pieces"] = 2 + int(rng.poisson(max(b.contacts_per_split - 2.0, 0.0)))
                kwargs["lift_s"] = pop.lift_s
        chunk = skin.touch(touch, **kwargs)
        chunks += [gap, chunk]
        frame += len(gap)
        windows.append((frame, frame + len(chunk)))
        frame += len(chunk)
    frames = np.concatenate(chunks)
    contacts = segment(frames, np.arange(len(frames)) / skin.params.rate_hz, part)
    starts = np.array([w[0] for w in windows])
    idx = np.searchsorted(starts, [c.seq_start for c in contacts], side="right") - 1
    return (np.array([c.pressure for c in contacts]), np.array([c.duration for c in contacts]), idx)


def fit_population(
    stats: dict[str, dict],
    *,
    base: PopulationParameters = POPULATION,
    part: str = TRAINING_PART,
    groups: dict[str, dict[str, tuple[float, float]]] | None = None,
    iterations: int = 3,
    seed: int = 0,
) -> tuple[PopulationParameters, dict]:
    """A population whose median participant's touches have the measured per-class statistics.

    Args:
        stats: ``touch_statistics`` of the recordings (every class of ``TOUCH_CLASSES`` needs at
            least 2 single-contact touches).
        base: population supplying what the recordings do not measure.
        part: skin part the touches are simulated on (the recording's).
        groups: optional ``{participant: {class: (mean log pressure, mean log duration)}}``; with
            at least ``MIN_GROUPS`` participants the between-participant gain / tempo spreads are
            estimated from them.
        iterations: simulation rounds.
    Returns the population and a report (targets, the last round's simulated statistics, notes).
    """
    missing = [c for c in TOUCH_CLASSES if "median_pressure" not in stats.get(c, {})]
    if missing:
        raise ConfigError(
            f"the recordings hold fewer than 2 single-contact touches of {missing[0]!r}; "
            "cannot fit simulated participants"
        )
    behaviour = {
        c: replace(
            base.behaviour[c],
            split_share=stats[c]["split_share"],
            contacts_per_split=max(2.0, stats[c]["contacts_per_split_touch"]),
            too_hard=stats[c]["too_hard_share"],
            too_soft=stats[c]["too_soft_share"],
            partial=stats[c]["partial_share"],
        )
        for c in TOUCH_CLASSES
    }
    pop = replace(base, behaviour=behaviour)
    simulated = {}
    for r in range(iterations):
        new = {}
        for c in TOUCH_CLASSES:
            b, s = pop.behaviour[c], stats[c]
            p, d, idx = simulate_touches(pop, c, FIT_TOUCHES, seed + r, part)
            if len(p) < 2:
                raise ConfigError(f"no {c!r} contact found when simulating the fitted participant on {part}")
            sim = {
                "median_pressure": float(np.median(p)),
                "median_duration": float(np.median(d)),
                "log_sigma_pressure": robust_log_sigma(p),
                "log_sigma_duration": robust_log_sigma(d),
            }
            simulated[c] = sim
            # what the simulation adds to the generator's own spread (footprint, position, noise)
            extra_p = max(sim["log_sigma_pressure"] ** 2 - b.amplitude_spread**2, 0.0)
            extra_d = max(sim["log_sigma_duration"] ** 2 - b.press_spread**2, 0.0)
            new[c] = replace(
                b,
                amplitude_scale=b.amplitude_scale * s["median_pressure"] / sim["median_pressure"],
                press_scale=b.press_scale * s["median_duration"] / sim["median_duration"],
                amplitude_spread=math.sqrt(max(s["log_sigma_pressure"] ** 2 - extra_p, 0.01**2)),
                press_spread=math.sqrt(max(s["log_sigma_duration"] ** 2 - extra_d, 0.01**2)),
            )
        pop = replace(pop, behaviour=new)
    notes = []
    if groups and len(groups) >= MIN_GROUPS:
        spreads = []
        for k in (0, 1):
            per_class = []
            for c in TOUCH_CLASSES:
                vals = np.array([g[c][k] for g in groups.values() if c in g])
                if len(vals) >= MIN_GROUPS:
                    per_class.append(vals - vals.mean())
            resid = np.concatenate(per_class) if per_class else np.zeros(1)
            spreads.append(float(np.sqrt(np.mean(resid**2))))
        pop = replace(pop, gain_spread=spreads[0], tempo_spread=spreads[1])
        notes.append(
            f"between-participant gain / tempo spreads from {len(groups)} participants' mean log "
            "pressure / duration per class (sampling noise not removed: an upper bound)"
        )
    else:
        notes.append(
            f"between-participant spreads, footprint, preferred part and drift: the defaults "
            f"(the recordings hold {len(groups or {})} participant(s); {MIN_GROUPS} needed)"
        )
    return pop, {"targets": stats, "simulated_last_round": simulated, "notes": notes, "part": part}
