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

from .cell import Cell
from .kinematics import forward, task_frame_in_workpiece
from .task import Task
from .trajectory import Trajectory

DENSE_DT = 0.001                # s between dense samples
COLLISION_DT = 0.002            # s between collision samples
TASK_POSITION_TOL = 1e-5        # m (0.01 mm)
TASK_ANGLE_TOL = math.radians(0.01)
_RANGE_SLACK = 1e-9             # rad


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
    return task_frame_in_workpiece(cell, forward(cell, q[:, :-1]), q[:, -1])


def segment_extrema(traj: Trajectory) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per quantity (position, velocity, acceleration): max and min over each segment (K-1, axes) and where.

    Returns ``{kind: (max, min, t_of_worst_abs)}``; exact for the cubic pieces.
    """
    spline = traj.spline()
    c = spline.c                                  # (4, K-1, axes): q = c0 tau^3 + c1 tau^2 + c2 tau + c3
    h = np.diff(traj.t)[:, None] * np.ones(c.shape[2])
    t0 = traj.t[:-1, None] * np.ones(c.shape[2])
    c0, c1, c2, c3 = c

    def extrema(values: list[np.ndarray], taus: list[np.ndarray]):
        vals = np.stack(values)
        taus_ = np.stack(taus)
        worst = np.argmax(np.abs(vals), axis=0)
        t_worst = t0 + np.take_along_axis(taus_, worst[None], axis=0)[0]
        return np.nanmax(vals, axis=0), np.nanmin(vals, axis=0), t_worst

    acc = extrema([2 * c1, 6 * c0 * h + 2 * c1], [0 * h, h])
    with np.errstate(divide="ignore", invalid="ignore"):
        tau_v = np.where(c0 != 0, -c1 / (3 * c0), np.nan)
    inside = (tau_v > 0) & (tau_v < h)
    v_star = np.where(inside, 3 * c0 * tau_v**2 + 2 * c1 * tau_v + c2, np.nan)
    vel = extrema([c2, 3 * c0 * h**2 + 2 * c1 * h + c2, np.where(inside, v_star, c2)],
                  [0 * h, h, np.where(inside, tau_v, 0 * h)])
    # Position extrema: roots of the velocity inside the segment.
    a, b, cc = 3 * c0, 2 * c1, c2
    disc = b * b - 4 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        roots = [np.where(a != 0, (-b + sq) / (2 * a), -cc / b), np.where(a != 0, (-b - sq) / (2 * a), np.nan)]
    pos_vals = [c3, c0 * h**3 + c1 * h**2 + c2 * h + c3]
    pos_taus = [0 * h, h]
    for r in roots:
        ok = (r > 0) & (r < h)
        pos_vals.append(np.where(ok, ((c0 * r + c1) * r + c2) * r + c3, c3))
        pos_taus.append(np.where(ok, r, 0 * h))
    pos = extrema(pos_vals, pos_taus)
    return {"position": pos, "velocity": vel, "acceleration": acc}


def check_trajectory(traj: Trajectory, cell: Cell, task: Task | None = None,
                     tolerance: float = 0.0, collision: bool = True) -> CheckResult:
    """Check every limit of the cell (and the task, when given); ``tolerance`` is a fraction (0.01 = 1 %).

    The tolerance widens the velocity, acceleration, TCP speed and path
    deviation limits; joint ranges, the task frames and the collision
    clearance (eq. 9, samples every ``COLLISION_DT``, when the cell has
    collision geometry and ``collision``) are checked as they are.
    """
    lim = cell.limit_arrays()
    axes = cell.axes
    violations: list[str] = []
    if traj.axes != axes:
        return CheckResult((f"axes {','.join(traj.axes)} do not match the cell's {','.join(axes)}",), {}, {})
    grow = 1.0 + tolerance
    ext = segment_extrema(traj)

    t_dense, q_dense = traj.sample(DENSE_DT)
    spline = traj.spline()
    v_dense = spline(t_dense, 1)
    a_dense = spline(t_dense, 2)

    lo, hi, t_worst = ext["position"]
    for j, axis in enumerate(axes):
        top = max(hi[:, j].max(), q_dense[:, j].max())
        bottom = min(lo[:, j].min(), q_dense[:, j].min())
        if top > lim["max"][j] + _RANGE_SLACK:
            seg = int(np.argmax(hi[:, j]))
            violations.append(f"{axis} range: {math.degrees(top):.4f} deg > max {math.degrees(lim['max'][j]):.4f} "
                              f"near t = {traj.t[seg]:.3f} s")
        if bottom < lim["min"][j] - _RANGE_SLACK:
            seg = int(np.argmin(lo[:, j]))
            violations.append(f"{axis} range: {math.degrees(bottom):.4f} deg < min {math.degrees(lim['min'][j]):.4f} "
                              f"near t = {traj.t[seg]:.3f} s")

    ratios = {}
    for kind, dense, limit, unit in (("velocity", v_dense, lim["velocity"], "deg/s"),
                                     ("acceleration", a_dense, lim["acceleration"], "deg/s^2")):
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
                violations.append(f"{axis} {kind}: {math.degrees(peak[j]):.3f} {unit} > limit "
                                  f"{math.degrees(limit[j]) * grow:.3f} {where}")

    speed_max = None
    if cell.layup_speed is not None:
        h = 1e-5
        ahead = reached_frames(cell, spline(np.minimum(t_dense + h, traj.t[-1])))[:, :3, 3]
        behind = reached_frames(cell, spline(np.maximum(t_dense - h, traj.t[0])))[:, :3, 3]
        span = np.minimum(t_dense + h, traj.t[-1]) - np.maximum(t_dense - h, traj.t[0])
        speed = np.linalg.norm(ahead - behind, axis=-1) / span
        worst = int(np.argmax(speed))
        speed_max = float(speed[worst])
        if speed_max > cell.layup_speed * grow:
            violations.append(f"TCP speed: {speed_max * 1000:.2f} mm/s > lay-up speed "
                              f"{cell.layup_speed * 1000 * grow:.2f} mm/s at t = {t_dense[worst]:.3f} s")

    deviation_max = task_error = None
    if task is not None:
        violations += _check_task_rows(traj, task)
        rows = traj.task_index >= 0
        reached = reached_frames(cell, traj.q[rows])
        want = task.frames[traj.task_index[rows]]
        pos_err = np.linalg.norm(reached[:, :3, 3] - want[:, :3, 3], axis=-1)
        if task.position_only:
            pos_err = np.linalg.norm(reached[:, :2, 3] - want[:, :2, 3], axis=-1)
            ang_err = np.zeros_like(pos_err)
        else:
            cos = (np.einsum("nij,nij->n", reached[:, :3, :3], want[:, :3, :3]) - 1) / 2
            ang_err = np.arccos(np.clip(cos, -1, 1))
        task_error = (float(pos_err.max()), float(ang_err.max()))
        for name, err, tol, scale, unit in (("position", pos_err, TASK_POSITION_TOL, 1000, "mm"),
                                            ("orientation", ang_err, TASK_ANGLE_TOL, math.degrees(1), "deg")):
            bad = np.flatnonzero(err > tol)
            if bad.size:
                idx = traj.task_index[rows][bad]
                violations.append(f"task frames missed in {name} by more than {tol * scale:.2f} {unit}: "
                                  f"{bad.size} frame(s), first {int(idx[0])} by {err[bad[0]] * scale:.4f} {unit}")
        deviation_max = _path_deviation(traj, task, t_dense, reached_frames(cell, q_dense))
        if deviation_max is not None and deviation_max > cell.path_tolerance * grow:
            violations.append(f"path deviation: {deviation_max * 1000:.4f} mm > path tolerance "
                              f"{cell.path_tolerance * 1000 * grow:.4f} mm")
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


def _check_task_rows(traj: Trajectory, task: Task) -> list[str]:
    """The task rows must visit every task frame once, in order."""
    idx = traj.task_index[traj.task_index >= 0]
    if not np.array_equal(idx, np.arange(len(task))):
        if idx.size and idx.max() >= len(task):
            return [f"task_index {int(idx.max())} is beyond the task's {len(task)} frames"]
        return [f"task rows do not visit the task's {len(task)} frames once each in order "
                f"(found {idx.size} task rows)"]
    return []


def course_distance(traj: Trajectory, task: Task, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance (m) of points (N, 3) passed at times t from the course segment they are on.

    The segment is the one between the task frames whose task rows bracket t.
    Planar tasks are measured in their plane.
    """
    rows = np.flatnonzero(traj.task_index >= 0)
    seg = np.clip(np.searchsorted(traj.t[rows], t, side="right") - 1, 0, len(task) - 2)
    a = task.frames[seg, :3, 3]
    b = task.frames[seg + 1, :3, 3]
    p = points
    if task.position_only:
        a, b, p = a[:, :2], b[:, :2], p[:, :2]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=-1)


def _path_deviation(traj: Trajectory, task: Task, t_dense: np.ndarray, frames_dense: np.ndarray) -> float | None:
    """Largest distance of the reached task-frame origin from the course (m); None without valid task rows."""
    rows = np.flatnonzero(traj.task_index >= 0)
    if len(rows) < 2 or not np.array_equal(traj.task_index[rows], np.arange(len(task))):
        return None
    return float(np.max(course_distance(traj, task, t_dense, frames_dense[:, :3, 3])))
