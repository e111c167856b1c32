"""Co-simulation speed: 60 s of trajectory at a 1 ms cycle through the default axis FMU.

    python benchmarks/bench_cosim.py

The trajectory is the bundled kr210-mandrel course there and back until it
lasts 60 s; the cell's drive cycle is set to 1 ms. The FMU build is cached and
not counted (it is measured once, separately).
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fiberpost.cellload import load_cell
from fiberpost.cosim.fmu import default_fmu
from fiberpost.cosim.run import cosimulate
from fiberpost.resources import cells_dir
from fiberpost.trajectory import read_trajectory_csv

sys.path.insert(0, str(Path(__file__).parent))
from bench_post import out_and_back  # noqa: E402

SNAPSHOTS = Path(__file__).resolve().parent.parent / "tests" / "snapshots"


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        default_fmu(Path(cache))
        print(f"FMU build (fresh cache): {time.perf_counter() - t0:.2f} s")
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    cell = dataclasses.replace(cell, drive=dict(cell.drive, cycle_ms=1.0))
    base = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", cell.axes)
    knots = int(60.0 / base.duration * base.knots) + base.knots
    long = out_and_back(base, knots)
    default_fmu()
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        result = cosimulate(cell, long)
        times.append(time.perf_counter() - t0)
    print(f"{long.duration:.1f} s of trajectory at 1 ms ({len(result.t)} steps): median "
          f"{statistics.median(times):.2f} s (min {min(times):.2f}); following error max "
          f"{result.report['following_error_deg']['max']:.5f} deg")


if __name__ == "__main__":
    main()
