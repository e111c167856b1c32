"""Post-processing speed: a 10,000-knot trajectory to KRL and to RAPID.

    python benchmarks/bench_post.py

The trajectory is the bundled kr210-mandrel course (and irb2400-mandrel for
RAPID) there and back until it has about 10,000 knots; it stops at each turn,
so the programs are split into parts at the default line limits.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from fiberpost.cellload import load_cell
from fiberpost.post import PostOptions, krl, rapid
from fiberpost.resources import cells_dir
from fiberpost.trajectory import Trajectory, read_trajectory_csv

SNAPSHOTS = Path(__file__).resolve().parent.parent / "tests" / "snapshots"


def out_and_back(traj: Trajectory, knots: int) -> Trajectory:
    t, q, idx = [traj.t], [traj.q], [traj.task_index]
    k = 1
    while sum(len(x) for x in t) < knots:
        forward = k % 2 == 0
        t.append(t[-1][-1] + (traj.t[1:] if forward else (traj.t[-1] - traj.t[-2::-1])))
        q.append(traj.q[1:] if forward else traj.q[-2::-1])
        idx.append(np.full(traj.knots - 1, -1))
        k += 1
    return Trajectory(traj.axes, np.round(np.concatenate(t), 6), np.concatenate(idx), np.concatenate(q))


def main() -> None:
    for target, module, cell_name in (("krl", krl, "kr210-mandrel"), ("rapid", rapid, "irb2400-mandrel")):
        cell = load_cell(cells_dir() / f"{cell_name}.toml")
        base = read_trajectory_csv(SNAPSHOTS / f"{cell_name}-trajectory.csv", cell.axes)
        long = out_and_back(base, 10_000)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            files = module.emit(cell, long, PostOptions(name="FP_BENCH"))
            times.append(time.perf_counter() - t0)
        lines = sum(text.count("\n") for text in files.values())
        print(f"{target}: {long.knots} knots -> {len(files)} files, {lines} lines: "
              f"median {statistics.median(times):.3f} s (min {min(times):.3f})")


if __name__ == "__main__":
    main()
