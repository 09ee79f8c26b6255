"""``evaluate --from``: labelled recordings (``labelled.load_labelled``) through the cross-validation
(``cross_validation.evaluate``) in one call, ``evaluate_labelled``: the folds (stratified, or grouped:
leave one group out), ``--sensation auto`` chosen again inside each fold on its training touches,
the raw-frame baselines (each touch's mean frame; on the Epi set the raw values, and the authors'
setting on every native class), the evaluated feature ranges and, on the Epi set, the comparison
with the synthetic iCub sets and the shipped model (``synthetic_comparison``)."""

from __future__ import annotations

import time

import numpy as np

from perception.constants import FEATURES, PAPER_FEATURE_SETS, PAPER_FEATURES, PAPER_THRESHOLDS, TOUCH_CLASSES
from perception.errors import ConfigError
from sessions.sources.formats import epi_touch as epi
from perception.model import default_model
from perception.synthetic_datasets import testing_set, training_set

from .auto_sensation import fold_sensation
from .baselines import BASELINES
from .classes import resolve_classes
from .cross_validation import evaluate
from .folds import grouped_folds, stratified_folds
from .labelled_touches import TouchSet
from .results import EvaluationResult, SingleResult
from .scores import feature_ranges
from .segmentation_check import segmentation_check

EPI = "epi-touch"


def cv_folds(data: TouchSet, labels: np.ndarray, cv: str, n_folds: int, seed: int) -> tuple[np.ndarray, str]:
    """Each touch's fold and the folds in words: ``grouped`` leaves one group (``data.groups``) out,
    else ``n_folds`` stratified by native label."""
    if cv == "grouped":
        groups = sorted(set(data.groups))
        more = ", ..." if len(groups) > 8 else ""
        return grouped_folds(
            data.groups
        ), f"leave-one-group-out over {len(groups)} groups ({', '.join(groups[:8])}{more})"
    return stratified_folds(labels, n_folds, seed, strict=False), f"{n_folds}-fold stratified"


def _fold_sensations(data: TouchSet, folds: np.ndarray, overrides, log) -> tuple[dict, list[dict]]:
    """``--sensation auto`` chosen inside each fold on its training touches only (on all data it saw
    the test touches): each fold's contacts, and a row per fold for the settings (one line to ``log``)."""
    fold_contacts, rows = {}, []
    for f, params, _report, fold_data in fold_sensation(data, folds, overrides):
        fold_contacts[f] = fold_data.contact_arrays()
        check = segmentation_check(fold_data)
        rows.append(
            {
                "fold": f,
                "sensation": params.to_dict(),
                "describe": params.describe(),
                "contacts_in_stream": check["contacts_in_stream"],
                "touches_without_contact": check["touches_without_contact"],
                "idle_contacts": check["idle_contacts"],
            }
        )
        if log is not None:
            print(
                f"fold {f}: sensation auto on its training touches: {params.describe()}; "
                f"{check['contacts_in_stream']} contacts, {check['touches_without_contact']} touches without "
                f"contact, {check['idle_contacts']} idle",
                file=log,
            )
    return fold_contacts, rows


def evaluate_labelled(
    data: TouchSet,
    sources,
    *,
    mapping: dict[str, str] | None,
    mapping_text: str,
    check: dict,
    dataset: str | None = None,
    cv: str = "stratified",
    n_folds: int = 5,
    seed: int = 0,
    group_by: str | None = None,
    auto: bool = False,
    overrides: dict | None = None,
    feature_sets=None,
    covariance: str | None = None,
    thresholds=None,
    trials: int,
    max_contacts: int,
    baselines=None,
    synthetic: bool = True,
    log=None,
    t0: float | None = None,
) -> tuple[EvaluationResult, list[str]]:
    """The cross-validated evaluation of labelled data (``load_labelled``'s, of ``sources``) and the
    notes to show (``(result, notes)``).

    Args:
        mapping: native label -> evaluated class (None: every native class); ``mapping_text`` says it.
        check: ``segmentation_check(data)`` (kept in ``result.info``).
        dataset: ``"epi-touch"``: the raw-value baselines and the synthetic comparison (``synthetic``).
        cv, n_folds, seed, group_by: the folds (``cv_folds``).
        auto: ``--sensation auto``: chosen again inside each fold (``overrides`` on top), each
            fold's line to ``log``.
        feature_sets, covariance, thresholds, trials, max_contacts: ``cross_validation.evaluate``'s
            (None: the paper's feature sets and thresholds, ``ml`` covariances).
        baselines: names from ``BASELINES`` (None: every one the data allows).
        t0: ``time.perf_counter()`` when reading began (the data time in ``info["timing"]``).
    """
    t0 = time.perf_counter() if t0 is None else t0
    notes: list[str] = []
    native = data.classes
    classes, table = resolve_classes(native, mapping)
    labels = np.array([native.index(t.label) for t in data.touches])
    touch_class = table[labels]
    folds, cv_text = cv_folds(data, labels, cv, n_folds, seed)
    X, owner = data.contact_arrays()
    fold_contacts, fold_rows = _fold_sensations(data, folds, overrides, log) if auto else (None, [])
    t_data = time.perf_counter() - t0
    # each touch's mean frame over its labelled window, standardised on the training folds (raw_svm_predictions)
    raw, raw_description, raw_refs = data.touch_means, "RBF SVM on each touch's mean frame", []
    if dataset == EPI:
        raw, raw_description = epi.read_epi_touch(sources[0]).raw, "RBF SVM on raw values of one touch"
        if mapping is not None:  # the authors' own setting beside the mapped classes: every native class
            raw_refs.append(
                (
                    "raw-svm-11",
                    f"RBF SVM on raw values, {len(native)} classes (authors' setting)",
                    labels,
                    tuple(native),
                )
            )
    default_baselines = BASELINES if raw is not None else tuple(b for b in BASELINES if b != "raw-svm")
    baselines = tuple(baselines or default_baselines)
    if "raw-svm" in baselines and raw is None:
        raise ConfigError(f"the raw-svm baseline needs each touch's frames: {data.touch_means_note}")
    if raw is None and data.touch_means_note:
        notes.append(data.touch_means_note)
    result = evaluate(
        X,
        owner,
        touch_class,
        folds,
        classes,
        feature_sets=feature_sets or PAPER_FEATURE_SETS,
        covariance=covariance or "ml",
        thresholds=thresholds or PAPER_THRESHOLDS,
        trials=trials,
        seed=seed,
        max_contacts=max_contacts,
        baselines=baselines,
        raw=raw,
        raw_references=raw_refs,
        settings={
            "dataset": ", ".join(s["name"] for s in data.sources),
            "sources": data.sources,
            "mapping": mapping,
            "mapping_text": mapping_text,
            "sensation": data.sensation.to_dict(),
            "cv_text": cv_text,
            "group_by": group_by,
            **({"sensation_per_fold": fold_rows} if fold_rows else {}),
        },
        touch_group=data.groups,
        fold_contacts=fold_contacts,
        raw_description=raw_description,
    )
    result.settings["cv"] = "grouped (leave one group out)" if cv == "grouped" else "stratified"
    used = touch_class[owner] >= 0 if len(owner) else np.zeros(0, bool)
    result.info = {
        "n_touches": len(data.touches),
        "n_contacts": int(len(owner)),
        "segmentation": check,
        "evaluated_ranges": feature_ranges(X[used], touch_class[owner][used], classes),
        "timing": {"data_s": t_data, **result.info["timing"]},
    }
    result.scatter = {"X": X[used], "y": touch_class[owner][used], "classes": classes, "labels": list(classes)}
    if dataset == EPI and synthetic:
        synthetic_comparison(result, X, touch_class[owner], folds[owner], classes)
    return result, notes


def synthetic_comparison(result: EvaluationResult, X, contact_class, contact_fold, classes) -> None:
    """The synthetic iCub sets' feature ranges beside the data's and, on the four touch types, the
    shipped model (trained on them) applied as is: how far real touches are from the simulated skin
    (into ``result.info`` and ``result.single["shipped-model"]``)."""
    t1 = time.perf_counter()
    syn_X = np.concatenate([training_set().X, testing_set().X])  # (n, 2): the sets' own features
    syn_y = np.concatenate([training_set().y(), testing_set().y()])
    result.info["synthetic_ranges"] = feature_ranges(syn_X, syn_y, TOUCH_CLASSES, features=PAPER_FEATURES)
    result.info["synthetic_note"] = (
        "perception.synthetic training + test sets (iCub *_comp, pressure = fraction of 255)"
    )
    if tuple(classes) == tuple(TOUCH_CLASSES):
        model = default_model()
        keep = contact_class >= 0
        pred = np.argmax(model.log_likelihood(X[keep][:, [FEATURES.index(f) for f in model.features]]), axis=1)
        result.single["shipped-model"] = SingleResult(
            "shipped-model",
            "shipped model (synthetic iCub), not retrained",
            model.features,
            "contact",
            classes,
            contact_class[keep],
            pred,
            contact_fold[keep],
        )
    result.info["timing"]["synthetic_s"] = time.perf_counter() - t1
