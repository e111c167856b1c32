"""``fiberpost cells``, ``fiberpost cell new`` and ``fiberpost cell check``: the bundled cells, a new cell file for
your own robot, what a cell file holds."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import FiberpostError
from .common import _Command, _OutPath


@click.command(cls=_Command)
def cells() -> None:
    """List the bundled cells, one line each."""
    from ..cellload import load_cell
    from ..resources import bundled_cells

    for path in bundled_cells():
        cell = load_cell(path, check_kinematics=False)
        task = cell.default_task.name if cell.default_task else "-"
        click.echo(f"{cell.name:<16} {cell.robot_dof}+1 axes  task {task:<14} {cell.description}")


@click.group()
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
    from ..cellfile import new_cell
    from ..cellload import load_cell
    from ..errors import CellError
    from ..output import write_beside
    from ..resources import resolve_cell

    if out.exists() and not force:
        raise FiberpostError(f"{out} exists; give --force to replace it")
    if out.suffix != ".toml":
        raise click.BadParameter(f"the cell file must end in .toml, got {out.name!r}", param_hint="-o")
    like_path = None if like is None else resolve_cell(like)
    for given, what in ((robot, "the robot file"), (like_path, "the --like cell")):
        if given is not None and given.exists() and given.resolve() == out.absolute().resolve():
            raise FiberpostError(f"{out}: is {what}, an input of this command; give another -o")
    from ..cellfile import parse_xacro_arg
    from ..kinematics.derive import figure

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
    from ..cellfile import check_cell
    from ..resources import resolve_cell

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
