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

import csv
import fcntl
import io
import json
import os
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception.errors import ConfigError
from perception.jsonfile import check_file_header, write_atomic  # study files are records: fsynced
from recorder.folder import SESSION_JSON  # the recorder names the session files

STUDY_JSON = "study.json"
DESCRIPTION_JSON = "dataset_description.json"
PARTICIPANTS_TSV = "participants.tsv"
PARTICIPANTS_JSON = "participants.json"
FORMAT = "touch-emotion-study"
VERSION = 1
BIDS_VERSION = "1.9.0"
#: participants.tsv columns this tool reads and writes (others are kept as they are).
PARTICIPANT_COLUMNS = ("participant_id", "group", "counterbalance_index")
#: BIDS labels are alphanumeric (no '-' or '_', which separate entities in BIDS names).
_LABEL = re.compile(r"^[A-Za-z0-9]+$")
_SUB = re.compile(r"^sub-([A-Za-z0-9]+)$")
_SES = re.compile(r"^ses-([A-Za-z0-9]+)$")
#: Protocol fields a study fixes per session, not in study.json.
_PER_SESSION = ("seed", "participant_index")
#: The one order plan: each new participant gets the next counterbalancing index.
ORDER_RULE = "next-index"
NA = "n/a"  # BIDS: a missing value


class StudyError(ConfigError):
    """A study folder that is not valid; the message is one line naming the file and the entry."""


@dataclass(frozen=True)
class Participant:
    """One row of participants.tsv (or one planned entry of study.json).

    Attributes:
        label: the BIDS label, which is the session's participant pseudonym (``P01``).
        group: group / condition, or None.
        counterbalance_index: the participant's row in the counterbalancing plan (0-based), or None.
        extra: other participants.tsv columns, as written.
    """

    label: str
    group: str | None = None
    counterbalance_index: int | None = None
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def participant_id(self) -> str:
        return f"sub-{self.label}"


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
        cont = [(int(m.group(1)), p) for p in self.path.glob("session.resume-*.rrd")
                if (m := re.fullmatch(r"session\.resume-(\d+)\.rrd", p.name))]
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


def _err(where: str, message: str) -> StudyError:
    return StudyError(f"{where}: {message}")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise _err(str(path), exc.strerror or str(exc)) from None
    except ValueError as exc:
        raise _err(str(path), f"not valid JSON ({exc})") from None


def _label(value: Any, where: str) -> str:
    """``sub-P01`` (or ``P01``) -> ``P01``; anything else is one error line."""
    if not isinstance(value, str) or not value.strip():
        raise _err(where, f"participant_id must be a text like sub-P01, not {value!r}")
    v = value.strip()
    m = _SUB.match(v)
    if m:
        return m.group(1)
    raise _err(where, f"participant_id {v!r} is not sub-<label> with an alphanumeric label (BIDS), e.g. sub-P01")


def _index(value: Any, where: str) -> int | None:
    if value is None or value == NA or value == "":
        return None
    if isinstance(value, bool):
        raise _err(where, f"counterbalance_index must be a non-negative integer, not {value!r}")
    try:
        i = int(value) if isinstance(value, (int, str)) else None
    except ValueError:
        i = None
    if i is None or i < 0 or (isinstance(value, str) and value.strip() != str(i)):
        raise _err(where, f"counterbalance_index must be a non-negative integer, not {value!r}")
    return i


def _group(value: Any, where: str) -> str | None:
    if value is None or value == NA or value == "":
        return None
    if not isinstance(value, str) or any(c in value for c in "\t\n\r"):
        raise _err(where, f"group must be a text without tabs or newlines, not {value!r}")
    return value


def _participant(entry: Any, where: str) -> Participant:
    if not isinstance(entry, dict):
        raise _err(where, f"a participant entry must be an object with participant_id, not {entry!r}")
    unknown = sorted(set(entry) - set(PARTICIPANT_COLUMNS))
    if unknown:
        raise _err(where, f"unknown key {unknown[0]!r} (known: {', '.join(PARTICIPANT_COLUMNS)})")
    return Participant(_label(entry.get("participant_id"), where), _group(entry.get("group"), where),
                       _index(entry.get("counterbalance_index"), where))


def check_protocol(protocol: Any, where: str) -> dict[str, Any]:
    """The study's protocol fields, validated by ``Protocol`` itself (one line on error)."""
    from sessions.session.protocol import Protocol

    if not isinstance(protocol, dict):
        raise _err(where, f"protocol must be an object (thresholds, touches, trials_per_touch, order, ...), not {protocol!r}")
    fixed = [k for k in _PER_SESSION if k in protocol]
    if fixed:
        raise _err(where, f"{fixed[0]!r} is set per session by the study (seed drawn and recorded, index from "
                          "participants.tsv); remove it")
    known = set(Protocol.__dataclass_fields__)
    unknown = sorted(set(protocol) - known)
    if unknown:
        raise _err(where, f"unknown protocol field {unknown[0]!r} (known: {', '.join(sorted(known - set(_PER_SESSION)))})")
    try:
        p = Protocol(**{**protocol, "seed": 0})
    except ConfigError as exc:
        raise _err(where, str(exc)) from None
    except TypeError as exc:
        raise _err(where, f"invalid protocol: {exc}") from None
    out = p.to_dict()
    for k in _PER_SESSION:
        out.pop(k)
    return out


def counterbalancing_cycle(protocol: dict[str, Any]) -> int:
    """Participants in a full counterbalancing cycle (``sessions.session.protocol``: Latin-square rows x thresholds)."""
    from sessions.session.protocol import balanced_latin_square

    if protocol.get("order") != "counterbalanced":
        return 1
    return len(balanced_latin_square(len(protocol["touches"]))) * len(protocol["thresholds"])


def read_study_json(root: Path) -> tuple[str, dict[str, Any], list[Participant]]:
    """study.json: (name, protocol, planned participants), validated."""
    path = root / STUDY_JSON
    doc = _read_json(path)
    where = STUDY_JSON
    check_file_header(doc, FORMAT, VERSION, "study file", lambda msg: _err(where, msg))
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _err(where, "name must be a non-empty text")
    protocol = check_protocol(doc.get("protocol"), f"{where}: protocol")
    plan = doc.get("order_plan", {"rule": ORDER_RULE})
    if not isinstance(plan, dict) or plan.get("rule") != ORDER_RULE:
        raise _err(where, f"order_plan must be {{\"rule\": \"{ORDER_RULE}\"}} (each new participant gets the next "
                          f"counterbalancing index), not {plan!r}")
    planned = doc.get("participants", [])
    if not isinstance(planned, list):
        raise _err(where, "participants must be a list of {participant_id, group, counterbalance_index}")
    people, seen = [], set()
    for i, entry in enumerate(planned):
        p = _participant(entry, f"{where}: participants[{i}]")
        if p.label in seen:
            raise _err(f"{where}: participants[{i}]", f"{p.participant_id} is listed twice")
        seen.add(p.label)
        people.append(p)
    return name.strip(), protocol, people


def read_participants_tsv(path: Path) -> list[Participant]:
    """participants.tsv rows (BIDS: tab-separated, header first, ``n/a`` for a missing value)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise _err(str(path), exc.strerror or str(exc)) from None
    except UnicodeDecodeError as exc:  # BIDS text files are UTF-8 (a spreadsheet's Latin-1 export is not)
        raise _err(str(path), f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
                              "save it as UTF-8") from None
    rows = list(csv.reader(io.StringIO(text), delimiter="\t"))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows or rows[0][:1] != ["participant_id"]:
        raise _err(PARTICIPANTS_TSV, "the first column of the header must be participant_id (tab-separated)")
    header = [h.strip() for h in rows[0]]
    out, seen = [], set()
    for n, r in enumerate(rows[1:], start=2):
        where = f"{PARTICIPANTS_TSV} line {n}"
        if len(r) != len(header):
            raise _err(where, f"{len(r)} tab-separated values for {len(header)} columns")
        d = dict(zip(header, (c.strip() for c in r)))
        p = Participant(_label(d["participant_id"], where), _group(d.get("group"), where),
                        _index(d.get("counterbalance_index"), where),
                        {k: v for k, v in d.items() if k not in PARTICIPANT_COLUMNS})
        if p.label in seen:
            raise _err(where, f"{p.participant_id} is listed twice")
        seen.add(p.label)
        out.append(p)
    return out


def _merge(planned: list[Participant], enrolled: list[Participant]) -> dict[str, Participant]:
    out = {p.label: p for p in planned}
    for p in enrolled:
        q = out.get(p.label)
        if q is not None:
            for attr in ("group", "counterbalance_index"):
                if getattr(q, attr) is not None and getattr(p, attr) is not None and getattr(q, attr) != getattr(p, attr):
                    raise _err(PARTICIPANTS_TSV, f"{p.participant_id} has {attr} {getattr(p, attr)!r} but study.json "
                                                 f"plans {getattr(q, attr)!r}")
            p = Participant(p.label, p.group if p.group is not None else q.group,
                            p.counterbalance_index if p.counterbalance_index is not None else q.counterbalance_index,
                            p.extra)
        out[p.label] = p
    return out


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
        raise _err(where, "must be a JSON object")
    pseudonym = meta.get("participant")  # what run / resume write (analysis also knows other tools' keys)
    pseudonym = str(pseudonym) if pseudonym else None
    label, ses = pseudonym, None
    parts = rel.parts
    if bids and len(parts) == 2 and _SUB.match(parts[0]) and _SES.match(parts[1]):
        label, ses = _SUB.match(parts[0]).group(1), _SES.match(parts[1]).group(1)
        if pseudonym is not None and pseudonym != label:
            raise _err(where, f"holds a session of participant {pseudonym!r}, not of {parts[0]}")
    elif bids and parts and _SUB.match(parts[0]):
        raise _err(str(rel), "a session folder under sub-<label>/ must be sub-<label>/ses-<label>/")
    return SessionEntry(path=d, participant=label, session=ses,
                        session_id=str(meta.get("session_id") or d.name), metadata=meta)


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
            raise _err(DESCRIPTION_JSON, "missing (BIDS: every dataset has one; `touch-emotion study init` writes it)")
        desc = _read_json(root / DESCRIPTION_JSON)
        if not isinstance(desc, dict) or not isinstance(desc.get("Name"), str):
            raise _err(DESCRIPTION_JSON, "must be a JSON object with a Name")
        enrolled = read_participants_tsv(root / PARTICIPANTS_TSV) if (root / PARTICIPANTS_TSV).is_file() else []
        people = _merge(planned, enrolled)
    else:
        name, protocol, people = root.name, None, {}
    entries = [_session_entry(root, d, bids) for d in find_session_dirs(root)]
    ids: dict[str, Path] = {}
    for e in entries:
        if e.session_id in ids:
            raise _err(str(e.path.relative_to(root)), f"session id {e.session_id} is also the id of "
                                                      f"{ids[e.session_id].relative_to(root)}; a copy?")
        ids[e.session_id] = e.path
    if bids:
        for e in entries:
            if e.participant not in people:
                raise _err(str(e.path.relative_to(root)), f"participant sub-{e.participant} is not in {PARTICIPANTS_TSV}")
    else:
        people = {e.participant: Participant(e.participant) for e in entries if e.participant}
        if not entries:
            raise StudyError(f"{root} is neither a study folder ({STUDY_JSON}) nor a folder of session folders "
                             f"(no {SESSION_JSON} below it)")
    return Study(root=root, layout="bids" if bids else "flat", name=name, protocol=protocol,
                 participants=people, sessions=tuple(entries))


# --- writing ---------------------------------------------------------------------------------------

BIDSIGNORE = ".bidsignore"
README = "README.md"
#: This tool's derivative dataset inside a study (``study summary`` writes its ``summary/`` there).
DERIVATIVES = Path("derivatives") / "touch-emotion"
#: Our own files, which are not BIDS data types: the study plan and each session folder's recording
#: (docs/recording.md). Named one by one, so BIDS data a lab adds beside them (``sub-*/ses-*/eeg/``)
#: is still validated.
BIDS_IGNORED = ("study.json", "sub-*/ses-*/session.json", "sub-*/ses-*/session*.rrd", "sub-*/ses-*/session*.mcap",
                "sub-*/ses-*/trials.jsonl", "sub-*/ses-*/participant_model.json", "sub-*/ses-*/*-export/")
#: What fills the placeholders the lab is asked to fill (the BIDS validator accepts them, with warnings).
TO_FILL = "TO FILL IN"


def _readme(name: str) -> str:
    return (f"# {name}\n\n"
            f"{TO_FILL}: what the study is, who ran it, how participants were recruited and consented.\n\n"
            "Recorded with touch-emotion (robot touch perception and emotion sessions, docs/STUDY.md):\n"
            "`sub-<label>/ses-<NN>/` holds one session folder each (session.json, trials.jsonl, session.rrd,\n"
            "session.mcap), listed in `.bidsignore` (not BIDS data types); `participants.tsv` lists the\n"
            "participants by pseudonym; `derivatives/touch-emotion/` holds what `touch-emotion study summary`\n"
            "derives.\n")


def write_derivatives_description(root: Path, name: str) -> Path:
    """``derivatives/touch-emotion/dataset_description.json`` (BIDS: a derivative dataset needs one,
    with ``GeneratedBy``), unless it exists; its ``.bidsignore`` keeps the summary's files out of
    the validator (they are no BIDS derivative type). Returns the folder."""
    from sessions.session.lifecycle import software_versions

    out = Path(root) / DERIVATIVES
    out.mkdir(parents=True, exist_ok=True)
    if not (out / DESCRIPTION_JSON).exists():
        write_atomic(out / DESCRIPTION_JSON, json.dumps({
            "Name": f"{name}: touch-emotion summaries", "BIDSVersion": BIDS_VERSION, "DatasetType": "derivative",
            "GeneratedBy": [{"Name": "touch-emotion", "Version": software_versions()["touch-emotion"],
                             "Description": "touch-emotion study summary: pooled and per-participant accuracy"}],
            "SourceDatasets": [{"URL": "../../"}]}, indent=2) + "\n")
    if not (out / BIDSIGNORE).exists():
        write_atomic(out / BIDSIGNORE, "# touch-emotion study summary's tables, plots and reports\nsummary\n")
    return out


def _write_bids_files(root: Path, name: str) -> None:
    """The BIDS files ``study init`` adds beside the study's own: ``.bidsignore``, the README stub and
    the derivative dataset's description (each only where it is absent)."""
    if not (root / BIDSIGNORE).exists():
        write_atomic(root / BIDSIGNORE, "# touch-emotion's own files (not BIDS data types; docs/STUDY.md)\n"
                      + "\n".join(BIDS_IGNORED) + "\n")
    if not (root / README).exists():
        write_atomic(root / README, _readme(name))
    write_derivatives_description(root, name)

def _tsv(people: list[Participant]) -> str:
    extra = list(dict.fromkeys(k for p in people for k in p.extra))
    lines = ["\t".join([*PARTICIPANT_COLUMNS, *extra])]
    for p in people:
        vals = [p.participant_id, p.group or NA, NA if p.counterbalance_index is None else str(p.counterbalance_index)]
        lines.append("\t".join(vals + [p.extra.get(k, NA) for k in extra]))
    return "\n".join(lines) + "\n"


def init_study(root: str | Path, name: str, protocol: dict[str, Any],
               participants: list[Participant] = ()) -> Path:
    """Write a new study folder: dataset_description.json, participants.tsv/.json, study.json.

    ``protocol``: ``Protocol`` fields (without seed and participant index). ``participants``: the
    planned participants (their counterbalancing index and group), written to both files.
    """
    from sessions.session.lifecycle import software_versions

    root = Path(root)
    if (root / STUDY_JSON).exists():
        raise StudyError(f"{root} already holds a study ({STUDY_JSON}); nothing written")
    if root.exists() and find_session_dirs(root):
        raise StudyError(f"{root} already holds session folders; make the study in a new folder")
    taken = [n for n in (DESCRIPTION_JSON, PARTICIPANTS_TSV, PARTICIPANTS_JSON) if (root / n).exists()]
    if taken:  # another dataset's files (BIDS): never overwritten
        raise StudyError(f"{root} already holds {', '.join(taken)} (another dataset?); nothing written; "
                         "make the study in a new folder")
    protocol = check_protocol(protocol, "protocol")
    labels = [p.label for p in participants]
    if len(set(labels)) != len(labels):
        raise StudyError("a participant is listed twice")
    root.mkdir(parents=True, exist_ok=True)
    doc = {"format": FORMAT, "version": VERSION, "name": name, "protocol": protocol,
           "order_plan": {"rule": ORDER_RULE, "cycle": counterbalancing_cycle(protocol)},
           "participants": [{"participant_id": p.participant_id, "group": p.group,
                             "counterbalance_index": p.counterbalance_index} for p in participants]}
    write_atomic(root / DESCRIPTION_JSON, json.dumps({
        "Name": name, "BIDSVersion": BIDS_VERSION, "DatasetType": "raw",
        "Authors": [f"{TO_FILL}: first author", f"{TO_FILL}: second author"],
        "License": f"{TO_FILL} (e.g. CC0 or PDDL; a LICENSE file may give the full text)",
        "GeneratedBy": [{"Name": "touch-emotion", "Version": software_versions()["touch-emotion"]}]}, indent=2) + "\n")
    write_atomic(root / PARTICIPANTS_JSON, json.dumps({
        "participant_id": {"Description": "sub-<pseudonym>: the session's participant pseudonym (never a name)"},
        "group": {"Description": "group or condition of the participant"},
        "counterbalance_index": {"Description": "row of the counterbalancing plan (sessions.session.protocol: balanced "
                                                "Latin square of touches, threshold order rotated), 0-based"}},
        indent=2) + "\n")
    write_atomic(root / PARTICIPANTS_TSV, _tsv(list(participants)))
    write_atomic(root / STUDY_JSON, json.dumps(doc, indent=2) + "\n")
    _write_bids_files(root, name)
    load_study(root)  # what was written reads back
    return root


@dataclass(frozen=True)
class Placement:
    """Where ``run --study`` files a session and what the study fixes for it.

    Attributes:
        session_dir: ``<study>/sub-<label>/ses-<NN>/``, created (claimed) under the study lock;
            ``release_placement`` takes it back if the session is refused before it begins.
        participant: the participant (enrolled in participants.tsv by ``place_session``).
        session: the session label (``01``).
        protocol: the study's protocol fields plus the participant's ``participant_index``.
        study: the block recorded in the session metadata (``metadata["study"]``).
    """

    session_dir: Path
    participant: Participant
    session: str
    protocol: dict[str, Any]
    study: dict[str, Any]
    enrolled: bool = False  # this placement added the participant to participants.tsv


@contextmanager
def _locked(root: Path):
    """One writer at a time places sessions in a study (two operators, one folder)."""
    with open(root / ".study.lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def place_session(root: str | Path, pseudonym: str, group: str | None = None) -> Placement:
    """Where the next session of ``pseudonym`` goes, enrolling a new participant with the next index.

    A participant already in participants.tsv (or planned in study.json) keeps their
    counterbalancing index and group; a new one gets the next index (one more than the largest
    used) and is appended to participants.tsv. The session label is the next ``ses-NN``.
    """
    study = load_study(root)
    if study.layout != "bids":
        raise StudyError(f"{study.root} has no {STUDY_JSON}; make one with `touch-emotion study init {study.root}`")
    if not _LABEL.match(pseudonym):
        raise StudyError(f"participant {pseudonym!r}: in a study the pseudonym is the BIDS label of sub-<label>, "
                         "letters and digits only (e.g. P07)")
    with _locked(study.root):
        study = load_study(study.root)  # again, under the lock
        p = study.participants.get(pseudonym)
        enrolled = read_participants_tsv(study.root / PARTICIPANTS_TSV) if (study.root / PARTICIPANTS_TSV).is_file() else []
        if p is not None and group is not None and p.group is not None and p.group != group:
            raise StudyError(f"sub-{pseudonym} is in group {p.group!r}, not {group!r} ({PARTICIPANTS_TSV})")
        enrolling = p is None or p.counterbalance_index is None or all(q.label != pseudonym for q in enrolled)
        if enrolling:
            used = [q.counterbalance_index for q in study.participants.values() if q.counterbalance_index is not None]
            index = p.counterbalance_index if p is not None and p.counterbalance_index is not None else \
                (max(used) + 1 if used else 0)
            p = Participant(pseudonym, group if group is not None else (p.group if p else None), index,
                            p.extra if p else {})
            rest = [q for q in enrolled if q.label != pseudonym]
            write_atomic(study.root / PARTICIPANTS_TSV, _tsv(rest + [p]))
        sub = study.root / p.participant_id
        taken = [int(m.group(1)) for d in (sub.iterdir() if sub.is_dir() else [])
                 if (m := re.fullmatch(r"ses-(\d+)", d.name))]
        ses = f"{max(taken, default=0) + 1:02d}"
        session_dir = sub / f"ses-{ses}"
        # claimed here, under the lock: two sessions of one participant started at once get
        # ses-01 and ses-02, not the same folder
        session_dir.mkdir(parents=True)
    protocol = {**study.protocol, "participant_index": p.counterbalance_index}
    # the study by name: recordings keep no paths of this machine (docs/RELIABILITY.md)
    block = {"name": study.name, "root": study.root.name, "participant_id": p.participant_id, "session": f"ses-{ses}",
             "group": p.group, "counterbalance_index": p.counterbalance_index}
    return Placement(session_dir, p, ses, protocol, block, enrolled=enrolling)


def release_placement(placement: Placement) -> None:
    """Take back a placement whose session was refused before it began (a start check failed):
    the claimed ``ses-NN`` folder if it holds no session, and the participant's new row in
    participants.tsv if this placement added it and they have no other session."""
    from recorder.folder import discard_unstarted

    sub = placement.session_dir.parent
    root = sub.parent
    with _locked(root):
        if not discard_unstarted(placement.session_dir):
            return
        if any(d.is_dir() for d in sub.iterdir()):
            return
        try:
            sub.rmdir()
        except OSError:
            return
        if placement.enrolled and (root / PARTICIPANTS_TSV).is_file():
            rows = read_participants_tsv(root / PARTICIPANTS_TSV)
            write_atomic(root / PARTICIPANTS_TSV, _tsv([q for q in rows if q.label != placement.participant.label]))


def placement_for_run(root: str | Path, pseudonym: str, group: str | None, participant_index: str | None) -> Placement:
    """``run --study``: the placement, refusing a ``--participant-index`` the study would contradict."""
    placement = place_session(root, pseudonym, group)
    if participant_index is not None and str(participant_index).strip() != str(placement.participant.counterbalance_index):
        release_placement(placement)
        raise StudyError(f"--participant-index {participant_index} contradicts the study: sub-{pseudonym} has "
                         f"counterbalance_index {placement.participant.counterbalance_index} ({PARTICIPANTS_TSV})")
    return placement
