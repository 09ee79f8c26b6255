"""Simulated participants as varied as people, and per-trial random streams (resume reproduces)."""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from perception.constants import TOUCH_CLASSES
from perception.sensation import Sensation
from perception.synthetic_parameters import EPI_DRIFT_HALF_BLOCK, EPI_TOUCH_SPREADS, POPULATION
from sessions.sources.simulated import TOUCHABLE_PARTS, SimulatedParticipant
from tests.fixtures.shared_data import shared_data
from tests.fixtures.cli import HANG_S, cli, journal, start, wait_for_trials

ROOT = Path(__file__).resolve().parents[1]
EPI = shared_data("epi-touch")


def play(source, touch, trial, seconds):
    """Instruct one trial and collect the contacts of ``seconds`` of frames (one part streamed)."""
    sensation = Sensation(source.parts)
    source.instruct(touch, trial)
    contacts, n = [], int(seconds * source.rate_hz) * len(source.parts)
    for k, frame in enumerate(source):
        contacts += sensation.update(frame)
        if k >= n:
            break
    return contacts


@pytest.mark.skipif(not EPI.exists(), reason=f"the Epi touch set is not at {EPI}")
def test_population_figures_are_the_ones_measured_on_the_epi_set():
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "epi_touch_spreads.py"), "--path", str(EPI)],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    keys = (
        "log_sigma_pressure",
        "log_sigma_duration",
        "split_share",
        "contacts_per_split_touch",
        "too_hard_share",
        "too_soft_share",
        "partial_share",
    )
    for touch, row in EPI_TOUCH_SPREADS.items():
        np.testing.assert_allclose(row, [got["classes"][touch][k] for k in keys], atol=6e-4, err_msg=touch)
    np.testing.assert_allclose(EPI_DRIFT_HALF_BLOCK, (got["drift_log_pressure"], got["drift_log_duration"]), atol=6e-4)


def test_twenty_seeded_participants_differ_as_documented():
    """Per-participant means of log pressure of soft touches spread at least by the gain spread."""
    profiles = [SimulatedParticipant(seed=s).profile for s in range(20)]
    gains = np.log([p.gain for p in profiles])
    assert len({p.pseudonym for p in profiles}) == 20
    assert len({p.preferred_part for p in profiles}) >= 3 and all(p.preferred_part in TOUCHABLE_PARTS for p in profiles)
    assert 0.5 * POPULATION.gain_spread < gains.std(ddof=1) < 2 * POPULATION.gain_spread
    means, sds = [], []
    for s in range(20):
        src = SimulatedParticipant(parts=("left_upper_arm",), seed=s)
        contacts = play(src, "hard", 1, 40.0)
        logp = np.log([c.pressure for c in contacts])
        assert len(logp) >= 10
        means.append(logp.mean())
        sds.append(logp.std(ddof=1))
    means = np.array(means)
    # between participants: the SD of the 20 means is at least what their gains alone give (the
    # pressure feature follows the amplitude less than proportionally: allow a factor 0.5) and more
    # than the sampling noise of one participant's mean
    assert means.std(ddof=1) > 0.5 * POPULATION.gain_spread
    assert means.std(ddof=1) > np.median(sds) / np.sqrt(10)
    # within one participant: the per-touch spread is the Epi set's, not near-identical touches
    assert np.median(sds) > 0.5 * EPI_TOUCH_SPREADS["hard"][0]


def test_split_touches_give_several_contacts_at_the_documented_rate():
    """Soft touches split into several contacts for about half of the touches (Epi: 51 %)."""
    per_touch = []
    for s in range(6):
        src = SimulatedParticipant(parts=("torso",), seed=100 + s)
        contacts = play(src, "soft", 1, 60.0)
        played = sum(1 for t, _, _ in src.played)
        per_touch.append(len(contacts) / played)
    expected = 1 + EPI_TOUCH_SPREADS["soft"][2] * (EPI_TOUCH_SPREADS["soft"][3] - 1)
    assert abs(np.mean(per_touch) - expected) < 0.35, (per_touch, expected)


def test_a_trial_is_a_function_of_seed_and_trial_only():
    """Same trial, different history (clock, previous trials): the same contacts bit for bit."""
    a = SimulatedParticipant(parts=("left_forearm",), seed=7)
    play(a, "caress", 1, 8.0)
    first = play(a, "pinch", 5, 6.0)
    b = SimulatedParticipant(parts=("left_forearm",), seed=7, t0=321.0, seq0=16050)
    second = play(b, "pinch", 5, 6.0)
    assert first and [(c.pressure, c.peak, c.area, c.seq_end - c.seq_start) for c in first] == [
        (c.pressure, c.peak, c.area, c.seq_end - c.seq_start) for c in second
    ]
    # durations are differences of source times: equal up to the rounding of the offset clock
    np.testing.assert_allclose([c.duration for c in first], [c.duration for c in second], rtol=0, atol=1e-9)


def test_resumed_session_reproduces_the_uninterrupted_sessions_trials(tmp_path):
    args = [
        "--trials-per-touch",
        1,
        "--threshold",
        0.5,
        "--threshold",
        0.9,
        "--pause",
        0,
        "--seed",
        11,
        "--parts",
        "left_upper_arm,torso",
        "--quiet",
    ]
    r = cli("run", *args, "--out", tmp_path / "whole", "--json")
    assert r.returncode == 0, r.stderr
    whole = journal(json.loads(r.stdout)["session_dir"])
    proc = start(
        "run",
        *args,
        "--pace",
        "realtime",
        "--out",
        tmp_path / "cut",
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        folder = wait_for_trials(tmp_path / "cut", 2, proc)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    # the same session as a build of 8053e8f..98d0197 left it when killed: its session.json not yet
    # rewritten at the first frame, so without the clock (t_origin, the MCAP log-time offset); resume
    # and the reader take that clock from the MCAP's clock record
    old = tmp_path / "old-build"
    shutil.copytree(folder, old, ignore=shutil.ignore_patterns(".session.lock"))
    meta = json.loads((old / "session.json").read_text())
    assert meta.pop("t_origin") is not None and meta.pop("mcap_log_time_offset_s") is not None
    (old / "session.json").write_text(json.dumps(meta))
    from recorder.reader import SessionReader

    def span(f):  # the MCAP's source times, where resume continues from
        return [(s.t_first, s.t_last) for s in SessionReader(f).recovery.segments]

    assert span(old) == span(folder) and span(folder)[0][1] < 1e6
    for f in (folder, old):
        r = cli("resume", f, "--pace", "fast", "--json", "--quiet")
        assert r.returncode == 0, r.stderr
    resumed = journal(folder)
    assert len(resumed) == len(whole) == 8 and {x["segment"] for x in resumed} == {0, 1}

    def content(row):  # everything but the timing (source clock, seq, wall time)
        return (
            row["trial"],
            row["instructed"],
            row["decided"],
            row["forced"],
            row["contacts_used"],
            [(c["part"], c["pressure"], c["peak"], c["area"], c["seq_end"] - c["seq_start"]) for c in row["contacts"]],
        )

    assert [content(x) for x in resumed] == [content(x) for x in whole] == [content(x) for x in journal(old)]
    # the resumed clock continues the session clock (the killed session's session.json holds the
    # MCAP clock offset from its first frame on; without it resume read wall-clock log times as
    # source times and went on at ~1.8e9 s, where durations round by ~1e-7 s)
    for rows in (resumed, journal(old)):
        assert all(x["t"] < 1e6 for x in rows), [x["t"] for x in rows]
        # durations (differences of source times) and the posteriors computed from them: equal up
        # to the rounding of the resumed clock's offset (docs/SESSIONS.md)
        for a, b in zip(rows, whole):
            np.testing.assert_allclose(
                [c["duration"] for c in a["contacts"]], [c["duration"] for c in b["contacts"]], rtol=0, atol=1e-9
            )
            np.testing.assert_allclose(a["posteriors"], b["posteriors"], rtol=1e-6, atol=1e-12)


def test_a_participant_model_fitted_from_touches_simulates_within_the_fitted_spread(tmp_path):
    """Fit from touches of a participant unlike the default, save, load, simulate: every class's
    pressure and duration pass a two-sample Kolmogorov-Smirnov test against the recording at
    p > 0.01 (critical D about 0.25 for these sample sizes), and the medians agree within half the
    fitted log-sigma."""
    from dataclasses import replace

    from scipy.stats import ks_2samp

    from perception.population import (
        fit_population,
        load_population,
        save_population,
        simulate_touches,
        touch_statistics,
    )

    b = POPULATION.behaviour
    true = replace(
        POPULATION,
        behaviour={
            **b,
            "hard": replace(b["hard"], amplitude_scale=0.7, too_soft=0.0),
            "soft": replace(b["soft"], press_scale=1.6, split_share=0.2),
        },
    )
    rec = {c: simulate_touches(true, c, 50, 5, with_variants=True) for c in TOUCH_CLASSES}
    labels = [c for c in TOUCH_CLASSES for _ in rec[c][0]]
    stats = touch_statistics(
        labels,
        np.concatenate([rec[c][0] for c in TOUCH_CLASSES]),
        np.concatenate([rec[c][1] for c in TOUCH_CLASSES]),
        np.concatenate([rec[c][2] + 1000 * k for k, c in enumerate(TOUCH_CLASSES)]),
    )
    fitted, report = fit_population(stats, iterations=2)
    assert abs(fitted.behaviour["hard"].amplitude_scale - 0.7) < 0.1
    assert abs(fitted.behaviour["soft"].press_scale - 1.6) < 0.2
    path = tmp_path / "participants.json"
    save_population(fitted, path, fitted_from=["test"])
    again = load_population(path)
    assert again == fitted
    for c in TOUCH_CLASSES:
        p, d, _ = simulate_touches(again, c, 120, 77, with_variants=True)
        for k, (got, want) in enumerate(((p, rec[c][0]), (d, rec[c][1]))):
            assert ks_2samp(got, want).pvalue > 0.01, (c, k)
            sigma = stats[c]["log_sigma_pressure" if k == 0 else "log_sigma_duration"]
            assert abs(np.log(np.median(got) / np.median(want))) < max(0.5 * sigma, 0.02), (c, k)


@pytest.mark.parametrize(
    "content, pattern",
    [
        ("{", "corrupt or truncated"),
        ('{"format": "x"}', "not a simulated-participants file"),
        ('{"format": "touch-emotion/simulated-participants", "version": 9}', "version 9"),
    ],
)
def test_bad_participant_model_files_are_one_line_errors(tmp_path, content, pattern):
    from perception.errors import ModelFileError
    from perception.population import load_population

    path = tmp_path / "p.json"
    path.write_text(content)
    with pytest.raises(ModelFileError, match=pattern):
        load_population(path)
