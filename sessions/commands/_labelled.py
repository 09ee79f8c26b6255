"""The labelled-data steps ``train --from``, ``calibrate`` and ``evaluate --from`` share: the label ->
touch mapping, the segmentation check, the one model fit and the calibration search with its progress."""

from __future__ import annotations

import sys
from datetime import datetime, timezone

from perception.constants import FEATURES, TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError
from sessions.analysis.parallel import engine_from_args

from ._sensation import sensation_request


def label_mapping(text, classes, dataset):
    """``--label-mapping`` against the recorded labels: None when the labels already are touch types."""
    from sessions.analysis.evaluation import parse_mapping

    presets = {}
    if dataset == "epi-touch":
        from sessions.sources.formats.epi_touch import MAPPINGS

        presets = MAPPINGS
        text = text or "default"
    if text is None:
        unknown = [c for c in classes if c not in TOUCH_CLASSES]
        if unknown:
            raise ConfigError(
                f"labels {', '.join(unknown)} are not touch types ({', '.join(TOUCH_CLASSES)}); "
                "give --label-mapping label:touch,..."
            )
        return {c: c for c in classes}
    return parse_mapping(text, classes, presets)


def read_labelled(args, *, means: bool = False):
    """``--from``'s labelled recordings read, segmented and labelled with the sensation options
    (``load_labelled``; train, evaluate): ``(data, spec, overrides)`` (``sensation_request``)."""
    from sessions.analysis.evaluation.labelled import load_labelled

    spec, overrides = sensation_request(args)
    data = load_labelled(
        args.sources,
        sensation=spec,
        dataset=args.dataset,
        segments=args.segments,
        group_by=getattr(args, "group_by", None),
        overrides=overrides,
        means=means,
    )
    return data, spec, overrides


def print_check(data, mapping, log) -> dict:
    """Per-class contact counts and the segmentation warnings; returns the check."""
    from sessions.analysis.evaluation.segmentation_check import segmentation_check

    check = segmentation_check(data)
    counts = data.counts(mapping)
    print(
        f"{check['labelled_touches']} labelled touches from {len(data.sources)} source(s), "
        f"{check['contacts_in_stream']} contacts in the streams ({check['contacts_per_labelled_touch']:.2f} per labelled "
        f"touch), {check['contacts_assigned']} inside labelled touches; sensation: {data.sensation.describe()}",
        file=log,
    )
    for c, r in counts.items():
        print(
            f"  {c:<8} {r['touches']:>5} touches  {r['contacts']:>6} contacts  "
            f"{r['touches_without_contact']:>4} without contact",
            file=log,
        )
    for w in check["warnings"]:
        print(f"touch-emotion: warning: {w}", file=sys.stderr)
    return check


def resolve_features(feature_set) -> tuple[str, ...]:
    """A feature set as its features: a ``constants.FEATURE_SETS`` name, ``"a,b,c"`` or ``"a+b+c"``
    (feature names), or a tuple of feature names (``perception.model.parse_features``)."""
    from perception.model import _canonical_features, parse_features

    if isinstance(feature_set, str):
        return parse_features(feature_set.replace("+", ","))
    return _canonical_features(feature_set)


def fit_labelled_model(data, mapping, feature_set, regularisation: float, check: dict, covariance=None):
    """A ``TouchModel`` on the mapped touch types of labelled data, with its sensation settings and
    provenance (every source, mapping, feature set, per-class counts, feature ranges, segmentation):
    the one fit of ``train --from`` and ``calibrate``. ``feature_set``: a ``FEATURE_SETS`` name or
    features (``resolve_features``); ``covariance``: ``perception.model.COVARIANCES`` (None: ml).
    ``BadInputError`` when a touch type has no training contact."""
    import numpy as np

    from perception.model import TouchModel, feature_set_transform
    from sessions.analysis.evaluation import feature_ranges
    from perception.version import package_version

    X, owner = data.contact_arrays()
    labels = np.array([mapping.get(data.touches[i].label, "") for i in owner]) if len(owner) else np.zeros(0, str)
    keep = np.isin(labels, TOUCH_CLASSES)
    missing = [c for c in TOUCH_CLASSES if c not in set(labels[keep])]
    if missing:
        raise BadInputError(
            f"no training contacts for touch type(s) {', '.join(missing)} (a model holds all four: "
            f"{', '.join(TOUCH_CLASSES)}); check --label-mapping and the sensation warnings above"
        )
    features = resolve_features(feature_set)
    cols = [FEATURES.index(f) for f in features]
    kw = {} if covariance is None else {"covariance": covariance}
    model = TouchModel(features, regularisation, transform=feature_set_transform(feature_set), **kw).fit(
        X[keep][:, cols], labels[keep]
    )
    model.sensation = data.sensation
    y = np.array([TOUCH_CLASSES.index(c) for c in labels[keep]])
    model.provenance = {
        "trained": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "software": {"touch-emotion": package_version()},
        "sources": data.sources,
        "mapping": mapping,
        "feature_set": model.feature_set,
        "per_class": {
            c: {**data.counts(mapping).get(c, {}), "contacts_trained": int(np.sum(y == k))}
            for k, c in enumerate(TOUCH_CLASSES)
        },
        "feature_ranges": feature_ranges(X[keep], y, TOUCH_CLASSES),
        "segmentation": {k: v for k, v in check.items() if k != "warnings"},
        "warnings": check["warnings"],
        **({"sensation_auto": data.sensation_report} if data.sensation_report else {}),
    }
    return model


def progress_bars(console):
    """A ``calibration.calibrate`` progress factory drawing one rich bar per search on ``console``,
    and the ``Progress`` to run it in."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
        disable=not console.is_terminal,
    )

    def factory(label: str, total: int):
        task = prog.add_task(label, total=total)
        done = [0]

        def advance() -> None:
            prog.advance(task)
            done[0] += 1
            # not a terminal (a log file): no live bar, so one line per tenth of a search
            if not console.is_terminal and (done[0] == total or done[0] % max(1, total // 10) == 0):
                console.print(f"{label}: {done[0]}/{total} candidates", highlight=False)

        return advance

    return prog, factory


def run_search(args, streams, mapping, log, nested: bool = True, final: bool = True):
    """Run the calibration with the options of ``args``, with progress bars on stderr."""
    from rich.console import Console

    from sessions.analysis.evaluation.calibration import DEFAULT_THRESHOLDS, StreamSource, calibrate
    from sessions.analysis.evaluation.calibration_streams import StreamCache

    if args.trials < 1:
        raise ConfigError(f"--candidates must be >= 1, got {args.trials}")
    if args.max_contacts < 1:
        raise ConfigError(f"--max-contacts must be >= 1, got {args.max_contacts}")
    if args.folds < 2:
        raise ConfigError(f"--folds must be >= 2, got {args.folds}")
    if not 0 <= args.tolerance <= 10:
        raise ConfigError(f"--tolerance must be in [0, 10], got {args.tolerance}")
    # --jobs / --dask (calibrate's own options): the searches as parallel tasks (progress bars only serially)
    engine = engine_from_args(args) if hasattr(args, "jobs") else None
    cache = StreamCache(streams)
    prog, factory = progress_bars(Console(stderr=True))
    with prog:
        result = calibrate(
            cache.streams,
            mapping=mapping,
            n_trials=args.trials,
            seed=args.seed,
            thresholds=tuple(args.thresholds or DEFAULT_THRESHOLDS),
            max_contacts=args.max_contacts,
            n_folds=args.folds,
            tolerance=args.tolerance,
            feature_sets=args.features,
            nested=nested,
            final=final,
            progress=factory,
            cache=cache,
            engine=engine,
            source=StreamSource(tuple(args.sources), args.dataset, args.segments, args.group_by)
            if engine is not None
            else None,
        )
    return result, cache


def estimate_lines(result) -> list[str]:
    """The nested estimate, one line per threshold."""
    lines = []
    for v in result.nested.values():
        lo, hi = v["ci_wilson"]
        lines.append(
            f"  @{v['threshold']:g}: {100 * v['accuracy']:.1f} % [{100 * lo:.1f}-{100 * hi:.1f}] of "
            f"{v['trials']} trials (class-balanced {100 * v['balanced_accuracy']:.1f} %), "
            f"{v['contacts_per_decision']:.2f} contacts / {v['touches_per_decision']:.2f} touches per decision, "
            f"{v['forced']} forced"
        )
    return lines
