"""Fixtures shared by several test files (pytest finds them here without an import).

The command-line runner and the journal reader are plain functions in ``tests/fixtures/cli.py``
(``cli``, ``start``, ``journal``, ``wait_for_trials``), importable by module-level helpers and
fixtures alike; the recorded sessions below are fixtures (made once per worker).
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from tests.fixtures.constructed_sessions import SMALL_RUN_ARGS, recorded_session


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs (root only); skips with the reason elsewhere."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.fixture(scope="session")
def small_session(tmp_path_factory) -> Path:
    """A session recorded by ``touch-emotion run`` with the small protocol
    (``constructed_sessions.SMALL_RUN_ARGS``: misclassified and forced trials), once per worker;
    tests read it and never change it (copy it first)."""
    return recorded_session(tmp_path_factory.getbasetemp() / "te-sessions")


@pytest.fixture(scope="session")
def session_with_mistakes(tmp_path_factory) -> Path:
    """The small protocol with the simulated participant touching wrongly half the time (more
    misclassified trials to flag, open and report), once per worker; read-only like ``small_session``."""
    return recorded_session(tmp_path_factory.getbasetemp() / "te-sessions", name="with-mistakes",
                            extra=SMALL_RUN_ARGS + ("--wrong-rate", "0.5"))

