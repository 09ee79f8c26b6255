"""The sensation options (``--sensation FILE|auto`` and one flag per setting) and the settings they ask for
(``perception.sensation_settings.SensationParams``), shared by run, collect, replay, import, train and evaluate."""

from __future__ import annotations

import sys

from perception.errors import ConfigError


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


def sensation_request(args):
    """``(spec, overrides)`` of a command reading labelled recordings (train, evaluate): the settings
    ``--sensation`` asks for (``sensation_from_args``; None without it: the sources' default) and
    the setting flags to put on top of the sources' default or of auto (None when a FILE has them
    applied already)."""
    spec = sensation_from_args(args) if args.sensation else None
    return spec, (sensation_overrides(args) if not args.sensation or spec == "auto" else None)


def sensation_for_recording(args, recording, command: str, base=None):
    """``sensation_from_args`` for a command that reads one recording (``import --check``, ``run``,
    ``replay``): ``--sensation auto`` is chosen from ``recording``'s labelled touches and idle
    frames (``sessions.analysis.evaluation.auto_sensation.auto_sensation``; flags on top), with its report lines on
    stderr; ``recording`` None (a live or simulated source) refuses auto in one line."""
    params = sensation_from_args(args, base=base)
    if params != "auto":
        return params
    if recording is None:
        raise ConfigError(
            f"{command} --sensation auto needs labelled data to choose from, and this source has none: "
            "choose the settings on labelled recordings (train --from REC --sensation auto writes them "
            "into the model file; run --model FILE uses them) or give --sensation FILE"
        )
    from sessions.analysis.evaluation.auto_sensation import auto_sensation
    from sessions.analysis.evaluation.sensation_search import report_lines

    params, report = auto_sensation(recording, command=command, overrides=sensation_overrides(args))
    for line in report_lines(report):
        print(f"touch-emotion: {line}", file=sys.stderr)
    return params
