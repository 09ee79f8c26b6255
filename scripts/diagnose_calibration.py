"""Why a nested calibration falls short of a setting found by hand: per outer fold, what the search
chose and how a reference setting (e.g. the best of ``perception_benchmark.py --grid mini``) fared
in the same fold's inner loop.

For each outer fold (leave one group out, as ``calibrate``) the script runs calibrate's own search
(``calibration_search.search``: ``SEARCH_RESTARTS`` studies of ``--candidates``, seed ``--seed`` +
1 + fold) on the training groups, then reports

- the choice: its settings, model, inner match, inner one-contact score (the selection rule's),
  and its held-out live accuracy (the fold's share of calibrate's nested estimate);
- every reference setting (``--ref NAME=JSON``, ``SensationParams`` fields; the default two are the
  seed-8 arrays' best by hand): its inner match and whether the match filter would keep it
  (within the tolerance of the search's best), its models' inner scores (the best, and the
  reference's own model ``--ref-model``), and its held-out live accuracy with its own model and with
  the model its inner scores pick;
- the eligible (segmentation, model) pairs: how many, the held-out accuracy of the one chosen, of
  the best held-out (an oracle) and the rank correlation of inner and held-out scores;
- the candidates proposed near the reference corner (no floor, gate >= 3 taxels).

So the cause reads off the table: a reference never proposed and better inner-scored than the choice
= the space or the budget; proposed (or equal to one) but not chosen = the selection; chosen-like
inner scores that do not hold out = the model / the carry-over.

    python scripts/diagnose_calibration.py --from arrays8/*.npz --candidates 40 --seed 0 --out diag.json

A line per fold to stdout, everything to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sessions.analysis.evaluation.calibration as cal  # noqa: E402
import sessions.analysis.evaluation.calibration_search as one_search  # noqa: E402
from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL  # noqa: E402
from perception.sensation_settings import SensationParams  # noqa: E402
from sessions.analysis.evaluation.calibration_scores import (  # noqa: E402
    DEFAULT_TOLERANCE,
    inner_folds,
    live_summary,
    match_scores,
)
from sessions.analysis.evaluation.calibration_streams import fitted, segmented  # noqa: E402
from sessions.commands._labelled import label_mapping  # noqa: E402
from sessions.sources.recorded import read_recordings  # noqa: E402

THRESHOLDS = (0.9,)
#: the seed-8 realistic arrays' best settings by hand (docs/TEST_ARRAYS.md): ``--grid mini`` and ``small``
DEFAULT_REFS = {
    "mini": {"deadband": 15.0, "min_taxels": 3, "onset": 0.05, "offset": 0.025, "min_frames": 1},
    "small": {
        "deadband": 2.0,
        "min_taxels": 3,
        "onset": 0.05,
        "offset": 0.025,
        "min_frames": 1,
        "baseline_tau_s": 30.0,
    },
}
DEFAULT_REF_MODELS = {"mini": "log-spatial/ml", "small": "log-spatial/ledoit-wolf"}


def _bal(rep) -> float:
    v = next(iter(live_summary(rep, THRESHOLDS).values()))
    return float(v["balanced_accuracy"])


def _short(s: SensationParams) -> str:
    floor = f"floor {s.floor_quantile:.3f}" if s.floor_quantile is not None else "no floor"
    hot = f" hot {s.hot_fraction:.3f}" if s.hot_fraction is not None else ""
    return (
        f"{floor}{hot}, db {s.deadband:.1f}, onset {s.onset:.3f}, off/on {s.offset / s.onset:.2f}, "
        f"mt {s.min_taxels}, mf {s.min_frames}, {s.spike_filter}, tau {s.baseline_tau_s:.0f}"
    )


def _spearman(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 3:
        return float("nan")
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def _ref_scores(cache, touches, space, units, test, streams_in, folds, s, own, mc) -> dict:
    """A reference setting in one outer fold: inner match, its models' inner scores, held out."""
    sens = fitted(s, cache, streams_in)
    _, _, counts, outside = segmented(cache, touches, streams_in, sens)
    m = match_scores(counts, outside, touches, units)
    scores = dict(one_search.model_scores(cache, touches, space, units, streams_in, folds, s))
    scores = {f"{fs}/{cov}": v for (fs, cov), v in scores.items()}
    best_key = max(scores, key=lambda k: scores[k]) if scores else None
    held = {}
    for key in [k for k in dict.fromkeys((best_key, own)) if k]:
        fs, cov = key.split("/")
        r, _, _ = cal.held_out_trials(
            cache, touches, units, test, s, fs, None if cov == "None" else cov, THRESHOLDS, mc
        )
        held[key] = round(_bal(r), 3)
    return {
        "match": m,
        "inner_best_model": best_key,
        "inner_best_score": scores.get(best_key) if best_key else None,
        "inner_own_model_score": scores.get(own) if own else None,
        "held_out": held,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="sources", nargs="+", required=True)
    ap.add_argument("--group-by", default=None)
    ap.add_argument("--candidates", type=int, default=40)
    ap.add_argument("--restarts", type=int, default=one_search.SEARCH_RESTARTS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ref", action="append", default=[], help="NAME=JSON of SensationParams fields (repeatable)")
    ap.add_argument("--ref-model", action="append", default=[], help="NAME=feature_set/covariance")
    ap.add_argument("--refs-only", action="store_true", help="no search: the references' scores per fold only")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    refs = {k: dict(v) for k, v in DEFAULT_REFS.items()} if not a.ref else {}
    ref_models = dict(DEFAULT_REF_MODELS) if not a.ref else {}
    for r in a.ref:
        name, js = r.split("=", 1)
        refs[name] = json.loads(js)
    for r in a.ref_model:
        name, m = r.split("=", 1)
        ref_models[name] = m
    t0 = time.perf_counter()
    streams = read_recordings(a.sources, group_by=a.group_by)
    native = tuple(dict.fromkeys(w[2] for s in streams for w in s.windows))
    cache, touches, base, space = cal.search_inputs(streams, label_mapping(None, native, None))
    ref_sens = {k: replace(base, **v) for k, v in refs.items()}
    groups = sorted(set(touches.group.tolist()))
    outer_fold = np.searchsorted(groups, touches.group)
    mc = DEFAULT_MAX_CONTACTS_PER_TRIAL
    out: dict = {
        "sources": a.sources,
        "seed": a.seed,
        "candidates": a.candidates,
        "space": space.to_dict(),
        "folds": [],
    }
    print("space:", json.dumps([d.to_dict() for d in space.dims if d.kind != "categorical"]), file=sys.stderr)
    chosen_parts = []
    for f in np.unique(outer_fold):
        test = outer_fold == f
        units = ~test
        streams_in = sorted(set(touches.stream[units].tolist()))
        folds, _ = inner_folds(touches, units, 5, a.seed + 1 + int(f))
        if a.refs_only:
            for name, s in ref_sens.items():
                r = _ref_scores(cache, touches, space, units, test, streams_in, folds, s, ref_models.get(name), mc)
                print(
                    f"fold {f} ({groups[int(f)]}) ref {name}: match {r['match']['match']:.3f} inner best "
                    f"{r['inner_best_model']} {r['inner_best_score'] or 0:.3f}; held-out {r['held_out']}"
                )
            sys.stdout.flush()
            continue
        res = one_search.search(cache, touches, space, units, label=f"outer {f}", n_trials=a.candidates,
                                seed=a.seed + 1 + int(f), restarts=a.restarts, thresholds=THRESHOLDS,
                                max_contacts=mc, n_folds=5, tolerance=DEFAULT_TOLERANCE)  # fmt: skip
        c = res.chosen
        rep, _, _ = cal.held_out_trials(
            cache, touches, units, test, c.sensation, c.feature_set, c.covariance, THRESHOLDS, mc
        )
        chosen_parts.append(rep)
        ok = [
            x
            for x in res.candidates
            if not x.error and np.isfinite(x.match.get("match", -np.inf)) and x.model_from is None
        ]
        best_match = max(x.match["match"] for x in ok)
        chosen_inner = (c.model_scores or {}).get(f"{c.feature_set}/{c.covariance}")
        if chosen_inner is None:
            src = next((x for x in res.candidates if x.number == c.number and x.model_scores), None)
            chosen_inner = (src.model_scores or {}).get(f"{c.feature_set}/{c.covariance}") if src else None
        row: dict = {
            "fold": int(f),
            "held_out": groups[int(f)],
            "chosen": {
                "sensation": _short(c.sensation),
                "model": f"{c.feature_set}/{c.covariance}",
                "inner_match": c.match["match"],
                "inner_score": chosen_inner,
                "held_out_balanced": _bal(rep),
            },
            "best_match": best_match,
            "eligible_candidates": sum(1 for x in ok if x.eligible),
            "refs": {},
        }
        # every eligible (segmentation, model) pair: inner score vs held out
        pairs = []
        seen = set()
        for x in ok:
            if not x.eligible or not x.model_scores or x.sensation in seen:
                continue
            seen.add(x.sensation)
            for key, v in x.model_scores.items():
                fs, cov = key.split("/")
                r, _, _ = cal.held_out_trials(
                    cache, touches, units, test, x.sensation, fs, None if cov == "None" else cov, THRESHOLDS, mc
                )
                pairs.append((float(v), _bal(r), x.number, key))
        inner_v = [p[0] for p in pairs]
        held_v = [p[1] for p in pairs]
        top = sorted(pairs, reverse=True)[:5]
        row["pairs"] = {
            "n": len(pairs),
            "segmentations": len(seen),
            "spearman_inner_held_out": _spearman(inner_v, held_v),
            "oracle_held_out": max(held_v) if held_v else None,
            "top5_by_inner": [{"inner": p[0], "held_out": p[1], "candidate": p[2], "model": p[3]} for p in top],
            "median_held_out": float(np.median(held_v)) if held_v else None,
        }
        # the references in this fold's inner loop
        for name, s in ref_sens.items():
            r = _ref_scores(cache, touches, space, units, test, streams_in, folds, s, ref_models.get(name), mc)
            r["eligible"] = bool(r["match"]["match"] >= best_match - DEFAULT_TOLERANCE)
            row["refs"][name] = r
        # candidates proposed near the corner: no floor, gate >= 3
        near = [x for x in ok if x.sensation.floor_quantile is None and x.sensation.min_taxels >= 3]
        row["near_corner"] = {
            "n": len(near),
            "best_match": max((x.match["match"] for x in near), default=None),
            "eligible": sum(1 for x in near if x.eligible),
            "best_inner": max((max(x.model_scores.values()) for x in near if x.model_scores), default=None),
        }
        row["candidates"] = [
            {"n": x.number, "sens": _short(x.sensation), "model": f"{x.feature_set}/{x.covariance}", "match": x.match["match"],
             "eligible": x.eligible, "best_inner": max(x.model_scores.values()) if x.model_scores else None}
            for x in ok
        ]  # fmt: skip
        out["folds"].append(row)
        ch = row["chosen"]
        print(
            f"fold {f} ({groups[int(f)]}): chosen {ch['model']} [{ch['sensation']}] match {ch['inner_match']:.3f} "
            f"(best {best_match:.3f}, {row['eligible_candidates']} eligible) inner {ch['inner_score']} held-out {ch['held_out_balanced']:.3f}; "
            f"pairs {len(pairs)} spearman {row['pairs']['spearman_inner_held_out']:.2f} oracle {row['pairs']['oracle_held_out']}; "
            f"near corner {row['near_corner']}  [{time.perf_counter() - t0:.0f} s]"
        )
        for name, r in row["refs"].items():
            print(
                f"   ref {name}: match {r['match']['match']:.3f} (one {r['match']['one']:.2f} missed {r['match']['missed']:.2f} "
                f"outside {r['match']['outside']:.2f}) eligible {r['eligible']}; inner best {r['inner_best_model']} "
                f"{r['inner_best_score']}, own {r['inner_own_model_score']}; held-out {r['held_out']}"
            )
        sys.stdout.flush()
    from sessions.analysis.evaluation.calibration_scores import pool

    if a.refs_only:
        return 0
    out["nested"] = live_summary(pool(chosen_parts), THRESHOLDS)
    out["seconds"] = time.perf_counter() - t0
    print(f"nested (calibrate's estimate): balanced {100 * _bal(pool(chosen_parts)):.1f} %; {out['seconds']:.0f} s")
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
