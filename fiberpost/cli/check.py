"""``fiberpost check``: a trajectory against every limit of the cell and the course (and a program's triggers)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click

from ..errors import FiberpostError
from .common import _Command, _budgeted, _clearance, _load_laid, _placing, _with_clearance


def _program_problems(cell, task, traj, folder: Path, name: str | None) -> list[str]:
    """A program (KRL NAME.src or RAPID NAME.mod) against the trajectory: every axis the cell's controller
    drives at every knot and the segment times as read back (:func:`fiberpost.post.program_axis_problems`),
    then the tow ends and heater commands as its triggers give them
    (:func:`fiberpost.post.program_process_problems`)."""
    from ..post import PostError, program_axis_problems, program_process_problems
    from ..post.names import program_names
    from ..textfile import read_text

    if not folder.is_dir():
        raise FiberpostError(f"{folder}: program folder not found")
    files = {p.name: read_text(p, "program file", FiberpostError) for p in sorted(folder.iterdir())
             if p.is_file() and p.suffix.lower() in (".src", ".dat", ".mod")}
    target, suffix = ("rapid", ".mod") if any(n.lower().endswith(".mod") for n in files) else ("krl", ".src")
    program = program_names(cell, name, target, tows=task.tows is not None)["program"]
    if f"{program}{suffix}" not in files and f"{program}_1{suffix}" not in files:
        raise FiberpostError(f"{folder}: no {target.upper()} program {program}{suffix} (give --name)")
    try:
        problems = program_axis_problems(cell, [traj], files, target, program)
    except PostError as exc:
        return [f"{folder}: {exc}"]
    if task.tows is None and cell.heater is None:
        return problems
    return problems + program_process_problems(cell, task, traj, files, target, program)


@click.command(cls=_Command)
@click.argument("trajectory", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("--task", "task_spec", default=None,
              help="The course (task file) TRAJECTORY lays; default: the cell's default task.")
@click.option("--tolerance", type=float, default=0.0, show_default=True, metavar="PCT",
              help="Allowed excess over the velocity, acceleration, TCP speed, path and orientation limits, in %.")
@click.option("--no-collision", is_flag=True, help="Skip the collision clearance check.")
@click.option("--link", is_flag=True,
              help="TRAJECTORY is a linking move (fiberpost ply's links/): off the course, so no task and no "
                   "lay-up speed.")
@click.option("--program", "program_dir", default=None, type=click.Path(file_okay=False, path_type=Path),
              metavar="DIR", help="A folder of the KRL or RAPID program of TRAJECTORY (fiberpost post's): read back, "
                                  "every axis at every knot and the segment times compared with TRAJECTORY, and every "
                                  "tow end its triggers give checked against the course.")
@click.option("--name", default=None, help="With --program: the program's name; default: the cell's.")
@_clearance()
@_placing
@_budgeted
def check(trajectory: Path, cell_spec: str, task_spec: str | None, tolerance: float, no_collision: bool,
          link: bool, program_dir: Path | None, name: str | None, clearance: float | None, place: str | None,
          normals: str | None) -> None:
    """Check TRAJECTORY (a trajectory.csv) against every limit of the cell and the task.

    Rebuilds the clamped cubic spline through the knots; exits 1 listing every violation. The course is placed
    as recorded beside TRAJECTORY (report.json) unless --place is given. A course with tows: every tow end
    lands within 0.1 mm of where CAM put it, the knife and the feed act at the cutting speed or below, no tow
    is shorter than the head's shortest; with --program, as the program's triggers switch them, and the
    program's points (every axis, the external ones included) and times as TRAJECTORY's.
    """
    import dataclasses

    from ..cellload import load_cell
    from ..check import check_link, check_trajectory
    from ..resources import resolve_cell
    from ..trajectory import read_trajectory_csv

    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise click.BadParameter(f"must be a non-negative percentage, got {tolerance}", param_hint="--tolerance")
    if link:
        if task_spec is not None:
            raise click.BadParameter("a linking move has no task", param_hint="--task")
        if place is not None or normals is not None:
            raise click.BadParameter("a linking move has no task to place", param_hint="--place/--normals")
        the_cell, the_task = load_cell(resolve_cell(cell_spec)), None
    else:
        the_cell, the_task, said = _load_laid(trajectory, cell_spec, task_spec, place, normals)
        click.echo(said)
    the_cell = _with_clearance(the_cell, clearance)
    traj = read_trajectory_csv(trajectory, the_cell.axes)
    if link:
        result = check_link(traj, the_cell, tolerance / 100.0, collision=not no_collision)
    else:
        result = check_trajectory(traj, the_cell, the_task, tolerance / 100.0, collision=not no_collision)
    if program_dir is not None:
        if link or the_task is None:
            raise click.BadParameter("a program is checked against the course it lays", param_hint="--program")
        result = dataclasses.replace(result, violations=result.violations + tuple(
            _program_problems(the_cell, the_task, traj, program_dir, name)))
    click.echo(f"{trajectory}: {traj.knots} knots, {traj.duration:.3f} s; velocity "
               f"{max(result.velocity_ratio.values()):.3f}, acceleration "
               f"{max(result.acceleration_ratio.values()):.3f} of the limits"
               + ("" if result.tcp_speed_max is None else f", TCP speed {result.tcp_speed_max * 1000:.1f} mm/s")
               + ("" if result.path_deviation_max is None
                  else f", path deviation {result.path_deviation_max * 1000:.4f} mm")
               + ("" if result.clearance is None
                  else f", clearance {result.clearance[0] * 1000:.1f} mm ({result.clearance[1]})"))
    if result.violations:
        for line in result.violations:
            click.echo(f"violation: {line}", err=True)
        click.echo(f"error: {len(result.violations)} violation(s)", err=True)
        sys.exit(1)
    click.echo("check passed")
