"""A lab's own tactile array at its own rate, end to end through the CLI (real subprocesses, the
real .rrd and .mcap read back): a 16 x 16 grid at 100 Hz recorded from an import file, its layout
in session.json and the MCAP, replayed as a source by a process that never saw the import file,
drawn in Rerun as the grid; and live over LSL at 20 Hz with its layout in the stream."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rerun.chunk import RrdReader

from tests.fixtures.cli import HANG_S, PATIENCE_S, cli, journal, start

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0
ARRAY = "grid16"
#: taxel pitch of the grid, mm; the Rerun view draws it scaled to the iCub pitch
PITCH = 5.0


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """The import file (written by the script in its own process: this test process never
    registers the array, so whatever finds it here found it in the recording), a model trained on
    it, and a session run over it."""
    base = tmp_path_factory.mktemp("anyarray")
    made = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "make_array_recording.py"),
            str(base / "grid.npz"),
            "--rate",
            str(RATE),
            "--touches-per-class",
            "2",
            "--pitch",
            str(PITCH),
            "--name",
            ARRAY,
        ],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert made.returncode == 0, made.stderr
    path = base / "grid.npz"
    model = base / "grid.model.json"
    r = cli("train", "--from", str(path), "--out", str(model))
    assert r.returncode == 0, r.stderr
    r = cli(
        "run",
        "--source",
        f"recorded:{path}",
        "--model",
        str(model),
        "--out",
        str(base / "sessions"),
        "--participant",
        "grid01",
        "--quiet",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    return path, model, Path(json.loads(r.stdout)["session_dir"])


def test_a_grid_at_100_hz_is_recorded_with_its_layout_replayed_and_drawn(grid, tmp_path):
    from perception.layout import grid_positions, part_size
    from recorder.style import ICUB_TAXEL_PITCH

    path, model, session = grid
    r = cli("import", "--check", str(path))
    assert r.returncode == 0 and "256 values" in r.stdout and "100.0 Hz" in r.stdout, r.stdout + r.stderr
    # the layout travels with the session (rate, name, size, every taxel's position)
    meta = json.loads((session / "session.json").read_text())
    skin = meta["skin"]
    assert skin["rate_hz"] == RATE and [p["name"] for p in skin["parts"]] == [ARRAY]
    (array,) = skin["parts"]
    assert array["kind"] == "array" and array["size"] == 256
    np.testing.assert_array_equal(np.asarray(array["positions"]), grid_positions(16, 16, PITCH))
    # contact length limits counted at the stream's rate: 60 ms / 10 s = 6 / 1000 frames at 100 Hz
    assert (meta["sensation"]["rate_hz"], meta["sensation"]["min_frames"], meta["sensation"]["max_frames"]) == (
        RATE,
        6,
        1000,
    )
    recorded = journal(session)
    assert len(recorded) == 8 and all(t["instructed"] for t in recorded)

    # replayed as a source by a process that has only the session folder
    r = cli(
        "run",
        "--source",
        f"recorded:{session}",
        "--model",
        str(model),
        "--out",
        str(tmp_path),
        "--participant",
        "grid02",
        "--quiet",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    again = Path(json.loads(r.stdout)["session_dir"])
    keys = ("trial", "instructed", "decided", "contacts_used", "forced")
    assert [tuple(t[k] for k in keys) for t in journal(again)] == [tuple(t[k] for k in keys) for t in recorded]
    assert json.loads((again / "session.json").read_text())["skin"]["parts"][0]["positions"] == array["positions"]
    # the what-if replay and the audit read the array from the folder too
    for args in (("replay", str(session), "--threshold", "0.5"), ("audit", str(session))):
        r = cli(*args)
        assert r.returncode == 0, r.stderr

    # Rerun: the grid's taxels at their positions (scaled to the iCub pitch), coloured per frame
    static, colours = None, []
    for c in RrdReader(str(session / "session.rrd")).stream().to_chunks():
        if c.entity_path != f"/skin/{ARRAY}/taxels":
            continue
        rb = c.to_record_batch()
        if c.is_static and "Points2D:positions" in rb.schema.names:
            static = np.asarray(rb.column("Points2D:positions").to_pylist()[0])
        elif "Points2D:colors" in rb.schema.names:
            colours += [np.asarray(v) for v in rb.column("Points2D:colors").to_pylist() if v is not None]
    assert static is not None and static.shape == (256, 2)
    np.testing.assert_allclose(static, grid_positions(16, 16, PITCH) * ICUB_TAXEL_PITCH / PITCH, rtol=1e-6)
    from recorder import SessionReader

    seq, t, values = SessionReader(session).frame_arrays(ARRAY)  # the reader registered the array
    assert values.shape[1] == 256 and abs(float(np.median(np.diff(t))) - 1 / RATE) < 1e-6
    assert len(colours) == len(t) > 100 and all(len(v) == 256 for v in colours)
    assert len({v.tobytes() for v in colours}) > 10  # the touches change the colours
    # MCAP: the heat map draws the grid (every taxel a 2x2 block), brighter where touched
    with open(session / "session.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        assert json.loads(channels[f"/skin/{ARRAY}/raw"].metadata["layout"])["positions"] == array["positions"]
        images = [
            np.frombuffer(m.data, np.uint8).reshape(m.height, m.width)
            for _, _, _, m in reader.iter_decoded_messages(topics=["/skin/heatmap"])
        ]
    assert images and all(int(np.count_nonzero(img)) == 256 * 4 for img in images)
    assert max(int(img.max()) for img in images) > min(int(img.max()) for img in images) + 60

    # a folder whose session.json is lost still knows its array, from the MCAP's session record
    bare = tmp_path / "bare"
    shutil.copytree(session, bare)
    (bare / "session.json").unlink()
    assert SessionReader(bare).parts == (ARRAY,) and part_size(ARRAY) == 256


def test_review_screenshot_of_the_grid_is_not_empty(grid, tmp_path):
    from PIL import Image

    png = tmp_path / "grid.png"
    r = cli("review", str(grid[2]), "--screenshot", str(png), "--size", "1000x600", "--at", "5")
    if r.returncode != 0 and "mesa-vulkan-drivers" in r.stderr:
        pytest.skip("no Vulkan driver for headless rendering (apt-get install -y mesa-vulkan-drivers)")
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[:2] == (600, 1000) and len(np.unique(img.reshape(-1, 3), axis=0)) > 2000


@pytest.fixture
def lsl_env():
    pytest.importorskip("pylsl")
    from tests.test_lsl import lsl_config

    return {**os.environ, "LSLAPICFG": os.environ.get("LSLAPICFG") or lsl_config()}


def test_live_lsl_grid_at_20_hz_carries_its_layout(grid, tmp_path, lsl_env):
    """simulate-skin publishes the grid at 20 Hz with its layout in the stream description; the
    session needs no positions file and records the array and the stream's rate."""
    path = grid[0]
    positions = path.with_name("grid.positions.csv")
    name = f"grid-{uuid.uuid4().hex[:8]}"
    # the publisher runs until stopped below (--duration only bounds a leaked process: a loaded
    # machine may take long to start the session)
    pub = start(
        "simulate-skin",
        "--lsl",
        name,
        "--layout",
        positions,
        "--rate",
        20,
        "--touch",
        "hard",
        "--duration",
        600,
        env=lsl_env,
        stdout=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        r = cli(
            "run",
            "--source",
            f"lsl:{name}",
            "--model",
            grid[1],
            "--touches",
            "hard",
            "--threshold",
            0.3,
            "--trials-per-touch",
            1,
            "--max-trial-s",
            10,
            "--out",
            tmp_path,
            "--participant",
            "grid03",
            "--quiet",
            "--json",
            env=lsl_env,
        )
    finally:
        os.killpg(pub.pid, signal.SIGTERM)
        pub.wait(PATIENCE_S)
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["skin"]["rate_hz"] == 20.0 and meta["skin"]["parts"][0]["name"] == "grid"
    assert meta["skin"]["parts"][0]["size"] == 256 and meta["sensation"]["min_frames"] == 1
    from recorder import SessionReader

    seq, t, values = SessionReader(folder).frame_arrays("grid")
    # (a trial may decide on a short piece of a touch: a few frames are all it needs)
    assert values.shape[1] == 256 and len(t) >= 2 and abs(float(np.median(np.diff(t))) - 0.05) < 0.005
    assert values.max() > 20  # the participant pressed


@pytest.mark.parametrize(
    "args, words",
    [
        (("run", "--source", "lsl:none", "--layout", "/nonexistent/grid.positions.csv"), "layout file not found"),
        (("run", "--source", "recorded:{npz}", "--layout", "{csv}"), "a recording carries its own layout"),
        (("simulate-skin", "--lsl", "x", "--layout", "{bad}"), "not a taxel table"),
        (("simulate-skin", "--lsl", "x", "--rate", "0"), "--rate must be"),
    ],
)
def test_layout_and_rate_mistakes_are_one_line_errors(grid, tmp_path, args, words):
    bad = tmp_path / "bad.positions.csv"
    bad.write_text("x,y\n1,2,3\nfoo\n")
    fill = {"npz": str(grid[0]), "csv": str(grid[0].with_name("grid.positions.csv")), "bad": str(bad)}
    r = (
        cli(*(a.format(**fill) for a in args), "--out", str(tmp_path), "--participant", "grid06")
        if args[0] == "run"
        else cli(*(a.format(**fill) for a in args))
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1 and lines[0].startswith("touch-emotion: error:"), r.stderr
    assert words in lines[0]


def test_collect_over_the_labelled_grid_recording_follows_its_labels(grid, tmp_path):
    """A labelled recording collected: one trial per labelled touch, instructed = its label, the
    window ends the trial (the recording ends with its last label: still completed)."""
    from sessions.sources.formats.reader import load_recording

    rec = load_recording(grid[0])
    r = cli(
        "collect",
        "--source",
        f"recorded:{grid[0]}",
        "--participant",
        "grid04",
        "--out",
        str(tmp_path),
        "--quiet",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["session_dir"])
    meta = json.loads((folder / "session.json").read_text())
    assert meta["status"] == "completed" and meta["kind"] == "collect" and meta["skin"]["rate_hz"] == RATE
    rows = journal(folder)
    assert [x["instructed"] for x in rows] == [s.label for s in rec.segments]
    assert all(len(x["contacts"]) == 1 and x["decided"] is None for x in rows)


def test_live_yarp_port_of_the_grid_with_a_layout_file(grid, tmp_path):
    """A YARP Vector port that is no iCub skin port carries the grid (``--layout FILE``) at 20 Hz
    (``--rate``): the session records the array under its name, the port mapped to it, at 20 Hz."""
    from fixtures.yarp_server import YarpServer, require_official_yarp, simulated_skin_on_yarp

    require_official_yarp()
    positions = str(grid[0].with_name("grid.positions.csv"))
    with YarpServer() as server:
        with simulated_skin_on_yarp(
            server, "/lab/grid", "--layout", positions, "--rate", 20, "--touch", "hard", "--duration", 600
        ):
            r = cli(
                "run",
                "--source",
                "yarp:/lab/grid",
                "--layout",
                positions,
                "--yarp-server",
                server.address,
                "--touches",
                "hard",
                "--threshold",
                0.3,
                "--trials-per-touch",
                1,
                "--max-trial-s",
                10,
                "--model",
                grid[1],
                "--rate",
                20,
                "--out",
                tmp_path,
                "--participant",
                "grid05",
                "--quiet",
                env=server.env,
            )
    assert r.returncode == 0, r.stderr
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    meta = json.loads((folder / "session.json").read_text())
    assert meta["source"]["arrays"] == {"/lab/grid": "grid"} and meta["source"]["layout"]["size"] == 256
    assert [(p["name"], p["size"]) for p in meta["skin"]["parts"]] == [("grid", 256)]
    # YARP announces no rate: --rate 20 is the stream's (contact limits in its frames: 60 ms = 1 frame)
    assert meta["skin"]["rate_hz"] == 20.0 and meta["sensation"]["min_frames"] == 1
    assert len(journal(folder)) == 1
