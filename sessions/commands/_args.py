"""Argument types shared by several subcommands (pkgutil discovery skips this ``_`` module)."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence


def thresholds(text: str) -> list[float]:
    """``"0.3,0.9"`` -> ``[0.3, 0.9]``; every belief threshold in [0, 1)."""
    from perception.decision import check_threshold
    from perception.errors import ConfigError

    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    try:
        return [check_threshold(v) for v in values]
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def names(choices: Sequence[str], what: str = "name") -> Callable[[str], list[str]]:
    """An argument type for a comma-separated list of names, each one of ``choices`` (``what`` names them in errors)."""

    def parse(text: str) -> list[str]:
        given = [v for v in text.replace(" ", "").split(",") if v]
        bad = [n for n in given if n not in choices]
        if bad or not given:
            raise argparse.ArgumentTypeError(
                f"unknown {what}(s) {', '.join(bad) or 'none'}; choose from {', '.join(choices)}")
        return given

    return parse


def feature_set(text: str) -> tuple[str, tuple[str, ...]]:
    """``NAME`` (a ``constants.FEATURE_SETS`` name) or ``a,b,c`` (feature names) -> ``(name, features)``;
    a custom list is named by its features joined with ``+``."""
    from perception.errors import ConfigError
    from perception.model import feature_set_name, parse_features

    try:
        features = parse_features(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    name = feature_set_name(features)
    return (text.strip() if text.strip() in _feature_sets() else name if name != "custom" else "+".join(features)), features


def feature_sets(text: str) -> dict[str, tuple[str, ...]]:
    """``NAME,NAME,...`` (``constants.FEATURE_SETS`` names) with ``a+b+c`` for a set of your own ->
    ``{name: features}`` in the order given."""
    from perception.errors import ConfigError
    from perception.model import parse_features

    out: dict[str, tuple[str, ...]] = {}
    for item in (v for v in text.replace(" ", "").split(",") if v):
        if item == "auto":  # chosen inside each training fold (evaluation.selection)
            from perception.constants import FEATURES

            out[item] = FEATURES
            continue
        try:
            out[item] = parse_features(item if item in _feature_sets() else item.replace("+", ","))
        except ConfigError:
            raise argparse.ArgumentTypeError(
                f"unknown feature set {item!r}; choose sets from {', '.join(_feature_sets())} or join features "
                f"with '+' (e.g. pressure+duration+spread)") from None
    if not out:
        raise argparse.ArgumentTypeError(f"no feature set in {text!r}")
    return out


def _feature_sets() -> dict:
    from perception.constants import FEATURE_SETS

    return FEATURE_SETS


def add_model_arguments(parser, features_help: str, many: bool = False) -> None:
    """``--features`` (one set for train, several for evaluate) and ``--covariance``."""
    from perception.constants import FEATURES, FEATURE_SETS
    from perception.model import COVARIANCES

    sets = ", ".join(f"{k} ({'+'.join(v)})" for k, v in FEATURE_SETS.items())
    parser.add_argument("--features", type=feature_sets if many else feature_set, default=None,
                        help=f"{features_help}; sets: {sets}; features: {', '.join(FEATURES)} "
                             "(units: docs/PERCEPTION.md)")
    parser.add_argument("--covariance", choices=COVARIANCES, default=None,
                        help="class covariance estimator: ml (default, the paper's maximum likelihood), ledoit-wolf "
                             "or oas (scikit-learn's shrinkage, chosen by the data: for many features)")


#: Sensation flags -> ``perception.sensation_settings.SensationParams`` field and type.
_SENSATION_FLAGS = {"onset": float, "offset": float, "deadband": float, "min_frames": int, "max_frames": int,
                    "rate": float, "spike_filter": str, "baseline_tau": float, "min_taxels": int,
                    "floor_quantile": float, "hot_fraction": float}


def add_sensation_arguments(parser, auto: bool = False) -> None:
    """``--sensation FILE[|auto]`` and one flag per setting (``perception.sensation_settings.SensationParams``).

    Flags override the file (or the default: the model's settings for run, the iCub defaults for
    train and evaluate)."""
    from perception.sensation_settings import SPIKE_FILTERS

    g = parser.add_argument_group("sensation (contact segmentation; docs/PERCEPTION.md)")
    g.add_argument("--sensation", metavar="FILE|auto" if auto else "FILE",
                   help="sensation settings JSON (as written in a model file or session.json)"
                        + ("; 'auto': chosen from the idle noise and the labelled touches of the data" if auto else ""))
    g.add_argument("--onset", type=float, metavar="X", help="normalised activation that starts a contact (default 0.05)")
    g.add_argument("--offset", type=float, metavar="X", help="normalised activation that ends it (< onset; default 0.025)")
    g.add_argument("--deadband", type=float, metavar="RAW", help="raw units removed from every taxel (default 2)")
    g.add_argument("--min-frames", type=int, metavar="N", help="shorter contacts are dropped (default 3)")
    g.add_argument("--max-frames", type=int, metavar="N", help="longer contacts are cut (default 500)")
    g.add_argument("--rate", type=float, metavar="HZ", help="frame rate (default: from the data's timestamps)")
    g.add_argument("--spike-filter", choices=SPIKE_FILTERS, help="spatial median over each taxel's neighbours (default none)")
    g.add_argument("--baseline-tau", type=float, metavar="S", help="slow per-taxel baseline tracker, time constant s (default 0 = off)")
    g.add_argument("--min-taxels", type=int, metavar="K",
                   help="spatial gate: a contact needs K active taxels that are neighbours on the layout, so an "
                        "isolated spike never opens or holds one (default 1 = off)")
    g.add_argument("--floor-quantile", type=float, metavar="Q",
                   help="per-taxel noise floor: the Q quantile of each taxel's idle values, subtracted from it; "
                        "learnt from the frames outside every labelled touch (train/evaluate --from, replay, "
                        "import --check); run uses the model's (default off)")
    g.add_argument("--hot-fraction", type=float, metavar="F",
                   help="mask hot taxels: above the onset level (after the floor) on more than F of the idle "
                        "frames, or stuck (default off)")


def sensation_overrides(args) -> dict:
    """The sensation flags given on the command line, as ``SensationParams`` fields."""
    out = {}
    for flag in _SENSATION_FLAGS:
        v = getattr(args, flag, None)
        if v is not None:
            out[{"rate": "rate_hz", "baseline_tau": "baseline_tau_s"}.get(flag, flag)] = v
    return out


def sensation_from_args(args, base=None):
    """The settings the options ask for, or ``"auto"`` (the caller chooses them from its data).

    ``base``: the settings to start from when no ``--sensation FILE`` is given (None: the defaults).
    Raises ``ConfigError`` (one line) for a bad file or value.
    """
    from perception.errors import ConfigError
    from perception.sensation_settings import SensationParams

    spec = getattr(args, "sensation", None)
    over = sensation_overrides(args)
    if spec == "auto":
        return "auto"
    params = SensationParams.load(spec) if spec else (base or SensationParams())
    if not over:
        return params
    try:
        return params.updated(**over)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad sensation setting: {exc}") from None


def sensation_for_recording(args, recording, command: str, base=None):
    """``sensation_from_args`` for a command that reads one recording (``import --check``, ``run``,
    ``replay``): ``--sensation auto`` is chosen from ``recording``'s labelled touches and idle
    frames (``sessions.analysis.labelled.auto_sensation``; flags on top), with its report lines on
    stderr; ``recording`` None (a live or simulated source) refuses auto in one line."""
    import sys

    from perception.errors import ConfigError

    params = sensation_from_args(args, base=base)
    if params != "auto":
        return params
    if recording is None:
        raise ConfigError(f"{command} --sensation auto needs labelled data to choose from, and this source has none: "
                          "choose the settings on labelled recordings (train --from REC --sensation auto writes them "
                          "into the model file; run --model FILE uses them) or give --sensation FILE")
    from sessions.analysis.labelled import auto_sensation, report_lines

    params, report = auto_sensation(recording, command=command, overrides=sensation_overrides(args))
    for line in report_lines(report):
        print(f"touch-emotion: {line}", file=sys.stderr)
    return params


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option: stores into the new option's ``dest`` and prints one notice on
    stderr (``add_simulated_participants_argument`` uses it for ``--participant-model``)."""

    def __init__(self, option_strings, dest, new: str, why: str = "", **kw):
        self.new, self.why = new, why
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        import sys

        why = f" ({self.why})" if self.why else ""
        print(f"touch-emotion: warning: {option_string} is deprecated{why}; use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_simulated_participants_argument(group) -> None:
    """``--simulated-participants FILE`` (a ``touch-emotion fit-participant`` file) and its deprecated
    alias ``--participant-model`` (hidden: the name is taken by adapt's participant_model.json)."""
    group.add_argument("--simulated-participants", default=None, metavar="FILE",
                       help="simulated-participants file (format touch-emotion/simulated-participants, written by "
                            "touch-emotion fit-participant) to draw the participant from (default: the population "
                            "measured on real touches, docs/PERCEPTION.md)")
    group.add_argument("--participant-model", dest="simulated_participants", action=DeprecatedAlias,
                       new="--simulated-participants",
                       why="it names a simulated-participants file, not the participant model --adapt writes")


def seconds(text: str) -> float:
    """A duration in seconds, >= 0 (0 = never)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def megabytes(text: str) -> int:
    """A size in MB (10^6 bytes), >= 0, as bytes."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size in MB, got {text!r}") from None
    if not 0 <= value < 1e9:
        raise argparse.ArgumentTypeError(f"expected a size in MB >= 0, got {text!r}")
    return int(value * 1e6)


def add_fault_options(parser) -> None:
    """``--stream-timeout`` and ``--min-free`` (run and resume)."""
    parser.add_argument("--stream-timeout", type=seconds, default=30.0, metavar="S",
                        help="a live stream silent this long pauses the session: keep waiting (p) or abort (q, "
                             "Ctrl-C); default 30, 0 = wait without pausing")
    parser.add_argument("--min-free", type=megabytes, default=None, metavar="MB",
                        help="refuse to start with less free disk space in the session folder (default 512)")
