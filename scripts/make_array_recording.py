"""Write a labelled import recording of a synthetic rows x cols taxel grid at any frame rate, to
rehearse the whole lab path (import --check, train/evaluate --from, run/collect --source recorded:,
replay, audit, export, review) on an array that is not the iCub's before a real one is recorded.

    python scripts/make_array_recording.py grid.npz --rows 16 --cols 16 --rate 100 --touches-per-class 10

With ``--realistic``, OUT is a folder and the files are as hard as real arrays (raw 0..255 with a
resting level, noise, isolated spikes, hot taxels, drift, creep; hard/soft/caress/pinch touches
with their physics, pats, ambiguous touches; several simulated participants and sittings; see
docs/TEST_ARRAYS.md), one file per participant and sitting (P01-S1.npz ...):

    python scripts/make_array_recording.py arrays/ --realistic --participants 5 --sittings 1 --rows 19 --cols 27 --rate 10

Also writes ``<stem>.positions.csv`` (the grid's x,y, for ``--layout`` on live sources). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fixtures.array_recording import ArraySpec, write_array_recording, write_realistic_recordings  # noqa: E402
from perception.layout import taxel_layout


def _positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return v

    return parse


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="import file to write (.npz, or .csv with sidecars); with --realistic, a folder")
    p.add_argument("--rows", type=_positive(int), default=None, help="default 16 (19 with --realistic)")
    p.add_argument("--cols", type=_positive(int), default=None, help="default 16 (27 with --realistic)")
    p.add_argument(
        "--pitch", type=_positive(float), default=None, help="taxel pitch, mm (default 5; 10 with --realistic)"
    )
    p.add_argument(
        "--rate", type=_positive(float), default=None, help="frames per second (default 100; 10 with --realistic)"
    )
    p.add_argument("--touches-per-class", type=_positive(int), default=10, help="per file (default 10)")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--name", default=None, help="the array's name (default grid16; grid_realistic with --realistic)")
    p.add_argument(
        "--realistic", action="store_true", help="realistic raw arrays, one file per participant and sitting"
    )
    p.add_argument(
        "--participants", type=_positive(int), default=5, help="--realistic: simulated participants (default 5)"
    )
    p.add_argument(
        "--sittings", type=_positive(int), default=1, help="--realistic: sittings per participant (default 1)"
    )
    p.add_argument("--format", choices=("npz", "csv"), default="npz", help="--realistic: file format (default npz)")
    a = p.parse_args()
    if a.realistic:
        spec = ArraySpec(
            rows=a.rows or 19,
            cols=a.cols or 27,
            pitch_mm=a.pitch or 10.0,
            rate_hz=a.rate or 10.0,
            name=a.name or "grid_realistic",
        )
        out = Path(a.out)
        if out.exists() and not out.is_dir():
            p.error(f"{out}: --realistic writes a folder, and this is a file")
        files = write_realistic_recordings(
            out, a.participants, a.sittings, fmt=a.format, spec=spec, touches_per_class=a.touches_per_class, seed=a.seed
        )
        print(
            json.dumps(
                {
                    "files": [str(f) for f in files],
                    "positions": [str(f.with_name(f.name.split(".")[0] + ".positions.csv")) for f in files],
                    "taxels": spec.n,
                    "rate_hz": spec.rate_hz,
                    "participants": a.participants,
                    "sittings": a.sittings,
                    "touches": 4 * a.touches_per_class * len(files),
                    "seed": a.seed,
                }
            )
        )
        return 0
    name = a.name or "grid16"
    rows, cols, pitch, rate = a.rows or 16, a.cols or 16, a.pitch or 5.0, a.rate or 100.0
    out = write_array_recording(
        a.out,
        rows=rows,
        cols=cols,
        pitch=pitch,
        rate_hz=rate,
        touches_per_class=a.touches_per_class,
        seed=a.seed,
        name=name,
    )
    positions = out.with_name(out.name.split(".")[0] + ".positions.csv")
    if out.suffix != ".csv":
        import numpy as np

        np.savetxt(positions, taxel_layout(name).positions, fmt="%.6g", delimiter=",", header="x,y", comments="")
    print(
        json.dumps(
            {
                "file": str(out),
                "positions": str(positions),
                "taxels": rows * cols,
                "rate_hz": rate,
                "touches": 4 * a.touches_per_class,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
