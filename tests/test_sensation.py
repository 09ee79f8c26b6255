import numpy as np
import pytest

from perception.constants import FEATURES, SKIN_PART_SIZES
from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame
from perception.layout import taxel_layout
from perception.sensation import segment, Sensation
from perception.sensation_settings import SensationParams
from perception.synthetic import SyntheticSkin
from perception.synthetic_parameters import ParticipantProfile

PART = "left_upper_arm"
N = SKIN_PART_SIZES[PART]
P = SensationParams()
RATE = 50.0  # the iCub ports' nominal rate (what Sensation uses for iCub parts given no rate)


def frames_with(spec, n_frames, part=PART):
    """(T, n) frames: spec = list of (first, last_inclusive, taxel indices, raw value)."""
    v = np.zeros((n_frames, SKIN_PART_SIZES[part]), np.float32)
    for a, b, taxels, value in spec:
        v[a : b + 1, taxels] = value
    return v


def run_incremental(values, part=PART, params=P, t=None):
    s = Sensation([part], params)
    t = np.arange(len(values)) / RATE if t is None else t
    out = []
    for k, row in enumerate(values):
        out += s.update(SkinFrame(part, k, float(t[k]), 0.0, row))
    return out + s.flush()


def taxels(part=PART):
    return np.flatnonzero(taxel_layout(part).taxel)


def test_known_contact_features():
    tx = taxels()[:3]
    # frames 10..29 active: two taxels at 102 raw, one at 52 raw (dead band 2 -> 100 and 50)
    v = frames_with([(10, 29, tx[:2], 102.0), (10, 29, tx[2:], 52.0)], 60)
    (c,) = run_incremental(v)
    scale = 255 - P.deadband
    assert (c.seq_start, c.seq_end) == (10, 29)
    assert c.t_start == pytest.approx(10 / RATE) and c.t_end == pytest.approx(29 / RATE)
    assert c.duration == pytest.approx(20 / RATE)
    assert c.pressure == pytest.approx((100 + 100 + 50) / 3 / scale)
    assert c.peak == pytest.approx(100 / scale)
    assert c.area == 3
    pos = taxel_layout(PART).positions[tx].astype(float)
    expected = (100 * pos[0] + 100 * pos[1] + 50 * pos[2]) / 250
    np.testing.assert_allclose(c.centroid, expected, rtol=1e-9)
    assert not c.truncated


def test_features_beyond_the_paper_on_a_registered_grid():
    # a 4 x 4 grid at 10 mm pitch: a press that moves one taxel per frame along a row, pressing
    # twice (a dip between the onset and offset levels keeps one contact, with two peaks)
    from perception.layout import register_layout

    grid = np.stack(np.meshgrid(np.arange(4) * 10.0, np.arange(4) * 10.0), -1).reshape(-1, 2)
    register_layout("test_grid4", grid, neighbour_distance=10.5)
    assert taxel_layout("test_grid4").pitch == 10.0
    v = np.zeros((12, 16), np.float32)
    level = [0, 0, 100, 200, 120, 10, 150, 60, 0, 0, 0, 0]  # raw; offset level 2 + 6.3, onset 2 + 12.65
    for k, value in enumerate(level):
        if value:
            v[k, [k % 4, k % 4 + 4]] = value  # two taxels (one column of the grid) move along x
    t = np.arange(12) / 10.0
    (c,) = segment(v, t, "test_grid4", SensationParams(min_frames=1))
    (live,) = run_incremental(v, part="test_grid4", t=t, params=SensationParams(min_frames=1, rate_hz=10.0))
    assert live.to_dict() == c.to_dict()
    assert (c.seq_start, c.seq_end, c.area) == (2, 7, 2)
    assert c.area_mm2 == pytest.approx(2 * 100.0)
    assert c.peaks == 2  # 200 then 150, the dip to 10 is below the onset - offset band from both
    assert c.rise_time == pytest.approx(0.1)  # frame 3 (the 200) is 0.1 s after frame 2
    xs = [(k % 4) * 10.0 for k in range(2, 8)]
    assert c.travel == pytest.approx(sum(abs(b - a) for a, b in zip(xs, xs[1:])))
    assert c.speed == pytest.approx(c.travel / c.duration)
    assert c.spread == pytest.approx(5.0)  # two equal taxels 10 mm apart: 5 mm from their centroid
    assert c.mean_area_mm2 == pytest.approx(200.0) and c.fall_time == pytest.approx(0.4)
    assert c.sustain == pytest.approx(np.mean([98, 198, 118, 8, 148, 58]) / 198)


def test_hysteresis_keeps_one_contact_through_a_dip_between_thresholds():
    tx = taxels()[:1]
    on, mid = 2 + 0.08 * 253, 2 + 0.035 * 253  # above onset; between offset and onset
    v = frames_with([(5, 14, tx, on), (15, 19, tx, mid), (20, 29, tx, on)], 50)
    (c,) = run_incremental(v)
    assert (c.seq_start, c.seq_end) == (5, 29)
    # below offset in the dip: two contacts
    low = 2 + 0.01 * 253
    v = frames_with([(5, 14, tx, on), (15, 19, tx, low), (20, 29, tx, on)], 50)
    assert [(c.seq_start, c.seq_end) for c in run_incremental(v)] == [(5, 14), (20, 29)]
    # between offset and onset only: never starts a contact
    assert run_incremental(frames_with([(5, 30, tx, mid)], 50)) == []


def test_min_and_max_contact_length():
    tx = taxels()[:2]
    params = SensationParams(min_frames=4, max_frames=10)
    short = frames_with([(5, 7, tx, 100.0)], 30)  # 3 frames < 4
    assert run_incremental(short, params=params) == []
    ok = frames_with([(5, 8, tx, 100.0)], 30)  # 4 frames
    assert len(run_incremental(ok, params=params)) == 1
    long = frames_with([(5, 30, tx, 100.0), (40, 45, tx, 100.0)], 60)
    c1, c2 = run_incremental(long, params=params)
    # cut at 10 frames, the rest of the press ignored until release, then a new contact
    assert (c1.seq_start, c1.seq_end, c1.truncated) == (5, 14, True)
    assert (c2.seq_start, c2.seq_end, c2.truncated) == (40, 45, False)


def test_thermal_pads_and_absent_slots_are_ignored():
    layout = taxel_layout(PART)
    thermal = np.flatnonzero(layout.thermal)
    absent = np.flatnonzero(~layout.taxel & ~layout.thermal)
    assert len(absent) > 0
    v = frames_with([(5, 30, thermal, 200.0), (5, 30, absent, 200.0)], 40)
    assert run_incremental(v) == []
    assert segment(v, np.arange(40) / RATE, PART) == []


def test_contact_open_at_end_of_stream_is_flushed_as_truncated():
    v = frames_with([(30, 39, taxels()[:2], 80.0)], 40)
    (c,) = run_incremental(v)
    assert c.truncated and c.seq_end == 39
    (b,) = segment(v, np.arange(40) / RATE, PART)
    assert b.truncated and b.seq_end == 39


def test_incremental_equals_batch_on_synthetic_touches():
    rng = np.random.default_rng(7)
    skin = SyntheticSkin("left_forearm", rng, ParticipantProfile.sample(rng))
    chunks = []
    for kind in ["hard", "caress", "soft", "pinch", "hard", "caress", "pinch", "soft"]:
        chunks += [skin.idle(int(rng.integers(10, 40))), skin.touch(kind)]
    v = np.concatenate(chunks)
    t = 3.0 + np.arange(len(v)) / RATE
    inc = run_incremental(v, part="left_forearm", t=t)
    bat = segment(v, t, "left_forearm")
    assert len(inc) == len(bat) == 8
    for a, b in zip(inc, bat):
        assert (a.index, a.seq_start, a.seq_end, a.t_start, a.t_end, a.area, a.truncated) == (
            b.index,
            b.seq_start,
            b.seq_end,
            b.t_start,
            b.t_end,
            b.area,
            b.truncated,
        )
        # identical, not just close: live and batch compute features with the same code
        assert (a.pressure, a.duration, a.peak) == (b.pressure, b.duration, b.peak)
        np.testing.assert_array_equal(a.centroid, b.centroid)
        assert a.features(FEATURES).tobytes() == b.features(FEATURES).tobytes()


def test_contact_index_counts_over_parts():
    s = Sensation(["left_upper_arm", "torso"])
    got = []
    for k in range(40):
        for part in ("left_upper_arm", "torso"):
            v = np.zeros(SKIN_PART_SIZES[part], np.float32)
            if (part == "torso" and 5 <= k < 15) or (part == "left_upper_arm" and 10 <= k < 25):
                v[taxels(part)[:3]] = 90.0
            got += s.update(SkinFrame(part, k, k / RATE, 0.0, v))
    assert [(c.part, c.index) for c in got] == [("torso", 0), ("left_upper_arm", 1)]


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros(N - 1, np.float32), "shape"),
        (np.full(N, np.nan, np.float32), "NaN/inf"),
        (np.where(np.arange(N) == 3, np.inf, 0).astype(np.float32), "NaN/inf"),
        (np.full(N, 300.0, np.float32), "outside"),
        (np.full(N, -1.0, np.float32), "outside"),
    ],
)
def test_bad_frames_raise_and_leave_state_unchanged(bad, message):
    tx = taxels()[:2]
    good = frames_with([(2, 9, tx, 100.0)], 15)
    s = Sensation([PART])
    out = []
    for k, row in enumerate(good):
        if k == 5:
            with pytest.raises(BadInputError, match=message):
                s.update(SkinFrame(PART, 99, k / RATE, 0.0, bad))
        out += s.update(SkinFrame(PART, k, k / RATE, 0.0, row))
    assert [(c.seq_start, c.seq_end) for c in out] == [(2, 9)]


def test_time_going_backwards_is_rejected():
    s = Sensation([PART])
    v = np.zeros(N, np.float32)
    s.update(SkinFrame(PART, 0, 1.0, 0.0, v))
    with pytest.raises(BadInputError, match="not after"):
        s.update(SkinFrame(PART, 1, 0.5, 0.0, v))
    with pytest.raises(BadInputError, match="not after"):
        s.update(SkinFrame(PART, 1, float("nan"), 0.0, v))
    s.update(SkinFrame(PART, 1, 1.02, 0.0, v))  # still usable
    with pytest.raises(BadInputError, match="strictly increasing"):
        segment(np.zeros((3, N), np.float32), np.array([0.0, 0.02, 0.01]), PART)


def test_unknown_part_and_bad_params():
    s = Sensation([PART])
    with pytest.raises(BadInputError, match="does not handle"):
        s.update(SkinFrame("torso", 0, 0.0, 0.0, np.zeros(768, np.float32)))
    with pytest.raises(ConfigError):
        SensationParams(onset=0.02, offset=0.03)
    with pytest.raises(ConfigError):
        Sensation(["left_tail"])


def test_float64_frames_give_the_same_contacts():
    rng = np.random.default_rng(11)
    skin = SyntheticSkin(PART, rng)
    v = np.concatenate([skin.idle(20), skin.touch("hard"), skin.idle(10), skin.touch("pinch")])
    a = run_incremental(v)
    b = run_incremental(v.astype(np.float64))
    assert [(c.seq_start, c.seq_end, c.pressure, c.area) for c in a] == [
        (c.seq_start, c.seq_end, c.pressure, c.area) for c in b
    ]
    assert len(a) == 2


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_range_limits_are_exact(dtype):
    s = Sensation([PART])
    ok = np.zeros(N, dtype)
    ok[taxels()[0]] = 255.0
    ok[taxels()[1]] = -0.0  # a negative zero is zero, in range
    s.update(SkinFrame(PART, 0, 0.0, 0.0, ok))
    for k, bad in enumerate([np.nextafter(dtype(255), dtype(300)), -np.finfo(dtype).tiny, -np.inf]):
        v = np.zeros(N, dtype)
        v[taxels()[2]] = bad
        with pytest.raises(BadInputError, match="outside|NaN/inf"):
            s.update(SkinFrame(PART, k + 1, 0.1 + k, 0.0, v))
    # a strided (non-contiguous) frame takes the general path and is checked the same way
    wide = np.zeros((N, 2), dtype)
    wide[taxels()[3], 0] = 300.0
    with pytest.raises(BadInputError, match="outside"):
        s.update(SkinFrame(PART, 9, 10.0, 0.0, wide[:, 0]))


def test_values_at_the_thresholds_segment_alike_live_and_batch():
    onset_level = P.deadband + P.onset_raw  # not above the onset: no contact starts
    tx = taxels()[:1]
    for level, expected in [(onset_level, 0), (np.nextafter(np.float32(onset_level), np.float32(300)), 1)]:
        v = frames_with([(5, 20, tx, level)], 30)
        assert len(run_incremental(v)) == len(segment(v, np.arange(30) / RATE, PART)) == expected


@pytest.mark.parametrize("part", ["torso", "left_forearm", "right_upper_arm", "left_hand"])
def test_incremental_equals_batch_bit_for_bit_on_long_and_truncated_contacts(part):
    # many touches (long caresses included) and a short max_frames so some contacts are cut:
    # every feature, the centroid too, must be the same bits live and batch
    rng = np.random.default_rng(11)
    skin = SyntheticSkin(part, rng, ParticipantProfile.sample(rng))
    chunks = []
    for kind in ["caress", "hard", "soft", "pinch"] * 4:
        chunks += [skin.idle(int(rng.integers(5, 30))), skin.touch(kind)]
    v = np.concatenate(chunks)
    t = 1.0 + np.arange(len(v)) / RATE
    params = SensationParams(max_frames=120)
    inc = run_incremental(v, part=part, t=t, params=params)
    bat = segment(v, t, part, params)
    assert len(inc) == len(bat) >= 16
    assert any(c.truncated for c in bat) and max(c.seq_end - c.seq_start + 1 for c in bat) == 120
    for a, b in zip(inc, bat):
        assert (
            a.index,
            a.seq_start,
            a.seq_end,
            a.t_start,
            a.t_end,
            a.area,
            a.truncated,
            a.pressure,
            a.duration,
            a.peak,
        ) == (b.index, b.seq_start, b.seq_end, b.t_start, b.t_end, b.area, b.truncated, b.pressure, b.duration, b.peak)
        assert a.centroid.tobytes() == b.centroid.tobytes()
        # the features beyond the paper too (blocks of _Accumulator.BLOCK frames vs one array)
        assert a.features(FEATURES).tobytes() == b.features(FEATURES).tobytes()
        assert a.to_dict() == b.to_dict()
    assert any(c.travel > 0 and c.peaks >= 1 for c in bat)
