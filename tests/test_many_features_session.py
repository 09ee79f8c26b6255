"""A model over many features through the whole chain, as real subprocesses: train --from
--features all --covariance ledoit-wolf (model file v3), a run over a labelled recording with
online adaptation, its replay at another threshold, and evaluate over several feature sets."""

from __future__ import annotations

import json

import pytest

from perception.constants import FEATURE_SETS, FEATURE_UNITS
from tests.fixtures.array_recording import write_array_recording
from tests.fixtures.cli import cli

SIZE = dict(rows=6, cols=6, rate_hz=20.0, touches_per_class=4)


def run_adapting(model, recording, out, *extra):
    """``run`` with ``model`` over the labelled ``recording``, adapting (supervised), one trial per touch at 0.5."""
    return cli(
        "run",
        "--model",
        model,
        "--source",
        f"recorded:{recording}",
        "--adapt",
        "supervised",
        "--trials-per-touch",
        "1",
        "--threshold",
        "0.5",
        "--out",
        out,
        "--quiet",
        *extra,
    )


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    base = tmp_path_factory.mktemp("many")
    return [
        write_array_recording(base / f"{p}.npz", seed=21 + k, participant=p, **SIZE) for k, p in enumerate(("p1", "p2"))
    ]


@pytest.fixture(scope="module")
def model(recordings, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "all.json"
    r = cli(
        "train",
        "--from",
        str(recordings[0]),
        "--features",
        "all",
        "--covariance",
        "ledoit-wolf",
        "--out",
        str(path),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["feature_set"] == "all" and summary["covariance"] == "ledoit-wolf"
    assert summary["units"]["area_mm2"] == FEATURE_UNITS["area_mm2"]
    data = json.loads(path.read_text())
    assert (data["version"], data["feature_set"], data["features"]) == (3, "all", list(FEATURE_SETS["all"]))
    return path


def test_run_with_adaptation_and_replay_over_many_features(model, recordings, tmp_path):
    r = run_adapting(model, recordings[1], tmp_path, "--json")
    assert r.returncode == 0, r.stderr
    (session,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    lines = [json.loads(line) for line in (session / "trials.jsonl").read_text().splitlines()]
    assert lines and all("model_version" in line for line in lines)
    used = [c for line in lines for c in line["contacts"]]
    assert used and all(set(FEATURE_SETS["all"]) <= set(c) for c in used)  # every feature in the journal
    out = tmp_path / "replay"
    r = cli("replay", str(session), "--threshold", "0.9", "--out", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [a["threshold"] for a in summary["accuracy"]] == [0.9]
    # and a replay on a subset of the model's features (its exact marginal)
    r = cli("replay", str(session), "--threshold", "0.5", "--features", "spatial", "--out", str(tmp_path / "r2"))
    assert r.returncode == 0, r.stderr


def test_evaluate_over_feature_sets_lists_features_with_units(recordings, tmp_path):
    out = tmp_path / "ev"
    r = cli(
        "evaluate",
        "--from",
        *map(str, recordings),
        "--cv",
        "grouped",
        "--feature-sets",
        "both,spatial,pressure+spread",
        "--covariance",
        "oas",
        "--baselines",
        "gaussian",
        "--trials",
        "200",
        "--no-plots",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "evaluation.json").read_text())
    assert result["settings"]["covariance"] == "oas"
    assert result["settings"]["feature_set_features"]["pressure+spread"] == ["pressure", "spread"]
    assert set(result["in_order_repeated"]) == {"both", "spatial", "pressure+spread"}
    md = (out / "evaluation.md").read_text()
    assert FEATURE_UNITS["spread"] in md and "mm^2" in md
    assert "spread [mm]" in r.stdout
    bad = cli(
        "evaluate", "--from", str(recordings[0]), "--feature-sets", "pressure+colour", "--out", str(tmp_path / "x")
    )
    assert bad.returncode == 2 and "unknown feature set" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_log_scale_model_through_train_run_adapt_and_replay(recordings, tmp_path):
    """``train --features log-all``: the file says its scale; a session with it adapts on that scale
    (its ModelUpdate messages carry the scale into the MCAP), and replay reads it back."""
    from mcap.reader import make_reader

    path = tmp_path / "log.json"
    r = cli("train", "--from", recordings[0], "--features", "log-all", "--out", path, "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(path.read_text())
    assert (data["feature_set"], data["transform"], len(data["transform_scale"])) == (
        "log-all",
        "log",
        len(FEATURE_SETS["all"]),
    )
    assert json.loads(r.stdout)["feature_set"] == "log-all"
    out = tmp_path / "run"
    r = run_adapting(path, recordings[1], out)
    assert r.returncode == 0, r.stderr
    (session,) = [p for p in out.iterdir() if p.is_dir()]
    participant = json.loads((session / "participant_model.json").read_text())
    assert participant["prior"]["transform"] == "log"
    with open(session / "session.mcap", "rb") as f:
        updates = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/perception/model_update"])]
    assert updates and all(u["transform"] == "log" for u in updates)
    assert updates[-1]["transform_scale"] == data["transform_scale"]
    r = cli("replay", session, "--threshold", "0.9", "--out", tmp_path / "replay")
    assert r.returncode == 0, r.stderr
