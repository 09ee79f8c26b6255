"""The audit's outputs as text: the terminal listing and the CSV / JSON / Markdown tables of the
flagged trials (``audit.audit_session``) and of their contacts."""

from __future__ import annotations

from pathlib import Path

from perception.constants import TOUCH_CLASSES

from .audit import AuditReport
from .reports.writers import Report, relative_path, write_csv, write_json, write_markdown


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


def to_report(rep: AuditReport) -> Report:
    r = Report(f"Audit of session {rep.session_id}")
    if rep.status != "completed":
        r.warn(f"session status is {rep.status}: the audit covers the {rep.trials_total} trials in its journal")
    for n in rep.notes:
        r.warn(n)
    n_mis = sum(a.kind == "misclassified" for a in rep.audited)
    r.para(
        f"{len(rep.audited)} of {rep.trials_total} trials flagged: {n_mis} misclassified, "
        f"{len(rep.audited) - n_mis} forced/undecided. Open the recording with the audit next to it: "
        f"`touch-emotion review {rep.path} --audit`."
    )
    r.table("Flagged trials", [a.row() for a in rep.audited])
    if rep.agreement is not None:
        from .agreement import agreement_lines  # with the labels' readers: free sessions only

        r.heading("Agreement with the labels")
        r.para(agreement_lines(rep.agreement_detail)[0])
        r.table("Every decision against its label", rep.agreement["scored_decisions"])
        r.table("Labelled touches without a decision (misses)", rep.agreement["missed_windows"])
    for a in rep.audited:
        r.heading(f"Trial {a.trial}: {a.kind}, instructed {a.instructed}, decided {a.decided or 'undecided'}")
        r.para(
            f"threshold {a.threshold:g}, confidence {a.confidence:.3f}, emotion {a.emotion}, "
            f"{a.contacts_used} contact(s); timelines: trial = {a.trial}, session_time = "
            f"{a.session_time_start:.3f}..{a.session_time_end:.3f} s, frame = {a.frame_start}..{a.frame_end}"
        )
        for c in a.causes:
            r.para(f"likely cause ({c.code}): {c.text}")
        r.table(
            f"Trial {a.trial}: contacts and posterior after each",
            [row for row in contact_rows(AuditReport(rep.session_id, rep.path, rep.status, 0, [a]))],
        )
    return r


def write_audit(
    rep: AuditReport, csv: str | Path | None = None, json: str | Path | None = None, markdown: str | Path | None = None
) -> list[Path]:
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
    if rep.agreement_detail is not None:
        from .agreement import agreement_lines  # with the labels' readers: free sessions only

        lines += agreement_lines(rep.agreement_detail)
    for a in rep.audited:
        lines.append(
            f"trial {a.trial:>4} [{a.kind}] threshold {a.threshold:g}: instructed {a.instructed}, "
            f"decided {a.decided or 'undecided'}, emotion {a.emotion}, confidence {a.confidence:.3f}, "
            f"{a.contacts_used} contact(s)"
        )
        lines.append(
            f"      timelines: trial={a.trial}  session_time={a.session_time_start:.3f}..{a.session_time_end:.3f} s"
            f"  frame={a.frame_start}..{a.frame_end}"
        )
        for step, c in enumerate(a.contacts, start=1):
            feats = "  ".join(
                f"{k}={c[k]:.3g}" if isinstance(c.get(k), float) else f"{k}={c.get(k)}"
                for k in ("index", "part", "pressure", "duration", "peak", "area", "truncated")
                if k in c
            )
            post = a.posteriors[step - 1] if step - 1 < len(a.posteriors) else None
            ptxt = " ".join(f"{cls}={post[k]:.2f}" for k, cls in enumerate(TOUCH_CLASSES)) if post else "-"
            lines.append(f"      contact {step}: {feats}  | posterior {ptxt}")
        for c in a.causes:
            lines.append(f"      likely cause: {c.text}")
    return "\n".join(lines)
