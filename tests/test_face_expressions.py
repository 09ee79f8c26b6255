import pytest

from face_renderer import expressions as ex
from perception.constants import TOUCH_CLASSES
from perception.errors import ConfigError

# emotions.ini, classic board (docs/icub.md 4.4): name -> (leb, reb, mou, eli)
STOCK_INI = {
    "neu": (0x02, 0x02, 0x08, 0x38),
    "hap": (0x02, 0x02, 0x0B, 0x70),
    "sad": (0x02, 0x02, 0x38, 0x38),
    "sur": (0x08, 0x08, 0x16, 0x38),
    "ang": (0x01, 0x01, 0x38, 0x70),
    "evi": (0x01, 0x01, 0x0B, 0x70),
    "shy": (0x04, 0x04, 0x38, 0x70),
    "cun": (0x04, 0x01, 0x38, 0x38),
}


def test_stock_rows_match_emotions_ini():
    stock = {n: e for n, e in ex.EXPRESSIONS.items() if e.stock}
    assert set(stock) == set(STOCK_INI)
    for name, codes in STOCK_INI.items():
        c = stock[name].code
        assert (c.leb, c.reb, c.mou, c.eli) == codes, name


def test_disgust_is_a_custom_code_unlike_any_stock_face():
    dis = ex.for_emotion("disgust")
    assert not dis.stock and dis.name == "dis"
    assert all(dis.code != e.code for e in ex.EXPRESSIONS.values() if e.stock)
    # it must not look like anger: differs in brows, mouth and eyelids
    ang = ex.for_emotion("anger").code
    assert dis.code.leb != ang.leb and dis.code.mou != ang.mou and dis.code.eli != ang.eli


def test_emotion_names_and_default_mapping():
    assert ex.for_emotion("neutral").name == "neu"
    assert {ex.for_emotion(e).name for e in ex.PAPER_EMOTIONS} == {"hap", "shy", "dis", "ang"}
    assert tuple(ex.DEFAULT_TOUCH_TO_EMOTION) == TOUCH_CLASSES
    assert ex.DEFAULT_TOUCH_TO_EMOTION == {
        "hard": "happiness",
        "soft": "shyness",
        "caress": "disgust",
        "pinch": "anger",
    }
    assert ex.expression("HAP") is ex.expression("happiness")


@pytest.mark.parametrize("part,letter", [("leb", "L"), ("reb", "R"), ("mou", "M"), ("eli", "S")])
def test_raw_format_and_parse_round_trip_every_byte(part, letter):
    for value in range(256):
        raw = ex.format_raw(part, value)
        assert raw == f"{letter}{value:02X}"
        assert ex.parse_raw(raw) == (part, value)
        assert ex.parse_raw(raw.lower()) == (part, value)


def test_known_raw_examples():
    assert ex.parse_raw("L02") == ("leb", 2)
    assert ex.parse_raw("M0B") == ("mou", 0x0B)
    assert ex.parse_raw("S70") == ("eli", 0x70)
    assert ex.EXPRESSIONS["hap"].code.raw() == ("L02", "R02", "M0B", "S70")


def test_parse_code_both_forms_and_format_round_trip():
    a = ex.parse_code("leb=04,reb=01,mou=38,eli=38")
    b = ex.parse_code("L04, R01, M38, S38")
    c = ex.parse_code("eli=38h mou=38 reb=01 leb=04")  # any order, ini-style 38h
    assert a == b == c == ex.EXPRESSIONS["cun"].code
    assert ex.format_code(a) == "leb=04,reb=01,mou=38,eli=38"
    for e in ex.EXPRESSIONS.values():
        assert ex.parse_code(ex.format_code(e.code)) == e.code
        assert ex.parse_code(",".join(e.code.raw())) == e.code
    assert ex.find_expression(a).name == "cun"
    assert ex.find_expression(ex.FaceCode(0, 0, 0, 0)) is None


@pytest.mark.parametrize(
    "text,needle",
    [
        ("X02", "expected a letter L, R, M or S"),
        ("L2", "expected a letter"),
        ("LZZ", "not two hex digits"),
        ("M100", "expected a letter"),
        ("", "expected a letter"),
    ],
)
def test_invalid_raw_codes_are_rejected_clearly(text, needle):
    with pytest.raises(ConfigError, match=needle):
        ex.parse_raw(text)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("leb=04,reb=01,mou=38", "missing eli"),
        ("leb=04,leb=01,mou=38,eli=38", "leb given twice"),
        ("nose=01,leb=04,reb=01,mou=38,eli=38", "unknown part 'nose'"),
        ("leb=4G,reb=01,mou=38,eli=38", "part leb: '4G' is not two hex digits"),
        ("leb=100,reb=01,mou=38,eli=38", "not two hex digits"),
        ("   ", "empty face code"),
    ],
)
def test_invalid_face_codes_are_rejected_clearly(text, needle):
    with pytest.raises(ConfigError, match=needle):
        ex.parse_code(text)


def test_out_of_range_values_and_unknown_names_are_rejected():
    with pytest.raises(ConfigError, match="out of range"):
        ex.FaceCode(0, 0, 256, 0)
    with pytest.raises(ConfigError, match="out of range"):
        ex.format_raw("mou", -1)
    with pytest.raises(ConfigError, match="unknown face part"):
        ex.format_raw("nose", 1)
    with pytest.raises(ConfigError, match="unknown emotion 'joy'"):
        ex.for_emotion("joy")
    with pytest.raises(ConfigError, match="unknown face 'joy'"):
        ex.to_code("joy")
