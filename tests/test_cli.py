"""The command-line entry point as a real subprocess: usage errors are one line, never a traceback."""

import subprocess
import sys
from pathlib import Path

import pytest
from tests.fixtures.cli import HANG_S

EXE = Path(sys.executable).with_name("touch-emotion")


def run(*args):
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, timeout=HANG_S)


@pytest.mark.parametrize(
    "args",
    [(), ("no-such-command",), ("run", "--bogus"), ("experiment", "--trials", "many")],
)
def test_usage_errors_are_one_line_with_exit_2(args):
    proc = run(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("touch-emotion") and "error:" in lines[0]
    assert "Traceback" not in proc.stderr


def test_help_lists_every_subcommand():
    proc = run("--help")
    assert proc.returncode == 0
    for name in (
        "run",
        "resume",
        "experiment",
        "train",
        "face",
        "review",
        "audit",
        "export",
        "replay",
        "evaluate",
        "import",
        "simulate-skin",
    ):
        assert name in proc.stdout
