"""What the default simulated population gives on the paper's real-robot protocol, over many participants.

For session seeds 1..N (default 20), runs the default protocol (``sessions.session.protocol.Protocol()``:
20 trials per touch type at thresholds 0.3 and 0.9, randomised) with the simulated participant of
that session (participant seed derived from the session seed, as ``touch-emotion run --seed S``
does, drawn from ``perception.synthetic_parameters.POPULATION`` or ``--simulated-participants FILE``), the default
model, the real runner and sensation, without recording (a recorder that keeps the trial ends).
Prints JSON: per threshold the accuracy of each participant and its mean, SD, min and max, beside
the paper's (iCub, real participants: 70.0 % at 0.3, 89.5 % at 0.9); forced trials and contacts
per trial alike; and the per-class coefficient of variation of pressure and duration over all
participants' contacts (compare with ``scripts/epi_touch_spreads.py``). Nothing is tuned to the
paper's figures.

    PYTHONPATH=. .venv/bin/python scripts/population_accuracy.py [--participants 20] [--parts LIST]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from face_renderer.controller import EmotionController
from perception.constants import PAPER_ROBOT_ACCURACY, TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.events import SessionStart, TrialEnd
from perception.model import default_model
from perception.population import load_population
from perception.sensation import Sensation
from sessions.session.ids import derive_participant_seed
from sessions.session.protocol import Protocol
from sessions.session.runner import SessionRunner
from sessions.sources.simulated import DEFAULT_PARTS, SimulatedParticipant


class _Keep:
    """A recorder that keeps what the figures need (trial ends) and writes nothing."""

    def __init__(self) -> None:
        self.ends = []

    def record(self, event) -> None:
        if isinstance(event, TrialEnd):
            self.ends.append(event)

    def close(self, status, **_) -> None:
        pass


def one_participant(seed: int, parts, population=None) -> dict:
    protocol = Protocol(seed=seed)
    source = SimulatedParticipant(parts=parts, seed=derive_participant_seed(seed), population=population)
    keep = _Keep()
    runner = SessionRunner(
        source,
        protocol.trials(),
        protocol,
        keep,
        model=default_model(),
        controller=EmotionController(),
        belief=TrialBelief,
        sensation=Sensation(source.parts),
        session_start=SessionStart("population", time.time(), {"participant": "population"}),
    )
    runner.run()
    out = {"seed": seed, "participant": source.profile.to_dict(), "accuracy": {}, "forced": {}, "mean_contacts": {}}
    for thr in protocol.thresholds:
        rows = [e for e in keep.ends if e.threshold == thr]
        out["accuracy"][str(thr)] = float(np.mean([bool(e.correct) for e in rows]))
        out["forced"][str(thr)] = int(sum(e.forced for e in rows))
        out["mean_contacts"][str(thr)] = float(np.mean([e.contacts_used for e in rows]))
    out["_contacts"] = [(e.instructed, c.pressure, c.duration) for e in keep.ends for c in e.contacts]
    return out


def _summary(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=20, help="number of participants (session seeds 1..N)")
    ap.add_argument("--parts", default=",".join(DEFAULT_PARTS), help="skin parts streamed (default all 7)")
    ap.add_argument(
        "--simulated-participants", default=None, help="a simulated-participants file (default: POPULATION)"
    )
    args = ap.parse_args(argv)
    population = None
    if args.simulated_participants:
        population = load_population(args.simulated_participants)
    wall0 = time.perf_counter()
    runs = [one_participant(s, tuple(args.parts.split(",")), population) for s in range(1, args.participants + 1)]
    contacts = [c for r in runs for c in r.pop("_contacts")]
    thresholds = list(runs[0]["accuracy"])
    cv = {}
    for touch in TOUCH_CLASSES:
        p = np.array([c[1] for c in contacts if c[0] == touch])
        d = np.array([c[2] for c in contacts if c[0] == touch])
        cv[touch] = {
            "contacts": int(len(p)),
            "cv_pressure": float(p.std(ddof=1) / p.mean()),
            "cv_duration": float(d.std(ddof=1) / d.mean()),
        }
    result = {
        "protocol": "paper default (20 trials per touch at 0.3 and 0.9, randomised), session seeds 1..N",
        "participants": len(runs),
        "parts": args.parts.split(","),
        "population": args.simulated_participants or "perception.synthetic_parameters.POPULATION",
        "accuracy": {
            t: {**_summary([r["accuracy"][t] for r in runs]), "paper": PAPER_ROBOT_ACCURACY.get(float(t))}
            for t in thresholds
        },
        "forced": {t: _summary([r["forced"][t] for r in runs]) for t in thresholds},
        "mean_contacts": {t: _summary([r["mean_contacts"][t] for r in runs]) for t in thresholds},
        "below_0.3_at_0.9": sum(r["accuracy"][thresholds[-1]] < r["accuracy"][thresholds[0]] for r in runs),
        "contact_cv_by_instructed_class": cv,
        "per_participant": runs,
        "wall_s": round(time.perf_counter() - wall0, 1),
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
