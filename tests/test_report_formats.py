"""``--format LIST`` of the report commands experiment, evaluate and calibrate (docs/CLI.md): only the
files asked for are written, the PNG plots beside the Markdown; a bad name is refused in one line.
Real subprocesses on small data."""

from __future__ import annotations

import json

import pytest

from tests.fixtures.array_recording import write_array_recording
from tests.fixtures.cli import cli

EXPERIMENT = ("experiment", "--trials", "2", "--feature-sets", "duration", "--max-contacts", "5")


def names(folder) -> set[str]:
    return {p.name for p in folder.iterdir()}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Three participants' labelled recordings of a small grid (import .npz files, as test_calibrate's)."""
    base = tmp_path_factory.mktemp("formats")
    size = dict(rows=6, cols=6, rate_hz=20.0, touches_per_class=6)
    return [write_array_recording(base / f"{p}.npz", seed=11 + k, participant=p, **size) for k, p in enumerate("abc")]


@pytest.mark.parametrize(
    "spec, expected",
    [
        (["--format", "json,csv"], {"experiment.json", "accuracy.csv", "confusion.csv", "contacts_distribution.csv"}),
        (["--format", "md"], {"experiment.md", "accuracy_vs_threshold.png", "confusion_0.99.png"}),
        (["--format", "html", "--format", "markdown", "--no-plots"], {"experiment.md", "experiment.html"}),
    ],
)
def test_experiment_writes_only_the_formats_asked_for(tmp_path, spec, expected):
    r = cli(*EXPERIMENT, "--out", tmp_path / "e", *spec)
    assert r.returncode == 0, r.stderr
    assert names(tmp_path / "e") == expected


def test_experiment_writes_every_format_by_default(tmp_path):
    r = cli(*EXPERIMENT, "--out", tmp_path / "e", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert {"experiment.json", "experiment.md", "experiment.html", "accuracy.csv"} <= names(tmp_path / "e")


def test_evaluate_writes_only_the_formats_asked_for(recordings, tmp_path):
    r = cli("evaluate", "--from", *recordings, "--folds", "2", "--out", tmp_path / "v", "--format", "json", "--json")
    assert r.returncode == 0, r.stderr
    assert names(tmp_path / "v") == {"evaluation.json"}
    assert json.loads(r.stdout)["outputs"] == [str(tmp_path / "v" / "evaluation.json")]


def test_calibrate_writes_the_model_and_only_the_report_formats_asked_for(recordings, tmp_path):
    model, report = tmp_path / "m.json", tmp_path / "report"
    r = cli(
        "calibrate",
        "--from",
        *recordings,
        "--candidates",
        "3",
        "--no-nested",
        "--out",
        model,
        "--report",
        report,
        "--format",
        "md,html",
    )
    assert r.returncode == 0, r.stderr
    assert model.is_file()
    assert names(report) == {"calibration.md", "calibration.html", "candidates.png"}


@pytest.mark.parametrize(
    "command", [EXPERIMENT, ("evaluate", "--from", "x"), ("calibrate", "--from", "x", "--out", "m")]
)
def test_an_unknown_format_is_refused_in_one_line(command, tmp_path):
    r = cli(*command, "--format", "json,pdf", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "--format" in lines[0] and "pdf" in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []
