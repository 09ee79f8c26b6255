"""Issue 23 faults at the start of a session and in a study folder: another dataset's files, a
participants.tsv that is not UTF-8, one participant started twice at once, a start check that
fails after the folder was claimed (a Foxglove port in use), two runs of one pseudonym in the
same second. Real CLI subprocesses, real files read back (docs/RELIABILITY.md)."""

from __future__ import annotations

import json
import socket
from pathlib import Path
from tests.fixtures.faults import one_line_error
from tests.fixtures.cli import HANG_S, cli, start

ROOT = Path(__file__).resolve().parents[1]
SMALL = ("--parts", "left_upper_arm", "--quiet", "--trials-per-touch", "1", "--touches", "hard")


def test_study_init_never_overwrites_another_datasets_files(tmp_path):
    root = tmp_path / "bids"
    root.mkdir()
    theirs = {
        "participants.tsv": "participant_id\tage\nsub-01\t33\n",
        "dataset_description.json": '{"Name": "theirs"}\n',
    }
    for name, text in theirs.items():
        (root / name).write_text(text)
    one_line_error(cli("study", "init", root, "--name", "mine"), str(root), "participants.tsv", "nothing written")
    assert {p.name: p.read_text() for p in root.iterdir()} == theirs


def test_participants_tsv_not_utf8_is_one_line_naming_the_file(tmp_path):
    root = tmp_path / "s"
    assert cli("study", "init", root, "--name", "pilot", "--trials-per-touch", 1).returncode == 0
    (root / "participants.tsv").write_bytes(
        "participant_id\tgroup\tcounterbalance_index\nsub-P01\tJürgen\t0\n".encode("latin-1")
    )
    path = str(root / "participants.tsv")
    one_line_error(cli("study", "summary", root), path, "not UTF-8")
    one_line_error(cli("run", "--study", root, "--participant", "P01", *SMALL), path, "not UTF-8")
    assert not list(root.glob("sub-*"))


def test_one_participant_started_twice_at_once_gets_two_sessions_with_distinct_ids(tmp_path):
    root = tmp_path / "s"
    assert cli("study", "init", root, "--name", "pilot", "--trials-per-touch", 1).returncode == 0
    procs = [start("run", "--study", root, "--participant", "P01", "--seed", s, *SMALL) for s in (1, 2)]
    for p in procs:
        _, err = p.communicate(timeout=HANG_S)
        assert p.returncode == 0, err
    sessions = sorted((root / "sub-P01").iterdir())
    assert [d.name for d in sessions] == ["ses-01", "ses-02"]
    ids = [json.loads((d / "session.json").read_text())["session_id"] for d in sessions]
    assert len(set(ids)) == 2, ids
    assert (root / "participants.tsv").read_text().count("sub-P01") == 1
    r = cli("study", "summary", root, "--out", tmp_path / "summary")  # not refused as "a copy?"
    assert r.returncode == 0, r.stderr


def test_two_plain_runs_of_one_pseudonym_in_the_same_second_both_record(tmp_path):
    procs = [start("run", "--participant", "P09", "--seed", s, "--out", tmp_path, *SMALL) for s in (1, 2)]
    for p in procs:
        _, err = p.communicate(timeout=HANG_S)
        assert p.returncode == 0, err
    folders = sorted(tmp_path.iterdir())
    ids = {json.loads((d / "session.json").read_text())["session_id"] for d in folders}
    assert len(folders) == 2 and ids == {d.name for d in folders}


def test_a_start_check_that_fails_leaves_no_folder_no_session_and_no_enrolment(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = tmp_path / "out"
        one_line_error(cli("run", "--foxglove", port, "--out", out, *SMALL), str(port))
        assert list(out.iterdir()) == []
        root = tmp_path / "s"
        assert cli("study", "init", root, "--name", "pilot", "--trials-per-touch", 1).returncode == 0
        before = (root / "participants.tsv").read_text()
        one_line_error(cli("run", "--study", root, "--participant", "P01", "--foxglove", port, *SMALL), str(port))
        assert not list(root.glob("sub-*")) and (root / "participants.tsv").read_text() == before
    # and the study takes the participant's first session as ses-01 afterwards
    r = cli("run", "--study", root, "--participant", "P01", *SMALL)
    assert r.returncode == 0, r.stderr
    assert [d.name for d in (root / "sub-P01").iterdir()] == ["ses-01"]


def test_new_session_dir_claims_a_distinct_folder_each_call(tmp_path):
    from sessions.session.ids import new_session_dir

    claimed = [new_session_dir(tmp_path, "P09") for _ in range(3)]  # within one second, as a rule
    assert len({sid for sid, _ in claimed}) == 3 and all(d.is_dir() and d.name == sid for sid, d in claimed)
