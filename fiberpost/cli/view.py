"""``fiberpost view``: the 3D replay of a trajectory in its cell, one HTML file."""

from __future__ import annotations

from pathlib import Path

import click

from .common import _Command, _OutPath, _load_laid


@click.command(cls=_Command)
@click.argument("trajectory", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("--task", "task_spec", default=None,
              help="The course TRAJECTORY lays, drawn on the part; default: the cell's default task, if any.")
@click.option("-o", "--out", "out", required=True, type=_OutPath(dir_okay=False, path_type=Path),
              help="The replay page, FILE.html.")
def view(trajectory: Path, cell_spec: str, task_spec: str | None, out: Path) -> None:
    """Write a 3D replay of TRAJECTORY (a trajectory.csv) in CELL: one HTML file that opens without a network.

    Shows the robot, the positioner and part, the fixtures, the course on the part, the TCP's trace and the
    smallest clearance; plays the motion in real time.
    """
    from ..cellload import load_cell
    from ..check import check_trajectory
    from ..collision import scene_for
    from ..output import write_beside
    from ..replay import Piece, ReplayError, replay_html, smallest_clearance
    from ..resources import resolve_cell
    from ..trajectory import read_trajectory_csv

    if out.suffix.lower() not in (".html", ".htm"):
        raise ReplayError(f"{out}: the replay is an HTML file; give -o FILE.html")
    the_cell = load_cell(resolve_cell(cell_spec))
    the_task = None
    if task_spec is not None or the_cell.default_task is not None:
        the_cell, the_task, _ = _load_laid(trajectory, cell_spec, task_spec)
    traj = read_trajectory_csv(trajectory, the_cell.axes)
    clearance = smallest_clearance(the_cell, traj, scene_for(the_cell))
    replay = replay_html(the_cell, [Piece(traj, "course", the_task)], clearance,
                         f"{the_cell.name} / {trajectory.name}")
    for line in replay.warnings:
        click.echo(f"warning: {line}", err=True)
    # A replay may be wanted of a trajectory that does not pass (to see why): it is written, and said so.
    checked = check_trajectory(traj, the_cell, the_task)
    if not checked.ok:
        click.echo(f"warning: {trajectory} does not pass `fiberpost check` in {the_cell.name}: "
                   f"{len(checked.violations)} violation(s), the first: {checked.violations[0]}", err=True)
    write_beside(out.parent, {out.name: replay.html})
    click.echo(f"{trajectory}: {traj.duration:.3f} s" + ("" if clearance is None else
               f", smallest clearance {clearance[0] * 1000:.1f} mm ({clearance[1]}, t = {clearance[2]:.3f} s)"))
    click.echo(f"wrote {out} ({len(replay.html.encode()) / 2**20:.1f} MiB)")
