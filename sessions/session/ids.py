"""A session's identity: its id, its folder and the simulated participant's seed.

Ids are ``<pseudonym>-<UTC time to the second><suffix>``; a plain run's folder has the id's name and
is claimed with ``mkdir`` (the atomic claim), so two runs in the same second get distinct folders
and ids. A study session's folder and suffix come from ``study_sessions.place_session``.
"""

from __future__ import annotations

import zlib
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from perception.errors import SessionError
from sessions.session.protocol import folder_safe


def derive_participant_seed(seed: int, participant: str | None = None) -> int:
    """The simulated participant's seed, derived from the session seed (recorded separately) and,
    in a study, from the participant's label too: two participants of one study run with the same
    ``--seed`` are two simulated people, not one (a session outside a study: the seed alone, as before)."""
    entropy = [int(seed), 0x5EED] + ([zlib.crc32(participant.encode())] if participant is not None else [])
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def new_session_id(pseudonym: str, suffix: str = "") -> str:
    """``<pseudonym>-<UTC time to the second><suffix>``: a session's id (and, for a plain run, its folder)."""
    return f"{folder_safe(pseudonym)}-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}{suffix}"


def new_session_dir(out: Path, pseudonym: str) -> tuple[str, Path]:
    """A fresh ``<out>/<pseudonym>-<UTC time>`` folder and its session id, the folder created here
    so that two runs in the same second (or at once) get distinct folders and ids: a taken name
    gets ``-2``, ``-3``... (``mkdir`` is the atomic claim). Remove it with
    ``recorder.folder.discard_unstarted`` if the session is refused before it begins."""
    base = new_session_id(pseudonym)
    for n in range(1, 10_000):
        name = base if n == 1 else f"{base}-{n}"
        try:
            (out / name).mkdir(parents=True)
        except FileExistsError:
            continue
        except OSError as e:
            raise SessionError(f"cannot create session folder {out / name}: {e.strerror or e}") from None
        return name, out / name
    raise SessionError(f"{out} holds 10,000 sessions named {base}-N; choose another --out")
