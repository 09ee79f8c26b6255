"""A session's metadata (``session.json``): everything it needs to be reproduced or resumed.

The protocol with its seed, the participant seed of the simulated source, thresholds, the model
file and its SHA-256 (never this machine's paths), software versions, the source
(``sessions.sources.config``), the scrubbed command line; and the sensation settings it recorded,
which ``execute`` writes and resume and replay read back.
"""

from __future__ import annotations

import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from perception.constants import SKIN_RATE_HZ
from perception.sensation_settings import SensationParams
from perception.version import software_versions
from recorder.folder import file_sha256
from sessions.session.protocol import Protocol


def sensation_settings(metadata: dict[str, Any]):
    """The sensation settings a session recorded under ``"sensation"`` in its session.json (the
    defaults for a session that recorded none); ``execute`` writes them, resume and replay read them."""
    recorded = metadata.get("sensation")
    if not isinstance(recorded, dict):
        return SensationParams()
    return SensationParams.from_dict(recorded, source="session.json sensation")


#: Keys of a model entry that hold this machine's paths or bytes, never written to the metadata.
LOCAL_MODEL_KEYS = ("path", "attach")


def _path_free(text: str, paths: list[str]) -> str:
    """``text`` with each of ``paths`` (and its folder) reduced to the file name: recordings keep
    names and SHA-256, not a machine's paths (which can carry a user's name)."""
    for raw in sorted({p for p in paths if p}, key=len, reverse=True):
        for form in {
            raw,
            str(Path(raw).resolve()),
            str(Path(raw).resolve().parent) + "/",
            str(Path(raw).parent) + "/" if Path(raw).parent != Path(".") else "",
        }:
            if form and form not in ("/", "./"):
                text = text.replace(form, Path(raw).name if not form.endswith("/") else "")
    return text


def scrubbed_command(argv: list[str]) -> str:
    """The command line as recorded: the program as ``touch-emotion``, every path argument (also
    inside ``recorded:<path>``) as its last component."""
    out = ["touch-emotion"]
    for a in argv[1:]:
        prefix, sep, rest = a.partition(":") if a.startswith("recorded:") else ("", "", a)
        if "/" in rest or "\\" in rest:
            rest = Path(rest.rstrip("/")).name or rest
        out.append(prefix + sep + rest)
    return " ".join(out)


def new_metadata(
    *,
    pseudonym: str,
    protocol: Protocol,
    seed: int,
    source_cfg: dict[str, Any],
    source,
    model_info: dict[str, Any],
    argv: list[str] | None = None,
) -> dict[str, Any]:
    source_meta = dict(source_cfg)
    paths = [str(model_info.get("path") or "")]
    if "path" in source_meta:  # a recording: its name (and SHA-256 of a file), not where it lies here
        p = Path(source_meta.pop("path"))
        paths.append(str(p))
        source_meta["name"] = p.name
        if p.is_file():
            source_meta["sha256"] = file_sha256(p)
    description = _path_free(str(getattr(source, "description", str(source))), paths)
    return {
        "participant": pseudonym,
        "kind": protocol.kind,  # what the session is (recorder.folder.session_kind): every reader asks this
        "protocol": protocol.to_dict(),
        "n_trials": protocol.n_trials,
        "thresholds": list(protocol.thresholds),
        "seeds": {"session": int(seed), "protocol": protocol.seed, "participant": source_cfg.get("participant_seed")},
        "model": {k: v for k, v in model_info.items() if k not in LOCAL_MODEL_KEYS},
        "software": software_versions(),
        "source": {
            **source_meta,
            "description": description,
            "parts": list(source.parts),
            "rate_hz": float(getattr(source, "rate_hz", SKIN_RATE_HZ)),
        },
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": scrubbed_command(list(argv if argv is not None else sys.argv)),
    }
