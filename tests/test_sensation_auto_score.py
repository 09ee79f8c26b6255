"""``--sensation auto`` scores its gate candidates with calibrate's contact match
(``sensation_search.segmentation_score`` over ``calibration_scores.match_scores``): a gate that wins
one more touch with many more contacts in the unlabelled time loses to one that matches the touches
as well without them (on grid-touch-dev, ranked by touches with one contact first, auto took a gate
of 8 for 32 touches against a gate of 2 for 31, with 55 contacts outside against 26)."""

import numpy as np

from sessions.analysis.evaluation.labelled_touches import build
from sessions.analysis.evaluation.sensation_search import segmentation_score
from perception.sensation import segment
from perception.sensation_settings import SensationParams
from sessions.sources.recorded import read_recordings


def _recording(tmp_path, rate=10.0, n=10):
    from sessions.sources.formats.segments import Segment
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz

    T = 60 * n
    t = np.arange(T) / rate
    v = np.zeros((T, 16), np.float32)
    touches = [(20 + 60 * k, 30 + 60 * k) for k in range(n)]
    for a, b in touches:
        v[a:b, 5:7] = 150.0
    segs = [Segment(float(t[a]), float(t[b - 1]), ("hard", "soft")[k % 2], k) for k, (a, b) in enumerate(touches)]
    pos = np.stack(np.meshgrid(np.arange(4) * 10.0, np.arange(4) * 10.0), -1).reshape(-1, 2)
    path = save_npz(make_recording(v, t, positions=pos, segments=segs, metadata={"sensor": "t"}), tmp_path / "r.npz")
    return path, v, t, touches


def test_one_more_touch_does_not_buy_many_contacts_outside(tmp_path):
    path, v, t, touches = _recording(tmp_path)
    (rec,) = read_recordings([path])
    params = SensationParams(min_frames=1)
    # A: every touch but the last gets its contact, nothing in between
    a = v.copy()
    a[touches[-1][0] : touches[-1][1]] = 0.0
    # B: every touch, and two contacts in each stretch of unlabelled time
    b = v.copy()
    for k in range(len(touches) - 1):
        gap = touches[k][1] + 10
        b[gap : gap + 3, 0] = 150.0
        b[gap + 10 : gap + 13, 15] = 150.0
    idle_s = [float((len(t) - sum(e - s for s, e in touches)) / 10.0)]
    scores = {}
    for name, frames in (("A", a), ("B", b)):
        contacts = segment(frames, t, rec.part, params)
        scores[name] = segmentation_score(build([rec], params, contacts=[contacts]), idle_s)
    assert scores["A"]["touches_one_contact"] == 9 and scores["A"]["contacts_outside_touches"] == 0
    assert scores["B"]["touches_one_contact"] == 10 and scores["B"]["contacts_outside_touches"] == 18
    assert scores["A"]["match"] > scores["B"]["match"]  # ranked by one contact first, B won
    assert scores["A"]["match"] == scores["A"]["one"] - scores["A"]["missed"] - scores["A"]["outside"]
