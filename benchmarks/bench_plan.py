"""Planner speed on kr210-mandrel: IK + graph, DP, scipy Dijkstra, the whole CLI (with and without collisions,
and --help), and a scaling table.

    python benchmarks/bench_plan.py            # everything (Dijkstra takes a minute)
    python benchmarks/bench_plan.py --quick    # skip Dijkstra and the largest case

Figures are wall times on this machine; peak memory is the child process's high-water RSS (VmHWM).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fiberpost.cellload import load_cell
from fiberpost.planning.dp import search
from fiberpost.planning.graph import build_graph
from fiberpost.planning.reference import dijkstra_optimum
from fiberpost.ply import mandrel_helix
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task_csv

CELL = cells_dir() / "kr210-mandrel.toml"


def helix(frames: int) -> Task:
    """The reference helix (reference-cells.md section 2) with any number of frames."""
    return mandrel_helix(frames)


def measure(frames: int, step_deg: float) -> dict:
    cell = load_cell(CELL)
    task = read_task_csv(cell.default_task) if frames == 100 else helix(frames)
    t0 = time.perf_counter()
    graph = build_graph(cell, task, step=np.radians(step_deg))
    t1 = time.perf_counter()
    result = search(graph)
    t2 = time.perf_counter()
    return {"frames": frames, "step_deg": step_deg, "samples": len(graph.q_p),
            "admissible": graph.admissible_count(), "graph_s": t1 - t0, "dp_s": t2 - t1,
            "optimum_s": result.best.time_s,
            "peak_rss_mb": _peak_rss_mb()}


def _peak_rss_mb() -> float:
    """VmHWM of this process (ru_maxrss would carry over the parent's peak through fork)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def in_child(frames: int, step_deg: float) -> dict:
    code = f"import json, bench_plan as b; print(json.dumps(b.measure({frames}, {step_deg})))"
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parent, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def cli_wall_time(args: list[str], runs: int = 7) -> list[float]:
    """Wall times of the whole process `fiberpost ARGS` (every file written), in a fresh folder each run."""
    times = []
    with tempfile.TemporaryDirectory(prefix="fiberpost-bench-") as tmp:
        for n in range(runs):
            out = ["-o", f"{tmp}/{n}"] if args[0] == "plan" else []
            t0 = time.perf_counter()
            subprocess.run(["fiberpost", *args, *out], check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()

    cell = load_cell(CELL)
    task = read_task_csv(cell.default_task)
    graphs, dps = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        graph = build_graph(cell, task)
        t1 = time.perf_counter()
        result = search(graph)
        t2 = time.perf_counter()
        graphs.append(t1 - t0)
        dps.append(t2 - t1)
    print("kr210-mandrel, 100 frames, 1 degree step (median of 5)")
    print(f"  IK + graph construction  {statistics.median(graphs):.3f} s")
    print(f"  DP (all 8 postures)      {statistics.median(dps):.3f} s   optimum {result.best.time_s:.6f} s")
    if not args.quick:
        t0 = time.perf_counter()
        optima = [dijkstra_optimum(graph, p) for p in range(graph.postures)]
        t_dijkstra = time.perf_counter() - t0
        best = min(o for o in optima if o is not None)
        same = abs(best - result.best.time_s) < 1e-9
        print(f"  scipy Dijkstra incl. construction {t_dijkstra:.2f} s   optimum {best:.6f} s "
              f"({'same' if same else 'DIFFERENT'}); DP is {t_dijkstra / statistics.median(dps):.0f}x faster")
    print("\nwhole process, every file plan writes (median of 7; targets 1.2 s, 1.6 s and instant)")
    for args in (["plan", str(CELL), "--no-collision", "--quiet"], ["plan", str(CELL), "--quiet"], ["--help"]):
        wall = cli_wall_time(args)
        print(f"  fiberpost {' '.join(a if a != str(CELL) else 'cells/kr210-mandrel.toml' for a in args):<50} "
              f"median {statistics.median(wall):.3f} s (min {min(wall):.3f}, max {max(wall):.3f})", flush=True)

    print("\nscaling (fresh process each; peak = VmHWM)")
    print(f"  {'frames':>6} {'step':>6} {'samples':>7} {'admissible':>11} {'graph s':>8} {'DP s':>7} {'peak MB':>8}")
    cases = [(100, 1.0), (1000, 1.0), (100, 0.25)] + ([] if args.quick else [(1000, 0.25)])
    for frames, step in cases:
        r = in_child(frames, step)
        print(f"  {r['frames']:>6} {r['step_deg']:>6} {r['samples']:>7} {r['admissible']:>11} "
              f"{r['graph_s']:>8.3f} {r['dp_s']:>7.3f} {r['peak_rss_mb']:>8.0f}")


if __name__ == "__main__":
    main()
