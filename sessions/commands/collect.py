"""``touch-emotion collect``: the data-collection protocol (labelled touches for training, no decisions)."""

from __future__ import annotations

import argparse

from ._deprecation import add_renamed
from ._launch import launch
from ._options import (
    add_order_arguments,
    add_output_arguments,
    add_participant_arguments,
    add_simulated_arguments,
    add_trial_arguments,
    one_line_errors,
    protocol_options,
)
from ._sensation import add_sensation_arguments
from ._types import bounded

NAME = "collect"
HELP = (
    "collect labelled training touches: N instructed touches per class, raw frames and each trial's "
    "instructed label and time window recorded to <out>/<session>/ (neutral face, no decisions; "
    "train with touch-emotion train --from <session>)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from sessions.session.protocol import DEFAULT_QUIET_S

    one_line_errors(p)
    g = p.add_argument_group("collection")
    add_participant_arguments(g)
    add_trial_arguments(
        g,
        per_touch="trials (instructed touches) of each class (default %(default)s)",
        pause="pause between touches, s (default 0.5)",
        trial_s="time cap of one touch's window, s (default 60)",
        contacts=False,
        default_per_touch="20",
        old_per_touch="--touches-per-class",
    )
    add_order_arguments(g, touches="classes to collect", order="order of the instructed touches")
    add_renamed(
        g,
        "--idle-s",
        "--quiet-s",
        "quiet_s",
        type=bounded(0.0),
        default=str(DEFAULT_QUIET_S),
        metavar="S",
        help="a touch's window ends after S s idle (no contact open) following its last contact "
        "(default %(default)s; 0: only the operator's 'd'/Enter or the time cap end it)",
        old_kw={"type": bounded(0.0), "why": "--quiet is the progress display's"},
    )
    g.add_argument(
        "--yarp-server",
        default=None,
        metavar="HOST:PORT",
        help="YARP name server for yarp: sources (default: from yarp.conf)",
    )
    add_simulated_arguments(p)
    add_sensation_arguments(p, auto=True)
    add_output_arguments(p, study=True)


def build_protocol(args):
    from sessions.session.protocol import Protocol

    kw = protocol_options(
        args,
        (("pause", "inter_trial_pause_s", float), ("max_trial_s", "max_trial_s", float), ("quiet_s", "quiet_s", float)),
    )
    return Protocol.collect(args.trials_per_touch, **kw)


def run(args) -> int:
    # the simulated participant plays one touch per instruction, as a collection participant does
    return launch(args, build_protocol(args), touches_per_instruction=1)
