"""The command line: parse, call the library, print. Every behaviour lives in importable functions.

One module per command (``cell`` holds the ``cell`` group and ``cells``, ``can`` also ``can-check``), the
shared options and loading in :mod:`fiberpost.cli.common`; each imports the library lazily, inside its
command, so that ``fiberpost --help`` stays quick.
"""

from __future__ import annotations

import click

from . import can, cell, check, cosim, diagnose, plan, ply, post, run, task, view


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


def _terminated(signum, frame) -> None:
    """SIGTERM ends the command like an interrupt: the outputs being built are cleaned up, none is half
    written."""
    raise KeyboardInterrupt


for _command in (cell.cells, cell.cell, task.task_command, plan.plan, check.check, post.post, run.run, ply.ply,
                 cosim.cosim, can.can, can.can_check, diagnose.diagnose, view.view):
    main.add_command(_command)
