"""Loading a cell: its file read and validated (:func:`fiberpost.cell.read_cell`), then its URDF checked against
it (limits, and forward kinematics against the analytic model, :func:`fiberpost.kinematics.check_urdf`)."""

from __future__ import annotations

import math
from pathlib import Path

from .cell import Cell, CellProblems, _Problems, read_cell
from .errors import CellError
from .kinematics import check_urdf


def load_cell(path: str | Path, check_kinematics: bool = True, allow_to_fill: bool = False,
              collect: bool = False) -> Cell:
    """Parse and validate a cell file; raise :class:`CellError` naming the file, key and problem.

    With ``check_kinematics`` the cell's axis limits are checked against the
    URDF's, and the URDF is loaded with pinocchio and its forward kinematics
    compared with the analytic model on a few configurations. A file with
    lines marked ``# TO FILL`` (by ``fiberpost cell new``) is refused unless
    ``allow_to_fill`` (as ``fiberpost cell check`` loads it). With ``collect``
    every table, key and axis is checked on its own, and
    :class:`~fiberpost.cell.CellProblems` lists every problem found; without
    it, the first one is raised.
    """
    cell = read_cell(path, allow_to_fill=allow_to_fill, collect=collect)
    if check_kinematics:
        path = Path(path)
        found = _Problems(collect)
        with found.step():
            _check_urdf_limits(path, cell, found)
        with found.step():
            problem = check_urdf(cell)
            if problem:
                raise CellError(f"{path}: {problem}")
        if found.problems:
            raise CellProblems(found.problems)
    return cell


def _check_urdf_limits(path: Path, cell: Cell, found: _Problems | None = None) -> None:
    """The cell's axis limits inside the URDF's ``<limit lower upper velocity>`` of their joints, within the
    URDF's own rounding (0.01 degree, 0.01 deg/s); the URDF must be XML. Collecting, every axis on its own.
    ``path``: the cell file, as its errors name it."""
    found = found or _Problems(False)
    import xml.etree.ElementTree as ET

    def fail(key: str, problem: str) -> CellError:
        return CellError(f"{path}: {key}: {problem}")

    try:
        root = ET.parse(cell.urdf).getroot()
    except ET.ParseError as exc:
        raise fail("[robot] urdf", f"{cell.urdf.name} is not XML: {exc}") from None
    joints = {j.get("name"): j for j in root.iter("joint")}

    def number(name: str, attribute: str, text: str | None) -> float | None:
        if text is None:
            return None
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise fail("[robot] urdf", f"{cell.urdf.name}: joint {name!r} <limit {attribute}={text!r}> is not a "
                                       "number")
        return value

    for name, limit in zip(cell.joints, cell.limits):
        with found.step():
            joint = joints.get(name)
            bound = joint.find("limit") if joint is not None else None
            if bound is None or joint.get("type") == "continuous":
                continue
            key = f"[limits] {limit.name}"
            for side, mine, urdf, wider in (("min", limit.min, bound.get("lower"), lambda a, b: a < b),
                                            ("max", limit.max, bound.get("upper"), lambda a, b: a > b)):
                value = number(name, "lower" if side == "min" else "upper", urdf)
                if value is None:
                    continue
                theirs = math.degrees(value)
                if wider(math.degrees(mine), theirs + (-URDF_ROUNDING if side == "min" else URDF_ROUNDING)):
                    raise fail(f"{key}.{side}", f"{math.degrees(mine):g} deg is outside joint {name!r}'s URDF limit "
                                                f"{side} {theirs:.4f} deg ({urdf} rad in {cell.urdf.name})")
            velocity = bound.get("velocity")
            speed = number(name, "velocity", velocity)
            if speed is not None and speed > 0:
                theirs = math.degrees(speed)
                if math.degrees(limit.velocity) > theirs + URDF_ROUNDING:
                    raise fail(f"{key}.velocity", f"{math.degrees(limit.velocity):g} deg/s is above joint {name!r}'s "
                                                  f"URDF velocity {theirs:.4f} deg/s ({velocity} rad/s in "
                                                  f"{cell.urdf.name})")


URDF_ROUNDING = 0.01
"""deg and deg/s: how far a cell's limit may stand beyond its URDF's (the URDF's own rounding)."""
