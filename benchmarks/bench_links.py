"""Links against their lower bound (issue 26): every link's time over its rest-to-rest bound, on three plies.

    python benchmarks/bench_links.py [six] [short] [track] [bench] [--jobs N] [--courses N]

- ``six``: six courses of a 30-degree helix (fiberpost.ply.mandrel_helix,
  100 frames) 10 degrees apart round the kr210-mandrel's mandrel: a short
  ply of close courses;
- ``short``: six 200 mm courses of the same helix (101 frames, x from 200 to
  400 mm) 10 degrees apart: ends so close that the lifts make most of a link;
- ``track``: three turns of planar-2r-track's ellipse, 10 degrees apart about
  the positioner's axis: links that move A1, A2, E1 and the track T1;
- ``bench``: the 200 courses of benchmarks/bench_ply.py (the bundled helix
  1.8 degrees apart; ``--courses`` for another count).

Each ply is planned as `fiberpost ply` plans it (fiberpost.ply.plan_ply,
collision-aware). Printed per ply: the links' time against their bound
(the slowest axis from rest to rest over the link's displacement at its
velocity and acceleration limits: summary.json's ``bound_s``): ratio mean,
median, worst, how many above 1.3, how many were shaped anew
(fiberpost.ply.fastest) and lifted above the cell's link lift (approach_mm
or more: where the link lift collides, or is slow and approach_mm faster); every link through ``fiberpost check --link``'s check; the
links' planning wall.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fiberpost.cellload import load_cell
from fiberpost.check import check_link
from fiberpost.geometry import rot_z, transform
from fiberpost.planning.planner import PlanOptions
from fiberpost.ply import Ply, mandrel_helix, plan_ply, turned_courses
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task

RATIO = 1.3


def _ply(name: str, courses: int):
    if name == "six":
        cell = load_cell(cells_dir() / "kr210-mandrel.toml")
        return cell, Ply("helix30", None, tuple(turned_courses(mandrel_helix(100, winding_deg=30.0), 6, 10.0)))
    if name == "short":
        cell = load_cell(cells_dir() / "kr210-mandrel.toml")
        course = mandrel_helix(101, x_mm=(200.0, 400.0), winding_deg=30.0)
        return cell, Ply("short", None, tuple(turned_courses(course, 6, 10.0)))
    if name == "track":
        cell = load_cell(cells_dir() / "planar-2r-track.toml")
        task = read_task(cell.default_task)
        turned = [Task(f"ellipse_{k + 1}", None, transform(rot_z(np.radians(10.0 * k)), [0, 0, 0]) @ task.frames,
                       task.position_only) for k in range(3)]
        return cell, Ply("ellipses", None, tuple(turned))
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    return cell, Ply("bench", None, tuple(turned_courses(read_task(cell.default_task), courses, 360.0 / courses)))


def main(names: list[str], jobs: int, courses: int) -> None:
    for name in names:
        cell, ply = _ply(name, courses)
        t0 = time.perf_counter()
        result = plan_ply(cell, ply, PlanOptions(), jobs=jobs)
        wall = time.perf_counter() - t0
        links = result.summary["links"]
        ratio = np.array([link["ratio"] for link in links])
        worst = int(np.argmax(ratio))
        over = [f"{link['from']}-{link['to']} {link['ratio']:.3f} (lift {link['lift_mm']:g} mm)"
                for link in links if link["ratio"] > RATIO]
        passed = sum(check_link(link.trajectory, cell).ok for link in result.links)
        print(f"{name}: {len(ply.courses)} courses on {cell.name}, {len(links)} links: ratio mean {ratio.mean():.3f}, "
              f"median {np.median(ratio):.3f}, worst {ratio[worst]:.3f} (link {worst + 1}-{worst + 2}); "
              f"{len(over)} above {RATIO}; linking {result.summary['linking_time_s']:.1f} s against its bound "
              f"{result.summary['linking_bound_s']:.1f} s", flush=True)
        higher = sum(link["lift_mm"] > cell.link_lift * 1000 + 1e-6 for link in links)
        print(f"  shaped anew {sum(link['shaped'] for link in links)}, lifted above the link lift "
              f"({cell.link_lift * 1000:g} mm) {higher}; check --link: {passed} of "
              f"{len(links)} pass; planning wall {wall:.1f} s (links {result.timing_s['links']:.1f} s)", flush=True)
        if over:
            print("  above: " + ", ".join(over))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plies", nargs="*", default=["six", "short", "track"],
                        choices=["six", "short", "track", "bench"])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--courses", type=int, default=200)
    args = parser.parse_args()
    main(args.plies, args.jobs, args.courses)
