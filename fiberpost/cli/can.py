"""``fiberpost can`` and ``fiberpost can-check``: a drive's CANopen stream, written, sent or read back."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click

from .common import _Command, _OutPath, _budgeted, _checked, _consumer, _inputs, _said_cell


@click.command(cls=_Command)
@click.argument("trajectory", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("-o", "--out", "out", type=_OutPath(dir_okay=False, path_type=Path), default=None,
              help="The stream file: .log (candump), .asc or .blf, chosen by suffix.")
@click.option("--send", "send", default=None, metavar="INTERFACE:CHANNEL",
              help="Drive the positioner over CANopen on this python-can bus instead (for example "
                   "socketcan:can0): every SDO confirmed, heartbeat and statusword watched, the course started by "
                   "the trigger frame.")
@click.option("--trigger", "trigger", default=None, metavar="CANID#HEXDATA",
              help="With --send: the frame that starts the course (candump syntax, for example 1F0#01), the "
                   "robot's sync output on the bus; default the cell's [drive] start_trigger.")
@click.option("--trigger-timeout", type=float, default=None, metavar="S",
              help="With --send: seconds to wait for the trigger, the drive enabled at the start; default 60.")
@click.option("--axis", default=None, metavar="AXIS",
              help="The axis whose drive the stream drives (E1, E2, T1); default the cell's one drive.")
@click.option("--node-id", type=int, default=None, help="CANopen node id; default the cell's [drive] node_id.")
@click.option("--cycle-ms", type=float, default=None, help="SYNC cycle in ms; default the cell's [drive] cycle_ms.")
@click.option("--start-time", default=None, metavar="TIME",
              help="The time of the file's first frame: seconds since 1970 or an ISO date and time (UTC unless "
                   "given); default 2026-01-01T00:00:00Z, so that files are the same from run to run.")
@_consumer
@_budgeted
def can(trajectory: Path, cell_spec: str, out: Path | None, send: str | None, trigger: str | None,
        trigger_timeout: float | None, axis: str | None, node_id: int | None, cycle_ms: float | None,
        start_time: str | None, task_spec: str | None, link: bool) -> None:
    """Write (or --send) the CANopen stream that drives the positioner (E1), or --axis, along TRAJECTORY.

    The trajectory is checked as `fiberpost check` checks it first; the stream
    is checked against the cell before it is written or sent, and a written
    file again as read back, before it gets its name.
    """
    from ..canbus.check import check_stream
    from ..canbus.files import START_TIME, parse_start_time, read_stream, write_stream
    from ..canbus.drift import stream_records
    from ..canbus.sender import check_frames, parse_trigger, send_to_drive
    from ..canbus.stream import build_stream, cell_frames, check_trigger_id, settings_for, stream_courses
    from ..errors import FiberpostError as Error
    from ..output import write_beside

    if (out is None) == (send is None):
        raise click.UsageError("give either -o FILE or --send INTERFACE:CHANNEL")
    if send is not None and ":" not in send:
        raise click.BadParameter(f"expected INTERFACE:CHANNEL, got {send!r}", param_hint="--send")
    if send is None and (trigger is not None or trigger_timeout is not None):
        raise click.UsageError("--trigger and --trigger-timeout go with --send")
    if send is not None and start_time is not None:
        raise click.UsageError("--start-time goes with -o FILE (a stream sent live runs on the bus's clock)")
    trigger_timeout = 60.0 if trigger_timeout is None else trigger_timeout
    if not (math.isfinite(trigger_timeout) and trigger_timeout > 0):
        raise Error(f"--trigger-timeout {trigger_timeout:g}: must be a positive number of seconds")
    start_trigger = None if trigger is None else parse_trigger(trigger)
    the_cell, traj, _ = _checked(trajectory, cell_spec, task_spec, link, "no stream written or sent")
    settings = settings_for(the_cell, node_id, cycle_ms, axis)
    interlocks = cell_frames(the_cell, settings)
    if start_trigger is not None:
        check_trigger_id(start_trigger.can_id, settings, f"--trigger {trigger}")
    start_trigger = start_trigger or interlocks["start_trigger"]
    if start_trigger is not None:
        check_frames(settings, start_trigger, interlocks["running_frame"], interlocks["ready_frame"])
    warned: list[str] = []
    records = stream_records(the_cell, settings, [("the course", traj)], "the stream, nothing written or sent",
                             refuse=send is not None or the_cell.driver(settings.axis) == "canopen",
                             warn=warned.append)
    frames, _ = build_stream(traj, settings)
    problems = check_stream(frames, settings, traj)
    if problems:
        raise Error("the stream would break the cell's limits, nothing written or sent: " + "; ".join(problems))
    budget, slip = records["drift_budget"], records["quick_stop_slip"]
    summary = (f"{the_cell.name}: node {settings.node_id}, {settings.cycle * 1000:g} ms cycle, {len(frames)} frames, "
               f"{traj.duration:.3f} s course; drift budget {budget['drift_mm']:.4f} mm drift + "
               f"{budget['latency_mm']:.4f} mm trigger latency = {budget['total_mm']:.4f} mm of "
               f"{budget['limit_mm']:g} mm; quick stop slip up to {slip['slip_mm']:.4f} mm")
    if send is not None:
        interface, channel = send.split(":", 1)
        if start_trigger is None:
            raise Error("--send needs the start trigger, the frame the robot's sync output puts on the bus: "
                        "give --trigger CANID#HEXDATA (for example 1F0#01) or [drive] start_trigger in the cell")
        click.echo(f"{summary}; sending on {interface}:{channel}")
        result = send_to_drive(frames, settings, interface, channel, start_trigger, trigger_timeout,
                               report=click.echo, courses=stream_courses(traj, settings),
                               running=interlocks["running_frame"], ready=interlocks["ready_frame"])
        click.echo(f"sent {result.cycles} cycles after the trigger; node {settings.node_id} ends at "
                   f"{settings.position_text(result.position)}, statusword "
                   f"0x{result.statusword:04X}")
        return
    from ..canbus.files import check_suffix

    check_suffix(out)

    def read_back(path: Path, name: str) -> None:
        problems = check_stream(read_stream(path), settings, traj)
        if problems:
            raise Error(f"{out} would not read back as written, nothing written: " + "; ".join(problems))

    start = START_TIME if start_time is None else parse_start_time(start_time)
    write_beside(out.parent, {out.name: lambda path: write_stream(path, frames, start)}, verify=read_back,
                 inputs=_inputs(the_cell, trajectory, task_spec), record=True)
    click.echo(f"{summary}; checked before writing and as read back")
    _said_cell(the_cell)
    click.echo(f"wrote {out}")
    for line in warned:
        click.echo(f"warning: {line}", err=True)


@click.command("can-check", cls=_Command)
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("--trajectory", "traj_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also compare the set points with this trajectory (within one increment).")
@click.option("--axis", default=None, metavar="AXIS",
              help="The axis whose drive the stream drives (E1, E2, T1); default the cell's one drive, or, with "
                   "several, the drive whose node id the stream addresses.")
@click.option("--node-id", type=int, default=None, help="CANopen node id; default the cell's [drive] node_id.")
@click.option("--cycle-ms", type=float, default=None, help="SYNC cycle in ms; default the cell's [drive] cycle_ms.")
@_budgeted
def can_check(file: Path, cell_spec: str, traj_path: Path | None, axis: str | None, node_id: int | None,
              cycle_ms: float | None) -> None:
    """Read a CAN stream back with python-can and check it against the cell (the limits of the axis its drive
    moves); exit 1 listing every problem."""
    from ..canbus.check import check_stream, stream_axis
    from ..canbus.files import read_stream
    from ..canbus.stream import settings_for
    from ..cellload import load_cell
    from ..resources import resolve_cell
    from ..trajectory import read_trajectory_csv

    the_cell = load_cell(resolve_cell(cell_spec))
    frames = read_stream(file)
    if axis is None and len(the_cell.drives) > 1:
        axis = stream_axis(the_cell, frames, file)
    settings = settings_for(the_cell, node_id, cycle_ms, axis)
    traj = None if traj_path is None else read_trajectory_csv(traj_path, the_cell.axes)
    problems = check_stream(frames, settings, traj)
    which = "" if len(the_cell.drives) <= 1 else f" ({settings.axis})"
    click.echo(f"{file}: {len(frames)} frames, node {settings.node_id}{which}, {settings.cycle * 1000:g} ms cycle")
    if problems:
        for line in problems:
            click.echo(f"problem: {line}", err=True)
        click.echo(f"error: {len(problems)} problem(s)", err=True)
        sys.exit(1)
    click.echo("check passed")
