"""ABB RAPID (IRC5): one .mod with a jointtarget per point and MoveAbsJ moves whose times are imposed with \\T.

The positioner is its own mechanical unit (``[controller] unit``, activated
with ActUnit) and external axis ``eax_a``; unused external axes hold 9E9. An
axis on its own drive (``[positioner] drive``, ``[track] drive`` = "canopen")
is no axis of the controller: its external axis holds 9E9 too and no
ActUnit/DeactUnit is written for its unit. The
course moves have a small zone (z1) inside and fine at both ends.

Tows (:func:`fiberpost.tows.tow_switches`): a course segment on which tows are
cut or added is a ``TriggJ`` move instead, preceded by one ``TriggIO trigK,
d \\Start \\GOp:=group, value;`` per switching (``d`` mm of TCP travel from
the segment's first knot, ``value`` the whole tow state after the switching,
tow 1 = bit 0), at most :data:`TRIGGERS_PER_MOVE` per move. MoveAbsJ has no
triggered form and TriggJ takes a robtarget, so the knot is also written as
``CONST robtarget jPnT`` beside its ``CONST jointtarget jPn``: the TCP's pose
by the cell's forward kinematics in the robot's base frame (``\\WObj:=wobj0``:
the controller's world frame must be the robot's base frame), the axis values'
confdata (:func:`confdata`) and the positioner in ``eax_a``. The controller
solves its own IK for that target, choosing the solution by the confdata, and
then moves in joint space like MoveAbsJ (the same timed joint interpolation);
that the confdata selects the knot's axis values must be checked on the
controller (``cfx`` follows ABB's table for six-axis arms, :func:`cfx`).

Heater (``[heater]``, :func:`fiberpost.post.krl.heater_commands`): every course move is a TriggJ whose first
trigger, ``TriggIO trigH, 0 \\Start \\AOp:=output, command;``, sets the heater's command for its segment at
the move's start; the output is 0 before the approach and after every course. A ply
(:func:`emit_ply`) writes each course's moves as one course's, its links as MoveAbsJ that switch nothing.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..cell import Cell, target_controller
from ..kinematics import forward
from ..trajectory import Trajectory
from ..units import is_linear
from .krl import HEAT_DECIMALS, heater_commands
from .names import IllegalName, program_names
from .base import (PostError, PostOptions, ProgramPoint, Templates, check_files, check_points, external_slots,
                   own_drive_axes, own_drive_words, pack_units, part_names, part_views, ply_parts, program_points,
                   program_units, ready_inputs, split_moving, split_ply_parts)

MAX_LINES = 5000
"""Per module. ABB documents no line limit (RAPID checks program memory when a module is loaded: ERR_PRGMEMFULL);
5000 is RoboDK's habit for RAPID, kept because modules of this size stay easy to handle on a FlexPendant.
RAPID moves blend across routine calls, so a course is split between modules at any knot, without a stop."""
MAX_BYTES = 4_000_000
"""Per module: fiberpost's own guard (ABB publishes no program memory figure)."""
SAFE_SPEED = "v100"
ZONE = "z1"
"""The zone inside course and link moves: 1 mm (fiberpost.ply.links.CONTROLLER_ZONE), within which the TCP
path blends past a point; links keep their straight joint moves within the chord budget of the planned spline
(fiberpost.ply.links.chord_budget), so the two together stay inside half the clearance."""
TRIGGERS_PER_MOVE = 8
"""TriggJ's trigger arguments: Trigg_1 and \\T2 .. \\T8 (ABB's TriggJ syntax, /work/scratch/facts24.md); a
segment with more switchings is refused."""
TRIGGDATA = "trig"
"""triggdata trig1 .. trig8: the k-th trigger of a move, declared once per module and reused move after move
(TriggJ takes its copy of the trigger conditions when it runs)."""
HEATER_TRIGGDATA = "trigH"
"""The triggdata of the heater's command, the first trigger of every course move with a [heater]."""
SYNC_TRIGGDATA = "trigS"
"""The triggdata of the sync output at the start of a course's first move (a positioner on its own drive)."""
OVERRIDE_TIMER = 0.1
"""s: how often the override's trap checks CSpeedOverride() during a synchronized block (RAPID has no interrupt
on the override; a cyclic ITimer is the nearest, and 0.1 s its shortest cycle in ABB's ITimer description)."""
ROBTARGET_SUFFIX = "T"
"""The robtarget of a triggered knot jPn is jPnT, beside its jointtarget jPn."""


UNUSED = "9E9"
"""An external axis the controller does not move (ABB: unused axes of a jointtarget or robtarget hold 9E9)."""


EAX = "abcdef"
"""The external axes of a jointtarget or robtarget, eax_a .. eax_f: the controller's external axis 1 .. 6."""


def _external(point: ProgramPoint, cell: Cell) -> str:
    """eax_a .. eax_f: each external axis the controller drives at its number (:attr:`Cell.external_axes`;
    degrees, mm for a linear axis: RAPID takes linear external axes in mm), 9E9 in the others (all of them
    for a positioner on its own drive)."""
    slots = {n: j for n, _, j in external_slots(cell)}
    return ", ".join(f"{point.values[slots[n]]:.3f}" if n in slots else UNUSED for n in range(1, len(EAX) + 1))


def jointtarget(point: ProgramPoint, cell: Cell) -> str:
    robot = ", ".join(f"{v:.3f}" for v in point.values[:cell.robot_dof])
    return f"[[{robot}], [{_external(point, cell)}]]"


def _quaternion(rot: np.ndarray) -> tuple[float, float, float, float]:
    w = np.sqrt(max(0.0, 1.0 + np.trace(rot))) / 2.0
    if w > 1e-6:
        return (w, (rot[2, 1] - rot[1, 2]) / (4 * w), (rot[0, 2] - rot[2, 0]) / (4 * w),
                (rot[1, 0] - rot[0, 1]) / (4 * w))
    axis = int(np.argmax(np.diag(rot)))
    v = np.sqrt(max(0.0, 1.0 + 2 * rot[axis, axis] - np.trace(rot))) / 2.0
    q = [0.0, 0.0, 0.0, 0.0]
    q[axis + 1] = v
    j, k = (axis + 1) % 3, (axis + 2) % 3
    q[0] = (rot[k, j] - rot[j, k]) / (4 * v)
    q[j + 1] = (rot[j, axis] + rot[axis, j]) / (4 * v)
    q[k + 1] = (rot[k, axis] + rot[axis, k]) / (4 * v)
    return tuple(q)


def quadrant(degrees: float) -> int:
    """ABB's quadrant number of an axis value: floor(angle / 90 deg) (0 for 0..90 deg, -1 for -90..0)."""
    return math.floor(degrees / 90.0)


def cfx(cell: Cell, degrees: tuple[float, ...]) -> int:
    """ABB's robot configuration number (0..7) of a six-axis arm at axis values ``degrees``: ABB's table (RAPID
    reference manual, confdata; reproduced in CEAD-group/py-opw-kinematics, AXIS_CONFIGURATION.md) numbers
    the wrist centre in front of / behind axis 1, in front of / behind the lower arm and axis 5 positive /
    negative, so cfx = 4 [behind axis 1] + 2 [behind the lower arm] + [A5 < 0].

    fiberpost's reading of the two arm conditions, on the OPW model (θ = sign·A - offset, ψ3 = atan2(a2, c3),
    k = hypot(a2, c3)): behind axis 1 when the wrist centre's distance from axis 1 in the arm's plane,
    c2·sin θ2 + k·sin(θ2 + θ3 + ψ3) + a1, is negative (the shoulder singularity at 0); behind the lower arm
    (the line from axis 2 to axis 3) when sin(θ3 + ψ3) < 0 (the elbow singularity, the arm stretched, at
    θ3 + ψ3 = 0). Both are the arm's geometry, whatever its axis signs; axis 5 is the value the controller
    counts. Not checked against an ABB controller: some models use cfx otherwise (RobotStudio's
    ``Mechanism.UsesCfx``), so a program's first triggered target is to be checked there.
    """
    p = cell.opw
    t = np.radians(np.asarray(degrees[:6], dtype=float)) * np.asarray(p.signs) - np.asarray(p.offsets)
    psi3 = math.atan2(p.a2, p.c3)
    reach = p.c2 * math.sin(t[1]) + math.hypot(p.a2, p.c3) * math.sin(t[1] + t[2] + psi3) + p.a1
    return 4 * (reach < 0) + 2 * (math.sin(t[2] + psi3) < 0) + (degrees[4] < 0)


def confdata(cell: Cell, degrees: tuple[float, ...]) -> tuple[int, int, int, int]:
    """[cf1, cf4, cf6, cfx] of axis values (deg): the quadrants of axes 1, 4 and 6 and :func:`cfx`."""
    return quadrant(degrees[0]), quadrant(degrees[3]), quadrant(degrees[5]), cfx(cell, degrees)


def _printed(value: float, decimals: int) -> str:
    return f"{round(float(value), decimals) + 0.0:.{decimals}f}"


def robtarget(cell: Cell, point: ProgramPoint, dof: int) -> str:
    """The robtarget of a point: the TCP (``[tool] tcp``, the tooldata) by the cell's forward kinematics of
    the axis values as printed, in the robot's base frame (mm, 3 decimals; quaternion w, x, y, z, 6
    decimals), :func:`confdata`, the external axes as in the jointtarget (:func:`_external`). On a track, the
    base frame where the track stands at 0: the track's unit moves the robot's base frame, and the
    robtarget's position is where the track at its value carries the TCP; a track on its own drive moves no
    frame the controller knows, and the TCP is in the robot's base frame as it stands."""
    tcp = forward(cell, np.radians(point.values[:dof])) @ cell.tcp
    if cell.track is not None and not cell.on_canopen(cell.track.name):
        carried = np.asarray(point.values[cell.axes.index(cell.track.name)]) / 1000.0 * cell.track.direction
        tcp[:3, 3] += cell.robot_base[:3, :3].T @ carried
    trans = ", ".join(_printed(v, 3) for v in tcp[:3, 3] * 1000.0)
    rot = ", ".join(_printed(v, 6) for v in _quaternion(tcp[:3, :3]))
    conf = ", ".join(str(v) for v in confdata(cell, point.values))
    return f"[[{trans}], [{rot}], [{conf}], [{_external(point, cell)}]]"


def _tow_group(cell: Cell, checked: dict) -> str:
    """``[controller] tow_outputs`` as :func:`names.program_names` checked it: the group output the tow states
    are written to, not one of the names the tow moves add (trigK, jPnT)."""
    group = checked.get("tow_outputs")
    where = f"{cell.path}: " if getattr(cell, "path", None) else ""
    if group is None:
        raise PostError(f"{where}the course switches tows and the cell has no [head] or no [controller] "
                        "tow_outputs: give the name of the group output (one bit per tow, tow 1 = bit 0)")
    table = target_controller(cell.controller, "rapid")[1].get("tow_outputs", "[controller]")
    _not_own(group, checked, f"{where}{table} tow_outputs")
    return group


def _not_own(output: str, checked: dict, source: str) -> None:
    """An output name that is none of the names the RAPID program gives its own things (program, unit,
    triggdata trigK and trigH, robtargets jPnT and jCkPnT)."""
    own = (checked["program"], checked["unit"], checked.get("track_unit", checked["unit"]))
    if output.upper() in {n.upper() for n in own} or re.fullmatch(
            rf"{TRIGGDATA}(\d+|H|S)|j(C\d+)?P\d+{ROBTARGET_SUFFIX}", output, re.IGNORECASE):
        raise IllegalName(f"{source} = {output!r} is a name the RAPID program uses for something else")


def _heater_output(cell: Cell, checked: dict) -> str | None:
    """``[heater] output`` as :func:`names.program_names` checked it, none of the program's own names; None
    without a [heater]."""
    if cell.heater is None:
        return None
    where = f"{cell.path}: " if getattr(cell, "path", None) else ""
    _not_own(checked["heater"], checked, f"{where}[heater] output")
    return checked["heater"]


def _trigger_views(cell: Cell, checked: dict, switches, heat: np.ndarray | None, knots: int,
                   sync: str | None = None) -> dict[int, list[dict]]:
    """The TriggIO views of every course segment that carries triggers, by the segment's first knot: the
    heater's command first (every segment, with ``heat``, the command per knot), then the tow switchings.
    Switchings at one printed distance that set one group value (tows added or cut at one instant) are
    written as one TriggIO where the move would otherwise take more than :data:`TRIGGERS_PER_MOVE`: one
    write of the state after all of them does what each of them does. ``sync`` (a positioner on its own
    drive): the sync output set at the start of the first move, before every other trigger."""
    by_knot: dict[int, list[tuple[str, int]]] = {}
    group = _tow_group(cell, checked) if switches else None
    for sw in switches or ():
        if not 0 <= sw.knot < knots - 1:
            raise PostError(f"a tow switching on the segment from knot {sw.knot + 1}, and the course has {knots} "
                            "knots")
        by_knot.setdefault(sw.knot, []).append((f"{sw.travel_mm:.3f}", sum(1 << i for i, on in enumerate(sw.state)
                                                                             if on)))
    heater = _heater_output(cell, checked) if heat is not None else None
    out: dict[int, list[dict]] = {}
    chosen = range(knots - 1) if heater is not None else sorted(set(by_knot) | ({0} if sync else set()))
    for knot in chosen:
        first = [{"name": SYNC_TRIGGDATA, "distance": "0", "op": "DOp", "output": sync, "value": 1}] \
            if sync and knot == 0 else []
        room = TRIGGERS_PER_MOVE - (heater is not None) - len(first)
        tows = by_knot.get(knot, [])
        if len(tows) > room:
            tows = list(dict.fromkeys(tows))
        if len(tows) > room:
            raise PostError(f"{len(tows)} tow switchings on the segment from knot {knot + 1} to knot {knot + 2}: a "
                            f"TriggJ move takes at most {TRIGGERS_PER_MOVE} triggers"
                            + (" (the heater's command is one of them)" if heater is not None else ""))
        views = first + ([] if heater is None else [
            {"name": HEATER_TRIGGDATA, "distance": "0", "op": "AOp", "output": heater,
             "value": f"{heat[knot]:.{HEAT_DECIMALS}f}"}])
        views += [{"name": f"{TRIGGDATA}{i}", "distance": distance, "op": "GOp", "output": group, "value": value}
                  for i, (distance, value) in enumerate(tows, start=1)]
        out[knot] = views
    return out


def _heat(cell: Cell, traj: Trajectory) -> np.ndarray | None:
    """The heater's command per knot (:func:`krl.heater_commands`), None without a [heater]."""
    return None if cell.heater is None else heater_commands(cell, traj)


def _triggered_view(cell: Cell, p: ProgramPoint, dof: int, on: list[dict] | None) -> dict:
    """A point's view; with triggers ``on`` the move to it (which lays the segment ending there) is a TriggJ
    to its robtarget naming them."""
    out = {"name": p.name, "jointtarget": jointtarget(p, cell), "seconds": p.seconds}
    if on:
        out.update(robtarget_name=f"{p.name}{ROBTARGET_SUFFIX}", robtarget=robtarget(cell, p, dof), triggers=on,
                   trigger_args=" ".join([on[0]["name"]] + [f"\\T{k}:={t['name']}"
                                                            for k, t in enumerate(on[1:], start=2)]))
    return out


def _triggdata(units: list[dict]) -> list[str]:
    """The triggdata a module's course moves name, each declared once: trigS and trigH first, then trig1 ..
    trigN."""
    used = {t["name"] for u in units if u["kind"] == "course" for v in u["views"][1:] for t in v.get("triggers", ())}
    own = [n for n in (SYNC_TRIGGDATA, HEATER_TRIGGDATA) if n in used]
    most = max((int(n[len(TRIGGDATA):]) for n in used if n not in own), default=0)
    return own + [f"{TRIGGDATA}{k}" for k in range(1, most + 1)]


ROUTINE_SUFFIX = "_run"
"""A part module NAME_k holds the routine NAME_k_run: a module and a routine of one name are ambiguous."""


def routine(module: str) -> str:
    """The routine of a part module."""
    return f"{module}{ROUTINE_SUFFIX}"


def _six_axes(cell: Cell) -> None:
    """A jointtarget holds the robot axes rax_1..rax_6: a cell with fewer has no RAPID program."""
    if cell.robot_dof != 6:
        robot = ", ".join(cell.axes[:cell.robot_dof])
        raise PostError(f"RAPID jointtargets hold the six robot axes rax_1..rax_6, and the cell {cell.name} has "
                        f"{cell.robot_dof} ({robot}): no RAPID program is written for it (KRL writes the axes it has)")


def _common(cell: Cell, names: dict, tows: bool = False) -> dict:
    """What every module of the cell's programs shares: unit, tool data, outputs, speeds; ``names`` checked
    (:func:`names.program_names`)."""
    unit, signals = names["unit"], names["signals"]
    feed, cut, compaction = (signals.get(k) for k in ("feed", "cut", "compaction"))
    tcp_mm = cell.tcp[:3, 3] * 1000.0
    tool = {
        "name": "tFiberHead",
        "xyz": ", ".join(f"{v:.3f}" for v in tcp_mm),
        "quat": ", ".join(f"{v:.6f}" for v in _quaternion(cell.tcp[:3, :3])),
        "mass": f"{max(cell.tool_mass, 0.001):.3f}",
        "cog": ", ".join(f"{v:.3f}" for v in cell.tool_cog * 1000.0),
        "inertia": ", ".join(f"{v:.6f}" for v in cell.tool_inertia),      # ix, iy, iz (kg m^2)
    }
    return {
        "cell": names["cell"], "generator": f"fiberpost {__version__}", "unit": unit, "tool": tool,
        "external_axes": bool(cell.external_axes), **_units(cell, names),
        "sync": signals.get("sync"),
        "at_start": [(o, 1) for o in (compaction, feed) if o is not None],
        "at_end": [(o, v) for o, v in ((cut, 1), (feed, 0), (compaction, 0)) if o is not None],
        "after_retract": [(cut, 0)] if cut is not None else [],
        "safe_speed": SAFE_SPEED, "zone": ZONE, "triggdata": [], "tows_off": None, "heater": names.get("heater"),
        "guards": _guards(cell, names),
    } | ({"at_start": [(compaction, 1)] if compaction is not None else [],
          "at_end": [(compaction, 0)] if compaction is not None else [], "after_retract": [],
          "tows_off": names["tow_outputs"]} if tows else {})


def _units(cell: Cell, names: dict) -> dict:
    """The mechanical units the program activates (``mechanical_units``, ActUnit in this order, DeactUnit in the
    reverse): the positioner's (``[controller] unit``) when the controller drives it, the track's (``[controller]
    track_unit``), in the order of their first external axis; and ``axes_note``, the module's comment on what
    the jointtargets' external axes hold."""
    slots = external_slots(cell)
    units: dict[str, list[tuple[int, str]]] = {}
    for number, axis, _ in slots:
        is_track = cell.track is not None and axis == cell.track.name
        units.setdefault(names["track_unit"] if is_track else names["unit"], []).append((number, axis))
    notes = []
    for unit, axes in units.items():
        what = "track" if cell.track is not None and axes[0][1] == cell.track.name else "positioner"
        where = (f"external axis eax_{EAX[axes[0][0] - 1]}" if len(axes) == 1
                 else ", ".join(f"{a} in eax_{EAX[n - 1]}" for n, a in axes))
        notes.append(f"the {what} is mechanical unit {unit}, {where}" + (", in mm" if is_linear(axes[0][1]) else ""))
    if own_drive_axes(cell):
        words = own_drive_words(cell)["axes"]
        notes.append(f"{words} (streamed on CAN)" if slots else
                     f"{words} (streamed on CAN), {'eax_a' if not cell.multi_axis else 'every external axis'} 9E9")
    return {"mechanical_units": list(units), "axes_note": "; ".join(notes)}


def _guards(cell: Cell, names: dict) -> dict | None:
    """The interlocks of the axes on their own drives (None when the controller drives every axis): the
    override's timer (:data:`OVERRIDE_TIMER`); the positioner_ready inputs (``readies``: one per drive, each
    with its interrupt number, ``fpReady``, or ``fpReadyE1``, ``fpReadyT1`` for several; ``ready``: the first's
    name, or None); signals.running (the program's flag output, or None); and the comments' words for the
    drives (:func:`own_drive_words`, ``title``: the trap's ErrWrite header), docs/programs.md."""
    if not own_drive_axes(cell):
        return None
    readies = ready_inputs(cell, names["ready"])
    for ready in readies:
        ready["intnum"] = f"fpReady{ready['axis']}" if len(readies) > 1 else "fpReady"
    words = own_drive_words(cell)
    return {"timer": f"{OVERRIDE_TIMER:g}", "ready": readies[0]["input"] if readies else None,
            "readies": readies, "running": names["signals"].get("running"), "words": words,
            "title": "positioner not ready" if not cell.multi_axis else f"{words['drive'][4:]} not ready"}


def _sync_output(cell: Cell, names: dict) -> str | None:
    """The sync output set by a trigger at the start of every course's first move: a cell with axes on their
    own drives only (a cell whose controller drives every axis keeps the SetDO before the first move)."""
    return names["signals"].get("sync") if own_drive_axes(cell) else None


def emit_ply(cell: Cell, courses: list[Trajectory], links: list, options: PostOptions = PostOptions(),
             switches: list[tuple] | None = None) -> dict[str, str]:
    """A ply's program, checked: a main module ``NAME.mod`` calling one part module ``NAME_k`` per course in
    order; part k moves from course k - 1's end to its start with the planned linking moves (timed MoveAbsJ
    like the course), lays the course and switches the outputs at its ends. ``switches`` (one tuple per
    course, :func:`fiberpost.tows.tow_switches`) and a ``[heater]``: each course's moves triggered as
    :func:`emit` writes one course's (points ``jCkPn``); the links switch nothing, the tows' group and the
    heater are 0 after every course."""
    _six_axes(cell)
    towed = bool(switches) and any(switches)
    checked = program_names(cell, options.name, "rapid", tows=towed)
    name = checked["program"]
    max_lines = options.max_lines or MAX_LINES
    dof = cell.robot_dof
    triggers: dict[str, list[dict]] = {}
    for k, course in enumerate(courses):
        own = switches[k] if switches else None
        for knot, views in _trigger_views(cell, checked, own, _heat(cell, course), course.knots,
                                          _sync_output(cell, checked)).items():
            triggers[f"jC{k + 1}P{knot + 2}"] = views       # the move to knot n + 1 lays the segment from knot n

    def view(p: ProgramPoint | None) -> dict | None:
        return None if p is None else _triggered_view(cell, p, dof, triggers.get(p.name))

    env = Templates("rapid", options.templates)
    parts = ply_parts(cell, courses, links, "j", options.collision)
    common = dict(_common(cell, checked, towed), knots=sum(p.knots for p in parts),
                  duration=float(sum(p.duration for p in parts)), speed_scale=options.speed_scale)

    def render(module: str, part, units: list[dict], k: int, count: int) -> str:
        units, used = part_views(part, view, units)
        return env.render("program.mod.j2", dict(
            common, name=module, routine=routine(module), units=units, part=k, parts=count, points=used,
            approach=view(part.approach), start=view(part.start), retract=view(part.retract), knots=part.knots,
            duration=part.duration, triggdata=_triggdata(units)))

    def lines(part, units: list[dict]) -> list[int]:
        return [render(name, part, units, 1, 1).count("\n")]

    # A course's part longer than the limit is split as one course's module is: at any knot of the course
    # (the moves blend across the call).
    groups = split_ply_parts(parts, view, lines, max_lines, "RAPID module", moving=True)
    names = part_names(name, len(groups), 32 - len(ROUTINE_SUFFIX))
    files = {f"{name}.mod": env.render("main.mod.j2", dict(common, name=name, part_names=names,
                                                            routines=[routine(m) for m in names]))}
    for k, (module, (part, units)) in enumerate(zip(names, groups), start=1):
        files[f"{module}.mod"] = render(module, part, units, k, len(groups))
    check_files(files, max_lines, MAX_BYTES)
    return files


def emit(cell: Cell, traj: Trajectory, options: PostOptions = PostOptions(), switches: tuple | None = None
         ) -> dict[str, str]:
    """The module ``NAME.mod``, checked, as text; or, when it is longer than the line limit, a main module
    calling part modules ``NAME_1`` .. ``NAME_k`` in order, split where the motion stops and, within a
    course, at any knot (the moves blend across the call).

    ``switches`` (:class:`fiberpost.tows.Switch`, from :func:`fiberpost.tows.tow_switches`): every course
    segment that carries some is a TriggJ move with one TriggIO per switching (module docstring); None or
    none: every course move a MoveAbsJ, as without tows."""
    _six_axes(cell)
    checked = program_names(cell, options.name, "rapid", tows=bool(switches))
    name = checked["program"]
    max_lines = options.max_lines or MAX_LINES
    points = program_points(cell, traj, "jP", "jApproach", "jRetract", options.collision)
    check_points(cell, points, traj)
    dof = cell.robot_dof
    triggers = _trigger_views(cell, checked, switches, _heat(cell, traj), len(points.course),
                              _sync_output(cell, checked))

    def view(p: ProgramPoint, knot: int | None = None) -> dict:
        # the move to knot k lays the segment from k - 1
        return _triggered_view(cell, p, dof, triggers.get(knot - 1) if knot else None)

    units = program_units(points, traj)
    for u in units:
        if u["kind"] == "course":
            u["views"] = [view(p, u["first"] + k) for k, p in enumerate(u["points"])]
    approach, start, retract = view(points.approach), view(points.course[0]), view(points.retract)
    env = Templates("rapid", options.templates)
    common = dict(_common(cell, checked, bool(switches)), knots=len(points.course),
                  duration=float(sum(p.seconds for p in points.course)), speed_scale=options.speed_scale,
                  approach=approach, start=start, retract=retract)

    def used(part: list[dict]) -> list[dict]:
        out = []
        for u in part:
            out += [approach, start] if u["kind"] == "approach" else u["views"][1:] if u["kind"] == "course" \
                else [retract]
        return out

    def render(module: str, part: list[dict], number: int | None, count: int) -> str:
        units_view = [dict(u, points=u["views"]) if u["kind"] == "course" else u for u in part]
        return env.render("program.mod.j2", dict(common, name=module, routine=routine(module), units=units_view,
                                                 part=number, parts=count, points=used(part),
                                                 triggdata=_triggdata(part)))

    single = render(name, units, None, 1)
    if single.count("\n") <= max_lines:
        files = {f"{name}.mod": single}
        check_files(files, max_lines, MAX_BYTES)
        return files
    lines = lambda part: [render(name, part, 1, 1).count("\n")]  # noqa: E731
    parts = pack_units(_halved(split_moving(units, lines, max_lines), lines, max_lines), lines, max_lines,
                       "RAPID module")
    names = part_names(name, len(parts), 32 - len(ROUTINE_SUFFIX))
    files = {f"{name}.mod": env.render("main.mod.j2", dict(common, name=name, part_names=names,
                                                            routines=[routine(m) for m in names]))}
    for k, (module, part) in enumerate(zip(names, parts), start=1):
        files[f"{module}.mod"] = render(module, part, k, len(parts))
    check_files(files, max_lines, MAX_BYTES)
    return files


def _halved(units: list[dict], lines_of, max_lines: int) -> list[dict]:
    """Course pieces still longer than a module cut in halves until they fit: :func:`split_moving` sizes pieces
    by the average move, and a triggered move takes more lines (its TriggIO and robtarget lines)."""
    out: list[dict] = []
    for unit in units:
        moves = len(unit.get("points", ())) - 1
        if unit["kind"] != "course" or moves < 2 or max(lines_of([unit])) <= max_lines:
            out.append(unit)
            continue
        half = moves // 2
        first = dict(unit, points=unit["points"][:half + 1], views=unit["views"][:half + 1], last=unit["first"] + half,
                     continues=True)
        second = dict(unit, points=unit["points"][half:], views=unit["views"][half:], first=unit["first"] + half,
                      continued=True)
        out += _halved([first, second], lines_of, max_lines)
    return out


_TARGET = re.compile(r"^\s*CONST\s+jointtarget\s+(\w+)\s*:=\s*\[\[([^\]]*)\]\s*,\s*\[([^\]]*)\]\]", re.MULTILINE)
_ROBTARGET = re.compile(r"^\s*CONST\s+robtarget\s+(\w+)\s*:=\s*\[\[([^\]]*)\]\s*,\s*\[([^\]]*)\]\s*,\s*\[([^\]]*)\]\s*,"
                        r"\s*\[([^\]]*)\]\]", re.MULTILINE)
_MOVE = re.compile(r"^\s*(MoveAbsJ|TriggJ)\s+(\w+)\s*,\s*\w+\s*(\\T:=\s*([-+0-9.eE]+))?([^;]*);", re.MULTILINE)
_TRIGGIO = re.compile(r"^\s*TriggIO\s+(\w+)\s*,\s*([-+0-9.eE]+)\s*\\Start\s*\\(GOp|AOp|DOp):=\s*(\w+)\s*,\s*"
                      r"([-+0-9.eE]+)\s*;", re.MULTILINE)


@dataclass(frozen=True)
class RapidTarget:
    """A robtarget as written: ``trans`` (mm), ``rot`` (quaternion w, x, y, z), ``conf`` [cf1, cf4, cf6, cfx],
    ``extax`` (deg, 9E9 where unused)."""

    trans: np.ndarray
    rot: np.ndarray
    conf: tuple[int, ...]
    extax: tuple[float, ...]


@dataclass(frozen=True)
class RapidSwitch:
    """A TriggIO of a TriggJ course move: ``move`` (the move's index among the course moves, which is the
    trajectory knot its segment starts from), ``distance`` (mm from the move's start), the group output
    ``group`` and the ``value`` it is set to, the move's robtarget ``target``."""

    move: int
    distance: float
    group: str
    value: int
    target: str


@dataclass(frozen=True)
class RapidHeat:
    """A heater TriggIO (``\\AOp``) of a TriggJ course move: ``move`` as for :class:`RapidSwitch`, the analog
    ``output``, the ``value`` it is set to, the move's robtarget ``target``."""

    move: int
    output: str
    value: float
    target: str


@dataclass(frozen=True)
class RapidProgram:
    """What a RAPID module says: course knots (t from the \\T times, radians and metres: :attr:`axes`), approach
    and retract points; the tow switchings and the triggered moves' robtargets (by name)."""

    t: np.ndarray
    q: np.ndarray
    approach: np.ndarray
    retract: np.ndarray
    switches: tuple[RapidSwitch, ...] = ()
    robtargets: dict[str, RapidTarget] = field(default_factory=dict)
    heat: tuple[RapidHeat, ...] = ()
    axes: tuple[str, ...] = ()
    """The cell's axes the jointtargets give, the columns of q (the robot's, and the external axes not 9E9)."""


_CALL = re.compile(r"^\s*(\w+)\s*;\s*$", re.MULTILINE)
_UNUSED_VALUE = 9e8        # 9E9 as read; no axis value comes near it


def read_modules(files: dict[str, str], name: str, dof: int, axes: tuple[str, ...] | None = None,
                 external: dict[str, int] | None = None) -> RapidProgram:
    """Parse the modules written by :func:`emit` back, parts in the order the main module calls them
    (``axes``, ``external``: as for :func:`read`)."""
    return read(module_text(files, name), dof, axes, external)


def read_robtargets(mod: str) -> dict[str, RapidTarget]:
    """Every ``CONST robtarget`` of module text, by name."""
    out = {}
    for m in _ROBTARGET.finditer(mod):
        trans, rot, conf, extax = ([v.strip() for v in g.split(",")] for g in m.groups()[1:])
        out[m.group(1)] = RapidTarget(np.array([float(v) for v in trans]), np.array([float(v) for v in rot]),
                                      tuple(int(v) for v in conf), tuple(float(v) for v in extax))
    return out


def _move_triggers(mod: str) -> list[tuple[int, str, re.Match]]:
    """(course move index, the move's robtarget, its TriggIO) for every trigger a TriggJ course move names, in
    order, from module text written by :func:`emit` or :func:`emit_ply` (parts concatenated in order); the
    index counts every timed move (course and link moves alike)."""
    events = sorted([(m.start(), "io", m) for m in _TRIGGIO.finditer(mod)] +
                    [(m.start(), "move", m) for m in _MOVE.finditer(mod)], key=lambda e: e[0])
    pending: dict[str, re.Match] = {}
    course = 0
    out = []
    for _, kind, m in events:
        if kind == "io":
            pending[m.group(1).upper()] = m
            continue
        if m.group(4) is None:
            continue
        if m.group(1) == "TriggJ":
            used = re.findall(r"(?:^|\\T\d:=)\s*(\w+)", m.group(5).split(",")[1].strip())
            for trig in used:
                if trig.upper() not in pending:
                    raise PostError(f"TriggJ {m.group(2)} names the triggdata {trig}, which no TriggIO before it sets")
                out.append((course, m.group(2), pending[trig.upper()]))
        course += 1
    return out


def read_switches(mod: str) -> tuple[RapidSwitch, ...]:
    """The TriggIO switchings on a group output (``\\GOp``) of module text, each on the course move whose
    trigger arguments name it (:func:`_move_triggers`)."""
    return tuple(RapidSwitch(move, float(io.group(2)), io.group(4), int(float(io.group(5))), target)
                 for move, target, io in _move_triggers(mod) if io.group(3) == "GOp")


def read_heat(mod: str) -> tuple[RapidHeat, ...]:
    """The heater's TriggIO (``\\AOp``) of module text, each on the course move whose trigger arguments name
    it."""
    return tuple(RapidHeat(move, io.group(4), float(io.group(5)), target)
                 for move, target, io in _move_triggers(mod) if io.group(3) == "AOp")


def read_sync(mod: str) -> tuple[tuple[int, str, int, str], ...]:
    """The sync output's TriggIO (``\\DOp``) of module text: (course move, output, value, the move's
    robtarget), each on the move whose trigger arguments name it."""
    return tuple((move, io.group(4), int(float(io.group(5))), target)
                 for move, target, io in _move_triggers(mod) if io.group(3) == "DOp")


def module_text(files: dict[str, str], name: str) -> str:
    """The text of a program's modules, parts in the order the main module calls them."""
    main = files[f"{name}.mod"]
    modules = [c.removesuffix(ROUTINE_SUFFIX) for c in _CALL.findall(main)]
    modules = [m for m in modules if f"{m}.mod" in files]
    return "\n".join(files[f"{m}.mod"] for m in modules) if modules else main


def read(mod: str, dof: int, axes: tuple[str, ...] | None = None, external: dict[str, int] | None = None
         ) -> RapidProgram:
    """Parse module text written by :func:`emit` back (the round trip of the tests); a TriggJ move's knot is
    the jointtarget of its robtarget's name without the suffix (jPnT -> jPn). Axis values: rax_1 .. rax_dof,
    then the external axes of the cell's ``axes`` (default A1..A<dof>, E1) that are not 9E9, in the cell's
    order, each from eax_a .. eax_f by its number in ``external`` (:attr:`Cell.external_axes`, default 1, 2,
    ... in order), a linear one from mm; the robot's only when they are 9E9 (a positioner on its own
    drive)."""
    axes = tuple(f"A{i + 1}" for i in range(dof)) + ("E1",) if axes is None else tuple(axes)
    external = ({a: k + 1 for k, a in enumerate(axes[dof:])} if external is None else external)
    slots = [(a, external[a] - 1) for a in axes[dof:] if a in external]
    targets, given = {}, {}
    for m in _TARGET.finditer(mod):
        robot = [float(v) for v in m.group(2).split(",")]
        eax = [float(v) for v in m.group(3).split(",")]
        held = [(a, eax[k]) for a, k in slots if k < len(eax) and eax[k] < _UNUSED_VALUE]
        given[m.group(1)] = tuple(axes[:dof]) + tuple(a for a, _ in held)
        targets[m.group(1)] = np.array(list(np.radians(robot[:dof]))
                                       + [v / 1000.0 if is_linear(a) else math.radians(v) for a, v in held])
    if len(set(given.values())) > 1:
        full, short = max(given.values(), key=len), min(given.values(), key=len)
        missing = ", ".join(f"eax_{EAX[external[a] - 1]} ({a})" for a in full if a not in short)
        raise PostError(f"the module's jointtargets do not all give the external axes: some hold 9E9 in {missing}")
    moves = [(m.group(2) if m.group(1) == "MoveAbsJ" else m.group(2).removesuffix(ROBTARGET_SUFFIX),
              None if m.group(4) is None else float(m.group(4))) for m in _MOVE.finditer(mod)]
    timed = [(n, t) for n, t in moves if t is not None]
    untimed = [n for n, t in moves if t is None]
    if len(untimed) != 3 or not timed:
        raise PostError("not a fiberpost RAPID course module (approach, start, timed course, retract)")
    t = np.concatenate([[0.0], np.cumsum([t for _, t in timed])])
    q = np.array([targets[untimed[1]]] + [targets[n] for n, _ in timed])
    return RapidProgram(t, q, targets[untimed[0]], targets[untimed[2]], read_switches(mod), read_robtargets(mod),
                        read_heat(mod), given[untimed[0]])
