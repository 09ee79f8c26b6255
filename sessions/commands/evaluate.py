"""``touch-emotion evaluate``: the sequential Bayesian perception on real labelled touches, against baselines."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from types import SimpleNamespace

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, PAPER_SIMULATED_ITERATIONS
from perception.errors import ConfigError

from ._deprecation import DeprecatedAlias, add_renamed
from ._options import (
    add_adapt_arguments,
    add_calibration_arguments,
    add_label_mapping_argument,
    add_model_arguments,
    add_report_arguments,
    add_threshold_argument,
    report_formats,
)
from ._types import at_least, fraction, names, non_negative
from ._labelled import estimate_lines, label_mapping, print_check, read_labelled, run_search
from ._sensation import add_sensation_arguments, sensation_request

NAME = "evaluate"
HELP = (
    "evaluate the sequential Bayesian perception on real labelled touches (--from: session folders, import "
    "files, dumper folders with --segments; or the epi-touch set) with stratified or grouped "
    "(leave-one-participant-out) CV: accuracy vs threshold per feature set for the paper's protocol and in "
    "order (a single touch, and the live protocol: the touch repeated until decided), contacts per decision, confusion, single-contact Gaussian / SVM / logistic-regression baselines "
    "and, on epi-touch, the authors' raw-value SVM; with --adapt, online adaptation under grouped folds, in "
    "order, with speed-accuracy curves (--from labelled recordings, or --dataset simulated-population)"
)

DATASETS = ("epi-touch", "simulated-population")


def add_arguments(parser) -> None:
    parser.add_argument(
        "--dataset",
        choices=DATASETS,
        default=None,
        help="data set format of --from (epi-touch: the folder holding training_data_x.csv, "
        "training_data_y.csv); simulated-population: simulated participants for --adapt",
    )
    src = parser.add_mutually_exclusive_group()
    # the Epi set had a path of its own; it is read like any --from folder now (one path)
    src.add_argument("--path", dest="epi_path", action=DeprecatedAlias, new="--from DIR --dataset epi-touch")
    src.add_argument(
        "--from",
        dest="sources",
        nargs="+",
        action="extend",
        metavar="PATH",
        help="labelled recordings: session folders, import files (.npz/.csv), yarpdatadumper folders "
        "(with --segments), or the Epi folder (with --dataset epi-touch); several after one --from, or --from repeated: all are pooled",
    )
    parser.add_argument("--segments", metavar="CSV", help="labelled segments of a yarpdatadumper folder")
    parser.add_argument(
        "--cv",
        choices=("stratified", "grouped"),
        default="stratified",
        help="stratified k-fold (default) or grouped: leave one participant (group) out",
    )
    parser.add_argument(
        "--group-by",
        metavar="KEY",
        help="group of a recording for --cv grouped: this metadata key (default: the session's "
        "pseudonym, an import file's metadata 'participant', else the file)",
    )
    add_sensation_arguments(parser, auto=True)
    cls = parser.add_mutually_exclusive_group()
    cls.add_argument(
        "--classes",
        choices=("mapped", "all"),
        default="mapped",
        help="'all' evaluates the native classes (no mapping); default: the mapped touch types",
    )
    add_label_mapping_argument(
        cls,
        "native class -> touch type, 'press:hard,pat:soft,...', or a preset: default "
        "(press:hard,pat:soft,stroke:caress,pick:pinch) or readme (adds slap:hard,tap:soft)",
    )
    parser.add_argument("--folds", type=at_least(2), default=5, help="stratified cross-validation folds (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the folds and the trial draws (default 0)")
    add_threshold_argument(parser, "default: the paper's 0.0, 0.05, ..., 0.95, 0.99", old="--thresholds")
    add_model_arguments(
        parser,
        "comma-separated feature sets to evaluate (default: the paper's duration, pressure, "
        "both), each a set NAME, features joined with '+', or auto (set and covariance "
        "chosen by an inner cross-validation on each fold's training touches)",
        many=True,
    )
    parser.add_argument(
        "--baselines",
        type=names(("gaussian", "svm", "logreg", "raw-svm"), "baseline"),
        default=None,
        help="comma-separated baselines from gaussian, svm, logreg, raw-svm (default: all; "
        "all but gaussian need scikit-learn)",
    )
    parser.add_argument(
        "--trials",
        type=at_least(1),
        default=PAPER_SIMULATED_ITERATIONS,
        metavar="N",
        help=f"trials per threshold and feature set, split over the folds (default {PAPER_SIMULATED_ITERATIONS})",
    )
    parser.add_argument(
        "--max-contacts",
        type=at_least(1),
        default=DEFAULT_MAX_CONTACTS_PER_TRIAL,
        metavar="N",
        help=f"cap on contacts per trial (default {DEFAULT_MAX_CONTACTS_PER_TRIAL})",
    )
    add_report_arguments(parser, "evaluation")
    parser.add_argument(
        "--no-synthetic",
        action="store_true",
        help="epi-touch: skip the comparison with the synthetic iCub sets' feature ranges and the "
        "shipped model (saves about 6 s)",
    )
    c = parser.add_argument_group("nested calibration estimate (--from; touch-emotion calibrate, docs/CALIBRATION.md)")
    c.add_argument(
        "--calibrate",
        type=at_least(1),
        default=None,
        metavar="N",
        help="also give calibrate's nested estimate of the live protocol in order with N candidates per "
        "search (at --threshold, default 0.9; --seed, --folds, --feature-sets, --max-contacts as given)",
    )
    add_calibration_arguments(c, prefix="calibrate-")
    add_adapt_arguments(parser)
    a = parser.add_argument_group("grouped adaptation evaluation (--adapt; docs/PERCEPTION.md)")
    add_renamed(
        a,
        "--population-size",
        "--participants",
        "participants",
        type=at_least(1),
        default=12,
        metavar="N",
        help="simulated-population: participants (default 12)",
    )
    a.add_argument(
        "--trials-per-touch",
        type=at_least(1),
        default=10,
        metavar="N",
        help="simulated-population: trials per touch type and participant (default 10)",
    )
    a.add_argument(
        "--contacts-per-trial",
        type=at_least(1),
        default=8,
        metavar="N",
        help="simulated-population: touches recorded per trial, played in order (default 8)",
    )
    a.add_argument(
        "--participant-spread",
        type=non_negative,
        default=None,
        metavar="S",
        help="simulated-population: log-sigma of the participants' pressure gain and tempo "
        "(default: the simulator's, 0.15)",
    )
    a.add_argument(
        "--target-accuracy",
        type=fraction(),
        default=None,
        metavar="A",
        help="also give the threshold reaching accuracy A (0..1) at the least expected seconds per trial",
    )


def run(args) -> int:
    if args.epi_path is not None:  # the old spelling of --from DIR --dataset epi-touch
        if args.dataset not in (None, "epi-touch"):
            raise ConfigError(f"--path reads the epi-touch set; it cannot be combined with --dataset {args.dataset}")
        args.sources, args.dataset = [args.epi_path], "epi-touch"
    if args.calibrate is not None and (not args.sources or args.adapt != "off"):
        raise ConfigError("--calibrate needs --from labelled recordings (and no --adapt)")
    if args.dataset == "simulated-population" or args.adapt != "off":
        return _run_adaptation(args)
    if not args.sources:
        raise ConfigError(
            "give --from PATH ... (labelled recordings, or the Epi folder with --dataset epi-touch), "
            "or --dataset simulated-population --adapt MODE"
        )
    if args.dataset == "epi-touch" and (args.cv != "stratified" or args.group_by):
        raise ConfigError("--cv grouped needs recordings with groups (participants); the epi-touch set has none")
    return _from_recordings(args)


def _mapping(args, native) -> tuple[dict | None, str]:
    """``--classes`` / ``--label-mapping`` against the recorded labels: the mapping (None: every
    native class) and its text."""
    if args.classes == "all":
        return None, f"none (all {len(native)} recorded labels)"
    mapping = label_mapping(args.mapping, native, args.dataset)
    return mapping, ", ".join(f"{n} -> {t}" for n, t in mapping.items())


def _from_recordings(args) -> int:
    """``evaluate --from``: any labelled recordings (``sessions.analysis.evaluation.labelled_evaluation``)."""
    from sessions.analysis.evaluation import write_evaluation
    from sessions.analysis.evaluation.labelled_evaluation import evaluate_labelled
    from sessions.analysis.evaluation.report import console_lines
    from sessions.analysis.evaluation.sensation_search import report_lines
    from sessions.analysis.reports.writers import json_text, versioned

    t0 = time.perf_counter()
    log = sys.stderr if args.json else sys.stdout
    data, spec, overrides = read_labelled(args, means=args.dataset != "epi-touch")
    if data.sensation_report:
        print(
            "chosen on all the data (what train --from would use; the cross-validation chooses again inside "
            "each fold, on its training touches only):",
            file=log,
        )
        for line in report_lines(data.sensation_report):
            print(line, file=log)
    mapping, mapping_text = _mapping(args, data.classes)
    check = print_check(data, mapping or {c: c for c in data.classes}, log)
    result, notes = evaluate_labelled(
        data,
        args.sources,
        mapping=mapping,
        mapping_text=mapping_text,
        check=check,
        dataset=args.dataset,
        cv=args.cv,
        n_folds=args.folds,
        seed=args.seed,
        group_by=args.group_by,
        auto=spec == "auto",
        overrides=overrides,
        feature_sets=args.features,
        covariance=args.covariance,
        thresholds=args.thresholds,
        trials=args.trials,
        max_contacts=args.max_contacts,
        baselines=args.baselines,
        synthetic=not args.no_synthetic,
        log=log,
        t0=t0,
    )
    for note in notes:
        print(f"touch-emotion: note: {note}", file=sys.stderr)
    calibration = _nested_calibration(args, mapping, log) if args.calibrate is not None else None
    if calibration is not None:
        result.info["calibration"] = calibration[0]
    written = write_evaluation(result, args.out, plots=not args.no_plots, formats=report_formats(args))
    if calibration is not None:
        written += calibration[1]
    out = result.to_dict()
    out["outputs"] = [str(p) for p in written]
    s, info = result.settings, result.info
    print(
        f"Evaluation on labelled recordings: {info['n_touches']} touches, {info['n_contacts']} contacts in them; "
        f"classes ({len(result.classes)}): {', '.join(result.classes)}; mapping: {mapping_text}",
        file=log,
    )
    print(
        f"{s['cv_text']} CV, seed {s['seed']}; {s['trials_per_threshold']} trials per threshold and feature set "
        f"(paper protocol), every test touch once in order (in-order protocol); cap {s['max_contacts']}; accuracy "
        "class-balanced, 95% CI over folds",
        file=log,
    )
    for note in s["fold_notes"]:
        print(f"touch-emotion: note: {note}", file=sys.stderr)
    for line in console_lines(result):
        print(line, file=log)
    if calibration is not None:
        cal = calibration[2]
        print(
            f"calibrate's nested estimate ({cal.settings['outer']}, {cal.settings['trials_per_search']} candidates per "
            "search; live protocol in order, no setting chosen on the group it is tested on):",
            file=log,
        )
        for line in estimate_lines(cal):
            print(line, file=log)
    tm = info["timing"]
    print(
        f"data {tm['data_s']:.2f} s, evaluation {tm['total_s']:.2f} s; wrote {len(written)} files to {args.out}",
        file=log,
    )
    if args.json:
        print(json_text(versioned(out)))
    return 0


def _nested_calibration(args, mapping, log):
    """``evaluate --from --calibrate N``: calibrate's nested estimate on the same recordings
    (``(summary dict, report files, CalibrationResult)``; the report in ``<out>/calibration``)."""
    from sessions.analysis.evaluation.calibration_report import write_calibration
    from sessions.sources.recorded import read_recordings

    streams = read_recordings(args.sources, dataset=args.dataset, segments=args.segments, group_by=args.group_by)
    opts = SimpleNamespace(
        trials=args.calibrate,
        seed=args.seed,
        thresholds=args.thresholds,
        max_contacts=args.max_contacts,
        folds=args.folds,
        tolerance=args.tolerance,
        features=args.features,
    )
    cal, _ = run_search(opts, streams, mapping, log, nested=True, final=False)
    files = write_calibration(
        cal, Path(args.out) / "calibration", plots=not args.no_plots, formats=report_formats(args)
    )
    summary = {
        "nested": cal.nested,
        "outer_folds": [
            {k: o[k] for k in ("held_out", "feature_set", "covariance", "sensation", "test_live")} for o in cal.outer
        ],
        "settings": cal.settings,
    }
    return summary, files, cal


def _run_adaptation(args) -> int:
    """``evaluate --adapt MODE[,MODE]``: grouped (leave-one-participant-out) in-order evaluation
    (``sessions.analysis.evaluation.online_adaptation``)."""
    from perception.adaptation import ADAPT_MODES, DEFAULT_ADAPT_CONFIDENCE, DEFAULT_PRIOR_STRENGTH
    from sessions.analysis.evaluation.adaptation_report import summary_lines, write_adaptation
    from sessions.analysis.evaluation.adaptation_trials import trial_classes
    from sessions.analysis.evaluation.online_adaptation import (
        HEADLINE_THRESHOLDS,
        grouped_adaptation,
        simulated_population,
    )
    from sessions.analysis.reports.writers import json_text, versioned

    if args.dataset == "epi-touch":
        raise ConfigError(
            "the epi-touch set has no participant groups (1,100 touches of unnamed people), so "
            "adaptation cannot be evaluated leave-one-participant-out on it; use --from labelled "
            "recordings of several participants, or --dataset simulated-population"
        )
    modes = [m.strip() for m in str(args.adapt).split(",") if m.strip()]
    bad = [m for m in modes if m not in ADAPT_MODES]
    if bad or not modes:
        raise ConfigError(f"--adapt must be one or more of {', '.join(ADAPT_MODES)}, got {args.adapt!r}")
    feature_sets = args.features or {"both": FEATURE_SETS["both"]}
    if len(feature_sets) != 1:
        raise ConfigError("--adapt evaluates one feature set at a time (--feature-sets both, spatial, ... or a+b+c)")
    if args.sources:  # labelled recordings: one trial per labelled touch, grouped by participant
        trials, refit, source_text = _recorded_trials(args)
    else:
        refit = None
        trials = simulated_population(
            args.participants,
            args.trials_per_touch,
            args.contacts_per_trial,
            args.seed,
            participant_spread=args.participant_spread,
        )
        source_text = f"{args.participants} simulated participants"
    thresholds = args.thresholds or HEADLINE_THRESHOLDS
    result, records = grouped_adaptation(
        trials,
        thresholds,
        modes=modes,
        strength=DEFAULT_PRIOR_STRENGTH if args.adapt_strength is None else args.adapt_strength,
        min_confidence=DEFAULT_ADAPT_CONFIDENCE if args.adapt_confidence is None else args.adapt_confidence,
        features=next(iter(feature_sets.values())),
        max_contacts=args.max_contacts,
        stratified_k=args.folds,
        seed=args.seed,
        target_accuracy=args.target_accuracy,
        classes=trial_classes(trials),
        refit_trials=refit,
    )
    result["settings"].update(
        dataset=args.dataset or ("recordings" if args.sources else "simulated-population"),
        sources=list(args.sources or []),
        participant_spread=args.participant_spread,
        trials_per_touch=args.trials_per_touch,
        contacts_per_trial=args.contacts_per_trial,
    )
    files = write_adaptation(
        result,
        records,
        args.out,
        "Online adaptation: grouped in-order evaluation",
        plots_enabled=not args.no_plots,
        formats=report_formats(args),
    )
    log = sys.stderr if args.json else sys.stdout
    for line in summary_lines(result, thresholds, source_text):
        print(line, file=log)
    print(f"wrote {len(files)} files to {args.out}", file=log)
    if args.json:
        print(json_text(versioned({"result": result, "outputs": files})))
    return 0


def _recorded_trials(args):
    """``evaluate --from ... --adapt``: the labelled touches as in-order trials
    (``sessions.analysis.evaluation.adaptation_trials``), the per-fold refit and the source in words."""
    from sessions.analysis.evaluation.adaptation_trials import recorded_trials
    from sessions.analysis.evaluation.labelled import load_labelled

    spec, overrides = sensation_request(args)
    auto = spec == "auto"
    # auto: chosen inside each fold (recorded_trials), the flags put on top of each fold's choice
    # as evaluate --from does on top of its own; the whole data is read with the sources' default
    data = load_labelled(
        args.sources,
        sensation=None if auto else spec,
        dataset=args.dataset,
        segments=args.segments,
        group_by=args.group_by,
        overrides=None if auto else overrides,
    )
    trials, refit = recorded_trials(data, _mapping(args, data.classes)[0], auto=auto, overrides=overrides)
    groups = sorted({t.participant for t in trials})
    return (
        trials,
        refit,
        (
            f"{len(data.touches)} labelled touches of {len(groups)} participant(s) from "
            f"{len(args.sources)} source(s)"
            + ("; sensation settings chosen inside each fold" if refit is not None else "")
        ),
    )
