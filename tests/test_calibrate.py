"""``touch-emotion calibrate``: the nested grouped search of sensation settings and feature set
(sessions/analysis/evaluation/calibration.py), its CLI (real subprocesses), its model file run live
over a recording, ``evaluate --calibrate`` and ``train --sensation <calibrated model>``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.fixtures.array_recording import array_recording, write_array_recording
from tests.fixtures.cli import cli

PARTICIPANTS = ("p1", "p2", "p3")
SIZE = dict(rows=6, cols=6, rate_hz=20.0, touches_per_class=6)


def _strict(text: str):
    def bad(name):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Three participants' labelled recordings of a small grid (import .npz files)."""
    base = tmp_path_factory.mktemp("calibrate")
    return [
        write_array_recording(base / f"{p}.npz", seed=11 + k, participant=p, **SIZE) for k, p in enumerate(PARTICIPANTS)
    ]


@pytest.fixture(scope="module")
def calibrated(recordings, tmp_path_factory):
    """``calibrate --json`` over the three recordings: (completed process, model path, report folder)."""
    base = tmp_path_factory.mktemp("calibrated")
    model, report = base / "model.json", base / "report"
    r = cli(
        "calibrate",
        "--from",
        *map(str, recordings),
        "--candidates",
        "3",
        "--threshold",
        "0.9",
        "--threshold",
        "0.5",
        "--out",
        str(model),
        "--report",
        str(report),
        "--json",
    )
    return r, model, report


def _streams(recordings):
    from sessions.sources.recorded import read_recordings

    return read_recordings([str(p) for p in recordings])


def test_calibrate_json_is_strict_and_gives_the_nested_estimate_per_threshold(calibrated):
    r, model, report = calibrated
    assert r.returncode == 0, r.stderr
    out = _strict(r.stdout)
    assert set(out["nested"]) == {"0.5", "0.9"}
    for v in out["nested"].values():
        assert v["trials"] > 0 and 0 <= v["accuracy"] <= 1
        lo, hi = v["ci_wilson"]
        assert lo <= v["accuracy"] <= hi
        # a touch the chosen settings give no contact is decided (forced) with none: the mean may be < 1
        assert v["contacts_per_decision"] > 0 and v["forced"] >= 0
    chosen = out["chosen"]
    assert chosen["feature_set"] in ("duration", "pressure", "both") or chosen["feature_set"]
    assert chosen["sensation"]["format"] == "touch-emotion/sensation"
    assert [o["held_out"] for o in out["outer_folds"]] == [[p] for p in PARTICIPANTS]
    # progress goes to stderr, never into the JSON
    assert "final" in r.stderr
    # the report: every candidate tried (3 per study, 2 studies pooled per search: 3 outer + 1 final) and, where a search's winning
    # model was drawn by no candidate with those settings, that pair (chosen, model_from set), the
    # estimate, the plot
    import csv

    with open(report / "candidates.csv") as f:
        rows = list(csv.DictReader(f))
    derived = [r for r in rows if r["model_from"] != ""]
    # (and each search's one start point, numbered after the studies' 6: SearchSpace.start_points)
    assert len(rows) == 4 * (3 * 2 + 1) + len(derived) and len(derived) <= 4
    assert sum(r["candidate"] == "6" and r["model_from"] == "" for r in rows) == 4
    assert all(r["chosen"] == "True" for r in derived)
    assert sum(r["chosen"] == "True" for r in rows) == 4
    assert (report / "candidates.png").stat().st_size > 0 and (report / "nested.csv").exists()
    assert "Every candidate tried" in (report / "calibration.md").read_text()
    # the model file: chosen settings, feature set, scores and provenance
    m = json.loads(model.read_text())
    cal = m["provenance"]["calibration"]
    assert cal["feature_set"] == chosen["feature_set"] and set(cal["nested"]) == {"0.5", "0.9"}
    assert m["sensation"]["onset"] == pytest.approx(chosen["sensation"]["onset"])
    assert [s["name"] for s in m["provenance"]["sources"]] == [f"{p}.npz" for p in PARTICIPANTS]


def test_the_calibrated_model_runs_live_over_a_recording(calibrated, recordings, tmp_path):
    r, model, _ = calibrated
    assert r.returncode == 0, r.stderr
    run = cli(
        "run",
        "--source",
        f"recorded:{recordings[0]}",
        "--model",
        str(model),
        "--out",
        str(tmp_path),
        "--participant",
        "p1",
        "--quiet",
        "--json",
    )
    assert run.returncode == 0, run.stderr
    from pathlib import Path

    session = Path(json.loads(run.stdout)["session_dir"])
    meta = json.loads((session / "session.json").read_text())
    assert meta["sensation"]["onset"] == pytest.approx(json.loads(model.read_text())["sensation"]["onset"])
    rows = [json.loads(x) for x in (session / "trials.jsonl").read_text().splitlines()]
    from sessions.sources.base import window_of, window_rows

    # every labelled touch a window, each starting a trial; the live protocol (the default for an
    # import file) goes on in a touch of several contacts after a decision: a trial per decision
    windows = window_rows(meta)
    assert len(windows) == 24 and len(rows) >= 24
    assert set(window_of(windows, rows).values()) == set(range(24))


def test_train_takes_the_feature_set_of_a_calibrated_file(calibrated, recordings, tmp_path):
    r, model, _ = calibrated
    assert r.returncode == 0, r.stderr
    chosen = _strict(r.stdout)["chosen"]
    out = tmp_path / "trained.json"
    t = cli("train", "--from", *map(str, recordings), "--sensation", str(model), "--out", str(out), "--json")
    assert t.returncode == 0, t.stderr
    from perception.constants import FEATURE_SETS

    assert tuple(_strict(t.stdout)["features"]) == FEATURE_SETS[chosen["feature_set"]]
    trained = json.loads(out.read_text())
    assert trained["sensation"]["onset"] == pytest.approx(chosen["sensation"]["onset"])


@pytest.mark.parametrize(
    "args, needle",
    [
        (("--from", "missing.npz", "--out", "m.json"), "missing.npz"),
        (("--from", "{rec}", "--out", "m.json", "--candidates", "0"), "--candidates"),
        (("--from", "{rec}", "--out", "m.json", "--threshold", "1.5"), "--threshold"),
        (("--from", "{rec}", "--out", "m.json", "--feature-sets", "nonsense"), "--feature-sets"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(args, needle, recordings, tmp_path):
    existing = tmp_path / "m.json"
    existing.write_text("keep")
    args = [a.replace("{rec}", str(recordings[0])).replace("m.json", str(existing)) for a in args]
    r = cli("calibrate", *args, "--report", str(tmp_path / "rep"))
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and needle in r.stderr, r.stderr
    assert len([line for line in r.stderr.splitlines() if "error" in line]) == 1, r.stderr
    assert existing.read_text() == "keep" and not (tmp_path / "rep").exists()


def test_a_fixed_seed_gives_identical_results(recordings):
    from sessions.analysis.evaluation.calibration import calibrate

    streams = _streams(recordings)
    a = calibrate(streams, n_trials=3, seed=4)
    b = calibrate(_streams(recordings), n_trials=3, seed=4)
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        for c in d["candidates"]:
            c.pop("seconds")
        d.pop("info")
    assert json.dumps(da, sort_keys=True, default=str) == json.dumps(db, sort_keys=True, default=str)


def test_the_nested_estimate_never_uses_the_held_out_group(recordings, tmp_path, monkeypatch):
    """Each outer search sees only the other groups' touches; with one group's labels permuted, its
    outer score falls to about chance while the groups with true labels stay well above it."""
    from sessions.analysis.evaluation import calibration as C
    from sessions.sources.formats.writers import save_npz

    # p3's labels shuffled among its touches (same frames, same windows)
    rec = array_recording(seed=13, participant="p3", **SIZE)
    rng = np.random.default_rng(0)
    labels = [s.label for s in rec.segments]
    perm = rng.permutation(len(labels))
    while np.mean(np.array(labels)[perm] == np.array(labels)) > 0.25:
        perm = rng.permutation(len(labels))
    from dataclasses import replace

    rec = replace(rec, segments=[replace(s, label=labels[j]) for s, j in zip(rec.segments, perm)])
    permuted = save_npz(rec, tmp_path / "p3.npz")
    paths = [recordings[0], recordings[1], permuted]
    seen = []
    real_search = C.search

    def spy(cache, touches, space, units, **kw):
        seen.append((kw["label"], sorted(set(touches.group[units].tolist()))))
        return real_search(cache, touches, space, units, **kw)

    monkeypatch.setattr(C, "search", spy)
    # a small space (the paper's features), so four candidates per search find working settings
    result = C.calibrate(
        _streams(paths), n_trials=4, seed=1, thresholds=(0.5,), feature_sets=("both",), covariances=("ml",)
    )
    outer = [s for s in seen if s[0].startswith("outer")]
    assert [groups for _, groups in outer] == [["p2", "p3"], ["p1", "p3"], ["p1", "p2"]]
    assert seen[-1] == ("final", ["p1", "p2", "p3"])
    acc = {o["held_out"][0]: o["test_live"]["0.5"]["accuracy"] for o in result.outer}
    assert acc["p3"] <= 0.5, acc  # chance is 0.25 with four classes
    assert (acc["p1"] + acc["p2"]) / 2 >= acc["p3"] + 0.2, acc


def test_cached_batch_segmentation_gives_the_contacts_of_the_live_path(recordings):
    from perception.sensation_settings import SensationParams
    from sessions.analysis.evaluation.calibration_streams import StreamCache
    from sessions.analysis.evaluation.labelled_touches import build

    streams = _streams(recordings[:1])
    cache = StreamCache(streams)
    from dataclasses import fields

    cases = [
        SensationParams(onset=0.04, offset=0.02),
        SensationParams(onset=0.04, offset=0.02, spike_filter="median"),
        SensationParams(onset=0.04, offset=0.02, spike_filter="median", baseline_tau_s=20.0, min_frames=2),
    ]
    if "min_taxels" in {f.name for f in fields(SensationParams)}:  # the spatial gate after the cached median
        cases.append(SensationParams(onset=0.04, offset=0.02, spike_filter="median", min_taxels=2))
    # version 3: release frames after the cached median, the high-pass tracker
    cases.append(SensationParams(onset=0.04, offset=0.02, spike_filter="median", release_frames=3))
    cases.append(SensationParams(onset=0.04, offset=0.02, baseline_tau_s=5.0, baseline_mode="highpass"))
    for params in cases:
        live = build(streams, params).stream_contacts[0]  # the stream read lazily, through Sensation
        batch = cache.contacts(0, params)
        assert len(live) == len(batch) > 0
        assert [{**c.to_dict(), "index": 0} for c in live] == [{**c.to_dict(), "index": 0} for c in batch]


def test_evaluate_reports_the_same_nested_estimate(calibrated, recordings, tmp_path):
    r0, _, _ = calibrated
    assert r0.returncode == 0, r0.stderr
    r = cli(
        "evaluate",
        "--from",
        *map(str, recordings),
        "--cv",
        "grouped",
        "--threshold",
        "0.5,0.9",
        "--calibrate",
        "3",
        "--no-plots",
        "--trials",
        "200",
        "--out",
        str(tmp_path / "ev"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    nested = _strict(r.stdout)["info"]["calibration"]["nested"]
    assert nested == _strict(r0.stdout)["nested"]  # same searches (seed, budget, thresholds): same estimate
    assert (tmp_path / "ev" / "calibration" / "candidates.csv").exists()
    assert "nested estimate" in r.stderr


def test_the_fast_spatial_median_is_numpys_nanmedian_bit_for_bit():
    from perception.frame_filters import nanmedian_last

    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.integers(0, 256, size=(40, 30)).astype(np.float64) - rng.random((40, 30)) * rng.integers(0, 2)
        nb = rng.integers(-1, 30, size=(30, int(rng.integers(1, 10))))
        nb[:, 0] = np.arange(30)  # each taxel's neighbourhood holds itself
        a = np.concatenate([x, np.full((40, 1), np.nan)], axis=1)[:, nb]
        with np.errstate(all="ignore"):
            ref = np.nanmedian(a, axis=2)
        np.testing.assert_array_equal(nanmedian_last(a).view(np.uint64), ref.view(np.uint64))


def test_batch_filtering_with_the_baseline_tracker_is_the_frame_by_frame_filter():
    from perception.layout import grid_positions, register_layout
    from perception.frame_filters import FramePrefilter
    from perception.sensation_settings import SensationParams

    register_layout("calib5x5", grid_positions(5, 5, 5.0), neighbour_distance=7.5)
    rng = np.random.default_rng(1)
    v = rng.integers(0, 60, size=(300, 25)).astype(np.float32)
    v[100:140, 5:12] += 150
    t = np.cumsum(rng.uniform(0.04, 0.06, 300))
    p = SensationParams(deadband=5, onset=0.1, offset=0.05, spike_filter="median", baseline_tau_s=2.0, min_taxels=2)
    frame_by_frame = np.stack([f for f in map(FramePrefilter("calib5x5", p).apply, v, t)])
    np.testing.assert_array_equal(FramePrefilter("calib5x5", p).apply_block(v, t, chunk=64), frame_by_frame)


def test_selection_takes_the_best_segmentation_and_model_pair_by_one_contact_accuracy():
    """The rule: candidates outside the match tolerance never compete; on each eligible segmentation
    (distinct settings) every model is scored once, and the best (segmentation, model) pair wins,
    whatever model the sampler drew with those settings and whatever its live accuracy; equal scores
    go to the earlier candidate, then to the earlier model (fewer features)."""
    from perception.sensation_settings import SensationParams
    from sessions.analysis.evaluation.calibration_scores import Candidate, choose

    def cand(number, sens, feature_set, accuracy, match=0.8):
        live = {
            "0.9": {"balanced_accuracy": accuracy, "trials": 40, "contacts_per_decision": 1.5, "forced_fraction": 0.0}
        }
        return Candidate("final", number, {}, sens, feature_set, "ml", {"match": match}, live, 0.0)

    a, b, c = SensationParams(onset=0.1), SensationParams(onset=0.2), SensationParams(onset=0.3)
    table = {
        a: [(("both", "ml"), 0.70), (("all", "ml"), 0.74)],
        b: [(("both", "ml"), 0.72), (("all", "oas"), 0.81)],
        c: [(("both", "ml"), 0.99), (("all", "ml"), 0.99)],
    }
    calls = []

    def scores(sens):
        calls.append(sens)
        return table[sens]

    cands = [
        cand(0, a, "all", 0.95),
        cand(1, b, "both", 0.60),
        cand(2, b, "all", 0.50),
        cand(3, c, "both", 0.9, match=0.5),
    ]
    winner, fs, cov = choose(cands, tolerance=0.1, model_scores=scores)
    assert (winner, fs, cov) == (cands[1], "all", "oas")  # b's segmentation with all/oas, drawn by no candidate
    assert calls == [a, b]  # each eligible segmentation scored once; c is outside the match tolerance
    assert [x.eligible for x in cands] == [True, True, True, False]
    assert cands[2].model_scores == {"both/ml": 0.72, "all/oas": 0.81} and cands[3].model_scores is None
    table[a] = [(("both", "ml"), 0.81), (("all", "ml"), 0.81)]  # a tie: the earlier candidate, the earlier model
    assert choose(cands, tolerance=0.1, model_scores=scores)[1:] == ("both", "ml")
    assert choose(cands, tolerance=0.1, model_scores=scores)[0] is cands[0]


def test_outside_contacts_count_as_the_false_contacts_a_touchs_window_would_hold():
    """Contacts in unlabelled time reach a live decision only as far as they would fall inside a
    trial: ``outside`` = their rate per second of unlabelled time x the touches' length, per touch
    (30 outside contacts over 300 s of unlabelled time, touches of 2 s: 0.2 per touch); without the
    streams' unlabelled time, one per contact per touch as before."""
    from sessions.analysis.evaluation.calibration_streams import Touches
    from sessions.analysis.evaluation.calibration_scores import match_scores

    n = 10
    base = dict(
        stream=np.zeros(n, np.int64),
        group=np.array(["p"] * n),
        label=np.array(["hard"] * n),
        cls=np.zeros(n, np.int64),
        classes=("hard",),
        seconds=np.full(n, 2.0),
    )
    counts = np.array([1] * 8 + [0, 2])
    units = np.ones(n, bool)
    timed = match_scores(counts, {0: 30}, Touches(**base, idle_s=np.array([300.0])), units)
    assert timed["one"] == pytest.approx(0.8) and timed["missed"] == pytest.approx(0.1)
    assert timed["outside"] == pytest.approx(30 / 300 * 2.0)
    assert timed["match"] == pytest.approx(0.8 - 0.1 - 0.2)
    untimed = match_scores(counts, {0: 30}, Touches(**base), units)
    assert untimed["outside"] == pytest.approx(3.0)
    # half the touches: the outside contacts of their stream in proportion, timed or not
    half = np.arange(n) < 5
    assert match_scores(counts, {0: 30}, Touches(**base, idle_s=np.array([300.0])), half)["outside"] == pytest.approx(
        0.2
    )
    assert match_scores(counts, {0: 30}, Touches(**base), half)["outside"] == pytest.approx(3.0)


def test_the_chosen_segmentation_gets_the_model_with_the_best_inner_one_contact_accuracy(recordings):
    """A real search: every eligible segmentation has every (feature set, covariance) of the space
    scored by the inner folds' one-contact accuracy; the chosen pair is the best-scored one, it
    appears among the search's candidates with live scores of its own, and only the search's touches
    are looked at (the held-out participant's labels do not move the choice)."""
    from sessions.analysis.evaluation.calibration_search import search, space_models
    from sessions.analysis.evaluation.calibration_space import SearchSpace
    from sessions.analysis.evaluation.calibration_streams import StreamCache, Touches
    from sessions.analysis.evaluation.labelled_touches import default_sensation

    cache = StreamCache(_streams(recordings))
    touches = Touches.of(cache.streams, None, idle_s=cache.idle_seconds())
    frames, windows = cache.frames, [s.windows for s in cache.streams]
    space = SearchSpace.from_data(
        frames, windows, default_sensation(cache.streams), ("duration", "both", "all"), ("ml", "oas")
    )
    assert space_models(space) == [(fs, cov) for fs in ("duration", "both", "all") for cov in ("ml", "oas")]
    units = touches.group != "p3"
    kw = dict(label="t", n_trials=3, seed=0, thresholds=(0.9,), max_contacts=20)
    res = search(cache, touches, space, units, **kw)
    c = res.chosen
    scores = c.model_scores
    assert sorted(scores) == sorted(f"{fs}/{cov}" for fs, cov in space_models(space))
    assert all(0.0 <= v <= 1.0 for v in scores.values())
    best = max(v for x in res.candidates if x.eligible for v in x.model_scores.values())
    assert scores[f"{c.feature_set}/{c.covariance}"] == best
    assert c in res.candidates and c.chosen and sum(x.chosen for x in res.candidates) == 1
    assert c.live["0.9"]["trials"] > 0
    # the held-out participant's labels do not move the choice: p3's touches relabelled, same result
    shuffled = Touches(**{**touches.__dict__, "cls": np.where(units, touches.cls, (touches.cls + 1) % 4)})
    again = search(cache, shuffled, space, units, **kw).chosen
    assert (again.feature_set, again.covariance, again.model_scores) == (c.feature_set, c.covariance, scores)


@pytest.mark.parametrize("n_trials, hint", [(3, True), (11, False)])
def test_a_search_whose_candidates_all_fail_says_why_and_when_more_would_help(recordings, n_trials, hint):
    """Every candidate fails (no touch can be as long as the searched minimum): the error names the
    candidates' reasons, and when the search held only Optuna's random start-up draws it says to give
    calibrate more candidates (a short search on a new robot's data failed this way, with no hint)."""
    from dataclasses import replace

    from perception.errors import ConfigError
    from sessions.analysis.evaluation.calibration_search import TPE_STARTUP, search
    from sessions.analysis.evaluation.calibration_space import Dimension, SearchSpace
    from sessions.analysis.evaluation.calibration_streams import StreamCache, Touches
    from sessions.analysis.evaluation.labelled_touches import default_sensation

    cache = StreamCache(_streams(recordings))
    touches = Touches.of(cache.streams, None, idle_s=cache.idle_seconds())
    base = replace(default_sensation(cache.streams), max_frames=None)
    space = SearchSpace((Dimension("min_frames", "int", 10**6, 10**6 + 1),), base)
    units = touches.group != "p3"
    with pytest.raises(ConfigError) as err:
        search(cache, touches, space, units, label="t", n_trials=n_trials, seed=0, thresholds=(0.9,), max_contacts=20)
    message = str(err.value)
    assert "no candidate could be scored" in message and "no contact for any touch" in message
    assert ("--candidates 20 or more" in message) is hint and (f"first {TPE_STARTUP}" in message) is hint
    assert n_trials <= TPE_STARTUP if hint else n_trials > TPE_STARTUP


def test_a_search_pools_independent_studies_before_the_choice(recordings):
    """A search pools ``SEARCH_RESTARTS`` TPE studies: the first is the single study of its seed
    (the same candidates), the second the study seeded ``seed + RESTART_SEED_STEP``, numbered after
    the first; the selection rule chooses over the pooled candidates (one study's proposals moved
    grid-touch-dev's nested estimate by 15 points from seed to seed; docs/CALIBRATION.md)."""
    from sessions.analysis.evaluation.calibration import calibrate
    from sessions.analysis.evaluation.calibration_search import RESTART_SEED_STEP, SEARCH_RESTARTS, model_scores, search
    from sessions.analysis.evaluation.calibration_scores import DEFAULT_TOLERANCE, choose, inner_folds
    from sessions.analysis.evaluation.calibration_space import SearchSpace
    from sessions.analysis.evaluation.calibration_streams import StreamCache, Touches
    from sessions.analysis.evaluation.labelled_touches import default_sensation

    assert SEARCH_RESTARTS == 2
    cache = StreamCache(_streams(recordings))
    touches = Touches.of(cache.streams, None, idle_s=cache.idle_seconds())
    space = SearchSpace.from_data(
        cache.frames, [s.windows for s in cache.streams], default_sensation(cache.streams), None, None
    )
    units = touches.group != "p3"
    kw = dict(label="t", n_trials=4, thresholds=(0.9,), max_contacts=20)
    one = search(cache, touches, space, units, seed=5, restarts=1, **kw)
    other = search(cache, touches, space, units, seed=5 + RESTART_SEED_STEP, restarts=1, **kw)
    both = search(cache, touches, space, units, seed=5, **kw)

    def drawn(res):
        return [c for c in res.candidates if c.model_from is None]

    assert [c.number for c in drawn(both)] == list(range(8))
    assert [c.params for c in drawn(both)] == [c.params for c in drawn(one) + drawn(other)]
    assert [c.match for c in drawn(both)] == [c.match for c in drawn(one) + drawn(other)]
    pooled = drawn(one) + drawn(other)
    for c in pooled:
        c.eligible, c.model_scores = False, None
    folds, _ = inner_folds(touches, units, 5, 5)
    streams = sorted(set(touches.stream[units].tolist()))
    src, fs, cov = choose(
        pooled, DEFAULT_TOLERANCE, lambda s: model_scores(cache, touches, space, units, streams, folds, s)
    )
    c = both.chosen
    assert (c.sensation, c.feature_set, c.covariance) == (src.sensation, fs, cov)
    # calibrate's searches are such searches: 2 x --candidates drawn in each, the setting reported
    result = calibrate(cache.streams, n_trials=3, seed=1, cache=cache)
    assert result.settings["restarts"] == 2 and result.settings["start_points"] is True
    # 2 x 3 drawn by the studies, numbered 0-5, then the space's one start point, 6
    assert all([c.number for c in drawn(s)] == list(range(7)) for s in result.searches + [result.final])


def test_a_search_can_also_score_the_default_settings_with_the_gate_and_the_tracker_on(recordings):
    """``SearchSpace.start_points`` (``search(start_points=True)``; ``calibrate`` asks for it by
    default): the sources' default settings (dead band, onset, offset
    fraction, minimum frames, spike filter; no floor, no hot mask) with the spatial gate at the top
    of its range and the baseline tracker at the geometric middle of its tau range, every value
    inside its dimension. Asked to, a search scores it as one more candidate after its TPE studies (numbered
    after them, with the space's first model), and the studies propose what they proposed without
    it; a space searching neither the gate nor the tracker has none (docs/CALIBRATION.md, "Start
    points": on the ``--seed 8`` realistic arrays that corner held out better than the choice in
    four of five outer folds and was never proposed)."""
    import math

    from sessions.analysis.evaluation.calibration_search import search, space_models
    from sessions.analysis.evaluation.calibration_space import SearchSpace
    from sessions.analysis.evaluation.calibration_streams import StreamCache, Touches
    from sessions.analysis.evaluation.labelled_touches import default_sensation

    cache = StreamCache(_streams(recordings))
    touches = Touches.of(cache.streams, None, idle_s=cache.idle_seconds())
    base = default_sensation(cache.streams)
    space = SearchSpace.from_data(cache.frames, [s.windows for s in cache.streams], base, None, None)
    dims = {d.name: d for d in space.dims}
    assert {"min_taxels", "baseline", "floor", "hot"} <= set(dims)
    (point,) = space.start_points()
    tau = dims["baseline_tau_s"]
    assert point["min_taxels"] == dims["min_taxels"].high > 1
    assert point["baseline"] == "on" and math.isclose(point["baseline_tau_s"], math.sqrt(tau.low * tau.high))
    assert point["floor"] == point["hot"] == "off" and point["spike_filter"] == base.spike_filter
    for name in ("deadband", "onset_raw", "offset_fraction", "min_frames", "baseline_tau_s", "min_taxels"):
        assert dims[name].low <= point[name] <= dims[name].high, name
    sens, _, _ = space.candidate(point)
    assert (sens.deadband, sens.onset, sens.offset) == (base.deadband, base.onset, base.offset)
    assert sens.floor_quantile is None and sens.hot_fraction is None and sens.min_taxels == point["min_taxels"]
    units = touches.group != "p3"
    kw = dict(label="t", n_trials=3, seed=3, thresholds=(0.9,), max_contacts=20)
    res = search(cache, touches, space, units, start_points=True, **kw)
    plain = search(cache, touches, space, units, **kw)  # the default: the studies alone
    drawn = [c for c in res.candidates if c.model_from is None]
    studies = [c for c in plain.candidates if c.model_from is None]
    assert [c.number for c in drawn] == list(range(7))
    assert [(c.params, c.match, c.live) for c in drawn[:6]] == [(c.params, c.match, c.live) for c in studies]
    extra = drawn[6]
    assert {k: extra.params[k] for k in point} == point and extra.sensation == sens
    assert (extra.feature_set, extra.covariance) == space_models(space)[0]
    # a candidate like any other: on this 6 x 6 grid a gate of the median footprint leaves the
    # pinches (two fingertips) without contacts, which it records, and the studies' choice stands
    assert extra.error == "no contact for any touch of pinch" and not extra.eligible
    assert res.chosen.sensation == plain.chosen.sensation
    assert all(c.sensation != sens for c in studies)
    # with a gate the pinches reach (2 taxels) it is scored: live trials of its own, and the rule
    # weighs it with the studies' candidates (every model on its segmentation when eligible)
    from dataclasses import replace

    narrow = SearchSpace(tuple(replace(d, high=2) if d.name == "min_taxels" else d for d in space.dims), base)
    got = search(cache, touches, narrow, units, start_points=True, **kw)
    extra = [c for c in got.candidates if c.model_from is None][6]
    assert extra.params["min_taxels"] == 2 and not extra.error and extra.live["0.9"]["trials"] > 0
    assert extra.eligible == (extra.model_scores is not None)
    # a space without the gate and the tracker: no start point, the studies' candidates only
    bare = SearchSpace(tuple(d for d in space.dims if d.name not in ("min_taxels", "baseline", "baseline_tau_s")), base)
    assert bare.start_points() == []
    assert (
        len(
            [c for c in search(cache, touches, bare, units, start_points=True, **kw).candidates if c.model_from is None]
        )
        == 6
    )
