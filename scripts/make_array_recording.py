"""Write a labelled import recording of a synthetic rows x cols taxel grid at any frame rate, to
rehearse the whole lab path (import --check, train/evaluate --from, run/collect --source recorded:,
replay, audit, export, review) on an array that is not the iCub's before a real one is recorded.

    python scripts/make_array_recording.py grid.npz --rows 16 --cols 16 --rate 100 --touches-per-class 10

Also writes ``<stem>.positions.csv`` (the grid's x,y, for ``--layout`` on live sources). Prints JSON.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fixtures.array_recording import write_array_recording  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="import file to write (.npz, or .csv with sidecars)")
    p.add_argument("--rows", type=int, default=16)
    p.add_argument("--cols", type=int, default=16)
    p.add_argument("--pitch", type=float, default=5.0, help="taxel pitch, mm (default 5)")
    p.add_argument("--rate", type=float, default=100.0, help="frames per second (default 100)")
    p.add_argument("--touches-per-class", type=int, default=10)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--name", default="grid16", help="the array's name (default grid16)")
    a = p.parse_args()
    out = write_array_recording(a.out, rows=a.rows, cols=a.cols, pitch=a.pitch, rate_hz=a.rate,
                                touches_per_class=a.touches_per_class, seed=a.seed, name=a.name)
    from perception.layout import taxel_layout

    positions = out.with_name(out.name.split(".")[0] + ".positions.csv")
    if out.suffix != ".csv":
        import numpy as np

        np.savetxt(positions, taxel_layout(a.name).positions, fmt="%.6g", delimiter=",", header="x,y", comments="")
    print(json.dumps({"file": str(out), "positions": str(positions), "taxels": a.rows * a.cols, "rate_hz": a.rate,
                      "touches": 4 * a.touches_per_class}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
