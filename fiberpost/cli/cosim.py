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
    """Co-simulate every axis with a drive along TRAJECTORY; exit 1 when a TCP deviation is over the limit.

    The trajectory is checked as `fiberpost check` checks it first. Writes OUT/cosim.csv, OUT/cosim.png
    and OUT/report.json (a cell with drives per axis: OUT/E1.csv, OUT/E1.png, ... per axis, one
    report.json).
    """
    from ..cellload import load_cell
    from ..cosim.run import cosimulate_drives, drives_files, drives_report, messages_text, torque_text
    from ..output import refuse_output, write_folder
    from ..resources import resolve_cell

    inputs = _inputs(load_cell(resolve_cell(cell_spec)), trajectory, task_spec, fmu_path)
    refuse_output(out, inputs, force)
    the_cell, traj, _ = _checked(trajectory, cell_spec, task_spec, link, "nothing co-simulated")
    results = cosimulate_drives(the_cell, traj, _cosim_options(fmu_path, input_name, output_name, torque_name))
    written = write_folder(out, drives_files(the_cell, results), "cosim", force, inputs)
    combined = drives_report(the_cell, results)
    for axis, result in results.items():
        report = result.report
        dev = report["tcp_deviation_mm"]
        unit, scale = ("mm", "following_error_mm") if "following_error_mm" in report else ("deg", "following_error_deg")
        label = the_cell.name if "axes" not in combined else f"{the_cell.name} {axis}"
        click.echo(f"{label}: {report['fmu']}, {report['duration_s']:.3f} s at {report['cycle_ms']:g} ms; "
                   f"following error max {report[scale]['max']:.5f} {unit}, rms "
                   f"{report[scale]['rms']:.5f} {unit}; TCP deviation max {dev['max']:.4f} mm "
                   f"(limit {dev['limit']:g} mm); {torque_text(report)}{messages_text(report, out / 'report.json')}")
    _said_cell(the_cell)
    click.echo("wrote " + ", ".join(str(p) for p in written))
    if not combined["passed"]:
        click.echo("error: " + "; ".join(combined["failures"]), err=True)
        sys.exit(1)
