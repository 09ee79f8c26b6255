from collections import Counter
from itertools import pairwise

import pytest

from perception.constants import ROBOT_THRESHOLDS, TOUCH_CLASSES
from perception.errors import ConfigError
from sessions.session.protocol import Protocol, balanced_latin_square, check_pseudonym, folder_safe


def test_default_is_the_papers_robot_protocol():
    p = Protocol(seed=1)
    plan = p.trials()
    assert p.n_trials == len(plan) == 160
    assert [s.trial for s in plan] == list(range(1, 161))
    assert [s.threshold for s in plan] == [0.3] * 80 + [0.9] * 80
    assert p.thresholds == ROBOT_THRESHOLDS
    for th in ROBOT_THRESHOLDS:
        counts = Counter(s.instructed for s in plan if s.threshold == th)
        assert counts == {t: 20 for t in TOUCH_CLASSES}


def test_randomised_order_is_reproducible_from_the_seed():
    a, b, c = Protocol(seed=7).trials(), Protocol(seed=7).trials(), Protocol(seed=8).trials()
    assert a == b
    assert [s.instructed for s in a] != [s.instructed for s in c]
    # randomised, not blocked: the first block does not start with 20 of the same touch
    assert len({s.instructed for s in a[:20]}) > 1


def test_resolved_draws_and_keeps_a_seed():
    p = Protocol()
    with pytest.raises(ConfigError, match="needs a seed"):
        p.trials()
    r = p.resolved()
    assert isinstance(r.seed, int)
    assert r.resolved() is r
    assert Protocol.from_dict(r.to_dict()).trials() == r.trials()


def test_blocked_order():
    plan = Protocol(order="blocked", trials_per_touch=2, thresholds=(0.5,)).trials()
    assert [s.instructed for s in plan] == ["hard", "hard", "soft", "soft", "caress", "caress", "pinch", "pinch"]


def test_counterbalanced_is_reproducible_and_balanced_across_participants():
    k = len(TOUCH_CLASSES)
    firsts, seconds_after = [], Counter()
    for i in range(k):
        plan = Protocol(order="counterbalanced", participant_index=i, trials_per_touch=3).trials()
        assert plan == Protocol(order="counterbalanced", participant_index=i, trials_per_touch=3).trials()
        block = [s.instructed for s in plan if s.threshold == plan[0].threshold]
        order = block[::3]
        assert block == [t for t in order for _ in range(3)]
        firsts.append(order)
        seconds_after.update(pairwise(order))
    # each touch in each position exactly once across K participants
    for pos in range(k):
        assert sorted(o[pos] for o in firsts) == sorted(TOUCH_CLASSES)
    # and each ordered pair of touches adjacent exactly once (first-order carry-over balance)
    assert set(seconds_after.values()) == {1} and len(seconds_after) == k * (k - 1)


def test_counterbalanced_rotates_the_threshold_order_every_k_participants():
    k = len(TOUCH_CLASSES)
    first = [Protocol(order="counterbalanced", participant_index=i).trials()[0].threshold for i in range(2 * k)]
    assert first == [0.3] * k + [0.9] * k


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_balanced_latin_square(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for r in rows:
        assert sorted(r) == list(range(n))
    for col in zip(*rows[:n]):
        assert sorted(col) == list(range(n))
    pairs = Counter(p for r in rows for p in pairwise(r))
    assert len(set(pairs.values())) == 1 and len(pairs) == n * (n - 1)


def test_configurable_touch_set_thresholds_and_pause():
    p = Protocol(
        touches=("hard", "pinch"), thresholds=(0.5, 0.7, 0.99), trials_per_touch=3, seed=2, inter_trial_pause_s=0.0
    )
    plan = p.trials()
    assert len(plan) == 18 and {s.instructed for s in plan} == {"hard", "pinch"}
    assert [s.threshold for s in plan[::6]] == [0.5, 0.7, 0.99]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"trials_per_touch": 0}, "positive integer"),
        ({"touches": ("hard", "tickle")}, "unknown touch 'tickle'"),
        ({"touches": ()}, "empty"),
        ({"thresholds": (1.0,)}, r"must be in \[0, 1\)"),
        ({"thresholds": (0.3, 0.3)}, "twice"),
        ({"order": "sideways"}, "unknown order"),
        ({"seed": -1}, "non-negative"),
        ({"max_contacts": 0}, "contact cap"),
        ({"max_trial_s": 0}, "time cap"),
    ],
)
def test_bad_protocols_are_clear_errors(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Protocol(**kwargs)


@pytest.mark.parametrize("name", ["P07", "sim01", "participant-3", "Alice", "blue7-fox"])
def test_pseudonyms_accepted(name):
    assert check_pseudonym(name) == name


@pytest.mark.parametrize(
    "name, message",
    [
        ("Jane Doe", "full name"),
        ("jane.doe", "full name"),
        ("Jane_Ann_Doe", "full name"),
        ("jane.doe@example.org", "e-mail"),
        ("", "empty"),
        ("P 07", "only letters"),
    ],
)
def test_pseudonyms_refused(name, message):
    with pytest.raises(ConfigError, match=message):
        check_pseudonym(name)


def test_forced_pseudonym_is_kept_but_folder_name_is_safe():
    assert check_pseudonym("Jane Doe", force=True) == "Jane Doe"
    assert folder_safe("Jane Doe") == "Jane_Doe"
    with pytest.raises(ConfigError):
        check_pseudonym("../x", force=True)
