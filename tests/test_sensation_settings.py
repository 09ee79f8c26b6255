"""Sensation settings as one versioned object: rate from timestamps, spike filter, baseline tracker."""

import json

import numpy as np
import pytest

from perception.errors import ConfigError
from perception.events import SkinFrame
from perception.layout import register_layout
from perception.sensation import segment, Sensation
from perception.sensation_settings import estimate_rate, SensationParams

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


def test_settings_round_trip_versioned_and_checked(tmp_path):
    p = SensationParams(
        onset=0.1, offset=0.04, deadband=5, min_frames=2, rate_hz=10.0, spike_filter="median", baseline_tau_s=30.0
    )
    d = p.to_dict()
    assert d["format"] == "touch-emotion/sensation" and d["version"] == 2
    assert SensationParams.from_dict(json.loads(json.dumps(d))) == p
    # a version-1 file (no gate, no floor) still reads, as the same settings
    v1 = {k: v for k, v in d.items() if k not in ("min_taxels", "floor_quantile", "hot_fraction", "taxel_floor")}
    assert SensationParams.from_dict({**v1, "version": 1}) == p
    with pytest.raises(ConfigError, match="for version 1"):
        SensationParams.from_dict({**v1, "version": 1, "min_taxels": 2})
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
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    settings = tmp_path / "sens.json"
    settings.write_text(json.dumps(SensationParams(onset=0.06, offset=0.03).to_dict()))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sessions",
            "run",
            "--trials-per-touch",
            "1",
            "--threshold",
            "0.9",
            "--seed",
            "2",
            "--parts",
            "left_upper_arm",
            "--quiet",
            "--json",
            "--out",
            str(tmp_path),
            "--sensation",
            str(settings),
            "--min-frames",
            "4",
        ],
        capture_output=True,
        text=True,
        cwd=root,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((Path(json.loads(r.stdout)["session_dir"]) / "session.json").read_text())
    got = SensationParams.from_dict(meta["sensation"])
    assert (got.onset, got.offset, got.min_frames, got.rate_hz) == (0.06, 0.03, 4, 50.0)  # rate: the source's
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "sessions",
            "run",
            "--quiet",
            "--out",
            str(tmp_path),
            "--onset",
            "0.01",
            "--offset",
            "0.02",
        ],
        capture_output=True,
        text=True,
        cwd=root,
        timeout=60,
    )
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().startswith("touch-emotion: error:") and "offset" in bad.stderr


def test_replay_takes_sensation_flags(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def cli(*a):
        return subprocess.run(
            [sys.executable, "-m", "sessions", *map(str, a)], capture_output=True, text=True, cwd=root, timeout=120
        )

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
