"""Segmentation for real sensors: the per-taxel floor and hot mask learnt from idle frames, the
spatial gate on the layout's neighbours, settings version 2; live (``Sensation.update``) equals
batch (``segment``) bit for bit with each of them."""

import json
from pathlib import Path

import numpy as np
import pytest

from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from perception.layout import register_layout, taxel_layout
from perception.frame_filters import fit_taxel_floor, FramePrefilter
from perception.sensation import segment, Sensation
from perception.sensation_settings import SensationParams
from perception.synthetic import SyntheticSkin
from perception.synthetic_parameters import ParticipantProfile

from tests.fixtures.cli import cli

GRID = "test_gate_grid_10x10"
register_layout(
    GRID, np.stack(np.meshgrid(np.arange(10) * 10.0, np.arange(10) * 10.0), -1).reshape(-1, 2), neighbour_distance=12.0
)  # 4-neighbourhood
N = 100
RATE = 10.0


def live(values, t, part, params, rate=RATE):
    s = Sensation([part], params, rate_hz=rate)
    out = []
    for k, row in enumerate(values):
        out += s.update(SkinFrame(part, k, float(t[k]), 0.0, row))
    return out + s.flush()


def identical(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (
            x.index,
            x.seq_start,
            x.seq_end,
            x.t_start,
            x.t_end,
            x.pressure,
            x.duration,
            x.peak,
            x.area,
            x.truncated,
        ) == (y.index, y.seq_start, y.seq_end, y.t_start, y.t_end, y.pressure, y.duration, y.peak, y.area, y.truncated)
        assert x.centroid.tobytes() == y.centroid.tobytes()


def patch(r0, c0, h, w):
    return [(r * 10 + c) for r in range(r0, r0 + h) for c in range(c0, c0 + w)]


def spiky_grid(seed=0, T=1500, spikes_per_frame=3, resting=None):
    """A 10x10 grid at 10 Hz: 2x2 touches, isolated full-scale spikes on most frames (never two
    neighbours in one frame), optionally a per-taxel resting level."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0, 3, (T, N)).astype(np.float32)
    if resting is not None:
        v += resting[None, :]
    touches = [(50 + 120 * k, 50 + 120 * k + 7 + (k % 3) * 20) for k in range((T - 100) // 120)]
    for k, (a, b) in enumerate(touches):
        v[a:b, patch(2 + k % 5, 2 + (k * 3) % 6, 2, 2)] += 120.0
    for f in range(T):  # isolated spikes: taxels on even rows and even columns are never neighbours
        cells = rng.choice(25, spikes_per_frame, replace=False)
        v[f, [(2 * (c // 5)) * 10 + 2 * (c % 5) for c in cells]] = 255.0
    return np.clip(v, 0, 255), np.arange(T) / RATE, touches


def test_defaults_are_version_1_behaviour_and_v3_round_trips(tmp_path):
    p = SensationParams()
    assert (p.min_taxels, p.floor_quantile, p.hot_fraction, p.taxel_floor) == (1, None, None, None)
    assert not p.filtered
    v, t, _ = spiky_grid(T=400)
    fitted = fit_taxel_floor(SensationParams(min_taxels=3, floor_quantile=0.5, hot_fraction=0.2), {GRID: v[:100]})
    d = json.loads(json.dumps(fitted.to_dict()))
    assert d["version"] == 3 and d["min_taxels"] == 3 and len(d["taxel_floor"]["parts"][0]["floor"]) == N
    back = SensationParams.from_dict(d)
    assert back == fitted and hash(back) == hash(fitted)  # frozen and hashable, floor included
    f = tmp_path / "s.json"
    f.write_text(json.dumps(d))
    identical(segment(v, t, GRID, SensationParams.load(f)), segment(v, t, GRID, fitted))
    for bad, match in [
        ({"min_taxels": 0}, "min_taxels"),
        ({"min_taxels": 1.5}, "whole number"),
        ({"floor_quantile": 1.5}, "floor_quantile"),
        ({"hot_fraction": 1.0}, "hot_fraction"),
        ({"taxel_floor": {"parts": [{"part": GRID}]}}, "taxel_floor"),
    ]:
        with pytest.raises(ConfigError, match=match):
            SensationParams.from_dict({**d, **bad})
    # the floor is tied to the hyperparameters it was learnt with
    with pytest.raises(ConfigError, match="learn it again"):
        SensationParams(floor_quantile=0.9, hot_fraction=0.2, taxel_floor=fitted.taxel_floor)
    # asked for but never learnt: refused, not silently off
    with pytest.raises(ConfigError, match="no taxel floor was learnt"):
        segment(v, t, GRID, SensationParams(floor_quantile=0.5))
    assert "spatial gate 3" in fitted.describe() and "hot" in fitted.describe()


def test_gate_stops_isolated_spikes_opening_or_holding_contacts_live_equals_batch():
    v, t, touches = spiky_grid(seed=1)
    plain = segment(v, t, GRID, SensationParams(min_frames=1))
    assert len(plain) < len(touches)  # spikes on most frames hold one contact open across touches
    for k in (2, 3, 4):
        params = SensationParams(min_frames=1, min_taxels=k)
        gated = segment(v, t, GRID, params)
        assert [(c.seq_start, c.seq_end) for c in gated] == [(a, b - 1) for a, b in touches], k
        # isolated spikes (3 a frame) never count in a contact's features; one next to the patch joins its group
        assert max(c.area for c in gated) <= 6
        identical(live(v, t, GRID, params), gated)
    # a patch of 4 (with at most 3 spikes next to it) is cut by a gate of 9: nothing is a contact
    assert segment(v, t, GRID, SensationParams(min_frames=1, min_taxels=9)) == []


def test_gate_counts_connected_groups_not_scattered_taxels():
    pre = FramePrefilter(GRID, SensationParams(min_taxels=3))
    lit = np.zeros((3, N), bool)
    lit[0, [0, 2, 4, 40]] = True  # four lit taxels, no two neighbours
    lit[1, [0, 1, 2, 77]] = True  # a row of three, and one alone
    lit[2, [0, 1, 55, 56]] = True  # two pairs
    got = pre.gate(lit)
    assert not got[0].any() and set(np.flatnonzero(got[1])) == {0, 1, 2} and not got[2].any()
    assert FramePrefilter(GRID, SensationParams(min_taxels=2)).gate(lit)[2].sum() == 4


def test_taxel_floor_removes_resting_levels_and_masks_hot_taxels_live_equals_batch():
    rng = np.random.default_rng(2)
    resting = np.where(rng.random(N) < 0.3, rng.uniform(20, 60, N), 0.0).astype(np.float32)
    v, t, touches = spiky_grid(seed=2, spikes_per_frame=0, resting=resting)
    hot = [13, 47, 86]
    flicker = rng.random((len(v), 3)) < 0.4
    v[:, hot] = np.where(flicker, 200.0, v[:, hot])
    idle = np.ones(len(v), bool)
    for a, b in touches:
        idle[a:b] = False
    plain = segment(v, t, GRID, SensationParams(min_frames=1))
    assert len(plain) <= 2  # the resting level holds one contact open
    params = fit_taxel_floor(SensationParams(min_frames=1, floor_quantile=0.5, hot_fraction=0.1), {GRID: v[idle]})
    pf = params.taxel_floor.get(GRID)
    assert [i for i, h in enumerate(pf.hot) if h] == hot
    np.testing.assert_allclose(np.delete(pf.floor, hot), np.delete(resting, hot), atol=3.0)
    got = segment(v, t, GRID, params)
    assert [(c.seq_start, c.seq_end) for c in got] == [(a, b - 1) for a, b in touches]
    identical(live(v, t, GRID, params), got)
    # the floor comes before the dead band: v' = max(0, v - floor), masked taxels read 0
    out = FramePrefilter(GRID, params).apply(v[0], 0.0)
    expect = np.maximum(v[0].astype(np.float64) - np.asarray(pf.floor), 0.0)
    expect[hot] = 0.0
    assert out.tobytes() == expect.astype(np.float32).tobytes()


def test_floor_and_gate_together_with_baseline_and_median_live_equals_batch():
    v, t, touches = spiky_grid(seed=4, T=900)
    fitted = fit_taxel_floor(
        SensationParams(min_taxels=3, floor_quantile=0.9, hot_fraction=0.3, min_frames=1), {GRID: v[:40]}
    )
    from dataclasses import replace

    for params in (fitted, replace(fitted, baseline_tau_s=20.0), replace(fitted, spike_filter="median", min_taxels=2)):
        identical(live(v, t, GRID, params), segment(v, t, GRID, params))
        identical(live(v.astype(np.float64), t, GRID, params), segment(v, t, GRID, params))


def test_stuck_taxel_is_masked_and_all_hot_is_refused():
    v = np.zeros((50, N), np.float32)
    v[:, 5] = 40.0  # stuck above the resting level
    p = fit_taxel_floor(SensationParams(hot_fraction=0.5), {GRID: v})
    assert [i for i, h in enumerate(p.taxel_floor.get(GRID).hot) if h] == [5]
    with pytest.raises(ConfigError, match="every pressure taxel"):
        fit_taxel_floor(
            SensationParams(hot_fraction=0.1),
            {GRID: np.full((20, N), 250.0, np.float32) * (np.arange(20) % 2)[:, None]},
        )
    with pytest.raises(BadInputError, match="shape"):
        fit_taxel_floor(SensationParams(floor_quantile=0.5), {GRID: np.zeros((5, 7))})
    with pytest.raises(ConfigError, match="learnt on"):
        Sensation(["left_upper_arm"], p)  # learnt on GRID only


@pytest.mark.parametrize("part", ["torso", "left_forearm"])
def test_icub_parts_long_contacts_live_equals_batch_with_gate_and_floor(part):
    rng = np.random.default_rng(5)
    skin = SyntheticSkin(part, rng, ParticipantProfile.sample(rng))
    chunks = []
    for kind in ["caress", "hard", "soft", "pinch"] * 3:
        chunks += [skin.idle(int(rng.integers(5, 30))), skin.touch(kind)]
    v = np.concatenate(chunks)
    spikes = rng.random(v.shape) < 0.002
    v = np.where(spikes & taxel_layout(part).taxel, np.float32(255.0), v).astype(np.float32)
    t = 1.0 + np.arange(len(v)) / 50.0
    params = fit_taxel_floor(
        SensationParams(max_frames=60, min_taxels=2, floor_quantile=0.5, hot_fraction=0.2), {part: skin.idle(200)}
    )
    inc, bat = live(v, t, part, params, rate=50.0), segment(v, t, part, params)
    assert len(bat) >= 8 and any(c.truncated for c in bat)
    identical(inc, bat)


def grid_recording(tmp_path):
    """An import file of a 10x10 grid at 10 Hz: 2x2 touches, a full-scale isolated spike on most
    frames, a resting level on some taxels and one hot taxel."""
    from sessions.sources.formats.segments import Segment
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rng = np.random.default_rng(7)
    resting = np.where(rng.random(N) < 0.2, 30.0, 0.0).astype(np.float32)
    v, t, touches = spiky_grid(seed=7, T=1300, spikes_per_frame=1, resting=resting)
    v[rng.random(len(v)) < 0.35, 33] = 220.0  # hot
    labels = ["hard", "soft", "caress", "pinch"]
    segs = [Segment(float(t[a]), float(t[b - 1]), labels[k % 4], k) for k, (a, b) in enumerate(touches)]
    pos = np.stack(np.meshgrid(np.arange(10) * 10.0, np.arange(10) * 10.0), -1).reshape(-1, 2)
    return save_npz(
        make_recording(v, t, positions=pos, segments=segs, metadata={"sensor": "test grid"}), tmp_path / "grid.npz"
    ), len(touches)


def test_cli_flags_learn_the_floor_from_idle_frames_and_carry_it_to_model_and_session(tmp_path):
    from perception.model import TouchModel

    path, n = grid_recording(tmp_path)
    flags = ["--min-frames", 1, "--min-taxels", 3, "--floor-quantile", 0.5, "--hot-fraction", 0.2]
    r = cli("train", "--from", path, "--out", tmp_path / "plain.json", "--min-frames", 1)
    assert r.returncode != 0 and "far fewer contacts" in r.stderr  # spikes and the resting level merge the touches
    r = cli("train", "--from", path, "--out", tmp_path / "m.json", *flags, "--json")
    assert r.returncode == 0, r.stderr
    seg = json.loads(r.stdout)["segmentation"]
    assert (seg["contacts_in_stream"], seg["touches_without_contact"], seg["idle_contacts"]) == (n, 0, 0)
    sens = TouchModel.load(tmp_path / "m.json").sensation
    assert sens.min_taxels == 3 and sens.taxel_floor is not None
    (pf,) = sens.taxel_floor.parts
    assert [i for i, h in enumerate(pf.hot) if h] == [33] and 30 <= max(pf.floor) <= 33
    # auto: its report (provenance) and the learnt floor go into the model file
    r = cli("train", "--from", path, "--out", tmp_path / "auto.json", "--sensation", "auto", "--json")
    assert r.returncode == 0, r.stderr
    auto = TouchModel.load(tmp_path / "auto.json").sensation
    assert auto.min_taxels > 1 and auto.taxel_floor is not None and "spatial gate" in r.stderr
    r = cli("import", "--check", path, *flags)
    assert r.returncode == 0 and "valid" in r.stdout and "no contact" not in r.stdout, r.stdout + r.stderr
    # a recorded run segments with the model's settings, floor included, and records them
    r = cli(
        "run",
        "--model",
        tmp_path / "m.json",
        "--source",
        f"recorded:{path}",
        "--threshold",
        "0.9",
        "--quiet",
        "--json",
        "--out",
        tmp_path / "s",
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((Path(json.loads(r.stdout)["session_dir"]) / "session.json").read_text())
    assert meta["sensation"]["version"] == 3
    assert SensationParams.from_dict(meta["sensation"]).taxel_floor == sens.taxel_floor
    # bad values and a floor that run cannot learn: one line, no traceback
    for bad, what in [
        (["--min-taxels", 0], "min_taxels"),
        (["--floor-quantile", 1.5], "floor_quantile"),
        (["--hot-fraction", -0.1], "hot_fraction"),
    ]:
        r = cli("train", "--from", path, "--out", tmp_path / "bad.json", *bad)
        assert r.returncode != 0 and "Traceback" not in r.stderr and what in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad.json").exists()
    r = cli(
        "run",
        "--model",
        tmp_path / "m.json",
        "--source",
        f"recorded:{path}",
        "--floor-quantile",
        0.6,
        "--quiet",
        "--out",
        tmp_path / "s2",
    )
    assert r.returncode != 0 and "Traceback" not in r.stderr and "no taxel floor was learnt" in r.stderr, r.stderr


def test_auto_uses_floor_and_gate_where_the_idle_frames_show_isolated_spikes(tmp_path):
    from sessions.analysis.evaluation.labelled import load_labelled
    from sessions.analysis.evaluation.segmentation_check import segmentation_check
    from sessions.analysis.evaluation.sensation_search import report_lines

    path, n = grid_recording(tmp_path)
    data = load_labelled([path], sensation="auto")
    p, rep = data.sensation, data.sensation_report
    assert rep["spikes"] and p.min_taxels > 1 and p.taxel_floor is not None and p.floor_quantile == 0.5
    assert p.taxel_floor.get(p.taxel_floor.parts[0].part).hot[33]  # the hot taxel, a far outlier
    assert p.deadband < 10  # the noise above the floor, not the spikes' full scale
    per = data.contacts_per_touch
    assert (per == 1).all() and segmentation_check(data)["idle_contacts"] == 0
    lines = report_lines(rep)
    assert any("spatial gate" in line and "K=1" in line for line in lines)
    # without spikes: no gate (the same touches, the spikes and the hot taxel removed)
    from sessions.sources.formats.reader import load_recording
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rec = load_recording(path)
    v = np.asarray(rec.frames).copy()
    v[v == 255.0] = 0.0
    v[:, 33] = 0.0
    clean = save_npz(
        make_recording(
            v, rec.t, positions=rec.taxel_positions, segments=rec.segments, metadata={"sensor": "test grid"}
        ),
        tmp_path / "clean.npz",
    )
    data = load_labelled([clean], sensation="auto")
    assert not data.sensation_report["spikes"] and data.sensation.min_taxels == 1
    assert (data.contacts_per_touch == 1).all()
