import json

import numpy as np
import pytest

from perception.constants import TOUCH_CLASSES
from perception.errors import BadInputError, ModelFileError
from perception.model import MODEL_VERSION, TouchModel, default_model


def gaussian_data(rng, n=4000):
    means = np.array([[0.5, 1.0], [0.1, 1.0], [0.1, 2.5], [0.6, 0.3]])
    covs = np.array(
        [
            [[0.004, 0.001], [0.001, 0.04]],
            [[0.001, 0.0], [0.0, 0.05]],
            [[0.001, -0.002], [-0.002, 0.3]],
            [[0.01, 0.0], [0.0, 0.005]],
        ]
    )
    X = np.concatenate([rng.multivariate_normal(m, c, n) for m, c in zip(means, covs)])
    y = np.repeat(np.array(TOUCH_CLASSES), n)
    return X, y, means, covs


def test_fit_recovers_known_gaussians():
    X, y, means, covs = gaussian_data(np.random.default_rng(0))
    m = TouchModel(regularisation=0).fit(X, y)
    np.testing.assert_allclose(m.means_, means, atol=0.01)
    # each covariance element within 5 standard errors (sqrt(s_ii s_jj / n) bounds it)
    d = np.diagonal(covs, axis1=1, axis2=2)
    se = np.sqrt(d[:, :, None] * d[:, None, :] * 2 / 4000)
    assert np.all(np.abs(m.covariances_ - covs) < 5 * se)
    # the default regularisation moves a healthy covariance by about 0.1 % of the pooled variance
    reg = TouchModel().fit(X, y)
    np.testing.assert_allclose(
        reg.covariances_ - m.covariances_,
        np.zeros_like(covs) + np.diag(1e-3 * X.var(axis=0) + 1e-12),
        rtol=1e-6,
        atol=1e-15,
    )
    assert m.counts_.tolist() == [4000] * 4


def test_log_likelihood_is_eq_3_and_predict_proba_normalises():
    X, y, *_ = gaussian_data(np.random.default_rng(1), 200)
    m = TouchModel().fit(X, y)
    ll = m.log_likelihood(X[:50])
    for k in range(4):  # eq. 3 written out: 1 / (2 pi |S|^1/2) exp(-1/2 (x - mu)^T S^-1 (x - mu))
        diff = X[:50] - m.means_[k]
        inv, det = np.linalg.inv(m.covariances_[k]), np.linalg.det(m.covariances_[k])
        direct = np.exp(-0.5 * np.einsum("ni,ij,nj->n", diff, inv, diff)) / (2 * np.pi * np.sqrt(det))
        np.testing.assert_allclose(np.exp(ll[:, k]), direct, rtol=1e-9)
    p = m.predict_proba(X[:50])
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert (m.predict(X) == y).mean() > 0.9


def test_marginal_is_the_sub_gaussian_and_equals_a_fit_on_one_feature():
    X, y, *_ = gaussian_data(np.random.default_rng(2), 300)
    both = TouchModel(regularisation=0).fit(X, y)
    dur = both.marginal(["duration"])
    direct = TouchModel(["duration"], regularisation=0).fit(X[:, 1:], y)
    assert dur.features == ("duration",)
    np.testing.assert_allclose(dur.means_, direct.means_)
    np.testing.assert_allclose(dur.covariances_, direct.covariances_, atol=1e-10)
    np.testing.assert_allclose(dur.log_likelihood(X[:5, 1]), direct.log_likelihood(X[:5, 1:]), atol=1e-8)


def test_regularisation_makes_a_degenerate_class_usable():
    X = np.array([[0.5, 1.0], [0.5, 1.0], [0.1, 1.0], [0.1, 2.0], [0.1, 2.5], [0.6, 0.3]])
    y = ["hard", "hard", "soft", "caress", "caress", "pinch"]  # identical hard contacts, single others
    m = TouchModel().fit(X, y)
    assert np.all(np.linalg.eigvalsh(m.covariances_) > 0)
    assert np.all(np.isfinite(m.log_likelihood(X)))


def test_empty_training_class_and_bad_inputs_are_clear_errors():
    X = np.array([[0.5, 1.0], [0.1, 1.0], [0.1, 2.0]])
    with pytest.raises(BadInputError, match="no training contacts for class.*pinch"):
        TouchModel().fit(X, ["hard", "soft", "caress"])
    with pytest.raises(BadInputError, match="unknown touch label"):
        TouchModel().fit(X, ["hard", "soft", "tickle"])
    with pytest.raises(BadInputError, match="NaN/inf"):
        TouchModel().fit(np.array([[np.nan, 1.0]] * 4), list(TOUCH_CLASSES))
    with pytest.raises(BadInputError, match="shape"):
        TouchModel().fit(X[:, :1], ["hard", "soft", "caress"])


def test_json_round_trip(tmp_path):
    X, y, *_ = gaussian_data(np.random.default_rng(3), 100)
    m = TouchModel(["duration", "pressure"]).fit(X, y)
    assert m.features == ("pressure", "duration")  # canonical order
    path = m.save(tmp_path / "m.json")
    data = json.loads(path.read_text())
    assert data["version"] == MODEL_VERSION and data["features"] == ["pressure", "duration"]
    assert set(data["units"]) == {"pressure", "duration"}
    assert data["per_class"]["pinch"]["count"] == 100
    assert data["training_hash"].startswith("sha256:")
    back = TouchModel.load(path)
    np.testing.assert_array_equal(back.means_, m.means_)
    np.testing.assert_array_equal(back.covariances_, m.covariances_)
    np.testing.assert_array_equal(back.log_likelihood(X), m.log_likelihood(X))
    assert back.training_hash == m.training_hash
    # the hash depends on the data
    assert TouchModel().fit(X[::-1], y[::-1]).training_hash != m.training_hash


def test_bad_model_files(tmp_path):
    X, y, *_ = gaussian_data(np.random.default_rng(4), 50)
    good = TouchModel().fit(X, y).save(tmp_path / "good.json").read_text()
    cases = {
        "missing": None,
        "truncated": good[: len(good) // 2],
        "empty": "",
        "corrupt": "\x00\x01garbage{",
        "wrong_version": good.replace(f'"version": {MODEL_VERSION}', '"version": 99'),
        "not_model": json.dumps({"hello": 1}),
        "missing_field": json.dumps({k: v for k, v in json.loads(good).items() if k != "per_class"}),
        "nan": good.replace(str(json.loads(good)["per_class"]["hard"]["mean"][0]), "NaN", 1),
    }
    messages = {
        "missing": "not found",
        "truncated": "corrupt or truncated",
        "empty": "empty",
        "corrupt": "corrupt or truncated",
        "wrong_version": "version 99",
        "not_model": "not a touch model",
        "missing_field": "missing or malformed",
        "nan": "NaN",
    }
    for name, text in cases.items():
        p = tmp_path / f"{name}.json"
        if text is not None:
            p.write_text(text)
        with pytest.raises(ModelFileError, match=messages[name]):
            TouchModel.load(p)


def test_shipped_default_model():
    m = default_model()
    assert m.features == ("pressure", "duration")
    assert m.counts_.min() > 0 and m.training_hash.startswith("sha256:")
