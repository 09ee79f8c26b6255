"""The Rerun side of the recorder: one ``session[.resume-n].rrd`` per segment, plus an optional live viewer.

Entity tree (docs/recording.md)::

    /skin/<part>/taxels        Points2D on the part's layout: positions static, colours + radii per frame
    /skin/<part>/outline       triangle outlines (static);  /skin/<part>/label  part name (static)
    /skin/<part>/raw           Tensor (triangle x offset) of the raw port vector, every frame
    /skin/<part>/activation    Scalars: peak normalised taxel value per frame (0..1)
    /skin/<part>/bad_frames    TextLog + AnyValues of frames the recorder flagged (values as received)
    /perception/contacts       AnyValues per contact (Contact.to_dict: every feature, times, part, index)
    /perception/feature_space  contacts as points (x = pressure * scale, y = -duration) over the
                               class Gaussians (1 and 2 sigma ellipses, static)
    /perception/posterior/<class>, /perception/posterior/threshold   series, cleared at each trial
                               start (a trial's curve starts at the uniform prior, never joined to
                               the previous trial's); /perception/posterior/trial_start   a marker
                               per trial start (the trial boundaries)
    /perception/posterior_now  the posterior as labelled bars in the class colours, with values
                               (LineStrips2D: one thick vertical strip per class) and the threshold
    /perception/feature_space/adapted/<class>   the adapted class Gaussians after each trial (run --adapt)
    /perception/model_update   TextLog + AnyValues per adaptation step (version, label, contacts learnt)
    /action/decision           TextLog + AnyValues (touch, confidence, contacts_used, instructed, correct, emotion)
    /environment/face          EncodedImage (PNG) + AnyValues (emotion, LED codes, commands)
    /protocol/trial            TextLog + AnyValues at trial start and end
    /annotations               TextLog: operator notes, session start/end, stream gaps, bad frames

This module decides what each event looks like (entities, archetypes, colours; the static scene
drawn once, body map and feature space, is ``rerun_scene``); how the rows
travel (the probed fast log path, batched tensor columns, the live-viewer relay, compaction at
close) is ``rerun_stream``. Frames arrive in blocks per part (``blocks.FrameBlock``) and are sent
with ``send_columns`` (one chunk per block and entity; ``frame_pieces`` lets the recorder spread a
block's three sends over the following frames); low-rate events are logged as prebuilt Arrow rows
(``rerun_rows``: the SDK's own descriptors and types, checked against it), the timelines set once
per event. Log texts come from the recorder (``texts``), the same words as the MCAP ``/log``.
"""

from __future__ import annotations

from datetime import timedelta
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pyarrow as pa
import rerun as rr

from perception.events import Contact, Decision, FaceChange, ModelUpdate, PosteriorUpdate, TrialEnd, TrialStart
from perception.constants import SKIN_PART_SIZES, TOUCH_CLASSES, TRIANGLE_SIZE
from perception.layout import part_size, taxel_layout

from . import rerun_rows as R
from . import style
from .blocks import FrameBlock
from .rerun_scene import (
    Entity,
    FeatureFrame,
    class_strips,
    feature_space,
    label_code,
    label_series,
    part_entities,
    posterior_series,
    safe_name,
)
from .rerun_stream import (
    APPLICATION_ID,
    WRITE_FOOTER,
    ArrowBatch,
    RowLogger,
    ViewerRelay,
    probe_fast_log,
    tensor_column,
)
from .json_encoding import jsonable

Times = tuple[tuple[str, str, float], ...]
_LEVELS = {
    "info": rr.TextLogLevel.INFO,
    "warning": rr.TextLogLevel.WARN,
    "error": rr.TextLogLevel.ERROR,
    "debug": rr.TextLogLevel.DEBUG,
}
#: Posterior-now bars: half width of a bar (x units; bars at x = 0..K-1, height = p).
_BAR_HALF_WIDTH = 0.32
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
        feats = tuple(e.features)
        pi = feats.index("pressure") if "pressure" in feats else None
        di = feats.index("duration") if "duration" in feats else None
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
        if pi is not None or di is not None:
            dmax = self._feature_frame.dmax
            for k, cls in enumerate(e.classes):
                strips, centre = class_strips(
                    self._feature_frame, np.asarray(e.means[k]), np.asarray(e.covariances[k]), pi, di
                )
                color = style.class_color(cls)
                entries.append(
                    (
                        f"/perception/feature_space/adapted/{safe_name(cls)}",
                        R.sdk_rows(
                            rr.LineStrips2D(
                                strips,
                                colors=color,
                                radii=0.004 * dmax,
                                labels=[f"{cls} (adapted)"] + [""] * (len(strips) - 1),
                            )
                        ),
                    )
                )
                entries.append(
                    (
                        f"/perception/feature_space/adapted/{safe_name(cls)}/mean",
                        R.sdk_rows(rr.Points2D(centre, colors=color, radii=0.008 * dmax)),
                    )
                )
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
        k = block.count
        if k == 0:
            return []
        part = block.part
        self._draw_part(part)
        layout = taxel_layout(part)
        vals = block.values[:k].copy()
        idx = [
            rr.TimeColumn("frame", sequence=block.seq[:k].copy()),
            rr.TimeColumn("session_time", duration=block.session_time[:k].copy()),
            rr.TimeColumn("wall_time", timestamp=block.t_receive[:k].copy()),
            rr.TimeColumn("trial", sequence=block.trial[:k].copy()),
        ]
        base = f"/skin/{part}"
        taxel_idx = np.flatnonzero(layout.taxel)

        def taxels() -> None:
            tax = vals.take(taxel_idx, axis=1)
            level = np.clip(np.rint(tax), 0, 255).astype(np.uint8)
            lengths = np.full(k, tax.shape[1], np.int32)
            # prebuilt Arrow columns: Points2D.columns(colors=..., radii=...) is ~100x slower on 20k points
            colors = rr.ComponentColumn(
                rr.Points2D.descriptor_colors(), ArrowBatch(pa.array(style.VALUE_RGBA[level].reshape(-1), pa.uint32()))
            )
            radii = rr.ComponentColumn(
                rr.Points2D.descriptor_radii(),
                ArrowBatch(pa.array(style.VALUE_RADIUS[level].reshape(-1), pa.float32())),
            )
            self._columns(f"{base}/taxels", idx, [colors.partition(lengths), radii.partition(lengths)])

        # the iCub port as triangle slot x offset; another array as its values in order
        icub = part in SKIN_PART_SIZES

        def raw() -> None:
            with np.errstate(invalid="ignore"):
                u8 = vals.astype(np.uint8)
            data = u8 if np.equal(u8, vals).all() else vals
            tensor = (
                tensor_column(data.reshape(k, -1, TRIANGLE_SIZE), ("triangle", "offset"))
                if icub
                else tensor_column(data.reshape(k, -1), ("taxel",))
            )
            self._columns(f"{base}/raw", idx, [tensor])

        def activation() -> None:
            peak = vals.take(taxel_idx, axis=1).max(axis=1)
            col = rr.ComponentColumn(
                rr.Scalars.descriptor_scalars(), ArrowBatch(pa.array(peak.astype(np.float64) / style.FULL_SCALE))
            )
            self._columns(f"{base}/activation", idx, [col])

        return [taxels, raw, activation]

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
        self.rec.flush(timeout_sec=30.0)
        if self._viewer is not None:
            self._viewer.submit(lambda rec: rec.flush(timeout_sec=0.0))

    def close(self) -> None:
        self.rec.flush(timeout_sec=60.0)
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


def posterior_bars(post: np.ndarray, threshold: float | None) -> list[Any]:
    """The "posterior now" drawing: a bar per class (x = class index, height = probability) in the
    class colour, labelled ``class p``, and a grey line at the threshold. Drawn in a 2D view since
    Rerun's BarChart has one colour and numbered bars only; each bar is a comb of thin vertical
    strips (a strip's round caps would add its radius to a single thick strip's height)."""
    k = len(TOUCH_CLASSES)
    p = np.clip(np.nan_to_num(np.asarray(post, dtype=float).reshape(-1)[:k]), 0.0, 1.0)
    tpl = _bar_template(k, threshold)
    points = tpl["x"].copy()
    points[: k * _BAR_STRIPS, 1, 1] = -np.repeat(np.maximum(p, 0.004), _BAR_STRIPS)  # a 2D view's y axis points down
    labels = [""] * len(points)
    first = k * _BAR_STRIPS  # then one label strip per class under its bar, then the threshold's
    for i, (c, v) in enumerate(zip(TOUCH_CLASSES, p)):
        labels[first + i] = f"{c} {v:.2f}"
    if threshold is not None:
        labels[-1] = f"threshold {threshold:g}"
    return R.line_strips(points, tpl["colors"], tpl["radii"], tuple(labels), True)


_BAR_STRIPS = 9


@lru_cache(maxsize=16)
def _bar_template(k: int, threshold: float | None) -> dict[str, Any]:
    offsets = np.linspace(-_BAR_HALF_WIDTH, _BAR_HALF_WIDTH, _BAR_STRIPS)
    n = k * _BAR_STRIPS
    x = np.zeros((n + k + 2 * (threshold is not None), 2, 2))
    x[:n, :, 0] = (np.arange(k)[:, None] + offsets[None, :]).reshape(-1)[:, None]
    # label strips: a hairline under each bar (y down: +0.07 is below the axis), carrying its label
    x[n : n + k, :, 0] = np.arange(k)[:, None] + np.array([-_BAR_HALF_WIDTH, _BAR_HALF_WIDTH])[None, :]
    x[n : n + k, :, 1] = 0.07
    colors = [tuple(style.class_color(c)) for c in TOUCH_CLASSES for _ in range(_BAR_STRIPS)]
    colors += [tuple(style.class_color(c)) for c in TOUCH_CLASSES]
    radii = [_BAR_HALF_WIDTH / (_BAR_STRIPS - 1)] * n + [0.004] * k
    if threshold is not None:  # a line across the bars, then a short strip right of them with the label
        x[-2] = [[-0.5, -threshold], [k - 0.5, -threshold]]
        x[-1] = [[k - 0.45, -threshold], [k + 0.75, -threshold]]
        colors += [tuple(style.THRESHOLD_COLOR)] * 2
        radii += [0.006, 0.006]
    return {"x": x, "colors": tuple(colors), "radii": tuple(radii)}


def _flat_properties(metadata: dict[str, Any]) -> dict[str, Any]:
    """Metadata as AnyValues-friendly values: scalars and flat lists as is, anything nested as JSON text."""
    import json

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
