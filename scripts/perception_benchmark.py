"""Leave-one-group-out measurements of the perception on labelled recordings, printed as JSON.

For any labelled sources ``evaluate --from`` reads (import files, session folders, ...), grouped by
participant (or any metadata key, ``--group-by``), per held-out group and pooled:

- the live protocol in order at a threshold (``evaluate``'s "in-order repeated": the class's next
  recorded touches until decided): class-balanced accuracy, contacts and touches per decision,
  undecided trials;
- segmentation quality: labelled touches with exactly one contact, with none, with several, and
  contacts outside every labelled touch;

for each configuration asked for (``--configs``):

- ``default``: the sources' default sensation settings, every feature set;
- ``auto``: ``--sensation auto`` chosen inside each fold on the training groups only;
- ``grid``: the best setting found by hand, an exhaustive grid over the sensation flags (those
  ``SensationParams`` has) x the feature sets (x the covariances, when the model has them), each
  scored leave-one-group-out; the best is chosen on the same folds it is scored on, so it is an
  optimistic reference (the figure a nested search such as ``calibrate`` must come close to);
- ``raw``: an RBF SVM on each touch's mean frame (``evaluation.baselines.raw_svm_predictions``,
  the project's raw baseline), same folds.

    python scripts/perception_benchmark.py --from arrays/*.npz --configs default,auto,grid,raw
    python scripts/perception_benchmark.py --from ../shared/data/grid-touch-dev/*.npz --group-by participant

Progress goes to stderr, the JSON to stdout (and to ``--out``).
"""

from __future__ import annotations

import argparse
import inspect
import itertools
import json
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# the project's modules are imported where they are used: the script also measures other checkouts,
# and takes what they have (calibrate's stream cache, the covariance estimators) when they have it

#: grid levels per SensationParams field (only the fields the installed SensationParams has are used;
#: ``offset`` follows ``onset`` / 2; a tuple key sets several fields together). Raw units on the
#: 0..255 scale, seconds, frames, taxels, quantiles and fractions of idle frames.
GRID_LEVELS = {
    "small": {  # the floor removes the resting level, so with it the dead band stays at the default
        ("floor_quantile", "hot_fraction", "deadband"): ((None, None, 2.0), (None, None, 15.0), (0.99, 0.05, 2.0)),
        "min_taxels": (1, 3),
        "onset": (0.05, 0.15, 0.3),
        "min_frames": (1, 3),
        "spike_filter": ("none", "median"),
        "baseline_tau_s": (0.0, 30.0),
    },
    "full": {
        ("floor_quantile", "hot_fraction"): ((None, None), (0.95, 0.05), (0.99, 0.05), (0.99, 0.2)),
        "min_taxels": (1, 2, 4),
        "deadband": (2.0, 15.0, 40.0),
        "onset": (0.03, 0.07, 0.15, 0.3),
        "min_frames": (1, 2, 3),
        "spike_filter": ("none", "median"),
        "baseline_tau_s": (0.0, 30.0),
    },
    "mini": {  # a cut of small for slow machines: the floor without median, min frames 1
        ("floor_quantile", "hot_fraction", "deadband", "spike_filter"): (
            (None, None, 15.0, "none"),
            (None, None, 15.0, "median"),
            (0.99, 0.05, 2.0, "none"),
        ),
        "min_taxels": (1, 3),
        "onset": (0.05, 0.15, 0.3),
        "min_frames": (1,),
        "baseline_tau_s": (0.0, 30.0),
    },
    "v1": {  # the version-1 flags only (what main had before the sensation v2 pieces)
        "deadband": (2.0, 15.0, 40.0),
        "onset": (0.05, 0.15, 0.3),
        "min_frames": (1, 3),
        "spike_filter": ("none", "median"),
        "baseline_tau_s": (0.0, 30.0),
    },
    "tiny": {"deadband": (2.0, 40.0), "onset": (0.1,), "min_frames": (2,)},
}


#: ``touch-emotion train``'s default feature set, the headline of default and auto
DEFAULT_FEATURE_SET = "both"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------------
# data
# ------------------------------------------------------------------------------------------------
def _needs_folds(params) -> bool:
    """True when the settings learn state from idle frames (the per-taxel floor): then it is fitted
    on each fold's training groups only."""
    return bool(getattr(params, "needs_floor", False)) and getattr(params, "taxel_floor", None) is None


def _classes(labels):
    from perception.constants import TOUCH_CLASSES

    present = list(dict.fromkeys(labels))
    return tuple([c for c in TOUCH_CLASSES if c in present] + [c for c in present if c not in TOUCH_CLASSES])


# ------------------------------------------------------------------------------------------------
# scoring
# ------------------------------------------------------------------------------------------------
def _run_folds(contact_touch, touch_class, touch_fold, k):
    """The folds ``evaluation.evaluate`` runs the in-order protocols on, in its order, with the
    touches of each: [(fold, touch indices)]. It skips a fold with < 2 trained classes or no
    evaluated test touch; a fold whose test touches have no contact at all (settings that leave a
    group unsegmented) is run, its trials undecided. ``_score_data`` checks the slices against
    evaluate's own per-fold accuracies."""
    c_class, c_fold = touch_class[contact_touch], touch_fold[contact_touch]
    used = c_class >= 0
    out = []
    for f in np.unique(touch_fold):
        tr = used & (c_fold != f)
        touches = np.flatnonzero((touch_fold == f) & (touch_class >= 0))
        if len(np.unique(c_class[tr])) < 2 or not len(touches):
            continue
        out.append((int(f), touches))
    return out


def _evaluate_kwargs():
    from sessions.analysis.evaluation.cross_validation import evaluate

    return set(inspect.signature(evaluate).parameters)


def _score_data(
    data, classes, fold_of_group, wanted_folds, feature_sets, threshold, trials, max_contacts, seed, covariance=None
):
    """Evaluate segmented ``data`` on the folds ``fold_of_group`` (group -> fold); per feature set
    the repeated in-order results of the folds in ``wanted_folds`` (fold -> group name)."""
    from perception.constants import FEATURES
    from sessions.analysis.evaluation.cross_validation import evaluate
    from sessions.analysis.evaluation.scores import balanced_accuracy

    X, owner = data.contact_arrays(FEATURES)
    labels = data.labels
    touch_class = np.array([classes.index(x) if x in classes else -1 for x in labels], np.int64)
    groups = data.groups
    touch_fold = np.array([fold_of_group[g] for g in groups], np.int64)
    k = len(classes)
    out = {fs: {} for fs in feature_sets}
    if len(owner) == 0:
        return out
    kwargs = dict(
        feature_sets=tuple(feature_sets),
        thresholds=(threshold,),
        trials=trials,
        seed=seed,
        max_contacts=max_contacts,
        baselines=("gaussian",),
        confusion_thresholds=(threshold,),
        touch_group=groups,
    )
    if covariance is not None:
        kwargs["covariance"] = covariance
    try:
        res = evaluate(X, owner, touch_class, touch_fold, classes, **kwargs)
    except Exception as exc:  # a candidate no fold can be evaluated on scores nothing
        if type(exc).__name__ in ("ConfigError", "BadInputError"):
            return out
        raise
    h = int(np.flatnonzero(np.isclose(res.thresholds, threshold))[0])
    runs = _run_folds(owner, touch_class, touch_fold, k)
    for fs in feature_sets:
        rep = res.in_order_repeated[fs]
        # the slices are evaluate's folds: as many, each with evaluate's accuracy, covering its trials
        assert len(runs) == len(res.in_order_repeated_fold_accuracy[fs]), (len(runs), res.settings["fold_notes"])
        start = 0
        for j, (f, touches) in enumerate(runs):
            sl = slice(start, start + len(touches))
            start += len(touches)
            s = rep.started[h, sl]
            acc = balanced_accuracy(rep.true[sl][s], rep.decided[h, sl][s], k)
            check = float(res.in_order_repeated_fold_accuracy[fs][j][h])
            assert np.isclose(acc, check, equal_nan=True), (f, acc, check)
            if f not in wanted_folds:
                continue
            n = int(s.sum())
            out[fs][wanted_folds[f]] = {
                "accuracy": acc,
                "trials": n,
                "contacts_per_decision": float(rep.contacts[h, sl][s].mean()) if n else None,
                "touches_per_decision": float(rep.touches[h, sl][s].mean()) if n else None,
                "undecided": int((rep.decided[h, sl][s] < 0).sum()),
                "ran_out": int(rep.ran_out[h, sl][s].sum()),
                "_true": rep.true[sl][s].tolist(),
                "_decided": rep.decided[h, sl][s].tolist(),
            }
        assert start == rep.started.shape[1], (start, rep.started.shape[1])
    return out


def _segmentation(data, group=None) -> dict:
    touches = [t for t in data.touches if group is None or t.group == group]
    n = np.array([len(t.contacts) for t in touches])
    idle = sum(int(s.get("idle_contacts", 0)) for s in data.sources if group is None or s.get("group") == group)
    return {
        "touches": int(len(n)),
        "exactly_one_contact": int(np.sum(n == 1)),
        "no_contact": int(np.sum(n == 0)),
        "several_contacts": int(np.sum(n > 1)),
        "idle_contacts": idle,
        "exactly_one_share": float(np.mean(n == 1)) if len(n) else None,
    }


def _pool(per_group: dict, k: int) -> dict:
    """Pooled figures over the held-out groups (class-balanced accuracy over all their trials, as
    ``evaluate`` pools its folds) and the mean of the per-group accuracies."""
    from sessions.analysis.evaluation.scores import balanced_accuracy

    rows = [r for r in per_group.values() if r]
    if not rows:
        return {"accuracy": None, "mean_group_accuracy": None, "trials": 0}
    true = np.concatenate([r["_true"] for r in rows]).astype(np.int64)
    dec = np.concatenate([r["_decided"] for r in rows]).astype(np.int64)
    n = sum(r["trials"] for r in rows)
    w = lambda key: float(sum(r[key] * r["trials"] for r in rows if r[key] is not None) / max(n, 1))  # noqa: E731
    accs = [r["accuracy"] for r in rows if r["accuracy"] == r["accuracy"]]
    return {
        "accuracy": balanced_accuracy(true, dec, k),
        "mean_group_accuracy": float(np.mean(accs)) if accs else None,
        "trials": n,
        "contacts_per_decision": w("contacts_per_decision"),
        "touches_per_decision": w("touches_per_decision"),
        "undecided": sum(r["undecided"] for r in rows),
        "groups_scored": len(rows),
    }


def _strip(per_group: dict) -> dict:
    return {g: ({k: v for k, v in r.items() if not k.startswith("_")} if r else None) for g, r in per_group.items()}


class Bench:
    """Streams read once; configurations scored leave-one-group-out on them."""

    def __init__(self, paths, group_by, threshold, trials, max_contacts, seed, feature_sets=None):
        from perception.constants import FEATURE_SETS
        from sessions.sources.recorded import read_recordings

        self.streams = read_recordings(paths, group_by=group_by)
        self.groups = sorted({s.group for s in self.streams})
        if len(self.groups) < 2:
            raise SystemExit(f"perception_benchmark: need >= 2 groups, got {self.groups} (--group-by)")
        self.classes = _classes([w[2] for s in self.streams for w in s.windows])
        self.threshold, self.trials, self.max_contacts, self.seed = threshold, trials, max_contacts, seed
        self.feature_sets = tuple(feature_sets or FEATURE_SETS)
        self.fold_of_group = {g: i for i, g in enumerate(self.groups)}
        try:  # calibrate's cache of stream arrays and contacts per settings, when main has it
            from sessions.analysis.evaluation.calibration_streams import StreamCache

            self.cache = StreamCache(self.streams)
        except ImportError:
            self.cache = None
        self.covariances = (None,)
        if "covariance" in _evaluate_kwargs():  # the model's estimators, "ml" (the paper's) first
            from perception.model import COVARIANCES

            self.covariances = tuple(COVARIANCES)

    def build(self, params):
        """``labelled_touches.build`` of every stream (contacts from the cache when there is one)."""
        from sessions.analysis.evaluation.labelled_touches import build

        if self.cache is None:
            return build(self.streams, params)
        return build(self.streams, params, contacts=[self.cache.contacts(i, params) for i in range(len(self.streams))])

    def fit_floor(self, params, train_groups):
        """``params`` with the taxel floor learnt on the idle frames of the training groups only."""
        from sessions.analysis.evaluation.idle import learn_floor

        idx = [i for i, s in enumerate(self.streams) if s.group in train_groups]
        if self.cache is not None and hasattr(self.cache, "idle"):
            from perception.frame_filters import fit_taxel_floor

            return fit_taxel_floor(params, self.cache.idle(idx))
        return learn_floor([self.streams[i] for i in idx], params)

    def score(self, params_for_fold, covariance=None, feature_sets=None):
        """Score settings: ``params_for_fold(train_streams) -> SensationParams`` (None: the same
        settings for every fold, given as ``params_for_fold.fixed``)."""
        feature_sets = tuple(feature_sets or self.feature_sets)
        fixed = getattr(params_for_fold, "fixed", None)
        per = {fs: {} for fs in feature_sets}
        seg_groups, used = {}, {}
        if fixed is not None:
            data = self.build(fixed)
            folds = {i: g for g, i in self.fold_of_group.items()}
            got = _score_data(
                data,
                self.classes,
                self.fold_of_group,
                folds,
                feature_sets,
                self.threshold,
                self.trials,
                self.max_contacts,
                self.seed,
                covariance,
            )
            for fs in feature_sets:
                per[fs] = {g: got[fs].get(g) for g in self.groups}
            seg_groups = {g: _segmentation(data, g) for g in self.groups}
            seg_all = _segmentation(data)
            used = {"all": data.sensation.to_dict()}
        else:
            seg_all = {
                "touches": 0,
                "exactly_one_contact": 0,
                "no_contact": 0,
                "several_contacts": 0,
                "idle_contacts": 0,
            }
            for g in self.groups:
                train = [s for s in self.streams if s.group != g]
                p = params_for_fold(self, g, train)
                data = self.build(p)
                # two folds: the held-out group (0) and the rest (1); the training groups keep their
                # own streams for the live protocol (touch_group)
                fog = {x: (0 if x == g else 1) for x in self.groups}
                got = _score_data(
                    data,
                    self.classes,
                    fog,
                    {0: g},
                    feature_sets,
                    self.threshold,
                    self.trials,
                    self.max_contacts,
                    self.seed,
                    covariance,
                )
                for fs in feature_sets:
                    per[fs][g] = got[fs].get(g)
                seg_groups[g] = _segmentation(data, g)
                for key in seg_all:
                    seg_all[key] += seg_groups[g][key]
                used[g] = data.sensation.to_dict()
            seg_all["exactly_one_share"] = seg_all["exactly_one_contact"] / max(seg_all["touches"], 1)
        k = len(self.classes)
        return {
            "sensation": used,
            "covariance": covariance,
            "segmentation": {"pooled": seg_all, "per_group": seg_groups},
            "feature_sets": {fs: {"pooled": _pool(per[fs], k), "per_group": _strip(per[fs])} for fs in feature_sets},
        }


def _fixed(params):
    f = lambda bench, group, train: params  # noqa: E731
    f.fixed = params
    return f


def _with_floor(params):
    """Settings whose floor is fitted inside each fold, on the training groups' idle frames."""

    def f(bench, group, train):
        return bench.fit_floor(params, {s.group for s in train})

    return f


def _auto(bench, group, train):
    """``--sensation auto`` chosen on the training groups only (its floor, if any, learnt on them)."""
    from sessions.analysis.evaluation.sensation_search import choose_sensation

    return choose_sensation(train)[0]


def _best_fs(result):
    rows = [
        (v["pooled"]["accuracy"] if v["pooled"]["accuracy"] is not None else -1, fs)
        for fs, v in result["feature_sets"].items()
    ]
    acc, fs = max(rows)
    return fs, acc


def grid_candidates(levels: dict):
    """Every combination of the levels of the fields the installed ``SensationParams`` has (offset =
    onset / 2; a tuple key sets its fields together). Returns ``(candidates, field names)``."""
    from perception.sensation_settings import SensationParams

    have = {f.name for f in fields(SensationParams)}
    keys = [k for k in levels if all(x in have for x in (k if isinstance(k, tuple) else (k,)))]
    names = [x for k in keys for x in (k if isinstance(k, tuple) else (k,))]
    out = []
    for combo in itertools.product(*(levels[k] for k in keys)):
        kw = {}
        for k, v in zip(keys, combo):
            kw.update(zip(k, v) if isinstance(k, tuple) else {k: v})
        if "onset" in kw and "offset" in have:
            kw["offset"] = kw["onset"] / 2
        try:
            out.append(SensationParams(**kw))
        except Exception as exc:  # an invalid combination (the params validate themselves)
            _log(f"  grid: skipped {kw}: {exc}")
    return out, names


def settings_from(path):
    """The distinct sensation settings of an earlier run's grid 'top' table, best first."""
    from perception.sensation_settings import SensationParams

    top = json.loads(Path(path).read_text())["configs"]["grid"]["top"]
    seen, out, names = set(), [], []
    for row in top:
        kw = dict(row["sensation"])
        key = json.dumps(kw, sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        names = names or list(kw)
        if "onset" in kw:
            kw["offset"] = kw["onset"] / 2
        out.append(SensationParams(**kw))
    return out, names


def raw_baseline(bench: Bench) -> dict:
    """RBF SVM on each labelled touch's mean frame (the project's raw-svm setting), leave one group out."""
    from sessions.analysis.evaluation.baselines import raw_svm_predictions
    from sessions.analysis.evaluation.scores import balanced_accuracy
    from sessions.analysis.evaluation.idle import stream_arrays

    X, y, g = [], [], []
    for s in bench.streams:
        v, t, _ = stream_arrays(s)
        for a, b, label, _i in s.windows:
            i, j = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
            if j > i and label in bench.classes:
                X.append(np.asarray(v[i:j], np.float64).mean(0))
                y.append(bench.classes.index(label))
                g.append(s.group)
    X, y, g = np.array(X), np.array(y), np.array(g)
    folds = np.array([bench.fold_of_group[x] for x in g])
    pred = raw_svm_predictions(X, y, folds)
    k = len(bench.classes)
    per = {grp: balanced_accuracy(y[g == grp], pred[g == grp], k) for grp in bench.groups}
    return {
        "description": "RBF SVM (C=100, gamma scale, balanced) on each labelled touch's mean frame, "
        "leave one group out",
        "touches": int(len(y)),
        "pooled": {
            "accuracy": balanced_accuracy(y, pred, k),
            "mean_group_accuracy": float(np.mean(list(per.values()))),
        },
        "per_group": per,
    }


def calibrate_estimate(paths, group_by, threshold, trials, seed) -> dict:
    """``touch-emotion calibrate --json`` on the same sources (a real subprocess): its nested
    leave-one-group-out estimate and the settings it chose, as it prints them."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "sessions",
            "calibrate",
            "--from",
            *map(str, paths),
            "--threshold",
            str(threshold),
            "--candidates",
            str(trials),
            "--seed",
            str(seed),
            "--out",
            str(Path(tmp) / "model.json"),
            "--report",
            str(Path(tmp) / "report"),
            "--no-plots",
            "--json",
        ]
        if group_by:
            cmd += ["--group-by", group_by]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            return {"error": (r.stderr.strip().splitlines() or ["calibrate failed"])[-1], "command": " ".join(cmd[2:])}
        return {
            "command": "touch-emotion " + " ".join(cmd[3:]),
            "seconds": round(time.perf_counter() - t0, 1),
            "result": json.loads(r.stdout),
        }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--from", dest="paths", nargs="+", required=True, help="labelled sources (as evaluate --from)")
    p.add_argument("--group-by", default=None, help="metadata key of the group (default: participant)")
    p.add_argument(
        "--configs",
        default="default,auto,grid,raw",
        help="comma-separated: default, auto, grid, raw, calibrate (default: all but calibrate)",
    )
    p.add_argument("--calibrate-trials", type=int, default=50, help="calibrate: candidates per search (default 50)")
    p.add_argument("--grid", default="small", choices=sorted(GRID_LEVELS), help="grid levels (default small)")
    p.add_argument("--threshold", type=float, default=0.9)
    p.add_argument("--trials", type=int, default=200, help="paper-protocol trials (not reported; default 200)")
    p.add_argument("--max-contacts", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--top", type=int, default=10, help="grid: best candidates listed (default 10)")
    p.add_argument(
        "--settings-from",
        default=None,
        metavar="JSON",
        help="grid: instead of --grid, the distinct sensation settings of the 'top' table of an "
        "earlier run's JSON (e.g. to re-score them over new feature sets and covariances)",
    )
    p.add_argument("--out", default=None, help="also write the JSON here")
    a = p.parse_args(argv)
    configs = [c.strip() for c in a.configs.split(",") if c.strip()]
    bad = [c for c in configs if c not in ("default", "auto", "grid", "raw", "calibrate")]
    if bad:
        p.error(f"--configs: unknown {', '.join(bad)}")
    t0 = time.perf_counter()
    from sessions.analysis.evaluation.labelled_touches import default_sensation

    bench = Bench(a.paths, a.group_by, a.threshold, a.trials, a.max_contacts, a.seed)
    out = {
        "sources": [s.name for s in bench.streams],
        "groups": bench.groups,
        "group_by": a.group_by or "participant",
        "classes": list(bench.classes),
        "threshold": a.threshold,
        "feature_sets": list(bench.feature_sets),
        "protocol": "live protocol in order (evaluate's in-order repeated), leave one group out",
        "touches": sum(len(s.windows) for s in bench.streams),
        "covariances": list(bench.covariances),
        "configs": {},
    }
    cov = bench.covariances[0] if bench.covariances != (None,) else None
    if "default" in configs:
        _log("default settings ...")
        r = bench.score(_fixed(default_sensation(bench.streams)), cov)
        r["best_feature_set"] = _best_fs(r)[0]
        out["configs"]["default"] = r
    if "auto" in configs:
        _log("--sensation auto inside each fold ...")
        r = bench.score(_auto, cov)
        r["best_feature_set"] = _best_fs(r)[0]
        out["configs"]["auto"] = r
    if "grid" in configs:
        if a.settings_from:
            cands, keys = settings_from(a.settings_from)
        else:
            cands, keys = grid_candidates(GRID_LEVELS[a.grid])
        total = len(cands) * len(bench.covariances)
        _log(
            f"grid: {len(cands)} sensation settings over {', '.join(keys)} x {len(bench.feature_sets)} feature sets"
            f" x {len(bench.covariances)} covariance(s) ..."
        )
        table, best, done = [], None, 0
        for params in cands:
            for c in bench.covariances:
                fn = _with_floor(params) if _needs_folds(params) else _fixed(params)
                r = bench.score(fn, c)
                done += 1
                seg = r["segmentation"]["pooled"]
                for fs, v in r["feature_sets"].items():
                    row = {
                        "sensation": {k: getattr(params, k) for k in keys},
                        "feature_set": fs,
                        "covariance": c,
                        "accuracy": v["pooled"]["accuracy"],
                        "mean_group_accuracy": v["pooled"]["mean_group_accuracy"],
                        "touches_per_decision": v["pooled"].get("touches_per_decision"),
                        "exactly_one_share": seg["exactly_one_share"],
                        "idle_contacts": seg["idle_contacts"],
                    }
                    table.append(row)
                    if row["accuracy"] is not None and (best is None or row["accuracy"] > best[0]["accuracy"]):
                        best = (row, r, fs)
                if done % 10 == 0 or done == total:
                    _log(
                        f"  {done}/{total} candidates, best so far "
                        f"{best[0]['accuracy'] if best else float('nan'):.3f} ({time.perf_counter() - t0:.0f} s)"
                    )
        table.sort(key=lambda x: -(x["accuracy"] if x["accuracy"] is not None else -1))
        g = {
            "candidates": len(table),
            "grid": (
                {"settings_from": a.settings_from}
                if a.settings_from
                else {(",".join(k) if isinstance(k, tuple) else k): list(v) for k, v in GRID_LEVELS[a.grid].items()}
            ),
            "fields": keys,
            "note": "chosen on the folds it is scored on: an optimistic reference",
            "top": table[: a.top],
        }
        if best is not None:
            row, r, fs = best
            g.update(
                {
                    "best": row,
                    "segmentation": r["segmentation"],
                    "sensation": r["sensation"],
                    "feature_set": fs,
                    "figures": r["feature_sets"][fs],
                }
            )
        out["configs"]["grid"] = g
    if "raw" in configs:
        _log("raw-frame baseline ...")
        out["configs"]["raw"] = raw_baseline(bench)
    if "calibrate" in configs:
        _log("touch-emotion calibrate (nested) ...")
        out["configs"]["calibrate"] = calibrate_estimate(a.paths, a.group_by, a.threshold, a.calibrate_trials, a.seed)
    out["summary"] = _summary(out)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(out, indent=1, default=_json_default)
    if a.out:
        Path(a.out).write_text(text + "\n")
    print(text)
    return 0


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _calibrate_summary(r: dict) -> dict:
    """The nested estimate of ``calibrate --json`` (whatever its keys are named, the accuracy found)."""
    if "error" in r:
        return {"error": r["error"]}
    res = r["result"]
    est = res.get("nested_estimate") or res.get("nested") or res.get("estimate") or {}
    chosen = res.get("chosen") or {}
    return {
        "nested_estimate": est,
        "chosen": {k: chosen.get(k) for k in ("feature_set", "covariance", "sensation")},
        "outer_folds": [
            {"held_out": f.get("held_out"), "feature_set": f.get("feature_set"), "test_live": f.get("test_live")}
            for f in res.get("outer_folds", [])
        ],
    }


def _summary(out: dict) -> dict:
    """One line per configuration: pooled accuracy at the threshold, touches per decision, share of
    touches with exactly one contact, idle contacts."""
    s = {}
    for name, r in out["configs"].items():
        if name == "raw":
            s[name] = {"accuracy": r["pooled"]["accuracy"]}
            continue
        if name == "calibrate":
            s[name] = _calibrate_summary(r)
            continue
        if name == "grid":
            if "figures" not in r:
                continue
            fs, fig, seg = r["feature_set"], r["figures"]["pooled"], r["segmentation"]["pooled"]
        else:  # train's default feature set (the product's), the best one beside it
            fs = DEFAULT_FEATURE_SET if DEFAULT_FEATURE_SET in r["feature_sets"] else r["best_feature_set"]
            fig, seg = r["feature_sets"][fs]["pooled"], r["segmentation"]["pooled"]
            best = r["feature_sets"][r["best_feature_set"]]["pooled"]
            s[name + " (best feature set)"] = {
                "feature_set": r["best_feature_set"],
                "accuracy": best["accuracy"],
                "touches_per_decision": best.get("touches_per_decision"),
            }
        s[name] = {
            "feature_set": fs,
            "accuracy": fig["accuracy"],
            "mean_group_accuracy": fig["mean_group_accuracy"],
            "touches_per_decision": fig.get("touches_per_decision"),
            "contacts_per_decision": fig.get("contacts_per_decision"),
            "exactly_one_share": seg["exactly_one_share"],
            "no_contact": seg["no_contact"],
            "idle_contacts": seg["idle_contacts"],
        }
    return s


if __name__ == "__main__":
    raise SystemExit(main())
