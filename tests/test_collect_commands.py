"""What the analysis commands do with a collection folder (``touch-emotion collect``: nothing decided),
as real subprocesses on real folders: ``export`` summarises what was collected, ``replay`` and
``run --source recorded:`` decide the collected touches, ``audit`` / ``review --first-flagged`` refuse
in one line; the session kind is one field (``session.json`` ``"kind"``), old folders still read."""

import csv
import json
import shutil
from pathlib import Path

import pytest

from perception.constants import TOUCH_CLASSES
from tests.fixtures.cli import cli, journal

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--parts", "left_upper_arm", "--quiet", "--json"]


def one_line_error(r, pattern):
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("touch-emotion: error:") and pattern in lines[0], r.stderr


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    out = {}
    for name, args in (
        ("collect", ["collect", "--trials-per-touch", 2, "--seed", 3]),
        ("run", ["run", "--trials-per-touch", 1, "--threshold", 0.5, "--seed", 4]),
    ):
        r = cli(*args, *SMALL, "--out", root / name)
        assert r.returncode == 0, r.stderr
        out[name] = Path(json.loads(r.stdout)["session_dir"])
    return out


def test_audit_and_flagged_review_of_a_collection_refuse_in_one_line(folders):
    c = folders["collect"]
    one_line_error(cli("audit", c), "is a collection session (labelled touches, nothing decided): nothing to audit")
    assert not (c / "audit.rrd").exists()
    for extra in (["--first-flagged"], ["--audit"]):
        one_line_error(cli("review", c, *extra, "--screenshot", c.parent / "x.png"), "nothing is flagged or audited")
    assert not (c.parent / "x.png").exists()


def test_export_of_a_collection_summarises_what_was_collected(folders, tmp_path):
    c = folders["collect"]
    r = cli("export", c, "--out", tmp_path / "e", "--format", "csv,json,md")
    assert r.returncode == 0, r.stderr
    assert "touches (collection session)" in r.stdout
    folder = next(p for p in (tmp_path / "e").iterdir() if p.is_dir())
    assert not (folder / "accuracy.csv").exists()  # nothing was decided: no accuracy
    rows = {x["class"]: x for x in csv.DictReader((folder / "collection.csv").open())}
    trials = journal(c)
    assert list(rows) == list(TOUCH_CLASSES) + ["all"]
    for cls in TOUCH_CLASSES:
        mine = [t for t in trials if t["instructed"] == cls]
        contacts = [k for t in mine for k in t["contacts"]]
        assert int(rows[cls]["touches"]) == len(mine) == 2
        assert int(rows[cls]["contacts"]) == len(contacts)
        assert float(rows[cls]["pressure_min"]) == pytest.approx(min(k["pressure"] for k in contacts))
        assert float(rows[cls]["duration_max"]) == pytest.approx(max(k["duration"] for k in contacts))
        assert float(rows[cls]["window_s_max"]) == pytest.approx(max(t["t"] - t["t_start"] for t in mine))
    assert int(rows["all"]["touches"]) == len(trials)
    touches = list(csv.DictReader((folder / "touches.csv").open()))
    assert [(int(t["trial"]), t["instructed"], int(t["contacts"])) for t in touches] == [
        (t["trial"], t["instructed"], len(t["contacts"])) for t in trials
    ]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["kind"] == "collect" and "accuracy" not in summary
    assert "no accuracy here" in (folder / "report.md").read_text()


def test_export_of_runs_and_collections_pools_them_apart(folders, tmp_path):
    # two copies of each (a second participant's folder, as far as export is concerned)
    c2 = shutil.copytree(folders["collect"], tmp_path / "c2")
    r2 = shutil.copytree(folders["run"], tmp_path / "r2")
    r = cli(
        "export",
        folders["collect"],
        folders["run"],
        c2,
        r2,
        "--out",
        tmp_path / "e",
        "--no-plots",
        "--format",
        "csv,json,parquet",
    )
    assert r.returncode == 0, r.stderr
    e = tmp_path / "e"
    manifest = json.loads((e / "manifest.json").read_text())
    assert sorted(s["kind"] for s in manifest["sessions"]) == ["collect", "collect", "run", "run"]
    pooled = json.loads((e / "pooled" / "summary.json").read_text())
    n_run = len(journal(folders["run"]))
    assert pooled["counts"]["trials"] == 2 * n_run  # the collections' undecided touches are not in the accuracy
    assert {s["kind"] for s in pooled["sessions"]} == {"run"}
    rows = {x["class"]: x for x in csv.DictReader((e / "pooled-collection" / "collection.csv").open())}
    assert int(rows["all"]["touches"]) == 2 * len(journal(folders["collect"]))
    # the Parquet trial data set holds the runs' trials only
    import pyarrow.parquet as pq

    assert pq.read_table(e / "parquet" / "trials").num_rows == 2 * n_run


def test_replay_of_a_collection_decides_its_touches_as_a_run_over_it_does(folders, tmp_path):
    c = folders["collect"]
    r = cli("replay", c, "--out", tmp_path / "rep")
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "rep" / "replay.json").read_text())
    n = len(journal(c))
    assert m["kind"] == "collect" and m["thresholds"] == [0.3, 0.9] and m["replayed_trials"] == 2 * n
    assert all(row["recorded_accuracy"] is None and row["replayed_accuracy"] is not None for row in m["accuracy"])
    assert "what-if only, no recorded accuracy" in r.stdout
    replayed = {x["trial"]: x["decided"] for x in journal(tmp_path / "rep") if x["threshold"] == 0.3}
    assert len(replayed) == n and any(d is not None for d in replayed.values())
    # the same touches decided live: run over the collection (each labelled window a trial)
    r = cli("run", "--source", f"recorded:{c}", "--threshold", 0.3, "--quiet", "--json", "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    folder = Path(out["session_dir"])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["kind"] == "run" and meta["protocol"]["name"] == "robot" and out["accuracy"]["0.3"] is not None
    live = {x["trial"]: x["decided"] for x in journal(folder)}
    assert live == replayed


def test_the_session_kind_is_one_field_and_old_folders_still_read(folders, tmp_path):
    from perception.errors import RecordingError
    from recorder.folder import session_kind
    from sessions.session.protocol import Protocol

    assert session_kind({}) == "run" and session_kind({"protocol": {"name": "robot"}}) == "run"
    assert session_kind({"protocol": {"name": "collect"}}) == "collect"  # a folder written before the field
    assert session_kind({"kind": "collect", "protocol": {"name": "robot"}}) == "collect"  # the field decides
    with pytest.raises(RecordingError, match="unknown session kind 'calibrate'"):
        session_kind({"kind": "calibrate"})
    meta = json.loads((folders["collect"] / "session.json").read_text())
    assert meta["kind"] == "collect" and not Protocol.from_session(meta).decides
    assert Protocol.from_session(json.loads((folders["run"] / "session.json").read_text())).decides
    # an old-shape collection folder (no "kind"): still a collection to every command
    old = Path(shutil.copytree(folders["collect"], tmp_path / "old"))
    meta.pop("kind")
    (old / "session.json").write_text(json.dumps(meta))
    one_line_error(cli("audit", old), "is a collection session")
    r = cli("export", old, "--out", tmp_path / "e", "--format", "json")
    assert r.returncode == 0, r.stderr
    assert json.loads(next((tmp_path / "e").glob("*/summary.json")).read_text())["kind"] == "collect"
    # a kind this version does not know: one line, not a guess
    meta["kind"] = "calibrate"
    (old / "session.json").write_text(json.dumps(meta))
    one_line_error(cli("audit", old), "unknown session kind 'calibrate'")


def test_every_from_flag_adds_its_paths_and_a_path_given_twice_is_refused(folders, tmp_path):
    from sessions.cli import build_parser

    for cmd, extra in (("train", ["--out", "m.json"]), ("evaluate", []), ("fit-participant", ["--out", "p.json"])):
        args = build_parser().parse_args([cmd, "--from", "A", "B", "--from", "C", *extra])
        assert (args.paths if cmd == "fit-participant" else args.sources) == ["A", "B", "C"], cmd
    c = folders["collect"]
    one_line_error(
        cli("train", "--from", c, "--from", c.parent / ".." / c.parent.name / c.name, "--out", tmp_path / "m.json"),
        "twice",
    )
    one_line_error(cli("fit-participant", "--from", c.parent, "--from", c, "--out", tmp_path / "p.json"), "twice")
    assert not (tmp_path / "m.json").exists() and not (tmp_path / "p.json").exists()
