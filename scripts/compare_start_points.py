"""calibrate's nested estimate with and without the start points (``SearchSpace.start_points``).

Runs ``calibration.calibrate`` itself (nested, no final search, ``start_points=True``) per
``--seeds`` value: its estimate is the one with the start points. The start points are scored beside the TPE studies, whose
proposals they do not change, so the same searches give the method without them: in each outer
fold the selection rule (``calibration_scores.choose``) re-applied to the studies' candidates only,
the choice trained and tested on the held-out group as calibrate does. A line per seed (both
estimates, class-balanced and plain, at 0.9; each fold's choice and held-out score), JSON lines to
``--out``.

    python scripts/compare_start_points.py --from arrays8/*.npz --candidates 40 --seeds 0,1,2 --out sp.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sessions.analysis.evaluation.calibration as cal  # noqa: E402
from sessions.analysis.evaluation.calibration_scores import (  # noqa: E402
    DEFAULT_TOLERANCE,
    choose,
    inner_folds,
    live_summary,
    pool,
)
from sessions.analysis.evaluation.calibration_search import SEARCH_RESTARTS, model_scores  # noqa: E402
from sessions.commands._labelled import label_mapping  # noqa: E402
from sessions.sources.recorded import read_recordings  # noqa: E402

THRESHOLDS = cal.DEFAULT_THRESHOLDS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="sources", nargs="+", required=True)
    ap.add_argument("--group-by", default=None)
    ap.add_argument("--candidates", type=int, default=40)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    streams = read_recordings(a.sources, group_by=a.group_by)
    native = tuple(dict.fromkeys(w[2] for s in streams for w in s.windows))
    mapping = label_mapping(None, native, None)
    cache, touches, _, space = cal.search_inputs(streams, mapping)
    print(f"start points: {space.start_points()}", file=sys.stderr)
    studies = SEARCH_RESTARTS * a.candidates
    mc = cal.DEFAULT_MAX_CONTACTS_PER_TRIAL
    for seed in [int(s) for s in a.seeds.split(",") if s]:
        t0 = time.perf_counter()
        res = cal.calibrate(
            streams, mapping=mapping, n_trials=a.candidates, seed=seed, final=False, cache=cache, start_points=True
        )
        parts, line_folds = [], []
        for o, srch in zip(res.outer, res.searches):
            units = srch.units
            test = ~units
            streams_in = sorted(set(touches.stream[units].tolist()))
            folds, _ = inner_folds(touches, units, 5, seed)
            drawn = [c for c in srch.candidates if c.model_from is None and c.number < studies]
            for c in drawn:
                c.eligible, c.model_scores = False, None
            src, fs, cov = choose(
                drawn,
                DEFAULT_TOLERANCE,
                lambda sens: model_scores(cache, touches, space, units, streams_in, folds, sens),
            )
            rep, _, _ = cal.held_out_trials(cache, touches, units, test, src.sensation, fs, cov, THRESHOLDS, mc)
            parts.append(rep)
            after = next(iter(o["test_live"].values()))["balanced_accuracy"]
            before = next(iter(live_summary(rep, THRESHOLDS).values()))["balanced_accuracy"]
            line_folds.append(
                {
                    "held_out": o["held_out"][0],
                    "with": f"{o['feature_set']}/{o['covariance']} #{o['candidate']}",
                    "with_held_out": after,
                    "start_point_chosen": o["candidate"] >= studies,
                    "without": f"{fs}/{cov} #{src.number}",
                    "without_held_out": before,
                }
            )
        w = next(iter(res.nested.values()))
        wo = next(iter(live_summary(pool(parts), THRESHOLDS).values()))
        line = {
            "sources": a.sources[0],
            "seed": seed,
            "with": {k: w[k] for k in ("balanced_accuracy", "accuracy", "trials")},
            "without": {k: wo[k] for k in ("balanced_accuracy", "accuracy", "trials")},
            "folds": line_folds,
            "seconds": time.perf_counter() - t0,
        }
        desc = "; ".join(
            f"{f['held_out']}: {f['without']} {100 * f['without_held_out']:.1f} -> {f['with']} "
            f"{100 * f['with_held_out']:.1f}" + (" (start point)" if f["start_point_chosen"] else "")
            for f in line_folds
        )
        print(f"seed {seed}: balanced without {100 * wo['balanced_accuracy']:.1f} % -> with "
              f"{100 * w['balanced_accuracy']:.1f} % (plain {100 * wo['accuracy']:.1f} -> {100 * w['accuracy']:.1f}, "
              f"{wo['trials']} / {w['trials']} trials; {line['seconds']:.0f} s); {desc}")  # fmt: skip
        sys.stdout.flush()
        if a.out:
            with open(a.out, "a") as fh:
                fh.write(json.dumps(line, default=str) + "\n")
        assert np.isfinite(w["balanced_accuracy"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
