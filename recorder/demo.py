"""A constructed session as a plain event sequence, for the recorder's tests, benchmark and screenshots.

It exercises every event type with plausible values without depending on the perception stages:
idle skin noise (the ``*_comp`` convention: 0 plus occasional 1..3), one touch per contact on the
first part (a blob of taxels whose pressure and duration follow the instructed class), a posterior
from a small stand-in Gaussian model, a decision when the posterior crosses the threshold, a face
image (a drawn PNG) and the trial marks.
"""
from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from face_renderer.events import FaceChange
from perception.constants import SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES
from perception.events import Contact, Decision, PosteriorUpdate, SkinFrame
from perception.layout import taxel_layout
from sessions.events import OperatorNote, SessionEnd, SessionStart, TrialEnd, TrialStart

EMOTION = {"hard": "anger", "soft": "happiness", "caress": "shyness", "pinch": "disgust"}


@dataclass
class DemoModel:
    """Stand-in touch model with the attributes the recorder draws (pressure, duration Gaussians)."""

    classes: tuple[str, ...] = TOUCH_CLASSES
    features: tuple[str, ...] = ("pressure", "duration")
    means_: np.ndarray = field(default_factory=lambda: np.array([[0.55, 0.55], [0.22, 0.9], [0.18, 1.9],
                                                                 [0.45, 0.3]]))
    covariances_: np.ndarray = field(default_factory=lambda: np.array([
        [[0.006, 0.001], [0.001, 0.02]], [[0.003, 0.0], [0.0, 0.05]], [[0.002, 0.0], [0.0, 0.12]],
        [[0.005, -0.001], [-0.001, 0.006]]]))

    def log_likelihood(self, x: np.ndarray) -> np.ndarray:
        out = []
        for m, c in zip(self.means_, self.covariances_):
            d = x - m
            out.append(-0.5 * d @ np.linalg.solve(c, d) - 0.5 * np.log(np.linalg.det(2 * np.pi * c)))
        return np.array(out)


def face_png(emotion: str, size: int = 96) -> tuple[np.ndarray, bytes]:
    """A small drawn face (RGB image, PNG bytes): the mouth curve shows the emotion."""
    img = np.full((size, size, 3), 20, np.uint8)
    c = size // 2
    cv2.circle(img, (c, c), int(size * 0.42), (60, 60, 70), -1)
    colour = {"anger": (230, 60, 50), "happiness": (90, 220, 110), "shyness": (240, 150, 200),
              "disgust": (170, 200, 60)}.get(emotion, (220, 220, 220))
    for dx in (-1, 1):
        cv2.circle(img, (c + dx * size // 6, int(c - size * 0.1)), max(2, size // 16), colour, -1)
    curve = {"happiness": 1, "shyness": 0.5, "anger": -1, "disgust": -0.5}.get(emotion, 0)
    xs = np.linspace(-size * 0.2, size * 0.2, 20)
    ys = c + size * 0.18 + curve * (size * 0.1) * (1 - (xs / (size * 0.2)) ** 2)
    cv2.polylines(img, [np.stack([xs + c, ys], -1).astype(np.int32)], False, colour, max(2, size // 24))
    ok, buf = cv2.imencode(".png", img[:, :, ::-1])
    return img, buf.tobytes()


def _face(t: float, trial: int | None, emotion: str) -> FaceChange:
    img, png = face_png(emotion)
    return FaceChange(t=t, trial=trial, emotion=emotion, expression=emotion[:3], leb=2, reb=2, mou=0x0B, eli=0x70,
                      commands=(f"set all {emotion[:3]}",), image=img, png=png)


def demo_session(n_trials: int = 4, parts: tuple[str, ...] = ("left_upper_arm",), seed: int = 0,
                 threshold: float = 0.9, idle_s: float = 0.6, rate_hz: float = SKIN_RATE_HZ,
                 session_id: str = "demo", t_wall0: float | None = None) -> Iterator[Any]:
    """Events of a constructed session, in pipeline order (frames of all parts interleaved)."""
    rng = np.random.default_rng(seed)
    model = DemoModel()
    dt = 1.0 / rate_hz
    t_wall0 = time.time() if t_wall0 is None else t_wall0
    layout = taxel_layout(parts[0])
    taxels = np.flatnonzero(layout.taxel)
    seq = 0
    contact_index = 0
    t = 0.0
    yield SessionStart(session_id=session_id, t_wall=t_wall0, metadata={"participant": "P-demo", "seed": seed})
    yield _face(0.0, None, "neutral")

    def frames(n: int, touch: tuple[np.ndarray, float] | None) -> Iterator[SkinFrame]:
        nonlocal seq, t
        for k in range(n):
            for part in parts:
                v = np.maximum(0, np.rint(rng.normal(0, 1.0, SKIN_PART_SIZES[part]))).astype(np.float32)
                if touch is not None and part == parts[0]:
                    ids, level = touch
                    ramp = min(1.0, (k + 1) / 3, (n - k) / 3)
                    v[ids] = np.minimum(255, np.rint(level * ramp * (0.8 + 0.4 * rng.random(len(ids)))))
                yield SkinFrame(part=part, seq=seq, t=t, t_receive=t_wall0 + t, values=v)
            seq += 1
            t += dt

    for trial in range(1, n_trials + 1):
        instructed = TOUCH_CLASSES[(trial - 1) % len(TOUCH_CLASSES)]
        t_start, seq_start = t, seq
        yield TrialStart(trial=trial, instructed=instructed, threshold=threshold, t=t, seq=seq)
        prior = np.full(len(TOUCH_CLASSES), 1.0 / len(TOUCH_CLASSES))
        posteriors, contacts = [], []
        k = TOUCH_CLASSES.index(instructed)
        decided = None
        for step in range(1, 4):
            yield from frames(int(idle_s * rate_hz), None)
            x = rng.multivariate_normal(model.means_[k], model.covariances_[k])
            pressure, duration = float(np.clip(x[0], 0.05, 0.95)), float(np.clip(x[1], 0.1, 3.0))
            n = max(3, int(round(duration * rate_hz)))
            centre = taxels[rng.integers(len(taxels))]
            d = np.linalg.norm(layout.positions[taxels] - layout.positions[centre], axis=1)
            ids = taxels[d < (6 if instructed == "pinch" else 14)]
            s0 = seq
            t0 = t
            yield from frames(n, (ids, pressure * 255 / 1.0))
            c = Contact(part=parts[0], index=contact_index, t_start=t0, t_end=t - dt, seq_start=s0, seq_end=seq - 1,
                        pressure=pressure, duration=n * dt, peak=min(1.0, pressure * 1.2), area=len(ids),
                        centroid=layout.positions[ids].mean(0).astype(float))
            yield c
            ll = model.log_likelihood(np.array([c.pressure, c.duration]))
            logp = np.log(prior) + ll
            post = np.exp(logp - logp.max())
            post /= post.sum()
            yield PosteriorUpdate(trial=trial, step=step, contact_index=contact_index, t=t, log_likelihood=ll,
                                  prior=prior, posterior=post)
            posteriors.append(post)
            contacts.append({"index": contact_index, "part": c.part, "pressure": c.pressure, "duration": c.duration,
                             "peak": c.peak, "area": c.area, "t_start": c.t_start, "t_end": c.t_end,
                             "truncated": False})
            contact_index += 1
            prior = post
            if post.max() > threshold:
                decided = TOUCH_CLASSES[int(post.argmax())]
                break
        forced = decided is None
        yield Decision(trial=trial, t=t, touch=decided, confidence=float(prior.max()), contacts_used=len(posteriors),
                       threshold=threshold, forced=forced, posterior=prior)
        emotion = EMOTION[decided] if decided else "neutral"
        if decided:
            yield _face(t, trial, emotion)
        if trial == 2:
            yield OperatorNote(t=t, text="participant asked to repeat the instruction")
        yield from frames(int(0.2 * rate_hz), None)
        yield TrialEnd(trial=trial, instructed=instructed, decided=decided, emotion=emotion,
                       correct=(decided == instructed) if not forced else False, forced=forced,
                       confidence=float(prior.max()), contacts_used=len(posteriors), threshold=threshold,
                       t_start=t_start, t=t - dt, seq_start=seq_start, seq_end=seq - 1,
                       posteriors=np.array(posteriors), contacts=tuple(contacts))
    yield SessionEnd(t=t, t_wall=t_wall0 + t, status="completed", trials_completed=n_trials)
