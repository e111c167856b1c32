"""Checks of a trajectory against the cell: joint range, velocity, acceleration, TCP speed, task, path deviation.

Joint range, velocity and acceleration are checked analytically on every
cubic segment (their extrema are at the segment ends or at roots of the next
derivative) and again on dense samples; TCP speed and path deviation on
dense samples. The course between two task frames is the straight segment
between their origins, in the workpiece frame (DESIGN.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import memory
from .cell import Cell
from .course import course_pass
from .units import to_user, unit
from .kinematics import forward, redundant_values, task_frame_in_workpiece, workpiece_in_world
from .task import Task, segment_speed_limits
from .trajectory import Trajectory

DENSE_DT = 0.001                # s between dense samples
COLLISION_DT = 0.002            # s between collision samples
TASK_POSITION_TOL = 1e-5        # m (0.01 mm)
TASK_ANGLE_TOL = math.radians(0.01)
_RANGE_SLACK = 1e-9             # rad
ORDER_SLACK = 1e-9              # s: nearest points of consecutive frames may tie
CHECK_SAMPLE_BYTES = 3000       # per dense sample, collision samples included (measured: 1.0 to 2.5 kB)


@dataclass(frozen=True)
class CheckResult:
    """Every violation found (empty when the trajectory passes) and the figures measured."""

    violations: tuple[str, ...]
    velocity_ratio: dict[str, float]
    acceleration_ratio: dict[str, float]
    tcp_speed_max: float | None = None          # m/s
    path_deviation_max: float | None = None     # m
    task_error: tuple[float, float] | None = None   # worst (m, rad) at task rows
    clearance: tuple[float, str, float] | None = None  # smallest distance (m), between what, when (s)

    @property
    def ok(self) -> bool:
        return not self.violations


def reached_frames(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The task frame the robot reaches, in the workpiece frame, for axis values q (N, axes)."""
    dof = cell.robot_dof
    return task_frame_in_workpiece(cell, forward(cell, q[:, :dof]), redundant_values(cell, q))


def reached_points(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The origins of :func:`reached_frames` (N, 3), without their rotations (the cheaper half)."""
    dof = cell.robot_dof
    flange = forward(cell, q[:, :dof])
    offset = (cell.tcp @ cell.task_alignment)[:3, 3]
    tip = flange[:, :3, :3] @ offset + flange[:, :3, 3]
    world = tip @ cell.robot_base[:3, :3].T + cell.robot_base[:3, 3]
    if cell.track is not None:
        world = world + q[:, dof:][:, -1:] * cell.track.direction + cell.track.origin
    part = workpiece_in_world(cell, redundant_values(cell, q))
    return np.einsum("nji,nj->ni", part[:, :3, :3], world - part[:, :3, 3])


def segment_extrema(traj: Trajectory) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per quantity (position, velocity, acceleration): max and min over each segment (K-1, axes) and where.

    Returns ``{kind: (max, min, t_of_worst_abs)}``; exact for the cubic pieces.
    """
    spline = traj.spline()
    c = spline.c                                  # (4, K-1, axes): q = c0 tau^3 + c1 tau^2 + c2 tau + c3
    h = np.repeat(np.diff(traj.t)[:, None], c.shape[2], axis=1)      # (K-1, axes)
    t0 = np.repeat(traj.t[:-1, None], c.shape[2], axis=1)
    start = np.zeros_like(h)                      # tau of a segment's start
    c0, c1, c2, c3 = c

    def extrema(values: list[np.ndarray], taus: list[np.ndarray]):
        vals = np.stack(values)
        taus_ = np.stack(taus)
        worst = np.argmax(np.abs(vals), axis=0)
        t_worst = t0 + np.take_along_axis(taus_, worst[None], axis=0)[0]
        return np.nanmax(vals, axis=0), np.nanmin(vals, axis=0), t_worst

    acc = extrema([2 * c1, 6 * c0 * h + 2 * c1], [start, h])
    with np.errstate(divide="ignore", invalid="ignore"):
        tau_v = np.where(c0 != 0, -c1 / (3 * c0), np.nan)
    inside = (tau_v > 0) & (tau_v < h)
    v_star = np.where(inside, 3 * c0 * tau_v**2 + 2 * c1 * tau_v + c2, np.nan)
    vel = extrema([c2, 3 * c0 * h**2 + 2 * c1 * h + c2, np.where(inside, v_star, c2)],
                  [start, h, np.where(inside, tau_v, start)])
    # Position extrema: roots of the velocity inside the segment.
    a, b, cc = 3 * c0, 2 * c1, c2
    disc = b * b - 4 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        roots = [np.where(a != 0, (-b + sq) / (2 * a), -cc / b), np.where(a != 0, (-b - sq) / (2 * a), np.nan)]
    pos_vals = [c3, c0 * h**3 + c1 * h**2 + c2 * h + c3]
    pos_taus = [start, h]
    for r in roots:
        ok = (r > 0) & (r < h)
        pos_vals.append(np.where(ok, ((c0 * r + c1) * r + c2) * r + c3, c3))
        pos_taus.append(np.where(ok, r, start))
    pos = extrema(pos_vals, pos_taus)
    return {"position": pos, "velocity": vel, "acceleration": acc}


def dense_times(traj: Trajectory, dt: float) -> np.ndarray:
    """Times every ``dt`` from 0, the end and every knot among them, ascending."""
    return np.union1d(traj.sample_times(dt), traj.t)


def check_trajectory(traj: Trajectory, cell: Cell, task: Task | None = None,
                     tolerance: float = 0.0, collision: bool = True) -> CheckResult:
    """Check every limit of the cell (and the task, when given); ``tolerance`` is a fraction (0.01 = 1 %).

    The tolerance widens the velocity, acceleration, TCP speed and path
    deviation limits; joint ranges, the task frames and the collision
    clearance (eq. 9, samples every ``COLLISION_DT``, when the cell has
    collision geometry and ``collision``) are checked as they are.
    """
    if task is not None and task.tows is not None:
        return _check_process(traj, cell, task, tolerance, collision)
    lim = cell.limit_arrays()
    axes = cell.axes
    violations: list[str] = []
    if traj.axes != axes:
        return CheckResult((f"axes {','.join(traj.axes)} do not match the cell's {','.join(axes)}",), {}, {})
    grow = 1.0 + tolerance
    memory.require(traj.duration / DENSE_DT * CHECK_SAMPLE_BYTES + traj.knots * 1000.0,
                   f"checking {traj.duration:.6g} s of trajectory every {DENSE_DT * 1000:g} ms")
    ext = segment_extrema(traj)

    t_dense = dense_times(traj, DENSE_DT)
    spline = traj.spline()
    q_dense = spline(t_dense)
    v_dense = spline(t_dense, 1)
    a_dense = spline(t_dense, 2)

    hi, lo, _ = ext["position"]                 # per segment: the highest and lowest values
    for j, axis in enumerate(axes):
        top = max(hi[:, j].max(), q_dense[:, j].max())
        bottom = min(lo[:, j].min(), q_dense[:, j].min())
        if top > lim["max"][j] + _RANGE_SLACK:
            seg = int(np.argmax(hi[:, j]))
            violations.append(f"{axis} range: {to_user(axis, top):.4f} {unit(axis)} > max "
                              f"{to_user(axis, lim['max'][j]):.4f} near t = {traj.t[seg]:.3f} s")
        if bottom < lim["min"][j] - _RANGE_SLACK:
            seg = int(np.argmin(lo[:, j]))
            violations.append(f"{axis} range: {to_user(axis, bottom):.4f} {unit(axis)} < min "
                              f"{to_user(axis, lim['min'][j]):.4f} near t = {traj.t[seg]:.3f} s")

    ratios = {}
    for kind, dense, limit, order in (("velocity", v_dense, lim["velocity"], 1),
                                      ("acceleration", a_dense, lim["acceleration"], 2)):
        hi_k, lo_k, t_k = ext[kind]
        peak_seg = np.maximum(np.abs(hi_k), np.abs(lo_k))            # (K-1, axes)
        peak = np.maximum(peak_seg.max(axis=0), np.abs(dense).max(axis=0))
        ratios[kind] = {a: float(p / limit[j]) for j, (a, p) in enumerate(zip(axes, peak))}
        for j, axis in enumerate(axes):
            bad = peak_seg[:, j] > limit[j] * grow
            if peak[j] > limit[j] * grow:
                seg = int(np.argmax(peak_seg[:, j]))
                where = f"at t = {t_k[seg, j]:.3f} s"
                if bad.sum() > 1:
                    first, last = np.flatnonzero(bad)[[0, -1]]
                    where += f" ({int(bad.sum())} segments between {traj.t[first]:.3f} and {traj.t[last + 1]:.3f} s)"
                violations.append(f"{axis} {kind}: {to_user(axis, peak[j]):.3f} {unit(axis, order)} > limit "
                                  f"{to_user(axis, limit[j]) * grow:.3f} {where}")

    speed_max = None
    if cell.layup_speed is not None:
        speed = tcp_speed(cell, spline, t_dense, traj.t[-1])
        worst = int(np.argmax(speed))
        speed_max = float(speed[worst])
        if speed_max > cell.layup_speed * grow:
            violations.append(f"TCP speed: {speed_max * 1000:.2f} mm/s > lay-up speed "
                              f"{cell.layup_speed * 1000 * grow:.2f} mm/s at t = {t_dense[worst]:.3f} s")

    deviation_max = task_error = None
    if task is not None:
        rows_problem = _task_rows_problem(traj, task)
        if rows_problem:
            violations.append(rows_problem)
        else:
            task_error, deviation_max, found = _check_task(cell, task, traj, t_dense, q_dense, spline, grow)
            violations += found
    clearance = None
    if collision:
        from .collision import gap_text, scene_for

        scene = scene_for(cell)
        if scene is not None:
            t_col, q_col = traj.sample(COLLISION_DT)
            distance, pairs = scene.distances(q_col)
            worst = int(np.argmin(distance))
            clearance = (float(distance[worst]), pairs[worst], float(t_col[worst]))
            if distance[worst] < scene.clearance:
                close = distance < scene.clearance
                violations.append(f"collision clearance: {pairs[worst]} {gap_text(distance[worst])} at "
                                  f"t = {t_col[worst]:.3f} s, below {scene.clearance * 1000:g} mm "
                                  f"({int(close.sum())} samples between {t_col[close][0]:.3f} and "
                                  f"{t_col[close][-1]:.3f} s)")
    return CheckResult(tuple(violations), ratios["velocity"], ratios["acceleration"], speed_max,
                       deviation_max, task_error, clearance)


def _check_process(traj: Trajectory, cell: Cell, task: Task, tolerance: float, collision: bool) -> CheckResult:
    """:func:`check_trajectory` of a course with tows: the trajectory (task indices as rows of the course as
    written) against the process course (lead-in, windows, lead-out: :mod:`fiberpost.tows`), and every tow end
    placed on it landing within 0.1 mm, the knife and the feed acting at the cutting speed or below."""
    from dataclasses import replace as replaced

    from .errors import FiberpostError
    from .tows import placed_events, process_course, process_trajectory

    process = process_course(cell, task)
    planned = process_trajectory(process, traj)
    result = check_trajectory(planned, cell, process.task, tolerance, collision)
    if result.violations:
        return result
    try:
        _, problems = placed_events(cell, process, planned)
    except FiberpostError as exc:
        return replaced(result, violations=(str(exc),))
    return replaced(result, violations=tuple(problems))


def _task_rows_problem(traj: Trajectory, task: Task) -> str | None:
    """The task rows stand at frames in strictly increasing order; a first (last) knot that is a row stands at
    the first (last) frame; None when they do.

    The first and last knots are rows on every course planned as written. On a course whose orientations
    were smoothed (:mod:`fiberpost.planning.jitter`) they stand within the tolerances of the end frames, not at
    them, and are no rows: the trajectory's ends then stand for the course's ends (:func:`row_brackets`).
    """
    rows = np.flatnonzero(traj.task_index >= 0)
    idx = traj.task_index[rows]
    n = len(task)
    if idx.size and idx.max() >= n:
        return f"task_index {int(idx.max())} is beyond the task's {n} frames"
    ends = ((0, 0, "first"), (traj.knots - 1, n - 1, "last"))
    for knot, frame, word in ends:
        if traj.task_index[knot] >= 0 and traj.task_index[knot] != frame:
            return (f"the {word} knot, a task row, must stand at task frame {frame} "
                    f"(task_index {int(traj.task_index[knot])})")
    _, frames = row_brackets(traj, n)
    back = np.flatnonzero(np.diff(frames) <= 0)
    if back.size:
        k = int(back[0])
        knots = np.concatenate([[0] if traj.task_index[0] < 0 else [], rows,
                                [traj.knots - 1] if traj.task_index[-1] < 0 else []]).astype(int)
        return (f"task rows must name the frames in increasing order: knot {int(knots[k + 1])} names frame "
                f"{int(frames[k + 1])} after frame {int(frames[k])}")
    return None


def row_brackets(traj: Trajectory, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The times and frames that bracket the course (:func:`fiberpost.course.course_pass`): the task rows', the
    trajectory's start standing for frame 0 and its end for frame n - 1 where its first or last knot is no
    row."""
    rows = np.flatnonzero(traj.task_index >= 0)
    t, frames = traj.t[rows], traj.task_index[rows]
    if traj.task_index[0] < 0:
        t, frames = np.concatenate([[traj.t[0]], t]), np.concatenate([[0], frames])
    if traj.task_index[-1] < 0:
        t, frames = np.concatenate([t, [traj.t[-1]]]), np.concatenate([frames, [n - 1]])
    return t, frames.astype(np.int64)


def _check_task(cell: Cell, task: Task, traj: Trajectory, t_dense: np.ndarray, q_dense: np.ndarray, spline,
                grow: float) -> tuple[tuple[float, float], float, list[str]]:
    """The task rule (DESIGN.md, second wave): task rows at their frames; every frame within the path tolerance
    of the TCP path, the head within the orientation tolerance at the nearest point, the frames in order; the
    TCP within the path tolerance of the course; the TCP speed within the CAM feed.

    Returns the worst task-row error (m, rad), the largest path deviation (m) and the violations.
    """
    violations: list[str] = []
    rows = traj.task_index >= 0
    reached = reached_frames(cell, traj.q[rows])
    want = task.frames[traj.task_index[rows]]
    pos_err, ang_err = frame_errors(task, reached, want)
    for name, err, tol, scale, unit in (("position", pos_err, TASK_POSITION_TOL, 1000, "mm"),
                                        ("orientation", ang_err, TASK_ANGLE_TOL, math.degrees(1), "deg")):
        bad = np.flatnonzero(err > tol)
        if bad.size:
            idx = traj.task_index[rows][bad]
            violations.append(f"task rows off their frames in {name} by more than {tol * scale:.2f} {unit}: "
                              f"{bad.size} row(s), first frame {int(idx[0])} by {err[bad[0]] * scale:.4f} {unit}")
    passing = pass_course(cell, task, traj, t_dense, q_dense, spline)
    tol = cell.path_tolerance * grow
    far = np.flatnonzero(passing.frame_distance > tol)
    if far.size:
        worst = int(far[np.argmax(passing.frame_distance[far])])
        violations.append(f"task frames off the TCP path: {far.size} frame(s) farther than the path tolerance "
                          f"{tol * 1000:.4f} mm, worst frame {worst} by {passing.frame_distance[worst] * 1000:.4f} mm "
                          f"(nearest at t = {passing.frame_time[worst]:.3f} s)")
    if passing.frame_angle is not None:
        angle_tol = cell.orientation_tolerance * grow
        off = np.flatnonzero(passing.frame_angle > angle_tol)
        if off.size:
            worst = int(off[np.argmax(passing.frame_angle[off])])
            violations.append(f"task frame orientation: {off.size} frame(s) with the head more than "
                              f"{math.degrees(angle_tol):.4f} deg off at the nearest point, worst frame {worst} by "
                              f"{math.degrees(passing.frame_angle[worst]):.4f} deg")
    back = np.flatnonzero(np.diff(passing.frame_time) < -ORDER_SLACK)
    if back.size:
        i = int(back[0])
        violations.append(f"task frames passed out of order: frame {i + 1} at t = {passing.frame_time[i + 1]:.4f} s "
                          f"before frame {i} at t = {passing.frame_time[i]:.4f} s ({back.size} such pair(s))")
    deviation = passing.sample_distance
    worst = int(np.argmax(deviation))
    if deviation[worst] > tol:
        violations.append(f"path deviation: {deviation[worst] * 1000:.4f} mm > path tolerance {tol * 1000:.4f} mm "
                          f"at t = {passing.t[worst]:.3f} s (course segment {int(passing.sample_segment[worst])})")
    limits = segment_speed_limits(cell.layup_speed, task)
    if task.feed is not None and limits is not None:
        speed = tcp_speed(cell, spline, passing.t, traj.t[-1])
        local = limits[passing.sample_segment] * grow
        over = np.flatnonzero(speed > local)
        if over.size:
            k = int(over[np.argmax(speed[over] / local[over])])
            violations.append(f"TCP speed: {speed[k] * 1000:.2f} mm/s > CAM feed {local[k] * 1000:.2f} mm/s of "
                              f"course segment {int(passing.sample_segment[k])} at t = {passing.t[k]:.3f} s")
    worst_row = (float(pos_err.max()), float(ang_err.max())) if pos_err.size else (0.0, 0.0)
    return worst_row, float(deviation[worst]), violations


def frame_errors(task: Task, reached: np.ndarray, want: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and orientation (rad) errors of reached frames against wanted ones; planar tasks in their
    plane and without orientation."""
    if task.position_only:
        pos_err = np.linalg.norm(reached[:, :2, 3] - want[:, :2, 3], axis=1)
        return pos_err, np.zeros_like(pos_err)
    pos_err = np.linalg.norm(reached[:, :3, 3] - want[:, :3, 3], axis=1)
    cos = (np.einsum("nij,nij->n", reached[:, :3, :3], want[:, :3, :3]) - 1) / 2
    return pos_err, np.arccos(np.clip(cos, -1, 1))


@dataclass(frozen=True, eq=False)
class Passing:
    """How a trajectory passes its course (:func:`fiberpost.course.course_pass`), with the head's orientation
    error at every frame's nearest point (None on planar tasks) and the sample times ``t``."""

    t: np.ndarray
    sample_distance: np.ndarray
    sample_segment: np.ndarray
    frame_distance: np.ndarray
    frame_time: np.ndarray
    frame_angle: np.ndarray | None


def pass_course(cell: Cell, task: Task, traj: Trajectory, t: np.ndarray, q: np.ndarray, spline=None) -> Passing:
    """Measure how the trajectory, sampled at t (ascending, the knots among them) with axis values q, passes
    the task; the task rows must be valid (:func:`_task_rows_problem`)."""
    spline = traj.spline() if spline is None else spline
    row_t, row_frame = row_brackets(traj, len(task))
    dims = 2 if task.position_only else 3
    points = reached_points(cell, q)[:, :dims]
    found = course_pass(task.frames[:, :dims, 3], row_t, row_frame, t, points)
    angle = None
    if not task.position_only:
        _, angle = frame_errors(task, reached_frames(cell, spline(found.frame_time)), task.frames)
    return Passing(t, found.sample_distance, found.sample_segment, found.frame_distance, found.frame_time, angle)


def tcp_speed(cell: Cell, spline, t: np.ndarray, t_end: float) -> np.ndarray:
    """TCP speed relative to the part (m/s) at times t, by central differences of the reached frames."""
    h = 1e-5
    ahead = reached_points(cell, spline(np.minimum(t + h, t_end)))
    behind = reached_points(cell, spline(np.maximum(t - h, 0.0)))
    span = np.minimum(t + h, t_end) - np.maximum(t - h, 0.0)
    return np.linalg.norm(ahead - behind, axis=1) / span


LINK_DT = 0.001   # s between the samples a link's lifts and clearance are measured on (before thinning)


def lift_problems(cell: Cell, traj: Trajectory, tolerance: float = 0.0) -> list[str]:
    """A linking move leaves the part and meets it along the tool axis: for the first and last
    :attr:`~fiberpost.cell.Cell.link_lift` of the TCP's distance from the course ends (in the workpiece frame;
    ``[process] link_lift_mm``, the least any link lifts), the TCP within the path tolerance of the line along
    the task frame's Z (the outward normal) at that end."""
    out = []
    t = dense_times(traj, LINK_DT)
    frames = reached_frames(cell, traj.spline()(t))
    tol = cell.path_tolerance * (1.0 + tolerance)
    for name, end, order in (("leaves", frames[0], slice(None)), ("meets", frames[-1], slice(None, None, -1))):
        p = frames[order, :3, 3] - end[:3, 3]
        along = p @ end[:3, 2]
        # Up to where the TCP first gets the link lift away from the course end.
        away = np.linalg.norm(p, axis=1)
        stop = int(np.argmax(away >= cell.link_lift)) if np.any(away >= cell.link_lift) else len(p)
        beside = np.linalg.norm(p[:stop] - along[:stop, None] * end[:3, 2], axis=1)
        if stop and (beside.max() > tol or along[:stop].min() < -tol):
            k = int(np.argmax(beside))
            out.append(f"the link {name} the part off its tool axis: {beside[k] * 1000:.4f} mm beside it "
                       f"{along[k] * 1000:.1f} mm out (path tolerance {tol * 1000:.4f} mm)")
    return out


def link_samples(traj: Trajectory, cell: Cell, scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, axis values and the lift mask of samples along a link no farther apart than the scene's edge
    step: no point of any body moves more than the step between consecutive samples (the bound of
    :meth:`~fiberpost.collision.Scene.edge_samples`). The mask marks the samples within the link lift
    (:attr:`~fiberpost.cell.Cell.link_lift`) of either course end, where the roller may still touch the part."""
    t = dense_times(traj, LINK_DT)
    q = traj.spline()(t)
    moved = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(q, axis=0)) @ scene.motion_radius)])
    step = scene.edge_step
    keep = np.unique(np.concatenate([np.searchsorted(moved, np.arange(0.0, moved[-1], step)), [len(t) - 1]]))
    keep = np.unique(np.concatenate([keep, np.maximum(keep - 1, 0)]))   # the sample before each step too
    t, q = t[keep], q[keep]
    p = reached_points(cell, q)
    return t, q, in_lift(cell, p, p[[0, -1]])


def in_lift(cell: Cell, p: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Which TCP points p (N, 3, workpiece frame) are within the link lift
    (:attr:`~fiberpost.cell.Cell.link_lift`) of either of a link's ends (2, 3): where its roller may still touch
    the part."""
    return ((np.linalg.norm(p - ends[0], axis=1) < cell.link_lift)
            | (np.linalg.norm(p - ends[1], axis=1) < cell.link_lift))


def check_link(traj: Trajectory, cell: Cell, tolerance: float = 0.0, collision: bool = True) -> CheckResult:
    """A linking move (``fiberpost check --link``): every limit (no task, no lay-up speed: it is off the
    course), the lifts along the tool axis (:func:`lift_problems`), and the clearance on samples no farther
    apart than the edge bound, the roller's contact with the part allowed only within the lifts."""
    import dataclasses

    free = dataclasses.replace(cell, layup_speed=None)
    result = check_trajectory(traj, free, None, tolerance, collision=False)
    if traj.axes != cell.axes:
        return result
    violations = list(result.violations) + lift_problems(cell, traj, tolerance)
    clearance = None
    if collision:
        from .collision import gap_text, scene_for

        contact = scene_for(cell)
        if contact is not None:
            scene = contact.off_the_part()
            t, q, in_lift = link_samples(traj, cell, scene)
            for which, mask in ((contact, in_lift), (scene, ~in_lift)):
                if not mask.any():
                    continue
                distance, pairs = which.distances(q[mask])
                k = int(np.argmin(distance))
                if clearance is None or distance[k] < clearance[0]:
                    clearance = (float(distance[k]), pairs[k], float(t[mask][k]))
                if distance[k] < which.clearance:
                    violations.append(f"collision clearance: {pairs[k]} {gap_text(distance[k])} at t = "
                                      f"{t[mask][k]:.3f} s, below {which.clearance * 1000:g} mm")
    return dataclasses.replace(result, violations=tuple(violations), clearance=clearance)
