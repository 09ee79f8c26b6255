"""The contact features beyond the paper as Contact fields: journals and MCAP files written before
them still read, the new ones round-trip through a real session's journal and MCAP, with schema."""

import json
import math

import numpy as np
import pytest

from perception.constants import FEATURES
from perception.events import Contact
from perception.sensation import segment
from perception.synthetic import SyntheticSkin
from perception.synthetic_parameters import ParticipantProfile

NEW = ("area_mm2", "mean_area_mm2", "travel", "speed", "spread", "rise_time", "fall_time", "sustain")


def test_a_contact_written_before_the_new_features_still_reads():
    old = {
        "part": "left_upper_arm",
        "index": 3,
        "t_start": 1.0,
        "t_end": 1.5,
        "seq_start": 50,
        "seq_end": 75,
        "pressure": 0.3,
        "duration": 0.52,
        "peak": 0.6,
        "area": 7,
        "centroid": [10.0, 20.0],
        "truncated": False,
    }
    c = Contact.from_dict(old)
    assert (c.pressure, c.duration, c.area) == (0.3, 0.52, 7)
    assert all(math.isnan(getattr(c, f)) for f in NEW) and c.peaks == -1
    np.testing.assert_array_equal(c.features(("pressure", "duration")), [0.3, 0.52])


def test_segmented_contacts_round_trip_every_feature():
    rng = np.random.default_rng(5)
    skin = SyntheticSkin("left_upper_arm", rng, ParticipantProfile.sample(rng))
    v = np.concatenate([x for k in ("caress", "hard", "pinch", "soft") for x in (skin.idle(20), skin.touch(k))])
    contacts = segment(v, np.arange(len(v)) / 50.0, "left_upper_arm")
    assert len(contacts) == 4
    for c in contacts:
        back = Contact.from_dict(json.loads(json.dumps(c.to_dict())))
        assert back.features(FEATURES).tobytes() == c.features(FEATURES).tobytes()
        assert np.all(np.isfinite(c.features(FEATURES))) and c.peaks >= 1 and 0 < c.sustain <= 1
    caress = contacts[0]
    assert caress.travel > 0 and caress.speed == pytest.approx(caress.travel / caress.duration)


def test_contact_schema_holds_the_new_fields():
    jsonschema = pytest.importorskip("jsonschema")
    from recorder.schemas import JSON_SCHEMAS

    rng = np.random.default_rng(6)
    skin = SyntheticSkin("torso", rng, ParticipantProfile.sample(rng))
    v = np.concatenate([skin.idle(10), skin.touch("caress"), skin.idle(10)])
    (c,) = segment(v, np.arange(len(v)) / 50.0, "torso")
    schema = JSON_SCHEMAS["Contact"]
    assert set(NEW) | {"peaks"} <= set(schema["required"])
    jsonschema.validate(c.to_dict(), schema, cls=jsonschema.Draft202012Validator)


def test_peak_count_is_scipys_find_peaks_count():
    """``features.count_peaks`` (numpy) counts what ``scipy.signal.find_peaks`` with the same
    prominence counts, on random series with plateaus, ties, NaN-free noise and every floor/band."""
    from scipy.signal import find_peaks

    from perception.features import count_peaks

    def scipy_count(a, floor, band):
        padded = np.concatenate(([floor], a, [floor]))
        prominence = max(band, 0.5 * (float(np.max(a)) - floor), np.finfo(float).tiny)
        return len(find_peaks(padded, prominence=prominence)[0])

    rng = np.random.default_rng(0)
    for i in range(4000):
        n = int(rng.integers(1, 60))
        a = (
            rng.random(n),
            rng.integers(0, 4, n).astype(float),  # plateaus and ties
            np.round(np.abs(np.sin(np.linspace(0, rng.random() * 20, n)) + rng.normal(0, 0.1, n)), 2),
            np.cumsum(rng.normal(0, 1, n)).round(1),
        )[i % 4]
        floor = float(rng.choice([0.0, a.min(), np.median(a), -1.0, a.max()]))
        band = float(rng.choice([0.0, 0.05, 0.5, 2.0]))
        assert count_peaks(a, floor, band) == scipy_count(a, floor, band), (a.tolist(), floor, band)
