import json

import numpy as np
import pytest

from face_renderer import controller as fc
from perception.events import Decision, FaceChange
from face_renderer.expressions import EXPRESSIONS
from face_renderer.render import render_face, render_png
from perception.constants import TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError


def decision(trial, touch, t=None):
    return Decision(
        trial=trial,
        t=float(trial) if t is None else t,
        touch=touch,
        confidence=0.95,
        contacts_used=3,
        threshold=0.9,
        forced=touch is None,
        posterior=np.full(len(TOUCH_CLASSES), 1 / len(TOUCH_CLASSES)),
    )


def test_start_shows_neutral_with_codes_commands_and_image():
    ctrl = fc.EmotionController(size=128)
    ev = ctrl.start(0.5)
    assert isinstance(ev, FaceChange)
    assert (ev.t, ev.trial, ev.emotion, ev.expression) == (0.5, None, "neutral", "neu")
    assert (ev.leb, ev.reb, ev.mou, ev.eli) == (0x02, 0x02, 0x08, 0x38)
    assert ev.commands == ("set all neu",)
    assert ev.image.shape == (128, 128, 3)
    assert np.array_equal(ev.image, render_face("neu", 128))
    assert ev.png == render_png("neu", 128)


def test_default_mapping_changes_and_hold_on_undecided():
    ctrl = fc.EmotionController(size=64)
    ctrl.start(0.0)
    ev = ctrl.on_decision(decision(1, "hard"))
    assert ev.emotion == "happiness" and ev.expression == "hap" and ev.trial == 1 and ev.t == 1.0
    assert ctrl.on_decision(decision(2, "hard")) is None  # unchanged emotion: no event
    assert ctrl.on_decision(decision(3, None)) is None  # forced / undecided keeps the face
    assert ctrl.emotion == "happiness"
    expected = {"soft": "shyness", "caress": "disgust", "pinch": "anger"}
    for i, (touch, emotion) in enumerate(expected.items(), start=4):
        ev = ctrl.on_decision(decision(i, touch), t=10.0 + i)
        assert (ev.emotion, ev.trial, ev.t) == (emotion, i, 10.0 + i)
        assert ctrl.emotion == emotion
    again = ctrl.resend(99.0)
    assert (again.emotion, again.trial, again.t) == ("anger", None, 99.0)


def test_events_carry_the_table_codes_and_their_rendering():
    ctrl = fc.EmotionController(size=64)
    ev = ctrl.on_decision(decision(1, "caress"))
    dis = EXPRESSIONS["dis"].code
    assert (ev.leb, ev.reb, ev.mou, ev.eli) == (dis.leb, dis.reb, dis.mou, dis.eli)
    assert np.array_equal(ev.image, render_face(dis, 64))
    assert ev.commands == ("set raw L08", "set raw R01", "set raw M1A", "set raw S38")


def test_command_strings_for_each_emotion():
    assert fc.face_commands("happiness") == ("set all hap",)
    assert fc.face_commands("shyness") == ("set all shy",)
    assert fc.face_commands("anger") == ("set all ang",)
    assert fc.face_commands("neutral") == ("set all neu",)
    # disgust has no ini entry: raw codes, in set-all order L, R, M, S
    assert fc.face_commands("disgust") == ("set raw L08", "set raw R01", "set raw M1A", "set raw S38")
    for e in EXPRESSIONS.values():
        assert fc.face_commands(e) == (
            (f"set all {e.name}",) if e.stock else tuple(f"set raw {r}" for r in e.code.raw())
        )
    assert fc.face_commands("hap", raw=True) == ("set raw L02", "set raw R02", "set raw M0B", "set raw S70")
    assert fc.EmotionController(raw_commands=True).start(0).commands[0] == "set raw L02"
    assert fc.set_command("mou", "sad") == "set mou sad"
    with pytest.raises(ConfigError, match="not in the robot's emotions.ini"):
        fc.set_command("mou", "dis")
    with pytest.raises(ConfigError, match="unknown face part"):
        fc.set_command("nose", "hap")


def test_mapping_from_json_file_and_cli_string(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"hard": "anger", "soft": "happiness", "caress": "shyness", "pinch": "disgust"}))
    ctrl = fc.EmotionController(mapping=str(path))
    assert ctrl.on_decision(decision(1, "hard")).emotion == "anger"
    assert ctrl.on_decision(decision(2, "pinch")).emotion == "disgust"
    m = fc.load_mapping("hard=sadness, soft=surprise,caress=neutral,pinch=Anger")
    assert m == {"hard": "sadness", "soft": "surprise", "caress": "neutral", "pinch": "anger"}
    assert list(fc.load_mapping(path)) == list(TOUCH_CLASSES)
    assert fc.load_mapping(None) == {"hard": "happiness", "soft": "shyness", "caress": "disgust", "pinch": "anger"}


@pytest.mark.parametrize(
    "mapping,needle",
    [
        ({"hard": "happiness", "soft": "shyness", "caress": "disgust"}, "no emotion for touch pinch"),
        ({"hard": "joy", "soft": "shyness", "caress": "disgust", "pinch": "anger"}, "unknown emotion 'joy'"),
        (
            {"hard": "happiness", "soft": "shyness", "caress": "disgust", "pinch": "anger", "tickle": "hap"},
            "unknown touch class 'tickle'",
        ),
        ({"hard": 3, "soft": "shyness", "caress": "disgust", "pinch": "anger"}, "unknown emotion 3"),
        ("hard=happiness,soft", "expected touch=emotion pairs"),
        ("hard=happiness,hard=anger,caress=disgust,pinch=anger", "given twice"),
    ],
)
def test_invalid_mappings_are_rejected_clearly(mapping, needle):
    with pytest.raises(ConfigError, match=needle):
        fc.EmotionController(mapping=mapping)


def test_bad_mapping_files_are_rejected_clearly(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        fc.load_mapping(bad)
    arr = tmp_path / "arr.json"
    arr.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="expected a JSON object"):
        fc.load_mapping(arr)
    with pytest.raises(ConfigError, match="file not found"):
        fc.load_mapping(str(tmp_path / "missing.json"))


def test_unknown_touch_in_a_decision_and_bad_size():
    ctrl = fc.EmotionController()
    with pytest.raises(BadInputError, match="unknown touch class 'tickle'"):
        ctrl.on_decision(decision(1, "tickle"))
    assert ctrl.emotion == "neutral"
    with pytest.raises(ConfigError, match="size"):
        fc.EmotionController(size=32)
