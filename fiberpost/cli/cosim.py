"""``fiberpost cosim``: the positioner axis co-simulated along a trajectory."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .common import (_Command, _OutPath, _budgeted, _checked, _consumer, _cosim_options, _fmu_options, _force,
                     _inputs, _said_cell)


@click.command(cls=_Command)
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
    from ..cellload import load_cell
    from ..cosim.run import cosim_files, cosimulate, messages_text, torque_text
    from ..output import refuse_output, write_folder
    from ..resources import resolve_cell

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
