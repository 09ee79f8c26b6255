"""Single-decision baselines: scikit-learn on the contact features, and the data set authors' raw-value SVM.

scikit-learn (a runtime dependency since the shrinkage class covariances) is imported lazily.
"""

from __future__ import annotations

import numpy as np

from perception.errors import ConfigError

#: Baseline names: Gaussian on one contact, sklearn on two features, authors' raw SVM.
BASELINES: tuple[str, ...] = ("gaussian", "svm", "logreg", "raw-svm")
SKLEARN_BASELINES: tuple[str, ...] = ("svm", "logreg", "raw-svm")
#: The data set authors' reported validation accuracy (11 classes, RBF SVM, raw values, single touch).
AUTHORS_RAW_SVM_ACCURACY: float = 0.89


def require_sklearn():
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise ConfigError(
            "the svm, logreg and raw-svm baselines need scikit-learn (a test/benchmark dependency: "
            "pip install -e '.[test]'), or choose --baselines gaussian"
        ) from None


def sklearn_feature_model(kind: str):
    """A fresh scikit-learn classifier on standardised contact features (``svm`` or ``logreg``)."""
    require_sklearn()
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    if kind == "svm":
        return make_pipeline(StandardScaler(), SVC(kernel="rbf", C=1.0, gamma="scale", class_weight="balanced"))
    if kind == "logreg":
        return make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000, class_weight="balanced"))
    raise ConfigError(f"unknown sklearn baseline {kind!r}")


def raw_svm_predictions(raw, labels, folds) -> np.ndarray:
    """The data set authors' setting per fold: RBF SVM (C = 100, gamma "scale", balanced weights) on
    raw values divided by the training folds' global standard deviation.

    Args:
        raw: shape ``(N, D)`` raw values of single touches.
        labels: shape ``(N,)`` int classes.
        folds: shape ``(N,)`` int folds.

    Returns shape ``(N,)`` predicted class of every unit (each predicted by the model that did not
    train on its fold).
    """
    require_sklearn()
    from sklearn.svm import SVC

    raw = np.asarray(raw, dtype=np.float64)
    pred = np.empty(len(labels), dtype=np.int64)
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        scale = raw[tr].std() or 1.0
        mean = raw[tr].mean()
        clf = SVC(kernel="rbf", C=100.0, gamma="scale", class_weight="balanced")
        clf.fit((raw[tr] - mean) / scale, labels[tr])
        pred[te] = clf.predict((raw[te] - mean) / scale)
    return pred
