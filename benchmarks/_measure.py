"""Peak resident memory of a command, measured by a small launcher (shared by the benchmarks).

Linux carries a process's peak RSS over fork and exec (``ru_maxrss`` starts at the parent's size
when it forked), so a benchmark that has generated hundreds of MB of test data would report at
least that for every child it starts. The command is therefore started from a bare interpreter
(``python -S``, a few MB), which waits for it and reports its ``wait4`` rusage.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

_LAUNCHER = """
import json, os, sys
report = int(sys.argv[1])
pid = os.fork()
if pid == 0:
    os.close(report)
    os.execv(sys.argv[2], sys.argv[2:])
_, status, usage = os.wait4(pid, 0)
os.write(report, json.dumps({"exit_code": os.waitstatus_to_exitcode(status), "peak_rss_kB": usage.ru_maxrss}).encode())
"""


def run_measured(argv: list[str], env: dict | None = None, cwd=None) -> dict:
    """Run ``argv`` (``argv[0]`` an executable path): exit code, wall time, peak RSS of the command
    alone (MB), and its stdout / stderr as text."""
    read_fd, write_fd = os.pipe()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-S", "-c", _LAUNCHER, str(write_fd), *argv],
            stdout=out,
            stderr=err,
            env=env,
            cwd=cwd,
            pass_fds=(write_fd,),
        )
        os.close(write_fd)
        with os.fdopen(read_fd, "rb") as fh:
            report = fh.read()
        proc.wait()
        wall = time.perf_counter() - t0
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    result = json.loads(report) if report else {"exit_code": proc.returncode, "peak_rss_kB": None}
    kb = result.pop("peak_rss_kB")
    return {
        **result,
        "seconds": round(wall, 2),
        "peak_rss_MB": None if kb is None else round(kb / 1024, 1),
        "stdout": stdout,
        "stderr": stderr,
    }
