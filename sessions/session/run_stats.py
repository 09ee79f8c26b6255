"""What one run of the session runner measured (``RunStats``): frames, contacts, trials, the
latencies from a frame to the robot's face and to the recorded decision, the realtime lag and how
the run ended. Wall-clock figures, not part of the recording (benchmarks/ and the outcome read them)."""

from __future__ import annotations

import time
from array import array
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunStats:
    """What one run of the runner measured (wall-clock figures, not part of the recording)."""

    frames: int = 0
    bad_frames: int = 0
    gaps: int = 0
    contacts: int = 0
    wall_s: float = 0.0
    t_first: float | None = None
    t_last: float | None = None
    last_seq: int = -1
    #: seconds from taking the frame that ended a deciding contact to the face event being recorded
    face_latency_s: list[float] = field(default_factory=list)
    #: seconds from taking that frame to the FaceChange being computed and handed to the robot's face
    #: sink (before any event of the frame is recorded)
    face_ready_latency_s: list[float] = field(default_factory=list)
    #: seconds from taking that frame to the Decision being recorded (also for unchanged faces)
    decision_latency_s: list[float] = field(default_factory=list)
    #: per frame tick (one sequence number), wall time when its first frame was taken minus its
    #: receive/emit time (realtime lag); 8 bytes a tick, about 1.4 MB per hour at 50 Hz
    lag_s: array = field(default_factory=lambda: array("d"))
    trials_completed: int = 0
    #: times a silent live stream paused the session (``--stream-timeout``)
    stream_timeouts: int = 0
    status: str = "running"
    #: why a free session completed (duration, contact cap, operator)
    end_reason: str | None = None
    abort_reason: str | None = None
    abort_signal: int | None = None

    def tick_lag(self, t_receive) -> None:
        try:
            lag = time.time() - float(t_receive)
        except (TypeError, ValueError):
            return
        if np.isfinite(lag):
            self.lag_s.append(lag)

    @property
    def source_s(self) -> float:
        if self.t_first is None or self.t_last is None:
            return 0.0
        return self.t_last - self.t_first

    def lag_summary(self) -> dict[str, float]:
        if not self.lag_s:
            return {}
        lag = np.frombuffer(self.lag_s, dtype=np.float64) if len(self.lag_s) else np.zeros(0)
        # backlog: lag still growing at the end means frames pile up faster than they are processed
        tail = lag[-max(1, len(lag) // 10) :]
        return {
            "p50_ms": float(np.percentile(lag, 50) * 1e3),
            "p99_ms": float(np.percentile(lag, 99) * 1e3),
            "max_ms": float(lag.max() * 1e3),
            "last_10pct_mean_ms": float(tail.mean() * 1e3),
        }
