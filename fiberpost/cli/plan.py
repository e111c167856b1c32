"""``fiberpost plan``: the time-optimal motion of a cell along a course."""

from __future__ import annotations

import math
import time
from pathlib import Path

import click

from .common import (_checked_steps, _Command, _OutPath, _bar, _budgeted, _clearance, _force, _inputs, _load,
                     _off_surface, _placing, _quiet, _replay_warnings, _said_cell, _scale_text, _speed_scale,
                     _step_option, _track_step, _with_clearance)


@click.command(cls=_Command)
@click.argument("cell")
@click.argument("task", required=False)
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@_step_option
@_track_step
@click.option("--singularity-margin", type=float, default=None, metavar="DEG",
              help="Wrist and elbow singularity margin in degrees; default: the cell's "
                   "[planning] singularity_margin_deg; 0 switches every singularity filter off.")
@click.option("--no-collision", is_flag=True,
              help="Plan without the collision check: neither the search nor the trajectory is checked.")
@_clearance()
@click.option("--no-smooth", is_flag=True,
              help="Re-time the dynamic-programming path as it is: no smoothing, no profile refinement (for "
                   "comparisons).")
@click.option("--dt", type=float, default=0.004, show_default=True, metavar="S",
              help="Sampling interval of samples.csv and profiles.png, in seconds.")
@_placing
@_speed_scale
@_quiet
@_force
@_budgeted
def plan(cell: str, task: str | None, out: Path, step: float | None, track_step: float | None,
         singularity_margin: float | None, no_collision: bool, clearance: float | None, no_smooth: bool,
         dt: float, place: str | None, normals: str | None, speed_scale: float, quiet: bool, force: bool) -> None:
    """Plan the time-optimal motion of CELL along TASK (default: the cell's task).

    CELL is a cell file or the name of a bundled cell. Writes OUT/dp.csv,
    OUT/trajectory.csv, OUT/samples.csv, OUT/profiles.png and OUT/report.json;
    nothing is written when planning fails.
    """
    from ..output import refuse_output, write_folder
    from ..planning.planner import PlanOptions, plan as run_plan
    from ..report import plan_files

    t0 = time.perf_counter()
    _checked_steps(step, track_step)
    if singularity_margin is not None and not (math.isfinite(singularity_margin) and 0 <= singularity_margin < 90):
        raise click.BadParameter(f"must be in [0, 90) degrees, got {singularity_margin}",
                                 param_hint="--singularity-margin")
    if not (math.isfinite(dt) and 0 < dt <= 1):
        raise click.BadParameter(f"must be in (0, 1] s, got {dt}", param_hint="--dt")
    bar = None
    try:
        the_cell, the_task = _load(cell, task, place, normals)
        inputs = _inputs(the_cell, task)
        refuse_output(out, inputs, force)
        the_cell = _with_clearance(the_cell, clearance)
        _off_surface(the_cell, the_task)
        options = PlanOptions(
            step_deg=step,
            track_step_mm=track_step,
            singularity_margin_deg=singularity_margin,
            collision=not no_collision,
            smooth=not no_smooth,
            speed_scale=speed_scale,
        )
        bar = _bar(quiet, f"planning {the_task.name}")
        result = run_plan(the_cell, the_task, options, progress=bar)
        timing = dict(result.timing_s)
        timing["total"] = time.perf_counter() - t0
        files = plan_files(the_cell, the_task, result, options, dt, timing)
    finally:
        if bar is not None:
            bar.close()
    written = write_folder(out, files, "plan", force, inputs)
    _replay_warnings(the_cell)
    dp = result.dp
    click.echo(f"{the_cell.name} / {the_task.name}: {len(the_task)} frames, "
               f"{dp.graph.admissible_count()} admissible nodes of {dp.graph.cause.size}")
    for o in dp.postures:
        value = "infeasible" if o.time_s is None else f"{o.time_s:.3f} s"
        mark = "  <- best" if o.posture == dp.best.posture else ""
        click.echo(f"  posture {o.posture} {o.name:<18} {value}{mark}")
    click.echo(f"DP time {dp.best.time_s:.3f} s (velocity limits only, the paper's objective)")
    traj, check = result.trajectory, result.check
    click.echo(f"trajectory {traj.duration:.3f} s, {traj.knots} knots ({result.method}); check passed: "
               f"velocity {max(check.velocity_ratio.values()):.3f}, acceleration "
               f"{max(check.acceleration_ratio.values()):.3f} of the limits, path deviation "
               f"{(check.path_deviation_max or 0) * 1000:.4f} mm{_scale_text(speed_scale)}")
    if result.process is not None:
        from ..report import tows_line, tows_record

        click.echo(tows_line(tows_record(result)))
    base = ", ".join(f"{k.removesuffix('_s').replace('_', ' ')} "
                     f"{'infeasible' if v is None else f'{v:.3f} s'}" for k, v in result.baselines.items())
    click.echo(f"baselines: {base}")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))
