"""participants.tsv (BIDS): who is in a study, with their group and counterbalancing index.

Read (tab-separated, header first, ``n/a`` for a missing value, UTF-8), merged with study.json's
planned participants, and written back (columns this tool does not know are kept as they are).
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception.errors import StudyError

PARTICIPANTS_TSV = "participants.tsv"
PARTICIPANTS_JSON = "participants.json"
#: participants.tsv columns this tool reads and writes (others are kept as they are).
PARTICIPANT_COLUMNS = ("participant_id", "group", "counterbalance_index")
#: BIDS labels are alphanumeric (no '-' or '_', which separate entities in BIDS names).
LABEL = re.compile(r"^[A-Za-z0-9]+$")
SUB = re.compile(r"^sub-([A-Za-z0-9]+)$")
NA = "n/a"  # BIDS: a missing value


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


def participant_label(value: Any, where: str) -> str:
    """``sub-P01`` (or ``P01``) -> ``P01``; anything else is one error line."""
    if not isinstance(value, str) or not value.strip():
        raise StudyError.at(where, f"participant_id must be a text like sub-P01, not {value!r}")
    v = value.strip()
    m = SUB.match(v)
    if m:
        return m.group(1)
    raise StudyError.at(
        where, f"participant_id {v!r} is not sub-<label> with an alphanumeric label (BIDS), e.g. sub-P01"
    )


def _index(value: Any, where: str) -> int | None:
    if value is None or value == NA or value == "":
        return None
    if isinstance(value, bool):
        raise StudyError.at(where, f"counterbalance_index must be a non-negative integer, not {value!r}")
    try:
        i = int(value) if isinstance(value, (int, str)) else None
    except ValueError:
        i = None
    if i is None or i < 0 or (isinstance(value, str) and value.strip() != str(i)):
        raise StudyError.at(where, f"counterbalance_index must be a non-negative integer, not {value!r}")
    return i


def _group(value: Any, where: str) -> str | None:
    if value is None or value == NA or value == "":
        return None
    if not isinstance(value, str) or any(c in value for c in "\t\n\r"):
        raise StudyError.at(where, f"group must be a text without tabs or newlines, not {value!r}")
    return value


def participant_entry(entry: Any, where: str) -> Participant:
    """A planned participant of study.json (``participant_id``, ``group``, ``counterbalance_index``)."""
    if not isinstance(entry, dict):
        raise StudyError.at(where, f"a participant entry must be an object with participant_id, not {entry!r}")
    unknown = sorted(set(entry) - set(PARTICIPANT_COLUMNS))
    if unknown:
        raise StudyError.at(where, f"unknown key {unknown[0]!r} (known: {', '.join(PARTICIPANT_COLUMNS)})")
    return Participant(
        participant_label(entry.get("participant_id"), where),
        _group(entry.get("group"), where),
        _index(entry.get("counterbalance_index"), where),
    )


def read_participants_tsv(path: Path) -> list[Participant]:
    """participants.tsv rows (BIDS: tab-separated, header first, ``n/a`` for a missing value)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise StudyError.at(str(path), exc.strerror or str(exc)) from None
    except UnicodeDecodeError as exc:  # BIDS text files are UTF-8 (a spreadsheet's Latin-1 export is not)
        raise StudyError.at(
            str(path), f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); save it as UTF-8"
        ) from None
    rows = list(csv.reader(io.StringIO(text), delimiter="\t"))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows or rows[0][:1] != ["participant_id"]:
        raise StudyError.at(PARTICIPANTS_TSV, "the first column of the header must be participant_id (tab-separated)")
    header = [h.strip() for h in rows[0]]
    out, seen = [], set()
    for n, r in enumerate(rows[1:], start=2):
        where = f"{PARTICIPANTS_TSV} line {n}"
        if len(r) != len(header):
            raise StudyError.at(where, f"{len(r)} tab-separated values for {len(header)} columns")
        d = dict(zip(header, (c.strip() for c in r)))
        p = Participant(
            participant_label(d["participant_id"], where),
            _group(d.get("group"), where),
            _index(d.get("counterbalance_index"), where),
            {k: v for k, v in d.items() if k not in PARTICIPANT_COLUMNS},
        )
        if p.label in seen:
            raise StudyError.at(where, f"{p.participant_id} is listed twice")
        seen.add(p.label)
        out.append(p)
    return out


def merge_participants(planned: list[Participant], enrolled: list[Participant]) -> dict[str, Participant]:
    """study.json's planned participants completed by participants.tsv's rows, by label (a contradiction is an error)."""
    out = {p.label: p for p in planned}
    for p in enrolled:
        q = out.get(p.label)
        if q is not None:
            for attr in ("group", "counterbalance_index"):
                if (
                    getattr(q, attr) is not None
                    and getattr(p, attr) is not None
                    and getattr(q, attr) != getattr(p, attr)
                ):
                    raise StudyError.at(
                        PARTICIPANTS_TSV,
                        f"{p.participant_id} has {attr} {getattr(p, attr)!r} but study.json plans {getattr(q, attr)!r}",
                    )
            p = Participant(
                p.label,
                p.group if p.group is not None else q.group,
                p.counterbalance_index if p.counterbalance_index is not None else q.counterbalance_index,
                p.extra,
            )
        out[p.label] = p
    return out


def participants_tsv(people: list[Participant]) -> str:
    """The participants.tsv text of ``people`` (their extra columns after ours, ``n/a`` where absent)."""
    extra = list(dict.fromkeys(k for p in people for k in p.extra))
    lines = ["\t".join([*PARTICIPANT_COLUMNS, *extra])]
    for p in people:
        vals = [p.participant_id, p.group or NA, NA if p.counterbalance_index is None else str(p.counterbalance_index)]
        lines.append("\t".join(vals + [p.extra.get(k, NA) for k in extra]))
    return "\n".join(lines) + "\n"
