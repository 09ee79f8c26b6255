"""Reports a colleague can trust: provenance on every report and Parquet file, percentage points
labelled, every trial listed with the flagged ones highlighted and explained, the replay's what-if
accuracy beside the recorded one."""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.fixtures.cli import cli


@pytest.fixture(scope="module")
def exported(session_with_mistakes, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export")
    r = cli("export", str(session_with_mistakes), "--out", str(out), "--no-plots")
    assert r.returncode == 0, r.stderr
    return out


class _Rows(HTMLParser):
    """Table rows of an HTML page as (row class, cell texts)."""

    def __init__(self):
        super().__init__()
        self.rows: list[tuple[str, list[str]]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self.rows.append((dict(attrs).get("class", ""), []))
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1][1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def test_the_report_says_the_data_are_simulated_and_where_they_come_from(session_with_mistakes, exported):
    meta = json.loads((session_with_mistakes / "session.json").read_text())
    html = next(exported.glob("*/report.html")).read_text()
    md = next(exported.glob("*/report.md")).read_text()
    for text in (html, md):
        assert "SIMULATED DATA" in text
        assert meta["model"]["sha256"] in text and meta["participant"] in text
    assert "| seed | 5 |" in md  # the fixture's --seed 5
    p = _Rows()
    p.feed(html)
    assert ("", ["seed", "5"]) in p.rows and ("", ["data", "simulated"]) in p.rows
    # the difference from the paper is in percentage points, labelled so
    assert "ours − paper (pp)" in html and re.search(r"[+-]\d+\.\d pp", html)
    assert "difference_vs_paper" not in html  # human headers, not snake_case
    summary = json.loads(next(exported.glob("*/summary.json")).read_text())
    assert summary["provenance"]["data"] == ["simulated"]
    # one convention for proportions: fractions 0..1 everywhere in the data
    m = next(iter(summary["confusion_matrices"].values()))
    assert all(0.0 <= v <= 1.0 for row in m["fraction"] for v in row if v is not None)


def test_every_trial_is_listed_with_the_flagged_ones_highlighted_and_explained(session_with_mistakes, exported):
    from sessions.analysis.reports.stats import is_flagged

    journal = [json.loads(l) for l in (session_with_mistakes / "trials.jsonl").read_text().splitlines() if l.strip()]
    flagged = {r["trial"]: is_flagged(r) for r in journal if is_flagged(r)}
    assert flagged, "the fixture session should have a misclassified or forced trial"
    p = _Rows()
    p.feed(next(exported.glob("*/report.html")).read_text())
    header = next(cells for _, cells in p.rows if cells[:2] == ["trial", "threshold"] and "outcome" in cells)
    col = {name: i for i, name in enumerate(header)}
    trial_rows = {
        int(c[0]): (cls, c)
        for cls, c in p.rows
        if len(c) == len(header)
        and c[0].isdigit()
        and c[col["outcome"]] in ("correct", "misclassified", "forced (undecided)", "decided (no ground truth)")
    }
    assert sorted(trial_rows) == [r["trial"] for r in journal]
    for trial, (cls, cells) in trial_rows.items():
        assert cls == flagged.get(trial, "")
        if trial in flagged:
            assert cells[col["likely causes (audit)"]] not in ("", "-")


def test_parquet_has_provenance_units_and_a_timestamp_t_wall(session_with_mistakes, exported):
    t = pq.read_table(next((exported / "parquet" / "trials").glob("*.parquet")))
    prov = json.loads(t.schema.metadata[b"provenance"])
    meta = json.loads((session_with_mistakes / "session.json").read_text())
    assert prov["sessions"][0]["model SHA-256"] == meta["model"]["sha256"]
    assert prov["sessions"][0]["data"] == "simulated" and prov["sessions"][0]["pseudonym"] == meta["participant"]
    units = json.loads(t.schema.metadata[b"units"])
    assert units["seconds"].startswith("s") and "t_wall" in units
    assert str(t.schema.field("t_wall").type) == "timestamp[us, tz=UTC]"
    first = t.column("t_wall")[0].as_py()
    assert abs(first.timestamp() - meta["t_start_wall"]) < 3600
    c = pq.read_table(next((exported / "parquet" / "contacts").glob("*.parquet")))
    assert b"provenance" in c.schema.metadata and "pressure" in json.loads(c.schema.metadata[b"units"])


def test_replay_prints_the_what_if_accuracy_beside_the_recorded_one(session_with_mistakes, tmp_path):
    out = tmp_path / "replay"
    r = cli("replay", str(session_with_mistakes), "--threshold", "0.5", "--out", str(out), "--format", "html,json")
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.strip().startswith("0.5"))
    journal = [json.loads(l) for l in (session_with_mistakes / "trials.jsonl").read_text().splitlines() if l.strip()]
    recorded = sum(1 for j in journal if j["decided"] == j["instructed"] and not j["forced"]) / len(journal)
    assert f"{100 * recorded:.1f} %" in line and "pp" in line
    m = json.loads((out / "replay.json").read_text())
    row = m["accuracy"][0]
    assert row["recorded_accuracy"] == pytest.approx(recorded)
    html = (out / "report.html").read_text()
    assert "What-if vs recorded" in html and "recorded accuracy" in html and "replayed accuracy" in html
