"""The servo drives of a cell's redundant axes: the [drive] or [drive.<axis>] tables, and who drives each axis.

A cell with one drive, the positioner's E1, gives it as ``[drive]`` (or
``[drive.E1]``); a cell with drives on other axes gives each its own table
``[drive.E1]``, ``[drive.E2]``, ``[drive.T1]``. A rotary axis's drive turns it
through a gearbox (``gear_ratio``: motor revolutions per axis revolution;
``load_inertia_kgm2`` about the axis); a linear axis's (a track's T1) moves it
through a screw, a belt or a rack and pinion (``lead_mm``: mm of travel per
motor revolution; ``load_mass_kg`` the moving mass). Inside, both become the
load-side figures of one servo model (:meth:`Drive.gear`): for a linear axis
the "gear" is motor radians per metre, 2 pi / lead, and the "inertia" is the
mass, so the same axis model runs in metres and newtons.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import CellError
from .units import is_linear

if TYPE_CHECKING:
    from .cell import Cell

COMMON_KEYS = frozenset({
    "node_id", "cycle_ms", "encoder_counts", "motor_inertia_kgm2", "max_motor_torque_nm", "max_tcp_deviation_mm",
    "position_gain", "speed_bandwidth", "speed_integral_time", "viscous_friction", "coulomb_friction",
    "rpdo_cob_id", "start_trigger", "clock_ppm", "trigger_latency_ms", "running_frame", "ready_frame",
})
ROTARY_KEYS = COMMON_KEYS | {"gear_ratio", "load_inertia_kgm2"}
"""The keys of a rotary axis's drive (the positioner's E1, E2): the seed's [drive] table."""
LINEAR_KEYS = COMMON_KEYS | {"lead_mm", "load_mass_kg"}
"""The keys of a linear axis's drive (the track's T1): ``lead_mm`` and ``load_mass_kg`` in place of
``gear_ratio`` and ``load_inertia_kgm2``; ``viscous_friction`` in N s/m and ``coulomb_friction`` in N."""
_INSTEAD = {("gear_ratio", True): "lead_mm (mm of travel per motor revolution)",
            ("load_inertia_kgm2", True): "load_mass_kg (the mass the axis moves)",
            ("lead_mm", False): "gear_ratio (motor revolutions per axis revolution)",
            ("load_mass_kg", False): "load_inertia_kgm2 (the inertia about the axis)"}
DRIVERS = ("controller", "canopen")
"""Who drives an axis: the robot controller (an external axis of its programs) or the axis's own servo drive
over CANopen (its set points come from the CAN stream)."""
_AXIS_NAME = re.compile(r"[A-Z]+\d+")


@dataclass(frozen=True)
class Drive:
    """The servo drive of one redundant axis.

    ``axis``: E1, E2 or T1; ``table``: its keys as the cell file gives them;
    ``where``: how messages name the table (``[drive]`` or ``[drive.T1]``);
    ``linear``: a linear axis (``lead_mm``, ``load_mass_kg``). Who drives the
    axis is the cell's (:meth:`fiberpost.cell.Cell.driver`): on CANopen the axis
    takes its set points from the CAN stream, else the controller drives it and
    the table serves the co-simulation, ``can`` and ``run --can``.
    """

    axis: str
    table: dict[str, Any] = field(default_factory=dict)
    where: str = "[drive]"
    linear: bool = False

    def get(self, key: str, default: Any = None) -> Any:
        return self.table.get(key, default)

    def number(self, path: Path | str, key: str, purpose: str) -> float:
        """A positive number of the table; FiberpostError naming the file, table and key otherwise."""
        from .errors import FiberpostError

        value = self.table.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise FiberpostError(f"{path}: {self.where} {key} must be a positive number for {purpose}, "
                                 f"got {value!r}")
        return float(value)

    def gear(self, path: Path | str, purpose: str) -> float:
        """Motor radians per load radian (rotary: ``gear_ratio``) or per load metre (linear: 2 pi / lead)."""
        if self.linear:
            return 2 * math.pi / (self.number(path, "lead_mm", purpose) / 1000.0)
        return self.number(path, "gear_ratio", purpose)

    def load(self, path: Path | str, purpose: str) -> float:
        """The load on the axis side: inertia (kg m^2) of a rotary axis, mass (kg) of a linear one."""
        return self.number(path, "load_mass_kg" if self.linear else "load_inertia_kgm2", purpose)

    def increments_per_unit(self, path: Path | str, purpose: str) -> float:
        """Encoder increments per radian (rotary: counts x gear_ratio / 2 pi) or per metre (linear: counts /
        lead)."""
        counts = self.number(path, "encoder_counts", purpose)
        if self.linear:
            return counts / (self.number(path, "lead_mm", purpose) / 1000.0)
        return counts * self.number(path, "gear_ratio", purpose) / (2 * math.pi)


def _fail(path: Path, key: str, problem: str) -> CellError:
    return CellError(f"{path}: {key}: {problem}")


def drive_tables(path: Path, data: dict[str, Any], redundant: list[str]) -> dict[str, tuple[dict[str, Any], str]]:
    """The drive tables of a cell file: axis -> (table, how messages name it), in the cell's axis order.

    ``[drive]`` with keys is the positioner's E1 drive; ``[drive.<axis>]`` tables give the drives of the
    redundant axes named; the two forms do not mix, and every axis named must be one of the cell's
    ``redundant`` axes."""
    raw = data.get("drive")
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise _fail(path, "[drive]", "must be a table")
    per_axis = {k: v for k, v in raw.items() if isinstance(v, dict)}
    flat = {k: v for k, v in raw.items() if not isinstance(v, dict)}
    if per_axis and flat:
        raise _fail(path, "[drive]", f"gives both drive keys ({', '.join(sorted(flat)[:3])}) and per-axis tables "
                    f"([drive.{sorted(per_axis)[0]}]): give the one drive of the positioner's E1 as [drive], or "
                    "every drive as [drive.<axis>]")
    if not per_axis:
        return {"E1": (dict(raw), "[drive]")}
    for name in per_axis:
        if name not in redundant:
            what = "no redundant axis" if _AXIS_NAME.fullmatch(name) else "not an axis name"
            raise _fail(path, f"[drive.{name}]", f"{name!r} is {what} of the cell (its redundant axes: "
                        f"{', '.join(redundant)}); a drive table is [drive.<axis>] for one of them")
    return {axis: (dict(per_axis[axis]), f"[drive.{axis}]") for axis in redundant if axis in per_axis}


def parse_drives(path: Path, data: dict[str, Any], redundant: list[str],
                 drivers: dict[str, str]) -> tuple[Drive, ...]:
    """Every drive of the cell (:func:`drive_tables`), its keys checked against its axis's kind (rotary or
    linear), each axis that ``drivers`` (axis -> "controller" | "canopen") puts on CANopen with a table, the
    node ids and RPDO1 identifiers distinct (every drive is a node of the one bus). CellError naming the
    file, the table and key, and the cause."""
    tables = drive_tables(path, data, redundant)
    out = []
    for axis, (table, where) in tables.items():
        linear = is_linear(axis)
        allowed = LINEAR_KEYS if linear else ROTARY_KEYS
        for key in sorted(table):
            if key in allowed:
                continue
            instead = _INSTEAD.get((key, linear))
            if instead is not None:
                kind = "a linear axis (a track)" if linear else "a rotary axis"
                raise _fail(path, f"{where} {key}", f"{axis} is {kind}: give {instead} in place of {key}")
            raise _fail(path, where, f"unknown key {key!r} (known: {', '.join(sorted(allowed))})")
        out.append(Drive(axis, table, where, linear))
    for axis, driver in drivers.items():
        if driver == "canopen" and axis not in tables:
            owner = "[track] drive" if is_linear(axis) else "[positioner] drive"
            wanted = "lead_mm" if is_linear(axis) else "gear_ratio"
            alone = " ([drive] alone is the positioner's E1 drive)" if axis != "E1" and "drive" in data else ""
            raise _fail(path, owner, f"is \"canopen\" and the cell has no drive table for {axis} "
                        f"([drive.{axis}] with node_id, cycle_ms, encoder_counts, {wanted}, ...){alone}: give the "
                        "drive, or drive = \"controller\"")
    _distinct(path, out)
    return tuple(out)


def node_number(value: Any) -> int | None:
    """A node_id as written, as the whole number it is; None for anything else (reported where it is used)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return int(value) if value == int(value) else None


def _distinct(path: Path, drives: list[Drive]) -> None:
    """No two drives with one node id, nor one RPDO1 identifier (0x200 + node unless rpdo_cob_id)."""
    def rpdo(d: Drive) -> int | None:
        node, cob = node_number(d.get("node_id")), d.get("rpdo_cob_id")
        return cob if isinstance(cob, int) and not isinstance(cob, bool) else (None if node is None else 0x200 + node)

    clash = _first_clash(drives, lambda d: node_number(d.get("node_id")))
    if clash is not None:
        node, first, d = clash
        raise _fail(path, f"{d.where} node_id", f"{node} is also {first.where} node_id: every drive "
                    "is a node of its own on the bus (give each a distinct node id, 1..127)")
    clash = _first_clash(drives, rpdo)
    if clash is not None:
        cob, first, d = clash
        raise _fail(path, f"{d.where} rpdo_cob_id", f"0x{cob:03X} is also the RPDO1 of {first.where}: "
                    "every drive needs an RPDO1 identifier of its own on the bus")


def _first_clash(drives: list[Drive], key) -> tuple[int, Drive, Drive] | None:
    """The first drive whose ``key`` (None: not checked) an earlier one has: (key, the earlier, the drive)."""
    seen: dict[int, Drive] = {}
    for d in drives:
        k = key(d)
        if k is None:
            continue
        if k in seen:
            return k, seen[k], d
        seen[k] = d
    return None


def drive_for(cell: "Cell", axis: str | None = None) -> Drive:
    """The drive of ``axis``; None: the positioner's E1 drive when the cell gives it one, else the cell's only
    drive (a cell with several: FiberpostError asking for the axis). A cell without any gets an empty [drive]
    of E1, whose keys each consumer then reports missing, as before drives per axis."""
    from .errors import FiberpostError

    if axis is None:
        if not cell.drives:
            return Drive("E1")
        if len(cell.drives) == 1:
            return cell.drives[0]
        raise FiberpostError(f"{cell.path}: the cell has drives for {', '.join(d.axis for d in cell.drives)}: "
                             "name the axis (--axis)")
    drive = cell.drive_of(axis)
    if drive is None:
        known = ", ".join(d.axis for d in cell.drives) or "none"
        what = "no axis of the cell" if axis not in cell.axes[cell.robot_dof:] else "given no drive table"
        raise FiberpostError(f"{cell.path}: {axis} is {what} ([drive.{axis}]); the cell's drives: {known}")
    return drive


def stream_file(drives: tuple[Drive, ...], axis: str, one: str = "positioner.log") -> str:
    """The CAN stream's file name in a can/ folder: ``one`` for a cell whose one drive is the positioner's E1
    (as before drives per axis: ``run``'s positioner.log, ``ply``'s ply.log), ``<axis>.log`` (E1.log, T1.log)
    otherwise, the same in both."""
    return one if positioner_only(drives) else f"{axis}.log"


def drives_record(drives: tuple[Drive, ...], records: dict[str, dict]) -> dict:
    """summary.json's record of the drives (its ``can``, ``cosim``): the one record of a cell whose one drive
    is the positioner's E1, ``{"axes": {axis: record}}`` otherwise."""
    return records["E1"] if positioner_only(drives) else {"axes": records}


def positioner_only(drives: tuple[Drive, ...]) -> bool:
    """Whether the cell's one drive is the positioner's E1: its co-simulation and its CAN stream keep the
    one-drive files (cosim.csv, can/positioner.log); with other drives every output is per axis."""
    return [d.axis for d in drives] == ["E1"]
