"""Constructed sessions for tests and benchmarks of review/audit/export (not a skin simulator).

``trial_ends`` makes a plausible sequence of ``TrialEnd`` events: per trial an instructed touch,
contacts with features, a recursive-Bayes posterior trajectory over noisy class likelihoods and
a threshold decision (or a forced end at the contact cap). ``write_session`` records them with
``recorder.SessionRecorder`` so the folder is a real session folder.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, N_CLASSES, ROBOT_THRESHOLDS, TOUCH_CLASSES
from sessions.events import SessionEnd, SessionStart, TrialEnd, TrialStart

#: Rough class centres (pressure 0..1, duration s) so feature-space plots look like touch data.
CENTRES = {"hard": (0.7, 0.5), "soft": (0.25, 0.6), "caress": (0.2, 1.6), "pinch": (0.8, 0.2)}


def trial_ends(trials_per_touch: int = 20, thresholds=ROBOT_THRESHOLDS, seed: int = 0, evidence: float = 1.2,
               max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
               rate_hz: float = 50.0) -> list[tuple[TrialStart, TrialEnd]]:
    """Trials in order, each a (TrialStart, TrialEnd) pair on one source clock and frame count."""
    from face_renderer.expressions import DEFAULT_TOUCH_TO_EMOTION, NEUTRAL

    rng = np.random.default_rng(seed)
    out = []
    t, seq, n, cidx = 0.0, 0, 0, 0
    face = NEUTRAL  # the face stays as it is after an undecided trial
    for th in thresholds:
        order = rng.permutation(np.repeat(np.arange(N_CLASSES), trials_per_touch))
        for k in order:
            n += 1
            t += 1.0
            seq += 50
            start = TrialStart(trial=n, instructed=TOUCH_CLASSES[k], threshold=float(th), t=t, seq=seq)
            post = np.full(N_CLASSES, 1.0 / N_CLASSES)
            posts, contacts = [], []
            t0, s0 = t, seq
            decided = None
            while len(posts) < max_contacts:
                ll = rng.normal(0, 1.0, N_CLASSES)
                ll[k] += evidence * rng.normal(1.0, 0.8)
                post = post * np.exp(ll - ll.max())
                post /= post.sum()
                posts.append(post.copy())
                p, d = CENTRES[TOUCH_CLASSES[k]]
                dur = max(0.06, rng.normal(d, 0.15))
                c_start = t + 0.3
                t = c_start + dur + 0.2
                seq += int(round((dur + 0.5) * rate_hz))
                contacts.append({"index": cidx, "part": "left_forearm", "pressure": float(np.clip(rng.normal(p, 0.08), 0, 1)),
                                 "duration": float(dur), "peak": float(np.clip(p + 0.1, 0, 1)), "area": int(rng.integers(3, 40)),
                                 "t_start": c_start, "t_end": c_start + dur, "truncated": bool(dur > 2.5)})
                cidx += 1
                if post.max() > th:
                    decided = TOUCH_CLASSES[int(post.argmax())]
                    break
            forced = decided is None
            face = DEFAULT_TOUCH_TO_EMOTION[decided] if decided else face
            end = TrialEnd(trial=n, instructed=TOUCH_CLASSES[k], decided=decided,
                           emotion=face,
                           correct=(decided == TOUCH_CLASSES[k]) and not forced, forced=forced,
                           confidence=float(post.max()), contacts_used=len(posts), threshold=float(th),
                           t_start=t0, t=t, seq_start=s0, seq_end=seq, posteriors=np.array(posts),
                           contacts=tuple(contacts))
            out.append((start, end))
    return out


def write_session(session_dir: str | Path, trials_per_touch: int = 20, thresholds=ROBOT_THRESHOLDS, seed: int = 0,
                  participant: str = "P01", status: str = "completed", stop_after: int | None = None) -> Path:
    """Record a constructed session (no skin frames) into ``session_dir`` through the recorder,
    closed with ``status`` after all trials or the first ``stop_after``."""
    from recorder import SessionRecorder

    d = Path(session_dir)
    sid = f"{participant}-{seed}"
    meta = {"participant": participant, "protocol": {"trials_per_touch": trials_per_touch,
                                                     "thresholds": list(thresholds), "seed": seed},
            "source": "constructed (sessions.reports.generate)"}
    pairs = trial_ends(trials_per_touch, thresholds, seed)
    if stop_after is not None:
        pairs = pairs[:stop_after]
    rec = SessionRecorder(d, meta, session_id=sid, parts=("left_forearm",), fsync=False)
    rec.record(SessionStart(session_id=sid, t_wall=time.time(), metadata=meta))
    for start, end in pairs:
        rec.record(start)
        rec.record(end)
    rec.record(SessionEnd(t=pairs[-1][1].t if pairs else 0.0, t_wall=time.time(), status=status,
                          trials_completed=len(pairs)))
    rec.close(status)
    return d


#: A small protocol for tests: 2 trials per touch at 0.3 and 0.99, some wrong touches by the
#: simulated participant (misclassified trials) and a cap of 2 contacts (forced trials).
SMALL_RUN_ARGS = ("--trials-per-touch", "2", "--threshold", "0.3", "--threshold", "0.99", "--wrong-rate", "0.3",
                  "--max-contacts", "2", "--parts", "left_forearm,torso")


def run_cli(*args: str, timeout: float = 300.0):
    """``touch-emotion <args>`` in a subprocess (the installed console entry point of this venv)."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "sessions", *args], capture_output=True, text=True,
                          timeout=timeout)


def recorded_session(base: str | Path, name: str = "small", seed: int = 5, participant: str = "p08",
                     extra: tuple[str, ...] = SMALL_RUN_ARGS) -> Path:
    """A session recorded by ``touch-emotion run`` under ``base/name`` (reused if already there)."""
    import json

    parent = Path(base) / name
    done = parent / "session_dir.txt"
    if done.exists():
        return Path(done.read_text().strip())
    parent.mkdir(parents=True, exist_ok=True)
    r = run_cli("run", "--out", str(parent), "--quiet", "--json", "--seed", str(seed), "--participant", participant,
                *extra)
    if r.returncode != 0:
        raise RuntimeError(f"touch-emotion run failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    session_dir = Path(json.loads(r.stdout)["session_dir"])
    done.write_text(str(session_dir))
    return session_dir
