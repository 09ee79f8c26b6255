"""Selection rules of ``calibrate`` compared on the same searches, by their nested estimates.

``calibrate``'s rule (``calibration_scores.choose``) runs after each search's ``study.optimize``
and the sampler optimises the drawn candidates' (match, live accuracy), so a search's proposals do
not depend on the rule. This runs the nested calibrate once (leave one group out, the final
search skipped) with ``calibration.choose`` wrapped: every outer search records each rule's
choice (the models' inner scores computed once and shared), the search itself keeps the current
rule's. Each rule's outer-fold choices are then trained and tested on the held-out group as
``calibrate``'s outer loop does (settings fitted on the training groups, live protocol in order)
and pooled; the current rule's pooled estimate is checked equal to ``calibrate``'s own.

Rules:

- ``pair`` (the current one): the best single (segmentation, model) pair by inner one-contact
  class-balanced accuracy;
- ``mean`` (measured, not taken; docs/CALIBRATION.md "Selection"): the model with the best score
  averaged over the eligible segmentations, on the eligible segmentation with the best match.

    python scripts/compare_selection_rules.py --from arrays/*.npz --candidates 30 --seed 0 --out rules.json

Progress lines go to stderr, a summary to stdout, everything (per rule and outer fold) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import sessions.analysis.evaluation.calibration as cal
import sessions.analysis.evaluation.calibration_search as one_search
from sessions.analysis.evaluation.calibration_scores import choose as pair_rule
from sessions.analysis.evaluation.calibration_scores import live_summary, pool
from sessions.analysis.evaluation.calibration_streams import StreamCache, Touches
from sessions.commands._labelled import label_mapping
from sessions.sources.recorded import read_recordings


def mean_rule(candidates, tolerance, model_scores):
    """The model with the best inner score averaged over the eligible segmentations (ties: the
    earlier model, i.e. fewer features), on the eligible segmentation with the best match (ties:
    the earlier candidate); the match filter and the scores are ``pair_rule``'s."""
    pair_rule(candidates, tolerance, model_scores)  # the filter (marks eligible), the scores
    seen: dict = {}
    for c in candidates:
        if c.eligible and c.sensation not in seen:
            seen[c.sensation] = (c, dict(model_scores(c.sensation)))
    scored = [(c, sc) for c, sc in seen.values() if sc]
    if not scored:
        winner = max((c for c in candidates if c.eligible), key=lambda c: c.accuracy)
        return winner, winner.feature_set, winner.covariance
    models = list(dict.fromkeys(pair for _, sc in scored for pair in sc))
    mean = {pair: float(np.mean([sc[pair] for _, sc in scored if pair in sc])) for pair in models}
    fs, cov = max(models, key=lambda pair: mean[pair])
    winner = max((c for c, sc in scored if (fs, cov) in sc), key=lambda c: c.match["match"])
    return winner, fs, cov


RULES = {"pair": pair_rule, "mean": mean_rule}
CURRENT = "pair"
_records: dict[str, dict] = {}


def _every_rule(candidates, tolerance, model_scores):
    memo: dict = {}

    def scores(sens):
        if sens not in memo:
            memo[sens] = model_scores(sens)
        return memo[sens]

    picks = {name: rule(candidates, tolerance, scores) for name, rule in RULES.items()}
    _records[candidates[0].search] = {"picks": picks, "scores": memo}
    return picks[CURRENT]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="sources", nargs="+", required=True, help="labelled sources (as calibrate --from)")
    ap.add_argument("--group-by", default=None, help="group of a recording (as calibrate --group-by)")
    ap.add_argument("--candidates", type=int, default=50, help="candidates per search (as calibrate)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    streams = read_recordings(a.sources, group_by=a.group_by)
    native = tuple(dict.fromkeys(w[2] for s in streams for w in s.windows))
    mapping = label_mapping(None, native, None)
    cache = StreamCache(streams)
    one_search.choose = _every_rule  # the searches' own choice stays the current rule's
    result = cal.calibrate(cache.streams, mapping=mapping, n_trials=a.candidates, seed=a.seed, final=False, cache=cache)
    touches = Touches.of(cache.streams, mapping, idle_s=cache.idle_seconds())
    groups = sorted(set(touches.group.tolist()))
    if len(groups) < 2:
        raise SystemExit("compare_selection_rules: needs two or more groups (leave one group out)")
    outer_fold = np.searchsorted(groups, touches.group)
    out: dict = {"sources": a.sources, "candidates": a.candidates, "seed": a.seed, "current": CURRENT, "rules": {}}
    for name in RULES:
        parts, folds = [], []
        for f, res in zip(np.unique(outer_fold), result.searches):
            src, fs, cov = _records[res.label]["picks"][name]
            test = outer_fold == f
            rep, _, _ = cal.held_out_trials(
                cache, touches, ~test, test, src.sensation, fs, cov, result.thresholds, result.settings["max_contacts"]
            )
            parts.append(rep)
            inner = dict(_records[res.label]["scores"].get(src.sensation, []))
            folds.append(
                {
                    "search": res.label,
                    "candidate": src.number,
                    "model": f"{fs}/{cov}",
                    "inner_match": src.match["match"],
                    "inner_score": inner.get((fs, cov)),
                    "test_live": live_summary(rep, result.thresholds),
                }
            )
        out["rules"][name] = {"nested": live_summary(pool(parts), result.thresholds), "outer_folds": folds}
    same = json.dumps(out["rules"][CURRENT]["nested"], sort_keys=True, default=str)
    out["current_is_calibrates_estimate"] = same == json.dumps(result.nested, sort_keys=True, default=str)
    out["seconds"] = time.perf_counter() - t0
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(out, fh, indent=1, default=str)
    for name, r in out["rules"].items():
        for v in r["nested"].values():
            print(
                f"{name} @{v['threshold']:g}: balanced {100 * v['balanced_accuracy']:.1f} %, "
                f"{100 * v['accuracy']:.1f} % of {v['trials']} trials, {v['forced']} forced; "
                + ", ".join(
                    f"{fo['search'].split(': ')[-1]} {fo['model']} #{fo['candidate']}" for fo in r["outer_folds"]
                )
            )
    print(f"{CURRENT} = calibrate's estimate: {out['current_is_calibrates_estimate']}; {out['seconds']:.0f} s")
    return 0 if out["current_is_calibrates_estimate"] else 1


if __name__ == "__main__":
    sys.exit(main())
