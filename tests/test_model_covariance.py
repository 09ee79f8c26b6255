"""Class models over many features: shrinkage covariances, model file v2 (feature set, estimator),
version-1 files, and the sequential Bayes / adaptation over any feature count."""

import json

import numpy as np
import pytest

from perception.adaptation import AdaptiveTouchModel
from perception.constants import FEATURE_SETS, FEATURE_UNITS, FEATURES, TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.errors import ConfigError, ModelFileError
from perception.model import COVARIANCES, MODEL_VERSION, TouchModel, parse_features

ALL = FEATURE_SETS["all"]


def many_features(rng, n_per_class, d=len(ALL)):
    """Correlated Gaussian classes in d features of very different scales (as contact features are)."""
    scales = np.logspace(-2, 3, d)
    X, y = [], []
    for k, c in enumerate(TOUCH_CLASSES):
        a = rng.normal(size=(d, d))
        cov = (a @ a.T / d + np.eye(d) * 0.2) * np.outer(scales, scales)
        X.append(rng.multivariate_normal(rng.normal(size=d) * scales, cov, n_per_class))
        y += [c] * n_per_class
    return np.concatenate(X), np.array(y)


def test_names_units_and_sets_have_one_source():
    assert FEATURES[:2] == ("pressure", "duration")
    assert set(FEATURE_UNITS) == set(FEATURES)
    assert {"duration", "pressure", "both", "spatial", "all"} <= set(FEATURE_SETS)
    for fs in FEATURE_SETS.values():
        assert fs == tuple(f for f in FEATURES if f in fs)  # canonical order
    assert parse_features("spatial") == FEATURE_SETS["spatial"]
    assert parse_features("spread,pressure") == ("pressure", "spread")
    with pytest.raises(ConfigError, match="unknown feature"):
        parse_features("pressure,colour")


def test_ml_is_the_default_and_unchanged():
    X, y = many_features(np.random.default_rng(0), 40)
    a, b = TouchModel(ALL).fit(X, y), TouchModel(ALL, covariance="ml").fit(X, y)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    # the ML covariance (1/n) plus the ridge, as before estimators existed
    Xk = X[y == "soft"]
    ridge = 1e-3 * X.var(axis=0) + 1e-12
    np.testing.assert_allclose(
        a.covariances_[1], (Xk - Xk.mean(0)).T @ (Xk - Xk.mean(0)) / len(Xk) + np.diag(ridge), rtol=1e-12
    )
    assert a.shrinkage_.tolist() == [0.0] * 4


@pytest.mark.parametrize("covariance", ["ledoit-wolf", "oas"])
def test_shrinkage_is_sklearns_on_standardised_features(covariance):
    from sklearn.covariance import OAS, LedoitWolf

    X, y = many_features(np.random.default_rng(1), 30)  # 30 contacts per class, 9 features
    m = TouchModel(ALL, covariance=covariance).fit(X, y)
    sd = X.std(axis=0)
    Xk = X[y == "caress"]
    est = (LedoitWolf() if covariance == "ledoit-wolf" else OAS()).fit((Xk - Xk.mean(0)) / sd)
    expected = est.covariance_ * np.outer(sd, sd) + np.diag(1e-3 * X.var(axis=0) + 1e-12)
    np.testing.assert_allclose(m.covariances_[2], expected, rtol=1e-10)
    assert 0 < m.shrinkage_[2] < 1 and m.shrinkage_[2] == pytest.approx(est.shrinkage_)
    # better conditioned than the ML estimate (in standardised units)
    ml = TouchModel(ALL).fit(X, y)
    cond = lambda c: np.linalg.cond(c / np.outer(sd, sd))  # noqa: E731
    assert all(cond(s) < cond(c) for s, c in zip(m.covariances_, ml.covariances_))
    # standardising first: a feature in other units (x 1000) changes no posterior
    X2 = X.copy()
    X2[:, 3] *= 1000.0
    m2 = TouchModel(ALL, covariance=covariance).fit(X2, y)
    np.testing.assert_allclose(m2.predict_proba(X2), m.predict_proba(X), atol=1e-9)


def test_shrinkage_survives_a_class_of_one_contact():
    X, y = many_features(np.random.default_rng(2), 20)
    keep = (y != "pinch") | (np.arange(len(y)) == np.flatnonzero(y == "pinch")[0])
    m = TouchModel(ALL, covariance="oas").fit(X[keep], y[keep])
    assert np.all(np.isfinite(m.log_likelihood(X)))


def test_model_file_v2_names_set_and_estimator_and_v1_still_reads(tmp_path):
    X, y = many_features(np.random.default_rng(3), 30)
    m = TouchModel(ALL, covariance="ledoit-wolf").fit(X, y)
    data = json.loads(m.save(tmp_path / "m.json").read_text())
    assert data["version"] == MODEL_VERSION == 3
    assert (data["feature_set"], data["covariance"], data["transform"]) == ("all", "ledoit-wolf", "none")
    assert set(data["units"]) == set(ALL)
    back = TouchModel.load(tmp_path / "m.json")
    assert (back.feature_set, back.covariance, back.features) == ("all", "ledoit-wolf", ALL)
    np.testing.assert_array_equal(back.log_likelihood(X), m.log_likelihood(X))
    custom = TouchModel(("pressure", "spread"), covariance="oas").fit(X[:, [0, 7]], y)
    assert custom.feature_set == "custom"
    assert TouchModel.load(custom.save(tmp_path / "c.json")).feature_set == "custom"
    # a version-1 file (no feature_set, no covariance) reads as the paper's ML model
    v1 = TouchModel().fit(X[:, :2], y).to_dict()
    v1 = {k: v for k, v in v1.items() if k not in ("feature_set", "covariance")} | {"version": 1}
    (tmp_path / "v1.json").write_text(json.dumps(v1))
    old = TouchModel.load(tmp_path / "v1.json")
    assert (old.covariance, old.feature_set) == ("ml", "both")
    # a feature_set that does not name the features, an unknown estimator: one-line errors
    bad = dict(data, feature_set="spatial")
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ModelFileError, match="feature_set 'spatial'"):
        TouchModel.load(tmp_path / "bad.json")
    (tmp_path / "bad2.json").write_text(json.dumps(dict(data, covariance="magic")))
    with pytest.raises(ModelFileError, match="covariance must be one of"):
        TouchModel.load(tmp_path / "bad2.json")
    with pytest.raises(ConfigError, match="covariance must be one of"):
        TouchModel(covariance="shrunk")
    assert COVARIANCES == ("ml", "ledoit-wolf", "oas")


@pytest.mark.parametrize("covariance", COVARIANCES)
def test_sequential_bayes_and_adaptation_over_many_features(covariance):
    rng = np.random.default_rng(4)
    X, y = many_features(rng, 30)
    m = TouchModel(ALL, covariance=covariance).fit(X, y)
    # eq. 1-5: a trial of contacts of one class crosses the threshold on that class
    test, _ = many_features(np.random.default_rng(4), 30)
    belief = TrialBelief(0.9, 20)
    for x in test[y == "caress"][:20]:
        belief.observe(m.log_likelihood(x[None])[0])
        if belief.decided:
            break
    assert belief.decided and belief.decision == "caress"
    # NIW adaptation over nine features: the participant's shifted contacts pull the class mean
    ad = AdaptiveTouchModel(m, kappa0=10.0)
    shifted = X[y == "hard"][:15] + X.std(axis=0) * 0.5
    ad.update(shifted, ["hard"] * 15)
    assert ad.n_adapted_.tolist() == [15, 0, 0, 0]
    moved = ad.means_[0] - m.means_[0]
    assert np.all(moved * 0.5 > 0) and np.all(np.isfinite(ad.log_predictive(test)))


def test_auto_chooses_set_and_covariance_inside_each_training_fold(monkeypatch):
    """evaluate's feature set "auto": the choice sees only the fold's training contacts."""
    from sessions.analysis.evaluation import cross_validation as CV
    from sessions.analysis.evaluation import selection

    rng = np.random.default_rng(7)
    n_touch = 80
    touch_class = np.repeat(np.arange(4), n_touch // 4)
    touch_fold = np.tile(np.arange(4), n_touch // 4)
    X = np.exp(  # positive, as contact features are; only travel tells the classes apart
        0.5 * rng.normal(size=(n_touch, len(FEATURES)))
        + touch_class[:, None] * (np.arange(len(FEATURES)) == FEATURES.index("travel"))[None]
    )
    seen = []
    real = selection.choose_model

    def spy(Xtr, ytr, touch, k, **kw):
        seen.append(set(np.unique(touch_fold[touch]).tolist()))
        return real(Xtr, ytr, touch, k, **kw)

    monkeypatch.setattr(CV, "choose_model", spy)
    result = CV.evaluate(
        X,
        np.arange(n_touch),
        touch_class,
        touch_fold,
        TOUCH_CLASSES,
        feature_sets=("both", "auto"),
        trials=40,
        baselines=("gaussian",),
        thresholds=(0.5,),
    )
    assert seen == [{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}]  # never the held-out fold
    choices = result.settings["auto_choice"]
    assert [c["fold"] for c in choices] == [0, 1, 2, 3]
    # the informative column (travel) is only in spatial and all: the choice finds it
    assert all("travel" in FEATURE_SETS[c["feature_set"]] for c in choices)
    assert result.single["gaussian-auto"].accuracy > result.single["gaussian-both"].accuracy
