"""Sensation settings as one versioned object: rate from timestamps, spike filter, baseline tracker."""

import json

import numpy as np
import pytest

from perception.errors import ConfigError
from perception.events import SkinFrame
from perception.layout import register_layout
from perception.sensation import segment, Sensation
from perception.sensation_settings import estimate_rate, SensationParams
from tests.fixtures.cli import cli

GRID = "test_grid_8x8"
POS = np.stack(np.meshgrid(np.arange(8) * 10.0, np.arange(8) * 10.0), -1).reshape(-1, 2)
register_layout(GRID, POS, neighbour_distance=15.0)  # 4-neighbourhood


def live(values, t, part, params, rate=None):
    s = Sensation([part], params, rate_hz=rate)
    out = []
    for k, row in enumerate(values):
        out += s.update(SkinFrame(part, k, float(t[k]), 0.0, row))
    return out + s.flush()


def same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.seq_start, x.seq_end, x.pressure, x.duration, x.peak, x.area) == (
            y.seq_start,
            y.seq_end,
            y.pressure,
            y.duration,
            y.peak,
            y.area,
        )
        assert x.centroid.tobytes() == y.centroid.tobytes()


def test_ten_hz_recording_gives_durations_in_seconds_at_ten_hz():
    v = np.zeros((60, 64), np.float32)
    v[20:30, 10:14] = 120.0  # 10 frames at 10 Hz = 1.0 s
    t = 100.0 + np.arange(60) / 10.0
    (c,) = segment(v, t, GRID, SensationParams())
    assert c.duration == pytest.approx(1.0)
    assert estimate_rate(t) == 10.0
    # live with the source's rate: the same contact, the same bits
    same(live(v, t, GRID, SensationParams(), rate=10.0), [c])
    # a non-iCub array without any rate is refused rather than assumed 50 Hz
    with pytest.raises(ConfigError, match="rate"):
        Sensation([GRID], SensationParams())


def test_spike_filter_recovers_one_contact_per_touch_despite_full_scale_spikes():
    rng = np.random.default_rng(3)
    T, touches = 2000, [(100 + 200 * k, 140 + 200 * k) for k in range(9)]
    v = rng.uniform(0, 2, (T, 64)).astype(np.float32)
    for a, b in touches:
        v[a:b, 18:21] = 150.0  # a 3x3 patch of the grid
        v[a:b, 26:29] = 150.0
        v[a:b, 34:37] = 150.0
    # isolated full-scale spikes on single taxels, in idle frames and next to touches
    spikes = rng.choice(T, 300, replace=False)
    v[spikes, rng.integers(0, 64, 300)] = 255.0
    t = np.arange(T) / 50.0
    plain = segment(v, t, GRID, SensationParams(min_frames=1))
    assert len(plain) > 2 * len(touches)  # spikes make contacts of their own
    params = SensationParams(min_frames=1, spike_filter="median")
    filtered = segment(v, t, GRID, params)
    assert [(c.seq_start, c.seq_end) for c in filtered] == [(a, b - 1) for a, b in touches]
    same(live(v, t, GRID, params, rate=50.0), filtered)


def test_baseline_tracker_removes_slow_drift_live_equals_batch():
    T = 3000
    t = np.arange(T) / 50.0
    v = np.tile(np.linspace(0, 60, T, dtype=np.float32)[:, None], (1, 64))  # resting level drifts up 60 units
    for a in (500, 1500, 2500):
        v[a : a + 40, 20:24] += 120.0
    drift_only = segment(v, t, GRID, SensationParams())
    assert len(drift_only) < 3 or any(c.duration > 2 for c in drift_only)
    params = SensationParams(baseline_tau_s=5.0)
    tracked = segment(v, t, GRID, params)
    assert [(c.seq_start, c.seq_end) for c in tracked] == [(500, 539), (1500, 1539), (2500, 2539)]
    same(live(v, t, GRID, params, rate=50.0), tracked)


def test_highpass_baseline_splits_touches_made_while_the_array_is_held_live_equals_batch():
    # someone holds the array (a patch pressed for the whole recording) while tapping elsewhere:
    # the idle tracker never follows the held patch (it is pressed), so one contact stays open
    # across every tap; the high-pass tracker lets the held pressure fade and finds each tap
    T = 1200
    t = np.arange(T) / 10.0
    v = np.zeros((T, 64), np.float32)
    v[50:, 0:3] = 200.0  # held from 5 s on
    taps = [(300 + 150 * k, 306 + 150 * k) for k in range(5)]
    for a, b in taps:
        v[a:b, 44:47] = 150.0
    idle = SensationParams(baseline_tau_s=5.0, max_frames=2000)
    assert len(segment(v, t, GRID, idle)) == 1  # the hold, taps and all
    params = SensationParams(baseline_tau_s=5.0, baseline_mode="highpass", max_frames=2000)
    tracked = segment(v, t, GRID, params)
    assert [(c.seq_start, c.seq_end) for c in tracked[1:]] == [(a, b - 1) for a, b in taps]
    assert tracked[0].seq_start == 50 and tracked[0].seq_end < 300  # the hold's onset, faded
    same(live(v, t, GRID, params, rate=10.0), tracked)


def test_settings_round_trip_versioned_and_checked(tmp_path):
    p = SensationParams(
        onset=0.1, offset=0.04, deadband=5, min_frames=2, rate_hz=10.0, spike_filter="median", baseline_tau_s=30.0
    )
    d = p.to_dict()
    assert d["format"] == "touch-emotion/sensation" and d["version"] == 3
    assert SensationParams.from_dict(json.loads(json.dumps(d))) == p
    # a version-2 file (no baseline_mode: the idle tracker) and a version-1 file (no gate, no floor
    # either) still read, as the same settings
    v2 = {k: v for k, v in d.items() if k not in ("baseline_mode", "release_frames")}
    assert SensationParams.from_dict({**v2, "version": 2}) == p
    with pytest.raises(ConfigError, match="for version 2"):
        SensationParams.from_dict({**v2, "version": 2, "baseline_mode": "highpass"})
    v1 = {k: v for k, v in v2.items() if k not in ("min_taxels", "floor_quantile", "hot_fraction", "taxel_floor")}
    assert SensationParams.from_dict({**v1, "version": 1}) == p
    with pytest.raises(ConfigError, match="for version 1"):
        SensationParams.from_dict({**v1, "version": 1, "min_taxels": 2})
    hp = p.updated(baseline_mode="highpass")
    assert SensationParams.from_dict(json.loads(json.dumps(hp.to_dict()))) == hp
    assert "high-pass" in hp.describe() and "high-pass" not in p.describe()
    with pytest.raises(ConfigError, match="baseline_mode"):
        SensationParams(baseline_mode="bandpass")
    f = tmp_path / "s.json"
    f.write_text(json.dumps(d))
    assert SensationParams.load(f) == p
    with pytest.raises(ConfigError, match="unknown sensation setting"):
        SensationParams.from_dict({**d, "gain": 2})
    with pytest.raises(ConfigError, match="version"):
        SensationParams.from_dict({**d, "version": 9})
    with pytest.raises(ConfigError, match="spike_filter"):
        SensationParams(spike_filter="gauss")
    assert "spike filter median" in p.describe()


def test_run_records_its_sensation_settings_and_takes_flags(tmp_path):
    from pathlib import Path

    settings = tmp_path / "sens.json"
    settings.write_text(json.dumps(SensationParams(onset=0.06, offset=0.03).to_dict()))
    r = cli(
        "run",
        "--trials-per-touch",
        1,
        "--threshold",
        0.9,
        "--seed",
        2,
        "--parts",
        "left_upper_arm",
        "--quiet",
        "--json",
        "--out",
        tmp_path,
        "--sensation",
        settings,
        "--min-frames",
        4,
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((Path(json.loads(r.stdout)["session_dir"]) / "session.json").read_text())
    got = SensationParams.from_dict(meta["sensation"])
    assert (got.onset, got.offset, got.min_frames, got.rate_hz) == (0.06, 0.03, 4, 50.0)  # rate: the source's
    bad = cli("run", "--quiet", "--out", tmp_path, "--onset", 0.01, "--offset", 0.02)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().startswith("touch-emotion: error:") and "offset" in bad.stderr


def test_replay_takes_sensation_flags(tmp_path):
    r = cli(
        "run",
        "--trials-per-touch",
        1,
        "--threshold",
        "0.9",
        "--seed",
        4,
        "--parts",
        "left_forearm",
        "--quiet",
        "--json",
        "--out",
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    session = json.loads(r.stdout)["session_dir"]
    r = cli("replay", session, "--out", tmp_path / "a", "--format", "json")
    assert r.returncode == 0, r.stderr
    r2 = cli("replay", session, "--out", tmp_path / "b", "--format", "json", "--min-frames", 500)
    assert r2.returncode == 0, r2.stderr
    a = json.loads((tmp_path / "a" / "replay.json").read_text())
    b = json.loads((tmp_path / "b" / "replay.json").read_text())
    assert b["sensation"]["min_frames"] == 500 and b["sensation"]["rate_hz"] == 50.0
    assert b["contacts_segmented"] < a["contacts_segmented"]


def test_release_frames_bridge_short_dips_live_equals_batch():
    # a touch that flickers: every third frame reads nothing (a sensor that drops frames, a
    # stroke passing between taxels)
    T = 400
    t = np.arange(T) / 10.0
    v = np.zeros((T, 64), np.float32)
    touches = [(50, 80), (150, 190), (300, 312)]
    for a, b in touches:
        v[a:b, 20:24] = 150.0
        v[a + 2 : b - 1 : 3] = 0.0
    one = SensationParams(min_frames=1, max_frames=500)
    assert len(segment(v, t, GRID, one)) > 3 * len(touches)  # each dip splits the touch
    params = one.updated(release_frames=2)
    bridged = segment(v, t, GRID, params)
    assert [(c.seq_start, c.seq_end) for c in bridged] == [(a, b - 1) for a, b in touches]
    assert [c.duration for c in bridged] == pytest.approx([(b - a) / 10.0 for a, b in touches])
    same(live(v, t, GRID, params, rate=10.0), bridged)


@pytest.mark.parametrize("release", [1, 2, 3, 5])
def test_release_frames_live_equals_batch_with_truncation_and_the_end_of_the_data(release):
    rng = np.random.default_rng(release)
    T = 1500
    t = np.arange(T) / 20.0
    # sparse bursts of activity with dips of every length, some running into max_frames, one
    # still open at the end of the data
    lengths = rng.integers(1, 20, T)  # runs of activity 1-19 frames long, dips of 1-6 frames
    gaps = rng.integers(1, 7, T)
    on = np.zeros(T, bool)
    k = 0
    for n, g in zip(lengths, gaps):
        on[k : k + n] = True
        k += n + g
        if k >= T:
            break
    on[-3:] = True
    v = np.where(on[:, None] & (rng.random((T, 64)) < 0.5), rng.uniform(40, 255, (T, 64)), 0.0).astype(np.float32)
    params = SensationParams(onset=0.3, offset=0.1, min_frames=2, max_frames=12, release_frames=release)
    batch = segment(v, t, GRID, params)
    assert len(batch) > 10 and any(c.truncated for c in batch[:-1])
    same(live(v, t, GRID, params, rate=20.0), batch)
    assert [c.truncated for c in live(v, t, GRID, params, rate=20.0)] == [c.truncated for c in batch]
