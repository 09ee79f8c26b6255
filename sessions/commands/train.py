"""``touch-emotion train``: fit a touch model and write it as a JSON model file."""
from __future__ import annotations

NAME = "train"
HELP = "fit a touch model (one Gaussian per class) from the synthetic training sets and write it as JSON"


def add_arguments(parser) -> None:
    from perception.constants import FEATURE_SETS

    parser.add_argument("--features", choices=sorted(FEATURE_SETS), default="both",
                        help="feature set of the model (default: both = pressure + duration)")
    parser.add_argument("--out", required=True, help="model file to write (JSON)")
    parser.add_argument("--regularisation", type=float, default=1e-3,
                        help="covariance regularisation, fraction of the pooled feature variance (default 1e-3)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def run(args) -> int:
    import json

    from perception.constants import FEATURE_SETS, TOUCH_CLASSES
    from perception.model import TouchModel
    from perception.synthetic import TRAINING_SETS, training_set

    data = training_set()
    features = FEATURE_SETS[args.features]
    model = TouchModel(features, args.regularisation).fit(data.features(features), data.labels)
    path = model.save(args.out)
    summary = {
        "model": str(path),
        "features": list(model.features),
        "training_sets": list(TRAINING_SETS),
        "synthetic_data": True,
        "counts": dict(zip(TOUCH_CLASSES, map(int, model.counts_))),
        "training_hash": model.training_hash,
    }
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"wrote {path}: features {', '.join(model.features)}, "
              f"{sum(summary['counts'].values())} contacts from {len(TRAINING_SETS)} synthetic training sets "
              f"({', '.join(f'{c} {n}' for c, n in summary['counts'].items())}), {model.training_hash[:19]}...")
    return 0
