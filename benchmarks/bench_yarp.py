"""Live source overhead: frames/s read for a 768-value skin port, as multiples of the 50 Hz skin rate.

Measured side by side in one run, against a real yarpserver on 127.0.0.1 and a real
``BufferedPortVector`` publisher (official bindings, strict writes, as fast as it can):

* ``yarp_python``: our pure-Python reader (binary tcp carrier, reverse mode) through ``YarpSource``;
* ``yarp_bindings``: the official bindings' reader (``BufferedPortVector``) through ``YarpSource``;
  the baseline of the ratio;
* ``parse_only_python``: the pure-Python message parse alone, on a captured message (no socket);
* ``lsl``: the ``lsl`` source fed by a real pylsl outlet pushing 768-float32 samples as fast as it can.

The end-to-end figures are bounded by the publisher too (they are what a session can take in,
not the parser alone). Run:  .venv/bin/python benchmarks/bench_yarp.py [--frames 3000]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

# the official bindings log port events on stdout, which must hold only the JSON result
os.environ.setdefault("YARP_QUIET", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from perception.constants import SKIN_RATE_HZ  # noqa: E402
from perception.events import SkinFrame  # noqa: E402

PORT = "/icub/skin/left_arm_comp"


def _take(source, n: int, timeout_s: float = 60.0) -> tuple[int, float]:
    """Frames read and seconds taken, timed from the first frame (connection set-up excluded).

    A live source waits for its stream to come back forever; a benchmark must not: the source is
    opened with ``idle_ticks`` (a ``SourceIdle`` event every poll while nothing arrives), so after
    ``timeout_s`` it stops with an error even when no frame comes at all (the publisher died or
    the reader reached a stale port)."""
    got, t_first = 0, None
    deadline = time.monotonic() + timeout_s
    for ev in source:
        if time.monotonic() > deadline:
            source.close()
            raise RuntimeError(f"{got} of {n} frames within {timeout_s:.0f} s: the publisher stopped")
        if isinstance(ev, SkinFrame):
            if t_first is None:
                t_first = time.perf_counter()
            got += 1
            if got >= n:
                break
    elapsed = time.perf_counter() - t_first
    source.close()
    return got - 1, elapsed


def _wait_unregistered(server, port: str, timeout_s: float = 15.0) -> None:
    from sessions.yarp.client import PortNotFound, query_port
    from sessions.yarp.config import parse_host_port

    ns = parse_host_port(server.address)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            query_port(port, ns)
        except PortNotFound:
            return
        time.sleep(0.1)


def bench_yarp(server, backend: str, n: int) -> dict:
    from sessions.sources.yarp_source import YarpSource

    port = PORT
    pub = server.helper(
        "publish",
        "--port",
        port,
        "--rate",
        "0",
        "--fast",
        "--strict",
        "--wait-reader",
        "--count",
        "0",  # until stopped: a burst of n frames and a linger could end before a loaded reader read one
    )
    server.wait_registered(port)
    try:
        src = YarpSource(port, yarp_server=server.address, backend=backend, on_status=lambda s: None, idle_ticks=True)
        frames, elapsed = _take(src, n)
    finally:
        server.stop(pub)
        # the next run opens the same port name: wait until this publisher is gone from the name
        # server, or the next reader may be sent to its closing port and wait for nothing
        _wait_unregistered(server, port)
    rate = frames / elapsed
    return {
        "frames": frames,
        "seconds": round(elapsed, 3),
        "frames_per_s": round(rate, 1),
        "x_skin_rate": round(rate / SKIN_RATE_HZ, 1),
    }


def bench_parse_only(n: int) -> dict:
    """The pure-Python parse of one captured-format message, repeated (no network)."""
    from sessions.yarp.client import PortAddress, VectorReader

    env = b"D 1234 1797188740.6871\0"
    head = struct.pack("<i", len(env)) + b"~\0\0\x01" + env
    body = head + struct.pack("<ii", 266, 768) + np.arange(768, dtype="<f8").tobytes()
    reader = VectorReader.__new__(VectorReader)  # parse only: no socket
    reader.address = PortAddress(PORT, "127.0.0.1", 0, "tcp")
    view = memoryview(bytearray(body))
    t0 = time.perf_counter()
    for _ in range(n):
        msg = reader._parse(view)
        msg.values.astype(np.float32)
    elapsed = time.perf_counter() - t0
    return {
        "frames": n,
        "seconds": round(elapsed, 3),
        "frames_per_s": round(n / elapsed, 1),
        "x_skin_rate": round(n / elapsed / SKIN_RATE_HZ, 1),
    }


LSL_OUTLET = """
import sys, time, numpy as np, pylsl
sys.path.insert(0, sys.argv[3])
from sessions.sources.lsl_source import stream_info
out = pylsl.StreamOutlet(stream_info(sys.argv[1], ["left_upper_arm"]), chunk_size=50, max_buffered=60)
while not out.have_consumers():
    time.sleep(0.01)
time.sleep(0.5)
chunk = np.tile(np.arange(768, dtype=np.float32), (50, 1))
for _ in range(int(sys.argv[2]) // 50 + 2):
    out.push_chunk(chunk)
while True:  # then on until stopped: a burst and a sleep could end before a loaded reader read it
    out.push_chunk(chunk)
    time.sleep(0.1)
"""


def bench_lsl(n: int) -> dict:
    from sessions.sources.lsl_source import LslSource

    name = f"bench-{os.getpid()}"
    proc = subprocess.Popen(
        [sys.executable, "-c", LSL_OUTLET, name, str(n), str(ROOT)],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        src = LslSource(name=name, on_status=lambda s: None, idle_ticks=True)
        frames, elapsed = _take(src, n)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(5)
    rate = frames / elapsed
    return {
        "frames": frames,
        "seconds": round(elapsed, 3),
        "frames_per_s": round(rate, 1),
        "x_skin_rate": round(rate / SKIN_RATE_HZ, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    args = ap.parse_args()
    from sessions.yarp.bindings import bindings_available
    from tests.fixtures.yarp_server import YarpServer

    out: dict = {"values_per_frame": 768, "skin_rate_hz": SKIN_RATE_HZ}
    ok, why = bindings_available()
    if ok:
        with YarpServer() as server:
            out["yarp_python"] = bench_yarp(server, "python", args.frames)
            out["yarp_bindings"] = bench_yarp(server, "bindings", args.frames)
        out["ratio_python_over_bindings"] = round(
            out["yarp_python"]["frames_per_s"] / out["yarp_bindings"]["frames_per_s"], 2
        )
    else:
        out["yarp_skipped"] = f"official YARP bindings not importable ({why})"
    out["parse_only_python"] = bench_parse_only(20000)
    out["lsl"] = bench_lsl(args.frames)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
