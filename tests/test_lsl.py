"""The ``lsl`` source with real pylsl outlets in subprocesses on this machine."""

import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from perception.errors import BadInputError, ConfigError
from perception.events import SkinFrame, StreamGap
from sessions.sources.base import SkinSource
from tests.fixtures.cli import HANG_S, PATIENCE_S, start

ROOT = Path(__file__).resolve().parents[1]
pylsl = pytest.importorskip("pylsl")


def lsl_config() -> str:
    """An lsl_api.cfg keeping discovery on this machine, IPv4 only (also makes a failed resolve
    return after its timeout instead of ~5 s); liblsl reads LSLAPICFG once, at its first use."""
    import tempfile

    path = Path(tempfile.gettempdir()) / "touch-emotion-test-lsl_api.cfg"
    path.write_text("[ports]\nIPv6 = disable\n[multicast]\nResolveScope = machine\n")
    return str(path)


os.environ.setdefault("LSLAPICFG", lsl_config())  # before this process first uses liblsl


@pytest.fixture(scope="module")
def lsl_env():
    return dict(os.environ)


def _spawn(env, argv):
    return subprocess.Popen(
        argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, text=True
    )


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(PATIENCE_S)  # a prompt exit; the bound only catches a hung one
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(PATIENCE_S)


#: a scripted outlet: 768 channels of float32, value = frame index, stamps on the LSL clock at 50 Hz;
#: frames in SKIP are left out (their time passes), and it pauses PAUSE s before frame PAUSE_AT (then,
#: given a RESUME_FLAG path, waits for that file, at most PATIENCE_S: the consumer says it saw the
#: pause). It publishes until stopped (at most HANG_S after its last frame, should a test leak it):
#: a consumer that lags on a loaded machine still finds every frame.
SCRIPT = textwrap.dedent("""
    import os, sys, time, numpy as np, pylsl
    name, n, skip, pause_at, pause, described = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), float(sys.argv[5]), sys.argv[6] == "1"
    fmt = pylsl.cf_float32 if sys.argv[7] == "f" else pylsl.cf_int16
    resume_flag, patience, hang = sys.argv[8], float(sys.argv[9]), float(sys.argv[10])
    skip = set(range(*map(int, skip.split(":")))) if skip else set()
    if described:
        from sessions.sources.lsl_source import stream_info
        info = stream_info(name, ["left_upper_arm"])
    else:
        info = pylsl.StreamInfo(name, "Tactile", 768, 50.0, fmt, name)
    out = pylsl.StreamOutlet(info)
    while not out.have_consumers():
        time.sleep(0.01)
    time.sleep(0.3)
    t0 = pylsl.local_clock()
    for k in range(n):
        if k == pause_at:
            time.sleep(pause)
            waited = time.monotonic()
            while resume_flag and not os.path.exists(resume_flag) and time.monotonic() - waited < patience:
                time.sleep(0.01)
        due = t0 + k / 50.0 + (pause if k >= pause_at else 0.0)
        while pylsl.local_clock() < due:
            time.sleep(0.002)
        if k in skip:
            continue
        out.push_sample(np.full(768, k, np.float32), due)  # stamped when due (a late push keeps its stamp)
    time.sleep(hang)
""")


def _outlet(env, name, n=60, skip="", pause_at=-1, pause=0.0, described=True, fmt="f", resume_flag=""):
    described_arg = "1" if described else "0"
    return _spawn(
        env,
        [sys.executable, "-c", SCRIPT, name, str(n), skip, str(pause_at), str(pause), described_arg, fmt]
        + [str(resume_flag), str(PATIENCE_S), str(HANG_S)],
    )


def _take(src, n_frames, timeout=PATIENCE_S):
    """The events up to the ``n_frames``-th frame; ``timeout`` only bounds a stream that died (it
    is checked as events come, so a slow machine only makes the wait longer)."""
    out, frames = [], 0
    deadline = time.monotonic() + timeout
    for ev in src:
        out.append(ev)
        frames += isinstance(ev, SkinFrame)
        if frames >= n_frames or time.monotonic() > deadline:
            break
    src.close()
    return out


def test_simulate_skin_publisher_feeds_lsl_source(lsl_env):
    from sessions.sources.lsl_source import LslSource

    name = f"sim-{uuid.uuid4().hex[:8]}"
    # the clocks before the publisher starts: its stamps (and our receive times) can only be later
    lsl_before, wall_before = pylsl.local_clock(), time.time()
    # publishes until stopped below (its --duration only bounds a leaked process); the waits are
    # bounded by PATIENCE_S, not by how fast a loaded machine starts the publisher
    pub = start(
        "simulate-skin",
        "--lsl",
        name,
        "--parts",
        "left_upper_arm,torso",
        "--touch",
        "hard",
        "--duration",
        600,
        env=lsl_env,
        start_new_session=True,
    )
    try:
        opening = pylsl.local_clock()
        src = LslSource(name=name, resolve_timeout=PATIENCE_S)
        assert isinstance(src, SkinSource) and src.parts == ("left_upper_arm", "torso") and src.rate_hz == 50.0
        # one offset, measured while the source opened: the publisher is on this machine's LSL clock, so
        # the offset is zero up to the measurement's own error, half a probe's round trip, which lies
        # within the opening (the measurement taken at clock_offsets[0][0]); the wrong clock (the wall
        # clock, a count from the publisher's start) would be off by the machine's uptime or decades
        assert len(src.clock_offsets) == 1 and "clock offset" in src.description
        measured_at, offset = src.clock_offsets[0]
        assert offset == src.clock_offset and abs(offset) <= measured_at - opening, (offset, measured_at - opening)
        events = _take(src, 2 * 150)
        lsl_after, wall_after = pylsl.local_clock(), time.time()
    finally:
        _stop(pub)
    frames = [e for e in events if isinstance(e, SkinFrame)]
    assert len(frames) == 300
    arm = [f for f in frames if f.part == "left_upper_arm"]
    torso = [f for f in frames if f.part == "torso"]
    assert len(arm) == len(torso) == 150
    assert all(f.values.shape == (768,) and f.values.dtype == np.float32 for f in frames)
    assert [f.seq for f in arm] == list(range(arm[0].seq, arm[0].seq + 150))
    dt = np.diff([f.t for f in arm])
    assert np.all(dt > 0) and abs(np.median(dt) - 0.02) < 0.002  # the publisher's own 50 Hz stamps
    # t is on this machine's LSL clock (stamp + offset), t_receive the wall clock: between the readings
    # of those clocks taken before the publisher started and after the frames came, however slow the
    # machine (a window of seconds; the wrong clock is off by the machine's uptime or by decades).
    # The publisher stamps a frame with its sampling time, at most its push time plus the delay from
    # its first frame's schedule to its first stamp, a part of the window: the bound above allows that.
    window = lsl_after - lsl_before
    stamps = [f.t - offset for f in arm]  # the publisher's own stamps
    assert lsl_before <= stamps[0] and stamps[-1] <= lsl_after + window, (
        stamps[0] - lsl_before,
        stamps[-1] - lsl_after,
    )
    assert wall_before <= arm[0].t_receive and arm[-1].t_receive <= wall_after
    # the simulated participant touched within 3 s: some taxels well above the idle noise
    assert max(f.values.max() for f in frames) > 20


def test_timestamp_gap_counted_as_stream_gap(lsl_env):
    from sessions.sources.lsl_source import LslSource

    name = f"gap-{uuid.uuid4().hex[:8]}"
    pub = _outlet(lsl_env, name, n=40, skip="10:16")
    try:
        events = _take(LslSource(name=name), 34)
    finally:
        _stop(pub)
    gaps = [e for e in events if isinstance(e, StreamGap)]
    assert len(gaps) == 1 and gaps[0].missing == 6 and gaps[0].reason == "sequence gap"
    frames = [e for e in events if isinstance(e, SkinFrame)]
    assert [int(f.values[0]) for f in frames[:12]] == list(range(10)) + [16, 17]
    # seq skips over the missing frames: value k always has seq k (the source counts from the first)
    assert all(f.seq == int(f.values[0]) for f in frames)


def test_stall_reported_and_gap_after_it(lsl_env, tmp_path):
    from sessions.sources.lsl_source import LslSource

    name = f"stall-{uuid.uuid4().hex[:8]}"
    # the outlet pauses 1 s before frame 10 and then until the source has reported the stall: a
    # consumer lagging on a loaded machine may take frame 9 late and would not see 0.5 s without one
    resumed = tmp_path / "stall-reported"
    pub = _outlet(lsl_env, name, n=30, pause_at=10, pause=1.0, resume_flag=resumed)
    taken: list[int] = []  # the frame values taken so far
    statuses: list[tuple[int | None, str]] = []  # each with the last frame taken before it

    def on_status(text: str) -> None:
        statuses.append((taken[-1] if taken else None, text))
        if "no samples from LSL stream" in text and taken and taken[-1] == 9:
            resumed.touch()

    try:
        src = LslSource(name=name, stall_s=0.5, on_status=on_status)
        events, frames = [], 0
        deadline = time.monotonic() + PATIENCE_S  # only bounds a stream that died
        for ev in src:
            events.append(ev)
            if isinstance(ev, SkinFrame):
                taken.append(int(ev.values[0]))
                frames += 1
            if frames >= 30 or time.monotonic() > deadline:
                break
        src.close()
    finally:
        _stop(pub)
    # between frames 9 and 10: the stall, then the stream back
    said = [text for last, text in statuses if last == 9]
    assert any("no samples from LSL stream" in s for s in said) and any("is back" in s for s in said), statuses
    gaps = [e for e in events if isinstance(e, StreamGap)]
    assert len(gaps) == 1 and gaps[0].reason == "connection lost"
    assert 45 <= gaps[0].missing <= 55  # 1 s of a 50 Hz stream, by the stamps


def test_undescribed_stream_needs_parts_and_checks_format(lsl_env):
    from sessions.sources.lsl_source import LslSource

    name = f"plain-{uuid.uuid4().hex[:8]}"
    pub = _outlet(lsl_env, name, n=20, described=False)
    try:
        with pytest.raises(ConfigError, match="does not name its skin parts"):
            LslSource(name=name)
        with pytest.raises(BadInputError, match="has 768 channels; parts left_hand need 192"):
            LslSource(name=name, parts=["left_hand"])
        frames = [e for e in _take(LslSource(name=name, parts=["torso"]), 5) if isinstance(e, SkinFrame)]
        assert len(frames) == 5 and frames[0].part == "torso"
    finally:
        _stop(pub)
    name = f"int-{uuid.uuid4().hex[:8]}"
    pub = _outlet(lsl_env, name, n=20, described=False, fmt="i")
    try:
        with pytest.raises(BadInputError, match="expected float32"):
            LslSource(name=name, parts=["torso"])
    finally:
        _stop(pub)


def test_missing_stream_is_a_clear_error(lsl_env):
    from sessions.sources.lsl_source import LslError, LslSource

    with pytest.raises(LslError, match=r"no LSL stream with name='nobody-here' found within 0.5 s"):
        LslSource(name="nobody-here", resolve_timeout=0.5)
