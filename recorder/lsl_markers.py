"""The session's events as a Lab Streaming Layer marker stream (``run --lsl-markers [NAME]``).

A consumer beside the recorder (``recorder.fanout.EventFanout`` hands it every event the recorder
gets): each event but the raw skin frames becomes one sample of an irregular-rate string stream,
the event's JSON object (``{"event": "<class>", **event.to_dict()}``, the journal's and the MCAP's
vocabulary, encoded by ``recorder.json_encoding.dumps``), stamped on this machine's LSL clock: with
``pylsl.local_clock()`` at the moment the event is handed on, or, when the session's own clock is
the LSL clock (an ``lsl:`` source: a frame's ``t`` is its LSL stamp plus the clock offset), with the
event's own time, so a marker sits exactly where the session's files put the event, however
late the session got to it (frames that queued while the recorder opened, a loaded machine). LabRecorder records it beside the lab's other streams (EEG, eye
tracking, video markers) on one clock; ``sessions.sources.formats.xdf_reader`` reads such a file back.

The stream (type ``Markers``, 1 channel, ``cf_string``, rate 0) describes itself in
``<desc><touch_emotion>``: the session id, the participant's pseudonym, the software version and
the encoding (the protocol, source and the rest are in the ``SessionStart`` marker's metadata). ``configure_liblsl(quiet=True)``
keeps liblsl's start-up INFO lines off stderr (``--quiet`` / ``--json``).
"""

from __future__ import annotations

import configparser
import math
import os
from pathlib import Path
from typing import Any

from perception.constants import LSL_MARKER_NAME, LSL_MARKER_TYPE
from perception.errors import RecordingError
from perception.events import SkinFrame
from recorder.json_encoding import dumps

MARKER_TYPE, DEFAULT_MARKER_NAME = LSL_MARKER_TYPE, LSL_MARKER_NAME
#: The JSON key naming the event class in a marker (the rest are the event's ``to_dict()`` fields).
EVENT_KEY = "event"


def _liblsl_config_file() -> Path | None:
    """The configuration file liblsl would read, in its own search order (api_config.cpp)."""
    env = os.environ.get("LSLAPICFG")
    if env:
        return Path(env)
    for p in (Path("lsl_api.cfg"), Path.home() / "lsl_api" / "lsl_api.cfg", Path("/etc/lsl_api/lsl_api.cfg")):
        if p.is_file():
            return p
    return None


class _CaseSensitiveConfig(configparser.ConfigParser):
    """liblsl's keys are case-sensitive (ResolveScope, KnownPeers): keep them as written."""

    def optionxform(self, optionstr: str) -> str:
        return optionstr


def configure_liblsl(quiet: bool) -> None:
    """Before liblsl's first use in this process: with ``quiet``, its log level at warnings, so its
    two start-up INFO lines (config loaded, build) stay off stderr; warnings and errors still show.

    The configuration liblsl would read (``$LSLAPICFG``, ./lsl_api.cfg, ~/lsl_api/lsl_api.cfg,
    /etc/lsl_api/lsl_api.cfg) is kept, with ``[log] level = -1`` added unless it sets a level itself
    (liblsl refuses a duplicate key). A file that cannot be read as INI is left to liblsl.
    """
    if not quiet:
        return
    cfg = _CaseSensitiveConfig(interpolation=None)
    path = _liblsl_config_file()
    if path is not None:
        try:
            cfg.read_string(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, configparser.Error):
            return  # liblsl reports its own problem with the file
    if not cfg.has_section("log"):
        cfg.add_section("log")
    if cfg.has_option("log", "level"):
        return
    cfg.set("log", "level", "-1")
    import pylsl

    pylsl.set_config_content(
        "\n".join(f"[{s}]\n" + "".join(f"{k} = {v}\n" for k, v in cfg.items(s)) for s in cfg.sections())
    )


def marker_dict(event: Any) -> dict[str, Any]:
    """The marker of one event: its class name under ``"event"``, then its ``to_dict()`` fields."""
    return {EVENT_KEY: type(event).__name__, **event.to_dict()}


class MarkerOutlet:
    """The session's events as an LSL marker stream.

    Args:
        name: the stream's name (``--lsl-markers NAME``).
        session_id, participant: named in the stream's description (the pseudonym, never a name).
        software: the software version (``touch-emotion`` package version).

        event_clock: the session's source clock is this machine's LSL clock: stamp each event with
            its own time (``t``, a contact's ``t_end``); events without one (``SessionStart``) and
            every event otherwise are stamped with ``pylsl.local_clock()`` when handed on.

    ``record(event)``: every event but ``SkinFrame`` is pushed; ``close()`` ends the stream.
    ``pushed`` counts the markers sent.
    """

    def __init__(
        self, name: str, *, session_id: str, participant: str, software: str, event_clock: bool = False
    ) -> None:
        import pylsl

        self._dumps, self._local_clock = dumps, pylsl.local_clock
        self.name = str(name)
        self.event_clock = bool(event_clock)
        info = pylsl.StreamInfo(
            self.name, MARKER_TYPE, 1, pylsl.IRREGULAR_RATE, pylsl.cf_string, f"touch-emotion-markers-{session_id}"
        )
        te = info.desc().append_child("touch_emotion")
        te.append_child_value("session_id", str(session_id))
        te.append_child_value("participant", str(participant))
        te.append_child_value("software", f"touch-emotion {software}")
        te.append_child_value(
            "stamps",
            "the event's own time (the session runs on this LSL clock)"
            if event_clock
            else "when the session handled the event",
        )
        te.append_child_value(
            "encoding",
            f'one JSON object per event: {{"{EVENT_KEY}": class name, ...the event\'s fields (recorder/schemas.py)}}',
        )
        ch = info.desc().append_child("channels").append_child("channel")
        ch.append_child_value("label", "event")
        ch.append_child_value("type", "Markers")
        ch.append_child_value("format", "JSON")
        try:
            # a buffer long enough for LabRecorder to reconnect without losing markers (6 min, liblsl's default)
            self.outlet = pylsl.StreamOutlet(info, chunk_size=1, max_buffered=360)
        except Exception as exc:
            raise RecordingError(f"cannot open the LSL marker stream {self.name!r}: {exc}") from None
        self.info = info
        self.pushed = 0
        self.failed = 0

    def wait_for_consumer(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a consumer (LabRecorder) to connect: LSL sends a new consumer
        only what is pushed after it connects, so the session's first events need one. True when
        one is connected."""
        if timeout_s <= 0:
            return bool(self.outlet.have_consumers())
        return bool(self.outlet.wait_for_consumers(float(timeout_s)))

    def record(self, event: Any) -> None:
        if isinstance(event, SkinFrame) or self.outlet is None:
            return  # the frames are the tactile stream's business, not markers
        stamp = self._stamp(event)
        try:
            self.outlet.push_sample([self._dumps(marker_dict(event)).decode()], stamp)
            self.pushed += 1
        except Exception:  # a marker that cannot be sent never stops the session (counted)
            self.failed += 1

    def _stamp(self, event: Any) -> float:
        if self.event_clock:
            t = getattr(event, "t", getattr(event, "t_end", None))
            if isinstance(t, (int, float)) and math.isfinite(t):
                return float(t)
        return self._local_clock()

    def close(self, *_: Any, **__: Any) -> None:
        self.outlet = None  # pylsl closes the outlet when it is collected
