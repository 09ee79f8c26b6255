"""``study summary``: the study pooled from catalog queries, cross-checked against the journals.

The trial table comes from one DataFusion SQL query on the study's Rerun catalog
(``sessions.analysis.study.catalog.trial_rows``); accuracy with Wilson intervals, confusion, precision /
recall, decision time and the per-participant rows are then computed from it by the same
functions ``export`` uses (``sessions.analysis.reports.stats.summarise``), and written by the same writers
(``sessions.analysis.summary_report.write_outputs``, ``build_report``, ``sessions.analysis.reports.writers``), so a study
summary and a pooled ``export`` of the same sessions say the same thing when the files agree.

Cross-check: every session's journal (``trials.jsonl``, read through the recorder's reader) is
compared with the catalog trial by trial (threshold, instructed, decided, forced, correct,
confidence, contacts, decision time to 1 us) and per session and threshold (counts from a second
SQL query); each disagreement is one line in the report and in ``cross_check.disagreements``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from recorder.folder import COLLECT, session_kind
from sessions.analysis.agreement import pool_agreement, session_agreement
from sessions.analysis.summary_report import build_report, session_info, write_outputs
from sessions.analysis.parallel import Engine, Task, engine_from_args
from sessions.analysis.reports.formats import EXPORT_FORMATS
from sessions.analysis.reports.session_loader import load_session
from sessions.analysis.reports.stats import TrialArrays, accuracy_rows, summarise
from sessions.analysis.reports.tables import trials_table
from sessions.analysis.reports.writers import write_csv, write_json, write_parquet
from sessions.session.study_folder import Study, load_study
from sessions.session.study_init import DERIVATIVES, write_derivatives_description

from .catalog import CatalogServer, register_study, trial_rows
from .model import ParticipantAccuracyModel

#: Decision times (s) agree when within this (the catalog holds ns durations, the journal floats).
SECONDS_TOLERANCE = 1e-6
COMPARED = ("threshold", "instructed", "decided", "forced", "correct", "confidence", "contacts_used")


def journal_block(
    path: str,
    root: str,
    participant: str | None,
    session: str | None,
    group: str | None,
    counterbalance_index: int | None,
) -> tuple[dict, list[dict]]:
    """One session's export block and journal lines (a task of ``journal_records``)."""
    s = load_session(path)
    info = session_info(s, root)  # path relative to the study's root
    info.update(
        participant=participant or s.participant,
        session=session,
        group=group,
        counterbalance_index=counterbalance_index,
    )
    records = [
        dict(r, participant=participant or s.participant, status=s.status, session_id=s.session_id) for r in s.trials
    ]
    labelled = session_agreement(s.path, s.trials, s.reader) if not any(r.get("instructed") for r in s.trials) else None
    if labelled is not None:  # a labelled free session: its decisions against its labels
        info["agreement"] = labelled[0].summary()
    return info, records


def journal_records(study: Study, engine=None) -> tuple[list[dict], list[dict]]:
    """(every journal line of the study with participant and status, the export's session blocks);
    one task a session on ``engine`` (default this process)."""
    tasks = []
    for e in study.sessions:
        p = study.participant_of(e)
        tasks.append(
            Task(
                e.session_id,
                journal_block,
                (
                    str(e.path),
                    str(study.root),
                    e.participant,
                    e.session,
                    p.group if p else None,
                    p.counterbalance_index if p else None,
                ),
                cost=float((e.path / "trials.jsonl").stat().st_size) if (e.path / "trials.jsonl").is_file() else 1.0,
            )
        )
    records, infos = [], []
    for r in (engine or Engine()).map(tasks):
        infos.append(r.value[0])
        records += r.value[1]
    return records, infos


def _same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and float(a) == float(b)
    return a == b


def cross_check(catalog: list[dict], counts: list[dict], journal: list[dict], missing: tuple[str, ...]) -> dict:
    """Trial-by-trial and per-session-and-threshold comparison; ``agrees`` and one line per disagreement."""
    out: list[str] = [f"session {sid}: no .rrd recording, so not in the catalog" for sid in missing]
    cat = {(r["session_id"], int(r["trial"])): r for r in catalog}
    jr = {(r["session_id"], int(r["trial"])): r for r in journal}
    for key in sorted(set(jr) - set(cat)):
        if key[0] not in missing:
            out.append(f"session {key[0]} trial {key[1]}: in the journal, not in the catalog")
    for key in sorted(set(cat) - set(jr)):
        out.append(f"session {key[0]} trial {key[1]}: in the catalog, not in the journal")
    for key in sorted(set(cat) & set(jr)):
        c, j = cat[key], jr[key]
        j_correct = bool(j.get("correct")) if j.get("correct") is not None else None
        for f in COMPARED:
            jv = j_correct if f == "correct" else j.get(f)
            if f == "threshold":
                jv = float(jv)
            if not _same(c.get(f), jv):
                out.append(
                    f"session {key[0]} trial {key[1]}: {f} is {c.get(f)!r} in the catalog, {jv!r} in the journal"
                )
        js = float(j["t"]) - float(j["t_start"])
        if abs(c["seconds"] - js) > SECONDS_TOLERANCE:
            out.append(
                f"session {key[0]} trial {key[1]}: decision time {c['seconds']:.6f} s in the catalog, "
                f"{js:.6f} s in the journal"
            )
    # the aggregate the SQL computed, against the same aggregate of the journals
    tr = TrialArrays.from_records(journal)
    for c in counts:
        sel = (tr.session_id == c["session_id"]) & (tr.threshold == round(float(c["threshold"]), 6))
        mine = tr.subset(sel)
        j = {
            "trials": len(mine),
            "correct": int(mine.correct.sum()),
            "forced": int(mine.forced.sum()),
            "contacts": int(mine.contacts_used.sum()),
        }
        for k, v in j.items():
            if int(c[k]) != v:
                out.append(
                    f"session {c['session_id']} threshold {c['threshold']:g}: {k} {c[k]} in the catalog "
                    f"query, {v} in the journal"
                )
    return {"agrees": not out, "trials_catalog": len(catalog), "trials_journal": len(journal), "disagreements": out}


def fit_model(records: list[dict]) -> dict:
    """The participant-level model (``sessions.analysis.study.model``), or why it was not fitted."""
    tr = TrialArrays.from_records(records)
    tr = tr.subset(tr.instructed >= 0)
    if len(set(tr.participant)) < 2:
        return {"fitted": False, "reason": "needs at least two participants"}
    if tr.correct.all() or not tr.correct.any():
        return {
            "fitted": False,
            "reason": f"{'every' if tr.correct.all() else 'no'} trial is correct: no variation "
            "for a model to explain (the Wilson intervals stand)",
        }
    m = ParticipantAccuracyModel().fit(tr.threshold, tr.participant.astype(str), tr.correct)
    return {"fitted": True, **m.summary()}


def _model_sentence(model: dict) -> str:
    if not model.get("fitted"):
        return f"Not fitted: {model.get('reason')}."
    acc = ", ".join(
        f"{100 * a['accuracy']:.1f} % ({100 * a['low']:.1f}-{100 * a['high']:.1f}) at {a['threshold']:g}"
        for a in model["accuracy_typical_participant"]
    )
    lo, hi = model["participant_sd_interval"]
    eff = "; ".join(
        f"{f['term']}: odds ratio {f['odds_ratio']:.2f} ({f['odds_ratio_low']:.2f}-{f['odds_ratio_high']:.2f})"
        for f in model["fixed_effects"]
        if f["term"] != "intercept"
    )
    return (
        f"{model['model']} ({model['fit']}; {model['trials']} trials, {model['participants']} participants). "
        f"Accuracy of a typical participant: {acc}. {eff or 'One threshold: no threshold effect.'} "
        f"Between-participant SD {model['participant_sd_log_odds']:.2f} log-odds ({lo:.2f}-{hi:.2f}). "
        f"Intervals: {model['interval']}."
    )


def sessions_table(infos: list[dict], summary_rows: list[dict]) -> list[dict]:
    """One row per session: pseudonym, protocol, status, trials, accuracy per threshold, forced."""
    rows = []
    for info in infos:
        mine = [r for r in summary_rows if r["session_id"] == info["session_id"]]
        acc = accuracy_rows(TrialArrays.from_records(mine)) if mine else []
        proto = info.get("protocol") or {}
        row = {
            "session_id": info["session_id"],
            "participant": info.get("participant"),
            "session": info.get("session"),
            "group": info.get("group"),
            "protocol": protocol_label(proto),
            "status": info["status"],
            "trials": len(mine),
            "forced": sum(a["forced"] for a in acc),
        }
        for a in acc:
            row[f"accuracy {a['threshold']:g}"] = a["accuracy"]
        if info.get("agreement"):  # a labelled free session: agreement with its labels
            row["agreement accuracy"] = info["agreement"]["accuracy"]
            row["kappa"] = info["agreement"]["kappa"]
        rows.append(row)
    return rows


def protocol_label(proto: dict) -> str:
    if not proto:
        return "-"
    th = "/".join(f"{t:g}" for t in proto.get("thresholds", []))
    if proto.get("name") == "free":
        return f"free at {th}" + (f", {proto['duration_s']:g} s" if proto.get("duration_s") else "")
    order = proto.get("order", "?")
    if order == "counterbalanced":
        order += f" #{proto.get('participant_index', 0)}"
    return f"{proto.get('trials_per_touch', '?')}x{len(proto.get('touches', []))} at {th}, {order}"


def summarise_study(study_dir: str | Path, engine=None) -> dict[str, Any]:
    """Everything ``study summary`` writes, as one dict (also what the tests compare); the journals
    are read on ``engine`` (``sessions.analysis.parallel.Engine``, default this process)."""
    t0 = time.perf_counter()
    study = load_study(study_dir)
    # collection sessions (labelled touches for training) make no decisions: not in an accuracy summary
    collected = [e for e in study.sessions if session_kind(e.metadata) == COLLECT]
    study = dataclasses.replace(study, sessions=tuple(e for e in study.sessions if e not in collected))
    journal, infos = journal_records(study, engine)
    t1 = time.perf_counter()
    with CatalogServer() as server:
        reg = register_study(server.client, study)
        t2 = time.perf_counter()
        catalog, counts = trial_rows(server.client, reg.dataset)
    t3 = time.perf_counter()
    status = {i["session_id"]: i["status"] for i in infos}
    records = [dict(r, status=status.get(r["session_id"])) for r in catalog]
    summary = summarise(records)
    check = cross_check(catalog, counts, journal, reg.missing)
    labelled = [i["agreement"] for i in infos if i.get("agreement")]
    return {
        **({"agreement": pool_agreement(labelled)} if labelled else {}),
        "study": {
            "name": study.name,
            "root": study.root.name,
            "layout": study.layout,
            "protocol": study.protocol,
            "participants": len({i["participant"] for i in infos}),
            "sessions": len(infos),
            "collection_sessions_left_out": [e.session_id for e in collected],
            "catalog_segments": len(reg.segments),
            "catalog_layers": sum(len(f) for f in reg.segments.values()),
        },
        "source": "Rerun catalog (rerun server on 127.0.0.1), DataFusion SQL (sessions/analysis/study/catalog.py)",
        "records": records,
        "sessions": infos,
        "summary": summary,
        "cross_check": check,
        "session_table": sessions_table(infos, records),
        "seconds": {"journals": t1 - t0, "catalog_start_register": t2 - t1, "catalog_query": t3 - t2},
    }


def write_study(result: dict, out: Path, formats, plots_enabled: bool = True) -> list[str]:
    """The study summary in every format, through the export's writers."""
    out.mkdir(parents=True, exist_ok=True)
    summary, records, sessions = result["summary"], result["records"], result["sessions"]
    title = (
        f"Study {result['study']['name']}: {result['study']['sessions']} sessions, "
        f"{result['study']['participants']} participants"
    )
    files = write_outputs(
        out, title, summary, records, sessions, [f for f in formats if f in ("csv",)], plots_enabled=plots_enabled
    )
    extra = {
        k: result[k]
        for k in ("study", "source", "cross_check", "model", "session_table", "seconds", "agreement")
        if k in result
    }
    if "json" in formats:
        files.append(str(write_json(out / "summary.json", {**extra, "sessions": sessions, **summary})))
    if "csv" in formats:
        files.append(str(write_csv(out / "session_table.csv", result["session_table"])))
        if result.get("model", {}).get("fitted"):
            files.append(str(write_csv(out / "model_fixed_effects.csv", result["model"]["fixed_effects"])))
    if "parquet" in formats:
        files.append(str(write_parquet(out / "trials.parquet", trials_table(records))))
    if "md" in formats or "html" in formats:
        rep = build_report(title, summary, records, sessions, plots_enabled=plots_enabled)
        check = result["cross_check"]
        rep.heading("Source and cross-check")
        rep.para(
            f"Computed by DataFusion SQL on the study's Rerun catalog ({result['study']['catalog_segments']} "
            f"segments, {result['study']['catalog_layers']} layers incl. continuation segments), checked trial "
            f"by trial against the journals: "
            + ("they agree." if check["agrees"] else f"{len(check['disagreements'])} disagreement(s).")
        )
        for line in check["disagreements"][:50]:
            rep.warn(line)
        pct = [
            {k: (f"{100 * v:.1f} %" if k.startswith("accuracy ") and v is not None else v) for k, v in row.items()}
            for row in result["session_table"]
        ]
        rep.table("Segment table (one row per session)", pct)
        if "agreement" in result:
            g = result["agreement"]
            rep.heading("Free sessions: agreement with the labels")
            rep.table("Pooled over the labelled free sessions", [{k: v for k, v in g.items() if k != "confusion"}])
        if "model" in result:
            rep.heading("Participant-level model")
            rep.para(_model_sentence(result["model"]))
            if result["model"].get("fitted"):
                rep.table("Fixed effects (log-odds)", result["model"]["fixed_effects"])
                rep.table("Accuracy of a typical participant", result["model"]["accuracy_typical_participant"])
        files += [str(p) for p in rep.save(out, formats)]
    return files


def run_summary(args, formats: Sequence[str] = EXPORT_FORMATS) -> int:
    """``study summary`` with ``args`` (its options), writing ``formats``."""
    study = load_study(args.study_dir)
    if args.out:
        out = Path(args.out)
    else:
        out = study.root / DERIVATIVES / "summary"
        if study.layout == "bids":  # a BIDS derivative dataset needs its own description (kept if there)
            write_derivatives_description(study.root, study.name or study.root.name)

    result = summarise_study(study.root, engine_from_args(args))
    if not args.no_model:
        t = time.perf_counter()
        result["model"] = fit_model(result["records"])
        result["seconds"]["model"] = time.perf_counter() - t
    files = write_study(result, out, formats, plots_enabled=not args.no_plots)
    check = result["cross_check"]
    head = {
        "out": str(out),
        "sessions": result["study"]["sessions"],
        "participants": result["study"]["participants"],
        "trials": len(result["records"]),
        "accuracy": {f"{a['threshold']:g}": a["accuracy"] for a in result["summary"]["accuracy"]},
        "cross_check_agrees": check["agrees"],
        "disagreements": len(check["disagreements"]),
        "files": files,
    }
    if args.json:
        print(json.dumps(head, indent=2))
    else:
        acc = ", ".join(f"{100 * v:.1f} % at {k}" for k, v in head["accuracy"].items() if v is not None)
        print(
            f"study {result['study']['name']}: {head['sessions']} sessions, {head['participants']} participants, "
            f"{head['trials']} trials; accuracy {acc}"
        )
        if "model" in result:
            print("model: " + _model_sentence(result["model"]))
        print(f"-> {out}")
    if not check["agrees"]:
        for line in check["disagreements"][:10]:
            print(f"touch-emotion: catalog and journals disagree: {line}", file=sys.stderr)
        print(
            f"touch-emotion: {len(check['disagreements'])} disagreement(s) between the catalog and the journals "
            f"(all in {out / 'summary.json'})",
            file=sys.stderr,
        )
        return 1
    return 0
