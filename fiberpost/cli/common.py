"""What the commands share: the one-line failure of every command, the cell and course loading, the option
decorators and parameter types, the trajectory check that comes before a program, a co-simulation or a stream."""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path

import click

from ..errors import FiberpostError


def _fail(message: str, status: int = 1) -> None:
    click.echo(f"error: {message}", err=True)
    sys.exit(status)


class _Command(click.Command):
    """Every failure as one line on stderr: ``error: ...``, exit status 1.

    FiberpostError (bad input, an impossible request) and operating-system errors (no space, read-only,
    permission, not a folder) name what failed; anything else is an internal error, reported as such (with
    ``fiberpost --debug`` the traceback is shown instead). Usage errors stay click's (exit status 2).
    """

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except FiberpostError as exc:
            _fail(str(exc))
        except OSError as exc:
            from ..output import os_error_text

            _fail(os_error_text(exc))
        except MemoryError:
            _fail("out of memory although the work fitted its estimate (please report); lower --max-memory to "
                  "be refused earlier")
        except KeyboardInterrupt:
            _fail("interrupted; nothing written", 130)
        except Exception as exc:  # the guard: no traceback reaches the user
            if ctx.find_root().params.get("debug"):
                raise
            _fail(f"internal error: {type(exc).__name__}: {exc} (please report; fiberpost --debug shows the "
                  "traceback)")


def _read(cell_spec: str, task_spec: str | None):
    """The cell and its course as written (TASK, or the cell's default task)."""
    from ..cellload import load_cell
    from ..errors import TaskError
    from ..resources import resolve_cell
    from ..task import read_task

    cell = load_cell(resolve_cell(cell_spec))
    if task_spec is None:
        if cell.default_task is None:
            raise TaskError(f"{cell.path}: no TASK given and the cell has no [planning] default_task")
        return cell, read_task(cell.default_task, cell.path_tolerance / 10.0)
    return cell, read_task(Path(task_spec), cell.path_tolerance / 10.0)


def _load(cell_spec: str, task_spec: str | None, place: str | None = None, normals: str | None = None):
    """The cell and its course, placed by --place (else the cell's [part] cam_frame) and, with
    --normals part, oriented by the part's surface."""
    from ..placement import course_placement, prepare_course

    cell, task = _read(cell_spec, task_spec)
    return cell, prepare_course(cell, task, course_placement(cell, place), normals)


def _load_laid(trajectory: Path, cell_spec: str, task_spec: str | None, place: str | None = None,
               normals: str | None = None):
    """The cell and the course TRAJECTORY lays, placed as the trajectory was planned: by --place when given,
    else as recorded beside it (report.json, or a ply's or run's summary.json one folder up: the placement and
    whether the normals came from the part), else as ``_load`` places it; and the line saying which."""
    from ..placement import course_placement, prepare_course, recorded_placement

    cell, task = _read(cell_spec, task_spec)
    found = None if place is not None else recorded_placement(trajectory)
    if found is None:
        placement = course_placement(cell, place)
        said = "none (as written)" if placement is None else placement.text()
    else:
        where, placement, recorded_normals = found
        normals = normals or (None if recorded_normals == "course" else recorded_normals)
        said = (f"as recorded in {where}: " + ("none (as written)" if placement is None else placement.text()))
    if normals is not None:
        said += ", normals from the part"
    return cell, prepare_course(cell, task, placement, normals), f"placement: {said}"


def _placing(fn):
    """--place and --normals: where the course lies on the part."""
    fn = click.option("--normals", type=click.Choice(["part"]), default=None,
                      help="Take a position-only course's normals from the cell's part surface (after the "
                           "placement); a frame more than 5 mm from it is an error.")(fn)
    return click.option("--place", default=None, metavar="X,Y,Z,A,B,C",
                        help="Place the course: where the CAM's coordinate system sits in the workpiece frame "
                             "(mm, Z-Y-X Euler deg); replaces the cell's [part] cam_frame.")(fn)


def _off_surface(cell, task) -> None:
    """A ``warning:`` line when the course lies off the part's surface."""
    from ..placement import off_surface_warning, part_distance

    line = off_surface_warning(part_distance(cell, task))
    if line is not None:
        click.echo(f"warning: {task.name}: {line}", err=True)


def _inputs(cell, *paths) -> tuple:
    """What the command reads: the cell's files and the other paths given (None where not given)."""
    from ..cell import cell_inputs

    return (*cell_inputs(cell), *(Path(p) for p in paths if p is not None))


def _said_cell(cell) -> None:
    """The one line that says which cell file was used."""
    click.echo(f"cell: {Path(cell.path).resolve()}")


class _OutPath(click.Path):
    """An output path: refused when empty (click would turn "" into the current folder)."""

    def convert(self, value, param, ctx):
        if isinstance(value, str) and not value.strip():
            self.fail("the output path is empty", param, ctx)
        return super().convert(value, param, ctx)


class _Megabytes(click.ParamType):
    """A positive, finite number of MiB (inf, nan, zero and negative numbers refused)."""

    name = "MB"

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number of MiB", param, ctx)
        if not (math.isfinite(number) and number > 0):
            self.fail(f"{value!r} is not a positive, finite number of MiB", param, ctx)
        if number * 2**20 >= 2**63:
            self.fail(f"{value!r} MiB is more memory than a process can address", param, ctx)
        return number


class _SpeedScale(click.ParamType):
    """A speed scale F, 0 < F <= 1 (zero, negative, above 1, inf and nan refused)."""

    name = "F"

    def convert(self, value, param, ctx):
        from ..trajectory import speed_scale_problem

        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        problem = speed_scale_problem(number)
        if problem is not None:
            self.fail(problem, param, ctx)
        return number


def _speed_scale(fn):
    return click.option("--speed-scale", type=_SpeedScale(), default=1.0, metavar="F",
                        help="Re-time the planned trajectory uniformly, every knot time divided by F (0 < F <= 1; "
                             "default 1, full speed): the same path slower, for commissioning a positioner on its "
                             "own drive (programs and CAN stream from the one trajectory), instead of the "
                             "controller's override.")(fn)


def _step_option(fn):
    return click.option("--step", type=float, default=None, metavar="DEG",
                        help="Positioner (E1) sampling step in degrees; default: the cell's [planning] "
                             "step_deg.")(fn)


def _track_step(fn):
    return click.option("--track-step", "track_step", type=float, default=None, metavar="MM",
                        help="Track (T1) sampling step in mm, on a cell with a [track]; default: its "
                             "[track] step_mm (10).")(fn)


def _checked_steps(step: float | None, track_step: float | None) -> None:
    """--step and --track-step must be positive numbers."""
    if step is not None and not (math.isfinite(step) and step > 0):
        raise click.BadParameter(f"must be a positive number of degrees, got {step}", param_hint="--step")
    if track_step is not None and not (math.isfinite(track_step) and track_step > 0):
        raise click.BadParameter(f"must be a positive number of mm, got {track_step}", param_hint="--track-step")


def _scale_text(factor: float) -> str:
    """What the summary lines add at a speed scale below 1."""
    return "" if factor == 1 else f"; speed scale {factor:g} (commissioning)"


def _budgeted(fn):
    """Adds --max-memory to a command and runs it inside that memory budget (fiberpost.memory)."""

    @functools.wraps(fn)
    def run(*args, max_memory: float | None = None, **kwargs):
        from ..memory import budget

        with budget(None if max_memory is None else int(max_memory * 2**20)):
            return fn(*args, **kwargs)

    return click.option("--max-memory", type=_Megabytes(), default=None, metavar="MB",
                        help="Memory budget of the process in MiB; default: half of this machine's memory. Work "
                             "that would need more is refused before it starts.")(run)


def _force(fn):
    return click.option("--force", is_flag=True,
                        help="Write into OUT even when it holds files fiberpost did not write (beside them, "
                             "never over one).")(fn)


def _can_option(fn):
    """--can: the CAN streams of the axes the controller drives too (`run`, `ply`)."""
    return click.option("--can", "can", is_flag=True,
                        help="Write the CAN stream of every axis with a drive table ([drive], [drive.T1]), also of "
                             "those the controller drives ([positioner] drive, [track] drive = \"controller\"); "
                             "an axis on its own CANopen drive always gets its stream.")(fn)


def _said_streams(record: dict | None, out: Path) -> None:
    """A line per CAN stream written (`run`, `ply`): its drive, node, frames and drift budget; its file when the
    cell has a stream per drive. ``record``: summary.json's ``can``."""
    if record is None:
        return
    for what, stream in record.get("axes", {"positioner": record}).items():
        budget = stream.get("drift_budget")
        click.echo(f"CAN stream for the {what} drive (node {stream['node_id']}): {stream['frames']} frames, "
                   "checked" + ("" if budget is None else
                                f"; drift budget {budget['total_mm']:.4f} mm of {budget['limit_mm']:g} mm "
                                f"({budget['clock_ppm']:g} ppm, {budget['trigger_latency_ms']:g} ms trigger "
                                f"latency{'' if budget['within'] else ', beyond it: see the warning'})")
                   + ("" if "axes" not in record else f": {out / stream['file']}"))


def _fmu_options(fn):
    """--fmu, --input, --output and --torque-output: the drive FMU and its mapping (`cosim`, `run`)."""
    fn = click.option("--torque-output", "torque_name", default=None, metavar="NAME",
                      help="The FMU's motor-torque output (N m), checked against [drive] max_motor_torque_nm; "
                           "default: its output named torque, if any (else saturation is not checked, and the "
                           "report says so).")(fn)
    fn = click.option("--output", "output_name", default="position", show_default=True,
                      help="The FMU's actual-position output (rad; Real, Float64 or Float32).")(fn)
    fn = click.option("--input", "input_name", default="position_setpoint", show_default=True,
                      help="The FMU's position set-point input (rad; Real, Float64 or Float32).")(fn)
    return click.option("--fmu", "fmu_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
                        help="A co-simulation FMU (FMI 2 or 3) of your drive; default: fiberpost's axis model.")(fn)


def _cosim_options(fmu_path: Path | None, input_name: str, output_name: str, torque_name: str | None):
    from ..cosim.run import CosimOptions

    return CosimOptions(fmu=fmu_path, input=input_name, output=output_name, torque=torque_name,
                        feedforward="velocity_feedforward" if fmu_path is None else None)


def _consumer(fn):
    """--task and --link: what a trajectory is checked against before anything is made of it."""
    fn = click.option("--link", is_flag=True,
                      help="TRAJECTORY is a linking move (fiberpost ply's links/): checked without a task.")(fn)
    return click.option("--task", "task_spec", default=None,
                        help="The course TRAJECTORY lays; default: the cell's default task.")(fn)


def _checked(trajectory: Path, cell_spec: str, task_spec: str | None, link: bool, what: str):
    """The cell and the trajectory, after every check of ``fiberpost check`` passed on it (ranges, velocities,
    accelerations, TCP speed, the task rule, collisions); else one error naming the first violation."""
    import dataclasses

    from ..cellload import load_cell
    from ..check import check_trajectory
    from ..resources import resolve_cell
    from ..trajectory import read_trajectory_csv

    if link:
        if task_spec is not None:
            raise click.BadParameter("a linking move has no task", param_hint="--task")
        cell, task = load_cell(resolve_cell(cell_spec)), None
        checked_cell = dataclasses.replace(cell, layup_speed=None)
    else:
        cell, task, _ = _load_laid(trajectory, cell_spec, task_spec)
        checked_cell = cell
    traj = read_trajectory_csv(trajectory, cell.axes)
    result = check_trajectory(traj, checked_cell, task)
    if not result.ok:
        about_task = any("task" in v for v in result.violations)
        hint = (" (give the course it lays with --task, or --link for a linking move)"
                if about_task and not (link or task_spec) else "")
        raise FiberpostError(f"{trajectory} fails its check against {cell.name}"
                             f"{'' if task is None else ' / ' + task.name}, {what}: {result.violations[0]}"
                             + (f" (and {len(result.violations) - 1} more)" if len(result.violations) > 1 else "")
                             + hint)
    return cell, traj, task


def _quiet(fn):
    return click.option("--quiet", is_flag=True, help="No progress on stderr.")(fn)


def _bar(quiet: bool, label: str):
    """A progress bar on stderr, or None with --quiet."""
    from ..progress import ProgressBar

    return None if quiet else ProgressBar(label)


def _clearance(option: str = "--clearance"):
    return click.option(option, "clearance", type=float, default=None, metavar="MM",
                        help="Least distance in mm between the bodies the collision check compares; default: the "
                             "cell's [collision] clearance_mm (10).")


def _with_clearance(cell, clearance: float | None):
    """The cell with its [collision] clearance_mm replaced, when --clearance is given."""
    import dataclasses

    if clearance is None:
        return cell
    if not (math.isfinite(clearance) and clearance >= 0):
        raise click.BadParameter(f"must be a non-negative number of mm, got {clearance}", param_hint="--clearance")
    return dataclasses.replace(cell, collision={**cell.collision, "clearance_mm": clearance})


def _replay_warnings(cell) -> None:
    """``warning:`` lines for what replay.html cannot draw as the cell gives it."""
    from ..replay import replay_warnings

    for line in replay_warnings(cell):
        click.echo(f"warning: {line}", err=True)
