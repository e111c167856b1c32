"""The CSP command stream for one axis's drive (the positioner's E1, or another axis's), from a trajectory.

Sequence (node n): NMT pre-operational; expedited SDO downloads configuring
RPDO1 (COB-ID 0x200 + n, synchronous; mapping 0x6040 controlword U16 then
0x607A target position I32), 0x6060 = 8 (cyclic synchronous position),
0x60C2 interpolation period (cycle ms, exponent -3), 0x607D software limits,
0x607F max velocity, 0x60C5/0x60C6 max acceleration/deceleration, 0x6065
following error window; NMT start; controlword 0x06, 0x07, 0x0F (each held
for a number of cycles at the start position); then every cycle a SYNC
(0x080) followed by RPDO1 carrying the set point for the next SYNC; the last
set point held for a settling time; controlword 0x07 then 0x06.

Units: positions in encoder increments of the motor (counts per motor
revolution x gear ratio per positioner revolution; a linear axis: counts per
motor revolution / lead per revolution, per metre), velocities in
increments/s, accelerations in increments/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import memory
from ..cell import Cell
from ..drives import Drive, drive_for, node_number
from ..errors import CellError, FiberpostError
from ..trajectory import Trajectory
from . import cia402 as co

SETTLE_S = 0.5          # the last set point is held this long
STATE_CYCLES = 10       # cycles each of controlword 0x06, 0x07, 0x0F before the course, and at the end
SDO_SPACING_S = 0.001   # between configuration frames
RPDO_OFFSET_S = 0.0001  # the RPDO follows its SYNC by this much
RESOLUTION_SHARE = 0.1  # one increment at the part's largest radius: at most this share of path_tolerance_mm


@dataclass(frozen=True)
class Frame:
    """One CAN frame of the stream: time (s), 11-bit identifier, data."""

    t: float
    can_id: int
    data: bytes


@dataclass(frozen=True)
class StreamSettings:
    """What the stream needs to know of the drive; ``rpdo_cob_id`` None means the default 0x200 + node;
    ``axis`` the axis it drives, the trajectory's column ``column``; ``increments_per_rad`` per metre for a
    linear axis."""

    node_id: int
    cycle: float               # s
    increments_per_rad: float  # per radian; per metre for a linear axis
    min_position: int          # increments, software limits
    max_position: int
    max_velocity: int          # increments/s
    max_acceleration: int      # increments/s^2
    following_window: int      # increments
    rpdo_cob_id: int | None = None
    axis: str = "E1"
    column: int = -1
    linear: bool = False

    def position_text(self, increments: int) -> str:
        """A set point in the axis's unit, for messages: "12.3456 deg of E1", "1234.5678 mm of T1"."""
        value = increments / self.increments_per_rad
        if self.linear:
            return f"{value * 1000:.4f} mm of {self.axis}"
        return f"{math.degrees(value):.4f} deg of {self.axis}"

    @property
    def rpdo_id(self) -> int:
        return co.RPDO1 + self.node_id if self.rpdo_cob_id is None else self.rpdo_cob_id

    @property
    def sdo_id(self) -> int:
        return co.SDO_RX + self.node_id


def settings_for(cell: Cell, node_id: int | None = None, cycle_ms: float | None = None,
                 axis: str | None = None) -> StreamSettings:
    """Stream settings from ``axis``'s drive table (None: the positioner's E1, or the cell's one drive:
    :func:`fiberpost.drives.drive_for`), overrides for node id and cycle, and that axis's limits."""
    the_drive = drive_for(cell, axis)
    drive, where, name = the_drive.table, the_drive.where, the_drive.axis
    column = cell.axes.index(name) if name in cell.axes else -1

    def source(key: str, given) -> str:
        """Where a setting came from: the option that overrode it, or the cell's key."""
        return f"--{key.replace('_', '-')}" if given is not None else f"{cell.path}: {where} {key}"

    def number(key: str, given=None) -> float:
        value = drive.get(key) if given is None else given
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise FiberpostError(f"{source(key, given)} must be a positive number for the CAN stream, got {value!r}")
        return float(value)

    node_value = drive.get("node_id") if node_id is None else node_id
    if (isinstance(node_value, bool) or not isinstance(node_value, (int, float)) or not math.isfinite(node_value)
            or node_value != int(node_value) or not 1 <= node_value <= 127):
        raise FiberpostError(f"{source('node_id', node_id)} = {node_value!r} is not a CANopen node id (1..127)")
    node = int(node_value)
    cycle = number("cycle_ms", cycle_ms)
    if not 1 <= cycle <= 255 or cycle != int(cycle):
        raise FiberpostError(f"{source('cycle_ms', cycle_ms)} = {cycle:g} ms: the interpolation period (0x60C2) "
                             "takes whole ms, 1..255")
    if the_drive.linear:
        per_rad = number("encoder_counts") / (number("lead_mm") / 1000.0)
    else:
        per_rad = number("encoder_counts") * number("gear_ratio") / (2 * math.pi)
    e1 = cell.limits[column]
    lo, hi = math.ceil(e1.min * per_rad), math.floor(e1.max * per_rad)
    if max(abs(lo), abs(hi)) >= 2**31:
        raise FiberpostError(f"{cell.path}: {where}: {name}'s range is {max(abs(lo), abs(hi))} increments, beyond "
                             "INTEGER32 (0x607A, 0x607D)")
    # The TCP moves by a rotary axis's error times the part's radius, by a linear axis's error itself.
    radius = 1.0 if the_drive.linear else cell.part.radius if cell.part is not None else 0.25
    window = number("max_tcp_deviation_mm") / 1000.0 / radius * per_rad
    cob = drive.get("rpdo_cob_id")
    # The PDO range of CiA 301's predefined connection set: NMT (0x000), SYNC (0x080), EMCY and the SDOs
    # (0x580.., 0x600..) lie outside it.
    if cob is not None and (isinstance(cob, bool) or not isinstance(cob, int) or not 0x181 <= cob <= 0x57F):
        raise FiberpostError(f"{cell.path}: {where} rpdo_cob_id {cob!r} is not a free 11-bit PDO identifier "
                             "(0x181..0x57F)")
    if cob is not None and cob in node_identifiers(node) and cob != co.RPDO1 + node:
        raise FiberpostError(f"{cell.path}: {where} rpdo_cob_id 0x{cob:03X} is {node_identifiers(node)[cob]} "
                             f"(node {node}); RPDO1 needs an identifier of its own")
    velocity, acceleration = int(math.floor(e1.velocity * per_rad)), int(math.floor(e1.acceleration * per_rad))
    following = max(1, int(round(window)))
    for value, what in ((velocity, name + "'s velocity limit is {} increments/s, beyond UNSIGNED32 (0x607F)"),
                        (acceleration, name + "'s acceleration limit is {} increments/s^2, beyond UNSIGNED32 "
                                              "(0x60C5, 0x60C6)"),
                        (following, "the following error window is {} increments, beyond UNSIGNED32 (0x6065)")):
        if value >= 2**32:
            raise FiberpostError(f"{cell.path}: {where}: " + what.format(value))
    settings = StreamSettings(node, cycle / 1000.0, per_rad, lo, hi, velocity, acceleration, following, cob,
                              name, column, the_drive.linear)
    _check_resolution(cell, settings, radius, number("max_tcp_deviation_mm") / 1000.0, source)
    cell_frames(cell, settings)
    return settings


def cell_frames(cell: Cell, settings: StreamSettings) -> dict:
    """The drive's start_trigger, running_frame and ready_frame as frames (None where not given), each
    checked: an identifier none of the stream's or the drive's, and no two the same."""
    from .sender import check_frames, parse_trigger

    drive: Drive = cell.drive_of(settings.axis) or Drive(settings.axis)
    found = {}
    for key in ("start_trigger", "running_frame", "ready_frame"):
        text = drive.get(key)
        where = f"{cell.path}: {drive.where} {key}"
        found[key] = None if text is None else parse_trigger(text, where)
        if found[key] is not None:
            check_trigger_id(found[key].can_id, settings, f"{where} {text!r}")
    trigger = found["start_trigger"]
    if trigger is not None:
        check_frames(settings, trigger, found["running_frame"], found["ready_frame"])
    elif found["running_frame"] is not None and found["ready_frame"] is not None:
        check_frames(settings, found["running_frame"], None, found["ready_frame"])
    return found


SHARED_FRAMES = ("start_trigger", "running_frame")
"""The frames of the robot's one sync output and one running output: every drive's stream starts on the same
trigger and watches the same running frame."""


def check_program_drives(cell: Cell) -> None:
    """What the robot programs cannot do with the drives of the axes on their own drives (the programs leave
    those axes out and guard the motion for all of them, docs/programs.md): the program has one sync output
    and one running output, so every such drive that gives a ``start_trigger`` (or ``running_frame``) gives
    the same frame; each drive's ``ready_frame`` feeds its own positioner_ready input, so no two share an
    identifier; and no frame of one drive is an identifier of another's node. CellError, before anything is
    planned, naming the file, both tables and the frames."""
    from .sender import parse_trigger

    own = [d for d in cell.drives if cell.on_canopen(d.axis)]
    frames = {d.axis: {key: parse_trigger(d.get(key), f"{cell.path}: {d.where} {key}")
                       for key in (*SHARED_FRAMES, "ready_frame") if d.get(key) is not None} for d in own}
    for key in SHARED_FRAMES:
        given = [(d, frames[d.axis][key]) for d in own if key in frames[d.axis]]
        for d, frame in given[1:]:
            if frame != given[0][1]:
                first, first_frame = given[0]
                output = "sync" if key == "start_trigger" else "running"
                raise CellError(f"{cell.path}: {d.where} {key}: {frame} is not {first.where}'s {first_frame}: the "
                                f"robot program's one {output} output makes one frame on the bus, for every "
                                "drive's stream; give the drives one")
    ready = [(d, frames[d.axis]["ready_frame"]) for d in own if "ready_frame" in frames[d.axis]]
    for k, (d, frame) in enumerate(ready):
        for other, second in ready[k + 1:]:
            if frame.can_id == second.can_id:
                raise CellError(f"{cell.path}: {other.where} ready_frame: {second} shares the identifier "
                                f"0x{frame.can_id:03X} with {d.where}'s ready_frame {frame}: each drive's ready "
                                "frame feeds its own positioner_ready input")
    for d in own:
        for other in own:
            node = node_number(other.get("node_id"))
            if other is d or node is None:
                continue
            taken = node_identifiers(node)
            for key, frame in frames[d.axis].items():
                if frame.can_id in taken:
                    owner = taken[frame.can_id].replace("the drive's", f"{other.where} node {node}'s")
                    raise CellError(f"{cell.path}: {d.where} {key}: {frame} is on 0x{frame.can_id:03X}, the "
                                    f"identifier of {owner}: each frame needs an identifier no node uses")


def _check_resolution(cell: Cell, s: StreamSettings, radius: float, tolerance: float, source) -> None:
    """What the drive does with the numbers, at the TCP: one increment (2 pi / (encoder_counts x gear_ratio)
    rad of E1) times the part's largest radius at most ``RESOLUTION_SHARE`` of [process] path_tolerance_mm,
    and the following error window (0x6065) at most max_tcp_deviation_mm there (half an increment of
    rounding allowed). FiberpostError with the figures otherwise."""
    step = radius / s.increments_per_rad                     # m at the TCP per increment
    problems = []
    if step > RESOLUTION_SHARE * cell.path_tolerance and s.linear:
        problems.append(
            f"encoder_counts / lead_mm = {s.increments_per_rad / 1000:.6g} increments per mm of {s.axis}: one "
            f"increment is {step * 1000:.4g} mm, more than {RESOLUTION_SHARE:g} x [process] path_tolerance_mm = "
            f"{RESOLUTION_SHARE * cell.path_tolerance * 1000:g} mm")
    elif step > RESOLUTION_SHARE * cell.path_tolerance:
        problems.append(
            f"encoder_counts x gear_ratio = {s.increments_per_rad * 2 * math.pi:.6g} increments per positioner "
            f"revolution: one increment is {math.degrees(1 / s.increments_per_rad):.6g} deg of {s.axis}, "
            f"{step * 1000:.4g} mm at the part's largest radius {radius * 1000:g} mm, more than "
            f"{RESOLUTION_SHARE:g} x [process] path_tolerance_mm = "
            f"{RESOLUTION_SHARE * cell.path_tolerance * 1000:g} mm")
    window = s.following_window * step
    if window > tolerance + 0.5 * step + 1e-12:
        problems.append(
            f"the following error window (0x6065) of {s.following_window} increments is {window * 1000:.4g} mm at "
            f"the TCP, more than max_tcp_deviation_mm = {tolerance * 1000:g}")
    if problems:
        raise FiberpostError(f"{source('encoder_counts', None)}: the drive cannot hold the path: "
                             + "; ".join(problems))


def node_identifiers(node: int) -> dict[int, str]:
    """The 11-bit identifiers CiA 301's predefined connection set gives node ``node`` and the network."""
    return {co.NMT: "NMT", co.SYNC: "SYNC", co.EMCY + node: "the drive's EMCY",
            **{base + node: f"the drive's TPDO{k}" for k, base in enumerate((0x180, 0x280, 0x380, 0x480), 1)},
            **{base + node: f"the drive's RPDO{k}" for k, base in enumerate((0x200, 0x300, 0x400, 0x500), 1)},
            co.SDO_TX + node: "the drive's SDO responses", co.SDO_RX + node: "the drive's SDO requests",
            co.HEARTBEAT + node: "the drive's heartbeat"}


def check_trigger_id(can_id: int, s: StreamSettings, what: str) -> None:
    """The start trigger's identifier is none of the node's, the network's or the stream's RPDO1."""
    taken = node_identifiers(s.node_id) | {s.rpdo_id: "the stream's RPDO1"}
    if can_id in taken:
        raise FiberpostError(f"{what}: 0x{can_id:03X} is {taken[can_id]} (node {s.node_id}); the trigger needs "
                             "an identifier of its own")


_CYCLE_BYTES = 2000
"""Bytes per cycle of a stream: its SYNC and RPDO frames as objects, and their python-can messages."""


class StreamCourse(NamedTuple):
    """One course of a stream, in course cycles (counted from the first cycle after the enabling ones, as the
    sender counts them): the sender waits for the start trigger before cycle ``first``; the robot runs (the
    course, then its link to the next course, without a wait) until cycle ``end``."""

    first: int
    end: int


def course_starts(traj: Trajectory) -> tuple[float, ...]:
    """The times at which the robot starts each course on its own sync trigger: 0 for a trajectory; the start
    of every course of a ply's :class:`~fiberpost.ply.job.Timeline` (its ``course_starts``)."""
    return tuple(getattr(traj, "course_starts", (0.0,)))


def _cycle_times(traj: Trajectory, settings: StreamSettings) -> tuple[np.ndarray, list[StreamCourse]]:
    """Every cycle's time on the trajectory's clock and the courses: the timeline restarts at each course's
    start (a course's cycles are counted from its own trigger), so that the clocks' drift does not add up
    from course to course. A stretch (a course and its link) ends where the next course starts; the last one
    runs over the settling time, and one more cycle holds the end."""
    starts = course_starts(traj)
    ends = [*starts[1:], traj.duration + SETTLE_S]
    pieces, courses, first = [], [], 0
    for k, (a, b) in enumerate(zip(starts, ends)):
        n = max(1, int(math.ceil((b - a) / settings.cycle - 1e-9)))
        pieces.append(a + settings.cycle * np.arange(n))
        motion = n if k + 1 < len(starts) else min(n, int(math.ceil((traj.duration - a) / settings.cycle - 1e-9)))
        courses.append(StreamCourse(first, first + motion))
        first += n
    memory.require(first * _CYCLE_BYTES, f"the CAN stream of {traj.duration:.6g} s at a "
                                         f"{settings.cycle * 1000:g} ms cycle ({first} cycles)")
    return np.concatenate([*pieces, [pieces[-1][-1] + settings.cycle]]), courses


def setpoints(traj: Trajectory, settings: StreamSettings) -> tuple[np.ndarray, np.ndarray]:
    """Cycle times over the course and the settling time (on the trajectory's clock, restarting at each
    course's start: :func:`stream_courses`), and the drive's axis there in increments."""
    t, _ = _cycle_times(traj, settings)
    e1 = traj.spline()(np.minimum(t, traj.t[-1]))[:, settings.column]
    return t, np.round(e1 * settings.increments_per_rad).astype(np.int64)


def stream_courses(traj: Trajectory, settings: StreamSettings) -> tuple[StreamCourse, ...]:
    """The courses of ``build_stream(traj, settings)``: where the sender waits for each course's trigger and
    how long the robot runs after it (:class:`StreamCourse`)."""
    return tuple(_cycle_times(traj, settings)[1])


def trigger_waits(frames: list[Frame], courses: tuple[StreamCourse, ...]) -> list[dict]:
    """Where the stream waits for the sync trigger, for the stream's record: per course its first course
    cycle, the index of that cycle's SYNC frame in ``frames`` and its time in the file (s from the first
    frame)."""
    syncs = [k for k, f in enumerate(frames) if f.can_id == co.SYNC][3 * STATE_CYCLES:]
    return [{"course": k + 1, "cycle": c.first, "frame": syncs[c.first], "t_s": frames[syncs[c.first]].t}
            for k, c in enumerate(courses)]


NAMES = {co.RPDO1_COMMUNICATION: "RPDO1 communication", co.RPDO1_MAPPING: "RPDO1 mapping",
         co.MODES_OF_OPERATION: "modes of operation", co.INTERPOLATION_PERIOD: "interpolation period",
         co.SOFTWARE_LIMITS: "software position limit", co.MAX_VELOCITY: "max profile velocity",
         co.MAX_ACCELERATION: "max acceleration", co.MAX_DECELERATION: "max deceleration",
         co.FOLLOWING_ERROR_WINDOW: "following error window"}


def configuration(settings: StreamSettings) -> list[tuple[int, int, int, int, bool]]:
    """The SDO downloads that configure the drive, in order: (index, subindex, value, bytes, signed).

    RPDO1 disabled while it is mapped (COB-ID bit 31), synchronous (transmission type 1), mapped to the
    controlword (16 bits) then the target position (32 bits), enabled; cyclic synchronous position; the
    interpolation period (the cycle in ms, exponent -3); the software limits, max velocity,
    acceleration, deceleration and following error window from the cell. INTEGER8/INTEGER32 objects are
    signed (CiA 402), the others unsigned.
    """
    return [
        (co.RPDO1_COMMUNICATION, 1, 0x80000000 | settings.rpdo_id, 4, False),
        (co.RPDO1_COMMUNICATION, 2, 1, 1, False),
        (co.RPDO1_MAPPING, 0, 0, 1, False),
        (co.RPDO1_MAPPING, 1, (co.CONTROLWORD << 16) | 0x10, 4, False),
        (co.RPDO1_MAPPING, 2, (co.TARGET_POSITION << 16) | 0x20, 4, False),
        (co.RPDO1_MAPPING, 0, 2, 1, False),
        (co.RPDO1_COMMUNICATION, 1, settings.rpdo_id, 4, False),
        (co.MODES_OF_OPERATION, 0, co.CSP, 1, True),
        (co.INTERPOLATION_PERIOD, 1, int(round(settings.cycle * 1000)), 1, False),
        (co.INTERPOLATION_PERIOD, 2, -3, 1, True),
        (co.SOFTWARE_LIMITS, 1, settings.min_position, 4, True),
        (co.SOFTWARE_LIMITS, 2, settings.max_position, 4, True),
        (co.MAX_VELOCITY, 0, settings.max_velocity, 4, False),
        (co.MAX_ACCELERATION, 0, settings.max_acceleration, 4, False),
        (co.MAX_DECELERATION, 0, settings.max_acceleration, 4, False),
        (co.FOLLOWING_ERROR_WINDOW, 0, settings.following_window, 4, False),
    ]


def build_stream(traj: Trajectory, settings: StreamSettings) -> tuple[list[Frame], np.ndarray]:
    """Every frame of the stream, in order, and the set points (increments) the course cycles carry."""
    n, cycle = settings.node_id, settings.cycle
    t_course, target = setpoints(traj, settings)
    frames: list[Frame] = [Frame(0.0, co.NMT, bytes([co.NMT_PRE_OPERATIONAL, n]))]
    config = configuration(settings)
    t = 0.0
    for index, sub, value, size, signed in config:
        t += SDO_SPACING_S
        frames.append(Frame(round(t, 6), settings.sdo_id, co.sdo_download(index, sub, value, size, signed)))
    t += SDO_SPACING_S
    frames.append(Frame(round(t, 6), co.NMT, bytes([co.NMT_START, n])))
    start = float(np.ceil((t + SDO_SPACING_S) / cycle) * cycle)

    def cycles(t0: float, controlwords: list[int], targets: np.ndarray) -> list[Frame]:
        out = []
        for k, (cw, pos) in enumerate(zip(controlwords, targets)):
            tk = round(t0 + k * cycle, 6)
            out.append(Frame(tk, co.SYNC, b""))
            out.append(Frame(round(tk + RPDO_OFFSET_S, 6), settings.rpdo_id, co.rpdo1(cw, int(pos))))
        return out

    enable = [co.SHUTDOWN] * STATE_CYCLES + [co.SWITCH_ON] * STATE_CYCLES + [co.ENABLE_OPERATION] * STATE_CYCLES
    frames += cycles(start, enable, np.full(len(enable), target[0]))
    course_start = start + len(enable) * cycle
    # The RPDO sent with SYNC k carries the set point for SYNC k + 1.
    ahead = np.append(target[1:], target[-1])
    frames += cycles(course_start, [co.ENABLE_OPERATION] * len(ahead), ahead)
    end = course_start + len(ahead) * cycle
    disable = [co.SWITCH_ON] * STATE_CYCLES + [co.SHUTDOWN] * STATE_CYCLES
    frames += cycles(end, disable, np.full(len(disable), target[-1]))
    return frames, target
