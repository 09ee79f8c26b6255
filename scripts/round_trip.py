"""The paper's workflow on simulated participants: collect -> train --from -> run --model, with figures.

For participants 1..N (participant seed = 1000 + k, drawn from the default population, or from
``--simulated-participants``): ``touch-emotion collect`` (``--touches-per-class``, default 20, all parts
streamed) records the participant's labelled touches; ``touch-emotion train --from`` fits a model
on them (contacts re-extracted from the recorded raw frames); ``touch-emotion run`` then runs the
paper's protocol (160 trials at 0.3 / 0.9) with the same participant, once with their own model
(``--model``), once with the shipped default model (trained on the synthetic data sets), and once
with a model pooled from every participant's collection (``train --from`` all folders: the paper
trained on several people's sets). All real subprocesses writing real session folders under
``--out``. Prints JSON: per participant and model the accuracy per threshold, and mean / SD / min /
max over participants beside the paper's 70.0 % / 89.5 %.

    PYTHONPATH=. .venv/bin/python scripts/round_trip.py [--participants 5] [--out /tmp/round-trip]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY


def cli(*args) -> dict:
    r = subprocess.run([sys.executable, "-m", "sessions", *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"round_trip: error: touch-emotion {' '.join(map(str, args[:2]))}: {r.stderr.strip()[-400:]}")
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=5)
    ap.add_argument("--touches-per-class", type=int, default=20)
    ap.add_argument("--simulated-participants", default=None)
    ap.add_argument("--out", default="/tmp/round-trip")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    extra = ["--simulated-participants", args.simulated_participants] if args.simulated_participants else []
    wall0 = time.perf_counter()
    people = []
    for k in range(1, args.participants + 1):
        pseed = 1000 + k
        r = cli(
            "collect",
            "--touches-per-class",
            args.touches_per_class,
            "--seed",
            k,
            "--participant-seed",
            pseed,
            "--participant",
            f"P{k:02d}",
            "--out",
            out / "collect",
            "--json",
            "--quiet",
            *extra,
        )
        folder = json.loads(r.stdout)["session_dir"]
        model = out / f"model-P{k:02d}.json"
        cli("train", "--from", folder, "--out", model)
        people.append(
            {
                "participant": f"P{k:02d}",
                "participant_seed": pseed,
                "collection": folder,
                "model": str(model),
                "collected": json.loads(r.stdout)["collected"],
            }
        )
    pooled = out / "model-pooled.json"
    cli("train", "--from", *[p["collection"] for p in people], "--out", pooled)  # one --from, several paths
    for k, p in enumerate(people, start=1):
        p["accuracy"] = {}
        for name, model in (("own", p["model"]), ("pooled", str(pooled)), ("default", None)):
            r = cli(
                "run",
                "--seed",
                k,
                "--participant-seed",
                p["participant_seed"],
                "--participant",
                p["participant"],
                "--out",
                out / f"run-{name}",
                "--json",
                "--quiet",
                *(["--model", model] if model else []),
                *extra,
            )
            res = json.loads(r.stdout)
            p["accuracy"][name] = res["accuracy"]
            p.setdefault("mean_contacts", {})[name] = res["mean_contacts"]
    summary = {}
    for name in ("own", "pooled", "default"):
        summary[name] = {}
        for thr in ("0.3", "0.9"):
            v = np.array([p["accuracy"][name][thr] for p in people], dtype=float)
            summary[name][thr] = {
                "mean": float(v.mean()),
                "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                "min": float(v.min()),
                "max": float(v.max()),
                "paper": PAPER_ROBOT_ACCURACY[float(thr)],
            }
    print(
        json.dumps(
            {
                "participants": len(people),
                "touches_per_class": args.touches_per_class,
                "population": args.simulated_participants or "perception.synthetic_parameters.POPULATION",
                "summary": summary,
                "per_participant": people,
                "wall_s": round(time.perf_counter() - wall0, 1),
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
