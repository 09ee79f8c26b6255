"""The paper's workflow: ``collect`` writes a folder that ``train --from`` fits, and ``run --model`` uses it."""

import json
from pathlib import Path

from perception.constants import TOUCH_CLASSES
from perception.model import TouchModel
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]


def test_collect_writes_a_folder_that_train_from_fits(tmp_path):
    r = cli(
        "collect",
        "--trials-per-touch",
        4,
        "--seed",
        31,
        "--parts",
        "left_upper_arm",
        "--quiet",
        "--out",
        tmp_path / "c",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    rows = [json.loads(x) for x in (folder / "trials.jsonl").read_text().splitlines()]
    model_file = tmp_path / "model.json"
    r = cli("train", "--from", folder, "--out", model_file)
    assert r.returncode == 0, r.stderr
    model = TouchModel.load(model_file)
    assert list(model.classes) == list(TOUCH_CLASSES)
    # the labels are the instructions, the contacts re-extracted from the raw frames are the ones
    # the collection recorded in its windows
    recorded = {c: sum(len(x["contacts"]) for x in rows if x["instructed"] == c) for c in TOUCH_CLASSES}
    counts = dict(zip(model.classes, (int(n) for n in model.counts_)))
    assert counts == recorded
    r = cli(
        "run",
        "--model",
        model_file,
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--seed",
        2,
        "--participant-seed",
        json.loads((folder / "session.json").read_text())["seeds"]["participant"],
        "--parts",
        "left_upper_arm",
        "--quiet",
        "--json",
        "--out",
        tmp_path / "r",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["trials"] == 4 and out["accuracy"]["0.5"] is not None
