"""Issue 23 faults in recorded sessions and their reports: a deleted MCAP, a replayed folder whose
MCAP is gone or whose journal is cut, a killed session replayed with the shipped model, a full disk
during export, absolute paths in reports, and the smaller ones (a killed segment's trial count,
audit warnings, option names). Real CLI subprocesses, real files read back (docs/RELIABILITY.md)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from tests.fixtures.faults import SMALL, copy_of, one_line_error, small_session
from tests.fixtures.cli import PATIENCE_S, cli, journal, wait_for_trials

ROOT = Path(__file__).resolve().parents[1]
TE = [sys.executable, "-m", "sessions"]


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """A small completed session recorded by ``run`` with the shipped default model."""
    return small_session(tmp_path_factory.mktemp("runs"))


def test_a_deleted_mcap_is_a_disagreement_not_an_agreement(session, tmp_path):
    s = copy_of(session, tmp_path / "s")
    (s / "session.mcap").unlink()
    r = cli("export", s, "--out", tmp_path / "x", "--format", "json")
    assert r.returncode == 0, r.stderr
    assert "session.mcap listed in session.json is missing" in r.stderr, r.stderr
    info = json.loads(next((tmp_path / "x").glob("*/summary.json")).read_text())["sessions"][0]
    rec = info["reconciliation"]
    assert rec["agree"] is False and info["complete"] is False, rec
    assert rec["mcap_trials"] == 0 and len(rec["missing_in_mcap"]) == len(journal(s)) > 0


@pytest.mark.parametrize("damage", ["deleted", "empty", "random"])
def test_replaying_a_folder_without_frames_is_refused(session, tmp_path, damage):
    s = copy_of(session, tmp_path / "s")
    mcap = s / "session.mcap"
    if damage == "deleted":
        mcap.unlink()
    elif damage == "empty":
        mcap.write_bytes(b"")
    else:
        mcap.write_bytes(os.urandom(mcap.stat().st_size))
    out = tmp_path / "out"
    r = cli("run", "--source", f"recorded:{s}", "--out", out, "--quiet")
    one_line_error(r, str(s))
    assert not out.exists() or list(out.iterdir()) == []


def test_replaying_a_folder_with_a_cut_journal_runs_every_recorded_trial(session, tmp_path):
    s = copy_of(session, tmp_path / "s")
    lines = (s / "trials.jsonl").read_text().splitlines(keepends=True)
    n = len(lines)
    (s / "trials.jsonl").write_text("".join(lines[: n // 2]))
    r = cli("run", "--source", f"recorded:{s}", "--out", tmp_path / "out", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "recovered from the MCAP" in r.stderr, r.stderr
    replayed = Path(json.loads(r.stdout)["session_dir"])
    assert len(journal(replayed)) == n


def test_a_killed_session_replays_with_the_shipped_model(tmp_path):
    out = tmp_path / "runs"
    proc = subprocess.Popen(
        [
            *TE,
            "run",
            "--trials-per-touch",
            "1",
            "--seed",
            "5",
            "--pace",
            "realtime",
            "--pause",
            "0",
            "--out",
            str(out),
            *SMALL,
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for_trials(out, 1, proc)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(PATIENCE_S)
    folder = next(out.glob("*"))
    r = cli("replay", folder, "--out", tmp_path / "replay", "--format", "json")
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tmp_path / "replay" / "replay.json").read_text())
    assert "default_model.json" in manifest["model"]["file"] and manifest["replayed_trials"] >= 1
    # resume then mends the killed segment's trial count in session.json
    r = cli("resume", folder, "--pace", "fast", "--quiet")
    assert r.returncode == 0, r.stderr
    meta = json.loads((folder / "session.json").read_text())
    per_segment = {i: sum(1 for t in journal(folder) if t["segment"] == i) for i in range(len(meta["segments"]))}
    assert [seg["trials"] for seg in meta["segments"]] == [per_segment[i] for i in range(len(meta["segments"]))]
    assert meta["segments"][0]["trials"] >= 1


def _no_absolute_path(text: str, *roots: Path) -> None:
    for root in roots:
        assert str(root) not in text and str(root.resolve()) not in text, text[:2000]


def test_reports_and_manifests_carry_no_absolute_path(session, tmp_path):
    x = tmp_path / "x"
    r = cli("export", session, "--out", x, "--format", "json,csv")
    assert r.returncode == 0, r.stderr
    for name in (
        "manifest.json",
        *[str(p.relative_to(x)) for p in x.rglob("summary.json")],
        *[str(p.relative_to(x)) for p in x.rglob("sessions.csv")],
    ):
        _no_absolute_path((x / name).read_text(), session.parent, x)
    summary = json.loads(next(x.glob("*/summary.json")).read_text())
    folder = next(x.glob("*/summary.json")).parent
    assert (folder / summary["sessions"][0]["path"]).resolve() == session.resolve()  # relative to its folder
    rows = list(csv.DictReader((folder / "sessions.csv").open()))
    assert (folder / rows[0]["path"]).resolve() == session.resolve()
    manifest = json.loads((x / "manifest.json").read_text())
    assert (x / manifest["sessions"][0]["path"]).resolve() == session.resolve()
    assert all((x / f).is_file() for f in manifest["sessions"][0]["files"])
    rep = tmp_path / "replay"
    r = cli("replay", session, "--out", rep, "--format", "json")
    assert r.returncode == 0, r.stderr
    text = (rep / "replay.json").read_text()
    _no_absolute_path(text, session.parent, rep)
    assert (rep / json.loads(text)["replay_of"]).resolve() == session.resolve()


def test_audit_prints_the_records_disagreements(session, tmp_path):
    s = copy_of(session, tmp_path / "s")
    lines = (s / "trials.jsonl").read_text().splitlines(keepends=True)
    (s / "trials.jsonl").write_text("".join(lines[:-2]))
    r = cli("audit", s, "--no-rrd", "--quiet", "--json", tmp_path / "a" / "audit.json")
    assert r.returncode == 0, r.stderr
    assert "touch-emotion: warning:" in r.stderr and "recovered from the MCAP" in r.stderr, r.stderr
    doc = json.loads((tmp_path / "a" / "audit.json").read_text())
    assert doc["path"] == "../s"  # relative to the audit file's folder


def test_option_errors_name_the_right_option_and_thing(tmp_path):
    one_line_error(cli("collect", "--trials-per-touch", 0, "--out", tmp_path / "c", *SMALL), "--trials-per-touch")
    (tmp_path / "empty").mkdir()
    line = one_line_error(
        cli("train", "--from", tmp_path / "empty", "--out", tmp_path / "m.json"), str(tmp_path / "empty")
    )
    assert "is a yarpdatadumper folder" not in line and "neither" in line
    one_line_error(
        cli("run", "--adapt", "supervised", "--adapt-strength", "inf", "--out", tmp_path / "r", *SMALL),
        "--adapt-strength",
    )
    assert not (tmp_path / "r").exists() or list((tmp_path / "r").iterdir()) == []


def test_export_to_a_full_disk_names_the_file_and_leaves_no_temporary_file(session, small_disk):
    # fill the disk but for ~40 kB: the first report files fit, a later one does not
    with open(small_disk / "filler", "wb") as f:
        try:
            f.write(b"\0" * (3 * 1024 * 1024 - 40 * 1024))
        except OSError:
            pass
    out = small_disk / "x"
    line = one_line_error(cli("export", session, "--out", out), "disk full", str(out))
    assert "no manifest.json" in line
    assert not [p for p in out.rglob("*") if ".tmp" in p.name], sorted(p.name for p in out.rglob("*"))
