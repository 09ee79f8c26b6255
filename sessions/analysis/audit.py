"""Audit of a recorded session: every misclassified and every forced/undecided trial, explained.

For each such trial: instructed vs decided touch, emotion shown, final confidence, contacts used,
each contact's features and the evidence it gave, the posterior trajectory, the trial's place on
the Rerun timelines (``trial``, ``session_time``, ``frame``), and likely causes where the data
shows them. Outputs: a text listing, CSV/JSON/Markdown tables and an audit ``.rrd`` that, opened
next to the session's recording, puts the flagged trials in a log view the reviewer clicks to
jump to, with the time panel set on the first of them.

Which trials are listed: ``forced`` (or undecided) ones, and instructed ones with
``decided != instructed``. A trial without an instructed touch has no ground truth and is only
listed when forced.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, TOUCH_CLASSES
from perception.jsonfile import replace_atomic, temporary_name
from recorder.folder import SESSION_RRD

from .reports.session_loader import SessionData, load_session, refuse_collection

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
            "trial": self.trial, "segment": self.segment, "kind": self.kind, "threshold": self.threshold,
            "instructed": self.instructed, "decided": self.decided or "undecided", "emotion": self.emotion,
            "confidence": self.confidence, "contacts_used": self.contacts_used,
            "session_time": f"{self.session_time_start:.3f}-{self.session_time_end:.3f}",
            "frames": f"{self.frame_start}-{self.frame_end}",
            "bad_frames": self.bad_frames, "stream_gaps": self.stream_gaps,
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

    def to_dict(self) -> dict[str, Any]:
        return {"session_id": self.session_id, "path": self.path, "status": self.status,
                "trials_total": self.trials_total, "audited_count": len(self.audited),
                "classes": list(TOUCH_CLASSES), "notes": self.notes,
                "trials": [asdict(a) for a in self.audited]}


def _short_posterior(p) -> str:
    k = int(np.argmax(p))
    return f"{TOUCH_CLASSES[k]} {p[k]:.2f}"


def is_flagged(r: dict) -> str | None:
    """``"forced"``, ``"misclassified"`` or None for a journal record."""
    if r.get("forced") or r.get("decided") is None:
        return "forced"
    if r.get("instructed") is not None and r.get("decided") != r.get("instructed"):
        return "misclassified"
    return None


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
        return Cause("cap_reached", f"{a.contacts_used} contact(s) {crossing}: the time cap ({float(max_s):g} s) reached")
    if limits.get("labelled") or (limits.get("recorded") and limits.get("last")):
        where = "its labelled window" if limits.get("labelled") else "the recording"
        return Cause("ran_out_of_recording", f"ran out of recording: {where} ended after {a.contacts_used} contact(s) "
                                             f"{crossing}, before the contact cap ({max_contacts}); the recorded "
                                             "touch held no more evidence")
    return Cause("session_ended", f"the session ended during the trial after {a.contacts_used} contact(s) {crossing}")


def audit_trial(r: dict, kind: str, reader=None, model=None, margin: float = BOUNDARY_MARGIN,
                t_origin: float = 0.0, limits: dict | None = None) -> AuditedTrial:
    contacts = [dict(c) for c in (r.get("contacts") or [])]
    posteriors = np.asarray(r.get("posteriors") or np.zeros((0, len(TOUCH_CLASSES))), dtype=np.float64)
    ev = contact_evidence(posteriors)
    if len(contacts) and (ev.shape[0] != len(contacts) or np.isnan(ev).any()) and model is not None:
        ev_model = _model_evidence(model, contacts)
        if ev_model is not None:
            ev = ev_model
    a = AuditedTrial(
        trial=int(r["trial"]), segment=int(r.get("segment", 0)), kind=kind, threshold=float(r["threshold"]),
        instructed=r.get("instructed"), decided=r.get("decided"), emotion=r.get("emotion"),
        confidence=float(r.get("confidence", float("nan"))), contacts_used=int(r.get("contacts_used", len(contacts))),
        t_start=float(r["t_start"]), t_end=float(r["t"]),
        session_time_start=float(r["t_start"]) - t_origin, session_time_end=float(r["t"]) - t_origin,
        frame_start=int(r["seq_start"]), frame_end=int(r["seq_end"]),
        contacts=contacts, posteriors=posteriors.tolist())
    ins, dec = a.instructed, a.decided
    for step, c in enumerate(contacts):
        if step < ev.shape[0] and np.isfinite(ev[step]).all():
            p = ev[step]
            c["evidence"] = {cls: float(p[k]) for k, cls in enumerate(TOUCH_CLASSES)}
            top = np.argsort(p)[::-1]
            c["evidence_margin"] = float(p[top[0]] - p[top[1]])
            feats = ", ".join(f"{f} {c[f]:.3g}" for f in ("pressure", "duration") if c.get(f) is not None)
            if c["evidence_margin"] < margin:
                a.causes.append(Cause("near_boundary",
                                      f"contact {c.get('index')} ({feats}) lies near the {TOUCH_CLASSES[top[0]]}/"
                                      f"{TOUCH_CLASSES[top[1]]} boundary (p {p[top[0]]:.2f} vs {p[top[1]]:.2f})"))
            if kind == "misclassified" and dec in TOUCH_CLASSES and ins in TOUCH_CLASSES:
                pd, pi = p[TOUCH_CLASSES.index(dec)], p[TOUCH_CLASSES.index(ins)]
                if pd >= MISLEADING_PROBABILITY and pd > pi:
                    a.causes.append(Cause("misleading_contact",
                                          f"contact {c.get('index')} ({feats}) looks like {dec} "
                                          f"(p {pd:.2f}, {ins} {pi:.2f})"))
        if c.get("truncated"):
            a.causes.append(Cause("truncated_contact",
                                  f"contact {c.get('index')} was cut at the maximum contact length "
                                  f"(duration {c.get('duration', float('nan')):.2f} s is a lower bound)"))
    try:
        bad = _events_in(reader, "BadFrame", a.t_start, a.t_end, a.frame_start, a.frame_end)
        gaps = _events_in(reader, "StreamGap", a.t_start, a.t_end, a.frame_start, a.frame_end)
    except EventsUnreadable as exc:
        bad, gaps = [], []
        a.causes.append(Cause("events_unreadable", f"bad frames and stream gaps unknown: the MCAP could not be "
                                                   f"read ({exc})"))
    a.bad_frames, a.stream_gaps = len(bad), int(sum(getattr(g, "missing", 0) for g in gaps))
    if bad:
        reasons = sorted({getattr(b, "reason", "?") for b in bad})
        a.causes.append(Cause("bad_frames", f"{len(bad)} frame(s) rejected as bad input during the trial "
                                            f"({'; '.join(reasons[:3])})"))
    if gaps:
        a.causes.append(Cause("stream_gap", f"{a.stream_gaps} frame(s) lost in {len(gaps)} stream gap(s) during the trial"))
    if kind == "forced":
        a.causes.append(forced_cause(a, limits))
    elif a.contacts_used == 1 and a.threshold < 0.5:
        a.causes.append(Cause("quick_decision", f"decided on a single contact at the low threshold {a.threshold:g}"))
    return a


def audit_session(session: str | Path | SessionData, model=None, margin: float = BOUNDARY_MARGIN) -> AuditReport:
    """Audit a session folder (or an already loaded ``SessionData``)."""
    if not isinstance(session, SessionData):  # refused before the recording is read
        from recorder.folder import read_session_json, session_kind

        from .reports.session_loader import check_session_dir

        refuse_collection(session, session_kind(read_session_json(check_session_dir(session))), "nothing to audit")
    s = session if isinstance(session, SessionData) else load_session(session)
    refuse_collection(s.path, s.kind, "nothing to audit")
    if model is None:  # the session's own model (None when it is nowhere: the recorded evidence is used)
        model = _session_model(s.path)
    origin = float(s.metadata.get("t_origin") or 0.0)
    protocol = s.metadata.get("protocol") if isinstance(s.metadata.get("protocol"), dict) else {}
    source = s.metadata.get("source") if isinstance(s.metadata.get("source"), dict) else {}
    limits = {"max_contacts": protocol.get("max_contacts", DEFAULT_MAX_CONTACTS_PER_TRIAL),
              "max_trial_s": protocol.get("max_trial_s"), "labelled": bool(s.metadata.get("labelled_trials")),
              "recorded": source.get("kind") == "recorded"}
    last = max((int(r["trial"]) for r in s.trials), default=None)
    audited = []
    for r in s.trials:
        kind = is_flagged(r)
        if kind:
            audited.append(audit_trial(r, kind, s.reader, model, margin, origin,
                                       {**limits, "last": int(r["trial"]) == last}))
    return AuditReport(s.session_id, str(s.path), s.status, len(s.trials), audited, list(s.notes), origin)


# --- writers ---------------------------------------------------------------------------------

def contact_rows(rep: AuditReport) -> list[dict]:
    rows = []
    for a in rep.audited:
        for step, c in enumerate(a.contacts, start=1):
            row = {"trial": a.trial, "step": step, **{k: v for k, v in c.items() if k not in ("evidence", "centroid")}}
            for cls in TOUCH_CLASSES:
                row[f"evidence_{cls}"] = (c.get("evidence") or {}).get(cls)
            if step - 1 < len(a.posteriors):
                for k, cls in enumerate(TOUCH_CLASSES):
                    row[f"posterior_{cls}"] = a.posteriors[step - 1][k]
            rows.append(row)
    return rows


def to_report(rep: AuditReport):
    from .reports.writers import Report

    r = Report(f"Audit of session {rep.session_id}")
    if rep.status != "completed":
        r.warn(f"session status is {rep.status}: the audit covers the {rep.trials_total} trials in its journal")
    for n in rep.notes:
        r.warn(n)
    n_mis = sum(a.kind == "misclassified" for a in rep.audited)
    r.para(f"{len(rep.audited)} of {rep.trials_total} trials flagged: {n_mis} misclassified, "
           f"{len(rep.audited) - n_mis} forced/undecided. Open the recording with the audit next to it: "
           f"`touch-emotion review {rep.path} --audit`.")
    r.table("Flagged trials", [a.row() for a in rep.audited])
    for a in rep.audited:
        r.heading(f"Trial {a.trial}: {a.kind}, instructed {a.instructed}, decided {a.decided or 'undecided'}")
        r.para(f"threshold {a.threshold:g}, confidence {a.confidence:.3f}, emotion {a.emotion}, "
               f"{a.contacts_used} contact(s); timelines: trial = {a.trial}, session_time = "
               f"{a.session_time_start:.3f}..{a.session_time_end:.3f} s, frame = {a.frame_start}..{a.frame_end}")
        for c in a.causes:
            r.para(f"likely cause ({c.code}): {c.text}")
        r.table(f"Trial {a.trial}: contacts and posterior after each",
                [row for row in contact_rows(AuditReport(rep.session_id, rep.path, rep.status, 0, [a]))])
    return r


def write_audit(rep: AuditReport, csv: str | Path | None = None, json: str | Path | None = None,
                markdown: str | Path | None = None) -> list[Path]:
    from .reports.writers import relative_path, write_csv, write_json, write_markdown

    out = []
    if csv:
        p = Path(csv)
        out.append(write_csv(p, [a.row() for a in rep.audited]))
        out.append(write_csv(p.with_name(p.stem + "_contacts" + p.suffix), contact_rows(rep)))
    if json:
        # the session folder relative to the JSON's own folder: no absolute path of this machine
        out.append(write_json(json, {**rep.to_dict(), "path": relative_path(rep.path, Path(json).parent)}))
    if markdown:
        out.append(write_markdown(markdown, to_report(rep)))
    return out


def format_listing(rep: AuditReport) -> str:
    """The terminal listing: one block per flagged trial."""
    lines = [f"session {rep.session_id} ({rep.status}): {len(rep.audited)} of {rep.trials_total} trials flagged"]
    for a in rep.audited:
        lines.append(f"trial {a.trial:>4} [{a.kind}] threshold {a.threshold:g}: instructed {a.instructed}, "
                     f"decided {a.decided or 'undecided'}, emotion {a.emotion}, confidence {a.confidence:.3f}, "
                     f"{a.contacts_used} contact(s)")
        lines.append(f"      timelines: trial={a.trial}  session_time={a.session_time_start:.3f}..{a.session_time_end:.3f} s"
                     f"  frame={a.frame_start}..{a.frame_end}")
        for step, c in enumerate(a.contacts, start=1):
            feats = "  ".join(f"{k}={c[k]:.3g}" if isinstance(c.get(k), float) else f"{k}={c.get(k)}"
                              for k in ("index", "part", "pressure", "duration", "peak", "area", "truncated") if k in c)
            post = a.posteriors[step - 1] if step - 1 < len(a.posteriors) else None
            ptxt = " ".join(f"{cls}={post[k]:.2f}" for k, cls in enumerate(TOUCH_CLASSES)) if post else "-"
            lines.append(f"      contact {step}: {feats}  | posterior {ptxt}")
        for c in a.causes:
            lines.append(f"      likely cause: {c.text}")
    return "\n".join(lines)


# --- audit recording -------------------------------------------------------------------------

AUDIT_ROOT = "/audit"


def _recording_identity(session_dir: Path, fallback_id: str) -> tuple[str, str]:
    """(application id, recording id) of the session's .rrd, so the audit merges into it in the viewer."""
    rrd = session_dir / SESSION_RRD
    if rrd.is_file():
        try:
            from recorder.rrd_read import open_rrd

            with open_rrd(rrd) as reader, warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a killed segment has no footer; the scan still works
                entries = reader.recordings()
            for entry in entries:
                return str(entry.application_id), str(entry.recording_id)
        except Exception:  # an unreadable recording: ids then come from the metadata
            pass
    return "touch_emotion", fallback_id


def audit_blueprint(first: AuditedTrial | None, model=None):
    """The audit layout, readable at 1600x900: the flagged-trial list and its flag over the
    summary on the left; the feature space (large) over the posterior in the middle; the face over
    the session log on the right. The time panel selects the first flagged trial (``review
    --audit`` also puts the time cursor at its end)."""
    import rerun.blueprint as rrb
    from rerun.blueprint.components import AbsoluteTimeRange

    import rerun.blueprint.encodings as rrbe

    columns = rrb.TextLogColumns(text_log_columns=[  # no entity-path column: the room goes to the text
        rrbe.TextLogColumn(rrbe.TextLogColumnKind.LogLevel), rrbe.TextLogColumn(rrbe.TextLogColumnKind.Body)])
    left = rrb.Vertical(
        rrb.TextLogView(name="Flagged trials (click one to jump to it)", origin=f"{AUDIT_ROOT}/trials",
                        columns=columns),
        rrb.TimeSeriesView(name="Inside a flagged trial (1) or not (0)", origin=f"{AUDIT_ROOT}/flagged",
                           axis_y=rrb.ScalarAxis(range=(-0.05, 1.1)), plot_legend=rrb.PlotLegend(visible=False)),
        rrb.TextDocumentView(name="Audit summary", origin=f"{AUDIT_ROOT}/summary"),
        row_shares=[2.2, 1, 2.2],
    )
    from recorder import style
    from recorder.blueprint import history_ranges, posterior_now_bounds

    pmax, dmax, scale = style.feature_extent(model)  # the session blueprint's framing of the feature space
    middle = rrb.Vertical(
        rrb.Spatial2DView(name="Feature space: contacts over the class Gaussians", origin="/perception/feature_space",
                          time_ranges=history_ranges(),  # every contact up to the cursor, as in the session view
                          visual_bounds=rrb.VisualBounds2D(x_range=[-0.22 * pmax * scale, 1.08 * pmax * scale],
                                                           y_range=[-1.1 * dmax, 0.16 * dmax])),
        rrb.TimeSeriesView(name="Posterior per class (\u25bc trial start, grey: threshold)",
                           origin="/perception/posterior", axis_y=rrb.ScalarAxis(range=(0.0, 1.05)),
                           plot_legend=rrb.PlotLegend(visible=False)),
        rrb.Spatial2DView(name="Posterior now", origin="/perception/posterior_now",
                          visual_bounds=posterior_now_bounds()),
        row_shares=[2.4, 1.5, 1.5],
    )
    right = rrb.Vertical(
        rrb.Spatial2DView(name="Robot face", origin="/environment/face"),
        rrb.TextLogView(name="Session log", origin="/",
                        contents=["+ /action/**", "+ /protocol/**", "+ /annotations/**", "+ /skin/*/bad_frames"],
                        columns=columns),
        row_shares=[1, 1.6],
    )
    panel = {"timeline": "session_time", "state": "collapsed", "play_state": "paused"}
    if first is not None:
        lo, hi = first.session_time_start, first.session_time_end
        panel["time_selection"] = AbsoluteTimeRange(min=int(lo * 1e9), max=int(max(hi, lo) * 1e9))
    return rrb.Blueprint(rrb.Horizontal(left, middle, right, column_shares=[1.25, 1.6, 1.15]),
                         rrb.TimePanel(**panel), collapse_panels=True)


def _session_model(session_dir: str | Path):
    """The session's own model (``recorder.SessionReader.model``), or None when it is nowhere."""
    from recorder import SessionReader

    recorded = SessionReader(session_dir).model(missing_ok=True)
    return None if recorded is None else recorded.model


def write_audit_rrd(rep: AuditReport, path: str | Path, include_session: bool = True) -> Path:
    """An .rrd focused on the flagged trials, with the session's application and recording id.

    It holds ``/audit/**``: a log entry at each flagged trial's start on the ``trial``,
    ``session_time`` and ``frame`` timelines (click to jump), ``/audit/flagged`` = 1 while a
    flagged trial runs, a Markdown summary, and a blueprint that shows them beside the posterior,
    feature space, face and session log with the first flagged trial selected on the time panel.
    With ``include_session`` (default) the session's recorded data follows in the same file (its
    own blueprint left out, so the audit layout is the one the viewer applies): the file opens on
    its own. Without it, open it together with the session's recording.
    """
    import rerun as rr

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    app_id, rec_id = _recording_identity(Path(rep.path), rep.session_id)
    tmp = temporary_name(p)  # perception.jsonfile's atomic write, in two steps around the recording stream
    rec = rr.RecordingStream(app_id, recording_id=rec_id, send_properties=False)
    rec.save(str(tmp), default_blueprint=audit_blueprint(rep.audited[0] if rep.audited else None,
                                                         _session_model(rep.path)))
    rec.set_log_time_enabled(False)
    from .reports.writers import to_markdown

    rec.log(f"{AUDIT_ROOT}/summary", rr.TextDocument(to_markdown(to_report(rep)), media_type="text/markdown"),
            static=True)
    # steps (not slopes between a trial's 0 and 1), and never averaged to 0.5 when zoomed out
    rec.log(f"{AUDIT_ROOT}/flagged", rr.SeriesLines(names="flagged trial", colors=(245, 160, 60), widths=2.0,
                                                    interpolation_mode="StepAfter", aggregation_policy="Off"),
            static=True)
    for a in rep.audited:
        t0, t1 = a.session_time_start, a.session_time_end
        rec.set_time("trial", sequence=a.trial)
        rec.set_time("frame", sequence=a.frame_start)
        rec.set_time("session_time", duration=t0)
        causes = "; ".join(c.text for c in a.causes) or "no cause identified from the data"
        rec.log(f"{AUDIT_ROOT}/trials", rr.TextLog(
            f"trial {a.trial} {a.kind}: instructed {a.instructed}, decided {a.decided or 'undecided'} "
            f"(confidence {a.confidence:.2f}, {a.contacts_used} contact(s), threshold {a.threshold:g}); "
            f"session_time {t0:.2f}-{t1:.2f} s, frames {a.frame_start}-{a.frame_end}; {causes}",
            level=rr.TextLogLevel.WARN))
        rec.log(f"{AUDIT_ROOT}/trials/meta", rr.AnyValues(trial=a.trial, kind=a.kind, instructed=a.instructed or "",
                                                          decided=a.decided or "", confidence=a.confidence,
                                                          causes=[c.code for c in a.causes] or [""]))
        # a step, not a slope: 0 just before the start, 1 over the trial, 0 just after its end
        rec.set_time("session_time", duration=max(t0 - 1e-3, 0.0))
        rec.log(f"{AUDIT_ROOT}/flagged", rr.Scalars(0.0))
        rec.set_time("session_time", duration=t0)
        rec.log(f"{AUDIT_ROOT}/flagged", rr.Scalars(1.0))
        rec.set_time("frame", sequence=a.frame_end)
        rec.set_time("session_time", duration=t1)
        rec.log(f"{AUDIT_ROOT}/flagged", rr.Scalars(1.0))
        rec.set_time("session_time", duration=t1 + 1e-3)
        rec.log(f"{AUDIT_ROOT}/flagged", rr.Scalars(0.0))

    try:
        if include_session:
            from perception.errors import RecordingError
            from recorder.rrd_read import open_rrd

            from .review import session_recordings

            rec.flush()  # the audit layer first in the file: a viewer streaming it shows the audit at once
            rec.reset_time()
            for seg in session_recordings(rep.path):
                # a segment cut by a crash or a full disk is copied up to the cut; one that cannot be
                # read at all stops the audit rather than writing one without the session's data
                opened = open_rrd(seg)
                try:
                    with opened as reader, warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        rec.send_chunks(reader.stream())  # the recording store only, no blueprint
                    cut = opened.cut
                except RecordingError as exc:
                    raise RecordingError(f"cannot read the session's recording: {exc}; pass --annotations-only "
                                         "or --no-rrd to audit without it") from None
                except Exception as exc:
                    raise RecordingError(f"cannot read the session's recording {seg}: {exc}; pass "
                                         "--annotations-only or --no-rrd to audit without it") from None
                if cut:
                    rec.log(f"{AUDIT_ROOT}/notes", rr.TextLog(
                        f"{seg.name} was cut (crash or full disk): copied up to the cut, {cut} bytes left out",
                        level=rr.TextLogLevel.WARN), static=True)
        rec.disconnect()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    replace_atomic(tmp, p, fsync=False)  # an output made again from the session
    return p
