"""``touch-emotion simulate-skin``: play the simulated participant as a live skin stream.

So a live session can run across two processes on one machine::

    touch-emotion simulate-skin --lsl sim-skin &                   # publisher
    touch-emotion run --source lsl:sim-skin ...                     # session

or, with the official YARP bindings importable and a yarpserver running::

    touch-emotion simulate-skin --yarp /icub/skin/left_arm_comp,/icub/skin/torso_comp &
    touch-emotion run --source yarp:/icub/skin/left_arm_comp,/icub/skin/torso_comp ...

The publisher cannot see the session's instructions (another process), so the participant follows
its own plan: ``--touch CLASS`` again and again, or by default the four touch classes in turn,
``--every`` seconds each.
"""

from __future__ import annotations

import argparse
import sys
import time
import math
import signal

from perception.constants import SKIN_RATE_HZ, TOUCH_CLASSES
from perception.errors import ConfigError
from sessions.yarp.bindings import bindings_available, init_bindings, open_port
from sessions.yarp.config import find_name_server
from sessions.yarp.ports import is_skin_port, part_from_port, resolve_ports

from ._options import add_simulated_participants_argument

NAME = "simulate-skin"
HELP = "publish the simulated participant's skin frames live over LSL (--lsl NAME) or YARP (--yarp PORTS)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument("--lsl", metavar="NAME", help="publish one LSL stream of this name (type Tactile)")
    out.add_argument(
        "--yarp",
        metavar="PORTS",
        help="publish YARP Vector ports, e.g. /icub/skin/left_arm_comp[,...] "
        "(one per part; needs the official yarp bindings and a running yarpserver)",
    )
    parser.add_argument("--yarp-server", metavar="HOST:PORT", help="YARP name server (default: from yarp.conf)")
    parser.add_argument("--parts", help="skin parts for --lsl, comma-separated (default the whole upper body)")
    parser.add_argument(
        "--layout",
        metavar="FILE",
        help="publish a tactile array of your own instead of iCub parts: its taxel positions (x,y CSV, "
        "(n, 2) .npy or layout JSON, docs/formats.md); with --yarp, the one port given carries it",
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="frames per second of every part (default 50, the iCub skin's)",
    )
    parser.add_argument("--touch", help="always play this touch (hard, soft, caress, pinch)")
    parser.add_argument("--every", type=float, default=10.0, help="s per touch class when cycling (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="participant seed (default 0)")
    parser.add_argument("--wrong-rate", type=float, default=0.0, help="probability of a wrong touch (default 0)")
    add_simulated_participants_argument(parser)
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many s (default: until Ctrl-C)")
    parser.add_argument("--wait", action="store_true", help="start playing once a reader is connected")


def _plan(args):
    """touch at source time t: a fixed class, or the classes in turn."""
    if args.touch is not None and args.touch not in TOUCH_CLASSES:
        raise ConfigError(f"unknown touch {args.touch!r}; known touches: {', '.join(TOUCH_CLASSES)}")
    if args.every <= 0:
        raise ConfigError(f"--every must be > 0, got {args.every}")
    if args.touch:
        return lambda t: (args.touch, 1)
    return lambda t: (TOUCH_CLASSES[int(t // args.every) % len(TOUCH_CLASSES)], int(t // args.every) + 1)


def ticks(frames, parts):
    """Group a source's frames into ticks ``(seq, t, {part: values})``, one frame of each part.

    A tick is handed on as soon as its last part arrives (not when the next tick starts), so a
    real-time source is published without an extra period of delay.
    """
    current = {}
    for f in frames:
        current[f.part] = f.values
        if len(current) == len(parts):
            yield f.seq, f.t, current
            current = {}


class _YarpOutlet:
    """One BufferedPortVector per part (official bindings), with an envelope (seq, time)."""

    def __init__(self, spec: str, yarp_server: str | None = None, array: str | None = None) -> None:
        from sessions.yarp.client import query_port

        ok, why = bindings_available()
        if not ok:
            raise ConfigError(f"--yarp needs the official YARP bindings ({why}); use --lsl instead")
        # without a reachable name server YARP opens "anonymous" ports nobody can find: refuse
        ns = find_name_server(yarp_server)
        query_port("/root", ns)
        self.yarp = yarp = init_bindings(yarp_server)
        self.ports = {}
        for name in resolve_ports(spec, arrays=(array,) if array else ()):
            port = yarp.BufferedPortVector()
            if not open_port(port, name):
                raise ConfigError(f"cannot open YARP port {name}")
            self.ports[array if array and not is_skin_port(name) else part_from_port(name)] = port
        self.parts = tuple(self.ports)

    def have_consumers(self) -> bool:
        return any(p.getOutputCount() > 0 for p in self.ports.values())

    def push(self, frames, seq: int, stamp: float) -> None:
        import numpy as np

        for part, port in self.ports.items():
            v = port.prepare()
            values = np.asarray(frames[part], dtype=np.float64)
            v.resize(len(values))
            for i, x in enumerate(values.tolist()):
                v[i] = x
            port.setEnvelope(self.yarp.Stamp(int(seq), float(stamp)))
            port.write()

    def close(self) -> None:
        for port in self.ports.values():
            port.close()


def run(args: argparse.Namespace) -> int:
    from perception.layout import part_size
    from sessions.sources.simulated import DEFAULT_PARTS, SimulatedParticipant

    plan = _plan(args)
    rate = SKIN_RATE_HZ if args.rate is None else float(args.rate)
    if not (math.isfinite(rate) and 0 < rate <= 10000):
        raise ConfigError(f"--rate must be a frame rate in (0, 10000] Hz, got {args.rate}")
    array = None
    if args.layout:
        from perception.layout import load_layout

        if args.parts:
            raise ConfigError("--layout publishes that array; leave out --parts")
        array = load_layout(args.layout)  # a bad file: one line, before any port opens
    population = None
    if args.simulated_participants:
        from perception.population import load_population

        population = load_population(args.simulated_participants)  # a bad file: one line, before any port opens

    def _terminate(*_):  # SIGTERM ends the stream like Ctrl-C: ports closed (and unregistered) cleanly
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    if args.lsl:
        from sessions.sources.lsl_source import SkinOutlet

        parts = (
            (array,) if array else (tuple(p.strip() for p in args.parts.split(",")) if args.parts else DEFAULT_PARTS)
        )
        outlet = SkinOutlet(args.lsl, parts, rate)
        where = f"LSL stream {args.lsl!r} ({sum(part_size(p) or 0 for p in parts)} float32 channels)"
    else:
        if args.parts:
            raise ConfigError("--parts is for --lsl; with --yarp the ports name the parts")
        outlet = _YarpOutlet(args.yarp, args.yarp_server, array)
        parts = outlet.parts
        where = f"YARP ports {args.yarp}"
    participant = SimulatedParticipant(
        parts=parts, seed=args.seed, wrong_rate=args.wrong_rate, realtime=True, population=population, rate_hz=rate
    )
    print(
        f"simulate-skin: publishing {', '.join(parts)} as {where} at {participant.rate_hz:g} Hz; Ctrl-C to stop",
        file=sys.stderr,
        flush=True,
    )
    if args.wait:
        while not outlet.have_consumers():
            time.sleep(0.05)
    touch, trial = plan(0.0)
    participant.instruct(touch, trial)
    sent, start = 0, time.monotonic()
    origin = None  # sender clock at source time 0 (LSL clock, or wall clock for YARP)
    try:
        for seq, t, frames in ticks(participant, parts):
            now_touch, now_trial = plan(t)
            if now_trial != trial:
                touch, trial = now_touch, now_trial
                participant.instruct(touch, trial)
            if args.lsl:
                # stamp each frame with its sampling time (the simulated clock moved onto the LSL
                # clock), as a device does: a late push then does not look like a lost frame
                if origin is None:
                    origin = outlet.now() - t
                outlet.push(frames, origin + t)
            else:
                if origin is None:  # same for the YARP envelope time, on the wall clock
                    origin = time.time() - t
                outlet.push(frames, seq, origin + t)
            sent += 1
            if args.duration and time.monotonic() - start >= args.duration:
                break
    except KeyboardInterrupt:
        pass
    finally:
        participant.close()
        if not args.lsl:
            outlet.close()
    print(f"simulate-skin: sent {sent} frames per part", file=sys.stderr)
    return 0
