"""How the contacts of a labelled import recording are given to its labelled touches: by time overlap,
so a touch that presses a frame before its annotated start (people set the bounds) is still that
touch's contact, not an idle one; a contact spanning two windows goes to the one it overlaps longest."""

from __future__ import annotations

import numpy as np

from perception.sensation_settings import SensationParams
from sessions.analysis.evaluation.labelled import load_labelled
from sessions.sources.formats.validation import make_recording
from sessions.sources.formats.writers import save_npz

RATE = 10.0


def _recording(tmp_path, presses, segments):
    """A 4 x 4 grid at 10 Hz, idle at 0, pressed at 200 raw on every taxel over each (first, end) frames."""
    frames = np.zeros((200, 16), np.float32)
    for a, b in presses:
        frames[a:b] = 200.0
    pos = np.array([(x * 5.0, y * 5.0) for y in range(4) for x in range(4)])
    rec = make_recording(
        frames, np.arange(200) / RATE, positions=pos, segments=segments, metadata={"participant": "p1"}
    )
    return save_npz(rec, tmp_path / "rec.npz")


def test_a_press_that_starts_before_its_annotated_start_is_its_touchs_contact(tmp_path):
    # presses at frames 20-30 and 60-70; the first annotated from frame 21 (0.1 s late), the second exact
    path = _recording(tmp_path, [(20, 30), (60, 70)], [(2.1, 2.9, "hard"), (6.0, 6.9, "soft")])
    data = load_labelled([path], sensation=SensationParams(min_frames=1))
    assert [len(t.contacts) for t in data.touches] == [1, 1]
    assert data.sources[0]["idle_contacts"] == 0


def test_a_contact_over_two_windows_goes_to_the_longer_overlap_and_one_outside_all_is_idle(tmp_path):
    # one press over frames 20-50 covers window A (2.0-2.4 s) briefly and window B (2.6-5.5 s) longest;
    # a press at 120-130 lies outside every window
    path = _recording(tmp_path, [(20, 50), (120, 130)], [(2.0, 2.4, "hard"), (2.6, 5.5, "soft")])
    data = load_labelled([path], sensation=SensationParams(min_frames=1))
    assert [len(t.contacts) for t in data.touches] == [0, 1]
    assert data.sources[0]["idle_contacts"] == 1
