"""The touch model a session records: loaded from its file for drawing, and its file's bytes
attached to the MCAP (readers: ``reader.SessionReader.model``)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from perception.errors import RecordingError


def load_model(path: Path) -> Any:
    """The model in a file, for drawing its Gaussians (None when it cannot be loaded here)."""
    try:
        from perception.model import TouchModel

        return TouchModel.load(path)
    except Exception:  # drawing is optional; the file is still attached
        return None


def model_attachment(model: Any, model_file: str | os.PathLike | tuple[str, bytes] | None) -> tuple[str, bytes] | None:
    """The ``(name, bytes)`` of the model file to attach: ``model_file`` as given (a path, or the
    ``(name, bytes)`` of the copy attached to an earlier segment), else ``model.save`` into a
    temporary file; None when there is none."""
    if isinstance(model_file, tuple):  # (name, bytes): e.g. the copy attached to an earlier segment
        return str(model_file[0]), bytes(model_file[1])
    if model_file is not None:
        p = Path(model_file)
        try:
            return p.name, p.read_bytes()
        except OSError as e:
            raise RecordingError(f"cannot read model file {p}: {e.strerror or e}") from None
    if model is not None and hasattr(model, "save"):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "model.json"
            try:
                model.save(p)
                return p.name, p.read_bytes()
            except Exception:  # a model that cannot serialise itself is still recorded by its parameters
                return None
    return None
