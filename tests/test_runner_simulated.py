"""The simulated participant: instructed touches, wrong touches, per-trial determinism, real-time pacing."""

import time
from itertools import islice

import numpy as np
import pytest

from perception.constants import SKIN_PART_SIZES
from perception.errors import ConfigError
from perception.sensation import Sensation
from sessions.sources.base import SkinSource
from sessions.sources.simulated import SimulatedParticipant


def contacts_of(src, n_frames):
    sens = Sensation(src.parts)
    out = []
    for f in islice(src, n_frames):
        out += sens.update(f)
    return out


def test_is_a_skin_source_streaming_every_part_each_tick():
    src = SimulatedParticipant(seed=1)
    assert isinstance(src, SkinSource) and src.parts == tuple(SKIN_PART_SIZES)
    frames = list(islice(src, 3 * len(src.parts)))
    assert [f.part for f in frames[: len(src.parts)]] == list(src.parts)
    assert {f.seq for f in frames} == {0, 1, 2}
    assert all(f.values.shape == (SKIN_PART_SIZES[f.part],) and f.values.dtype == np.float32 for f in frames)
    assert src.clock() == pytest.approx(2 / 50)


def test_idle_until_instructed_then_touches_of_the_instructed_class():
    src = SimulatedParticipant(parts=("left_upper_arm",), seed=2)
    assert contacts_of(src, 100) == []  # nobody touches before an instruction
    src.instruct("pinch", 1)
    found = contacts_of(src, 500)
    assert len(found) >= 3
    assert {p for _, _, p in src.played} == {"pinch"}
    src.instruct(None)
    before = len(src.played)
    contacts_of(src, 300)
    assert len(src.played) <= before + 1  # at most the touch already under way is finished


def test_wrong_touch_rate():
    src = SimulatedParticipant(parts=("left_upper_arm",), seed=3, wrong_rate=1.0)
    src.instruct("hard", 1)
    contacts_of(src, 800)
    assert src.played and all(played != "hard" for _, _, played in src.played)
    with pytest.raises(ConfigError, match="wrong-touch rate"):
        SimulatedParticipant(wrong_rate=1.5)


def test_a_trial_plays_the_same_whatever_came_before():
    # what resume relies on: trial n's touches depend on (participant seed, n), not on the history
    a = SimulatedParticipant(parts=("torso",), seed=4)
    b = SimulatedParticipant(parts=("torso",), seed=4, t0=100.0, seq0=5000)
    a.instruct("soft", 1)
    contacts_of(a, 400)  # a plays trial 1 first
    a.instruct("caress", 7)
    b.instruct("caress", 7)
    fa = [f.values for f in islice(a, 300)]
    fb = [f.values for f in islice(b, 300)]
    # same touches; only the slow residual drift (continuous in source time) may differ by a unit or two
    assert max(np.abs(x - y).max() for x, y in zip(fa, fb)) <= 4
    assert [p for p in a.played if p[0] == 7] == [p for p in b.played if p[0] == 7]


def test_participants_differ_by_seed():
    profiles = {(p.gain, p.tempo) for p in (SimulatedParticipant(seed=s).profile for s in range(5))}
    assert len(profiles) == 5


def test_realtime_paces_at_50_hz():
    src = SimulatedParticipant(parts=("left_hand",), realtime=True, seed=5)
    t0 = time.time()
    frames = list(islice(src, 26))
    elapsed = time.time() - t0
    assert elapsed >= 25 / 50 - 0.02  # 26 ticks span 25 periods of 20 ms
    due = np.array([f.t_receive for f in frames])
    np.testing.assert_allclose(np.diff(due), 0.02, atol=1e-6)  # scheduled on the 50 Hz grid


def test_unknown_touch_or_part():
    with pytest.raises(ConfigError, match="unknown skin part"):
        SimulatedParticipant(parts=("tail",))
    with pytest.raises(ConfigError, match="unknown touch"):
        SimulatedParticipant().instruct("tickle", 1)
