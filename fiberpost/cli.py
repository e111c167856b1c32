"""The command line: parse, call the library, print. Every behaviour lives in importable functions."""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time
from pathlib import Path

import click

from .errors import FiberpostError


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
            from .output import os_error_text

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


def _terminated(signum, frame) -> None:
    """SIGTERM ends the command like an interrupt: the outputs being built are cleaned up, none is half
    written."""
    raise KeyboardInterrupt


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="fiberpost")
@click.option("--debug", is_flag=True, help="Show the traceback of an internal error.")
def main(debug: bool) -> None:
    """fiberpost: time-optimal motion of robot and positioner for fiber-placement cells."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    if not debug:
        _quiet_numpy()


_NUMPY_WARNINGS = (r"(invalid value|divide by zero|overflow|underflow) encountered|All-NaN (slice|axis) "
                   r"encountered|Mean of empty slice|Degrees of freedom <= 0")


def _quiet_numpy() -> None:
    """numpy's floating-point warnings off: a NaN or infinity they would announce is refused where the results
    are checked (every printed value, set point, FMU output and JSON value must be finite), as one error line;
    --debug shows them."""
    import warnings

    import numpy as np

    np.seterr(all="ignore")
    warnings.filterwarnings("ignore", message=_NUMPY_WARNINGS, category=RuntimeWarning)


@main.command(cls=_Command)
def cells() -> None:
    """List the bundled cells, one line each."""
    from .cellload import load_cell
    from .resources import bundled_cells

    for path in bundled_cells():
        cell = load_cell(path, check_kinematics=False)
        task = cell.default_task.name if cell.default_task else "-"
        click.echo(f"{cell.name:<16} {cell.robot_dof}+1 axes  task {task:<14} {cell.description}")


def _read(cell_spec: str, task_spec: str | None):
    """The cell and its course as written (TASK, or the cell's default task)."""
    from .cellload import load_cell
    from .errors import TaskError
    from .resources import resolve_cell
    from .task import read_task

    cell = load_cell(resolve_cell(cell_spec))
    if task_spec is None:
        if cell.default_task is None:
            raise TaskError(f"{cell.path}: no TASK given and the cell has no [planning] default_task")
        return cell, read_task(cell.default_task, cell.path_tolerance / 10.0)
    return cell, read_task(Path(task_spec), cell.path_tolerance / 10.0)


def _load(cell_spec: str, task_spec: str | None, place: str | None = None, normals: str | None = None):
    """The cell and its course, placed by --place (else the cell's [part] cam_frame) and, with
    --normals part, oriented by the part's surface."""
    from .placement import course_placement, prepare_course

    cell, task = _read(cell_spec, task_spec)
    return cell, prepare_course(cell, task, course_placement(cell, place), normals)


def _load_laid(trajectory: Path, cell_spec: str, task_spec: str | None, place: str | None = None,
               normals: str | None = None):
    """The cell and the course TRAJECTORY lays, placed as the trajectory was planned: by --place when given,
    else as recorded beside it (report.json, or a ply's or run's summary.json one folder up: the placement and
    whether the normals came from the part), else as ``_load`` places it; and the line saying which."""
    from .placement import course_placement, prepare_course, recorded_placement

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
    from .placement import off_surface_warning, part_distance

    line = off_surface_warning(part_distance(cell, task))
    if line is not None:
        click.echo(f"warning: {task.name}: {line}", err=True)


def _inputs(cell, *paths) -> tuple:
    """What the command reads: the cell's files and the other paths given (None where not given)."""
    from .cell import cell_inputs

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
        from .trajectory import speed_scale_problem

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


def _scale_text(factor: float) -> str:
    """What the summary lines add at a speed scale below 1."""
    return "" if factor == 1 else f"; speed scale {factor:g} (commissioning)"


def _budgeted(fn):
    """Adds --max-memory to a command and runs it inside that memory budget (fiberpost.memory)."""

    @functools.wraps(fn)
    def run(*args, max_memory: float | None = None, **kwargs):
        from .memory import budget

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
    """--can: the positioner's CAN stream for a cell whose controller drives it (`run`, `ply`)."""
    return click.option("--can", "can", is_flag=True,
                        help="Write the positioner's CAN stream although the controller drives it ([positioner] "
                             "drive = \"controller\"); needs the cell's [drive]. A CANopen positioner always gets "
                             "it.")(fn)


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
    from .cosim.run import CosimOptions

    return CosimOptions(fmu=fmu_path, input=input_name, output=output_name, torque=torque_name,
                        feedforward="velocity_feedforward" if fmu_path is None else None)


def _consumer(fn):
    """--task and --link: what a trajectory is checked against before anything is made of it."""
    fn = click.option("--link", is_flag=True,
                      help="TRAJECTORY is a linking move (fiberpost ply's links/): checked without a task.")(fn)
    return click.option("--task", "task_spec", default=None,
                        help="The course TRAJECTORY lays; default: the cell's default task.")(fn)


def _program_problems(cell, task, traj, folder: Path, name: str | None) -> list[str]:
    """The tow ends and heater commands as a program's triggers give them
    (:func:`fiberpost.post.program_process_problems`): a KRL program (NAME.src) or a RAPID one (NAME.mod)."""
    from .post import program_process_problems
    from .post.names import program_names
    from .textfile import read_text

    if task.tows is None and cell.heater is None:
        raise FiberpostError(f"{task.path or task.name}: the course has no tows and the cell no [heater]: --program "
                             "checks a program's tow and heater triggers")
    if not folder.is_dir():
        raise FiberpostError(f"{folder}: program folder not found")
    files = {p.name: read_text(p, "program file", FiberpostError) for p in sorted(folder.iterdir())
             if p.is_file() and p.suffix.lower() in (".src", ".dat", ".mod")}
    target, suffix = ("rapid", ".mod") if any(n.lower().endswith(".mod") for n in files) else ("krl", ".src")
    program = program_names(cell, name, target, tows=task.tows is not None)["program"]
    if f"{program}{suffix}" not in files and f"{program}_1{suffix}" not in files:
        raise FiberpostError(f"{folder}: no {target.upper()} program {program}{suffix} (give --name)")
    return program_process_problems(cell, task, traj, files, target, program)


def _checked(trajectory: Path, cell_spec: str, task_spec: str | None, link: bool, what: str):
    """The cell and the trajectory, after every check of ``fiberpost check`` passed on it (ranges, velocities,
    accelerations, TCP speed, the task rule, collisions); else one error naming the first violation."""
    from .check import check_trajectory
    from .cellload import load_cell
    from .resources import resolve_cell
    from .trajectory import read_trajectory_csv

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
    from .progress import ProgressBar

    return None if quiet else ProgressBar(label)


def _clearance(option: str = "--clearance"):
    return click.option(option, "clearance", type=float, default=None, metavar="MM",
                        help="Least distance in mm between the bodies the collision check compares; default: the "
                             "cell's [collision] clearance_mm (10).")


def _with_clearance(cell, clearance: float | None):
    """The cell with its [collision] clearance_mm replaced, when --clearance is given."""
    if clearance is None:
        return cell
    if not (math.isfinite(clearance) and clearance >= 0):
        raise click.BadParameter(f"must be a non-negative number of mm, got {clearance}", param_hint="--clearance")
    return dataclasses.replace(cell, collision={**cell.collision, "clearance_mm": clearance})


@main.group()
def cell() -> None:
    """Start a cell file for your own robot, and check a cell file."""


@cell.command("new", cls=_Command)
@click.argument("robot", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "out", required=True, type=_OutPath(dir_okay=False, path_type=Path),
              help="The cell file to write (CELL.toml); a xacro's expanded URDF goes into CELL/ beside it.")
@click.option("--flange", default=None, metavar="LINK",
              help="The URDF link the tool is mounted on; default: tool0, else flange, else the chain's last link.")
@click.option("--package-path", "package_paths", multiple=True, metavar="DIR",
              type=click.Path(file_okay=False, path_type=Path),
              help="Where ROS packages are found for $(find pkg) and package:// (as ROS_PACKAGE_PATH); repeatable.")
@click.option("--xacro-arg", "xacro_args", multiple=True, metavar="NAME:=VALUE",
              help="A xacro argument, $(arg NAME) in the xacro (as xacro's own NAME:=VALUE); repeatable.")
@click.option("--like", default=None, metavar="CELL",
              help="Take everything but the robot from this cell (bundled name or file), so the result plans as is.")
@click.option("--force", is_flag=True, help="Replace CELL.toml if it exists.")
def cell_new(robot: Path, out: Path, flange: str | None, package_paths: tuple[Path, ...], xacro_args: tuple[str, ...],
             like: str | None, force: bool) -> None:
    """Write a cell file for the robot of ROBOT (.urdf or .xacro): the robot part derived and verified.

    The OPW parameters (lengths, offsets, signs) come from the URDF's joints and are checked against
    pinocchio's forward kinematics on random configurations (1e-6 m: the URDF's axes are taken as square within
    1e-6 rad and 1e-6 m, its printed rounding); joint ranges and velocities come from
    its <limit>s. Every other value is the kr210-mandrel cell's, marked TO FILL, unless --like gives a cell
    to take them from. A robot that is not of OPW form is refused, naming the condition that fails.
    """
    from .cellload import load_cell
    from .cellfile import new_cell
    from .errors import CellError
    from .output import write_beside
    from .resources import resolve_cell

    if out.exists() and not force:
        raise FiberpostError(f"{out} exists; give --force to replace it")
    if out.suffix != ".toml":
        raise click.BadParameter(f"the cell file must end in .toml, got {out.name!r}", param_hint="-o")
    like_path = None if like is None else resolve_cell(like)
    for given, what in ((robot, "the robot file"), (like_path, "the --like cell")):
        if given is not None and given.exists() and given.resolve() == out.absolute().resolve():
            raise FiberpostError(f"{out}: is {what}, an input of this command; give another -o")
    from .cellfile import parse_xacro_arg
    from .kinematics.derive import figure

    arguments = dict(parse_xacro_arg(a) for a in xacro_args)
    made = new_cell(robot, out, flange, tuple(package_paths), like_path, arguments)
    if made.urdf_text is not None:
        write_beside(out.parent / Path(made.urdf_name).parent, {Path(made.urdf_name).name: made.urdf_text},
                     inputs=(robot, like_path))

    def loads(path: Path, name: str) -> None:
        try:
            load_cell(path, allow_to_fill=True)
        except CellError as exc:
            raise CellError(f"the written cell would not load (please report): {exc}") from None

    write_beside(out.parent, {out.name: made.toml}, verify=loads)
    click.echo(f"{made.robot}: OPW robot, flange and URDF agree within {figure(max(made.fk_error_m, 1e-16))} m "
               f"(rotation {figure(max(made.fk_rotation, 1e-16))}) on 200 random configurations; the URDF's axes are "
               f"square within {figure(made.axes_off_rad)} rad and {figure(made.axes_off_m)} m (tolerance 1e-6)")
    if any(made.flange_rotation_deg):
        turn = ", ".join(f"{a:g}" for a in made.flange_rotation_deg)
        click.echo(f"the flange frame's Z is not along A6: [robot.opw] flange_rotation = [{turn}] deg turns the "
                   "model's flange onto it; [tool] tcp stays relative to the flange frame")
    for warning in made.warnings:
        click.echo(f"warning: {warning}", err=True)
    if made.urdf_name is not None:
        click.echo(f"wrote {out.parent / made.urdf_name} (the expanded xacro)")
    if like_path is not None:
        click.echo(f"cell: {like_path.resolve()} (--like)")
    click.echo(f"wrote {out}")
    if made.to_fill:
        click.echo(f"{len(made.to_fill)} line(s) marked TO FILL; fill them in, then: fiberpost cell check {out}")


@cell.command("check", cls=_Command)
@click.argument("cell_spec", metavar="CELL")
def cell_check(cell_spec: str) -> None:
    """Load CELL and say what it holds (chain, reach, limits, positioner, tool, bodies), or every problem found,
    and what is still marked TO FILL; exit 1 unless the cell is complete and loads."""
    from .cellfile import check_cell
    from .resources import resolve_cell

    found, marks, problems, warnings = check_cell(cell_spec)
    for line in found:
        click.echo(line)
    click.echo(f"cell: {resolve_cell(cell_spec).resolve()}")
    for line in warnings:
        click.echo(f"warning: {line}", err=True)
    for line in marks:
        click.echo(f"to fill: {line}", err=True)
    for line in problems:
        click.echo(f"problem: {line}", err=True)
    if marks or problems:
        what = [f"{len(problems)} problem(s)"] if problems else []
        what += [f"{len(marks)} line(s) to fill"] if marks else []
        click.echo(f"error: {', '.join(what)}", err=True)
        sys.exit(1)
    click.echo("cell check passed")


@main.command("task", cls=_Command)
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
    from .cellload import load_cell
    from .coursefile import describe_course_file, write_task_csv
    from .resources import resolve_cell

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


@main.command(cls=_Command)
@click.argument("cell")
@click.argument("task", required=False)
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--step", type=float, default=None, metavar="DEG",
              help="Positioner (E1) sampling step in degrees; default: the cell's [planning] step_deg.")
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
def plan(cell: str, task: str | None, out: Path, step: float | None,
         singularity_margin: float | None, no_collision: bool, clearance: float | None, no_smooth: bool,
         dt: float, place: str | None, normals: str | None, speed_scale: float, quiet: bool, force: bool) -> None:
    """Plan the time-optimal motion of CELL along TASK (default: the cell's task).

    CELL is a cell file or the name of a bundled cell. Writes OUT/dp.csv,
    OUT/trajectory.csv, OUT/samples.csv, OUT/profiles.png and OUT/report.json;
    nothing is written when planning fails.
    """
    from .output import refuse_output, write_folder
    from .planning.planner import PlanOptions, plan as run_plan
    from .report import plan_files

    t0 = time.perf_counter()
    if step is not None and not (math.isfinite(step) and step > 0):
        raise click.BadParameter(f"must be a positive number of degrees, got {step}", param_hint="--step")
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
        from .report import tows_line, tows_record

        click.echo(tows_line(tows_record(result)))
    base = ", ".join(f"{k.removesuffix('_s').replace('_', ' ')} "
                     f"{'infeasible' if v is None else f'{v:.3f} s'}" for k, v in result.baselines.items())
    click.echo(f"baselines: {base}")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))


@main.command(cls=_Command)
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
              metavar="DIR", help="A folder of the KRL program of TRAJECTORY (fiberpost post's): its tow triggers are "
                                  "read back and every tow end they give checked against the course.")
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
    is shorter than the head's shortest; with --program, as the program's triggers switch them.
    """
    from .cellload import load_cell
    from .check import check_link, check_trajectory
    from .resources import resolve_cell
    from .trajectory import read_trajectory_csv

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
            raise click.BadParameter("a program's tows are checked against the course it lays", param_hint="--program")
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


@main.command(cls=_Command)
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
    from .output import write_beside
    from .post import PostOptions, post_program, program_files

    the_cell, traj, the_task = _checked(trajectory, cell_spec, task_spec, link, "no program written")
    chosen, files = post_program(the_cell, traj, target, PostOptions(name, templates, inline_points, max_lines),
                                 task=the_task)
    read = [] if templates is None or not templates.is_dir() else sorted(templates.rglob("*"))
    written = write_beside(out, files, program_files(files), inputs=_inputs(the_cell, trajectory, task_spec, *read),
                           record=True)
    click.echo(f"{chosen.upper()} for {the_cell.name}: {traj.knots} points, {traj.duration:.3f} s; "
               "values, segment times and implied velocities checked")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))


@main.command(cls=_Command)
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
@_fmu_options
@_can_option
@_clearance()
@_placing
@_speed_scale
@_quiet
@_force
@_budgeted
def run(cell: str, task: str | None, out: Path, target: str | None, name: str | None,
        templates: Path | None, max_lines: int | None, fmu_path: Path | None, input_name: str, output_name: str,
        torque_name: str | None, can: bool, clearance: float | None, place: str | None, normals: str | None,
        speed_scale: float, quiet: bool, force: bool) -> None:
    """Plan CELL along TASK, write the robot program, co-simulate the positioner and write its CAN stream.

    Writes OUT/plan/ (everything `plan` writes), OUT/krl/ or OUT/rapid/, OUT/cosim/ (a cell
    with a [drive]), OUT/can/positioner.log (a positioner on its own CANopen drive, or
    --can) and OUT/summary.json; everything is computed and checked before anything is
    written.
    """
    from .job import run_job, write_job
    from .output import refuse_output
    from .planning.planner import PlanOptions
    from .post import PostOptions

    bar = None
    try:
        the_cell, the_task = _load(cell, task, place, normals)
        inputs = _inputs(the_cell, task, templates, fmu_path)
        refuse_output(out, inputs, force)
        the_cell = _with_clearance(the_cell, clearance)
        _off_surface(the_cell, the_task)
        bar = _bar(quiet, f"run {the_task.name}")
        job = run_job(the_cell, the_task, PlanOptions(speed_scale=speed_scale), target=target,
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
        from .report import tows_line

        click.echo(tows_line(s["tows"]))
    if job.cosim_report is not None:
        from .cosim.run import messages_text, torque_text

        c = job.cosim_report
        click.echo(f"positioner co-simulation passed ({c['fmu']}): following error max "
                   f"{c['following_error_deg']['max']:.5f} deg, TCP deviation max {c['tcp_deviation_mm']['max']:.4f} mm "
                   f"(limit {c['tcp_deviation_mm']['limit']:g}); {torque_text(c)}"
                   f"{messages_text(c, out / 'cosim' / 'report.json')}")
    if s["can"] is not None:
        budget = s["can"].get("drift_budget")
        click.echo(f"CAN stream for the positioner drive (node {s['can']['node_id']}): {s['can']['frames']} frames, "
                   "checked" + ("" if budget is None else
                                f"; drift budget {budget['total_mm']:.4f} mm of {budget['limit_mm']:g} mm "
                                f"({budget['clock_ppm']:g} ppm, {budget['trigger_latency_ms']:g} ms trigger latency"
                                f"{'' if budget['within'] else ', beyond it: see the warning'})"))
    if job.target is None:
        click.echo("no robot program: the cell has no [controller] vendor (give --target krl or rapid)")
    else:
        click.echo(f"{job.target.upper()} program: "
                   + ", ".join(str(out / job.target / f) for f in s["program"]["files"]))
    _said_cell(the_cell)
    click.echo(f"wrote {len(written)} files under {out}")


@main.command(cls=_Command)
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
@_can_option
@_clearance()
@_placing
@_speed_scale
@_force
@_budgeted
def ply(cell: str, ply_path: str, out: Path, jobs: int | None, scheduler: str | None, quiet: bool,
        target: str | None, name: str | None, no_collision: bool, can: bool, clearance: float | None,
        place: str | None, normals: str | None, speed_scale: float, force: bool) -> None:
    """Plan every course of a PLY (a folder of course files, or a CSV with a course column) and link them.

    Writes OUT/courses/ (each course's trajectory.csv), OUT/links/ (the linking
    moves: retract, transfer, approach), OUT/krl/ or OUT/rapid/ (one program for
    the ply: a main calling a part per course), OUT/can/ply.log (one CAN stream
    for the ply, when the cell has a [drive]) and OUT/summary.json; all checked
    before anything is written. The output is the same whatever --jobs or
    --scheduler.
    """
    from .progress import ProgressBar
    from .cellload import load_cell
    from .placement import course_placement, prepare_course
    from .planning.planner import PlanOptions
    from .ply import plan_ply, ply_files, read_ply, write_ply
    from .ply.job import ply_stream_record
    from .post import PostOptions, check_names, post_ply
    from .resources import resolve_cell

    from .output import refuse_output

    the_cell = _with_clearance(load_cell(resolve_cell(cell)), clearance)
    if can and not the_cell.drive:
        raise click.BadParameter(f"{the_cell.path} has no [drive] table for the stream's settings", param_hint="--can")
    check_names(the_cell, target, PostOptions(name))
    inputs = _inputs(the_cell, ply_path)
    refuse_output(out, inputs, force)
    the_ply = read_ply(Path(ply_path), the_cell.path_tolerance / 10.0)
    placement = course_placement(the_cell, place)
    the_ply = dataclasses.replace(the_ply, courses=tuple(prepare_course(the_cell, c, placement, normals)
                                                         for c in the_ply.courses))
    progress = None if quiet else ProgressBar(f"planning {len(the_ply)} courses and their links").count
    result = plan_ply(the_cell, the_ply, PlanOptions(collision=not no_collision, speed_scale=speed_scale), jobs,
                      scheduler, progress)
    files = ply_files(the_cell, result)
    chosen = None
    if target is not None or "vendor" in the_cell.controller:
        chosen, programs = post_ply(the_cell, [c.trajectory for c in result.courses], list(result.links), target,
                                    PostOptions(name, collision=not no_collision, speed_scale=speed_scale),
                                    tasks=[the_ply.courses[c.index] for c in result.courses])
        files[chosen] = programs
    stream_warnings: list[str] = []
    stream, stream_record = None, {}
    if can or the_cell.positioner_drive == "canopen":
        stream, stream_record = ply_stream_record(the_cell, result, stream_warnings.append)
    summary = dict(result.summary, program=None if chosen is None else {"target": chosen, "files": sorted(files[chosen])},
                   can=None if stream is None else {"file": "can/ply.log", "frames": len(stream), **stream_record})
    written = write_ply(out, files, summary, stream, force, inputs)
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
    for line in s["warnings"] + stream_warnings:
        click.echo(f"warning: {line}", err=True)
    _said_cell(the_cell)
    click.echo(f"wrote {len(written)} files under {out}")


@main.command(cls=_Command)
@click.argument("trajectory", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@_fmu_options
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@_consumer
@_force
@_budgeted
def cosim(trajectory: Path, cell_spec: str, fmu_path: Path | None, input_name: str, output_name: str,
          torque_name: str | None, out: Path, task_spec: str | None, link: bool, force: bool) -> None:
    """Co-simulate the positioner axis along TRAJECTORY; exit 1 when the TCP deviation is over the limit.

    The trajectory is checked as `fiberpost check` checks it first. Writes OUT/cosim.csv, OUT/cosim.png
    and OUT/report.json.
    """
    from .cellload import load_cell
    from .cosim.run import cosim_files, cosimulate, messages_text, torque_text
    from .output import refuse_output, write_folder
    from .resources import resolve_cell

    inputs = _inputs(load_cell(resolve_cell(cell_spec)), trajectory, task_spec, fmu_path)
    refuse_output(out, inputs, force)
    the_cell, traj, _ = _checked(trajectory, cell_spec, task_spec, link, "nothing co-simulated")
    result = cosimulate(the_cell, traj, _cosim_options(fmu_path, input_name, output_name, torque_name))
    written = write_folder(out, cosim_files(the_cell, result), "cosim", force, inputs)
    report = result.report
    dev = report["tcp_deviation_mm"]
    click.echo(f"{the_cell.name}: {report['fmu']}, {report['duration_s']:.3f} s at {report['cycle_ms']:g} ms; "
               f"following error max {report['following_error_deg']['max']:.5f} deg, rms "
               f"{report['following_error_deg']['rms']:.5f} deg; TCP deviation max {dev['max']:.4f} mm "
               f"(limit {dev['limit']:g} mm); {torque_text(report)}{messages_text(report, out / 'report.json')}")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))
    if not result.ok:
        click.echo("error: " + "; ".join(report["failures"]), err=True)
        sys.exit(1)


@main.command(cls=_Command)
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
@click.option("--node-id", type=int, default=None, help="CANopen node id; default the cell's [drive] node_id.")
@click.option("--cycle-ms", type=float, default=None, help="SYNC cycle in ms; default the cell's [drive] cycle_ms.")
@click.option("--start-time", default=None, metavar="TIME",
              help="The time of the file's first frame: seconds since 1970 or an ISO date and time (UTC unless "
                   "given); default 2026-01-01T00:00:00Z, so that files are the same from run to run.")
@_consumer
@_budgeted
def can(trajectory: Path, cell_spec: str, out: Path | None, send: str | None, trigger: str | None,
        trigger_timeout: float | None, node_id: int | None, cycle_ms: float | None, start_time: str | None,
        task_spec: str | None, link: bool) -> None:
    """Write (or --send) the CANopen stream that drives the positioner (E1) along TRAJECTORY.

    The trajectory is checked as `fiberpost check` checks it first; the stream
    is checked against the cell before it is written or sent, and a written
    file again as read back, before it gets its name.
    """
    from .canbus.check import check_stream
    from .canbus.files import START_TIME, parse_start_time, read_stream, write_stream
    from .canbus.drift import stream_records
    from .canbus.sender import check_frames, parse_trigger, send_to_drive
    from .canbus.stream import build_stream, cell_frames, check_trigger_id, settings_for, stream_courses
    from .errors import FiberpostError as Error
    from .output import write_beside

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
    settings = settings_for(the_cell, node_id, cycle_ms)
    interlocks = cell_frames(the_cell, settings)
    if start_trigger is not None:
        check_trigger_id(start_trigger.can_id, settings, f"--trigger {trigger}")
    start_trigger = start_trigger or interlocks["start_trigger"]
    if start_trigger is not None:
        check_frames(settings, start_trigger, interlocks["running_frame"], interlocks["ready_frame"])
    warned: list[str] = []
    records = stream_records(the_cell, settings, [("the course", traj)], "the stream, nothing written or sent",
                             refuse=send is not None or the_cell.positioner_drive == "canopen",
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
                   f"{math.degrees(result.position / settings.increments_per_rad):.4f} deg of E1, statusword "
                   f"0x{result.statusword:04X}")
        return
    from .canbus.files import check_suffix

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


@main.command("can-check", cls=_Command)
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--cell", "cell_spec", required=True, help="Cell file or bundled cell name.")
@click.option("--trajectory", "traj_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also compare the set points with this trajectory (within one increment).")
@click.option("--node-id", type=int, default=None, help="CANopen node id; default the cell's [drive] node_id.")
@click.option("--cycle-ms", type=float, default=None, help="SYNC cycle in ms; default the cell's [drive] cycle_ms.")
@_budgeted
def can_check(file: Path, cell_spec: str, traj_path: Path | None, node_id: int | None,
              cycle_ms: float | None) -> None:
    """Read a CAN stream back with python-can and check it against the cell; exit 1 listing every problem."""
    from .canbus.check import check_stream
    from .canbus.files import read_stream
    from .canbus.stream import settings_for
    from .cellload import load_cell
    from .resources import resolve_cell
    from .trajectory import read_trajectory_csv

    the_cell = load_cell(resolve_cell(cell_spec))
    settings = settings_for(the_cell, node_id, cycle_ms)
    traj = None if traj_path is None else read_trajectory_csv(traj_path, the_cell.axes)
    frames = read_stream(file)
    problems = check_stream(frames, settings, traj)
    click.echo(f"{file}: {len(frames)} frames, node {settings.node_id}, {settings.cycle * 1000:g} ms cycle")
    if problems:
        for line in problems:
            click.echo(f"problem: {line}", err=True)
        click.echo(f"error: {len(problems)} problem(s)", err=True)
        sys.exit(1)
    click.echo("check passed")


@main.command(cls=_Command)
@click.argument("cell")
@click.argument("task", required=False)
@click.option("-o", "--out", "out", required=True, type=_OutPath(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--step", type=float, default=None, metavar="DEG",
              help="Positioner (E1) sampling step in degrees; default: the cell's [planning] step_deg.")
@click.option("--singularity-margin", type=float, default=None, metavar="DEG",
              help="Wrist and elbow singularity margin in degrees; 0 switches every singularity filter off.")
@click.option("--no-collision", is_flag=True, help="Skip the collision check of the nodes.")
@_clearance()
@_placing
@_quiet
@_force
@_budgeted
def diagnose(cell: str, task: str | None, out: Path, step: float | None, singularity_margin: float | None,
             no_collision: bool, clearance: float | None, place: str | None, normals: str | None, quiet: bool,
             force: bool) -> None:
    """Why task frames are (nearly) unreachable: per frame, admissible nodes by posture and the causes of the rest.

    Prints a table (FAIL marks frames without any admissible node) and writes
    OUT/diagnose.json and OUT/reachability.png.
    """
    from .diagnose import diagnose as run_diagnosis, reachability_png, table
    from .jsonfile import to_json
    from .output import refuse_output, write_folder

    if step is not None and not (math.isfinite(step) and step > 0):
        raise click.BadParameter(f"must be a positive number of degrees, got {step}", param_hint="--step")
    the_cell, the_task = _load(cell, task, place, normals)
    inputs = _inputs(the_cell, task)
    refuse_output(out, inputs, force)
    the_cell = _with_clearance(the_cell, clearance)
    _off_surface(the_cell, the_task)
    bar = _bar(quiet, f"diagnosing {the_task.name}")
    try:
        result = run_diagnosis(the_cell, the_task, None if step is None else math.radians(step),
                               None if singularity_margin is None else math.radians(singularity_margin),
                               collision=not no_collision, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    click.echo(table(result), nl=False)
    written = write_folder(out, {"diagnose.json": to_json({"summary": result.summary, "frames": result.frames},
                                                          "diagnose.json"),
                                "reachability.png": reachability_png(result)}, "diagnose", force, inputs)
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))


def _replay_warnings(cell) -> None:
    """``warning:`` lines for what replay.html cannot draw as the cell gives it."""
    from .replay import replay_warnings

    for line in replay_warnings(cell):
        click.echo(f"warning: {line}", err=True)


@main.command(cls=_Command)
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
    from .cellload import load_cell
    from .check import check_trajectory
    from .collision import scene_for
    from .output import write_beside
    from .replay import Piece, ReplayError, replay_html, smallest_clearance
    from .resources import resolve_cell
    from .trajectory import read_trajectory_csv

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


if __name__ == "__main__":
    main()
