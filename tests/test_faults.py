"""Fault injection (issue 14, docs/RELIABILITY.md): a dead stream, a full disk, lost journal lines,
cut and hostile files, kill points. Real components throughout: sessions recorded by the recorder
or the CLI, files read back, a tmpfs for the full disk, a real LSL outlet and a real yarpserver."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from perception.errors import RecordingError
from tests.fixtures.demo_session import DemoModel, demo_session
from tests.fixtures.faults import SMALL, copy_of, one_line_error, small_session
from tests.fixtures.lsl_skin import lsl_skin_publisher
from tests.fixtures.cli import HANG_S, PATIENCE_S, cli, start

ROOT = Path(__file__).resolve().parents[1]


def record_demo(folder: Path, n_trials: int = 6, **kw) -> Path:
    from recorder import SessionRecorder

    with SessionRecorder(
        folder,
        {"participant": "P01", "n_trials": n_trials},
        model=DemoModel(),
        min_free_bytes=0,
        parts=("left_upper_arm",),
        **kw,
    ) as rec:
        for ev in demo_session(n_trials=n_trials):
            rec.record(ev)
    return folder


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return record_demo(tmp_path_factory.mktemp("demo") / "session")


@pytest.fixture(scope="module")
def cli_session(tmp_path_factory) -> Path:
    """A small session recorded by ``run``, under a folder named like a user's home."""
    return small_session(tmp_path_factory.mktemp("jane-doe-home"))


# --- the three records: session.json, trials.jsonl, MCAP trial ends ------------------------------


def test_reconciliation_recovers_journal_lines_from_the_mcap(demo, tmp_path):
    from recorder.reader import SessionReader

    whole = SessionReader(demo).reconcile()
    assert whole.agree and len(whole.trials) == 6 and whole.warnings == []
    s = copy_of(demo, tmp_path / "s")
    lines = (s / "trials.jsonl").read_text().splitlines(keepends=True)
    (s / "trials.jsonl").write_text("".join(lines[:2] + lines[4:]))
    rec = SessionReader(s).reconcile()
    assert not rec.agree and rec.recovered == [3, 4] and rec.unrecoverable == 0
    assert [t["trial"] for t in rec.trials] == [1, 2, 3, 4, 5, 6]
    assert {t.get("recovered_from") for t in rec.trials if t["trial"] in (3, 4)} == {"mcap"}
    # a recovered trial is the journal's line but for its wall time
    same = {k: v for k, v in whole.trials[2].items() if k != "t_wall"}
    assert {k: v for k, v in rec.trials[2].items() if k not in ("t_wall", "recovered_from")} == same
    (s / "trials.jsonl").unlink()
    assert SessionReader(s).reconcile().recovered == [1, 2, 3, 4, 5, 6]


def test_trials_in_no_record_are_reported_lost(demo, tmp_path):
    from recorder.reader import SessionReader

    s = copy_of(demo, tmp_path / "s")
    # the MCAP cut after its second trial and the journal lost its last four lines
    lines = (s / "trials.jsonl").read_text().splitlines(keepends=True)
    (s / "trials.jsonl").write_text("".join(lines[:2]))
    first = SessionReader(demo)
    t_cut = [e.t for e in first.events(kinds=["TrialEnd"])][2]
    data = (s / "session.mcap").read_bytes()
    (s / "session.mcap").write_bytes(data[: len(data) * 2 // 6])
    rec = SessionReader(s).reconcile()
    assert rec.unrecoverable == 6 - len(rec.trials) > 0
    assert rec.unrecoverable_trials == [t for t in range(1, 7) if t not in {r["trial"] for r in rec.trials}]
    assert any("lost" in w for w in rec.warnings) and t_cut > 0


def test_export_reports_lost_journal_lines_and_is_not_complete(demo, tmp_path):
    s = copy_of(demo, tmp_path / "s")
    lines = (s / "trials.jsonl").read_text().splitlines(keepends=True)
    (s / "trials.jsonl").write_text("".join(lines[:3]))
    r = cli("export", s, "--out", tmp_path / "x", "--format", "json")
    assert r.returncode == 0, r.stderr
    assert "recovered from the MCAP: trials 4, 5, 6" in r.stderr and "INCOMPLETE" in r.stdout
    summary = json.loads(next((tmp_path / "x").glob("*/summary.json")).read_text())
    info = summary["sessions"][0]
    assert info["complete"] is False and info["trials_in_journal"] == 6 and summary["counts"]["trials"] == 6
    assert info["reconciliation"]["recovered_from_mcap"] == [4, 5, 6]
    assert any("recovered from the MCAP" in n for n in info["notes"])
    manifest = json.loads((tmp_path / "x" / "manifest.json").read_text())
    assert manifest["sessions"][0]["warnings"] and manifest["sessions"][0]["complete"] is False


# --- cut and corrupt files ------------------------------------------------------------------------


def test_rrd_cut_mid_message_is_read_up_to_the_cut(demo, tmp_path):
    import warnings

    from recorder.rrd_read import open_rrd, rrd_readable_length

    size = (demo / "session.rrd").stat().st_size
    assert rrd_readable_length(demo / "session.rrd") == (size, size)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes((demo / "session.rrd").read_bytes()[: size * 2 // 3])
    readable, total = rrd_readable_length(cut)
    assert 0 < readable < total
    from rerun.chunk import RrdReader

    with pytest.raises(Exception), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        list(RrdReader(str(cut)).stream().to_chunks())  # what Rerun's own reader does with it
    opened = open_rrd(cut)
    with opened as reader, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chunks = list(reader.stream().to_chunks())
        assert reader.recordings()[0].recording_id
    assert chunks and opened.cut == total - readable
    assert cut.stat().st_size == total  # the file itself is untouched
    (tmp_path / "junk.rrd").write_bytes(b"not a recording" * 100)
    with pytest.raises(RecordingError, match="no readable Rerun recording"):
        with open_rrd(tmp_path / "junk.rrd"):
            pass


def test_audit_copies_a_cut_rrd_and_refuses_an_unreadable_one(demo, tmp_path):
    import warnings

    from recorder.rrd_read import open_rrd

    s = copy_of(demo, tmp_path / "cut")
    data = (s / "session.rrd").read_bytes()
    (s / "session.rrd").write_bytes(data[: len(data) // 2])
    r = cli("audit", s, "--quiet")
    assert r.returncode == 0, r.stderr
    with open_rrd(s / "audit.rrd") as reader, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = {str(c.entity_path) for c in reader.stream().to_chunks()}
    assert any(p.startswith("/skin") for p in paths) and any(p.startswith("/audit") for p in paths)
    bad = copy_of(demo, tmp_path / "bad")
    (bad / "session.rrd").write_bytes(b"\0" * 5000)
    one_line_error(cli("audit", bad, "--quiet"), "cannot read the session's recording", "--annotations-only")
    assert sorted(p.name for p in bad.iterdir() if "audit" in p.name) == []  # no audit, no temp file


def test_corrupt_session_json_and_mcap_are_one_line_errors(demo, cli_session, tmp_path):
    notobj = copy_of(demo, tmp_path / "notobj")
    (notobj / "session.json").write_text("[1, 2, 3]\n")
    for cmd in ("audit", "export", "replay", "resume"):
        one_line_error(cli(cmd, notobj), "session.json is corrupt", "not an object")
    scrambled = copy_of(cli_session, tmp_path / "scrambled")
    data = bytearray((scrambled / "session.mcap").read_bytes())
    mid = len(data) // 2
    data[mid : mid + 2000] = os.urandom(2000)
    (scrambled / "session.mcap").write_bytes(bytes(data))
    one_line_error(cli("replay", scrambled, "--out", tmp_path / "rp"), "session.mcap is corrupt")
    one_line_error(
        cli("run", "--source", f"recorded:{scrambled}", "--out", tmp_path / "o", *SMALL), "session.mcap is corrupt"
    )


def test_output_paths_blocked_by_a_file_are_one_line_errors(demo, tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("in the way\n")
    one_line_error(cli("run", "--trials-per-touch", 1, "--out", blocker, *SMALL), "a file of that name exists")
    one_line_error(cli("run", "--trials-per-touch", 1, "--out", blocker / "sub", *SMALL), "is a file")
    one_line_error(cli("export", demo, "--out", blocker, "--format", "json"), "a file of that name exists")
    one_line_error(cli("export", demo, "--out", blocker / "sub", "--format", "json"), "is a file")
    one_line_error(
        cli("audit", demo, "--no-rrd", "--quiet", "--out", blocker / "sub", "--format", "json"), str(blocker)
    )
    one_line_error(cli("review", demo, "--screenshot", blocker / "x.png"), str(blocker))
    assert blocker.read_text() == "in the way\n"


def test_screenshot_of_an_empty_recording_is_refused(demo, tmp_path):
    import rerun as rr

    s = copy_of(demo, tmp_path / "s")
    rec = rr.RecordingStream("touch_emotion")
    rec.save(str(s / "session.rrd"))  # a recording with its properties and nothing logged
    rec.disconnect()
    one_line_error(cli("review", s, "--screenshot", tmp_path / "x.png"), "no recorded data")
    assert not (tmp_path / "x.png").exists()


# --- a full disk ----------------------------------------------------------------------------------


def test_disk_full_mid_session_stops_with_the_resume_hint(small_disk, tmp_path):
    from recorder.reader import SessionReader
    from recorder.rrd_read import open_rrd

    # 16 trials of three parts: the 3 MB disk is full after about 6 (~0.5 MB of recordings a trial)
    r = cli(
        "run",
        "--trials-per-touch",
        2,
        "--seed",
        4,
        "--min-free",
        0,
        "--out",
        small_disk,
        "--parts",
        "left_upper_arm,torso,left_forearm",
        "--quiet",
        timeout=HANG_S,
    )
    folder = next(small_disk.iterdir())
    line = one_line_error(
        r, "disk full: ", f"completed trials are safe in {folder}", f"free space and run touch-emotion resume {folder}"
    )
    n = int(line.split("disk full: ")[1].split()[0])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "interrupted" and meta["segments"][-1]["failure"] == "disk full"
    assert sorted(p.name for p in folder.iterdir()) == [
        ".session.lock",
        "session.json",
        "session.mcap",
        "session.rrd",
        "trials.jsonl",
    ]  # no temp file
    reader = SessionReader(folder)
    assert reader.status == "interrupted" and len(reader.reconcile().trials) >= n
    with open_rrd(folder / "session.rrd") as rrd:  # cut mid-message by the full disk
        assert rrd.recordings()
    # space freed (the folder moved to a roomy disk): resume completes the session
    moved = copy_of(folder, tmp_path / "moved")
    r = cli("resume", moved, "--pace", "fast", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    rec = SessionReader(moved).reconcile()
    assert rec.agree and sorted(t["trial"] for t in rec.trials) == list(range(1, 17))


_RRD_WRITER_FIRST = """
import errno, os, sys
import numpy as np
import rerun as rr
from pathlib import Path
from recorder.rerun_sink import RerunSink

sink = RerunSink(Path(sys.argv[1]) / "session.rrd", "full", ("left_forearm",), {})
rng = np.random.default_rng(0)
for i in range(8):  # 8 x 0.5 MB of incompressible tensors on a 3 MB disk: the SDK's file writer stops
    sink.rec.set_time("frame", sequence=i)
    sink.rec.log("/noise", rr.Tensor(rng.random((256, 256))))
try:
    sink.checkpoint()
    print("flushed")
except OSError as e:
    print("ENOSPC" if e.errno == errno.ENOSPC else f"OSError {e}")
except Exception as e:
    print(f"{type(e).__name__}: {e}")
sys.stdout.flush()
os._exit(0)  # the SDK's exit hook would flush the dead sink again
"""


def test_a_disk_filled_by_the_rerun_writer_is_a_full_disk_at_the_next_checkpoint(small_disk):
    # only the .rrd is written, so the SDK's writer thread is the one that reaches the end of the
    # disk (as on a loaded machine in a session): its flush reports the full disk (before: a bare
    # RuntimeError "Flush timed out" after 30 s, and 60 s more at close)
    r = subprocess.run(
        [sys.executable, "-c", _RRD_WRITER_FIRST, str(small_disk)],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
        timeout=HANG_S,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "ENOSPC", r.stdout + r.stderr[-2000:]


def test_start_check_leaves_no_empty_session_folder(small_disk):
    r = cli("run", "--trials-per-touch", 1, "--out", small_disk / "out", *SMALL)
    one_line_error(r, "not enough free space")
    assert list((small_disk / "out").iterdir()) == []


# --- kill points ----------------------------------------------------------------------------------


def _children_running(pattern: str) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if pattern in (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"):
                    out.append(int(p.name))
            except OSError:
                pass
    return out


def test_sigkill_during_rrd_compaction_leaves_no_orphan_and_no_stale_file(demo, tmp_path):
    from recorder import SessionRecorder

    s = copy_of(demo, tmp_path / "s")
    big = s / "session.rrd"
    with open(big, "ab") as f:  # concatenated streams: a file rerun takes a while to compact
        for _ in range(40):
            f.write((demo / "session.rrd").read_bytes())
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from pathlib import Path; "
            "from recorder.rerun_stream import finalize_rrd; finalize_rrd(Path(sys.argv[1]))",
            str(big),
        ],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    # what a kill leaves (if the child had written anything): the compaction's temporary file, a
    # temporary session.json, and the same from an earlier version (*.optimizing, session.json.tmp)
    left = [
        s / ".session.rrd.4242.tmp",
        s / ".session.json.4242.tmp",
        s / "session.rrd.optimizing",
        s / "session.json.tmp",
    ]
    # the bounds only catch a hang: the child starts, and dies with its parent, as fast as the machine allows
    deadline = time.monotonic() + PATIENCE_S
    while not _children_running(f"optimize {big}") and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _children_running(f"optimize {big}"), "rerun rrd optimize did not start"
    proc.send_signal(signal.SIGKILL)
    proc.wait(PATIENCE_S)
    deadline = time.monotonic() + PATIENCE_S
    while _children_running(f"optimize {big}") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _children_running(f"optimize {big}") == []  # died with its parent
    for p in left:
        p.write_text("{")
    meta = json.loads((s / "session.json").read_text())
    (s / "session.json").write_text(json.dumps({**meta, "status": "aborted"}))
    SessionRecorder(s, resume=True, min_free_bytes=0, parts=("left_upper_arm",)).abandon()
    assert not [p.name for p in left if p.exists()]


# --- hostile names and paths ----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["1985-03-12", "12.03.1985", "19850312", "AB123456C", "07700-900123"])
def test_pseudonym_refuses_dates_and_id_numbers(name):
    from perception.errors import ConfigError
    from sessions.session.protocol import check_pseudonym

    with pytest.raises(ConfigError):
        check_pseudonym(name)
    assert check_pseudonym(name, force=True) == name


def test_recording_keeps_names_not_paths(cli_session, tmp_path):
    from mcap.reader import make_reader

    home = cli_session.parent
    for folder in (cli_session, None):
        if folder is None:  # a replay of it: the recording by name, not by where it lies here
            r = cli("run", "--source", f"recorded:{cli_session}", "--out", tmp_path / "out", "--quiet", "--json")
            assert r.returncode == 0, r.stderr
            folder = Path(json.loads(r.stdout)["session_dir"])
            assert json.loads((folder / "session.json").read_text())["source"]["name"] == cli_session.name
        text = (folder / "session.json").read_text()
        meta = json.loads(text)
        # the command line keeps the last component of a path (--out jane-doe-home0), never the path
        assert str(home) not in text and str(home.parent) not in text and str(ROOT) not in text
        assert meta["model"]["file"] == "default_model.json" and len(meta["model"]["sha256"]) == 64
        assert meta["command"].startswith("touch-emotion run ")
        with open(folder / "session.mcap", "rb") as f:
            for m in make_reader(f).iter_metadata():
                assert str(home.parent) not in json.dumps(m.metadata) and str(ROOT) not in json.dumps(m.metadata)


def test_viewer_url_with_nothing_listening_is_one_warning(tmp_path):
    from recorder.viewer import free_port

    r = cli(
        "run",
        "--trials-per-touch",
        1,
        "--out",
        tmp_path,
        "--viewer",
        f"rerun+http://127.0.0.1:{free_port()}/proxy",
        *SMALL,
    )
    assert r.returncode == 0, r.stderr
    assert "ERROR" not in r.stderr and r.stderr.count("no Rerun viewer listening") == 1, r.stderr


# --- live streams that die, and come back -----------------------------------------------------


def _live_run(spec: str, out: Path, *extra, env=None, trials: int = 3) -> subprocess.Popen:
    """The session in the background, its stderr to ``<out>.stderr`` (read while it runs: ``_said``)."""
    with _stderr_file(out).open("w") as err:
        return start(
            "run",
            "--source",
            spec,
            "--touches",
            "hard",
            "--threshold",
            0.3,
            "--trials-per-touch",
            trials,
            "--pause",
            0.2,
            "--max-trial-s",
            15,
            "--out",
            out,
            "--quiet",
            *extra,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )


def _stderr_file(out: Path) -> Path:
    return out.with_name(out.name + ".stderr")


def _said(out: Path, text: str) -> bool:
    return text in _stderr_file(out).read_text()


def _wait_for(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _journal_lines(out: Path) -> int:
    files = list(out.glob("*/trials.jsonl"))
    return len(files[0].read_text().splitlines()) if files else 0


def _notes(folder: Path) -> list[str]:
    from recorder.reader import SessionReader

    return [e.text for e in SessionReader(folder).events(kinds=["OperatorNote"])]


def _gaps(folder: Path) -> list:
    from recorder.reader import SessionReader

    return list(SessionReader(folder).events(kinds=["StreamGap"]))


def _stop_pauses_then_aborts(session: subprocess.Popen, out: Path, kill_publisher):
    """The publisher dies: after --stream-timeout the session pauses with a message; SIGTERM then
    ends it (aborted, resumable). SIGTERM is sent once the session has said it paused (waited for,
    not slept on: a loaded machine notices the silence late)."""
    kill_publisher()
    _wait_for(lambda: _said(out, "session paused") or session.poll() is not None, PATIENCE_S, "the pause")
    session.send_signal(signal.SIGTERM)
    session.wait(timeout=PATIENCE_S)  # before the fix: never (LSL) or when the stream came back (YARP)
    err = _stderr_file(out).read_text()
    assert session.returncode == 143, err
    assert "no frames from the source for 1 s" in err and "session paused" in err
    folder = next(out.iterdir())
    assert json.loads((folder / "session.json").read_text())["status"] == "aborted"
    notes = _notes(folder)
    assert any("--stream-timeout 1 s" in n for n in notes) and any("aborted by SIGTERM" in n for n in notes)


@pytest.fixture(scope="module")
def lsl_env():
    pytest.importorskip("pylsl")
    from tests.test_lsl import lsl_config

    return dict(os.environ, LSLAPICFG=os.environ.get("LSLAPICFG") or lsl_config())


def _stop(proc: subprocess.Popen, sig=signal.SIGKILL) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
        proc.wait(PATIENCE_S)


def test_lsl_stream_dies_session_pauses_and_sigterm_aborts(lsl_env, tmp_path):
    name = f"faults-{uuid.uuid4().hex[:8]}"
    pub = lsl_skin_publisher(name, env=lsl_env)
    out = tmp_path / "out"
    session = _live_run(f"lsl:{name}", out, "--stream-timeout", "1", env=lsl_env, trials=50)
    try:
        _wait_for(lambda: _journal_lines(out) >= 1 or session.poll() is not None, PATIENCE_S, "a first trial")
        _stop_pauses_then_aborts(session, out, lambda: _stop(pub))
    finally:
        _stop(pub)
        _stop(session)


DIES_AND_RETURNS_TRIALS = 8


def _publisher_dies_and_returns(session, pub, restart, out, lost: str):
    """After the first trial, stop the publisher; once the session's source has said the stream is
    gone (``lost`` on its stderr: waited for, not slept on), start another (``restart()``); the
    session must complete (exit 0). Returns the session folder. The session has trials left when
    the publisher stops (``DIES_AND_RETURNS_TRIALS``: the stream is gone mid-session however slowly
    this test reacts to the first trial on a loaded machine)."""
    pubs = [pub]
    try:
        _wait_for(lambda: _journal_lines(out) >= 1 or session.poll() is not None, PATIENCE_S, "a first trial")
        _stop(pub)
        assert session.poll() is None and _journal_lines(out) < DIES_AND_RETURNS_TRIALS, (
            "the session ended before its stream died: nothing tested"
        )
        _wait_for(lambda: _said(out, lost) or session.poll() is not None, PATIENCE_S, "the stream's loss noticed")
        pubs.append(restart())
        session.wait(timeout=HANG_S)
        assert session.returncode == 0, _stderr_file(out).read_text()
    finally:
        for p in pubs:
            _stop(p)
        _stop(session)
    folder = next(out.iterdir())
    assert json.loads((folder / "session.json").read_text())["status"] == "completed"
    return folder


def test_lsl_stream_dies_and_returns_and_the_session_goes_on(lsl_env, tmp_path):
    name = f"faults-{uuid.uuid4().hex[:8]}"
    pub = lsl_skin_publisher(name, env=lsl_env)
    out = tmp_path / "out"
    session = _live_run(f"lsl:{name}", out, env=lsl_env, trials=DIES_AND_RETURNS_TRIALS)
    restart = lambda: lsl_skin_publisher(name, env=lsl_env)  # noqa: E731
    folder = _publisher_dies_and_returns(session, pub, restart, out, f"no samples from LSL stream {name!r}")
    assert any(g.reason == "connection lost" for g in _gaps(folder))


@pytest.fixture
def yarp_server():
    from fixtures.yarp_server import YarpServer, yarp_bin
    from sessions.yarp.bindings import bindings_available

    ok, why = bindings_available()
    if not ok or yarp_bin("yarpserver") is None:
        pytest.skip(f"official YARP not available ({why})")
    with YarpServer() as server:
        yield server


YARP_PORT = "/icub/skin/left_arm_comp"


def _yarp_publisher(server) -> subprocess.Popen:
    proc = start(
        "simulate-skin",
        "--yarp",
        YARP_PORT,
        "--touch",
        "hard",
        "--duration",
        120,
        env=server.env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    server.wait_registered(YARP_PORT)
    return proc


def test_yarp_stream_dies_session_pauses_and_sigterm_aborts(yarp_server, tmp_path):
    pub = _yarp_publisher(yarp_server)
    out = tmp_path / "out"
    session = _live_run(
        f"yarp:{YARP_PORT}",
        out,
        "--stream-timeout",
        "1",
        "--yarp-server",
        yarp_server.address,
        env=yarp_server.env,
        trials=50,
    )
    pubs = [pub]
    try:
        _wait_for(lambda: _journal_lines(out) >= 1 or session.poll() is not None, PATIENCE_S, "a first trial")
        # YARP before the fix: SIGTERM took effect only when the publisher came back
        _stop_pauses_then_aborts(session, out, lambda: _stop(pub))
    finally:
        for p in pubs:
            _stop(p)
        _stop(session)


def test_yarp_stream_dies_and_returns_and_the_session_goes_on(yarp_server, tmp_path):
    pub = _yarp_publisher(yarp_server)
    out = tmp_path / "out"
    session = _live_run(
        f"yarp:{YARP_PORT}",
        out,
        "--yarp-server",
        yarp_server.address,
        env=yarp_server.env,
        trials=DIES_AND_RETURNS_TRIALS,
    )
    restart = lambda: _yarp_publisher(yarp_server)  # noqa: E731
    folder = _publisher_dies_and_returns(session, pub, restart, out, f"yarp: lost {YARP_PORT}")
    assert _gaps(folder)
