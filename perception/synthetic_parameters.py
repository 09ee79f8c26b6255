"""The parameter table of the synthetic iCub skin (``perception.synthetic``): every number of the
generator, the ten data sets (paper II-B) and the population of simulated session participants.

THESE DATA ARE SYNTHETIC.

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
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .constants import SKIN_RATE_HZ, TRAINING_PART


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
    touch: dict = field(
        default_factory=lambda: {
            "hard": TouchType(
                amplitude=95.0,
                amplitude_spread=0.25,
                radius_mm=9.0,
                radius_spread=0.15,
                edge_mm=2.5,
                press_s=0.80,
                press_spread=0.30,
                rise_s=0.12,
                fall_s=0.15,
                tremor=0.05,
            ),
            "soft": TouchType(
                amplitude=50.0,
                amplitude_spread=0.20,
                radius_mm=9.0,
                radius_spread=0.15,
                edge_mm=2.5,
                press_s=0.80,
                press_spread=0.30,
                rise_s=0.12,
                fall_s=0.15,
                tremor=0.05,
            ),
            "caress": TouchType(
                amplitude=36.0,
                amplitude_spread=0.20,
                radius_mm=8.0,
                radius_spread=0.15,
                edge_mm=2.5,
                press_s=2.40,
                press_spread=0.25,
                rise_s=0.25,
                fall_s=0.25,
                speed_mm_s=35.0,
                tremor=0.08,
            ),
            "pinch": TouchType(
                amplitude=235.0,
                amplitude_spread=0.10,
                radius_mm=4.0,
                radius_spread=0.15,
                edge_mm=1.0,
                press_s=0.30,
                press_spread=0.25,
                rise_s=0.05,
                fall_s=0.05,
                tremor=0.03,
            ),
        }
    )
    #: sensitivity of each part relative to the left upper arm (the training part)
    part_gain: dict = field(
        default_factory=lambda: {
            "left_upper_arm": 1.00,
            "right_upper_arm": 0.95,
            "left_forearm": 1.15,
            "right_forearm": 1.10,
            "torso": 0.85,
            "left_hand": 1.20,
            "right_hand": 1.20,
        }
    )
    participant_gain_spread: float = 0.15  #: log-sigma of a participant's pressure gain
    participant_tempo_spread: float = 0.15  #: log-sigma of a participant's press-time factor
    noise_sd: float = 0.8  #: sensor noise per taxel per frame, raw units
    drift_amplitude: float = 1.5  #: max residual baseline drift, raw units (per taxel uniform 0..max)
    drift_period_s: tuple[float, float] = (30.0, 180.0)  #: range of drift periods, s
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
        return replace(
            self,
            gain=self.gain * float(np.exp(self.drift_gain * k)),
            tempo=self.tempo * float(np.exp(self.drift_tempo * k)),
        )

    def to_dict(self) -> dict:
        d = {
            k: getattr(self, k)
            for k in (
                "gain",
                "tempo",
                "pseudonym",
                "footprint",
                "preferred_part",
                "part_preference",
                "drift_gain",
                "drift_tempo",
            )
        }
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
    behaviour: dict = field(
        default_factory=lambda: {c: TouchBehaviour(*v) for c, v in EPI_TOUCH_SPREADS.items()}, hash=False
    )
    lift_s: tuple[float, float] = (0.06, 0.16)

    def sample(self, rng: np.random.Generator, parts=None) -> ParticipantProfile:
        """One participant; ``parts``: the touchable parts (the preferred one is drawn among them)."""
        z = rng.standard_normal(5)
        parts = tuple(parts) if parts else ()
        preferred = parts[int(rng.integers(len(parts)))] if parts else None
        return ParticipantProfile(
            gain=float(np.exp(self.gain_spread * z[0])),
            tempo=float(np.exp(self.tempo_spread * z[1])),
            pseudonym=f"P-{int(rng.integers(0, 16**6)):06x}",
            footprint=float(np.exp(self.footprint_spread * z[2])),
            preferred_part=preferred,
            part_preference=self.part_preference if preferred else 0.0,
            drift_gain=float(self.drift_gain_sd * z[3]),
            drift_tempo=float(self.drift_tempo_sd * z[4]),
            behaviour=dict(self.behaviour),
        )


POPULATION = PopulationParameters()
