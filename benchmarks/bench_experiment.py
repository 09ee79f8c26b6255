"""Benchmark: the paper's full simulated experiment (5,000 trials x 21 thresholds x 3 feature sets).

Measures, in the same run and on the same contacts (the synthetic test sets):
- ``vectorised_s``: ``sessions.analysis.evaluation.experiment.run_experiment`` (fit the three models, log-likelihoods,
  all trials batched with numpy), best of ``--repeat`` runs;
- ``loop_s``: a plain per-draw Python loop doing the same trials: for each trial draw a class, then
  draw contacts one by one and update the posterior (log space, pure Python floats and ``math``)
  until the threshold or the cap. The loop gets the same fitted models and a precomputed
  log-likelihood table (timed with it), so it is a fast baseline, not a strawman;
- ``live_loop_s`` (only with ``--live-loop``, it takes minutes): the same per-draw loop through the live API,
  ``perception.decision.TrialBelief.observe`` (numpy on K-vectors, input checks), as the session
  runner does for every contact.
Prints JSON: wall-clock and process CPU times (best run of each side), ratios, targets (< 2 s,
>= 50x on both wall and CPU time) and the accuracies of both runs at 0.99 (the machine this was
written on is shared; CPU time is the steadier figure).

    .venv/bin/python benchmarks/bench_experiment.py [--iterations 5000] [--repeat 6] [--loop-repeat 2]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import time

import numpy as np

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    FEATURE_SETS,
    PAPER_FEATURE_SETS,
    PAPER_FEATURES,
    PAPER_THRESHOLDS,
)

PAPER_SETS = {fs: FEATURE_SETS[fs] for fs in PAPER_FEATURE_SETS}
from sessions.analysis.evaluation.experiment import run_experiment
from perception.model import TouchModel
from perception.synthetic_datasets import testing_set, training_set


def loop_experiment(train_X, train_y, test_X, test_y, thresholds, iterations, seed, cap):
    """Plain Python: one trial at a time, one draw at a time."""
    rnd = random.Random(seed)
    pools = {}
    accuracy = {}
    for fs, feats in PAPER_SETS.items():
        cols = [PAPER_FEATURES.index(f) for f in feats]
        model = TouchModel(feats).fit(train_X[:, cols], train_y)
        table = model.log_likelihood(test_X[:, cols]).tolist()
        k = len(model.classes)
        pools = [[j for j in range(len(test_y)) if test_y[j] == c] for c in range(k)]
        accuracy[fs] = {}
        for thr in thresholds:
            correct = 0
            for _ in range(iterations):
                c = rnd.randrange(k)
                pool = pools[c]
                lp = [-math.log(k)] * k
                for _n in range(cap):
                    ll = table[pool[rnd.randrange(len(pool))]]
                    lp = [a + b for a, b in zip(lp, ll)]
                    m = max(lp)
                    lse = m + math.log(sum(math.exp(v - m) for v in lp))
                    lp = [v - lse for v in lp]
                    if math.exp(max(lp)) > thr:
                        correct += lp.index(max(lp)) == c
                        break
            accuracy[fs][repr(thr)] = correct / iterations
    return accuracy


def live_loop_experiment(train_X, train_y, test_X, test_y, thresholds, iterations, seed, cap):
    """The per-draw loop through ``TrialBelief`` (the live code path)."""
    from perception.decision import TrialBelief

    rng = np.random.default_rng(seed)
    accuracy = {}
    for fs, feats in PAPER_SETS.items():
        cols = [PAPER_FEATURES.index(f) for f in feats]
        model = TouchModel(feats).fit(train_X[:, cols], train_y)
        table = model.log_likelihood(test_X[:, cols])
        pools = [np.flatnonzero(test_y == c) for c in range(len(model.classes))]
        accuracy[fs] = {}
        for thr in thresholds:
            correct = 0
            for _ in range(iterations):
                c = int(rng.integers(len(pools)))
                belief = TrialBelief(thr, cap)
                while not belief.done:
                    belief.observe(table[pools[c][rng.integers(len(pools[c]))]])
                correct += belief.decided and belief.decision == model.classes[c]
            accuracy[fs][repr(thr)] = correct / iterations
    return accuracy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=6, help="vectorised runs (the best is reported)")
    ap.add_argument("--loop-repeat", type=int, default=2, help="per-draw loop runs (the best is reported)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--live-loop", action="store_true", help="also time the (slow) TrialBelief loop baseline")
    ap.add_argument(
        "--fresh-data",
        action="store_true",
        help="generate and segment the ten synthetic sets now (empty cache) to time that too",
    )
    args = ap.parse_args()

    if args.repeat < 1 or args.loop_repeat < 1:
        ap.error("--repeat and --loop-repeat must be >= 1")
    if args.fresh_data:
        import tempfile

        os.environ["TOUCH_EMOTION_CACHE_DIR"] = tempfile.mkdtemp(prefix="te-bench-cache-")
    t0 = time.perf_counter()
    train, test = training_set(), testing_set()
    data_s = time.perf_counter() - t0
    tX, ty, sX, sy = train.X, train.y(), test.X, test.y()

    times, cpu_times = [], []

    def vectorised_runs(n):
        nonlocal res
        for r in range(n):
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_experiment(tX, ty, sX, sy, iterations=args.iterations, seed=args.seed)
            times.append(time.perf_counter() - t0)
            cpu_times.append(time.process_time() - c0)

    res = None
    # vectorised runs before, between and after the loop runs, so a busy spell on a shared machine
    # does not favour one side; both sides report their best run (wall and CPU)
    loop_times, loop_cpu_times = [], []
    slots = args.loop_repeat + 1
    for slot in range(slots):
        vectorised_runs(args.repeat // slots + (slot < args.repeat % slots))
        if slot == args.loop_repeat:
            break
        t0, c0 = time.perf_counter(), time.process_time()
        loop_acc = loop_experiment(
            tX, ty, sX, sy, PAPER_THRESHOLDS, args.iterations, args.seed, DEFAULT_MAX_CONTACTS_PER_TRIAL
        )
        loop_times.append(time.perf_counter() - t0)
        loop_cpu_times.append(time.process_time() - c0)
    loop_s, loop_cpu = min(loop_times), min(loop_cpu_times)
    live_s = live_acc = None
    if args.live_loop:
        t0 = time.perf_counter()
        live_acc = live_loop_experiment(
            tX, ty, sX, sy, PAPER_THRESHOLDS, args.iterations, args.seed, DEFAULT_MAX_CONTACTS_PER_TRIAL
        )
        live_s = time.perf_counter() - t0
    vec_s, vec_cpu = min(times), min(cpu_times)
    trials = args.iterations * len(PAPER_THRESHOLDS) * len(PAPER_SETS)
    print(
        json.dumps(
            {
                "benchmark": "experiment",
                "trials": trials,
                "iterations": args.iterations,
                "thresholds": len(PAPER_THRESHOLDS),
                "feature_sets": list(PAPER_SETS),
                "data_s": round(data_s, 3),
                "data_fresh": bool(args.fresh_data),  # False: the segmented sets may come from the disk cache
                "vectorised_s": round(vec_s, 4),
                "vectorised_runs_s": [round(t, 4) for t in times],
                "loop_s": round(loop_s, 3),
                "loop_runs_s": [round(t, 3) for t in loop_times],
                "speedup": round(loop_s / vec_s, 1),
                "vectorised_cpu_s": round(vec_cpu, 4),
                "loop_cpu_s": round(loop_cpu, 3),
                "speedup_cpu": round(loop_cpu / vec_cpu, 1),
                "live_loop_s": None if live_s is None else round(live_s, 3),
                "speedup_vs_live_loop": None if live_s is None else round(live_s / vec_s, 1),
                "target_s": 2.0,
                "target_speedup": 50,
                # both ratios: on a loaded machine the long loop is preempted more than the short runs,
                # which inflates the wall-clock ratio; the CPU-time ratio is the steadier one
                "meets_targets": bool(vec_s < 2.0 and loop_s / vec_s >= 50 and loop_cpu / vec_cpu >= 50),
                "load_average_1min": round(os.getloadavg()[0], 2),
                "accuracy_at_0.99": {
                    "vectorised": {fs: round(res.accuracy(fs, 0.99), 4) for fs in PAPER_SETS},
                    "loop": {fs: round(loop_acc[fs]["0.99"], 4) for fs in PAPER_SETS},
                    "live_loop": None
                    if live_acc is None
                    else {fs: round(live_acc[fs]["0.99"], 4) for fs in PAPER_SETS},
                },
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
