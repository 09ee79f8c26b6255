"""The Rerun side of the recorder: one ``session[.resume-n].rrd`` per segment, plus an optional live viewer.

The entity tree, every entity with its archetypes and rows: docs/recording.md ("Rerun entity tree").

This module decides what each event looks like (entities, archetypes, colours; the drawings, the
static scene drawn once (body map and feature space), the adapted Gaussians and the posterior-now
bars, are ``rerun_scene``); how the rows travel (the probed fast log path, batched tensor columns,
the live-viewer relay, compaction at close) is ``rerun_stream``. Frames arrive in blocks per part
(``blocks.FrameBlock``) and are sent with ``send_columns`` (``rerun_frames``: one chunk per block
and entity; ``frame_pieces`` lets the recorder spread a block's three sends over the following
frames); low-rate events are logged as prebuilt Arrow rows
(``rerun_rows``: the SDK's own descriptors and types, checked against it), the timelines set once
per event. Log texts come from the recorder (``texts``), the same words as the MCAP ``/log``.
"""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path
from typing import Any, Callable
import json

import numpy as np
import pyarrow as pa
import rerun as rr

from perception.events import Contact, Decision, FaceChange, ModelUpdate, PosteriorUpdate, TrialEnd, TrialStart
from perception.constants import TOUCH_CLASSES
from perception.layout import part_size

from . import rerun_rows as R
from . import style
from .blocks import FrameBlock
from .rerun_frames import block_sends
from .rerun_scene import (
    adapted_gaussians,
    Entity,
    FeatureFrame,
    feature_space,
    label_code,
    label_series,
    part_entities,
    posterior_bars,
    posterior_series,
    safe_name,
)
from .rerun_stream import (
    APPLICATION_ID,
    WRITE_FOOTER,
    RowLogger,
    ViewerRelay,
    flush_file,
    probe_fast_log,
)
from .json_encoding import jsonable

Times = tuple[tuple[str, str, float], ...]
_LEVELS = {
    "info": rr.TextLogLevel.INFO,
    "warning": rr.TextLogLevel.WARN,
    "error": rr.TextLogLevel.ERROR,
    "debug": rr.TextLogLevel.DEBUG,
}
#: Shift of a trial's first posterior point after the clear at its start (so the clear cannot hide it), s.
_AFTER_CLEAR_S = 1e-3


# --- the sink -----------------------------------------------------------------------------------
#: "not scored" (nothing instructed): a boolean null, so ``correct`` keeps one type (rerun fixes an
#: AnyValues field's type at its first use in a process: a text "unknown" and a later bool clashed).
_NOT_SCORED = pa.array([None], type=pa.bool_())


def _correct(correct: bool | None):
    return _NOT_SCORED if correct is None else bool(correct)


class RerunSink:
    """Writes one segment's ``.rrd`` (and optionally streams to a live viewer).

    Args:
        path: ``.rrd`` file to create.
        recording_id: Rerun recording id (the session id: every segment of a session shares it, so
            the viewer merges them into one recording).
        parts: skin parts to set up (static layout drawn up front; others on first frame).
        metadata: session metadata, stored as recording properties.
        model: touch model to draw in the feature space (duck-typed: ``classes``, ``features``,
            ``means_`` (K, d), ``covariances_`` (K, d, d)); None draws no class Gaussians.
        blueprint: default blueprint stored in the file.
        viewer: None, a gRPC URL (``rerun+http://127.0.0.1:9876/proxy``) of a running viewer, or
            ``"serve:<port>"`` to host a gRPC server on 127.0.0.1 that a viewer can connect to.
    """

    def __init__(
        self,
        path: Path,
        recording_id: str,
        parts: tuple[str, ...],
        metadata: dict[str, Any],
        model: Any = None,
        blueprint: Any = None,
        viewer: str | None = None,
        recording_name: str | None = None,
    ):
        self.path = path
        batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=1), flush_num_bytes=4 << 20)
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, batcher_config=batcher)
        self.rec.set_sinks(rr.FileSink(str(path), write_footer=WRITE_FOOTER), default_blueprint=blueprint)
        self._viewer: ViewerRelay | None = None
        if viewer:
            self._viewer = ViewerRelay(recording_id, viewer, blueprint, batcher)
        self.log_path, self.log_path_reason = probe_fast_log()
        self._rows = RowLogger(self.log_path)
        self._drawn_parts: set[str] = set()
        self._placements = style.placements(tuple(p for p in parts if part_size(p) is not None))
        self._marked_parts: set[str] = set()
        self._feature_frame = FeatureFrame(1.0, 1.0, 1.0)  # set by _setup_static
        self.bad_frames = 0
        self._threshold: float | None = None
        self._labels_styled = False  # the live-label track's style, logged at the first label
        self._emit(lambda rec: rec.send_recording_name(recording_name or recording_id))
        self.properties(metadata)
        self._setup_static(parts, model)
        _warm_rows()

    def properties(self, metadata: dict[str, Any]) -> None:
        """Session metadata as the recording property ``session`` (a later call replaces it)."""
        props = _flat_properties(metadata)
        if props:
            self._emit(lambda rec: rec.send_property("session", rr.AnyValues(**props)))

    def duration(self, skin_s: float, wall_s: float, trials: int, frames: int) -> None:
        """The recording property ``duration``: the session's skin (source) time beside the wall
        time it took to run (a simulated session runs many times faster than real time, so the
        viewer's own duration, taken from the log-time timeline, says little about the session)."""
        self._emit(
            lambda rec: rec.send_property(
                "duration",
                rr.AnyValues(
                    skin_s=round(float(skin_s), 3),
                    wall_s=round(float(wall_s), 3),
                    trials=int(trials),
                    frames=int(frames),
                    real_time_factor=round(float(skin_s) / wall_s, 2) if wall_s > 0 else 0.0,
                ),
            )
        )

    @property
    def fast_log_fallbacks(self) -> int:
        """Rows the fast path refused (logged through ``rec.log`` instead)."""
        return self._rows.fallbacks

    # -- plumbing ---------------------------------------------------------------------------------
    def _emit(self, fn: Callable[[rr.RecordingStream], None]) -> None:
        fn(self.rec)
        if self._viewer is not None:
            self._viewer.submit(fn)

    def _log(self, path: str, times: Times, *archetypes: Any, static: bool = False) -> None:
        def fn(rec: rr.RecordingStream) -> None:
            if static:
                rec.log(path, *archetypes, static=True)
                return
            rec.reset_time()
            for name, kind, value in times:
                rec.set_time(name, **{kind: value})
            rec.log(path, *archetypes)

        self._emit(fn)

    def _log_event(self, times: Times, entries: list[tuple[str, list[Any]]]) -> None:
        """Several entities of one event at the same times: the timeline state is set once, and
        each entity is one ``log`` of prebuilt rows (``rerun_rows``)."""

        def fn(rec: rr.RecordingStream) -> None:
            rec.reset_time()
            for name, kind, value in times:
                rec.set_time(name, **{kind: value})
            native = self._rows.native(rec)
            for path, rows in entries:
                self._rows(rec, native, path, rows)

        self._emit(fn)

    def _columns(self, path: str, indexes: list[Any], columns: Any) -> None:
        self._emit(lambda rec: rec.send_columns(path, indexes=indexes, columns=columns))

    # -- static drawing ---------------------------------------------------------------------------
    def _setup_static(self, parts: tuple[str, ...], model: Any) -> None:
        for part in parts:
            self._draw_part(part)
        self._static(posterior_series())
        self._feature_frame, entities = feature_space(model)
        self._static(entities)

    def _static(self, entities: list[Entity]) -> None:
        for path, archetype in entities:
            self._log(path, (), archetype, static=True)

    def _placement(self, part: str) -> style.Placement:
        place = self._placements.get(part)
        if place is None:  # a part that was not announced: drawn on its own
            place = self._placements[part] = style.placements((part,))[part]
        return place

    def _draw_part(self, part: str) -> None:
        if part in self._drawn_parts or part_size(part) is None:
            return
        self._drawn_parts.add(part)
        self._static(part_entities(part, self._placement(part)))

    def model_update(self, e: ModelUpdate, times: Times, text: str, level: str) -> None:
        """The adapted class Gaussians after a trial: ellipses under ``/perception/feature_space/adapted``
        on the trial timeline (the trained ones stay drawn, static, beside them), plus the figures."""
        entries: list[tuple[str, list[Any]]] = [
            (
                "/perception/model_update",
                R.text_log(text, _LEVELS[level])
                + R.any_values(
                    version=int(e.version),
                    label=e.label,
                    mode=e.mode,
                    contacts_learnt=int(e.contacts_learnt),
                    n_adapted=[int(v) for v in e.n_adapted],
                ),
            )
        ]
        entries += [(path, R.sdk_rows(a)) for path, a in adapted_gaussians(self._feature_frame, e)]
        self._log_event(times, entries)

    # -- frames -----------------------------------------------------------------------------------
    def frames(self, block: FrameBlock) -> None:
        """Send one block of a part's good frames: heat map, raw tensor and activation, one chunk each."""
        for piece in self.frame_pieces(block):
            piece()

    def frame_pieces(self, block: FrameBlock) -> list[Callable[[], None]]:
        """The sends of one block (heat map, raw tensor, activation) as three separate calls, on a
        copy of the block's rows: the recorder spreads them over the next frames, so that no
        single frame pays for the whole block (~1.4 ms) and the block can be reused at once."""
        if block.count == 0:
            return []
        self._draw_part(block.part)
        return block_sends(block, self._columns)

    def bad_frame(self, part: str, seq: int, times: Times, values: np.ndarray, reason: str) -> None:
        """A frame the recorder flagged: logged as text plus its values as received (never dropped)."""
        self.bad_frames += 1
        path = f"/skin/{safe_name(part)}/bad_frames"
        vals = [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]
        self._log(
            path,
            times,
            rr.TextLog(f"bad frame seq {seq}: {reason}", level=rr.TextLogLevel.WARN),
            rr.AnyValues(seq=int(seq), count=len(vals), reason=reason, values=vals if vals else None),
        )

    # -- events -----------------------------------------------------------------------------------
    def contact(self, c: Contact, times: Times, instructed: str | None) -> None:
        # the journal's fields (Contact.to_dict); the centroid is drawn on the skin below instead
        fields = {k: v for k, v in c.to_dict().items() if k != "centroid"}
        entries = [
            ("/perception/contacts", R.any_values(**fields)),
            (
                "/perception/feature_space/contacts",
                R.point2d(
                    float(c.pressure) * self._feature_frame.scale,
                    -float(c.duration),
                    style.class_color(instructed),
                    -5.0,
                    f"#{c.index}",
                    False,
                ),
            ),
        ]
        if isinstance(c.part, str) and part_size(c.part) is not None:
            cen = np.asarray(c.centroid, dtype=float).reshape(-1)[:2] * self._placement(c.part).scale
            if cen.size == 2 and np.all(np.isfinite(cen)):
                self._marked_parts.add(c.part)
                entries.append(
                    (
                        f"/skin/{c.part}/contact",
                        R.point2d(
                            float(cen[0]),
                            float(cen[1]),
                            (80, 220, 255),
                            -6.0,
                            f"#{c.index} p={c.pressure:.2f} d={c.duration:.2f}s",
                            True,
                        ),
                    )
                )
        self._log_event(times, entries)

    def _posterior_rows(self, post: np.ndarray) -> list[tuple[str, list[Any]]]:
        return [(f"/perception/posterior/{cls}", R.scalars(float(p))) for cls, p in zip(TOUCH_CLASSES, post)] + [
            ("/perception/posterior_now", posterior_bars(post, self._threshold))
        ]

    def posterior(self, u: PosteriorUpdate, times: Times) -> None:
        self._log_event(times, self._posterior_rows(np.asarray(u.posterior, dtype=float).reshape(-1)))

    def decision(
        self, d: Decision, times: Times, instructed: str | None, correct: bool | None, text: str, level: str
    ) -> None:
        self._log_event(
            times,
            [
                (
                    "/action/decision",
                    R.text_log(text, _LEVELS[level])
                    + R.any_values(
                        touch=d.touch or "undecided",
                        confidence=float(d.confidence),
                        contacts_used=int(d.contacts_used),
                        threshold=float(d.threshold),
                        forced=bool(d.forced),
                        instructed=instructed or "none",
                        correct=_correct(correct),
                    ),
                )
            ],
        )

    def face(self, f: FaceChange, times: Times) -> None:
        # the PNG the controller rendered, logged as is (no re-encoding)
        self._log_event(
            times,
            [
                (
                    "/environment/face",
                    R.encoded_image(bytes(f.png), "image/png")
                    + R.any_values(
                        emotion=f.emotion,
                        expression=f.expression,
                        leb=int(f.leb),
                        reb=int(f.reb),
                        mou=int(f.mou),
                        eli=int(f.eli),
                        commands=list(f.commands) or None,
                    ),
                )
            ],
        )

    def trial_start(self, e: TrialStart, times: Times, text: str, level: str) -> None:
        """The trial mark, then the posterior plot restarted: the series are cleared at the start
        (the previous trial's line ends there instead of running diagonally into this one), a
        boundary marker is set, and the uniform prior is drawn just after the clear."""
        self._threshold = float(e.threshold)
        clear = _clear_rows()
        entries = [
            (
                "/protocol/trial",
                R.text_log(text, _LEVELS[level])
                + R.any_values(phase="start", instructed=e.instructed or "none", threshold=float(e.threshold)),
            )
        ]
        entries += [(f"/perception/posterior/{cls}", clear) for cls in TOUCH_CLASSES]
        entries += [("/perception/posterior/threshold", clear), ("/perception/posterior/trial_start", R.scalars(1.0))]
        for part in sorted(self._marked_parts):  # contact markers show the current trial's contacts only
            entries.append((f"/skin/{part}/contact", clear))
        self._marked_parts.clear()
        self._log_event(times, entries)
        k = len(TOUCH_CLASSES)
        prior = self._posterior_rows(np.full(k, 1.0 / k))
        self._log_event(
            _shifted(times, _AFTER_CLEAR_S),
            prior[:k] + [("/perception/posterior/threshold", R.scalars(float(e.threshold)))] + prior[k:],
        )

    def trial_end(self, e: TrialEnd, times: Times, text: str, level: str) -> None:
        self._log_event(
            times,
            [
                (
                    "/protocol/trial",
                    R.text_log(text, _LEVELS[level])
                    + R.any_values(
                        phase="end",
                        decided=e.decided or "undecided",
                        emotion=e.emotion,
                        correct=_correct(e.correct),
                        forced=bool(e.forced),
                    ),
                ),
                ("/action/decision", R.any_values(emotion=e.emotion)),
                ("/perception/posterior/threshold", R.scalars(float(e.threshold))),
            ],
        )

    def label(self, e, times: Times, text: str, level: str) -> None:
        """The operator's live label: a log line beside the decisions (``/annotations/labels``) and
        ``/labels/live``, the label's code (``label_code``) as a step from this time on (its style
        logged at the first label: a session nobody labelled has no such entity)."""
        if not self._labels_styled:
            self._labels_styled = True
            self._static([label_series("/labels/live", "live label", (240, 200, 80))])
        self._log_event(
            times,
            [
                (
                    "/annotations/labels",
                    R.text_log(text, _LEVELS[level]) + R.any_values(label=e.label, key=e.key or "none"),
                ),
                ("/labels/live", R.scalars(float(label_code(e.label)))),
            ],
        )

    def annotation(self, text: str, level: str, times: Times) -> None:
        self._log_event(times, [("/annotations", R.text_log(text, _LEVELS[level]))])

    # -- lifecycle ------------------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Wait until the file has everything sent so far (a trial boundary)."""
        flush_file(self.rec, self.path, 30.0)
        if self._viewer is not None:
            self._viewer.submit(lambda rec: rec.flush(timeout_sec=0.0))

    def close(self) -> None:
        flush_file(self.rec, self.path, 60.0)
        self.rec.disconnect()
        if self._viewer is not None:
            self._viewer.close()

    @property
    def viewer_dropped(self) -> int:
        return self._viewer.dropped if self._viewer is not None else 0


def _warm_rows() -> None:
    """Make each row builder check itself against the SDK now (once per process), not on the
    first contact, decision or face of the session. AnyValues names are left to the first real
    value: the SDK fixes a name's type at its first use."""
    R.scalars(0.25)
    R.text_log("warm-up", rr.TextLogLevel.INFO)
    R.point2d(0.0, 0.0, style.class_color(None), -5.0, "#0", False)
    posterior_bars(np.full(len(TOUCH_CLASSES), 1.0 / len(TOUCH_CLASSES)), 0.5)
    R.encoded_image(b"\x89PNG", "image/png")
    for cls in TOUCH_CLASSES:
        R.color_u32(tuple(style.class_color(cls)))


def _shifted(times: Times, dt: float) -> Times:
    """``times`` moved ``dt`` seconds later on the clock timelines (sequence timelines unchanged)."""
    return tuple(
        (name, kind, value + dt if kind in ("duration", "timestamp") else value) for name, kind, value in times
    )


_CLEAR: list[Any] = []


def _clear_rows() -> list[Any]:
    if not _CLEAR:
        _CLEAR.extend(R.sdk_rows(rr.Clear(recursive=False)))
    return _CLEAR


def _flat_properties(metadata: dict[str, Any]) -> dict[str, Any]:
    """Metadata as AnyValues-friendly values: scalars and flat lists as is, anything nested as JSON text."""
    out: dict[str, Any] = {}
    for k, v in jsonable(metadata).items():
        key = safe_name(k)
        if v is None:
            continue
        if isinstance(v, (str, int, float, bool)):
            out[key] = v
        elif isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            out[key] = [float(x) for x in v]
        elif isinstance(v, list) and v and all(isinstance(x, str) for x in v):
            out[key] = v
        else:
            out[key] = json.dumps(v)
    return out
