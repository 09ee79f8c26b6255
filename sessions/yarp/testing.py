"""Real YARP for tests and benchmarks: a ``yarpserver`` on 127.0.0.1 and helper processes.

``YarpServer`` starts the official name server from the ``yarp`` wheel with a temporary
``YARP_CONFIG_HOME`` on a free loopback port, in its own process group, and stops it (and every
helper started through it) by process group. The helpers run with the official bindings:

    python -m sessions.yarp.testing publish --port /icub/skin/left_arm_comp --size 768 --count 100
    python -m sessions.yarp.testing rpc-server --port /icub/face/emotions/in --log commands.txt

A published frame ``k`` (envelope count ``start + k``, unless skipped) holds ``seq + arange(size) % 256``
so a reader can check every value; ``--skip a:b`` leaves out envelope counts ``a..b-1`` (a gap).
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def yarp_bin(name: str) -> Path | None:
    """The real binary from the wheel (not the Python wrapper), or None when YARP is not installed."""
    try:
        import yarp  # noqa: F401
    except Exception:
        return None
    path = Path(yarp.__file__).parent / "bin" / name
    return path if path.is_file() else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def expected_values(seq: int, size: int):
    import numpy as np

    return ((seq + np.arange(size)) % 256).astype(np.float64)


class YarpServer:
    """A real ``yarpserver`` on 127.0.0.1 with its own ``YARP_CONFIG_HOME`` (context manager)."""

    def __init__(self) -> None:
        binary = yarp_bin("yarpserver")
        if binary is None:
            raise RuntimeError("YARP wheel not installed (no yarpserver)")
        self.home = Path(tempfile.mkdtemp(prefix="yarp-test-"))
        self.port = free_port()
        (self.home / "yarp.conf").write_text(f"127.0.0.1 {self.port} yarp\n")
        self.env = dict(os.environ, YARP_CONFIG_HOME=str(self.home), YARP_IP="127.0.0.1")
        self.address = f"127.0.0.1:{self.port}"
        self._procs: list[subprocess.Popen] = []
        self.server = self._spawn(
            [str(binary), "--ip", "127.0.0.1", "--socket", str(self.port), "--read",
             "--portdb", ":memory:", "--subdb", ":memory:"],
            log=self.home / "yarpserver.log",
        )
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"yarpserver exited: {(self.home / 'yarpserver.log').read_text()[-500:]}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.1)
        self.close()
        raise RuntimeError("yarpserver did not start within 15 s")

    def _spawn(self, argv, log: Path | None = None) -> subprocess.Popen:
        out = open(log, "wb") if log else subprocess.DEVNULL
        proc = subprocess.Popen(argv, env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        self._procs.append(proc)
        return proc

    def helper(self, *args: str, log: str | None = None) -> subprocess.Popen:
        """Start ``python -m sessions.yarp.testing <args>`` against this server."""
        root = Path(__file__).resolve().parents[2]
        env_log = self.home / (log or f"helper-{len(self._procs)}.log")
        proc = self._spawn([sys.executable, "-m", "sessions.yarp.testing", *args], log=env_log)
        proc.log_path = env_log  # type: ignore[attr-defined]
        proc.args_cwd = root  # type: ignore[attr-defined]
        return proc

    def wait_registered(self, port: str, timeout: float = 15.0) -> None:
        from .client import PortNotFound, query_port
        from .config import parse_host_port

        ns = parse_host_port(self.address)
        deadline = time.monotonic() + timeout
        while True:
            try:
                query_port(port, ns)
                return
            except PortNotFound:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    @staticmethod
    def stop(proc: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 5.0) -> None:
        """Stop one process by its process group (it was started in a new session)."""
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=timeout)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=timeout)

    def close(self) -> None:
        for proc in reversed(self._procs):
            self.stop(proc)
        shutil.rmtree(self.home, ignore_errors=True)

    def __enter__(self) -> YarpServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _publish(args) -> int:
    import yarp

    yarp.Network.init()
    port = yarp.BufferedPortVector()
    if not port.open(args.port):
        print(f"cannot open {args.port}", file=sys.stderr)
        return 1
    if args.wait_reader:
        while port.getOutputCount() == 0:
            time.sleep(0.01)
    skip = range(0)
    if args.skip:
        a, b = (int(x) for x in args.skip.split(":"))
        skip = range(a, b)
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    start = time.monotonic()
    seq = args.start
    sent = 0
    while args.count <= 0 or sent < args.count:
        if seq in skip:
            seq += 1
            continue
        v = port.prepare()
        if not args.fast or v.size() != args.size:
            # --fast (benchmarks): fill each pooled buffer once, so the publisher is not the bottleneck
            v.resize(args.size)
            for i, x in enumerate(expected_values(seq, args.size)):
                v[i] = float(x)
        if not args.no_envelope:
            port.setEnvelope(yarp.Stamp(seq, time.time()))
        port.write(args.strict)
        sent += 1
        seq += 1
        if period:
            delay = start + sent * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    port.waitForWrite()
    time.sleep(args.linger)
    port.close()
    return 0


def _rpc_server(args) -> int:
    import yarp

    yarp.Network.init()
    port = yarp.RpcServer()
    if not port.open(args.port):
        print(f"cannot open {args.port}", file=sys.stderr)
        return 1
    log = open(args.log, "a", buffering=1)
    cmd, reply = yarp.Bottle(), yarp.Bottle()
    while True:
        if not port.read(cmd, True):
            continue
        log.write(cmd.toString() + "\n")
        reply.clear()
        reply.addVocab32("ok")
        port.reply(reply)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sessions.yarp.testing")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("publish", help="publish test Vectors from a BufferedPortVector")
    p.add_argument("--port", required=True)
    p.add_argument("--size", type=int, default=768)
    p.add_argument("--count", type=int, default=100, help="frames to send (0 = forever)")
    p.add_argument("--rate", type=float, default=100.0, help="frames/s (0 = as fast as possible)")
    p.add_argument("--start", type=int, default=0, help="first envelope count")
    p.add_argument("--skip", help="a:b leaves out envelope counts a..b-1")
    p.add_argument("--no-envelope", action="store_true")
    p.add_argument("--strict", action="store_true", help="write(strict): never drop a frame")
    p.add_argument("--wait-reader", action="store_true", help="start sending once a reader is connected")
    p.add_argument("--fast", action="store_true", help="fill values only once per pooled buffer (benchmarks)")
    p.add_argument("--linger", type=float, default=0.5, help="s to stay open after the last frame")
    r = sub.add_parser("rpc-server", help="an RpcServer that logs each command and replies [ok]")
    r.add_argument("--port", required=True)
    r.add_argument("--log", required=True)
    args = ap.parse_args(argv)
    return _publish(args) if args.cmd == "publish" else _rpc_server(args)


if __name__ == "__main__":
    sys.exit(main())
