"""Online adaptation in a session: the runner's after-trial hook (``run --adapt``, ``resume``, ``replay``).

After each trial the hook learns that trial's contacts into the participant's model
(``perception.adaptation.AdaptiveTouchModel``), labelled by the instructed touch (``supervised``) or
by the decision when its confidence exceeds ``min_confidence`` (``confident``), and returns the
``ModelUpdate`` event the runner records. The next trial decides with the updated posterior
predictive. The journal line of every trial names the model version that decided it.

What a session needs to rebuild the hook is in its metadata (``"adaptation"``: mode, confidence
level, prior strength); ``resume`` replays the journal's trials, in their recorded order, through
the same updates, so the continuation starts from exactly the state the first segment ended in
(the journal is the commit point: a trial in the journal has been learnt, even if the process died
before its ``ModelUpdate`` reached the recordings).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import numpy as np

from perception.adaptation import (
    ADAPT_MODES,
    DEFAULT_ADAPT_CONFIDENCE,
    DEFAULT_PRIOR_STRENGTH,
    AdaptiveTouchModel,
    adaptation_label,
)
from perception.errors import ConfigError
from perception.events import ModelUpdate

#: The participant model file written at the end of each segment of an adapted session.
PARTICIPANT_MODEL_FILE = "participant_model.json"


class SessionAdaptation:
    """Learns the participant after each trial.

    Args:
        model: the ``AdaptiveTouchModel`` (its prior is the session's trained model).
        mode: ``"supervised"`` or ``"confident"``.
        min_confidence: ``confident`` learns from decisions with confidence above this (0..1).
    """

    def __init__(self, model: AdaptiveTouchModel, mode: str, min_confidence: float = DEFAULT_ADAPT_CONFIDENCE):
        if mode not in ADAPT_MODES or mode == "off":
            raise ConfigError(f"--adapt must be one of {', '.join(ADAPT_MODES)}, got {mode!r}")
        if not 0.0 <= float(min_confidence) < 1.0:
            raise ConfigError(f"--adapt-confidence must be in [0, 1), got {min_confidence}")
        self.model = model
        self.mode = mode
        self.min_confidence = float(min_confidence)

    @classmethod
    def from_options(
        cls, prior, mode: str | None, min_confidence: float | None = None, strength: float | None = None
    ) -> "SessionAdaptation | None":
        """The hook for ``--adapt MODE [--adapt-confidence C] [--adapt-strength S]``; None for ``off``."""
        mode = mode or "off"
        if mode not in ADAPT_MODES:
            raise ConfigError(f"--adapt must be one of {', '.join(ADAPT_MODES)}, got {mode!r}")
        if mode == "off":
            if min_confidence is not None or strength is not None:
                raise ConfigError("--adapt-confidence / --adapt-strength need --adapt supervised or confident")
            return None
        strength = DEFAULT_PRIOR_STRENGTH if strength is None else float(strength)
        if np.isinf(strength):  # it would be recorded as null, and resume would adapt at the default
            raise ConfigError(
                f"--adapt-strength must be a finite number of pseudo-contacts, not {strength:g} "
                "(to never adapt: --adapt off)"
            )
        model = AdaptiveTouchModel(prior, kappa0=strength)
        return cls(model, mode, DEFAULT_ADAPT_CONFIDENCE if min_confidence is None else min_confidence)

    def metadata(self) -> dict[str, Any]:
        """The session metadata entry ``"adaptation"`` (enough to rebuild the hook on resume)."""

        def num(v: float):
            return None if np.isinf(v) else float(v)

        return {
            "mode": self.mode,
            "min_confidence": self.min_confidence,
            "kappa0": num(self.model.kappa0),
            "nu0": num(self.model.nu0),
            "participant_model": PARTICIPANT_MODEL_FILE,
        }

    @classmethod
    def from_metadata(
        cls, entry: dict[str, Any] | None, prior, trials: Iterable[dict[str, Any]] = ()
    ) -> "SessionAdaptation | None":
        """Rebuild the hook of a recorded session and learn its journal ``trials`` in order (resume)."""
        if not entry:
            return None
        try:
            kappa0 = float("inf") if entry.get("kappa0") is None else float(entry["kappa0"])
            nu0 = float("inf") if entry.get("nu0") is None else float(entry["nu0"])
            hook = cls(AdaptiveTouchModel(prior, kappa0, nu0), str(entry["mode"]), float(entry["min_confidence"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"the session's adaptation metadata is malformed ({type(exc).__name__}: {exc})") from None
        for r in trials:
            hook.learn(
                int(r["trial"]),
                float(r["t"]),
                r.get("instructed"),
                r.get("decided"),
                float(r["confidence"]),
                r.get("contacts") or (),
            )
        return hook

    @property
    def version(self) -> int:
        """The model version that will decide the next trial (0 = the trained model)."""
        return int(self.model.version_)

    def learn(
        self, trial: int, t: float, instructed: str | None, decided: str | None, confidence: float, contacts
    ) -> ModelUpdate | None:
        """Learn one ended trial (``contacts``: ``Contact`` events, their dicts, or an ``(n, d)``
        feature array in the model's order); returns its ``ModelUpdate``, or None when nothing was learnt
        (no label for this mode, or no contacts)."""
        label = adaptation_label(self.mode, instructed, decided, confidence, self.min_confidence)
        feats = self.model.features
        if isinstance(contacts, np.ndarray):  # already features, shape (n, d) in the model's order
            X = np.asarray(contacts, dtype=np.float64).reshape(-1, len(feats))
        else:  # Contact events (live) or their journal dicts (resume): the same float64 values either way
            X = np.array(
                [c.features(feats) if hasattr(c, "features") else [float(c[f]) for f in feats] for c in contacts],
                dtype=np.float64,
            ).reshape(-1, len(feats))
        if label is None or label not in self.model.classes or len(X) == 0:
            return None
        m = self.model.update(X, [label] * len(X))
        return ModelUpdate(
            trial=int(trial),
            t=float(t),
            version=m.version_,
            mode=self.mode,
            label=label,
            contacts_learnt=len(X),
            features=m.features,
            classes=m.classes,
            means=m.means_.copy(),
            covariances=m.covariances_,
            kappa=m.kappa_.copy(),
            nu=m.nu_.copy(),
            n_adapted=m.n_adapted_.copy(),
            transform=m.transform,
            transform_scale=() if m.prior.scale_ is None else tuple(map(float, m.prior.scale_)),
        )

    def after_trial(self, end) -> ModelUpdate | None:
        """The runner's hook: learn a ``TrialEnd`` (its observed contacts)."""
        return self.learn(end.trial, end.t, end.instructed, end.decided, end.confidence, end.contacts)

    def write(self, session_dir: Path) -> Path:
        """Write the participant model file into the session folder."""
        return self.model.save(Path(session_dir) / PARTICIPANT_MODEL_FILE)
