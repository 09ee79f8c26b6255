"""Export of recorded sessions: numbers equal the journal, formats, parallel, interrupted, bad input.

Sessions are recorded in the test by ``touch-emotion run`` (small protocol, simulated participant).
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from perception.constants import PAPER_ROBOT_ACCURACY, TOUCH_CLASSES
from fixtures.constructed_sessions import recorded_session
from tests.fixtures.cli import HANG_S, cli, journal, start, wait_for_trials

CLASSES = list(TOUCH_CLASSES)


@pytest.fixture(scope="module")
def session_b(tmp_path_factory) -> Path:
    return recorded_session(tmp_path_factory.getbasetemp() / "te-sessions", name="small-b", seed=11, participant="p09")


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Closed-form Wilson score interval, written out independently of the code under test."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def expected_from_journal(rows: list[dict]) -> dict:
    """Per threshold: trials, correct, forced, confusion counts, mean contacts/seconds of decided trials."""
    out = {}
    for th in sorted({r["threshold"] for r in rows}):
        rs = [r for r in rows if r["threshold"] == th and r["instructed"] is not None]
        conf = {(i, d): 0 for i in CLASSES for d in CLASSES + ["undecided"]}
        for r in rs:
            conf[(r["instructed"], "undecided" if r["forced"] else r["decided"])] += 1
        dec = [r for r in rs if not r["forced"]]
        out[th] = {
            "trials": len(rs),
            "correct": sum(1 for r in rs if not r["forced"] and r["decided"] == r["instructed"]),
            "forced": sum(1 for r in rs if r["forced"]),
            "confusion": conf,
            "contacts_mean": sum(r["contacts_used"] for r in dec) / len(dec) if dec else None,
            "seconds_mean": sum(r["t"] - r["t_start"] for r in dec) / len(dec) if dec else None,
        }
    return out


def test_exported_numbers_equal_the_journal(small_session, tmp_path):
    out = tmp_path / "out"
    r = cli("export", str(small_session), "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = journal(small_session)
    exp = expected_from_journal(rows)
    assert any(e["forced"] for e in exp.values()), "the small protocol should produce forced trials"
    assert any(e["correct"] < e["trials"] - e["forced"] for e in exp.values()), "and misclassified ones"
    folder = out / json.loads((out / "manifest.json").read_text())["sessions"][0]["folder"]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["counts"]["trials"] == len(rows)

    acc = {row["threshold"]: row for row in summary["accuracy"]}
    with open(folder / "accuracy.csv", newline="") as f:
        acc_csv = {float(row["threshold"]): row for row in csv.DictReader(f)}
    for th, e in exp.items():
        a = acc[th]
        assert (a["trials"], a["correct"], a["forced"]) == (e["trials"], e["correct"], e["forced"])
        assert a["accuracy"] == pytest.approx(e["correct"] / e["trials"])
        lo, hi = wilson(e["correct"], e["trials"])
        assert (a["ci_low"], a["ci_high"]) == pytest.approx((lo, hi), abs=1e-9)
        assert a["paper_accuracy"] == PAPER_ROBOT_ACCURACY.get(th)
        assert int(acc_csv[th]["correct"]) == e["correct"]
        assert float(acc_csv[th]["accuracy"]) == pytest.approx(e["correct"] / e["trials"])
        m = summary["confusion_matrices"][f"{th:g}"]
        for i, ins in enumerate(CLASSES):
            for j, dec in enumerate(CLASSES + ["undecided"]):
                assert m["counts"][i][j] == e["confusion"][(ins, dec)], (th, ins, dec)
        allrow = next(d for d in summary["decision_time"] if d["threshold"] == th and d["class"] == "all")
        assert allrow["contacts_mean"] == pytest.approx(e["contacts_mean"])
        assert allrow["seconds_mean"] == pytest.approx(e["seconds_mean"])
        for pc in (p for p in summary["per_class"] if p["threshold"] == th):
            tp = e["confusion"][(pc["class"], pc["class"])]
            n_ins = sum(v for (i, _), v in e["confusion"].items() if i == pc["class"])
            n_dec = sum(v for (_, d), v in e["confusion"].items() if d == pc["class"])
            assert pc["recall"] == (pytest.approx(tp / n_ins) if n_ins else None)
            assert pc["precision"] == (pytest.approx(tp / n_dec) if n_dec else None)
    with open(folder / "confusion.csv", newline="") as f:
        long = list(csv.DictReader(f))
    assert sum(int(x["count"]) for x in long) == sum(e["trials"] for e in exp.values())
    # the paper's figures are beside ours in the Markdown report
    md = (folder / "report.md").read_text()
    assert "70.0 %" in md and "89.5 %" in md

    import pyarrow.dataset as ds

    trials = ds.dataset(out / "parquet" / "trials").to_table()
    contacts = ds.dataset(out / "parquet" / "contacts").to_table()
    assert trials.num_rows == len(rows)
    assert sorted(trials.column("trial").to_pylist()) == sorted(r["trial"] for r in rows)
    assert sum(trials.column("correct").to_pylist()) == sum(e["correct"] for e in exp.values())
    assert contacts.num_rows == sum(len(r["contacts"]) for r in rows)
    assert contacts.column("pressure").to_pylist() == [c["pressure"] for r in rows for c in r["contacts"]]


def test_parallel_pooled_export_equals_serial(small_session, session_b, tmp_path):
    from sessions.analysis.export import export_sessions
    from sessions.analysis.parallel import Engine

    par = export_sessions([small_session, session_b], tmp_path / "par", engine=Engine(jobs=2), formats=("json", "csv"))
    ser = export_sessions([small_session, session_b], tmp_path / "ser", formats=("json", "csv"))
    assert par["workers"] == 2 and ser["workers"] == 1
    assert par["engine"]["backend"] == "loky" and ser["engine"]["backend"] == "serial"
    a = json.loads((tmp_path / "par" / "pooled" / "summary.json").read_text())
    b = json.loads((tmp_path / "ser" / "pooled" / "summary.json").read_text())
    a.pop("sessions"), b.pop("sessions")
    # the two exports ran at different moments; everything else in the provenance must agree
    assert a["provenance"].pop("exported on") and b["provenance"].pop("exported on")
    assert a == b
    rows = journal(small_session) + journal(session_b)
    assert a["counts"]["trials"] == len(rows)
    parts = {p["participant"] for p in a["participants"]}
    assert parts == {"p08", "p09"}
    # exporting one session into the same folder leaves only its rows in the Parquet data set
    import pyarrow.dataset as ds

    export_sessions([session_b], tmp_path / "par", formats=("parquet",))
    ids = set(ds.dataset(tmp_path / "par" / "parquet" / "trials").to_table().column("session_id").to_pylist())
    assert ids == {journal(session_b)[0]["session_id"]}


def _kill_mid_session(parent: Path) -> Path:
    """Start a real-time session, SIGKILL it once a trial is journalled; returns its folder."""
    proc = start(
        "run",
        "--out",
        parent,
        "--quiet",
        "--seed",
        2,
        "--participant",
        "p10",
        "--trials-per-touch",
        2,
        "--pace",
        "realtime",
        "--pause",
        0.2,
        "--parts",
        "left_forearm",
        stdout=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        return wait_for_trials(parent, 1, proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def test_interrupted_session_is_exported_with_what_it_holds(tmp_path):
    d = _kill_mid_session(tmp_path / "rec")
    n = len(journal(d))
    assert 1 <= n < 16
    out = tmp_path / "out"
    r = cli("export", str(d), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "INTERRUPTED" in r.stdout
    man = json.loads((out / "manifest.json").read_text())
    s = man["sessions"][0]
    assert (s["status"], s["complete"], s["trials_in_journal"]) == ("interrupted", False, n)
    folder = out / s["folder"]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["sessions"][0]["status"] == "interrupted"
    assert summary["counts"]["trials"] == n
    assert "was interrupted" in (folder / "report.md").read_text()
    assert "was interrupted" in (folder / "report.html").read_text()

    # resumed: two segments (the first cut by the kill); export and replay read both
    r = cli("resume", str(d), "--pace", "fast", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (d / "session.resume-1.mcap").is_file()
    rows = journal(d)
    assert {x["segment"] for x in rows} == {0, 1}
    out2 = tmp_path / "out2"
    assert cli("export", str(d), "--out", str(out2), "--format", "json").returncode == 0
    s2 = json.loads((out2 / "manifest.json").read_text())["sessions"][0]
    assert (s2["status"], s2["complete"], s2["trials_in_journal"]) == ("completed", True, len(rows))
    r = cli("replay", str(d), "--out", str(tmp_path / "replay"), "--format", "json")
    assert r.returncode == 0, r.stderr
    same = json.loads((tmp_path / "replay" / "replay.json").read_text())["at_recorded_threshold"]
    assert same == {"trials": len(rows), "same_outcome": len(rows)}


def test_bad_folders_give_one_line_errors(tmp_path, small_session):
    empty = tmp_path / "empty"
    empty.mkdir()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("hello")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = {
        str(tmp_path / "missing"): "no such session folder",
        str(empty): "empty folder",
        str(foreign): "not a touch-emotion session folder",
        str(a_file): "not a session folder",
    }
    for path, words in cases.items():
        r = cli("export", path, "--out", str(tmp_path / "o"))
        assert r.returncode == 2, (path, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in r.stderr, r.stderr
    r = cli("export", str(small_session), "--out", str(small_session / "inside"))
    assert r.returncode == 2 and "inside the session folder" in r.stderr
    r = cli("export", str(small_session), str(small_session), "--format", "pdf", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "argument --format: unknown format(s) pdf" in r.stderr


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


CHECKER = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push((e.message || '') + ' ' + ((e.target && (e.target.src || e.target.href)) || '').slice(0, 40));
}, true);
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var out = {images: imgs.length, errors: window.__errors,
             ok: imgs.filter(function (i) { return i.complete && i.naturalWidth > 0 && i.naturalHeight > 0; }).length,
             sizes: imgs.map(function (i) { return [i.naturalWidth, i.naturalHeight]; })};
  var pre = document.createElement('pre'); pre.id = '__check'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def test_html_report_opens_in_headless_chromium_with_its_images(small_session, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("chromium not installed (Debian: apt-get update && apt-get install -y chromium)")
    out = tmp_path / "out"
    assert cli("export", str(small_session), "--out", str(out), "--format", "html").returncode == 0
    folder = out / json.loads((out / "manifest.json").read_text())["sessions"][0]["folder"]
    page = (folder / "report.html").read_text()
    assert "http://" not in page and "https://" not in page, "the report must be self-contained"
    n_img = page.count("<img ")
    assert n_img >= 4
    probe = tmp_path / "probe.html"  # the report with a checker script injected at the top of <head>
    probe.write_text(page.replace("<head>", "<head>" + CHECKER, 1))
    r = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'chrome'}",
            "--virtual-time-budget=10000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert r.returncode == 0, r.stderr[-1000:]
    marker = '<pre id="__check">'
    assert marker in r.stdout, r.stdout[-500:]
    result = json.loads(r.stdout.split(marker, 1)[1].split("</pre>", 1)[0].replace("&quot;", '"'))
    assert result["errors"] == []
    assert result["images"] == n_img and result["ok"] == n_img, result
    assert all(w >= 200 and h >= 150 for w, h in result["sizes"])
