"""Touch annotations coded after a session (``touch-emotion annotate``): the readers of ELAN
``.eaf`` (pympi-ling), BORIS tabular event exports and plain ``start,end,label`` CSVs, their
symmetric writers (tests, simulated coders), and the annotation set stored beside a session
(``<session>/annotations/<name>.json``: the labels on the session clock with their provenance).

Every reader returns ``Segment`` s in the file's own time (s); ``annotate`` adds the offset, checks
them against the recording and stores them. The stored set is what ``read_recording`` takes as a
session's labelled windows (docs/ANNOTATE.md).
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path
from typing import Any

from perception.errors import BadInputError, ConfigError
from perception.jsonfile import check_file_header, read_json_file, write_json_atomic
from .segments import Segment, read_segments_csv, write_segments_csv

ELAN, BORIS, CSV = "elan", "boris", "csv"
FORMATS = (ELAN, BORIS, CSV)
#: the folder of a session holding its annotation sets (never a recorded file)
ANNOTATIONS_DIR = "annotations"
ANNOTATION_FORMAT = "touch-emotion-annotations"
ANNOTATION_VERSION = 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


def guess_format(path: str | os.PathLike) -> str:
    """``elan`` for ``.eaf``; ``boris`` for ``.tsv`` or a table with a ``Behavior`` column; else ``csv``."""
    p = Path(path)
    if p.suffix.lower() == ".eaf":
        return ELAN
    if p.suffix.lower() == ".tsv":
        return BORIS
    if p.suffix.lower() == ".csv":
        return BORIS if _boris_header(_read_text(p)) is not None else CSV
    raise ConfigError(f"{p}: cannot tell its format from the name (.eaf, .tsv, .csv); give --format elan|boris|csv")


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise BadInputError(f"{path}: not a text table (not UTF-8)") from None


# --- ELAN ---------------------------------------------------------------------------------------


def read_elan(path: str | os.PathLike, tier: str | None = None) -> tuple[list[Segment], str]:
    """The annotations of one ELAN tier: ``(segments, tier)``; times ms -> s. Without ``tier`` the
    file's one tier holding annotations (several: the error lists them)."""
    import pympi

    p = Path(path)
    try:
        eaf = pympi.Elan.Eaf(str(p))
    except Exception as exc:  # pympi raises the XML parser's errors, KeyError, ValueError...
        raise BadInputError(f"{p}: not a readable ELAN file ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    tiers = {name: eaf.get_annotation_data_for_tier(name) for name in eaf.get_tier_names()}
    if tier is None:
        filled = [name for name, rows in tiers.items() if rows]
        if len(filled) != 1:
            raise ConfigError(
                f"{p}: {'no tier holds annotations' if not filled else 'several tiers hold annotations: ' + ', '.join(filled)}; "
                "give --tier NAME"
            )
        tier = filled[0]
    if tier not in tiers:
        raise ConfigError(f"{p}: no tier {tier!r} (tiers: {', '.join(tiers) or 'none'})")
    rows = sorted(tiers[tier], key=lambda r: (r[0], r[1]))
    return [Segment(r[0] / 1000.0, r[1] / 1000.0, str(r[2]).strip()) for r in rows], tier


def write_elan(path: str | os.PathLike, segments, tier: str = "touch", media: str | None = None) -> Path:
    """``segments`` as one ELAN tier (times rounded to ms, ELAN's unit); ``read_elan`` reads them back."""
    import pympi

    eaf = pympi.Elan.Eaf(author="touch-emotion")
    eaf.remove_tier("default")
    eaf.add_tier(tier)
    if media:
        eaf.add_linked_file(media)
    for s in segments:
        eaf.add_annotation(tier, int(round(s.start * 1000)), int(round(s.end * 1000)), s.label)
    eaf.to_file(str(path))
    return Path(path)


# --- BORIS --------------------------------------------------------------------------------------
# BORIS's tabular event export (TSV/CSV): one row an event with Subject, Behavior, Time and Status
# (START / STOP for a state event, POINT), possibly after a block of observation metadata rows; its
# aggregated export has one row a bout with "Start (s)" / "Stop (s)" instead of Time + Status.

_BORIS_START = ("start (s)", "start")
_BORIS_STOP = ("stop (s)", "stop")


def _boris_header(text: str) -> tuple[int, str, list[str]] | None:
    """``(row index, delimiter, columns)`` of the first row naming a ``Behavior`` column, or None."""
    for i, line in enumerate(text.splitlines()[:200]):
        delim = "\t" if "\t" in line else ","
        cols = [c.strip() for c in next(csv.reader([line], delimiter=delim), [])]
        if "behavior" in (c.lower() for c in cols):
            return i, delim, cols
    return None


def read_boris(path: str | os.PathLike, subject: str | None = None) -> tuple[list[Segment], str | None]:
    """The state events of a BORIS tabular export: ``(segments, subject)``. START/STOP rows are
    paired per subject and behaviour in time order; ``subject`` keeps one subject's events (needed
    when the file codes several)."""
    p = Path(path)
    text = _read_text(p)
    found = _boris_header(text)
    if found is None:
        raise BadInputError(f"{p}: not a BORIS export (no header row with a Behavior column)")
    first, delim, cols = found
    low = [c.lower() for c in cols]
    rows = list(csv.reader(io.StringIO("\n".join(text.splitlines()[first + 1 :])), delimiter=delim))

    def column(*names: str) -> int | None:
        return next((low.index(n) for n in names if n in low), None)

    i_beh, i_sub = column("behavior"), column("subject")
    i_time, i_status = column("time"), column("status", "behavior type")
    i_start, i_stop = column(*_BORIS_START), column(*_BORIS_STOP)
    subjects = sorted({r[i_sub].strip() for r in rows if i_sub is not None and len(r) > i_sub and r[i_sub].strip()})
    if subject is not None and subject not in subjects:
        raise ConfigError(f"{p}: no subject {subject!r} (subjects: {', '.join(subjects) or 'none'})")
    if subject is None and len(subjects) > 1:
        raise ConfigError(f"{p}: events of several subjects ({', '.join(subjects)}); give --tier SUBJECT")
    out: list[Segment] = []
    open_: dict[tuple[str, str], tuple[float, int]] = {}
    for k, r in enumerate(rows, start=first + 2):
        if not any(c.strip() for c in r):
            continue
        try:
            sub = r[i_sub].strip() if i_sub is not None else ""
            if subject is not None and sub != subject:
                continue
            label = r[i_beh].strip()
            if i_start is not None and i_stop is not None:
                out.append(Segment(float(r[i_start]), float(r[i_stop]), label))
                continue
            if i_time is None or i_status is None:
                raise BadInputError(f"{p}: needs Time and Status columns, or Start (s) and Stop (s)")
            t, status = float(r[i_time]), r[i_status].strip().upper()
        except (IndexError, ValueError) as exc:
            raise BadInputError(f"{p}:{k}: {exc or 'missing column'}") from None
        if status == "START":
            if (sub, label) in open_:
                raise BadInputError(f"{p}:{k}: {label} started again before its STOP (line {open_[(sub, label)][1]})")
            open_[(sub, label)] = (t, k)
        elif status == "STOP":
            if (sub, label) not in open_:
                raise BadInputError(f"{p}:{k}: STOP of {label} without a START")
            out.append(Segment(open_.pop((sub, label))[0], t, label))
        else:
            raise BadInputError(f"{p}:{k}: a {status or 'blank'} event of {label}: a touch needs a START and a STOP")
    if open_:
        (sub, label), (_, k) = next(iter(open_.items()))
        raise BadInputError(f"{p}:{k}: START of {label} without a STOP")
    return sorted(out, key=lambda s: (s.start, s.end)), subject or (subjects[0] if subjects else None)


def write_boris(
    path: str | os.PathLike,
    segments,
    subject: str = "participant",
    aggregated: bool = False,
    observation: str = "session",
) -> Path:
    """``segments`` as a BORIS tabular export (TSV for ``.tsv``, else CSV): events (START/STOP rows
    in time order) or ``aggregated`` bouts (Start (s) / Stop (s)); ``read_boris`` reads them back."""
    delim = "\t" if str(path).endswith(".tsv") else ","
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, delimiter=delim)
        if aggregated:
            w.writerow(
                ["Observation id", "Subject", "Behavior", "Behavior type", "Start (s)", "Stop (s)", "Duration (s)"]
            )
            for s in segments:
                w.writerow([observation, subject, s.label, "STATE", repr(s.start), repr(s.end), repr(s.end - s.start)])
        else:
            w.writerow(["Observation id", "Media file", "Subject", "Behavior", "Behavior type", "Time", "Status"])
            events = sorted(
                [(s.start, 1, s.label, "START") for s in segments] + [(s.end, 0, s.label, "STOP") for s in segments]
            )
            for t, _, label, status in events:
                w.writerow([observation, "", subject, label, "STATE", repr(t), status])
    return Path(path)


# --- any format ---------------------------------------------------------------------------------


def read_annotations(
    path: str | os.PathLike, fmt: str | None = None, tier: str | None = None
) -> tuple[list[Segment], str, str | None]:
    """``(segments, format, tier)`` of an annotation file: an ELAN tier, a BORIS subject (``tier``),
    or a ``start,end,label`` CSV (no tier). One-line errors name the file."""
    p = Path(path)
    if not p.is_file():
        raise BadInputError(f"--from: not found: {p}")
    fmt = fmt or guess_format(p)
    if fmt == ELAN:
        segments, tier = read_elan(p, tier)
    elif fmt == BORIS:
        segments, tier = read_boris(p, tier)
    elif fmt == CSV:
        if tier is not None:
            raise ConfigError(f"--tier {tier}: a start,end,label CSV has no tiers")
        try:
            segments = read_segments_csv(p)
        except UnicodeDecodeError:
            raise BadInputError(f"{p}: not a text table (not UTF-8)") from None
    else:
        raise ConfigError(f"--format {fmt}: one of {', '.join(FORMATS)}")
    if not segments:
        raise BadInputError(f"{p}: no annotations" + (f" in {tier!r}" if tier else ""))
    return segments, fmt, tier


def check_annotations(
    segments: list[Segment],
    span: tuple[float, float],
    source: str | os.PathLike,
    offset: float = 0.0,
    tol: float = 1e-6,
) -> list[Segment]:
    """The segments on the session clock (``+ offset``), checked: each of positive length, inside
    the recording's ``span`` (first..last frame, s), none overlapping the next; one-line errors name
    ``source`` and the first bad annotation."""
    out = sorted(
        (Segment(s.start + offset, s.end + offset, s.label, k) for k, s in enumerate(segments)),
        key=lambda s: (s.start, s.end),
    )
    lo, hi = span
    for s in out:
        raw = f"{s.label} {s.start - offset:g}-{s.end - offset:g} s"
        if not s.end > s.start:
            raise BadInputError(f"{source}: annotation {raw} does not end after it starts")
        if s.start < lo - tol or s.end > hi + tol:
            raise BadInputError(
                f"{source}: annotation {raw} (with offset {offset:g} s: {s.start:g}-{s.end:g} s) "
                f"falls outside the recording ({lo:g}-{hi:g} s); check --offset"
            )
    for a, b in zip(out, out[1:]):
        if b.start < a.end - tol:
            raise BadInputError(
                f"{source}: annotations {a.label} {a.start - offset:g}-{a.end - offset:g} s and "
                f"{b.label} {b.start - offset:g}-{b.end - offset:g} s overlap"
            )
    return out


def write_csv_annotations(path: str | os.PathLike, segments) -> Path:
    """``segments`` as a plain ``start,end,label`` CSV (the segments CSV; ``read_annotations`` reads it)."""
    write_segments_csv(segments, path)
    return Path(path)


# --- the annotation set beside a session ---------------------------------------------------------


def annotation_name(text: str) -> str:
    """A set's name: letters, digits, ``.``, ``_``, ``-`` (it names a file)."""
    if not _NAME.match(text):
        raise ConfigError(f"--name {text!r}: letters, digits, '.', '_' and '-' only (at most 64)")
    return text


def annotations_path(session_dir: str | os.PathLike, name: str) -> Path:
    return Path(session_dir) / ANNOTATIONS_DIR / f"{annotation_name(name)}.json"


def write_annotation_set(
    session_dir: str | os.PathLike,
    name: str,
    labels: list[dict[str, Any]],
    provenance: dict[str, Any],
    replace: bool = False,
) -> Path:
    """Store ``labels`` (``{start, end, label, source_label}`` on the session clock, s) as
    ``<session>/annotations/<name>.json``, written atomically; an existing set only with ``replace``."""
    path = annotations_path(session_dir, name)
    if path.exists() and not replace:
        raise ConfigError(f"{path} exists: give --replace to replace it, or --name another")
    doc = {
        "format": ANNOTATION_FORMAT,
        "version": ANNOTATION_VERSION,
        "name": name,
        "provenance": provenance,
        "annotations": labels,
    }
    return write_json_atomic(path, doc)


def read_annotation_set(path: str | os.PathLike) -> dict[str, Any]:
    """One stored annotation set (header checked; its labels in time order)."""
    p = Path(path)
    doc = read_json_file(p, "annotation set", BadInputError)
    check_file_header(
        doc,
        ANNOTATION_FORMAT,
        ANNOTATION_VERSION,
        "touch-emotion annotation set",
        lambda msg: BadInputError(f"{p}: {msg}"),
    )
    try:
        doc["annotations"] = sorted(
            (
                {
                    "start": float(a["start"]),
                    "end": float(a["end"]),
                    "label": str(a["label"]),
                    **{k: v for k, v in a.items() if k not in ("start", "end", "label")},
                }
                for a in doc["annotations"]
            ),
            key=lambda a: (a["start"], a["end"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInputError(f"{p}: bad annotation ({type(exc).__name__}: {exc})") from None
    return doc


def session_annotation_sets(session_dir: str | os.PathLike) -> list[Path]:
    """The annotation sets stored beside a session, by name (temporary files of a write left out)."""
    folder = Path(session_dir) / ANNOTATIONS_DIR
    return sorted(p for p in folder.glob("*.json") if not p.name.startswith(".")) if folder.is_dir() else []
