"""import --check: warnings (exit 0, one line each), hostile .npz files (one line, non-zero), chunked reading."""

import io
import zipfile
from pathlib import Path

import numpy as np

from sessions.sources.formats import recording as F
from sessions.sources.formats.reader import load_recording
from sessions.sources.formats.segments import Segment
from sessions.sources.formats.validation import make_recording
from sessions.sources.formats.writers import save_npz
from sessions.sources.import_source import ImportReplay
from sessions.sources.recorded_source import RecordedSource
from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]


def one_line_error(r, pattern):
    assert r.returncode != 0 and "Traceback" not in r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("touch-emotion: error:") and pattern in lines[0], r.stderr


def spiky(tmp_path, t_scale=1.0, labels=("hard", "soft")):
    rng = np.random.default_rng(0)
    T = 1500
    v = rng.uniform(0, 1.5, (T, 768)).astype(np.float32)
    segs = []
    for k in range(6):
        a = 100 + 230 * k
        v[a : a + 30, 100:106] = 120.0
        segs.append(Segment(a / 50 * t_scale, (a + 29) / 50 * t_scale, labels[k % len(labels)], k))
    v[[20, 60, 700, 1450], [5, 300, 400, 700]] = 255.0  # idle spikes
    rec = make_recording(
        v, np.arange(T) / 50 * t_scale, part="left_upper_arm", segments=segs, allow_unknown_labels=True
    )
    return save_npz(rec, tmp_path / "spiky.npz")


def test_check_warns_about_spikes_and_split_touches_but_stays_valid(tmp_path):
    r = cli("import", "--check", spiky(tmp_path))
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    assert "valid, 1500 frames" in out[0] and "50.0 Hz" in out[0]
    assert any("4 of" in x and "idle frames" in x and "spikes" in x for x in out), out
    # the same file at a high onset: no contact at all in the labelled touches
    r = cli("import", "--check", spiky(tmp_path), "--onset", "0.6", "--offset", "0.3")
    assert r.returncode == 0 and any("6 of 6 labelled segments have no contact" in x for x in r.stdout.splitlines())


def test_check_warns_about_millisecond_timestamps_and_low_rates(tmp_path):
    r = cli("import", "--check", spiky(tmp_path, t_scale=1000.0))
    assert r.returncode == 0 and "look like milliseconds" in r.stdout
    r = cli("import", "--check", spiky(tmp_path, t_scale=25.0))  # 2 Hz
    assert r.returncode == 0 and "below 5 Hz" in r.stdout


def test_unknown_label_reported_once_with_count_and_hint(tmp_path):
    r = cli("import", "--check", spiky(tmp_path, labels=("press",)))
    assert r.returncode == 1
    lines = [x for x in r.stderr.splitlines() if "press" in x]
    assert len(lines) == 1 and "(6 segments)" in lines[0] and "--allow-unknown-labels" in lines[0]


def test_truncated_and_huge_header_npz_give_one_line_errors(tmp_path):
    good = spiky(tmp_path)
    data = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    one_line_error(cli("import", "--check", tmp_path / "cut.npz"), "not a readable .npz file")
    from numpy.lib import format as npy

    with zipfile.ZipFile(good) as z, zipfile.ZipFile(tmp_path / "huge.npz", "w") as out:
        for name in z.namelist():
            raw = z.read(name)
            if name == "frames.npy":
                head = io.BytesIO()
                npy.write_array_header_1_0(head, {"descr": "<f4", "fortran_order": False, "shape": (10**9, 256)})
                raw = head.getvalue() + raw[128:]
            out.writestr(name, raw)
    one_line_error(cli("import", "--check", tmp_path / "huge.npz"), "header claims shape (1000000000, 256)")
    # and as a replay source
    one_line_error(
        cli("run", "--source", f"recorded:{tmp_path / 'huge.npz'}", "--quiet", "--out", tmp_path / "o"), "header claims"
    )


def test_frames_are_read_in_chunks_and_replay_streams_them(tmp_path, monkeypatch):
    monkeypatch.setattr(F, "CHUNK_BYTES", 768 * 8 * 100)  # 100 rows a chunk
    path = spiky(tmp_path)
    full = load_recording(path, allow_unknown_labels=True)
    lazy = load_recording(path, allow_unknown_labels=True, lazy=True)
    assert isinstance(lazy.frames, F.FrameChunks) and lazy.frames.shape == (1500, 768)
    chunks = list(F.frame_rows(lazy.frames))
    assert [len(r) for _, r in chunks] == [100] * 15
    np.testing.assert_array_equal(np.concatenate([r for _, r in chunks]), full.frames)
    src = RecordedSource(ImportReplay(lazy))
    got = np.stack([f.values for f in src])
    np.testing.assert_array_equal(got, full.frames)
