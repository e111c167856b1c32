"""``fiberpost task``: what fiberpost reads from a course file, before any planning."""

from __future__ import annotations

from pathlib import Path

import click

from .common import _Command, _OutPath, _off_surface, _placing


@click.command("task", cls=_Command)
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", default=None,
              help="Cell file or bundled cell name: its [part] cam_frame places the course, and the course's "
                   "distance from its part's surface is shown.")
@_placing
@click.option("-o", "--out", "out", type=_OutPath(dir_okay=False, path_type=Path), default=None,
              help="Write the frames as read and placed: a task CSV (x,y,z,a,b,c in mm and deg, and feed and tows "
                   "when the courses have them), with a course column when the file holds several courses.")
def task_command(file: Path, cell_spec: str | None, place: str | None, normals: str | None,
                 out: Path | None) -> None:
    """Show what fiberpost reads from a course file, before any planning: format, units, courses (frames,
    length, feed), what was skipped and dropped, notes, the placement and, with --cell, the distance from the
    part's surface."""
    from ..cellload import load_cell
    from ..coursefile import describe_course_file, write_task_csv
    from ..resources import resolve_cell

    if normals is not None and cell_spec is None:
        raise click.UsageError("--normals part takes the normals from the cell's part: give --cell")
    the_cell = None if cell_spec is None else load_cell(resolve_cell(cell_spec))
    info = describe_course_file(file, the_cell, place, normals)
    for line in info.lines():
        click.echo(line)
    if the_cell is not None:
        for course in info.courses:
            _off_surface(the_cell, course.task)
    if out is not None:
        write_task_csv(out, info.tasks)
        click.echo(f"wrote {out}")
