"""KUKA KRL (KSS 8.x): a .src and a .dat of the same name, the course as a PTP_SPLINE block of SPTP E6AXIS points
(AXIS points, the robot's axes only, when every redundant axis is on its own drive).

Segment times are imposed with TIME_BLOCK: after each SPTP its segment's
planned time in seconds as ``TIME_BLOCK PART``, and the course time, their
sum, as ``TIME_BLOCK END``. The controller shares the block's total time out
in proportion to the parts (KSS 8.x normalizes them by their sum), so writing
seconds that add up to the total reproduces the knot times whether the parts
are read as seconds or as weights. A block starts with an SPTP to the point where
the robot stands (a zero-length segment), then ``TIME_BLOCK START``, as public
generators write it: so every timed segment lies between START and END.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..cell import Cell
from ..geometry import matrix_to_euler_zyx
from ..trajectory import Trajectory
from ..units import is_linear
from .names import program_names
from .base import (PostError, PostOptions, ProgramPoint, Templates, check_files, check_points, pack_units,
                   external_slots, own_drive_axes, own_drive_words, part_names, part_views, ply_parts, program_points,
                   program_units, ready_inputs, split_ply_parts)

MAX_LINES = None
"""KUKA documents no line limit per file: a program is split only when --max-lines asks for it (RoboDK's KRC4 post
splits at 1400 or 2500 lines by habit). A spline block may not span a routine call, so a part ends only where the
motion stops."""
PROGRAM_BYTES = 4_000_000
"""All files of a program together: a KR C4 holds about 4 MB of program data in memory (robot-forum.com thread
49620, an integrator's report; KUKA publishes no figure). Splitting does not help: every part stays loaded."""
_BYTES_SOURCE = " (about 4 MB of program data on a KR C4, README: Controller limits)"
SAFE_PERCENT = 20          # approach and retract speed, % of the axis limits
ADVANCE = 3
OVERRIDE_INTERRUPT = 21
"""The priority of the override's interrupt (a positioner on its own drive); 3 is the INI fold's $STOPMESS, and
KSS leaves 1, 2, 4..39 and 81..128 to the user."""
READY_INTERRUPT = 22
"""The priority of the positioner_ready input's interrupt."""
COURSE_FLAG = "FP_COURSE_ON"
"""The global BOOL the program holds TRUE through each synchronized block; the submit interpreter's user loop
makes signals.running of it (:func:`sps_lines`), declared in $CONFIG.DAT."""


def e6axis(point: ProgramPoint, cell: Cell) -> str:
    """The point's E6AXIS (or AXIS) aggregate: A1..An, then the external axes E1..E6 the controller drives by
    their numbers (:attr:`Cell.external_axes`: none for a positioner on its own drive), 3 decimals of a degree
    (of a mm for a linear axis: KRL takes linear external axes in mm)."""
    robot = [f"{a} {v:.3f}" for a, v in zip(cell.axes[:cell.robot_dof], point.values)]
    return "{" + ", ".join(robot + [f"E{n} {point.values[j]:.3f}" for n, _, j in external_slots(cell)]) + "}"


def emit(cell: Cell, traj: Trajectory, options: PostOptions = PostOptions(), switches: tuple | None = None
         ) -> dict[str, str]:
    """The program files as text, checked: ``NAME.src`` and ``NAME.dat``, or, when the program is longer
    than the line limit, a main ``NAME.src`` calling parts ``NAME_1`` .. ``NAME_k`` (each a .src and a .dat),
    split where the motion stops. ``switches`` (:func:`fiberpost.tows.tow_switches`): the tows' outputs
    switched by spline triggers on the course's segments, which then replace the feed and cut outputs."""
    checked = program_names(cell, options.name, "krl", tows=bool(switches))
    name = checked["program"]
    max_lines = options.max_lines or MAX_LINES
    points = program_points(cell, traj, "XP", "XAPPROACH", "XRETRACT", options.collision)
    check_points(cell, points, traj)
    outputs = _outputs(checked["signals"], checked.get("tow_outputs") if switches else None)
    triggers = _triggers(switches, checked.get("tow_outputs"), "XP")
    heat = _heat(cell, traj, "XP")

    def view(p: ProgramPoint) -> dict:
        literal = e6axis(p, cell)
        return {"name": p.name, "e6axis": literal, "seconds": p.seconds,
                "ref": literal if options.inline_points else p.name, "triggers": triggers.get(p.name, []),
                "heat": heat.get(p.name)}

    units = program_units(points, traj)
    for unit in units:
        if unit["kind"] == "course":
            unit["duration"] = float(sum(p.seconds for p in unit["points"][1:]))
            unit["views"] = [view(p) for p in unit["points"]]
    approach, start, retract = view(points.approach), view(points.course[0]), view(points.retract)
    env = Templates("krl", options.templates)
    common = {
        "cell": checked["cell"], "generator": f"fiberpost {__version__}", "knots": len(points.course),
        "duration": float(sum(p.seconds for p in points.course)), "points_in_dat": not options.inline_points,
        "approach": approach, "start": start, "retract": retract, **outputs,
        "safe_percent": SAFE_PERCENT, "advance": ADVANCE, **_setup(cell), "heater": checked.get("heater"),
        "speed_scale": options.speed_scale, "guards": _guards(cell, checked),
    }

    def used(part: list[dict]) -> list[dict]:
        out = []
        for unit in part:
            if unit["kind"] == "approach":
                out += [approach, start]
            elif unit["kind"] == "course":
                out += unit["views"]          # the first: where the block starts, the robot standing there
            else:
                out.append(retract)
        return _unique(out)

    def render(file_name: str, part: list[dict], number: int | None, count: int) -> dict[str, str]:
        units_view = [dict(u, points=u["views"]) if u["kind"] == "course" else u for u in part]
        context = dict(common, name=file_name, units=units_view, part=number, parts=count, points=used(part))
        return {f"{file_name}.src": env.render("program.src.j2", context),
                f"{file_name}.dat": env.render("program.dat.j2", context)}

    single = render(name, units, None, 1)
    if max_lines is None or max(text.count("\n") for text in single.values()) <= max_lines:
        check_files(single, max_lines, None, PROGRAM_BYTES, _BYTES_SOURCE)
        return _with_sps(single, name, common["guards"], checked)
    lines = lambda part: [t.count("\n") for t in render(name, part, 1, 1).values()]  # noqa: E731
    parts = pack_units(units, lines, max_lines, "KRL part")
    names = part_names(name, len(parts), 24)
    files = {f"{name}.src": env.render("main.src.j2", dict(common, name=name, part_names=names)),
             f"{name}.dat": env.render("program.dat.j2", dict(common, name=name, points=[]))}
    for k, (part_name, part) in enumerate(zip(names, parts), start=1):
        files.update(render(part_name, part, k, len(parts)))
    check_files(files, max_lines, None, PROGRAM_BYTES, _BYTES_SOURCE)
    return _with_sps(files, name, common["guards"], checked)


def _unique(points: list[dict]) -> list[dict]:
    """The points a file declares, each once (a block's first point is the previous block's or the start's)."""
    return list({p["name"]: p for p in points}.values())


def _frame(t: np.ndarray) -> str:
    """A KRL FRAME literal of a 4x4 transform: X, Y, Z in mm, A, B, C in degrees (Z-Y-X Euler angles)."""
    a, b, c = np.degrees(matrix_to_euler_zyx(t[:3, :3])) + 0.0
    x, y, z = t[:3, 3] * 1000.0 + 0.0
    return f"{{X {x:.3f}, Y {y:.3f}, Z {z:.3f}, A {a:.4f}, B {b:.4f}, C {c:.4f}}}"


def _setup(cell: Cell) -> dict:
    """What the header sets from the cell: the tool frame ($TOOL, flange -> TCP) and its load ($LOAD: mass,
    centre of gravity with axes along the flange's, principal moments of inertia)."""
    slots = external_slots(cell)
    cog = np.eye(4)
    cog[:3, 3] = cell.tool_cog
    jx, jy, jz = cell.tool_inertia
    return {"tool": {"frame": _frame(cell.tcp),
                     "load": f"{{M {cell.tool_mass:.3f}, CM {_frame(cog)}, J {{X {jx:.6f}, Y {jy:.6f}, Z {jz:.6f}}}}}"},
            "robot_axes": cell.robot_dof, "external_axes": bool(slots),
            "external_numbers": [n for n, _, _ in slots], "axes_note": _axes_note(cell, slots),
            "own_drives_note": own_drive_words(cell)["axes"] if own_drive_axes(cell) else None,
            "axis_type": "E6AXIS" if slots else "AXIS"}


def _axes_note(cell: Cell, slots: tuple) -> str:
    """What the points hold, for the program's comment: "degrees (A1..A6, E1)" on a cell of one external
    axis E1, else each external axis with the cell's axis it carries, the linear ones' unit said, and the axes
    on their own drives."""
    if [(n, a) for n, a, _ in slots] == [(1, "E1")] and not own_drive_axes(cell):
        return "degrees (A1..A6, E1)"
    linear = [a for _, a, _ in slots if is_linear(a)]
    carried = "".join(f", E{n} = {a}" for n, a, _ in slots)
    own = f"; {own_drive_words(cell)['axes']}, streamed on CAN" if own_drive_axes(cell) else ""
    return f"degrees{''.join(f', {a} in mm' for a in linear)} (A1..A{cell.robot_dof}{carried}){own}"


def _guards(cell: Cell, checked: dict) -> dict | None:
    """The interlocks of the axes on their own drives (None when the controller drives every axis): the
    override's interrupt; the positioner_ready inputs (``readies``: one per drive, each with its interrupt,
    22, 23, ...; ``ready`` and ``not_ready``: the first's number and interrupt, or None); whether
    signals.running is made of the program's flag; and the comments' words for the drives
    (:func:`own_drive_words`), docs/programs.md, operational interlocks."""
    if not own_drive_axes(cell):
        return None
    readies = [dict(r, interrupt=READY_INTERRUPT + k) for k, r in enumerate(ready_inputs(cell, checked["ready"]))]
    return {"override": OVERRIDE_INTERRUPT, "not_ready": READY_INTERRUPT,
            "ready": readies[0]["input"] if readies else None, "readies": readies,
            "ready_keys": " or ".join(r["key"] for r in readies), "running": "running" in checked["signals"],
            "words": own_drive_words(cell)}


def sps_lines(running: int) -> str:
    """``NAME_sps.txt``: what the cell's controller needs for signals.running (output ``running``), held by the
    submit interpreter, so that it falls however the robot stops, not by the program alone."""
    return (f"; fiberpost: signals.running = $OUT[{running}], held by the submit interpreter (not the program).\n"
            f"; 1. In KRC:\\R1\\System\\$CONFIG.DAT, section USER GLOBALS, declare the program's flag:\n"
            f"DECL BOOL {COURSE_FLAG}=FALSE\n"
            f"; 2. In KRC:\\R1\\System\\SPS.SUB, in the user PLC section of the LOOP, add:\n"
            f"$OUT[{running}] = {COURSE_FLAG} AND $PRO_ACT AND NOT $ROB_STOPPED\n"
            f"; {COURSE_FLAG}: TRUE through each synchronized block of the program; $PRO_ACT: a program is "
            "running; $ROB_STOPPED: the robot stands. The output falls when the robot stops, however it stops.\n")


def _with_sps(files: dict[str, str], name: str, guards: dict | None, checked: dict) -> dict[str, str]:
    """The program's files and, for signals.running, ``NAME_sps.txt`` (:func:`sps_lines`) beside them."""
    if guards and guards["running"]:
        files[f"{name}_sps.txt"] = sps_lines(checked["signals"]["running"])
    return files


def _outputs(signals: dict[str, int], tow_outputs: list[int] | None = None) -> dict[str, list]:
    """The process outputs (checked, :func:`names.program_names`) switched at the course's start, end and after
    the retract, and the sync output set when the robot stands at the start of the first timed block (reset
    after the retract). With ``tow_outputs`` (a course with tows), the tows' outputs replace feed and cut:
    every one off before the approach and after the retract (the triggers switch them along the course)."""
    feed, cut, compaction = (signals.get(k) for k in ("feed", "cut", "compaction"))
    if tow_outputs is not None:
        off = [(o, "FALSE") for o in tow_outputs]
        return {"sync": signals.get("sync"), "tows_off": off,
                "at_start": [(compaction, "TRUE")] if compaction is not None else [],
                "at_end": [(compaction, "FALSE")] if compaction is not None else [], "after_retract": off}
    return {"sync": signals.get("sync"), "tows_off": [],
            "at_start": [(o, "TRUE") for o in (compaction, feed) if o is not None],
            "at_end": [(o, v) for o, v in ((cut, "TRUE"), (feed, "FALSE"), (compaction, "FALSE")) if o is not None],
            "after_retract": [(cut, "FALSE")] if cut is not None else []}


def _triggers(switches: tuple | None, tow_outputs: list[int] | None, prefix: str) -> dict[str, list[dict]]:
    """The spline triggers of each course point (by name): a switching on the segment from knot k is written
    before the SPTP to knot k + 1, ``ONSTART`` (its distance from the segment's start point, knot k), in mm of
    TCP travel, ``DELAY = 0`` (the head's own delay is in the distance already)."""
    if not switches:
        return {}
    if tow_outputs is None:
        raise PostError("the course has tows and the cell no [controller] tow_outputs (the first of the tows' "
                        "outputs, $OUT[n] .. $OUT[n + tows - 1])")
    out: dict[str, list[dict]] = {}
    for sw in switches:
        out.setdefault(f"{prefix}{sw.knot + 2}", []).append(
            {"path": f"{sw.travel_mm:.{TRIGGER_DECIMALS}f}", "output": tow_outputs[sw.tow - 1],
             "value": "TRUE" if sw.on else "FALSE", "tow": sw.tow, "kind": sw.kind})
    return out


TRIGGER_DECIMALS = 3
HEAT_DECIMALS = 4


def heater_commands(cell: Cell, traj: Trajectory) -> np.ndarray:
    """The heater's command at every knot (K,): ``[heater] at_layup_speed`` times the head's speed over the part
    at the knot over the lay-up speed (the heat per millimetre of tow stays the same when the head slows),
    rounded as printed."""
    from ..check import tcp_speed

    speed = tcp_speed(cell, traj.spline(), traj.t, traj.t[-1])
    return np.round(cell.heater.at_layup_speed * speed / cell.layup_speed, HEAT_DECIMALS) + 0.0


def _heat(cell: Cell, traj: Trajectory, prefix: str) -> dict[str, str]:
    """The heater's command written before the SPTP to each course point (by name), for the segment it ends
    (from knot k, its start, ONSTART at PATH = 0); {} without a [heater]."""
    if cell.heater is None:
        return {}
    values = heater_commands(cell, traj)
    return {f"{prefix}{k + 2}": f"{v:.{HEAT_DECIMALS}f}" for k, v in enumerate(values[:-1])}


def emit_ply(cell: Cell, courses: list[Trajectory], links: list, options: PostOptions = PostOptions(),
             switches: list[tuple] | None = None) -> dict[str, str]:
    """A ply's program, checked: a main ``NAME.src`` calling one part ``NAME_k`` per course in order (each a
    .src and a .dat); part k moves from course k - 1's end to its start with the planned linking moves
    (timed spline blocks like the course), lays the course and switches the outputs at its ends.
    ``switches`` (one tuple per course, :func:`fiberpost.tows.tow_switches`): the tows' outputs switched by
    spline triggers along each course, every one off through the links."""
    checked = program_names(cell, options.name, "krl", tows=bool(switches))
    name = checked["program"]
    max_lines = options.max_lines or MAX_LINES
    outputs = _outputs(checked["signals"], checked.get("tow_outputs") if switches else None)
    triggers: dict[str, list[dict]] = {}
    for k, course in enumerate(switches or ()):
        triggers.update(_triggers(course, checked.get("tow_outputs"), f"XC{k + 1}P"))
    heat: dict[str, str] = {}
    for k, course in enumerate(courses):
        heat.update(_heat(cell, course, f"XC{k + 1}P"))

    def view(p: ProgramPoint | None) -> dict | None:
        if p is None:
            return None
        literal = e6axis(p, cell)
        return {"name": p.name, "e6axis": literal, "seconds": p.seconds,
                "ref": literal if options.inline_points else p.name, "triggers": triggers.get(p.name, []),
                "heat": heat.get(p.name)}

    env = Templates("krl", options.templates)
    parts = ply_parts(cell, courses, links, "X", options.collision)
    common = {"cell": checked["cell"], "generator": f"fiberpost {__version__}",
              "points_in_dat": not options.inline_points, **outputs, "safe_percent": SAFE_PERCENT,
              "advance": ADVANCE, **_setup(cell), "heater": checked.get("heater"), "knots": sum(p.knots for p in parts),
              "duration": float(sum(p.duration for p in parts)), "speed_scale": options.speed_scale,
              "guards": _guards(cell, checked)}

    def render(file_name: str, part, units: list[dict], k: int, count: int) -> dict[str, str]:
        _, used = part_views(part, view, units)
        used = _unique(used + [u["views"][0] for u in units if u["kind"] == "course"])
        context = dict(common, name=file_name, units=units, part=k, parts=count, points=used,
                       approach=view(part.approach), start=view(part.start), retract=view(part.retract),
                       knots=part.knots, duration=part.duration)
        return {f"{file_name}.src": env.render("program.src.j2", context),
                f"{file_name}.dat": env.render("program.dat.j2", context)}

    def lines(part, units: list[dict]) -> list[int]:
        return [text.count("\n") for text in render(name, part, units, 1, 1).values()]

    # A course's part longer than --max-lines is split as one course's program is: where the motion stops.
    groups = split_ply_parts(parts, view, lines, max_lines, "KRL part", moving=False)

    def program(main: str, chosen: list, number: int, count: int) -> dict[str, str]:
        names = part_names(main, len(chosen), 24)
        context = dict(common, name=main, part_names=names, program=number, programs=count,
                       knots=sum(part.knots for part, _ in chosen),
                       duration=float(sum(part.duration for part, _ in chosen)))
        files = {f"{main}.src": env.render("main.src.j2", context),
                 f"{main}.dat": env.render("program.dat.j2", dict(context, points=[]))}
        for k, (part_name, (part, units)) in enumerate(zip(names, chosen), start=1):
            files.update(render(part_name, part, units, k, len(chosen)))
        return files

    files = program(name, groups, 1, 1)
    if sum(len(text.encode("utf-8")) for text in files.values()) <= PROGRAM_BYTES:
        check_files(files, max_lines, None, PROGRAM_BYTES, _BYTES_SOURCE)
        return _with_sps(files, name, common["guards"], checked)
    # More than a controller holds: programs run one after another, each within the limit, split where a link
    # starts (at rest at a course's end, where the previous program leaves the robot).
    sizes = [sum(len(text.encode("utf-8")) for text in render(name + "_1_1", part, units, 1, 1).values())
             for part, units in groups]
    runs: list[list[int]] = [[]]
    for g, size in enumerate(sizes):
        starts_link = bool(groups[g][1]) and groups[g][1][0].get("label", "").startswith("Link")
        reserve = _MAIN_BYTES + _CALL_BYTES * (len(runs[-1]) + 1)     # the main program calling the parts
        if runs[-1] and starts_link and sum(sizes[i] for i in runs[-1]) + size > PROGRAM_BYTES - reserve:
            runs.append([])
        runs[-1].append(g)
    names = part_names(name, len(runs), 22)
    files = {}
    for j, (main, run) in enumerate(zip(names, runs), start=1):
        chosen = [groups[g] for g in run]
        if j > 1:                      # block coincidence where the robot stands, before the link's spline
            part, units = chosen[0]
            here = units[0]["views"][0]
            chosen[0] = (part, [{"kind": "resume", "views": [here], "point": here, "after": names[j - 2]}]
                         + list(units))
        own = program(main, chosen, j, len(runs))
        check_files(own, max_lines, None, PROGRAM_BYTES, _BYTES_SOURCE)
        files.update(own)
    return _with_sps(files, name, common["guards"], checked)


_MAIN_BYTES = 2_000     # a split ply's main program: its header and footer (.src and .dat) ...
_CALL_BYTES = 40        # ... and a line per part it calls


_E6AXIS = re.compile(r"\{([^}]*)\}")
_DECL = re.compile(r"^\s*DECL\s+(?:E6AXIS|AXIS)\s+(\w+)\s*=\s*(\{[^}]*\})", re.IGNORECASE | re.MULTILINE)
_SPTP = re.compile(r"^\s*(SPTP|PTP)\s+(\{[^}]*\}|\w+)", re.IGNORECASE)
_PART = re.compile(r"^\s*TIME_BLOCK\s+PART\s*=\s*([-+0-9.eE]+)", re.IGNORECASE)
_START = re.compile(r"^\s*TIME_BLOCK\s+START\b", re.IGNORECASE)
_END = re.compile(r"^\s*TIME_BLOCK\s+END\s*=\s*([-+0-9.eE]+)", re.IGNORECASE)
_HEAT = re.compile(r"^\s*TRIGGER\s+WHEN\s+PATH\s*=\s*0(?:\.0*)?\s+ONSTART\s+DELAY\s*=\s*0\s+DO\s+\$ANOUT\[(\d+)\]\s*=\s*"
                   r"([-+0-9.eE]+)", re.IGNORECASE)
_SYNC = re.compile(r"^\s*TRIGGER\s+WHEN\s+PATH\s*=\s*0\s+ONSTART\s+DELAY\s*=\s*0\s+DO\s+\$OUT\[(\d+)\]\s*=\s*TRUE\s*"
                   r";\s*sync\b", re.IGNORECASE)
_TRIGGER = re.compile(r"^\s*TRIGGER\s+WHEN\s+PATH\s*=\s*([-+0-9.eE]+)\s*(ONSTART)?\s+DELAY\s*=\s*([-+0-9]+)\s+"
                      r"DO\s+\$OUT\[(\d+)\]\s*=\s*(TRUE|FALSE)", re.IGNORECASE)


@dataclass(frozen=True)
class KrlProgram:
    """What a KRL program says: the course knots (t from the TIME_BLOCK parts, axis values in radians and
    metres: the axes the program prints, :attr:`axes`, without E1 for a positioner on its own drive), the
    approach and retract points and the blocks' total time."""

    t: np.ndarray
    q: np.ndarray
    approach: np.ndarray
    retract: np.ndarray
    total: float
    triggers: tuple[tuple[int, float, float, int, bool], ...] = ()
    """Spline triggers on the course: (knot the segment starts at, PATH mm from it, DELAY s, output, value)."""
    heat: tuple[tuple[int, int, float], ...] = ()
    """The heater's commands: (knot the segment starts at, analog output, value)."""
    sync: tuple[tuple[int, int], ...] = ()
    """The sync output's triggers (a positioner on its own drive): (knot the segment starts at, output)."""
    axes: tuple[str, ...] = ()
    """The cell's axes the points give, the columns of q (the robot's, and the external axes a point holds)."""


def default_external(axes: tuple[str, ...]) -> dict[str, int]:
    """The external axis numbers of a cell's ``axes`` without a ``[controller] external_axes``: every axis after
    the robot's A1..An, 1, 2, ... in order (:attr:`Cell.external_axes`)."""
    return {a: k + 1 for k, a in enumerate(a for a in axes if not re.fullmatch(r"A\d+", a))}


def _components(axes: tuple[str, ...], external: dict[str, int] | None) -> list[tuple[str, str]]:
    """(the point component, the cell's axis) of every axis in ``axes`` order: A1..An as named, the external
    axes as E<number> (``external``, default :func:`default_external`); axes without a number are not read."""
    external = default_external(axes) if external is None else external
    return [(a, a) if re.fullmatch(r"A\d+", a) else (f"E{external[a]}", a) for a in axes
            if re.fullmatch(r"A\d+", a) or a in external]


def _parse_e6axis(text: str, components: list[tuple[str, str]]) -> tuple[tuple[str, ...], np.ndarray]:
    """The axes the aggregate gives and their values (rad, m for a linear axis from mm), in ``components``
    order: an AXIS point of a program whose positioner is on its own drive has no E1."""
    fields = {}
    for item in _E6AXIS.match(text.strip()).group(1).split(","):
        key, value = item.split()
        fields[key.upper()] = float(value)
    given = [(c, a) for c, a in components if c in fields]
    return (tuple(a for _, a in given),
            np.array([fields[c] / 1000.0 if is_linear(a) else math.radians(fields[c]) for c, a in given]))


_RESUME = "; where the previous program ends"
_CALL = re.compile(r"^\s*(\w+)\(\)\s*$", re.MULTILINE)


def read(files: dict[str, str], name: str, axes: tuple[str, ...], external: dict[str, int] | None = None
         ) -> KrlProgram:
    """Parse a program written by :func:`emit` or :func:`emit_ply` back, parts in the order the main program
    calls them; a ply split into programs ``NAME_1``, ``NAME_2``, ... is read as one, in that order. The axis
    values are those of the cell's ``axes`` the points give, in that order (all of them, or the robot's only
    when no point has an external axis); ``external`` (:attr:`Cell.external_axes`, default
    :func:`default_external`) says which of E1..E6 carries which axis, a linear one in mm.

    A block's SPTPs before its ``TIME_BLOCK START`` move to where the robot stands (the block's start): no
    course knot; each knot after it takes its time from the ``TIME_BLOCK PART`` that follows it."""
    mains = [name]
    if f"{name}.src" not in files:
        mains = []
        while f"{name}_{len(mains) + 1}.src" in files:
            mains.append(f"{name}_{len(mains) + 1}")
    if not mains:
        raise PostError(f"no program {name}.src (or {name}_1.src) among the files")
    sources = []
    for main_name in mains:
        main = files[f"{main_name}.src"]
        calls = [c for c in _CALL.findall(main) if f"{c}.src" in files]
        sources += ([(files[f"{c}.src"], files.get(f"{c}.dat", "")) for c in calls]
                    or [(main, files.get(f"{main_name}.dat", ""))])
    components = _components(axes, external)
    moves, blocks, total = [], [], 0.0
    triggers, pending, heat, heat_pending, sync, sync_pending = [], [], [], [], [], []
    for src, dat in sources:
        declared = {m.group(1).upper(): m.group(2) for m in _DECL.finditer(dat)}
        block = None
        for line in src.splitlines():
            stripped = line.strip().upper()
            if stripped.startswith("PTP_SPLINE"):
                block, timed = [], False
                continue
            if _START.match(line) is not None and block is not None:
                timed = True
                continue
            if stripped.startswith("ENDSPLINE"):
                blocks.append(block)
                block = None
                continue
            if (m := _HEAT.match(line)) is not None and block is not None:
                heat_pending.append((int(m.group(1)), float(m.group(2))))
                continue
            if (m := _SYNC.match(line)) is not None and block is not None:
                sync_pending.append(int(m.group(1)))
                continue
            if (m := _TRIGGER.match(line)) is not None and block is not None:
                if m.group(2) is None:
                    raise PostError(f"a spline trigger without ONSTART: {line.strip()!r} (fiberpost writes each "
                                    "one from the start point of its segment)")
                pending.append((float(m.group(1)), int(m.group(3)) / 1000.0, int(m.group(4)),
                                m.group(5).upper() == "TRUE"))
                continue
            if (m := _SPTP.match(line)) is not None:
                if _RESUME in line or (block is not None and not timed):   # where the robot stands: no knot
                    continue
                if block is not None:
                    knot = sum(len(b) for b in blocks) + len(block)     # the course knot this segment starts at
                    triggers += [(knot, *p) for p in pending]
                    heat += [(knot, *h) for h in heat_pending]
                    sync += [(knot, o) for o in sync_pending]
                    pending, heat_pending, sync_pending = [], [], []
                ref = m.group(2)
                literal = ref if ref.startswith("{") else declared.get(ref.upper())
                if literal is None:
                    raise PostError(f"point {ref} is used but not declared in the .dat")
                (moves if block is None else block).append([_parse_e6axis(literal, components), None])
            elif (m := _PART.match(line)) is not None and block:
                block[-1][1] = float(m.group(1))
            elif (m := _END.match(line)) is not None:
                total += float(m.group(1))
    if len(moves) != 3 or not blocks or any(p[1] is None for b in blocks for p in b):
        raise PostError("not a fiberpost KRL course program (approach, start, spline blocks, retract)")
    given = {p[0][0] for p in moves + [p for b in blocks for p in b]}
    if len(given) != 1:
        first, other = sorted(given, key=len)[-1], sorted(given, key=len)[0]
        missing = [a for a in first if a not in other]
        raise PostError("the program's points do not all give the same axes (some without "
                        f"{', '.join(_component_name(a, components) for a in missing) or 'some axis'})")
    course = [p for b in blocks for p in b]
    t = np.concatenate([[0.0], np.cumsum([p[1] for p in course])])
    q = np.array([moves[1][0][1]] + [p[0][1] for p in course])
    return KrlProgram(t, q, moves[0][0][1], moves[2][0][1], total, tuple(triggers), tuple(heat), tuple(sync),
                      given.pop())


def _component_name(axis: str, components: list[tuple[str, str]]) -> str:
    """An axis as a point names it: ``A1``, or ``E2 (T1)`` for an external axis carrying the cell's T1."""
    component = dict((a, c) for c, a in components)[axis]
    return axis if component == axis else f"{component} ({axis})"
