"""The one CLI vocabulary (docs/CLI.md) as real subprocesses: ``--version``, every old spelling still
works for one release with a one-line notice on stderr and reaches the new option, and an old and
a new spelling of one option given together are refused in one line."""

from __future__ import annotations

import json
import subprocess
from importlib import metadata

import pytest

from tests.fixtures.cli import cli, python_module


def parsed(dest: str, *argv: str) -> subprocess.CompletedProcess:
    """What the parser stores for argv as ``dest``: one real process per case (``tests/fixtures/parse_probe.py``,
    through the launcher like ``cli()``), nothing run."""
    return python_module("tests.fixtures.parse_probe", dest, *argv)


def notices(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "is deprecated" in line]


def test_version_is_the_installed_package_metadata():
    r = cli("--version")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.strip() == f"touch-emotion {metadata.version('touch-emotion')}"


# (dest, old argv, new argv, the value both store)
RENAMES = [
    (
        "thresholds",
        ["experiment", "--thresholds", "0.5,0.9"],
        ["experiment", "--threshold", "0.5", "--threshold", "0.9"],
        [0.5, 0.9],
    ),
    ("trials", ["experiment", "--iterations", "7"], ["experiment", "--trials", "7"], 7),
    ("thresholds", ["evaluate", "--thresholds", "0.3"], ["evaluate", "--threshold", "0.3"], [0.3]),
    ("mapping", ["evaluate", "--mapping", "press:hard"], ["evaluate", "--label-mapping", "press:hard"], "press:hard"),
    ("participants", ["evaluate", "--participants", "4"], ["evaluate", "--population-size", "4"], 4),
    (
        "mapping",
        ["train", "--out", "m", "--mapping", "a:hard"],
        ["train", "--out", "m", "--label-mapping", "a:hard"],
        "a:hard",
    ),
    (
        "mapping",
        ["calibrate", "--from", "x", "--out", "m", "--mapping", "a:hard"],
        ["calibrate", "--from", "x", "--out", "m", "--label-mapping", "a:hard"],
        "a:hard",
    ),
    (
        "trials",
        ["calibrate", "--from", "x", "--out", "m", "--trials", "9"],
        ["calibrate", "--from", "x", "--out", "m", "--candidates", "9"],
        9,
    ),
    ("mapping", ["run", "--mapping", "m.json"], ["run", "--emotion-mapping", "m.json"], "m.json"),
    ("pace", ["run", "--realtime"], ["run", "--pace", "realtime"], "realtime"),
    ("pace", ["collect", "--realtime"], ["collect", "--pace", "realtime"], "realtime"),
    ("mapping", ["face", "--mapping", "hard=anger"], ["face", "--emotion-mapping", "hard=anger"], "hard=anger"),
    ("output", ["face", "-o", "f.png"], ["face", "--out", "f.png"], "f.png"),
    ("output", ["face", "--output", "f.png"], ["face", "--out", "f.png"], "f.png"),
    ("output", ["import", "d", "-o", "f.npz"], ["import", "d", "--out", "f.npz"], "f.npz"),
    ("part", ["import", "d", "--part", "left_hand"], ["import", "d", "--parts", "left_hand"], "left_hand"),
    (
        "part",
        ["fit-participant", "--from", "s", "--out", "f", "--part", "torso"],
        ["fit-participant", "--from", "s", "--out", "f", "--parts", "torso"],
        "torso",
    ),
    ("port", ["review", "s", "--port", "5000"], ["review", "s", "--grpc-port", "5000"], 5000),
    ("port", ["study", "review", "d", "--port", "5001"], ["study", "review", "d", "--catalog-port", "5001"], 5001),
    ("plots", ["export", "s", "--plots", "none"], ["export", "s", "--no-plots"], "none"),
    ("plots", ["export", "s", "--plots", "pooled"], ["export", "s", "--no-session-plots"], "pooled"),
    ("epi_path", ["evaluate", "--path", "epi"], None, "epi"),  # read as --from epi --dataset epi-touch
    ("csv_file", ["audit", "s", "--csv", "a.csv"], None, "a.csv"),
    ("markdown_file", ["audit", "s", "--markdown", "a.md"], None, "a.md"),
    ("trials_per_touch", ["collect", "--touches-per-class", "3"], ["collect", "--trials-per-touch", "3"], 3),
    ("quiet_s", ["collect", "--quiet-s", "0.5"], ["collect", "--idle-s", "0.5"], 0.5),
    ("features", ["experiment", "--features", "both"], ["experiment", "--feature-sets", "both"], ["both"]),
    (
        "features",
        ["evaluate", "--features", "both,pressure+duration"],
        ["evaluate", "--feature-sets", "both,pressure+duration"],
        {"both": ["pressure", "duration"], "pressure+duration": ["pressure", "duration"]},
    ),
    (
        "features",
        ["calibrate", "--from", "x", "--out", "m", "--features", "both,all"],
        ["calibrate", "--from", "x", "--out", "m", "--feature-sets", "both,all"],
        ["both", "all"],
    ),
    (
        "simulated_participants",
        ["run", "--participant-model", "p.json"],
        ["run", "--simulated-participants", "p.json"],
        "p.json",
    ),
]


@pytest.mark.parametrize("dest, old, new, value", RENAMES, ids=[" ".join(r[1][:1] + r[1][-2:]) for r in RENAMES])
def test_an_old_spelling_still_works_with_one_notice(dest, old, new, value):
    r = parsed(dest, *old)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == value
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and notices(r.stderr) == lines, r.stderr  # one line, naming the new spelling
    assert lines[0].startswith("touch-emotion: warning: ") and "next release" in lines[0]
    if new is not None:
        assert new[-1] in lines[0] or new[-2] in lines[0] or any(a.startswith("--") and a in lines[0] for a in new)
        n = parsed(dest, *new)
        assert n.returncode == 0 and n.stderr == "", n.stderr  # the new spelling: no notice
        assert json.loads(n.stdout) == value


@pytest.mark.parametrize(
    "dest, argv, value",
    [
        ("threshold", ["run", "--threshold", "0.3,0.9", "--threshold", "0.5"], [0.3, 0.9, 0.5]),
        ("threshold", ["replay", "s", "--threshold", "0.2,0.4"], [0.2, 0.4]),
        ("threshold", ["study", "init", "d", "--threshold", "0.3,0.9"], [0.3, 0.9]),
        ("thresholds", ["calibrate", "--from", "x", "--out", "m", "--threshold", "0.9,0.5"], [0.9, 0.5]),
        ("thresholds", ["evaluate", "--thresholds", "0.1", "--threshold", "0.2"], [0.1, 0.2]),
        ("confusion_at", ["experiment", "--confusion-at", "0.5", "--confusion-at", "0.7,0.8"], [0.5, 0.7, 0.8]),
    ],
)
def test_threshold_is_repeatable_and_takes_a_comma_list_everywhere(dest, argv, value):
    r = parsed(dest, *argv)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == value


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--realtime", "--pace", "fast"], "not allowed with"),
        (["run", "--mapping", "a.json", "--emotion-mapping", "b.json"], "not allowed with"),
        (["evaluate", "--from", "x", "--path", "y"], "not allowed with"),
        (["evaluate", "--classes", "all", "--label-mapping", "a:hard"], "not allowed with"),
        (["export", "s", "--no-plots", "--no-session-plots"], "not allowed with"),
        (["face", "-o", "a.png", "--out", "b.png"], "not allowed with"),
        (["review", "s", "--port", "1", "--grpc-port", "2"], "not allowed with"),
        (["experiment", "--trials", "0"], "--trials"),
        (["evaluate", "--folds", "1"], "--folds"),
        (["evaluate", "--target-accuracy", "1.5"], "--target-accuracy"),
        (["experiment", "--threshold", "1.2"], "--threshold"),
        (["import", "d", "--parts", "left_hand,torso"], "one skin part"),
        (["collect", "--touches-per-class", "2", "--trials-per-touch", "2"], "not allowed with"),
        # run's numbers are argument types: refused by the parser, naming the option, nothing run
        (["run", "--trials-per-touch", "0"], "argument --trials-per-touch: must be >= 1"),
        (["run", "--pause", "-0.5"], "argument --pause: must be >= 0"),
        (["run", "--pause", "nan"], "argument --pause: expected a finite number"),
        (["run", "--max-contacts", "two"], "argument --max-contacts: expected an integer"),
        (["run", "--max-trial-s", "inf"], "argument --max-trial-s: expected a finite number"),
        (["run", "--participant-index", "-1"], "argument --participant-index: must be >= 0"),
        (["run", "--seed", "-2"], "argument --seed: must be >= 0"),
        (["run", "--wrong-rate", "1.5"], "argument --wrong-rate: must be in [0, 1]"),
        (["run", "--adapt", "confident", "--adapt-confidence", "1"], "argument --adapt-confidence: must be in [0, 1)"),
        (["run", "--adapt", "supervised", "--adapt-strength", "0"], "argument --adapt-strength: must be > 0"),
        (["run", "--lsl-markers", "--lsl-markers-wait", "x"], "argument --lsl-markers-wait"),
        (["run", "--free", "--duration", "0"], "argument --duration: must be > 0"),
        (["run", "--free", "--session-contacts", "1.5"], "argument --session-contacts: expected an integer"),
        (["run", "--free", "--ambiguous-rate", "-0.1"], "argument --ambiguous-rate: must be in [0, 1]"),
        (["collect", "--trials-per-touch", "0"], "argument --trials-per-touch: must be >= 1"),
        (["collect", "--idle-s", "-1"], "argument --idle-s: must be >= 0"),
        (["study", "init", "d", "--max-contacts", "0"], "argument --max-contacts: must be >= 1"),
    ],
)
def test_conflicting_or_bad_options_are_refused_in_one_line(argv, needle):
    r = cli(*argv)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    errors = [line for line in r.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and needle in errors[0], r.stderr
    assert len([x for x in r.stderr.splitlines() if x.strip()]) == 1 + len(notices(r.stderr)), r.stderr


def test_old_and_new_experiment_spellings_give_the_same_report(tmp_path):
    common = ["experiment", "--seed", "2", "--feature-sets", "duration", "--max-contacts", "5", "--no-plots", "--json"]
    old = cli(*common, "--iterations", "40", "--thresholds", "0.5,0.9", "--out", tmp_path / "old")
    new = cli(*common, "--trials", "40", "--threshold", "0.5", "--threshold", "0.9", "--out", tmp_path / "new")
    assert old.returncode == 0 and new.returncode == 0, old.stderr + new.stderr
    assert len(notices(old.stderr)) == 2 and not notices(new.stderr)
    a, b = json.loads(old.stdout), json.loads(new.stdout)
    for d in (a, b):
        d.get("info", {}).pop("timing", None)
        d.pop("outputs")
    assert a == b and a["thresholds"] == [0.5, 0.9, 0.99] and a["iterations"] == 40  # 0.99: always reported
    # every JSON report names the version that wrote it
    written = json.loads((tmp_path / "new" / "experiment.json").read_text())
    assert written["touch_emotion_version"] == metadata.version("touch-emotion")


def test_face_old_and_new_output_spellings_write_the_same_png(tmp_path):
    old = cli(
        "face",
        "--touch",
        "hard",
        "--mapping",
        "hard=anger,soft=shyness,caress=disgust,pinch=happiness",
        "-o",
        tmp_path / "old.png",
    )
    new = cli(
        "face",
        "--touch",
        "hard",
        "--emotion-mapping",
        "hard=anger,soft=shyness,caress=disgust,pinch=happiness",
        "--out",
        tmp_path / "new.png",
    )
    assert old.returncode == 0 and new.returncode == 0, old.stderr + new.stderr
    assert len(notices(old.stderr)) == 2 and not notices(new.stderr)
    assert (tmp_path / "old.png").read_bytes() == (tmp_path / "new.png").read_bytes()


def test_markdown_and_html_reports_name_the_version_that_wrote_them(small_session, tmp_path):
    """Every MD/HTML report ends with the version (as every JSON report carries it)."""
    line = f"Written by touch-emotion {metadata.version('touch-emotion')}."
    r = cli(
        "experiment",
        "--trials",
        "2",
        "--feature-sets",
        "duration",
        "--max-contacts",
        "5",
        "--no-plots",
        "--out",
        tmp_path / "e",
    )
    assert r.returncode == 0, r.stderr
    r = cli("export", small_session, "--out", tmp_path / "x", "--format", "md,html", "--no-plots")
    assert r.returncode == 0, r.stderr
    reports = [
        tmp_path / "e" / "experiment.md",
        tmp_path / "e" / "experiment.html",
        *sorted((tmp_path / "x").rglob("*.md")),
    ]
    reports += sorted((tmp_path / "x").rglob("*.html"))
    assert len(reports) >= 4
    for path in reports:
        text = path.read_text()
        assert line in text, path
        if path.suffix == ".md":
            assert text.rstrip().endswith(line), path
        else:
            assert f'<footer><p class="version">{line}</p></footer>' in text, path
