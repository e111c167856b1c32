"""CAN stream speed: 60 s of trajectory at a 1 ms cycle (about 120,000 frames) built, checked, written, read back
and checked again, as `fiberpost can` does.

    python benchmarks/bench_can.py
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fiberpost.canbus.check import check_stream
from fiberpost.canbus.files import read_stream, write_stream
from fiberpost.canbus.stream import build_stream, settings_for
from fiberpost.cellload import load_cell
from fiberpost.resources import cells_dir
from fiberpost.trajectory import read_trajectory_csv

sys.path.insert(0, str(Path(__file__).parent))
from bench_post import out_and_back  # noqa: E402

SNAPSHOTS = Path(__file__).resolve().parent.parent / "tests" / "snapshots"


def main() -> None:
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    cell = dataclasses.replace(cell, drive=dict(cell.drive, cycle_ms=1))
    base = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", cell.axes)
    long = out_and_back(base, int(60.0 / base.duration * base.knots) + base.knots)
    settings = settings_for(cell)
    for suffix in (".log", ".asc", ".blf"):
        times = []
        for _ in range(3):
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / f"positioner{suffix}"
                t0 = time.perf_counter()
                frames, _ = build_stream(long, settings)
                assert check_stream(frames, settings, long) == []
                write_stream(path, frames)
                assert check_stream(read_stream(path), settings, long) == []
                times.append(time.perf_counter() - t0)
        print(f"{suffix}: {long.duration:.1f} s at 1 ms, {len(frames)} frames built, checked, written, read back and "
              f"checked: median {statistics.median(times):.2f} s (min {min(times):.2f})")


if __name__ == "__main__":
    main()
