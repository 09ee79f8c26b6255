"""The evaluation's and the experiment's files, read back: Markdown and HTML reports through the
project's writers say what the JSON says; CSV columns and values; speed-accuracy for any class set."""

import csv
import json
from html.parser import HTMLParser

import numpy as np
import pytest

from sessions.analysis.evaluation import SUMMARY_COLUMNS, evaluate, write_evaluation
from sessions.analysis.evaluation.experiment import run_experiment
from sessions.analysis.evaluation.experiment_report import write_experiment
from sessions.analysis.reports.sequential import threshold_key
from sessions.analysis.reports.tables import fmt
from sessions.analysis.reports.writers import Report, to_html, to_markdown, write_csv

CLASSES = ("hard", "soft", "caress", "pinch")
CENTRES = np.array([[0.6, 0.3], [0.2, 0.4], [0.1, 2.0], [0.4, 0.8]])


def markdown_tables(text: str) -> dict[str, list[dict]]:
    """Every ``### title`` table of a Markdown report: title -> rows (header -> cell text)."""
    tables, title, lines = {}, None, text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("### "):
            title = line[4:]
        elif line.startswith("| ") and title is not None and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
            header = [c.strip() for c in line.strip("|").split(" | ")]
            rows = []
            for row in lines[i + 2 :]:
                if not row.startswith("| "):
                    break
                rows.append(dict(zip(header, (c.strip() for c in row.strip("|").split(" | ")))))
            tables[title] = rows
            title = None
    return tables


class Html(HTMLParser):
    """Checks that every tag closes in order; collects tables and images."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.tables, self.images, self.cells = [], 0, [], []

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables += 1
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (tag, self.stack[-5:])
        self.stack.pop()

    def handle_data(self, data):
        self.cells.append(data)


def parse_html(text: str) -> Html:
    p = Html()
    p.feed(text)
    p.close()
    assert p.stack == [], p.stack
    return p


def read_csv(path):
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        return r.fieldnames, list(r)


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    rng = np.random.default_rng(0)
    touch_class = np.repeat(np.arange(4), 9)
    touch_fold = np.tile(np.arange(3), 12)
    contact_touch = np.repeat(np.arange(len(touch_class)), 2)
    X = np.abs(CENTRES[touch_class[contact_touch]] + rng.normal(0, 0.08, (len(contact_touch), 2)))
    result = evaluate(
        X,
        contact_touch,
        touch_class,
        touch_fold,
        CLASSES,
        baselines=("gaussian",),
        trials=300,
        thresholds=(0.5, 0.9),
        max_contacts=6,
        settings={"dataset": "test blobs"},
    )
    result.info["evaluated_ranges"] = {}
    out = tmp_path_factory.mktemp("ev")
    written = write_evaluation(result, out, plots=True)
    return result, json.loads((out / "evaluation.json").read_text()), out, written


def test_evaluation_markdown_tables_say_what_the_json_says(evaluated):
    result, data, out, written = evaluated
    md = (out / "evaluation.md").read_text()
    assert md.startswith("# Evaluation on test blobs (real touches)")
    tables = markdown_tables(md)
    summary = tables["Summary"]
    assert len(summary) == len(data["summary"]) > 0
    for row, want in zip(summary, data["summary"]):
        assert row["method"] == want["method"] and row["features"] == want["features"]
        assert row["accuracy"] == f"{100 * want['accuracy']:.1f} %"
        assert row["95 % CI low"] == f"{100 * want['ci_low']:.1f} %"
        assert row["n test"] == str(want["n_test"]) and row["forced"] == str(want["forced"])
    acc = {r["feature set"]: r for r in tables["Accuracy vs threshold"]}
    assert set(acc) == (
        set(data["sequential"])
        | {f"{fs}, in-order" for fs in data["in_order"]}
        | {f"{fs}, in-order repeated" for fs in data["in_order_repeated"]}
    )
    for fs, d in data["sequential"].items():
        for key, a in d["accuracy"].items():
            assert acc[fs][key] == f"{100 * a:.1f} %"
    for fs, d in data["in_order"].items():
        assert acc[f"{fs}, in-order"]["0.9"] == f"{100 * d['accuracy']['0.9']:.1f} %"
    for fs, d in data["in_order_repeated"].items():
        assert acc[f"{fs}, in-order repeated"]["0.9"] == f"{100 * d['accuracy']['0.9']:.1f} %"
    rows = {
        (r["protocol"], r["features"], r["threshold"]): r
        for r in tables["In-order protocols at the headline thresholds"]
    }
    for fs, d in data["in_order_repeated"].items():
        r = rows[("repeated", fs, "0.9")]
        assert r["trials"] == str(d["trials"]["0.9"]) and r["ran out"] == str(d["ran_out"]["0.9"])
        assert r["touches per trial"] == f"{d['touches_per_decision']['0.9']:.2f}"
    conf = tables["Confusion, sequential both @0.99 (% of trials; rows true, columns decided)"]
    rate = data["sequential"]["both"]["confusion"]["0.99"]["rate"]
    assert [r["true"] for r in conf] == list(CLASSES)
    assert [[r[c] for c in (*CLASSES, "forced")] for r in conf] == [[f"{100 * v:.1f} %" for v in row] for row in rate]
    settings = {r["setting"]: r["value"] for r in tables["Run settings"]}
    assert settings["folds"] == "3" and settings["dataset"] == "test blobs" and settings["max_contacts"] == "6"
    # the figures sit beside the Markdown, where its links point
    for name in ("accuracy_vs_threshold.png", "confusion_0.99.png", "confusion_baselines.png"):
        assert f"](./{name})" in md and (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert out / name in written


def test_evaluation_csv_columns_and_values(evaluated):
    result, data, out, _ = evaluated
    cols, rows = read_csv(out / "summary.csv")
    assert cols == SUMMARY_COLUMNS and len(rows) == len(data["summary"])
    assert float(rows[0]["accuracy"]) == data["summary"][0]["accuracy"]  # full precision
    cols, rows = read_csv(out / "accuracy.csv")
    assert cols == [
        "feature_set",
        "threshold",
        "accuracy",
        "ci_low",
        "ci_high",
        "accuracy_decided",
        "mean_contacts",
        "forced",
        "trials",
    ]
    for r in rows:
        d = data["sequential"][r["feature_set"]]
        assert float(r["accuracy"]) == pytest.approx(d["accuracy"][r["threshold"]], abs=5e-7)
        assert r["accuracy"] == f"{d['accuracy'][r['threshold']]:.6f}"  # six decimals, as before
        assert int(r["forced"]) == d["forced"][r["threshold"]] and int(r["trials"]) == d["trials"]
    cols, rows = read_csv(out / "baselines.csv")
    assert cols[:2] == ["method", "description"] and {r["method"] for r in rows} == set(data["baselines"])
    _, rows = read_csv(out / "confusion.csv")
    both = [int(r["count"]) for r in rows if r["method"] == "sequential-both" and r["threshold"] == "0.99"]
    assert sum(both) == data["sequential"]["both"]["trials"]
    cols, rows = read_csv(out / "contacts_distribution.csv")
    assert cols == ["feature_set", "threshold"] + [f"n{i}" for i in range(1, 7)]
    for r in rows:
        assert sum(int(r[f"n{i}"]) for i in range(1, 7)) == data["sequential"][r["feature_set"]]["trials"]


def test_evaluation_html_parses_and_embeds_its_figures(evaluated):
    _, data, out, _ = evaluated
    page = parse_html((out / "evaluation.html").read_text())
    md = (out / "evaluation.md").read_text()
    assert page.tables == len(markdown_tables(md)) >= 4
    assert len(page.images) == md.count("![") == 4  # accuracy, two confusion thresholds, baselines
    assert all(src.startswith("data:image/png;base64,") for src in page.images)
    assert f"{100 * data['sequential']['both']['accuracy']['0.99']:.1f} %" in page.cells


def test_experiment_report_and_csv_read_back(tmp_path):
    rng = np.random.default_rng(1)
    X = np.abs(np.concatenate([rng.normal(m, [0.05, 0.3], (40, 2)) for m in CENTRES]))
    y = np.repeat(np.arange(4), 40)
    result = run_experiment(X, y, X, y, iterations=200, seed=2, thresholds=[0.0, 0.5, 0.99], max_contacts=8)
    written = write_experiment(result, tmp_path, plots=False)
    data = json.loads((tmp_path / "experiment.json").read_text())
    assert {p.name for p in written} == {
        "experiment.json",
        "experiment.md",
        "experiment.html",
        "accuracy.csv",
        "confusion.csv",
        "contacts_distribution.csv",
    }
    tables = markdown_tables((tmp_path / "experiment.md").read_text())
    paper = {r["feature set"]: r for r in tables["At threshold 0.99, against the paper's simulated experiment"]}
    assert paper["both"]["accuracy"] == f"{100 * data['accuracy']['both']['0.99']:.1f} %"
    assert paper["both"]["paper simulated"] == f"{100 * data['paper_accuracy_at_0.99']['both']:.1f} %"
    acc = {r["feature set"]: r for r in tables["Accuracy vs threshold"]}
    for fs, by_t in data["accuracy"].items():
        assert [acc[fs][k] for k in by_t] == [f"{100 * v:.1f} %" for v in by_t.values()]
    cols, rows = read_csv(tmp_path / "accuracy.csv")
    assert cols == ["feature_set", "threshold", "accuracy", "accuracy_decided", "mean_contacts", "forced", "trials"]
    assert len(rows) == 3 * 3 and all(int(r["trials"]) == 200 for r in rows)
    cols, rows = read_csv(tmp_path / "confusion.csv")
    assert cols == ["feature_set", "threshold", "instructed", *CLASSES, "forced"] and len(rows) == 3 * 4
    page = parse_html((tmp_path / "experiment.html").read_text())
    assert page.tables == len(tables) and page.images == []


def test_speed_accuracy_covers_any_class_set(tmp_path):
    """A data set's own labels (``evaluate --classes all``): the speed-accuracy rows are there and
    agree with the trial records (they were empty for labels outside the four touch types)."""
    from sessions.analysis.evaluation.adaptation_report import write_adaptation
    from sessions.analysis.evaluation.online_adaptation import InOrderTrial, grouped_adaptation

    labels = ("press", "pat", "stroke", "pick", "slap")
    centres = np.array([[0.6, 0.3], [0.2, 0.4], [0.1, 2.0], [0.4, 0.8], [0.9, 0.1]])
    rng = np.random.default_rng(3)
    trials = [
        InOrderTrial(p, labels[k], X, np.cumsum(X[:, 1] + 0.2))
        for p in ("p1", "p2", "p3")
        for k in rng.permutation(np.repeat(np.arange(5), 3))
        for X in [np.abs(centres[k] + rng.normal(0, 0.05, (4, 2)))]
    ]
    result, records = grouped_adaptation(
        trials, (0.5, 0.9), modes=(), stratified_k=3, classes=labels, target_accuracy=0.5
    )
    speed = result["speed_accuracy"]
    assert {r["series"] for r in speed} == {"grouped/off", "stratified/off"}
    for r in speed:
        mine = [
            x
            for x in records
            if x["series"] == r["series"]
            and x["threshold"] == r["threshold"]
            and r["participant"] in ("all", x["participant"])
        ]
        assert r["trials"] == len(mine) > 0
        assert r["accuracy"] == pytest.approx(np.mean([x["correct"] for x in mine]))
        assert r["contacts_mean"] == pytest.approx(np.mean([x["contacts_used"] for x in mine]))
    assert {t["participant"] for t in result["target"]} == {"all", "p1", "p2", "p3"}
    write_adaptation(result, records, tmp_path, "all labels", plots_enabled=False)
    _, rows = read_csv(tmp_path / "speed_accuracy.csv")
    assert len(rows) == len(speed) and "Speed-accuracy trade-off" in (tmp_path / "adaptation.md").read_text()


def test_writer_cell_formats_and_lists(tmp_path):
    assert fmt(0.8312, "0.5", "percent") == "83.1 %" and fmt(0.8312, "0.5") == "0.831"
    assert fmt(2.0, "x", ".2f") == "2.00" and fmt(3, "x", ".1f") == "3.0" and fmt(3, "x") == "3"
    assert fmt(float("nan"), "accuracy", "percent") == "-" and fmt(None, "x", ".2f") == "-"
    path = write_csv(
        tmp_path / "t.csv", [{"a": 1 / 3, "b": None, "c": "x"}, {"a": 2, "b": 0.5, "c": "y"}], formats={"a": ".4f"}
    )
    assert path.read_text() == "a,b,c\n0.3333,,x\n2.0000,0.5,y\n"
    rep = Report("t")
    rep.items(["one", "two <b>"])
    rep.table("T", [{"threshold": threshold_key(0.5), "0.5": 0.25}], raw_headers=True, formats={"0.5": "percent"})
    md = to_markdown(rep)
    assert "- one\n- two <b>\n" in md and "| 0.5 | 25.0 % |" in md
    page = parse_html(to_html(rep))
    assert "two <b>" in page.cells and page.tables == 1
