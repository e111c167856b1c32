"""The cost of collision avoidance (eq. 9) in planning.

    python benchmarks/bench_collision.py

Plans the bundled kr210-mandrel course with and without the collision
constraint, on the cell as bundled and with a 200 mm clamp where the free
plan's wrist passes halfway along the course (the case of
tests/test_collision.py), and reports the wall time of `plan()` (the API;
the CLI adds imports and writing), the time spent in collision distance
queries (FK, bounding spheres and python-fcl) and its share, and the edges
removed. Then the whole-process wall time of `fiberpost plan` and
`fiberpost diagnose` on the bundled cell. Median of 3 runs each.
"""

from __future__ import annotations

import dataclasses
import statistics
import subprocess
import tempfile
import time

import numpy as np

from fiberpost import collision
from fiberpost.cellload import load_cell
from fiberpost.kinematics import forward
from fiberpost.planning.planner import PlanOptions, plan
from fiberpost.resources import cells_dir
from fiberpost.task import read_task

RUNS = 3


def _with_clamp(cell, trajectory):
    q = trajectory.spline()(trajectory.duration / 2)
    wrist = (cell.robot_base @ forward(cell, q[None, :-1]))[0, :3, 3] * 1000
    fixture = {"name": "clamp", "frame": "world", "xyz": [round(float(v), 1) for v in wrist],
               "abc": [0.0, 0.0, 0.0], "size": [200.0, 200.0, 200.0]}
    return dataclasses.replace(cell, collision={**cell.collision, "fixtures": [fixture]})


def _timed_distances():
    """Wrap Scene.distances to add up its time and configurations."""
    spent = {"s": 0.0, "configurations": 0}
    original = collision.Scene.distances

    def distances(self, q, cutoff=float("inf")):
        t0 = time.perf_counter()
        try:
            return original(self, q, cutoff)
        finally:
            spent["s"] += time.perf_counter() - t0
            spent["configurations"] += len(q)

    collision.Scene.distances = distances
    return spent


def main() -> None:
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    task = read_task(cell.default_task)
    free = plan(cell, task, PlanOptions(collision=False), with_baselines=False)
    cases = {"kr210-mandrel": cell, "kr210-mandrel + clamp": _with_clamp(cell, free.trajectory)}
    spent = _timed_distances()
    print(f"{'case':<24} {'collision':>9} {'plan s':>8} {'fcl s':>7} {'share':>6} {'configs':>8} "
          f"{'dropped':>8} {'edges':>6} {'course s':>9}")
    for name, the_cell in cases.items():
        for on in (False, True):
            walls, fcl, configs = [], [], 0
            for _ in range(RUNS):
                spent.update(s=0.0, configurations=0)
                t0 = time.perf_counter()
                result = plan(the_cell, task, PlanOptions(collision=on))
                walls.append(time.perf_counter() - t0)
                fcl.append(spent["s"])
                configs = spent["configurations"]
            wall, fcl_s = statistics.median(walls), statistics.median(fcl)
            dropped = int(np.sum(result.dp.graph.cause == 4))
            print(f"{name:<24} {'on' if on else 'off':>9} {wall:8.2f} {fcl_s:7.2f} {fcl_s / wall:6.0%} "
                  f"{configs:8d} {dropped:8d} {len(result.dp.graph.banned):6d} {result.trajectory.duration:9.3f}")
    with tempfile.TemporaryDirectory() as tmp:
        for command in (["plan", "cells/kr210-mandrel.toml"], ["plan", "cells/kr210-mandrel.toml", "--no-collision"],
                        ["diagnose", "cells/kr210-mandrel.toml"]):
            walls = []
            for n in range(RUNS):
                t0 = time.perf_counter()
                subprocess.run(["fiberpost", *command, "-o", f"{tmp}/{n}"], check=True, capture_output=True,
                               cwd=cells_dir().parent)
                walls.append(time.perf_counter() - t0)
            print(f"fiberpost {' '.join(command)}: median {statistics.median(walls):.2f} s "
                  f"(min {min(walls):.2f}, max {max(walls):.2f}), whole process")


if __name__ == "__main__":
    main()
