"""Baselines the final trajectory is compared with (report.json ``baselines``).

- fixed positioner: q_p held at one sample for the whole course, the best such (None when no sample
  admits every task frame, as on every reference cell);
- constant-rate positioner: q_p linear along the course, the best such;
- constant TCP speed: the fastest course at a constant TCP speed along the final path (the assumption
  of the earlier works the paper cites), with constant-rate ramps from and to rest, under the joint
  velocity and acceleration limits and the lay-up speed;
- the DP path re-timed without smoothing.

Each timed baseline goes through the same re-timing and knot fitting as the final trajectory.
"""

from __future__ import annotations

import numpy as np
from ..errors import PlanningError
from .graph import ADMISSIBLE, LayeredGraph
from .neldermead import minimize
from .smoothing import CoursePath
from .timing import build_trajectory

_MAX_FIXED_CANDIDATES = 24


def built_time(path: CoursePath, collision: bool = False) -> float | None:
    """The duration of the path's trajectory; None when it cannot be built or, with ``collision``, when it
    comes closer than the clearance to anything (a baseline the cell cannot run is no comparison)."""
    try:
        trajectory = build_trajectory(path.cell, path.task, path, path.layers)[0]
    except PlanningError:
        return None
    if collision:
        from ..check import check_trajectory

        result = check_trajectory(trajectory, path.cell, path.task, collision=True)
        if any(v.startswith("collision") for v in result.violations):
            return None
    return trajectory.duration


def fixed_positioner(graph: LayeredGraph, template: CoursePath) -> float | None:
    """The best course time with q_p held still; None when no q_p sample admits every layer."""
    if graph.grid is not None and np.any(graph.grid.origin != 0):
        return None                   # a band around a path: the grid nodes differ from layer to layer
    full = np.all(graph.cause == ADMISSIBLE, axis=0)              # (m, postures)
    candidates = np.argwhere(full)
    if len(candidates) == 0:
        return None
    pick = candidates[np.linspace(0, len(candidates) - 1, min(len(candidates), _MAX_FIXED_CANDIDATES)).astype(int)]
    best: tuple[float, CoursePath] | None = None
    n = graph.frames
    for k, posture in pick:
        reference = np.stack([v[np.arange(n), k, posture, 0] for v in graph.axis_values], axis=-1)
        if graph.grid is None:
            value = float(graph.q_p[k])
            profile = lambda s, v=value: np.full(np.shape(s), v)          # noqa: E731
        else:
            value = graph.grid.values(0, np.array([k]))[0]
            profile = lambda s, v=value: np.broadcast_to(v, np.shape(s) + v.shape).copy()  # noqa: E731
        path = CoursePath(template.cell, template.task, int(posture), profile,
                          reference, template.layers, template.singularity_margin)
        quick = path.quick_time()
        if quick is not None and (best is None or quick < best[0]):
            best = (quick, path)
    return None if best is None else built_time(best[1])


def rate_profile(x: np.ndarray):
    """q_p = x[0] + x[1] u (u the course fraction): the positioner at a constant rate along the course; on
    several redundant axes x (2 r,) holds every axis's intercept, then every axis's slope: each at its own
    constant rate."""
    x = np.asarray(x, dtype=float)
    if x.size > 2:
        a, b = x.reshape(2, -1)
        return lambda u: a + b * np.asarray(u, dtype=float)[..., None]
    return lambda u, a=float(x[0]), b=float(x[1]): a + b * np.asarray(u, dtype=float)


def best_constant_rate(raw: CoursePath, q_p: np.ndarray, max_evaluations: int = 50) -> np.ndarray | None:
    """(intercept, slope) of the fastest linear q_p (at the layers: ``q_p``) found, or None when no linear q_p
    is admissible.

    Nelder-Mead starts from the better admissible of the DP path's linear fit
    and the line through its end values, or, when neither is admissible, from
    the best of a 7 x 7 grid of start and end values over the DP path's range
    widened by 20 degrees.
    """
    u = raw.task.fraction(raw.layers)

    def quick(x: np.ndarray) -> float:
        value = raw.with_profile(rate_profile(x)).quick_time()
        return 1e6 if value is None else value

    slope, intercept = np.polyfit(u, q_p, 1)
    if q_p.ndim == 2:                                   # several redundant axes: (2 r,) as rate_profile takes
        starts = [np.concatenate([intercept, slope]), np.concatenate([q_p[0], q_p[-1] - q_p[0]])]
    else:
        starts = [np.array([intercept, slope]), np.array([q_p[0], q_p[-1] - q_p[0]])]
    scored = [(quick(x), i) for i, x in enumerate(starts)]
    if min(scored)[0] >= 1e6 and q_p.ndim == 2:
        return None
    if min(scored)[0] >= 1e6:
        span = np.linspace(q_p.min() - np.radians(20), q_p.max() + np.radians(20), 7)
        starts = [np.array([a, b - a]) for a in span for b in span]
        scored = [(quick(x), i) for i, x in enumerate(starts)]
        if min(scored)[0] >= 1e6:
            return None
    x0 = starts[min(scored)[1]]
    result = minimize(quick, x0, max_evaluations, xatol=1e-5, fatol=1e-4)
    return np.asarray(result.x) if result.fun < min(scored)[0] else x0


def constant_tcp_speed(path: CoursePath, samples_per_segment: int = 8) -> float | None:
    """The fastest course at a constant TCP speed v along the path, with ramps from and to rest.

    With sigma the course length travelled: sigma accelerates at a constant
    rate A from rest to v, cruises at v and decelerates at A to rest, so the
    time is L / v + v / A. Every sample of the path must keep
    |q_j' sigmadot| <= v_j and |q_j'' sigmadot^2 + q_j' sigmaddot| <= a_j
    (derivatives in sigma) and v <= the lay-up speed. For each v on a grid
    the largest admissible A is found by bisection; the fastest (v, A) wins.
    """
    cell, layers = path.cell, path.layers
    count = (len(layers) - 1) * samples_per_segment + 1
    s = np.interp(np.linspace(0.0, len(layers) - 1.0, count), np.arange(len(layers)), layers)
    try:
        q = path(s)
    except PlanningError:
        return None
    from ..check import reached_points
    p = reached_points(cell, q)
    sigma = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=-1))])
    length = float(sigma[-1])
    lim = cell.limit_arrays()
    d1 = np.abs(np.gradient(q, sigma, axis=0))
    d2 = np.gradient(np.gradient(q, sigma, axis=0), sigma, axis=0)
    d1s = np.gradient(q, sigma, axis=0)
    with np.errstate(divide="ignore"):
        v_cruise = min(np.min(lim["velocity"] / d1.max(axis=0)),
                       np.min(np.sqrt(lim["acceleration"] / np.abs(d2).max(axis=0))))
    if cell.layup_speed is not None:
        v_cruise = min(v_cruise, cell.layup_speed)

    def admissible(v: float, acc: float) -> bool:
        ramp = v * v / (2.0 * acc)
        if 2.0 * ramp > length:
            return False
        up, down = sigma < ramp, sigma > length - ramp
        sd2 = np.where(up, 2 * acc * sigma, np.where(down, 2 * acc * (length - sigma), v * v))
        sdd = np.where(up, acc, np.where(down, -acc, 0.0))
        ok_v = np.all(d1 * np.sqrt(sd2)[:, None] <= lim["velocity"])
        ok_a = np.all(np.abs(d2 * sd2[:, None] + d1s * sdd[:, None]) <= lim["acceleration"])
        return bool(ok_v and ok_a)

    best = None
    for v in np.linspace(0.2, 1.0, 17) * v_cruise:
        lo, hi = 0.0, 1e3
        if not admissible(v, hi):
            for _ in range(40):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if admissible(v, mid) else (lo, mid)
            if lo == 0.0:
                continue
        else:
            lo = hi
        total = length / v + v / lo
        best = total if best is None else min(best, total)
    return best


def dp_path_retimed(raw: CoursePath) -> float | None:
    """The DP path (q_p linear between layers) re-timed and fitted, without smoothing."""
    return built_time(raw)




def held_track(template: CoursePath, steps: np.ndarray, every: int, singularity_margin: float | None,
               node_filter=None, collision: bool = True) -> float | None:
    """The best course time with the track held still at one place (every ``every``-th sample of its grid)
    and the positioner axes free: per place the search over the positioner axes (eq. 15), the fastest place's
    path smoothed and re-timed; None when no place admits the whole course."""
    from dataclasses import replace

    from .dp import search
    from .gridsearch import held_axis_graphs
    from .smoothing import linear_profile, smooth

    cell, task, layers = template.cell, template.task, template.layers
    held = len(cell.redundant) - 1                                  # T1, the last redundant axis
    layer_task = replace(task, frames=task.frames[layers], feed=None)
    best = None
    for _, graph in held_axis_graphs(cell, layer_task, steps, held, singularity_margin, node_filter, every):
        found = search(graph).best
        if found is not None and (best is None or found.time_s < best.time_s):
            best = found
    if best is None:
        return None
    dof = cell.robot_dof
    raw = CoursePath(cell, task, best.posture, linear_profile(task.fraction(layers), best.q[:, dof:]),
                     best.q[:, :dof], layers, singularity_margin)
    try:
        path = smooth(raw, best.q[:, dof:]).path
    except PlanningError:
        path = raw
    return built_time(path, collision)


def sequential_axes(graph: LayeredGraph, template: CoursePath, collision: bool = True) -> float | None:
    """The course time with the redundant axes moved one after the other (every edge moves one of them, the
    others held: the comparison of Gao et al. 2018): the search over such edges, its path re-timed."""
    from .dp import search
    from .gridsearch import axis_aligned
    from .smoothing import linear_profile

    best = search(axis_aligned(graph)).best
    if best is None:
        return None
    cell, task, layers = template.cell, template.task, template.layers
    dof = cell.robot_dof
    raw = CoursePath(cell, task, best.posture, linear_profile(task.fraction(layers), best.q[:, dof:]),
                     best.q[:, :dof], layers, template.singularity_margin)
    return built_time(raw, collision)
