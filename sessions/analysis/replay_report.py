"""What-if replay's results: ``replay_session`` replays a session (``replay``: ``replay_inputs``,
``replay_records``) and writes the results to a new folder (never the session folder) in the export
formats, with ``replay.json`` (what was replayed, with which model), ``comparison.csv`` (recorded vs
replayed outcome per trial and threshold), the replayed journal and the what-if table
(``whatif_rows``: the replayed accuracy per threshold beside the recorded one).
"""

from __future__ import annotations

import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from perception.errors import BadInputError, ConfigError
from perception.decision import check_threshold
from recorder.folder import JOURNAL
from recorder.journal import TrialJournal

from .agreement import replay_agreement, session_agreement
from .replay import configured_model, replay_inputs, replay_records, sensation_for
from .reports.formats import EXPORT_FORMATS
from .reports.session_loader import load_session
from .reports.stats import summarise, wilson_interval
from .reports.tables import contacts_table, trials_table
from .reports.writers import relative_path, write_csv, write_json, write_parquet
from .summary_report import write_outputs

WHATIF_COLUMNS = [
    "threshold",
    "trials",
    "recorded_thresholds",
    "recorded_accuracy",
    "recorded_forced",
    "replayed_accuracy",
    "ci_low",
    "ci_high",
    "replayed_forced",
    "difference",
]


def whatif_rows(records: list[dict], recorded_decisions: bool = True) -> list[dict]:
    """Per replayed threshold: the replayed accuracy (Wilson CI) beside the recorded accuracy of the
    same instructed trials, and the difference (a fraction; shown in percentage points).
    ``recorded_decisions`` False (a collection session): no recorded accuracy, no difference."""
    rows = []
    for th in sorted({float(r["threshold"]) for r in records}):
        sel = [r for r in records if float(r["threshold"]) == th and r.get("instructed") is not None]
        n = len(sel)
        replayed = sum(1 for r in sel if not r["forced"] and r["decided"] == r["instructed"])
        recorded = sum(1 for r in sel if not r["recorded_forced"] and r["recorded_decided"] == r["instructed"])
        lo, hi = wilson_interval(replayed, n)
        rec_acc = recorded / n if n and recorded_decisions else None
        rep_acc = replayed / n if n else None
        rows.append(
            {
                "threshold": th,
                "trials": n,
                "recorded_thresholds": ", ".join(
                    f"{t:g}" for t in sorted({float(r["recorded_threshold"]) for r in sel})
                )
                if recorded_decisions
                else "collected: none decided",
                "recorded_accuracy": rec_acc,
                "recorded_forced": sum(bool(r["recorded_forced"]) for r in sel),
                "replayed_accuracy": rep_acc,
                "ci_low": lo if n else None,
                "ci_high": hi if n else None,
                "replayed_forced": sum(bool(r["forced"]) for r in sel),
                "difference": None if not n or rec_acc is None else rep_acc - rec_acc,
            }
        )
    return rows


def default_out(session_dir: Path) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = session_dir.with_name(f"{session_dir.name}-replay-{stamp}")
    p, n = base, 1
    while p.exists():
        n += 1
        p = base.with_name(f"{base.name}-{n}")
    return p


def replay_session(
    session_dir: str | Path,
    thresholds: list[float] | None = None,
    model_path: str | Path | None = None,
    features: tuple[str, ...] | None = None,
    out: str | Path | None = None,
    formats=None,
    sensation=None,
    adapt: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Replay a session and write the results; returns the ``replay.json`` manifest.

    Args:
        thresholds: belief thresholds to replay at (default: each trial's recorded threshold).
        model_path: another model file (default: the session's model).
        features: a feature subset (marginal of the model), e.g. ``("pressure",)``.
        out: a new folder for the results (default ``<session>-replay-<UTC time>`` beside it).
        sensation: other ``SensationParams`` (default: the session's recorded settings).
        adapt: ``{"mode", "min_confidence", "strength"}`` as ``replay --adapt`` / ``--adapt-confidence``
            / ``--adapt-strength``: learn the participant trial by trial with these settings (mode
            ``off``: the fixed model). None: as recorded (an adapted session adapts as it did live,
            unless ``model_path`` replaces its model).
    """
    t0 = time.perf_counter()
    s = load_session(session_dir)
    if not s.trials:
        raise BadInputError(f"{s.path}: the journal holds no completed trial to replay")
    out_dir = Path(out).resolve() if out is not None else default_out(s.path.resolve())
    src = s.path.resolve()
    if out_dir == src or src in out_dir.parents:
        raise ConfigError(f"replay results must go outside the session folder {src}")
    if out_dir.exists() and any(out_dir.iterdir()):
        raise ConfigError(f"{out_dir} already exists and is not empty; replay writes to a new folder")
    for th in thresholds or []:
        check_threshold(th)
    model, model_info = configured_model(s, model_path, features)
    inputs = replay_inputs(s, sensation)
    records, runs, adapt_meta = replay_records(inputs, model, thresholds, adapt, own_model=model_path is None)
    emitted, n_frames, n_bad = inputs.emitted, inputs.frames, inputs.bad_frames
    max_contacts, mapping, sid = inputs.max_contacts, inputs.mapping, f"{s.session_id}-replay"
    formats = tuple(formats or EXPORT_FORMATS)
    same = [r for r in records if r["threshold"] == r["recorded_threshold"]]
    reproduced = sum(
        r["decided"] == r["recorded_decided"]
        and r["forced"] == r["recorded_forced"]
        and r["contacts_used"] == r["recorded_contacts_used"]
        for r in same
    )
    manifest: dict[str, Any] = {
        # paths relative to replay.json's own folder (never absolute: docs/RELIABILITY.md)
        "replay_of": relative_path(src, out_dir),
        "session_id": s.session_id,
        "status": s.status,
        "participant": s.participant,
        "out": out_dir.name,
        "thresholds": runs if runs != [None] else "recorded",
        "model": {**model_info, "features": list(model.features)},
        "max_contacts": max_contacts,
        "emotion_mapping": mapping,
        "sensation": sensation_for(s, sensation).params.to_dict(),
        "frames": n_frames,
        "bad_frames": n_bad,
        "contacts_segmented": len(emitted),
        "trials": len(s.trials),
        "replayed_trials": len(records),
        "adaptation": adapt_meta,
        "at_recorded_threshold": {"trials": len(same), "same_outcome": reproduced},
        "kind": s.kind,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    ended: dict[str, dict[str, int]] = {}
    for r in records:
        ended.setdefault(f"{r['threshold']:g}", {}).setdefault(r["ended_by"], 0)
        ended[f"{r['threshold']:g}"][r["ended_by"]] += 1
    manifest["ended_by"] = ended
    notes = list(s.notes)
    for th, counts in ended.items():
        if counts.get("evidence_exhausted"):
            notes.append(
                f"replay at {th}: {counts['evidence_exhausted']} trial(s) ran out of recorded contacts "
                "before crossing the threshold (the live trial would have needed more touches); they "
                "count as undecided"
            )
        if counts.get("ran_out_of_recording"):
            notes.append(
                f"replay at {th}: {counts['ran_out_of_recording']} trial(s) ran out of recording: their whole "
                "labelled window ended before the threshold was crossed; they count as undecided"
            )
    info = {
        "session_id": sid,
        "path": relative_path(src, out_dir),
        "participant": s.participant,
        "status": s.status,
        "complete": s.complete,
        "trials_in_journal": len(s.trials),
        "notes": notes,
        "replay": True,
    }
    summary = summarise(records)
    manifest["accuracy"] = whatif_rows(records, recorded_decisions=not s.collection)
    labelled = None if s.collection else session_agreement(s.path, s.trials, s.reader)
    if labelled is not None:  # a labelled free session: its decisions, recorded and replayed, against its labels
        manifest["agreement"] = replay_agreement(labelled, records)
    note = (
        "recorded: the same trials as the session recorded them (each at its own recorded threshold); "
        "replayed: perception run again over their raw frames at this threshold; forced trials count as "
        "incorrect in both; the difference is in percentage points"
    )
    if s.collection:
        note = (
            "a collection session decided nothing: each collected touch (its labelled window) replayed as a "
            "trial at this threshold, forced (undecided) trials counted as incorrect"
        )
    files = write_outputs(
        out_dir,
        f"Replay of session {s.session_id}",
        summary,
        records,
        [info],
        formats,
        model,
        first=[
            (
                "What-if vs recorded",
                "Accuracy per threshold: replayed beside recorded",
                manifest["accuracy"],
                WHATIF_COLUMNS,
                note,
            )
        ],
    )
    comparison = [
        {
            k: r[k]
            for k in (
                "trial",
                "threshold",
                "instructed",
                "recorded_threshold",
                "recorded_decided",
                "recorded_forced",
                "recorded_contacts_used",
                "decided",
                "forced",
                "ended_by",
                "contacts_used",
                "contacts_available",
                "confidence",
            )
        }
        | {
            "changed": None
            if s.collection  # nothing was decided to change
            else r["decided"] != r["recorded_decided"] or r["forced"] != r["recorded_forced"]
        }
        for r in records
    ]
    files.append(str(write_csv(out_dir / "comparison.csv", comparison)))
    journal = TrialJournal(out_dir / JOURNAL)  # the live session's journal writer
    try:
        for r in records:
            journal.append(r)
    finally:
        journal.close()
    files.append(str(out_dir / JOURNAL))
    if "parquet" in formats:
        files.append(str(write_parquet(out_dir / "trials.parquet", trials_table(records, s.status))))
        files.append(str(write_parquet(out_dir / "contacts.parquet", contacts_table(records))))
    manifest["files"] = [relative_path(f, out_dir) for f in files]
    manifest["seconds"] = time.perf_counter() - t0
    write_json(out_dir / "replay.json", manifest)
    return manifest
