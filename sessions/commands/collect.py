"""``touch-emotion collect``: the data-collection protocol (labelled touches for training, no decisions)."""

from __future__ import annotations

import argparse

NAME = "collect"
HELP = (
    "collect labelled training touches: N instructed touches per class, raw frames and each trial's "
    "instructed label and time window recorded to <out>/<session>/ (neutral face, no decisions; "
    "train with touch-emotion train --from <session>)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ._options import (
        add_order_arguments,
        add_output_arguments,
        add_participant_arguments,
        add_simulated_arguments,
        one_line_errors,
    )
    from sessions.session.protocol import DEFAULT_QUIET_S

    one_line_errors(p)
    g = p.add_argument_group("collection")
    add_participant_arguments(g)
    g.add_argument(
        "--touches-per-class", default="20", metavar="N", help="instructed touches of each class (default %(default)s)"
    )
    add_order_arguments(g, touches="classes to collect", order="order of the instructed touches")
    g.add_argument("--pause", default=None, metavar="S", help="pause between touches, s (default 0.5)")
    g.add_argument(
        "--quiet-s",
        default=str(DEFAULT_QUIET_S),
        metavar="S",
        help="a touch's window ends this long after its last contact ended, with no contact open "
        "(default %(default)s; 0: only the operator's 'd'/Enter or the time cap end it)",
    )
    g.add_argument("--max-trial-s", default=None, metavar="S", help="time cap of one touch's window, s (default 60)")
    g.add_argument(
        "--yarp-server",
        default=None,
        metavar="HOST:PORT",
        help="YARP name server for yarp: sources (default: from yarp.conf)",
    )
    add_simulated_arguments(p)
    from ._sensation import add_sensation_arguments

    add_sensation_arguments(p, auto=True)
    add_output_arguments(p, study=True)


def build_protocol(args):
    from ._options import protocol_options
    from ._types import number
    from sessions.session.protocol import Protocol

    kw = protocol_options(
        args,
        (("pause", "inter_trial_pause_s", float), ("max_trial_s", "max_trial_s", float), ("quiet_s", "quiet_s", float)),
    )
    n = number(args.touches_per_class, "--touches-per-class", int)
    if n < 1:  # checked here: the protocol would name its own field (trials_per_touch)
        from perception.errors import ConfigError

        raise ConfigError(f"--touches-per-class must be at least 1, not {n}")
    return Protocol.collect(n, **kw)


def run(args) -> int:
    from ._launch import launch

    # the simulated participant plays one touch per instruction, as a collection participant does
    return launch(args, build_protocol(args), touches_per_instruction=1)
