"""``touch-emotion evaluate``: the sequential Bayesian perception on real labelled touches, against baselines."""

from __future__ import annotations

from ._deprecation import DeprecatedAlias, add_renamed
from ._options import add_format_argument, add_label_mapping_argument, add_threshold_argument, report_formats
from ._types import at_least, fraction, names, non_negative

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
    from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, PAPER_SIMULATED_ITERATIONS

    from ._sensation import add_sensation_arguments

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
    from ._options import add_model_arguments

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
    parser.add_argument(
        "--out",
        default="evaluation-results",
        help="folder for evaluation.json/.md/.html, CSV files and PNG plots (default ./evaluation-results)",
    )
    add_format_argument(parser, "evaluation")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--no-synthetic",
        action="store_true",
        help="epi-touch: skip the comparison with the synthetic iCub sets' feature ranges and the "
        "shipped model (saves about 6 s)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the full result as JSON on stdout (the table goes to stderr)"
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
    from ._options import add_calibration_arguments

    add_calibration_arguments(c, prefix="calibrate-")
    from ._options import add_adapt_arguments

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
    from perception.errors import ConfigError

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


def _from_recordings(args) -> int:
    """``evaluate --from``: any labelled recordings, through ``sessions.analysis.evaluation.labelled``."""
    from sessions.analysis.reports.writers import json_text, versioned
    import sys
    import time

    import numpy as np

    from perception.constants import PAPER_FEATURE_SETS, PAPER_THRESHOLDS
    from perception.errors import ConfigError
    from sessions.analysis.evaluation import (
        BASELINES,
        evaluate,
        feature_ranges,
        grouped_folds,
        resolve_classes,
        stratified_folds,
        write_evaluation,
    )
    from sessions.analysis.evaluation.labelled import load_labelled
    from sessions.analysis.evaluation.sensation_search import report_lines
    from ._sensation import sensation_from_args, sensation_overrides
    from ._labelled import label_mapping, print_check

    t0 = time.perf_counter()
    log = sys.stderr if args.json else sys.stdout
    spec = sensation_from_args(args) if args.sensation else None
    # flags go on top of the sources' default or of auto (a FILE has them applied already)
    overrides = sensation_overrides(args) if not args.sensation or spec == "auto" else None
    data = load_labelled(
        args.sources,
        sensation=spec,
        dataset=args.dataset,
        segments=args.segments,
        group_by=args.group_by,
        overrides=overrides,
        means=args.dataset != "epi-touch",
    )
    if data.sensation_report:
        print(
            "chosen on all the data (what train --from would use; the cross-validation chooses again inside "
            "each fold, on its training touches only):",
            file=log,
        )
        for line in report_lines(data.sensation_report):
            print(line, file=log)
    native = data.classes
    if args.classes == "all":
        mapping, mapping_text = None, f"none (all {len(native)} recorded labels)"
    else:
        mapping = label_mapping(args.mapping, native, args.dataset)
        mapping_text = ", ".join(f"{n} -> {t}" for n, t in mapping.items())
    check = print_check(data, mapping or {c: c for c in native}, log)
    classes, table = resolve_classes(native, mapping)
    labels = np.array([native.index(t.label) for t in data.touches])
    touch_class = table[labels]
    if args.cv == "grouped":
        folds = grouped_folds(data.groups)
        groups = sorted(set(data.groups))
        cv_text = f"leave-one-group-out over {len(groups)} groups ({', '.join(groups[:8])}{', ...' if len(groups) > 8 else ''})"
    else:
        folds = stratified_folds(labels, args.folds, args.seed, strict=False)
        cv_text = f"{args.folds}-fold stratified"
    X, owner = data.contact_arrays()
    fold_contacts, fold_sensation_rows = None, []
    if spec == "auto":  # chosen inside each fold on its training touches only (on all data it saw the test touches)
        from sessions.analysis.evaluation.sensation_search import fold_sensation

        fold_contacts = {}
        for f, params, _report, fold_data in fold_sensation(data, folds, overrides):
            fold_contacts[f] = fold_data.contact_arrays()
            check_f = fold_data.segmentation_check()
            fold_sensation_rows.append(
                {
                    "fold": f,
                    "sensation": params.to_dict(),
                    "describe": params.describe(),
                    "contacts_in_stream": check_f["contacts_in_stream"],
                    "touches_without_contact": check_f["touches_without_contact"],
                    "idle_contacts": check_f["idle_contacts"],
                }
            )
            print(
                f"fold {f}: sensation auto on its training touches: {params.describe()}; "
                f"{check_f['contacts_in_stream']} contacts, {check_f['touches_without_contact']} touches without "
                f"contact, {check_f['idle_contacts']} idle",
                file=log,
            )
    t_data = time.perf_counter() - t0
    # each touch's mean frame over its labelled window, standardised on the training folds (raw_svm_predictions)
    raw, raw_description, raw_refs = data.touch_means, "RBF SVM on each touch's mean frame", []
    if args.dataset == "epi-touch":
        from sessions.sources.formats import epi_touch as epi

        raw, raw_description = epi.read_epi_touch(args.sources[0]).raw, "RBF SVM on raw values of one touch"
        if mapping is not None:  # the authors' own setting beside the mapped classes: every native class
            raw_refs.append(
                (
                    "raw-svm-11",
                    f"RBF SVM on raw values, {len(native)} classes (authors' setting)",
                    labels,
                    tuple(native),
                )
            )
    default_baselines = BASELINES if raw is not None else tuple(b for b in BASELINES if b != "raw-svm")
    baselines = tuple(args.baselines or default_baselines)
    if "raw-svm" in baselines and raw is None:
        raise ConfigError(f"the raw-svm baseline needs each touch's frames: {data.touch_means_note}")
    if raw is None and data.touch_means_note:
        print(f"touch-emotion: note: {data.touch_means_note}", file=sys.stderr)
    result = evaluate(
        X,
        owner,
        touch_class,
        folds,
        classes,
        feature_sets=args.features or PAPER_FEATURE_SETS,
        covariance=args.covariance or "ml",
        thresholds=args.thresholds or PAPER_THRESHOLDS,
        trials=args.trials,
        seed=args.seed,
        max_contacts=args.max_contacts,
        baselines=baselines,
        raw=raw,
        raw_references=raw_refs,
        settings={
            "dataset": ", ".join(s["name"] for s in data.sources),
            "sources": data.sources,
            "mapping": mapping,
            "mapping_text": mapping_text,
            "sensation": data.sensation.to_dict(),
            "cv_text": cv_text,
            "group_by": args.group_by,
            **({"sensation_per_fold": fold_sensation_rows} if fold_sensation_rows else {}),
        },
        touch_group=data.groups,
        fold_contacts=fold_contacts,
        raw_description=raw_description,
    )
    result.settings["cv"] = "grouped (leave one group out)" if args.cv == "grouped" else "stratified"
    used = touch_class[owner] >= 0 if len(owner) else np.zeros(0, bool)
    result.info = {
        "n_touches": len(data.touches),
        "n_contacts": int(len(owner)),
        "segmentation": check,
        "evaluated_ranges": feature_ranges(X[used], touch_class[owner][used], classes),
        "timing": {"data_s": t_data, **result.info["timing"]},
    }
    result.scatter = {"X": X[used], "y": touch_class[owner][used], "classes": classes, "labels": list(classes)}
    if args.dataset == "epi-touch" and not args.no_synthetic:
        _synthetic_comparison(result, X, touch_class[owner], folds[owner], classes)
    calibration = _nested_calibration(args, mapping, log) if args.calibrate is not None else None
    if calibration is not None:
        result.info["calibration"] = calibration[0]
    written = write_evaluation(result, args.out, plots=not args.no_plots, formats=report_formats(args))
    if calibration is not None:
        written += calibration[1]
    out = result.to_dict()
    out["outputs"] = [str(p) for p in written]
    s = result.settings
    print(
        f"Evaluation on labelled recordings: {len(data.touches)} touches, {len(owner)} contacts in them; "
        f"classes ({len(classes)}): {', '.join(classes)}; mapping: {mapping_text}",
        file=log,
    )
    print(
        f"{cv_text} CV, seed {s['seed']}; {s['trials_per_threshold']} trials per threshold and feature set (paper "
        f"protocol), every test touch once in order (in-order protocol); cap {s['max_contacts']}; accuracy "
        "class-balanced, 95% CI over folds",
        file=log,
    )
    for note in s["fold_notes"]:
        print(f"touch-emotion: note: {note}", file=sys.stderr)
    _print_result(result, log)
    if calibration is not None:
        from ._labelled import estimate_lines

        cal = calibration[2]
        print(
            f"calibrate's nested estimate ({cal.settings['outer']}, {cal.settings['trials_per_search']} candidates per "
            "search; live protocol in order, no setting chosen on the group it is tested on):",
            file=log,
        )
        for line in estimate_lines(cal):
            print(line, file=log)
    tm = result.info["timing"]
    print(
        f"data {tm['data_s']:.2f} s, evaluation {tm['total_s']:.2f} s; wrote {len(written)} files to {args.out}",
        file=log,
    )
    if args.json:
        print(json_text(versioned(out)))
    return 0


def _synthetic_comparison(result, X, contact_class, contact_fold, classes) -> None:
    """The synthetic iCub sets' feature ranges beside the data's and, on the four touch types, the
    shipped model (trained on them) applied as is: how far real touches are from the simulated skin."""
    import time

    import numpy as np

    from perception.constants import FEATURES, PAPER_FEATURES, TOUCH_CLASSES
    from perception.model import default_model
    from perception.synthetic_datasets import testing_set, training_set
    from sessions.analysis.evaluation import SingleResult, feature_ranges

    t1 = time.perf_counter()
    syn_X = np.concatenate([training_set().X, testing_set().X])  # (n, 2): the sets' own features
    syn_y = np.concatenate([training_set().y(), testing_set().y()])
    result.info["synthetic_ranges"] = feature_ranges(syn_X, syn_y, TOUCH_CLASSES, features=PAPER_FEATURES)
    result.info["synthetic_note"] = (
        "perception.synthetic training + test sets (iCub *_comp, pressure = fraction of 255)"
    )
    if tuple(classes) == tuple(TOUCH_CLASSES):
        model = default_model()
        keep = contact_class >= 0
        pred = np.argmax(model.log_likelihood(X[keep][:, [FEATURES.index(f) for f in model.features]]), axis=1)
        result.single["shipped-model"] = SingleResult(
            "shipped-model",
            "shipped model (synthetic iCub), not retrained",
            model.features,
            "contact",
            classes,
            contact_class[keep],
            pred,
            contact_fold[keep],
        )
    result.info["timing"]["synthetic_s"] = time.perf_counter() - t1


def _nested_calibration(args, mapping, log):
    """``evaluate --from --calibrate N``: calibrate's nested estimate on the same recordings
    (``(summary dict, report files, CalibrationResult)``; the report in ``<out>/calibration``)."""
    from pathlib import Path
    from types import SimpleNamespace

    from sessions.analysis.evaluation.calibration_report import write_calibration
    from sessions.sources.recorded import read_recordings
    from ._labelled import run_search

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


def _print_result(result, log) -> None:
    from sessions.analysis.evaluation import feature_rows, summary_text

    cov = result.settings.get("covariance", "ml")
    print(
        f"features ({cov} class covariances): "
        + "; ".join(
            f"{r['feature']} [{r['unit'].split(' (')[0]}] in {r['feature sets']}" for r in feature_rows(result)
        ),
        file=log,
    )
    for c in result.settings.get("auto_choice", []):
        print(
            f"auto, fold {c['fold']}: {c['feature_set']} with {c['covariance']} covariances (inner balanced accuracy "
            f"{100 * c['inner_balanced_accuracy']:.1f} % on the training touches)",
            file=log,
        )
    print(summary_text(result), file=log)
    print("sequential accuracy vs threshold (%), paper protocol:", file=log)
    for fs, r in result.sequential.items():
        print(f"  {fs:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(result.thresholds, r.accuracy)), file=log)
    print("in-order protocol (each test touch's contacts as recorded):", file=log)
    for fs, r in result.in_order.items():
        print(f"  {fs:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(result.thresholds, r.accuracy)), file=log)
    print(
        "in-order repeated (live protocol: the class's next test touches in recorded order until decided; "
        "accuracy %, contacts / touches per trial, undecided of trials):",
        file=log,
    )
    for fs, r in result.in_order_repeated.items():
        print(f"  {fs:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(result.thresholds, r.accuracy)), file=log)
        print(
            f"  {'':<10}"
            + " ".join(
                f"{t:g}:{c:.2f}c/{u:.2f}t/{f}of{n}"
                for t, c, u, f, n in zip(result.thresholds, r.mean_contacts, r.mean_touches, r.forced, r.trials)
                if t in (0.0, 0.5, 0.9, 0.99)
            ),
            file=log,
        )


def _run_adaptation(args) -> int:
    """``evaluate --adapt MODE[,MODE]``: grouped (leave-one-participant-out) in-order evaluation."""
    from sessions.analysis.reports.writers import json_text, versioned
    import sys

    from perception.adaptation import ADAPT_MODES, DEFAULT_ADAPT_CONFIDENCE, DEFAULT_PRIOR_STRENGTH
    from perception.constants import FEATURE_SETS
    from perception.errors import ConfigError
    from sessions.analysis.evaluation import online_adaptation as A
    from ._types import number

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
    confidence = number(args.adapt_confidence, "--adapt-confidence")
    strength = number(args.adapt_strength, "--adapt-strength")
    confidence = DEFAULT_ADAPT_CONFIDENCE if confidence is None else confidence
    strength = DEFAULT_PRIOR_STRENGTH if strength is None else strength
    feature_sets = args.features or {"both": FEATURE_SETS["both"]}
    if len(feature_sets) != 1:
        raise ConfigError("--adapt evaluates one feature set at a time (--feature-sets both, spatial, ... or a+b+c)")
    spread = args.participant_spread
    if args.sources:  # labelled recordings: one trial per labelled touch, grouped by participant
        trials, refit, source_text = _recorded_trials(args)
    else:
        refit = None
        trials = A.simulated_population(
            args.participants, args.trials_per_touch, args.contacts_per_trial, args.seed, participant_spread=spread
        )
        source_text = f"{args.participants} simulated participants"
    classes = tuple(dict.fromkeys(t.label for t in trials))
    from perception.constants import TOUCH_CLASSES

    classes = TOUCH_CLASSES if set(classes) <= set(TOUCH_CLASSES) else classes
    result, records = A.grouped_adaptation(
        trials,
        args.thresholds or A.HEADLINE_THRESHOLDS,
        modes=modes,
        strength=strength,
        min_confidence=confidence,
        features=next(iter(feature_sets.values())),
        max_contacts=args.max_contacts,
        stratified_k=args.folds,
        seed=args.seed,
        target_accuracy=args.target_accuracy,
        classes=classes,
        refit_trials=refit,
    )
    result["settings"].update(
        dataset=args.dataset or ("recordings" if args.sources else "simulated-population"),
        sources=list(args.sources or []),
        participant_spread=spread,
        trials_per_touch=args.trials_per_touch,
        contacts_per_trial=args.contacts_per_trial,
    )
    files = A.write_adaptation(
        result,
        records,
        args.out,
        "Online adaptation: grouped in-order evaluation",
        plots_enabled=not args.no_plots,
        formats=report_formats(args),
    )
    log = sys.stderr if args.json else sys.stdout
    st = result["settings"]
    print(
        f"{source_text}: {st['participants']} participants, {st['trials']} trials in order; grouped = leave one "
        f"participant out, stratified = {st['stratified_folds']} folds over every participant's trials; "
        f"prior strength {strength:g} pseudo-contacts; accuracy = mean over participants [95 % CI], "
        "mean contacts per trial",
        file=log,
    )
    print(A.markdown_table(result, [float(t) for t in (args.thresholds or A.HEADLINE_THRESHOLDS)]), file=log)
    for g in result["gains"]:
        rec = "n/a (no gap)" if g["gap_recovered"] is None else f"{100 * g['gap_recovered']:.0f} %"
        print(
            f"{g['mode']} at {g['threshold']:g}: gain {100 * g['gain_mean']:+.1f} pt "
            f"[{100 * g['gain_ci_low']:+.1f}, {100 * g['gain_ci_high']:+.1f}], median {100 * g['gain_median']:+.1f}, "
            f"worst {g['worst_participant']} {100 * g['worst_gain']:+.1f}; grouped-vs-stratified gap "
            f"{100 * g['grouped_vs_stratified_gap']:+.1f} pt, recovered {rec}",
            file=log,
        )
    for t in result.get("target", []):
        if t["participant"] == "all":
            what = (
                f"threshold {t['threshold']:g} ({100 * t['accuracy']:.1f} %, {t['seconds_mean']:.2f} s)"
                if t["reached"]
                else f"not reached (best {100 * t['accuracy']:.1f} %)"
            )
            print(f"target {100 * t['target_accuracy']:.0f} % for {t['series']}: {what}", file=log)
    print(f"wrote {len(files)} files to {args.out}", file=log)
    if args.json:
        print(json_text(versioned({"result": result, "outputs": files})))
    return 0


def _recorded_trials(args):
    """``evaluate --from ... --adapt``: each labelled touch of the recordings as an in-order trial
    (its contacts in time order, times from the labelled start), grouped by participant."""
    import numpy as np

    from sessions.analysis.evaluation.online_adaptation import InOrderTrial
    from sessions.analysis.evaluation import resolve_classes
    from dataclasses import replace

    from sessions.analysis.evaluation.labelled import load_labelled
    from sessions.analysis.evaluation.labelled_touches import build
    from sessions.analysis.evaluation.sensation_search import choose_sensation, learn_floor, training_streams

    from ._labelled import label_mapping
    from ._sensation import sensation_from_args, sensation_overrides

    spec = sensation_from_args(args) if args.sensation else None
    overrides = sensation_overrides(args) if not args.sensation else None
    data = load_labelled(
        args.sources,
        sensation=None if spec == "auto" else spec,
        dataset=args.dataset,
        segments=args.segments,
        group_by=args.group_by,
        overrides=overrides,
    )
    native = data.classes
    mapping = None if args.classes == "all" else label_mapping(args.mapping, native, args.dataset)
    classes, table = resolve_classes(native, mapping)
    kept = np.array([int(table[native.index(t.label)]) >= 0 for t in data.touches], bool)  # labels the mapping keeps

    def trials_of(d):
        return [
            InOrderTrial.from_touch(t, classes[int(table[native.index(t.label)])]) for t, k in zip(d.touches, kept) if k
        ]

    refit = None
    if spec == "auto" or data.sensation.needs_floor:
        # settings learnt from the data (auto, a taxel floor) are learnt inside each fold, on its training
        # trials' streams only: chosen on all data, the held-out participant's touches would leak into them
        def refit(train):
            touch_train = np.zeros(len(data.touches), bool)
            touch_train[np.flatnonzero(kept)[np.asarray(train, bool)]] = True
            side = training_streams(data.streams, touch_train)
            params = choose_sensation(side)[0] if spec == "auto" else replace(data.sensation, taxel_floor=None)
            return trials_of(build(data.streams, learn_floor(side, params.updated(**(overrides or {})))))

    trials = trials_of(data)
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
