"""What-if replay over recorded raw frames."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from fixtures.constructed_sessions import recorded_session
from tests.fixtures.cli import cli, journal


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def test_replay_at_the_recorded_threshold_reproduces_the_decisions(small_session, tmp_path):
    out = tmp_path / "same"
    r = cli("replay", str(small_session), "--out", str(out))
    assert r.returncode == 0, r.stderr
    rec = journal(small_session)
    rep = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert len(rep) == len(rec)
    assert any(x["forced"] for x in rec) and any(not x["forced"] for x in rec)
    for a, b in zip(rec, rep):
        assert (b["trial"], b["threshold"], b["instructed"]) == (a["trial"], a["threshold"], a["instructed"])
        assert (b["decided"], b["forced"], b["contacts_used"]) == (a["decided"], a["forced"], a["contacts_used"])
        assert b["contacts"] == a["contacts"]  # same contacts re-segmented from the raw frames
        np.testing.assert_allclose(b["posteriors"], a["posteriors"], rtol=1e-12, atol=1e-300)
        assert b["confidence"] == pytest.approx(a["confidence"], rel=1e-12)
    man = json.loads((out / "replay.json").read_text())
    assert man["at_recorded_threshold"] == {"trials": len(rec), "same_outcome": len(rec)}
    assert "at the recorded threshold: %d of %d" % (len(rec), len(rec)) in r.stdout


def test_what_if_thresholds_and_features_write_a_new_folder(small_session, tmp_path):
    before = digest(small_session)
    out = tmp_path / "whatif"
    r = cli(
        "replay",
        str(small_session),
        "--threshold",
        "0.05",
        "--threshold",
        "0.999",
        "--features",
        "pressure",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert digest(small_session) == before, "the original recording is never touched"
    man = json.loads((out / "replay.json").read_text())
    assert man["model"]["features"] == ["pressure"] and man["thresholds"] == [0.05, 0.999]
    rows = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    n = len(journal(small_session))
    assert len(rows) == 2 * n
    low = [x for x in rows if x["threshold"] == 0.05]
    high = [x for x in rows if x["threshold"] == 0.999]
    # with a 0.05 threshold every trial that had a contact decides on its first one
    assert all(x["contacts_used"] == 1 and not x["forced"] for x in low if x["contacts_available"])
    assert all(x["ended_by"] in ("decision", "cap", "evidence_exhausted") for x in high)
    summary = json.loads((out / "summary.json").read_text())
    assert [a["threshold"] for a in summary["accuracy"]] == [0.05, 0.999]
    for a in summary["accuracy"]:
        sel = [x for x in rows if x["threshold"] == a["threshold"]]
        assert a["correct"] == sum(x["decided"] == x["instructed"] and not x["forced"] for x in sel)
        assert a["forced"] == sum(x["forced"] for x in sel)
    with open(out / "comparison.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 2 * n
    for name in ("report.html", "report.md", "accuracy.csv", "trials.parquet", "contacts.parquet"):
        assert (out / name).is_file(), name


def test_replay_refuses_to_overwrite_and_checks_its_input(small_session, tmp_path):
    from perception.errors import TouchEmotionError
    from sessions.analysis.replay import parse_features
    from sessions.analysis.replay_report import replay_session

    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x.txt").write_text("keep me")
    # through the CLI: one-line error, exit 2, nothing overwritten
    r = cli("replay", str(small_session), "--out", str(busy))
    assert r.returncode == 2 and "already exists and is not empty" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and (busy / "x.txt").read_text() == "keep me"
    r = cli("replay", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "no such session folder" in r.stderr
    # the other refusals, in process (same error classes the CLI prints as one line)
    cases = [
        (dict(out=small_session / "replay"), "outside the session folder"),
        (dict(thresholds=[1.5], out=tmp_path / "o1"), "threshold must be in [0, 1)"),
        (dict(model_path=tmp_path / "none.json", out=tmp_path / "o3"), "model file not found"),
    ]
    for kwargs, words in cases:
        with pytest.raises(TouchEmotionError, match=words.replace("[", r"\[").replace(")", r"\)")):
            replay_session(small_session, **kwargs)
    with pytest.raises(TouchEmotionError, match="unknown feature"):
        parse_features("colour")
    assert not (small_session / "replay").exists() and not (tmp_path / "o1").exists()


def test_replay_honours_the_sessions_own_mapping_and_sensation_settings(tmp_path):
    from perception.sensation_settings import SensationParams

    # a mapping other than the paper's: every touch shows another emotion
    mapping = {"hard": "anger", "soft": "happiness", "caress": "shyness", "pinch": "disgust"}
    (tmp_path / "map.json").write_text(json.dumps(mapping))
    small_session = recorded_session(
        tmp_path / "sessions",
        name="mapped",
        seed=3,
        participant="p09",
        extra=(
            "--trials-per-touch",
            "1",
            "--threshold",
            "0.3",
            "--max-contacts",
            "3",
            "--parts",
            "left_forearm",
            "--emotion-mapping",
            str(tmp_path / "map.json"),
        ),
    )
    meta = json.loads((small_session / "session.json").read_text())
    assert meta["emotion_mapping"] == mapping
    # the settings the live sensation ran with (the defaults, the rate the source's, the contact
    # length limits counted in frames at that rate: 60 ms / 10 s = 3 / 500 frames at 50 Hz)
    assert SensationParams.from_dict(meta["sensation"]) == SensationParams(rate_hz=50.0, min_frames=3, max_frames=500)
    rec = journal(small_session)
    assert any(r["decided"] for r in rec), "the session must decide at least one trial"
    assert {r["emotion"] for r in rec if r["decided"]} <= set(mapping.values())

    out = tmp_path / "replayed"
    r = cli("replay", str(small_session), "--out", str(out), "--format", "json")
    assert r.returncode == 0, r.stderr
    rep = journal(out)
    assert [x["emotion"] for x in rep] == [x["emotion"] for x in rec]  # the session's own faces
    assert [(x["decided"], x["contacts_used"]) for x in rep] == [(x["decided"], x["contacts_used"]) for x in rec]
    man = json.loads((out / "replay.json").read_text())
    assert man["emotion_mapping"] == mapping and man["max_contacts"] == 3

    # replay segments with the recorded sensation settings, not the defaults: a session whose
    # session.json asks for very long contacts only (min_frames) yields fewer contacts
    import shutil

    edited = tmp_path / "edited"
    shutil.copytree(small_session, edited)
    meta["sensation"]["min_frames"] = meta["sensation"]["max_frames"]
    (edited / "session.json").write_text(json.dumps(meta))
    r = cli("replay", str(edited), "--out", str(tmp_path / "replayed-edited"), "--format", "json")
    assert r.returncode == 0, r.stderr
    man2 = json.loads((tmp_path / "replayed-edited" / "replay.json").read_text())
    assert man2["sensation"]["min_frames"] == meta["sensation"]["max_frames"]
    assert man2["contacts_segmented"] < man["contacts_segmented"]


def test_replay_of_an_adapted_session_decides_with_the_adapted_model(tmp_path):
    small_session = recorded_session(
        tmp_path / "sessions",
        name="adapted",
        seed=3,
        participant="p10",
        extra=(
            "--trials-per-touch",
            "1",
            "--threshold",
            "0.9",
            "--parts",
            "left_forearm",
            "--adapt",
            "supervised",
            "--adapt-strength",
            "5",
        ),
    )
    rec = journal(small_session)
    out = tmp_path / "replayed"
    r = cli("replay", str(small_session), "--out", str(out), "--format", "json")
    assert r.returncode == 0, r.stderr
    rep = journal(out)
    # the runner's after-trial hook learns each replayed trial: the same model decides every trial
    assert [x["model_version"] for x in rep] == [x["model_version"] for x in rec] == list(range(len(rec)))
    for a, b in zip(rec, rep):
        assert (b["decided"], b["forced"], b["contacts_used"]) == (a["decided"], a["forced"], a["contacts_used"])
        np.testing.assert_allclose(b["posteriors"], a["posteriors"], rtol=1e-12, atol=1e-300)


def test_recorded_frames_come_back_in_live_order_across_parts(small_session):
    """The recorder keeps each part's frames in blocks of up to a second; reading them back merges
    the parts by source time (as the live source delivered them), so replay segments contacts in
    the live order, and keeps each part's own order."""
    from recorder import SessionReader

    r = SessionReader(small_session)
    frames = list(r.frames())
    blocks = list(r.frame_blocks())
    assert len({b[0] for b in blocks}) == 2 and len(frames) == sum(len(b[1]) for b in blocks)
    starts = [float(b[2][0]) for b in blocks]
    assert starts != sorted(starts) or any(float(b[2][-1]) > float(n[2][0]) for b, n in zip(blocks, blocks[1:])), (
        "blocks of the two parts overlap in time (otherwise this test could not fail)"
    )
    t = [f.t for f in frames]
    assert t == sorted(t)
    for part in ("left_forearm", "torso"):
        own = [f.seq for f in frames if f.part == part]
        assert own == [int(s) for b in blocks if b[0] == part for s in b[1]]
    # the contacts replay segments are the recorded ones, in the recorded order and numbering
    from sessions.analysis.reports.session_loader import load_session
    from sessions.analysis.replay import segment_frames

    emitted, _, _ = segment_frames(load_session(small_session))
    recorded = [c for row in journal(small_session) for c in row["contacts"]]
    by_index = {e.contact.index: e.contact.to_dict() for e in emitted}
    assert all(by_index[c["index"]] == c for c in recorded)


def test_a_whole_body_session_replayed_as_a_source_ends_every_trial_on_its_recorded_frame(tmp_path):
    """``run --source recorded:SESSION`` over a session of all 7 parts: every trial decides (or is
    forced) as live and ends on the frame it did live. The window of a decided trial used to end at
    its contact's end, so another part's frame of the deciding tick ended it first, undecided (this
    session: 4 of 8 reproduced; the default 160-trial run --seed 1: 82 of 160)."""
    r = cli(
        "run",
        "--seed",
        "4",
        "--trials-per-touch",
        "2",
        "--threshold",
        "0.3",
        "--wrong-rate",
        "0.3",
        "--max-contacts",
        "2",
        "--participant",
        "rep01",
        "--quiet",
        "--json",
        "--out",
        str(tmp_path / "a"),
    )
    assert r.returncode == 0, r.stderr
    session = Path(json.loads(r.stdout)["session_dir"])
    r = cli(
        "run",
        "--source",
        f"recorded:{session}",
        "--participant",
        "rep02",
        "--quiet",
        "--json",
        "--out",
        str(tmp_path / "b"),
    )
    assert r.returncode == 0, r.stderr
    again = journal(Path(json.loads(r.stdout)["session_dir"]))
    keys = (
        "trial",
        "instructed",
        "decided",
        "forced",
        "contacts_used",
        "confidence",
        "posteriors",
        "t",
        "seq_start",
        "seq_end",
    )
    recorded = journal(session)
    assert len(recorded) == 8 and len({c["part"] for x in recorded for c in x["contacts"]}) > 1
    assert [[x[k] for k in keys] for x in again] == [[x[k] for k in keys] for x in recorded]
