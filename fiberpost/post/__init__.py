"""Post-processors: robot programs from a trajectory, one module and one template folder per target.

Every target module has ``emit(cell, trajectory, options) -> {file name: text}``
(checked before anything is returned) and a ``read`` that parses its programs
back for the round-trip tests.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from ..cell import Cell
from ..task import Task
from ..tows import tow_switches
from ..trajectory import Trajectory
from ..units import to_user_array, unit
from . import krl, rapid
from .names import VENDOR_LANGUAGES, program_names
from .base import AXIS_DECIMALS, TIME_DECIMALS, PostError, PostOptions, program_axes

TARGETS = {"krl": krl, "rapid": rapid}
VENDOR_TARGETS = VENDOR_LANGUAGES

__all__ = ["PostError", "PostOptions", "TARGETS", "VENDOR_TARGETS", "check_names", "krl", "post_ply", "post_program",
           "program_axis_problems", "program_files", "program_process_problems", "rapid", "rapid_ply_problems",
           "read_program", "target_for"]


def target_for(cell: Cell, target: str | None = None) -> str:
    """The target asked for, or the one of the cell's [controller] vendor."""
    if target is not None:
        if target not in TARGETS:
            raise PostError(f"unknown target {target!r} (known: {', '.join(TARGETS)})")
        return target
    vendor = str(cell.controller.get("vendor", "")).lower()
    if vendor not in VENDOR_TARGETS:
        raise PostError(f"{cell.path}: [controller] vendor {vendor or '(missing)'!r} names no target "
                        f"(known vendors: {', '.join(VENDOR_TARGETS)}); give --target")
    return VENDOR_TARGETS[vendor]


def check_names(cell: Cell, target: str | None = None, options: PostOptions = PostOptions(),
                tows: bool = False) -> None:
    """The names the cell's programs would print checked before planning (``run``, ``ply``), when a program
    will be written (a target given or the cell's [controller] vendor): the refusal comes before the work.
    ``tows``: the program switches tows (the course has them), so ``[controller] tow_outputs`` too."""
    from .names import VENDOR_LANGUAGES, program_names

    if target is not None or "vendor" in cell.controller:
        program_names(cell, options.name, target_for(cell, target), tows=tows)


def post_program(cell: Cell, traj: Trajectory, target: str | None = None,
                 options: PostOptions = PostOptions(), task: Task | None = None) -> tuple[str, dict[str, str]]:
    """The target used and its program files for the trajectory. With the ``task`` of a course with tows
    (:mod:`fiberpost.tows`), every tow end is switched by a path-related trigger; with a ``[heater]``, its
    command follows the head's speed over the part knot by knot. Either way the program is read back and
    checked (each tow end within 0.1 mm of where CAM put it, every heater command as planned) before anything
    is returned."""
    chosen = target_for(cell, target)
    switching = None if task is None else tow_switches(cell, task, traj)
    name = program_names(cell, options.name, chosen)["program"]
    if switching is None and cell.heater is None:
        files = TARGETS[chosen].emit(cell, traj, options)
        _read_back(cell, [traj], files, chosen, name)
        return chosen, files
    files = TARGETS[chosen].emit(cell, traj, options, switches=None if switching is None else switching[1])
    _read_back(cell, [traj], files, chosen, name)
    problems = program_process_problems(cell, task, traj, files, chosen, name)
    if problems:
        raise PostError(f"the program's triggers would not lay the course as planned: {problems[0]}"
                        + (f" ({len(problems)} problems)" if len(problems) > 1 else ""))
    return chosen, files


def read_program(cell: Cell, files: dict[str, str], target: str, name: str):
    """A program's files read back (:func:`krl.read`, :func:`rapid.read_modules`), every axis of the cell that
    they give by the controller's external axis numbers of the cell (:attr:`Cell.external_axes`)."""
    if target == "rapid":
        return rapid.read_modules(files, name, cell.robot_dof, cell.axes, cell.external_axes)
    return krl.read(files, name, cell.axes, cell.external_axes)


AXIS_TOLERANCE = 0.5 * 10.0 ** -AXIS_DECIMALS + 1e-9
"""deg (mm for a linear axis): a value read back from a program lies within the printed rounding of the
trajectory's."""
TIME_TOLERANCE = 0.5 * 10.0 ** -TIME_DECIMALS + 1e-9
"""s: a segment's time read back lies within the printed rounding of the trajectory's."""


def _axis_label(cell: Cell, axis: str, target: str) -> str:
    """An axis as the program names it: A1 .. An; an external axis by its slot and the cell's name, KRL
    ``E2 (T1)`` (``E1`` where the two agree), RAPID ``eax_b (T1)``."""
    if axis in cell.axes[:cell.robot_dof]:
        return axis
    number = cell.external_axes[axis]
    slot = f"eax_{rapid.EAX[number - 1]}" if target == "rapid" else f"E{number}"
    return slot if slot == axis else f"{slot} ({axis})"


def program_axis_problems(cell: Cell, pieces: list[Trajectory], files: dict[str, str], target: str,
                          name: str) -> list[str]:
    """What a program, read back from its files, says against the trajectory it was made of: one line per axis
    whose value at some knot differs from the trajectory's by more than the printed rounding
    (:data:`AXIS_TOLERANCE`, the worst knot named), per axis the program's points should give and do not (or
    give and should not: :func:`base.program_axes`), and for segment times beyond :data:`TIME_TOLERANCE`.
    ``pieces``: the trajectories the program runs in order (a course; a ply's courses and links between them),
    each starting where the one before ends."""
    program = read_program(cell, files, target, name)
    expected = program_axes(cell)
    if tuple(program.axes) != expected:
        missing = [a for a in expected if a not in program.axes]
        extra = [a for a in program.axes if a not in expected]
        return ([f"the program's points give no {_axis_label(cell, a, target)}" for a in missing]
                + [f"the program's points give {a}, which the controller does not drive" for a in extra])
    q = np.concatenate([pieces[0].q] + [p.q[1:] for p in pieces[1:]])
    h = np.concatenate([np.diff(p.t) for p in pieces])
    if len(program.q) != len(q):
        return [f"the program holds {len(program.q)} course points, the trajectory {len(q)} knots"]
    columns = [cell.axes.index(a) for a in expected]
    want = to_user_array(cell.axes, q)[:, columns]
    got = to_user_array(expected, program.q)
    problems = []
    for j, axis in enumerate(expected):
        off = np.abs(got[:, j] - want[:, j])
        k = int(np.argmax(off))
        if off[k] > AXIS_TOLERANCE:
            problems.append(f"{_axis_label(cell, axis, target)} at knot {k + 1} is {got[k, j]:.3f} {unit(axis)} in "
                            f"the program and {want[k, j]:.{AXIS_DECIMALS + 1}f} in the trajectory (more than the "
                            f"printed rounding, {0.5 * 10.0 ** -AXIS_DECIMALS:g})")
    off = np.abs(np.diff(program.t) - h)
    if off.size and off.max() > TIME_TOLERANCE:
        k = int(np.argmax(off))
        problems.append(f"the segment to knot {k + 2} lasts {np.diff(program.t)[k]:.6f} s in the program and "
                        f"{h[k]:.7f} s in the trajectory")
    return problems


def _read_back(cell: Cell, pieces: list[Trajectory], files: dict[str, str], target: str, name: str) -> None:
    """The program's files read back and compared with the trajectory (:func:`program_axis_problems`): a
    template that loses or changes a value is refused before anything is written."""
    problems = program_axis_problems(cell, pieces, files, target, name)
    if problems:
        raise PostError(f"the program does not read back as the trajectory: {problems[0]}"
                        + (f" ({len(problems)} problems)" if len(problems) > 1 else ""))


def program_process_problems(cell: Cell, task: Task | None, traj: Trajectory, files: dict[str, str], target: str,
                             name: str) -> list[str]:
    """What a program's path-related triggers, read back from its files, would do against the plan: one line
    per tow end more than 0.1 mm from CAM's position, cut or added faster than the cutting speed, missing or
    extra (:func:`fiberpost.tows.event_problems`), and per heater command other than the planned one; [] for
    a course without tows on a cell without a heater."""
    from ..tows import process_course

    process = None if task is None else process_course(cell, task)
    if process is None and cell.heater is None:
        return []
    names = program_names(cell, name, target, tows=process is not None)
    problems = []
    if target == "rapid":
        text = rapid.module_text(files, name)
        if cell.heater is not None:
            problems += _rapid_heat_problems(cell, traj, rapid.read_heat(text), names["heater"])
        if process is None:
            return problems
        switches = _rapid_switches(rapid.read_switches(text), names["tow_outputs"], problems)
    else:
        program = krl.read(files, name, cell.axes, cell.external_axes)
        if cell.heater is not None:
            problems += _heat_problems(cell, traj, {knot: value for knot, out, value in program.heat
                                                    if out == names["heater"]})
        if process is None:
            return problems
        by_output = {o: k + 1 for k, o in enumerate(names.get("tow_outputs") or [])}
        switches = []
        for knot, path_mm, delay, output, value in program.triggers:
            if output not in by_output:
                problems.append(f"a trigger switches $OUT[{output}] on knot {knot + 1}, none of the tows' outputs")
                continue
            switches.append((by_output[output], "add" if value else "cut", knot, path_mm, delay))
    return problems + _landing_problems(cell, process, traj, switches)


def _landing_problems(cell: Cell, process, traj: Trajectory, switches: list) -> list[str]:
    """Where the tow ends of a program's switchings (tow, kind, knot, mm, delay) land against the plan."""
    from ..tows import event_problems, motion, process_trajectory, switch_times

    planned = process_trajectory(process, traj)
    moving = motion(cell, process, planned)          # sampled once for both
    signals = switch_times(cell, process, traj, switches, moving)
    return event_problems(cell, process, planned, signals, moving, what="program")


def _rapid_switches(read: tuple, group: str, problems: list[str]) -> list[tuple[int, str, int, float, float]]:
    """The tow switchings of a course's TriggIO on the tows' group output (:func:`rapid.read_switches`, the
    course's own from a state of every tow off): each changes the bits of the tows it adds or cuts
    (switchings at one instant all set the state after them, so one TriggIO may switch several tows); a
    TriggIO on another group output is a problem."""
    state = 0
    out = []
    for sw in sorted(read, key=lambda sw: (sw.move, sw.distance)):
        if sw.group.upper() != group.upper():
            problems.append(f"a TriggIO sets {sw.group} on course move {sw.move + 1}, not the tows' group {group}")
            continue
        changed = sw.value ^ state
        for bit in range(32):
            if changed >> bit & 1:
                out.append((bit + 1, "add" if sw.value >> bit & 1 else "cut", sw.move, sw.distance, 0.0))
        state = sw.value
    return out


def _rapid_heat_problems(cell: Cell, traj: Trajectory, read: tuple, output: str) -> list[str]:
    """:func:`_heat_problems` of a course's heater TriggIO (:func:`rapid.read_heat`); one on another analog
    output, or two on one move, is a problem."""
    given: dict[int, float] = {}
    problems = []
    for heat in read:
        if heat.output.upper() != output.upper():
            problems.append(f"a TriggIO sets {heat.output} on course move {heat.move + 1}, not the heater's {output}")
        elif heat.move in given:
            problems.append(f"two heater commands on course move {heat.move + 1}")
        else:
            given[heat.move] = heat.value
    return problems + _heat_problems(cell, traj, given)


def _heat_problems(cell: Cell, traj: Trajectory, given: dict[int, float]) -> list[str]:
    """One line per course segment whose heater command in the program (``given``: by the knot the segment
    starts at) is missing or not the planned one (:func:`krl.heater_commands`) within the printed rounding."""
    planned = krl.heater_commands(cell, traj)
    problems = [f"the heater's command on the segment from knot {k + 1} is {given[k]:g}, planned "
                f"{planned[k]:.{krl.HEAT_DECIMALS}f}" for k in sorted(given)
                if k < len(planned) and abs(given[k] - planned[k]) > 0.6 * 10.0 ** -krl.HEAT_DECIMALS]
    extra = [k for k in given if not 0 <= k < traj.knots - 1]
    if extra:
        problems.append(f"a heater command on move {min(extra) + 1}, and the course has {traj.knots - 1} moves")
    missing = [k for k in range(traj.knots - 1) if k not in given]
    if missing:
        problems.append(f"no heater command on {len(missing)} segment(s), the first from knot {missing[0] + 1}")
    return problems


def program_files(files: dict[str, str]) -> re.Pattern[str]:
    """The names a program of these files may have had, any number of parts: NAME and NAME_k with the files'
    suffixes (what an earlier, larger program of the same name left beside them)."""
    stems = {name.rsplit(".", 1)[0] for name in files}
    main = min(stems, key=len)
    suffixes = sorted({name.rsplit(".", 1)[1] for name in files})
    return re.compile(rf"{re.escape(main)}(_\d+)?\.({'|'.join(map(re.escape, suffixes))})")


def post_ply(cell: Cell, courses: list[Trajectory], links: list, target: str | None = None,
             options: PostOptions = PostOptions(), tasks: list[Task] | None = None) -> tuple[str, dict[str, str]]:
    """The target used and the ply's program files: a main calling one part per course, with the linking
    moves (``links[k]``: from course k to k + 1) timed as planned. With the courses' ``tasks`` and tows, each
    course's tow ends are switched by path-related triggers (checked to land within 0.1 mm as printed, and
    every one of them found in the program's text before it is returned). The program is read back and
    compared with the courses and links, every axis at every knot (:func:`program_axis_problems`)."""
    chosen, files = _post_ply(cell, courses, links, target, options, tasks)
    pieces = [x for k, course in enumerate(courses) for x in ([links[k - 1].trajectory] if k else []) + [course]]
    _read_back(cell, pieces, files, chosen, program_names(cell, options.name, chosen)["program"])
    return chosen, files


def _post_ply(cell: Cell, courses: list[Trajectory], links: list, target: str | None, options: PostOptions,
              tasks: list[Task] | None) -> tuple[str, dict[str, str]]:
    chosen = target_for(cell, target)
    switching = None
    if tasks is not None and any(t.tows is not None for t in tasks):
        switching = [tow_switches(cell, task, traj) for task, traj in zip(tasks, courses)]
        if any(s is None for s in switching):
            raise PostError("some courses of the ply have tows and others not: give every course its tows")
    if chosen == "rapid" and (switching is not None or cell.heater is not None):
        switches = None if switching is None else [s[1] for s in switching]
        files = rapid.emit_ply(cell, courses, links, options, switches=switches)
        problems = rapid_ply_problems(cell, tasks if switching is not None else None, courses, files,
                                      program_names(cell, options.name, chosen)["program"])
        if problems:
            raise PostError(f"the ply's triggers would not lay it as planned: {problems[0]}"
                            + (f" ({len(problems)} problems)" if len(problems) > 1 else ""))
        return chosen, files
    if switching is None:
        return chosen, TARGETS[chosen].emit_ply(cell, courses, links, options)
    files = TARGETS[chosen].emit_ply(cell, courses, links, options, switches=[s[1] for s in switching])
    program = krl.read(files, program_names(cell, options.name, chosen)["program"], cell.axes, cell.external_axes)
    expected = sum(len(s[1]) for s in switching)
    if len(program.triggers) != expected:
        raise PostError(f"the ply's program holds {len(program.triggers)} tow triggers and its courses need "
                        f"{expected} (a template that leaves them out?)")
    return chosen, files


_PLY_TARGET = re.compile(rf"jC(\d+)P(\d+){rapid.ROBTARGET_SUFFIX}", re.IGNORECASE)


def rapid_ply_problems(cell: Cell, tasks: list[Task] | None, courses: list[Trajectory], files: dict[str, str],
                       name: str) -> list[str]:
    """:func:`program_process_problems` of every course of a RAPID ply program, each line naming its course:
    a trigger belongs to the course and the segment its TriggJ's robtarget names (``jCkPnT``: course k, the
    segment from knot n - 1); a trigger on any other move (a link) is a problem. ``tasks``: the courses' tasks
    when they have tows."""
    from ..tows import process_course

    towed = tasks is not None
    names = program_names(cell, name, "rapid", tows=towed)
    text = rapid.module_text(files, name)
    problems: list[str] = []

    def by_course(read: tuple) -> dict[int, list]:
        out: dict[int, list] = {}
        for item in read:
            m = _PLY_TARGET.fullmatch(item.target)
            if m is None or not 1 <= int(m.group(1)) <= len(courses):
                problems.append(f"a TriggIO on the move to {item.target}, no course point of the ply")
                continue
            out.setdefault(int(m.group(1)) - 1, []).append(dataclasses.replace(item, move=int(m.group(2)) - 2))
        return out

    switches = by_course(rapid.read_switches(text)) if towed else {}
    heat = by_course(rapid.read_heat(text)) if cell.heater is not None else {}
    for k, traj in enumerate(courses):
        own: list[str] = []
        if cell.heater is not None:
            own += _rapid_heat_problems(cell, traj, tuple(heat.get(k, ())), names["heater"])
        process = process_course(cell, tasks[k]) if towed else None
        if process is not None:
            read = _rapid_switches(tuple(switches.get(k, ())), names["tow_outputs"], own)
            own += _landing_problems(cell, process, traj, read)
        problems += [f"course {k + 1}: {line}" for line in own]
    return problems
