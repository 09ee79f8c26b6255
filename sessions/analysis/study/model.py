"""A participant-level model of accuracy: mixed-effects logistic regression, correct ~ threshold + (1 | participant).

Why this model: every trial is a binary outcome (correct or not; a forced trial counts as not
correct, as everywhere in this package) and the trials of one participant are not independent.
A logistic GLMM models exactly that: the threshold's effect as fixed log-odds differences from the
lowest threshold, and each participant's own level as a normal random intercept, so the report
can give the threshold effect *across participants* with an interval, and how much participants
differ (the random-intercept SD). We fit it with statsmodels' ``BinomialBayesMixedGLM``
(variational Bayes, weakly informative normal priors) rather than by maximum likelihood because
accuracy here is often at the ceiling (a simulated participant or a whole threshold with every
trial correct): under such complete separation the ML estimates run off to infinity, while the
prior keeps the posterior finite and honest (wide). A beta-binomial would capture the between-
participant spread too, but only one proportion at a time, not the threshold effect within
participants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _expit(x):
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=float)))


@dataclass
class ParticipantAccuracyModel:
    """Mixed-effects logistic regression of correct on threshold, participant as random intercept.

    Parameters:
        fe_prior_sd: prior SD of every fixed effect (log-odds); statsmodels' default 2.
        vc_prior_sd: prior SD of the log of the random-intercept SD; statsmodels' default 1.
        z: half-width of the reported intervals in posterior SDs (1.96: 95 %, normal approximation).

    After ``fit``: ``thresholds_`` (T,), ``participants_`` (P,), ``coef_`` (T,) posterior means of
    [intercept, log-odds difference of each further threshold vs the first], ``coef_sd_`` (T,),
    ``participant_sd_`` (log-odds), ``participant_sd_interval_``, ``random_effects_`` (P,).
    """

    fe_prior_sd: float = 2.0
    vc_prior_sd: float = 1.0
    z: float = 1.96

    def fit(self, threshold: np.ndarray, participant: np.ndarray, correct: np.ndarray) -> ParticipantAccuracyModel:
        """threshold (N,) float, participant (N,) labels, correct (N,) bool: one row per trial."""
        from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

        threshold = np.round(np.asarray(threshold, dtype=float), 6)
        participant = np.asarray(participant, dtype=object)
        y = np.asarray(correct, dtype=float)
        self.thresholds_ = np.array(sorted(set(threshold.tolist())))
        self.participants_ = np.array(sorted(set(participant.tolist())), dtype=object)
        if len(self.participants_) < 2:
            raise ValueError("the participant-level model needs at least two participants")
        t_ix = np.searchsorted(self.thresholds_, threshold)
        exog = np.zeros((len(y), len(self.thresholds_)))
        exog[:, 0] = 1.0
        for k in range(1, len(self.thresholds_)):
            exog[:, k] = t_ix == k
        p_ix = np.searchsorted(self.participants_, participant)
        exog_vc = np.zeros((len(y), len(self.participants_)))
        exog_vc[np.arange(len(y)), p_ix] = 1.0
        names = ["intercept"] + [f"threshold {t:g} vs {self.thresholds_[0]:g}" for t in self.thresholds_[1:]]
        model = BinomialBayesMixedGLM(
            y,
            exog,
            exog_vc,
            np.zeros(len(self.participants_), dtype=int),
            vcp_p=self.vc_prior_sd,
            fe_p=self.fe_prior_sd,
            fep_names=names,
            vcp_names=["participant"],
        )
        res = model.fit_vb()
        self.names_ = names
        self.coef_ = np.asarray(res.fe_mean, dtype=float)
        self.coef_sd_ = np.asarray(res.fe_sd, dtype=float)
        log_sd, log_sd_sd = float(res.vcp_mean[0]), float(res.vcp_sd[0])
        self.participant_sd_ = float(np.exp(log_sd))
        self.participant_sd_interval_ = (
            float(np.exp(log_sd - self.z * log_sd_sd)),
            float(np.exp(log_sd + self.z * log_sd_sd)),
        )
        self.random_effects_ = np.asarray(res.vc_mean, dtype=float)
        self.n_trials_ = len(y)
        return self

    def _eta(self, threshold: np.ndarray) -> np.ndarray:
        t_ix = np.searchsorted(self.thresholds_, np.round(np.asarray(threshold, dtype=float), 6))
        eta = np.full(len(t_ix), self.coef_[0])
        eta[t_ix > 0] += self.coef_[t_ix[t_ix > 0]]
        return eta

    def predict_proba(self, threshold: np.ndarray) -> np.ndarray:
        """(N,) probability of a correct trial at each threshold for a typical participant (random effect 0)."""
        return _expit(self._eta(threshold))

    def summary(self) -> dict:
        """JSON-ready: fixed effects (log-odds, odds ratios, intervals), participant SD, accuracy per threshold."""
        z = self.z
        fixed = []
        for name, b, s in zip(self.names_, self.coef_, self.coef_sd_):
            row = {
                "term": name,
                "log_odds": float(b),
                "sd": float(s),
                "low": float(b - z * s),
                "high": float(b + z * s),
            }
            if name != "intercept":
                row.update(
                    odds_ratio=float(np.exp(b)),
                    odds_ratio_low=float(np.exp(b - z * s)),
                    odds_ratio_high=float(np.exp(b + z * s)),
                )
            fixed.append(row)
        acc = []
        for k, t in enumerate(self.thresholds_):
            b = self.coef_[0] + (self.coef_[k] if k else 0.0)
            # the mean-field VB posterior treats the intercept and a difference as independent
            s = float(np.hypot(self.coef_sd_[0], self.coef_sd_[k] if k else 0.0))
            acc.append(
                {
                    "threshold": float(t),
                    "accuracy": float(_expit(b)),
                    "low": float(_expit(b - z * s)),
                    "high": float(_expit(b + z * s)),
                }
            )
        return {
            "model": "mixed-effects logistic regression: correct ~ threshold + (1 | participant)",
            "fit": "statsmodels BinomialBayesMixedGLM, variational Bayes (fit_vb)",
            "priors": {"fixed_effects_sd": self.fe_prior_sd, "log_participant_sd_sd": self.vc_prior_sd},
            "interval": f"posterior mean +- {z:g} posterior SD (normal approximation)",
            "trials": int(self.n_trials_),
            "participants": int(len(self.participants_)),
            "fixed_effects": fixed,
            "participant_sd_log_odds": self.participant_sd_,
            "participant_sd_interval": list(self.participant_sd_interval_),
            "accuracy_typical_participant": acc,
            "participant_effects": [
                {"participant": str(p), "log_odds": float(u)} for p, u in zip(self.participants_, self.random_effects_)
            ],
        }
