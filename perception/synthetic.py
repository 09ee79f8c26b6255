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

The numbers are in ``perception.synthetic_parameters`` (how they were chosen is said there); the
ten data sets and their segmented contacts: ``perception.synthetic_datasets``.

Public API: ``ParticipantProfile`` (``.sample(rng)``, in ``synthetic_parameters``), ``touch_frames``,
``idle_frames``, ``SyntheticSkin`` (a continuous stream with continuous drift), ``labelled_stream``.
"""

from __future__ import annotations


import numpy as np

from .constants import COMP_FULL_SCALE, SKIN_PART_SIZES, TOUCH_CLASSES
from .errors import ConfigError
from .layout import part_size, taxel_layout

from .synthetic_parameters import PARAMETERS, ParticipantProfile, SyntheticParameters


def _check(touch: str | None, part: str) -> None:
    # an iCub part, or any tactile array registered with perception.layout.register_layout
    if part_size(part) is None:
        raise ConfigError(
            f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)} "
            "(or an array registered with perception.layout.register_layout)"
        )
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

    def __init__(
        self,
        part: str,
        rng: np.random.Generator,
        participant: ParticipantProfile | None = None,
        params: SyntheticParameters = PARAMETERS,
    ) -> None:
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

    def touch(
        self,
        kind: str,
        lead_in_s: float | None = None,
        lead_out_s: float | None = None,
        *,
        amplitude_factor: float = 1.0,
        press_factor: float = 1.0,
        pieces: int = 1,
        lift_s: tuple[float, float] = (0.06, 0.16),
    ) -> np.ndarray:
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
                profile[inside] = np.minimum(
                    _raised_cosine(local[inside] / rise), _raised_cosine((dur - local[inside]) / fall)
                )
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
        clean[n_in : n_in + n_press] = amp * profile[:, None] * footprint
        return self._finish(clean)


def touch_frames(
    touch: str,
    part: str,
    rng: np.random.Generator,
    participant: ParticipantProfile | None = None,
    params: SyntheticParameters = PARAMETERS,
) -> np.ndarray:
    """One touch on ``part``: float32 ``(T, n)`` ``*_comp`` frames at 50 Hz, from just before onset
    (``lead_in_s`` idle) to just after release (``lead_out_s`` idle)."""
    return SyntheticSkin(part, rng, participant, params).touch(touch)


def idle_frames(
    part: str,
    n_frames: int,
    rng: np.random.Generator,
    participant: ParticipantProfile | None = None,
    params: SyntheticParameters = PARAMETERS,
) -> np.ndarray:
    """``n_frames`` frames of ``part`` without touch (noise + residual drift), float32 ``(n_frames, n)``."""
    return SyntheticSkin(part, rng, participant, params).idle(n_frames)


def labelled_stream(
    part: str,
    rng: np.random.Generator,
    participant: ParticipantProfile | None = None,
    params: SyntheticParameters = PARAMETERS,
) -> tuple[np.ndarray, np.ndarray, list]:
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
