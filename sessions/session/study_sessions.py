"""Where ``run --study`` files a session: the participant's next ``ses-NN`` and what the study fixes.

Allocation happens under the study's lock (``.study.lock``, ``flock``): the participant is enrolled
in participants.tsv with the next counterbalancing index if new, and the session folder is
claimed with ``mkdir`` before the lock is released, so two sessions of one participant started at
once get distinct folders (and distinct ids: the id carries the ``ses-NN``).
"""

from __future__ import annotations

import fcntl
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.errors import StudyError
from perception.jsonfile import write_atomic
from recorder.folder import discard_unstarted
from sessions.session.study_folder import STUDY_JSON, load_study
from sessions.session.study_participants import (
    LABEL,
    PARTICIPANTS_TSV,
    Participant,
    participants_tsv,
    read_participants_tsv,
)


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
    if not LABEL.match(pseudonym):
        raise StudyError(
            f"participant {pseudonym!r}: in a study the pseudonym is the BIDS label of sub-<label>, "
            "letters and digits only (e.g. P07)"
        )
    with _locked(study.root):
        study = load_study(study.root)  # again, under the lock
        p = study.participants.get(pseudonym)
        enrolled = (
            read_participants_tsv(study.root / PARTICIPANTS_TSV) if (study.root / PARTICIPANTS_TSV).is_file() else []
        )
        if p is not None and group is not None and p.group is not None and p.group != group:
            raise StudyError(f"sub-{pseudonym} is in group {p.group!r}, not {group!r} ({PARTICIPANTS_TSV})")
        enrolling = p is None or p.counterbalance_index is None or all(q.label != pseudonym for q in enrolled)
        if enrolling:
            used = [q.counterbalance_index for q in study.participants.values() if q.counterbalance_index is not None]
            index = (
                p.counterbalance_index
                if p is not None and p.counterbalance_index is not None
                else (max(used) + 1 if used else 0)
            )
            p = Participant(
                pseudonym, group if group is not None else (p.group if p else None), index, p.extra if p else {}
            )
            rest = [q for q in enrolled if q.label != pseudonym]
            write_atomic(study.root / PARTICIPANTS_TSV, participants_tsv(rest + [p]))
        sub = study.root / p.participant_id
        taken = [
            int(m.group(1))
            for d in (sub.iterdir() if sub.is_dir() else [])
            if (m := re.fullmatch(r"ses-(\d+)", d.name))
        ]
        ses = f"{max(taken, default=0) + 1:02d}"
        session_dir = sub / f"ses-{ses}"
        # claimed here, under the lock: two sessions of one participant started at once get
        # ses-01 and ses-02, not the same folder
        session_dir.mkdir(parents=True)
    protocol = {**study.protocol, "participant_index": p.counterbalance_index}
    # the study by name: recordings keep no paths of this machine (docs/RELIABILITY.md)
    block = {
        "name": study.name,
        "root": study.root.name,
        "participant_id": p.participant_id,
        "session": f"ses-{ses}",
        "group": p.group,
        "counterbalance_index": p.counterbalance_index,
    }
    return Placement(session_dir, p, ses, protocol, block, enrolled=enrolling)


def release_placement(placement: Placement) -> None:
    """Take back a placement whose session was refused before it began (a start check failed):
    the claimed ``ses-NN`` folder if it holds no session, and the participant's new row in
    participants.tsv if this placement added it and they have no other session."""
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
            write_atomic(
                root / PARTICIPANTS_TSV, participants_tsv([q for q in rows if q.label != placement.participant.label])
            )


def placement_for_run(root: str | Path, pseudonym: str, group: str | None, participant_index: str | None) -> Placement:
    """``run --study``: the placement, refusing a ``--participant-index`` the study would contradict."""
    placement = place_session(root, pseudonym, group)
    if participant_index is not None and str(participant_index).strip() != str(
        placement.participant.counterbalance_index
    ):
        release_placement(placement)
        raise StudyError(
            f"--participant-index {participant_index} contradicts the study: sub-{pseudonym} has "
            f"counterbalance_index {placement.participant.counterbalance_index} ({PARTICIPANTS_TSV})"
        )
    return placement
