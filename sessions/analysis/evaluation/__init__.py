"""Evaluation of the sequential Bayesian perception on labelled recorded touches, against baselines.

Protocol (one run, one set of folds for every method):

- the touches are split by ``stratified_folds`` (stratified by native class, seeded) into k folds;
  every contact belongs to the fold of its touch, so no touch is ever both trained and tested on;
- **sequential** (the paper's III-A protocol on real data): per fold, one ``TouchModel`` per feature
  set is fitted on the training folds' contacts; then, per belief threshold, trials draw a class
  uniformly and contacts of that class from the *test fold* (with replacement, as the paper's
  simulated experiment does) until the posterior crosses the threshold or the cap is reached
  (forced = not correct). All feature sets see the same drawn contacts. Threshold 0.0 is the
  single-contact decision on the same draws;
- **in-order** (what a live session sees, on the recording's own order, no draws): *single touch*,
  one trial per test touch over its own contacts in recorded order; *repeated*, the live protocol
  (the participant repeats the instructed touch until the robot decides): a trial starts at a test
  touch and takes, in recorded order, its contacts and then those of the following test touches of
  the same class and group until the threshold or the cap; the next trial starts at the next touch
  (non-overlapping, each touch starts at most one trial); undecided when the cap is reached or the
  recording runs out of touches of the class (``ran_out``);
- **single-contact baselines** on the same test contacts: the Gaussian model (one contact, i.e.
  threshold 0, evaluated on every test contact), and scikit-learn's RBF SVM and logistic regression
  on the same two features (standardised; ``class_weight="balanced"`` because the Gaussian's uniform
  prior and the trials' uniform class draw are balanced too);
- **reference**: the data set authors' setting, an RBF SVM (C = 100, gamma "scale", balanced
  weights, inputs divided by the training data's global standard deviation) on all raw values of a
  single touch (all-zero touches removed, as the authors did), on the native classes and, when a
  mapping is used, on the mapped classes too.

Accuracy is class-balanced everywhere (trials: uniform class draw; per-contact/touch methods: mean
per-class recall), with a 95 % t-interval over the k folds (the spread of real test sets; the same
kind of interval for every method). The JSON also gives Wilson intervals (over test units for the
single-contact methods; over simulated trials, i.e. Monte Carlo precision only, for the sequential
ones) and plain (unbalanced) accuracy.

Modules, one job each: ``folds`` (stratified and grouped folds), ``classes`` (mapping native labels to
the evaluated classes), ``scores`` (balanced accuracy, fold intervals, feature percentiles),
``in_order`` (the in-order protocols, single touch and repeated), ``baselines`` (scikit-learn and the authors' raw SVM; a
test/benchmark-only dependency, imported lazily), ``cross_validation`` (``evaluate``, the driver),
``results`` (what was measured, its JSON), ``report`` (the Markdown / HTML / CSV outputs through
``reports.writers``, and the terminal's lines) and ``plots`` (the figures); ``labelled_evaluation``
(``evaluate_labelled``: ``evaluate --from``, labelled data through the folds, fold sensation, baselines
and cross-validation to one result). Beside the cross-validation: ``experiment`` and
``experiment_report`` (the paper's simulated experiment), ``online_adaptation`` (``evaluate --adapt``:
grouped cross-validation of learning the participant, through ``in_order.in_order_trial``) with
``adaptation_trials`` (labelled recordings as its trials, refit per fold) and ``adaptation_report``
(its files and terminal lines), and the ``calibration*`` modules (``calibrate``). The data they all read: ``labelled_touches`` (labelled touches of
recordings and the contacts assigned to them, for train / evaluate / calibrate ``--from``),
``segmentation_check`` (contacts per touch and the warnings of bad segmentation), ``idle`` (the
frames outside the labelled touches and the taxel floor learnt from them),
``sensation_search`` (the ``--sensation auto`` search and its report lines), ``auto_sensation``
(the search on one recording, or on a fold's training side only) and above them
``labelled`` (``load_labelled``: read, choose, segment and label in one call).
"""

from .baselines import (
    AUTHORS_RAW_SVM_ACCURACY,
    BASELINES,
    SKLEARN_BASELINES,
    raw_svm_predictions,
    require_sklearn,
    sklearn_feature_model,
)
from .classes import parse_mapping, resolve_classes
from .cross_validation import evaluate
from .folds import FoldSplit, fold_splits, grouped_folds, stratified_folds
from .in_order import InOrderResults, RepeatedInOrderResults, in_order_trials, repeated_in_order_trials
from .report import (
    IN_ORDER_COLUMNS,
    SUMMARY_COLUMNS,
    build_report,
    feature_rows,
    in_order_rows,
    summary_text,
    write_evaluation,
)
from .results import EvaluationResult, SingleResult
from .scores import balanced_accuracy, feature_ranges, fold_interval

__all__ = [
    "AUTHORS_RAW_SVM_ACCURACY",
    "BASELINES",
    "IN_ORDER_COLUMNS",
    "SKLEARN_BASELINES",
    "SUMMARY_COLUMNS",
    "EvaluationResult",
    "FoldSplit",
    "feature_rows",
    "InOrderResults",
    "RepeatedInOrderResults",
    "SingleResult",
    "balanced_accuracy",
    "build_report",
    "evaluate",
    "feature_ranges",
    "fold_interval",
    "fold_splits",
    "grouped_folds",
    "in_order_rows",
    "in_order_trials",
    "parse_mapping",
    "raw_svm_predictions",
    "repeated_in_order_trials",
    "require_sklearn",
    "resolve_classes",
    "sklearn_feature_model",
    "stratified_folds",
    "summary_text",
    "write_evaluation",
]
