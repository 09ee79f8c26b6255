"""Assembling a session from its options and running it: the model, the recorder (with its
viewer and marker stream), the sensation, the controller and the runner, for ``run`` and ``resume``.

The commands stay thin: they choose the options; ``execute`` runs the session to its end and
returns its ``Outcome`` (``sessions.session.outcome``). What the session records about itself is
``sessions.session.metadata``; ``sessions.session.resume`` prepares a continuation.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from face_renderer.controller import EmotionController
from perception.constants import SKIN_PART_SIZES, SKIN_RATE_HZ, TOUCH_CLASSES
from perception.decision import TrialBelief
from perception.errors import ModelFileError
from perception.events import SessionStart
from perception.model import DEFAULT_MODEL_PATH, TouchModel, default_model
from perception.sensation import Sensation
from perception.version import package_version
from recorder import SessionRecorder, viewer
from recorder.fanout import EventFanout
from recorder.folder import DEFAULT_MIN_FREE_BYTES, JOURNAL, file_sha256
from recorder.journal import read_journal
from recorder.lsl_markers import MarkerOutlet
from sessions.session.control import SessionControl
from sessions.session.face_relay import FaceRelay
from sessions.session.metadata import sensation_settings
from sessions.session.collection_counts import summarise_collection
from sessions.session.outcome import Outcome, accuracy_by_threshold, summarise_free
from sessions.session.protocol import Protocol, TrialSpec
from sessions.session.free_plan import FreeLimits
from sessions.session.runner import DEFAULT_STREAM_TIMEOUT_S, SessionRunner
from sessions.session.terminal import KeyboardControl
from sessions.session.warmup import warm_pipeline


def load_model(path: str | Path | None):
    """The touch model and its metadata entry (file name, SHA-256, features, training hash; ``path``,
    where it was loaded from, is for this process only: ``new_metadata`` leaves it out).

    Raises ``ModelFileError`` (one line) for a missing, corrupt or wrong-version file.
    """
    if path is None:
        model, file = default_model(), Path(DEFAULT_MODEL_PATH)
    else:
        file = Path(path)
        if not file.is_file():
            raise ModelFileError(f"model file not found: {file}")
        model = TouchModel.load(file)
    missing = [c for c in TOUCH_CLASSES if c not in list(model.classes)]
    if missing:
        raise ModelFileError(f"model {file} has no class {missing[0]!r}")
    info = {
        "file": file.name,
        "sha256": file_sha256(file),
        "features": list(model.features),
        "training_hash": getattr(model, "training_hash", None),
        "default": path is None,
        "path": str(file.resolve()),
    }
    return model, info


def _open_recorder(
    session_dir: Path,
    metadata: dict[str, Any],
    model,
    model_info: dict[str, Any],
    *,
    session_id: str,
    parts: tuple[str, ...],
    resume: bool,
    viewer: str | None,
    foxglove: int | None = None,
    min_free_bytes: int | None = None,
    source=None,
):
    return SessionRecorder(
        session_dir,
        {**metadata, "session_id": session_id},
        model=model,
        viewer=viewer,
        session_id=session_id,
        parts=tuple(parts),
        resume=resume,
        min_free_bytes=DEFAULT_MIN_FREE_BYTES if min_free_bytes is None else int(min_free_bytes),
        model_file=model_info.get("attach") or model_info["path"],
        foxglove=foxglove,
        # a live clock with its own zero (LSL) says how it maps to the wall clock
        clock_offset=getattr(source, "wall_clock_offset", lambda: None)(),
    )


def start_viewer() -> str | None:
    """Spawn a native Rerun viewer listening on 127.0.0.1 and return the gRPC URL to stream to.

    The recorder streams to it through a non-blocking relay: a viewer that is slow or closed cannot
    stall the recording. A viewer that cannot start at all (no usable display) gives a one-line
    notice and None: the session runs headless, recorded as usual.
    """
    port = viewer.free_port()
    proc = viewer.spawn(["--port", port, "--bind", "127.0.0.1"])
    if proc.up_after(1.5):
        return viewer.grpc_url(port)  # still running: the window is up
    print(
        f"touch-emotion: the Rerun viewer could not start ({proc.reason()[:160]}); running headless "
        "(the session is recorded as usual)",
        file=sys.stderr,
    )
    return None


def execute(
    *,
    session_dir: Path,
    session_id: str,
    metadata: dict[str, Any],
    protocol: Protocol,
    remaining: list[TrialSpec],
    n_done: int,
    model,
    model_info: dict[str, Any],
    source,
    resumed: bool,
    segment: int,
    ui=None,
    viewer: str | None = None,
    mapping=None,
    face_sink=None,
    adaptation=None,
    foxglove: int | None = None,
    sensation_params=None,
    labelled=None,
    scored: bool = True,
    stream_timeout_s: float | None = None,
    min_free_bytes: int | None = None,
    markers=None,
    free_limits: FreeLimits | None = None,
    until_window_ends: bool = False,
) -> Outcome:
    """Run (or continue) a session to its end and return its outcome. Signals abort it cleanly.

    ``viewer``: None (headless), ``"spawn"`` or a running viewer's gRPC URL.
    ``foxglove``: serve the session live to Foxglove on this 127.0.0.1 port (None: not served).
    ``stream_timeout_s``: a live stream silent this long pauses the session for the operator (0: never).
    ``min_free_bytes``: refuse to start with less free disk space in the session folder.
    ``markers``: a consumer of every event beside the recorder (``recorder.fanout.EventFanout``), e.g.
    the session's LSL marker stream (``open_marker_outlet``); closed with the recorder.
    ``face_sink`` (optional, e.g. ``sessions.session.face_sink.FaceSink``) also shows each face on the robot,
    from a worker thread (``sessions.session.face_relay.FaceRelay``).
    ``adaptation`` (optional ``sessions.session.adaptation.SessionAdaptation``): the participant's model
    decides and learns after each trial; its participant model file is written into the folder at
    the end of the segment (whatever the status).
    ``sensation_params``: the ``SensationParams`` (default: the model's, else the iCub defaults);
    the rate, when not set, is the source's. The settings used are recorded in session.json.
    ``labelled``: the recording's labelled trials (``sessions.sources.base.TrialWindow``): each trial
    then starts and ends with its labelled window instead of the protocol's timing; with
    ``until_window_ends`` each window gives as many trials as decisions it holds (the live protocol:
    ``SessionRunner``'s ``until_window_ends``). ``scored``:
    False for an unlabelled recording (no instruction to compare with).
    ``free_limits``: what is left of a free session (``FreeLimits``; default: the whole protocol's,
    for a new free session; ``prepare_resume`` gives a resumed one's).
    """
    if protocol.is_free and free_limits is None:
        free_limits = FreeLimits.of(protocol)
    controller = EmotionController(mapping)
    source_cfg = metadata.get("source") or {}
    kind = source_cfg.get("kind")
    # explicit settings, else those the session recorded (resume), else the model's, else the defaults;
    # the rate, when not set, is the source's
    params = (
        sensation_params
        or (
            sensation_settings(metadata)
            if isinstance(metadata.get("sensation"), dict)
            else getattr(model, "sensation", None)
        )
        or sensation_settings({})
    )
    sensation = Sensation(source.parts, params, rate_hz=getattr(source, "rate_hz", None))
    metadata = {**metadata, "emotion_mapping": dict(controller.mapping), "sensation": sensation.params.to_dict()}
    decider = adaptation.model if adaptation is not None else model
    warm_pipeline(decider, controller)
    control = SessionControl()
    start = SessionStart(session_id=session_id, t_wall=time.time(), metadata=metadata, resumed=resumed)
    # "spawn": start a native viewer here; any other value: the gRPC URL of a running viewer
    viewer_url = start_viewer() if viewer == "spawn" else (viewer or None)
    try:
        # signals first: from the moment the folder exists, SIGINT/SIGTERM end the session in order
        with control.signals():
            recorder = _open_recorder(
                session_dir,
                metadata,
                model,
                model_info,
                session_id=session_id,
                parts=source.parts,
                resume=resumed,
                viewer=viewer_url,
                foxglove=foxglove,
                min_free_bytes=min_free_bytes,
                source=source,
            )
            if recorder.foxglove is not None:
                print(
                    f"foxglove: ws://127.0.0.1:{recorder.foxglove.port} (Foxglove: Open connection -> "
                    f"Foxglove WebSocket; layout docs/foxglove/touch_emotion_layout.json)",
                    file=sys.stderr,
                    flush=True,
                )
            segment = int(getattr(recorder, "segment", segment))
            keep_truth = getattr(source, "keep_truth_in", None)
            if keep_truth is not None:  # a simulated free participant's ground truth, beside the session
                keep_truth(session_dir)
            if markers is not None:
                recorder = EventFanout(recorder, [markers])
            runner = SessionRunner(
                source,
                remaining,
                protocol,
                recorder,
                model=decider,
                controller=controller,
                belief=TrialBelief,
                sensation=sensation,
                session_start=start,
                control=control,
                ui=ui,
                # windows repeated until they end: as many trials as decisions, not known before
                n_total=(0 if until_window_ends else len(labelled)) if labelled else protocol.n_trials,
                n_done=n_done,
                face_relay=FaceRelay(face_sink) if face_sink is not None else None,
                adaptation=adaptation,
                labelled=labelled,
                stream_timeout_s=DEFAULT_STREAM_TIMEOUT_S if stream_timeout_s is None else stream_timeout_s,
                ends_with_source=kind == "recorded",
                free=free_limits if protocol.is_free else None,
                until_window_ends=until_window_ends,
            )
            with KeyboardControl(control):
                try:
                    stats = runner.run()
                finally:
                    if adaptation is not None:
                        adaptation.write(session_dir)
    finally:
        source.close()
    trials = read_journal(Path(session_dir) / JOURNAL)[0]  # a line cut by a crash is skipped
    thresholds = tuple(sorted({float(lt.threshold) for lt in labelled})) if labelled else protocol.thresholds
    icub = all(p in SKIN_PART_SIZES for p in source.parts)
    return Outcome(
        session_dir=session_dir,
        session_id=session_id,
        status=stats.status,
        stats=stats,
        trials=trials,
        thresholds=thresholds,
        # an unlabelled recording has no plan of its own: it gives as many trials as it holds
        n_planned=(len(trials) if until_window_ends and protocol.decides else len(labelled))
        if labelled
        else (
            len(trials)
            if kind == "recorded" and protocol.decides and stats.status == "completed"
            else protocol.n_trials
        ),
        segment=segment,
        summary=(
            summarise_free(trials, stats)
            if protocol.is_free
            else accuracy_by_threshold(trials, thresholds)
            if protocol.decides
            else summarise_collection(trials)
        ),
        collect=not protocol.decides,
        free=protocol.is_free,
        scored=scored and not protocol.is_free,
        resumable=kind != "recorded",
        paper=scored and icub and protocol.decides and not protocol.is_free,
        realtime=bool(getattr(source, "realtime", source_cfg.get("realtime", False))),
        rate_hz=float(getattr(source, "rate_hz", None) or SKIN_RATE_HZ),
    )


def open_marker_outlet(name: str, *, session_id: str, participant: str, wait_s: float, event_clock: bool = False):
    """The session's LSL marker stream (``recorder.lsl_markers.MarkerOutlet``), once a consumer
    (LabRecorder) is connected or ``wait_s`` has passed. Opened before the source, so a live
    stream's frames do not pile up meanwhile (the markers are stamped when the session handles
    an event: a backlog would put them late), and a stream that cannot open leaves no folder.
    ``event_clock``: the source runs on the LSL clock (``lsl:``): markers carry the events' own times."""
    markers = MarkerOutlet(
        name, session_id=session_id, participant=participant, software=package_version(), event_clock=event_clock
    )
    print(
        f"lsl: session events published as marker stream {name!r} (type Markers)"
        + (f"; waiting up to {wait_s:g} s for a consumer (LabRecorder)" if wait_s > 0 else ""),
        file=sys.stderr,
        flush=True,
    )
    if not markers.wait_for_consumer(wait_s) and wait_s > 0:
        print(
            f"lsl: no consumer of {name!r} after {wait_s:g} s; starting (a consumer connecting later gets the "
            "events from then on)",
            file=sys.stderr,
            flush=True,
        )
    return markers
