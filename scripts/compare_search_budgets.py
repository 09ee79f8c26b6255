"""Search budgets of ``calibrate`` compared on the same searches, by their nested estimates.

Optuna's TPE sampler proposes trial n from the trials before it only, so the first N candidates of a
search of M > N candidates are the candidates of a search of N (same seed): one long search per
outer fold gives every shorter budget. This runs, for each outer fold (leave one group out, as
``calibrate``), one search of ``--max`` candidates with calibrate's seed (``--seed`` + 1 + fold) and
``--restarts`` more studies of ``--candidates`` each with other seeds (+ 1000 r; every search here
one study, ``restarts=1``, pooled by this script), then applies the
selection rule (``calibration_scores.choose``; the models' inner scores computed once per
segmentation and shared) to:

- ``cN``: the first N candidates of calibrate's search (N in ``--budgets``; ``c<candidates>`` is
  one-study calibrate's choice; with ``--restarts 1``, ``r2x<candidates>`` is calibrate's current
  choice (``SEARCH_RESTARTS`` = 2; grid-touch-dev at 40, seed 0: 81.7 and 73.7 %, calibrate's
  estimates before and after the restarts);
- ``rKxN``: K independent searches of N = ``--candidates`` pooled before the choice (cost K x);
  ``rKx(N/K)``: their first N / K candidates each, pooled (the cost of one search of N);
- ``cN@tT``: the first N with the match tolerance T (``--tolerances``);
- ``cN@phP``: the first N, each model's inner score averaged over P partitions of the inner folds
  (``--phases``): where the inner folds are stratified in recorded order (one group left), the
  contiguous runs cut at P phases (run boundaries shifted by 1/P of a run, wrapping round); grouped
  inner folds have one partition only, so the variant equals ``cN`` there.

Each choice is trained on the training groups and tested on the held-out group as calibrate's
outer loop does (settings fitted on the training groups, live protocol in order at 0.9); the
outer folds' trials are pooled. The final search is not run.

    python scripts/compare_search_budgets.py --from sitting0.npz sitting2.npz --candidates 40 --max 80 --seed S

A line per variant to stdout (class-balanced, plain, trials), everything to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import sessions.analysis.evaluation.calibration as cal
import sessions.analysis.evaluation.calibration_search as one_search
from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL
from sessions.analysis.evaluation.calibration_scores import (
    DEFAULT_TOLERANCE,
    inner_folds,
    live_summary,
    pool,
)
from sessions.analysis.evaluation.calibration_scores import choose as pair_rule
from sessions.analysis.evaluation.calibration_streams import Touches
from sessions.commands._labelled import label_mapping
from sessions.sources.recorded import read_recordings

THRESHOLDS = (0.9,)


def _capture(store: list):
    """A stand-in for ``calibration.choose`` inside ``search``: keeps the search's model scorer and
    returns the first scored candidate with its own model (so ``with_model`` adds nothing)."""

    def rule(candidates, tolerance, model_scores):
        store.append(model_scores)
        ok = [c for c in candidates if not c.error and np.isfinite(c.match.get("match", -np.inf))]
        c = ok[0] if ok else candidates[0]
        return c, c.feature_set, c.covariance

    return rule


def phase_folds(touches: Touches, units: np.ndarray, n_folds: int, phase: float) -> np.ndarray:
    """``inner_folds``'s folds in recorded order with each class's run boundaries shifted by
    ``phase`` (0 <= phase < 1) of a run, wrapping round (phase 0: ``inner_folds`` itself)."""
    folds, _ = inner_folds(touches, units, n_folds, 0)
    k = int(folds.max()) + 1
    idx = np.flatnonzero(folds >= 0)
    cls = touches.cls[idx]
    for c in np.unique(cls):
        m = idx[cls == c]
        n = len(m)
        folds[m] = (np.floor(np.arange(n) * k / n + phase).astype(np.int64)) % k
    return folds


def _phase_scorer(cache, touches, space, units, phases: int):
    """Model scores averaged over ``phases`` partitions of the inner folds (None: grouped inner
    folds, which have one partition)."""
    _, kind = inner_folds(touches, units, 5, 0)
    if kind == "grouped" or phases < 2:
        return None
    streams = sorted(set(touches.stream[units].tolist()))
    parts = [phase_folds(touches, units, 5, p / phases) for p in range(phases)]
    memo: dict = {}

    def scored(sens):
        if sens not in memo:
            runs = [dict(one_search.model_scores(cache, touches, space, units, streams, f, sens)) for f in parts]
            runs = [r for r in runs if r]
            memo[sens] = [(pair, float(np.mean([r[pair] for r in runs]))) for pair in runs[0]] if runs else []
        return memo[sens]

    return scored


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="sources", nargs="+", required=True)
    ap.add_argument("--group-by", default=None)
    ap.add_argument("--candidates", type=int, default=40, help="calibrate's --candidates (restarts' length)")
    ap.add_argument("--max", type=int, default=80, help="length of calibrate's-seed search")
    ap.add_argument("--budgets", default="", help="first-N prefixes, e.g. 20,40,80 (default: candidates, max)")
    ap.add_argument("--restarts", type=int, default=1, help="extra searches of --candidates (other seeds)")
    ap.add_argument("--tolerances", default="0.05,0.2", help="match tolerances tried on each budget")
    ap.add_argument("--phases", type=int, default=3, help="partitions averaged by the cN@phP variants")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    streams = read_recordings(a.sources, group_by=a.group_by)
    native = tuple(dict.fromkeys(w[2] for s in streams for w in s.windows))
    mapping = label_mapping(None, native, None)
    cache, touches, _, space = cal.search_inputs(streams, mapping)
    groups = sorted(set(touches.group.tolist()))
    if len(groups) < 2:
        raise SystemExit("compare_search_budgets: needs two or more groups (leave one group out)")
    outer_fold = np.searchsorted(groups, touches.group)
    budgets = sorted({int(b) for b in a.budgets.split(",") if b} | {a.candidates, a.max})
    tolerances = [float(t) for t in a.tolerances.split(",") if t]
    opts = dict(
        thresholds=THRESHOLDS, max_contacts=DEFAULT_MAX_CONTACTS_PER_TRIAL, n_folds=5, tolerance=DEFAULT_TOLERANCE
    )
    picks: dict[str, list] = {}
    for f in np.unique(outer_fold):
        units = outer_fold != f
        scorers: list = []
        one_search.choose = _capture(scorers)
        runs = []
        for r in range(a.restarts + 1):
            n = a.max if r == 0 else a.candidates
            res = one_search.search(cache, touches, space, units, label=f"outer {f} r{r}", n_trials=n,
                             seed=a.seed + 1 + int(f) + one_search.RESTART_SEED_STEP * r, restarts=1, **opts)  # fmt: skip
            runs.append([c for c in res.candidates if c.model_from is None])
            print(f"fold {f} search {r}: {n} candidates, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        memo: dict = {}

        def scored(sens, _score=scorers[0]):  # every search of this fold has the same folds and touches
            if sens not in memo:
                memo[sens] = _score(sens)
            return memo[sens]

        phased = _phase_scorer(cache, touches, space, units, a.phases)

        def pick(cands, tol, scorer=scored):
            for c in cands:
                c.eligible, c.model_scores = False, None
            return pair_rule(cands, tol, scorer)

        for n in budgets:
            picks.setdefault(f"c{n}", []).append(pick(runs[0][:n], DEFAULT_TOLERANCE))
            for tol in tolerances:
                picks.setdefault(f"c{n}@t{tol:g}", []).append(pick(runs[0][:n], tol))
            if phased is not None:
                picks.setdefault(f"c{n}@ph{a.phases}", []).append(pick(runs[0][:n], DEFAULT_TOLERANCE, phased))
        for k in range(2, a.restarts + 2):
            pooled = [c for run in [runs[0][: a.candidates]] + runs[1:k] for c in run]
            picks.setdefault(f"r{k}x{a.candidates}", []).append(pick(pooled, DEFAULT_TOLERANCE))
            part = a.candidates // k
            pooled = [c for run in [runs[0]] + runs[1:k] for c in run[:part]]
            picks.setdefault(f"r{k}x{part}", []).append(pick(pooled, DEFAULT_TOLERANCE))
    out: dict = {"sources": a.sources, "candidates": a.candidates, "max": a.max, "seed": a.seed, "variants": {}}
    for name, chosen in picks.items():
        parts, folds = [], []
        for f, (src, fs, cov) in zip(np.unique(outer_fold), chosen):
            test = outer_fold == f
            rep, _, _ = cal.held_out_trials(
                cache, touches, ~test, test, src.sensation, fs, cov, THRESHOLDS, opts["max_contacts"]
            )
            parts.append(rep)
            folds.append({"candidate": src.number, "search": src.search, "model": f"{fs}/{cov}"})
        out["variants"][name] = {"nested": live_summary(pool(parts), THRESHOLDS), "outer_folds": folds}
    out["seconds"] = time.perf_counter() - t0
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(out, fh, indent=1, default=str)
    for name, r in out["variants"].items():
        v = next(iter(r["nested"].values()))
        print(f"seed {a.seed} {name}: balanced {100 * v['balanced_accuracy']:.1f} %, "
              f"{100 * v['accuracy']:.1f} % of {v['trials']}")  # fmt: skip
    print(f"{out['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
