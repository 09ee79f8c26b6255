"""The trials ``evaluate --from ... --adapt`` runs (``online_adaptation.grouped_adaptation``): each
labelled touch of the recordings as an in-order trial (its contacts in time order, times from the
labelled start), grouped by participant, and the per-fold refit when sensation settings are learnt
from the data (``--sensation auto``, a taxel floor)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from perception.constants import TOUCH_CLASSES

from .auto_sensation import training_streams
from .classes import resolve_classes
from .labelled_touches import TouchSet, build
from .online_adaptation import InOrderTrial
from . import idle, sensation_search  # through the modules: their choices can be spied on (test_evaluate_folds_raw)


def recorded_trials(data: TouchSet, mapping: dict[str, str] | None, *, auto: bool = False, overrides=None):
    """``(trials, refit)``: one ``InOrderTrial`` per labelled touch whose label ``mapping`` keeps (None:
    every label), and ``refit(train) -> trials`` (``grouped_adaptation``'s ``refit_trials``) when the
    settings are learnt from the data, else None.

    ``auto``: the settings are chosen (``choose_sensation``) inside each fold on its training trials'
    streams only; a taxel floor the settings ask for is learnt there too. Chosen on all data, the
    held-out participant's touches would leak into them. ``overrides``: sensation fields on top."""
    native = data.classes
    classes, table = resolve_classes(native, mapping)
    kept = np.array([int(table[native.index(t.label)]) >= 0 for t in data.touches], bool)  # labels the mapping keeps

    def trials_of(d: TouchSet) -> list[InOrderTrial]:
        return [
            InOrderTrial.from_touch(t, classes[int(table[native.index(t.label)])]) for t, k in zip(d.touches, kept) if k
        ]

    refit = None
    if auto or data.sensation.needs_floor:

        def refit(train):
            touch_train = np.zeros(len(data.touches), bool)
            touch_train[np.flatnonzero(kept)[np.asarray(train, bool)]] = True
            side = training_streams(data.streams, touch_train)
            params = sensation_search.choose_sensation(side)[0] if auto else replace(data.sensation, taxel_floor=None)
            return trials_of(build(data.streams, idle.learn_floor(side, params.updated(**(overrides or {})))))

    return trials_of(data), refit


def trial_classes(trials) -> tuple[str, ...]:
    """The evaluated classes of ``trials``: the four touch types when the labels are among them
    (in ``TOUCH_CLASSES`` order), else the labels in order of appearance."""
    classes = tuple(dict.fromkeys(t.label for t in trials))
    return TOUCH_CLASSES if set(classes) <= set(TOUCH_CLASSES) else classes
