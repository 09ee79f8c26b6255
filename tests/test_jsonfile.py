"""perception/jsonfile.py: the one atomic write and the one file-header check, on real files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from perception.errors import ConfigError
from perception.jsonfile import (
    atomic_path,
    check_file_header,
    is_temporary,
    temporary_name,
    write_atomic,
    write_json_atomic,
)


@pytest.mark.parametrize("fsync", [True, False])
def test_an_atomic_write_replaces_the_file_whole_and_leaves_no_temporary_file(tmp_path, fsync):
    target = tmp_path / "sub" / "a.json"
    write_json_atomic(target, {"x": 1}, fsync=fsync)
    write_json_atomic(target, {"x": np.float32(2.5)}, default=float, fsync=fsync)
    assert json.loads(target.read_text()) == {"x": 2.5}
    write_atomic(tmp_path / "b.txt", "é\n", fsync=fsync)
    assert (tmp_path / "b.txt").read_bytes() == "é\n".encode()
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["a.json", "b.txt"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary_one(tmp_path):
    target = tmp_path / "c.npz"
    np.savez(target, a=np.arange(3))
    with pytest.raises(RuntimeError):
        with atomic_path(target, suffix=".npz") as tmp:
            np.savez(tmp, a=np.arange(5))  # np.savez keeps a name that ends in .npz
            assert tmp.exists()
            raise RuntimeError("the writer died")
    assert np.load(target)["a"].tolist() == [0, 1, 2]
    assert [p.name for p in tmp_path.iterdir()] == ["c.npz"]


def test_temporary_names_are_hidden_and_recognised():
    name = temporary_name(Path("/x/session.json")).name
    assert name.startswith(".session.json.") and name.endswith(".tmp") and is_temporary(name)
    assert is_temporary(".session.rrd.123.tmp.npz")
    assert not any(is_temporary(n) for n in ("session.json", ".session.json.reserve", "a.tmp", ".write-probe"))


def test_the_header_check_names_the_file_kind_and_the_versions_read():
    def err(msg):
        return ConfigError(f"f.json: {msg}")

    check_file_header({"format": "x", "version": 1}, "x", (1, 2), "x file", err)
    check_file_header({}, "x", (1, 2), "x file", err, missing_ok=True)
    with pytest.raises(ConfigError, match=r"^f.json: not a x file \(expected format 'x', found 'y'\)$"):
        check_file_header({"format": "y", "version": 1}, "x", 1, "x file", err)
    with pytest.raises(ConfigError, match=r"x file version 3 is not supported \(this software reads versions 1, 2\)"):
        check_file_header({"format": "x", "version": 3}, "x", (1, 2), "x file", err)
    with pytest.raises(ConfigError, match=r"not a x file \(expected format 'x'\)$"):
        check_file_header([1], "x", 1, "x file", err)
