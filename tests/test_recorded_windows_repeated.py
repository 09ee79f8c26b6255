"""``run --source recorded:<labelled recording>`` runs the live protocol on the recording's own order
(issue 21): a labelled window gives as many trials as decisions it holds; after a decision the
next trial of the window begins at its next contact, and the window's last, undecided trial ends
with the window (``ran_out_of_recording``). The session's records agree (journal, MCAP trial
starts and ends, session.json), and replay / audit / export / a rerun over the folder read it.
``--trials-per-window one`` keeps one trial per window."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.fixtures.cli import cli, journal
from tests.test_recorded_labelled_runs import one_recording_per_class, run_over


@pytest.fixture(scope="module")
def per_class(tmp_path_factory) -> Path:
    """Four classes, one labelled window each (one recording per class, its touches in a row)."""
    return one_recording_per_class(tmp_path_factory.mktemp("repeat") / "perclass.npz", touches_per_class=5)


@pytest.fixture(scope="module")
def session(per_class, tmp_path_factory) -> Path:
    """A run at 0.3 over the recording (default: each window repeated until it ends)."""
    folder = run_over(per_class, tmp_path_factory.mktemp("repeat_run"), "--threshold", 0.3)
    assert json.loads((folder / "session.json").read_text())["status"] == "completed"
    return folder


def _windows(folder: Path) -> tuple[dict, list[tuple[float, float]], dict[int, int]]:
    from sessions.sources.base import window_of, window_rows

    meta = json.loads((folder / "session.json").read_text())
    windows = window_rows(meta)
    return meta, windows, window_of(windows, journal(folder))


def test_each_window_gives_a_trial_per_decision(session):
    meta, windows, of = _windows(session)
    rows = journal(session)
    assert meta["trials_per_window"] == "until-window-ends" and meta["labelled_trials"] is True
    assert len(windows) == 4  # one window per class at one threshold
    assert [r["trial"] for r in rows] == list(range(1, len(rows) + 1))  # numbered on, in time order
    assert [r["t_start"] for r in rows] == sorted(r["t_start"] for r in rows)
    assert set(of) == {r["trial"] for r in rows}
    per_window = [[r for r in rows if of[r["trial"]] == w] for w in range(len(windows))]
    assert all(per_window), "every window starts a trial"
    assert len(rows) > len(windows) and max(len(ts) for ts in per_window) >= 3, [len(ts) for ts in per_window]
    for w, trials in enumerate(per_window):
        a, b = windows[w]
        assert len({r["instructed"] for r in trials}) == 1  # the window's label
        for prev, r in zip(trials, trials[1:]):
            # the next trial begins only after one ended at a contact (decided, or the contact cap) ...
            assert not prev["forced"] or prev["contacts_used"] == meta["protocol"]["max_contacts"]
            # ... at its next contact, begun after that ending; the window's contacts are used in order
            assert r["t_start"] > prev["t"] and r["contacts"], r
            assert r["contacts"][0]["t_start"] == r["t_start"]
        for r in trials:
            assert a <= r["t_start"] <= b
            assert all(c["t_start"] >= r["t_start"] and c["t_end"] <= b for c in r["contacts"])
        last = trials[-1]  # decided, or ended undecided with the window
        assert not last["forced"] or last["t"] > b
    # the last window is repeated too: the run goes on to its end (not stopping at its first decision)
    assert len(per_window[-1]) >= 2 and meta["last_t"] > windows[-1][1]
    # the outcome counts the trials the windows gave
    assert meta["n_trials"] is None and meta["trials_completed"] == len(rows)


def test_the_session_files_agree(session):
    from recorder import SessionReader

    rows = journal(session)
    reader = SessionReader(session)
    rec = reader.reconcile()
    assert rec.journal_trials == rec.mcap_trials == rec.recorded_trials == len(rows)
    assert rec.missing_in_mcap == [] and rec.recovered == []
    ends = list(reader.events(kinds=["TrialEnd"]))
    starts = list(reader.events(kinds=["TrialStart"]))
    assert [(e.trial, e.instructed, e.decided, e.forced, e.contacts_used) for e in ends] == [
        (r["trial"], r["instructed"], r["decided"], r["forced"], r["contacts_used"]) for r in rows
    ]
    assert [(e.trial, e.t, e.seq) for e in starts] == [(r["trial"], r["t_start"], r["seq_start"]) for r in rows]
    assert len(list(session.glob("*.rrd"))) == 1


def test_replay_audit_export_and_a_rerun_read_it(session, tmp_path):
    rows = journal(session)
    # replay at the recorded threshold: every trial ends as recorded; higher, the rest of its window
    r = cli("replay", session, "--threshold", 0.3, "--threshold", 0.99, "--out", tmp_path / "r")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert rep["at_recorded_threshold"] == {"trials": len(rows), "same_outcome": len(rows)}
    assert "evidence_exhausted" not in rep["ended_by"]["0.99"], rep["ended_by"]
    # audit: a trial undecided at its window's end ran out of recording, not a cap
    r = cli("audit", session, "--json", "--no-rrd", "--quiet")
    assert r.returncode == 0, r.stderr
    audit = json.loads(r.stdout)
    assert audit["trials_total"] == len(rows)
    forced = [t for t in audit["trials"] if t["kind"] == "forced"]
    assert {c["code"] for t in forced for c in t["causes"]} <= {"ran_out_of_recording"}
    r = cli("export", session, "--out", tmp_path / "e")
    assert r.returncode == 0, r.stderr
    assert f"{len(rows)} trials" in r.stdout + r.stderr
    # a run over the folder: the same windows again (its own default), the same trials
    again = journal(run_over(session, tmp_path / "again"))
    keys = ("trial", "instructed", "threshold", "decided", "forced", "contacts_used", "t_start", "t")
    assert [{k: x[k] for k in keys} for x in again] == [{k: x[k] for k in keys} for x in rows]
    # resume: a completed run over a recording has nothing to continue
    r = cli("resume", session)
    assert r.returncode == 2 and "already completed" in r.stderr


def test_one_trial_per_window_on_request(per_class, tmp_path):
    folder = run_over(per_class, tmp_path, "--threshold", 0.3, "--trials-per-window", "one")
    meta = json.loads((folder / "session.json").read_text())
    assert meta["trials_per_window"] == "one" and meta["n_trials"] == 4
    assert [w[0] for w in meta["labelled_windows"]] == [x["trial"] for x in journal(folder)] == [1, 2, 3, 4]


def test_labelled_windows_of_a_repeated_run():
    from sessions.sources.base import labelled_windows

    trials = [{"trial": 1, "t_start": 0.5}, {"trial": 2, "t_start": 1.7}, {"trial": 3, "t_start": 4.0}]
    rows = [[1, 0.5, 2.0], [2, 4.0, 6.0]]
    # one trial per window: the rows are the trials' own
    assert labelled_windows({"labelled_windows": rows}) == {1: 2.0, 2: 6.0}
    # repeated: a trial's window is the last one begun at or before its start
    meta = {"labelled_windows": rows, "trials_per_window": "until-window-ends"}
    assert labelled_windows(meta, trials) == {1: 2.0, 2: 2.0, 3: 6.0}
    assert labelled_windows(meta) == {}


def test_a_trial_ended_at_the_contact_cap_is_followed_by_the_next(per_class, tmp_path):
    # one contact a trial: each trial ends at its first contact (decided, or forced at the cap), so
    # every contact of a window begun after the previous trial's end is a trial of its own
    folder = run_over(per_class, tmp_path, "--threshold", 0.99, "--max-contacts", 1)
    rows = journal(folder)
    _meta, windows, of = _windows(folder)
    assert any(r["forced"] and r["contacts_used"] == 1 for r in rows)  # the cap, not the window
    for w in range(len(windows)):
        trials = [r for r in rows if of[r["trial"]] == w]
        assert all(r["contacts_used"] == 1 for r in trials[:-1]) and trials[-1]["contacts_used"] <= 1
        assert len(trials) >= 2
    # every contact the recording held inside a window (one part: each begins after the one before
    # ended) is some trial's, in order: none skipped between two trials
    from recorder import SessionReader

    contacts = list(SessionReader(folder).events(kinds=["Contact"]))
    first = [min(r["t_start"] for r in rows if of[r["trial"]] == w) for w in range(len(windows))]
    inside = [c.index for c in contacts if any(t0 <= c.t_start and c.t_end <= b for t0, (_a, b) in zip(first, windows))]
    assert [c["index"] for r in rows for c in r["contacts"]] == inside
