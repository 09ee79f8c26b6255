"""Epi touch importer: electrode-major layout, zero padding -> duration, validation, CLI on generated data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from perception.errors import BadInputError
from sessions.sources.formats import epi_touch as epi
from tests.fixtures.shared_data import shared_data
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]
REAL = shared_data("epi-touch")


def write_set(folder: Path, raw: np.ndarray, labels) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / epi.X_FILE, np.asarray(raw, dtype=np.int64), fmt="%d", delimiter=",")
    np.savetxt(folder / epi.Y_FILE, np.asarray(labels, dtype=np.int64), fmt="%d")
    return folder


def row_from_frames(frames: np.ndarray) -> np.ndarray:
    """(100, 12) time x electrode -> the set's electrode-major row of 1,200 values."""
    return frames.T.reshape(-1)


def generated_touch(kind: str, rng: np.random.Generator) -> np.ndarray:
    """One (100, 12) touch of a class with its own length, amplitude and footprint (plus jitter)."""
    f = np.zeros((100, 12))
    j = lambda x, s=0.15: x * np.exp(s * rng.standard_normal())  # noqa: E731
    if kind == "press":  # medium length, strong, 3 electrodes
        n = int(j(28))
        f[:n, 4:7] = j(150)
    elif kind == "pat":  # two short light pats with a gap
        n = int(j(12))
        a = j(70)
        f[:n, 0:2] = a
        f[n + 4 : 2 * n + 4, 0:2] = a
    elif kind == "stroke":  # long, light, moving over the electrodes
        n = int(j(60))
        for k in range(n):
            f[k, (k // 6) % 12] = j(60, 0.05)
    elif kind == "pick":  # short, very strong, one electrode
        n = max(2, int(j(6)))
        f[:n, 9] = j(250)
    return np.round(f)


def generated_set(folder: Path, per_class: int = 12, seed: int = 1) -> Path:
    rng = np.random.default_rng(seed)
    kinds = ["press", "pat", "stroke", "pick"]
    rows, labels = [], []
    for i in range(per_class):
        for kind in kinds:
            rows.append(row_from_frames(generated_touch(kind, rng)))
            labels.append(epi.EPI_CLASSES.index(kind))
    return write_set(folder, np.array(rows), labels)


def test_electrode_major_layout_and_zero_padding_give_duration(tmp_path):
    frames = np.zeros((100, 12))
    frames[3:23, 5] = 120.0  # electrode 5 active for samples 3..22 (20 samples)
    frames[10:15, 2] = 60.0  # electrode 2 shorter, inside it
    single = np.zeros((100, 12))
    single[0:4, 0] = 30.0  # a 4-sample tap at the window start
    full = np.zeros((100, 12))
    full[:, 11] = 400.0  # fills the window, above full scale
    raw = np.array([row_from_frames(frames), row_from_frames(single), row_from_frames(full)])
    # the file itself is electrode-major: values 500..599 are electrode 5 over time
    assert np.all(raw[0, 503:523] == 120) and raw[0, 523] == 0 and raw[0, 5 * 100 + 2] == 0
    data = epi.read_epi_touch(write_set(tmp_path / "set", raw, [5, 9, 0]))
    np.testing.assert_array_equal(data.touch_frames(0), frames)
    np.testing.assert_array_equal(epi.active_samples(data.raw), [23, 4, 100])

    rec = epi.to_recording(data)
    assert rec.frames.shape == (3 * (100 + epi.GAP_FRAMES), 12) and rec.part is None
    assert rec.positions.shape == (12, 2)
    assert rec.labels == ("press", "tap", "hold")
    assert rec.metadata["clipped_values"] == 100 and rec.frames.max() == pytest.approx(255.0)
    np.testing.assert_allclose(np.diff(rec.t), 1 / epi.EPI_RATE_HZ)
    found = epi.touch_contacts(rec)
    np.testing.assert_array_equal(found.contacts_per_touch, [1, 1, 1])
    np.testing.assert_array_equal(found.window_full, [False, False, True])
    c0, c1, c2 = found.contacts
    assert c0.duration == pytest.approx(20 / epi.EPI_RATE_HZ)  # samples 3..22
    assert c0.t_start == pytest.approx(rec.segments[0].start + 3 / epi.EPI_RATE_HZ)
    assert c1.duration == pytest.approx(4 / epi.EPI_RATE_HZ)
    assert c2.duration == pytest.approx(100 / epi.EPI_RATE_HZ)
    # pressure = mean over frames of the active electrodes' mean, as a fraction of 300 sensor units
    per_frame = np.full(20, 120.0)
    per_frame[7:12] = (120.0 + 60.0) / 2
    assert c0.pressure == pytest.approx(per_frame.mean() / epi.EPI_FULL_SCALE, rel=1e-5)
    assert c0.area == 2 and c1.area == 1
    assert c2.pressure == pytest.approx(1.0)  # clipped at full scale


def test_gaps_inside_a_touch_split_it_into_contacts(tmp_path):
    f = np.zeros((100, 12))
    f[0:5, 1] = 50
    f[8:18, 1] = 50
    f[25:26, 3] = 10  # three contacts, the last one sample long
    data = epi.read_epi_touch(write_set(tmp_path / "s", [row_from_frames(f)], [2]))
    found = epi.touch_contacts(epi.to_recording(data))
    assert [round(c.duration * epi.EPI_RATE_HZ) for c in found.contacts] == [5, 10, 1]
    np.testing.assert_array_equal(found.touch, [0, 0, 0])


@pytest.mark.parametrize(
    "problem, expected",
    [
        ("missing_folder", "data folder not found"),
        ("missing_y", "missing training_data_y.csv"),
        ("short_row", ":2: 1199 values, expected 1200"),
        ("not_number", ":1: not a number: 'abc'"),
        ("bad_label", "label 11 outside 0..10"),
        ("negative", "negative value -4"),
        ("count", "2 touches but training_data_y.csv has 3 labels"),
        ("fraction", "is not an integer"),
    ],
)
def test_malformed_data_gives_one_line_error(tmp_path, problem, expected):
    folder = tmp_path / "bad"
    raw = np.zeros((2, 1200), dtype=np.int64)
    raw[:, 0] = 10
    write_set(folder, raw, [0, 1])
    x, y = folder / epi.X_FILE, folder / epi.Y_FILE
    lines = x.read_text().splitlines()
    if problem == "missing_folder":
        folder = tmp_path / "nowhere"
    elif problem == "missing_y":
        y.unlink()
    elif problem == "short_row":
        x.write_text(lines[0] + "\n" + lines[1].rsplit(",", 1)[0] + "\n")
    elif problem == "not_number":
        x.write_text(lines[0].replace("10,", "abc,", 1) + "\n" + lines[1] + "\n")
    elif problem == "bad_label":
        y.write_text("0\n11\n")
    elif problem == "negative":
        x.write_text(lines[0] + "\n" + lines[1].replace("10,", "-4,", 1) + "\n")
    elif problem == "count":
        y.write_text("0\n1\n2\n")
    elif problem == "fraction":
        x.write_text(lines[0].replace("10,", "10.5,", 1) + "\n" + lines[1] + "\n")
    with pytest.raises(BadInputError) as exc:
        epi.read_epi_touch(folder)
    assert expected in str(exc.value) and "\n" not in str(exc.value)


def _evaluate(*args):
    return cli("evaluate", *args)  # the plots are drawn with Agg whatever the display (evaluation/plots.py)


def test_cli_on_generated_data_writes_outputs_and_table(tmp_path):
    folder = generated_set(tmp_path / "gen", per_class=12)
    out = tmp_path / "out"
    p = _evaluate(
        "--dataset",
        "epi-touch",
        "--from",
        str(folder),
        "--folds",
        "3",
        "--seed",
        "4",
        "--trials",
        "600",
        "--threshold",
        "0.0,0.5,0.9,0.99",
        "--out",
        str(out),
        "--json",
        "--no-synthetic",
    )
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)
    assert "single contact (trials @0.0)" in p.stderr and "RBF SVM on raw values" in p.stderr
    assert data["classes"] == ["hard", "soft", "caress", "pinch"] and data["settings"]["folds"] == 3
    both = data["sequential"]["both"]
    assert (
        both["trials"] == 600
        and sum(both["confusion"]["0.99"]["counts"][i][j] for i in range(4) for j in range(5)) == 600
    )
    # the generated classes differ in both features: well above chance, and the evidence grows with the threshold
    assert (
        both["accuracy"]["0.99"] > 0.8
        and both["contacts_per_decision"]["0.99"] >= both["contacts_per_decision"]["0.0"] == 1.0
    )
    base = data["baselines"]
    assert {"gaussian-both", "svm", "logreg", "raw-svm", "raw-svm-11"} <= set(base)
    # every test contact tested exactly once over the folds (disjoint, covering folds)
    assert base["gaussian-both"]["n_test"] == data["settings"]["contacts_used"] == 12 * 5
    assert base["raw-svm"]["n_test"] == 48
    for name in (
        "evaluation.json",
        "evaluation.md",
        "evaluation.html",
        "summary.csv",
        "accuracy.csv",
        "baselines.csv",
        "confusion.csv",
        "contacts_distribution.csv",
        "accuracy_vs_threshold.png",
        "confusion_0.99.png",
        "confusion_baselines.png",
        "features.png",
    ):
        assert (out / name).is_file(), name
    assert (out / "accuracy_vs_threshold.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| sequential Gaussian @0.99 | both |" in (out / "evaluation.md").read_text()
    assert sorted(data["outputs"]) == sorted(str(p) for p in out.iterdir())  # every file written is listed


@pytest.mark.parametrize(
    "args, expected",
    [
        (("--from", "/nonexistent/epi"), "not found: /nonexistent/epi"),
        (("--from", "{bad}"), "1199 values, expected 1200"),
        (("--from", "{gen}", "--label-mapping", "press:hard,wiggle:soft"), "unknown class(es) wiggle in mapping"),
    ],
)
def test_cli_bad_input_gives_one_line_error(tmp_path, args, expected):
    bad = tmp_path / "bad"
    write_set(bad, np.zeros((1, 1200), dtype=np.int64), [0])
    (bad / epi.X_FILE).write_text(",".join(["0"] * 1199) + "\n")
    gen = generated_set(tmp_path / "gen", per_class=5)
    args = [a.format(bad=bad, gen=gen) for a in args]
    p = _evaluate(
        "--dataset",
        "epi-touch",
        *args,
        "--out",
        str(tmp_path / "out"),
        "--no-synthetic",
        "--no-plots",
        "--baselines",
        "gaussian",
    )
    assert p.returncode == 2
    assert expected in p.stderr and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


@pytest.mark.skipif(not (REAL / epi.X_FILE).is_file(), reason="shared Epi touch data not present")
def test_real_set_imports_with_durations_from_the_padding():
    data = epi.read_epi_touch(REAL)
    assert data.n_touches == 1100 and np.all(np.bincount(data.labels) == 100)
    found = epi.touch_contacts(epi.to_recording(data))
    active = epi.active_samples(data.raw)
    durations = np.zeros(data.n_touches)
    np.add.at(durations, found.touch, [c.duration for c in found.contacts])
    one = found.contacts_per_touch == 1
    # a touch without gaps is one contact whose duration is the active length up to the zero padding
    first = np.array([np.flatnonzero(data.touch_frames(i).max(axis=1) > 0)[0] for i in np.flatnonzero(one)])
    np.testing.assert_allclose(durations[one], (active[one] - first) / epi.EPI_RATE_HZ, atol=1e-9)
    assert one.sum() > 900 and np.all(durations <= active / epi.EPI_RATE_HZ + 1e-9)
    assert np.flatnonzero(found.contacts_per_touch == 0).tolist() == np.flatnonzero(active == 0).tolist()


def test_unmapped_class_with_few_touches_does_not_block_the_folds(tmp_path, capsys):
    from sessions.cli import main

    folder = generated_set(tmp_path / "gen", per_class=6)
    raw = np.loadtxt(folder / epi.X_FILE, delimiter=",", dtype=np.int64)
    y = np.loadtxt(folder / epi.Y_FILE, dtype=np.int64)
    hold = np.zeros((1, 1200), dtype=np.int64)
    hold[0, :90] = 200  # one hold: not in the default mapping
    write_set(folder, np.vstack([raw, hold]), np.append(y, 0))
    common = [
        "evaluate",
        "--dataset",
        "epi-touch",
        "--from",
        str(folder),
        "--folds",
        "3",
        "--trials",
        "60",
        "--threshold",
        "0.5",
        "--no-plots",
        "--no-synthetic",
        "--baselines",
        "gaussian",
    ]
    assert main(common + ["--out", str(tmp_path / "o1")]) == 0
    # all 11 classes: the one hold touch leaves two folds without a test touch of it, said in a note
    # (as for any --from recordings; the old --path refused it)
    assert main(common + ["--out", str(tmp_path / "o2"), "--classes", "all"]) == 0
    assert "touch-emotion: note: fold" in capsys.readouterr().err


def test_dataset_evaluation_takes_sensation_flags(tmp_path):
    folder = generated_set(tmp_path / "gen", per_class=12)
    common = (
        "--dataset",
        "epi-touch",
        "--from",
        str(folder),
        "--folds",
        "3",
        "--trials",
        "100",
        "--baselines",
        "gaussian",
        "--no-plots",
        "--no-synthetic",
        "--json",
    )
    a = json.loads(_evaluate(*common, "--out", str(tmp_path / "a")).stdout)
    b = json.loads(_evaluate(*common, "--out", str(tmp_path / "b"), "--min-frames", "6").stdout)
    assert a["settings"]["sensation"]["min_frames"] == 1 and b["settings"]["sensation"]["min_frames"] == 6
    assert b["info"]["n_contacts"] < a["info"]["n_contacts"]
    # the Epi folder is read like any --from recording: --sensation auto chooses from its labelled touches
    auto = _evaluate(*common, "--out", str(tmp_path / "c"), "--sensation", "auto")
    assert auto.returncode == 0 and "Traceback" not in auto.stderr, auto.stderr
