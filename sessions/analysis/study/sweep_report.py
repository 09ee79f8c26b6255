"""``study sweep``'s outputs, made from the task results on disk (``finish``, whoever wrote them).

Outputs (``--out``, default ``<study>/derivatives/touch-emotion/sweep``): ``sweep.json`` (the
plan, the engine, per-task costs), ``sweep.csv`` / ``sweep.parquet`` (one row per configuration x
participant x session x threshold: accuracy with its 95 % Wilson interval, contacts per decision,
forced trials, decision time), ``configurations.csv`` and ``report.html`` (the speed-accuracy plot
per configuration and per participant).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from perception.errors import BadInputError
from perception.jsonfile import read_json_file, write_json_atomic
from recorder.folder import JOURNAL
from recorder.journal import TrialJournal

from ..reports.sections import SPEED_COLUMNS
from .sweep_task import task_file
from ..reports import plots
from ..reports.stats import speed_accuracy_rows, TrialArrays
from ..reports.writers import relative_path, Report, write_csv, write_html, write_parquet

if TYPE_CHECKING:
    from .sweep import SweepPlan

#: The tidy table's columns: the configuration and the session, then a speed-accuracy row's
#: (``reports.sections.SPEED_COLUMNS``: threshold, then its measures).
COLUMNS = ["configuration", "model", "adapt", "features", "participant", "session", "session_id", *SPEED_COLUMNS[1:]]
#: The measures of a speed-accuracy row, copied into a tidy row.
MEASURES = SPEED_COLUMNS[2:]


def table_rows(plan: SweepPlan) -> tuple[list[dict], list[dict]]:
    """(tidy rows: configuration x participant x session x threshold, every task file read back)."""
    rows, results = [], []
    for cid, c in zip(plan.ids, plan.configs):
        lab = c.labels()
        for e, k in zip(plan.study.sessions, plan.keys()):
            res = read_json_file(task_file(plan.store, cid, k), "sweep task result", BadInputError)
            results.append(res)
            participant = e.participant or res.get("participant")
            for r in speed_accuracy_rows(TrialArrays.from_records(res["records"])):
                if r["participant"] != "all":
                    continue
                rows.append(
                    {
                        "configuration": cid,
                        **lab,
                        "participant": participant,
                        "session": e.session or k,
                        "session_id": e.session_id,
                        **{x: r[x] for x in MEASURES},
                        "threshold": r["threshold"],
                    }
                )
    return [{c: r.get(c) for c in COLUMNS} for r in rows], results


def write_journals(plan: SweepPlan, results: list[dict]) -> list[Path]:
    """Each configuration x session's journal, by the live session's writer (as ``replay`` writes it)."""
    files = []
    for res in results:
        path = plan.out / "replays" / res["configuration"] / res["session"] / JOURNAL
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)  # rebuilt from the task result, never appended twice
        journal = TrialJournal(path)
        try:
            for r in res["records"]:
                journal.append(r)
        finally:
            journal.close()
        files.append(path)
    return files


def pooled_rows(plan: SweepPlan, results: list[dict]) -> list[dict]:
    """``stats.speed_accuracy_rows`` per configuration over every session (pooled + per participant),
    with the configuration's id and label."""
    labels = {i: f"{i}: {c.label()}" for i, c in zip(plan.ids, plan.configs)}
    participant = {k: e.participant for e, k in zip(plan.study.sessions, plan.keys())}
    rows = []
    for cid in plan.ids:
        recs = [
            dict(r, participant=participant.get(res["session"]) or r.get("participant"))
            for res in results
            if res["configuration"] == cid
            for r in res["records"]
        ]
        for r in speed_accuracy_rows(TrialArrays.from_records(recs)):
            rows.append({"configuration": labels[cid], **r})
    return rows


def build_report(plan: SweepPlan, rows: list[dict], pooled: list[dict], manifest: dict):
    """The HTML report: configurations, the pooled table, the speed-accuracy plot per configuration
    and per participant (``reports.plots.speed_accuracy_png``)."""
    n_s, n_c = len(plan.study.sessions), len(plan.configs)
    rep = Report(f"Sweep of study {plan.study.name}: {n_s} sessions x {n_c} configurations")
    th = "each trial's recorded threshold" if not plan.thresholds else ", ".join(f"{t:g}" for t in plan.thresholds)
    rep.para(
        f"Every session replayed over its recorded raw frames (the recorded trial boundaries and instructed "
        f"touches) under each configuration at {th}, exactly as `touch-emotion replay` does (each "
        "configuration x session's journal is in replays/). Accuracy counts a forced (undecided) trial as "
        "incorrect; intervals are 95 % Wilson score intervals; contacts and seconds are the expected cost "
        "of a trial over every instructed trial, forced ones included."
    )
    if plan.left_out:
        rep.warn(f"collection sessions left out (they decide nothing): {', '.join(plan.left_out)}")
    rep.table(
        "Configurations",
        [
            {
                "configuration": i,
                **c.labels(),
                "replay options": " ".join(Path(o).name if o == c.model else o for o in c.replay_options()) or "(none)",
            }
            for i, c in zip(plan.ids, plan.configs)
        ],
        raw_headers=True,
    )
    eng = manifest["engine"]
    rep.para(
        f"Run by {eng['backend']}"
        + (f" ({eng.get('jobs') or eng.get('workers')} workers)" if eng["backend"] != "serial" else "")
        + f": {manifest['tasks']['run']} task(s) this time, {manifest['tasks']['pairs_reused']} configuration x "
        f"session result(s) reused from an earlier run; {manifest['seconds']:.1f} s."
    )
    rep.heading("Speed-accuracy per configuration")
    all_rows = [r for r in pooled if r["participant"] == "all"]
    rep.table("Pooled over the sessions, per configuration and threshold", all_rows, ["configuration"] + SPEED_COLUMNS)

    def short(rows):  # the plots' legends name a configuration by its id (the table above has the rest)
        return [dict(r, configuration=r["configuration"].split(":")[0]) for r in rows]

    rep.image(
        "Every configuration, pooled",
        plots.speed_accuracy_png(short(all_rows), series_key="configuration", title="Speed-accuracy, pooled"),
        "speed_accuracy_all.png",
    )
    for cid, c in zip(plan.ids, plan.configs):
        mine = [r for r in pooled if r["configuration"].startswith(f"{cid}:")]
        rep.image(f"{cid}: {c.label()}", plots.speed_accuracy_png(mine, title=f"{cid}"), f"speed_accuracy_{cid}.png")
    rep.heading("Speed-accuracy per participant")
    people = sorted({r["participant"] for r in pooled if r["participant"] != "all"}, key=str)
    if not people:  # one participant: the pooled rows are theirs
        people = sorted({str(r["participant"]) for r in rows}, key=str)
    for p in people:
        mine = [dict(r, participant="all") for r in pooled if r["participant"] == p] or [
            dict(r, participant="all") for r in pooled if r["participant"] == "all"
        ]
        rep.image(
            f"Participant {p}: every configuration",
            plots.speed_accuracy_png(short(mine), series_key="configuration", title=f"Participant {p}"),
            f"speed_accuracy_{p}.png",
        )
    rep.table("Every configuration x participant x session x threshold", rows, COLUMNS)
    return rep


def finish(plan: SweepPlan, manifest: dict, formats, t0: float) -> dict[str, Any]:
    """The outputs from the task files on disk (whoever wrote them)."""
    rows, results = table_rows(plan)
    journals = write_journals(plan, results)
    files: list[Path] = []
    write_csv(
        plan.out / "configurations.csv",
        [{"configuration": i, **c.to_dict(), "label": c.label()} for i, c in zip(plan.ids, plan.configs)],
    )
    files.append(plan.out / "configurations.csv")
    if "csv" in formats:
        files.append(write_csv(plan.out / "sweep.csv", rows, COLUMNS))
    if "parquet" in formats:
        import pyarrow as pa

        files.append(write_parquet(plan.out / "sweep.parquet", pa.Table.from_pylist(rows)))
    manifest["seconds"] = time.perf_counter() - t0
    if "html" in formats:
        files.append(
            write_html(plan.out / "report.html", build_report(plan, rows, pooled_rows(plan, results), manifest))
        )
    manifest["files"] = [relative_path(f, plan.out) for f in files] + ["replays/", "tasks/"]
    manifest["journals"] = len(journals)
    manifest["rows"] = len(rows)
    write_json_atomic(plan.out / "sweep.json", manifest)
    return manifest
