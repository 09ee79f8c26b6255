"""Review in the Rerun viewer: headless screenshot, web viewer on 127.0.0.1, no-display guidance."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests.fixtures.cli import HANG_S, PATIENCE_S, cli


def _listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (from /proc/net/tcp and tcp6)."""
    out = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            addr, p = f[1].rsplit(":", 1)
            if int(p, 16) == port and f[3] == "0A":  # LISTEN
                out.append(addr)
    return out


def test_screenshot_renders_the_recording_headless(session_with_mistakes, tmp_path):
    from PIL import Image

    png = tmp_path / "shot.png"
    r = cli("review", str(session_with_mistakes), "--screenshot", str(png), "--size", "1000x600", "--at", "3.25")
    if r.returncode != 0 and "mesa-vulkan-drivers" in r.stderr:
        pytest.skip("no Vulkan driver for headless rendering (apt-get install -y mesa-vulkan-drivers)")
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[:2] == (600, 1000)  # the requested pixels, whatever the viewer's scale factor
    assert _viewer_cursor(r.stdout) == pytest.approx(3.25, abs=1e-3)
    # a rendered layout, not a blank or error page: many distinct colours (plots, face, taxels)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 2000  # a failed load renders ~540


def _journal(session: Path) -> tuple[list[dict], float]:
    import json

    records = [json.loads(line) for line in (session / "trials.jsonl").read_text().splitlines() if line.strip()]
    return records, float(json.loads((session / "session.json").read_text()).get("t_origin") or 0.0)


def _viewer_cursor(stdout: str) -> float:
    line = next(l for l in stdout.splitlines() if l.startswith("viewer cursor: session_time "))
    return float(line.split()[-2])


def test_screenshot_opens_at_the_first_flagged_trial(session_with_mistakes, tmp_path):
    """The headless viewer's own time cursor (read back over its control port) is at the end of
    the first misclassified or forced trial."""
    from sessions.analysis.reports.stats import is_flagged

    records, t_origin = _journal(session_with_mistakes)
    flagged = [r for r in records if is_flagged(r)]
    assert flagged, "the fixture session should have a flagged trial"
    png = tmp_path / "at.png"
    r = cli("review", str(session_with_mistakes), "--screenshot", str(png), "--size", "800x450", "--first-flagged")
    if r.returncode != 0 and "mesa-vulkan-drivers" in r.stderr:
        pytest.skip("no Vulkan driver for headless rendering (apt-get install -y mesa-vulkan-drivers)")
    assert r.returncode == 0, r.stderr
    assert _viewer_cursor(r.stdout) == pytest.approx(flagged[0]["t"] - t_origin, abs=1e-3)


def test_cursor_time_of_a_trial_is_its_end_on_session_time(session_with_mistakes):
    from sessions.analysis.session_viewer import cursor_time

    records, t_origin = _journal(session_with_mistakes)
    r = records[len(records) // 2]
    assert cursor_time(session_with_mistakes, trial=r["trial"])[0] == pytest.approx(r["t"] - t_origin)
    assert cursor_time(session_with_mistakes, at=2.5)[0] == 2.5
    assert cursor_time(session_with_mistakes) is None


def test_a_trial_that_does_not_exist_is_a_one_line_error(session_with_mistakes, tmp_path):
    r = cli("review", str(session_with_mistakes), "--screenshot", str(tmp_path / "x.png"), "--trial", "9999")
    assert r.returncode != 0 and "no trial 9999" in r.stderr and "Traceback" not in r.stderr


def _served_recording_renders(grpc_url: str, tmp_path: Path) -> None:
    """A headless viewer connected to the served gRPC proxy renders the session (data is served)."""
    from PIL import Image

    from recorder.viewer import free_port, rerun_binary

    png = tmp_path / "served.png"
    r = subprocess.run(
        [
            rerun_binary(),
            grpc_url,
            "--headless",
            "--screenshot-to",
            str(png),
            "--window-size",
            "1000x600",
            "--port",
            str(free_port()),
            "--bind",
            "127.0.0.1",
        ],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    if r.returncode != 0 and "render context" in r.stdout + r.stderr:
        return  # no Vulkan driver here: the HTTP and port checks above still ran
    assert r.returncode == 0 and png.is_file(), (r.stdout + r.stderr)[-1000:]
    img = np.asarray(Image.open(png).convert("RGB"))
    # --screenshot-to shoots at once, so under load part of the data may still be arriving (1,852
    # colours seen once); a failed load renders ~540
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 1200


def test_web_viewer_is_served_on_localhost_and_stops_on_sigterm(session_with_mistakes, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "sessions", "review", str(session_with_mistakes), "--web"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        line = ""
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline and not line.startswith("web viewer:"):
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                pytest.fail(f"review --web exited: {proc.stderr.read()}")
        url = line.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:")
        web_port = int(url.split(":")[2].split("/")[0])
        grpc_port = int(url.rsplit("%3A", 1)[1].split("%2F")[0])
        with urllib.request.urlopen(url, timeout=PATIENCE_S) as resp:
            assert resp.status == 200
            assert b"rerun" in resp.read().lower()
        for port in (web_port, grpc_port):
            addrs = _listening(port)
            assert addrs and all(a in ("0100007F", "0000000000000000FFFF00000100007F") for a in addrs), addrs
        _served_recording_renders(urllib.parse.unquote(url.split("url=", 1)[1]), tmp_path)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=PATIENCE_S) == 0
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline and (_listening(web_port) or _listening(grpc_port)):
            time.sleep(0.2)
        assert not _listening(web_port) and not _listening(grpc_port), "the server must stop with the command"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture
def x_display():
    """A virtual X display (Xvfb) for the native viewer; its number, e.g. ``":12"``."""
    import shutil

    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb (apt-get install -y xvfb)")
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1600x900x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()  # Xvfb writes its display number once it accepts clients
    try:
        if not number:
            pytest.fail("Xvfb did not start")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=PATIENCE_S)


def test_native_viewer_opens_at_the_asked_trial(session_with_mistakes, x_display):
    """`review --trial N` with a display: the real viewer window comes up on the recording and its
    time cursor stands at the trial's end (read back over the viewer's own control port)."""
    from rerun.experimental import ViewerClient

    from recorder.screenshot import cursor_seconds
    from sessions.analysis.session_viewer import cursor_time

    env = {**os.environ, "DISPLAY": x_display}
    env.pop("WAYLAND_DISPLAY", None)
    r = cli("review", session_with_mistakes, "--trial", 3, env=env)
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("viewer started"))
    pid = int(line.split("pid ")[1].split(",")[0])
    port = int(line.split("127.0.0.1:")[1].split(")")[0])
    try:
        assert "note:" not in r.stderr, r.stderr  # the cursor was placed, not skipped
        expected = cursor_time(session_with_mistakes, None, 3, False)[0]
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        assert cursor_seconds(client) == pytest.approx(expected, abs=1e-6)
        assert str(session_with_mistakes / "session.rrd") in line
    finally:
        os.killpg(pid, signal.SIGTERM)  # the viewer runs in its own session (detached)


def test_without_a_display_it_says_what_to_run(session_with_mistakes):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = cli("review", session_with_mistakes, env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "no display" in lines[0] and "--web" in lines[0] and "--screenshot" in lines[0]
    assert f"{session_with_mistakes / 'session.rrd'} | rerun -" in lines[0]


def test_bad_input_gives_one_line_errors(session_with_mistakes, tmp_path):
    for args, words in (
        ([str(tmp_path / "nope")], "no such session folder"),
        (
            [
                str(session_with_mistakes),
                "--audit",
                str(tmp_path / "none.rrd"),
                "--screenshot",
                str(tmp_path / "x.png"),
            ],
            "no audit recording",
        ),
    ):
        r = cli("review", *args)
        assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)


def test_at_past_the_sessions_end_is_a_one_line_error(session_with_mistakes, tmp_path):
    end = json.loads((session_with_mistakes / "session.json").read_text())["last_t"]
    r = cli("review", str(session_with_mistakes), "--screenshot", str(tmp_path / "x.png"), "--at", "9999")
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode != 0 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "--at 9999 s is past the end" in lines[0] and f"0..{end:.1f} s" in lines[0]
    assert not (tmp_path / "x.png").exists()
