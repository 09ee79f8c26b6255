"""The flat plot messages on MCAP: protobuf ``touch_emotion.plot.{Posterior,Decision,Trial}``.

One numeric field per value of the posterior, decision and trial events, for plotting by field in
Foxglove and as decoded fields after ``rerun mcap convert`` (topics ``/plot/*``; the JSON topics
stay the events' record, read back by the recorder's reader). Written only: nothing reads them back.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from perception.constants import TOUCH_CLASSES
from perception.events import Decision, PosteriorUpdate, TrialEnd, TrialStart

#: Outcome codes of the plot messages' ``correct`` field (a plot needs a number, not a null).
CORRECT_CODE = {True: 1, False: 0, None: -1}


def _plot_file() -> descriptor_pb2.FileDescriptorProto:
    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(
        name="touch_emotion/plot.proto", package="touch_emotion.plot", syntax="proto3"
    )
    specs = {
        "Posterior": [("trial", F.TYPE_INT32), ("contact_index", F.TYPE_INT32), ("step", F.TYPE_INT32)]
        + [(c, F.TYPE_DOUBLE) for c in TOUCH_CLASSES]
        + [("max", F.TYPE_DOUBLE), ("threshold", F.TYPE_DOUBLE), ("t", F.TYPE_DOUBLE)],
        "Decision": [
            ("trial", F.TYPE_INT32),
            ("touch", F.TYPE_STRING),
            ("confidence", F.TYPE_DOUBLE),
            ("contacts_used", F.TYPE_INT32),
            ("threshold", F.TYPE_DOUBLE),
            ("forced", F.TYPE_BOOL),
            ("instructed", F.TYPE_STRING),
            ("correct", F.TYPE_INT32),
            ("t", F.TYPE_DOUBLE),
        ],
        "Trial": [
            ("trial", F.TYPE_INT32),
            ("phase", F.TYPE_STRING),
            ("instructed", F.TYPE_STRING),
            ("decided", F.TYPE_STRING),
            ("emotion", F.TYPE_STRING),
            ("threshold", F.TYPE_DOUBLE),
            ("correct", F.TYPE_INT32),
            ("forced", F.TYPE_BOOL),
            ("contacts_used", F.TYPE_INT32),
            ("duration_s", F.TYPE_DOUBLE),
            ("t", F.TYPE_DOUBLE),
        ],
    }
    for name, fields in specs.items():
        m = f.message_type.add(name=name)
        for number, (field, typ) in enumerate(fields, start=1):
            m.field.add(name=field, number=number, type=typ, label=F.LABEL_OPTIONAL)
    return f


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_plot_file())
PlotPosterior = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Posterior"))
PlotDecision = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Decision"))
PlotTrial = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.plot.Trial"))


def plot_descriptor_set() -> bytes:
    """The FileDescriptorSet of the plot messages (the MCAP schema data of each plot topic)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_plot_file())
    return fds.SerializeToString()


def _f(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def plot_posterior(u: PosteriorUpdate, threshold: float | None) -> bytes:
    post = np.asarray(u.posterior, dtype=float).reshape(-1)
    values = {c: float(p) for c, p in zip(TOUCH_CLASSES, post)}
    return PlotPosterior(
        trial=int(u.trial),
        contact_index=int(u.contact_index),
        step=int(u.step),
        max=float(post.max()) if post.size else math.nan,
        threshold=math.nan if threshold is None else float(threshold),
        t=_f(u.t),
        **values,
    ).SerializeToString()


def plot_decision(d: Decision, instructed: str | None, correct: bool | None) -> bytes:
    return PlotDecision(
        trial=int(d.trial),
        touch=d.touch or "undecided",
        confidence=_f(d.confidence),
        contacts_used=int(d.contacts_used),
        threshold=_f(d.threshold),
        forced=bool(d.forced),
        instructed=instructed or "none",
        correct=CORRECT_CODE[correct],
        t=_f(d.t),
    ).SerializeToString()


def plot_trial_start(e: TrialStart) -> bytes:
    return PlotTrial(
        trial=int(e.trial),
        phase="start",
        instructed=e.instructed or "none",
        threshold=_f(e.threshold),
        correct=-1,
        t=_f(e.t),
    ).SerializeToString()


def plot_trial_end(e: TrialEnd) -> bytes:
    return PlotTrial(
        trial=int(e.trial),
        phase="end",
        instructed=e.instructed or "none",
        decided=e.decided or "undecided",
        emotion=e.emotion or "",
        threshold=_f(e.threshold),
        correct=CORRECT_CODE[e.correct],
        forced=bool(e.forced),
        contacts_used=int(e.contacts_used),
        duration_s=_f(e.t) - _f(e.t_start),
        t=_f(e.t),
    ).SerializeToString()
