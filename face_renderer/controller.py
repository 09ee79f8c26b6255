"""The emotion controller (paper II-D, action layer): decided touch -> emotion -> iCub face.

It holds the robot's current emotion. A decided trial maps its touch class to an emotion
(``S_emotional = facial_expressions(c_hat)``, eq. 6); an undecided (forced) trial keeps the face.
A ``FaceChange`` is emitted only when the emotion changes, at ``start`` (neutral) or on ``resend``.

It also builds the RPC strings the real robot takes on ``/icub/face/emotions/in`` (docs/icub.md
4.2/4.3); sending them over YARP belongs to the live face sink, not here.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

from perception.constants import TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError
from perception.events import Decision, FaceChange

from .expressions import (
    DEFAULT_TOUCH_TO_EMOTION,
    EMOTIONS,
    EXPRESSIONS,
    NEUTRAL,
    PARTS,
    Expression,
    FaceCode,
    expression as lookup_expression,
    for_emotion,
)
from .render import check_size, render_face, render_png

#: Parts ``set <part> <name>`` takes (``all`` sets every part).
SET_PARTS: tuple[str, ...] = ("mou", "eli", "leb", "reb", "all")


def set_command(part: str, name: str) -> str:
    """``set <part> <name>`` for a stock expression name, e.g. ``set_command("mou", "sad")``.

    Raises:
        ConfigError: unknown part, or a name the robot's ``emotions.ini`` does not have.
    """
    if part not in SET_PARTS:
        raise ConfigError(f"unknown face part {part!r} for set; parts: {', '.join(SET_PARTS)}")
    expr = EXPRESSIONS.get(name)
    if expr is None or not expr.stock:
        stock = [e.name for e in EXPRESSIONS.values() if e.stock]
        raise ConfigError(
            f"{name!r} is not in the robot's emotions.ini; stock names: {', '.join(stock)} "
            "(send custom faces with raw codes)"
        )
    return f"set {part} {name}"


def face_commands(expression: Expression | str, raw: bool = False) -> tuple[str, ...]:
    """The RPC strings that show an expression on ``/icub/face/emotions/in``.

    A stock expression is one ``set all <name>``. A custom one (disgust), or any expression when
    ``raw`` is True, is sent part by part as raw codes in the order ``set all`` uses:
    ``set raw L..``, ``set raw R..``, ``set raw M..``, ``set raw S..``. Raw codes do not depend on
    the robot's ini (older copies have ang and evi swapped, docs/icub.md 4.4).

    Args:
        expression: an ``Expression`` or an expression / emotion name.
        raw: force raw per-part codes for stock expressions too.
    """
    expr = expression if isinstance(expression, Expression) else lookup_expression(expression)
    if expr.stock and not raw:
        return (set_command("all", expr.name),)
    return raw_commands(expr.code)


def raw_commands(code: FaceCode) -> tuple[str, ...]:
    """``set raw`` strings for any face code, in ``set all`` order (L, R, M, S)."""
    return tuple(f"set raw {raw}" for raw in code.raw())


def load_mapping(source: Mapping[str, str] | str | os.PathLike | None) -> dict[str, str]:
    """A validated touch class -> emotion mapping.

    Args:
        source: None (the paper's default), a mapping, a path to a JSON file holding one object
            (``{"hard": "happiness", ...}``), or a CLI string ``"hard=happiness,soft=shyness,..."``.

    Returns:
        dict with exactly the keys of ``TOUCH_CLASSES``, in that order, values emotion names.

    Raises:
        ConfigError: unreadable or non-JSON file, a class missing, an unknown class or emotion.
    """
    if source is None:
        return dict(DEFAULT_TOUCH_TO_EMOTION)
    where = "mapping"
    if isinstance(source, Mapping):
        data = dict(source)
    else:
        text = os.fspath(source)
        if isinstance(source, os.PathLike) or text.lower().endswith(".json") or os.path.isfile(text):
            where = f"mapping file {text}"
            try:
                with open(text, encoding="utf-8") as f:
                    data = json.load(f)
            except FileNotFoundError:
                raise ConfigError(f"{where}: file not found") from None
            except (OSError, UnicodeDecodeError) as exc:
                raise ConfigError(f"{where}: cannot read it ({exc})") from None
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
            if not isinstance(data, dict):
                raise ConfigError(f"{where}: expected a JSON object of touch class -> emotion")
        else:
            data = {}
            for item in (t.strip() for t in text.split(",")):
                if not item:
                    continue
                key, sep, value = item.partition("=")
                if not sep:
                    raise ConfigError(
                        f"mapping {text!r}: expected touch=emotion pairs separated by commas, "
                        "e.g. hard=happiness,soft=shyness,caress=disgust,pinch=anger"
                    )
                if key.strip() in data:
                    raise ConfigError(f"mapping {text!r}: touch {key.strip()!r} given twice")
                data[key.strip()] = value.strip()
    return validate_mapping(data, where)


def validate_mapping(mapping: Mapping[str, str], where: str = "mapping") -> dict[str, str]:
    """Check that every touch class is mapped to a known emotion; returns a clean copy."""
    unknown = [k for k in mapping if k not in TOUCH_CLASSES]
    if unknown:
        raise ConfigError(
            f"{where}: unknown touch class {', '.join(map(repr, unknown))}; classes: {', '.join(TOUCH_CLASSES)}"
        )
    missing = [c for c in TOUCH_CLASSES if c not in mapping]
    if missing:
        raise ConfigError(f"{where}: no emotion for touch {', '.join(missing)} (map every class)")
    out: dict[str, str] = {}
    for touch in TOUCH_CLASSES:
        emotion = mapping[touch]
        if not isinstance(emotion, str) or emotion.strip().lower() not in EMOTIONS:
            raise ConfigError(
                f"{where}: unknown emotion {emotion!r} for touch {touch!r}; emotions: {', '.join(EMOTIONS)}"
            )
        out[touch] = emotion.strip().lower()
    return out


class EmotionController:
    """Holds the robot's emotion and turns decisions into ``FaceChange`` events.

    Args:
        mapping: touch class -> emotion (anything ``load_mapping`` takes); default the paper's
            hard -> happiness, soft -> shyness, caress -> disgust, pinch -> anger.
        size: size of the rendered face image in each event, px (64..4096).
        raw_commands: send every expression as raw per-part codes (see ``face_commands``).

    Attributes:
        mapping: the validated mapping.
        emotion: the current emotion name (``"neutral"`` until a decision changes it).
    """

    def __init__(self, mapping=None, size: int = 256, raw_commands: bool = False) -> None:
        self.mapping: dict[str, str] = load_mapping(mapping)
        self.size: int = check_size(size)
        self.raw_commands: bool = bool(raw_commands)
        self.emotion: str = NEUTRAL

    @property
    def expression(self) -> Expression:
        """The table row of the current emotion."""
        return for_emotion(self.emotion)

    def emotion_for(self, touch: str) -> str:
        """The emotion a decided touch class maps to."""
        try:
            return self.mapping[touch]
        except KeyError:
            raise BadInputError(f"unknown touch class {touch!r}; classes: {', '.join(TOUCH_CLASSES)}") from None

    def start(self, t: float) -> FaceChange:
        """Show the start state (neutral) and return its event."""
        self.emotion = NEUTRAL
        return self._event(t, None)

    def on_decision(self, decision: Decision, t: float | None = None) -> FaceChange | None:
        """Apply a decision; returns the change, or None if undecided or the emotion is unchanged.

        Args:
            decision: the trial's ``Decision``; ``touch`` None (forced) keeps the current face.
            t: event time, s (default ``decision.t``).
        """
        if decision.touch is None:
            return None
        emotion = self.emotion_for(decision.touch)
        if emotion == self.emotion:
            return None
        self.emotion = emotion
        return self._event(decision.t if t is None else t, decision.trial)

    def resend(self, t: float) -> FaceChange:
        """The current face again (e.g. after the robot's face module restarted)."""
        return self._event(t, None)

    def commands(self) -> tuple[str, ...]:
        """RPC strings for the current face."""
        return face_commands(self.expression, raw=self.raw_commands)

    def _event(self, t: float, trial: int | None) -> FaceChange:
        expr = self.expression
        code = expr.code
        return FaceChange(
            t=float(t),
            trial=trial,
            emotion=self.emotion,
            expression=expr.name,
            **{p: getattr(code, p) for p in PARTS},
            commands=face_commands(expr, raw=self.raw_commands),
            image=render_face(code, self.size),
            png=render_png(code, self.size),
        )
