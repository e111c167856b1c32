"""The cell: robot, positioner, tool, part and limits, parsed from a TOML file (mm/deg in, SI inside)."""

from __future__ import annotations

import math
import re
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from .drives import DRIVERS, ROTARY_KEYS, Drive, parse_drives
from .errors import CellError
from .geometry import frame
from .mesh import read_stl

_ROBOT_KEYS = {"urdf", "flange", "joints", "ik", "base", "opw", "planar", "package_paths", "payload_kg"}
_OPW_KEYS = {"a1", "a2", "b", "c1", "c2", "c3", "c4", "offsets", "signs", "flange_rotation"}
_TABLES: dict[str, set[str]] = {
    "robot": _ROBOT_KEYS,
    "positioner": {"base", "axis", "a", "d", "drive", "axes"},
    "track": {"direction", "origin", "step_mm", "drive"},
    "tool": {"tcp", "task_alignment", "mass_kg", "cog", "inertia_kgm2"},
    "part": {"mount", "cam_frame", "shape", "radius", "length", "mesh", "mesh_units"},
    "planning": {"step_deg", "default_task", "singularity_margin_deg", "shoulder_margin_mm"},
    "process": {"layup_speed_mm_s", "path_tolerance_mm", "orientation_tolerance_deg", "approach_mm", "link_lift_mm"},
    "controller": {"vendor", "program", "signals", "unit", "track_unit", "tow_outputs", "inputs", "external_axes",
                   "krl", "rapid"},
    "head": {"tows", "tow_width_mm", "cut_to_nip_mm", "add_to_nip_mm", "cut_delay_ms", "add_delay_ms",
             "cut_speed_max_mm_s", "cut_window_mm", "min_tow_mm", "lead_out_mm"},
    "heater": {"output", "at_layup_speed"},
    "drive": set(ROTARY_KEYS),      # [drive] or [drive.<axis>]: fiberpost.drives checks them
}
_TOP_KEYS = {"name", "description", "limits", "collision", *_TABLES}
_LIMIT_KEYS = {"min", "max", "velocity", "acceleration"}
USABLE = {"range": (0.01, "deg"), "velocity": (0.01, 1e5, "deg/s"), "acceleration": (0.01, 1e7, "deg/s^2")}
USABLE_LINEAR = {"range": (0.01, "mm"), "velocity": (0.01, 1e5, "mm/s"), "acceleration": (0.01, 1e7, "mm/s^2")}
"""The smallest and largest limits fiberpost plans with: a 1 degree move at the lowest takes 20 s; beyond the
largest no axis moves, and the timing's numbers would lose their meaning (``USABLE_LINEAR``: the same for a
linear axis, in mm)."""
DEFAULT_CLEARANCE_MM = 10.0
"""The collision clearance of a cell whose [collision] table gives no clearance_mm."""
MAX_REDUNDANT = 3
"""The most redundant axes a cell may have (positioner axes and track together): the search's grid is their
product (docs/planner.md)."""
TRACK_STEP_MM = 10.0
"""The track's grid step when [track] step_mm is not given."""
SIGNALS = ("feed", "cut", "compaction", "sync", "running")
"""The process outputs the programs switch ([controller] signals): sync, optional, goes on right before the
first timed block, so that a drive streamed on CAN (``can --send``) starts with the robot (on a cell with axes
on their own drives: by a trigger at the first timed point of every course, starting every drive's stream);
running, optional and only for a cell with an axis on its own drive, is held while the robot runs a
synchronized block (docs/programs.md)."""
INPUTS = ("positioner_ready",)
"""The interlock inputs the programs watch ([controller] inputs), only for a cell with an axis on its own drive:
positioner_ready, the drives' readiness (one input, or one per drive: ``{ E1 = 7, T1 = 8 }``), waited for before
every synchronized block and watched by an interrupt during it."""
CANOPEN_ONLY_SIGNALS = ("running",)
PROGRAM_LANGUAGES = ("krl", "rapid")
"""The program languages a cell may give names of its own for: [controller.krl] and [controller.rapid]."""
TARGET_KEYS = ("program", "signals", "inputs", "tow_outputs", "unit", "track_unit")
"""The keys of [controller.krl] and [controller.rapid]: the names of [controller] that the programs print,
given again in that language where they differ (unit and track_unit, RAPID's mechanical units, in
[controller.rapid] only)."""
EXTERNAL_AXES = 6
"""The external axes a program addresses: KRL E1..E6 (E6AXIS, $VEL_EXTAX[1..6]), RAPID eax_a..eax_f."""
_IK_SOLVERS = ("opw", "planar2r")
POSITIONER_DRIVES = DRIVERS
"""Who drives the positioner ([positioner] drive, its E1 and E2) or the track ([track] drive): the robot
controller (an external axis in the programs) or the axis's own servo drive over CANopen (the programs leave
it out; ``run`` writes its CAN stream)."""
MESH_UNITS = {"mm": 0.001, "m": 1.0}
"""Units an STL file may be written in (``mesh_units``); STL files carry none, so mm unless told."""


@dataclass(frozen=True)
class AxisLimit:
    """Range (rad), velocity (rad/s) and acceleration (rad/s^2) limits of one axis."""

    name: str
    min: float
    max: float
    velocity: float
    acceleration: float


@dataclass(frozen=True, eq=False)
class PositionerAxis:
    """One axis of the positioner: ``offset`` (4x4) from the frame before it (the positioner base for the
    first axis, the previous axis's turning frame for the next) to the axis's frame, about whose ``axis`` ("x",
    "y" or "z") it turns; the positioner's flange is the last axis's turning frame:
    pos(q) = offset_1 R(q_1) offset_2 R(q_2) ... (the seed's one axis: Trans(a, 0, d) R_axis(q_p))."""

    name: str
    axis: str
    offset: np.ndarray


@dataclass(frozen=True, eq=False)
class Track:
    """A linear axis carrying the robot base: the base stands at Trans(origin + T1 * direction) 0T_RB in the
    world (``direction`` a unit vector in the world, ``origin`` metres, ``step`` the grid step, metres)."""

    name: str
    direction: np.ndarray
    origin: np.ndarray
    step: float
    drive: str = "controller"


@dataclass(frozen=True)
class OpwParameters:
    """Ortho-parallel 6R parameters (Brandstoetter et al. 2014), metres and radians.

    The controller's axis value A and the OPW joint angle are related by
    theta = sign * A - offset (opw_kinematics convention). ``flange_rotation``:
    Z-Y-X Euler angles (rad) of the cell's flange frame in the model's flange
    frame (whose Z is along A6), flange = model flange * R(flange_rotation);
    zero unless the URDF's flange frame has X or Y along A6 (``cell new``).
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    offsets: tuple[float, ...]
    signs: tuple[float, ...]
    flange_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlanarParameters:
    """Link lengths (m) of a planar 2R arm turning about +Z."""

    l1: float
    l2: float


@dataclass(frozen=True)
class Part:
    """The workpiece on the positioner; a cylinder lies along workpiece X from 0 to length; a sphere (a dome
    on a table, its lower half standing for the table) is centred on the workpiece origin (length = radius).

    A mesh part (an STL file in the workpiece frame, ``mesh_scale`` metres per
    file unit) has as radius and length those of the smallest such cylinder
    around it: its largest distance from workpiece X and its largest x.
    """

    shape: str
    radius: float
    length: float
    mesh: Path | None = None
    mesh_scale: float = 0.001


@dataclass(frozen=True)
class Head:
    """The placement head's tows and cutter ([head], every length along the course, metres and seconds).

    A tow cut while the nip is at course position s goes on being laid to
    s + ``cut_to_nip``; a tow whose feed starts while the nip is at s reaches
    the nip at s + ``add_to_nip``. The knife and the feed act ``cut_delay`` /
    ``add_delay`` after their output switches, at a head speed over the part
    of at most ``cut_speed_max``, which the planner keeps over ``cut_window``
    before and after every actuation. ``min_tow``: the shortest tow the head
    lays (at least ``cut_to_nip``); ``lead_out``: the straight run past the
    course's last frame on which the head slows down after the last cuts.
    """

    tows: int
    tow_width: float
    cut_to_nip: float
    add_to_nip: float
    cut_delay: float
    add_delay: float
    cut_speed_max: float
    min_tow: float
    cut_window: float = 0.025
    lead_out: float = 0.05


@dataclass(frozen=True)
class Heater:
    """[heater]: the controller's analog output (KRL number, RAPID signal name) and the command at the lay-up
    speed over the part; the command follows the head's speed over the part in proportion."""

    output: int | str
    at_layup_speed: float


MAX_TOWS = 32
"""The most tows a head may have ([head] tows): a RAPID group output holds at most 32 bits."""


@dataclass(frozen=True, eq=False)
class Cell:
    """A robotic fiber-placement cell, every length in metres and angle in radians.

    Transforms are 4x4 arrays: ``robot_base`` world -> robot base (0T_RB),
    ``positioner_base`` world -> positioner base (0T_PB), ``part_mount``
    positioner flange -> workpiece (PFT_W), ``tcp`` flange -> TCP (RFT_T) and
    ``task_alignment`` TCP -> task frame (TT_TL), as in the paper's eq. (3)-(5).
    ``cam_frame``: where the CAM's coordinate system sits in the workpiece
    frame (CAM -> workpiece, the placement of every course read for the cell),
    None when the cell gives none (courses as written).
    """

    name: str
    description: str
    path: Path
    urdf: Path
    flange: str
    joints: tuple[str, ...]
    ik: str
    opw: OpwParameters | None
    planar: PlanarParameters | None
    robot_base: np.ndarray
    positioner_base: np.ndarray
    positioner_axis: str
    positioner_a: float
    positioner_d: float
    tcp: np.ndarray
    task_alignment: np.ndarray
    tool_mass: float
    tool_cog: np.ndarray
    part_mount: np.ndarray
    part: Part | None
    limits: tuple[AxisLimit, ...]
    step: float
    default_task: Path | None
    singularity_margin: float
    shoulder_margin: float
    layup_speed: float | None
    path_tolerance: float
    approach: float
    orientation_tolerance: float = math.radians(0.1)
    controller: dict[str, Any] = field(default_factory=dict)
    drive: dict[str, Any] = field(default_factory=dict)
    collision: dict[str, Any] = field(default_factory=dict)
    package_paths: tuple[Path, ...] = ()          # where package:// URIs of the URDF are found
    tool_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)   # kg m^2 about the centre of gravity
    cam_frame: np.ndarray | None = None
    payload: float | None = None                  # kg: the robot's rated payload, when the cell gives it
    head: Head | None = None                      # the tows and cutter ([head]); None: feed and cut per course
    heater: Heater | None = None
    positioner_drive: str = "controller"          # POSITIONER_DRIVES: who drives the positioner
    positioner_axes: tuple[PositionerAxis, ...] = ()   # E1 (, E2): every positioner axis, the first as above
    track: Track | None = None                    # T1: a linear track carrying the robot base ([track])
    axis_drives: tuple[Drive, ...] = ()           # the drives as parsed; ``drives`` gives them (E1's from ``drive``)
    link_lift_given: float | None = None          # [process] link_lift_mm (m); None: the default (``link_lift``)

    @property
    def clearance(self) -> float:
        """The collision clearance (m): [collision] clearance_mm, DEFAULT_CLEARANCE_MM when not given."""
        return float(self.collision.get("clearance_mm", DEFAULT_CLEARANCE_MM)) / 1000.0

    @property
    def link_lift(self) -> float:
        """How far (m) a link first lifts the head off the part along the tool axis, and sets it down on the
        next course: [process] link_lift_mm, by default twice the collision clearance (the roller clear of the
        part by the clearance with as much again to spare), never more than ``approach``; a link lifts
        ``approach`` (and 3 and 6 times it) only where this lift collides or is slow
        (:func:`~fiberpost.ply.links.plan_link`)."""
        given = 2.0 * self.clearance if self.link_lift_given is None else self.link_lift_given
        return min(given, self.approach)

    @property
    def axes(self) -> tuple[str, ...]:
        """Axis names in the cell's order: A1..An of the robot, the positioner's E1 (, E2), the track's T1."""
        return tuple(limit.name for limit in self.limits)

    @property
    def robot_dof(self) -> int:
        return len(self.joints)

    @property
    def redundant(self) -> tuple[str, ...]:
        """The redundant axes, in the cell's order: the positioner's E1 (, E2), then the track's T1."""
        return self.axes[self.robot_dof:]

    @property
    def multi_axis(self) -> bool:
        """More than the seed's one redundant axis (a second positioner axis or a track)."""
        return len(self.redundant) > 1

    @property
    def drives(self) -> tuple[Drive, ...]:
        """The servo drives of the redundant axes in the cell's order ([drive] or [drive.E1], [drive.E2],
        [drive.T1]); E1's table is ``drive`` (the seed's [drive], which every E1 consumer reads)."""
        e1 = next((d for d in self.axis_drives if d.axis == "E1"), None)
        first = (Drive("E1", self.drive, "[drive]" if e1 is None else e1.where),) if self.drive else ()
        return first + tuple(d for d in self.axis_drives if d.axis != "E1")

    def drive_of(self, axis: str) -> Drive | None:
        """The drive table of a redundant axis (E1, E2, T1), None when the cell gives it none."""
        return next((d for d in self.drives if d.axis == axis), None)

    def driver(self, axis: str) -> str:
        """Who drives a redundant axis: "canopen" (its own drive, the CAN stream: [positioner] drive for E1
        and E2, [track] drive for T1) or "controller"."""
        if self.track is not None and axis == self.track.name:
            return self.track.drive
        return self.positioner_drive

    def on_canopen(self, axis: str) -> bool:
        """Whether a redundant axis is on its own drive (its set points come from the CAN stream)."""
        return self.driver(axis) == "canopen"

    @property
    def external_axes(self) -> dict[str, int]:
        """The controller's external axis number (1..6) of every redundant axis the robot controller drives, in
        the cell's order: ``[controller] external_axes`` as checked, else 1, 2, ... in the cell's order; a
        positioner on its own drive (``"canopen"``) is none of them."""
        given = self.controller.get("external_axes")
        if given is not None:
            return dict(given)
        return {name: k + 1 for k, name in enumerate(a for a in self.redundant if not self.on_canopen(a))}

    def linear(self) -> np.ndarray:
        """Per axis, in the cell's order: True for a linear axis (the track: metres), False for a rotary one."""
        return np.array([self.track is not None and name == self.track.name for name in self.axes])

    def grid_steps(self, step: float | None = None, track_step: float | None = None) -> np.ndarray:
        """The search's grid step of every redundant axis (SI): the positioner's (``step`` rad, default the
        cell's) for E1 (, E2), the track's (``track_step`` m, default [track] step_mm) for T1."""
        step = self.step if step is None else step
        track = None if self.track is None else (self.track.step if track_step is None else track_step)
        return np.array([track if self.track is not None and name == self.track.name else step
                         for name in self.redundant])

    def limit_arrays(self) -> dict[str, np.ndarray]:
        """Per-axis arrays ``min``, ``max``, ``velocity``, ``acceleration`` in the axis order."""
        return {
            key: np.array([getattr(limit, key) for limit in self.limits])
            for key in ("min", "max", "velocity", "acceleration")
        }


class _Reader:
    """Typed access to the parsed TOML with errors that name the file and the key."""

    def __init__(self, path: Path, data: dict[str, Any]):
        self.path = path
        self.data = data

    def fail(self, key: str, problem: str) -> CellError:
        return CellError(f"{self.path}: {key}: {problem}")

    def table(self, name: str, required: bool = True) -> dict[str, Any]:
        value = self.data.get(name)
        if value is None:
            if required:
                raise self.fail(f"[{name}]", "missing table")
            return {}
        if not isinstance(value, dict):
            raise self.fail(f"[{name}]", "must be a table")
        return value

    def get(self, table: dict[str, Any], tname: str, key: str, default: Any = ...) -> Any:
        if key not in table:
            if default is ...:
                raise self.fail(self.name(tname, key), "missing key")
            return default
        return table[key]

    @staticmethod
    def name(tname: str, key: str) -> str:
        return f"[{tname}] {key}" if tname else key

    def number(self, table: dict[str, Any], tname: str, key: str, default: Any = ...,
               positive: bool = False, non_negative: bool = False) -> float:
        value = self.get(table, tname, key, default)
        if value is None:
            return None  # type: ignore[return-value]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(self.name(tname, key), f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(self.name(tname, key), f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.fail(self.name(tname, key), f"must be positive, got {value:g}")
        if non_negative and value < 0:
            raise self.fail(self.name(tname, key), f"must not be negative, got {value:g}")
        return value

    def string(self, table: dict[str, Any], tname: str, key: str, default: Any = ...) -> str:
        value = self.get(table, tname, key, default)
        if not isinstance(value, str) or not value:
            raise self.fail(self.name(tname, key), f"must be a non-empty string, got {value!r}")
        return value

    def vector(self, value: Any, key: str, n: int) -> np.ndarray:
        if (not isinstance(value, list) or len(value) != n
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise self.fail(key, f"must be a list of {n} numbers, got {value!r}")
        arr = np.array(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.fail(key, f"must be finite, got {value!r}")
        return arr

    def frame(self, table: dict[str, Any], tname: str, key: str, default: Any = ...) -> np.ndarray:
        value = self.get(table, tname, key, default)
        if value is None:
            return np.eye(4)
        name = self.name(tname, key)
        if not isinstance(value, dict) or set(value) - {"xyz", "abc"}:
            raise self.fail(name, "must be a frame { xyz = [x, y, z], abc = [A, B, C] } (mm, deg)")
        xyz = self.vector(value.get("xyz", [0, 0, 0]), f"{name}.xyz", 3)
        abc = self.vector(value.get("abc", [0, 0, 0]), f"{name}.abc", 3)
        return frame(xyz / 1000.0, np.radians(abc))

    def path_to(self, value: Any, key: str) -> Path:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a path, got {value!r}")
        return (self.path.parent / value).resolve()

    def mesh(self, table: dict[str, Any], tname: str) -> tuple[Path, float]:
        """A table's ``mesh`` (STL path, relative to the cell file) and ``mesh_units`` ("mm" or "m") as the
        path and metres per file unit."""
        path = self.path_to(self.get(table, tname, "mesh"), self.name(tname, "mesh"))
        units = table.get("mesh_units", "mm")
        if not isinstance(units, str) or units not in MESH_UNITS:
            raise self.fail(self.name(tname, "mesh_units"), f"unknown unit {units!r} (known: mm, m)")
        return path, MESH_UNITS[units]

    def known_keys(self, table: dict[str, Any], tname: str, allowed: set[str]) -> None:
        unknown = sorted(set(table) - allowed)
        if unknown:
            where = f"[{tname}]" if tname else "top level"
            raise self.fail(where, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(allowed))})")


def read_cell(path: str | Path, allow_to_fill: bool = False, collect: bool = False) -> Cell:
    """Parse and validate a cell file; raise :class:`CellError` naming the file, key and problem.

    The file alone: its URDF is not compared with the analytic model
    (:func:`fiberpost.cellload.load_cell` does that). A file with lines marked
    ``# TO FILL`` (by ``fiberpost cell new``) is refused unless
    ``allow_to_fill`` (as ``fiberpost cell check`` reads it). With ``collect``
    every table, key and axis is checked on its own, and :class:`CellProblems`
    lists every problem found; without it, the first one is raised.
    """
    path = Path(path)
    if not path.is_file():
        raise CellError(f"{path}: cell file not found")
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CellError(f"{path}: not valid TOML: {exc}") from None
    if not allow_to_fill and "TO FILL" in text:
        marks = to_fill(text)
        if marks:
            line, key = marks[0]
            raise CellError(f"{path} line {line}: {key} is still marked TO FILL ({len(marks)} line(s) to fill; "
                            f"`fiberpost cell check {path.name}` lists them)")
    r = _Reader(path, data)
    found = _Problems(collect)
    with found.step():
        r.known_keys(data, "", _TOP_KEYS)
    for tname, allowed in _TABLES.items():
        with found.step():
            if tname != "drive":      # [drive] and [drive.<axis>]: parse_drives checks their keys
                r.known_keys(r.table(tname, required=False), tname, allowed)

    name, description = None, ""
    with found.step():
        name = r.string(data, "", "name")
        description = r.get(data, "", "description", "")

    robot = None
    with found.step():
        robot = _parse_robot(r)

    positioner_axes = track = None
    with found.step():
        positioner_axes = _parse_positioner_axes(r, r.table("positioner"))
    with found.step():
        track = _parse_track(r)
    redundant = [a.name for a in positioner_axes or ()] + ([track.name] if track else [])
    with found.step():
        if len(redundant) > MAX_REDUNDANT:
            raise r.fail("[positioner] axes", f"{len(redundant)} redundant axes ({', '.join(redundant)}); fiberpost "
                         f"searches over at most {MAX_REDUNDANT} (the grid is their product)")

    tool, part_table, part = {}, {}, None
    with found.step():
        tool = r.table("tool", required=False)
        part_table = r.table("part", required=False)
        part = _parse_part(r, part_table)

    limits = None
    with found.step():
        dof = len(robot.joints) if robot else sum(1 for key in r.table("limits") if re.fullmatch(r"A\d+", key))
        limits = _parse_limits(r, dof, found, redundant or ["E1"], {track.name} if track else set())

    step = default_task = layup = None
    with found.step():
        planning = r.table("planning")
        step = r.number(planning, "planning", "step_deg", positive=True)
        for limit in limits or ():
            if limit.name.startswith("E") and math.radians(step) > limit.max - limit.min:
                raise r.fail("[planning] step_deg", f"{step:g} is larger than the {limit.name} range")
            if track is not None and limit.name == track.name and track.step > limit.max - limit.min:
                raise r.fail("[track] step_mm", f"{track.step * 1000:g} is larger than the {limit.name} range")
    with found.step():
        planning = data.get("planning") if isinstance(data.get("planning"), dict) else {}
        default_task = planning.get("default_task")
        default_task = r.path_to(default_task, "[planning] default_task") if default_task is not None else None
    with found.step():
        process = r.table("process", required=False)
        layup = r.number(process, "process", "layup_speed_mm_s", None, positive=True)

    values: dict[str, Any] = {}

    def more(**parts: Callable[[], Any]) -> None:
        """The other values, each parsed on its own (in collect mode a problem in one does not hide the next)."""
        for key, parse in parts.items():
            with found.step():
                values[key] = parse()

    pos = data.get("positioner") if isinstance(data.get("positioner"), dict) else {}
    planning = data.get("planning") if isinstance(data.get("planning"), dict) else {}
    process = data.get("process") if isinstance(data.get("process"), dict) else {}
    tool = tool if isinstance(tool, dict) else {}
    first = positioner_axes[0] if positioner_axes else None
    more(positioner_base=lambda: r.frame(pos, "positioner", "base"),
         positioner_a=lambda: float(first.offset[0, 3]) if first is not None else 0.0,
         positioner_d=lambda: float(first.offset[2, 3]) if first is not None else 0.0,
         tcp=lambda: r.frame(tool, "tool", "tcp", None),
         task_alignment=lambda: r.frame(tool, "tool", "task_alignment", None),
         tool_mass=lambda: r.number(tool, "tool", "mass_kg", 0.0, non_negative=True),
         tool_cog=lambda: r.vector(tool.get("cog", [0, 0, 0]), "[tool] cog", 3) / 1000.0,
         part_mount=lambda: r.frame(part_table, "part", "mount", None),
         cam_frame=lambda: (r.frame(part_table, "part", "cam_frame") if "cam_frame" in part_table else None),
         singularity_margin=lambda: math.radians(
             r.number(planning, "planning", "singularity_margin_deg", 0.0, non_negative=True)),
         shoulder_margin=lambda: r.number(planning, "planning", "shoulder_margin_mm", 0.0, non_negative=True) / 1000.0,
         path_tolerance=lambda: r.number(process, "process", "path_tolerance_mm", 0.1, positive=True) / 1000.0,
         approach=lambda: r.number(process, "process", "approach_mm", 0.0, non_negative=True) / 1000.0,
         link_lift_given=lambda: _parse_link_lift(r, process),
         orientation_tolerance=lambda: math.radians(
             r.number(process, "process", "orientation_tolerance_deg", 0.1, positive=True)),
         controller=lambda: _parse_controller(r, redundant),
         positioner_drive=lambda: _positioner_drive(r, pos),
         collision=lambda: _parse_collision(r),
         tool_inertia=lambda: _inertia(r, tool),
         head=lambda: _parse_head(r),
         heater=lambda: _parse_heater(r),
         payload=lambda: r.number(data.get("robot") if isinstance(data.get("robot"), dict) else {}, "robot",
                                  "payload_kg", None, positive=True))
    with found.step():
        drivers = {a.name: values.get("positioner_drive", "controller") for a in positioner_axes or ()}
        if track is not None:
            drivers[track.name] = track.drive
        values["axis_drives"] = parse_drives(path, data, redundant or ["E1"], drivers)
        e1 = next((d for d in values["axis_drives"] if d.axis == "E1"), None)
        values["drive"] = {} if e1 is None else e1.table
    if found.problems:
        raise CellProblems(found.problems)
    return Cell(
        name=name,
        description=str(description),
        path=path.resolve(),
        urdf=robot.urdf,
        flange=robot.flange,
        joints=robot.joints,
        ik=robot.ik,
        opw=robot.opw,
        planar=robot.planar,
        robot_base=robot.base,
        positioner_axis=positioner_axes[0].axis,
        positioner_axes=positioner_axes,
        track=track,
        part=part,
        limits=limits,
        step=math.radians(step),
        default_task=default_task,
        layup_speed=None if layup is None else layup / 1000.0,
        package_paths=robot.package_paths,
        **values,
    )


_MARK = re.compile(r"#\s*TO FILL\b")
_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\" ]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def to_fill(text: str) -> list[tuple[int, str]]:
    """The lines of a cell file still marked ``# TO FILL``: (line number, "[table] key")."""
    out = []
    table = ""
    for n, line in enumerate(text.splitlines(), start=1):
        code, _, comment = line.partition("#")
        header = _HEADER.match(code)
        if header and code.strip().startswith("["):
            table = header.group(1).strip()
        if _MARK.search(line) and not line.lstrip().startswith("#"):
            key = _KEY.match(code)
            what = comment.split(":", 1)[1].strip() if ":" in comment else ""
            out.append((n, f"[{table}] {key.group(1) if key else '?'}" + (f" ({what})" if what else "")))
    return out


_AXIS_LETTERS = ("x", "y", "z")


def _parse_positioner_axes(r: _Reader, pos: dict[str, Any]) -> tuple[PositionerAxis, ...]:
    """The positioner's axes: the seed's one (``axis``, ``a``, ``d``: pos(q) = Trans(a, 0, d) R_axis(q)) or a
    list ``[[positioner.axes]]`` of { axis, offset } (E1, E2, ... in that order, each turning about its axis
    letter after its offset from the frame before it)."""
    if "axes" not in pos:
        axis = r.string(pos, "positioner", "axis")
        if axis not in _AXIS_LETTERS:
            raise r.fail("[positioner] axis", f"must be \"x\", \"y\" or \"z\", got {axis!r}")
        offset = np.eye(4)
        offset[0, 3] = r.number(pos, "positioner", "a") / 1000.0
        offset[2, 3] = r.number(pos, "positioner", "d") / 1000.0
        return (PositionerAxis("E1", axis, offset),)
    both = sorted({"axis", "a", "d"} & set(pos))
    if both:
        raise r.fail("[positioner] axes", f"and {both[0]!r} are both given: give one axis by axis, a, d, or every "
                     "axis in [[positioner.axes]] (axis, offset)")
    entries = pos["axes"]
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        raise r.fail("[positioner] axes", "must be a list of tables [[positioner.axes]] with axis and offset")
    out = []
    for i, entry in enumerate(entries):
        name = f"E{i + 1}"
        where = f"positioner.axes {name}"
        r.known_keys(entry, where, {"axis", "offset"})
        axis = r.string(entry, where, "axis")
        if axis not in _AXIS_LETTERS:
            raise r.fail(f"[{where}] axis", f"must be \"x\", \"y\" or \"z\", got {axis!r}")
        out.append(PositionerAxis(name, axis, r.frame(entry, where, "offset", None)))
    return tuple(out)


def _parse_track(r: _Reader) -> Track | None:
    """[track]: a linear axis T1 carrying the robot base along ``direction`` (world) from ``origin`` (mm),
    searched at ``step_mm``."""
    table = r.table("track", required=False)
    if not table:
        return None
    direction = r.vector(r.get(table, "track", "direction"), "[track] direction", 3)
    norm = float(np.linalg.norm(direction))
    if norm < 1e-9:
        raise r.fail("[track] direction", "must not be zero")
    origin = r.vector(r.get(table, "track", "origin", [0, 0, 0]), "[track] origin", 3) / 1000.0
    step = r.number(table, "track", "step_mm", TRACK_STEP_MM, positive=True) / 1000.0
    drive = table.get("drive", "controller")
    if drive not in POSITIONER_DRIVES:
        raise r.fail("[track] drive", f"must be \"controller\" (T1 an external axis of the robot controller) or "
                     f"\"canopen\" (its own drive, [drive.T1]), got {drive!r}")
    return Track("T1", direction / norm, origin, step, drive)


def _e1_drive_given(r: _Reader) -> bool:
    """Whether the file gives E1 a drive table: [drive] with its keys, or [drive.E1]."""
    table = r.data.get("drive")
    if not isinstance(table, dict):
        return False
    per_axis = [k for k, v in table.items() if isinstance(v, dict)]
    return "E1" in per_axis if per_axis else True


def _positioner_drive(r: _Reader, pos: dict[str, Any]) -> str:
    """``[positioner] drive`` (its E1 and E2 alike): absent, "controller" for a cell without a drive table for E1
    and "canopen" for one with it (what a cell with a [drive] meant before the key); given, "canopen" needs the
    drive table of every positioner axis, "controller" may have them (they then serve ``run --can``, the
    co-simulation and ``can`` only)."""
    has_drive = _e1_drive_given(r)
    if "drive" not in pos:
        return "canopen" if has_drive else "controller"
    value = pos["drive"]
    if value not in POSITIONER_DRIVES:
        raise r.fail("[positioner] drive", f"must be \"controller\" or \"canopen\", got {value!r}")
    if value == "canopen" and not has_drive:
        raise r.fail("[positioner] drive", "is \"canopen\" and the cell has no [drive] table (node_id, cycle_ms, "
                     "encoder_counts, gear_ratio, ...): give the drive, or drive = \"controller\"")
    return value


class CellProblems(CellError):
    """Every problem ``read_cell(collect=True)`` or ``load_cell(collect=True)`` found in a cell file (its message
    is the first)."""

    def __init__(self, problems: list[str]):
        super().__init__(problems[0])
        self.problems = list(problems)


class _Problems:
    """Problems met while loading: raised at once, or, when collecting, gathered step by step."""

    def __init__(self, collect: bool):
        self.collect = collect
        self.problems: list[str] = []

    @contextmanager
    def step(self) -> Iterator[None]:
        try:
            yield
        except CellProblems as exc:
            if not self.collect:
                raise
            self.problems += exc.problems
        except CellError as exc:
            if not self.collect:
                raise
            self.problems.append(str(exc))


@dataclass(frozen=True, eq=False)
class _Robot:
    urdf: Path
    flange: str
    joints: tuple[str, ...]
    ik: str
    base: np.ndarray
    package_paths: tuple[Path, ...]
    opw: OpwParameters | None
    planar: PlanarParameters | None


def _parse_robot(r: _Reader) -> _Robot:
    """[robot] and its [robot.opw] or [robot.planar]."""
    robot = r.table("robot")
    urdf = r.path_to(r.get(robot, "robot", "urdf"), "[robot] urdf")
    if not urdf.is_file():
        raise r.fail("[robot] urdf", f"file not found: {urdf}")
    flange = r.string(robot, "robot", "flange")
    joints = r.get(robot, "robot", "joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) and j for j in joints):
        raise r.fail("[robot] joints", "must be a list of URDF joint names in A1..An order")
    if len(set(joints)) != len(joints):
        raise r.fail("[robot] joints", f"names a joint twice: {joints}")
    ik = r.string(robot, "robot", "ik")
    if ik not in _IK_SOLVERS:
        raise r.fail("[robot] ik", f"unknown solver {ik!r} (known: {', '.join(_IK_SOLVERS)})")
    expected_dof = {"opw": 6, "planar2r": 2}[ik]
    if len(joints) != expected_dof:
        raise r.fail("[robot] joints", f"ik = {ik!r} needs {expected_dof} joints, got {len(joints)}")
    robot_base = r.frame(robot, "robot", "base")
    packages = r.get(robot, "robot", "package_paths", [])
    if not isinstance(packages, list) or not all(isinstance(p, str) and p for p in packages):
        raise r.fail("[robot] package_paths", "must be a list of folders (relative to the cell file)")
    package_paths = tuple(r.path_to(p, "[robot] package_paths") for p in packages)

    opw = planar = None
    if ik == "opw":
        table = robot.get("opw")
        if not isinstance(table, dict):
            raise r.fail("[robot.opw]", "missing table (ik = \"opw\" needs it)")
        r.known_keys(table, "robot.opw", _OPW_KEYS)
        lengths = {k: r.number(table, "robot.opw", k) / 1000.0 for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4")}
        offsets = r.vector(r.get(table, "robot.opw", "offsets", [0] * 6), "[robot.opw] offsets", 6)
        signs = r.vector(r.get(table, "robot.opw", "signs", [1] * 6), "[robot.opw] signs", 6)
        if not np.all(np.abs(signs) == 1):
            raise r.fail("[robot.opw] signs", f"must each be 1 or -1, got {signs.tolist()}")
        for k in ("c2", "c3"):
            if lengths[k] <= 0:
                raise r.fail(f"[robot.opw] {k}", "must be positive")
        flange_rotation = r.vector(r.get(table, "robot.opw", "flange_rotation", [0] * 3),
                                   "[robot.opw] flange_rotation", 3)
        opw = OpwParameters(**lengths, offsets=tuple(np.radians(offsets)), signs=tuple(signs),
                            flange_rotation=tuple(float(a) for a in np.radians(flange_rotation)))
    else:
        table = robot.get("planar")
        if not isinstance(table, dict):
            raise r.fail("[robot.planar]", "missing table (ik = \"planar2r\" needs it)")
        r.known_keys(table, "robot.planar", {"l1", "l2"})
        planar = PlanarParameters(
            l1=r.number(table, "robot.planar", "l1", positive=True) / 1000.0,
            l2=r.number(table, "robot.planar", "l2", positive=True) / 1000.0,
        )
    return _Robot(urdf, flange, tuple(joints), ik, robot_base, package_paths, opw, planar)


def _parse_part(r: _Reader, part_table: dict[str, Any]) -> Part | None:
    """[part]: a cylinder, a sphere, or a mesh whose size is the mesh's."""
    if not part_table:
        return None
    shape = r.string(part_table, "part", "shape")
    if shape == "cylinder":
        return Part(
            shape=shape,
            radius=r.number(part_table, "part", "radius", positive=True) / 1000.0,
            length=r.number(part_table, "part", "length", positive=True) / 1000.0,
        )
    if shape == "sphere":
        if "length" in part_table:
            raise r.fail("[part] length", "a sphere part has a radius only; remove the key")
        radius = r.number(part_table, "part", "radius", positive=True) / 1000.0
        return Part(shape=shape, radius=radius, length=radius)
    if shape == "mesh":
        for key in ("radius", "length"):
            if key in part_table:
                raise r.fail(f"[part] {key}", "a mesh part takes its size from the mesh; remove the key")
        mesh_path, scale = r.mesh(part_table, "part")
        vertices = read_stl(mesh_path, scale).vertices
        return Part(shape, float(np.max(np.hypot(vertices[:, 1], vertices[:, 2]))),
                    float(max(np.max(vertices[:, 0]), 0.0)), mesh_path, scale)
    raise r.fail("[part] shape", f"unknown shape {shape!r} (known: cylinder, sphere, mesh)")


def _inertia(r: _Reader, tool: dict[str, Any]) -> tuple[float, float, float]:
    """[tool] inertia_kgm2 = [Jx, Jy, Jz]: the head's principal moments of inertia (kg m^2) about its centre of
    gravity, axes along the flange's; default zeros."""
    values = r.vector(tool.get("inertia_kgm2", [0, 0, 0]), "[tool] inertia_kgm2", 3)
    if np.any(values < 0):
        raise r.fail("[tool] inertia_kgm2", f"must be three numbers >= 0 (kg m^2), got {values.tolist()}")
    return tuple(float(v) for v in values)


def _parse_link_lift(r: _Reader, process: dict[str, Any]) -> float | None:
    """[process] link_lift_mm (m), positive and at most approach_mm (the higher lift links fall back on); None
    when not given."""
    lift = r.number(process, "process", "link_lift_mm", None, positive=True)
    if lift is None:
        return None
    approach = r.number(process, "process", "approach_mm", 0.0, non_negative=True)
    if lift > approach:
        raise r.fail("[process] link_lift_mm", f"{lift:g} is more than [process] approach_mm ({approach:g}): a "
                     "link tries link_lift_mm first and approach_mm next, so it must not be more")
    return lift / 1000.0


def _parse_collision(r: _Reader) -> dict[str, Any]:
    """[collision]: clearance_mm, floor_z_mm, head = { radius, length } (mm, along the flange Z), roller =
    { radius, width } (mm, at the TCP), self_collision (bool), allowed = [[body, body], ...] and
    [[collision.fixtures]] { name, frame = "world" | "workpiece", xyz, abc, shape = "box" | "cylinder" |
    "sphere" | "mesh" with size | radius, length | radius | mesh, mesh_units } (mm, deg)."""
    table = r.table("collision", required=False)
    r.known_keys(table, "collision", {"clearance_mm", "floor_z_mm", "head", "roller", "self_collision", "allowed",
                                      "fixtures"})
    out: dict[str, Any] = {}
    if "clearance_mm" in table:
        out["clearance_mm"] = r.number(table, "collision", "clearance_mm", non_negative=True)
    if "floor_z_mm" in table:
        out["floor_z_mm"] = r.number(table, "collision", "floor_z_mm")
    for key, sizes in (("head", ("radius", "length")), ("roller", ("radius", "width"))):
        if key in table:
            entry = table[key]
            if not isinstance(entry, dict):
                raise r.fail(f"[collision] {key}", f"must be {{ {sizes[0]} = mm, {sizes[1]} = mm }}")
            r.known_keys(entry, f"collision.{key}", set(sizes))
            out[key] = {k: r.number(entry, f"collision.{key}", k, positive=True) for k in sizes}
    if "self_collision" in table:
        if not isinstance(table["self_collision"], bool):
            raise r.fail("[collision] self_collision", f"must be true or false, got {table['self_collision']!r}")
        out["self_collision"] = table["self_collision"]
    allowed = table.get("allowed", [])
    if not isinstance(allowed, list) or any(
            not isinstance(p, list) or len(p) != 2 or not all(isinstance(n, str) and n for n in p) for p in allowed):
        raise r.fail("[collision] allowed", f"must be a list of body-name pairs [[\"a\", \"b\"], ...], got {allowed!r}")
    out["allowed"] = [list(p) for p in allowed]
    fixtures = table.get("fixtures", [])
    if not isinstance(fixtures, list):
        raise r.fail("[collision] fixtures", "must be an array of tables [[collision.fixtures]]")
    out["fixtures"] = []
    for n, fixture in enumerate(fixtures):
        key = f"collision.fixtures[{n}]"
        if not isinstance(fixture, dict):
            raise r.fail(f"[{key}]", "must be a table")
        shape = fixture.get("shape", "box")
        sizes = _FIXTURE_SIZES.get(shape) if isinstance(shape, str) else None
        if sizes is None:
            raise r.fail(f"[{key}] shape", f"unknown shape {shape!r} (known: {', '.join(_FIXTURE_SIZES)})")
        r.known_keys(fixture, key, {"name", "frame", "xyz", "abc", "shape", *sizes})
        where = fixture.get("frame", "world")
        if where not in ("world", "workpiece"):
            raise r.fail(f"[{key}] frame", f"must be \"world\" or \"workpiece\", got {where!r}")
        entry = {"name": str(fixture.get("name", f"fixture {n + 1}")), "frame": where, "shape": shape,
                 "xyz": r.vector(fixture.get("xyz", [0, 0, 0]), f"[{key}] xyz", 3).tolist(),
                 "abc": r.vector(fixture.get("abc", [0, 0, 0]), f"[{key}] abc", 3).tolist()}
        if shape == "box":
            size = r.vector(r.get(fixture, key, "size"), f"[{key}] size", 3)
            if np.any(size <= 0):
                raise r.fail(f"[{key}] size", f"must be positive, got {size.tolist()}")
            entry["size"] = size.tolist()
        elif shape == "mesh":
            mesh_path, scale = r.mesh(fixture, key)
            read_stl(mesh_path, scale)
            entry.update(mesh=str(mesh_path), mesh_scale=scale)
        else:
            entry.update({k: r.number(fixture, key, k, positive=True) for k in sizes})
        out["fixtures"].append(entry)
    return out


_FIXTURE_SIZES = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",),
                  "mesh": ("mesh", "mesh_units")}


def _distinct_signals(r: _Reader, signals: dict[str, Any], where: dict[str, str]) -> None:
    """Each process output its own: two keys on one output number (KRL) or one name (RAPID, whose names are
    case-insensitive) would switch one output for both, on and off back to back. ``where``: the table each
    signal came from (:func:`target_controller`)."""
    seen: dict[Any, str] = {}
    for key, value in signals.items():
        same = value.upper() if isinstance(value, str) else value
        if same in seen:
            first, second = where[f"signals.{seen[same]}"], where[f"signals.{key}"]
            both = (f"{first} signals.{seen[same]} and signals.{key}" if first == second else
                    f"{first} signals.{seen[same]} and {second} signals.{key}")
            raise r.fail(both, f"both are {value!r}: each process output needs an output of its own")
        seen[same] = key


def target_controller(controller: dict[str, Any], target: str | None) -> tuple[dict[str, Any], dict[str, str]]:
    """[controller] as the programs of ``target`` ("krl" or "rapid") read it: [controller.<target>] merged over
    it key by key (``signals`` and ``inputs`` signal by signal), the per-target tables themselves left out;
    and the table each name came from, for messages: ``{"program": "[controller.rapid]", "signals.feed":
    "[controller]", ...}``. ``target`` None: [controller] alone."""
    merged = {k: v for k, v in controller.items() if k not in PROGRAM_LANGUAGES}
    where = {k: "[controller]" for k in merged}
    for key in ("signals", "inputs"):
        if isinstance(merged.get(key), dict):
            where.update({f"{key}.{k}": "[controller]" for k in merged[key]})
    own = controller.get(target) if target is not None else None
    table = f"[controller.{target}]"
    for key, value in (own.items() if isinstance(own, dict) else ()):
        where[key] = table
        if key in ("signals", "inputs") and isinstance(value, dict):
            base = merged.get(key)
            merged[key] = {**(base if isinstance(base, dict) else {}), **value}
            where.update({f"{key}.{k}": table for k in value})
        else:
            merged[key] = value
    return merged, where


def controller_axes(redundant: tuple[str, ...] | list[str], positioner_drive: str,
                    track_drive: str = "controller") -> tuple[str, ...]:
    """The redundant axes the robot controller drives, in the cell's order: all of them, but the positioner's
    when it is on its own drive (``"canopen"``) and the track's when it is."""
    return tuple(a for a in redundant if not (positioner_drive == "canopen" and a.startswith("E"))
                 and not (track_drive == "canopen" and a.startswith("T")))


def _parse_external_axes(r: _Reader, table: Any, redundant: list[str]) -> dict[str, int]:
    """``[controller] external_axes``: {axis: the controller's external axis number 1..6}, every redundant axis
    the controller drives once, each on a number of its own; returned in the cell's order."""
    key = "[controller] external_axes"
    track = r.data.get("track") if isinstance(r.data.get("track"), dict) else {}
    driven = controller_axes(redundant, _drive_kind(r), track.get("drive", "controller"))
    example = ", ".join(f"{a} = {k + 1}" for k, a in enumerate(driven)) or "E1 = 1"
    if not isinstance(table, dict):
        raise r.fail(key, f"must be a table {{ {example} }} (axis name = the controller's external axis number "
                          f"1..{EXTERNAL_AXES}), got {table!r}")
    seen: dict[int, str] = {}
    for axis, number in table.items():
        if axis not in driven:
            if axis in redundant:
                owner = "[track] drive" if track and axis.startswith("T") else "[positioner] drive"
                raise r.fail(f"{key}.{axis}", f"{axis} is on its own drive ({owner} = \"canopen\"), "
                                              "not an external axis of the robot controller")
            raise r.fail(f"{key}.{axis}", "unknown axis: the cell's external axes are "
                                          f"{', '.join(driven) or 'none'}")
        if isinstance(number, bool) or not isinstance(number, int) or not 1 <= number <= EXTERNAL_AXES:
            raise r.fail(f"{key}.{axis}", f"must be an external axis number 1..{EXTERNAL_AXES} (KRL E1..E"
                                          f"{EXTERNAL_AXES}, RAPID eax_a..eax_f), got {number!r}")
        if number in seen:
            raise r.fail(f"{key}.{seen[number]} and external_axes.{axis}",
                         f"both are {number}: each axis needs an external axis of its own")
        seen[number] = axis
    missing = [a for a in driven if a not in table]
    if missing:
        raise r.fail(f"{key}.{missing[0]}", f"missing: a given map names every external axis of the cell "
                                            f"({', '.join(driven)}), e.g. {{ {example} }}")
    return {a: table[a] for a in driven}


def _parse_controller(r: _Reader, redundant: list[str]) -> dict[str, Any]:
    """[controller]: its keys as they are, ``external_axes`` checked and in the cell's order; [controller.krl]
    and [controller.rapid] tables of :data:`TARGET_KEYS` only; the process outputs and interlock inputs, as
    each target's programs read them (:func:`target_controller`), checked against the ones the programs
    switch and watch."""
    controller = dict(r.table("controller", required=False))
    if "external_axes" in controller:
        controller["external_axes"] = _parse_external_axes(r, controller["external_axes"], redundant or ["E1"])
    own = _own_drive_axes(r, redundant or ["E1"])
    targets = [t for t in PROGRAM_LANGUAGES if t in controller]
    for target in [None, *targets]:
        table = "[controller]" if target is None else f"[controller.{target}]"
        given = controller if target is None else _target_table(r, controller, target)
        for key, known, what in (("signals", SIGNALS, "output (the programs switch"),
                                 ("inputs", INPUTS, "input (the programs watch")):
            if key in given:
                _keyed_table(r, given[key], f"{table} {key}", known, what)
    # Every language as its programs read it: [controller] alone for one without a table of its own.
    for target in targets + ([None] if len(targets) < len(PROGRAM_LANGUAGES) else []):
        merged, where = target_controller(controller, target)
        if "signals" in merged:
            signals = merged["signals"]
            missing = [k for k in ("feed", "cut") if k not in signals]
            if missing:
                raise r.fail(f"{where['signals']} signals.{missing[0]}", "missing: the programs must switch feed "
                                                                        "and cut (compaction, sync and running are "
                                                                        "optional)")
            _distinct_signals(r, signals, where)
            for key in CANOPEN_ONLY_SIGNALS:
                if key in signals and not own:
                    raise r.fail(f"{where[f'signals.{key}']} signals.{key}", _NOT_OWN)
        inputs = merged.get("inputs") or {}
        if inputs and not own:
            first = sorted(inputs)[0]
            raise r.fail(f"{where[f'inputs.{first}']} inputs.{first}", _NOT_OWN)
        if "positioner_ready" in inputs:
            _ready_inputs(r, inputs["positioner_ready"], f"{where['inputs.positioner_ready']} inputs.positioner_ready",
                          own)
    return controller


_NOT_OWN = ("is for a positioner on its own drive ([positioner] drive = \"canopen\") or a track on its own "
            "([track] drive = \"canopen\"); this cell's controller drives every axis")


def _target_table(r: _Reader, controller: dict[str, Any], target: str) -> dict[str, Any]:
    """[controller.<target>]: a table of :data:`TARGET_KEYS` (RAPID's mechanical units in [controller.rapid]
    only)."""
    table = controller[target]
    name = f"[controller.{target}]"
    if not isinstance(table, dict):
        raise r.fail(name, f"must be a table of the names the {target.upper()} programs print where they differ "
                           f"from [controller]'s ({', '.join(TARGET_KEYS)})")
    known = TARGET_KEYS if target == "rapid" else tuple(k for k in TARGET_KEYS if not k.endswith("unit"))
    for key in table:
        if key in ("unit", "track_unit") and target != "rapid":
            raise r.fail(f"{name} {key}", "is a RAPID mechanical unit: give it in [controller.rapid] (KRL "
                                          "programs name no unit)")
        if key not in known:
            raise r.fail(name, f"unknown key {key!r} (known: {', '.join(known)}; the vendor, external axes and "
                               "heater are the cell's, not a language's)")
    return table


def _ready_inputs(r: _Reader, value: Any, key: str, own: tuple[str, ...]) -> None:
    """``inputs.positioner_ready``: one input per axis on its own drive, each fed by its drive's ready frame:
    one value where one axis is on its own drive, a table ``{ E1 = 7, T1 = 8 }`` naming every one of them
    where several are (a single input would need the drives' readiness combined outside the robot)."""
    if isinstance(value, dict):
        for axis in value:
            if axis not in own:
                raise r.fail(f"{key}.{axis}", f"is no axis on its own drive (those: {', '.join(own)})")
        missing = [a for a in own if a not in value]
        if missing:
            raise r.fail(f"{key}.{missing[0]}", f"missing: one input per axis on its own drive "
                                                f"({', '.join(own)}), each fed by its drive's ready_frame")
        seen: dict[Any, str] = {}
        for axis, given in value.items():
            same = given.upper() if isinstance(given, str) else given
            if same in seen:
                raise r.fail(f"{key}.{seen[same]} and {key}.{axis}", f"both are {given!r}: each drive's readiness "
                                                                     "needs an input of its own")
            seen[same] = axis
    elif len(own) > 1:
        example = ", ".join(f"{a} = ..." for a in own)
        raise r.fail(key, f"{value!r} is one input and {len(own)} axes are on their own drives "
                          f"({', '.join(own)}): give one per drive, {{ {example} }}, each fed by its drive's "
                          "ready_frame")


def _keyed_table(r: _Reader, table: Any, name: str, known: tuple[str, ...], unknown_what: str) -> dict[str, Any]:
    """A table of signals (``name``: how messages name it, "[controller] signals") of the ``known`` keys only
    (``unknown_what``: how an unknown key is named, "output (the programs switch" or "input (the programs
    watch")."""
    if not isinstance(table, dict):
        raise r.fail(name, f"must be a table {{ {', '.join(f'{k} = ...' for k in known)} }}")
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise r.fail(f"{name}.{unknown[0]}", f"unknown {unknown_what} {', '.join(known)})")
    return table


def _own_drive_axes(r: _Reader, redundant: list[str]) -> tuple[str, ...]:
    """The redundant axes on their own drives (the programs leave them out), as the file gives the drivers."""
    track = r.data.get("track") if isinstance(r.data.get("track"), dict) else {}
    driven = controller_axes(redundant, _drive_kind(r), track.get("drive", "controller"))
    return tuple(a for a in redundant if a not in driven)


def _drive_kind(r: _Reader) -> str:
    """The cell's [positioner] drive as :func:`_positioner_drive` reads it (without its errors, which it
    reports itself)."""
    pos = r.data.get("positioner") if isinstance(r.data.get("positioner"), dict) else {}
    return pos.get("drive", "canopen" if _e1_drive_given(r) else "controller")


def _parse_head(r: _Reader) -> Head | None:
    """[head] in mm and ms: every key given except ``cut_window_mm`` (25) and ``lead_out_mm`` (50); the shortest
    tow at least the cutter-to-nip distance (a shorter one is cut before the nip tacks it)."""
    head = r.table("head", required=False)
    if not head:
        return None
    tows = r.get(head, "head", "tows")
    if isinstance(tows, bool) or not isinstance(tows, int) or not 1 <= tows <= MAX_TOWS:
        raise r.fail("[head] tows", f"must be a whole number of tows from 1 to {MAX_TOWS}, got {tows!r}")
    mm = {key: r.number(head, "head", key, positive=True) / 1000.0
          for key in ("tow_width_mm", "cut_to_nip_mm", "add_to_nip_mm", "cut_speed_max_mm_s", "min_tow_mm")}
    ms = {key: r.number(head, "head", key, non_negative=True) / 1000.0 for key in ("cut_delay_ms", "add_delay_ms")}
    window = r.number(head, "head", "cut_window_mm", 25.0, positive=True) / 1000.0
    lead_out = r.number(head, "head", "lead_out_mm", 50.0, positive=True) / 1000.0
    if mm["min_tow_mm"] < mm["cut_to_nip_mm"]:
        raise r.fail("[head] min_tow_mm", f"{mm['min_tow_mm'] * 1000:g} mm is shorter than cut_to_nip_mm "
                                          f"{mm['cut_to_nip_mm'] * 1000:g} mm: a tow shorter than the cutter-to-nip "
                                          "distance is cut before the nip tacks it")
    if ms["cut_delay_ms"] > 1.0 or ms["add_delay_ms"] > 1.0:
        raise r.fail("[head] cut_delay_ms", "a knife or feed delay above 1000 ms is no head's")
    return Head(tows, mm["tow_width_mm"], mm["cut_to_nip_mm"], mm["add_to_nip_mm"], ms["cut_delay_ms"],
                ms["add_delay_ms"], mm["cut_speed_max_mm_s"], mm["min_tow_mm"], window, lead_out)


def _parse_heater(r: _Reader) -> Heater | None:
    """[heater]: ``output`` (a KRL analog output number or a RAPID signal name) and ``at_layup_speed`` (the
    command at the lay-up speed, which [process] layup_speed_mm_s must then give)."""
    heater = r.table("heater", required=False)
    if not heater:
        return None
    output = r.get(heater, "heater", "output")
    if isinstance(output, bool) or not isinstance(output, (int, str)) or output == "":
        raise r.fail("[heater] output", f"must be an analog output number (KRL) or signal name (RAPID), "
                                        f"got {output!r}")
    command = r.number(heater, "heater", "at_layup_speed", positive=True)
    process = r.table("process", required=False)
    if "layup_speed_mm_s" not in process:
        raise r.fail("[heater] at_layup_speed", "needs [process] layup_speed_mm_s, the speed it is the command at")
    return Heater(output, command)


def _parse_limits(r: _Reader, dof: int, found: _Problems | None = None, redundant: list[str] = ["E1"],
                  linear: set[str] = set()) -> tuple[AxisLimit, ...] | None:
    """[limits]: A1..An and the redundant axes (E1 (, E2) in degrees, the track's T1 in mm), each { min, max,
    velocity, acceleration }; collecting, every axis on its own (None when any of them has a problem)."""
    found = found or _Problems(False)
    table = r.table("limits")
    axes = [f"A{i + 1}" for i in range(dof)] + list(redundant)
    with found.step():
        r.known_keys(table, "limits", set(axes))
    out = []
    for axis in axes:
        with found.step():
            out.append(_parse_axis(r, table, axis, axis in linear))
    return tuple(out) if len(out) == len(axes) else None


def _parse_axis(r: _Reader, table: dict[str, Any], axis: str, linear: bool = False) -> AxisLimit:
    """One axis of [limits]: degrees, or mm for a linear axis (``linear``); SI in the AxisLimit."""
    usable = USABLE_LINEAR if linear else USABLE
    entry = table.get(axis)
    if not isinstance(entry, dict):
        raise r.fail(f"[limits] {axis}", "missing (needs { min, max, velocity, acceleration })")
    r.known_keys(entry, f"limits.{axis}", _LIMIT_KEYS)
    lo = r.number(entry, f"limits.{axis}", "min")
    hi = r.number(entry, f"limits.{axis}", "max")
    if lo >= hi:
        raise r.fail(f"[limits] {axis}", f"min ({lo:g}) must be less than max ({hi:g})")
    low_range, range_unit = usable["range"]
    if hi - lo < low_range:
        raise r.fail(f"[limits] {axis}", f"range {hi - lo:g} {range_unit} is below {low_range:g} {range_unit}, "
                                         "less than any axis can move")
    vel = r.number(entry, f"limits.{axis}", "velocity", positive=True)
    acc = r.number(entry, f"limits.{axis}", "acceleration", positive=True)
    for key, value in (("velocity", vel), ("acceleration", acc)):
        low, high, unit = usable[key]
        if not low <= value <= high:
            raise r.fail(f"[limits] {axis}.{key}", f"{value:g} {unit} is outside {low:g}..{high:g} {unit}, the "
                                                  "values fiberpost plans with (no real axis is slower or faster)")
    si = (lambda v: v / 1000.0) if linear else math.radians
    return AxisLimit(axis, si(lo), si(hi), si(vel), si(acc))


def cell_inputs(cell: Cell) -> list[Path]:
    """Every file the cell is read from: the cell file, its URDF and the URDF's meshes, the part's and the
    fixtures' meshes, the default task, the package folders (what an output must never be written over)."""
    import dataclasses
    import xml.etree.ElementTree as ET

    from .packages import resolve_uri

    found: list[Path] = []

    def gather(value: Any) -> None:
        if isinstance(value, Path):
            found.append(value)
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            for f in dataclasses.fields(value):
                gather(getattr(value, f.name))
        elif isinstance(value, dict):
            for item in value.values():
                gather(item)
        elif isinstance(value, (list, tuple)):
            for item in value:
                gather(item)

    gather(cell)
    try:
        for mesh in ET.parse(cell.urdf).getroot().iter("mesh"):
            try:
                found.append(resolve_uri(mesh.get("filename", ""), Path(cell.urdf).parent, cell.package_paths,
                                         "mesh"))
            except CellError:
                pass
    except (OSError, ET.ParseError):
        pass
    return list(dict.fromkeys(found))
