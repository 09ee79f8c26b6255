"""Time and peak memory of ``touch-emotion calibrate`` against one plain ``evaluate`` of the same data.

Writes ``--participants`` labelled import recordings (``.npz``) of a ``--rows`` x ``--cols`` grid
(default 19 x 27 = 513 taxels, 10 mm pitch) at ``--rate`` Hz (default 10), together ``--minutes`` long
(default 60: 36,000 frames), each a synthetic participant touching the grid
(``tests/fixtures/array_recording.py``). Then, each in its own subprocess (peak RSS from a bare
launcher, benchmarks/_measure.py):

- ``calibrate``: ``calibrate --from <all> --trials N`` (N candidates per search; the nested search
  runs one search per held-out participant plus the final one, so ``(participants + 1) x N``
  candidates in all; default N = 50: 250 with 4 participants);
- ``evaluate``: one plain ``evaluate --from <all> --cv grouped`` with the calibrated settings
  (``--sensation <model>``), the baseline.

    PYTHONPATH=$PWD python benchmarks/bench_calibrate.py [--minutes 60] [--participants 4] [--trials 50]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))
from _measure import run_measured  # noqa: E402


def write_recordings(
    folder: Path, minutes: float, participants: int, rows: int, cols: int, rate: float, seed: int
) -> tuple[list[Path], int, int]:
    """The participants' recordings, each ``minutes / participants`` long (cut at a touch's end)."""
    from dataclasses import replace

    from sessions.sources.formats.writers import save_npz
    from tests.fixtures.array_recording import array_recording

    frames_each = int(round(minutes * 60 * rate / participants))
    paths, total, touches = [], 0, 0
    for k in range(participants):
        # ~2.2 s per touch and gap at these settings: enough touches to fill the share, then cut
        per_class = max(2, int(frames_each / rate / 2.0 / 4) + 2)
        rec = array_recording(
            rows=rows,
            cols=cols,
            pitch=10.0,
            rate_hz=rate,
            touches_per_class=per_class,
            seed=seed + k,
            name=f"bench{rows}x{cols}",
            participant=f"p{k + 1}",
        )
        n = min(frames_each, len(rec.t))
        segs = [s for s in rec.segments if s.end <= rec.t[n - 1]]
        rec = replace(rec, frames=np.ascontiguousarray(rec.frames[:n]), t=rec.t[:n], seq=rec.seq[:n], segments=segs)
        paths.append(save_npz(rec, folder / f"p{k + 1}.npz"))
        total += n
        touches += len(segs)
    return paths, total, touches


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="total recording length (default 60)")
    ap.add_argument("--participants", type=int, default=4, help="participants (groups; default 4)")
    ap.add_argument("--trials", type=int, default=50, help="candidates per search (default 50)")
    ap.add_argument("--rows", type=int, default=19)
    ap.add_argument("--cols", type=int, default=27)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        paths, frames, touches = write_recordings(
            tmp, args.minutes, args.participants, args.rows, args.cols, args.rate, args.seed
        )
        model = tmp / "model.json"
        cal = run_measured(
            [
                sys.executable,
                "-m",
                "sessions",
                "calibrate",
                "--from",
                *map(str, paths),
                "--candidates",
                str(args.trials),
                "--out",
                str(model),
                "--report",
                str(tmp / "report"),
                "--no-plots",
                "--json",
            ],
            cwd=ROOT,
        )
        if cal["exit_code"] != 0:
            print(cal["stderr"][-3000:], file=sys.stderr)
            return 1
        out = json.loads(cal["stdout"])
        ev = run_measured(
            [
                sys.executable,
                "-m",
                "sessions",
                "evaluate",
                "--from",
                *map(str, paths),
                "--cv",
                "grouped",
                "--sensation",
                str(model),
                "--threshold",
                "0.9",
                "--no-plots",
                "--no-synthetic",
                "--out",
                str(tmp / "evaluation"),
            ],
            cwd=ROOT,
        )
        if ev["exit_code"] != 0:
            print(ev["stderr"][-3000:], file=sys.stderr)
            return 1
        report = json.loads((tmp / "report" / "calibration.json").read_text())
    candidates = len(report["candidates"])
    doc = {
        "data": {
            "participants": args.participants,
            "frames": frames,
            "taxels": args.rows * args.cols,
            "rate_hz": args.rate,
            "minutes": frames / args.rate / 60,
            "labelled_touches": touches,
        },
        "calibrate": {
            "seconds": cal["seconds"],
            "peak_rss_MB": cal["peak_rss_MB"],
            "candidates": candidates,
            "searches": args.participants + 1,
            "segmentations": report["info"]["segmentations"],
            "seconds_per_candidate": cal["seconds"] / max(candidates, 1),
            "nested_accuracy": out["nested"]["0.9"]["accuracy"],
            "threshold": 0.9,
        },
        "evaluate": {"seconds": ev["seconds"], "peak_rss_MB": ev["peak_rss_MB"]},
    }
    doc["ratio_time_calibrate_over_evaluate"] = cal["seconds"] / ev["seconds"]
    doc["ratio_memory_calibrate_over_evaluate"] = cal["peak_rss_MB"] / ev["peak_rss_MB"]
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
