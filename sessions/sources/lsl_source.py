"""Live skin over Lab Streaming Layer: ``lsl`` source (``--source lsl:<name>``) and its outlet.

A skin stream is an LSL stream of ``float32`` samples. One sample holds one frame of each part
the stream carries, concatenated in order; the parts are named in the stream's description
(``<desc><touch_emotion><parts><part><name>left_upper_arm</name><size>768</size></part>...``), as
``SkinOutlet`` (and ``touch-emotion simulate-skin --lsl``) writes it. A stream from elsewhere
without that description is read as the ``parts`` the caller names (sizes must add up).

Time: LSL stamps a sample on the sender's ``local_clock``. The source asks the inlet for the
clock offset to this machine (``time_correction``) at the start and every ``clock_update_s``, and
gives ``SkinFrame.t = stamp + offset`` (this machine's LSL clock, s); the offsets used are kept in
``clock_offsets`` (and the first in the description) so the session can record them.

LSL has no sequence numbers: ``seq`` is a local count that skips over the frames missing where
the stamps jump by more than 1.5 periods, and a ``StreamGap`` is emitted there. When no sample
arrives for ``stall_s`` the source says so (``on_status``) and the inlet keeps trying to recover
the stream (pylsl ``recover=True``); the gap is reported when samples come back.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from perception.constants import LSL_TACTILE_TYPE, SKIN_PART_SIZES, SKIN_RATE_HZ
from perception.errors import BadInputError, ConfigError, TouchEmotionError
from perception.layout import layout_from_dict, layout_to_dict, part_size, taxel_layout
from perception.events import SkinFrame, StreamGap
from sessions.sources.base import IDLE_POLL_S, SourceIdle

#: LSL stream type of our skin streams.
LSL_TYPE = LSL_TACTILE_TYPE


class LslError(TouchEmotionError):
    """An LSL stream that cannot be found or used."""


def _check_parts(parts: Sequence[str]) -> tuple[str, ...]:
    parts = tuple(parts)
    if not parts:
        raise ConfigError("an LSL skin stream needs at least one part")
    for p in parts:
        if part_size(p) is None:
            raise ConfigError(
                f"unknown skin part {p!r}; known parts: {', '.join(SKIN_PART_SIZES)} "
                "(another array: give its taxel positions with --layout FILE)"
            )
    if len(set(parts)) != len(parts):
        raise ConfigError(f"a part appears twice: {parts}")
    return parts


def stream_info(name: str, parts: Sequence[str], rate_hz: float = SKIN_RATE_HZ, source_id: str | None = None):
    """A ``pylsl.StreamInfo`` for a skin stream of ``parts`` (float32, channels = the parts' sizes);
    an array that is not an iCub part is described with its layout (``perception.layout.layout_to_dict``
    as JSON), so a reader needs no positions file."""
    import pylsl

    parts = _check_parts(parts)
    n = sum(part_size(p) for p in parts)
    info = pylsl.StreamInfo(name, LSL_TYPE, n, float(rate_hz), pylsl.cf_float32, source_id or f"touch-emotion-{name}")
    node = info.desc().append_child("touch_emotion").append_child("parts")
    for p in parts:
        child = node.append_child("part")
        child.append_child_value("name", p)
        child.append_child_value("size", str(part_size(p)))
        if p not in SKIN_PART_SIZES:
            child.append_child_value("layout", json.dumps(layout_to_dict(p)))
    info.desc().append_child_value("unit", CHANNEL_UNIT)
    describe_channels(info, parts)
    return info


#: The unit of every skin channel (XDF ``channels/channel/unit``).
CHANNEL_UNIT = "iCub *_comp value (0 = no touch .. 255)"


def describe_channels(info, parts: Sequence[str]) -> None:
    """The XDF channel meta-data LabRecorder and pyxdf users read (``<desc><channels><channel>``, one
    per value, in sample order): ``label`` (``<part>:<index>``), ``unit``, ``type`` (``Tactile`` for a
    pressure taxel, ``Thermal`` for a thermal pad, ``Unused`` for an absent slot), ``part`` and
    ``location`` (``X``, ``Y``, ``Z`` in mm, the part's layout; Z = 0: the layout is the skin
    unrolled flat)."""
    channels = info.desc().append_child("channels")
    for part in parts:
        lay = taxel_layout(part)
        kinds = np.where(lay.taxel, "Tactile", np.where(lay.thermal, "Thermal", "Unused"))
        xy = np.round(np.asarray(lay.positions, dtype=np.float64), 3)
        for i in range(lay.size):
            ch = channels.append_child("channel")
            ch.append_child_value("label", f"{part}:{i}")
            ch.append_child_value("unit", CHANNEL_UNIT)
            ch.append_child_value("type", str(kinds[i]))
            ch.append_child_value("part", part)
            loc = ch.append_child("location")
            loc.append_child_value("X", f"{xy[i, 0]:g}")
            loc.append_child_value("Y", f"{xy[i, 1]:g}")
            loc.append_child_value("Z", "0")


def parts_of(info) -> tuple[str, ...] | None:
    """The parts named in a stream's description (arrays described with their layout are
    registered), or None when it names none."""
    node = info.desc().child("touch_emotion").child("parts")
    if node.empty():
        return None
    parts = []
    child = node.child("part")
    while not child.empty():
        p, size, layout = child.child_value("name"), child.child_value("size"), child.child_value("layout")
        where = f"LSL stream {info.name()!r}"
        if p not in SKIN_PART_SIZES and layout:
            try:
                p = layout_from_dict(json.loads(layout), where)
            except ValueError:  # BadInputError is one; so is a JSON error
                raise BadInputError(f"{where} describes part {p!r} with a layout that cannot be read") from None
        if part_size(p) is None or size != str(part_size(p)):
            raise BadInputError(
                f"{where} describes part {p!r} of size {size}, unknown here "
                "(an array of your own: give its taxel positions with --layout FILE)"
            )
        parts.append(p)
        child = child.next_sibling("part")
    return tuple(parts)


class SkinOutlet:
    """Publishes skin frames as a live LSL stream (one sample = one frame of every part)."""

    def __init__(self, name: str, parts: Sequence[str], rate_hz: float = SKIN_RATE_HZ) -> None:
        import pylsl

        self.parts = _check_parts(parts)
        self.info = stream_info(name, self.parts, rate_hz)
        self.outlet = pylsl.StreamOutlet(self.info, chunk_size=1, max_buffered=10)
        self._local_clock = pylsl.local_clock

    def have_consumers(self) -> bool:
        return bool(self.outlet.have_consumers())

    def now(self) -> float:
        """The LSL clock (``pylsl.local_clock``), s."""
        return self._local_clock()

    def push(self, frames: dict[str, np.ndarray], timestamp: float | None = None) -> None:
        """Send one frame per part (``part -> (n,)`` values); ``timestamp`` on the LSL clock (default now)."""
        sample = np.concatenate([np.asarray(frames[p], dtype=np.float32) for p in self.parts])
        self.outlet.push_sample(sample, self._local_clock() if timestamp is None else timestamp)


class LslSource:
    """Live skin frames from an LSL stream, as a ``SkinSource``.

    Args:
        name: the stream's name (``--source lsl:<name>``); None to match by type only.
        type: the stream's type (default ``"Tactile"`` when no name is given).
        parts: the parts the stream carries, when its description does not say (sizes must add up
            to its channel count).
        resolve_timeout: how long to look for the stream, s.
        stall_s: no sample for this long is reported as a stall, s.
        clock_update_s: how often the clock offset is measured again, s.
        on_status: called with status lines; default prints to stderr.
        gap_periods: stamps further apart than this many periods count as lost frames (raise it for
            a sender that stamps at push time with a lot of jitter instead of at sampling time).
        idle_ticks: also yield a ``SourceIdle`` every ``IDLE_POLL_S`` while no sample arrives
            (the session uses them to act on an abort while the stream is down).
    """

    def __init__(
        self,
        name: str | None = None,
        type: str | None = None,
        parts: Sequence[str] | None = None,
        resolve_timeout: float = 10.0,
        stall_s: float = 1.0,
        clock_update_s: float = 5.0,
        on_status: Callable[[str], None] | None = None,
        gap_periods: float = 1.5,
        idle_ticks: bool = False,
    ) -> None:
        import pylsl

        if name is None and type is None:
            type = LSL_TYPE
        preds = [f"name='{name}'"] if name else []
        preds += [f"type='{type}'"] if type else []
        for value in (name, type):
            if value and "'" in value:
                raise ConfigError(f"LSL stream name/type must not contain a quote: {value!r}")
        self.on_status = on_status or (lambda text: print(f"lsl: {text}", file=sys.stderr, flush=True))
        what = " and ".join(preds)
        found = pylsl.resolve_bypred(" and ".join(preds), 1, resolve_timeout)
        if not found:
            raise LslError(
                f"no LSL stream with {what} found within {resolve_timeout:g} s "
                "(is the publisher running, e.g. 'touch-emotion simulate-skin --lsl <name>'?)"
            )
        self._inlet = pylsl.StreamInlet(found[0], max_buflen=60, recover=True)
        try:
            info = self._inlet.info(timeout=resolve_timeout)  # the full info, with the description
        except Exception as exc:
            raise LslError(f"LSL stream with {what} found but its description could not be read: {exc}") from None
        if info.channel_format() != pylsl.cf_float32:
            raise BadInputError(
                f"LSL stream {info.name()!r} sends channel format {info.channel_format()}, "
                "expected float32 (cf_float32)"
            )
        described = parts_of(info)
        if described is not None and parts is not None and tuple(parts) != described:
            raise ConfigError(f"LSL stream {info.name()!r} carries {described}, not {tuple(parts)}")
        if described is None and parts is None:
            raise ConfigError(
                f"LSL stream {info.name()!r} ({info.channel_count()} channels) does not name its "
                "skin parts; give the array's taxel positions with --layout FILE"
            )
        self.parts: tuple[str, ...] = _check_parts(described or parts)
        sizes = [part_size(p) for p in self.parts]
        if sum(sizes) != info.channel_count():
            raise BadInputError(
                f"LSL stream {info.name()!r} has {info.channel_count()} channels; parts "
                f"{', '.join(self.parts)} need {sum(sizes)}"
            )
        self._bounds = np.cumsum([0] + sizes)
        self.stream_name = info.name()
        self.rate_hz = float(info.nominal_srate()) or SKIN_RATE_HZ
        self.stall_s, self.clock_update_s, self.gap_periods = stall_s, clock_update_s, float(gap_periods)
        self._inlet.open_stream(timeout=resolve_timeout)
        self._pylsl = pylsl
        self.clock_offsets: list[tuple[float, float]] = []  # (local LSL clock, offset added to stamps)
        self._offset = self._measure_offset()
        self.description = (
            f"live LSL stream {self.stream_name!r} (type {info.type()}, {info.channel_count()} float32 "
            f"channels = {', '.join(self.parts)}, {self.rate_hz:g} Hz, host {info.hostname()}, "
            f"clock offset {self._offset * 1e3:+.3f} ms)"
        )
        self.realtime = True  # a live stream: frames come at the sender's pace
        self.idle_ticks = bool(idle_ticks)
        self.gaps = 0
        self.frames_lost = 0
        self._closed = False
        self._clock: float | None = None
        self._clock_mono = time.monotonic()

    def _measure_offset(self) -> float:
        try:
            offset = float(self._inlet.time_correction(timeout=2.0))
        except Exception as exc:  # pylsl.TimeoutError / LostError: keep the last offset
            self.on_status(f"clock offset of {self.stream_name!r} not measured ({exc}); keeping the last")
            return self.clock_offsets[-1][1] if self.clock_offsets else 0.0
        self.clock_offsets.append((self._pylsl.local_clock(), offset))
        return offset

    @property
    def clock_offset(self) -> float:
        """The clock offset in use, s (added to the sender's stamps)."""
        return self._offset

    def clock(self) -> float:
        if self._clock is None:
            return self._pylsl.local_clock()
        return self._clock + (time.monotonic() - self._clock_mono)

    def wall_clock_offset(self) -> float:
        """Wall time (``time.time()``) minus the LSL clock (``local_clock``, from the machine's start)
        now, s: what maps this source's frame times onto the wall clock (the recorder's MCAP log times)."""
        return time.time() - self._pylsl.local_clock()

    def close(self) -> None:
        self._closed = True

    def _pull(self, buf: np.ndarray) -> list[float]:
        """The stamps of the samples now in ``buf``: wait up to ``IDLE_POLL_S`` for one, then take
        what else is there without waiting. (``pull_chunk`` with a timeout waits for a full buffer
        or the timeout: every frame came up to 0.2 s late, and so did every decision and marker.)"""
        sample, stamp = self._inlet.pull_sample(timeout=IDLE_POLL_S)
        if stamp is None:
            return []
        buf[0] = sample
        _, more = self._inlet.pull_chunk(timeout=0.0, max_samples=len(buf) - 1, dest_obj=buf[1:])
        return [stamp, *more]

    def __iter__(self) -> Iterator[SkinFrame | StreamGap]:
        n = int(self._bounds[-1])
        buf = np.zeros((64, n), dtype=np.float32)
        period = 1.0 / self.rate_hz
        seq, last_t = 0, None
        stalled, last_sample = False, time.monotonic()
        next_offset = time.monotonic() + self.clock_update_s
        try:
            while not self._closed:
                stamps = self._pull(buf)
                now = time.monotonic()
                if not stamps:
                    if not stalled and now - last_sample > self.stall_s:
                        stalled = True
                        self.on_status(
                            f"no samples from LSL stream {self.stream_name!r} for {self.stall_s:g} s "
                            "(publisher stopped?); paused, waiting for it to come back"
                        )
                    if self.idle_ticks:
                        yield SourceIdle(now - last_sample)
                    continue
                if stalled:
                    self.on_status(f"LSL stream {self.stream_name!r} is back")
                if now > next_offset:
                    self._offset = self._measure_offset()
                    next_offset = now + self.clock_update_s
                t_receive = time.time()
                for k, stamp in enumerate(stamps):
                    t = float(stamp) + self._offset
                    if last_t is not None:
                        missing = int(round((t - last_t) / period)) - 1
                        if missing >= 1 and (t - last_t) > self.gap_periods * period or stalled:
                            missing = max(missing, 0)
                            # by the stamps, not by when we noticed: a consumer that lags (a loaded
                            # machine) may drain its buffer while the publisher is gone and never stall
                            reason = "connection lost" if stalled or t - last_t > self.stall_s else "sequence gap"
                            for part in self.parts:
                                yield StreamGap(part, seq - 1, seq + missing, missing, t, reason)
                            self.gaps += 1
                            self.frames_lost += missing
                            seq += missing
                    stalled = False
                    for i, part in enumerate(self.parts):
                        values = buf[k, self._bounds[i] : self._bounds[i + 1]].copy()
                        yield SkinFrame(part, seq, t, t_receive, values)
                    last_t = t
                    seq += 1
                    self._clock, self._clock_mono = t, time.monotonic()
                last_sample = now
        finally:
            try:
                self._inlet.close_stream()
            except Exception:
                pass
