"""The tests' pre-imported launcher (tests/fixtures/launcher.py, used by ``cli()``): the process it
starts is a process of its own, the same as a real exec of ``python -m`` as far as a command can
tell: argv, cwd, ``sys.path[0]``, exactly the caller's environment, stdin, default signal handling,
its own numpy seed, a normal exit (atexit, buffered output flushed), the exit status of a death by a
signal, no descriptor of the launcher's; a hang is killed at the timeout; the launcher stops with
its worker and leaves no process behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from tests.fixtures import launcher
from tests.fixtures.cli import ROOT, TE, _Launcher, cli

PROBE = "tests.fixtures.launcher_probe"


@pytest.fixture(scope="module")
def server():
    one = _Launcher()
    yield one
    one.close()


def launched(server, *args, cwd=ROOT, env=None, input=None, timeout=600.0) -> subprocess.CompletedProcess:
    return server.run([*TE, *map(str, args)], str(cwd), dict(os.environ if env is None else env), timeout, input, PROBE)


def execed(*args, cwd=ROOT, env=None, input=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", PROBE, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        input=input,
        timeout=600,
    )


def test_a_launched_process_is_what_a_real_exec_is(server, tmp_path):
    env = {**os.environ, "TOUCH_EMOTION_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    env.setdefault("RUST_LOG", launcher_rust_log())
    env.pop("COLUMNS", None)
    real = execed("report", 3, cwd=tmp_path, env=env, input="line one\nline two\n")
    ours = launched(server, "report", 3, cwd=tmp_path, env=env, input="line one\nline two\n")
    assert (ours.returncode, real.returncode) == (3, 3), ours.stderr + real.stderr
    assert ours.stderr == real.stderr == "to stderr\nsecond line\n"  # text mode: universal newlines
    got, want = json.loads(ours.stdout), json.loads(real.stdout)
    # exactly the caller's environment, plus the defaults the pre-imported libraries set when imported
    # (os.environ.setdefault: recorder's RUST_LOG, scikit-learn's KMP_*, OpenCV's LD_LIBRARY_PATH),
    # as in a process that imported them, which this one did
    assert {k: got["env"][k] for k in env} == env == want["env"]
    assert set(got["env"]) - set(env) <= {"KMP_DUPLICATE_LIB_OK", "KMP_INIT_AT_FORK", "LD_LIBRARY_PATH", "RUST_LOG"}
    for key in ("name", "argv", "orig_argv", "cwd", "path0", "stdin", "signals"):
        assert got[key] == want[key], key
    assert got["name"] == "__main__" and got["path0"] == str(tmp_path) and got["stdin"] == "line one\nline two\n"
    # SIGINT as a real exec from here has it: Python's handler, or ignored when this process was started
    # with it ignored (a background job of a non-interactive shell: exec keeps an ignored signal)
    sigint = str(int(signal.SIG_IGN)) if signal.getsignal(signal.SIGINT) == signal.SIG_IGN else "default_int_handler"
    assert got["signals"]["SIGINT"] == sigint and got["signals"]["SIGTERM"] == str(int(signal.SIG_DFL))
    # none of the launcher's descriptors is open in the child: its socket (listening or connected, by
    # inode in /proc/net/unix), its pipes (lifeline, readiness); the sockets left are the Rerun SDK's
    ours_inodes = {line.split()[6] for line in open("/proc/net/unix") if line.rstrip().endswith(server.path)}
    links = got["fds"].values()
    assert not [v for v in links if v.startswith("pipe:")], got["fds"]
    assert not [v for v in links if v.startswith("socket:") and v[8:-1] in ours_inodes], (got["fds"], ours_inodes)
    assert all(got["fds"][k].endswith("(deleted)") for k in "012"), got["fds"]  # the caller's temporary files
    again = json.loads(launched(server, "report", cwd=tmp_path, env=env).stdout)
    assert again["pid"] != got["pid"] and again["numpy"] != got["numpy"]  # numpy's global RNG is reseeded


def launcher_rust_log() -> str:
    import recorder  # noqa: F401 - its import sets RUST_LOG's default, as in every command's process

    return os.environ["RUST_LOG"]


def test_exit_status_output_at_exit_and_errors_are_those_of_a_process(server):
    # the exit of a launched process (tests/fixtures/launcher.py _exit_as_python_does) is an exec'd one's:
    # its non-daemon thread joined, then the atexit handlers (last registered first), the unreachable
    # object finalised, the buffered output flushed, the code
    for code in (0, 3):
        r, real = launched(server, "atexit", code), execed("atexit", code)
        assert (r.returncode, r.stdout, r.stderr) == (real.returncode, real.stdout, real.stderr), (r, real)
        assert r.returncode == code and r.stdout.splitlines() == [
            "no newline at the endnon-daemon thread joined",
            "atexit handler ran",
            "weakref.finalize ran",
            "unreachable object finalised",
        ]
    r = launched(server, "raise")
    assert r.returncode == 1 and "Traceback" in r.stderr and "RuntimeError: an uncaught error" in r.stderr
    assert launched(server, "signal").returncode == -15 == execed("signal").returncode  # as subprocess says


def test_opencv_starts_its_own_thread_pool_in_a_launched_process_as_in_a_real_exec(server):
    """OpenCV is pre-imported, but its thread pool starts at its first parallel call, which nothing in
    the launcher makes: a launched process starts the pool itself (its threads, the same result), as an
    exec'd one does. (Had the launcher started the pool, a child would have none of its threads.)"""
    ours, real = launched(server, "opencv"), execed("opencv")
    assert ours.returncode == real.returncode == 0, ours.stderr + real.stderr
    got, want = json.loads(ours.stdout), json.loads(real.stdout)
    assert got == want
    assert got["pool_threads_started"] == got["threads"] - 1 >= 0  # the calling thread is the pool's other one


def test_a_hang_is_killed_at_the_timeout(server):
    with pytest.raises(subprocess.TimeoutExpired):
        launched(server, "hang", timeout=1.0)  # it never ends by itself, so only the bound ends it


def test_the_launcher_stops_with_its_worker_and_leaves_no_process():
    one = _Launcher()
    assert launched(one, "report").returncode == 0
    pid = one.proc.pid
    one.close()  # what the worker's exit does (its end of the lifeline pipe closes)
    assert one.proc.returncode == 0 and not os.path.exists(one.folder)
    children = [p for p in os.listdir("/proc") if p.isdigit() and _ppid(p) == pid]
    assert children == []


def _ppid(pid: str) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def test_an_environment_a_preimported_library_reads_at_import_runs_a_real_process(server):
    base = dict(os.environ)
    # the worker's own environment (whatever its imports set meanwhile) is served: cli() uses the launcher
    assert server.serves(base) and _Launcher.get().serves(base)
    assert server.serves({**base, "COLUMNS": "50", "YARP_IP": "127.0.0.1", "TOUCH_EMOTION_CACHE_DIR": "/x"})
    assert server.serves({k: v for k, v in base.items() if k not in server.set_by_imports})  # set again by imports
    assert "RUST_LOG" in server.set_by_imports and not server.serves({**base, "RUST_LOG": "debug"})
    assert launcher.served_env_differs({**base, "MPLBACKEND": "svg"}, {**base, "MPLBACKEND": "Agg"}) == ["MPLBACKEND"]
    assert launcher.served_env_differs({**base, "PYTHONHASHSEED": "1"}, base) == ["PYTHONHASHSEED"]
    r = cli("--version", env={**base, "PYTHONHASHSEED": "1"})  # served by a real exec
    assert r.returncode == 0 and r.stdout.startswith("touch-emotion ")
