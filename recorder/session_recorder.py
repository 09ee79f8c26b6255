"""``SessionRecorder``: every event of a session to ``session.rrd``, ``session.mcap`` and ``trials.jsonl``.

The recorder is the one consumer of the pipeline's typed events (``record(event)`` dispatches on
the event's type). It checks the folder before anything starts, writes each frame to both files as
received (flagging bad ones rather than dropping them), and makes each trial end a durable commit
point: the MCAP chunk is closed and fsynced, the Rerun stream is flushed to its file, and only then
is the trial's journal line appended and fsynced. A killed process therefore loses at most the
trial in progress.

Timelines: ``frame`` (the frame's sequence number; other events get the latest frame seen),
``session_time`` (source time minus the session's time origin, the first frame's time: 0 at the
first frame whatever the source's clock), ``wall_time`` (frames: receive time; other
events: mapped from the source clock through the latest frame), ``trial`` (current trial number, 0
before the first) and ``contact`` (contact index, on contact and posterior events).
"""

from __future__ import annotations

import collections
import errno
import functools
import math
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any, Callable

import numpy as np

from perception.events import (
    BadFrame,
    Contact,
    Decision,
    FaceChange,
    ModelUpdate,
    OperatorNote,
    PosteriorUpdate,
    SessionEnd,
    SessionStart,
    SkinFrame,
    StreamGap,
    TrialEnd,
    TrialStart,
)
from perception.constants import SKIN_PART_SIZES, TOUCH_CLASSES, UPPER_BODY_PARTS
from perception.layout import part_size, skin_info
from perception.errors import BadInputError, ConfigError, RecordingError
from perception.decision import is_correct
from perception.skin_values import skin_value_problem
from perception.version import software_versions

from . import folder as F
from . import texts
from .blocks import FrameBlock
from .blueprint import default_blueprint
from .heatmap import HEATMAP_HZ, IDLE_HZ, BodyHeatMap
from .journal import TrialJournal, trial_record
from .mcap_sink import McapSink
from .rerun_sink import RerunSink
from .rerun_stream import OPTIMIZE_MAX_BYTES, finalize_rrd
from . import schemas as S
from .schemas import BLOCK_MAX_FRAMES, BLOCK_MAX_SPAN_S, SCHEMA_VERSION, jsonable

STATUSES = ("completed", "aborted", "interrupted")
#: Compacting more than this says so first (notify): it takes seconds.
COMPACT_NOTICE_BYTES = 20_000_000
#: ``rerun rrd optimize`` throughput for the notice's estimate (190 MB in ~50 s, 2 loaded cores).
COMPACT_BYTES_PER_S = 4_000_000
#: A source time above this is taken as seconds since the Unix epoch (live clocks), not a session clock.
EPOCH_CLOCK_THRESHOLD = 1e8
#: Events held until the segment's first frame places them on its clock (see ``record``): what a
#: session records before any skin data, stamped with whatever the source's clock said then.
_HELD_UNTIL_FIRST_FRAME = (SessionStart, FaceChange, OperatorNote, StreamGap, BadFrame)
#: How a session's clock is fixed (recorded in session.json ``recorder.time_origin_rule``; see _fix_clock).
CLOCK_RULE = (
    "t_origin = the first frame's source time (session_time 0 there); MCAP log time = t + offset: "
    f"offset 0 for an epoch clock (t > {EPOCH_CLOCK_THRESHOLD:g} s), else the live source's clock "
    "offset (LSL: wall time - local_clock), else the segment's wall start - t_origin"
)


class SessionRecorder:
    """Records one session (or one resumed segment of it) into ``session_dir``.

    Args:
        session_dir: the session folder (created if missing).
        metadata: JSON-serialisable session metadata (pseudonym, protocol, seeds, ...); merged with
            ``SessionStart.metadata`` when that event arrives.
        model: the touch model in use (duck-typed ``classes``, ``features``, ``means_``,
            ``covariances_``; ``save(path)`` to attach its file to the MCAP), the path of a model
            file (loaded with ``perception.model.TouchModel.load`` for drawing, attached as is), or None.
        viewer: optional live viewer: a gRPC URL of a running viewer, ``True`` for the default
            ``rerun+http://127.0.0.1:9876/proxy``, or ``"serve:<port>"`` to host a server on
            127.0.0.1. It can never stall recording (see ``rerun_sink``).
        session_id: session id (also the Rerun recording id); default ``metadata["session_id"]`` or
            a new UUID. A resumed session keeps the id in ``session.json``.
        parts: skin parts to lay out up front (frames of other known parts are accepted too).
        resume: continue the session already in ``session_dir`` as a new segment
            (``session.resume-<n>.rrd/.mcap``). Without it, a folder holding a session is refused.
        model_file: path of the model file to attach, or its ``(name, bytes)`` (default: ``model.save``
            into a temp file).
        frame_batch: frames per part per block (one MCAP message and one Rerun chunk per entity;
            at most 1 s of source time): the latency of a live view and what a crash can lose
            of the trial in progress.
        mcap_chunk_size: bound of an MCAP chunk in bytes (uncompressed).
        min_free_bytes: refuse to start with less free disk space.
        fsync: fsync the MCAP segment at each trial end (the journal is always fsynced).
        optimize_rrd: when the session closes completed, compact its ``.rrd`` segments with
            ``rerun rrd optimize`` (adds the footer the stream is written without, ~45 % smaller;
            files over 256 MB are left as streamed). An aborted or interrupted close skips it, so
            that Ctrl-C ends at once; the completing segment compacts the earlier ones.
        foxglove: serve the session live to Foxglove on this 127.0.0.1 port (``foxglove_live``:
            the MCAP's topics and messages over the foxglove-sdk WebSocket server); None: no server.
        clock_offset: wall time minus source time, s, for a live source whose clock runs with the
            wall clock but from another zero (LSL's local clock counts from the machine's start):
            the MCAP log times are then ``t + clock_offset``. None: an epoch clock is the wall clock
            already, any other clock is a session clock anchored at the segment's start (see
            ``_fix_clock``).

    Raises:
        RecordingError: folder not writable, not enough space, in use, or holding another session.
    """

    def __init__(
        self,
        session_dir: str | os.PathLike,
        metadata: dict[str, Any] | None = None,
        model: Any = None,
        viewer: str | None = None,
        *,
        session_id: str | None = None,
        parts: tuple[str, ...] = UPPER_BODY_PARTS,
        resume: bool = False,
        model_file: str | os.PathLike | None = None,
        frame_batch: int = BLOCK_MAX_FRAMES,
        mcap_chunk_size: int = 256 * 1024,
        min_free_bytes: int = F.DEFAULT_MIN_FREE_BYTES,
        fsync: bool = True,
        optimize_rrd: bool = True,
        foxglove: int | None = None,
        clock_offset: float | None = None,
    ):
        self.folder = Path(session_dir)
        self._clock_offset = None if clock_offset is None or not math.isfinite(clock_offset) else float(clock_offset)
        if isinstance(model, (str, os.PathLike)):
            model_file = model_file or model
            model = _load_model(Path(model))
        if viewer is True:
            viewer = "rerun+http://127.0.0.1:9876/proxy"
        elif viewer is False:
            viewer = None
        self.viewer_problem = ""
        if viewer and not str(viewer).startswith("serve:"):
            from .viewer import viewer_listening

            # the SDK would retry for seconds at exit and print an ERROR line per flush: check once
            if not viewer_listening(str(viewer)):
                self.viewer_problem = f"no Rerun viewer listening at {viewer}; recording without the live view"
                print(f"touch-emotion: warning: {self.viewer_problem}", file=sys.stderr, flush=True)
                viewer = None
        self.metadata: dict[str, Any] = dict(metadata or {})
        # iCub parts, or a non-iCub array registered with perception.layout.register_layout
        unknown = [p for p in parts if part_size(p) is None]
        if unknown:
            raise ConfigError(f"unknown skin part(s) {', '.join(unknown)}; known: {', '.join(SKIN_PART_SIZES)}")
        created = F.preflight(self.folder, min_free_bytes)
        self._lock = F.WriterLock(self.folder)
        self._lock.acquire()
        self.foxglove = None
        self._failure: RecordingError | None = None
        try:
            F.remove_stale_files(self.folder)  # what a killed writer left (we hold the lock now)
            try:
                F.reserve_space(self.folder)
            except OSError as e:
                raise RecordingError(
                    f"cannot record in {self.folder}: {'disk full' if e.errno == errno.ENOSPC else e.strerror or e}"
                ) from None
            if foxglove is not None:
                from .foxglove_live import FoxgloveLive

                self.foxglove = FoxgloveLive(foxglove, name=f"touch-emotion {self.folder.name}")
            try:
                self._open(session_id, parts, resume, model, model_file, viewer, frame_batch, mcap_chunk_size)
            except OSError as e:
                raise RecordingError(
                    f"cannot create the recordings in {self.folder}: "
                    f"{'disk full' if e.errno == errno.ENOSPC else e.strerror or e}"
                ) from None
        except BaseException:
            F.release_space(self.folder)
            if self.foxglove is not None:
                self.foxglove.close()
            # refused before the session began (a Foxglove port in use...): nothing of it stays behind
            F.discard_unstarted(self.folder, remove_folder=created)
            self._lock.release()
            raise
        self._fsync = fsync
        self._optimize_rrd = optimize_rrd
        self.closed = False

    # -- opening ----------------------------------------------------------------------------------
    def _open(self, session_id, parts, resume, model, model_file, viewer, frame_batch, mcap_chunk_size) -> None:
        existing = F.read_session_json(self.folder)
        segs = {i for i, _ in F.list_segments(self.folder, "mcap")} | {
            i for i, _ in F.list_segments(self.folder, "rrd")
        }
        previous = ""
        if existing is None and not segs:
            self.segment = 0
            self.session_id = str(session_id or self.metadata.get("session_id") or uuid.uuid4().hex)
            self._json: dict[str, Any] = {"session_id": self.session_id, "segments": [], "trials_completed": 0}
            self._t_origin: float | None = None
        else:
            if not resume:
                what = f"session {existing.get('session_id')} ({existing.get('status')})" if existing else "recordings"
                raise RecordingError(f"{self.folder} already holds {what}; resume it or choose a new folder")
            if existing is None:
                raise RecordingError(f"{self.folder} has recordings but no session.json; cannot resume it")
            if existing.get("status") == "completed":
                raise RecordingError(
                    f"session {existing.get('session_id')} in {self.folder} is completed; "
                    "record a new session in a new folder"
                )
            self.session_id = str(existing["session_id"])
            if session_id is not None and str(session_id) != self.session_id:
                raise RecordingError(f"{self.folder} holds session {self.session_id}, not {session_id}")
            prev_status = existing.get("status")
            previous = self._recovery_summary("interrupted" if prev_status == "running" else str(prev_status))
            for seg in existing.get("segments", []):
                if seg.get("status") == "running":  # its writer died (we hold the lock now)
                    seg["status"] = "interrupted"
            self.segment = max(segs | {len(existing.get("segments", [])) - 1}) + 1
            self._json = existing
            self._t_origin = existing.get("t_origin")
            self.metadata = {**{k: v for k, v in existing.items() if k not in _RESERVED}, **self.metadata}
        # the skin as recorded (rate, every array's taxel positions): whatever reads the folder (or
        # only its MCAP) later can use a non-iCub array again without the file it came from
        source, known = self.metadata.get("source"), self.metadata.get("skin")
        rate = source.get("rate_hz") if isinstance(source, dict) else None
        if rate is None and isinstance(known, dict):
            rate = known.get("rate_hz")
        self.metadata["skin"] = skin_info(parts, rate)
        self.t_wall_start = time.time()
        rrd = self.folder / F.segment_name(self.segment, "rrd")
        mcap = self.folder / F.segment_name(self.segment, "mcap")
        self._json.update({k: v for k, v in jsonable(self.metadata).items() if k not in _RESERVED})
        self._json["status"] = "running"
        self._json.setdefault("t_start_wall", self.t_wall_start)
        self._json["t_end_wall"] = None
        self._json["t_origin"] = self._t_origin
        self._json["segments"].append(
            {
                "index": self.segment,
                "rrd": rrd.name,
                "mcap": mcap.name,
                "status": "running",
                "t_start_wall": self.t_wall_start,
                "t_end_wall": None,
                "trials": 0,
            }
        )
        self._json["recorder"] = self._recorder_info(parts)
        self._write_json()
        self.stats: dict[str, int] = {"frames": 0, "bad_frames_flagged": 0, "trials": 0}
        self._instructed: str | None = None
        self._threshold: float | None = None
        self._trial = 0
        self._last_seq: int | None = None
        self._last_frame_clock: tuple[float, float] | None = None  # (t, t_receive) of the latest good frame
        self._first_frame_t: float | None = None
        self._last_t = float(self._json.get("last_t") or 0.0) if self.segment else 0.0
        # events before this segment's first frame (see record); None once they are placed
        self._held: list[Any] | None = []
        self._placed_at: float | None = None  # while held events are written: the time they go at
        self._end_status: str | None = None
        self._blocks: dict[str, FrameBlock] = {}
        # sends of written frame blocks still to do, one per frame (see _flush_block)
        self._deferred: collections.deque = collections.deque()
        self._block_frames = max(1, int(frame_batch))
        attach = _model_file(model, model_file)
        try:
            self.mcap = McapSink(
                mcap,
                parts,
                self.metadata,
                {**self._json["recorder"], "segment": self.segment},
                attach,
                chunk_size=mcap_chunk_size,
                live=self.foxglove,
            )
            name = str(self.metadata.get("pseudonym") or self.metadata.get("participant") or "")
            self.rerun = RerunSink(
                rrd,
                self.session_id,
                parts,
                self.metadata,
                model=model,
                blueprint=default_blueprint(parts, model),
                viewer=viewer,
                recording_name=f"{name} {self.session_id}".strip()
                + (f" (resume {self.segment})" if self.segment else ""),
            )
            self.journal = TrialJournal(self.folder / F.JOURNAL)
        except OSError as e:
            raise RecordingError(f"cannot create the recordings in {self.folder}: {e.strerror or e}") from None
        # which path logs the Rerun rows (probed at open; see rerun_stream.RowLogger)
        self._json["recorder"].update(
            rerun_log_path=self.rerun.log_path, rerun_log_path_reason=self.rerun.log_path_reason
        )
        self._write_json()
        self._heatmap = BodyHeatMap(parts)
        self._latest: dict[str, np.ndarray] = {}  # latest good frame's values per part (heat map)
        self._next_heatmap_t: float | None = None
        self._last_heatmap_t = -math.inf
        self._face_png: bytes | None = None  # the face shown now (repeated on the MCAP at each trial end)
        if self._t_origin is not None:  # a resumed session: its log-time anchor is already fixed
            self.mcap.set_clock(float(self._json.get("mcap_log_time_offset_s") or 0.0), self._t_origin)
        if self.segment:
            self._note_recovery(previous)

    def _recovery_summary(self, previous_status: str) -> str:
        """What the earlier segments hold (read before this segment's files exist)."""
        from .reader import SessionReader

        self._recovered: list[dict[str, Any]] = []
        self._json_trials: int | None = None
        self._segment_trials: collections.Counter = collections.Counter()
        try:
            reader = SessionReader(self.folder)
            report = reader.recovery
            report.status = previous_status  # we hold the lock now, so the reader would say "running"
            # trials whose end reached the MCAP but not the journal (killed, or the disk filled up,
            # between the two): the journal gets their lines back when the new segment opens
            reconciled = reader.reconcile()
            self._recovered = [r for r in reconciled.trials if r.get("recovered_from")]
            # session.json of a killed segment still has the count of its start: count what is there
            self._json_trials = len(reconciled.trials)
            self._segment_trials = collections.Counter(int(r.get("segment", 0)) for r in reconciled.trials)
            return report.summary()
        except Exception as e:  # the earlier segments are unreadable: say so and record on
            return f"earlier segments could not be read: {e}"

    def _note_recovery(self, summary: str) -> None:
        """On resume: the journal lines recovered from the MCAP appended, the recovery summary in
        session.json and at the start of the new segment."""
        for record in self._recovered:
            self.journal.append(record)
        if self._json_trials is not None:
            self._json["trials_completed"] = max(int(self._json.get("trials_completed") or 0), self._json_trials)
            for seg in self._json["segments"][:-1]:  # a killed segment still says the count of its start
                if isinstance(seg, dict) and isinstance(seg.get("index"), int):
                    seg["trials"] = max(int(seg.get("trials") or 0), self._segment_trials.get(seg["index"], 0))
        if self._recovered:
            summary += (
                f"; {len(self._recovered)} trial(s) missing from trials.jsonl restored from the MCAP: "
                f"{', '.join(str(r['trial']) for r in self._recovered)}"
            )
        self._json["segments"][-1]["resumed_from"] = summary
        self._write_json()
        t = float(self._json.get("last_t") or 0.0)
        text = f"resumed as segment {self.segment}: {summary}"
        self.mcap.log(text, "info", "recorder", t)
        self.rerun.annotation(
            text,
            "info",
            (
                ("session_time", "duration", t - (self._t_origin or 0.0)),
                ("wall_time", "timestamp", time.time()),
                ("trial", "sequence", 0),
            ),
        )

    def _recorder_info(self, parts: tuple[str, ...]) -> dict[str, Any]:
        v = software_versions()
        return {
            "schema_version": SCHEMA_VERSION,
            "rerun_sdk": v["rerun-sdk"],
            "mcap": v["mcap"],
            "numpy": v["numpy"],
            "python": v["python"],
            "parts": list(parts),
            "classes": list(TOUCH_CLASSES),
            "time_origin_rule": CLOCK_RULE,
        }

    def _write_json(self) -> None:
        """Rewrite session.json; an ``OSError`` (full disk) goes to ``record``'s failure handling."""
        F.write_session_json(self.folder, self._json)

    # -- time -------------------------------------------------------------------------------------
    def _clock(self, t: float) -> float:
        """A usable source time for ``t`` (non-finite -> the latest known time)."""
        if self._placed_at is not None:
            return self._placed_at
        try:
            t = float(t)
        except (TypeError, ValueError):
            return self._last_t
        if not math.isfinite(t):
            return self._last_t
        self._last_t = t
        return t

    def _fix_clock(self, event: Any) -> None:
        """Fix the session's clock (first segment) and write the events held so far.

        ``event`` is the segment's first frame with a finite time (or, with no frame, the event
        that cannot wait, or None at close). The rule (``CLOCK_RULE``): ``t_origin`` = the first
        frame's source time, so ``session_time`` starts at 0 whatever the clock (a simulated or
        replayed session clock, LSL's local clock since machine start, YARP's epoch stamps);
        MCAP log time = ``t + offset`` on the wall clock: offset 0 for an epoch clock (the stamps
        are wall times already), the source's own ``clock_offset`` for a live clock with another
        zero (LSL: wall time minus ``local_clock()``, measured at once rather than from a first
        frame that may have waited in a buffer), and the segment's wall start minus the first
        frame's time for a session clock (simulated, recorded: they run faster than the wall
        clock, so their log times are the session's start plus source time). The held events
        (the session start, the first face, notes while waiting) are placed at that first frame."""
        frame = isinstance(event, SkinFrame)
        t = _float_or_nan(event.t) if frame else _float_or_nan(getattr(event, "t", None))
        if self._t_origin is None:
            if frame:
                origin = t
                if t > EPOCH_CLOCK_THRESHOLD:
                    offset = 0.0
                elif self._clock_offset is not None:
                    offset = self._clock_offset
                else:
                    offset = float(self._json.get("t_start_wall") or self.t_wall_start) - t
            else:  # no frame first (a caller without skin data): the event times as they are
                first = next(
                    (
                        x
                        for x in [*(_float_or_nan(getattr(e, "t", None)) for e in self._held or ()), t]
                        if math.isfinite(x)
                    ),
                    0.0,
                )
                origin = first if first > EPOCH_CLOCK_THRESHOLD else 0.0
                offset = 0.0 if origin else float(self._json.get("t_start_wall") or self.t_wall_start)
            self._t_origin = origin
            self._json["t_origin"] = origin
            self._json["mcap_log_time_offset_s"] = offset
            self.mcap.set_clock(offset, origin)
            # on disk at once: a session killed later is read back (resume's clock, export) through
            # this offset; without it the MCAP's wall-clock log times pass for source times and a
            # resumed simulated clock continues at ~1.8e9 s, where a float64 rounds by 2.4e-7 s
            self._write_json()
            if not frame:
                self._last_t = origin
        held, self._held = self._held or [], None
        self._placed_at = t if frame else None
        try:
            for e in held:
                if isinstance(e, SessionStart):
                    self._on_session_start(e, held=True)  # its metadata went out when it came
                else:
                    _HANDLERS[type(e)](self, e)
        finally:
            self._placed_at = None

    def _wall(self, t: float) -> float:
        if self._last_frame_clock is not None:
            ft, fw = self._last_frame_clock
            return fw + (t - ft)
        return time.time()

    def _times(self, t: float, contact: int | None = None) -> tuple[tuple[str, str, float], ...]:
        times: list[tuple[str, str, float]] = []
        if self._last_seq is not None:
            times.append(("frame", "sequence", self._last_seq))
        times += [
            ("session_time", "duration", t - (self._t_origin or 0.0)),
            ("wall_time", "timestamp", self._wall(t)),
            ("trial", "sequence", self._trial),
        ]
        if contact is not None:
            times.append(("contact", "sequence", int(contact)))
        return tuple(times)

    # -- the one entry point ----------------------------------------------------------------------
    def record(self, event: Any) -> None:
        """Record one event of any pipeline type.

        Raises:
            BadInputError: ``event`` is not one of the event types (nothing is written).
            RecordingError: the recording could not be written (e.g. disk full); what was written
                before (every completed trial) stays readable.
        """
        if self._failure is not None:
            raise self._failure
        if self.closed:
            raise RecordingError(f"the recorder of {self.folder} is closed")
        handler = _HANDLERS.get(type(event))
        if handler is None:
            raise BadInputError(f"cannot record a {type(event).__name__}: not a session event")
        try:
            if self._held is not None:
                # before the segment's first frame the source's clock is not known (an epoch, LSL's
                # local clock, a session clock): hold what can wait and place it on the first frame
                if isinstance(event, SkinFrame) and not _finite(event.t) or isinstance(event, _HELD_UNTIL_FIRST_FRAME):
                    if isinstance(event, SessionStart):
                        self._session_metadata(event)
                    self._held.append(event)
                    return
                self._fix_clock(event)
            handler(self, event)
        except OSError as e:
            raise self._fail(e) from None

    @property
    def failure(self) -> RecordingError | None:
        """Why recording stopped (a write failed), or None."""
        return self._failure

    def _fail(self, error: OSError) -> RecordingError:
        """Stop at the first write failure: keep every completed trial, mark the session
        ``interrupted`` (with the space reserved for that) and leave no temporary file.

        The MCAP segment is left without its summary (readers recover it up to the last chunk),
        the .rrd as far as it got (readers stop at the cut) and the journal as it is."""
        folder, n = self.folder, self.stats["trials"]
        if error.errno == errno.ENOSPC:
            text = (
                f"disk full: {n} completed trials are safe in {folder}; "
                f"free space and run touch-emotion resume {folder}"
            )
        else:
            text = (
                f"recording to {folder} failed ({error.strerror or error}): {n} completed trials are safe "
                f"in {folder}; fix it and run touch-emotion resume {folder}"
            )
        self._failure = RecordingError(text)
        self.closed = True
        for fn in (self.mcap.abandon, self.journal.close, getattr(self.foxglove, "close", None)):
            try:
                if fn is not None:
                    fn()
            except Exception:  # the disk is full: close what closes, the rest is already on disk
                pass
        # the .rrd stays as far as its writer got (readers stop at the cut). Flushing a Rerun file
        # sink whose writer died can wait forever (rerun-sdk 0.41, also in its exit hook), so the
        # stream is not flushed again and the exit hook is dropped
        import rerun

        rerun.unregister_shutdown()
        self._failure.exit_without_cleanup = True  # for a CLI: see sessions.cli.main
        F.release_space(folder)
        now = time.time()
        self._json.update(status="interrupted", t_end_wall=now, last_t=self._last_t, last_seq=self._last_seq)
        self._json["segments"][-1].update(
            status="interrupted",
            t_end_wall=now,
            frames=self.stats["frames"],
            failure=f"{'disk full' if error.errno == errno.ENOSPC else error}",
        )
        try:
            self._write_json()
        except OSError:
            pass  # session.json then says "running" and the reader reports the session as interrupted
        self._lock.release()
        return self._failure

    # -- handlers ---------------------------------------------------------------------------------
    def _on_frame(self, f: SkinFrame) -> None:
        self._run_deferred()
        values, flag = _check_frame(f)
        self.stats["frames"] += 1
        t = self._clock(f.t)
        try:
            seq = int(f.seq)
        except (TypeError, ValueError, OverflowError):
            seq, flag = -1, flag or "sequence number is not an integer"
        if flag:
            # kept as received, in order: the part's pending block goes first, then a one-frame block
            part = str(f.part)
            if part in self._blocks:
                self._flush_block(self._blocks[part])
            self.stats["bad_frames_flagged"] += 1
            t_rec = float(f.t_receive) if _finite(f.t_receive) else self._wall(t)
            self.mcap.frames(
                part,
                np.array([seq]),
                np.array([_float_or_nan(f.t)]),
                np.array([t_rec]),
                values.reshape(1, -1),
                flag,
                log_t=t,
            )
            self.rerun.bad_frame(part, seq, self._times(t), values, flag)
            self.mcap.log(*texts.flagged_frame(part, seq, flag), "recorder", t)
            return
        t_receive = float(f.t_receive) if _finite(f.t_receive) else self._wall(t)
        self._last_seq = seq if self._last_seq is None else max(self._last_seq, seq)
        self._last_frame_clock = (t, t_receive)
        if self._first_frame_t is None:
            self._first_frame_t = t
        block = self._blocks.get(f.part)
        if block is None:
            k = len(self._blocks)
            stagger = self._block_frames - (k * self._block_frames) // max(1, len(SKIN_PART_SIZES))
            block = self._blocks[f.part] = FrameBlock(f.part, self._block_frames, first_limit=stagger)
        block.add(seq, t, t - (self._t_origin or 0.0), t_receive, self._trial, values)
        self._latest[f.part] = values
        if self._next_heatmap_t is None or t >= self._next_heatmap_t:
            # at HEATMAP_HZ while the image changes, IDLE_HZ while not; rendered and written on a
            # following frame, like a block's Rerun sends (see _flush_block)
            self._next_heatmap_t = t + 1.0 / HEATMAP_HZ
            self._deferred.append(functools.partial(self._write_heatmap, dict(self._latest), t))
        if block.full(BLOCK_MAX_SPAN_S):
            self._flush_block(block)

    def _write_heatmap(self, latest: dict[str, np.ndarray], t: float) -> None:
        if self._heatmap.changed(latest) or t >= self._last_heatmap_t + 1.0 / IDLE_HZ - 1e-9:
            self.mcap.heatmap(self._heatmap.render(latest), t)
            self._last_heatmap_t = t

    def _flush_block(self, block: FrameBlock, restagger: bool = False) -> None:
        """Write a part's block: the MCAP message now; its three Rerun sends (heat map, tensor,
        activation) and a due MCAP chunk close are deferred to the following frames, one per
        frame, so that a frame that happens to end a contact pays for at most one of them before
        its contact, decision and face are recorded (a whole block cost ~1.5-3 ms on one frame)."""
        k = block.count
        if k:
            self.mcap.frames(block.part, block.seq[:k], block.t[:k], block.t_receive[:k], block.values[:k])
            self._deferred.extend(self.rerun.frame_pieces(block))
            if self.mcap.chunk_due:
                self._deferred.append(self.mcap.close_chunk_if_due)
        block.reset(restagger)

    def _run_deferred(self, all_of_them: bool = False) -> None:
        """One deferred send (two when they pile up), or all of them (commit points, close)."""
        q = self._deferred
        n = len(q) if all_of_them else (2 if len(q) > 8 else 1)
        for _ in range(min(n, len(q))):
            q.popleft()()

    def _flush_blocks(self) -> None:
        for block in self._blocks.values():
            self._flush_block(block, restagger=True)
        self._run_deferred(all_of_them=True)

    def _on_contact(self, c: Contact) -> None:
        t = self._clock(c.t_end)
        self.mcap.event(c, t)
        self.rerun.contact(c, self._times(t, contact=c.index), self._instructed)

    def _on_posterior(self, u: PosteriorUpdate) -> None:
        t = self._clock(u.t)
        self.mcap.event(u, t)
        self.mcap.plot(S.TOPIC_PLOT_POSTERIOR, S.plot_posterior(u, self._threshold), t)
        self.rerun.posterior(u, self._times(t, contact=u.contact_index))

    def _on_decision(self, d: Decision) -> None:
        t = self._clock(d.t)
        instructed = self._instructed if d.trial == self._trial else None
        correct = is_correct(instructed, d.touch, d.forced)
        self.mcap.event(d, t, extra={"instructed": instructed, "correct": correct})
        self.mcap.plot(S.TOPIC_PLOT_DECISION, S.plot_decision(d, instructed, correct), t)
        text, level = texts.decision(d, instructed, correct)
        self.mcap.log(text, level, "decision", t)
        self.rerun.decision(d, self._times(t), instructed, correct, text, level)

    def _on_face(self, f: FaceChange) -> None:
        t = self._clock(f.t)
        seq = self.mcap.event(f, t)
        self.mcap.face_image(f.png, t, seq)
        self._face_png = bytes(f.png)
        self.rerun.face(f, self._times(t))

    def _on_trial_start(self, e: TrialStart) -> None:
        t = self._clock(e.t)
        self._trial, self._instructed, self._threshold = int(e.trial), e.instructed, float(e.threshold)
        self.mcap.event(e, t)
        self.mcap.plot(S.TOPIC_PLOT_TRIAL, S.plot_trial_start(e), t)
        text, level = texts.trial_start(e)
        self.mcap.log(text, level, "protocol", t)
        self.rerun.trial_start(e, self._times(t), text, level)

    def _on_trial_end(self, e: TrialEnd) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        self.mcap.plot(S.TOPIC_PLOT_TRIAL, S.plot_trial_end(e), t)
        if self._face_png is not None:  # the face shown as the trial ended: one per trial, lined up with it
            self.mcap.face_image(self._face_png, t, 0, at_trial_end=True)
        text, level = texts.trial_end(e)
        self.mcap.log(text, level, "protocol", t)
        self.rerun.trial_end(e, self._times(t), text, level)
        # commit point: both recordings hold the trial before the journal says it is complete
        self._flush_blocks()
        self.mcap.checkpoint(fsync=self._fsync)
        self.rerun.checkpoint()
        self.journal.append(trial_record(e, self.session_id, self.segment, time.time()))
        self.stats["trials"] += 1
        self._json["trials_completed"] = int(self._json.get("trials_completed", 0)) + 1
        self._json["segments"][-1]["trials"] = self.stats["trials"]
        # session.json is rewritten at open and close only: the journal is the per-trial record

    def _on_model_update(self, e: ModelUpdate) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        text, level = texts.model_update(e)
        self.mcap.log(text, level, "adaptation", t)
        self.rerun.model_update(e, self._times(t), text, level)

    def _session_metadata(self, e: SessionStart) -> None:
        """The part of a session start that needs no time: metadata to session.json and both files."""
        if e.session_id and str(e.session_id) != self.session_id:
            self._json["source_session_id"] = str(e.session_id)
        self.metadata.update(e.metadata or {})
        self._json.update({k: v for k, v in jsonable(e.metadata or {}).items() if k not in _RESERVED})
        self._write_json()
        self.mcap.metadata("session_start", self.metadata)
        self.rerun.properties(self.metadata)

    def _on_session_start(self, e: SessionStart, held: bool = False) -> None:
        t = self._clock(self._last_t)
        if not held:
            self._session_metadata(e)
        self.mcap.event(e, t)
        text, level = texts.session_start(self.session_id, bool(e.resumed or self.segment))
        self.mcap.log(text, level, "protocol", t)
        self.rerun.annotation(text, level, self._times(t))

    def _on_session_end(self, e: SessionEnd) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        text, level = texts.session_end(e)
        self.mcap.log(text, level, "protocol", t)
        self.rerun.annotation(text, level, self._times(t))
        if e.status in STATUSES:
            self._end_status = e.status

    def _on_note(self, e: OperatorNote) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        self.mcap.log(e.text, "info", e.author, t)  # Foxglove's Log has its own author field
        self.rerun.annotation(*texts.note(e), self._times(t))

    def _on_gap(self, e: StreamGap) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        text, level = texts.stream_gap(e)
        self.mcap.log(text, level, "stream", t)
        self.rerun.annotation(text, level, self._times(t))

    def _on_bad_frame(self, e: BadFrame) -> None:
        t = self._clock(e.t)
        self.mcap.event(e, t)
        text, level = texts.rejected_frame(e)
        self.mcap.log(text, level, "sensation", t)
        self.rerun.annotation(text, level, self._times(t))

    # -- closing ----------------------------------------------------------------------------------
    def close(
        self,
        status: str | None = None,
        *,
        notify: Callable[[str], None] | None = None,
        cancelled: Callable[[], bool] | None = None,
    ) -> None:
        """Finish both files and mark the session ``status`` (default: the ``SessionEnd``'s, else
        ``completed``).

        A completed session's ``.rrd`` segments are compacted (``optimize_rrd``): ``notify`` gets one
        line before a compaction that takes noticeable time, and ``cancelled`` (polled) stops it,
        leaving the streamed file (complete and readable) in place.
        """
        if self.closed:
            return
        status = status or self._end_status or "completed"
        if status not in STATUSES:
            raise ConfigError(f"unknown session status {status!r}; use one of {', '.join(STATUSES)}")
        errors = []
        if self._held is not None:  # no frame came: the held events on the clock as it is
            try:
                self._fix_clock(None)
            except Exception as e:
                errors.append(e)
        self.closed = True
        for fn in (
            self._flush_blocks,
            self._send_duration,
            lambda: self.mcap.close({"status": status, "trials": self.stats["trials"]}),
            self.rerun.close,
            self.journal.close,
        ):
            try:
                fn()
            except Exception as e:  # close everything we can, then report
                errors.append(e)
        if self.foxglove is not None:
            self.foxglove.close()
        full = next((e for e in errors if isinstance(e, OSError) and e.errno == errno.ENOSPC), None)
        if full is not None:
            raise self._fail(full)
        F.release_space(self.folder)
        compacted = False
        if self._optimize_rrd and not errors and status == "completed":
            compacted = self._compact_segments(notify, cancelled)
        now = time.time()
        self._json["status"] = status
        self._json["t_end_wall"] = now
        self._json["last_t"], self._json["last_seq"] = self._last_t, self._last_seq
        seg = self._json["segments"][-1]
        seg.update(
            status=status,
            t_end_wall=now,
            frames=self.stats["frames"],
            rrd_compacted=compacted,
            bad_frames_flagged=self.stats["bad_frames_flagged"],
            viewer_dropped=self.rerun.viewer_dropped,
            rerun_fast_log_fallbacks=self.rerun.fast_log_fallbacks,
        )
        if self.viewer_problem:
            seg["viewer_problem"] = self.viewer_problem
        try:
            self._write_json()
        except OSError as e:
            raise RecordingError(f"cannot write {self.folder / F.SESSION_JSON}: {e.strerror or e}") from None
        finally:
            self._lock.release()
        if errors:
            raise RecordingError(f"closing the recordings of {self.folder} failed: {errors[0]}")

    def _compact_segments(self, notify, cancelled) -> bool:
        """Compact this segment's ``.rrd`` and earlier ones left streamed (an aborted segment);
        True when this segment's was compacted."""
        todo = [
            (seg, self.folder / seg["rrd"])
            for seg in self._json["segments"][:-1]
            if seg.get("rrd") and not seg.get("rrd_compacted")
        ] + [(None, self.rerun.path)]
        todo = [(seg, p) for seg, p in todo if p.is_file() and p.stat().st_size <= OPTIMIZE_MAX_BYTES]
        total = sum(p.stat().st_size for _, p in todo)
        if notify is not None and total > COMPACT_NOTICE_BYTES:
            notify(
                f"compacting {', '.join(p.name for _, p in todo)} ({total / 1e6:.0f} MB, up to "
                f"~{total / COMPACT_BYTES_PER_S:.0f} s) for faster loading; Ctrl-C skips it "
                "(the recording is complete either way)"
            )
        current = False
        for seg, path in todo:
            if cancelled is not None and cancelled():
                break
            ok = finalize_rrd(path, cancelled=cancelled)
            if seg is None:
                current = ok
            elif ok:
                seg["rrd_compacted"] = True
        return current

    def _send_duration(self) -> None:
        """The segment's skin time and wall time as the recording property ``duration``."""
        first = self._first_frame_t
        skin = (self._last_t - first) if first is not None else 0.0
        self.rerun.duration(skin, time.time() - self.t_wall_start, self.stats["trials"], self.stats["frames"])

    def abandon(self) -> None:
        """Stop without finishing, as a killed process would (for tests and tools).

        The MCAP segment is left without its summary section and ``session.json`` still says
        ``running``; the next open reports the session as interrupted.
        """
        if self.closed:
            return
        self.closed = True
        for fn in (
            self.rerun.close,
            self.journal.close,
            self.mcap.abandon,
            self.foxglove.close if self.foxglove is not None else (lambda: None),
        ):
            try:
                fn()
            except Exception:
                pass
        F.release_space(self.folder)
        self._lock.release()

    def __enter__(self) -> "SessionRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.closed:
            self.close("completed" if exc_type is None else "aborted")


_RESERVED = {
    "session_id",
    "status",
    "segments",
    "trials_completed",
    "t_start_wall",
    "t_end_wall",
    "t_origin",
    "recorder",
    "source_session_id",
    "last_t",
    "last_seq",
    "mcap_log_time_offset_s",
}

_HANDLERS: dict[type, Callable[[SessionRecorder, Any], None]] = {
    SkinFrame: SessionRecorder._on_frame,
    Contact: SessionRecorder._on_contact,
    PosteriorUpdate: SessionRecorder._on_posterior,
    Decision: SessionRecorder._on_decision,
    FaceChange: SessionRecorder._on_face,
    TrialStart: SessionRecorder._on_trial_start,
    TrialEnd: SessionRecorder._on_trial_end,
    SessionStart: SessionRecorder._on_session_start,
    SessionEnd: SessionRecorder._on_session_end,
    OperatorNote: SessionRecorder._on_note,
    StreamGap: SessionRecorder._on_gap,
    BadFrame: SessionRecorder._on_bad_frame,
    ModelUpdate: SessionRecorder._on_model_update,
}


def _float_or_nan(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _check_frame(f: SkinFrame) -> tuple[np.ndarray, str]:
    """The frame's values as float32 (as received) and why it is bad ("" when good)."""
    try:
        values = np.asarray(f.values, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError):
        return np.zeros(0, np.float32), "values are not numeric"
    n = part_size(f.part) if isinstance(f.part, str) else None
    if n is None:
        return values, f"unknown skin part {f.part!r}"
    if values.size != n:
        return values, f"wrong length {values.size} (expected {n} for {f.part})"
    problem = skin_value_problem(values)  # the sensation's own check of the values
    if problem:
        return values, problem
    if not _finite(f.t):
        return values, "non-finite time"
    return values, ""


def _load_model(path: Path) -> Any:
    """The model in a file, for drawing its Gaussians (None when it cannot be loaded here)."""
    try:
        from perception.model import TouchModel

        return TouchModel.load(path)
    except Exception:  # drawing is optional; the file is still attached
        return None


def _model_file(model: Any, model_file: str | os.PathLike | tuple[str, bytes] | None) -> tuple[str, bytes] | None:
    if isinstance(model_file, tuple):  # (name, bytes): e.g. the copy attached to an earlier segment
        return str(model_file[0]), bytes(model_file[1])
    if model_file is not None:
        p = Path(model_file)
        try:
            return p.name, p.read_bytes()
        except OSError as e:
            raise RecordingError(f"cannot read model file {p}: {e.strerror or e}") from None
    if model is not None and hasattr(model, "save"):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "model.json"
            try:
                model.save(p)
                return p.name, p.read_bytes()
            except Exception:  # a model that cannot serialise itself is still recorded by its parameters
                return None
    return None
