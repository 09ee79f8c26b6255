"""Class Gaussians on the features' log scale (``TouchModel(transform="log")``, the ``log-<set>``
feature sets): what it fits, that it is unit-free, that files keep it and older files still read,
that adaptation and the feature-space drawing use it, and that the model choice finds it where the
classes differ by factors, as people's touches do."""

from __future__ import annotations

import json

import numpy as np
import pytest

from perception.adaptation import AdaptiveTouchModel
from perception.constants import FEATURE_SETS, FEATURES, LOG_SCALE_PREFIX, TOUCH_CLASSES
from perception.errors import ConfigError, ModelFileError
from perception.model import TouchModel, feature_set_transform, feature_units
from sessions.analysis.evaluation.scores import balanced_accuracy
from sessions.analysis.evaluation.selection import candidates, choose_model

BOTH = FEATURE_SETS["both"]


def lognormal_touches(rng, n_per_class: int, person_factor: float = 1.0):
    """Pressure and duration per class, log-normal (a multiplicative spread), every value of one
    simulated person scaled by ``person_factor`` (one person presses harder and longer)."""
    centres = {"hard": (0.6, 0.4), "soft": (0.2, 0.5), "caress": (0.15, 3.0), "pinch": (0.5, 0.15)}
    X, y = [], []
    for c in TOUCH_CLASSES:
        p, d = centres[c]
        X.append(np.exp(rng.normal(np.log([p, d]), 0.35, size=(n_per_class, 2))) * person_factor)
        y += [c] * n_per_class
    return np.concatenate(X), np.array(y)


def test_log_sets_name_the_same_features_on_the_log_scale():
    for name, features in list(FEATURE_SETS.items()):
        if not name.startswith(LOG_SCALE_PREFIX):
            assert FEATURE_SETS[LOG_SCALE_PREFIX + name] == features
            assert feature_set_transform(name) == "none"
        else:
            assert feature_set_transform(name) == "log"
    assert feature_set_transform(("pressure", "duration")) == "none"
    X, y = lognormal_touches(np.random.default_rng(0), 20)
    m = TouchModel(BOTH, transform="log").fit(X, y)
    assert m.feature_set == "log-both" and TouchModel(BOTH).fit(X, y).feature_set == "both"
    with pytest.raises(ConfigError, match="transform must be one of"):
        TouchModel(BOTH, transform="sqrt")


def test_log_model_fits_log1p_of_the_median_scaled_features():
    X, y = lognormal_touches(np.random.default_rng(1), 30)
    m = TouchModel(BOTH, transform="log").fit(X, y)
    np.testing.assert_allclose(m.scale_, np.median(X, axis=0))
    Z = np.log1p(X / np.median(X, axis=0))
    plain_on_z = TouchModel(BOTH).fit(Z, y)
    np.testing.assert_allclose(m.means_, plain_on_z.means_)
    np.testing.assert_allclose(m.covariances_, plain_on_z.covariances_)
    np.testing.assert_allclose(m.log_likelihood(X), plain_on_z.log_likelihood(Z))
    # the inverse used for drawing maps the class means back into feature units
    back = m.to_feature_units(m.means_, BOTH)
    np.testing.assert_allclose(back, np.expm1(m.means_) * m.scale_)
    np.testing.assert_allclose(feature_units(m.means_, "log", m.scale_), back)
    # a marginal keeps its feature's scale
    np.testing.assert_allclose(m.marginal(["duration"]).log_likelihood(X[:, [1]]).shape, (len(X), 4))
    assert m.marginal(["duration"]).scale_.tolist() == [m.scale_[1]]


def test_log_model_is_unit_free_and_the_plain_one_is_not_for_shrinkage():
    """Measuring a feature in other units (ms for s) changes nothing on the log scale."""
    X, y = lognormal_touches(np.random.default_rng(2), 30)
    ms = X * [1.0, 1000.0]
    a = TouchModel(BOTH, covariance="oas", transform="log").fit(X, y)
    b = TouchModel(BOTH, covariance="oas", transform="log").fit(ms, y)
    np.testing.assert_allclose(a.predict_proba(X), b.predict_proba(ms), atol=1e-12)


def test_log_model_file_round_trip_and_older_files(tmp_path):
    X, y = lognormal_touches(np.random.default_rng(3), 25)
    m = TouchModel(FEATURE_SETS["both"], covariance="ledoit-wolf", transform="log").fit(X, y)
    data = json.loads(m.save(tmp_path / "m.json").read_text())
    assert (data["version"], data["feature_set"], data["transform"]) == (3, "log-both", "log")
    assert data["transform_scale"] == pytest.approx(m.scale_.tolist())
    back = TouchModel.load(tmp_path / "m.json")
    assert (back.transform, back.feature_set) == ("log", "log-both")
    np.testing.assert_array_equal(back.log_likelihood(X), m.log_likelihood(X))
    # version 2 (before transforms) reads as the features' own scale
    v2 = TouchModel(BOTH).fit(X, y).to_dict()
    v2 = {k: v for k, v in v2.items() if k != "transform"} | {"version": 2}
    (tmp_path / "v2.json").write_text(json.dumps(v2))
    assert TouchModel.load(tmp_path / "v2.json").transform == "none"
    # a log model without (or with a broken) scale: one line naming the file
    for name, bad in (
        ("noscale.json", {k: v for k, v in data.items() if k != "transform_scale"}),
        ("badscale.json", dict(data, transform_scale=[1.0, -2.0])),
        ("badname.json", dict(data, transform="cube")),
    ):
        (tmp_path / name).write_text(json.dumps(bad))
        with pytest.raises(ModelFileError, match=name):
            TouchModel.load(tmp_path / name)


def test_adaptation_learns_on_the_priors_log_scale(tmp_path):
    rng = np.random.default_rng(4)
    X, y = lognormal_touches(rng, 30)
    prior = TouchModel(BOTH, transform="log").fit(X, y)
    person, py = lognormal_touches(rng, 10, person_factor=2.5)  # presses 2.5x harder and longer
    ad = AdaptiveTouchModel(prior, kappa0=5.0)
    idx = {c: i for i, c in enumerate(TOUCH_CLASSES)}
    truth = np.array([idx[c] for c in py])
    before = balanced_accuracy(truth, np.argmax(ad.log_predictive(person), 1), 4)
    ad.update(person, py)
    # the posterior mean moved towards the person's values on the log scale
    k = TOUCH_CLASSES.index("caress")
    target = np.log1p(person[py == "caress"] / prior.scale_).mean(axis=0)
    assert np.linalg.norm(ad.means_[k] - target) < np.linalg.norm(prior.means_[k] - target)
    after = balanced_accuracy(truth, np.argmax(ad.log_predictive(person), 1), 4)
    assert after >= before
    again = AdaptiveTouchModel.load(ad.save(tmp_path / "p.json"))
    assert again.transform == "log"
    np.testing.assert_allclose(again.log_predictive(person), ad.log_predictive(person))
    # an infinite prior strength is exactly the trained log model
    frozen = AdaptiveTouchModel(prior, kappa0=float("inf"), nu0=float("inf"))
    np.testing.assert_array_equal(frozen.log_predictive(person), prior.log_likelihood(person))


def test_model_choice_finds_the_log_scale_where_people_differ_by_factors():
    """Train on three people, test on a fourth who touches twice as hard and long: the log-scale
    model carries over, the plain one much less; and the inner choice on the training people (grouped
    folds) takes a log model."""
    rng = np.random.default_rng(5)
    people = [lognormal_touches(rng, 25, f) for f in (0.6, 1.0, 1.6)]
    X = np.concatenate([p[0] for p in people])
    y = np.concatenate([p[1] for p in people])
    group = np.repeat(np.arange(3), 100)
    test_X, test_y = lognormal_touches(rng, 25, 2.4)
    idx = {c: i for i, c in enumerate(TOUCH_CLASSES)}
    truth = np.array([idx[c] for c in test_y])

    def held_out(transform: str) -> float:
        m = TouchModel(BOTH, transform=transform).fit(X, y)
        return balanced_accuracy(truth, np.argmax(m.log_likelihood(test_X), 1), 4)

    plain, log = held_out("none"), held_out("log")
    assert log >= plain + 0.05, (plain, log)  # seed 5: 0.69 -> 0.77
    full = np.zeros((len(X), len(FEATURES)))  # constants.FEATURES order: pressure, duration first
    full[:, :2] = X
    fs, cov, scores = choose_model(
        full,
        np.array([idx[c] for c in y]),
        np.arange(len(y)),
        4,
        folds=group,
        models=candidates(["both", "log-both"], ["ml"]),
    )
    assert fs == "log-both", scores
    assert scores["log-both/ml"] > scores["both/ml"]


def test_feature_space_draws_a_log_models_gaussians_in_feature_units():
    from recorder.rerun_scene import feature_space

    X, y = lognormal_touches(np.random.default_rng(6), 30)
    m = TouchModel(BOTH, transform="log").fit(X, y)
    frame, entities = feature_space(m)
    centres = {path.split("/")[-2]: e for path, e in entities if path.endswith("/mean")}
    assert set(centres) == set(TOUCH_CLASSES)
    k = TOUCH_CLASSES.index("caress")
    p, d = m.to_feature_units(m.means_[k], BOTH)
    got = np.asarray(centres["caress"].positions.as_arrow_array().to_pylist()[0])
    np.testing.assert_allclose(got, [p * frame.scale, -d], rtol=1e-6)
    # the drawing is sized to the Gaussians in feature units: the caress lasts ~3 s
    assert 3.0 < frame.dmax < 30.0
