"""Perception layer: the touch model, one multivariate normal per class (paper eq. 3).

``TouchModel`` is a scikit-learn style estimator: explicit constructor parameters, ``fit(X, y)``,
``log_likelihood(X)`` / ``predict_proba(X)`` on arrays. Features are any subset of
``constants.FEATURES`` (kept in canonical order). Each class covariance is the maximum-likelihood
estimate (``covariance="ml"``, the paper's) or a shrinkage estimate chosen by the data
(``"ledoit-wolf"``, ``"oas"``: scikit-learn's ``sklearn.covariance``), which keeps ten features on
thirty contacts per class well-conditioned. The model is saved as a versioned JSON file holding the
feature names, set and units, the covariance estimator, per-class mean / covariance / count, the
regularisation and a SHA-256 of the training data, so a recording can name exactly which model
perceived it (version 3; version-1 files, before feature sets and estimators, and version-2 files,
before feature transforms, still read).

The Gaussians live on the features as measured (``transform="none"``, the paper's eq. 3) or on
their log scale (``"log"``: each feature ``x`` becomes ``log1p(x / s)``, ``s`` the feature's median
over the training contacts, kept in ``scale_``): the contact features are positive and skewed, and
people differ in them by factors (one person's caress lasts twice another's), which a Gaussian on
the log scale treats as a shift of the same size at any length. The choice is the data's (the
model candidates of ``calibrate`` and ``evaluate --feature-sets auto``); means and covariances are
on the model's scale, ``to_feature_units`` maps points back for drawing.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import numpy as np

from .constants import FEATURE_SETS, FEATURE_UNITS, FEATURES, LOG_SCALE_PREFIX, TOUCH_CLASSES
from .errors import BadInputError, ConfigError, ModelFileError
from .jsonfile import check_file_header, read_json_file, write_json_atomic
from .sensation_settings import SensationParams

MODEL_FORMAT = "touch-emotion/touch-model"
MODEL_VERSION = 3
#: Model file versions this software reads (1: before ``feature_set`` and ``covariance``, read as "ml";
#: 2: before ``transform``, read as "none").
MODEL_VERSIONS_READ: tuple[int, ...] = (1, 2, 3)
#: Class covariance estimators: maximum likelihood (the paper's), Ledoit-Wolf and OAS shrinkage.
COVARIANCES: tuple[str, ...] = ("ml", "ledoit-wolf", "oas")
#: Feature scales the class Gaussians live on: as measured (the paper's) or ``log1p(x / median)``.
TRANSFORMS: tuple[str, ...] = ("none", "log")
DEFAULT_MODEL_PATH = Path(__file__).with_name("data") / "default_model.json"
_LOG_2PI = float(np.log(2 * np.pi))


def _canonical_features(features) -> tuple[str, ...]:
    features = (features,) if isinstance(features, str) else tuple(features)
    unknown = [f for f in features if f not in FEATURES]
    if unknown or not features or len(set(features)) != len(features):
        raise ConfigError(
            f"features must be a non-empty subset of {', '.join(FEATURES)}; got {', '.join(features) or 'none'}"
        )
    return tuple(f for f in FEATURES if f in features)


def feature_set_name(features) -> str:
    """The ``constants.FEATURE_SETS`` name of these features (canonical order), else ``"custom"``."""
    features = tuple(features)
    return next(
        (n for n, fs in FEATURE_SETS.items() if fs == features and feature_set_transform(n) == "none"), "custom"
    )


def parse_features(text: str) -> tuple[str, ...]:
    """``"NAME"`` (a ``constants.FEATURE_SETS`` name) or ``"a,b,c"`` (feature names) -> the features in
    canonical order; a one-line ``ConfigError`` naming the known sets and features otherwise."""
    text = str(text).strip()
    if text in FEATURE_SETS:
        return FEATURE_SETS[text]
    items = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [f for f in items if f not in FEATURES]
    if unknown or not items:
        raise ConfigError(
            f"unknown feature(s) {', '.join(unknown) or repr(text)}: give a feature set "
            f"({', '.join(FEATURE_SETS)}) or features ({', '.join(FEATURES)}), comma separated"
        )
    return _canonical_features(items)


def check_covariance(covariance: str) -> str:
    if covariance not in COVARIANCES:
        raise ConfigError(f"covariance must be one of {', '.join(COVARIANCES)}, got {covariance!r}")
    return covariance


def check_transform(transform: str) -> str:
    if transform not in TRANSFORMS:
        raise ConfigError(f"transform must be one of {', '.join(TRANSFORMS)}, got {transform!r}")
    return transform


def feature_set_transform(feature_set) -> str:
    """The transform a feature set's name asks for: ``"log"`` for ``log-<set>``, else ``"none"``
    (also for a tuple of feature names)."""
    return "log" if isinstance(feature_set, str) and feature_set.startswith(LOG_SCALE_PREFIX) else "none"


def feature_units(Z, transform: str, scale) -> np.ndarray:
    """Points ``Z`` (..., d) on a model's scale back in feature units: the inverse of ``transform``
    (``"log"``: ``expm1(z) * scale``, ``scale`` shape ``(d,)``; ``"none"``: ``Z`` itself)."""
    Z = np.asarray(Z, float)
    return Z if transform == "none" else np.expm1(Z) * np.asarray(scale, float)


def log_scale(X: np.ndarray) -> np.ndarray:
    """Per-feature scale of the ``"log"`` transform, shape ``(d,)``: the median of each column's
    positive values (1 where a column has none), so ``x / scale`` is unit-free."""
    X = np.asarray(X, float)
    pos = np.where(X > 0, X, np.nan)
    with np.errstate(all="ignore"):
        med = np.nanmedian(pos, axis=0) if len(X) else np.full(X.shape[1], np.nan)
    return np.where(np.isfinite(med) & (med > 0), med, 1.0)


def _shrunk_covariance(Xs: np.ndarray, covariance: str) -> tuple[np.ndarray, float]:
    """scikit-learn's shrinkage estimate (``LedoitWolf`` / ``OAS``) of one class's standardised data
    ``Xs`` (n, d): its covariance (d, d) and the shrinkage chosen (0..1)."""
    try:
        from sklearn.covariance import OAS, LedoitWolf
    except ImportError:  # a runtime dependency (pyproject); a broken install gets one line
        raise ConfigError(f"covariance {covariance!r} needs scikit-learn (pip install scikit-learn)") from None
    if len(Xs) < 2:
        return np.zeros((Xs.shape[1], Xs.shape[1])), 1.0  # one contact: no scatter (the ridge keeps it PD)
    est = (LedoitWolf() if covariance == "ledoit-wolf" else OAS()).fit(Xs)
    return est.covariance_, float(est.shrinkage_)


def training_hash(X: np.ndarray, y, features) -> str:
    """SHA-256 over the feature names, the training matrix (float64) and the labels."""
    h = hashlib.sha256()
    h.update(",".join(features).encode())
    h.update(np.ascontiguousarray(X, dtype="<f8").tobytes())
    h.update("\n".join(map(str, y)).encode())
    return "sha256:" + h.hexdigest()


class TouchModel:
    """One multivariate normal per touch class over the chosen contact features.

    Args:
        features: names from ``constants.FEATURES`` (any order; stored in canonical order).
        regularisation: added to each class covariance's diagonal as this fraction of the pooled
            per-feature variance of the training data (plus an absolute floor of 1e-12), so a
            degenerate class (one contact, identical contacts) still gives a positive definite
            matrix. 1e-3 changes a healthy class covariance by about 0.1 %.
        classes: class names in likelihood column order (default ``constants.TOUCH_CLASSES``).
        covariance: class covariance estimator, one of ``COVARIANCES``: ``"ml"`` (default, the
            paper's maximum-likelihood covariance), ``"ledoit-wolf"`` or ``"oas"`` (shrinkage towards a
            scaled identity with the amount chosen from the data, ``sklearn.covariance``).
        transform: the scale the Gaussians live on, one of ``TRANSFORMS``: ``"none"`` (default, the
            paper's) or ``"log"`` (``log1p(x / scale_)``, module docstring).

    Attributes (after ``fit`` or ``load``):
        classes: ``constants.TOUCH_CLASSES`` (K = 4) unless other ``classes`` were given (e.g. the
            11 classes of a recorded data set, for evaluation; only the 4 touch types save/load).
        features: tuple of feature names, d = len(features).
        feature_set: the ``constants.FEATURE_SETS`` name of ``features`` (``"custom"`` for another subset).
        shrinkage_: shape ``(K,)``, the shrinkage each class covariance got (0 for ``"ml"``; None after
            loading a file).
        means_: shape ``(K, d)``, per-class mean (units of ``constants.FEATURE_UNITS``; on the log
            scale for ``transform="log"``).
        covariances_: shape ``(K, d, d)``, regularised per-class covariance (same scale).
        scale_: shape ``(d,)``, the ``"log"`` transform's per-feature scale (feature units; None for
            ``"none"``).
        counts_: shape ``(K,)``, training contacts per class.
        training_hash: ``"sha256:<hex>"`` of the training data (see ``training_hash``).
        sensation: the ``SensationParams`` the training contacts were segmented with (None: not
            recorded, e.g. an older file; ``run`` then uses the iCub defaults).
        provenance: optional dict saved with the model: the training sources (file name and
            SHA-256), sensor / part / layout, per-class counts and feature ranges, date, version.
    """

    def __init__(
        self,
        features=("pressure", "duration"),
        regularisation: float = 1e-3,
        classes: tuple[str, ...] = TOUCH_CLASSES,
        covariance: str = "ml",
        transform: str = "none",
    ) -> None:
        self.features = _canonical_features(features)
        self.covariance = check_covariance(covariance)
        self.transform = check_transform(transform)
        if not (np.isfinite(regularisation) and regularisation >= 0):
            raise ConfigError(f"regularisation must be >= 0, got {regularisation}")
        self.regularisation = float(regularisation)
        self.classes: tuple[str, ...] = tuple(classes)
        if len(self.classes) < 2 or len(set(self.classes)) != len(self.classes):
            raise ConfigError(f"a touch model needs at least two distinct classes, got {list(self.classes)}")
        self.means_: np.ndarray | None = None
        self.covariances_: np.ndarray | None = None
        self.counts_: np.ndarray | None = None
        self.shrinkage_: np.ndarray | None = None
        self.scale_: np.ndarray | None = None
        self.training_hash: str | None = None
        self.sensation: SensationParams | None = None
        self.provenance: dict | None = None
        self._chol: np.ndarray | None = None
        self._logdet: np.ndarray | None = None

    # --- fitting ----------------------------------------------------------------------------------
    def fit(self, X, y) -> "TouchModel":
        """Fit from labelled contacts.

        Args:
            X: shape ``(N, d)`` features in ``self.features`` order (or ``(N,)`` when d = 1).
            y: shape ``(N,)`` class names from ``constants.TOUCH_CLASSES`` (or their indices).
        """
        X = self._check_X(X)
        y = self._labels(y, len(X))
        thash = training_hash(X, [self.classes[i] for i in y], self.features)
        self.scale_ = log_scale(X) if self.transform == "log" else None
        X = self._to_model_scale(X)
        counts = np.bincount(y, minlength=len(self.classes))
        empty = [c for c, n in zip(self.classes, counts) if n == 0]
        if empty:
            raise BadInputError(
                f"no training contacts for class(es) {', '.join(empty)}; every touch class needs at least one"
            )
        pooled_var = X.var(axis=0) if len(X) > 1 else np.ones(X.shape[1])
        ridge = self.regularisation * np.where(pooled_var > 0, pooled_var, 1.0) + 1e-12
        d = X.shape[1]
        means = np.empty((len(self.classes), d))
        covs = np.empty((len(self.classes), d, d))
        shrinkage = np.zeros(len(self.classes))
        # Shrinkage pulls a covariance towards a multiple of the identity, which is only a sensible
        # target when every feature has the same scale: so shrink the class scatter of features
        # standardised by the pooled spread, then map back (D S D) to feature units.
        sd = np.sqrt(np.where(pooled_var > 0, pooled_var, 1.0))
        for k in range(len(self.classes)):
            Xk = X[y == k]
            means[k] = Xk.mean(axis=0)
            diff = Xk - means[k]
            if self.covariance == "ml":
                covs[k] = diff.T @ diff / len(Xk) + np.diag(ridge)  # ML covariance: works for one contact
            else:
                s, shrinkage[k] = _shrunk_covariance(diff / sd, self.covariance)
                covs[k] = s * np.outer(sd, sd) + np.diag(ridge)
        self._set(means, covs, counts, thash)
        self.shrinkage_ = shrinkage
        return self

    def _set(self, means, covs, counts, thash) -> None:
        try:
            chol = np.linalg.cholesky(covs)
        except np.linalg.LinAlgError as exc:
            raise ModelFileError(f"touch model covariance is not positive definite ({exc})") from None
        self.means_, self.covariances_ = np.asarray(means, float), np.asarray(covs, float)
        self.counts_ = np.asarray(counts, dtype=np.int64)
        self.training_hash = thash
        self._chol = chol
        self._logdet = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)

    # --- inference --------------------------------------------------------------------------------
    def log_likelihood(self, X) -> np.ndarray:
        """log P(x | c_k) (paper eq. 3), shape ``(N, K)`` for ``X`` of shape ``(N, d)``."""
        means, _, _, chol, logdet = self._fitted()
        X = self.model_scale(X)
        diff = X[:, None, :] - means[None, :, :]  # (N, K, d)
        # solve L z = diff per class: Mahalanobis distance = |z|^2
        z = np.linalg.solve(chol[None, :, :, :], diff[..., None])[..., 0]
        maha = np.einsum("nkd,nkd->nk", z, z)
        return -0.5 * (len(self.features) * _LOG_2PI + logdet[None, :] + maha)

    def model_scale(self, X) -> np.ndarray:
        """Contacts' features ``(N, d)`` (feature units, checked) on the scale the Gaussians live on."""
        return self._to_model_scale(self._check_X(X))

    def _to_model_scale(self, X: np.ndarray) -> np.ndarray:
        if self.transform == "none":
            return X
        if self.scale_ is None:
            raise ConfigError("touch model is not fitted; call fit() or TouchModel.load()")
        return np.log1p(np.maximum(X, 0.0) / self.scale_)

    def to_feature_units(self, Z, features) -> np.ndarray:
        """Points ``Z`` (..., len(features)) on the model's scale, of the model features ``features``,
        back in feature units (the inverse of ``model_scale``; drawing a class Gaussian)."""
        if self.transform == "none" or self.scale_ is None:
            return np.asarray(Z, float)
        return feature_units(Z, self.transform, self.scale_[[self.features.index(f) for f in features]])

    def predict_proba(self, X) -> np.ndarray:
        """Posterior under a uniform prior (one contact), shape ``(N, K)``, rows sum to 1."""
        ll = self.log_likelihood(X)
        ll -= ll.max(axis=1, keepdims=True)
        p = np.exp(ll)
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, X) -> np.ndarray:
        """MAP class names, shape ``(N,)``."""
        return np.asarray(self.classes)[np.argmax(self.log_likelihood(X), axis=1)]

    def marginal(self, features) -> "TouchModel":
        """The exact marginal model over a subset of this model's features."""
        means, covs, counts, _, _ = self._fitted()
        features = _canonical_features(features)
        missing = [f for f in features if f not in self.features]
        if missing:
            raise ConfigError(f"model has no feature(s) {', '.join(missing)} (it has {', '.join(self.features)})")
        sel = [self.features.index(f) for f in features]
        m = TouchModel(features, self.regularisation, self.classes, self.covariance, self.transform)
        m.scale_ = None if self.scale_ is None else self.scale_[sel]
        m._set(means[:, sel], covs[:, sel][:, :, sel], counts, self.training_hash)
        m.sensation, m.provenance = self.sensation, self.provenance
        return m

    # --- persistence ------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        means, covs, counts, _, _ = self._fitted()
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "features": list(self.features),
            "feature_set": self.feature_set,
            "covariance": self.covariance,
            "transform": self.transform,
            **({"transform_scale": self.scale_.tolist()} if self.scale_ is not None else {}),
            "units": {f: FEATURE_UNITS[f] for f in self.features},
            "classes": list(self.classes),
            "regularisation": self.regularisation,
            "training_hash": self.training_hash,
            "per_class": {
                c: {"mean": means[k].tolist(), "covariance": covs[k].tolist(), "count": int(counts[k])}
                for k, c in enumerate(self.classes)
            },
            **({"sensation": self.sensation.to_dict()} if self.sensation is not None else {}),
            **({"provenance": self.provenance} if self.provenance is not None else {}),
        }

    def save(self, path) -> Path:
        """Write the model as JSON (atomically: a temporary file renamed over ``path``)."""
        return write_json_atomic(path, self.to_dict())

    @classmethod
    def from_dict(cls, data, source: str = "model") -> "TouchModel":
        def bad(msg: str) -> ModelFileError:
            return ModelFileError(f"{source}: {msg}")

        check_file_header(data, MODEL_FORMAT, MODEL_VERSIONS_READ, "touch model file", bad)
        version = int(data["version"])
        try:
            features = tuple(data["features"])
            covariance = data.get("covariance", "ml") if version >= 2 else "ml"
            transform = data.get("transform", "none") if version >= 3 else "none"
            classes = tuple(data["classes"])
            per_class = data["per_class"]
            reg = float(data.get("regularisation", 1e-3))
            thash = data.get("training_hash")
            if classes != TOUCH_CLASSES:
                raise bad(f"classes {list(classes)} differ from {list(TOUCH_CLASSES)}")
            model = cls(features, reg, covariance=covariance, transform=transform)
            if model.features != features:
                raise bad(f"features {list(features)} are not in canonical order {list(FEATURES)}")
            named = data.get("feature_set", model.feature_set) if version >= 2 else model.feature_set
            if named != model.feature_set:
                raise bad(f"feature_set {named!r} does not name features {list(features)} ({model.feature_set!r})")
            d = len(features)
            means = np.array([per_class[c]["mean"] for c in classes], dtype=float)
            covs = np.array([per_class[c]["covariance"] for c in classes], dtype=float)
            counts = np.array([per_class[c]["count"] for c in classes], dtype=np.int64)
            if transform != "none":
                model.scale_ = np.array(data["transform_scale"], dtype=float)
                if model.scale_.shape != (d,) or not np.all(np.isfinite(model.scale_) & (model.scale_ > 0)):
                    raise bad(f"transform_scale must be {d} positive finite numbers")
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise bad(f"missing or malformed field ({type(exc).__name__}: {exc})") from None
        if means.shape != (len(classes), d) or covs.shape != (len(classes), d, d):
            raise bad(f"mean/covariance shapes {means.shape}/{covs.shape} do not match {d} feature(s)")
        if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
            raise bad("mean or covariance holds NaN/inf")
        if not np.allclose(covs, np.swapaxes(covs, 1, 2)):
            raise bad("a covariance matrix is not symmetric")
        try:
            model._set(means, covs, counts, thash)
        except ModelFileError as exc:
            raise bad(str(exc)) from None
        if data.get("sensation") is not None:
            try:
                model.sensation = SensationParams.from_dict(data["sensation"], source=f"{source} sensation")
            except ConfigError as exc:
                raise bad(str(exc)) from None
        prov = data.get("provenance")
        model.provenance = prov if isinstance(prov, dict) else None
        return model

    @classmethod
    def load(cls, path) -> "TouchModel":
        """Read a model file; any problem is a ``ModelFileError`` with a one-line reason."""
        data = read_json_file(path, "model file")
        return cls.from_dict(data, source=str(path))

    # --- helpers ----------------------------------------------------------------------------------
    @property
    def feature_set(self) -> str:
        """The ``constants.FEATURE_SETS`` name of ``features`` and ``transform`` (``log-<set>`` on the
        log scale), else ``"custom"``."""
        name = feature_set_name(self.features)
        return LOG_SCALE_PREFIX + name if self.transform == "log" and name != "custom" else name

    def _fitted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(means_, covariances_, counts_, Cholesky factors, log-determinants)`` of a fitted model."""
        if (
            self.means_ is None
            or self.covariances_ is None
            or self.counts_ is None
            or self._chol is None
            or self._logdet is None
        ):
            raise ConfigError("touch model is not fitted; call fit() or TouchModel.load()")
        return self.means_, self.covariances_, self.counts_, self._chol, self._logdet

    def _check_X(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        d = len(self.features)
        if X.ndim == 1 and d == 1:
            X = X[:, None]
        if X.ndim != 2 or X.shape[1] != d:
            raise BadInputError(f"features have shape {X.shape}, expected (N, {d}) for {', '.join(self.features)}")
        if not np.all(np.isfinite(X)):
            raise BadInputError("features hold NaN/inf values")
        return X

    def _labels(self, y, n: int) -> np.ndarray:
        y = np.asarray(y)
        if y.shape != (n,):
            raise BadInputError(f"labels have shape {y.shape}, expected ({n},)")
        if y.dtype.kind in "iu":
            if n and (y.min() < 0 or y.max() >= len(self.classes)):
                raise BadInputError(f"label indices must be in 0..{len(self.classes) - 1}")
            return y.astype(np.int64)
        lookup = {c: i for i, c in enumerate(self.classes)}
        unknown = sorted({str(v) for v in y if str(v) not in lookup})
        if unknown:
            raise BadInputError(f"unknown touch label(s) {', '.join(unknown)}; known: {', '.join(self.classes)}")
        return np.array([lookup[str(v)] for v in y], dtype=np.int64)

    def __repr__(self) -> str:
        state = f"counts={self.counts_.tolist()}" if self.counts_ is not None else "unfitted"
        return (
            f"TouchModel(features={self.features}, regularisation={self.regularisation}, "
            f"covariance={self.covariance!r}, transform={self.transform!r}, {state})"
        )


@lru_cache(maxsize=1)
def _default_model_cached(mtime: float) -> TouchModel:
    return TouchModel.load(DEFAULT_MODEL_PATH)


def default_model() -> TouchModel:
    """The model shipped with the package (synthetic training sets, features pressure + duration)."""
    try:
        mtime = DEFAULT_MODEL_PATH.stat().st_mtime
    except FileNotFoundError:
        raise ModelFileError(f"the shipped default model is missing: {DEFAULT_MODEL_PATH}") from None
    return _default_model_cached(mtime)
