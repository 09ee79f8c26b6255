"""Audit of recorded sessions: exactly the flagged trials, their causes, the audit recording."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import pytest

from tests.fixtures.cli import cli, journal


def test_audit_lists_exactly_the_misclassified_and_forced_trials(small_session, tmp_path):
    rows = journal(small_session)
    expect_mis = {
        r["trial"] for r in rows if not r["forced"] and r["instructed"] is not None and r["decided"] != r["instructed"]
    }
    expect_forced = {r["trial"] for r in rows if r["forced"]}
    assert expect_mis and expect_forced, "the small protocol should give both kinds"
    r = cli("audit", str(small_session), "--out", str(tmp_path), "--rrd", str(tmp_path / "audit.rrd"))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "audit.json").read_text())
    got = {t["trial"]: t["kind"] for t in rep["trials"]}
    assert {t for t, k in got.items() if k == "misclassified"} == expect_mis
    assert {t for t, k in got.items() if k == "forced"} == expect_forced
    by_trial = {r["trial"]: r for r in rows}
    for t in rep["trials"]:
        j = by_trial[t["trial"]]
        assert (t["instructed"], t["decided"], t["emotion"]) == (j["instructed"], j["decided"], j["emotion"])
        assert t["confidence"] == j["confidence"] and t["contacts_used"] == j["contacts_used"]
        assert t["posteriors"] == j["posteriors"]
        assert [c["pressure"] for c in t["contacts"]] == [c["pressure"] for c in j["contacts"]]
        assert (t["frame_start"], t["frame_end"]) == (j["seq_start"], j["seq_end"])
        assert t["causes"], "every flagged trial gets at least one stated cause"
        if t["kind"] == "forced":  # a simulated session: every forced trial reached a cap
            assert any(c["code"] == "cap_reached" for c in t["causes"])
            assert not any(c["code"] == "ran_out_of_recording" for c in t["causes"])
        # each contact's evidence, recovered from the trajectory, is a distribution over the classes
        for c in t["contacts"]:
            assert sum(c["evidence"].values()) == pytest.approx(1.0)
        # the listing names every flagged trial with its timeline position
        assert f"trial={t['trial']} " in r.stdout
    with open(tmp_path / "audit.csv", newline="") as f:
        assert sorted(int(x["trial"]) for x in csv.DictReader(f)) == sorted(got)
    with open(tmp_path / "audit_contacts.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == sum(by_trial[t]["contacts_used"] for t in got)
    md = (tmp_path / "audit.md").read_text()
    assert all(f"Trial {t}:" in md for t in got)


def test_audit_recording_merges_into_the_session_and_marks_the_trials(small_session, tmp_path):
    from rerun.chunk import RrdReader

    rep_path = tmp_path / "audit.json"
    full, layer = tmp_path / "audit.rrd", tmp_path / "layer.rrd"
    assert cli("audit", str(small_session), "--quiet", "--json", str(rep_path), "--rrd", str(full)).returncode == 0
    assert cli("audit", str(small_session), "--quiet", "--rrd", str(layer), "--annotations-only").returncode == 0
    flagged = sorted(t["trial"] for t in json.loads(rep_path.read_text())["trials"])
    session_rec = RrdReader(str(small_session / "session.rrd")).recordings()[0]
    for path, with_session in ((full, True), (layer, False)):
        rd = RrdReader(str(path))
        (rec,) = rd.recordings()
        assert (rec.application_id, rec.recording_id) == (session_rec.application_id, session_rec.recording_id)
        assert len(rd.blueprints()) == 1
        store = rd.stream().collect()
        tbl = store.reader(index="trial", contents="/audit/trials").to_arrow_table()
        assert sorted(tbl.column("trial").to_pylist()) == flagged
        texts = [t[0] for t in tbl.column("/audit/trials:TextLog:text").to_pylist()]
        assert all(f"trial {n} " in s for n, s in zip(sorted(flagged), sorted(texts, key=lambda s: int(s.split()[1]))))
        paths = {str(p) for p in store.schema().entity_paths()}
        assert any(p.startswith("/perception/posterior") for p in paths) == with_session


def test_causes_truncated_contact_bad_frames_and_boundary(tmp_path):
    """A session recorded with constructed events: the audit finds what the data shows."""
    from perception.events import BadFrame, Contact, SessionEnd, SessionStart, TrialEnd, TrialStart
    from recorder import SessionRecorder

    d = tmp_path / "constructed"
    meta = {"participant": "c01", "session_id": "c01-test"}
    contact = Contact.from_dict(
        {
            "index": 0,
            "part": "left_forearm",
            "pressure": 0.3,
            "duration": 10.0,
            "peak": 0.4,
            "area": 9,
            "t_start": 1.0,
            "t_end": 11.0,
            "truncated": True,
        }
    )
    near = Contact.from_dict(
        {
            "index": 1,
            "part": "left_forearm",
            "pressure": 0.2,
            "duration": 0.5,
            "peak": 0.3,
            "area": 5,
            "t_start": 13.0,
            "t_end": 13.5,
            "truncated": False,
        }
    )
    with SessionRecorder(d, meta, parts=("left_forearm",)) as rec:
        rec.record(SessionStart(session_id="c01-test", t_wall=time.time(), metadata=meta))
        rec.record(TrialStart(trial=1, instructed="soft", threshold=0.3, t=0.5, seq=25))
        rec.record(BadFrame(part="left_forearm", seq=100, t=2.0, reason="NaN in frame"))
        rec.record(
            TrialEnd(
                trial=1,
                instructed="soft",
                decided="caress",
                emotion="happiness",
                correct=False,
                forced=False,
                confidence=0.8,
                contacts_used=1,
                threshold=0.3,
                t_start=0.5,
                t=11.0,
                seq_start=25,
                seq_end=550,
                posteriors=np.array([[0.05, 0.1, 0.8, 0.05]]),
                contacts=(contact,),
            )
        )
        rec.record(TrialStart(trial=2, instructed="hard", threshold=0.3, t=12.0, seq=600))
        rec.record(
            TrialEnd(
                trial=2,
                instructed="hard",
                decided="soft",
                emotion="shyness",
                correct=False,
                forced=False,
                confidence=0.42,
                contacts_used=1,
                threshold=0.3,
                t_start=12.0,
                t=13.5,
                seq_start=600,
                seq_end=675,
                posteriors=np.array([[0.38, 0.42, 0.1, 0.1]]),
                contacts=(near,),
            )
        )
        rec.record(TrialStart(trial=3, instructed="pinch", threshold=0.3, t=14.0, seq=700))
        rec.record(
            TrialEnd(
                trial=3,
                instructed="pinch",
                decided="pinch",
                emotion="disgust",
                correct=True,
                forced=False,
                confidence=0.9,
                contacts_used=0,
                threshold=0.3,
                t_start=14.0,
                t=15.0,
                seq_start=700,
                seq_end=750,
                posteriors=np.zeros((0, 4)),
                contacts=(),
            )
        )
        rec.record(SessionEnd(t=15.0, t_wall=time.time(), status="completed", trials_completed=3))
        rec.close("completed")
    from sessions.analysis.audit import audit_session

    rep = audit_session(d)
    assert [a.trial for a in rep.audited] == [1, 2]
    codes = {a.trial: {c.code for c in a.causes} for a in rep.audited}
    assert {"truncated_contact", "bad_frames", "misleading_contact"} <= codes[1]
    assert "near_boundary" in codes[2] and "bad_frames" not in codes[2]
    assert rep.audited[0].bad_frames == 1


def test_bad_folders_give_one_line_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    r = cli("audit", str(tmp_path / "empty"))
    assert r.returncode == 2 and "empty folder" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_trial_whose_labelled_window_ended_ran_out_of_recording(tmp_path):
    """A run over a labelled recording: a trial still undecided when its labelled touch ends ran out
    of recording (it was called ``cap_reached``, with 1 contact of a cap of 20)."""
    from fixtures.array_recording import write_array_recording

    rec = write_array_recording(
        tmp_path / "grid.npz", rows=8, cols=8, rate_hz=50.0, touches_per_class=3, seed=3, name="grid8audit"
    )
    r = cli("run", "--source", f"recorded:{rec}", "--out", str(tmp_path / "s"), "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    forced = [x for x in journal(folder) if x["forced"]]
    assert forced and all(x["contacts_used"] < 20 for x in forced)
    r = cli("audit", str(folder), "--out", str(tmp_path), "--format", "json", "--rrd", str(tmp_path / "a.rrd"))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "audit.json").read_text())
    causes = {t["trial"]: [c["code"] for c in t["causes"]] for t in rep["trials"] if t["kind"] == "forced"}
    assert set(causes) == {x["trial"] for x in forced}
    assert all("ran_out_of_recording" in c and "cap_reached" not in c for c in causes.values()), causes
    assert "ran out of recording" in r.stdout
