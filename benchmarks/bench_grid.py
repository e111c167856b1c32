"""The search over several redundant axes (issue 26): graph + search time, peak memory, nodes evaluated and the
gap to the search's proven lower bound, on the planar track cell at a fine grid (E1 0.5 deg x T1 5 mm) and on
the KR 210 track cell at its own grid (E1 1 deg x T1 10 mm, collisions on).

    python benchmarks/bench_grid.py            # both cells (each in a fresh process: its own peak memory)
    python benchmarks/bench_grid.py --exact    # also the planar track cell's whole fine grid searched
                                               # exactly (about two minutes), to measure the band's gap to it

Figures are wall times of ``plan_dp`` (layers, graph, search with the lazy collision check); peak memory is the
child process's high-water RSS (VmHWM).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CASES = {
    "planar-2r-track": (0.5, 5.0),
    "kr210-track-mandrel": (1.0, 10.0),
}

_CHILD = r"""
import json, math, sys, time
import numpy as np
from fiberpost.cellload import load_cell
from fiberpost.planning.planner import PlanOptions, plan_dp
from fiberpost.resources import cells_dir
from fiberpost.task import read_task

name, step, track, exact = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4] == "1"
cell = load_cell(cells_dir() / f"{name}.toml")
task = read_task(cell.default_task, cell)
out = {}
if exact:
    from fiberpost.planning.gridsearch import build_grid_graph
    from fiberpost.planning.dp import search
    t0 = time.perf_counter()
    graph = build_grid_graph(cell, task, cell.grid_steps(math.radians(step), track / 1000.0))
    found = search(graph)
    out = {"time_s": found.best.time_s, "lower_bound_s": found.best.lower_bound_s, "exact": found.best.exact,
           "nodes": int(graph.cause.size), "seconds": time.perf_counter() - t0}
else:
    t0 = time.perf_counter()
    dp = plan_dp(cell, task, PlanOptions(step_deg=step, track_step_mm=track))
    g = dp.grid_search
    out = {"time_s": dp.best.time_s, "lower_bound_s": g.lower_bound_s, "exact": g.exact, "nodes": g.nodes,
           "method": g.method, "coarse_factor": g.factor, "band": g.band, "rounds": g.rounds,
           "coarse_s": g.coarse_time_s, "seconds": time.perf_counter() - t0}
with open("/proc/self/status") as f:
    for line in f:
        if line.startswith("VmHWM"):
            out["peak_mb"] = int(line.split()[1]) / 1024
print(json.dumps(out))
"""


def run(name: str, step: float, track: float, exact: bool = False) -> dict:
    done = subprocess.run([sys.executable, "-c", _CHILD, name, str(step), str(track), "1" if exact else "0"],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--exact", action="store_true", help="also search the planar track cell's whole fine grid")
    args = parser.parse_args()
    results = {}
    for name, (step, track) in CASES.items():
        r = run(name, step, track)
        results[name] = r
        gap = (r["time_s"] - r["lower_bound_s"]) / r["time_s"] * 100
        print(f"{name} at E1 {step:g} deg x T1 {track:g} mm: {r['method']}, DP {r['time_s']:.6f} s, lower bound "
              f"{r['lower_bound_s']:.6f} s (gap {gap:.3f} %, over the searched graph), {r['nodes']:,} nodes "
              f"evaluated, graph + search {r['seconds']:.1f} s (coarse {r['coarse_s']:.1f} s), peak "
              f"{r['peak_mb']:.0f} MB")
    if args.exact:
        r = run("planar-2r-track", *CASES["planar-2r-track"], exact=True)
        band = results["planar-2r-track"]["time_s"]
        print(f"planar-2r-track whole fine grid searched exactly: DP {r['time_s']:.6f} s (exact: {r['exact']}), "
              f"{r['nodes']:,} nodes, {r['seconds']:.1f} s, peak {r['peak_mb']:.0f} MB; the band's optimum is "
              f"{(band - r['time_s']) / r['time_s'] * 100:.3f} % above it")


if __name__ == "__main__":
    main()
