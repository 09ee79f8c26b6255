"""The segmentation hints of ``train --from`` and ``import --check`` (issue 21 item 6) name the cause
measured on the frames and never offer an option already in use: they said "try --spike-filter median,
--baseline-tau 30, ... or --sensation auto" whatever the data, "--sensation auto" under auto, and
"--min-frames (None)"."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fixtures.array_recording import array_recording
from tests.fixtures.cli import cli


@pytest.fixture(scope="module")
def spiky(tmp_path_factory) -> Path:
    """An 8 x 8 grid recording whose idle frames carry isolated full-scale spikes (one taxel) on 30 %
    of them."""
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    rec = array_recording(rows=8, cols=8, rate_hz=25.0, touches_per_class=4, seed=3, name="grid8spikes")
    frames, t = np.asarray(rec.frames, np.float32).copy(), np.asarray(rec.t)
    inside = np.zeros(len(t), bool)
    for s in rec.segments:
        inside |= (t >= s.start) & (t <= s.end)
    rng = np.random.default_rng(1)
    idle = np.flatnonzero(~inside)
    hit = rng.choice(idle, size=len(idle) * 3 // 10, replace=False)
    frames[hit, rng.integers(0, frames.shape[1], len(hit))] = 255.0
    out = make_recording(frames, t, positions=rec.taxel_positions, segments=rec.segments, metadata=rec.metadata)
    return save_npz(out, tmp_path_factory.mktemp("hints") / "spiky.npz")


def _warnings(r) -> list[str]:
    return [x for x in (r.stdout + r.stderr).splitlines() if "warning:" in x]


@pytest.mark.parametrize("command", ["train", "import"])
def test_isolated_idle_spikes_are_named_with_a_spatial_gate(spiky, tmp_path, command):
    args = (
        ("train", "--from", str(spiky), "--out", str(tmp_path / "m.json"))
        if command == "train"
        else ("import", "--check", str(spiky))
    )
    warn = " ".join(_warnings(cli(*args)))
    assert "isolated spikes on 29.8 % of" in warn and "255 raw (full scale)" in warn, warn
    assert "--min-taxels 2" in warn and "--spike-filter median" in warn


@pytest.mark.parametrize("command", ["train", "import"])
@pytest.mark.parametrize(
    "given",
    [
        ("--sensation", "auto", "--onset", "0.9"),
        ("--spike-filter", "median", "--onset", "0.9"),
        (
            "--min-frames",
            "300",
        ),
    ],
)
def test_hints_never_repeat_what_is_given(spiky, tmp_path, command, given):
    args = (
        ("train", "--from", str(spiky), "--out", str(tmp_path / "m.json"))
        if command == "train"
        else ("import", "--check", str(spiky))
    )
    warn = _warnings(cli(*args, *given))
    assert warn, "the settings given leave touches without contact"
    text = " ".join(warn)
    assert "(None)" not in text and "nan s" not in text
    if "auto" in given:
        assert "--sensation auto" not in text
    if "median" in given:
        assert "--spike-filter median" not in text.replace("the spike filter median", "")
    if "--onset" in given:  # the measured cause: the touches peak below the onset level, and the value in use
        assert "peak at or below the onset level" in text and "a lower --onset (now 0.9)" in text
    if "--min-frames" in given:
        assert "fewer than the minimum 300 frame(s): a lower --min-frames (now 300)" in text
