"""``touch-emotion train``: fit a touch model and write it as a JSON model file.

Without ``--from`` the model is fitted on the synthetic training sets (the shipped default); with
``--from`` on the lab's own labelled recordings (``sessions.analysis.evaluation.labelled``), with the chosen
sensation settings stored in the model file together with the provenance of every source.
"""

from __future__ import annotations

import json
import sys

from perception.constants import FEATURE_SETS, FEATURE_UNITS, PAPER_FEATURES, TOUCH_CLASSES
from perception.errors import ConfigError
from perception.jsonfile import read_json_file

from ._labelled import fit_labelled_model, label_mapping, print_check, read_labelled, resolve_features
from ._options import add_label_mapping_argument, add_model_arguments
from ._sensation import add_sensation_arguments

NAME = "train"
HELP = (
    "fit a touch model (one Gaussian per class) from the synthetic training sets, or from labelled "
    "recordings (--from: session folders, import files, dumper folders with --segments, the Epi folder), "
    "and write it as JSON"
)


def add_arguments(parser) -> None:
    add_model_arguments(
        parser,
        "the model's features: a set NAME or features a,b,c (default: the one a calibrated "
        "--sensation FILE chose, else both = pressure + duration; the synthetic sets hold "
        "only those two)",
    )
    parser.add_argument("--out", required=True, help="model file to write (JSON)")
    parser.add_argument(
        "--regularisation",
        type=float,
        default=1e-3,
        help="covariance regularisation, fraction of the pooled feature variance (default 1e-3)",
    )
    parser.add_argument(
        "--from",
        dest="sources",
        nargs="+",
        action="extend",
        metavar="PATH",
        help="labelled recordings to train on: session folders, import files (.npz/.csv), "
        "yarpdatadumper folders (with --segments), or the Epi folder (with --dataset epi-touch); several after one --from, or --from repeated: all are pooled",
    )
    parser.add_argument("--dataset", choices=("epi-touch",), help="read the --from folder as this data set")
    parser.add_argument(
        "--segments", metavar="CSV", help="labelled segments of a yarpdatadumper folder (start,end,label[,trial])"
    )
    add_label_mapping_argument(
        parser,
        "recorded label -> touch type, 'press:hard,pat:soft,...' (Epi presets: default, "
        "readme); default: the labels are touch types",
    )
    parser.add_argument(
        "--classes",
        choices=("mapped",),
        default="mapped",
        help="the model's classes: the mapped touch types (a model file holds the four touch types)",
    )
    add_sensation_arguments(parser, auto=True)
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _synthetic(args) -> int:
    from perception.model import TouchModel, feature_set_transform
    from perception.synthetic_datasets import training_set
    from perception.synthetic_parameters import TRAINING_SETS

    data = training_set()
    features = resolve_features(features_of(args))
    beyond = [f for f in features if f not in PAPER_FEATURES]
    if beyond:
        raise ConfigError(
            f"--features {', '.join(beyond)}: the synthetic training sets hold the paper's features "
            f"({', '.join(PAPER_FEATURES)}) only; train on recordings (--from) for the others"
        )
    model = TouchModel(
        features,
        args.regularisation,
        covariance=args.covariance or "ml",
        transform=feature_set_transform(features_of(args)),
    ).fit(data.features(features), data.labels)
    path = model.save(args.out)
    summary = {
        "model": str(path),
        "features": list(model.features),
        "feature_set": model.feature_set,
        "covariance": model.covariance,
        "training_sets": list(TRAINING_SETS),
        "synthetic_data": True,
        "counts": dict(zip(TOUCH_CLASSES, map(int, model.counts_))),
        "training_hash": model.training_hash,
    }
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(
            f"wrote {path}: features {', '.join(model.features)}, "
            f"{sum(summary['counts'].values())} contacts from {len(TRAINING_SETS)} synthetic training sets "
            f"({', '.join(f'{c} {n}' for c, n in summary['counts'].items())}), {model.training_hash[:19]}..."
        )
    return 0


def calibrated_choice(path) -> dict:
    """The feature set (and covariance) a calibrated model file chose (``calibrate --out``: its
    ``provenance.calibration``); {} for other settings or model files (their settings only)."""
    data = read_json_file(path, "sensation settings file", ConfigError)
    if not isinstance(data, dict):
        return {}
    prov = data.get("provenance") if isinstance(data.get("provenance"), dict) else {}
    cal = prov.get("calibration") if isinstance(prov.get("calibration"), dict) else {}
    return {k: cal[k] for k in ("feature_set", "covariance") if cal.get(k) is not None}


def features_of(args):
    """The feature set to train: ``--features`` (its features), else the one a calibrated
    ``--sensation FILE`` chose (a name), else both."""
    if args.features:
        if not isinstance(args.features, tuple):
            return args.features
        name, features = args.features
        return name if name in FEATURE_SETS else features  # a set's name keeps its scale (log-<set>)
    spec = getattr(args, "sensation", None)
    if spec and spec != "auto":
        chosen = calibrated_choice(spec).get("feature_set")
        if chosen in FEATURE_SETS:
            return chosen
    return "both"


def covariance_of(args) -> str | None:
    """The covariance estimator to train: ``--covariance``, else the one a calibrated ``--sensation
    FILE`` chose, else None (ml)."""
    if args.covariance:
        return args.covariance
    spec = getattr(args, "sensation", None)
    if spec and spec != "auto":
        return calibrated_choice(spec).get("covariance")
    return None


def _from_recordings(args) -> int:
    from sessions.analysis.evaluation.sensation_search import report_lines

    log = sys.stderr if args.json else sys.stdout
    data, _, _ = read_labelled(args)
    if data.sensation_report:
        for line in report_lines(data.sensation_report):
            print(line, file=log)
    mapping = label_mapping(args.mapping, data.classes, args.dataset)
    check = print_check(data, mapping, log)
    model = fit_labelled_model(data, mapping, features_of(args), args.regularisation, check, covariance_of(args))
    path = model.save(args.out)
    summary = {
        "model": str(path),
        "features": list(model.features),
        "feature_set": model.feature_set,
        "covariance": model.covariance,
        "units": {f: FEATURE_UNITS[f] for f in model.features},
        "synthetic_data": False,
        "counts": dict(zip(TOUCH_CLASSES, map(int, model.counts_))),
        "training_hash": model.training_hash,
        "sensation": data.sensation.to_dict(),
        "segmentation": model.provenance["segmentation"],
        "warnings": check["warnings"],
        "sources": [{"name": s["name"], "sha256": s["sha256"]} for s in data.sources],
    }
    shrink = (
        ""
        if model.covariance == "ml"
        else (f", shrinkage {', '.join(f'{c} {s:.2f}' for c, s in zip(TOUCH_CLASSES, model.shrinkage_))}")
    )
    print(
        f"wrote {path}: features ({model.feature_set}, {model.covariance} covariance{shrink}) "
        + ", ".join(f"{f} [{FEATURE_UNITS[f].split(' (')[0]}]" for f in model.features)
        + f"; {int(model.counts_.sum())} contacts "
        f"({', '.join(f'{c} {n}' for c, n in summary['counts'].items())}), {model.training_hash[:19]}...",
        file=log,
    )
    if args.json:
        print(json.dumps(summary, indent=1))
    return 0


def run(args) -> int:
    if not args.sources:
        given = [f for f in ("dataset", "segments", "mapping", "sensation") if getattr(args, f, None)]
        if given:
            raise ConfigError(
                f"--{given[0].replace('mapping', 'label-mapping')} needs --from PATH (without --from, train fits the synthetic sets)"
            )
        return _synthetic(args)
    return _from_recordings(args)
