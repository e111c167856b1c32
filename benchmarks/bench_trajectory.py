"""Course times of the final trajectory, every search variant and every baseline, and the plan's wall time.

    python benchmarks/bench_trajectory.py

Each search variant's path is re-timed and fitted in full here (the planner
itself builds only the winner), so the table compares final course times.
"""

from __future__ import annotations

import statistics
import subprocess
import time

import numpy as np

from fiberpost.cellload import load_cell
from fiberpost.planning.planner import PlanOptions, _floor_variant, plan, plan_dp
from fiberpost.planning.baselines import best_constant_rate, rate_profile
from fiberpost.planning.refine import refine_profile
from fiberpost.planning.smoothing import CoursePath, linear_profile, smooth
from fiberpost.planning.timing import build_trajectory
from fiberpost.resources import cells_dir
from fiberpost.task import read_task_csv


def final_time(path: CoursePath) -> float:
    return build_trajectory(path.cell, path.task, path)[0].duration


def variants(name: str) -> None:
    cell = load_cell(cells_dir() / f"{name}.toml")
    task = read_task_csv(cell.default_task)
    result = plan(cell, task)
    dp = plan_dp(cell, task)
    best = dp.best
    raw = CoursePath(cell, task, best.posture, linear_profile(best.q[:, -1]), best.q[:, :-1])
    smoothed = smooth(raw, best.q[:, -1])
    rows = [("DP path re-timed (no smoothing)", raw), (f"DP smoothed (degree {smoothed.degree})", smoothed.path)]
    floored = _floor_variant(cell, task, dp, PlanOptions())
    if floored is not None:
        rows.append(("DP with lay-up floor, smoothed", floored[1]))
    rate = best_constant_rate(raw, best.q[:, -1])
    if rate is not None:
        rows.append(("constant-rate positioner (best line)", raw.with_profile(rate_profile(rate))))
    for label, start in list(rows[1:]):
        rows.append((f"refined from {label.split(' (')[0]}", refine_profile(start).path))
    print(f"\n{name}: DP (velocity only) {best.time_s:.3f} s; final trajectory {result.trajectory.duration:.3f} s "
          f"({result.method}, {result.trajectory.knots} knots, path deviation {result.path_deviation_max * 1000:.4f} mm)")
    if cell.layup_speed is not None:
        floor = np.sum(np.linalg.norm(np.diff(task.frames[:, :3, 3], axis=0), axis=-1)) / cell.layup_speed
        print(f"  lay-up floor {floor:.3f} s")
    print("  search variants: quick time (TOPP-RA, what the search ranks by) and final course time")
    for label, path in rows:
        quick = path.quick_time()
        print(f"    {label:<52} {'-' if quick is None else f'{quick:.3f}':>6} s  {final_time(path):.3f} s")
    print("  baselines:")
    for key, value in result.baselines.items():
        print(f"    {key:<52} {'infeasible' if value is None else f'{value:.3f} s'}")


def wall_time(runs: int = 5) -> None:
    times = []
    for n in range(runs):
        t0 = time.perf_counter()
        subprocess.run(["fiberpost", "plan", str(cells_dir() / "kr210-mandrel.toml"), "-o",
                        f"/tmp/fiberpost-bench-traj-{n}", "--no-collision"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    print(f"\nfiberpost plan cells/kr210-mandrel.toml --no-collision: median {statistics.median(times):.2f} s "
          f"(min {min(times):.2f}, max {max(times):.2f}), whole process, {runs} runs")


if __name__ == "__main__":
    for cell_name in ("kr210-mandrel", "planar-2r"):
        variants(cell_name)
    wall_time()
