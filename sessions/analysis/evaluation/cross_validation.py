"""The cross-validated evaluation (the package docstring's protocol): one set of folds for the
sequential trials of every feature set, the in-order replay and the single-decision baselines."""

from __future__ import annotations

import time

import numpy as np

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    FEATURE_SETS,
    FEATURES,
    PAPER_FEATURE_SETS,
    PAPER_FEATURES,
    PAPER_THRESHOLDS,
)
from perception.decision import TrialResults, check_threshold, draw_trials, run_trials
from perception.errors import ConfigError
from perception.model import TouchModel, _canonical_features, check_covariance, feature_set_transform

from .baselines import BASELINES, SKLEARN_BASELINES, raw_svm_predictions, require_sklearn, sklearn_feature_model
from .in_order import InOrderResults, RepeatedInOrderResults, in_order_trials, repeated_in_order_trials
from .selection import choose_model
from .results import EvaluationResult, SingleResult


#: The feature-set name whose features and covariance are chosen inside each training fold.
AUTO = "auto"


def named_feature_sets(feature_sets) -> dict[str, tuple[str, ...]]:
    """Feature sets as ``{name: features}``: names of ``constants.FEATURE_SETS``, or a mapping of
    names to feature tuples (a custom set, e.g. ``{"pressure+spread": ("pressure", "spread")}``);
    ``AUTO`` (``"auto"``): chosen with its covariance inside each training fold (``selection``)."""
    if isinstance(feature_sets, dict) and AUTO in feature_sets:
        rest = named_feature_sets({k: v for k, v in feature_sets.items() if k != AUTO}) if len(feature_sets) > 1 else {}
        return {**rest, AUTO: FEATURES}
    if not isinstance(feature_sets, dict) and AUTO in feature_sets:
        rest = [fs for fs in feature_sets if fs != AUTO]
        return {**(named_feature_sets(rest) if rest else {}), AUTO: FEATURES}
    if isinstance(feature_sets, dict):
        try:
            out = {str(k): _canonical_features(v) for k, v in feature_sets.items()}
        except ConfigError as exc:
            raise ConfigError(f"feature set: {exc}") from None
    else:
        unknown = [fs for fs in feature_sets if fs not in FEATURE_SETS]
        if unknown:
            raise ConfigError(f"unknown feature set(s) {', '.join(unknown)}; known: {', '.join(FEATURE_SETS)}")
        out = {fs: FEATURE_SETS[fs] for fs in feature_sets}
    if not out:
        raise ConfigError(f"no feature set; known: {', '.join(FEATURE_SETS)}")
    return out


def evaluate(
    contact_X,
    contact_touch,
    touch_class,
    touch_fold,
    classes,
    *,
    feature_sets=PAPER_FEATURE_SETS,
    thresholds=PAPER_THRESHOLDS,
    trials: int = 5000,
    seed: int = 0,
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL,
    baselines=BASELINES,
    regularisation: float = 1e-3,
    confusion_thresholds=(0.0, 0.99),
    raw=None,
    raw_references=(),
    settings: dict | None = None,
    touch_group=None,
    fold_contacts: dict | None = None,
    raw_description: str = "RBF SVM on raw values of one touch",
    covariance: str = "ml",
) -> EvaluationResult:
    """Cross-validated evaluation (the protocol of the package docstring) on segmented contacts.

    Args:
        contact_X: shape ``(M, len(FEATURES))`` contact features in ``constants.FEATURES`` order
            (or only the first columns of it, as far as the feature sets use them).
        contact_touch: shape ``(M,)`` int, the touch each contact belongs to.
        touch_class: shape ``(N,)`` int, evaluated class of each touch (index into ``classes``),
            -1 for a touch left out (a class the mapping does not use).
        touch_fold: shape ``(N,)`` int, fold of each touch (``stratified_folds``).
        classes: evaluated class names (K).
        feature_sets: names from ``constants.FEATURE_SETS`` (default the paper's three), or a mapping
            name -> features (``named_feature_sets``).
        thresholds: belief thresholds in [0, 1); 0.0 and the ``confusion_thresholds`` are added.
        trials: trials per threshold and feature set, split evenly over the folds.
        seed: seed of the trial draws (fold f uses ``default_rng([seed, f])``).
        max_contacts: cap per trial.
        baselines: names from ``BASELINES``.
        raw: shape ``(N, D)`` raw values per touch, for ``raw-svm``.
        raw_references: extra raw-svm runs as ``(key, description, labels (N,) int or -1, class names)``
            (e.g. the native 11 classes), on the same folds.
        settings: extra settings recorded in the result.
        touch_group: shape ``(N,)`` group (participant) of each touch, for the repeated in-order
            protocol's streams (default: one group). Touches are in recorded order (index order).
        fold_contacts: fold -> ``(contact_X, contact_touch)`` segmented with that fold's own settings
            (``--sensation auto`` chosen on its training touches, ``auto_sensation.fold_sensation``); that fold
            trains and tests on them instead of ``contact_X`` / ``contact_touch``.
        raw_description: the ``raw-svm`` row's description (what one raw unit is).
        covariance: the class covariance estimator of every Gaussian (``perception.model.COVARIANCES``);
            the ``auto`` set chooses its own in each fold (``selection.choose_model`` on the training
            contacts only; the choices are in ``settings["auto_choice"]``).

    The SVM / logistic-regression baselines use the paper's two features (``PAPER_FEATURES``).
    """
    t_start = time.perf_counter()
    X = np.asarray(contact_X, dtype=np.float64)
    contact_touch = np.asarray(contact_touch, dtype=np.int64)
    touch_class = np.asarray(touch_class, dtype=np.int64)
    touch_fold = np.asarray(touch_fold, dtype=np.int64)
    classes = tuple(classes)
    k = len(classes)
    sets = named_feature_sets(feature_sets)
    feature_sets = tuple(sets)
    check_covariance(covariance)
    width = max(FEATURES.index(f) for fsf in sets.values() for f in fsf) + 1
    if X.ndim != 2 or X.shape[1] < max(width, len(PAPER_FEATURES)):
        raise ConfigError(f"contact features have shape {X.shape}, need the first {width} of {', '.join(FEATURES)}")
    bad = [b for b in baselines if b not in BASELINES]
    if bad:
        raise ConfigError(f"unknown baseline(s) {', '.join(bad)}; known: {', '.join(BASELINES)}")
    if any(b in SKLEARN_BASELINES for b in baselines):
        require_sklearn()
    if int(trials) < 1 or int(max_contacts) < 1:
        raise ConfigError(f"trials and max_contacts must be >= 1, got {trials}, {max_contacts}")
    thresholds = np.asarray(sorted({round(float(t), 6) for t in (*thresholds, 0.0, *confusion_thresholds)}))
    for th in thresholds:
        check_threshold(th)
    folds = np.unique(touch_fold)
    per_fold = max(1, int(trials) // len(folds))
    in_parts: dict[str, list[InOrderResults]] = {fs: [] for fs in feature_sets}
    in_fold_acc: dict[str, list[np.ndarray]] = {fs: [] for fs in feature_sets}
    rep_parts: dict[str, list[RepeatedInOrderResults]] = {fs: [] for fs in feature_sets}
    rep_fold_acc: dict[str, list[np.ndarray]] = {fs: [] for fs in feature_sets}
    touch_group = None if touch_group is None else np.asarray(touch_group)

    def add_in_order(fs: str, touch_ll, fold_touches) -> None:
        """The single-touch and repeated in-order trials of one fold's test touches, for feature set ``fs``."""
        io = in_order_trials(touch_ll, touch_class[fold_touches], thresholds, int(max_contacts), k)
        in_parts[fs].append(io)
        in_fold_acc[fs].append(io.accuracy)
        rep = repeated_in_order_trials(
            touch_ll,
            touch_class[fold_touches],
            thresholds,
            int(max_contacts),
            k,
            None if touch_group is None else touch_group[fold_touches],
        )
        rep_parts[fs].append(rep)
        rep_fold_acc[fs].append(rep.accuracy)

    fold_notes: list[str] = []
    folds_run: list[int] = []

    def contact_index(X, contact_touch):
        """Each touch's contact rows in recorded order (rows are in time order per touch), and each
        contact's class, fold and whether it is evaluated."""
        X = np.asarray(X, dtype=np.float64)
        contact_touch = np.asarray(contact_touch, dtype=np.int64)
        rows: dict[int, list[int]] = {}
        for row, tch in enumerate(contact_touch):
            rows.setdefault(int(tch), []).append(row)
        c_class = touch_class[contact_touch]
        return X, rows, c_class, touch_fold[contact_touch], c_class >= 0, contact_touch

    all_contacts = contact_index(X, contact_touch)
    _, _, _, _, used, _ = all_contacts
    auto_choice: list[dict] = []
    cols = {fs: [FEATURES.index(f) for f in sets[fs]] for fs in feature_sets}
    paper_cols = [FEATURES.index(f) for f in PAPER_FEATURES]
    parts: dict[str, list[TrialResults]] = {fs: [] for fs in feature_sets}
    fold_acc: dict[str, list[np.ndarray]] = {fs: [] for fs in feature_sets}
    single_pred: dict[str, list[np.ndarray]] = {}
    y_true, y_fold = [], []
    timing = {"fit_s": 0.0, "trials_s": 0.0, "sklearn_s": 0.0}
    for f in folds:
        X, touch_rows, c_class, c_fold, c_used, c_touch = (
            all_contacts if fold_contacts is None else contact_index(*fold_contacts[int(f)])
        )
        tr, te = c_used & (c_fold != f), c_used & (c_fold == f)
        ytr, yte = c_class[tr], c_class[te]
        # a fold that lacks a class is reported and handled: a class without training contacts
        # cannot be decided in it (likelihood 0); trials draw only the classes it has test contacts of
        present_tr = np.flatnonzero(np.bincount(ytr, minlength=k) > 0)
        present_te = np.flatnonzero(np.bincount(yte, minlength=k) > 0)
        miss_tr = [classes[i] for i in range(k) if i not in set(present_tr)]
        miss_te = [classes[i] for i in range(k) if i not in set(present_te)]
        if miss_tr:
            fold_notes.append(f"fold {f}: no training contacts of {', '.join(miss_tr)}: not decidable in this fold")
        if miss_te:
            fold_notes.append(f"fold {f}: no test contacts of {', '.join(miss_te)}: its trials draw the other classes")
        fold_touches = [int(u) for u in np.flatnonzero((touch_fold == f) & (touch_class >= 0))]
        if len(present_tr) < 2 or not fold_touches:
            fold_notes.append(f"fold {f}: skipped ({len(present_tr)} trained class(es), {len(present_te)} tested)")
            continue
        if len(present_te) == 0:
            # its touches are there but segmentation found no contact in them (e.g. settings chosen on
            # the other groups): the live protocols count them undecided instead of leaving the fold out
            fold_notes.append(
                f"fold {f}: none of its {len(fold_touches)} test touches has a contact: undecided in "
                "the in-order protocols; no paper-protocol trials or single-contact predictions"
            )
            empty = [np.zeros((0, k)) for _ in fold_touches]
            for fs in feature_sets:
                add_in_order(fs, empty, fold_touches)
            continue
        folds_run.append(int(f))
        y_true.append(yte)
        y_fold.append(np.full(len(yte), f))
        rng = np.random.default_rng([int(seed), int(f)])
        te_index = {c: i for i, c in enumerate(present_te)}
        true_sub, draws = draw_trials(
            np.array([te_index[c] for c in yte]), len(thresholds), per_fold, rng, int(max_contacts), len(present_te)
        )
        true = present_te[true_sub]
        tr_index = {c: i for i, c in enumerate(present_tr)}
        te_rows = np.flatnonzero(te)
        pos_in_te = {int(r): i for i, r in enumerate(te_rows)}
        for fs in feature_sets:
            t0 = time.perf_counter()
            fs_features, fs_cols, fs_cov = sets[fs], cols[fs], covariance
            if fs == AUTO:  # chosen on this fold's training contacts only
                chosen, fs_cov, scores = choose_model(
                    X[tr], ytr, c_touch[tr], k, regularisation=regularisation, seed=seed
                )
                fs_features = FEATURE_SETS[chosen]
                fs_cols = [FEATURES.index(x) for x in fs_features]
                auto_choice.append(
                    {
                        "fold": int(f),
                        "feature_set": chosen,
                        "covariance": fs_cov,
                        "inner_balanced_accuracy": scores[f"{chosen}/{fs_cov}"],
                    }
                )
            model = TouchModel(
                fs_features,
                regularisation,
                tuple(classes[i] for i in present_tr),
                fs_cov,
                feature_set_transform(chosen if fs == AUTO else fs),
            ).fit(X[tr][:, fs_cols], np.array([tr_index[c] for c in ytr]))
            ll = np.full((len(te_rows), k), -np.inf)
            ll[:, present_tr] = model.log_likelihood(X[te][:, fs_cols])
            timing["fit_s"] += time.perf_counter() - t0
            touch_ll = [ll[[pos_in_te[r] for r in touch_rows.get(u, [])]] for u in fold_touches]
            add_in_order(fs, touch_ll, fold_touches)
            t0 = time.perf_counter()
            r = run_trials(ll, yte, thresholds, per_fold, rng, int(max_contacts), draws=draws, true=true)
            timing["trials_s"] += time.perf_counter() - t0
            parts[fs].append(r)
            fold_acc[fs].append(r.accuracy)
            if "gaussian" in baselines:
                single_pred.setdefault(f"gaussian-{fs}", []).append(np.argmax(ll, axis=1))
        t0 = time.perf_counter()
        for kind in ("svm", "logreg"):
            if kind in baselines:
                clf = sklearn_feature_model(kind).fit(X[tr][:, paper_cols], ytr)
                single_pred.setdefault(kind, []).append(np.asarray(clf.predict(X[te][:, paper_cols]), dtype=np.int64))
        timing["sklearn_s"] += time.perf_counter() - t0

    if not folds_run:
        raise ConfigError("no fold could be evaluated: " + "; ".join(fold_notes))
    in_order = {
        fs: InOrderResults(
            thresholds=thresholds,
            true=np.concatenate([r.true for r in rs]),
            decided=np.concatenate([r.decided for r in rs], axis=1),
            contacts=np.concatenate([r.contacts for r in rs], axis=1),
            k=k,
        )
        for fs, rs in in_parts.items()
    }
    in_order_repeated = {
        fs: RepeatedInOrderResults(
            thresholds=thresholds,
            true=np.concatenate([r.true for r in rs]),
            k=k,
            **{
                a: np.concatenate([getattr(r, a) for r in rs], axis=1)
                for a in ("started", "decided", "contacts", "touches", "ran_out")
            },
        )
        for fs, rs in rep_parts.items()
    }
    sequential = {}
    for fs, rs in parts.items():
        sequential[fs] = TrialResults(
            thresholds=thresholds,
            true=np.concatenate([r.true for r in rs], axis=1),
            decided=np.concatenate([r.decided for r in rs], axis=1),
            contacts=np.concatenate([r.contacts for r in rs], axis=1),
            max_contacts=int(max_contacts),
        )
    yt, yf = np.concatenate(y_true), np.concatenate(y_fold)
    descriptions = {"svm": "SVM (RBF) on one contact", "logreg": "logistic regression on one contact"}
    auto_features = tuple(x for x in FEATURES if any(x in FEATURE_SETS[c["feature_set"]] for c in auto_choice))
    single: dict[str, SingleResult] = {}
    for key, preds in single_pred.items():
        if key.startswith("gaussian-"):
            fs = key.removeprefix("gaussian-")
            single[key] = SingleResult(
                key,
                "Gaussian on one contact (every test contact)",
                sets[fs] if fs != AUTO else auto_features,
                "contact",
                classes,
                yt,
                np.concatenate(preds),
                yf,
            )
        else:
            single[key] = SingleResult(
                key, descriptions[key], PAPER_FEATURES, "contact", classes, yt, np.concatenate(preds), yf
            )
    if "raw-svm" in baselines:
        if raw is None:
            raise ConfigError("the raw-svm baseline needs the raw values of the touches")
        t0 = time.perf_counter()
        runs = [("raw-svm", raw_description, touch_class, classes), *raw_references]
        for key, desc, labels, names in runs:
            labels = np.asarray(labels)
            nonzero = np.asarray(raw).reshape(len(raw), -1).any(axis=1)
            sel = (labels >= 0) & nonzero  # the authors removed all-zero touches
            pred = raw_svm_predictions(np.asarray(raw)[sel], labels[sel], touch_fold[sel])
            single[key] = SingleResult(key, desc, ("raw",), "touch", tuple(names), labels[sel], pred, touch_fold[sel])
        timing["raw_svm_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    run_settings = {
        "folds": int(len(folds)),
        "seed": int(seed),
        "trials_per_threshold": per_fold * len(folds),
        "trials_per_fold": per_fold,
        "max_contacts": int(max_contacts),
        "feature_sets": list(feature_sets),
        "feature_set_features": {fs: list(f if fs != AUTO else auto_features) for fs, f in sets.items()},
        "covariance": covariance,
        **({"auto_choice": auto_choice} if auto_choice else {}),
        "baselines": list(baselines),
        "regularisation": regularisation,
        "contacts_used": int(used.sum()),
        "touches_used": int(np.sum(touch_class >= 0)),
        "protocols": [
            "paper: contacts drawn at random from the test pool of the class, with replacement",
            "in-order: each test touch's own contacts in recorded order, without replacement",
            "in-order repeated: the live protocol on the recording; a trial takes the test touches of "
            "its class and group in recorded order until the threshold or the cap; trials do not overlap",
        ],
        "fold_notes": fold_notes,
        "cv": "stratified",
    }
    run_settings.update(settings or {})
    return EvaluationResult(
        classes=classes,
        thresholds=thresholds,
        sequential=sequential,
        fold_accuracy={fs: np.array(v) for fs, v in fold_acc.items()},
        single=single,
        settings=run_settings,
        confusion_thresholds=tuple(float(t) for t in confusion_thresholds),
        info={"timing": timing},
        in_order=in_order,
        in_order_fold_accuracy={fs: np.array(v) for fs, v in in_fold_acc.items()},
        in_order_repeated=in_order_repeated,
        in_order_repeated_fold_accuracy={fs: np.array(v) for fs, v in rep_fold_acc.items()},
    )
