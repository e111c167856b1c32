"""What every post-processor target shares: the program points, the checks before writing, the templates.

A target turns a :class:`~fiberpost.trajectory.Trajectory` and its cell into
program files (name -> text). The points are the trajectory's knots (the
course), an approach point before and a retract point after it: the first and
last course frames moved by the cell's ``approach_mm`` along tool -Z (the
task frame's outward normal), solved by IK with the course's posture and q_p.
Everything is checked before any file is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cell import Cell
from ..check import reached_frames
from ..errors import FiberpostError
from ..geometry import rot_x, rot_y
from ..kinematics import forward, inverse
from ..planning.path import solve_path
from ..planning.timing import MIN_SEGMENT_S
from ..resources import templates_dir
from ..trajectory import Trajectory
from ..units import to_user_array, unit

AXIS_DECIMALS = 3          # degrees (mm for a linear axis) as printed in programs
TIME_DECIMALS = 6          # seconds as printed in programs


class PostError(FiberpostError):
    """A trajectory cannot be expressed as a program within the controller's or the cell's limits."""


@dataclass(frozen=True)
class PostOptions:
    """Settings every target takes; None means the target's or the cell's default."""

    name: str | None = None            # default: the cell's [controller] program
    templates: Path | None = None      # a user's template folder, searched before the bundled one
    inline_points: bool = False        # KRL: E6AXIS values in the .src instead of the .dat
    max_lines: int | None = None       # per file; default the target's MAX_LINES
    collision: bool = True             # the approach and retract moves checked for collisions (cells with geometry)
    speed_scale: float = 1.0           # the trajectory's speed scale (PlanOptions.speed_scale), said in the header


def own_drive_axes(cell: Cell) -> tuple[str, ...]:
    """The redundant axes on their own CANopen drives, in the cell's order (``[positioner] drive``, ``[track]
    drive`` = "canopen"): the programs leave them out of their points (their CAN streams carry them, started by
    the sync output) and guard the synchronized motion (docs/programs.md, interlocks)."""
    return tuple(a for a in cell.redundant if cell.on_canopen(a))


def own_drive_words(cell: Cell) -> dict[str, str]:
    """How the programs' comments name the axes on their own drives: a one-axis cell's positioner in the words
    its programs always had ("the positioner's drive"), the axes by name on a cell of several redundant axes
    ("the drive of E1 or T1"). Keys: ``axes`` (... on its own drive / are on their own drives), ``stream``
    (whose CAN stream follows the plan), ``starts`` (whose stream the sync output starts), ``drive``."""
    own = own_drive_axes(cell)
    if not cell.multi_axis:
        return {"axes": "the positioner is on its own drive", "stream": "the positioner's CAN stream follows",
                "starts": "the positioner's stream starts", "drive": "the positioner's drive"}
    if len(own) == 1:
        return {"axes": f"{own[0]} is on its own drive", "stream": f"the CAN stream of {own[0]} follows",
                "starts": f"the stream of {own[0]} starts", "drive": f"the drive of {own[0]}"}
    both = ", ".join(own[:-1]) + f" and {own[-1]}"
    either = ", ".join(own[:-1]) + f" or {own[-1]}"
    return {"axes": f"{both} are on their own drives", "stream": f"the CAN streams of {both} follow",
            "starts": f"the streams of {both} start", "drive": f"the drive of {either}"}


def ready_inputs(cell: Cell, ready: dict) -> list[dict]:
    """The positioner_ready inputs the programs watch (``ready``: {axis: input}, :func:`names.program_names`),
    each with its key (``positioner_ready``, or ``positioner_ready.T1`` for one of several drives' inputs), the
    axis and the words for its drive (:func:`own_drive_words`)."""
    several = len(ready) > 1
    words = own_drive_words(cell)
    return [{"input": value, "axis": axis, "key": f"positioner_ready.{axis}" if several else "positioner_ready",
             "drive": f"the drive of {axis}" if several else words["drive"]} for axis, value in ready.items()]


def program_axes(cell: Cell) -> tuple[str, ...]:
    """The axes a program of the cell prints, in the cell's order: A1..An and every redundant axis the
    controller drives (:attr:`Cell.external_axes`: every one but those on their own drives,
    :func:`own_drive_axes`)."""
    return cell.axes[:cell.robot_dof] + tuple(cell.external_axes)


def external_slots(cell: Cell) -> tuple[tuple[int, str, int], ...]:
    """The program's external axes by the controller's number: (number 1..6, axis name, the axis's index in
    the cell's axes), in the order of the numbers (KRL E1..E6, RAPID eax_a..eax_f)."""
    return tuple(sorted((number, axis, cell.axes.index(axis)) for axis, number in cell.external_axes.items()))


def program_name(cell: Cell, options: PostOptions, target: str) -> str:
    """The program's name, checked with the rest of the names its files print (:func:`names.program_names`)."""
    from .names import program_names

    return program_names(cell, options.name, target)["program"]


@dataclass(frozen=True)
class ProgramPoint:
    """One programmed point: its name, the value of every axis of the cell (its order) as printed (degrees, mm
    for a linear axis: units.to_user) and the time of the segment ending here."""

    name: str
    values: tuple[float, ...]
    seconds: float


def printed_point(cell: Cell, name: str, q: np.ndarray, seconds: float) -> ProgramPoint:
    """The point of axis values q (rad, m) as the programs print them: degrees, mm for a linear axis,
    :data:`AXIS_DECIMALS` decimals."""
    return ProgramPoint(name, tuple(round(float(v), AXIS_DECIMALS) + 0.0 for v in to_user_array(cell.axes, q)),
                        seconds)


@dataclass(frozen=True)
class ProgramPoints:
    approach: ProgramPoint
    course: tuple[ProgramPoint, ...]
    retract: ProgramPoint


def posture_of(cell: Cell, q: np.ndarray) -> int:
    """The IK branch whose solution equals the robot values q (modulo turns)."""
    branches = inverse(cell, forward(cell, q[: cell.robot_dof]))
    diff = np.abs((branches - q[: cell.robot_dof] + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    return int(np.nanargmin(diff))


def program_points(cell: Cell, traj: Trajectory, prefix: str, approach_name: str, retract_name: str,
                   collision: bool = True) -> ProgramPoints:
    """The approach point, the course knots and the retract point, rounded as they will be printed; with
    ``collision``, the approach and retract moves clear (:func:`end_point`)."""
    posture = posture_of(cell, traj.q[0])
    scene = _scene(cell, collision)
    lifted = [end_point(cell, q, posture, scene) for q in traj.q[[0, -1]]]
    h = np.round(np.diff(traj.t), TIME_DECIMALS)

    def point(name: str, q: np.ndarray, seconds: float) -> ProgramPoint:
        return printed_point(cell, name, q, seconds)

    course = tuple(point(f"{prefix}{k + 1}", q, 0.0 if k == 0 else float(h[k - 1])) for k, q in enumerate(traj.q))
    return ProgramPoints(point(approach_name, lifted[0], 0.0), course, point(retract_name, lifted[1], 0.0))


_Q_P_SEARCH = np.radians(np.concatenate([[0.0], np.repeat(np.arange(1, 31), 2) * np.tile([1, -1], 30)]))


LIFT_TILTS = tuple(axis(np.radians(sign * deg)) for deg in (10.0, 20.0, 30.0) for axis in (rot_x, rot_y)
                   for sign in (1, -1))
"""The tool tilted off the straight lift (in the tool frame), tried in order when no straight lifted pose is
reachable and clear."""


def _scene(cell: Cell, collision: bool):
    from ..collision import scene_for

    return scene_for(cell) if collision else None


def end_point(cell: Cell, q: np.ndarray, posture: int, scene=None) -> np.ndarray:
    """The approach (or retract) point ``approach_mm`` along tool -Z from the course end q (:func:`lifted_point`);
    with a collision ``scene``, the first whose pose is clear with the roller checked against the part and
    whose move to the course end (straight in joint space, as the program's SPTP / MoveAbsJ) is clear on the
    edge bound's samples, the roller's contact with the part allowed (it lands there). E1 on its own drive
    stays where it is: its CAN stream holds it at the course's ends while the robot approaches and retracts."""
    hold = cell.on_canopen(cell.redundant[0])
    if scene is None:
        return lifted_point(cell, q, posture, tilts=LIFT_TILTS, hold=hold)
    off = scene.off_the_part()

    def accept(candidates: np.ndarray) -> np.ndarray:
        ok = np.zeros(len(candidates), dtype=bool)
        clear = off.distances(candidates, cutoff=off.clearance)[0] >= off.clearance
        for i in np.flatnonzero(clear):          # the first whose move is clear too
            move = np.vstack([candidates[i], scene.edge_samples(candidates[i], q)])
            if np.min(scene.distances(move, cutoff=scene.clearance)[0]) >= scene.clearance:
                ok[i] = True
                break
        return ok

    try:
        return lifted_point(cell, q, posture, None, accept, LIFT_TILTS, hold)
    except PostError:
        pass
    from ..collision import gap_text

    straight = lifted_point(cell, q, posture, tilts=LIFT_TILTS, hold=hold)
    move = np.vstack([straight, scene.edge_samples(straight, q)])
    distance, pairs = scene.distances(move)
    worst = int(np.argmin(distance))
    end = to_user_array(cell.axes, q).round(3).tolist()
    raise PostError(f"no clear approach or retract move at the course end {end}: the "
                    f"point {cell.approach * 1000:g} mm along tool -Z or its straight move onto the course collides "
                    f"({pairs[worst]} {gap_text(distance[worst])}, below the clearance {scene.clearance * 1000:g} mm; "
                    + ("E1 is held by its own drive's stream" if hold else
                       "the positioner turned by up to 30 degrees")
                    + " and the tool tilted by up to 30 degrees do not clear it either)")


def lifted_point(cell: Cell, q: np.ndarray, posture: int, distance: float | None = None,
                 accept=None, tilts: tuple[np.ndarray, ...] = (), hold: bool = False) -> np.ndarray:
    """The point ``approach_mm`` (or ``distance``, m) along tool -Z from the course end q, same posture and
    turns; ``accept`` (axis values (N, axes) -> bool (N,)) may refuse candidates (a collision filter).

    The positioner stays where it is when the lifted pose can be reached so;
    otherwise the nearest q_p within 30 degrees (1-degree steps) that reaches it
    (on a cell of several redundant axes: E1's, E2 and the track staying where
    they are); with ``hold`` E1 stays too (:func:`end_point` of E1 on its own drive).
    ``tilts`` (3x3 rotations in the tool frame) are tried after the untilted
    tool, in order, when no untilted pose is reachable and accepted.
    """
    lift = cell.approach if distance is None else distance
    frame = reached_frames(cell, q[None])
    frame[:, :3, 3] += lift * frame[:, :3, 2]
    dof = cell.robot_dof
    search = _Q_P_SEARCH[:1] if hold else _Q_P_SEARCH
    if cell.multi_axis:         # E1 searched, the other redundant axes (E2, the track) where they are
        q_p = np.repeat(q[None, dof:], len(search), axis=0)
        q_p[:, 0] += search
    else:
        q_p = q[-1] + search
    frames = []
    for tilt in (np.eye(3), *tilts):
        tilted = frame.copy()
        tilted[:, :3, :3] = frame[:, :3, :3] @ tilt
        frames.append(np.repeat(tilted, len(q_p), axis=0))
    frames = np.concatenate(frames)
    q_p = np.tile(q_p, (1 + len(tilts),) + (1,) * (q_p.ndim - 1))
    # The task frame is fixed to the part: turning the positioner turns it with the part.
    sol = solve_path(cell, frames, q_p, posture, np.repeat(q[None, :dof], len(q_p), axis=0), singularity_margin=0.0)
    ok = np.flatnonzero(sol.ok)
    held = f"{cell.redundant[0]} held (on its own drive, its stream holds it)" if hold else "q_p within 30 degrees"
    where = f"(posture {posture}, {held}{', tool tilted' if tilts else ''})"
    if accept is not None and ok.size:
        ok = ok[accept(sol.q[ok])]
        if ok.size == 0:
            raise PostError(f"no approach or retract point {lift * 1000:.1f} mm along tool -Z from "
                            f"{to_user_array(cell.axes, q).round(3).tolist()} is clear of collisions {where}")
    if ok.size == 0:
        raise PostError(f"no approach or retract point {lift * 1000:.1f} mm along tool -Z from "
                        f"{to_user_array(cell.axes, q).round(3).tolist()} inside the limits {where}")
    return sol.q[ok[0]]


def check_points(cell: Cell, points: ProgramPoints, traj: Trajectory) -> None:
    """Every printed value finite and inside the limits; every course segment's printed time equal to the
    trajectory's and its implied velocity (displacement / time) inside the limits."""
    lim = cell.limit_arrays()
    lo, hi = to_user_array(cell.axes, lim["min"]), to_user_array(cell.axes, lim["max"])
    for p in (points.approach, *points.course, points.retract):
        values = np.array(p.values)
        if not np.all(np.isfinite(values)):
            raise PostError(f"point {p.name}: a value is not finite")
        bad = np.flatnonzero((values < lo - 1e-9) | (values > hi + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise PostError(f"point {p.name}: {cell.axes[j]} = {values[j]:.3f} {unit(cell.axes[j])} is outside "
                            f"[{lo[j]:g}, {hi[j]:g}]")
    planned = np.diff(traj.t)
    course = np.array([p.values for p in points.course])
    seconds = np.array([p.seconds for p in points.course[1:]])
    if np.any(seconds <= 0) or np.any(np.abs(seconds - planned) > 1e-6):
        k = int(np.argmax(np.abs(seconds - planned)))
        raise PostError(f"segment {k + 1}: printed time {seconds[k]:.6f} s differs from the trajectory's "
                        f"{planned[k]:.6f} s")
    if seconds.size and seconds.min() < MIN_SEGMENT_S - 1e-9:
        k = int(np.argmin(seconds))
        raise PostError(f"segment {k + 1} ({points.course[k + 1].name}) lasts {seconds[k] * 1000:.3f} ms, shorter than "
                        f"one interpolation cycle of the controller ({MIN_SEGMENT_S * 1000:g} ms); fiberpost plans "
                        "no shorter segment, so the trajectory was not planned by it or was edited")
    implied = np.abs(np.diff(course, axis=0)) / seconds[:, None]
    velocity = to_user_array(cell.axes, lim["velocity"])
    ratio = implied / velocity
    if np.any(ratio > 1.0):
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        raise PostError(f"segment {k + 1} ({points.course[k + 1].name}): {cell.axes[j]} would move at "
                        f"{implied[k, j]:.2f} {unit(cell.axes[j], 1)}, above its limit {velocity[j]:.2f}")


def check_files(files: dict[str, str], max_lines: int | None, max_bytes: int | None = None,
                program_bytes: int | None = None, source: str = "") -> None:
    """Every file within ``max_lines`` lines and ``max_bytes`` bytes, and all of them together within
    ``program_bytes`` (None: no such limit); ``source`` names where a byte limit comes from."""
    sizes = {name: len(text.encode("utf-8")) for name, text in files.items()}
    for name, text in files.items():
        lines = text.count("\n")
        if max_lines is not None and lines > max_lines:
            raise PostError(f"{name} would have {lines} lines, more than the limit of {max_lines}")
        if max_bytes is not None and sizes[name] > max_bytes:
            raise PostError(f"{name} would have {sizes[name]} bytes, more than the limit of {max_bytes}{source}")
    total = sum(sizes.values())
    if program_bytes is not None and total > program_bytes:
        raise PostError(f"the program would have {total} bytes in {len(files)} file(s), more than the "
                        f"{program_bytes} bytes a controller holds{source}")


STOP_SPEED = 1e-6   # rad/s: a knot where every axis is slower than this is a stop the program may split at


def program_units(points: ProgramPoints, traj: Trajectory) -> list[dict]:
    """The program as units that may stand in separate parts: approach, course pieces, retract.

    The course is cut at its interior stops (knots where the trajectory's
    velocity is zero on every axis), where the motion may stop between parts.
    """
    speed = np.abs(traj.spline()(traj.t, 1)).max(axis=1)
    stops = [k for k in range(1, traj.knots - 1) if speed[k] < STOP_SPEED]
    bounds = [0, *stops, traj.knots - 1]
    course = [{"kind": "course", "points": list(points.course[a:b + 1]), "first": a, "last": b, "continues": False}
              for a, b in zip(bounds[:-1], bounds[1:])]
    return [{"kind": "approach"}, *course, {"kind": "retract"}]


def split_moving(units: list[dict], lines_of, max_lines: int) -> list[dict]:
    """Course units cut into pieces that each fit a part of ``max_lines`` lines, at any knot: for targets
    whose moves blend across a routine call (RAPID), so a piece ends without a stop (``continues``).

    A piece's first point is the previous piece's last (the moves are to ``points[1:]``); ``continued`` marks
    the pieces that go on from one before them.
    """
    overhead = max(lines_of([]))
    out: list[dict] = []
    for unit in units:
        moves = len(unit.get("points", ())) - 1
        if unit["kind"] != "course" or max(lines_of([unit])) <= max_lines or moves < 2:
            out.append(unit)
            continue
        per_move = (max(lines_of([unit])) - overhead) / moves
        size = max(1, int((max_lines - overhead) // max(per_move, 1e-9)) - 1)
        for a in range(0, moves, size):
            b = min(moves, a + size)
            out.append(dict(unit, points=unit["points"][a:b + 1], first=unit["first"] + a, last=unit["first"] + b,
                            continues=b < moves or unit["continues"], continued=a > 0 or unit.get("continued", False),
                            **({"views": unit["views"][a:b + 1]} if "views" in unit else {})))
    return out


def pack_units(units: list[dict], lines_of, max_lines: int, what: str) -> list[list[dict]]:
    """Group consecutive units into parts of at most max_lines lines per file.

    ``lines_of(part)`` gives the line count of each file a part renders to;
    a part's count is that of the empty part plus each unit's own lines (the
    templates render units one after the other), so every unit is rendered
    once. The files rendered afterwards are checked again as they are.
    """
    overhead = np.array(lines_of([]))
    own = [np.array(lines_of([unit])) - overhead for unit in units]
    parts: list[list[dict]] = []
    total = overhead.copy()
    for unit, lines in zip(units, own):
        if parts and np.max(total + lines) <= max_lines:
            parts[-1].append(unit)
            total = total + lines
            continue
        alone = int(np.max(overhead + lines))
        if alone > max_lines:
            if unit["kind"] == "course":
                raise PostError(
                    f"the course from knot {unit['first'] + 1} to knot {unit['last'] + 1} needs {alone} lines "
                    f"in one {what}, more than the limit of {max_lines}, and the trajectory does not stop in "
                    "between (a program may only be split where the motion stops); raise the limit or plan "
                    "the course in shorter pieces")
            raise PostError(f"the {unit['kind']} needs {alone} lines, more than the limit of {max_lines}")
        parts.append([unit])
        total = overhead + lines
    return parts


def part_names(name: str, count: int, max_length: int) -> list[str]:
    names = [f"{name}_{k + 1}" for k in range(count)]
    if len(names[-1]) > max_length:
        raise PostError(f"the program must be split into {count} parts named {name}_1..{names[-1]}, longer "
                        f"than {max_length} characters: give a shorter --name")
    return names


TEMPLATE_SECONDS = 60.0     # wall time of one render (FIBERPOST_TEMPLATE_SECONDS)
TEMPLATE_MEMORY_MB = 2048   # address space a render may add (FIBERPOST_TEMPLATE_MEMORY_MB)


class Templates:
    """The target's templates, a user's folder searched first, rendered in Jinja's sandbox: a template can
    reach neither Python's internals nor the system (a user's template is not code). Every template error is
    one :class:`PostError` naming the template file and line.

    Rendering runs in one child process per instance (:class:`~fiberpost.child.Child`), each render within
    ``TEMPLATE_SECONDS`` of wall time and ``TEMPLATE_MEMORY_MB`` of address space, so a template that loops
    or allocates without end is one error naming it and the limit, not a hang or the kernel's kill.
    """

    def __init__(self, target: str, user_dir: Path | None = None):
        import jinja2
        from jinja2.sandbox import SandboxedEnvironment

        from ..child import env_megabytes, env_seconds

        folders = [str(templates_dir() / target)]
        if user_dir is not None:
            if not user_dir.is_dir():
                raise PostError(f"{user_dir}: template folder not found")
            folders.insert(0, str(user_dir))
        self.env = SandboxedEnvironment(loader=jinja2.FileSystemLoader(folders), trim_blocks=True,
                                        lstrip_blocks=True, keep_trailing_newline=True,
                                        undefined=jinja2.StrictUndefined, autoescape=False)
        self.seconds = env_seconds("FIBERPOST_TEMPLATE_SECONDS", TEMPLATE_SECONDS)
        self.memory_bytes = int(env_megabytes("FIBERPOST_TEMPLATE_MEMORY_MB", TEMPLATE_MEMORY_MB) * 2**20)
        self._child = None

    def render(self, name: str, context: dict) -> str:
        from ..child import Child, ChildError

        if self._child is None:
            self._child = Child(self._render_here, self.memory_bytes,
                                lambda exc, request: _template_place(exc, request[0], ""))
        try:
            return self._child.call((name, context), self.seconds)
        except ChildError as exc:
            self._child = None
            setting = {"time": " (FIBERPOST_TEMPLATE_SECONDS)", "memory": " (FIBERPOST_TEMPLATE_MEMORY_MB)"}
            raise PostError(f"template {exc.where or self._path_of(name)} {exc.detail}"
                            f"{setting.get(exc.kind, '')}; nothing written") from None
        except FiberpostError as exc:
            raise PostError(str(exc)) from None

    def close(self) -> None:
        if self._child is not None:
            self._child.close()
            self._child = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: multiprocessing ends the child itself
            pass

    def _path_of(self, name: str) -> str:
        try:
            source = self.env.loader.get_source(self.env, name)[1]
        except Exception:  # a name the loader does not find: the name as given
            return name
        return source or name

    def _render_here(self, request: tuple[str, dict]) -> str:
        import jinja2
        from jinja2.sandbox import SecurityError

        from ..child import TimeLimit

        name, context = request
        try:
            return self.env.get_template(name).render(context)
        except (MemoryError, TimeLimit):
            raise
        except jinja2.TemplateSyntaxError as exc:
            raise PostError(f"{exc.filename or exc.name}:{exc.lineno}: template syntax error: {exc.message}") from None
        except SecurityError as exc:
            raise PostError(f"{_template_place(exc, name)}: refused by the template sandbox: {exc}") from None
        except jinja2.TemplateNotFound as exc:
            raise PostError(f"template {exc.name!r} not found (included from {name})") from None
        except Exception as exc:  # undefined names, wrong types in filters: all the template's
            raise PostError(f"{_template_place(exc, name)}: template error: {type(exc).__name__}: {exc}") from None


def _template_place(exc: BaseException, name: str, default: str | None = None) -> str:
    """file:line of the innermost template frame of an error raised while rendering (Jinja points its
    traceback frames at the template's own lines); ``default`` (else ``name``) when there is none."""
    place = name if default is None else default
    tb = exc.__traceback__
    while tb is not None:
        filename = tb.tb_frame.f_code.co_filename
        if filename.endswith(".j2"):
            place = f"{filename}:{tb.tb_lineno}"
        tb = tb.tb_next
    return place


@dataclass(frozen=True)
class PlyPart:
    """One course's part of a ply program: its units in order and the points they use.

    Units: ``approach`` (first course only: a safe-speed move to the approach
    point, down to the course start, feed on), ``course`` (a timed spline block;
    ``label`` set for the linking moves from the previous course), ``feed``
    (feed on), ``cut`` (at the course end: cut, feed off, then every process
    output off, the cut and the tows' included, so that nothing is on through
    the link that follows) and ``retract`` (last course only: cut, the
    safe-speed retract, cut off).
    """

    units: tuple[dict, ...]
    approach: ProgramPoint | None
    start: ProgramPoint
    retract: ProgramPoint | None
    knots: int
    duration: float


def ply_parts(cell: Cell, courses: list[Trajectory], links: list, prefix: str, collision: bool = True) -> list[PlyPart]:
    """The parts of a ply program: course k's link from course k - 1 (``links[k - 1].trajectory``: one timed
    move, every process output off before it), its course and its end; points named ``{prefix}C{k}L{i}`` and
    ``{prefix}C{k}P{i}``, unique across the program. Every point and segment is checked as for one course;
    with ``collision``, the program's first approach and last retract moves are clear (:func:`end_point`)."""
    scene = _scene(cell, collision)

    def point(name: str, q: np.ndarray, seconds: float) -> ProgramPoint:
        return printed_point(cell, name, q, seconds)

    def timed(traj: Trajectory, stem: str) -> tuple[ProgramPoint, ...]:
        h = np.round(np.diff(traj.t), TIME_DECIMALS)
        return tuple(point(f"{stem}{i + 1}", q, 0.0 if i == 0 else float(h[i - 1])) for i, q in enumerate(traj.q))

    parts = []
    last = len(courses) - 1
    for k, traj in enumerate(courses):
        c = f"{prefix}C{k + 1}"
        units: list[dict] = []
        approach = retract = None
        if k == 0:
            lifted = end_point(cell, traj.q[0], posture_of(cell, traj.q[0]), scene)
            approach = point(f"{prefix}APPROACH", lifted, 0.0)
            units.append({"kind": "approach"})
        else:
            move = links[k - 1].trajectory
            pts = timed(move, f"{c}L")
            check_points(cell, ProgramPoints(pts[0], pts, pts[-1]), move)
            units.append({"kind": "course", "points": list(pts), "first": 0, "last": len(pts) - 1,
                          "continues": False, "label": f"Link from course {k} to course {k + 1}, one timed move"})
            units.append({"kind": "feed"})
        course = timed(traj, f"{c}P")
        if k == last:
            lifted = end_point(cell, traj.q[-1], posture_of(cell, traj.q[-1]), scene)
            retract = point(f"{prefix}RETRACT", lifted, 0.0)
        check_points(cell, ProgramPoints(approach or course[0], course, retract or course[-1]), traj)
        pieces = [u for u in program_units(ProgramPoints(course[0], course, course[-1]), traj)
                  if u["kind"] == "course"]
        units += pieces
        units.append({"kind": "retract"} if k == last else {"kind": "cut"})
        parts.append(PlyPart(tuple(units), approach, course[0], retract, len(course),
                             float(sum(p.seconds for p in course))))
    return parts


def part_views(part: PlyPart, view, units: list[dict] | None = None) -> tuple[list[dict], list]:
    """A ply part's units (or those given, already viewed) for the templates and the points they use, with
    ``view`` (ProgramPoint -> the target's point view): course units get their points' views (``points``,
    ``views``) and ``duration``."""
    if units is None:
        units = []
        for unit in part.units:
            if unit["kind"] == "course":
                views = [view(p) for p in unit["points"]]
                units.append(dict(unit, points=views, views=views,
                                  duration=float(sum(p.seconds for p in unit["points"][1:]))))
            else:
                units.append(unit)
    used = []
    for unit in units:
        if unit["kind"] == "course":
            used += unit["views"][1:]
        elif unit["kind"] == "approach":
            used += [view(part.approach), view(part.start)]
        elif unit["kind"] == "retract":
            used.append(view(part.retract))
        elif unit["kind"] == "resume":
            used += unit["views"]
    return units, used


def split_ply_parts(parts: list[PlyPart], view, render_lines, max_lines: int | None, what: str,
                    moving: bool) -> list[tuple[PlyPart, list[dict]]]:
    """Each ply part's units, a part that exceeds ``max_lines`` split as one course's program is: into
    consecutive groups packed up to the limit (:func:`pack_units`), cut where the motion stops and, with
    ``moving`` (RAPID), within a course at any knot (:func:`split_moving`). ``render_lines(part, units)``:
    the line counts of the files the units render to."""
    out = []
    for part in parts:
        units, _ = part_views(part, view)
        if max_lines is None or max(render_lines(part, units)) <= max_lines:
            out.append((part, units))
            continue
        lines = lambda group, part=part: render_lines(part, group)  # noqa: E731
        if moving:
            units = split_moving(units, lines, max_lines)
        out += [(part, group) for group in pack_units(units, lines, max_lines, what)]
    return out


