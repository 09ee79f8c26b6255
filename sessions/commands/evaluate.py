"""``touch-emotion evaluate``: the sequential Bayesian perception on real labelled touches, against baselines."""
from __future__ import annotations

from ._args import names, thresholds

NAME = "evaluate"
HELP = ("evaluate the sequential Bayesian perception on real labelled touches (--from: session folders, import "
        "files, dumper folders with --segments; or the epi-touch set) with stratified or grouped "
        "(leave-one-participant-out) CV: accuracy vs threshold per feature set for the paper's and the in-order "
        "protocol, contacts per decision, confusion, single-contact Gaussian / SVM / logistic-regression baselines "
        "and, on epi-touch, the authors' raw-value SVM")

DATASETS = ("epi-touch",)


def add_arguments(parser) -> None:
    from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, PAPER_SIMULATED_ITERATIONS

    from ._args import add_sensation_arguments

    parser.add_argument("--dataset", choices=DATASETS, default=None,
                        help="data set format of --path / --from (epi-touch: training_data_x.csv, training_data_y.csv)")
    parser.add_argument("--path", help="folder holding the epi-touch set (the data set's own evaluation)")
    parser.add_argument("--from", dest="sources", nargs="+", metavar="PATH",
                        help="labelled recordings: session folders, import files (.npz/.csv), yarpdatadumper folders "
                             "(with --segments), or the Epi folder (with --dataset epi-touch)")
    parser.add_argument("--segments", metavar="CSV", help="labelled segments of a yarpdatadumper folder")
    parser.add_argument("--cv", choices=("stratified", "grouped"), default="stratified",
                        help="stratified k-fold (default) or grouped: leave one participant (group) out")
    parser.add_argument("--group-by", metavar="KEY",
                        help="group of a recording for --cv grouped: this metadata key (default: the session's "
                             "pseudonym, an import file's metadata 'participant', else the file)")
    add_sensation_arguments(parser, auto=True)
    parser.add_argument("--mapping", default=None,
                        help="native class -> touch type, 'press:hard,pat:soft,...', or a preset: default "
                             "(press:hard,pat:soft,stroke:caress,pick:pinch) or readme (adds slap:hard,tap:soft)")
    parser.add_argument("--classes", choices=("mapped", "all"), default="mapped",
                        help="'all' evaluates the 11 native classes (no mapping); default: the mapped touch types")
    parser.add_argument("--folds", type=int, default=5, help="stratified cross-validation folds (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the folds and the trial draws (default 0)")
    parser.add_argument("--thresholds", type=thresholds, default=None,
                        help="comma-separated belief thresholds (default: the paper's 0.0, 0.05, ..., 0.95, 0.99)")
    parser.add_argument("--features", type=names(tuple(FEATURE_SETS), "feature set"), default=None,
                        help="comma-separated feature sets from duration, pressure, both (default: all three)")
    parser.add_argument("--baselines", type=names(("gaussian", "svm", "logreg", "raw-svm"), "baseline"), default=None,
                        help="comma-separated baselines from gaussian, svm, logreg, raw-svm (default: all; "
                             "all but gaussian need scikit-learn)")
    parser.add_argument("--trials", type=int, default=PAPER_SIMULATED_ITERATIONS,
                        help=f"trials per threshold and feature set, split over the folds (default {PAPER_SIMULATED_ITERATIONS})")
    parser.add_argument("--max-contacts", type=int, default=DEFAULT_MAX_CONTACTS_PER_TRIAL,
                        help=f"cap on contacts per trial (default {DEFAULT_MAX_CONTACTS_PER_TRIAL})")
    parser.add_argument("--out", default="evaluation-results",
                        help="folder for evaluation.json/.md, CSV files and PNG plots (default ./evaluation-results)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--no-synthetic", action="store_true",
                        help="skip the comparison with the synthetic iCub sets' feature ranges (saves about 6 s)")
    parser.add_argument("--json", action="store_true", help="print the full result as JSON on stdout (the table goes to stderr)")


def _ranges_text(ranges: dict, scale_note: str) -> list[str]:
    lines = []
    for c, r in ranges.items():
        p, d = r["pressure"], r["duration"]
        lines.append(f"  {c:<8} n={r['n']:<4} pressure {p['p50']:.3f} [{p['p10']:.3f}-{p['p90']:.3f}]  "
                     f"duration {d['p50']:.2f} s [{d['p10']:.2f}-{d['p90']:.2f}]{scale_note}")
    return lines


def run(args) -> int:
    from perception.errors import ConfigError

    if args.sources and args.path:
        raise ConfigError("give --from PATH ... or --path (the epi-touch folder), not both")
    if args.sources:
        return _from_recordings(args)
    if not args.path:
        raise ConfigError("give --from PATH ... (labelled recordings) or --dataset epi-touch --path FOLDER")
    if args.cv != "stratified" or args.group_by:
        raise ConfigError("--cv grouped needs --from recordings with groups (participants)")
    args.dataset = args.dataset or "epi-touch"
    return _epi(args)


def _from_recordings(args) -> int:
    """``evaluate --from``: any labelled recordings, through ``sessions.analysis.labelled``."""
    import json
    import sys
    import time

    import numpy as np

    from perception.constants import FEATURE_SETS, PAPER_THRESHOLDS
    from perception.errors import ConfigError
    from sessions.analysis.evaluation import (BASELINES, evaluate, feature_ranges, grouped_folds, resolve_classes,
                                              stratified_folds)
    from sessions.analysis.labelled import load_labelled, report_lines
    from sessions.commands._args import sensation_from_args, sensation_overrides
    from sessions.commands.train import label_mapping, print_check

    t0 = time.perf_counter()
    if args.folds < 2:
        raise ConfigError(f"--folds must be >= 2, got {args.folds}")
    if args.trials < 1 or args.max_contacts < 1:
        raise ConfigError("--trials and --max-contacts must be >= 1")
    if args.classes == "all" and args.mapping is not None:
        raise ConfigError("--classes all evaluates the native classes; it cannot be combined with --mapping")
    log = sys.stderr if args.json else sys.stdout
    spec = sensation_from_args(args) if args.sensation else None
    data = load_labelled(args.sources, sensation=spec, dataset=args.dataset, segments=args.segments,
                         group_by=args.group_by, overrides=sensation_overrides(args) if not args.sensation else None)
    if data.sensation_report:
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
    t_data = time.perf_counter() - t0
    raw, raw_refs = None, []
    default_baselines = tuple(b for b in BASELINES if b != "raw-svm")
    if args.dataset == "epi-touch":
        from sessions.analysis.datasets import epi_touch as epi

        raw = epi.read_epi_touch(args.sources[0]).raw
        default_baselines = BASELINES
    baselines = tuple(args.baselines or default_baselines)
    if "raw-svm" in baselines and raw is None:
        raise ConfigError("the raw-svm baseline needs fixed-size raw touches: only with --dataset epi-touch")
    result = evaluate(
        X, owner, touch_class, folds, classes, feature_sets=tuple(args.features or FEATURE_SETS),
        thresholds=args.thresholds or PAPER_THRESHOLDS, trials=args.trials, seed=args.seed,
        max_contacts=args.max_contacts, baselines=baselines, raw=raw,
        settings={"dataset": ", ".join(s["name"] for s in data.sources), "sources": data.sources,
                  "mapping": mapping, "mapping_text": mapping_text, "sensation": data.sensation.to_dict(),
                  "cv_text": cv_text, "group_by": args.group_by})
    result.settings["cv"] = "grouped (leave one group out)" if args.cv == "grouped" else "stratified"
    used = touch_class[owner] >= 0 if len(owner) else np.zeros(0, bool)
    result.info = {"n_touches": len(data.touches), "n_contacts": int(len(owner)), "segmentation": check,
                   "evaluated_ranges": feature_ranges(X[used], touch_class[owner][used], classes),
                   "timing": {"data_s": t_data, **result.info["timing"]}}
    result.scatter = {"X": X[used], "y": touch_class[owner][used], "classes": classes, "labels": list(classes)}
    written = result.write(args.out, plots=not args.no_plots)
    out = result.to_dict()
    out["outputs"] = [str(p) for p in written]
    s = result.settings
    print(f"Evaluation on labelled recordings: {len(data.touches)} touches, {len(owner)} contacts in them; "
          f"classes ({len(classes)}): {', '.join(classes)}; mapping: {mapping_text}", file=log)
    print(f"{cv_text} CV, seed {s['seed']}; {s['trials_per_threshold']} trials per threshold and feature set (paper "
          f"protocol), every test touch once in order (in-order protocol); cap {s['max_contacts']}; accuracy "
          "class-balanced, 95% CI over folds", file=log)
    for note in s["fold_notes"]:
        print(f"touch-emotion: note: {note}", file=sys.stderr)
    _print_result(result, log)
    tm = result.info["timing"]
    print(f"data {tm['data_s']:.2f} s, evaluation {tm['total_s']:.2f} s; wrote {len(written)} files to {args.out}", file=log)
    if args.json:
        print(json.dumps(out))
    return 0


def _print_result(result, log) -> None:
    print(result.table(), file=log)
    print("sequential accuracy vs threshold (%), paper protocol:", file=log)
    for fs, r in result.sequential.items():
        print(f"  {fs:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(result.thresholds, r.accuracy)), file=log)
    print("in-order protocol (each test touch's contacts as recorded):", file=log)
    for fs, r in result.in_order.items():
        print(f"  {fs:<10}" + " ".join(f"{t:g}:{100 * a:.1f}" for t, a in zip(result.thresholds, r.accuracy)), file=log)


def _epi(args) -> int:
    import json
    import sys
    import time

    import numpy as np

    from perception.constants import FEATURE_SETS, FEATURES, PAPER_THRESHOLDS, TOUCH_CLASSES
    from perception.errors import ConfigError
    from sessions.analysis.evaluation import BASELINES, evaluate, feature_ranges, parse_mapping, resolve_classes, stratified_folds
    from sessions.analysis.datasets import epi_touch as epi

    t0 = time.perf_counter()
    if args.folds < 2:
        raise ConfigError(f"--folds must be >= 2, got {args.folds}")
    if args.trials < 1 or args.max_contacts < 1:
        raise ConfigError("--trials and --max-contacts must be >= 1")
    if args.classes == "all" and args.mapping is not None:
        raise ConfigError("--classes all evaluates the native classes; it cannot be combined with --mapping")
    data = epi.read_epi_touch(args.path)
    rec = epi.to_recording(data)
    # the Epi sensor's settings, unless --sensation FILE or flags say otherwise (auto: use --from)
    from ._args import sensation_from_args, sensation_overrides

    if args.sensation == "auto":
        raise ConfigError("--sensation auto needs --from PATH --dataset epi-touch (it chooses from the labelled data)")
    params = (sensation_from_args(args, base=epi.EPI_SENSATION) if args.sensation or sensation_overrides(args)
              else epi.EPI_SENSATION)
    found = epi.touch_contacts(rec, params)
    t_data = time.perf_counter() - t0

    if args.classes == "all":
        mapping, mapping_text = None, f"none (all {len(epi.EPI_CLASSES)} native classes)"
    else:
        mapping = parse_mapping(args.mapping or "default", epi.EPI_CLASSES, epi.MAPPINGS)
        mapping_text = ", ".join(f"{n} -> {t}" for n, t in mapping.items())
    classes, table = resolve_classes(epi.EPI_CLASSES, mapping)
    touch_class = table[data.labels]
    # folds over every touch (the 11-class reference uses them too); only the evaluated classes
    # need a touch in every fold
    folds = stratified_folds(data.labels, args.folds, args.seed, strict=False)
    for k, c in enumerate(classes):
        n = int(np.sum(touch_class == k))
        if n < args.folds:
            raise ConfigError(f"class {c!r} has {n} touch(es), fewer than the {args.folds} folds")
    X = found.features()
    raw_refs = []
    if mapping is not None:
        raw_refs.append(("raw-svm-11", f"RBF SVM on raw values, {len(epi.EPI_CLASSES)} classes (authors' setting)",
                         data.labels, epi.EPI_CLASSES))
    baselines = tuple(args.baselines or BASELINES)
    feature_sets = tuple(args.features or FEATURE_SETS)
    params = found.params
    result = evaluate(
        X, found.touch, touch_class, folds, classes, feature_sets=feature_sets,
        thresholds=args.thresholds or PAPER_THRESHOLDS, trials=args.trials, seed=args.seed,
        max_contacts=args.max_contacts, baselines=baselines, raw=data.raw, raw_references=raw_refs,
        settings={"dataset": args.dataset, "path": str(args.path), "mapping": mapping, "mapping_text": mapping_text,
                  "sensation": params.to_dict(), "sensor_full_scale": epi.EPI_FULL_SCALE, "rate_hz": epi.EPI_RATE_HZ,
                  "gap_frames": epi.GAP_FRAMES, "layout": epi.EPI_PART})

    # data summary: what the sensation stage found, per native class and per evaluated class
    c_native = data.labels[found.touch]
    per_class = {}
    for k, c in enumerate(epi.EPI_CLASSES):
        m = data.labels == k
        per_class[c] = {"touches": int(m.sum()), "contacts": int(found.contacts_per_touch[m].sum()),
                        "touches_without_contact": int(np.sum(found.contacts_per_touch[m] == 0)),
                        "window_full": int(found.window_full[m].sum())}
    used = touch_class[found.touch] >= 0
    info = {
        "n_touches": data.n_touches, "n_contacts": int(len(found.contacts)),
        "clipped_values": rec.metadata["clipped_values"], "per_native_class": per_class,
        "native_ranges": feature_ranges(X, c_native, epi.EPI_CLASSES),
        "evaluated_ranges": feature_ranges(X[used], touch_class[found.touch][used], classes),
        "pressure_unit": f"fraction of the sensor full scale ({epi.EPI_FULL_SCALE:g} sensor units)",
    }
    t1 = time.perf_counter()
    if not args.no_synthetic:
        from perception.synthetic import testing_set, training_set

        syn_X = np.concatenate([training_set().X, testing_set().X])
        syn_y = np.concatenate([training_set().y(), testing_set().y()])
        info["synthetic_ranges"] = feature_ranges(syn_X, syn_y, TOUCH_CLASSES)
        info["synthetic_note"] = "perception.synthetic training + test sets (iCub *_comp, pressure = fraction of 255)"
        if classes == TOUCH_CLASSES:
            # transfer check: the shipped model (trained on the synthetic iCub sets) applied as is
            from sessions.analysis.evaluation import SingleResult
            from perception.model import default_model

            model = default_model()
            ct = touch_class[found.touch]
            keep = ct >= 0
            pred = np.argmax(model.log_likelihood(X[keep][:, [FEATURES.index(f) for f in model.features]]), axis=1)
            result.single["shipped-model"] = SingleResult(
                "shipped-model", "shipped model (synthetic iCub), not retrained", model.features, "contact",
                classes, ct[keep], pred, folds[found.touch][keep])
    info["timing"] = {"data_s": t_data, "synthetic_s": time.perf_counter() - t1, **result.info["timing"]}
    result.info = info
    natives = {c: [n for n, i in zip(epi.EPI_CLASSES, table) if i >= 0 and classes[i] == c] for c in classes}
    labels = [c if natives[c] == [c] else f"{c} (real: {', '.join(natives[c])})" for c in classes]
    result.scatter = {"X": X[used], "y": touch_class[found.touch][used], "classes": classes, "labels": labels}
    written = result.write(args.out, plots=not args.no_plots)
    out = result.to_dict()
    out["outputs"] = [str(p) for p in written]

    log = sys.stderr if args.json else sys.stdout
    s = result.settings
    print(f"Evaluation on REAL touches: {args.dataset} ({data.n_touches} touches, {len(found.contacts)} contacts found by "
          f"the sensation stage at {epi.EPI_RATE_HZ:.2f} Hz; {info['clipped_values']} values clipped at {epi.EPI_FULL_SCALE:g})", file=log)
    print(f"classes ({len(classes)}): {', '.join(classes)}; mapping: {mapping_text}", file=log)
    print(f"{s['folds']}-fold stratified CV, seed {s['seed']}; {s['trials_per_threshold']} trials per threshold and feature "
          f"set, cap {s['max_contacts']}; accuracy class-balanced, 95% CI over folds", file=log)
    _print_result(result, log)
    print("contact features per evaluated class (median [10-90 %]; pressure = fraction of full scale):", file=log)
    for line in _ranges_text(info["evaluated_ranges"], ""):
        print(line, file=log)
    if "synthetic_ranges" in info:
        print("synthetic iCub sets (perception.synthetic), same features:", file=log)
        for line in _ranges_text(info["synthetic_ranges"], ""):
            print(line, file=log)
    tm = info["timing"]
    print(f"data {tm['data_s']:.2f} s, evaluation {tm['total_s']:.2f} s, synthetic {tm['synthetic_s']:.2f} s; "
          f"wrote {len(written)} files to {args.out}", file=log)
    if args.json:
        print(json.dumps(out))
    return 0
