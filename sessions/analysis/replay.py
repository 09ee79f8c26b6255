"""What-if replay: sensation + perception run again over a session's recorded raw frames.

The recorded trial boundaries and instructed touches are kept; the belief threshold(s), the touch
model and its features may change. Contacts are re-segmented from the raw frames with the same
sensation as the live run and assigned to trials the way the runner does (``sessions.runner``):
a contact counts for a trial when it ends inside the trial's recorded frame window
(``seq_start..seq_end``) and started at or after the trial start. Each trial then runs a fresh
``TrialBelief`` over its contacts, in order, up to the protocol's contact cap.

How a replayed trial ends (``ended_by``):
- ``decision``: the posterior crossed the threshold;
- ``cap``: it reached the contact cap, or the recorded trial was itself forced (so its window
  already ran to the cap) and the replay did not decide in it;
- ``evidence_exhausted``: the recorded trial ended early (a decision at the recorded threshold)
  and its contacts ran out before this threshold was crossed; the live trial would have needed
  touches that were never made. Counted as undecided (``forced``) in the statistics.

Results go to a new folder (never the session folder) in the export formats, with
``replay.json`` (what was replayed, with which model) and ``comparison.csv`` (recorded vs replayed
outcome per trial and threshold).
"""
from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import DEFAULT_MAX_CONTACTS_PER_TRIAL, FEATURE_SETS, SKIN_PART_SIZES, TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError, ModelFileError, TouchEmotionError

from .reports.source import SessionData, load_session, session_model


@dataclass
class EmittedContact:
    contact: Any  # perception.events.Contact
    seq: int  # sequence number of the frame whose update emitted it
    t: float  # source time of that frame


def parse_features(spec: str | list[str] | None) -> tuple[str, ...] | None:
    """``pressure``, ``duration``, ``both`` or a comma list (``pressure,duration``); None keeps the model's."""
    if not spec:
        return None
    items = [s.strip() for x in ([spec] if isinstance(spec, str) else spec) for s in x.split(",") if s.strip()]
    out: list[str] = []
    for it in items:
        if it in FEATURE_SETS:
            out += [f for f in FEATURE_SETS[it] if f not in out]
        else:
            raise ConfigError(f"unknown feature {it!r} (choose from pressure, duration, both)")
    return tuple(out)


def sensation_for(s: SessionData):
    from perception.sensation import Sensation, SensationParams

    src = s.metadata.get("source") or {}
    parts = tuple(src.get("parts") or ()) if isinstance(src, dict) else ()
    parts = tuple(p for p in parts if p in SKIN_PART_SIZES) or tuple(SKIN_PART_SIZES)
    params = s.metadata.get("sensation")
    if isinstance(params, dict):
        known = SensationParams.__dataclass_fields__
        return Sensation(parts, SensationParams(**{k: v for k, v in params.items() if k in known}))
    return Sensation(parts)


def segment_frames(s: SessionData) -> tuple[list[EmittedContact], int, int]:
    """Contacts from the recorded raw frames, with the frame that emitted each; and frame counts."""
    reader = s.reader
    if reader is None or not hasattr(reader, "frames"):
        raise BadInputError(f"{s.path}: no recorded raw frames to replay (session.mcap missing or unreadable)")
    sensation = sensation_for(s)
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
        raise BadInputError(f"{s.path}: cannot read the recorded frames after {n} frame(s) "
                            f"({type(exc).__name__}: {exc})") from None
    if n == 0:
        raise BadInputError(f"{s.path}: the recording holds no skin frames to replay")
    return out, n, bad


def contacts_for_trials(records: list[dict], emitted: list[EmittedContact]) -> list[list[EmittedContact]]:
    """Per trial record, the contacts the runner would have offered it (see the module docstring)."""
    seqs = np.array([e.seq for e in emitted], dtype=np.int64)
    order = np.argsort(seqs, kind="stable")
    sorted_seqs = seqs[order]
    out = []
    for r in records:
        lo = np.searchsorted(sorted_seqs, int(r["seq_start"]), side="left")
        hi = np.searchsorted(sorted_seqs, int(r["seq_end"]), side="right")
        t0 = float(r["t_start"])
        out.append([emitted[i] for i in sorted(order[lo:hi]) if emitted[i].contact.t_start >= t0])
    return out


def replay_trial(r: dict, contacts: list[EmittedContact], model, threshold: float, max_contacts: int) -> dict:
    """One recorded trial replayed at ``threshold``; a record in the journal format plus replay fields."""
    from perception.decision import TrialBelief

    belief = TrialBelief(threshold, max_contacts)
    order = [list(model.classes).index(c) for c in TOUCH_CLASSES]
    feats = tuple(model.features)
    used: list[EmittedContact] = []
    posteriors = []
    if contacts:
        X = np.vstack([e.contact.features(feats) for e in contacts])
        ll = np.asarray(model.log_likelihood(X))[:, order]
        for e, row in zip(contacts, ll):
            posteriors.append(np.asarray(belief.observe(row), dtype=np.float64))
            used.append(e)
            if belief.done:
                break
    if belief.decided:
        ended_by, decided = "decision", belief.decision
    elif belief.forced or r.get("forced"):
        ended_by, decided = "cap", None
    else:
        ended_by, decided = "evidence_exhausted", None
    forced = decided is None
    last_post = posteriors[-1] if posteriors else np.full(len(TOUCH_CLASSES), 1.0 / len(TOUCH_CLASSES))
    if decided is not None:
        t_end, seq_end = float(used[-1].contact.t_end), int(used[-1].seq)
    else:
        t_end, seq_end = float(r["t"]), int(r["seq_end"])
    instructed = r.get("instructed")
    return {
        "trial": int(r["trial"]), "segment": int(r.get("segment", 0)), "instructed": instructed,
        "decided": decided, "correct": (decided == instructed) if instructed is not None else None,
        "forced": forced, "ended_by": ended_by, "confidence": float(np.max(last_post)),
        "contacts_used": len(used), "contacts_available": len(contacts), "threshold": float(threshold),
        "t_start": float(r["t_start"]), "t": t_end, "seq_start": int(r["seq_start"]), "seq_end": seq_end,
        "posteriors": [p.tolist() for p in posteriors], "contacts": [e.contact.to_dict() for e in used],
        "participant": r.get("participant"),
        "recorded_threshold": float(r["threshold"]), "recorded_decided": r.get("decided"),
        "recorded_forced": bool(r.get("forced")), "recorded_contacts_used": int(r.get("contacts_used", 0)),
        "recorded_confidence": float(r.get("confidence", float("nan"))),
    }


def _emotions(records: list[dict], mapping: dict[str, str]) -> None:
    """The face after each trial: the decided touch's emotion, unchanged when undecided."""
    from face_renderer.expressions import NEUTRAL

    current: dict[int, str] = defaultdict(lambda: NEUTRAL)
    for r in records:
        key = 0  # one face per session; trials are in session order
        if r["decided"] is not None:
            current[key] = mapping.get(r["decided"], current[key])
        r["emotion"] = current[key]


def default_out(session_dir: Path) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = session_dir.with_name(f"{session_dir.name}-replay-{stamp}")
    p, n = base, 1
    while p.exists():
        n += 1
        p = base.with_name(f"{base.name}-{n}")
    return p


def replay_session(session_dir: str | Path, thresholds: list[float] | None = None, model_path: str | Path | None = None,
                   features: tuple[str, ...] | None = None, out: str | Path | None = None,
                   formats=None) -> dict[str, Any]:
    """Replay a session and write the results; returns the ``replay.json`` manifest.

    Args:
        thresholds: belief thresholds to replay at (default: each trial's recorded threshold).
        model_path: another model file (default: the session's model).
        features: a feature subset (marginal of the model), e.g. ``("pressure",)``.
        out: a new folder for the results (default ``<session>-replay-<UTC time>`` beside it).
    """
    from face_renderer.expressions import DEFAULT_TOUCH_TO_EMOTION

    from .export import FORMATS, write_outputs
    from .reports.stats import summarise
    from .reports.tables import contacts_table, trials_table
    from .reports.writers import write_csv, write_json, write_parquet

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
        if not 0.0 <= float(th) < 1.0:
            raise ConfigError(f"belief threshold must be in [0, 1), got {th}")
    model, model_info = session_model(s, model_path)
    if features:
        model = model.marginal(features)
    protocol = s.metadata.get("protocol") or {}
    max_contacts = int(protocol.get("max_contacts", DEFAULT_MAX_CONTACTS_PER_TRIAL)) if isinstance(protocol, dict) \
        else DEFAULT_MAX_CONTACTS_PER_TRIAL
    emitted, n_frames, n_bad = segment_frames(s)
    per_trial = contacts_for_trials(s.trials, emitted)
    mapping = dict(DEFAULT_TOUCH_TO_EMOTION)
    if isinstance(s.metadata.get("mapping"), dict):
        mapping.update(s.metadata["mapping"])
    sid = f"{s.session_id}-replay"
    records: list[dict] = []
    runs = [None] if not thresholds else [float(t) for t in thresholds]
    for th in runs:
        block = [replay_trial(r, c, model, float(r["threshold"]) if th is None else th, max_contacts)
                 for r, c in zip(s.trials, per_trial)]
        _emotions(block, mapping)
        for b in block:
            b["session_id"] = sid
        records += block
    formats = tuple(formats or FORMATS)
    same = [r for r in records if r["threshold"] == r["recorded_threshold"]]
    reproduced = sum(r["decided"] == r["recorded_decided"] and r["forced"] == r["recorded_forced"]
                     and r["contacts_used"] == r["recorded_contacts_used"] for r in same)
    manifest: dict[str, Any] = {
        "replay_of": str(src), "session_id": s.session_id, "status": s.status, "participant": s.participant,
        "out": str(out_dir), "thresholds": runs if thresholds else "recorded",
        "model": {**model_info, "features": list(model.features)}, "max_contacts": max_contacts,
        "frames": n_frames, "bad_frames": n_bad, "contacts_segmented": len(emitted),
        "trials": len(s.trials), "replayed_trials": len(records),
        "at_recorded_threshold": {"trials": len(same), "same_outcome": reproduced},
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
            notes.append(f"replay at {th}: {counts['evidence_exhausted']} trial(s) ran out of recorded contacts "
                         "before crossing the threshold (the live trial would have needed more touches); they "
                         "count as undecided")
    info = {"session_id": sid, "path": str(src), "participant": s.participant, "status": s.status,
            "complete": s.complete, "trials_in_journal": len(s.trials), "notes": notes,
            "replay": True}
    summary = summarise(records)
    files = write_outputs(out_dir, f"Replay of session {s.session_id}", summary, records, [info], formats, model)
    comparison = [{k: r[k] for k in ("trial", "threshold", "instructed", "recorded_threshold", "recorded_decided",
                                     "recorded_forced", "recorded_contacts_used", "decided", "forced", "ended_by",
                                     "contacts_used", "contacts_available", "confidence")}
                  | {"changed": r["decided"] != r["recorded_decided"] or r["forced"] != r["recorded_forced"]}
                  for r in records]
    files.append(str(write_csv(out_dir / "comparison.csv", comparison)))
    with open(out_dir / "trials.jsonl", "w", encoding="utf-8") as f:
        import json

        for r in records:
            f.write(json.dumps(r) + "\n")
    files.append(str(out_dir / "trials.jsonl"))
    if "parquet" in formats:
        files.append(str(write_parquet(out_dir / "trials.parquet", trials_table(records, s.status))))
        files.append(str(write_parquet(out_dir / "contacts.parquet", contacts_table(records))))
    manifest["files"] = files
    manifest["seconds"] = time.perf_counter() - t0
    write_json(out_dir / "replay.json", manifest)
    return manifest
