"""replay.html of the bundled run and of a 20-course ply: its size, the time to build it, and the time until the
page's first frame is rendered in headless Chromium.

    python benchmarks/bench_replay.py [--courses N] [--cache FILE] [--out FOLDER]

The run is the bundled kr210-mandrel course planned as `fiberpost run` plans it
(its replay.html is the one `run` writes). The ply is the bundled helix turned
360/N degrees apart round the mandrel (fiberpost.ply.turned_courses), planned
collision-aware on one core, which takes minutes: ``--cache FILE`` keeps the
planned ply (a pickle) for the next time. Load times are measured with
playwright and Debian's chromium (``window.fiberpost.firstFrameMs``: from the
start of navigation to the first animation frame after the first render).
"""

from __future__ import annotations

import argparse
import pickle
import shutil
import time
from pathlib import Path

from fiberpost.cellload import load_cell
from fiberpost.planning.planner import PlanOptions, plan
from fiberpost.ply import Ply, plan_ply, turned_courses
from fiberpost.replay import Piece, ply_replay, replay_html
from fiberpost.resources import cells_dir
from fiberpost.task import read_task


def first_frame_ms(page_path: Path, runs: int = 3) -> list[float]:
    """Milliseconds from navigation to the first rendered frame, ``runs`` fresh pages."""
    from playwright.sync_api import sync_playwright

    times = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"], headless=True)
        for _ in range(runs):
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(page_path.resolve().as_uri())
            page.wait_for_function("window.fiberpost && window.fiberpost.firstFrameMs !== undefined", timeout=60000)
            times.append(page.evaluate("window.fiberpost.firstFrameMs"))
            page.close()
        browser.close()
    return times


def report(name: str, html: str, built_s: float, out: Path) -> None:
    path = out / f"{name}.html"
    path.write_text(html)
    loads = first_frame_ms(path)
    print(f"{name}: {len(html.encode()) / 2**20:.2f} MiB, built in {built_s:.2f} s, first frame after "
          + ", ".join(f"{ms:.0f}" for ms in loads) + " ms")


def main(courses: int, cache: Path | None, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    task = read_task(cell.default_task)
    result = plan(cell, task, PlanOptions())
    t0 = time.perf_counter()
    html = replay_html(cell, [Piece(result.trajectory, "course", task)], result.check.clearance,
                       f"{cell.name} / {task.name}").html
    report("run-kr210-mandrel", html, time.perf_counter() - t0, out)

    if cache is not None and cache.is_file():
        with open(cache, "rb") as fh:
            planned = pickle.load(fh)
    else:
        ply = Ply(f"turned{courses}", None, tuple(turned_courses(task, courses, 360.0 / courses)))
        t0 = time.perf_counter()
        planned = plan_ply(cell, ply, PlanOptions(), jobs=1)
        print(f"ply of {courses} courses planned in {time.perf_counter() - t0:.0f} s")
        if cache is not None:
            with open(cache, "wb") as fh:
                pickle.dump(planned, fh)
    t0 = time.perf_counter()
    html = ply_replay(cell, planned).html
    print(f"ply: {len(planned.courses)} courses, {planned.timeline.duration:.1f} s of motion")
    report(f"ply-{len(planned.courses)}", html, time.perf_counter() - t0, out)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--courses", type=int, default=20)
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=Path("bench-replay"))
    args = parser.parse_args()
    main(args.courses, args.cache, args.out)
