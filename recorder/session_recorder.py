"""``SessionRecorder``: every event of a session to ``session.rrd``, ``session.mcap`` and ``trials.jsonl``.

The recorder is the one consumer of the pipeline's typed events (``record(event)``). It checks the
folder before anything starts, writes each event to both files (``event_writer``; frames through
``frame_writer``, flagging bad ones rather than dropping them), and makes each trial end a durable
commit point: the MCAP chunk is closed and fsynced, the Rerun stream is flushed to its file, and
only then is the trial's journal line appended and fsynced. A killed process therefore loses at
most the trial in progress. The timelines and how the session's clock is fixed: ``session_clock``;
session.json: ``session_json``; a resumed session's earlier segments: ``segment_recovery``.
"""

from __future__ import annotations

import errno
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

from perception.events import (
    BadFrame,
    FaceChange,
    OperatorNote,
    SessionEnd,
    SessionStart,
    SkinFrame,
    StreamGap,
    TrialEnd,
)
from perception.constants import SKIN_PART_SIZES, UPPER_BODY_PARTS
from perception.layout import part_size, skin_info
from perception.errors import BadInputError, ConfigError, RecordingError

import rerun

from . import folder as F
from .blueprint import default_blueprint
from .compaction import compact_segments
from .event_writer import HANDLERS, EventWriter
from .frame_check import finite, float_or_nan
from .frame_writer import FrameWriter
from .journal import TrialJournal, trial_record
from .mcap_sink import McapSink
from .model_attachment import load_model, model_attachment
from .rerun_sink import RerunSink
from .skin_frames import BLOCK_MAX_FRAMES
from .segment_recovery import EarlierSegments, read_earlier_segments
from .session_clock import SessionClock
from .session_json import STATUSES, SessionJson
from .viewer import viewer_listening

#: Events held until the segment's first frame places them on its clock (see ``record``): what a
#: session records before any skin data, stamped with whatever the source's clock said then.
_HELD_UNTIL_FIRST_FRAME = (SessionStart, FaceChange, OperatorNote, StreamGap, BadFrame)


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
            ``session_clock.SessionClock.fix``).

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
        if isinstance(model, (str, os.PathLike)):
            model_file = model_file or model
            model = load_model(Path(model))
        if viewer is True:
            viewer = "rerun+http://127.0.0.1:9876/proxy"
        elif viewer is False:
            viewer = None
        self.viewer_problem = ""
        if viewer and not str(viewer).startswith("serve:"):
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
                self._open(
                    session_id, parts, resume, model, model_file, viewer, frame_batch, mcap_chunk_size, clock_offset
                )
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
    def _open(
        self, session_id, parts, resume, model, model_file, viewer, frame_batch, mcap_chunk_size, clock_offset
    ) -> None:
        doc = self.session_json = SessionJson.open(self.folder, session_id, self.metadata, resume)
        self.session_id, self.segment, self.metadata = doc.session_id, doc.segment, doc.metadata
        earlier = (
            read_earlier_segments(self.folder, doc.previous_status)
            if doc.previous_status is not None
            else EarlierSegments()
        )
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
        doc.start_segment(rrd.name, mcap.name, self.t_wall_start, parts)
        doc.write()
        self._trials = 0
        self.clock = SessionClock(
            doc.t_origin, float(doc.data.get("last_t") or 0.0) if self.segment else 0.0, clock_offset
        )
        # events before this segment's first frame (see record); None once they are placed
        self._held: list[Any] | None = []
        self._end_status: str | None = None
        attach = model_attachment(model, model_file)
        try:
            self.mcap = McapSink(
                mcap,
                parts,
                self.metadata,
                {**doc.data["recorder"], "segment": self.segment},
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
        doc.data["recorder"].update(
            rerun_log_path=self.rerun.log_path, rerun_log_path_reason=self.rerun.log_path_reason
        )
        doc.write()
        self.frames = FrameWriter(self.mcap, self.rerun, self.clock, parts, frame_batch)
        self.events = EventWriter(self.mcap, self.rerun, self.clock, self.frames, self.session_id, self.segment)
        if doc.t_origin is not None:  # a resumed session: its log-time anchor is already fixed
            self.mcap.set_clock(float(doc.data.get("mcap_log_time_offset_s") or 0.0), doc.t_origin)
        if self.segment:
            self._note_recovery(earlier)

    def _note_recovery(self, earlier: EarlierSegments) -> None:
        """On resume: the journal lines recovered from the MCAP appended, the recovery summary in
        session.json and at the start of the new segment."""
        for record in earlier.recovered:
            self.journal.append(record)
        doc = self.session_json
        summary = earlier.count_in(doc.data)
        doc.current["resumed_from"] = summary
        doc.write()
        t = float(doc.data.get("last_t") or 0.0)
        text = f"resumed as segment {self.segment}: {summary}"
        self.mcap.log(text, "info", "recorder", t)
        self.rerun.annotation(
            text,
            "info",
            (
                ("session_time", "duration", t - (doc.t_origin or 0.0)),
                ("wall_time", "timestamp", time.time()),
                ("trial", "sequence", 0),
            ),
        )

    @property
    def stats(self) -> dict[str, int]:
        """Frames received, bad frames flagged and trials completed in this segment."""
        return {"frames": self.frames.frames, "bad_frames_flagged": self.frames.flagged, "trials": self._trials}

    # -- time -------------------------------------------------------------------------------------
    def _fix_clock(self, event: Any) -> None:
        """Fix the session's clock (first segment; ``SessionClock.fix``) and write the events held
        so far (the session start, the first face, notes while waiting), placed at ``event``, the
        segment's first frame (or, with no frame, the event that cannot wait, or None at close)."""
        frame = isinstance(event, SkinFrame)
        doc, clock = self.session_json, self.clock
        if clock.t_origin is None:
            wall_start = float(doc.data.get("t_start_wall") or self.t_wall_start)
            origin, offset = clock.fix(event, self._held or (), wall_start)
            doc.set_clock(origin, offset)
            self.mcap.set_clock(offset, origin)
            # on disk at once: a session killed later is read back (resume's clock, export) through
            # this offset; without it the MCAP's wall-clock log times pass for source times and a
            # resumed simulated clock continues at ~1.8e9 s, where a float64 rounds by 2.4e-7 s
            doc.write()
            if not frame:
                clock.last_t = origin
        held, self._held = self._held or [], None
        clock.placed_at = float_or_nan(event.t) if frame else None
        try:
            for e in held:
                self.events.write(e)  # a session start's metadata went out when it came
        finally:
            clock.placed_at = None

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
        if type(event) not in HANDLERS:
            raise BadInputError(f"cannot record a {type(event).__name__}: not a session event")
        try:
            if self._held is not None:
                # before the segment's first frame the source's clock is not known (an epoch, LSL's
                # local clock, a session clock): hold what can wait and place it on the first frame
                if isinstance(event, SkinFrame) and not finite(event.t) or isinstance(event, _HELD_UNTIL_FIRST_FRAME):
                    if isinstance(event, SessionStart):
                        self._session_metadata(event)
                    self._held.append(event)
                    return
                self._fix_clock(event)
            if isinstance(event, SessionStart):
                self._session_metadata(event)
            self.events.write(event)
            if isinstance(event, TrialEnd):
                self._commit(event)
            elif isinstance(event, SessionEnd) and event.status in STATUSES:
                self._end_status = event.status
        except OSError as e:
            raise self._fail(e) from None

    def _session_metadata(self, e: SessionStart) -> None:
        """The part of a session start that needs no time: metadata to session.json and both files."""
        doc = self.session_json
        if e.session_id and str(e.session_id) != self.session_id:
            doc.data["source_session_id"] = str(e.session_id)
        self.metadata.update(e.metadata or {})
        doc.update_metadata(e.metadata or {})
        doc.write()
        self.mcap.metadata("session_start", self.metadata)
        self.rerun.properties(self.metadata)

    def _commit(self, e: TrialEnd) -> None:
        """A trial end's commit point: both recordings hold the trial before the journal says it is complete."""
        self.frames.flush()
        self.mcap.checkpoint(fsync=self._fsync)
        self.rerun.checkpoint()
        self.journal.append(trial_record(e, self.session_id, self.segment, time.time()))
        self._trials += 1
        # session.json is rewritten at open and close only: the journal is the per-trial record
        self.session_json.trial_completed(self._trials)

    @property
    def failure(self) -> RecordingError | None:
        """Why recording stopped (a write failed), or None."""
        return self._failure

    def _fail(self, error: OSError) -> RecordingError:
        """Stop at the first write failure: keep every completed trial, mark the session
        ``interrupted`` (with the space reserved for that) and leave no temporary file.

        The MCAP segment is left without its summary (readers recover it up to the last chunk),
        the .rrd as far as it got (readers stop at the cut) and the journal as it is."""
        folder, n = self.folder, self._trials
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
        rerun.unregister_shutdown()
        self._failure.exit_without_cleanup = True  # for a CLI: see sessions.cli.main
        F.release_space(folder)
        self.session_json.end(
            "interrupted",
            time.time(),
            self.clock.last_t,
            self.clock.last_seq,
            frames=self.frames.frames,
            failure=f"{'disk full' if error.errno == errno.ENOSPC else error}",
        )
        try:
            self.session_json.write()
        except OSError:
            pass  # session.json then says "running" and the reader reports the session as interrupted
        self._lock.release()
        return self._failure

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
            self.frames.flush,
            self._send_duration,
            lambda: self.mcap.close({"status": status, "trials": self._trials}),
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
        doc = self.session_json
        compacted = False
        if self._optimize_rrd and not errors and status == "completed":
            compacted = compact_segments(self.folder, doc.data["segments"][:-1], self.rerun.path, notify, cancelled)
        doc.end(
            status,
            time.time(),
            self.clock.last_t,
            self.clock.last_seq,
            frames=self.frames.frames,
            rrd_compacted=compacted,
            bad_frames_flagged=self.frames.flagged,
            viewer_dropped=self.rerun.viewer_dropped,
            rerun_fast_log_fallbacks=self.rerun.fast_log_fallbacks,
        )
        if self.viewer_problem:
            doc.current["viewer_problem"] = self.viewer_problem
        try:
            doc.write()
        except OSError as e:
            raise RecordingError(f"cannot write {self.folder / F.SESSION_JSON}: {e.strerror or e}") from None
        finally:
            self._lock.release()
        if errors:
            raise RecordingError(f"closing the recordings of {self.folder} failed: {errors[0]}")

    def _send_duration(self) -> None:
        """The segment's skin time and wall time as the recording property ``duration``."""
        first = self.clock.first_frame_t
        skin = (self.clock.last_t - first) if first is not None else 0.0
        self.rerun.duration(skin, time.time() - self.t_wall_start, self._trials, self.frames.frames)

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
