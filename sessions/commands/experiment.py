"""``touch-emotion experiment``: the paper's simulated experiment (III-A, Fig. 8/9) on the synthetic sets."""

from __future__ import annotations

import json
import sys

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    PAPER_FEATURE_SETS,
    PAPER_SIMULATED_ACCURACY_AT_099,
    PAPER_SIMULATED_ITERATIONS,
    PAPER_THRESHOLDS,
)

from ._deprecation import add_renamed
from ._options import add_feature_sets_argument, add_report_arguments, add_threshold_argument, report_formats
from ._types import at_least, names, thresholds

NAME = "experiment"
HELP = (
    "the paper's simulated experiment: train on the synthetic training sets, run sequential trials "
    "drawn from the test sets per threshold and feature set; accuracy, contacts per decision, confusion"
)


def add_arguments(parser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="seed of the trial draws (default 0)")
    add_renamed(
        parser,
        "--trials",
        "--iterations",
        "trials",
        type=at_least(1),
        default=PAPER_SIMULATED_ITERATIONS,
        metavar="N",
        help=f"trials per threshold and feature set (default {PAPER_SIMULATED_ITERATIONS}, as in the paper)",
    )
    add_threshold_argument(parser, "default: the paper's 0.0, 0.05, ..., 0.95, 0.99", old="--thresholds")
    add_feature_sets_argument(
        parser,
        names(PAPER_FEATURE_SETS, "feature set"),
        "comma-separated feature sets from duration, pressure, both (default: all three)",
    )
    parser.add_argument(
        "--confusion-at",
        type=thresholds,
        action="extend",
        default=None,
        metavar="T",
        help="extra thresholds whose confusion matrices are reported, repeatable or comma-separated (0.99 always is)",
    )
    parser.add_argument(
        "--max-contacts",
        type=at_least(1),
        metavar="N",
        default=DEFAULT_MAX_CONTACTS_PER_TRIAL,
        help=f"cap on contacts per trial; a trial reaching it undecided is forced (default {DEFAULT_MAX_CONTACTS_PER_TRIAL})",
    )
    add_report_arguments(parser, "experiment")


def run(args) -> int:
    from sessions.analysis.evaluation.experiment import synthetic_experiment
    from sessions.analysis.evaluation.experiment_report import write_experiment
    from sessions.analysis.reports.sequential import threshold_key

    thresholds = args.thresholds or list(PAPER_THRESHOLDS)
    confusion_at = sorted({0.99, *(args.confusion_at or [])})
    result = synthetic_experiment(
        feature_sets=tuple(args.features or PAPER_FEATURE_SETS),
        thresholds=thresholds,
        iterations=args.trials,
        seed=args.seed,
        max_contacts=args.max_contacts,
        confusion_thresholds=tuple(confusion_at),
    )
    written = write_experiment(result, args.out, plots=not args.no_plots, formats=report_formats(args))
    data = result.to_dict()
    data["outputs"] = [str(p) for p in written]

    log = sys.stderr if args.json else sys.stdout
    info = result.info
    print(
        f"Simulated touch experiment on SYNTHETIC iCub skin data ({info['n_train']} training contacts from 5 sets "
        f"on the left upper arm, {info['n_test']} test contacts from 5 sets on other parts); "
        f"{args.trials} trials per threshold, seed {args.seed}, cap {args.max_contacts} contacts",
        file=log,
    )
    key = threshold_key(0.99)
    print(f"{'feature set':<12}{'ours @0.99':>12}{'paper @0.99':>13}{'forced':>8}{'contacts/decision':>19}", file=log)
    for fs in result.results:
        paper = PAPER_SIMULATED_ACCURACY_AT_099.get(fs)
        ours = data["accuracy"][fs].get(key)
        if ours is None:
            continue
        print(
            f"{fs:<12}{100 * ours:>11.2f}%{'' if paper is None else f'{100 * paper:.2f}%':>13}"
            f"{data['forced'][fs][key]:>8}{data['contacts_per_decision'][fs][key]:>19.2f}",
            file=log,
        )
    print("accuracy vs threshold (%):", file=log)
    for fs in result.results:
        print(
            f"  {fs:<10}"
            + " ".join(
                f"{threshold_key(t)}:{100 * a:.1f}" for t, a in zip(result.thresholds, result.results[fs].accuracy)
            ),
            file=log,
        )
    t = info["timing"]
    print(f"data {t['data_s']:.2f} s, trials {t['trials_s']:.2f} s; wrote {len(written)} files to {args.out}", file=log)
    if args.json:
        print(json.dumps(data))
    return 0
