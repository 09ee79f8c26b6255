"""The default skin source: a simulated participant playing the instructed touch on the synthetic skin.

The participant (a ``perception.synthetic_parameters.ParticipantProfile`` drawn from the participant seed:
how hard and how long they press) waits, idle, until the runner tells them the instructed touch
(``instruct(touch, trial)``, called at each trial start, and ``instruct(None, None)`` at each trial
end). Then they react after a pause, and touch, again and again, until told to stop:

- the participant is drawn from ``perception.synthetic_parameters.POPULATION`` (force gain, tempo, footprint
  size, preferred part, drift over the session, per-class touch spreads, split / too hard / too
  soft / partial touch rates, all from real touches or stated assumptions: docs/PERCEPTION.md), or
  from the population given (``population``, e.g. from a fitted simulated-participants file);
- each touch is played on one part: the preferred one with the profile's ``part_preference``, else
  one at random among the touchable parts streamed (upper arms, forearms, torso, as in the paper's
  experiment; hands only when nothing else is streamed);
- a touch may be pressed too hard or too soft, stop early, or come as several presses (found as
  several contacts), at the rates of the participant's ``behaviour`` for the class played;
- with probability ``wrong_rate`` a touch is of another class than instructed (a participant's
  mistake), otherwise it is the instructed class;
- a touch is never cut: an instruction change takes effect at the next gap;
- gaps (``REACTION_S`` before the first touch of a trial, ``GAP_S`` between touches) are uniform in
  their ranges and scaled by the participant's tempo.

Every part streams a frame every 1/50 s (idle parts: sensor noise and residual drift, from
``perception.synthetic.SyntheticSkin``, one stream per part). Per-trial random streams: the random
choices of a trial, the noise of its frames, the sensor drift's clock (restarted at
``trial x TRIAL_DRIFT_FRAMES`` at each instruction, so the baseline may step by a raw unit or two
there) and the participant's drifted gain and tempo (``ParticipantProfile.at_trial``) are all
functions of (participant seed, trial number) only. A resumed session therefore plays each
remaining trial's touches exactly as an uninterrupted one would: same touches, same contact
features, posteriors and decisions. What differs is only timing: source times and sequence numbers
(the resumed clock continues the interrupted one) and the delay from a trial's start to its first
touch (in an uninterrupted session the participant may still be finishing the previous trial's
touch or gap, up to one touch long), so a trial that ends at the time cap
(``Protocol.max_trial_s``) can end differently.

``realtime=True`` paces the frames on the wall clock at 50 Hz (``t_receive`` is the frame's
scheduled wall time, so a consumer's lag is ``time.time() - t_receive``); a consumer that stalls
for longer than ``STALL_S`` (a paused session) re-bases the schedule instead of getting a burst.
Otherwise frames come as fast as they are taken.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from perception.constants import SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES
from perception.errors import ConfigError
from perception.events import SkinFrame
from perception.layout import part_size
from perception.synthetic import SyntheticSkin
from perception.synthetic_parameters import PARAMETERS, ParticipantProfile, POPULATION, PopulationParameters

#: Parts streamed by default: the whole upper body.
DEFAULT_PARTS: tuple[str, ...] = tuple(SKIN_PART_SIZES)
#: Parts a participant touches in the paper's experiment (torso, upper arms, forearms).
TOUCHABLE_PARTS: tuple[str, ...] = ("left_upper_arm", "right_upper_arm", "left_forearm", "right_forearm", "torso")
#: Reaction time from an instruction to the start of the first touch, s (uniform range, x tempo).
REACTION_S: tuple[float, float] = (0.6, 1.4)
#: Gap between the release of one touch and the start of the next, s (uniform range, x tempo).
GAP_S: tuple[float, float] = (0.3, 0.9)
#: Idle chunk while nothing is instructed, s.
IDLE_CHUNK_S: float = 0.2
#: A consumer that takes no frame for this long (wall clock) is taken to be paused (realtime only).
STALL_S: float = 0.5
#: Sensor-drift clock of trial k starts at k x this many frames (per-trial streams, see above).
TRIAL_DRIFT_FRAMES: int = 1500
#: A touch pressed too hard / too soft: amplitude x / / this factor (uniform range).
HARD_SOFT_FACTOR: tuple[float, float] = (2.0, 3.0)
#: A touch that stops early: press time x this factor (uniform range).
PARTIAL_FACTOR: tuple[float, float] = (0.25, 0.5)


class SimulatedParticipant:
    """A simulated participant on the synthetic iCub skin (a ``SkinSource``).

    Args:
        parts: skin parts streamed (default the whole upper body, 3,456 values a frame tick).
        seed: participant seed (profile, choices and noise all follow from it).
        wrong_rate: probability in [0, 1] that a touch is of a class other than instructed.
        realtime: pace at the 50 Hz wall clock instead of as fast as possible.
        t0, seq0: source time (s) and frame sequence number of the first frame (a resumed session
            continues the clock of the interrupted one).
        profile: the participant's profile (default: sampled from ``seed`` out of ``population``).
        rate_hz: frame rate of every part (the touches are drawn at it: a 0.8 s press is 80 frames at 100 Hz).
        population: the population the profile is drawn from (default ``POPULATION``).
        touches_per_instruction: touches played per instruction, then idle until the next (0:
            touch again and again until told to stop, as in a deciding session; 1: data collection).
    """

    def __init__(
        self,
        parts: tuple[str, ...] = DEFAULT_PARTS,
        seed: int = 0,
        wrong_rate: float = 0.0,
        realtime: bool = False,
        t0: float = 0.0,
        seq0: int = 0,
        profile: ParticipantProfile | None = None,
        rate_hz: float = SKIN_RATE_HZ,
        population: PopulationParameters | None = None,
        touches_per_instruction: int = 0,
    ):
        parts = tuple(parts)
        if not parts:
            raise ConfigError("the simulated participant needs at least one skin part")
        for p in parts:
            if part_size(p) is None:  # an iCub part, or an array registered with perception.layout
                raise ConfigError(f"unknown skin part {p!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
        if not 0.0 <= float(wrong_rate) <= 1.0:
            raise ConfigError(f"wrong-touch rate must be in [0, 1], not {wrong_rate}")
        self.parts = parts
        self.rate_hz = float(rate_hz)
        self.seed = int(seed)
        self.wrong_rate = float(wrong_rate)
        self.realtime = bool(realtime)
        self.touches_per_instruction = int(touches_per_instruction)
        self._touches_now = 0
        self.touchable = tuple(p for p in parts if p in TOUCHABLE_PARTS) or parts
        self.population = population or POPULATION
        self.profile = profile or self.population.sample(np.random.default_rng([self.seed, 0]), self.touchable)
        self._now = self.profile  # the profile at the current trial (drifted)
        # touches drawn at the stream's own rate (frames per press time, drift clock)
        params = PARAMETERS if self.rate_hz == PARAMETERS.rate_hz else replace(PARAMETERS, rate_hz=self.rate_hz)
        self._skins = {
            p: SyntheticSkin(p, np.random.default_rng([self.seed, 1, i]), self.profile, params)
            for i, p in enumerate(parts)
        }
        for skin in self._skins.values():
            skin.frames_emitted = int(seq0)  # drift continues where an interrupted session left it
        self._tick = int(seq0)
        self._t0 = float(t0) - int(seq0) / self.rate_hz
        self._clock = float(t0)
        self._touch: str | None = None
        self._trial: int | None = None
        self._rng = np.random.default_rng([self.seed, 2])
        self._closed = False
        self._pending_reaction = False
        self._gap_due = False
        self.played: list[tuple[int | None, str, str]] = []  # (trial, instructed, played) per touch
        self.description = (
            f"simulated participant (seed {self.seed}, gain {self.profile.gain:.2f}, tempo "
            f"{self.profile.tempo:.2f}, footprint {self.profile.footprint:.2f}, prefers "
            f"{self.profile.preferred_part or 'no part'}, wrong-touch rate {self.wrong_rate:g}) on the synthetic skin, "
            f"{len(parts)} parts at {self.rate_hz:g} Hz, {'real time' if self.realtime else 'as fast as possible'}"
        )

    # -- SkinSource -----------------------------------------------------------------------------
    def clock(self) -> float:
        return self._clock

    def close(self) -> None:
        self._closed = True

    def instruct(self, touch: str | None, trial: int | None = None) -> None:
        """The instructed touch of the trial starting now (None: the trial ended, stop touching)."""
        if touch is not None and touch not in TOUCH_CLASSES:
            raise ConfigError(f"unknown touch {touch!r}; known touches: {', '.join(TOUCH_CLASSES)}")
        self._touch, self._trial = touch, trial
        if touch is not None:
            seq = [self.seed, 3, int(trial or 0)]
            self._rng = np.random.default_rng(seq)
            self._now = self.profile.at_trial(int(trial or 0))
            self._touches_now = 0
            for i, skin in enumerate(self._skins.values()):
                skin.rng = np.random.default_rng(seq + [i])
                skin.participant = self._now
                skin.frames_emitted = int(trial or 0) * TRIAL_DRIFT_FRAMES
            self._pending_reaction = True

    def __iter__(self) -> Iterator[SkinFrame]:
        wall0, first = time.time(), self._tick  # re-based on the first frame
        last_take = None
        rate = self.rate_hz
        while not self._closed:
            chunk = self._next_chunk()  # part -> (T, n) float32
            n = next(iter(chunk.values())).shape[0]
            for i in range(n):
                if self._closed:
                    return
                tick = self._tick
                t = self._t0 + tick / rate
                if self.realtime:
                    now = time.time()
                    if last_take is None or now - last_take > STALL_S:
                        wall0, first = now, tick  # start, or the consumer paused: re-base
                    due = wall0 + (tick - first) / rate
                    if due > now:
                        time.sleep(due - now)
                    t_receive = due
                else:
                    t_receive = time.time()
                self._clock = t
                for part in self.parts:
                    yield SkinFrame(part=part, seq=tick, t=t, t_receive=t_receive, values=chunk[part][i])
                last_take = time.time()
                self._tick += 1

    # -- the participant's behaviour ------------------------------------------------------------
    def _idle(self, seconds: float) -> dict[str, np.ndarray]:
        n = max(1, int(round(seconds * self.rate_hz)))
        return {p: s.idle(n) for p, s in self._skins.items()}

    def _next_chunk(self) -> dict[str, np.ndarray]:
        tempo = self._now.tempo
        if self._touch is None:
            return self._idle(IDLE_CHUNK_S)
        if self._pending_reaction:  # wait, then start touching
            self._pending_reaction = False
            self._gap_due = False
            return self._idle(self._rng.uniform(*REACTION_S) * tempo)
        if self._gap_due:
            self._gap_due = False
            return self._idle(self._rng.uniform(*GAP_S) * tempo)
        if self.touches_per_instruction and self._touches_now >= self.touches_per_instruction:
            return self._idle(IDLE_CHUNK_S)  # done as instructed: wait for the next instruction
        rng = self._rng
        played = self._touch
        if self.wrong_rate > 0 and rng.random() < self.wrong_rate:
            played = str(rng.choice([c for c in TOUCH_CLASSES if c != self._touch]))
        out = self._touch_chunk(played, rng)
        self.played.append((self._trial, self._touch, played))
        self._touches_now += 1
        self._gap_due = True  # always a gap after a touch: the instruction may change in it
        return out

    def _touch_chunk(self, played: str, rng, **extra) -> dict[str, np.ndarray]:
        """One touch of ``played`` on one part (the participant's behaviour: too hard or soft, partial,
        split; their preferred part), every other part idle meanwhile; ``extra`` scales amplitude /
        press time on top (``amplitude_factor``, ``press_factor``: an ambiguous touch)."""
        who = self._now
        kwargs = {}
        b = who.behaviour.get(played) if who.behaviour else None
        if b is not None:
            u = rng.random()
            if u < b.too_hard:
                kwargs["amplitude_factor"] = rng.uniform(*HARD_SOFT_FACTOR)
            elif u < b.too_hard + b.too_soft:
                kwargs["amplitude_factor"] = 1.0 / rng.uniform(*HARD_SOFT_FACTOR)
            if rng.random() < b.partial:
                kwargs["press_factor"] = rng.uniform(*PARTIAL_FACTOR)
            if rng.random() < b.split_share:
                kwargs["pieces"] = 2 + int(rng.poisson(max(b.contacts_per_split - 2.0, 0.0)))
                kwargs["lift_s"] = self.population.lift_s
        if who.preferred_part in self.touchable and rng.random() < who.part_preference:
            part = who.preferred_part
        else:
            part = self.touchable[int(rng.integers(len(self.touchable)))]
        for key, factor in extra.items():
            kwargs[key] = kwargs.get(key, 1.0) * factor
        skin = self._skins[part]
        frames = skin.touch(played, lead_in_s=0.0, lead_out_s=0.0, **kwargs)
        self.last_part = part
        return {p: (frames if p == part else s.idle(len(frames))) for p, s in self._skins.items()}
