import numpy as np
import pytest

from perception.constants import COMP_FULL_SCALE, SKIN_PART_SIZES, TOUCH_CLASSES
from perception.errors import ConfigError
from perception.layout import taxel_layout
from perception.sensation import segment
from perception.synthetic import idle_frames, SyntheticSkin, touch_frames
from perception.synthetic_datasets import dataset_contacts, label_contacts, make_dataset
from perception.synthetic_parameters import DATASETS, PARAMETERS, ParticipantProfile, TEST_SETS, TRAINING_SETS


@pytest.mark.parametrize("part", ["left_upper_arm", "right_forearm", "torso", "left_hand"])
def test_touch_frames_look_like_a_comp_port(part):
    rng = np.random.default_rng(1)
    layout = taxel_layout(part)
    for kind in TOUCH_CLASSES:
        v = touch_frames(kind, part, rng)
        assert v.dtype == np.float32 and v.shape[1] == SKIN_PART_SIZES[part]
        assert v.min() >= 0 and v.max() <= COMP_FULL_SCALE
        np.testing.assert_array_equal(v, np.rint(v))  # 8-bit quantised
        assert not np.signbit(v).any()  # no negative zeros
        assert np.all(v[:, ~layout.taxel] == 0)  # thermal pads and absent slots carry nothing
        # idle lead-in before the onset, idle tail after the release
        assert v[0].max() < 10 and v[-1].max() < 10 and v.max() > 20
        (c,) = segment(v, np.arange(len(v)) / PARAMETERS.rate_hz, part)
        assert not c.truncated


def test_idle_frames_have_noise_and_drift_but_no_contact():
    rng = np.random.default_rng(2)
    v = idle_frames("torso", 3000, rng)
    assert v.shape == (3000, 768) and v.dtype == np.float32
    assert 0 < v.max() < 10
    assert segment(v, np.arange(3000) / 50.0, "torso") == []


def test_caress_moves_and_pinch_is_small_and_short():
    rng = np.random.default_rng(3)
    skin = SyntheticSkin("left_upper_arm", rng)
    pos = taxel_layout("left_upper_arm").positions
    v = skin.touch("caress")
    on = np.flatnonzero(v.max(axis=1) > 10)
    c0 = (v[on[0] + 5] @ pos) / v[on[0] + 5].sum()
    c1 = (v[on[-1] - 5] @ pos) / v[on[-1] - 5].sum()
    assert np.linalg.norm(c1 - c0) > 15  # the footprint travelled (layout units ~ mm)

    def features(kind):
        cs = [segment(f, np.arange(len(f)) / 50.0, "left_upper_arm")[0] for f in (skin.touch(kind) for _ in range(10))]
        return np.mean([c.area for c in cs]), np.mean([c.duration for c in cs])

    pinch_area, pinch_duration = features("pinch")
    hard_area, hard_duration = features("hard")
    assert pinch_area < 0.5 * hard_area and pinch_duration < 0.6 * hard_duration


def test_participant_profiles_are_drawn_and_change_the_touch():
    rng = np.random.default_rng(4)
    profiles = [ParticipantProfile.sample(rng) for _ in range(200)]
    gains = np.array([p.gain for p in profiles])
    assert 0.7 < np.median(gains) < 1.3 and gains.std() > 0.05
    strong, weak = ParticipantProfile(gain=1.5), ParticipantProfile(gain=0.7)
    hs = [touch_frames("hard", "left_forearm", np.random.default_rng(s), strong).max() for s in range(5)]
    hw = [touch_frames("hard", "left_forearm", np.random.default_rng(s), weak).max() for s in range(5)]
    assert np.mean(hs) > 1.5 * np.mean(hw)


def test_datasets_are_deterministic_and_on_the_documented_parts():
    assert len(TRAINING_SETS) == 5 and len(TEST_SETS) == 5
    assert all(DATASETS[n][1] == "left_upper_arm" for n in TRAINING_SETS)
    assert all(DATASETS[n][1] != "left_upper_arm" for n in TEST_SETS)
    a, b = make_dataset("test2"), make_dataset("test2")
    np.testing.assert_array_equal(a.frames, b.frames)
    assert a.participant == b.participant
    assert not np.array_equal(make_dataset("test3").frames[:500], a.frames[:500])


def test_every_touch_is_found_by_sensation_and_features_follow_the_paper():
    ds = make_dataset("train1")
    d = label_contacts(segment(ds.frames, ds.t, ds.part), ds.touches, "train1")
    assert d.missed == 0 and d.extra == 0
    assert len(d.labels) == 4 * PARAMETERS.touches_per_class
    mean = {c: d.X[d.labels == c].mean(axis=0) for c in TOUCH_CLASSES}  # (pressure, duration)
    # duration: caress long, pinch short, hard ~ soft
    assert mean["caress"][1] > 2 * mean["hard"][1] and mean["pinch"][1] < 0.5 * mean["hard"][1]
    assert abs(mean["hard"][1] - mean["soft"][1]) < 0.2 * mean["hard"][1]
    # pressure: pinch > hard > soft ~ caress
    assert mean["pinch"][0] > 1.3 * mean["hard"][0] > 1.3 * mean["soft"][0]
    assert abs(mean["soft"][0] - mean["caress"][0]) < 0.4 * mean["soft"][0]


def test_unknown_touch_or_part_is_a_clear_error():
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="unknown touch type"):
        touch_frames("tickle", "torso", rng)
    with pytest.raises(ConfigError, match="unknown skin part"):
        idle_frames("tail", 3, rng)
    with pytest.raises(ConfigError, match="unknown synthetic data set"):
        make_dataset("train9")


def test_segmented_sets_are_cached_on_disk_and_a_damaged_cache_is_regenerated(tmp_path, monkeypatch):
    monkeypatch.setenv("TOUCH_EMOTION_CACHE_DIR", str(tmp_path))
    dataset_contacts.cache_clear()
    try:
        fresh = dataset_contacts("test4")
        (cached_file,) = tmp_path.glob("test4-*.npz")
        dataset_contacts.cache_clear()
        again = dataset_contacts("test4")
        np.testing.assert_array_equal(fresh.X, again.X)
        assert [c.seq_start for c in fresh.contacts] == [c.seq_start for c in again.contacts]
        assert fresh.contacts[3].part == again.contacts[3].part == "torso"
        cached_file.write_bytes(b"damaged")
        dataset_contacts.cache_clear()
        np.testing.assert_array_equal(dataset_contacts("test4").X, fresh.X)
    finally:
        dataset_contacts.cache_clear()
