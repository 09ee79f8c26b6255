"""Calibrating to the lab's own robot: train --from, evaluate --from, run over a labelled recording."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from perception.model import TouchModel

ROOT = Path(__file__).resolve().parents[1]
EPI = Path("/work/shared/data/epi-touch")
if not (EPI / "training_data_x.csv").exists():
    EPI = ROOT.parent / "shared" / "data" / "epi-touch"
needs_epi = pytest.mark.skipif(not (EPI / "training_data_x.csv").exists(), reason="no Epi touch data in ../shared/data")


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "sessions", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def journal(folder):
    return [json.loads(line) for line in (Path(folder) / "trials.jsonl").read_text().splitlines() if line.strip()]


def outcome(r):
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("sessions")
    r = cli("run", "--trials-per-touch", 3, "--threshold", "0.9", "--seed", 5, "--parts", "left_upper_arm",
            "--quiet", "--json", "--out", out)
    return Path(outcome(r)["session_dir"])


def test_train_from_a_session_folder_records_provenance_and_sensation(session, tmp_path):
    model_path = tmp_path / "m.json"
    r = cli("train", "--from", session, "--out", model_path, "--json")
    summary = outcome(r)
    assert summary["segmentation"]["labelled_touches"] == 12
    m = TouchModel.load(model_path)
    assert m.sensation is not None and m.sensation.rate_hz == 50.0
    src = m.provenance["sources"][0]
    assert src["name"] == session.name and len(src["sha256"]) == 64 and src["kind"] == "session"
    assert set(m.provenance["per_class"]) == {"hard", "soft", "caress", "pinch"}
    assert m.provenance["software"]["touch-emotion"]
    # the contacts are the ones the live session found: same features as its journal
    recorded = sorted((c["pressure"], c["duration"]) for row in journal(session) for c in row["contacts"])
    assert int(m.counts_.sum()) == len(recorded)
    assert "contacts per labelled touch" not in r.stderr  # no warning on a clean session


def test_replay_of_a_labelled_session_follows_its_trials_and_reproduces_decisions(session, tmp_path):
    # replayed with the model it was recorded with: every trial ends as recorded
    r = cli("run", "--source", f"recorded:{session}", "--quiet", "--json", "--out", tmp_path / "a")
    rep = outcome(r)
    assert rep["scored"] and rep["trials"] == 12
    key = lambda row: (row["trial"], row["instructed"], row["decided"], row["contacts_used"], row["confidence"])  # noqa: E731
    assert [key(x) for x in journal(rep["session_dir"])] == [key(x) for x in journal(session)]
    # trained on the session, then used live and replayed with that model: the replay reproduces it
    model = tmp_path / "m.json"
    outcome(cli("train", "--from", session, "--out", model, "--json"))
    live = outcome(cli("run", "--trials-per-touch", 2, "--threshold", "0.9", "--seed", 8, "--parts", "left_upper_arm",
                       "--model", model, "--quiet", "--json", "--out", tmp_path / "b"))
    again = outcome(cli("run", "--source", f"recorded:{live['session_dir']}", "--model", model, "--quiet", "--json",
                        "--out", tmp_path / "c"))
    assert [key(x) for x in journal(again["session_dir"])] == [key(x) for x in journal(live["session_dir"])]
    # the instructed touch of every replayed trial is the recorded one, whatever the model decides
    other = outcome(cli("run", "--source", f"recorded:{session}", "--model", model, "--quiet", "--json",
                        "--out", tmp_path / "d"))
    assert [x["instructed"] for x in journal(other["session_dir"])] == [x["instructed"] for x in journal(session)]


def test_unlabelled_recording_runs_unscored_without_paper_or_resume_hint(tmp_path):
    from sessions.sources.import_format import make_recording, save_npz

    v = np.zeros((400, 768), np.float32)
    v[50:80, 100:104] = 120.0
    rec = make_recording(v, np.arange(400) / 50.0, part="left_upper_arm")
    path = save_npz(rec, tmp_path / "unlabelled.npz")
    r = cli("run", "--source", f"recorded:{path}", "--quiet", "--out", tmp_path / "o", "--trials-per-touch", 1,
            "--threshold", "0.9")
    assert "paper" not in r.stdout and "unscored" in r.stdout
    assert "resume with" not in r.stderr and "Traceback" not in r.stderr
