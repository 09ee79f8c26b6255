"""What kind of recording a path is: the one place that tells them apart (every reader of a
recorded path asks ``recording_kind``: the replay source, the labelled-data reader, ``import
--check``, ``fit-participant``).

- ``SESSION``: a session folder (``session.json``; ``run`` or ``collect``), or one of its ``.mcap``
  files (the folder is ``session_folder(path)``);
- ``DUMPER``: a yarpdatadumper folder (``data.log``); ``DUMPER_SET``: a folder of them (one per part);
- ``SESSION_SET``: a folder holding session folders (``session_folders(path)``);
- ``IMPORT``: a file (an import file by its suffix, ``formats.reader``);
- ``OTHER_FOLDER``: a folder that is none of these; ``MISSING``: nothing there.
"""

from __future__ import annotations

import os
from pathlib import Path

from recorder.folder import SESSION_JSON

SESSION, SESSION_SET = "session", "session folders"
DUMPER, DUMPER_SET = "yarpdatadumper", "yarpdatadumper folders"
IMPORT = "import"
OTHER_FOLDER, MISSING = "other folder", "missing"
#: The log a yarpdatadumper folder holds.
DUMPER_LOG = "data.log"
#: The kinds that are folders of recordings.
FOLDER_KINDS = (SESSION_SET, DUMPER, DUMPER_SET, OTHER_FOLDER)


def _subfolders(path: Path, marker: str) -> list[Path]:
    return sorted(d for d in path.iterdir() if d.is_dir() and (d / marker).is_file())


def recording_kind(path: str | os.PathLike) -> str:
    """The kind of recording at ``path`` (module docstring)."""
    p = Path(path)
    if p.suffix == ".mcap" and p.is_file():
        return SESSION
    if p.is_dir():
        if (p / SESSION_JSON).is_file():
            return SESSION
        if (p / DUMPER_LOG).is_file():
            return DUMPER
        if _subfolders(p, DUMPER_LOG):
            return DUMPER_SET
        if _subfolders(p, SESSION_JSON):
            return SESSION_SET
        return OTHER_FOLDER
    return IMPORT if p.exists() else MISSING


def session_folder(path: str | os.PathLike) -> Path:
    """The session folder of a ``SESSION`` path (the folder itself, or the folder of its ``.mcap``)."""
    p = Path(path)
    return p.parent if p.suffix == ".mcap" else p


def session_folders(path: str | os.PathLike) -> list[Path]:
    """The session folders inside a ``SESSION_SET`` folder, sorted."""
    return _subfolders(Path(path), SESSION_JSON)


def dumper_folders(path: str | os.PathLike) -> list[Path]:
    """The dumper folders inside a ``DUMPER_SET`` folder, sorted."""
    return _subfolders(Path(path), DUMPER_LOG)
