"""Where a report's numbers come from: the provenance block of every report and Parquet file.

One entry per session, from its ``session.json``: the kind of data (simulated participant,
replayed recording, live stream), seeds, the touch model file and its SHA-256, the sensation
settings, the software versions, the date, and the participant's pseudonym. A report on
simulated data says so at the top, before any comparison with the paper's real-robot figures.
"""

from __future__ import annotations

import datetime as _dt
import json
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from perception.version import package_version

if TYPE_CHECKING:  # annotations only: the writers do not need the provenance
    from .writers import Report

#: What each source kind of ``session.json["source"]["kind"]`` is, for a reader of the report.
SOURCE_KINDS = {
    "simulated": "simulated participant on the synthetic iCub skin",
    "recorded": "a recording replayed (recorded data)",
    "import": "an imported labelled recording (recorded data)",
    "dumper": "a yarpdatadumper recording replayed (recorded data)",
    "lsl": "live skin stream over LSL",
    "yarp": "live iCub skin over YARP",
}
SIMULATED, RECORDED, LIVE = "simulated", "recorded", "live"


def data_kind(metadata: dict[str, Any]) -> str:
    """``simulated``, ``recorded`` or ``live`` (the kind of the session's skin data)."""
    kind = str((metadata.get("source") or {}).get("kind") or "")
    if kind == "simulated":
        return SIMULATED
    if kind in ("lsl", "yarp"):
        return LIVE
    if kind:
        return RECORDED
    return "unknown"


def session_provenance(metadata: dict[str, Any], session_id: str | None = None) -> dict[str, Any]:
    """The provenance of one session (JSON-ready, human-readable values)."""
    src = metadata.get("source") or {}
    kind = str(src.get("kind") or "")
    seeds = metadata.get("seeds") or {}
    model = metadata.get("model") or {}
    model = model if isinstance(model, dict) else {"file": str(model)}
    software = metadata.get("software") or {}
    sensation = metadata.get("sensation")
    started = metadata.get("started")
    if not started and metadata.get("t_start_wall"):
        started = _dt.datetime.fromtimestamp(float(metadata["t_start_wall"]), _dt.timezone.utc).isoformat(
            timespec="seconds"
        )
    source = SOURCE_KINDS.get(kind, kind or "not recorded")
    if kind == "simulated":
        extra = [
            f"wrong rate {src['wrong_rate']:g}" if isinstance(src.get("wrong_rate"), (int, float)) else "",
            f"paced at {float(src.get('rate_hz') or 50):g} Hz" if src.get("realtime") else "run as fast as possible",
        ]
        source += " (" + ", ".join(x for x in extra if x) + ")"
    elif src.get("path") or src.get("name") or src.get("ports"):
        source += f": {src.get('path') or src.get('name') or src.get('ports')}"
    return {
        "session": session_id or metadata.get("session_id"),
        "data": data_kind(metadata),
        "source": source,
        "seed": seeds.get("session", (metadata.get("protocol") or {}).get("seed")),
        "participant seed": seeds.get("participant", src.get("participant_seed")),
        "pseudonym": metadata.get("participant") or metadata.get("pseudonym"),
        "model file": model.get("file"),
        "model SHA-256": model.get("sha256"),
        "sensation settings": json.dumps(sensation, sort_keys=True)
        if sensation
        else "not recorded in session.json (this version's defaults)",
        "recorded with": ", ".join(f"{k} {v}" for k, v in software.items() if k != "platform") or "not recorded",
        "recorded on": started,
    }


def report_provenance(sessions_metadata: Sequence[tuple[str, dict[str, Any]]]) -> dict[str, Any]:
    """The provenance of a report over ``(session_id, metadata)`` pairs, plus the export itself."""
    entries = [session_provenance(m, sid) for sid, m in sessions_metadata]
    return {
        "data": sorted({e["data"] for e in entries}),
        "sessions": entries,
        "exported with": f"touch-emotion {package_version()}",
        "exported on": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def simulated_warning(prov: dict[str, Any]) -> str | None:
    """The sentence a report on simulated data starts with (None for real data only)."""
    kinds = set(prov["data"])
    if SIMULATED not in kinds:
        return None
    if kinds == {SIMULATED}:
        return (
            "SIMULATED DATA: every trial below comes from a simulated participant on the synthetic iCub "
            "skin, not from people on a robot. The paper's figures it is compared with are from real "
            "participants on the real iCub."
        )
    return (
        "PARTLY SIMULATED DATA: some sessions below come from a simulated participant (see Provenance); "
        "the paper's figures are from real participants on the real iCub."
    )


def provenance_of(sessions: Sequence[dict]) -> dict[str, Any]:
    """``report_provenance`` of a report's session blocks (``summary_report.session_info``)."""
    return report_provenance([(s["session_id"], s) for s in sessions])


def add_provenance(rep: Report, prov: dict[str, Any]) -> None:
    """The provenance block: what the data are, where they come from, which software made them."""
    warning = simulated_warning(prov)
    if warning:
        rep.warn(warning)
    rep.heading("Provenance: where these data come from")
    entries = prov["sessions"]
    fields = [k for k in entries[0] if k != "session"] if entries else []
    if len(entries) == 1:  # one session: field / value
        rows = [{"field": k, "value": entries[0][k]} for k in fields]
        rows.append({"field": "exported", "value": f"{prov['exported with']} on {prov['exported on']}"})
        rep.table("Provenance of the session", rows, ["field", "value"], raw_headers=True)
    else:
        rep.table(
            "Provenance (one row per session)",
            entries,
            ["session"] + fields,
            raw_headers=True,
            note=f"exported with {prov['exported with']} on {prov['exported on']}",
        )
