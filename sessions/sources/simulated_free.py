"""A simulated participant of a free session (``run --free``): touches at random times, of random
types, some of them ambiguous, with its ground truth written as a video coder would (ELAN, BORIS).

Nobody instructs this participant (``instruct`` is ignored). They idle for a gap drawn uniformly
from ``FREE_GAP_S`` (x the profile's tempo), then touch: a class drawn at random (the four in a random order, round after round, so every class
turns up in a short session), on
one part, with the participant's behaviour (``SimulatedParticipant._touch_chunk``: too hard or soft,
partial, split presses, the preferred part). With probability ``ambiguous_rate`` the touch is
*ambiguous*: its amplitude and press time are moved part of the way (``AMBIGUOUS_BLEND``, a uniform
share in log space) towards another class's (from ``perception.synthetic_parameters.PARAMETERS``),
as when a child's "soft" touch is nearly a caress; the truth keeps the intended class (what a coder
watching the video would code).

Ground truth: each touch's span, from its first to its last frame (source time, rounded to the
millisecond, ELAN's unit, so a coder's file holds exactly the truth), and its class, in ``truth``
(``(start, end, label, ambiguous)``). With ``truth_dir`` set (the session folder, by
``sessions.session.assembly.execute``), the truth is rewritten after each touch whose last frame was
delivered, as ``simulated_truth.eaf`` (one tier ``touch``, pympi-ling) and ``simulated_truth.tsv``
(a BORIS event table): a killed session keeps the truth of what it streamed, and a resumed one
(same folder) appends to it. Random streams: the profile and skins from the participant seed as
for the instructed participant; the free behaviour from (participant seed, first frame's sequence
number), so a resumed segment plays new touches rather than the first segment's again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.constants import TOUCH_CLASSES
from perception.jsonfile import atomic_path
from perception.synthetic_parameters import PARAMETERS
from sessions.sources.formats.segments import Segment
from sessions.sources.simulated import SimulatedParticipant
from perception.errors import ConfigError
from sessions.sources.formats.annotations import read_elan, write_boris, write_elan

#: Idle time between the end of one free touch and the start of the next, s (uniform, x tempo).
FREE_GAP_S: tuple[float, float] = (0.8, 4.0)
#: Default share of ambiguous touches.
DEFAULT_AMBIGUOUS_RATE: float = 0.15
#: How far an ambiguous touch moves towards the other class (share of the log-distance, uniform).
AMBIGUOUS_BLEND: tuple[float, float] = (0.35, 0.65)
#: The truth files written into ``truth_dir`` and their ELAN tier / BORIS subject.
TRUTH_EAF, TRUTH_BORIS, TRUTH_TIER = "simulated_truth.eaf", "simulated_truth.tsv", "touch"


def truth_segments(truth) -> list[Segment]:
    """``truth`` rows ``(start, end, label, ambiguous)`` as annotation ``Segment`` s."""
    return [Segment(float(a), float(b), str(c)) for a, b, c, *_ in truth]


class FreeParticipant(SimulatedParticipant):
    """A simulated participant touching freely (a ``SkinSource``; see the module docstring).

    Args:
        ambiguous_rate: probability in [0, 1] that a touch is ambiguous.
        truth_dir: folder the truth files are kept in (None: kept in memory only, ``truth``).
        **kw: ``SimulatedParticipant``'s arguments (parts, seed, realtime, t0, seq0, ...).
    """

    def __init__(self, *, ambiguous_rate: float = DEFAULT_AMBIGUOUS_RATE, truth_dir=None, **kw):
        kw.pop("touches_per_instruction", None)
        kw.pop("wrong_rate", None)
        super().__init__(**kw)
        if not 0.0 <= float(ambiguous_rate) <= 1.0:
            raise ConfigError(f"ambiguous-touch rate must be in [0, 1], not {ambiguous_rate}")
        self.ambiguous_rate = float(ambiguous_rate)
        self._free_rng = np.random.default_rng([self.seed, 5, self._tick])
        for i, skin in enumerate(self._skins.values()):  # a resumed segment's noise is its own too
            skin.rng = np.random.default_rng([self.seed, 6, self._tick, i])
        self.truth: list[tuple[float, float, str, bool]] = []
        self._kept: list[Segment] = []  # truth an earlier segment wrote (a resumed session)
        self._pending: tuple[float, float, str, bool] | None = None
        self._next_is_touch = False
        self._bag: list[str] = []
        self.truth_dir = None
        if truth_dir is not None:
            self.keep_truth_in(truth_dir)
        self.description = self.description.replace("simulated participant", "simulated free participant", 1).replace(
            f", wrong-touch rate {self.wrong_rate:g})", f", ambiguous-touch rate {self.ambiguous_rate:g})"
        )

    def keep_truth_in(self, folder) -> None:
        """Write the truth files into ``folder`` from now on (appending to what is there)."""
        self.truth_dir = Path(folder)
        eaf = self.truth_dir / TRUTH_EAF
        self._kept = read_elan(eaf, TRUTH_TIER)[0] if eaf.is_file() else []

    def instruct(self, touch, trial=None) -> None:
        """Nothing is instructed in a free session: ignored."""

    def _commit(self) -> None:
        """The last touch's frames were all delivered: it is part of the truth (and of its files)."""
        if self._pending is None:
            return
        self.truth.append(self._pending)
        self._pending = None
        if self.truth_dir is not None:
            self.write_truth(self.truth_dir)

    def write_truth(self, folder) -> tuple[Path, Path]:
        """The truth so far as ``simulated_truth.eaf`` and ``simulated_truth.tsv`` in ``folder``."""
        folder = Path(folder)
        segments = self._kept + truth_segments(self.truth)
        eaf, tsv = folder / TRUTH_EAF, folder / TRUTH_BORIS
        with atomic_path(eaf, suffix=".eaf", fsync=False) as tmp:
            write_elan(tmp, segments, tier=TRUTH_TIER)
        with atomic_path(tsv, suffix=".tsv", fsync=False) as tmp:
            write_boris(tmp, segments, subject="participant")
        return eaf, tsv

    def _next_chunk(self) -> dict[str, np.ndarray]:
        self._commit()
        rng = self._free_rng
        if not self._next_is_touch:
            self._next_is_touch = True
            return self._idle(rng.uniform(*FREE_GAP_S) * self._now.tempo)
        self._next_is_touch = False
        if not self._bag:  # the classes in random order, each once a round: every class turns up
            self._bag = [TOUCH_CLASSES[i] for i in rng.permutation(len(TOUCH_CLASSES))]
        played = self._bag.pop()
        extra, ambiguous = {}, bool(rng.random() < self.ambiguous_rate)
        if ambiguous:
            other = TOUCH_CLASSES[int(rng.choice([i for i, c in enumerate(TOUCH_CLASSES) if c != played]))]
            a, b = PARAMETERS.touch[played], PARAMETERS.touch[other]
            w = rng.uniform(*AMBIGUOUS_BLEND)
            extra = {"amplitude_factor": (b.amplitude / a.amplitude) ** w, "press_factor": (b.press_s / a.press_s) ** w}
        out = self._touch_chunk(played, rng, **extra)
        n = next(iter(out.values())).shape[0]
        t_first = self._t0 + self._tick / self.rate_hz
        t_last = self._t0 + (self._tick + n - 1) / self.rate_hz
        self._pending = (round(t_first, 3), round(t_last, 3), played, ambiguous)
        self.played.append((None, None, played))
        return out
