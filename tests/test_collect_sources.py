"""``touch-emotion collect`` on the sources a lab has: a real YARP 3.5.0 port, a recorded import file
and a yarpdatadumper folder; then ``train --from`` those folders (pooled) writes a model file."""

import json
from pathlib import Path

import numpy as np
import pytest

from fixtures.yarp_server import YarpServer, require_official_yarp, simulated_skin_on_yarp
from perception.constants import TOUCH_CLASSES
from perception.model import TouchModel
from tests.fixtures.cli import cli, journal

ROOT = Path(__file__).resolve().parents[1]
PART = "left_upper_arm"
PORT = "/icub/skin/left_arm_comp"
FAST = ["--idle-s", "0.3", "--pause", "0.2", "--seed", "7", "--quiet", "--json"]


def simulated_frames(seconds=16.0, every=2.5, seed=4):
    """A recording of the simulated participant on one part, touching each class in turn."""
    from sessions.sources.simulated import SimulatedParticipant

    p = SimulatedParticipant(parts=(PART,), seed=seed, realtime=False)
    block = 0
    p.instruct(TOUCH_CLASSES[0], 1)
    values, t, seq = [], [], []
    for f in p:
        if int(f.t // every) != block:
            block = int(f.t // every)
            p.instruct(TOUCH_CLASSES[block % len(TOUCH_CLASSES)], block + 1)
        values.append(np.asarray(f.values, np.float32))
        t.append(float(f.t))
        seq.append(int(f.seq))
        if f.t >= seconds:
            break
    p.close()
    return np.array(values), np.array(t), np.array(seq)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """The same frames as an import file (.npz) and as a yarpdatadumper folder."""
    from sessions.sources.formats.validation import make_recording
    from sessions.sources.formats.writers import save_npz
    from test_dumper import write_dump

    root = tmp_path_factory.mktemp("recordings")
    values, t, seq = simulated_frames()
    npz = save_npz(make_recording(values, t, part=PART, seq=seq, metadata={"participant": "P09"}), root / "P09.npz")
    dump = write_dump(root / "dump", values.astype(np.float64), seq, t + 1000.0, port=PORT)
    return {"npz": Path(npz), "dump": dump, "values": values, "t": t}


def collect(source, out, *args):
    r = cli("collect", "--source", source, *FAST, "--out", out, *args)
    assert r.returncode == 0, r.stderr
    return Path(json.loads(r.stdout)["session_dir"])


@pytest.fixture(scope="module")
def npz_collection(recordings, tmp_path_factory):
    """A collection of one touch per class from the import file."""
    return collect(
        f"recorded:{recordings['npz']}",
        tmp_path_factory.mktemp("npz"),
        "--trials-per-touch",
        1,
        "--participant",
        "P09",
    )


def test_collect_from_a_recorded_import_file_and_the_same_frames_as_a_dumper_folder(
    recordings, npz_collection, tmp_path
):
    from recorder import SessionReader
    from recorder.folder import file_sha256

    a = npz_collection
    b = collect(f"recorded:{recordings['dump']}", tmp_path / "dump", "--trials-per-touch", 1, "--participant", "P09")
    meta = json.loads((a / "session.json").read_text())
    assert meta["kind"] == "collect" and meta["status"] == "completed"
    assert meta["source"]["kind"] == "recorded" and meta["source"]["name"] == "P09.npz"
    assert meta["source"]["sha256"] == file_sha256(recordings["npz"])
    rows_a, rows_b = journal(a), journal(b)
    assert sorted(r["instructed"] for r in rows_a) == sorted(TOUCH_CLASSES)
    for r in rows_a:  # a labelled window holding the recording's contacts, nothing decided
        assert r["decided"] is None and r["contacts"] and r["t_start"] <= r["contacts"][0]["t_start"]
    # the session recorded the file's frames exactly, up to where the collection ended
    seq, t, values = SessionReader(a).frame_arrays(PART)
    n = len(t)
    assert 0 < n <= len(recordings["t"])
    np.testing.assert_array_equal(values, recordings["values"][:n])
    np.testing.assert_allclose(t, recordings["t"][:n] - recordings["t"][0], atol=1e-9)
    # the dumper folder holds the same frames: the same touches and contacts come out of it (a window's
    # end may move by one frame: the dumper's stamps are printed with 6 decimals, the quiet period is timed)
    key = lambda rows: [
        (
            r["trial"],
            r["instructed"],
            r["seq_start"],  # noqa: E731
            [(c["seq_start"], c["seq_end"], round(c["pressure"], 9)) for c in r["contacts"]],
        )
        for r in rows
    ]
    assert key(rows_b) == key(rows_a)
    assert all(abs(x["seq_end"] - y["seq_end"]) <= 1 for x, y in zip(rows_a, rows_b))


def test_collect_over_a_real_yarp_port_then_train_from_the_pooled_folders(npz_collection, tmp_path):
    require_official_yarp("real-YARP collect test")
    with YarpServer() as server:
        with simulated_skin_on_yarp(server, PORT, "--touch", "hard", "--duration", 60):
            r = cli(
                "collect",
                "--source",
                f"yarp:{PORT}",
                "--yarp-server",
                server.address,
                "--touches",
                "hard",
                "--trials-per-touch",
                2,
                "--max-trial-s",
                8,
                *FAST,
                "--participant",
                "Y01",
                "--out",
                tmp_path / "yarp",
                env=server.env,
            )
    assert r.returncode == 0, r.stderr
    live = Path(json.loads(r.stdout)["session_dir"])
    meta = json.loads((live / "session.json").read_text())
    assert meta["kind"] == "collect" and meta["source"]["kind"] == "yarp" and meta["source"]["ports"] == [PORT]
    rows = journal(live)
    assert [x["instructed"] for x in rows] == ["hard", "hard"] and all(x["decided"] is None for x in rows)
    assert sum(len(x["contacts"]) for x in rows) >= 1  # the publisher pressed within the windows
    from recorder import SessionReader

    _seq, t, values = SessionReader(live).frame_arrays(PART)
    assert len(t) >= 25 and values.shape[1] == 768 and values.max() > 20
    # a collection of every class from a recording, pooled with the live one by a repeated --from
    rec = npz_collection
    model_file = tmp_path / "model.json"
    r = cli("train", "--from", live, "--from", rec, "--out", model_file, "--json")
    assert r.returncode == 0, r.stderr
    model = TouchModel.load(model_file)
    assert list(model.classes) == list(TOUCH_CLASSES)
    counts = dict(zip(model.classes, (int(n) for n in model.counts_)))
    # both folders count (a repeated --from used to keep only the last): the contacts re-extracted
    # from their raw frames are the ones the collections recorded in their windows
    recorded = {
        c: sum(len(x["contacts"]) for f in (live, rec) for x in journal(f) if x["instructed"] == c)
        for c in TOUCH_CLASSES
    }
    assert counts == recorded and counts["hard"] > sum(
        len(x["contacts"]) for x in journal(rec) if x["instructed"] == "hard"
    )
    assert [s["name"] for s in json.loads(r.stdout)["sources"]] == [live.name, rec.name]
