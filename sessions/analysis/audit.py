"""Audit of a recorded session: every misclassified and every forced/undecided trial, explained.

For each such trial: instructed vs decided touch, emotion shown, final confidence, contacts used,
each contact's features and the evidence it gave, the posterior trajectory, the trial's place on
the Rerun timelines (``trial``, ``session_time``, ``frame``), and likely causes where the data
shows them. Outputs: a text listing, CSV/JSON/Markdown tables and an audit ``.rrd`` that, opened
next to the session's recording, puts the flagged trials in a log view the reviewer clicks to
jump to, with the time panel set on the first of them (``audit_report`` writes the listing and the
tables, ``audit_recording`` the .rrd).

Which trials are listed: ``forced`` (or undecided) ones, and instructed ones with
``decided != instructed``. A trial without an instructed touch has no ground truth and is only
listed when forced, unless the session is labelled (a free session annotated from video, or
labelled live by the operator): then every decision is scored against the label it overlaps
(``sessions.analysis.agreement``), a decision against another touch's label is listed as
misclassified (its label standing for the instruction), and the report's ``agreement`` lists the
false alarms (decisions on no touch label) and the misses (labelled touches without a decision).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, TOUCH_CLASSES
from recorder.folder import read_session_json, session_kind

from .reports.session_loader import SessionData, check_session_dir, load_model_for, load_session, refuse_collection
from .reports.stats import is_flagged

#: A contact whose two most likely classes differ by less than this (probability under the
#: touch model with a flat prior) lies near a class boundary in feature space.
BOUNDARY_MARGIN = 0.2
#: A contact giving the wrongly decided class at least this probability pointed the wrong way.
MISLEADING_PROBABILITY = 0.6


@dataclass
class Cause:
    code: str  # near_boundary, misleading_contact, truncated_contact, bad_frames, stream_gap, cap_reached,
    #            ran_out_of_recording, session_ended, quick_decision
    text: str


@dataclass
class AuditedTrial:
    """One flagged trial. Times are source seconds; ``frame_*`` are skin frame sequence numbers."""

    trial: int
    segment: int
    kind: str  # "misclassified" or "forced"
    threshold: float
    instructed: str | None
    decided: str | None
    emotion: str | None
    confidence: float
    contacts_used: int
    t_start: float  # source time of the trial start / end, s
    t_end: float
    session_time_start: float  # the same on the Rerun session_time timeline (t - t_origin)
    session_time_end: float
    frame_start: int
    frame_end: int
    contacts: list[dict[str, Any]]
    posteriors: list[list[float]]
    causes: list[Cause] = field(default_factory=list)
    bad_frames: int = 0
    stream_gaps: int = 0

    def row(self) -> dict[str, Any]:
        """Flat row for CSV/Markdown (contacts and trajectory summarised)."""
        return {
            "trial": self.trial,
            "segment": self.segment,
            "kind": self.kind,
            "threshold": self.threshold,
            "instructed": self.instructed,
            "decided": self.decided or "undecided",
            "emotion": self.emotion,
            "confidence": self.confidence,
            "contacts_used": self.contacts_used,
            "session_time": f"{self.session_time_start:.3f}-{self.session_time_end:.3f}",
            "frames": f"{self.frame_start}-{self.frame_end}",
            "bad_frames": self.bad_frames,
            "stream_gaps": self.stream_gaps,
            "causes": "; ".join(c.text for c in self.causes),
            "trajectory": " -> ".join(_short_posterior(p) for p in self.posteriors),
        }


@dataclass
class AuditReport:
    session_id: str
    path: str
    status: str
    trials_total: int
    audited: list[AuditedTrial]
    notes: list[str] = field(default_factory=list)
    #: source time at session_time 0 (``session.json["t_origin"]``); session_time = t - t_origin
    t_origin: float = 0.0
    #: a labelled free session's agreement (``sessions.analysis.agreement.agreement_document``), else None
    agreement: dict[str, Any] | None = None
    #: the same as ``sessions.analysis.agreement.Agreement`` (the listing's lines)
    agreement_detail: Any = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "session_id": self.session_id,
            "path": self.path,
            "status": self.status,
            "trials_total": self.trials_total,
            "audited_count": len(self.audited),
            "classes": list(TOUCH_CLASSES),
            "notes": self.notes,
            "trials": [asdict(a) for a in self.audited],
            **({"agreement": self.agreement} if self.agreement is not None else {}),
        }


def _short_posterior(p) -> str:
    k = int(np.argmax(p))
    return f"{TOUCH_CLASSES[k]} {p[k]:.2f}"


def contact_evidence(posteriors: np.ndarray) -> np.ndarray:
    """Each contact's class probabilities under a flat prior, recovered from the trajectory.

    The recursive update is post_t ∝ post_{t-1} · L_t with post_0 uniform, so the normalised
    likelihood of contact t is post_t / post_{t-1}, renormalised. Rows where a prior entry
    underflowed to 0 come back as NaN.

    Args:
        posteriors: shape (T, K), posterior after each contact.
    Returns:
        shape (T, K), rows summing to 1 (or NaN).
    """
    post = np.asarray(posteriors, dtype=np.float64)
    if post.size == 0:
        return post.reshape(0, len(TOUCH_CLASSES))
    prior = np.vstack([np.full((1, post.shape[1]), 1.0 / post.shape[1]), post[:-1]])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(prior > 0, post / prior, np.nan)
        ev = ratio / ratio.sum(axis=1, keepdims=True)
    ev[~np.isfinite(ev).all(axis=1)] = np.nan
    return ev


def _model_evidence(model, contacts: list[dict]) -> np.ndarray | None:
    try:
        X = np.array([[float(c[f]) for f in model.features] for c in contacts], dtype=np.float64)
        p = np.asarray(model.predict_proba(X))
        order = [list(model.classes).index(c) for c in TOUCH_CLASSES]
        return p[:, order]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


class EventsUnreadable(Exception):
    """The MCAP events could not be read (the audit then relies on the journal alone)."""


def _events_in(reader, kind: str, t0: float, t1: float, s0: int, s1: int) -> list:
    """Events of one kind during a trial (by frame sequence when present, else by time)."""
    if reader is None or not hasattr(reader, "events"):
        return []
    try:
        events = list(reader.events(kinds=[kind], start=t0, end=t1))
    except Exception as exc:  # an unreadable MCAP must not stop the audit of the journal
        raise EventsUnreadable(f"{type(exc).__name__}: {exc}") from None
    out = []
    for e in events:
        seq = getattr(e, "seq", None) if kind == "BadFrame" else getattr(e, "seq_after", None)
        t = getattr(e, "t", None)
        if seq is not None and s0 <= seq <= s1:
            out.append(e)
        elif seq is None and t is not None and t0 <= t <= t1:
            out.append(e)
    return out


def forced_cause(a: "AuditedTrial", limits: dict | None) -> Cause:
    """Why a forced trial ended undecided: the contact or time cap (``cap_reached``), the labelled
    window of a replayed recording or the recording itself ending before either cap
    (``ran_out_of_recording``: the recorded touch gave no more evidence), or the session ending
    during it (``session_ended``). ``limits``: ``max_contacts``, ``max_trial_s``, ``labelled`` (the
    session ran over a labelled recording), ``recorded`` (its source was a recording), ``last``
    (the session's last trial); None: only ``cap_reached`` can be said (as before)."""
    crossing = f"without the posterior crossing {a.threshold:g} (final max {a.confidence:.2f})"
    limits = limits or {}
    max_contacts, max_s = limits.get("max_contacts"), limits.get("max_trial_s")
    duration = a.t_end - a.t_start
    if not limits or (max_contacts is not None and a.contacts_used >= int(max_contacts)):
        cap = f"the contact cap ({max_contacts})" if limits else "the cap"
        return Cause("cap_reached", f"{a.contacts_used} contact(s) {crossing}: {cap} reached")
    if max_s is not None and duration >= float(max_s) - 1e-6:
        return Cause(
            "cap_reached", f"{a.contacts_used} contact(s) {crossing}: the time cap ({float(max_s):g} s) reached"
        )
    if limits.get("labelled") or (limits.get("recorded") and limits.get("last")):
        where = "its labelled window" if limits.get("labelled") else "the recording"
        return Cause(
            "ran_out_of_recording",
            f"ran out of recording: {where} ended after {a.contacts_used} contact(s) "
            f"{crossing}, before the contact cap ({max_contacts}); the recorded "
            "touch held no more evidence",
        )
    return Cause("session_ended", f"the session ended during the trial after {a.contacts_used} contact(s) {crossing}")


def audit_trial(
    r: dict,
    kind: str,
    reader=None,
    model=None,
    margin: float = BOUNDARY_MARGIN,
    t_origin: float = 0.0,
    limits: dict | None = None,
) -> AuditedTrial:
    contacts = [dict(c) for c in (r.get("contacts") or [])]
    posteriors = np.asarray(r.get("posteriors") or np.zeros((0, len(TOUCH_CLASSES))), dtype=np.float64)
    ev = contact_evidence(posteriors)
    if len(contacts) and (ev.shape[0] != len(contacts) or np.isnan(ev).any()) and model is not None:
        ev_model = _model_evidence(model, contacts)
        if ev_model is not None:
            ev = ev_model
    a = AuditedTrial(
        trial=int(r["trial"]),
        segment=int(r.get("segment", 0)),
        kind=kind,
        threshold=float(r["threshold"]),
        instructed=r.get("instructed"),
        decided=r.get("decided"),
        emotion=r.get("emotion"),
        confidence=float(r.get("confidence", float("nan"))),
        contacts_used=int(r.get("contacts_used", len(contacts))),
        t_start=float(r["t_start"]),
        t_end=float(r["t"]),
        session_time_start=float(r["t_start"]) - t_origin,
        session_time_end=float(r["t"]) - t_origin,
        frame_start=int(r["seq_start"]),
        frame_end=int(r["seq_end"]),
        contacts=contacts,
        posteriors=posteriors.tolist(),
    )
    ins, dec = a.instructed, a.decided
    for step, c in enumerate(contacts):
        if step < ev.shape[0] and np.isfinite(ev[step]).all():
            p = ev[step]
            c["evidence"] = {cls: float(p[k]) for k, cls in enumerate(TOUCH_CLASSES)}
            top = np.argsort(p)[::-1]
            c["evidence_margin"] = float(p[top[0]] - p[top[1]])
            feats = ", ".join(f"{f} {c[f]:.3g}" for f in ("pressure", "duration") if c.get(f) is not None)
            if c["evidence_margin"] < margin:
                a.causes.append(
                    Cause(
                        "near_boundary",
                        f"contact {c.get('index')} ({feats}) lies near the {TOUCH_CLASSES[top[0]]}/"
                        f"{TOUCH_CLASSES[top[1]]} boundary (p {p[top[0]]:.2f} vs {p[top[1]]:.2f})",
                    )
                )
            if kind == "misclassified" and dec in TOUCH_CLASSES and ins in TOUCH_CLASSES:
                pd, pi = p[TOUCH_CLASSES.index(dec)], p[TOUCH_CLASSES.index(ins)]
                if pd >= MISLEADING_PROBABILITY and pd > pi:
                    a.causes.append(
                        Cause(
                            "misleading_contact",
                            f"contact {c.get('index')} ({feats}) looks like {dec} (p {pd:.2f}, {ins} {pi:.2f})",
                        )
                    )
        if c.get("truncated"):
            a.causes.append(
                Cause(
                    "truncated_contact",
                    f"contact {c.get('index')} was cut at the maximum contact length "
                    f"(duration {c.get('duration', float('nan')):.2f} s is a lower bound)",
                )
            )
    try:
        bad = _events_in(reader, "BadFrame", a.t_start, a.t_end, a.frame_start, a.frame_end)
        gaps = _events_in(reader, "StreamGap", a.t_start, a.t_end, a.frame_start, a.frame_end)
    except EventsUnreadable as exc:
        bad, gaps = [], []
        a.causes.append(
            Cause("events_unreadable", f"bad frames and stream gaps unknown: the MCAP could not be read ({exc})")
        )
    a.bad_frames, a.stream_gaps = len(bad), int(sum(getattr(g, "missing", 0) for g in gaps))
    if bad:
        reasons = sorted({getattr(b, "reason", "?") for b in bad})
        a.causes.append(
            Cause(
                "bad_frames", f"{len(bad)} frame(s) rejected as bad input during the trial ({'; '.join(reasons[:3])})"
            )
        )
    if gaps:
        a.causes.append(
            Cause("stream_gap", f"{a.stream_gaps} frame(s) lost in {len(gaps)} stream gap(s) during the trial")
        )
    if kind == "forced":
        a.causes.append(forced_cause(a, limits))
    elif a.contacts_used == 1 and a.threshold < 0.5:
        a.causes.append(Cause("quick_decision", f"decided on a single contact at the low threshold {a.threshold:g}"))
    return a


def audit_session(session: str | Path | SessionData, model=None, margin: float = BOUNDARY_MARGIN) -> AuditReport:
    """Audit a session folder (or an already loaded ``SessionData``)."""
    if not isinstance(session, SessionData):  # refused before the recording is read
        refuse_collection(session, session_kind(read_session_json(check_session_dir(session))), "nothing to audit")
    s = session if isinstance(session, SessionData) else load_session(session)
    refuse_collection(s.path, s.kind, "nothing to audit")
    if model is None:  # the session's own model (None when it is nowhere: the recorded evidence is used)
        model = load_model_for(s.path)
    origin = float(s.metadata.get("t_origin") or 0.0)
    protocol = s.metadata.get("protocol") if isinstance(s.metadata.get("protocol"), dict) else {}
    source = s.metadata.get("source") if isinstance(s.metadata.get("source"), dict) else {}
    limits = {
        "max_contacts": protocol.get("max_contacts", DEFAULT_MAX_CONTACTS_PER_TRIAL),
        "max_trial_s": protocol.get("max_trial_s"),
        "labelled": bool(s.metadata.get("labelled_trials")),
        "recorded": source.get("kind") == "recorded",
    }
    last = max((int(r["trial"]) for r in s.trials), default=None)
    audited = []
    labelled = None
    if not any(r.get("instructed") for r in s.trials):  # nothing instructed: labels may say what was done
        from .agreement import agreement_document, session_agreement  # labels' readers: free sessions only

        labelled = session_agreement(s.path, s.trials, s.reader)
    scored = {} if labelled is None else {d.trial: d for d in labelled[0].decisions if d.outcome != "false_alarm"}
    for r in s.trials:
        d = scored.get(int(r["trial"]))
        if d is not None:  # the label stands for the instruction
            r = {**r, "instructed": d.label, "correct": d.outcome == "correct"}
        kind = is_flagged(r)
        if kind:
            audited.append(
                audit_trial(r, kind, s.reader, model, margin, origin, {**limits, "last": int(r["trial"]) == last})
            )
    return AuditReport(
        s.session_id,
        str(s.path),
        s.status,
        len(s.trials),
        audited,
        list(s.notes),
        origin,
        agreement=None if labelled is None else agreement_document(*labelled),
        agreement_detail=None if labelled is None else labelled[0],
    )
