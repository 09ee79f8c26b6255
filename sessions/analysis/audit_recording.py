"""The audit recording: an .rrd that, opened in the Rerun viewer, lists the flagged trials
(``audit.audit_session``) beside the session's own views, click one to jump to it. For a labelled
free session it also draws the labels and the decisions side by side (``/audit/labels``): the
labels as a step track, each decision as a point at its time (correct, wrong, false alarm), both
on one axis (``recorder.rerun_scene.LABEL_CODES``), and a log of both in time order."""

from __future__ import annotations

import warnings
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.components import AbsoluteTimeRange

from perception.errors import RecordingError
from perception.jsonfile import replace_atomic, temporary_name
from recorder import blueprint as session_blueprint
from recorder.folder import SESSION_RRD
from recorder.rrd_read import open_rrd

from .audit import AuditedTrial, AuditReport
from .audit_report import to_report
from .reports.session_loader import load_model_for, session_recordings
from .reports.writers import to_markdown


AUDIT_ROOT = "/audit"


def _recording_identity(session_dir: Path, fallback_id: str) -> tuple[str, str]:
    """(application id, recording id) of the session's .rrd, so the audit merges into it in the viewer."""
    rrd = session_dir / SESSION_RRD
    if rrd.is_file():
        try:
            with open_rrd(rrd) as reader, warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a killed segment has no footer; the scan still works
                entries = reader.recordings()
            for entry in entries:
                return str(entry.application_id), str(entry.recording_id)
        except Exception:  # an unreadable recording: ids then come from the metadata
            pass
    return "touch_emotion", fallback_id


LABELS_ROOT = f"{AUDIT_ROOT}/labels"
#: decision outcome -> (series name, colour) on the labels plot
OUTCOME_STYLE = {
    "correct": ("decision: agrees", (90, 200, 110)),
    "wrong": ("decision: another touch", (230, 70, 70)),
    "false_alarm": ("decision: no touch labelled", (245, 160, 60)),
}


def audit_blueprint(first: AuditedTrial | None, model=None, labelled: bool = False):
    """The audit layout, readable at 1600x900: the flagged-trial list and its flag over the
    summary on the left; the feature space (large) over the posterior in the middle; the face over
    the session log on the right. The time panel selects the first flagged trial (``review
    --audit`` also puts the time cursor at its end)."""
    columns = session_blueprint.text_log_columns()
    if labelled:  # a labelled free session: labels and decisions side by side
        return _labels_blueprint(model, columns)
    left = rrb.Vertical(
        rrb.TextLogView(
            name="Flagged trials (click one to jump to it)", origin=f"{AUDIT_ROOT}/trials", columns=columns
        ),
        rrb.TimeSeriesView(
            name="Inside a flagged trial (1) or not (0)",
            origin=f"{AUDIT_ROOT}/flagged",
            axis_y=rrb.ScalarAxis(range=(-0.05, 1.1)),
            plot_legend=rrb.PlotLegend(visible=False),
        ),
        rrb.TextDocumentView(name="Audit summary", origin=f"{AUDIT_ROOT}/summary"),
        row_shares=[2.2, 1, 2.2],
    )
    middle = session_blueprint.perception_column(model, row_shares=(2.4, 1.5, 1.5))  # the session view's
    right = rrb.Vertical(
        rrb.Spatial2DView(name="Robot face", origin="/environment/face"),
        rrb.TextLogView(
            name="Session log",
            origin="/",
            contents=["+ /action/**", "+ /protocol/**", "+ /annotations/**", "+ /skin/*/bad_frames"],
            columns=columns,
        ),
        row_shares=[1, 1.6],
    )
    panel = {"timeline": "session_time", "state": "collapsed", "play_state": "paused"}
    if first is not None:
        lo, hi = first.session_time_start, first.session_time_end
        panel["time_selection"] = AbsoluteTimeRange(min=int(lo * 1e9), max=int(max(hi, lo) * 1e9))
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[1.25, 1.6, 1.15]),
        rrb.TimePanel(**panel),
        collapse_panels=True,
    )


def _labels_blueprint(model, columns):
    """The labelled free session's layout: labels beside decisions (plot and log) over the audit
    summary on the left; the perception column in the middle; the face over the session log."""
    from recorder.rerun_scene import LABEL_KEY  # a labelled free session's only

    left = rrb.Vertical(
        rrb.TimeSeriesView(
            name=f"Labels (line) and decisions (points): {LABEL_KEY}",
            origin=LABELS_ROOT,
            contents=[f"+ {LABELS_ROOT}/track", *(f"+ {LABELS_ROOT}/{k}" for k in OUTCOME_STYLE)],
            axis_y=rrb.ScalarAxis(range=(-0.3, 6.2)),
            plot_legend=rrb.Corner2D.LeftTop,
        ),
        rrb.TextLogView(name="Labels and decisions, in time order", origin=f"{LABELS_ROOT}/log", columns=columns),
        rrb.TextDocumentView(name="Audit summary (agreement)", origin=f"{AUDIT_ROOT}/summary"),
        row_shares=[2.0, 2.0, 1.6],
    )
    middle = session_blueprint.perception_column(model, row_shares=(2.4, 1.5, 1.5))
    right = rrb.Vertical(
        rrb.Spatial2DView(name="Robot face", origin="/environment/face"),
        rrb.TextLogView(
            name="Session log",
            origin="/",
            contents=["+ /action/**", "+ /protocol/**", "+ /annotations/**"],
            columns=columns,
        ),
        row_shares=[1, 1.6],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[1.5, 1.5, 1.0]),
        rrb.TimePanel(timeline="session_time", state="collapsed", play_state="paused"),
        collapse_panels=True,
    )


def _log_labels(rec, rep: AuditReport) -> None:
    """``/audit/labels``: the labels as a step track and log entries, the decisions as points (by outcome)."""
    from recorder.rerun_scene import label_code, label_series  # a labelled free session's only

    a, origin = rep.agreement_detail, rep.t_origin
    path, style = label_series(f"{LABELS_ROOT}/track", "label", (200, 200, 200))
    rec.log(path, style, static=True)
    for key, (name, color) in OUTCOME_STYLE.items():
        rec.log(
            f"{LABELS_ROOT}/{key}",
            rr.SeriesPoints(names=name, colors=color, markers="circle", marker_sizes=6.0),
            static=True,
        )
    source = (rep.agreement or {}).get("labels", {})
    source = source.get("file") or source.get("kind") or "labels"
    rec.set_time("session_time", duration=0.0)
    rec.log(f"{LABELS_ROOT}/track", rr.Scalars(0.0))
    for start, end, label in a.windows:
        rec.set_time("session_time", duration=max(start - origin, 0.0))
        rec.log(f"{LABELS_ROOT}/track", rr.Scalars(float(label_code(label))))
        rec.log(
            f"{LABELS_ROOT}/log",
            rr.TextLog(f"label {label} {start:.2f}-{end:.2f} s ({source})", level=rr.TextLogLevel.INFO),
        )
        rec.set_time("session_time", duration=max(end - origin, 0.0))
        rec.log(f"{LABELS_ROOT}/track", rr.Scalars(0.0))
    for d in a.decisions:
        rec.set_time("trial", sequence=d.trial)
        rec.set_time("session_time", duration=max(d.t - origin, 0.0))
        rec.log(f"{LABELS_ROOT}/{d.outcome}", rr.Scalars(float(label_code(d.decided))))
        against = f"label {d.label}" if d.label else "no label"
        latency = "" if d.latency_s is None else f", {d.latency_s:.2f} s after the label's start"
        level = rr.TextLogLevel.INFO if d.outcome == "correct" else rr.TextLogLevel.WARN
        rec.log(
            f"{LABELS_ROOT}/log",
            rr.TextLog(f"decision {d.trial}: {d.decided} against {against} [{d.outcome}]{latency}", level=level),
        )
    for start, end, label in a.misses:
        rec.set_time("session_time", duration=max(end - origin, 0.0))
        rec.log(
            f"{LABELS_ROOT}/log",
            rr.TextLog(f"missed: {label} {start:.2f}-{end:.2f} s, no decision", level=rr.TextLogLevel.WARN),
        )
    rec.reset_time()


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
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    app_id, rec_id = _recording_identity(Path(rep.path), rep.session_id)
    tmp = temporary_name(p)  # perception.jsonfile's atomic write, in two steps around the recording stream
    rec = rr.RecordingStream(app_id, recording_id=rec_id, send_properties=False)
    labelled = rep.agreement_detail is not None
    rec.save(
        str(tmp),
        default_blueprint=audit_blueprint(
            rep.audited[0] if rep.audited else None, load_model_for(rep.path), labelled=labelled
        ),
    )
    rec.set_log_time_enabled(False)
    rec.log(
        f"{AUDIT_ROOT}/summary", rr.TextDocument(to_markdown(to_report(rep)), media_type="text/markdown"), static=True
    )
    # steps (not slopes between a trial's 0 and 1), and never averaged to 0.5 when zoomed out
    rec.log(
        f"{AUDIT_ROOT}/flagged",
        rr.SeriesLines(
            names="flagged trial",
            colors=(245, 160, 60),
            widths=2.0,
            interpolation_mode="StepAfter",
            aggregation_policy="Off",
        ),
        static=True,
    )
    if labelled:
        _log_labels(rec, rep)
    for a in rep.audited:
        t0, t1 = a.session_time_start, a.session_time_end
        rec.set_time("trial", sequence=a.trial)
        rec.set_time("frame", sequence=a.frame_start)
        rec.set_time("session_time", duration=t0)
        causes = "; ".join(c.text for c in a.causes) or "no cause identified from the data"
        rec.log(
            f"{AUDIT_ROOT}/trials",
            rr.TextLog(
                f"trial {a.trial} {a.kind}: instructed {a.instructed}, decided {a.decided or 'undecided'} "
                f"(confidence {a.confidence:.2f}, {a.contacts_used} contact(s), threshold {a.threshold:g}); "
                f"session_time {t0:.2f}-{t1:.2f} s, frames {a.frame_start}-{a.frame_end}; {causes}",
                level=rr.TextLogLevel.WARN,
            ),
        )
        rec.log(
            f"{AUDIT_ROOT}/trials/meta",
            rr.AnyValues(
                trial=a.trial,
                kind=a.kind,
                instructed=a.instructed or "",
                decided=a.decided or "",
                confidence=a.confidence,
                causes=[c.code for c in a.causes] or [""],
            ),
        )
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
                    raise RecordingError(
                        f"cannot read the session's recording: {exc}; pass --annotations-only "
                        "or --no-rrd to audit without it"
                    ) from None
                except Exception as exc:
                    raise RecordingError(
                        f"cannot read the session's recording {seg}: {exc}; pass "
                        "--annotations-only or --no-rrd to audit without it"
                    ) from None
                if cut:
                    rec.log(
                        f"{AUDIT_ROOT}/notes",
                        rr.TextLog(
                            f"{seg.name} was cut (crash or full disk): copied up to the cut, {cut} bytes left out",
                            level=rr.TextLogLevel.WARN,
                        ),
                        static=True,
                    )
        rec.disconnect()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    replace_atomic(tmp, p, fsync=False)  # an output made again from the session
    return p
