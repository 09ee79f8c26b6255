"""The synthetic iCub skin: raw ``*_comp`` frames for the four touch types, and the ten data sets.

THESE DATA ARE SYNTHETIC. The paper's iCub recordings are not public; this generator is their
documented stand-in. It produces what a ``/icub/skin/<part>_comp`` port would stream (float32
vectors of the port length, 0 = no touch .. 255, 50 Hz, thermal pads and absent triangle slots at 0)
from a small physical model:

- a touch is a footprint on the part's taxel layout (``perception.layout``): a disc of radius R
  with a soft edge (logistic fall-off of width ``edge``), centred on a random point of the skin;
  a caress moves the footprint across the skin at a constant speed (reflecting at the part's edges);
- its pressure profile over time is a raised-cosine rise, a plateau with a slow tremor and a
  raised-cosine release; press time, amplitude and footprint size are log-normal per touch;
- the amplitude is scaled by a per-participant gain (``ParticipantProfile``) and a per-part gain
  (skin thickness / sensitivity differ between parts), durations by a per-participant tempo;
- every taxel gets Gaussian sensor noise and a slow residual baseline drift (a sinusoid of random
  phase and period, what skinManager's compensation leaves behind), then the value is clipped to
  0..255 and quantised to 8 bits.

Calibration (how the table below was chosen): the paper (Fig. 4/5 and the confusion matrices of
III-A) says that duration separates caress (long) and pinch (short) but not hard from soft (equal
press times), that pressure separates hard and pinch best (pinch concentrates a high pressure on
few taxels, hard is high on a broad footprint) while soft and caress overlap (both light), and
that both features together are best. The amplitudes, radii and press times below were set so
that the features our own sensation stage extracts (``perception.sensation``, default parameters)
reproduce those qualitative relations, and then adjusted by hand until the simulated experiment
(``touch-emotion experiment``) gives both > pressure > duration at threshold 0.99 with accuracy
rising with the threshold. The per-part gains make the test sets (other parts) differ from the
training sets (left upper arm), as in the paper, which is what keeps accuracy below 100 %.
Nothing here is fitted to real iCub data.

Public API: ``ParticipantProfile`` (``.sample(rng)``), ``touch_frames``, ``idle_frames``,
``SyntheticSkin`` (a continuous stream with continuous drift), ``DATASETS`` / ``make_dataset`` /
``dataset_contacts`` / ``training_set`` / ``testing_set``.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from .constants import COMP_FULL_SCALE, PAPER_FEATURES, SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES, TRAINING_PART
from .errors import ConfigError
from .events import Contact
from .layout import part_size, taxel_layout


# ================================================================================================
# THE parameter table (every number of the generator is here)
# ================================================================================================
@dataclass(frozen=True)
class TouchType:
    """Physical description of one touch type (all spreads are log-normal sigmas).

    amplitude: median peak value at the footprint's centre, raw ``*_comp`` units at gain 1.
    radius_mm: median footprint plateau radius, layout units (about mm).
    edge_mm: width of the footprint's soft edge.
    press_s: median press time from the start of the rise to the end of the release, s.
    rise_s, fall_s: raised-cosine rise and release times, s (capped at a third of the press).
    speed_mm_s: speed of the footprint across the skin (caress), 0 = static.
    tremor: relative amplitude of the slow pressure tremor on the plateau.
    """

    amplitude: float
    amplitude_spread: float
    radius_mm: float
    radius_spread: float
    edge_mm: float
    press_s: float
    press_spread: float
    rise_s: float
    fall_s: float
    speed_mm_s: float = 0.0
    tremor: float = 0.05


@dataclass(frozen=True)
class SyntheticParameters:
    """Every parameter of the synthetic skin, in one place (see the module docstring)."""

    #: the four touch types (paper Fig. 3): hard/soft differ in amplitude only, caress is long and
    #: moving, pinch is small, strong and short
    touch: dict = field(default_factory=lambda: {
        "hard": TouchType(amplitude=95.0, amplitude_spread=0.25, radius_mm=9.0, radius_spread=0.15, edge_mm=2.5,
                          press_s=0.80, press_spread=0.30, rise_s=0.12, fall_s=0.15, tremor=0.05),
        "soft": TouchType(amplitude=50.0, amplitude_spread=0.20, radius_mm=9.0, radius_spread=0.15, edge_mm=2.5,
                          press_s=0.80, press_spread=0.30, rise_s=0.12, fall_s=0.15, tremor=0.05),
        "caress": TouchType(amplitude=36.0, amplitude_spread=0.20, radius_mm=8.0, radius_spread=0.15, edge_mm=2.5,
                            press_s=2.40, press_spread=0.25, rise_s=0.25, fall_s=0.25, speed_mm_s=35.0, tremor=0.08),
        "pinch": TouchType(amplitude=235.0, amplitude_spread=0.10, radius_mm=4.0, radius_spread=0.15, edge_mm=1.0,
                           press_s=0.30, press_spread=0.25, rise_s=0.05, fall_s=0.05, tremor=0.03),
    })
    #: sensitivity of each part relative to the left upper arm (the training part)
    part_gain: dict = field(default_factory=lambda: {
        "left_upper_arm": 1.00, "right_upper_arm": 0.95, "left_forearm": 1.15, "right_forearm": 1.10,
        "torso": 0.85, "left_hand": 1.20, "right_hand": 1.20,
    })
    participant_gain_spread: float = 0.15  #: log-sigma of a participant's pressure gain
    participant_tempo_spread: float = 0.15  #: log-sigma of a participant's press-time factor
    noise_sd: float = 0.8  #: sensor noise per taxel per frame, raw units
    drift_amplitude: float = 1.5  #: max residual baseline drift, raw units (per taxel uniform 0..max)
    drift_period_s: tuple = (30.0, 180.0)  #: range of drift periods, s
    tremor_hz: tuple = (1.5, 4.0)  #: range of tremor frequencies, Hz
    position_jitter_mm: float = 3.0  #: footprint centre = a random taxel + this uniform jitter
    rate_hz: float = SKIN_RATE_HZ  #: frame rate of the ports
    lead_in_s: float = 0.2  #: idle time before a touch in ``touch_frames``
    lead_out_s: float = 0.2  #: idle time after the release in ``touch_frames``
    touches_per_class: int = 25  #: touches of each type in one data set
    gap_s: tuple = (0.3, 0.9)  #: idle gap between touches in a data set, s


PARAMETERS = SyntheticParameters()

#: the ten data sets (paper II-B): name -> (role, part, seed). Training on the left upper arm,
#: testing on other parts (the paper: "arms and torso"; its Fig. 5 shows the right forearm).
DATASETS: dict[str, tuple[str, str, int]] = {
    **{f"train{i}": ("train", TRAINING_PART, 1000 + i) for i in range(1, 6)},
    "test1": ("test", "right_forearm", 2001),
    "test2": ("test", "left_forearm", 2002),
    "test3": ("test", "right_upper_arm", 2003),
    "test4": ("test", "torso", 2004),
    "test5": ("test", "right_forearm", 2005),
}
TRAINING_SETS = tuple(n for n, v in DATASETS.items() if v[0] == "train")
TEST_SETS = tuple(n for n, v in DATASETS.items() if v[0] == "test")


# ================================================================================================
@dataclass(frozen=True)
class TouchBehaviour:
    """How one participant's touches of one class vary from touch to touch (``POPULATION``).

    amplitude_spread, press_spread: per-touch log-normal sigmas of the amplitude and press time
        (replace the table's ``TouchType`` spreads).
    split_share: probability that a touch is played as several presses with short lifts between
        them (found as several contacts); contacts_per_split: mean number of presses then (>= 2).
    too_hard, too_soft: probability that a touch is pressed 2-3x harder / 2-3x softer than drawn.
    partial: probability that a touch stops early (press time x 0.25-0.5).
    amplitude_scale, press_scale: multiply the table's median amplitude / press time of the class
        (1 = the table; a participant model fitted from recordings sets them).
    """

    amplitude_spread: float
    press_spread: float
    split_share: float = 0.0
    contacts_per_split: float = 2.0
    too_hard: float = 0.0
    too_soft: float = 0.0
    partial: float = 0.0
    amplitude_scale: float = 1.0
    press_scale: float = 1.0


@dataclass(frozen=True)
class ParticipantProfile:
    """A simulated participant: how hard, how long, how wide and where they touch.

    Attributes:
        gain: multiplies every touch's amplitude (1 = the table's median participant).
        tempo: multiplies every press time (and, in sessions, the gaps between touches).
        pseudonym: label for metadata (never a real name).
        footprint: multiplies every footprint radius (hand / finger size).
        preferred_part: the part this participant touches most (None: no preference).
        part_preference: probability that a touch goes to ``preferred_part`` (else uniform).
        drift_gain, drift_tempo: change of log gain / log tempo over the first 100 trials of a
            session, linear, constant after (``at_trial``): a participant getting firmer or slower.
        behaviour: per touch class, how touches vary (``TouchBehaviour``); None: the table's
            spreads, no split, hard/soft or partial touches (the synthetic data sets' participants).

    The defaults leave every draw of ``SyntheticSkin.touch`` as it was before the fields existed,
    so the ten data sets keep their definition.
    """

    gain: float = 1.0
    tempo: float = 1.0
    pseudonym: str = "P-median"
    footprint: float = 1.0
    preferred_part: str | None = None
    part_preference: float = 0.0
    drift_gain: float = 0.0
    drift_tempo: float = 0.0
    behaviour: dict | None = field(default=None, hash=False, compare=False)

    @classmethod
    def sample(cls, rng: np.random.Generator, params: SyntheticParameters = PARAMETERS) -> "ParticipantProfile":
        """A data-set participant: gain and tempo only (the definition the ten data sets use)."""
        gain = float(np.exp(params.participant_gain_spread * rng.standard_normal()))
        tempo = float(np.exp(params.participant_tempo_spread * rng.standard_normal()))
        return cls(gain=gain, tempo=tempo, pseudonym=f"P-{int(rng.integers(0, 16**6)):06x}")

    def at_trial(self, trial: int) -> "ParticipantProfile":
        """This participant at trial ``trial`` (1-based) of a session: gain and tempo drifted."""
        if not (self.drift_gain or self.drift_tempo):
            return self
        # linear over the first 100 trials, then constant: the Epi blocks that measure the drift
        # hold 100 touches, and a linear drift extrapolated further would grow without bound
        k = min(max(int(trial), 1) - 1, 100) / 100.0
        return replace(self, gain=self.gain * float(np.exp(self.drift_gain * k)),
                       tempo=self.tempo * float(np.exp(self.drift_tempo * k)))

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("gain", "tempo", "pseudonym", "footprint", "preferred_part",
                                           "part_preference", "drift_gain", "drift_tempo")}
        return d


# ================================================================================================
# the population of simulated session participants
# ================================================================================================
#: Spreads of real touches, from ``scripts/epi_touch_spreads.py`` on the Epi head touch set
#: (``../shared/data/epi-touch``, default mapping press/pat/stroke/pick -> hard/soft/caress/pinch),
#: rounded to 3 decimals; a test recomputes them when the set is present. Per class:
#: (log-sigma of pressure, log-sigma of duration of single-contact touches (robust, 1.4826 x MAD),
#: share of touches split into several contacts, mean contacts of a split touch, share pressed
#: > 2x harder / < 0.5x softer / lasting < 0.5x the class median beyond the log-normal core).
EPI_TOUCH_SPREADS: dict[str, tuple[float, ...]] = {
    "hard": (0.427, 0.110, 0.010, 2.000, 0.000, 0.039, 0.000),
    "soft": (0.204, 0.135, 0.510, 2.255, 0.000, 0.000, 0.000),
    "caress": (0.165, 0.182, 0.010, 2.000, 0.000, 0.000, 0.000),
    "pinch": (0.250, 0.335, 0.400, 3.150, 0.000, 0.000, 0.000),
}
#: Drift over one class block of 100 touches in the Epi set: SD of the change of the mean log
#: pressure / log duration from its first to its second half, sampling noise removed.
EPI_DRIFT_HALF_BLOCK: tuple[float, float] = (0.098, 0.168)


@dataclass(frozen=True)
class PopulationParameters:
    """The population simulated session participants are drawn from (``sample``).

    Every number is either measured on real touches (``EPI_TOUCH_SPREADS``) or an assumption
    stated here; docs/PERCEPTION.md gives the table with sources.

    gain_spread, tempo_spread: log-sigma between participants of the force gain and tempo
        (the synthetic table's hand-set 0.15: the Epi set has no participant labels).
    footprint_spread: log-sigma between participants of the footprint radius (assumed 0.10).
    part_preference: probability a touch goes to the participant's preferred part (assumed 0.5;
        the preferred part is uniform among the touchable parts).
    drift_gain_sd, drift_tempo_sd: SD between participants of the change of log gain / log tempo
        per 100 trials; from the Epi half-block drift (a linear drift changes the half means by
        half its change over the block, so x 2).
    behaviour: per class ``TouchBehaviour`` from ``EPI_TOUCH_SPREADS``.
    lift_s: range of the lift between the presses of a split touch, s (assumed 0.06-0.16).
    """

    gain_spread: float = PARAMETERS.participant_gain_spread
    tempo_spread: float = PARAMETERS.participant_tempo_spread
    footprint_spread: float = 0.10
    part_preference: float = 0.5
    drift_gain_sd: float = 2 * EPI_DRIFT_HALF_BLOCK[0]
    drift_tempo_sd: float = 2 * EPI_DRIFT_HALF_BLOCK[1]
    behaviour: dict = field(default_factory=lambda: {
        c: TouchBehaviour(*v) for c, v in EPI_TOUCH_SPREADS.items()}, hash=False)
    lift_s: tuple = (0.06, 0.16)

    def sample(self, rng: np.random.Generator, parts=None) -> ParticipantProfile:
        """One participant; ``parts``: the touchable parts (the preferred one is drawn among them)."""
        z = rng.standard_normal(5)
        parts = tuple(parts) if parts else ()
        preferred = parts[int(rng.integers(len(parts)))] if parts else None
        return ParticipantProfile(
            gain=float(np.exp(self.gain_spread * z[0])), tempo=float(np.exp(self.tempo_spread * z[1])),
            pseudonym=f"P-{int(rng.integers(0, 16**6)):06x}", footprint=float(np.exp(self.footprint_spread * z[2])),
            preferred_part=preferred, part_preference=self.part_preference if preferred else 0.0,
            drift_gain=float(self.drift_gain_sd * z[3]), drift_tempo=float(self.drift_tempo_sd * z[4]),
            behaviour=dict(self.behaviour))


POPULATION = PopulationParameters()


def _check(touch: str | None, part: str) -> None:
    # an iCub part, or any tactile array registered with perception.layout.register_layout
    if part_size(part) is None:
        raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)} "
                          "(or an array registered with perception.layout.register_layout)")
    if touch is not None and touch not in TOUCH_CLASSES:
        raise ConfigError(f"unknown touch type {touch!r}; known: {', '.join(TOUCH_CLASSES)}")


def _raised_cosine(x: np.ndarray) -> np.ndarray:
    """0 -> 0, 1 -> 1, smooth; clipped outside."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


class SyntheticSkin:
    """A continuous synthetic stream of one part: touches and idle periods with continuous drift.

    Args:
        part: skin part name.
        rng: random generator (all randomness comes from it).
        participant: the participant touching (default: the median participant).
        params: the parameter table.

    ``touch(kind)`` and ``idle(n_frames)`` return float32 frames ``(T, n)`` and advance the stream's
    clock (``frames_emitted``); drift continues across calls.
    """

    def __init__(self, part: str, rng: np.random.Generator, participant: ParticipantProfile | None = None,
                 params: SyntheticParameters = PARAMETERS) -> None:
        _check(None, part)
        self.part = part
        self.rng = rng
        self.participant = participant or ParticipantProfile()
        self.params = params
        layout = taxel_layout(part)
        self.n = layout.size
        self.idx = np.flatnonzero(layout.taxel)
        self.pos = layout.positions[self.idx].astype(np.float64)
        self.lo, self.hi = self.pos.min(axis=0), self.pos.max(axis=0)
        m = len(self.idx)
        self._drift_amp = rng.uniform(0.0, params.drift_amplitude, m).astype(np.float32)
        self._drift_w = 2 * np.pi / rng.uniform(*params.drift_period_s, m)
        self._drift_phase = rng.uniform(0, 2 * np.pi, m)
        self.frames_emitted = 0

    # -- building blocks -------------------------------------------------------------------------
    def _finish(self, clean: np.ndarray) -> np.ndarray:
        """Add drift + noise to (T, m) clean taxel values, quantise, scatter into (T, n) float32."""
        t_frames = len(clean)
        tt = (self.frames_emitted + np.arange(t_frames))[:, None] / self.params.rate_hz
        # float32 is plenty for values quantised to 8 bits, and twice as fast
        noisy = np.sin((self._drift_w * tt + self._drift_phase).astype(np.float32))
        noisy *= self._drift_amp
        noisy += clean
        noisy += self.rng.standard_normal(clean.shape, dtype=np.float32) * np.float32(self.params.noise_sd)
        np.rint(noisy, out=noisy)
        np.clip(noisy, 0.0, COMP_FULL_SCALE, out=noisy)
        noisy += 0.0  # rint/clip leave -0.0 where noise rounded to zero; a port sends +0.0
        out = np.zeros((t_frames, self.n), dtype=np.float32)
        out[:, self.idx] = noisy
        self.frames_emitted += t_frames
        return out

    def idle(self, n_frames: int) -> np.ndarray:
        """``n_frames`` frames without touch (noise + residual drift), shape ``(n_frames, n)``."""
        if n_frames < 0:
            raise ConfigError(f"n_frames must be >= 0, got {n_frames}")
        return self._finish(np.zeros((int(n_frames), len(self.idx)), dtype=np.float32))

    def touch(self, kind: str, lead_in_s: float | None = None, lead_out_s: float | None = None, *,
              amplitude_factor: float = 1.0, press_factor: float = 1.0, pieces: int = 1,
              lift_s: tuple = (0.06, 0.16)) -> np.ndarray:
        """One touch of type ``kind`` from just before onset to just after release, ``(T, n)``.

        ``amplitude_factor`` / ``press_factor`` scale this touch's drawn amplitude / press time
        (a touch pressed too hard, one that stops early); ``pieces`` > 1 plays the press time as
        that many presses (random shares) with lifts of ``lift_s`` (uniform range, s) between them.
        The participant's ``behaviour`` (if any) replaces the table's per-touch spreads.
        """
        _check(kind, self.part)
        p, tt, rng = self.params, self.params.touch[kind], self.rng
        who = self.participant
        behaviour = who.behaviour.get(kind) if who.behaviour else None
        amp_spread = behaviour.amplitude_spread if behaviour else tt.amplitude_spread
        press_spread = behaviour.press_spread if behaviour else tt.press_spread
        gain = p.part_gain.get(self.part, 1.0) * who.gain
        amp = tt.amplitude * gain * np.exp(amp_spread * rng.standard_normal()) * amplitude_factor
        radius = tt.radius_mm * np.exp(tt.radius_spread * rng.standard_normal()) * who.footprint
        press = tt.press_s * who.tempo * np.exp(press_spread * rng.standard_normal()) * press_factor
        lead_in = p.lead_in_s if lead_in_s is None else lead_in_s
        lead_out = p.lead_out_s if lead_out_s is None else lead_out_s
        if behaviour is not None:
            amp, press = amp * behaviour.amplitude_scale, press * behaviour.press_scale
        if pieces > 1:
            # presses of at least 0.08 s each (a shorter one would be below the contact minimum)
            shares = 0.08 * pieces / max(press, 0.08 * pieces) + rng.dirichlet(np.ones(pieces))
            durations = shares / shares.sum() * max(press, 0.08 * pieces)
            lifts = rng.uniform(*lift_s, pieces - 1)
            press = float(durations.sum() + lifts.sum())
        n_in, n_press, n_out = (int(round(s * p.rate_hz)) for s in (lead_in, press, lead_out))
        n_press = max(n_press, 2)
        tau = (np.arange(n_press) + 0.5) / p.rate_hz  # time since the start of the press
        if pieces > 1:
            profile = np.zeros(n_press)
            start = 0.0
            for k, dur in enumerate(durations):
                local = tau - start
                rise, fall = min(tt.rise_s, dur / 3), min(tt.fall_s, dur / 3)
                inside = (local >= 0) & (local < dur)
                profile[inside] = np.minimum(_raised_cosine(local[inside] / rise),
                                             _raised_cosine((dur - local[inside]) / fall))
                start += dur + (lifts[k] if k < len(lifts) else 0.0)
        else:
            rise, fall = min(tt.rise_s, press / 3), min(tt.fall_s, press / 3)
            profile = np.minimum(_raised_cosine(tau / rise), _raised_cosine((press - tau) / fall))
        f = rng.uniform(*p.tremor_hz)
        profile = profile * (1 + tt.tremor * np.sin(2 * np.pi * f * tau + rng.uniform(0, 2 * np.pi)))
        centre0 = self.pos[rng.integers(len(self.pos))] + rng.uniform(-p.position_jitter_mm, p.position_jitter_mm, 2)
        centres = centre0[None, :]  # a static footprint: one row, broadcast over the frames
        if tt.speed_mm_s > 0:
            angle = rng.uniform(-0.4, 0.4) + (np.pi if rng.random() < 0.5 else 0.0)
            path = centre0 + tau[:, None] * tt.speed_mm_s * np.array([np.cos(angle), np.sin(angle)])
            span = np.maximum(self.hi - self.lo, 1e-6)
            rel = np.mod(path - self.lo, 2 * span)  # reflect at the part's edges
            centres = self.lo + np.where(rel > span, 2 * span - rel, rel)
        diff = self.pos[None, :, :] - centres[:, None, :]
        d = np.sqrt(np.einsum("tmi,tmi->tm", diff, diff))  # (T or 1, m) distance to the footprint centre
        footprint = 1.0 / (1.0 + np.exp(np.clip((d - radius) / tt.edge_mm, -50, 50)))
        clean = np.zeros((n_in + n_press + n_out, len(self.idx)), dtype=np.float32)
        clean[n_in:n_in + n_press] = amp * profile[:, None] * footprint
        return self._finish(clean)


def touch_frames(touch: str, part: str, rng: np.random.Generator, participant: ParticipantProfile | None = None,
                 params: SyntheticParameters = PARAMETERS) -> np.ndarray:
    """One touch on ``part``: float32 ``(T, n)`` ``*_comp`` frames at 50 Hz, from just before onset
    (``lead_in_s`` idle) to just after release (``lead_out_s`` idle)."""
    return SyntheticSkin(part, rng, participant, params).touch(touch)


def idle_frames(part: str, n_frames: int, rng: np.random.Generator, participant: ParticipantProfile | None = None,
                params: SyntheticParameters = PARAMETERS) -> np.ndarray:
    """``n_frames`` frames of ``part`` without touch (noise + residual drift), float32 ``(n_frames, n)``."""
    return SyntheticSkin(part, rng, participant, params).idle(n_frames)


# ================================================================================================
# the ten data sets
# ================================================================================================
@dataclass(frozen=True, eq=False)
class SyntheticDataset:
    """One synthetic recording session (one participant, one part, every touch type).

    Attributes:
        name, role ("train" / "test"), part, seed, participant.
        frames: shape ``(T, n)`` float32 ``*_comp`` values.
        t: shape ``(T,)`` source time, s (frame k at k / rate).
        touches: list of ``(label, first_frame, end_frame)`` (end exclusive) of each touch window.
    """

    name: str
    role: str
    part: str
    seed: int
    participant: ParticipantProfile
    frames: np.ndarray
    t: np.ndarray
    touches: list


def make_dataset(name: str, params: SyntheticParameters = PARAMETERS) -> SyntheticDataset:
    """Generate data set ``name`` (a key of ``DATASETS``); deterministic from its seed."""
    if name not in DATASETS:
        raise ConfigError(f"unknown synthetic data set {name!r}; known: {', '.join(DATASETS)}")
    role, part, seed = DATASETS[name]
    rng = np.random.default_rng(seed)
    participant = ParticipantProfile.sample(rng, params)
    frames, t, touches = labelled_stream(part, rng, participant, params)
    return SyntheticDataset(name, role, part, seed, participant, frames, t, touches)


def labelled_stream(part: str, rng: np.random.Generator, participant: ParticipantProfile | None = None,
                    params: SyntheticParameters = PARAMETERS) -> tuple[np.ndarray, np.ndarray, list]:
    """``params.touches_per_class`` touches of every type in random order on ``part``, an idle gap
    before each: the recording behind a data set, on any layout (an iCub part or an array registered
    with ``perception.layout.register_layout``) at ``params.rate_hz``.

    Returns:
        frames: ``(T, n)`` float32 values 0..255; t: ``(T,)`` s (frame k at k / rate);
        touches: ``(label, first_frame, end_frame)`` of each touch window (end exclusive).
    """
    skin = SyntheticSkin(part, rng, participant, params)
    order = rng.permutation(np.repeat(np.arange(len(TOUCH_CLASSES)), params.touches_per_class))
    chunks, touches, frame = [], [], 0
    for k in order:
        gap = skin.idle(int(round(rng.uniform(*params.gap_s) * params.rate_hz)))
        chunk = skin.touch(TOUCH_CLASSES[k])
        chunks += [gap, chunk]
        frame += len(gap)
        touches.append((TOUCH_CLASSES[k], frame, frame + len(chunk)))
        frame += len(chunk)
    frames = np.concatenate(chunks)
    return frames, np.arange(len(frames)) / params.rate_hz, touches


@dataclass(frozen=True, eq=False)
class LabelledContacts:
    """Contacts found by the sensation stage in synthetic data, with their touch labels.

    Attributes:
        contacts: the ``Contact`` objects kept (one per touch window).
        labels: shape ``(N,)`` class names.
        X: shape ``(N, 2)`` features in ``constants.PAPER_FEATURES`` order (pressure, duration); the
            contacts carry the others (``constants.FEATURES``).
        source: shape ``(N,)`` data set name of each contact.
        missed: touches for which no contact was found.
        extra: contacts beyond the first within one touch window (dropped).
    """

    contacts: list
    labels: np.ndarray
    X: np.ndarray
    source: np.ndarray
    missed: int = 0
    extra: int = 0

    def y(self) -> np.ndarray:
        """Labels as class indices, shape ``(N,)``."""
        return np.array([TOUCH_CLASSES.index(c) for c in self.labels], dtype=np.int64)

    def features(self, names) -> np.ndarray:
        cols = [PAPER_FEATURES.index(n) for n in names]
        return self.X[:, cols]


def label_contacts(contacts: list[Contact], touches: list, name: str = "") -> LabelledContacts:
    """Assign each contact to the touch window holding its first frame (frame index = ``seq_start``)."""
    starts = np.array([s for _, s, _ in touches])
    kept, labels, seen = [], [], set()
    extra = 0
    for c in contacts:
        w = int(np.searchsorted(starts, c.seq_start, side="right")) - 1
        if w < 0 or c.seq_start >= touches[w][2]:
            extra += 1
            continue
        if w in seen:
            extra += 1
            continue
        seen.add(w)
        kept.append(c)
        labels.append(touches[w][0])
    X = np.array([c.features(PAPER_FEATURES) for c in kept]).reshape(-1, len(PAPER_FEATURES))
    return LabelledContacts(kept, np.array(labels), X, np.array([name] * len(kept)), len(touches) - len(seen), extra)


_CONTACT_FIELDS = ("index", "t_start", "t_end", "seq_start", "seq_end", "pressure", "duration", "peak", "area", "truncated",
                   "area_mm2", "mean_area_mm2", "travel", "speed", "spread", "peaks", "rise_time", "fall_time",
                   "sustain")


def cache_dir() -> Path:
    """Where segmented data sets are cached: ``$TOUCH_EMOTION_CACHE_DIR``, else the user cache."""
    env = os.environ.get("TOUCH_EMOTION_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "touch-emotion"


def _cache_key(name: str) -> str:
    """Changes whenever anything that shapes the data could change (code, numpy)."""
    h = hashlib.sha256(f"{name}|{np.__version__}".encode())
    here = Path(__file__).parent
    for module in ("synthetic.py", "sensation.py", "features.py", "layout.py", "constants.py", "events.py"):
        h.update((here / module).read_bytes())
    return h.hexdigest()[:20]


def _load_cached(path: Path, name: str) -> LabelledContacts | None:
    try:
        with np.load(path, allow_pickle=False) as npz:
            z = {k: npz[k] for k in npz.files}  # each npz[k] access re-reads the archive
        part = str(z["part"])
        columns = {f: z[f].tolist() for f in _CONTACT_FIELDS}
        contacts = [
            Contact(part=part, centroid=z["centroid"][i].copy(), **{f: columns[f][i] for f in _CONTACT_FIELDS})
            for i in range(len(columns["index"]))
        ]
        return LabelledContacts(contacts, z["labels"].astype(str), z["X"], np.array([name] * len(contacts)),
                                int(z["missed"]), int(z["extra"]))
    except (OSError, KeyError, ValueError, TypeError):
        return None  # missing or damaged cache: regenerate


def _save_cached(path: Path, d: LabelledContacts, part: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
        arrays = {f: np.array([getattr(c, f) for c in d.contacts]) for f in _CONTACT_FIELDS}
        np.savez(tmp, part=part, labels=d.labels.astype(str), X=d.X, missed=d.missed, extra=d.extra,
                 centroid=np.array([c.centroid for c in d.contacts]).reshape(-1, 2), **arrays)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache only costs time


@lru_cache(maxsize=None)
def dataset_contacts(name: str) -> LabelledContacts:
    """The labelled contacts of data set ``name`` under the default sensation parameters.

    Generating and segmenting a set takes a fraction of a second; the result is cached in memory
    and on disk (``cache_dir()``, keyed by a hash of the generating code, so it never goes stale).
    """
    from .sensation import segment

    if name not in DATASETS:
        raise ConfigError(f"unknown synthetic data set {name!r}; known: {', '.join(DATASETS)}")
    path = cache_dir() / f"{name}-{_cache_key(name)}.npz"
    cached = _load_cached(path, name)
    if cached is not None:
        return cached
    ds = make_dataset(name)
    contacts = segment(ds.frames, ds.t, ds.part)
    result = label_contacts(contacts, ds.touches, name)
    _save_cached(path, result, ds.part)
    return result


def _concat(names) -> LabelledContacts:
    parts = [dataset_contacts(n) for n in names]
    return LabelledContacts(
        contacts=[c for p in parts for c in p.contacts],
        labels=np.concatenate([p.labels for p in parts]),
        X=np.concatenate([p.X for p in parts]),
        source=np.concatenate([p.source for p in parts]),
        missed=sum(p.missed for p in parts),
        extra=sum(p.extra for p in parts),
    )


def training_set() -> LabelledContacts:
    """The five training sets (left upper arm), pooled."""
    return _concat(TRAINING_SETS)


def testing_set() -> LabelledContacts:
    """The five test sets (other parts), pooled."""
    return _concat(TEST_SETS)
