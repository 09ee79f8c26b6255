"""Typed events of the action layer's emotion controller."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class FaceChange:
    """The face shown by the robot changed (or was re-sent on request).

    Attributes:
        t: source time of the change, s.
        trial: trial whose decision caused it (None for the start state or a re-send).
        emotion: emotion name (e.g. ``"happiness"``, ``"neutral"``).
        expression: expression name in the code table (e.g. ``"hap"``).
        leb, reb, mou, eli: the iCub LED codes (left/right eyebrow, mouth masks; eyelid value), 0..255.
        commands: the RPC strings for ``/icub/face/emotions/in`` that show this expression.
        image: shape ``(H, W, 3)`` uint8 RGB rendering of the face.
        png: the same image as PNG bytes.
    """

    t: float
    trial: int | None
    emotion: str
    expression: str
    leb: int
    reb: int
    mou: int
    eli: int
    commands: tuple[str, ...]
    image: np.ndarray
    png: bytes
