"""The one table of iCub face expression codes, emotion names and the raw code format.

Codes are those of the classic face board (``app/faceExpressions/conf/emotions.ini``, docs/icub.md
4.4): ``leb``/``reb``/``mou`` are 8-bit LED masks of the left eyebrow, right eyebrow and mouth;
``eli`` is the eyelid value ("% open" in the ini header: 0x38 half-closed, 0x70 wide open).

The raw face port takes one string per part, a letter and two hex digits (docs/icub.md 4.3):
``L02`` (left eyebrow), ``R02`` (right eyebrow), ``M0B`` (mouth), ``S70`` (eyelids). This module
parses and produces that format and the ``leb=04,reb=01,mou=38,eli=38`` form used on our CLI.

Disgust has no stock code. Our custom ``dis`` is ``leb=08, reb=01, mou=1A, eli=38``:

- brows asymmetric: the robot's left brow raised and arched (0x08, the top bar that ``sur``
  uses), its right brow pulled down at the inner end (0x01, the frown bar of ``ang``). A one-sided
  raised brow over a lowered one is the classic "ugh" look, and no stock expression combines
  these two bars, so it cannot be mistaken for one;
- mouth 0x1A: the centre bar with both the upper and the lower corner diagonals, a flat,
  tense grimace whose corners pull both ways (the upper lip raise of disgust) rather than the
  plain frown 0x38 that ``sad``/``ang``/``shy``/``cun`` share, so disgust and anger differ in the
  mouth as well as the brows;
- eyelids 0x38, half closed: disgust narrows the eyes (lid tightening), whereas ``ang`` opens
  them wide (0x70).

The robot's ini has no ``dis`` entry, so the controller sends it as raw per-part codes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from perception.constants import TOUCH_CLASSES
from perception.errors import ConfigError

#: Face parts in the order ``set all`` sends them (``setAll``: L, R, M, then S).
PARTS: tuple[str, ...] = ("leb", "reb", "mou", "eli")
#: Raw port letter of each part.
PART_LETTER: dict[str, str] = {"leb": "L", "reb": "R", "mou": "M", "eli": "S"}
LETTER_PART: dict[str, str] = {v: k for k, v in PART_LETTER.items()}
PART_DESCRIPTION: dict[str, str] = {
    "leb": "left eyebrow LED mask",
    "reb": "right eyebrow LED mask",
    "mou": "mouth LED mask",
    "eli": "eyelids, % open",
}


@dataclass(frozen=True)
class FaceCode:
    """The four classic-board codes of one face, each 0..255.

    Attributes:
        leb, reb: left / right eyebrow LED masks (bits 0..3 light the four bars, 0x08 on top).
        mou: mouth LED mask (bits 0..5 light segments; 0x40 and 0x80 light nothing).
        eli: eyelid value, percent open (0x38 = 56 % half closed, 0x70 and above = wide open).
    """

    leb: int
    reb: int
    mou: int
    eli: int

    def __post_init__(self) -> None:
        for part in PARTS:
            value = getattr(self, part)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFF:
                raise ConfigError(f"face code {part}={value!r} is out of range: each part is one byte, 00..FF")

    def raw(self) -> tuple[str, ...]:
        """The raw port strings in ``set all`` order, e.g. ``("L02", "R02", "M08", "S38")``."""
        return tuple(format_raw(part, getattr(self, part)) for part in PARTS)

    def __str__(self) -> str:
        return format_code(self)


@dataclass(frozen=True)
class Expression:
    """One row of the expression table.

    Attributes:
        name: three-letter name (the ini name for stock rows, e.g. ``"hap"``).
        emotion: the emotion it shows (e.g. ``"happiness"``).
        code: its LED codes.
        stock: True when the robot's ``emotions.ini`` has it (``set all <name>`` works).
        description: what the face looks like.
    """

    name: str
    emotion: str
    code: FaceCode
    stock: bool
    description: str


def _row(name: str, emotion: str, leb: int, reb: int, mou: int, eli: int, stock: bool, description: str) -> Expression:
    return Expression(name, emotion, FaceCode(leb, reb, mou, eli), stock, description)


#: The table: stock ``emotions.ini`` rows (copied exactly, docs/icub.md 4.4; the talking frames
#: ta1/ta2 leave parts unchanged and are not faces of their own) plus our custom disgust.
EXPRESSIONS: dict[str, Expression] = {
    e.name: e
    for e in (
        _row("neu", "neutral", 0x02, 0x02, 0x08, 0x38, True, "flat brows, straight mouth"),
        _row("hap", "happiness", 0x02, 0x02, 0x0B, 0x70, True, "flat brows, smile, eyes open"),
        _row("sad", "sadness", 0x02, 0x02, 0x38, 0x38, True, "flat brows, frown, eyes half closed"),
        _row("sur", "surprise", 0x08, 0x08, 0x16, 0x38, True, "raised brows, open mouth"),
        _row("ang", "anger", 0x01, 0x01, 0x38, 0x70, True, "V brows, frown, eyes wide"),
        _row("evi", "evil", 0x01, 0x01, 0x0B, 0x70, True, "V brows, smile"),
        _row("shy", "shyness", 0x04, 0x04, 0x38, 0x70, True, "worried brows, frown"),
        _row("cun", "cunning", 0x04, 0x01, 0x38, 0x38, True, "one worried and one V brow, frown"),
        _row(
            "dis",
            "disgust",
            0x08,
            0x01,
            0x1A,
            0x38,
            False,
            "custom: one brow raised, one lowered, tense grimace, eyes narrowed",
        ),
    )
}

#: Emotion name -> expression name. ``neutral`` is the start state.
EMOTIONS: dict[str, str] = {e.emotion: e.name for e in EXPRESSIONS.values()}
NEUTRAL: str = "neutral"
#: The paper's four emotions (section II-D).
PAPER_EMOTIONS: tuple[str, ...] = ("happiness", "shyness", "disgust", "anger")

#: Paper's conclusion, in order: hard -> happiness, soft -> shyness, caress -> disgust, pinch -> anger.
DEFAULT_TOUCH_TO_EMOTION: dict[str, str] = dict(zip(TOUCH_CLASSES, PAPER_EMOTIONS, strict=True))


def expression(name: str) -> Expression:
    """The table row for an expression name (``"hap"``) or an emotion name (``"happiness"``)."""
    key = str(name).strip().lower()
    if key in EXPRESSIONS:
        return EXPRESSIONS[key]
    if key in EMOTIONS:
        return EXPRESSIONS[EMOTIONS[key]]
    raise ConfigError(
        f"unknown expression or emotion {name!r}; known: {', '.join(EXPRESSIONS)} or {', '.join(EMOTIONS)}"
    )


def for_emotion(emotion: str) -> Expression:
    """The table row showing an emotion name; raises ``ConfigError`` for an unknown emotion."""
    key = str(emotion).strip().lower()
    if key not in EMOTIONS:
        raise ConfigError(f"unknown emotion {emotion!r}; known emotions: {', '.join(EMOTIONS)}")
    return EXPRESSIONS[EMOTIONS[key]]


# --- raw code format --------------------------------------------------------------------------
_HEX2 = re.compile(r"[0-9A-Fa-f]{2}")


def _parse_byte(text: str, what: str) -> int:
    digits = text.strip()
    if digits[-1:] in ("h", "H"):  # the ini writes 38h
        digits = digits[:-1]
    if not _HEX2.fullmatch(digits):
        raise ConfigError(f"{what}: {text!r} is not two hex digits 00..FF (e.g. 02, 0B, 38)")
    return int(digits, 16)


def format_raw(part: str, value: int) -> str:
    """One raw port string: ``format_raw("mou", 0x0B) == "M0B"``."""
    if part not in PART_LETTER:
        raise ConfigError(f"unknown face part {part!r}; parts: {', '.join(PARTS)}")
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFF:
        raise ConfigError(f"face code {part}={value!r} is out of range: one byte, 00..FF")
    return f"{PART_LETTER[part]}{value:02X}"


def parse_raw(text: str) -> tuple[str, int]:
    """Parse one raw port string: ``parse_raw("M0B") == ("mou", 0x0B)``.

    Raises:
        ConfigError: not a part letter L/R/M/S followed by two hex digits.
    """
    s = str(text).strip()
    if len(s) != 3 or s[0].upper() not in LETTER_PART:
        raise ConfigError(
            f"invalid raw face code {text!r}: expected a letter L, R, M or S and two hex digits, e.g. L02, M0B, S70"
        )
    return LETTER_PART[s[0].upper()], _parse_byte(s[1:], f"invalid raw face code {text!r}")


def parse_code(text: str) -> FaceCode:
    """Parse a whole face: ``"leb=04,reb=01,mou=38,eli=38"`` or raw ``"L04,R01,M38,S38"``.

    Every part must be given exactly once (commas or spaces separate them).

    Raises:
        ConfigError: unknown part, bad hex, a part missing or given twice.
    """
    items = [t for t in re.split(r"[,\s]+", str(text).strip()) if t]
    if not items:
        raise ConfigError("empty face code; expected e.g. leb=04,reb=01,mou=38,eli=38")
    values: dict[str, int] = {}
    for item in items:
        if "=" in item:
            part, _, val = item.partition("=")
            part = part.strip().lower()
            if part not in PART_LETTER:
                raise ConfigError(f"invalid face code {text!r}: unknown part {part!r}; parts: {', '.join(PARTS)}")
            value = _parse_byte(val, f"invalid face code {text!r}, part {part}")
        else:
            part, value = parse_raw(item)
        if part in values:
            raise ConfigError(f"invalid face code {text!r}: part {part} given twice")
        values[part] = value
    missing = [p for p in PARTS if p not in values]
    if missing:
        raise ConfigError(
            f"invalid face code {text!r}: missing {', '.join(missing)} "
            "(give all of leb, reb, mou, eli, e.g. leb=04,reb=01,mou=38,eli=38)"
        )
    return FaceCode(**values)


def format_code(code: FaceCode) -> str:
    """``"leb=04,reb=01,mou=38,eli=38"`` (the inverse of ``parse_code``)."""
    return ",".join(f"{p}={getattr(code, p):02X}" for p in PARTS)


def to_code(spec: FaceCode | Expression | str) -> FaceCode:
    """A face code from a ``FaceCode``, an ``Expression``, an expression or emotion name, or a
    code string (``"leb=04,..."`` / ``"L04,R01,M38,S38"``)."""
    if isinstance(spec, FaceCode):
        return spec
    if isinstance(spec, Expression):
        return spec.code
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in EXPRESSIONS or key in EMOTIONS:
            return expression(key).code
        if "=" in key or "," in key or " " in key:
            return parse_code(spec)
        raise ConfigError(
            f"unknown face {spec!r}: give an expression ({', '.join(EXPRESSIONS)}), an emotion "
            f"({', '.join(EMOTIONS)}) or a code like leb=04,reb=01,mou=38,eli=38"
        )
    raise ConfigError(f"cannot make a face code from {type(spec).__name__}")


def find_expression(code: FaceCode) -> Expression | None:
    """The table row with exactly this code, if any."""
    for e in EXPRESSIONS.values():
        if e.code == code:
            return e
    return None
