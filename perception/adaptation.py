"""Perception layer: a touch model that learns the participant in front of the robot.

Beyond the paper (which keeps one fixed model for everyone): each class Gaussian of a trained
``TouchModel`` becomes the prior of a conjugate Normal-Inverse-Wishart (NIW) posterior over that
class's mean and covariance, updated with the participant's own labelled contacts as a session goes
on. The decision then uses the posterior predictive, a multivariate Student-t, in place of eq. 3.

Prior (per class k, d features, trained mean ``m_k`` and covariance ``S_k``)::

    Sigma_k ~ InvWishart(Psi0_k, nu0),  mu_k | Sigma_k ~ N(m_k, Sigma_k / kappa0)
    Psi0_k = (nu0 - d - 1) S_k          (so the prior mean of Sigma_k is the trained covariance)

``kappa0`` is how many pseudo-contacts the trained mean is worth, ``nu0 - d - 1`` how many the
trained covariance is worth (the default ``nu0 = kappa0 + d + 1`` gives both the same weight: a
"prior strength" in contacts). After n contacts of class k with mean ``xbar`` and scatter
``C = sum (x - xbar)(x - xbar)^T`` (the standard conjugate update)::

    kappa_n = kappa0 + n,  nu_n = nu0 + n,  mu_n = (kappa0 m + n xbar) / kappa_n
    Psi_n   = Psi0 + C + (kappa0 n / kappa_n) (xbar - m)(xbar - m)^T

Posterior predictive of a new contact: Student-t with ``nu_n - d + 1`` degrees of freedom, location
``mu_n`` and scale ``Psi_n (kappa_n + 1) / (kappa_n (nu_n - d + 1))``. As the prior strength grows
the predictive tends to the trained Gaussian; ``kappa0 = inf`` is that limit exactly (updates are
counted but move nothing, and the predictive is the trained model's eq. 3).
"""

from __future__ import annotations

from math import lgamma
from pathlib import Path

import numpy as np

from .constants import FEATURE_UNITS
from .errors import ConfigError, ModelFileError
from .jsonfile import check_file_header, read_json_file, write_json_atomic
from .model import TouchModel

PARTICIPANT_MODEL_FORMAT = "touch-emotion/participant-model"
PARTICIPANT_MODEL_VERSION = 1
#: Default prior strength, in pseudo-contacts per class (mean and covariance alike): a participant's
#: own contacts outweigh the trained model after about this many contacts of a class.
DEFAULT_PRIOR_STRENGTH: float = 20.0
#: Default confidence a decision needs before ``--adapt confident`` learns from it.
DEFAULT_ADAPT_CONFIDENCE: float = 0.9
#: The adaptation modes of a session: off (the paper), supervised (instructed touch), confident.
ADAPT_MODES: tuple[str, ...] = ("off", "supervised", "confident")


def adaptation_label(
    mode: str,
    instructed: str | None,
    decided: str | None,
    confidence: float,
    min_confidence: float = DEFAULT_ADAPT_CONFIDENCE,
) -> str | None:
    """The class a trial's contacts are learnt as, or None to learn nothing from the trial.

    Args:
        mode: one of ``ADAPT_MODES``.
        instructed: the touch the participant was asked for (None when unknown).
        decided: the decided touch (None when the trial was forced).
        confidence: max posterior at the decision, 0..1.
        min_confidence: ``confident`` mode learns only from decisions with confidence above it.
    """
    if mode == "off":
        return None
    if mode == "supervised":
        return instructed
    if mode == "confident":
        return decided if decided is not None and confidence > min_confidence else None
    raise ConfigError(f"adaptation mode must be one of {', '.join(ADAPT_MODES)}, got {mode!r}")


class AdaptiveTouchModel:
    """Per-class Normal-Inverse-Wishart posteriors whose prior is a trained ``TouchModel``.

    Args:
        prior: a fitted ``TouchModel`` (its means and covariances are the prior's centre).
        kappa0: pseudo-contacts behind each trained class mean (> 0; ``inf`` = never adapt).
        nu0: prior degrees of freedom of each class covariance (> d + 1); ``None`` means
            ``kappa0 + d + 1``, i.e. the trained covariance is worth ``kappa0`` contacts too.

    Attributes:
        classes, features: as the prior's (K classes, d features).
        kappa_: shape ``(K,)``, posterior kappa per class (pseudo-contacts + contacts seen).
        nu_: shape ``(K,)``, posterior degrees of freedom per class.
        means_: shape ``(K, d)``, posterior mean of each class mean (feature units, or the prior's
            log scale for a ``transform="log"`` prior).
        psi_: shape ``(K, d, d)``, posterior inverse-Wishart scale (the same units squared).
        n_adapted_: shape ``(K,)`` int, participant contacts learnt per class.
        version_: int, number of updates that learnt at least one contact (0 = the trained model).
    """

    def __init__(self, prior: TouchModel, kappa0: float = DEFAULT_PRIOR_STRENGTH, nu0: float | None = None) -> None:
        if getattr(prior, "means_", None) is None:
            raise ConfigError("the adaptation prior must be a fitted TouchModel")
        self.prior = prior
        self.classes = tuple(prior.classes)
        self.features = tuple(prior.features)
        d = len(self.features)
        kappa0 = float(kappa0)
        if not kappa0 > 0:  # also rejects NaN
            raise ConfigError(f"adaptation prior strength kappa0 must be > 0 pseudo-contacts, got {kappa0}")
        nu0 = kappa0 + d + 1 if nu0 is None else float(nu0)
        if not nu0 > d + 1:
            raise ConfigError(
                f"adaptation nu0 must be > d + 1 = {d + 1} (the prior covariance needs a mean), got {nu0}"
            )
        if np.isinf(kappa0) != np.isinf(nu0):
            raise ConfigError("an infinite prior strength needs both kappa0 and nu0 infinite")
        self.kappa0, self.nu0 = kappa0, nu0
        self.reset()

    @property
    def transform(self) -> str:
        """The prior's feature scale (``perception.model.TRANSFORMS``): the NIW lives on it."""
        return self.prior.transform

    def to_feature_units(self, Z, features) -> np.ndarray:
        """Points on the model's scale back in feature units (``TouchModel.to_feature_units``)."""
        return self.prior.to_feature_units(Z, features)

    @property
    def infinite(self) -> bool:
        """True for a prior of infinite strength: the model never moves from the trained one."""
        return bool(np.isinf(self.kappa0))

    def reset(self) -> "AdaptiveTouchModel":
        """Back to the prior (version 0)."""
        k, d = len(self.classes), len(self.features)
        self.kappa_ = np.full(k, self.kappa0)
        self.nu_ = np.full(k, self.nu0)
        self.means_ = np.array(self.prior.means_, dtype=np.float64)
        scale = 1.0 if self.infinite else self.nu0 - d - 1
        self.psi_ = np.array(self.prior.covariances_, dtype=np.float64) * scale
        self.n_adapted_ = np.zeros(k, dtype=np.int64)
        self.version_ = 0
        self._refresh()
        return self

    # --- learning ---------------------------------------------------------------------------------
    def update(self, X, y) -> "AdaptiveTouchModel":
        """Learn labelled contacts of the participant (conjugate NIW update, order-free).

        Args:
            X: shape ``(N, d)`` features in ``self.features`` order (feature units).
            y: shape ``(N,)`` class names (or indices into ``self.classes``).
        """
        if np.size(X) == 0 and np.size(y) == 0:
            return self  # a trial with nothing to learn: the version does not move
        X = self.prior.model_scale(X)  # the NIW lives on the prior's scale (perception.model)
        y = self.prior._labels(y, len(X))
        for k in np.unique(y):
            Xk = X[y == k]
            n = len(Xk)
            self.n_adapted_[k] += n
            if self.infinite:
                continue
            xbar = Xk.mean(axis=0)
            diff = Xk - xbar
            kappa_n = self.kappa_[k] + n
            dev = xbar - self.means_[k]
            self.psi_[k] = self.psi_[k] + diff.T @ diff + (self.kappa_[k] * n / kappa_n) * np.outer(dev, dev)
            self.means_[k] = (self.kappa_[k] * self.means_[k] + n * xbar) / kappa_n
            self.kappa_[k] = kappa_n
            self.nu_[k] += n
        self.version_ += 1
        self._refresh()
        return self

    def _refresh(self) -> None:
        d = len(self.features)
        if self.infinite:
            self._df = np.full(len(self.classes), np.inf)
            scale = self.psi_
        else:
            self._df = self.nu_ - d + 1
            scale = self.psi_ * ((self.kappa_ + 1) / (self.kappa_ * self._df))[:, None, None]
        try:
            self._chol = np.linalg.cholesky(scale)
        except np.linalg.LinAlgError as exc:
            raise ModelFileError(f"participant model scale is not positive definite ({exc})") from None
        self._scale = scale
        self._logdet = 2 * np.log(np.diagonal(self._chol, axis1=1, axis2=2)).sum(axis=1)
        if not self.infinite:
            df = self._df
            self._log_norm = np.array([lgamma((v + d) / 2) - lgamma(v / 2) for v in df]) - 0.5 * d * np.log(df * np.pi)

    # --- inference --------------------------------------------------------------------------------
    def log_predictive(self, X) -> np.ndarray:
        """log p(x | c_k, participant's contacts so far), shape ``(N, K)`` for ``X`` ``(N, d)``.

        The NIW posterior predictive (multivariate Student-t); with an infinite prior strength it is
        exactly the trained model's ``log_likelihood`` (eq. 3). Same units as eq. 3 (log density
        over the feature units).
        """
        if self.infinite:
            return self.prior.log_likelihood(X)
        X = self.prior.model_scale(X)
        diff = X[:, None, :] - self.means_[None, :, :]
        z = np.linalg.solve(self._chol[None, :, :, :], diff[..., None])[..., 0]
        maha = np.einsum("nkd,nkd->nk", z, z)
        d = len(self.features)
        return (
            self._log_norm[None, :]
            - 0.5 * self._logdet[None, :]
            - 0.5 * (self._df + d)[None, :] * np.log1p(maha / self._df[None, :])
        )

    #: So an adaptive model stands wherever a ``TouchModel`` is used for inference (the runner).
    log_likelihood = log_predictive

    def predict_proba(self, X) -> np.ndarray:
        """Class posterior of one contact under a uniform class prior, shape ``(N, K)``."""
        ll = self.log_predictive(X)
        ll -= ll.max(axis=1, keepdims=True)
        p = np.exp(ll)
        return p / p.sum(axis=1, keepdims=True)

    @property
    def covariances_(self) -> np.ndarray:
        """Posterior mean of each class covariance, ``Psi_n / (nu_n - d - 1)``, shape ``(K, d, d)``
        (what a feature-space ellipse draws; the trained covariance at version 0)."""
        if self.infinite:
            return self.psi_.copy()
        return self.psi_ / (self.nu_ - len(self.features) - 1)[:, None, None]

    # --- persistence ------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The participant model file's content: the prior (whole) and each class's posterior."""

        def num(v: float):
            return None if np.isinf(v) else float(v)  # JSON has no inf: null = infinite strength

        return {
            "format": PARTICIPANT_MODEL_FORMAT,
            "version": PARTICIPANT_MODEL_VERSION,
            "features": list(self.features),
            "units": {f: FEATURE_UNITS.get(f, "") for f in self.features},
            "classes": list(self.classes),
            "kappa0": num(self.kappa0),
            "nu0": num(self.nu0),
            "model_version": int(self.version_),
            "prior": self.prior.to_dict(),
            "per_class": {
                c: {
                    "kappa": num(self.kappa_[k]),
                    "nu": num(self.nu_[k]),
                    "mean": self.means_[k].tolist(),
                    "psi": self.psi_[k].tolist(),
                    "n_adapted": int(self.n_adapted_[k]),
                }
                for k, c in enumerate(self.classes)
            },
        }

    @classmethod
    def from_dict(cls, data, source: str = "participant model") -> "AdaptiveTouchModel":
        def bad(msg: str) -> ModelFileError:
            return ModelFileError(f"{source}: {msg}")

        check_file_header(data, PARTICIPANT_MODEL_FORMAT, PARTICIPANT_MODEL_VERSION, "participant model file", bad)

        def num(v) -> float:
            return float("inf") if v is None else float(v)

        try:
            prior = TouchModel.from_dict(data["prior"], source=f"{source} (prior)")
            model = cls(prior, num(data["kappa0"]), num(data["nu0"]))
            per_class = data["per_class"]
            model.kappa_ = np.array([num(per_class[c]["kappa"]) for c in model.classes])
            model.nu_ = np.array([num(per_class[c]["nu"]) for c in model.classes])
            model.means_ = np.array([per_class[c]["mean"] for c in model.classes], dtype=np.float64)
            model.psi_ = np.array([per_class[c]["psi"] for c in model.classes], dtype=np.float64)
            model.n_adapted_ = np.array([per_class[c]["n_adapted"] for c in model.classes], dtype=np.int64)
            model.version_ = int(data["model_version"])
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise bad(f"missing or malformed field ({type(exc).__name__}: {exc})") from None
        k, d = len(model.classes), len(model.features)
        if model.means_.shape != (k, d) or model.psi_.shape != (k, d, d):
            raise bad(f"mean/psi shapes {model.means_.shape}/{model.psi_.shape} do not match {d} feature(s)")
        if not (np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.psi_))):
            raise bad("mean or psi holds NaN/inf")
        try:
            model._refresh()
        except ModelFileError as exc:
            raise bad(str(exc)) from None
        return model

    def save(self, path) -> Path:
        """Write the participant model file as JSON (atomically: a temporary file renamed over it)."""
        return write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path) -> "AdaptiveTouchModel":
        """Read a participant model file; any problem is a ``ModelFileError`` with a one-line reason."""
        data = read_json_file(path, "participant model file")
        return cls.from_dict(data, source=str(path))

    def __repr__(self) -> str:
        return (
            f"AdaptiveTouchModel(kappa0={self.kappa0}, nu0={self.nu0}, version={self.version_}, "
            f"n_adapted={self.n_adapted_.tolist()})"
        )
