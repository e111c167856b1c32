"""``fiberpost post``: the robot program of a trajectory."""

from __future__ import annotations

from pathlib import Path

import click

from .common import _Command, _OutPath, _budgeted, _checked, _consumer, _inputs, _said_cell


@click.command(cls=_Command)
@click.argument("trajectory", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("--target", type=click.Choice(["krl", "rapid"]), default=None,
              help="Program language; default: the cell's [controller] vendor (kuka: krl, abb: rapid).")
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--name", default=None, help="Program name; default: the cell's [controller] program.")
@click.option("--templates", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="A folder of your own templates (a copy of templates/krl or templates/rapid), searched first.")
@click.option("--inline-points", is_flag=True, help="KRL: write the E6AXIS values in the .src, not the .dat.")
@click.option("--max-lines", type=click.IntRange(min=20), default=None, metavar="N",
              help="Lines per file before the program is split into parts (default: KRL no limit, RAPID 5000).")
@_consumer
@_budgeted
def post(trajectory: Path, cell_spec: str, target: str | None, out: Path, name: str | None,
         templates: Path | None, inline_points: bool, max_lines: int | None, task_spec: str | None,
         link: bool) -> None:
    """Write the robot program of TRAJECTORY (a trajectory.csv) for the cell's controller.

    The trajectory is checked as `fiberpost check` checks it first (against --task, default the cell's task);
    every printed value, segment time and implied velocity is checked before anything is written. Files of
    the same program that an earlier, larger one left in OUT are removed.
    """
    from ..canbus.stream import check_program_drives
    from ..output import write_beside
    from ..post import PostOptions, post_program, program_files

    the_cell, traj, the_task = _checked(trajectory, cell_spec, task_spec, link, "no program written")
    check_program_drives(the_cell)
    chosen, files = post_program(the_cell, traj, target, PostOptions(name, templates, inline_points, max_lines),
                                 task=the_task)
    read = [] if templates is None or not templates.is_dir() else sorted(templates.rglob("*"))
    written = write_beside(out, files, program_files(files), inputs=_inputs(the_cell, trajectory, task_spec, *read),
                           record=True)
    click.echo(f"{chosen.upper()} for {the_cell.name}: {traj.knots} points, {traj.duration:.3f} s; "
               "values, segment times and implied velocities checked")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))
