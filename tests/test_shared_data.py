"""The shared folder is found from the main checkout, from a real git worktree elsewhere, and from
$TOUCH_EMOTION_SHARED (tests/fixtures/shared_data.py)."""

import subprocess
import sys
from pathlib import Path

from tests.fixtures.shared_data import ENV_VAR, shared_data, shared_dir

HELPER = Path(__file__).resolve().parent / "fixtures" / "shared_data.py"


def _git(*args, cwd):
    subprocess.run(
        ["git", *args],
        cwd=cwd,
        check=True,
        capture_output=True,
        env={
            "GIT_AUTHOR_NAME": "t",
            "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t",
            "GIT_COMMITTER_EMAIL": "t@t",
            "HOME": str(cwd),
            "PATH": "/usr/bin:/bin",
        },
    )


def test_found_beside_the_checkout_and_beside_the_main_checkout_of_a_worktree(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    main, shared = tmp_path / "main", tmp_path / "shared"
    (shared / "data" / "sample").mkdir(parents=True)
    main.mkdir()
    _git("init", "-q", "-b", "main", cwd=main)
    (main / "f").write_text("x")
    _git("add", "f", cwd=main)
    _git("commit", "-qm", "one", cwd=main)
    worktree = tmp_path / "wt" / "helper"
    _git("worktree", "add", "-q", str(worktree), "-b", "helper", cwd=main)
    assert (worktree / ".git").is_file()  # a linked worktree: no ../shared beside it
    assert not (worktree.parent / "shared").exists()
    assert shared_dir(main) == shared.resolve()
    assert shared_dir(worktree) == shared.resolve()
    assert shared_data("sample", worktree).is_dir()
    # nothing anywhere: the conventional ../shared is named (tests then skip naming that path)
    lone = tmp_path / "other" / "checkout"
    lone.mkdir(parents=True)
    assert shared_dir(lone) == tmp_path / "other" / "shared" and not shared_dir(lone).exists()


def test_environment_variable_wins_and_the_script_prints_the_folder(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert shared_dir() == tmp_path.resolve()
    out = subprocess.run(
        [sys.executable, str(HELPER)],
        capture_output=True,
        text=True,
        check=True,
        env={"PATH": "/usr/bin:/bin", ENV_VAR: str(tmp_path / "x")},
    )
    assert out.stdout.strip() == str((tmp_path / "x").resolve())
