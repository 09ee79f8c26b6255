"""``SessionReader.model()``: the one lookup of the model a session was recorded with, by its SHA-256,
on whole and on cut (killed) session folders written by the real recorder."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest

from fixtures.demo_session import demo_session
from perception.errors import ModelFileError
from perception.model import DEFAULT_MODEL_PATH
from recorder import SessionReader, SessionRecorder

PARTS = ("torso",)


def _record(folder, model_file=None, model_info=None):
    meta = {"participant": "P01", **({"model": model_info} if model_info else {})}
    with SessionRecorder(folder, meta, model=model_file, parts=PARTS, session_id="m", optimize_rrd=False) as rec:
        for e in demo_session(n_trials=1, parts=PARTS, seed=1):
            rec.record(e)
    return folder


def _info(path, default=False):
    return {
        "file": str(path) if not default else path.name,
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "default": default,
    }


@pytest.fixture(scope="module")
def own_model(tmp_path_factory):
    """A session recorded with its own model file (a copy of the shipped one, one byte more)."""
    root = tmp_path_factory.mktemp("own")
    model = root / "mine.json"
    model.write_text(DEFAULT_MODEL_PATH.read_text() + " ")
    return _record(root / "s", model, _info(model)), model


def test_the_attached_copy_is_found_by_its_sha256_whatever_happened_to_the_file(own_model):
    folder, model = own_model
    want = hashlib.sha256(model.read_bytes()).hexdigest()
    found = SessionReader(folder).model()
    assert (found.origin, found.name, found.sha256, found.path) == ("attached", "mine.json", want, None)
    assert hashlib.sha256(found.data).hexdigest() == want
    assert list(found.model.features) == json.loads(model.read_text())["features"]


def test_a_killed_session_finds_its_attached_model_in_the_cut_mcap(own_model, tmp_path):
    folder, model = own_model
    cut = tmp_path / "cut"
    shutil.copytree(folder, cut)
    mcap = cut / "session.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])  # no summary, no footer
    reader = SessionReader(cut)
    assert not reader.recovery.segments[0].complete
    found = reader.model()
    assert found.origin == "attached" and found.sha256 == hashlib.sha256(model.read_bytes()).hexdigest()


def test_a_session_without_an_attachment_finds_the_packaged_default_model_by_its_sha256(tmp_path):
    folder = _record(tmp_path / "s", model_info=_info(DEFAULT_MODEL_PATH, default=True))
    found = SessionReader(folder).model()
    assert found.origin == "default" and found.path == DEFAULT_MODEL_PATH
    assert found.sha256 == hashlib.sha256(DEFAULT_MODEL_PATH.read_bytes()).hexdigest()


def test_a_named_file_that_changed_or_a_model_found_nowhere_is_one_line_or_none(tmp_path):
    model = tmp_path / "old.json"
    model.write_text(DEFAULT_MODEL_PATH.read_text() + "  ")
    folder = _record(tmp_path / "s", model_info=_info(model))  # named, not attached (an older session)
    assert SessionReader(folder).model().origin == "file"
    model.write_text(model.read_text() + " ")
    with pytest.raises(ModelFileError, match="old.json changed since the session started"):
        SessionReader(folder).model()
    model.unlink()
    with pytest.raises(ModelFileError, match="neither attached to s's MCAP nor on disk"):
        SessionReader(folder).model()
    assert SessionReader(folder).model(missing_ok=True) is None
