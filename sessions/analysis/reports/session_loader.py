"""Open a session folder for review, audit, export and replay: the session, its model, its recordings.

Everything downstream reads a session through ``load_session``, which goes through the recorder's
``recorder.SessionReader`` (journal + MCAP + metadata), so it works on sessions recorded by any
source and on interrupted ones. Folder problems (missing path, empty or foreign folder) raise
``BadInputError`` with a one-line message.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception.errors import BadInputError, ModelFileError, TouchEmotionError
from perception.model import TouchModel
from recorder import SessionReader  # the recorder owns the file formats
from recorder.folder import (
    COLLECT,
    JOURNAL,
    SESSION_JSON,
    SESSION_MCAP,
    SESSION_RRD,
    file_sha256,
    list_segments,
    read_session_json,
    session_kind,
)
from recorder.viewer import ViewerError

#: Files that make a folder a touch-emotion session (docs/ARCHITECTURE.md, "Session folder").
SESSION_MARKERS = (SESSION_JSON, JOURNAL, SESSION_MCAP, SESSION_RRD)
#: Metadata keys that may hold the participant pseudonym, in order of preference.
PARTICIPANT_KEYS = ("participant", "pseudonym", "participant_id", "subject")


@dataclass
class SessionData:
    """A session folder, read.

    Attributes:
        path: the session folder.
        session_id: id from the metadata (the folder name when the metadata has none).
        status: ``completed`` / ``aborted`` / ``interrupted`` (or ``running`` while open).
        metadata: ``session.json`` contents.
        participant: pseudonym, or None when the metadata does not say.
        trials: journal records in trial order, each with ``participant`` added.
        notes: problems found while reading (e.g. a torn last journal line), one line each.
        reader: the ``recorder.SessionReader`` (for events and frames), or None.
        reconciliation: session.json, trials.jsonl and the MCAP checked against each other
            (``recorder.recovery.Reconciliation.to_dict()``); ``trials`` includes what it recovered.
    """

    path: Path
    session_id: str
    status: str
    metadata: dict[str, Any]
    participant: str | None
    trials: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)
    reader: Any = None
    reconciliation: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        """``run`` or ``collect`` (``recorder.folder.session_kind``)."""
        return session_kind(self.metadata)

    @property
    def collection(self) -> bool:
        """A data-collection session: labelled touches, nothing decided."""
        return self.kind == COLLECT

    @property
    def complete(self) -> bool:
        """Completed, and its three records (session.json, journal, MCAP) hold the same trials."""
        return self.status == "completed" and bool(self.reconciliation.get("agree", True))


def check_session_dir(path: str | Path) -> Path:
    """The folder as a Path, or a one-line ``BadInputError`` saying why it is not a session."""
    p = Path(path)
    if not p.exists():
        raise BadInputError(f"no such session folder: {p}")
    if not p.is_dir():
        raise BadInputError(f"not a session folder (a file, not a directory): {p}")
    names = {c.name for c in p.iterdir()}
    if not names:
        raise BadInputError(f"empty folder, not a recorded session: {p}")
    if SESSION_JSON not in names:
        found = ", ".join(sorted(names)[:5]) + (", ..." if len(names) > 5 else "")
        raise BadInputError(f"not a touch-emotion session folder (no {SESSION_JSON}; found {found}): {p}")
    return p


def refuse_collection(path: str | Path, kind: str, what: str) -> None:
    """A one-line ``BadInputError`` for a command that needs decisions, given a collection session
    (``what``: why it has nothing to do, e.g. ``"nothing to audit"``); the message names what a
    collection is for."""
    if kind == COLLECT:
        raise BadInputError(
            f"{path} is a collection session (labelled touches, nothing decided): {what}; "
            "export summarises what was collected, train --from / evaluate --from use it, "
            "replay decides its touches with a model"
        )


def participant_of(metadata: dict[str, Any]) -> str | None:
    for key in PARTICIPANT_KEYS:
        v = metadata.get(key)
        if isinstance(v, dict):  # e.g. {"participant": {"pseudonym": "P01", ...}}
            v = v.get("pseudonym") or v.get("id")
        if v:
            return str(v)
    return None


def load_session(path: str | Path, with_reader: bool = True) -> SessionData:
    """Read a session folder through the recorder's reader."""
    p = check_session_dir(path)
    try:
        reader = SessionReader(p)
    except TouchEmotionError:
        raise
    except (OSError, ValueError) as exc:
        raise BadInputError(f"cannot read session {p}: {exc}") from None
    metadata = dict(reader.metadata)
    participant = participant_of(metadata)
    try:
        reconciliation = reader.reconcile()
    except TouchEmotionError:
        raise
    except (OSError, ValueError) as exc:
        raise BadInputError(f"cannot read session {p}: {exc}") from None
    trials = []
    for rec in reconciliation.trials:
        r = dict(rec)
        r.setdefault("participant", participant)
        trials.append(r)
    status = str(reader.status)
    notes = list(reconciliation.warnings)
    if status != "completed":
        # what a crashed or aborted session still holds, in the recorder's own words
        try:
            notes.append(reader.recovery.summary())
        except (TouchEmotionError, OSError, ValueError) as exc:
            notes.append(f"recovery report unavailable: {exc}")
    return SessionData(
        path=p,
        session_id=str(metadata.get("session_id") or p.name),
        status=status,
        metadata=metadata,
        participant=participant,
        trials=trials,
        notes=notes,
        reader=reader if with_reader else None,
        reconciliation=reconciliation.to_dict(),
    )


def session_model(s: SessionData, model_path: str | Path | None = None):
    """The model to replay with and a description of it.

    With ``model_path``: that file. Otherwise the session's own model: the copy attached to its
    MCAP, else the shipped default model, else the file named in the metadata, each checked
    against the recorded SHA-256. The description names the file (never its absolute path).
    """
    if model_path is not None:
        p = Path(model_path)
        if not p.is_file():
            raise ModelFileError(f"model file not found: {p}")
        return TouchModel.load(p), {"file": p.name, "sha256": file_sha256(p), "recorded": False}
    try:
        recorded = (s.reader or SessionReader(s.path)).model()
    except ModelFileError as e:
        raise ModelFileError(f"{e}; pass --model FILE") from None
    where = {
        "attached": f"{recorded.name} (attached to {s.path.name}/session.mcap)",
        "default": f"{recorded.name} (the shipped default model)",
    }.get(recorded.origin, recorded.name)
    return recorded.model, {"file": where, "sha256": recorded.sha256, "recorded": True}


def load_model_for(session_dir: str | Path):
    """The session's own model (``recorder.SessionReader.model``), or None when it is nowhere (the
    audit then uses the recorded evidence; the feature space gets the default framing)."""
    recorded = SessionReader(session_dir).model(missing_ok=True)
    return None if recorded is None else recorded.model


# --- the recordings a viewer streams ---------------------------------------------------------------
#: Why a collection session has no flagged trial and no audit (``reports.session_loader.refuse_collection``).
NOTHING_FLAGGED = "nothing is flagged or audited (review it plainly, or at a touch with --trial N / --at S)"


def session_recordings(session_dir: str | Path, audit: bool | str | Path = False) -> list[Path]:
    """The .rrd files to stream: the session's segments in order; with ``audit`` (True:
    ``<session_dir>/audit.rrd``; a path: that file) the audit recording, which holds the session's
    data itself unless it was written annotations-only (then the segments are sent first)."""
    d = check_session_dir(session_dir)
    files = [p for _, p in list_segments(d, "rrd")]  # the recorder's segment order
    if not files:
        raise ViewerError(
            f"no Rerun recording ({SESSION_RRD}) in {d}; the MCAP copy opens with "
            f"`rerun {d / SESSION_MCAP}` or in Foxglove"
        )
    if audit:
        refuse_collection(d, session_kind(read_session_json(d)), NOTHING_FLAGGED)
        a = d / "audit.rrd" if audit is True else Path(audit)
        if not a.is_file():
            raise ViewerError(f"no audit recording {a}; make it with `touch-emotion audit {d}`")
        if _holds_session_data(a):
            return [a]
        files.append(a)  # last: the viewer applies the latest blueprint of an application id
    return files


def _holds_session_data(audit_rrd: Path) -> bool:
    """Whether an audit .rrd was written with the session's data inside (the default)."""
    from rerun.chunk import RrdReader  # here: loading a session for export or replay needs no Rerun SDK

    try:
        paths = RrdReader(str(audit_rrd)).store().schema().entity_paths()
        return any(not str(p).startswith("/audit") and not str(p).startswith("/__") for p in paths)
    except Exception:
        return False
