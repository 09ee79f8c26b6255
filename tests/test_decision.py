import numpy as np
import pytest

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, TOUCH_CLASSES
from perception.decision import TrialBelief, run_trials, update_posterior, uniform_log_prior
from perception.errors import BadInputError, ConfigError


def direct_posteriors(likelihoods):
    """Paper eq. 1-4 with plain probabilities (no logs)."""
    prior = np.full(4, 1 / 4)  # eq. 2
    out = []
    for lik in likelihoods:
        marginal = np.sum(lik * prior)  # eq. 4
        prior = lik * prior / marginal  # eq. 1
        out.append(prior)
    return np.array(out)


def test_sequential_update_matches_eq_1_to_4():
    rng = np.random.default_rng(0)
    lik = rng.uniform(0.01, 3.0, size=(12, 4))
    log_post = uniform_log_prior()
    for step, expected in enumerate(direct_posteriors(lik)):
        log_post = update_posterior(log_post, np.log(lik[step]))
        np.testing.assert_allclose(np.exp(log_post), expected, rtol=1e-10)


def test_log_space_does_not_underflow():
    b = TrialBelief(0.9999, max_contacts=500)
    ll = np.array([-800.0, -810.0, -820.0, -830.0])  # exp() underflows to 0 in linear space
    b.observe(ll)
    assert b.decided and b.decision == "hard"
    np.testing.assert_allclose(b.posterior.sum(), 1.0)


def test_threshold_zero_decides_on_the_first_contact():
    b = TrialBelief(0.0)
    assert not b.done and b.decision is None
    b.observe(np.log([0.26, 0.25, 0.25, 0.24]))
    assert b.decided and not b.forced and b.n_contacts == 1 and b.decision == "hard"


def test_threshold_099_accumulates_until_crossed():
    lik = np.array([0.4, 0.3, 0.2, 0.1])
    post = direct_posteriors([lik] * 30)
    need = int(np.argmax(post.max(axis=1) > 0.99)) + 1
    b = TrialBelief(0.99)
    for i in range(need):
        assert not b.done
        b.observe(np.log(lik))
    assert b.decided and b.n_contacts == need and b.decision == "hard"
    assert b.confidence > 0.99 and post[need - 2].max() <= 0.99
    with pytest.raises(BadInputError, match="already ended"):
        b.observe(np.log(lik))
    b.reset()
    assert not b.done and b.n_contacts == 0
    np.testing.assert_allclose(b.posterior, 0.25)


def test_forced_trial_at_the_cap_is_undecided():
    b = TrialBelief(0.99, max_contacts=5)
    for _ in range(5):
        b.observe(np.zeros(4))  # uninformative contacts
    assert b.forced and not b.decided and b.decision is None
    d = b.decision_event(trial=3, t=12.5)
    assert d.forced and d.touch is None and d.contacts_used == 5 and d.threshold == 0.99
    assert TrialBelief(0.5).max_contacts == DEFAULT_MAX_CONTACTS_PER_TRIAL


def test_bad_inputs():
    with pytest.raises(ConfigError):
        TrialBelief(1.0)
    with pytest.raises(ConfigError):
        TrialBelief(0.5, max_contacts=0)
    b = TrialBelief(0.5)
    with pytest.raises(BadInputError, match="shape"):
        b.observe(np.zeros(3))
    with pytest.raises(BadInputError, match="NaN"):
        b.observe(np.array([0.0, np.nan, 0.0, 0.0]))
    assert b.n_contacts == 0


def test_run_trials_agrees_with_trial_belief_on_the_same_draws():
    rng = np.random.default_rng(5)
    labels = np.repeat(np.arange(4), 30)
    ll = rng.normal(0, 1, size=(120, 4)) + 1.2 * np.eye(4)[labels]
    thresholds = [0.0, 0.5, 0.9, 0.99]
    res = run_trials(ll, labels, thresholds, 200, rng, max_contacts=8)
    # replay the same trials one by one with TrialBelief
    rng2 = np.random.default_rng(5)
    rng2.normal(0, 1, size=(120, 4))
    from perception.decision import draw_trials

    true, draws = draw_trials(labels, len(thresholds), 200, rng2, 8)
    np.testing.assert_array_equal(true, res.true)
    for h, thr in enumerate(thresholds):
        for i in range(200):
            b = TrialBelief(thr, max_contacts=8)
            for j in draws[h, i]:
                b.observe(ll[j])
                if b.done:
                    break
            assert res.contacts[h, i] == b.n_contacts
            assert res.decided[h, i] == (TOUCH_CLASSES.index(b.decision) if b.decided else -1)
    assert np.all(res.contacts[0] == 1)  # threshold 0: first contact
    assert res.accuracy[-1] > res.accuracy[0]
    assert res.confusion(3).sum() == 200 and res.confusion(3)[:, 4].sum() == res.forced[3]
    assert res.contacts_histogram().sum(axis=1).tolist() == [200] * 4


def test_lazy_trial_draws_give_the_same_trials_as_drawn_indices():
    """TrialDraws (indices computed only for running trials) consumes the random stream as
    draw_trials does and decides every trial exactly as the fully drawn (H, N, C) indices do."""
    from perception.decision import TrialDraws, draw_trials

    rng = np.random.default_rng(11)
    labels = np.repeat(np.arange(4), [7, 30, 3, 19])  # unequal pools: offsets differ per class
    ll = rng.normal(0, 1, size=(len(labels), 4)) + 0.8 * np.eye(4)[labels]
    thresholds = [0.0, 0.6, 0.9, 0.999]
    lazy = TrialDraws.draw(labels, len(thresholds), 300, np.random.default_rng(3), 12)
    true, draws = draw_trials(labels, len(thresholds), 300, np.random.default_rng(3), 12)
    np.testing.assert_array_equal(lazy.true, true)
    np.testing.assert_array_equal(lazy.indices(), draws)
    assert np.all(labels[draws] == true[:, :, None])  # every drawn contact is of the trial's class
    a = run_trials(ll, labels, thresholds, 300, None, 12, draws=lazy)
    b = run_trials(ll, labels, thresholds, 300, None, 12, draws=draws, true=true)
    for name in ("true", "decided", "contacts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert 0 < a.forced[-1] < 300 and a.contacts[-1].max() == 12  # the cap is reached: all steps ran
