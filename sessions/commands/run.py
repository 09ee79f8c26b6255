"""``touch-emotion run``: a participant session (default: the paper's 160 trials, simulated participant)."""

from __future__ import annotations

import argparse

from ._deprecation import add_renamed
from ._options import (
    add_adapt_arguments,
    add_order_arguments,
    add_output_arguments,
    add_participant_arguments,
    add_simulated_arguments,
    add_threshold_argument,
    add_trial_arguments,
    one_line_errors,
)
from ._sensation import add_sensation_arguments
from ._types import at_least, bounded
from sessions.sources.base import TRIALS_PER_WINDOW

from ._launch import build_protocol, launch

NAME = "run"
HELP = (
    "run a participant session: instructed touches, Bayesian perception, the robot's face; "
    "recorded to <out>/<session>/ (default: the paper's 160-trial protocol on a simulated participant)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    g = p.add_argument_group("session")
    add_participant_arguments(g)
    add_threshold_argument(g, "default: the paper's 0.3 and 0.9", dest="threshold")
    add_trial_arguments(g)
    add_order_arguments(g, touches="instructed touch set", order="trial order within each threshold block")
    g.add_argument("--model", default=None, metavar="FILE", help="touch model file (default: the shipped model)")
    g.add_argument(
        "--trials-per-window",
        choices=TRIALS_PER_WINDOW,
        default=None,
        help="--source recorded: of a labelled recording: until-window-ends (the live protocol: after a "
        "decision the next trial of the labelled window begins at its next contact, as many trials as "
        "decisions; default for an import file) or one trial per window (default for a session folder: "
        "its trials again, one for one, unless it was run until-window-ends)",
    )
    add_renamed(
        g,
        "--emotion-mapping",
        "--mapping",
        "mapping",
        default=None,
        metavar="FILE",
        help="touch -> emotion mapping JSON file (default: the paper's)",
    )
    fr = p.add_argument_group("free interaction (docs/SESSIONS.md)")
    fr.add_argument(
        "--free",
        action="store_true",
        help="no instructed touches: the participant touches freely, each decision shows its emotion and "
        "starts a new belief; one --threshold (default 0.9); the session ends by --duration, "
        "--session-contacts or the operator (e)",
    )
    fr.add_argument(
        "--duration",
        type=bounded(0.0, low_open=True),
        default=None,
        metavar="S",
        help="free session length, s of source time",
    )
    fr.add_argument(
        "--session-contacts",
        type=at_least(1),
        default=None,
        metavar="N",
        help="free session: end after N contacts (default: no cap)",
    )
    fr.add_argument(
        "--keep-posterior",
        action="store_true",
        help="free session: a decision's posterior is the prior of the next (default: each starts from the uniform prior)",
    )
    fr.add_argument(
        "--ambiguous-rate",
        type=bounded(0.0, 1.0),
        default="0.15",
        metavar="P",
        help="free session, simulated participant: share of ambiguous touches (default 0.15)",
    )
    add_adapt_arguments(p)
    add_simulated_arguments(p)
    f = p.add_argument_group("robot face")
    f.add_argument(
        "--face-port",
        default=None,
        metavar="PORT",
        help="also show each face on the robot: the emotionInterface RPC port "
        "(e.g. /icub/face/emotions/in, /icubSim/face/emotions/in); default: rendered image only",
    )
    f.add_argument(
        "--yarp-server",
        default=None,
        metavar="HOST:PORT",
        help="YARP name server for yarp: sources and --face-port (default: from yarp.conf)",
    )
    add_sensation_arguments(p, auto=True)
    add_output_arguments(p, study=True)


def run(args) -> int:
    return launch(args, build_protocol(args))
