"""A ply of 200 courses on the mandrel, planned as `fiberpost ply` plans it: cycle time and planning wall.

    python benchmarks/bench_ply.py [COURSES] [--jobs N] [--identity]

The courses are the bundled helix turned about the mandrel axis, 360/COURSES
degrees apart (fiberpost.ply.turned_courses; 1.8 degrees for 200), planned
collision-aware through the API (fiberpost.ply.plan_ply: the courses on
``--jobs`` cores (default 2), the variants, the links; the CLI adds its
imports and the writing). Printed: the planning wall per stage; laying,
linking and the ply's motion; each link against its lower bound (mean and
worst ratio); laying against the same courses planned one by one (the
courses as plan_courses returns them, before the variants are chosen); every link through
``fiberpost check --link``'s check (fiberpost.check.check_link).

``--identity`` plans the ply again with --jobs 1 and on a local Dask cluster
(2 workers) and compares the trajectories, the KRL program and the summary
`fiberpost ply` would write, byte for byte.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fiberpost.cellload import load_cell
from fiberpost.planning.planner import PlanOptions
from fiberpost.ply import Ply, plan_ply, ply_files, turned_courses
from fiberpost.post import post_ply
from fiberpost.resources import cells_dir
from fiberpost.task import read_task


def _files(cell, result) -> dict[str, bytes]:
    out = {}

    def walk(tree, prefix=""):
        for name, value in tree.items():
            if isinstance(value, dict):
                walk(value, f"{prefix}{name}/")
            else:
                out[prefix + name] = value.encode() if isinstance(value, str) else value

    walk(ply_files(cell, result))
    _, programs = post_ply(cell, [c.trajectory for c in result.courses], list(result.links), "krl")
    walk({"krl": programs, "summary.json": json.dumps(result.summary, indent=2, sort_keys=True)})
    return out


def main(count: int, jobs: int, identity: bool) -> None:
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    ply = Ply("bench", None, tuple(turned_courses(read_task(cell.default_task), count, 360.0 / count)))
    t0 = time.perf_counter()
    result = plan_ply(cell, ply, PlanOptions(), jobs=jobs)
    wall = time.perf_counter() - t0
    s = result.summary
    w = result.timing_s
    print(f"{count} courses, jobs={jobs}: planning wall {wall:.1f} s (courses {w['courses']:.1f} s, variants "
          f"{w['variants']:.1f} s, links {w['links']:.1f} s)", flush=True)
    laying, linking, motion = s["lay_up_time_s"], s["linking_time_s"], s["ply_time_s"]
    print(f"ply motion {motion:.1f} s: laying {laying:.1f} s, linking {linking:.1f} s "
          f"({100 * linking / motion:.1f} % of the motion)")
    ratios = np.array([link["ratio"] for link in s["links"]])
    times = np.array([link["time_s"] for link in s["links"]])
    bounds = np.array([link["bound_s"] for link in s["links"]])
    worst = int(np.argmax(ratios))
    print(f"links: {len(times)}, mean {times.mean():.3f} s against a mean bound of {bounds.mean():.3f} s; "
          f"ratio mean {ratios.mean():.3f}, median {np.median(ratios):.3f}, worst {ratios[worst]:.3f} "
          f"(link {worst + 1}-{worst + 2}); linking / its bound {linking / s['linking_bound_s']:.3f}")
    alone = sum(c["course_time_s"] for c in s["per_course"])
    flipped = sum(c["wrist_flipped"] for c in s["per_course"])
    turned = sum(any(c["turns"]) for c in s["per_course"])
    print(f"laying {laying:.3f} s against {alone:.3f} s planned one by one ({100 * (laying / alone - 1):+.3f} %); "
          f"{flipped} courses run with the wrist flipped, {turned} turned by whole turns")
    from fiberpost.check import check_link

    t0 = time.perf_counter()
    passed = sum(check_link(link.trajectory, cell).ok for link in result.links)
    print(f"check --link: {passed} of {len(result.links)} links pass ({time.perf_counter() - t0:.1f} s)", flush=True)
    if identity:
        reference = _files(cell, result)
        again = plan_ply(cell, ply, PlanOptions(), jobs=1)
        print(f"jobs=1: {again.timing_s['total']:.1f} s wall, identical files: {_files(cell, again) == reference}",
              flush=True)
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            dask = plan_ply(cell, ply, PlanOptions(), scheduler=cluster.scheduler_address)
        print(f"Dask (2 workers): {dask.timing_s['total']:.1f} s wall, identical files: "
              f"{_files(cell, dask) == reference}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("courses", type=int, nargs="?", default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--identity", action="store_true")
    args = parser.parse_args()
    main(args.courses, args.jobs, args.identity)
