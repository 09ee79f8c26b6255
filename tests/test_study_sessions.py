"""Issue 23 item 4: sessions allocated in one study at the same moment. Each placement runs on its
own thread, all released together by a barrier; the study lock (flock on separate open files, as
two processes would hold it) must give each a distinct ``ses-NN``, a distinct id and one
participants.tsv row per participant. Real files read back."""

from __future__ import annotations

import threading

from sessions.session.ids import new_session_id
from sessions.session.study_folder import load_study
from sessions.session.study_init import init_study
from sessions.session.study_participants import read_participants_tsv
from sessions.session.study_sessions import place_session
from tests.fixtures.cli import HANG_S, PATIENCE_S

N = 6


def _at_once(fn, n=N):
    barrier, out, errors = threading.Barrier(n), [None] * n, []

    def work(i):
        barrier.wait(timeout=PATIENCE_S)
        try:
            out[i] = fn(i)
        except Exception as e:  # reported below, with the thread's index
            errors.append((i, e))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=HANG_S)
    assert not errors, errors
    return out


def test_one_participant_placed_n_times_at_once_gets_n_sessions_and_ids(tmp_path):
    root = init_study(tmp_path / "s", "pilot", {"trials_per_touch": 1})
    placements = _at_once(lambda i: place_session(root, "P01"))
    labels = sorted(p.session for p in placements)
    assert labels == [f"{k:02d}" for k in range(1, N + 1)]
    assert sorted(d.name for d in (root / "sub-P01").iterdir()) == [f"ses-{k:02d}" for k in range(1, N + 1)]
    ids = {new_session_id("P01", f"-ses{p.session}") for p in placements}  # as run --study names them
    assert len(ids) == N
    rows = read_participants_tsv(root / "participants.tsv")
    assert [(r.label, r.counterbalance_index) for r in rows] == [("P01", 0)]
    assert {p.participant.counterbalance_index for p in placements} == {0}


def test_new_participants_enrolled_at_once_get_distinct_indices(tmp_path):
    root = init_study(tmp_path / "s", "pilot", {"trials_per_touch": 1, "order": "counterbalanced"})
    placements = _at_once(lambda i: place_session(root, f"P{i:02d}"))
    assert sorted(p.participant.counterbalance_index for p in placements) == list(range(N))
    study = load_study(root)
    assert {label: p.counterbalance_index for label, p in study.participants.items()} == {
        p.participant.label: p.participant.counterbalance_index for p in placements
    }
