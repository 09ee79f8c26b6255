"""A study: folder convention, ``run --study``, and ``study summary`` / ``review`` over a real local
Rerun catalog server on 127.0.0.1 (real subprocesses, real recordings)."""

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from tests.fixtures.cli import HANG_S, PATIENCE_S, cli, journal, wait_for_trials

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--parts", "left_upper_arm", "--quiet", "--trials-per-touch", "1"]


def one_line_error(r, pattern):
    assert r.returncode != 0
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("touch-emotion: error:") and pattern in lines[0], lines[0]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Three simulated participants; P03's session aborted by SIGINT after its first trial, then resumed."""
    root = tmp_path_factory.mktemp("study") / "s"
    r = cli(
        "study",
        "init",
        root,
        "--name",
        "pilot",
        "--trials-per-touch",
        1,
        "--participants",
        "P01,P02",
        "--groups",
        "A,B",
    )
    assert r.returncode == 0, r.stderr
    for p, seed in (("P01", 1), ("P02", 2)):
        r = cli("run", "--study", root, "--participant", p, "--seed", seed, "--wrong-rate", "0.3", *SMALL)
        assert r.returncode == 0, r.stderr
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sessions",
            "run",
            "--study",
            str(root),
            "--participant",
            "P03",
            "--group",
            "A",
            "--seed",
            "3",
            "--wrong-rate",
            "0.3",
            "--pace",
            "realtime",
            "--pause",
            "0",
            *SMALL,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    folder = root / "sub-P03" / "ses-01"
    wait_for_trials(None, 1, proc, folder=folder)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=PATIENCE_S)
    assert proc.returncode == 130, err
    assert 1 <= len(journal(folder)) < 8
    r = cli("resume", folder, "--pace", "fast", "--quiet")
    assert r.returncode == 0, r.stderr
    assert {x["segment"] for x in journal(folder)} == {0, 1} and (folder / "session.resume-1.rrd").is_file()
    return root


def test_run_study_files_sessions_by_participant_with_the_next_counterbalancing_index(study):
    assert sorted(str(p.relative_to(study)) for p in study.glob("sub-*/ses-*")) == [
        "sub-P01/ses-01",
        "sub-P02/ses-01",
        "sub-P03/ses-01",
    ]
    rows = [x.split("\t") for x in (study / "participants.tsv").read_text().splitlines()]
    assert rows == [
        ["participant_id", "group", "counterbalance_index"],
        ["sub-P01", "A", "0"],
        ["sub-P02", "B", "1"],
        ["sub-P03", "A", "2"],
    ]
    from sessions.session.protocol import Protocol

    for label, index in (("P01", 0), ("P02", 1), ("P03", 2)):
        meta = json.loads((study / f"sub-{label}" / "ses-01" / "session.json").read_text())
        assert meta["participant"] == label and meta["study"]["participant_id"] == f"sub-{label}"
        assert meta["protocol"]["order"] == "counterbalanced" and meta["protocol"]["participant_index"] == index
        plan = Protocol.from_dict(meta["protocol"]).trials()
        assert [
            (r["trial"], r["instructed"])
            for r in sorted(journal(study / f"sub-{label}" / "ses-01"), key=lambda r: r["trial"])
        ] == [(s.trial, s.instructed) for s in plan]
    # three participants, three different rows of the counterbalancing plan
    orders = {
        tuple(
            s.instructed
            for s in Protocol.from_dict(
                json.loads((study / f"sub-{p}" / "ses-01" / "session.json").read_text())["protocol"]
            ).trials()
        )
        for p in ("P01", "P02", "P03")
    }
    assert len(orders) == 3


def test_study_summary_from_the_catalog_equals_the_pooled_export(study, tmp_path):
    out = tmp_path / "summary"
    r = cli("study", "summary", study, "--out", out, "--format", "json,csv,md")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["cross_check"] == {"agrees": True, "trials_catalog": 24, "trials_journal": 24, "disagreements": []}
    # the resumed session is one segment with two layers, and its trials come from both
    assert s["study"]["catalog_segments"] == 3 and s["study"]["catalog_layers"] == 4
    p03 = [row for row in s["session_table"] if row["participant"] == "P03"][0]
    assert p03["trials"] == 8 and p03["status"] == "completed"

    dirs = sorted(str(p) for p in study.glob("sub-*/ses-*"))
    r = cli("export", *dirs, "--out", tmp_path / "export", "--format", "json", "--no-plots")
    assert r.returncode == 0, r.stderr
    e = json.loads((tmp_path / "export" / "pooled" / "summary.json").read_text())
    for key in ("counts", "accuracy", "confusion", "confusion_matrices", "per_class"):
        assert s[key] == e[key], key
    assert s["counts"]["trials"] == 24 and 0 < s["counts"]["correct"] < 24  # --wrong-rate: not at the ceiling

    def close(a, b):  # decision times: ns durations in the catalog, float differences in the journal
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], float) and isinstance(b[k], float):
                assert a[k] == pytest.approx(b[k], abs=1e-9), k
            else:
                assert a[k] == b[k], k

    for key in ("decision_time", "participants"):
        assert len(s[key]) == len(e[key])
        for a, b in zip(s[key], e[key]):
            close(a, b)
    assert {p["participant"] for p in s["participants"]} == {"P01", "P02", "P03"}
    m = s["model"]
    assert m["fitted"] and m["participants"] == 3 and m["trials"] == 24
    assert [f["term"] for f in m["fixed_effects"]] == ["intercept", "threshold 0.9 vs 0.3"]
    assert all(0 < a["low"] <= a["accuracy"] <= a["high"] < 1 for a in m["accuracy_typical_participant"])
    assert "Participant-level model" in (out / "report.md").read_text()
    assert (out / "session_table.csv").read_text().count("\n") == 4


def test_a_changed_journal_is_reported_as_a_disagreement(study, tmp_path):
    copy = tmp_path / "s"
    shutil.copytree(study, copy)
    j = copy / "sub-P01" / "ses-01" / "trials.jsonl"
    rows = journal(j.parent)
    rows[2]["contacts_used"] += 1
    j.write_text("".join(json.dumps(r) + "\n" for r in rows))
    r = cli("study", "summary", copy, "--out", tmp_path / "out", "--format", "json", "--no-model")
    assert r.returncode == 1
    assert f"trial {rows[2]['trial']}: contacts_used is" in r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert not s["cross_check"]["agrees"]
    assert any("contacts_used" in line for line in s["cross_check"]["disagreements"])
    assert any("contacts " in line for line in s["cross_check"]["disagreements"])  # the SQL count too


def test_a_flat_folder_of_sessions_is_a_study(study, tmp_path):
    flat = tmp_path / "recordings"
    for d in study.glob("sub-*/ses-*"):
        shutil.copytree(d, flat / d.parent.name)
    r = cli("study", "summary", flat, "--out", tmp_path / "out", "--format", "json", "--no-model")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["study"]["layout"] == "flat" and s["counts"]["trials"] == 24 and s["cross_check"]["agrees"]


@pytest.mark.parametrize(
    "bad, message",
    [
        (
            {"participants": [{"participant_id": "sub-P01", "counterbalance_index": 0}, {"participant_id": "P 02"}]},
            "study.json: participants[1]: participant_id 'P 02' is not sub-<label>",
        ),
        (
            {"participants": [{"participant_id": "sub-P01", "counterbalance_index": "first"}]},
            "study.json: participants[0]: counterbalance_index must be a non-negative integer",
        ),
        ({"protocol": {"thresholds": [0.3, 1.5]}}, "study.json: protocol: belief threshold must be in [0, 1), got 1.5"),
    ],
)
def test_a_bad_study_json_is_one_line(tmp_path, bad, message):
    from sessions.session.study_init import init_study
    from sessions.session.study_participants import Participant

    root = init_study(tmp_path / "s", "bad", {"trials_per_touch": 1}, [Participant("P01", None, 0)])
    doc = json.loads((root / "study.json").read_text())
    doc.update(bad)
    (root / "study.json").write_text(json.dumps(doc))
    one_line_error(cli("study", "summary", root), message)
    if "participants[" in message:  # run --study validates the same way, before anything is recorded
        one_line_error(cli("run", "--study", root, "--participant", "P01", *SMALL), message)
        assert not list(root.glob("sub-*"))


def test_bad_participants_tsv_and_placement_errors_are_one_line(tmp_path):
    from sessions.session.study_init import init_study
    from sessions.session.study_participants import Participant

    root = init_study(tmp_path / "s", "bad", {"trials_per_touch": 1}, [Participant("P01", None, 0)])
    (root / "participants.tsv").write_text("participant_id\tgroup\tcounterbalance_index\nsub-P01\tA\t-1\n")
    one_line_error(cli("study", "summary", root), "participants.tsv line 2: counterbalance_index must be")
    (root / "participants.tsv").write_text("participant_id\tgroup\tcounterbalance_index\nsub-P01\tA\t3\n")
    one_line_error(cli("study", "summary", root), "sub-P01 has counterbalance_index 3 but study.json plans 0")
    one_line_error(cli("study", "init", root), "already holds a study")
    one_line_error(cli("study", "summary", tmp_path / "nothing"), "no such study folder")
    (tmp_path / "empty").mkdir()
    one_line_error(cli("study", "summary", tmp_path / "empty"), "neither a study folder")


def test_study_review_screenshot_shows_the_segment_table(study, tmp_path):
    pytest.importorskip("PIL")
    out = tmp_path / "study.png"
    r = cli("study", "review", study, "--screenshot", out, "--size", "1200x500")
    if r.returncode != 0 and "Vulkan" in r.stderr:
        pytest.skip(r.stderr.strip())
    assert r.returncode == 0, r.stderr
    from PIL import Image
    import numpy as np

    img = np.asarray(Image.open(out).convert("L"), dtype=float)
    assert img.shape == (500, 1200) and img.std() > 5  # rendered, not a blank frame
    # the catalog server it started is stopped: its port no longer accepts connections
    import re
    import socket

    port = int(re.search(r"catalog server on 127\.0\.0\.1:(\d+) stopped", r.stdout).group(1))
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()


def test_collect_study_files_a_collection_session_that_the_summary_leaves_out(tmp_path):
    from sessions.session.study_init import init_study
    from sessions.session.study_participants import Participant

    root = init_study(
        tmp_path / "s", "c", {"trials_per_touch": 1, "order": "counterbalanced"}, [Participant("P01", "A", 3)]
    )
    r = cli(
        "collect",
        "--study",
        root,
        "--participant",
        "P01",
        "--trials-per-touch",
        1,
        "--parts",
        "left_upper_arm",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((root / "sub-P01" / "ses-01" / "session.json").read_text())
    assert meta["protocol"]["name"] == "collect" and meta["protocol"]["participant_index"] == 3
    assert meta["study"]["session"] == "ses-01" and meta["study"]["counterbalance_index"] == 3
    r = cli("run", "--study", root, "--participant", "P01", *SMALL)
    assert r.returncode == 0, r.stderr
    r = cli("study", "summary", root, "--out", tmp_path / "out", "--format", "json", "--no-model")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["study"]["collection_sessions_left_out"] == [meta["session_id"]]
    assert s["counts"]["trials"] == 8 and s["cross_check"]["agrees"]


def bids_validator() -> str | None:
    """The official BIDS validator (``bids-validator-deno`` from PyPI, the test extra), or None."""
    exe = Path(sys.executable).parent / "bids-validator-deno"
    return str(exe) if exe.is_file() else shutil.which("bids-validator-deno")


def validate_bids(folder):
    """``(errors, warnings)`` of the real validator on ``folder``: lists of (code, location)."""
    r = subprocess.run(
        [bids_validator(), "--format", "json", str(folder)], capture_output=True, text=True, timeout=HANG_S
    )
    try:
        issues = json.loads(r.stdout)["issues"]["issues"]
    except (ValueError, KeyError):
        raise AssertionError(f"the validator gave no JSON report (exit {r.returncode}): {r.stderr[-2000:]}") from None
    pick = lambda sev: [(i["code"], i.get("location")) for i in issues if i["severity"] == sev]  # noqa: E731
    return pick("error"), pick("warning")


@pytest.mark.skipif(bids_validator() is None, reason="bids-validator-deno is not installed (pip install -e '.[test]')")
def test_the_study_folder_and_its_derivatives_pass_the_bids_validator(study, tmp_path):
    """A study with sessions (one resumed, so with continuation segments) and its summary in
    derivatives/touch-emotion/: no error from bids-validator-deno on either dataset. (With ``-r`` the
    validator 3.0.2 does not read a derivative dataset's .bidsignore, so each is validated on its own.)"""
    root = tmp_path / "s"
    shutil.copytree(study, root)
    r = cli("study", "summary", root, "--format", "json,csv,md")
    assert r.returncode == 0, r.stderr
    derivatives = root / "derivatives" / "touch-emotion"
    assert json.loads((derivatives / "dataset_description.json").read_text())["DatasetType"] == "derivative"
    errors, warnings = validate_bids(root)
    assert errors == [], errors
    # the README, Authors and License stubs are there for the lab to fill (no warning about them)
    codes = {c for c, _ in warnings}
    assert not codes & {"README_FILE_MISSING", "NO_AUTHORS", "TOO_FEW_AUTHORS"}, warnings
    desc = json.loads((root / "dataset_description.json").read_text())
    assert "TO FILL IN" in desc["License"] and all("TO FILL IN" in a for a in desc["Authors"])
    assert "TO FILL IN" in (root / "README.md").read_text()
    errors, _ = validate_bids(derivatives)
    assert errors == [], errors
    # without our .bidsignore the session files are errors: the check is not vacuous
    (root / ".bidsignore").unlink()
    errors, _ = validate_bids(root)
    assert ("NOT_INCLUDED", "/study.json") in errors and (
        "NOT_INCLUDED",
        "/sub-P03/ses-01/session.resume-1.mcap",
    ) in errors


def test_simulated_participants_of_a_study_get_distinct_seeds_and_a_shared_one_is_warned(tmp_path):
    root = tmp_path / "s"
    assert cli("study", "init", root, "--name", "pilot", "--trials-per-touch", 1, "--touches", "hard").returncode == 0
    seeds = {}
    for p in ("P01", "P02"):  # the same --seed: two different simulated people
        r = cli("run", "--study", root, "--participant", p, "--seed", 5, *SMALL)
        assert r.returncode == 0, r.stderr
        assert "participant seed" not in r.stderr
        seeds[p] = json.loads((root / f"sub-{p}" / "ses-01" / "session.json").read_text())["seeds"]
    assert seeds["P01"]["session"] == seeds["P02"]["session"] == 5
    assert seeds["P01"]["participant"] != seeds["P02"]["participant"]
    # asked for explicitly, a shared participant seed is used, with a warning naming the other participant
    r = cli(
        "run",
        "--study",
        root,
        "--participant",
        "P03",
        "--seed",
        6,
        "--participant-seed",
        seeds["P01"]["participant"],
        *SMALL,
    )
    assert r.returncode == 0, r.stderr
    assert f"participant seed {seeds['P01']['participant']} is also that of P01" in r.stderr, r.stderr
