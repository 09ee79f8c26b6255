import json

import numpy as np
import pytest

from perception.adaptation import AdaptiveTouchModel, adaptation_label
from perception.constants import TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.errors import ConfigError, ModelFileError
from perception.model import TouchModel

MEANS = np.array([[0.5, 1.0], [0.1, 1.0], [0.1, 2.5], [0.6, 0.3]])
COVS = np.array(
    [
        [[0.004, 0.001], [0.001, 0.04]],
        [[0.001, 0.0], [0.0, 0.05]],
        [[0.001, -0.002], [-0.002, 0.3]],
        [[0.01, 0.0], [0.0, 0.005]],
    ]
)


def sample(rng, n, shift=(0.0, 0.0)):
    X = np.concatenate([rng.multivariate_normal(m + shift, c, n) for m, c in zip(MEANS, COVS)])
    return X, np.repeat(np.array(TOUCH_CLASSES), n)


@pytest.fixture(scope="module")
def prior():
    return TouchModel().fit(*sample(np.random.default_rng(0), 300))


def batch_niw(prior, kappa0, nu0, X, y):
    """The NIW posterior written out from sufficient statistics of all contacts at once:
    the prior as kappa0 pseudo-contacts at the trained mean, plus the participant's contacts."""
    d = X.shape[1]
    out = []
    for k, c in enumerate(TOUCH_CLASSES):
        Xk = X[y == c]
        n = len(Xk)
        m0, psi0 = prior.means_[k], prior.covariances_[k] * (nu0 - d - 1)
        kappa_n = kappa0 + n
        mu_n = (kappa0 * m0 + Xk.sum(axis=0)) / kappa_n
        # Psi_n = Psi0 + sum x x^T + kappa0 m0 m0^T - kappa_n mu_n mu_n^T (the raw-moment form)
        psi_n = psi0 + Xk.T @ Xk + kappa0 * np.outer(m0, m0) - kappa_n * np.outer(mu_n, mu_n)
        out.append((kappa_n, nu0 + n, mu_n, psi_n))
    return out


def test_sequential_updates_equal_one_batch_posterior(prior):
    rng = np.random.default_rng(1)
    X, y = sample(rng, 12, shift=(0.05, 0.3))
    perm = rng.permutation(len(X))
    X, y = X[perm], y[perm]
    model = AdaptiveTouchModel(prior, kappa0=5.0, nu0=9.0)
    for lo in range(0, len(X), 5):  # trial by trial, in recorded order
        model.update(X[lo : lo + 5], y[lo : lo + 5])
    for k, (kappa_n, nu_n, mu_n, psi_n) in enumerate(batch_niw(prior, 5.0, 9.0, X, y)):
        assert model.kappa_[k] == kappa_n and model.nu_[k] == nu_n
        np.testing.assert_allclose(model.means_[k], mu_n, rtol=1e-12)
        np.testing.assert_allclose(model.psi_[k], psi_n, rtol=1e-9, atol=1e-12)
    assert model.n_adapted_.tolist() == [12] * 4
    assert model.version_ == len(range(0, len(X), 5))


def test_predictive_is_the_student_t_and_tends_to_the_participant(prior):
    from scipy import stats

    rng = np.random.default_rng(2)
    X, y = sample(rng, 40, shift=(0.1, 0.5))
    model = AdaptiveTouchModel(prior, kappa0=3.0).update(X, y)
    d = 2
    x = X[:7]
    lp = model.log_predictive(x)
    for k in range(4):
        df = model.nu_[k] - d + 1
        scale = model.psi_[k] * (model.kappa_[k] + 1) / (model.kappa_[k] * df)
        np.testing.assert_allclose(lp[:, k], stats.multivariate_t(model.means_[k], scale, df=df).logpdf(x), rtol=1e-10)
    # 40 contacts against 3 pseudo-contacts: the posterior mean sits near the participant's mean
    np.testing.assert_allclose(model.means_, MEANS + (0.1, 0.5), atol=0.1)
    test_X, test_y = sample(rng, 200, shift=(0.1, 0.5))
    adapted_acc = (np.asarray(TOUCH_CLASSES)[model.predict_proba(test_X).argmax(1)] == test_y).mean()
    fixed_acc = (prior.predict(test_X) == test_y).mean()
    assert adapted_acc > fixed_acc + 0.05


def test_infinite_prior_strength_keeps_the_fixed_models_decisions(prior):
    rng = np.random.default_rng(3)
    learn_X, learn_y = sample(rng, 30, shift=(0.2, 1.0))  # a very different participant
    test_X, _ = sample(rng, 50, shift=(0.1, 0.4))
    inf_model = AdaptiveTouchModel(prior, kappa0=np.inf, nu0=np.inf).update(learn_X, learn_y)
    np.testing.assert_array_equal(inf_model.log_predictive(test_X), prior.log_likelihood(test_X))
    # a finite but very large strength (1e9 pseudo-contacts) decides the same trials the same way
    big = AdaptiveTouchModel(prior, kappa0=1e9).update(learn_X, learn_y)
    for thr in (0.3, 0.9, 0.99):
        for lo in range(0, len(test_X), 10):
            fixed, adapted = TrialBelief(thr), TrialBelief(thr)
            for x in test_X[lo : lo + 10]:
                if fixed.done:
                    break
                fixed.observe(prior.log_likelihood(x[None])[0])
                adapted.observe(big.log_predictive(x[None])[0])
            assert (fixed.decision, fixed.n_contacts, fixed.forced) == (
                adapted.decision,
                adapted.n_contacts,
                adapted.forced,
            )
    # and a small strength does move the decisions on that participant
    small = AdaptiveTouchModel(prior, kappa0=2.0).update(learn_X, learn_y)
    assert (small.log_predictive(test_X).argmax(1) != prior.log_likelihood(test_X).argmax(1)).any()


def test_participant_model_file_round_trip(prior, tmp_path):
    rng = np.random.default_rng(4)
    X, y = sample(rng, 6)
    model = AdaptiveTouchModel(prior, kappa0=7.5).update(X[:10], y[:10]).update(X[10:], y[10:])
    path = model.save(tmp_path / "participant_model.json")
    back = AdaptiveTouchModel.load(path)
    assert (back.kappa0, back.nu0, back.version_, back.classes, back.features) == (
        7.5,
        7.5 + 3,
        2,
        model.classes,
        model.features,
    )
    for a in ("kappa_", "nu_", "means_", "psi_", "n_adapted_"):
        np.testing.assert_array_equal(getattr(back, a), getattr(model, a))
    test_X, _ = sample(rng, 5)
    np.testing.assert_array_equal(back.log_predictive(test_X), model.log_predictive(test_X))
    # continuing from the file equals continuing in memory
    more_X, more_y = sample(rng, 3)
    np.testing.assert_allclose(back.update(more_X, more_y).psi_, model.update(more_X, more_y).psi_, rtol=1e-14)
    inf = AdaptiveTouchModel(prior, np.inf, np.inf)
    assert AdaptiveTouchModel.from_dict(json.loads(json.dumps(inf.to_dict()))).infinite
    # broken files: one-line errors
    data = model.to_dict()
    data["per_class"]["hard"]["psi"] = [[1.0, 2.0], [2.0, 1.0]]  # not positive definite
    with pytest.raises(ModelFileError, match="positive definite"):
        AdaptiveTouchModel.from_dict(data)
    path.write_text(path.read_text()[:50])
    with pytest.raises(ModelFileError, match="corrupt or truncated"):
        AdaptiveTouchModel.load(path)
    with pytest.raises(ModelFileError, match="not a participant model"):
        AdaptiveTouchModel.from_dict(prior.to_dict())


def test_bad_hyper_parameters_and_labels(prior):
    with pytest.raises(ConfigError, match="kappa0"):
        AdaptiveTouchModel(prior, kappa0=0)
    with pytest.raises(ConfigError, match="nu0"):
        AdaptiveTouchModel(prior, kappa0=5, nu0=3)
    assert adaptation_label("off", "hard", "soft", 1.0) is None
    assert adaptation_label("supervised", "hard", "soft", 0.1) == "hard"
    assert adaptation_label("confident", "hard", "soft", 0.95, 0.9) == "soft"
    assert adaptation_label("confident", "hard", "soft", 0.85, 0.9) is None
    assert adaptation_label("confident", "hard", None, 0.99, 0.9) is None
    model = AdaptiveTouchModel(prior)
    assert model.update(np.empty((0, 2)), []).version_ == 0
