"""XDF files (LabRecorder's recordings of Lab Streaming Layer streams) as labelled touch recordings.

An ``.xdf`` file holding one tactile stream (type ``Tactile``) and marker streams that label the
touches is read into the import format's ``ImportRecording`` (``sessions.sources.formats.reader``
dispatches ``.xdf`` here), so every reader of an import file takes it: ``run --source recorded:``,
``collect``, ``import --check``, ``train/evaluate/calibrate --from`` (docs/formats.md section 3).

- Read with pyxdf, its clock synchronisation on (each stream's recorded clock offsets map its
  stamps onto the recording machine's LSL clock) and its de-jittering of regular streams broken at
  every stamp step over 1.5 periods (``GAP_PERIODS``, as the ``lsl`` source counts lost frames), so a
  gap stays a gap instead of being smoothed over.
- The tactile stream's layout: our own description (``SkinOutlet``: ``touch_emotion/parts``, one
  part), else the XDF channel locations (``channels/channel/location/X,Y``, mm), else an error.
- Labels come from string marker streams: this product's own events (``run --lsl-markers``: JSON
  ``{"event": "TrialStart", "instructed": ..., "trial": ...}`` opens a touch, ``TrialEnd`` closes it)
  or plain markers ``touch:<label>`` (opens) and ``touch:end`` (closes), e.g. from an operator's keys.
  A segment runs from its opening marker's stamp to its closing one's; other markers are ignored.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import LSL_TACTILE_TYPE, SKIN_PART_SIZES
from perception.layout import layout_from_dict, taxel_layout
from .validation import Problems, check_and_build

#: A stamp step over this many periods of the nominal rate breaks pyxdf's de-jittering (lost frames).
GAP_PERIODS = 1.5
#: Plain touch markers: ``touch:<label>`` opens a labelled touch, ``touch:end`` closes it.
PLAIN_PREFIX, PLAIN_END = "touch:", "touch:end"


def _first(node: Any, *path: str) -> Any:
    """pyxdf's XML-as-dicts-of-lists, followed down ``path`` (first child each step); None where absent."""
    for key in path:
        if not isinstance(node, dict) or not node.get(key):
            return None
        node = node[key][0]
    return node


def _all(node: Any, key: str) -> list:
    return list(node.get(key) or []) if isinstance(node, dict) else []


def _text(node: Any) -> str:
    return "" if node is None else str(node)


def _layout(stream: dict, where: str, probs) -> tuple[str | None, np.ndarray | None, str | None]:
    """``(part, positions, layout name)`` of a tactile stream (``part`` for an iCub part)."""
    info, n = stream["info"], int(_text(_first(stream["info"], "channel_count")) or 0)
    parts = _all(_first(info, "desc", "touch_emotion", "parts"), "part")
    if parts:
        if len(parts) > 1:
            names = ", ".join(_text(_first(p, "name")) for p in parts)
            probs.add(
                f"{where} carries {len(parts)} parts ({names}); a recording holds one array: record one part "
                "per stream (simulate-skin --lsl NAME --parts PART)"
            )
            return None, None, None
        name, layout = _text(_first(parts[0], "name")), _text(_first(parts[0], "layout"))
        if name in SKIN_PART_SIZES:
            return name, None, None
        try:
            name = layout_from_dict(json.loads(layout), where) if layout else name
            return None, np.asarray(taxel_layout(name).positions, np.float32), name
        except ValueError as exc:  # BadInputError is one; so is a JSON error; ConfigError: unknown name
            probs.add(f"{where} describes part {name!r} with a layout that cannot be read ({exc})")
            return None, None, None
    channels = _all(_first(info, "desc", "channels"), "channel")
    xy = []
    for ch in channels:
        try:
            xy.append((float(_text(_first(ch, "location", "X"))), float(_text(_first(ch, "location", "Y")))))
        except ValueError:
            break
    if len(channels) == n and len(xy) == n:
        return None, np.asarray(xy, np.float32), re.sub(r"[^A-Za-z0-9_\-]", "_", _text(_first(info, "name")))[:64]
    probs.add(
        f"{where} ({n} channels) names no skin part (touch_emotion/parts) and gives no location X, Y per "
        "channel (channels/channel/location): its taxel layout is unknown"
    )
    return None, None, None


def _marker_events(stream: dict) -> list[tuple[float, str, str | None, int | None]]:
    """``(stamp, "open" | "close", label, trial)`` of one string stream's touch markers."""
    out = []
    for stamp, sample in zip(stream["time_stamps"], stream["time_series"]):
        text = str(sample[0]) if len(sample) else ""
        if text.startswith("{"):
            try:
                d = json.loads(text)
            except ValueError:
                continue
            if not isinstance(d, dict):
                continue
            trial = d.get("trial") if isinstance(d.get("trial"), int) else None
            if d.get("event") == "TrialStart" and d.get("instructed"):
                out.append((float(stamp), "open", str(d["instructed"]), trial))
            elif d.get("event") == "TrialEnd":
                out.append((float(stamp), "close", None, trial))
        elif text == PLAIN_END:
            out.append((float(stamp), "close", None, None))
        elif text.startswith(PLAIN_PREFIX) and len(text) > len(PLAIN_PREFIX):
            out.append((float(stamp), "open", text[len(PLAIN_PREFIX) :].strip(), None))
    return out


def _segments(events, where: str, probs) -> list[tuple[float, float, str, int]]:
    """Labelled segments from open / close markers in time order: a touch opened while another is
    open, or a close with none open, is a problem naming its stamp."""
    segs, open_ = [], None
    for stamp, what, label, trial in sorted(events, key=lambda e: e[0]):
        if what == "open":
            if open_ is not None:
                probs.add(
                    f"{where}: touch {label!r} opened at {stamp:.3f} s while {open_[1]!r} "
                    f"(opened at {open_[0]:.3f} s) is not closed"
                )
                return []
            open_ = (stamp, label, trial if trial is not None else len(segs) + 1)
        elif open_ is not None:
            segs.append((open_[0], stamp, open_[1], int(open_[2])))
            open_ = None
    if open_ is not None:
        probs.add(f"{where}: touch {open_[1]!r} opened at {open_[0]:.3f} s is never closed")
    return segs


def read_xdf(path: Path, probs: Problems, allow_unknown_labels: bool, build=True):
    """The ``ImportRecording`` of an XDF file (None with problems added to ``probs``, the
    import format's ``Problems``); ``build`` as in ``validation.check_and_build``."""
    import pyxdf  # imported when an XDF file is read (slow to import, rarely needed)

    try:
        header_streams = pyxdf.resolve_streams(str(path))
    except Exception as exc:  # pyxdf raises plain Exceptions (struct, XML, EOF) on a damaged file
        probs.add(f"not a readable XDF file ({type(exc).__name__}: {exc})")
        return None
    tactile = [s for s in header_streams if str(s.get("type", "")).lower() == LSL_TACTILE_TYPE.lower()]
    if not tactile:
        found = ", ".join(f"{s.get('name')!r} ({s.get('type')})" for s in header_streams) or "none"
        probs.add(f"no tactile stream (type {LSL_TACTILE_TYPE}) in the file; streams: {found}")
        return None
    if len(tactile) > 1:
        probs.add(
            f"{len(tactile)} tactile streams ({', '.join(repr(s.get('name')) for s in tactile)}); "
            "a recording holds one array"
        )
        return None
    rate = float(tactile[0].get("nominal_srate") or 0)
    if rate <= 0:
        probs.add(f"tactile stream {tactile[0].get('name')!r} has no nominal rate (an irregular stream)")
        return None
    try:
        streams, _ = pyxdf.load_xdf(
            str(path),
            synchronize_clocks=True,
            dejitter_timestamps=True,
            jitter_break_threshold_seconds=GAP_PERIODS / rate,
            jitter_break_threshold_samples=GAP_PERIODS,
            verbose=False,
        )
    except Exception as exc:
        probs.add(f"not a readable XDF file ({type(exc).__name__}: {exc})")
        return None
    skin = next(s for s in streams if s["info"]["stream_id"] == tactile[0]["stream_id"])
    name = _text(_first(skin["info"], "name"))
    where = f"tactile stream {name!r}"
    part, positions, layout = _layout(skin, where, probs)
    frames = np.asarray(skin["time_series"])
    if frames.ndim != 2 or frames.dtype.kind not in "fiu":
        probs.add(f"{where} holds {frames.dtype} samples of shape {frames.shape}, not numbers")
        return None
    events = []
    markers = []
    for s in streams:
        if _text(_first(s["info"], "channel_format")) == "string":
            found = _marker_events(s)
            if found:
                markers.append(_text(_first(s["info"], "name")))
            events += found
    segs = _segments(events, "markers", probs)
    meta: dict[str, Any] = {
        "source": "xdf",
        "tactile_stream": name,
        "marker_streams": markers,
        "rate_hz": rate,
        "clock_offsets": int(len(skin.get("clock_times") or [])),
    }
    if layout:
        meta["layout"] = layout
    ours = next((s for s in streams if _first(s["info"], "desc", "touch_emotion", "session_id") is not None), None)
    if ours is not None:
        te = _first(ours["info"], "desc", "touch_emotion")
        meta["session_id"] = _text(_first(te, "session_id"))
        meta["pseudonym"] = _text(_first(te, "participant"))
    if probs.items:
        return None
    return check_and_build(
        probs,
        frames,
        np.asarray(skin["time_stamps"], np.float64),
        None,
        part,
        positions,
        None,
        np.array([s[0] for s in segs], float) if segs else None,
        np.array([s[1] for s in segs], float) if segs else None,
        np.array([s[2] for s in segs], str) if segs else None,
        np.array([s[3] for s in segs], np.int64) if segs else None,
        meta,
        str(path),
        allow_unknown_labels,
        build,
    )
