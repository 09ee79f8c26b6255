"""What-if replay: sensation + perception run again over a session's recorded raw frames.

The recorded trial boundaries and instructed touches are kept; the belief threshold(s), the touch
model and its features may change. The replay goes through the live session's own pieces:
contacts are re-segmented from the raw frames by a ``Sensation`` with the session's recorded
settings (``session.json`` ``"sensation"``), each trial is a ``sessions.session.trial.Trial`` (the runner's:
a contact counts when it ends inside the trial's recorded frame window ``seq_start..seq_end`` and
started at or after the trial start, ``Trial.accepts``), scored by the session's model and capped at
its protocol's ``max_contacts``; the face after each trial comes from an ``EmotionController`` with
the session's own touch -> emotion mapping (``"emotion_mapping"``), and the lines are written by the
recorder's ``TrialJournal`` with the recorded trial's ``t_wall`` (the same replay gives the same
journal, byte for byte: ``study sweep`` runs replays as parallel tasks through ``replay_inputs`` /
``replay_records`` and compares with this).

How a replayed trial ends (``ended_by``):
- ``decision``: the posterior crossed the threshold;
- ``cap``: it reached the contact cap, or the recorded trial was itself forced (so its window
  already ran to the cap) and the replay did not decide in it;
- ``evidence_exhausted``: the recorded trial ended early (a decision at the recorded threshold)
  and its contacts ran out before this threshold was crossed; the live trial would have needed
  touches that were never made. Counted as undecided (``forced``) in the statistics.
- ``ran_out_of_recording``: a trial of a run over a labelled recording (``run --source recorded:``)
  kept its whole labelled window and that ended before the threshold or the cap. Counted as undecided.

A replayed trial's window is the whole window the recording has for it. For a run over a labelled
recording that is the labelled window (``session.json`` ``labelled_windows``, written by ``run``),
not the stretch up to the live decision, so a replay at a higher threshold goes on through the
rest of the labelled touch. For a live (or simulated) run folder it is the recorded trial, start
to end: the participant stopped touching when the robot answered, and what follows is the pause
and the next instruction, not more of this touch; a higher threshold can run out there
(``evidence_exhausted``), and that is reported, not hidden.

A collection session (``touch-emotion collect``) decided nothing: its replay is how the model would
have decided the collected touches, each labelled window a trial, at ``thresholds`` (default the
paper's robot thresholds, every touch at each); there is no recorded accuracy to compare with.

The replay's results folder (``replay_session``): ``replay_report``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    FEATURE_SETS,
    FEATURES,
    SKIN_PART_SIZES,
    ROBOT_THRESHOLDS,
)
from perception.errors import BadInputError, ConfigError, TouchEmotionError
from face_renderer.controller import EmotionController, load_mapping
from perception.decision import TrialBelief
from perception.layout import part_size
from perception.sensation import Sensation
from recorder.journal import trial_record
from sessions.session.adaptation import SessionAdaptation
from sessions.session.metadata import sensation_settings
from sessions.session.protocol import TrialSpec
from sessions.session.trial import face_for, TouchScorer, Trial
from sessions.sources.base import labelled_windows

from .reports.session_loader import SessionData, session_model


@dataclass
class EmittedContact:
    contact: Any  # perception.events.Contact
    seq: int  # sequence number of the frame whose update emitted it
    t: float  # source time of that frame


def parse_features(spec: str | list[str] | None) -> tuple[str, ...] | None:
    """Feature set names (``constants.FEATURE_SETS``: ``both``, ``spatial``, ...) and feature names
    (``constants.FEATURES``), comma separated (``pressure,duration``), in canonical order; None keeps the model's."""
    if not spec:
        return None
    items = [s.strip() for x in ([spec] if isinstance(spec, str) else spec) for s in x.split(",") if s.strip()]
    out: list[str] = []
    for it in items:
        if it in FEATURE_SETS:
            out += [f for f in FEATURE_SETS[it] if f not in out]
        elif it in FEATURES:
            out += [it] if it not in out else []
        else:
            raise ConfigError(
                f"unknown feature {it!r} (choose feature sets from {', '.join(FEATURE_SETS)} "
                f"or features from {', '.join(FEATURES)})"
            )
    return tuple(f for f in FEATURES if f in out)


def sensation_for(s: SessionData, params=None):
    """The live run's sensation: the session's skin parts and its recorded sensation settings
    (or ``params``, ``replay --sensation`` / flags), at the recorded source rate."""
    src = s.metadata.get("source") or {}
    # the recorded skin: iCub parts and any array its session.json describes (registered by the reader)
    parts = tuple(getattr(s.reader, "parts", ()) or (src.get("parts") if isinstance(src, dict) else ()) or ())
    parts = tuple(p for p in parts if part_size(p) is not None) or tuple(SKIN_PART_SIZES)
    rate = (getattr(s.reader, "skin", None) or {}).get("rate_hz") or (
        src.get("rate_hz") if isinstance(src, dict) else None
    )
    return Sensation(parts, params or sensation_settings(s.metadata), rate_hz=rate)


def segment_frames(s: SessionData, params=None) -> tuple[list[EmittedContact], int, int]:
    """Contacts from the recorded raw frames, with the frame that emitted each; and frame counts."""
    reader = s.reader
    if reader is None or not hasattr(reader, "frames"):
        raise BadInputError(f"{s.path}: no recorded raw frames to replay (session.mcap missing or unreadable)")
    sensation = sensation_for(s, params)
    out: list[EmittedContact] = []
    n, bad = 0, 0
    try:
        for frame in reader.frames():
            n += 1
            try:
                contacts = sensation.update(frame)
            except BadInputError:
                bad += 1  # the live run recorded a BadFrame and went on; so do we
                continue
            for c in contacts:
                out.append(EmittedContact(c, int(frame.seq), float(frame.t)))
    except TouchEmotionError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:  # a recording this reader cannot decode
        raise BadInputError(
            f"{s.path}: cannot read the recorded frames after {n} frame(s) ({type(exc).__name__}: {exc})"
        ) from None
    if n == 0:
        raise BadInputError(f"{s.path}: the recording holds no skin frames to replay")
    return out, n, bad


def contacts_for_trials(
    records: list[dict], emitted: list[EmittedContact], window_ends: dict[int, float] | None = None
) -> list[list[EmittedContact]]:
    """Per trial record, the contacts that ended inside its window, in order (which of them the
    trial observes is the runner's rule, ``sessions.session.trial.Trial.accepts``): its recorded frame window
    ``seq_start..seq_end``, or from ``seq_start`` to the end of its labelled window where
    ``window_ends`` (trial -> t_end) has one."""
    seqs = np.array([e.seq for e in emitted], dtype=np.int64)
    order = np.argsort(seqs, kind="stable")
    sorted_seqs = seqs[order]
    ends = window_ends or {}
    out = []
    for r in records:
        lo = np.searchsorted(sorted_seqs, int(r["seq_start"]), side="left")
        end = ends.get(int(r["trial"]))
        if end is None:
            hi = np.searchsorted(sorted_seqs, int(r["seq_end"]), side="right")
            out.append([emitted[i] for i in sorted(order[lo:hi])])
        else:  # the runner's rule for a labelled window: a contact counts when it ends inside it
            out.append([emitted[i] for i in sorted(order[lo:]) if emitted[i].contact.t_end <= end + 1e-9])
    return out


def replay_trial(
    r: dict,
    window: list[EmittedContact],
    score,
    belief,
    controller,
    model_version: int | None = None,
    window_end: float | None = None,
) -> tuple[Any, dict]:
    """One recorded trial replayed through the live pieces: a ``sessions.session.trial.Trial`` over the
    contacts of its window, the face picked by the ``EmotionController`` as live.

    The window is the trial's time cap: the recorded trial (start .. end), or its whole labelled
    window up to ``window_end`` (a run over a labelled recording); a trial still undecided when its
    contacts run out ends forced at the window's end. Returns the ``TrialEnd`` and the replay's own fields.
    """
    spec = TrialSpec(trial=int(r["trial"]), instructed=r.get("instructed"), threshold=float(belief.threshold))
    t_start, t_end = float(r["t_start"]), float(r["t"]) if window_end is None else max(float(r["t"]), window_end)
    trial = Trial(spec, belief, t_start, int(r["seq_start"]), max_trial_s=t_end - t_start)
    offered = [e for e in window if trial.accepts(e.contact)]
    decision, seq_end = None, int(r["seq_end"])
    if offered:
        for e, ll in zip(offered, score([e.contact for e in offered])):
            _update, decision = trial.observe(e.contact, ll)
            if decision is not None:
                seq_end = e.seq
                break
    if decision is None:
        decision = trial.check_time(t_end)
    face_for(controller, decision)
    if offered and decision.forced and seq_end < offered[-1].seq:
        seq_end = offered[-1].seq  # past the recorded end, in the rest of the labelled window
    if not decision.forced:
        ended_by = "decision"
    elif belief.forced or (window_end is None and r.get("forced")):
        ended_by = "cap"
    else:
        ended_by = "evidence_exhausted" if window_end is None else "ran_out_of_recording"
    return trial.end(controller.emotion, seq_end, model_version=model_version), {
        "ended_by": ended_by,
        "contacts_available": len(offered),
        "participant": r.get("participant"),
        "recorded_threshold": float(r["threshold"]),
        "recorded_decided": r.get("decided"),
        "recorded_forced": bool(r.get("forced")),
        "recorded_contacts_used": int(r.get("contacts_used", 0)),
        "recorded_confidence": float(r.get("confidence", float("nan"))),
    }


def replay_block(
    trials: list[dict],
    windows: list[list[EmittedContact]],
    model,
    threshold: float | None,
    max_contacts: int,
    mapping: dict[str, str] | None,
    session_id: str,
    adaptation=None,
    window_ends: dict[int, float] | None = None,
) -> list[dict]:
    """Every recorded trial replayed in session order at ``threshold`` (None: each trial's recorded
    one), with the face starting neutral as in a live session; journal records plus replay fields.

    ``adaptation`` (a fresh ``sessions.session.adaptation.SessionAdaptation``, the runner's after-trial
    hook): its model decides, and learns each replayed trial as live; None decides with ``model``.
    """
    score = TouchScorer(adaptation.model if adaptation is not None else model)
    controller = EmotionController(mapping)
    controller.start(float(trials[0]["t_start"]) if trials else 0.0)
    beliefs: dict[float, TrialBelief] = {}
    records = []
    for r, window in zip(trials, windows):
        th = float(r["threshold"]) if threshold is None else float(threshold)
        belief = beliefs.setdefault(th, TrialBelief(th, max_contacts))
        end, extra = replay_trial(
            r,
            window,
            score,
            belief,
            controller,
            model_version=adaptation.version if adaptation is not None else None,
            window_end=(window_ends or {}).get(int(r["trial"])),
        )
        if adaptation is not None:  # the runner's after-trial hook: the next trial decides with what it learnt
            adaptation.after_trial(end)
        # t_wall: the recorded trial's own (a replay is a function of the recording: the same replay
        # gives the same journal, byte for byte, wherever and whenever it runs)
        records.append({**trial_record(end, session_id, int(r.get("segment", 0)), r.get("t_wall")), **extra})
    return records


def _session_adaptation(entry, model):
    """A fresh after-trial hook of an adapted session (from the trained model), or None."""
    if not entry:
        return None
    return SessionAdaptation.from_metadata(entry, model)


@dataclass
class ReplayInputs:
    """What a replay reads once per session, whatever is replayed: the session, its contacts
    segmented from the raw frames (by the recorded or given sensation settings) and cut per trial.

    Attributes:
        session: the ``SessionData``.
        emitted: every segmented contact with the frame that emitted it.
        frames, bad_frames: frames read, frames the sensation refused.
        per_trial: per journal record, the contacts that ended in its window.
        window_ends: trial -> end of its labelled window (runs over labelled recordings).
        mapping: the session's touch -> emotion mapping.
        max_contacts: its protocol's contact cap.
    """

    session: SessionData
    emitted: list[EmittedContact]
    frames: int
    bad_frames: int
    per_trial: list[list[EmittedContact]]
    window_ends: dict[int, float]
    mapping: dict[str, str]
    max_contacts: int


def replay_inputs(s: SessionData, sensation=None) -> ReplayInputs:
    """Segment a session's recorded frames once (``segment_frames``) and cut the contacts per trial."""
    if not s.trials:
        raise BadInputError(f"{s.path}: the journal holds no completed trial to replay")
    protocol = s.metadata.get("protocol") or {}
    max_contacts = (
        int(protocol.get("max_contacts", DEFAULT_MAX_CONTACTS_PER_TRIAL))
        if isinstance(protocol, dict)
        else DEFAULT_MAX_CONTACTS_PER_TRIAL
    )
    emitted, n_frames, n_bad = segment_frames(s, sensation)
    window_ends = labelled_windows(s.metadata, s.trials)
    per_trial = contacts_for_trials(s.trials, emitted, window_ends)
    # the session's own touch -> emotion mapping (the paper's for a session that recorded none)
    mapping = load_mapping(s.metadata.get("emotion_mapping"))
    return ReplayInputs(s, emitted, n_frames, n_bad, per_trial, window_ends, mapping, max_contacts)


def configured_model(s: SessionData, model_path: str | Path | None = None, features: tuple[str, ...] | None = None):
    """The model a replay decides with (``model_path`` or the session's own, ``features`` its
    marginal) and its description."""
    model, info = session_model(s, model_path)
    if features:
        model = model.marginal(features)
    return model, info


def replay_records(
    inputs: ReplayInputs,
    model,
    thresholds: list[float] | None = None,
    adapt: dict[str, Any] | None = None,
    own_model: bool = True,
) -> tuple[list[dict], list[float | None], dict | None]:
    """Every recorded trial replayed with ``model`` at each of ``thresholds`` (None: the recorded
    ones; a collection session: the robot's), each threshold from a fresh face, belief and
    adaptation hook; ``adapt`` as ``replay_session``'s, ``own_model`` False when ``model`` is not
    the session's (an adapted session then does not adapt unless ``adapt`` says so).

    Returns (journal records with the replay fields, the thresholds run, the adaptation metadata)."""
    s = inputs.session
    if s.collection and not thresholds:  # never decided (threshold 1.0): decide every touch at the robot's
        thresholds = list(ROBOT_THRESHOLDS)
    sid = f"{s.session_id}-replay"
    records: list[dict] = []
    runs = [None] if not thresholds else [float(t) for t in thresholds]
    adapted = s.metadata.get("adaptation") if own_model else None  # an adapted session, own model
    adapt_meta = None
    for th in runs:
        if adapt is not None and adapt.get("mode") is not None:  # replay --adapt: these settings
            hook = SessionAdaptation.from_options(
                model, adapt["mode"], adapt.get("min_confidence"), adapt.get("strength")
            )
        else:
            hook = _session_adaptation(adapted, model)
        records += replay_block(
            s.trials,
            inputs.per_trial,
            model,
            th,
            inputs.max_contacts,
            inputs.mapping,
            sid,
            adaptation=hook,
            window_ends=inputs.window_ends,
        )
        if hook is not None:
            adapt_meta = {**hook.metadata(), "final_model_version": hook.version}
    return records, runs, adapt_meta
