"""``touch-emotion run`` / ``resume`` as real subprocesses, writing real session folders."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from perception.model import DEFAULT_MODEL_PATH
from sessions.session.protocol import Protocol
from tests.fixtures.shared_data import shared_data
from tests.fixtures.cli import PATIENCE_S, cli, journal, start, wait_for_trials

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--parts", "left_upper_arm", "--quiet"]


def one_line_error(result, pattern):
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("touch-emotion: error:") and pattern in lines[0], lines[0]


def test_run_writes_a_complete_session_folder(tmp_path):
    r = cli("run", "--trials-per-touch", 1, "--seed", 3, "--out", tmp_path, "--json", *SMALL)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    folder = Path(out["session_dir"])
    assert folder.parent == tmp_path and out["status"] == "completed" and out["trials"] == 8
    assert set(out["accuracy"]) == set(out["forced"]) == {"0.3", "0.9"}
    assert all(0.0 <= v <= 1.0 for v in out["accuracy"].values())
    for name in ("session.rrd", "session.mcap", "trials.jsonl", "session.json"):
        assert (folder / name).stat().st_size > 0, name
    plan = Protocol(trials_per_touch=1, seed=3).trials()
    rows = journal(folder)
    assert [(r["trial"], r["instructed"], r["threshold"]) for r in rows] == [
        (s.trial, s.instructed, s.threshold) for s in plan
    ]
    # the JSON accuracy is what the journal says
    for th in ("0.3", "0.9"):
        mine = [r for r in rows if f"{r['threshold']:g}" == th]
        assert out["accuracy"][th] == pytest.approx(sum(bool(r["correct"]) for r in mine) / len(mine))
        assert out["forced"][th] == sum(bool(r["forced"]) for r in mine)
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "completed" and meta["participant"] == "sim01"
    assert meta["protocol"]["seed"] == 3 and meta["seeds"]["participant"] is not None
    assert meta["model"]["sha256"] and meta["model"]["file"] == DEFAULT_MODEL_PATH.name and meta["model"]["default"]
    assert meta["software"]["rerun-sdk"].startswith("0.41")
    assert "simulated participant" in meta["source"]["description"]
    # every event of the pipeline is in the MCAP, read back as typed events
    from collections import Counter

    from recorder import SessionReader

    kinds = Counter(
        type(e).__name__
        for e in SessionReader(folder).events(
            kinds=[
                "TrialStart",
                "TrialEnd",
                "Decision",
                "PosteriorUpdate",
                "Contact",
                "FaceChange",
                "SessionStart",
                "SessionEnd",
            ]
        )
    )
    assert kinds["TrialStart"] == kinds["TrialEnd"] == kinds["Decision"] == 8
    assert kinds["SessionStart"] == kinds["SessionEnd"] == 1
    assert kinds["PosteriorUpdate"] == sum(r["contacts_used"] for r in rows) <= kinds["Contact"]
    emotions = ["neutral"] + [r["emotion"] for r in rows]
    assert kinds["FaceChange"] == 1 + sum(a != b for a, b in zip(emotions, emotions[1:]))  # changes only
    frames = SessionReader(folder).frame_arrays("left_upper_arm")[0]
    assert len(frames) == out["frames"]


def test_run_prints_accuracy_beside_the_paper_and_runs_headless_without_a_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = cli("run", "--trials-per-touch", 1, "--seed", 4, "--out", tmp_path, "--viewer", *SMALL, env=env)
    assert r.returncode == 0, r.stderr
    assert "no display, running headless" in r.stderr
    assert "70.0 %" in r.stdout and "89.5 %" in r.stdout and "forced" in r.stdout
    assert str(tmp_path) in r.stdout and "session.rrd" in r.stdout


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--trials-per-touch", "x"], "argument --trials-per-touch: expected an integer"),
        (["--order", "sideways"], "unknown order"),
        (["--threshold", "1.5"], "threshold must be in [0, 1)"),
        (["--touches", "hard,tickle"], "unknown touch 'tickle'"),
        (["--participant", "Jane Doe"], "looks like a full name"),
        (["--participant", "jane.doe@example.org"], "e-mail"),
        (["--source", "robot"], "unknown source"),
        (["--wrong-rate", "2"], "argument --wrong-rate: must be in [0, 1]"),
        (["--parts", "left_tail"], "unknown skin part"),
        (["--model", "no-such-model.json"], "not found"),
        (["--seed"], "expected one argument"),
        (["--seed", "1.5"], "argument --seed: expected an integer"),
        (["--max-trial-s", "0"], "argument --max-trial-s: must be > 0"),
        (["--participant-seed", "-3"], "argument --participant-seed: must be >= 0"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, args, pattern):
    r = cli("run", "--out", tmp_path / "rec", *args)
    one_line_error(r, pattern)
    assert not (tmp_path / "rec").exists() or not any((tmp_path / "rec").iterdir())  # nothing recorded


@pytest.mark.parametrize("content", ["{ not json", '{"format": "touch-emotion/touch-model", "version": 99}', ""])
def test_unreadable_models_are_one_line_errors(tmp_path, content):
    bad = tmp_path / "model.json"
    if content:
        bad.write_text(content)
    else:  # a truncated copy of the shipped model
        bad.write_text(DEFAULT_MODEL_PATH.read_text()[:200])
    r = cli("run", "--model", bad, "--out", tmp_path / "rec", *SMALL)
    one_line_error(r, "")
    assert "model" in r.stderr.lower()


def test_sigint_leaves_a_valid_session_and_resume_runs_exactly_the_remaining_trials(tmp_path):
    n = 4
    proc = start(
        "run",
        "--pace",
        "realtime",
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--pause",
        0,
        "--seed",
        6,
        "--out",
        tmp_path,
        *SMALL,
    )
    folder = wait_for_trials(tmp_path, 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "touch-emotion resume" in err
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "aborted"
    done = journal(folder)
    assert 1 <= len(done) < n and [r["trial"] for r in done] == list(range(1, len(done) + 1))
    from recorder import SessionReader

    reader = SessionReader(folder)
    assert reader.status == "aborted" and len(list(reader.trials())) == len(done)

    r = cli("resume", folder, "--pace", "fast", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["status"] == "completed" and out["trials"] == n
    rows = journal(folder)
    assert sorted(r["trial"] for r in rows) == list(range(1, n + 1))  # none repeated, none lost
    assert rows[: len(done)] == done  # completed trials untouched
    assert {r["segment"] for r in rows[len(done) :]} == {1}
    plan = Protocol(trials_per_touch=1, thresholds=(0.5,), seed=6).trials()
    assert [(r["trial"], r["instructed"]) for r in rows] == [(s.trial, s.instructed) for s in plan]
    assert (folder / "session.resume-1.mcap").exists() and (folder / "session.resume-1.rrd").exists()
    seg0, seg1 = SessionReader(folder).recovery.segments
    assert seg0.complete and seg1.complete
    assert rows[len(done)]["t_start"] > seg0.t_last  # the source clock goes on: segments do not overlap
    assert json.loads((folder / "session.json").read_text())["status"] == "completed"
    one_line_error(cli("resume", folder), "already completed")


def test_sigterm_aborts_cleanly_and_resume_uses_the_recorded_model(tmp_path):
    model = tmp_path / "model.json"
    model.write_text(DEFAULT_MODEL_PATH.read_text())
    out = tmp_path / "rec"
    proc = start(
        "run",
        "--pace",
        "realtime",
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--pause",
        0,
        "--seed",
        2,
        "--model",
        model,
        "--out",
        out,
        *SMALL,
    )
    folder = wait_for_trials(out, 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 143, err
    text = (folder / "session.json").read_text()
    meta = json.loads(text)
    # names and SHA-256, not this machine's paths nor the full command line
    assert meta["status"] == "aborted" and meta["model"]["file"] == "model.json"
    assert meta["model"]["sha256"] == hashlib.sha256(model.read_bytes()).hexdigest()
    assert str(tmp_path) not in text and meta["command"].startswith("touch-emotion run ")
    # the session's own copy of the model (attached to its MCAP) is what resume uses, whatever
    # happened to the file since
    model.write_text(model.read_text() + " ")
    model.unlink()
    r = cli("resume", folder, "--pace", "fast", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads((folder / "session.json").read_text())["status"] == "completed"
    from mcap.reader import make_reader

    with open(folder / "session.resume-1.mcap", "rb") as f:
        shas = {hashlib.sha256(a.data).hexdigest() for a in make_reader(f).iter_attachments()}
    assert shas == {meta["model"]["sha256"]}


def test_killed_session_is_resumable(tmp_path):
    proc = start(
        "run",
        "--pace",
        "realtime",
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--pause",
        0,
        "--seed",
        8,
        "--out",
        tmp_path,
        *SMALL,
    )
    folder = wait_for_trials(tmp_path, 1, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=PATIENCE_S)
    done = journal(folder)
    r = cli("resume", folder, "--pace", "fast", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    rows = journal(folder)
    assert sorted(x["trial"] for x in rows) == [1, 2, 3, 4] and rows[: len(done)] == done


def test_resume_refuses_what_is_not_a_session(tmp_path):
    one_line_error(cli("resume", tmp_path), "not a session folder")


def test_replaying_a_recorded_session_reproduces_its_decisions(tmp_path):
    r = cli("run", "--trials-per-touch", 1, "--threshold", 0.9, "--seed", 5, "--out", tmp_path / "a", "--json", *SMALL)
    assert r.returncode == 0, r.stderr
    first = Path(json.loads(r.stdout)["session_dir"])
    r = cli("run", "--source", f"recorded:{first}", "--out", tmp_path / "b", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    second = Path(json.loads(r.stdout)["session_dir"])
    key = lambda rows: [(x["trial"], x["instructed"], x["decided"], x["contacts_used"]) for x in rows]  # noqa: E731
    assert key(journal(second)) == key(journal(first))
    meta = json.loads((second / "session.json").read_text())
    assert "replay of recorded session" in meta["source"]["description"]


def test_keyboard_pause_and_abort_on_a_terminal(tmp_path):
    import pty
    import select

    master, slave = pty.openpty()
    argv = [
        "run",
        "--pace",
        "realtime",
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--seed",
        3,
        "--out",
        tmp_path,
        "--parts",
        "left_upper_arm",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sessions", *map(str, argv)],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        cwd=ROOT,
        env={**os.environ, "COLUMNS": "120"},
    )
    os.close(slave)
    seen = b""

    def read_until(token, timeout=PATIENCE_S):  # returns at the token: the bound only catches a hang
        nonlocal seen
        deadline = time.time() + timeout
        while token not in seen and time.time() < deadline:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    seen += os.read(master, 65536)
                except OSError:
                    break
        return token in seen

    try:
        assert read_until(b"instructed touch"), seen[-2000:]  # the live panel is up
        os.write(master, b"p")
        assert read_until(b"PAUSED"), seen[-2000:]
        os.write(master, b"p")
        time.sleep(0.3)
        os.write(master, b"q")
        # keep draining the terminal while waiting: a full pty buffer would block the child's last writes
        deadline = time.time() + PATIENCE_S  # a prompt exit after q; the bound only catches a hang
        while proc.poll() is None and time.time() < deadline:
            read_until(b"\0never", timeout=0.2)  # one look at the terminal (not a wait for anything)
        assert proc.wait(timeout=PATIENCE_S) == 3
        read_until(b"resume with")
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert b"resume with" in seen and b"Traceback" not in seen
    (folder,) = [d for d in tmp_path.iterdir() if d.is_dir()]
    assert json.loads((folder / "session.json").read_text())["status"] == "aborted"


DUMPER_SAMPLE = shared_data("yarpdatadumper-sample")


@pytest.mark.skipif(not (DUMPER_SAMPLE / "data.log").exists(), reason="no yarpdatadumper sample in ../shared/data")
def test_run_over_a_real_yarpdatadumper_recording(tmp_path):
    r = cli(
        "run",
        "--source",
        f"recorded:{DUMPER_SAMPLE}",
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--out",
        tmp_path,
        "--json",
        "--quiet",
    )
    assert r.returncode in (0, 3), r.stderr  # 3: the recording ended before the protocol did
    out = json.loads(r.stdout)
    assert out["frames"] > 0 and out["trials"] >= 1
    meta = json.loads((Path(out["session_dir"]) / "session.json").read_text())
    assert meta["source"]["kind"] == "recorded" and meta["status"] in ("completed", "aborted")
    assert len(journal(out["session_dir"])) == out["trials"]
