"""The options and argument types the subcommands share: one home for the CLI vocabulary (docs/CLI.md).

No command module imports another; what several share is here (``_launch`` assembles a session,
``_labelled`` holds the labelled-data steps of train / calibrate / evaluate). pkgutil discovery
skips these ``_`` modules."""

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
                f"unknown {what}(s) {', '.join(bad) or 'none'}; choose from {', '.join(choices)}"
            )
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
    return (
        text.strip() if text.strip() in _feature_sets() else name if name != "custom" else "+".join(features)
    ), features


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
                f"with '+' (e.g. pressure+duration+spread)"
            ) from None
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
    parser.add_argument(
        "--features",
        type=feature_sets if many else feature_set,
        default=None,
        help=f"{features_help}; sets: {sets}; features: {', '.join(FEATURES)} (units: docs/PERCEPTION.md)",
    )
    parser.add_argument(
        "--covariance",
        choices=COVARIANCES,
        default=None,
        help="class covariance estimator: ml (default, the paper's maximum likelihood), ledoit-wolf "
        "or oas (scikit-learn's shrinkage, chosen by the data: for many features)",
    )


#: Sensation flags -> ``perception.sensation_settings.SensationParams`` field and type.
_SENSATION_FLAGS = {
    "onset": float,
    "offset": float,
    "deadband": float,
    "min_frames": int,
    "max_frames": int,
    "rate": float,
    "spike_filter": str,
    "baseline_tau": float,
    "min_taxels": int,
    "floor_quantile": float,
    "hot_fraction": float,
}


def add_sensation_arguments(parser, auto: bool = False) -> None:
    """``--sensation FILE[|auto]`` and one flag per setting (``perception.sensation_settings.SensationParams``).

    Flags override the file (or the default: the model's settings for run, the iCub defaults for
    train and evaluate)."""
    from perception.sensation_settings import SPIKE_FILTERS

    g = parser.add_argument_group("sensation (contact segmentation; docs/PERCEPTION.md)")
    g.add_argument(
        "--sensation",
        metavar="FILE|auto" if auto else "FILE",
        help="sensation settings JSON (as written in a model file or session.json)"
        + ("; 'auto': chosen from the idle noise and the labelled touches of the data" if auto else ""),
    )
    g.add_argument(
        "--onset", type=float, metavar="X", help="normalised activation that starts a contact (default 0.05)"
    )
    g.add_argument(
        "--offset", type=float, metavar="X", help="normalised activation that ends it (< onset; default 0.025)"
    )
    g.add_argument("--deadband", type=float, metavar="RAW", help="raw units removed from every taxel (default 2)")
    g.add_argument("--min-frames", type=int, metavar="N", help="shorter contacts are dropped (default 3)")
    g.add_argument("--max-frames", type=int, metavar="N", help="longer contacts are cut (default 500)")
    g.add_argument("--rate", type=float, metavar="HZ", help="frame rate (default: from the data's timestamps)")
    g.add_argument(
        "--spike-filter", choices=SPIKE_FILTERS, help="spatial median over each taxel's neighbours (default none)"
    )
    g.add_argument(
        "--baseline-tau",
        type=float,
        metavar="S",
        help="slow per-taxel baseline tracker, time constant s (default 0 = off)",
    )
    g.add_argument(
        "--min-taxels",
        type=int,
        metavar="K",
        help="spatial gate: a contact needs K active taxels that are neighbours on the layout, so an "
        "isolated spike never opens or holds one (default 1 = off)",
    )
    g.add_argument(
        "--floor-quantile",
        type=float,
        metavar="Q",
        help="per-taxel noise floor: the Q quantile of each taxel's idle values, subtracted from it; "
        "learnt from the frames outside every labelled touch (train/evaluate --from, replay, "
        "import --check); run uses the model's (default off)",
    )
    g.add_argument(
        "--hot-fraction",
        type=float,
        metavar="F",
        help="mask hot taxels: above the onset level (after the floor) on more than F of the idle "
        "frames, or stuck (default off)",
    )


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
    frames (``sessions.analysis.evaluation.sensation_search.auto_sensation``; flags on top), with its report lines on
    stderr; ``recording`` None (a live or simulated source) refuses auto in one line."""
    import sys

    from perception.errors import ConfigError

    params = sensation_from_args(args, base=base)
    if params != "auto":
        return params
    if recording is None:
        raise ConfigError(
            f"{command} --sensation auto needs labelled data to choose from, and this source has none: "
            "choose the settings on labelled recordings (train --from REC --sensation auto writes them "
            "into the model file; run --model FILE uses them) or give --sensation FILE"
        )
    from sessions.analysis.evaluation.sensation_search import auto_sensation, report_lines

    params, report = auto_sensation(recording, command=command, overrides=sensation_overrides(args))
    for line in report_lines(report):
        print(f"touch-emotion: {line}", file=sys.stderr)
    return params


def warn_deprecated(old: str, new: str, why: str = "") -> None:
    """The one-line notice of an old spelling (docs/CLI.md lists them; CHANGELOG.md says when each goes)."""
    import sys

    print(
        f"touch-emotion: warning: {old} is deprecated{f' ({why})' if why else ''} and will be removed in the "
        f"next release; use {new}",
        file=sys.stderr,
    )


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option, hidden from ``--help``: prints ``warn_deprecated``'s notice and
    stores into the new option's ``dest``. ``convert``: the old value -> the new option's value (a
    flag: ``nargs=0`` and ``convert=lambda _: value``); ``extend``: add to the new option's list."""

    def __init__(self, option_strings, dest, new: str, why: str = "", convert=None, extend: bool = False, **kw):
        self.new, self.why, self.convert, self.extend = new, why, convert, extend
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        warn_deprecated(option_string, self.new, self.why)
        if self.convert is not None:
            try:
                values = self.convert(values)
            except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
                parser.error(f"argument {option_string}: {exc}")
        if self.extend:
            values = [*(getattr(namespace, self.dest, None) or []), *values]
        setattr(namespace, self.dest, values)


def add_deprecated(parser, old: str, new: str, dest: str, **kw) -> None:
    """Register ``old`` as a deprecated spelling of ``new`` (``DeprecatedAlias``'s keywords in ``kw``)."""
    parser.add_argument(*old.split("/"), dest=dest, action=DeprecatedAlias, new=new, **kw)


def add_threshold_argument(parser, help: str, dest: str = "thresholds", old: str | None = None) -> None:
    """``--threshold T``, repeatable, a comma list accepted too (``--threshold 0.3,0.9`` = ``--threshold
    0.3 --threshold 0.9``); ``old``: a deprecated spelling (``--thresholds``)."""
    parser.add_argument(
        "--threshold",
        dest=dest,
        type=thresholds,
        action="extend",
        default=None,
        metavar="T",
        help=f"belief threshold in [0, 1), repeatable or comma-separated; {help}",
    )
    if old:
        add_deprecated(parser, old, "--threshold", dest, type=thresholds, extend=True)


def add_simulated_participants_argument(group) -> None:
    """``--simulated-participants FILE`` (a ``touch-emotion fit-participant`` file) and its deprecated
    alias ``--participant-model`` (hidden: the name is taken by adapt's participant_model.json)."""
    group.add_argument(
        "--simulated-participants",
        default=None,
        metavar="FILE",
        help="simulated-participants file (format touch-emotion/simulated-participants, written by "
        "touch-emotion fit-participant) to draw the participant from (default: the population "
        "measured on real touches, docs/PERCEPTION.md)",
    )
    add_deprecated(
        group,
        "--participant-model",
        "--simulated-participants",
        "simulated_participants",
        why="it names a simulated-participants file, not the participant model --adapt writes",
    )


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
    parser.add_argument(
        "--stream-timeout",
        type=seconds,
        default=30.0,
        metavar="S",
        help="a live stream silent this long pauses the session: keep waiting (p) or abort (q, "
        "Ctrl-C); default 30, 0 = wait without pausing",
    )
    parser.add_argument(
        "--min-free",
        type=megabytes,
        default=None,
        metavar="MB",
        help="refuse to start with less free disk space in the session folder (default 512)",
    )


def one_line_errors(p: argparse.ArgumentParser) -> None:
    """Usage errors of ``p`` as one line, not the whole usage text."""

    def one_line_error(message: str):
        p.exit(2, f"touch-emotion: error: {message} (see {p.prog} --help)\n")

    p.error = one_line_error


def add_participant_arguments(g) -> None:
    g.add_argument(
        "--participant",
        default=None,
        metavar="PSEUDONYM",
        help="participant pseudonym (never a real name or e-mail; default: sim01 for the simulated "
        "participant, rec01 for a recording, live01 with a warning for a live stream)",
    )
    g.add_argument(
        "--force-pseudonym",
        action="store_true",
        help="accept a pseudonym that looks like a full name or e-mail address",
    )
    g.add_argument(
        "--source",
        default="simulated",
        metavar="simulated|recorded:<path>|lsl:<name>|yarp:<port>",
        help="skin source: the simulated participant (default), a recording (session folder, "
        "yarpdatadumper folder or import file), or a live LSL stream / iCub YARP ports",
    )
    g.add_argument(
        "--layout",
        default=None,
        metavar="FILE",
        help="a tactile array of your own: its taxel positions (x,y CSV, (n, 2) .npy or layout JSON, "
        "docs/formats.md); the LSL / YARP stream (or the simulated participant) is that array",
    )


def add_simulated_arguments(p: argparse.ArgumentParser):
    """The simulated participant's options (shared by run and collect); returns the group."""
    s = p.add_argument_group("simulated participant")
    add_renamed(
        s,
        "--pace",
        "--realtime",
        "pace",
        choices=("fast", "realtime"),
        default=None,
        help="fast: as fast as possible (default); realtime: the source paced at the 50 Hz wall clock",
        old_kw={"nargs": 0, "convert": lambda _: "realtime", "new": "--pace realtime"},
    )
    s.add_argument(
        "--participant-seed",
        default=None,
        metavar="S",
        help="seed of the simulated participant (how hard / how long they touch, their choices); "
        "default: derived from --seed",
    )
    add_simulated_participants_argument(s)
    s.add_argument(
        "--wrong-rate",
        default="0",
        metavar="P",
        help="probability that a simulated touch is not the instructed one (default 0)",
    )
    s.add_argument(
        "--parts",
        default=None,
        metavar="LIST",
        help="skin parts streamed, comma separated (default: the whole upper body)",
    )
    return s


def add_lsl_markers_argument(g) -> None:
    """``--lsl-markers [NAME]`` (run, collect, resume): the session's events as an LSL marker stream."""
    from perception.constants import LSL_MARKER_NAME

    g.add_argument(
        "--lsl-markers",
        nargs="?",
        const=LSL_MARKER_NAME,
        default=None,
        metavar="NAME",
        help="publish the session's events as an LSL marker stream (type Markers, one JSON object per "
        "event, stamped on the LSL clock, for LabRecorder beside the lab's other streams; default "
        f"name {LSL_MARKER_NAME}; docs/live.md)",
    )
    g.add_argument(
        "--lsl-markers-wait",
        default="10",
        metavar="S",
        help="with --lsl-markers: wait up to S s for a consumer (LabRecorder) before the session starts, "
        "so its first events are recorded too (default %(default)s; 0: do not wait)",
    )


def add_viewer_argument(parser) -> None:
    """``--viewer [URL]``: stream a session live to a Rerun viewer (run, collect, resume)."""
    parser.add_argument(
        "--viewer",
        nargs="?",
        const="spawn",
        default=None,
        metavar="URL",
        help="also stream live to a Rerun viewer: spawn one (needs a display), or connect to a running "
        "one at URL (e.g. rerun+http://127.0.0.1:9876/proxy)",
    )


def add_output_arguments(p: argparse.ArgumentParser, study: bool = False) -> None:
    o = p.add_argument_group("output")
    o.add_argument(
        "--out", default="recordings", metavar="DIR", help="parent folder of sessions (default ./recordings)"
    )
    if study:
        o.add_argument(
            "--study",
            default=None,
            metavar="DIR",
            help="file the session in this study (sub-<participant>/ses-<NN>/, docs/STUDY.md) with the study's "
            "protocol and the participant's counterbalancing index (a new participant gets the next)",
        )
        o.add_argument(
            "--group", default=None, metavar="NAME", help="with --study: the group / condition of a new participant"
        )
    o.add_argument("--quiet", action="store_true", help="no progress display")
    add_viewer_argument(o)
    o.add_argument(
        "--foxglove",
        nargs="?",
        const=8765,
        default=None,
        type=int,
        metavar="PORT",
        help="serve the session live to Foxglove on 127.0.0.1 (foxglove-sdk WebSocket server, the same "
        "topics as session.mcap; default port 8765)",
    )
    add_lsl_markers_argument(o)
    o.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    add_fault_options(o)


def add_order_arguments(g, touches: str, order: str) -> None:
    """``--touches``, ``--order``, ``--participant-index`` and ``--seed``: what is instructed and in
    which order, shared by ``run`` and ``collect`` (``touches`` / ``order`` say what they mean there)."""
    g.add_argument(
        "--touches", default=None, metavar="LIST", help=f"{touches}, comma separated (default hard,soft,caress,pinch)"
    )
    g.add_argument(
        "--order", default=None, metavar="randomised|blocked|counterbalanced", help=f"{order} (default randomised)"
    )
    g.add_argument(
        "--participant-index",
        default=None,
        metavar="I",
        help="participant index for --order counterbalanced (default 0)",
    )
    g.add_argument(
        "--seed",
        default=None,
        metavar="S",
        help="session seed: trial order and simulated participant (default: random, recorded)",
    )


def add_adapt_arguments(
    p: argparse.ArgumentParser, default: str | None = "off", default_text: str = "off (the paper's fixed model)"
) -> None:
    """``--adapt`` / ``--adapt-confidence`` / ``--adapt-strength`` (run, replay, evaluate)."""
    a = p.add_argument_group("online adaptation (beyond the paper; docs/PERCEPTION.md)")
    a.add_argument(
        "--adapt",
        default=default,
        metavar="off|supervised|confident",
        help="learn the participant during the session: after each trial, its contacts update the "
        "class Gaussians (conjugate Normal-Inverse-Wishart over the trained model), labelled by "
        f"the instructed touch (supervised) or by the decision when confident; default {default_text}",
    )
    a.add_argument(
        "--adapt-confidence",
        default=None,
        metavar="P",
        help="--adapt confident learns from decisions with confidence above P (default 0.9)",
    )
    a.add_argument(
        "--adapt-strength",
        default=None,
        metavar="N",
        help="prior strength: pseudo-contacts per class behind the trained mean and covariance "
        "(default 20; larger adapts more slowly)",
    )


def number(value, name: str, kind=float):
    from perception.errors import ConfigError

    if value is None:
        return None
    try:
        return kind(value)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise ConfigError(f"{name} must be {what}, not {value!r}") from None


def comma_list(value):
    return None if value is None else tuple(x.strip() for x in value.split(",") if x.strip())


def protocol_options(args, numbers) -> dict:
    """The protocol keywords the options give (run and collect): each ``(option, keyword, type)`` of
    ``numbers`` that was set, and the instructed-set and order options (``add_order_arguments``)."""
    kw = {}
    for opt, key, kind in (*numbers, ("seed", "seed", int), ("participant_index", "participant_index", int)):
        v = number(getattr(args, opt), "--" + opt.replace("_", "-"), kind)
        if v is not None:
            kw[key] = v
    if args.touches is not None:
        kw["touches"] = comma_list(args.touches)
    if args.order is not None:
        kw["order"] = args.order
    return kw


def add_calibration_arguments(parser, prefix: str = "") -> None:
    """The search options shared by ``calibrate`` and ``evaluate --calibrate``."""
    from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL

    from sessions.analysis.evaluation.calibration_scores import DEFAULT_TOLERANCE

    if not prefix:
        add_renamed(
            parser,
            "--candidates",
            "--trials",
            "trials",
            type=at_least(1),
            default=50,
            metavar="N",
            help="candidates per search (each outer fold's and the final one; default 50)",
        )
        add_threshold_argument(parser, "of the live protocol (default 0.9)")
        parser.add_argument(
            "--seed", type=int, default=0, help="seed of the sampler and of stratified folds (default 0)"
        )
        parser.add_argument(
            "--max-contacts",
            type=at_least(1),
            default=DEFAULT_MAX_CONTACTS_PER_TRIAL,
            help=f"cap on contacts per trial (default {DEFAULT_MAX_CONTACTS_PER_TRIAL})",
        )
        parser.add_argument(
            "--folds",
            type=at_least(2),
            default=5,
            help="stratified folds where the touches come from one group (default 5)",
        )
        from perception.constants import FEATURE_SETS

        parser.add_argument(
            "--features",
            type=names(tuple(FEATURE_SETS), "feature set"),
            default=None,
            help="comma-separated feature sets to search (default: all)",
        )
    parser.add_argument(
        f"--{prefix}tolerance",
        dest="tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        help="contact-match tolerance of the selection: candidates within this of the best match "
        f"compete on live accuracy (default {DEFAULT_TOLERANCE:g})",
    )


def add_renamed(parser, new: str, old: str, dest: str, old_kw: dict | None = None, **kw) -> None:
    """Option ``new`` (``kw``: its ``add_argument`` keywords) and its deprecated spelling ``old``
    ("-o/--output" for several), exclusive: both given is refused in one line. ``old_kw``: the
    old spelling's ``DeprecatedAlias`` keywords (default: the new one's type, nargs and choices)."""
    x = parser.add_mutually_exclusive_group()
    x.add_argument(new, dest=dest, **kw)
    if old_kw is None:
        old_kw = {k: kw[k] for k in ("type", "nargs", "const", "choices") if k in kw}
    x.add_argument(*old.split("/"), dest=dest, action=DeprecatedAlias, new=old_kw.pop("new", new), **old_kw)


def one_part(text: str) -> str:
    """``--parts`` of a command that reads or simulates one skin part: a single name."""
    given = [v for v in text.replace(" ", "").split(",") if v]
    if len(given) != 1:
        raise argparse.ArgumentTypeError(f"expected one skin part, got {text!r}")
    return given[0]


def at_least(low: int) -> Callable[[str], int]:
    """An argument type: an integer >= ``low`` (a count: trials, folds, contacts, candidates)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def fraction(low_open: bool = True) -> Callable[[str], float]:
    """An argument type: a number in (0, 1] (``low_open``) or [0, 1]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not ((0.0 < value) if low_open else (0.0 <= value)) or not value <= 1.0:
            raise argparse.ArgumentTypeError(f"must be in {'(' if low_open else '['}0, 1], got {text}")
        return value

    return parse


def non_negative(text: str) -> float:
    """An argument type: a number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def add_label_mapping_argument(parser, help: str) -> None:
    """``--label-mapping`` (recorded label -> touch type; train, calibrate, evaluate) and its old
    spelling ``--mapping`` (which ``run`` and ``face`` use for touch -> emotion: now ``--emotion-mapping``)."""
    add_renamed(parser, "--label-mapping", "--mapping", "mapping", default=None, metavar="LABEL:TOUCH,...", help=help)
