"""Assembling a session: model, source, metadata, recorder and runner, for ``run`` and ``resume``.

The commands stay thin; everything a session needs to be reproduced or resumed goes into its
metadata (``session.json``): the protocol with its seed, the participant seed of the simulated
source, thresholds, the model file and its SHA-256, software and rerun versions, and the source.
"""
from __future__ import annotations

import json
import platform
import re
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY, SKIN_RATE_HZ, TOUCH_CLASSES
from perception.errors import ConfigError, TouchEmotionError
from perception.events import SessionStart
from recorder.folder import file_sha256
from sessions.protocol import Protocol, TrialSpec, folder_safe
from sessions.runner import RunStats, SessionControl, SessionRunner

#: Session folders and journal files named by the contract in docs/ARCHITECTURE.md.
JOURNAL = "trials.jsonl"
METADATA = "session.json"


class SessionError(TouchEmotionError):
    """A session folder that cannot be resumed (missing, completed, inconsistent)."""


# --- pieces ---------------------------------------------------------------------------------------

def load_model(path: str | Path | None):
    """The touch model and its metadata entry (file, SHA-256, features, training hash).

    Raises ``ModelFileError`` (one line) for a missing, corrupt or wrong-version file.
    """
    from perception.errors import ModelFileError
    from perception.model import DEFAULT_MODEL_PATH, TouchModel, default_model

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
        "file": str(file.resolve()),
        "sha256": file_sha256(file),
        "features": list(model.features),
        "training_hash": getattr(model, "training_hash", None),
        "default": path is None,
    }
    return model, info


def software_versions() -> dict[str, str]:
    from importlib import metadata

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "unknown"

    return {
        "touch-emotion": version("touch-emotion"),
        "rerun-sdk": version("rerun-sdk"),
        "mcap": version("mcap"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def derive_participant_seed(seed: int) -> int:
    """The simulated participant's seed, derived from the session seed (recorded separately)."""
    return int(np.random.SeedSequence([int(seed), 0x5EED]).generate_state(1)[0])


def new_session_dir(out: Path, pseudonym: str) -> tuple[str, Path]:
    """A fresh ``<out>/<pseudonym>-<UTC time>`` folder name (suffixed if taken) and its session id."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = f"{folder_safe(pseudonym)}-{stamp}"
    name, n = base, 1
    while (out / name).exists():
        n += 1
        name = f"{base}-{n}"
    return name, out / name


def read_journal(session_dir: Path) -> list[dict[str, Any]]:
    """Completed trials from ``trials.jsonl`` (the recorder's reader: a line cut by a crash is skipped)."""
    from recorder.journal import read_journal as _read

    trials, _bad = _read(Path(session_dir) / JOURNAL)
    return trials


def summarise(trials: list[dict[str, Any]], thresholds) -> dict[str, Any]:
    """Per-threshold accuracy (forced count as not correct), accuracy among decided, forced counts."""
    acc, acc_decided, forced, counts, contacts = {}, {}, {}, {}, {}
    for th in thresholds:
        rows = [r for r in trials if float(r["threshold"]) == float(th)]
        key = f"{float(th):g}"
        n = len(rows)
        correct = sum(bool(r.get("correct")) for r in rows)
        nf = sum(bool(r.get("forced")) for r in rows)
        counts[key], forced[key] = n, nf
        acc[key] = correct / n if n else None
        acc_decided[key] = correct / (n - nf) if n - nf else None
        contacts[key] = float(np.mean([r["contacts_used"] for r in rows])) if rows else None
    return {"trials_per_threshold": counts, "accuracy": acc, "accuracy_decided": acc_decided,
            "forced": forced, "mean_contacts": contacts}


# --- sources --------------------------------------------------------------------------------------

def source_config(spec: str, *, participant_seed: int, realtime: bool, wrong_rate: float,
                  parts: tuple[str, ...] | None, yarp_server: str | None = None) -> dict[str, Any]:
    """The JSON description of a source (kept in the metadata, so ``resume`` can reopen it)."""
    if spec == "simulated":
        from sessions.sources.simulated import DEFAULT_PARTS

        if not 0.0 <= wrong_rate <= 1.0:
            raise ConfigError(f"wrong-touch rate must be in [0, 1], not {wrong_rate}")
        return {"kind": "simulated", "participant_seed": int(participant_seed), "realtime": bool(realtime),
                "wrong_rate": float(wrong_rate), "parts": list(parts or DEFAULT_PARTS)}
    from sessions.sources.live import is_live_spec, live_source_config

    if is_live_spec(spec):  # lsl:<name>, yarp:<port>[,<port>...] (the live-sources module)
        return live_source_config(spec, yarp_server=yarp_server)
    if spec.startswith("recorded:"):
        path = spec.split(":", 1)[1]
        if not path:
            raise ConfigError("--source recorded:<path> needs a path")
        return {"kind": "recorded", "path": str(Path(path).resolve()), "realtime": bool(realtime)}
    raise ConfigError(f"unknown source {spec!r}; use simulated, recorded:<path>, lsl:<name> or yarp:<port>")


def open_source(config: dict[str, Any], *, t0: float = 0.0, seq0: int = 0):
    """Open the source a ``source_config`` describes, starting at source time ``t0``."""
    kind = config.get("kind")
    if kind == "simulated":
        from sessions.sources.simulated import SimulatedParticipant

        return SimulatedParticipant(parts=tuple(config["parts"]), seed=config["participant_seed"],
                                    wrong_rate=config["wrong_rate"], realtime=config["realtime"],
                                    t0=t0, seq0=seq0)
    if kind == "recorded":
        path = Path(config["path"])
        if not path.exists():
            raise ConfigError(f"recorded source not found: {path}")
        if (path / METADATA).exists() or path.suffix == ".mcap":
            from sessions.sources.session_replay import SessionReplaySource

            return SessionReplaySource(path, realtime=config.get("realtime", False))
        realtime = bool(config.get("realtime", False))
        if path.is_dir():  # a yarpdatadumper folder (data.log), or a folder of them (one per part)
            from sessions.sources.dumper import DumperSource

            if (path / "data.log").exists():
                return DumperSource(path, realtime=realtime)
            subs = sorted(d for d in path.iterdir() if (d / "data.log").exists())
            if subs:
                return DumperSource(subs, realtime=realtime)
            raise ConfigError(f"{path} is neither a session folder ({METADATA}) nor a yarpdatadumper folder (data.log)")
        from sessions.sources.import_format import ImportSource

        return ImportSource(path, realtime=realtime)
    if kind in ("lsl", "yarp"):
        from sessions.sources.live import open_live_source

        return open_live_source(config)
    raise SessionError(f"unknown source kind {kind!r} in the session metadata")


# --- a run ---------------------------------------------------------------------------------------

@dataclass
class Outcome:
    """What ``run_session`` returns to the command (the session folder holds the record)."""

    session_dir: Path
    session_id: str
    status: str
    stats: RunStats
    trials: list[dict[str, Any]]
    thresholds: tuple[float, ...]
    n_planned: int
    segment: int
    summary: dict[str, Any] = field(default_factory=dict)
    realtime: bool = False

    def as_json(self) -> dict[str, Any]:
        s = self.summary
        st = self.stats
        out = {
            "session_dir": str(self.session_dir), "session_id": self.session_id, "status": self.status,
            "segment": self.segment, "trials": len(self.trials), "trials_planned": self.n_planned,
            "accuracy": s["accuracy"], "accuracy_decided": s["accuracy_decided"], "forced": s["forced"],
            "mean_contacts": s["mean_contacts"],
            "paper_accuracy": {f"{k:g}": v for k, v in PAPER_ROBOT_ACCURACY.items()},
            "frames": st.frames, "bad_frames": st.bad_frames, "stream_gaps": st.gaps,
            "source_s": round(st.source_s, 3), "wall_s": round(st.wall_s, 3),
            "files": sorted(p.name for p in self.session_dir.iterdir() if p.is_file() and not p.name.startswith(".")),
        }
        out["speed_x_realtime"] = round(st.source_s / st.wall_s, 3) if st.wall_s and st.source_s else None
        if self.realtime and st.lag_s:
            out["lag"] = st.lag_summary()
        if st.abort_reason:
            out["abort_reason"] = st.abort_reason
        return out


def _open_recorder(session_dir: Path, metadata: dict[str, Any], model, model_info: dict[str, Any], *,
                   session_id: str, parts: tuple[str, ...], resume: bool, viewer: str | None):
    from recorder import SessionRecorder

    return SessionRecorder(session_dir, {**metadata, "session_id": session_id}, model=model, viewer=viewer,
                           session_id=session_id, parts=tuple(parts), resume=resume,
                           model_file=model_info["file"])


def start_viewer() -> str | None:
    """Spawn a native Rerun viewer listening on 127.0.0.1 and return the gRPC URL to stream to.

    The recorder streams to it through a non-blocking relay: a viewer that is slow or closed cannot
    stall the recording. A viewer that cannot start at all (no usable display) gives a one-line
    notice and None: the session runs headless, recorded as usual.
    """
    import socket
    import subprocess

    from recorder.viewer import rerun_binary

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([rerun_binary(), "--port", str(port), "--bind", "127.0.0.1"], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        proc.wait(timeout=1.5)
    except subprocess.TimeoutExpired:
        proc.stderr.close()
        return f"rerun+http://127.0.0.1:{port}/proxy"  # still running: the window is up
    lines = [x for x in proc.stderr.read().decode(errors="replace").splitlines() if x.strip()]
    reason = re.sub(r"\x1b\[[0-9;]*m", "", lines[-1]).strip() if lines else f"exit code {proc.returncode}"
    print(f"touch-emotion: the Rerun viewer could not start ({reason[:160]}); running headless "
          "(the session is recorded as usual)", file=sys.stderr)
    return None


def warm_faces(controller) -> None:
    """Render every face the session can show before it starts, so no decision pays a first render."""
    from face_renderer.render import render_face, render_png

    for emotion in {"neutral", *controller.mapping.values()}:
        render_face(emotion, controller.size)
        render_png(emotion, controller.size)


def warm_pipeline(model, controller) -> None:
    """Pay every first-call cost (lazy imports, caches) before the session starts, not at a decision.

    Runs a throwaway sensation over a short constructed contact, the model on its features, and
    renders every face of the mapping; nothing of it is recorded.
    """
    from perception.events import SkinFrame
    from perception.layout import taxel_layout
    from perception.sensation import Sensation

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


def execute(*, session_dir: Path, session_id: str, metadata: dict[str, Any], protocol: Protocol,
            remaining: list[TrialSpec], n_done: int, model, model_info: dict[str, Any], source,
            resumed: bool, segment: int, ui=None, viewer: str | None = None, mapping=None,
            face_sink=None) -> Outcome:
    """Run (or continue) a session to its end and return its outcome. Signals abort it cleanly.

    ``viewer``: None (headless), ``"spawn"`` or a running viewer's gRPC URL.
    ``face_sink`` (optional, e.g. ``sessions.face_sink.FaceSink``) also shows each face on the robot,
    from a worker thread (``sessions.runner.FaceRelay``).
    """
    from sessions.runner import FaceRelay

    from face_renderer.controller import EmotionController
    from perception.decision import TrialBelief
    from perception.sensation import Sensation

    from sessions.terminal import KeyboardControl

    controller = EmotionController(mapping)
    metadata = {**metadata, "emotion_mapping": dict(controller.mapping)}
    warm_pipeline(model, controller)
    sensation = Sensation(source.parts)
    control = SessionControl()
    start = SessionStart(session_id=session_id, t_wall=time.time(), metadata=metadata, resumed=resumed)
    # "spawn": start a native viewer here; any other value: the gRPC URL of a running viewer
    viewer_url = start_viewer() if viewer == "spawn" else (viewer or None)
    try:
        # signals first: from the moment the folder exists, SIGINT/SIGTERM end the session in order
        with control.signals():
            recorder = _open_recorder(session_dir, metadata, model, model_info, session_id=session_id,
                                      parts=source.parts, resume=resumed, viewer=viewer_url)
            segment = int(getattr(recorder, "segment", segment))
            runner = SessionRunner(source, remaining, protocol, recorder, model=model, controller=controller,
                                   belief=TrialBelief, sensation=sensation, session_start=start, control=control,
                                   ui=ui, n_total=protocol.n_trials, n_done=n_done,
                                   face_relay=FaceRelay(face_sink) if face_sink is not None else None)
            with KeyboardControl(control):
                stats = runner.run()
    finally:
        source.close()
    trials = read_journal(session_dir)
    return Outcome(session_dir=session_dir, session_id=session_id, status=stats.status, stats=stats,
                   trials=trials, thresholds=protocol.thresholds, n_planned=protocol.n_trials, segment=segment,
                   summary=summarise(trials, protocol.thresholds), realtime=bool(getattr(source, "realtime", metadata.get("source", {}).get("realtime", False))))


def new_metadata(*, pseudonym: str, protocol: Protocol, seed: int, source_cfg: dict[str, Any], source,
                 model_info: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    return {
        "participant": pseudonym,
        "protocol": protocol.to_dict(),
        "n_trials": protocol.n_trials,
        "thresholds": list(protocol.thresholds),
        "seeds": {"session": int(seed), "protocol": protocol.seed,
                  "participant": source_cfg.get("participant_seed")},
        "model": model_info,
        "software": software_versions(),
        "source": {**source_cfg, "description": getattr(source, "description", str(source)),
                   "parts": list(source.parts), "rate_hz": float(getattr(source, "rate_hz", SKIN_RATE_HZ))},
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join(argv if argv is not None else sys.argv),
    }


# --- printing --------------------------------------------------------------------------------------

#: Exit codes of an aborted session (its folder is valid and resumable): SIGINT, SIGTERM, other.
EXIT_ABORTED = {2: 130, 15: 143}
EXIT_ABORTED_OTHER = 3


def _size(path: Path) -> str:
    n = path.stat().st_size
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def print_outcome(outcome: Outcome, as_json: bool = False) -> int:
    """Print the result (a table, or JSON on stdout) and return the command's exit code."""
    st = outcome.stats
    if as_json:
        print(json.dumps(outcome.as_json(), indent=2))
    else:
        from rich.console import Console
        from rich.table import Table

        con = Console(highlight=False, soft_wrap=True)
        speed = f", {st.source_s / st.wall_s:.1f}x real time" if st.wall_s > 0 and st.source_s > 0 else ""
        con.print(f"session {outcome.session_id}: {outcome.status}, {len(outcome.trials)} of {outcome.n_planned} "
                  f"trials; this run {st.trials_completed} trials, {st.frames} frames, {st.source_s:.1f} s of skin "
                  f"in {st.wall_s:.1f} s wall{speed}")
        table = Table("threshold", "trials", "accuracy", "paper (iCub)", "forced", "accuracy of decided",
                      "mean contacts")
        s = outcome.summary
        for th in outcome.thresholds:
            k = f"{float(th):g}"
            acc, dec, paper = s["accuracy"][k], s["accuracy_decided"][k], PAPER_ROBOT_ACCURACY.get(float(th))
            pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
            mc = s["mean_contacts"][k]
            table.add_row(k, str(s["trials_per_threshold"][k]), pct(acc), pct(paper), str(s["forced"][k]), pct(dec),
                          "-" if mc is None else f"{mc:.2f}")
        con.print(table)
        if st.bad_frames or st.gaps:
            con.print(f"bad frames recorded: {st.bad_frames}; stream gaps: {st.gaps}")
        lag = st.lag_summary()
        if lag and outcome.realtime:
            con.print(f"real-time lag (frame due -> taken by the pipeline, per 50 Hz tick): p50 {lag['p50_ms']:.2f} ms, p99 {lag['p99_ms']:.2f} ms, "
                      f"max {lag['max_ms']:.2f} ms, mean of the last 10 % {lag['last_10pct_mean_ms']:.2f} ms "
                      f"(frame period {1e3 / SKIN_RATE_HZ:.0f} ms)")
        files = ", ".join(f"{p.name} ({_size(p)})" for p in sorted(outcome.session_dir.iterdir())
                          if p.is_file() and not p.name.startswith("."))
        con.print(f"files: {outcome.session_dir}/  {files}")
        if (outcome.session_dir / "session.rrd").exists():
            # the review command streams the recording (with its blueprint) into the viewer
            con.print(f"review: touch-emotion review {outcome.session_dir}  (--web, --screenshot out.png); "
                      f"audit: touch-emotion audit {outcome.session_dir}")
    if outcome.status == "completed":
        return 0
    print(f"touch-emotion: session {outcome.status} ({st.abort_reason or 'unfinished'}); "
          f"resume with: touch-emotion resume {outcome.session_dir}", file=sys.stderr)
    return EXIT_ABORTED.get(st.abort_signal, EXIT_ABORTED_OTHER)


# --- resume ----------------------------------------------------------------------------------------

def _session_status(session_dir: Path, meta: dict[str, Any]) -> str:
    try:
        from recorder import SessionReader  # the reader knows "interrupted" (running, writer gone)

        return str(SessionReader(session_dir).status)
    except ImportError:
        return str(meta.get("status", "unknown"))


def _last_recorded_time(session_dir: Path) -> float:
    """The latest source time in any MCAP segment (frames of a trial in progress included)."""
    try:
        from recorder import SessionReader

        rep = SessionReader(session_dir).recovery
        rep = rep() if callable(rep) else rep
        ts = [s.t_last for s in rep.segments if s.t_last is not None]
    except Exception:  # noqa: BLE001 - an unreadable segment: fall back on the journal
        return 0.0
    return max(ts, default=0.0)


def _resume_clock(session_dir: Path, trials: list[dict[str, Any]], rate_hz: float) -> tuple[float, int]:
    """Source time and frame sequence to continue from: past everything the folder recorded."""
    t_last = max([float(r.get("t", 0.0)) for r in trials] + [_last_recorded_time(session_dir)])
    seq_last = max([int(r.get("seq_end", -1)) for r in trials], default=-1)
    # one second of clock past the last recorded time, so segments never overlap on the timelines
    t0 = t_last + 1.0
    return t0, max(seq_last + 1, int(round(t0 * rate_hz)))


def prepare_resume(session_dir: Path) -> dict[str, Any]:
    """Everything ``execute`` needs to continue an interrupted or aborted session.

    Raises ``SessionError`` for a folder that is not a session, a completed session, or one whose
    model file changed since it started.
    """
    from perception.errors import ModelFileError

    session_dir = Path(session_dir)
    meta_path = session_dir / METADATA
    if not meta_path.is_file():
        raise SessionError(f"{session_dir} is not a session folder (no {METADATA})")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise SessionError(f"{meta_path} is unreadable: {exc}") from None
    status = _session_status(session_dir, meta)
    if status == "completed":
        raise SessionError(f"session {session_dir} is already completed; nothing to resume")
    if status == "running":
        raise SessionError(f"session {session_dir} is still being recorded by another process")
    for key in ("protocol", "model", "source", "participant"):
        if key not in meta:
            raise SessionError(f"{meta_path} has no {key!r}; it was not written by touch-emotion run")
    protocol = Protocol.from_dict(meta["protocol"])
    trials = read_journal(session_dir)
    done = {int(r["trial"]) for r in trials}
    plan = protocol.trials()
    unknown = done - {s.trial for s in plan}
    if unknown:
        raise SessionError(f"the journal holds trials {sorted(unknown)} that the recorded protocol does not plan")
    remaining = [s for s in plan if s.trial not in done]
    model_info = dict(meta["model"])
    model_file = Path(model_info["file"])
    if not model_file.is_file():
        raise ModelFileError(f"the session's model file is gone: {model_file}")
    if file_sha256(model_file) != model_info.get("sha256"):
        raise ModelFileError(f"the session's model file {model_file} changed since the session started "
                             "(SHA-256 differs); resuming would mix two models")
    model, _ = load_model(None if model_info.get("default") else model_file)
    src_cfg = {k: v for k, v in meta["source"].items() if k not in ("description", "rate_hz")}
    if src_cfg.get("kind") == "recorded":
        raise SessionError(f"session {session_dir} replays a recording ({src_cfg.get('kind')}); a replay cannot "
                           "continue where it stopped: run the replay again")
    if src_cfg.get("kind") == "simulated":
        src_cfg["parts"] = list(meta["source"]["parts"])
    t0, seq0 = _resume_clock(session_dir, trials, float(meta["source"].get("rate_hz", SKIN_RATE_HZ)))
    segments = int(meta.get("segments", 1)) if isinstance(meta.get("segments"), int) else len(meta.get("segments") or [0])
    return {
        "session_dir": session_dir, "session_id": str(meta.get("session_id") or session_dir.name),
        "metadata": {k: v for k, v in meta.items() if k not in ("status",)}, "protocol": protocol,
        "remaining": remaining, "n_done": len(done), "model": model, "model_info": model_info,
        "source_cfg": src_cfg, "t0": t0, "seq0": seq0, "segment": max(1, segments), "previous_status": status,
        "mapping": meta.get("emotion_mapping"),
    }
