"""The study folder convention (docs/STUDY.md): what is where, validated, and where a new session goes.

A study folder follows the BIDS conventions where they fit::

    study/
      dataset_description.json     BIDS: Name, BIDSVersion, DatasetType, GeneratedBy
      participants.tsv             BIDS: participant_id (sub-<label>), group, counterbalance_index, ...
      participants.json            BIDS sidecar: what the participants.tsv columns mean
      study.json                   the protocol (thresholds, touches, trials, order) and its order plan
      sub-P01/ses-01/              a session folder (session.json, trials.jsonl, session.rrd, ...)
      sub-P01/ses-02/              ...
      derivatives/                 BIDS: what tools derive (never read as sessions)
      derivatives/touch-emotion/   this tool's derivatives, a BIDS derivative dataset (its own description)
      README.md                    BIDS: the dataset's README (a stub for the lab to fill)
      .bidsignore                  our own files, which are not BIDS data types, for the BIDS validator

A plain folder holding session folders (at any depth, e.g. ``recordings/``) is a *flat* study:
every session found is in it, its participant taken from the session's metadata; it has no
protocol of its own. Every problem is one ``StudyError`` line naming the file and the entry.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.errors import ConfigError, StudyError
from perception.jsonfile import check_file_header
from recorder.folder import SESSION_JSON  # the recorder names the session files
from sessions.session.protocol import Protocol, balanced_latin_square
from sessions.session.study_participants import (
    PARTICIPANTS_TSV,
    SUB,
    Participant,
    merge_participants,
    participant_entry,
    read_participants_tsv,
)

STUDY_JSON = "study.json"
DESCRIPTION_JSON = "dataset_description.json"
FORMAT = "touch-emotion-study"
VERSION = 1
BIDS_VERSION = "1.9.0"
_SES = re.compile(r"^ses-([A-Za-z0-9]+)$")
#: Protocol fields a study fixes per session, not in study.json.
_PER_SESSION = ("seed", "participant_index")
#: The one order plan: each new participant gets the next counterbalancing index.
ORDER_RULE = "next-index"


@dataclass(frozen=True)
class SessionEntry:
    """A session folder of the study.

    Attributes:
        path: the session folder (holds session.json).
        participant: the participant label (from ``sub-<label>``, else the session's metadata).
        session: the BIDS session label (``01`` of ``ses-01``), or None in a flat study.
        session_id: the recorder's session id (also the Rerun recording id, the catalog segment id).
        metadata: session.json.
    """

    path: Path
    participant: str | None
    session: str | None
    session_id: str
    metadata: dict[str, Any]

    def rrd_files(self) -> list[Path]:
        """``session.rrd`` then its continuation segments ``session.resume-<n>.rrd``, in order."""
        files = [self.path / "session.rrd"] if (self.path / "session.rrd").is_file() else []
        cont = [
            (int(m.group(1)), p)
            for p in self.path.glob("session.resume-*.rrd")
            if (m := re.fullmatch(r"session\.resume-(\d+)\.rrd", p.name))
        ]
        return files + [p for _, p in sorted(cont)]


@dataclass(frozen=True)
class Study:
    """A study folder, read and validated (``load_study``).

    Attributes:
        root: the study folder.
        layout: ``"bids"`` (has study.json) or ``"flat"`` (a folder of session folders).
        name: the study's name.
        protocol: the protocol fields of study.json (``sessions.session.protocol.Protocol`` without seed and
            participant index), or None for a flat study.
        participants: participants.tsv rows and study.json's planned participants, by label.
        sessions: every session folder, in path order.
    """

    root: Path
    layout: str
    name: str
    protocol: dict[str, Any] | None
    participants: dict[str, Participant]
    sessions: tuple[SessionEntry, ...]

    def participant_of(self, entry: SessionEntry) -> Participant | None:
        return self.participants.get(entry.participant) if entry.participant else None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise StudyError.at(str(path), exc.strerror or str(exc)) from None
    except ValueError as exc:
        raise StudyError.at(str(path), f"not valid JSON ({exc})") from None


def check_protocol(protocol: Any, where: str) -> dict[str, Any]:
    """The study's protocol fields, validated by ``Protocol`` itself (one line on error)."""
    if not isinstance(protocol, dict):
        raise StudyError.at(
            where, f"protocol must be an object (thresholds, touches, trials_per_touch, order, ...), not {protocol!r}"
        )
    fixed = [k for k in _PER_SESSION if k in protocol]
    if fixed:
        raise StudyError.at(
            where,
            f"{fixed[0]!r} is set per session by the study (seed drawn and recorded, index from "
            "participants.tsv); remove it",
        )
    known = set(Protocol.__dataclass_fields__)
    unknown = sorted(set(protocol) - known)
    if unknown:
        raise StudyError.at(
            where, f"unknown protocol field {unknown[0]!r} (known: {', '.join(sorted(known - set(_PER_SESSION)))})"
        )
    try:
        p = Protocol(**{**protocol, "seed": 0})
    except ConfigError as exc:
        raise StudyError.at(where, str(exc)) from None
    except TypeError as exc:
        raise StudyError.at(where, f"invalid protocol: {exc}") from None
    out = p.to_dict()
    for k in _PER_SESSION:
        out.pop(k)
    return out


def counterbalancing_cycle(protocol: dict[str, Any]) -> int:
    """Participants in a full counterbalancing cycle (``sessions.session.protocol``: Latin-square rows x thresholds)."""
    if protocol.get("order") != "counterbalanced":
        return 1
    return len(balanced_latin_square(len(protocol["touches"]))) * len(protocol["thresholds"])


def read_study_json(root: Path) -> tuple[str, dict[str, Any], list[Participant]]:
    """study.json: (name, protocol, planned participants), validated."""
    path = root / STUDY_JSON
    doc = _read_json(path)
    where = STUDY_JSON
    check_file_header(doc, FORMAT, VERSION, "study file", lambda msg: StudyError.at(where, msg))
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        raise StudyError.at(where, "name must be a non-empty text")
    protocol = check_protocol(doc.get("protocol"), f"{where}: protocol")
    plan = doc.get("order_plan", {"rule": ORDER_RULE})
    if not isinstance(plan, dict) or plan.get("rule") != ORDER_RULE:
        raise StudyError.at(
            where,
            f'order_plan must be {{"rule": "{ORDER_RULE}"}} (each new participant gets the next '
            f"counterbalancing index), not {plan!r}",
        )
    planned = doc.get("participants", [])
    if not isinstance(planned, list):
        raise StudyError.at(where, "participants must be a list of {participant_id, group, counterbalance_index}")
    people, seen = [], set()
    for i, entry in enumerate(planned):
        p = participant_entry(entry, f"{where}: participants[{i}]")
        if p.label in seen:
            raise StudyError.at(f"{where}: participants[{i}]", f"{p.participant_id} is listed twice")
        seen.add(p.label)
        people.append(p)
    return name.strip(), protocol, people


def _skip_dir(d: Path) -> bool:
    return d.name.startswith(".") or d.name == "derivatives" or d.name.endswith("-export")


def find_session_dirs(root: Path) -> list[Path]:
    """Every folder under ``root`` holding a session.json (not under ``derivatives/`` or hidden folders)."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not _skip_dir(Path(dirpath) / d))
        if SESSION_JSON in filenames and Path(dirpath) != root:
            found.append(Path(dirpath))
            dirnames[:] = []  # a session folder holds no sessions
    return found


def _session_entry(root: Path, d: Path, bids: bool) -> SessionEntry:
    rel = d.relative_to(root)
    where = f"{rel}/{SESSION_JSON}"
    meta = _read_json(d / SESSION_JSON)
    if not isinstance(meta, dict):
        raise StudyError.at(where, "must be a JSON object")
    pseudonym = meta.get("participant")  # what run / resume write (analysis also knows other tools' keys)
    pseudonym = str(pseudonym) if pseudonym else None
    label, ses = pseudonym, None
    parts = rel.parts
    if bids and len(parts) == 2 and SUB.match(parts[0]) and _SES.match(parts[1]):
        label, ses = SUB.match(parts[0]).group(1), _SES.match(parts[1]).group(1)
        if pseudonym is not None and pseudonym != label:
            raise StudyError.at(where, f"holds a session of participant {pseudonym!r}, not of {parts[0]}")
    elif bids and parts and SUB.match(parts[0]):
        raise StudyError.at(str(rel), "a session folder under sub-<label>/ must be sub-<label>/ses-<label>/")
    return SessionEntry(
        path=d, participant=label, session=ses, session_id=str(meta.get("session_id") or d.name), metadata=meta
    )


def load_study(root: str | Path) -> Study:
    """Read and validate a study folder (BIDS-style with study.json, or a flat folder of sessions)."""
    root = Path(root)
    if not root.exists():
        raise StudyError(f"no such study folder: {root}")
    if not root.is_dir():
        raise StudyError(f"not a study folder (a file, not a directory): {root}")
    root = root.resolve()
    bids = (root / STUDY_JSON).is_file()
    if bids:
        name, protocol, planned = read_study_json(root)
        if not (root / DESCRIPTION_JSON).is_file():
            raise StudyError.at(
                DESCRIPTION_JSON, "missing (BIDS: every dataset has one; `touch-emotion study init` writes it)"
            )
        desc = _read_json(root / DESCRIPTION_JSON)
        if not isinstance(desc, dict) or not isinstance(desc.get("Name"), str):
            raise StudyError.at(DESCRIPTION_JSON, "must be a JSON object with a Name")
        enrolled = read_participants_tsv(root / PARTICIPANTS_TSV) if (root / PARTICIPANTS_TSV).is_file() else []
        people = merge_participants(planned, enrolled)
    else:
        name, protocol, people = root.name, None, {}
    entries = [_session_entry(root, d, bids) for d in find_session_dirs(root)]
    ids: dict[str, Path] = {}
    for e in entries:
        if e.session_id in ids:
            raise StudyError.at(
                str(e.path.relative_to(root)),
                f"session id {e.session_id} is also the id of {ids[e.session_id].relative_to(root)}; a copy?",
            )
        ids[e.session_id] = e.path
    if bids:
        for e in entries:
            if e.participant not in people:
                raise StudyError.at(
                    str(e.path.relative_to(root)), f"participant sub-{e.participant} is not in {PARTICIPANTS_TSV}"
                )
    else:
        people = {e.participant: Participant(e.participant) for e in entries if e.participant}
        if not entries:
            raise StudyError(
                f"{root} is neither a study folder ({STUDY_JSON}) nor a folder of session folders "
                f"(no {SESSION_JSON} below it)"
            )
    return Study(
        root=root,
        layout="bids" if bids else "flat",
        name=name,
        protocol=protocol,
        participants=people,
        sessions=tuple(entries),
    )
