"""The Foxglove layout shipped with the recorder (``docs/foxglove/touch_emotion_layout.json``).

Usage: ``python -m recorder.foxglove_layout [OUT.json]`` writes it (stdout without OUT); in
Foxglove: Layouts -> Import from file, then open a ``session.mcap`` or connect to a live session
(``touch-emotion run --foxglove``: Open connection -> Foxglove WebSocket ``ws://127.0.0.1:8765``).

Panels: the skin heat map (``/skin/heatmap``) and the robot's face (``/environment/face``) on the
left; the posterior per class (``/plot/posterior``, in the classes' colours of
``perception.constants.CLASS_COLORS``, with the threshold) over the decision confidence
(``/plot/decision``) in the middle; the decided touch per trial as state transitions and the log
(``/log``: decisions, trial marks, notes, warnings) on the right. Built here from the topic names
and colours of the recorder so the file cannot name a topic the recordings do not have (a test
compares the shipped file with this output).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from perception.constants import TOUCH_CLASSES, class_hex

from .topics import (
    TOPIC_FACE_IMAGE,
    TOPIC_HEATMAP,
    TOPIC_LOG,
    TOPIC_PLOT_DECISION,
    TOPIC_PLOT_POSTERIOR,
    TOPIC_PLOT_TRIAL,
)


def _split(direction: str, first: Any, second: Any, percent: float) -> dict[str, Any]:
    return {"direction": direction, "first": first, "second": second, "splitPercentage": percent}


def _series(topic: str, field: str, colour: str, label: str) -> dict[str, Any]:
    return {
        "value": f"{topic}.{field}",
        "enabled": True,
        "timestampMethod": "receiveTime",
        "color": colour,
        "label": label,
    }


def layout() -> dict[str, Any]:
    """The layout as Foxglove's layout JSON (``configById`` + the split tree)."""
    posterior = [_series(TOPIC_PLOT_POSTERIOR, c, class_hex(c), c) for c in TOUCH_CLASSES]
    posterior.append(_series(TOPIC_PLOT_POSTERIOR, "threshold", "#969696", "threshold"))
    plot_common = {
        "showLegend": True,
        "legendDisplay": "top",
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "minYValue": 0,
        "maxYValue": 1.05,
    }
    config = {
        "Image!skin": {"imageMode": {"imageTopic": TOPIC_HEATMAP}, "topic": TOPIC_HEATMAP},
        "Image!face": {"imageMode": {"imageTopic": TOPIC_FACE_IMAGE}, "topic": TOPIC_FACE_IMAGE},
        "Plot!posterior": {"title": "Posterior per class", "paths": posterior, **plot_common},
        "Plot!decision": {
            "title": "Decision confidence (1 = correct, 0 = wrong, -1 = no ground truth)",
            "paths": [
                _series(TOPIC_PLOT_DECISION, "confidence", "#e6e6e6", "confidence"),
                _series(TOPIC_PLOT_DECISION, "correct", "#56b4e9", "correct"),
            ],
            **{**plot_common, "minYValue": -1.05},
        },
        "StateTransitions!decided": {
            "paths": [
                {"value": f"{TOPIC_PLOT_TRIAL}.decided", "timestampMethod": "receiveTime", "label": "decided"},
                {"value": f"{TOPIC_PLOT_TRIAL}.instructed", "timestampMethod": "receiveTime", "label": "instructed"},
            ],
            "isSynced": True,
        },
        "RosOut!log": {"searchTerms": [], "minLogLevel": 1, "topicToRender": TOPIC_LOG},
    }
    tree = _split(
        "row",
        _split("column", "Image!skin", "Image!face", 55),
        _split(
            "row",
            _split("column", "Plot!posterior", "Plot!decision", 60),
            _split("column", "StateTransitions!decided", "RosOut!log", 30),
            55,
        ),
        34,
    )
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": tree,
    }


def topics(obj: Any = None) -> set[str]:
    """Every topic a layout refers to (message paths cut at their first field)."""
    obj = layout() if obj is None else obj
    out: set[str] = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in ("imageTopic", "topic", "topicToRender", "value") and isinstance(v, str):
                out.add(v.split(".", 1)[0])
            else:
                out |= topics(v)
    elif isinstance(obj, list):
        for v in obj:
            out |= topics(v)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = json.dumps(layout(), indent=2) + "\n"
    if argv:
        with open(argv[0], "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
