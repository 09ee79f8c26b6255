"""Kill -9 in the middle of a session: completed trials survive in the journal, the MCAP and the .rrd;
the next open reports the session as interrupted; a resumed session adds a continuation segment."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from perception.errors import RecordingError
from recorder import SessionReader, SessionRecorder
from fixtures.demo_session import demo_session
from perception.events import SessionEnd, TrialEnd, TrialStart
from tests.fixtures.cli import PATIENCE_S

PARTS = ("left_upper_arm", "torso")

CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[2])  # tests/, for the fixtures package
    from recorder import SessionRecorder
    from fixtures.demo_session import demo_session
    from perception.events import TrialEnd, TrialStart
    rec = SessionRecorder(sys.argv[1], {"participant": "P09"}, parts=("left_upper_arm", "torso"),
                          session_id="crash-test")
    in_trial_4 = 0
    for e in demo_session(n_trials=6, parts=("left_upper_arm", "torso"), seed=3):
        rec.record(e)
        if isinstance(e, TrialEnd):
            print("ended", e.trial, flush=True)
        if isinstance(e, TrialStart) and e.trial == 4:
            in_trial_4 = 1
        elif in_trial_4:
            in_trial_4 += 1
            if in_trial_4 == 120:  # well inside trial 4: frames and a contact recorded, trial not ended
                print("mid-trial", flush=True)
                time.sleep(120)
""")


@pytest.fixture(scope="module")
def crashed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("crash") / "session"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(folder), str(Path(__file__).parent)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line.strip())
            if line.startswith("mid-trial"):
                break
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=PATIENCE_S)
    assert lines == ["ended 1", "ended 2", "ended 3", "mid-trial"], lines
    return folder


def test_killed_session_keeps_every_completed_trial_in_journal_mcap_and_rrd(crashed):
    r = SessionReader(crashed)
    assert r.status == "interrupted"
    assert [t["trial"] for t in r.trials()] == [1, 2, 3]
    rep = r.recovery
    assert rep.interrupted and rep.missing_in_mcap == []
    seg = rep.segments[0]
    assert not seg.complete and seg.trials == 3 and seg.messages > 0
    assert "3 trials in the journal" in rep.summary() and "truncated" in rep.summary()
    ends = [e.trial for e in r.events(kinds=TrialEnd)]
    assert ends == [1, 2, 3]
    # every frame up to the end of trial 3 is recovered from the cut MCAP
    last_seq = r.trials()[-1]["seq_end"]
    for part in PARTS:
        seq, _, values = r.frame_arrays(part)
        assert set(range(last_seq + 1)) <= set(seq.tolist())
        assert values.shape[1] > 0
    # the .rrd has no footer but its chunks up to the last trial end are readable
    trial_rows = defaultdict(int)
    with pytest.warns(Warning, match="no footer"):  # a killed writer leaves no footer
        reader = RrdReader(str(crashed / "session.rrd"))
    for c in reader.stream().to_chunks():
        if not c.is_static:
            trial_rows[c.entity_path] += c.num_rows
    assert trial_rows["/protocol/trial"] >= 6  # start and end of trials 1..3
    assert trial_rows["/skin/torso/taxels"] >= last_seq + 1


def test_resume_writes_a_continuation_segment_and_the_reader_reads_all_segments(crashed, tmp_path):
    folder = tmp_path / "session"
    import shutil

    shutil.copytree(crashed, folder)
    with pytest.raises(RecordingError, match="already holds session crash-test"):
        SessionRecorder(folder, {}, parts=PARTS)
    rec = SessionRecorder(folder, {"resumed_by": "test"}, parts=PARTS, resume=True)
    assert rec.segment == 1 and rec.session_id == "crash-test"
    t0 = 1000.0
    # two more trials, numbered on, later on the source clock
    for e in demo_session(n_trials=2, parts=PARTS, seed=4):
        if isinstance(e, (TrialStart, TrialEnd)):
            e = type(e)(**{**e.__dict__, "trial": e.trial + 3})
        if hasattr(e, "t") and not isinstance(e, SessionEnd):
            try:
                e = type(e)(**{**e.__dict__, "t": e.t + t0})
            except TypeError:
                pass
        if type(e).__name__ in ("SessionStart", "SessionEnd", "Contact", "PosteriorUpdate", "Decision"):
            continue
        rec.record(e)
    rec.close()
    assert (folder / "session.resume-1.rrd").exists() and (folder / "session.resume-1.mcap").exists()
    r = SessionReader(folder)
    assert r.status == "completed"
    assert [p.name for p in r.segments] == ["session.mcap", "session.resume-1.mcap"]
    meta = json.loads((folder / "session.json").read_text())
    assert [s["status"] for s in meta["segments"]] == ["interrupted", "completed"]
    assert meta["segments"][1]["resumed_from"].startswith("session interrupted: 3 trials in the journal")
    notes = [e for e in r.events(kinds="OperatorNote")]  # the log line is in /log, not a note
    assert all("resumed as segment" not in n.text for n in notes)
    assert meta["participant"] == "P-demo" and meta["resumed_by"] == "test"  # demo SessionStart metadata
    assert [(t["trial"], t["segment"]) for t in r.trials()] == [(1, 0), (2, 0), (3, 0), (4, 1), (5, 1)]
    assert [e.trial for e in r.events(kinds="TrialEnd")] == [1, 2, 3, 4, 5]
    starts = [e.trial for e in r.events(kinds="TrialStart")]
    # trial 4 was cut in segment 0 (its start is only there if its chunk was closed) and redone in segment 1
    assert starts in ([1, 2, 3, 4, 5], [1, 2, 3, 4, 4, 5])
    later = [f.t for f in r.frames(start=t0)]
    assert later and min(later) >= t0
    # both .rrd segments belong to one recording (the viewer merges them)
    ids = {RrdReader(str(p)).recordings()[0].recording_id for p in r.rrd_segments}
    assert ids == {"crash-test"}
    assert np.isfinite(r.recovery.segments[1].t_last)
