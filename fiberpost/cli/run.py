"""``fiberpost run``: plan, robot program, positioner co-simulation and CAN stream, in one job."""

from __future__ import annotations

from pathlib import Path

import click

from .common import (_checked_steps, _Command, _OutPath, _bar, _budgeted, _can_option, _clearance, _cosim_options,
                     _fmu_options, _force, _inputs, _load, _off_surface, _placing, _quiet, _replay_warnings,
                     _said_cell, _said_streams, _scale_text, _speed_scale, _step_option, _track_step,
                     _with_clearance)


@click.command(cls=_Command)
@click.argument("cell")
@click.argument("task", required=False)
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--target", type=click.Choice(["krl", "rapid"]), default=None,
              help="Program language; default: the cell's [controller] vendor.")
@click.option("--name", default=None, help="Program name; default: the cell's [controller] program.")
@click.option("--templates", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="A folder of your own program templates, searched first.")
@click.option("--max-lines", type=click.IntRange(min=20), default=None, metavar="N",
              help="Lines per program file before it is split into parts (default: KRL no limit, RAPID 5000).")
@_step_option
@_track_step
@_fmu_options
@_can_option
@_clearance()
@_placing
@_speed_scale
@_quiet
@_force
@_budgeted
def run(cell: str, task: str | None, out: Path, target: str | None, name: str | None,
        templates: Path | None, max_lines: int | None, step: float | None, track_step: float | None, fmu_path: Path | None, input_name: str, output_name: str,
        torque_name: str | None, can: bool, clearance: float | None, place: str | None, normals: str | None,
        speed_scale: float, quiet: bool, force: bool) -> None:
    """Plan CELL along TASK, write the robot program, co-simulate the drives and write their CAN streams.

    Writes OUT/plan/ (everything `plan` writes), OUT/krl/ or OUT/rapid/, OUT/cosim/ (a cell
    with a drive table: one FMU per axis with one), OUT/can/positioner.log (a positioner on
    its own CANopen drive, or --can; a cell with drives per axis: OUT/can/E1.log, T1.log, ...)
    and OUT/summary.json; everything is computed and checked before anything is written.
    """
    from ..job import run_job, write_job
    from ..output import refuse_output
    from ..planning.planner import PlanOptions
    from ..post import PostOptions

    _checked_steps(step, track_step)
    bar = None
    try:
        the_cell, the_task = _load(cell, task, place, normals)
        inputs = _inputs(the_cell, task, templates, fmu_path)
        refuse_output(out, inputs, force)
        the_cell = _with_clearance(the_cell, clearance)
        _off_surface(the_cell, the_task)
        bar = _bar(quiet, f"run {the_task.name}")
        job = run_job(the_cell, the_task, PlanOptions(step_deg=step, track_step_mm=track_step, speed_scale=speed_scale),
                      target=target,
                      post_options=PostOptions(name, templates, max_lines=max_lines), progress=bar,
                      cosim_options=_cosim_options(fmu_path, input_name, output_name, torque_name), can=can)
    finally:
        if bar is not None:
            bar.close()
    written = write_job(job, out, force, inputs)
    _replay_warnings(the_cell)
    s = job.summary
    click.echo(f"{the_cell.name} / {the_task.name}: course {s['course_time_s']:.3f} s ({s['knots']} knots; "
               f"the paper's DP, velocity limits only: {s['dp_time_s']:.3f} s){_scale_text(s['speed_scale'])}")
    click.echo(f"checks passed: velocity {s['velocity_ratio_max']:.3f}, acceleration "
               f"{s['acceleration_ratio_max']:.3f} of the limits, path deviation {s['path_deviation_max_mm']:.4f} mm"
               + ("" if s["tcp_speed_max_mm_s"] is None else f", TCP speed {s['tcp_speed_max_mm_s']:.1f} mm/s"))
    if s["tows"] is not None:
        from ..report import tows_line

        click.echo(tows_line(s["tows"]))
    if job.cosim_report is not None:
        from ..cosim.run import following_text, messages_text, torque_text

        reports = job.cosim_report.get("axes", {"positioner": job.cosim_report})
        for what, c in reports.items():
            click.echo(f"{what} co-simulation passed ({c['fmu']}): {following_text(c)}, TCP deviation max "
                       f"{c['tcp_deviation_mm']['max']:.4f} mm (limit {c['tcp_deviation_mm']['limit']:g}); "
                       f"{torque_text(c)}{messages_text(c, out / 'cosim' / 'report.json')}")
    _said_streams(s["can"], out)
    if job.target is None:
        click.echo("no robot program: the cell has no [controller] vendor (give --target krl or rapid)")
    else:
        click.echo(f"{job.target.upper()} program: "
                   + ", ".join(str(out / job.target / f) for f in s["program"]["files"]))
    _said_cell(the_cell)
    click.echo(f"wrote {len(written)} files under {out}")
