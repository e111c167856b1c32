"""``fiberpost ply``: every course of a ply planned and linked, one program for the ply and a CAN stream per drive."""

from __future__ import annotations

from pathlib import Path

import click

from .common import (_checked_steps, _Command, _OutPath, _budgeted, _can_option, _clearance, _force, _inputs,
                     _placing, _replay_warnings, _said_cell, _said_streams, _scale_text, _speed_scale, _step_option,
                     _track_step, _with_clearance)


@click.command(cls=_Command)
@click.argument("cell")
@click.argument("ply_path", metavar="PLY")
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--jobs", type=click.IntRange(min=1), default=None, metavar="N",
              help="Courses planned at once on this machine; default: every core.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Plan on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786) instead.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--target", type=click.Choice(["krl", "rapid"]), default=None,
              help="Program language; default: the cell's [controller] vendor.")
@click.option("--name", default=None, help="Program name; default: the cell's [controller] program.")
@click.option("--no-collision", is_flag=True, help="Plan and link without the collision check.")
@_step_option
@_track_step
@_can_option
@_clearance()
@_placing
@_speed_scale
@_force
@_budgeted
def ply(cell: str, ply_path: str, out: Path, jobs: int | None, scheduler: str | None, quiet: bool,
        target: str | None, name: str | None, no_collision: bool, step: float | None, track_step: float | None,
        can: bool, clearance: float | None,
        place: str | None, normals: str | None, speed_scale: float, force: bool) -> None:
    """Plan every course of a PLY (a folder of course files, or a CSV with a course column) and link them.

    Writes OUT/courses/ (each course's trajectory.csv), OUT/links/ (the linking
    moves: retract, transfer, approach), OUT/krl/ or OUT/rapid/ (one program for
    the ply: a main calling a part per course), OUT/can/ (a CAN stream for the
    whole ply per drive streamed, as `run` writes a course's: every axis on its
    own drive, with --can every axis with a drive table; OUT/can/ply.log for a
    cell whose one drive is the positioner's E1, OUT/can/E1.log, OUT/can/T1.log
    otherwise) and OUT/summary.json; all checked before anything is written.
    The output is the same whatever --jobs or --scheduler.
    """
    _checked_steps(step, track_step)
    import dataclasses

    from ..progress import ProgressBar
    from ..cellload import load_cell
    from ..placement import course_placement, prepare_course
    from ..planning.planner import PlanOptions
    from ..ply import plan_ply, ply_files, read_ply, write_ply
    from ..canbus.stream import check_program_drives
    from ..ply.job import ply_streams
    from ..post import PostOptions, check_names, post_ply
    from ..resources import resolve_cell

    from ..output import refuse_output

    the_cell = _with_clearance(load_cell(resolve_cell(cell)), clearance)
    if can and not the_cell.drives:
        raise click.BadParameter(f"{the_cell.path} has no [drive] table for the stream's settings", param_hint="--can")
    if target is not None or "vendor" in the_cell.controller:
        check_program_drives(the_cell)
    check_names(the_cell, target, PostOptions(name))
    inputs = _inputs(the_cell, ply_path)
    refuse_output(out, inputs, force)
    the_ply = read_ply(Path(ply_path), the_cell.path_tolerance / 10.0)
    placement = course_placement(the_cell, place)
    the_ply = dataclasses.replace(the_ply, courses=tuple(prepare_course(the_cell, c, placement, normals)
                                                         for c in the_ply.courses))
    progress = None if quiet else ProgressBar(f"planning {len(the_ply)} courses and their links").count
    result = plan_ply(the_cell, the_ply, PlanOptions(step_deg=step, track_step_mm=track_step, collision=not no_collision,
                                                           speed_scale=speed_scale), jobs,
                      scheduler, progress)
    files = ply_files(the_cell, result)
    chosen = None
    if target is not None or "vendor" in the_cell.controller:
        chosen, programs = post_ply(the_cell, [c.trajectory for c in result.courses], list(result.links), target,
                                    PostOptions(name, collision=not no_collision, speed_scale=speed_scale),
                                    tasks=[the_ply.courses[c.index] for c in result.courses])
        files[chosen] = programs
    stream_warnings: list[str] = []
    streams, can_record = ply_streams(the_cell, result, can, stream_warnings.append)
    summary = dict(result.summary, program=None if chosen is None else {"target": chosen, "files": sorted(files[chosen])},
                   can=can_record)
    written = write_ply(out, files, summary, streams, force, inputs)
    _replay_warnings(the_cell)
    s = summary
    click.echo(f"{'course':>6}  {'name':<20} {'time s':>8} {'knots':>5}  {'link in s':>9} {'bound s':>8} {'ratio':>6}")
    for row in s["per_course"]:
        link = s["links"][row["index"] - 2] if row["index"] > 1 else None
        tail = ("        -" if link is None else
                f"{link['time_s']:9.3f} {link['bound_s']:8.3f} {link['ratio'] if link['ratio'] is not None else 0:6.2f}")
        click.echo(f"{row['index']:>6}  {row['name'][:20]:<20} {row['course_time_s']:8.3f} {row['knots']:>5}  {tail}")
    ratio = s["linking_time_s"] / s["linking_bound_s"] if s["linking_bound_s"] else float("nan")
    click.echo(f"ply {s['ply']}: {s['courses']} courses, {s['ply_time_s']:.3f} s ({s['lay_up_time_s']:.3f} s laying, "
               f"{s['linking_time_s']:.3f} s linking, {ratio:.2f} times its lower bound){_scale_text(speed_scale)}")
    wall = result.timing_s
    click.echo(f"planned in {wall['total']:.1f} s wall: courses {wall['courses']:.1f} s, variants "
               f"{wall['variants']:.1f} s, links {wall['links']:.1f} s")
    _said_streams(s["can"], out)
    for line in s["warnings"] + stream_warnings:
        click.echo(f"warning: {line}", err=True)
    _said_cell(the_cell)
    click.echo(f"wrote {len(written)} files under {out}")
