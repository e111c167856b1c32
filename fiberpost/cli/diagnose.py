"""``fiberpost diagnose``: why task frames are (nearly) unreachable."""

from __future__ import annotations

import math
from pathlib import Path

import click

from .common import (_checked_steps, _Command, _OutPath, _bar, _budgeted, _clearance, _force, _inputs, _load,
                     _off_surface, _placing, _quiet, _said_cell, _track_step, _with_clearance)


@click.command(cls=_Command)
@click.argument("cell")
@click.argument("task", required=False)
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--step", type=float, default=None, metavar="DEG",
              help="Positioner (E1) sampling step in degrees; default: the cell's [planning] step_deg.")
@_track_step
@click.option("--singularity-margin", type=float, default=None, metavar="DEG",
              help="Wrist and elbow singularity margin in degrees; 0 switches every singularity filter off.")
@click.option("--no-collision", is_flag=True, help="Skip the collision check of the nodes.")
@_clearance()
@_placing
@_quiet
@_force
@_budgeted
def diagnose(cell: str, task: str | None, out: Path, step: float | None, track_step: float | None,
             singularity_margin: float | None, no_collision: bool, clearance: float | None, place: str | None, normals: str | None, quiet: bool,
             force: bool) -> None:
    """Why task frames are (nearly) unreachable: per frame, admissible nodes by posture and the causes of the rest.

    Prints a table (FAIL marks frames without any admissible node) and writes
    OUT/diagnose.json and OUT/reachability.png. On a cell with a track or a
    second positioner axis every frame is examined over the grid of those axes.
    """
    from ..diagnose import diagnose as run_diagnosis, grid_note, reachability_png, table
    from ..jsonfile import to_json
    from ..output import refuse_output, write_folder

    _checked_steps(step, track_step)
    the_cell, the_task = _load(cell, task, place, normals)
    inputs = _inputs(the_cell, task)
    refuse_output(out, inputs, force)
    the_cell = _with_clearance(the_cell, clearance)
    _off_surface(the_cell, the_task)
    bar = _bar(quiet, f"diagnosing {the_task.name}")
    try:
        result = run_diagnosis(the_cell, the_task, None if step is None else math.radians(step),
                               None if singularity_margin is None else math.radians(singularity_margin),
                               collision=not no_collision, progress=bar,
                               track_step=None if track_step is None else track_step / 1000.0)
    finally:
        if bar is not None:
            bar.close()
    note = grid_note(result)
    if note is not None:
        click.echo(f"note: {note}", err=True)
    click.echo(table(result), nl=False)
    written = write_folder(out, {"diagnose.json": to_json({"summary": result.summary, "frames": result.frames},
                                                          "diagnose.json"),
                                "reachability.png": reachability_png(result)}, "diagnose", force, inputs)
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))
