"""``--sensation auto`` on the commands that read one recording (issue 21 item 6): ``import --check``,
``run --source recorded:`` and ``replay`` choose the settings from the recording's labelled touches
and idle frames (they crashed with ``AttributeError: 'str' object has no attribute 'with_rate'``);
a source without labels refuses auto in one line, before any session folder exists."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fixtures.array_recording import write_array_recording
from tests.fixtures.cli import cli


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    return write_array_recording(
        tmp_path_factory.mktemp("auto") / "grid.npz",
        rows=8,
        cols=8,
        rate_hz=50.0,
        touches_per_class=3,
        seed=3,
        name="grid8auto",
    )


def _no_traceback(r) -> None:
    assert "Traceback" not in r.stderr and "AttributeError" not in r.stderr, r.stderr


def test_import_check_chooses_auto_from_the_file(grid):
    r = cli("import", "--check", str(grid), "--sensation", "auto")
    _no_traceback(r)
    assert r.returncode == 0, r.stderr
    assert "sensation auto: dead band" in r.stderr
    assert ": valid," in r.stdout


def test_run_on_a_labelled_recording_and_replay_choose_auto(grid, tmp_path):
    r = cli(
        "run", "--source", f"recorded:{grid}", "--sensation", "auto", "--out", str(tmp_path / "s"), "--quiet", "--json"
    )
    _no_traceback(r)
    assert r.returncode == 0, r.stderr
    session = Path(json.loads(r.stdout)["session_dir"])
    meta = json.loads((session / "session.json").read_text())
    chosen = r.stderr.split("sensation auto: dead band ")[1].split(",")[0]
    assert float(meta["sensation"]["deadband"]) == float(chosen)  # the chosen settings ran and were recorded
    r = cli("replay", str(session), "--sensation", "auto", "--out", str(tmp_path / "replay"))
    _no_traceback(r)
    assert r.returncode == 0, r.stderr
    assert "sensation auto: dead band" in r.stderr
    assert (tmp_path / "replay" / "replay.json").is_file()


def test_auto_without_labelled_data_is_one_line_and_leaves_no_folder(tmp_path):
    r = cli("run", "--sensation", "auto", "--trials-per-touch", "1", "--out", str(tmp_path / "s"))
    _no_traceback(r)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs labelled data" in lines[0] and "train --from" in lines[0], r.stderr
    assert not (tmp_path / "s").exists()
