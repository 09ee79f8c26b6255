"""The option groups the subcommands share: one home for the CLI vocabulary (docs/CLI.md), with its
argument types in ``_types``, old spellings in ``_deprecation`` and the sensation options in ``_sensation``.

No command module imports another; what several share is here (``_launch`` assembles a session,
``_labelled`` holds the labelled-data steps of train / calibrate / evaluate). pkgutil discovery
skips these ``_`` modules."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from sessions.analysis.reports.formats import REPORT_FORMATS
from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    FEATURE_SETS,
    FEATURES,
    LOG_SCALE_PREFIX,
    LSL_MARKER_NAME,
)

from ._deprecation import add_deprecated, add_renamed
from ._types import (
    at_least,
    bounded,
    comma_list,
    feature_set,
    feature_sets,
    formats,
    megabytes,
    names,
    number,
    seconds,
    thresholds,
)


def add_feature_sets_argument(parser, type, help: str) -> None:
    """``--feature-sets LIST``: the feature sets a command compares or searches (evaluate,
    experiment, calibrate; dest ``features``), and its old spelling ``--features``, which now means
    one model's features everywhere (train, replay, study sweep)."""
    why = "--features names one model's features: train, replay, study sweep"
    add_renamed(
        parser,
        "--feature-sets",
        "--features",
        "features",
        type=type,
        default=None,
        metavar="LIST",
        help=help,
        old_kw={"type": type, "why": why},
    )


def add_model_arguments(parser, features_help: str, many: bool = False) -> None:
    """``--features`` (train: one model's features) or, ``many``, ``--feature-sets`` (evaluate:
    several sets side by side), and ``--covariance``."""
    from perception.model import COVARIANCES

    sets = ", ".join(f"{k} ({'+'.join(v)})" for k, v in FEATURE_SETS.items() if not k.startswith(LOG_SCALE_PREFIX))
    help = (
        f"{features_help}; sets: {sets}, each also as {LOG_SCALE_PREFIX}<set> (the class Gaussians on the "
        f"features' log scale); features: {', '.join(FEATURES)} (units: docs/PERCEPTION.md)"
    )
    if many:
        add_feature_sets_argument(parser, feature_sets, help)
    else:
        parser.add_argument("--features", type=feature_set, default=None, help=help)
    parser.add_argument(
        "--covariance",
        choices=COVARIANCES,
        default=None,
        help="class covariance estimator: ml (default, the paper's maximum likelihood), ledoit-wolf "
        "or oas (scikit-learn's shrinkage, chosen by the data: for many features)",
    )


def add_report_arguments(parser, name: str) -> None:
    """``--out DIR`` (default ``./<name>-results``), ``--format LIST``, ``--no-plots`` and ``--json``
    of a command writing one report folder, ``<name>.json/.md/.html`` (evaluate, experiment)."""
    parser.add_argument(
        "--out",
        default=f"{name}-results",
        help=f"folder for {name}.json/.md/.html, CSV files and PNG plots (default ./{name}-results)",
    )
    add_format_argument(parser, name)
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--json", action="store_true", help="print the full result as JSON on stdout (the table goes to stderr)"
    )


def add_format_argument(
    parser, what: str, choices: Sequence[str] = REPORT_FORMATS, note: str = "the PNG plots go with the md"
) -> None:
    """``--format LIST`` (dest ``formats``): which of the report's files to write, comma separated or
    repeated, from ``choices`` (``sessions.analysis.reports.formats``; default all); a bad name is
    refused by the parser."""
    parser.add_argument(
        "--format",
        dest="formats",
        type=formats(choices),
        action="extend",
        default=None,
        metavar="LIST",
        help=f"the {what}'s files to write: comma-separated subset of {','.join(choices)}, repeatable "
        f"(default: all; {note})",
    )


def report_formats(args, choices: Sequence[str] = REPORT_FORMATS) -> tuple[str, ...]:
    """The formats ``--format`` asked for (``add_format_argument``), in order, each once; default all of ``choices``."""
    return tuple(dict.fromkeys(args.formats)) if getattr(args, "formats", None) else tuple(choices)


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
        type=at_least(0),
        default=None,
        metavar="S",
        help="seed of the simulated participant (how hard / how long they touch, their choices); "
        "default: derived from --seed",
    )
    add_simulated_participants_argument(s)
    s.add_argument(
        "--wrong-rate",
        type=bounded(0.0, 1.0),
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
        type=seconds,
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
        type=at_least(0),
        default=None,
        metavar="I",
        help="participant index for --order counterbalanced (default 0)",
    )
    g.add_argument(
        "--seed",
        type=at_least(0),
        default=None,
        metavar="S",
        help="session seed: trial order and simulated participant (default: random, recorded)",
    )


def add_trial_arguments(
    g,
    *,
    per_touch: str = "trials per touch type and threshold (default 20, the paper's)",
    pause: str = "inter-trial pause, s (default 0.5)",
    trial_s: str = "time cap of a trial, s (default 60)",
    contacts: bool = True,
    default_per_touch: str | None = None,
    old_per_touch: str | None = None,
) -> None:
    """``--trials-per-touch``, ``--pause``, ``--max-contacts`` (``contacts``) and ``--max-trial-s``
    (run, collect, study init) as typed numbers; ``old_per_touch``: a deprecated spelling of the first."""
    kw = dict(type=at_least(1), default=default_per_touch, metavar="N", help=per_touch)
    if old_per_touch:
        add_renamed(g, "--trials-per-touch", old_per_touch, "trials_per_touch", **kw)
    else:
        g.add_argument("--trials-per-touch", **kw)
    g.add_argument("--pause", type=bounded(0.0), default=None, metavar="S", help=pause)
    if contacts:
        g.add_argument(
            "--max-contacts", type=at_least(1), default=None, metavar="N", help="contact cap of a trial (default 20)"
        )
    g.add_argument("--max-trial-s", type=bounded(0.0, low_open=True), default=None, metavar="S", help=trial_s)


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
        type=bounded(0.0, 1.0, high_open=True),
        default=None,
        metavar="P",
        help="--adapt confident learns from decisions with confidence above P (default 0.9)",
    )
    a.add_argument(
        "--adapt-strength",
        type=bounded(0.0, low_open=True),
        default=None,
        metavar="N",
        help="prior strength: pseudo-contacts per class behind the trained mean and covariance "
        "(default 20; larger adapts more slowly)",
    )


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
            help="candidates per study: each search (each outer fold's and the final one) pools 2 studies (default 50 each)",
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
        add_feature_sets_argument(
            parser, names(tuple(FEATURE_SETS), "feature set"), "comma-separated feature sets to search (default: all)"
        )
    parser.add_argument(
        f"--{prefix}tolerance",
        dest="tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        help="contact-match tolerance of the selection: candidates within this of the best match "
        f"compete: every model scored on their segmentations (default {DEFAULT_TOLERANCE:g})",
    )


def add_label_mapping_argument(parser, help: str) -> None:
    """``--label-mapping`` (recorded label -> touch type; train, calibrate, evaluate) and its old
    spelling ``--mapping`` (which ``run`` and ``face`` use for touch -> emotion: now ``--emotion-mapping``)."""
    add_renamed(parser, "--label-mapping", "--mapping", "mapping", default=None, metavar="LABEL:TOUCH,...", help=help)
