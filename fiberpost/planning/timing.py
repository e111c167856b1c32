"""Time-optimal timing of a joint path under velocity (8b), acceleration (8c) and the lay-up speed.

Two steps. TOPP-RA (Pham & Pham 2018, the algorithm of toppra) finds the
fastest timing of the geometric path under the limits shrunk by
``PLAN_MARGIN``; then the knots of
the executable trajectory (clamped cubic spline in time, DESIGN.md) are fitted
to those times: every segment whose velocity, acceleration or TCP speed is
above the limit is stretched until the spline built from the rounded file
values respects every limit, and knots on the course are added where the
TCP leaves it by more than the path tolerance.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..cell import Cell
from ..check import pass_course, reached_points, segment_extrema
from ..course import ragged_ranges
from ..errors import PlanningError
from ..spline import CubicSpline
from ..task import Task, segment_speed_limits
from ..units import to_user, unit
from ..trajectory import Trajectory
from .. import kernels

PLAN_MARGIN = 0.01
"""TOPP-RA plans at 99 % of every velocity, acceleration and lay-up speed limit."""
FIT_TARGET = 0.999
"""The fitted spline keeps every ratio to a limit at or below 0.999 before rounding."""
GRID_PER_SEGMENT = 4
_SPEED_SAMPLES = 6      # TCP speed samples per knot segment while fitting
_MAX_ROUNDS = 20
_EQUALIZE_ROUNDS = 40
_STALL_ROUNDS = 6      # stop equalizing after this many rounds without a 0.01 % gain
_FIT_WINDOW = 4     # segments each side that share a stretch

PathFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""Axis values (N, axes) at fractional task indices s (N,), the task frame's origin shifted by offsets (N, 3) m."""


@dataclass(frozen=True, eq=False)
class Timing:
    """The time-optimal timing: path samples ``s`` and their times ``t`` (s)."""

    s: np.ndarray
    t: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def time_at(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self.s, self.t)


def segment_layup(limits: np.ndarray | None, s: np.ndarray) -> np.ndarray | None:
    """The TCP speed limit (m/s) of each knot segment between course positions s (K,): the lowest limit of the
    course segments it spans (``limits`` (n - 1,) per course segment, or None for no limit)."""
    if limits is None:
        return None
    s = np.asarray(s, dtype=float)
    lo = np.clip(np.floor(s[:-1] + 1e-9).astype(np.int64), 0, len(limits) - 1)
    hi = np.clip(np.ceil(s[1:] - 1e-9).astype(np.int64), lo + 1, len(limits))
    idx, starts = ragged_ranges(lo, hi - lo)
    return np.minimum.reduceat(limits[idx], starts)


def time_optimal(cell: Cell, s: np.ndarray, q: np.ndarray, *, layup: np.ndarray | None,
                 margin: float = PLAN_MARGIN, grid_per_segment: int = GRID_PER_SEGMENT) -> Timing:
    """TOPP-RA on the cubic spline through the knots (s, q): the fastest s(t) from rest to rest.

    Constraints: |qdot_j| <= (1 - margin) v_j (8b) and |qddot_j| <= (1 - margin) a_j
    (8c), at ``grid_per_segment`` gridpoints per knot segment. The lay-up speed
    (``layup`` (K - 1,) m/s per knot segment, None for none) enters as one more
    path coordinate, sigma(s), the time the course travelled takes at its
    lay-up speed (chords between the knots, where the TCP is on the course),
    with the velocity limit (1 - margin) and no acceleration limit; the fitted
    knots are checked against the true TCP speed afterwards. The reachability
    analysis runs in ``_topp.c`` (the interpolation scheme of toppra, whose
    results the tests compare with).
    """
    lim = cell.limit_arrays()
    scale = 1.0 - margin
    s = np.asarray(s, dtype=float)
    vel, acc = lim["velocity"] * scale, lim["acceleration"] * scale
    if layup is not None:
        p = reached_points(cell, q)
        sigma = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=-1) / layup)])
        q = np.column_stack([q, sigma])
        vel = np.append(vel, scale)
        acc = np.append(acc, 1e6)
    # The path parameter runs over [0, 1] (as in toppra, whose solver is sensitive to its scale).
    span = float(s[-1] - s[0])
    knots = (s - s[0]) / span
    spline = CubicSpline(knots, q)          # not-a-knot, as toppra's SplineInterpolator
    u = np.arange(grid_per_segment) / grid_per_segment
    grid = np.append((knots[:-1, None] + np.diff(knots)[:, None] * u).ravel(), 1.0)
    x = _reachability(grid, spline(grid, 1), spline(grid, 2), vel, acc, s[0] + grid * span)
    sd = np.sqrt(np.maximum(x, 0.0))
    dt = 2.0 * np.diff(grid) / np.maximum(sd[:-1] + sd[1:], 1e-12)
    return Timing(s[0] + grid * span, np.concatenate([[0.0], np.cumsum(dt)]))


def _reachability(grid: np.ndarray, a: np.ndarray, b: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                  where: np.ndarray) -> np.ndarray:
    """sdot^2 at the gridpoints (the C kernel); PlanningError where the path cannot be followed, naming the
    course position (``where``, m of course measure at each gridpoint)."""
    n, dof = a.shape
    x = np.empty(n)
    work = np.empty(n)
    code = _TOPP(n, dof, np.ascontiguousarray(grid), np.ascontiguousarray(a), np.ascontiguousarray(b),
                 np.ascontiguousarray(vel, dtype=float), np.ascontiguousarray(acc, dtype=float), x, work)
    if code != 0:
        raise PlanningError(f"time-optimal parameterization failed: the path cannot be followed from rest to "
                            f"rest within the velocity and acceleration limits, stuck {where[code - 1] * 1000:.1f} mm "
                            f"along the course measure (gridpoint {code - 1} of {n}); the joint path turns too "
                            f"sharply there: move the course away from the singular or limit position it passes, or "
                            f"raise --singularity-margin")
    return x


_TOPP = kernels.load("fiberpost.planning._topp", "fp_topp", ctypes.c_int, [ctypes.c_int, ctypes.c_int] + [kernels.F64] * 7)


def _segment_ratios(cell: Cell, traj: Trajectory, lim: dict[str, np.ndarray], layup: np.ndarray | None) -> np.ndarray:
    """Per knot segment: the worst of velocity ratio, sqrt(acceleration ratio), TCP speed ratio (``layup``:
    the TCP speed limit of each knot segment, or None).

    Stretching a segment's time by a factor f divides its velocities by f and
    its accelerations by about f^2, hence the square root.
    """
    ext = segment_extrema(traj)
    vel = np.maximum(np.abs(ext["velocity"][0]), np.abs(ext["velocity"][1])) / lim["velocity"]
    acc = np.maximum(np.abs(ext["acceleration"][0]), np.abs(ext["acceleration"][1])) / lim["acceleration"]
    ratio = np.maximum(vel.max(axis=1), np.sqrt(acc.max(axis=1)))
    pos_hi, pos_lo = ext["position"][0], ext["position"][1]
    over = (pos_hi > lim["max"] + 1e-9) | (pos_lo < lim["min"] - 1e-9)
    if np.any(over):
        k, j = (int(v[0]) for v in np.nonzero(over))
        high = pos_hi[k, j] > lim["max"][j] + 1e-9
        reached, bound = (pos_hi[k, j], lim["max"][j]) if high else (pos_lo[k, j], lim["min"][j])
        rows = np.flatnonzero(traj.task_index[:k + 1] >= 0)
        near = f", after task frame {int(traj.task_index[rows[-1]])}" if rows.size else ""
        raise PlanningError(
            f"the fitted spline leaves the range of {traj.axes[j]} between knots {k} and {k + 1} "
            f"(t = {traj.t[k]:.3f}-{traj.t[k + 1]:.3f} s{near}): {to_user(traj.axes[j], reached):.3f} "
            f"{unit(traj.axes[j])}, beyond its {'max' if high else 'min'} {to_user(traj.axes[j], bound):.3f} "
            f"{unit(traj.axes[j])}; the path runs that close to the limit "
            f"there: move the course away from it ([part] mount, --place, the positioner's base), or widen the "
            f"range in [limits] if the robot allows")
    if layup is not None:
        u = (np.arange(_SPEED_SAMPLES) + 0.5) / _SPEED_SAMPLES
        t = (traj.t[:-1, None] + np.diff(traj.t)[:, None] * u).ravel()
        spline = traj.spline()
        h = 1e-5
        pa = reached_points(cell, spline(t - h))
        pb = reached_points(cell, spline(t + h))
        speed = (np.linalg.norm(pb - pa, axis=-1) / (2 * h)).reshape(-1, _SPEED_SAMPLES)
        ratio = np.maximum(ratio, speed.max(axis=1) / layup)
    return ratio


MIN_SEGMENT_S = 0.012
"""The shortest knot segment planned: one interpolation cycle of a KUKA KR C4 (12 ms, the IPO cycle RSI runs
at; FACTS.md), so that no TIME_BLOCK PART is shorter than the controller's cycle. ABB documents no shortest
MoveAbsJ \\T for the IRC5 that could be found, so the same figure holds for RAPID."""


def fit_knots(cell: Cell, t: np.ndarray, q: np.ndarray, task_index: np.ndarray,
              target: float = FIT_TARGET, layup: np.ndarray | None = None) -> Trajectory:
    """Knot times for which the clamped spline through the rounded knots keeps every ratio <= target.

    ``layup``: the TCP speed limit of each knot segment (m/s), None off the course.

    Starting from TOPP-RA's times, every segment's duration is scaled by
    (r / target)^0.5 of its neighbourhood's worst ratio r: slower where a
    limit is exceeded, faster where there is slack (stretching alone makes the
    spacing uneven, and an uneven spline accelerates harder). The best round
    is then scaled uniformly in time by its worst ratio: the clamped spline
    through the same knots with every time multiplied by f is q(t / f), so its
    velocities drop by f and its accelerations by f^2, exactly. No segment is
    shorter than :data:`MIN_SEGMENT_S`.
    """
    lim = cell.limit_arrays()
    shortest = MIN_SEGMENT_S + 2e-6            # still 12 ms after the knot times are rounded to microseconds
    h = np.maximum(np.diff(t), shortest)
    best_h, best_cost, best_round = h, math.inf, 0
    for rnd in range(_EQUALIZE_ROUNDS):
        traj = _knotted(cell, h, task_index, q)
        ratio = _segment_ratios(cell, traj, lim, layup)
        cost = traj.duration * max(1.0, float(ratio.max()) / target)
        if cost < best_cost * (1.0 - 1e-4):
            best_round = rnd
        if cost < best_cost:
            best_h, best_cost = h, cost
        if rnd - best_round >= _STALL_ROUNDS:
            break
        local = _sliding(ratio, _FIT_WINDOW, np.max)
        h = np.maximum(h * np.sqrt(_sliding(local, _FIT_WINDOW, np.mean) / target), shortest)
    h = best_h
    for _ in range(_MAX_ROUNDS):
        traj = _knotted(cell, h, task_index, q)
        worst = float(_segment_ratios(cell, traj, lim, layup).max())
        if worst <= target:
            return traj
        h = h * (worst / target) * (1.0 + 1e-6)
    ratio = _segment_ratios(cell, traj, lim, layup)
    k = int(np.argmax(ratio))
    raise PlanningError(f"could not fit the trajectory's knots inside the limits: the worst ratio to a limit "
                        f"{worst:.4f}, between knots {k} and {k + 1} (t = {traj.t[k]:.3f}-{traj.t[k + 1]:.3f} s); "
                        f"the joint path is too rough there for its velocity and acceleration limits: smooth the "
                        f"course in CAM or raise the limits in [limits]")


def _sliding(values: np.ndarray, half: int, reduce) -> np.ndarray:
    """``reduce`` over the window of ``half`` values each side of every value, the ends repeated beyond."""
    padded = np.pad(values, half, mode="edge")
    return reduce(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1), axis=-1)


def _knotted(cell: Cell, h: np.ndarray, task_index: np.ndarray, q: np.ndarray) -> Trajectory:
    return Trajectory(cell.axes, np.concatenate([[0.0], np.cumsum(h)]), task_index, q).rounded()


def knot_segment_errors(cell: Cell, task: Task, traj: Trajectory, samples: int = 16) -> tuple[np.ndarray, float]:
    """Per knot segment, the worst ratio of an error to its tolerance: the TCP's distance from the course,
    the distance of the task frames passed there from the TCP path and the head's orientation error at them
    (path tolerance, orientation tolerance); and the TCP's largest distance from the course (m)."""
    u = np.arange(1, samples) / samples
    inner = (traj.t[:-1, None] + np.diff(traj.t)[:, None] * u).ravel()
    t = np.sort(np.concatenate([traj.t, inner]))
    passing = pass_course(cell, task, traj, t, traj.spline()(t))
    ratio = np.zeros(traj.knots - 1)
    segment = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, traj.knots - 2)
    np.maximum.at(ratio, segment, passing.sample_distance / cell.path_tolerance)
    frame_ratio = passing.frame_distance / cell.path_tolerance
    if passing.frame_angle is not None:
        frame_ratio = np.maximum(frame_ratio, passing.frame_angle / cell.orientation_tolerance)
    at = np.clip(np.searchsorted(traj.t, passing.frame_time, side="right") - 1, 0, traj.knots - 2)
    np.maximum.at(ratio, at, frame_ratio)
    return ratio, float(passing.sample_distance.max())


def build_trajectory(cell: Cell, task: Task, path: PathFunction, knots: np.ndarray | None = None,
                     grid_per_segment: int = GRID_PER_SEGMENT,
                     max_insert_rounds: int = 8) -> tuple[Trajectory, Timing, float]:
    """The executable trajectory of a geometric path: TOPP-RA timing, knots fitted, knots added near the course.

    The knots start at the task frames ``knots`` (default every frame), thinned
    where TOPP-RA's first timing puts them closer than a controller cycle
    (:data:`MIN_SEGMENT_S`); TOPP-RA
    times the joint-space spline through them and the knots are fitted to
    those times. Where the fitted trajectory passes a task frame, or leaves
    the course, by more than the tolerances (path, orientation), the knot
    segment and those near it (above 90 % of a tolerance) get a knot: the task
    frame in the middle of the segment when it spans frames; else the point
    the trajectory passed at its middle, pulled towards the course to within
    90 % of the path tolerance (pulling it onto the course would make the
    curve wiggle, and wiggles cost time). Returns the trajectory, TOPP-RA's
    timing of the final knots' path and the TCP's largest distance from the
    course (m).
    """
    n = len(task)
    knots_s = np.arange(n, dtype=float) if knots is None else np.asarray(knots, dtype=float)
    offsets = np.zeros((len(knots_s), 3))
    tol = cell.path_tolerance
    limits = segment_speed_limits(cell.layup_speed, task)

    def timed(knots_s: np.ndarray, offsets: np.ndarray):
        """The knots' axis values, lay-up limits, course positions and TOPP-RA's timing of them."""
        q = path(knots_s, offsets)
        layup = segment_layup(limits, knots_s)
        x = task.position(knots_s)
        return q, layup, x, time_optimal(cell, x, q, layup=layup, grid_per_segment=grid_per_segment)

    for round_ in range(max_insert_rounds + 1):
        q, layup, x, timing = timed(knots_s, offsets)
        if round_ == 0:
            keep = _spaced(timing.time_at(x), MIN_SEGMENT_S * THIN_MARGIN)
            if len(keep) < len(knots_s):           # knots closer than a controller cycle: fewer of them
                knots_s, offsets = knots_s[keep], offsets[keep]
                q, layup, x, timing = timed(knots_s, offsets)
        task_index = np.where(offsets.any(axis=1) | ~np.isclose(knots_s, np.round(knots_s)), -1,
                              np.round(knots_s)).astype(np.int64)
        traj = fit_knots(cell, timing.time_at(x), q, task_index, layup=layup)
        errors, deviation = knot_segment_errors(cell, task, traj)
        if not np.any(errors > FIT_TARGET):
            return traj, timing, deviation
        split = np.flatnonzero(_sliding(errors > 0.9, 1, np.any))
        lo, hi = knots_s[split], knots_s[split + 1]
        first, last = np.floor(lo).astype(np.int64) + 1, np.ceil(hi).astype(np.int64) - 1
        spans = first <= last
        # Segments that span task frames get the frame nearest their middle; the others a pulled midpoint.
        middle = np.clip(np.round((lo + hi) / 2), first, last)
        s_new = [middle[spans]]
        offsets_new = [np.zeros((int(spans.sum()), 3))]
        bare = split[~spans]
        if bare.size:
            t_mid = (traj.t[bare] + traj.t[bare + 1]) / 2
            passed = reached_points(cell, traj.spline()(t_mid))
            s_mid, away = _foot_on_course(task, passed, knots_s[bare], knots_s[bare + 1])
            dist = np.linalg.norm(away, axis=-1, keepdims=True)
            s_new.append(s_mid)
            offsets_new.append(away * np.minimum(1.0, 0.9 * tol / np.maximum(dist, 1e-15)))
        order = np.argsort(np.concatenate([knots_s, *s_new]), kind="stable")
        knots_s = np.concatenate([knots_s, *s_new])[order]
        offsets = np.concatenate([offsets, *offsets_new])[order]
    k = int(np.argmax(errors))
    raise PlanningError(
        f"the trajectory misses the course by {errors[k] * 100:.0f} % of its tolerances (path {tol * 1000:.4f} mm, "
        f"orientation {math.degrees(cell.orientation_tolerance):.4f} deg) after {max_insert_rounds} rounds of "
        f"knots, worst between knots {k} and {k + 1} (t = {traj.t[k]:.3f}-{traj.t[k + 1]:.3f} s, course frames "
        f"{knots_s[k]:.1f}-{knots_s[k + 1]:.1f}, {task.position(knots_s[k]) * 1000:.1f} mm along the course "
        f"measure); the course turns there faster than the axes can follow within the tolerances: raise "
        f"[process] path_tolerance_mm or orientation_tolerance_deg, or smooth the course in CAM")


THIN_MARGIN = 1.1
"""Starting knots are kept this many controller cycles apart in TOPP-RA's first timing (fitting moves them a
little)."""


def _spaced(t: np.ndarray, shortest: float) -> np.ndarray:
    """Indices of knots at times t no closer than ``shortest`` to the previous one kept and to the end, the
    first and the last kept: where the knots are denser than the controller can run, the spline through fewer
    of them (knots are added back wherever it leaves the course)."""
    keep = [0]
    for k in range(1, len(t) - 1):
        if t[k] - t[keep[-1]] >= shortest and t[-1] - t[k] >= shortest:
            keep.append(k)
    keep.append(len(t) - 1)
    return np.asarray(keep)


def _foot_on_course(task: Task, points: np.ndarray, s_lo: np.ndarray, s_hi: np.ndarray):
    """For points the trajectory passed between knots s_lo and s_hi: the course index of their foot on the
    course segment (kept inside the knot interval) and the points' offset from it (m)."""
    i = np.minimum(np.floor(s_lo).astype(int), len(task) - 2)
    a = task.frames[i, :3, 3]
    ab = task.frames[i + 1, :3, 3] - a
    u = np.einsum("ij,ij->i", points - a, ab) / np.einsum("ij,ij->i", ab, ab)
    span = s_hi - s_lo
    s_new = np.clip(i + u, s_lo + 0.2 * span, s_hi - 0.2 * span)
    foot = a + (s_new - i)[:, None] * ab
    away = points - foot
    if task.position_only:
        away[:, 2] = 0.0
    return s_new, away
