"""Warming a session up: every first-call cost (lazy imports, caches, face renders) paid before
it starts, never at a decision."""

from __future__ import annotations

import numpy as np

from face_renderer.render import render_face, render_png
from perception.constants import SKIN_RATE_HZ
from perception.events import SkinFrame
from perception.layout import taxel_layout
from perception.sensation import Sensation


def warm_faces(controller) -> None:
    """Render every face the session can show before it starts, so no decision pays a first render."""
    for emotion in {"neutral", *controller.mapping.values()}:
        render_face(emotion, controller.size)
        render_png(emotion, controller.size)


def warm_pipeline(model, controller) -> None:
    """Pay every first-call cost (lazy imports, caches) before the session starts, not at a decision.

    Runs a throwaway sensation over a short constructed contact, the model on its features, and
    renders every face of the mapping; nothing of it is recorded.
    """
    part = "left_upper_arm"
    sens = Sensation((part,))
    values = np.zeros(taxel_layout(part).size, np.float32)
    touched = values.copy()
    touched[np.flatnonzero(taxel_layout(part).taxel)[:10]] = 120.0
    contacts = []
    for i in range(12):
        frame = SkinFrame(part, i, i / SKIN_RATE_HZ, 0.0, touched if 2 <= i < 8 else values)
        contacts += sens.update(frame)
    contacts += sens.flush()
    for c in contacts:
        model.log_likelihood(c.features(tuple(model.features))[None, :])
    model.log_likelihood(np.zeros((1, len(model.features))))
    warm_faces(controller)
