"""The fastest link near a first one: a clamped cubic spline on uniform knots in time, shaped by sequential LP.

A link is written as the clamped cubic spline through its knots (DESIGN.md).
On uniform knots t_i = i T / M that spline is the uniform cubic B-spline
q(tau) = sum_k c_k B_k(tau M), tau = t / T, whose control points c_k
(M + 3 of them per axis) enter every constraint linearly:

- at rest at both ends in the courses' axis values: q(0) = q_end,
  q(1) = q_start, q'(0) = q'(1) = 0;
- velocity (8b): |dq/dtau| <= v T, at the knots and between them;
- acceleration (8c): |d2q/dtau2| <= a T^2, at the knots (the spline's
  acceleration is linear between them, so this is exact); T^2 enters
  linearised from below, 2 T_k T - T_k^2 <= T^2, so each step's answer
  keeps the limits;
- the joint ranges: every control point inside them (the spline lies in
  their convex hull);
- the lifts: for the first and last ``share`` of the time the TCP on the tool
  axis of its course end (the task frame's Z in the workpiece frame),
  never below the course, and ``lift`` out along it at the share's end:
  linearised about the current spline with the TCP's Jacobian, the misses
  paid for at MU per metre;
- with collision geometry, the clearance on samples of the spline, the
  roller's contact with the part allowed only where the TCP is within the
  link lift of either end (``[process] link_lift_mm``, as ``check --link``
  allows it): linearised with the nearest pair's distance gradient.

Each step solves the linear programme min T (HiGHS, through SciPy) within a
trust region about the current control points, which grows when a step pays
and shrinks when it does not (the merit: the spline's exact time plus the
misses, actual, not linearised). The first spline is the link found before,
refitted on the uniform knots; the answer is used only when it is faster,
keeps to the tool axes and every limit.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from ..cell import Cell
from ..check import in_lift, reached_frames, reached_points
from ..planning.timing import FIT_TARGET, MIN_SEGMENT_S
from ..trajectory import Trajectory

SEGMENTS = 24          # knot segments of a link (fewer where that would make one shorter than MIN_SEGMENT_S)
SAMPLES = 3            # lift samples per knot segment
CLEAR_SAMPLES = 8      # clearance samples per knot segment
CLEAR_MARGIN = 0.005   # m: the samples kept this much beyond the clearance (the check samples more densely)
_GAP_STEP = 1e-4       # rad or m: the distance's gradient by forward differences

MU = 1.0e3             # s per metre: the price of a miss of the tool axis, the lift height or the clearance
_STEPS = 30            # linear programmes at most
_RADIUS = 0.1          # the first trust region, per axis: this share of the axis's move (at least _RADIUS_MIN)
_RADIUS_MIN = 0.02     # rad or m
_MISS = 0.5            # of the path tolerance: how far the answer's lift samples may miss the tool axes
_SHRINK = 0.5          # the trust region after a step refused
_GROW = 1.5            # and after one taken
_SETTLED = 1e-4        # relative change of T that ends the steps

Gap = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""The smallest distance (m) between the cell's bodies at axis values (N, axes), the roller's contact with the
part allowed where the mask (N,) is true."""


def _basis(u: np.ndarray, d: int) -> np.ndarray:
    """The uniform cubic B-spline's four basis functions (derivative d) at local parameters u, (N, 4)."""
    if d == 0:
        return np.stack([(1 - u) ** 3, 3 * u ** 3 - 6 * u ** 2 + 4, -3 * u ** 3 + 3 * u ** 2 + 3 * u + 1, u ** 3], -1) / 6
    if d == 1:
        return np.stack([-(1 - u) ** 2, 3 * u ** 2 - 4 * u, -3 * u ** 2 + 2 * u + 1, u ** 2], -1) / 2
    return np.stack([1 - u, 3 * u - 2, -3 * u + 1, u], -1)


def design(tau: np.ndarray, segments: int, d: int = 0) -> sp.csr_matrix:
    """The map from control points (segments + 3) to the spline's derivative d (per unit of tau) at tau in
    [0, 1]."""
    tau = np.asarray(tau, dtype=float)
    seg = np.clip(np.floor(tau * segments).astype(np.int64), 0, segments - 1)
    values = _basis(tau * segments - seg, d) * float(segments) ** d
    rows = np.repeat(np.arange(len(tau)), 4)
    cols = (seg[:, None] + np.arange(4)).ravel()
    return sp.csr_matrix((values.ravel(), (rows, cols)), shape=(len(tau), segments + 3))


def _jacobian(cell: Cell, q: np.ndarray, step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """The TCP in the workpiece frame (N, 3) and its Jacobian (N, axes, 3), by forward differences."""
    n = q.shape[1]
    p = reached_points(cell, q)
    shifted = reached_points(cell, (q[:, None, :] + step * np.eye(n)).reshape(-1, n)).reshape(len(q), n, 3)
    return p, (shifted - p[:, None, :]) / step


def _across(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors across the tool axis ``normal``."""
    seed = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = np.cross(normal, seed)
    a /= np.linalg.norm(a)
    return a, np.cross(normal, a)


class _Programme:
    """The parts of the linear programme that stay from step to step."""

    def __init__(self, cell: Cell, q_end: np.ndarray, q_start: np.ndarray, lift: float, share: float,
                 segments: int, gap: Gap | None, clearance: float):
        lim = cell.limit_arrays()
        self.gap, self.clearance = gap, clearance
        tau = np.linspace(0.0, 1.0, CLEAR_SAMPLES * segments + 1)[1:-1]
        self.clear_rows = design(tau, segments)
        self.ends = reached_points(cell, np.stack([q_end, q_start]))
        self.cell, self.lift, self.m = cell, lift, segments
        self.n = n = len(q_end)
        self.p = segments + 3
        self.nc = n * self.p
        knots = np.linspace(0.0, 1.0, segments + 1)
        self.velocity = design(np.linspace(0.0, 1.0, 2 * segments + 1), segments, 1)
        self.acceleration = design(knots, segments, 2)
        self.values = design(knots, segments, 0)
        self.knot_velocity = design(knots, segments, 1)
        per_axis = lambda d: sp.block_diag([d] * n, format="csr")      # noqa: E731 (axis-major columns)
        self.v_rows, self.a_rows = per_axis(self.velocity), per_axis(self.acceleration)
        self.v_lim = np.repeat(lim["velocity"], self.velocity.shape[0])
        self.a_lim = np.repeat(lim["acceleration"], self.acceleration.shape[0])
        self.lim = lim
        ends = np.array([0.0, 1.0])
        self.end_rows = sp.vstack([per_axis(design(ends, segments, 0)), per_axis(design(ends, segments, 1))]).tocsr()
        self.end_rhs = np.concatenate([np.column_stack([q_end, q_start]).ravel(), np.zeros(2 * n)])
        count = max(int(round(share * segments * SAMPLES)), 4)
        tau = np.linspace(0.0, share, count + 1)[1:]
        frames = reached_frames(cell, np.stack([q_end, q_start]))
        self.lifts = [] if lift <= 0 else [(design(tau, segments), frames[0, :3, 3], frames[0, :3, 2]),
                                           (design(1.0 - tau, segments), frames[1, :3, 3], frames[1, :3, 2])]
        self.lo = np.repeat(lim["min"], self.p)
        self.hi = np.repeat(lim["max"], self.p)

    def duration(self, c: np.ndarray) -> float:
        """The least T at which the spline of control points c (P, axes) keeps every velocity and acceleration
        limit: the acceleration at the knots (linear between them) and the velocity at the knots and where the
        acceleration crosses zero between them (exact)."""
        acc = self.acceleration @ c                                   # (M + 1, axes), per unit tau^2
        vel = self.knot_velocity @ c
        with np.errstate(divide="ignore", invalid="ignore"):
            u = acc[:-1] / (acc[:-1] - acc[1:])
        inside = (u > 0) & (u < 1)
        u = np.where(inside, u, 0.0)
        peak = vel[:-1] + acc[:-1] * u / self.m + (acc[1:] - acc[:-1]) * u ** 2 / (2 * self.m)
        v = max(float((np.abs(vel) / self.lim["velocity"]).max()),
                float((np.where(inside, np.abs(peak), 0.0) / self.lim["velocity"]).max()))
        a = float((np.abs(acc) / self.lim["acceleration"]).max())
        return max(v, np.sqrt(a))

    def miss(self, c: np.ndarray) -> float:
        """The farthest (m) the spline's lift samples are from the tool axes, below the course, or short of the
        lift height."""
        worst = 0.0
        for rows, origin, normal in self.lifts:
            rel = reached_points(self.cell, rows @ c) - origin
            along = rel @ normal
            worst = max(worst, float(np.linalg.norm(rel - along[:, None] * normal, axis=1).max()),
                        float(-along.min()), self.lift - float(along[-1]))
        if self.gap is not None:
            q = self.clear_rows @ c
            worst = max(worst, self.clearance - float(self.gap(q, self.in_lift(q)).min()))
        return worst

    def in_lift(self, q: np.ndarray) -> np.ndarray:
        """Which clearance samples (axis values, N x axes) have the TCP within the link lift of either end, where
        the roller may touch the part (as check --link allows it: :func:`~fiberpost.check.in_lift`); none
        without lifts."""
        if self.lift <= 0:
            return np.zeros(len(q), dtype=bool)
        return in_lift(self.cell, reached_points(self.cell, q), self.ends)

    def _clear_rows(self, c: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """The linearised clearance of the samples that come within twice the clearance of a body:
        d + grad d . (q_new - q) >= clearance + CLEAR_MARGIN, as rows -grad d . q_new <= d - grad d . q - target."""
        n = self.n
        q = self.clear_rows @ c
        contact = self.in_lift(q)
        d = self.gap(q, contact)
        near = np.flatnonzero(d < 2 * self.clearance + CLEAR_MARGIN)
        if not near.size:
            return sp.csr_matrix((0, self.nc)), np.zeros(0)
        q_near = q[near]
        shifted = (q_near[:, None, :] + _GAP_STEP * np.eye(n)).reshape(-1, n)
        grad = (self.gap(shifted, np.repeat(contact[near], n)).reshape(len(near), n)
                - d[near, None]) / _GAP_STEP
        rows = self.clear_rows[near]
        block = sp.hstack([sp.diags(-grad[:, j]) @ rows for j in range(n)]).tocsr()
        rhs = d[near] - np.einsum("sj,sj->s", grad, q_near) - (self.clearance + CLEAR_MARGIN)
        return block, rhs

    def _lift_rows(self, c: np.ndarray) -> tuple[list, list, list, list]:
        """The lifts linearised about control points c: rows on the control points (axis-major) and their
        right-hand sides, equalities (the two directions across each tool axis: g . q_new = g . q - rel . e)
        and inequalities (out along it: rel . n + g . (q_new - q) >= 0, and >= lift at the share's end)."""
        n = self.n
        eq_rows, eq_rhs, up_rows, up_rhs = [], [], [], []
        for rows, origin, normal in self.lifts:
            q = rows @ c
            points, jac = _jacobian(self.cell, q)
            rel = points - origin
            for direction in (*_across(normal), normal):
                g = jac @ direction                                           # (S, axes)
                block = sp.hstack([sp.diags(g[:, j]) @ rows for j in range(n)]).tocsr()
                linear = np.einsum("sj,sj->s", g, q)
                if direction is normal:
                    floor = np.zeros(len(q))
                    floor[-1] = self.lift
                    up_rows.append(-block)
                    up_rhs.append(rel @ direction - linear - floor)
                else:
                    eq_rows.append(block)
                    eq_rhs.append(linear - rel @ direction)
        return eq_rows, eq_rhs, up_rows, up_rhs

    def step(self, c: np.ndarray, t_k: float, radius: np.ndarray) -> tuple[np.ndarray, float] | None:
        """One linear programme about control points c and time t_k: the new control points and T, None when
        HiGHS finds no answer."""
        n, p, nc = self.n, self.p, self.nc
        eq_rows, eq_rhs, up_rows, up_rhs = self._lift_rows(c)
        if self.gap is not None:
            block, rhs = self._clear_rows(c)
            up_rows.append(block)
            up_rhs.append(rhs)
        lift_eq = sp.vstack(eq_rows).tocsr() if eq_rows else sp.csr_matrix((0, nc))
        lift_up = sp.vstack(up_rows).tocsr() if up_rows else sp.csr_matrix((0, nc))
        ne, nh = lift_eq.shape[0], lift_up.shape[0]
        nv = nc + 1 + 2 * ne + nh

        def pad(block, left: int, right: int):
            return sp.hstack([sp.csr_matrix((block.shape[0], left)), block, sp.csr_matrix((block.shape[0], right))])

        rest = nv - nc - 1
        nvr, nar = self.v_rows.shape[0], self.a_rows.shape[0]
        a_ub = sp.vstack([
            sp.hstack([self.v_rows, -self.v_lim[:, None], sp.csr_matrix((nvr, rest))]),
            sp.hstack([-self.v_rows, -self.v_lim[:, None], sp.csr_matrix((nvr, rest))]),
            sp.hstack([self.a_rows, -2 * t_k * self.a_lim[:, None], sp.csr_matrix((nar, rest))]),
            sp.hstack([-self.a_rows, -2 * t_k * self.a_lim[:, None], sp.csr_matrix((nar, rest))]),
            sp.hstack([lift_up, sp.csr_matrix((nh, 1 + 2 * ne)), -sp.identity(nh)]),
        ]).tocsr()
        b_ub = np.concatenate([np.zeros(2 * nvr), np.tile(-self.a_lim * t_k ** 2, 2), *up_rhs])
        a_eq = sp.vstack([pad(self.end_rows, 0, nv - nc),
                          sp.hstack([lift_eq, sp.csr_matrix((ne, 1)), sp.identity(ne), -sp.identity(ne),
                                     sp.csr_matrix((ne, nh))])]).tocsr()
        b_eq = np.concatenate([self.end_rhs, *eq_rhs])
        cost = np.zeros(nv)
        cost[nc] = 1.0
        cost[nc + 1:] = MU
        flat = c.T.ravel()
        reach = np.repeat(radius, p)
        lower = np.concatenate([np.maximum(flat - reach, self.lo), [0.0], np.zeros(rest)])
        upper = np.concatenate([np.minimum(flat + reach, self.hi), [np.inf], np.full(rest, np.inf)])
        found = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=np.column_stack([lower, upper]),
                        method="highs-ds")
        if found.status != 0:
            return None
        return found.x[:nc].reshape(n, p).T, float(found.x[nc])


def _refit(first: Trajectory, segments: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The control points (segments + 3, axes) of the uniform spline nearest ``first`` (least squares on 4
    samples per segment), at rest at both ends in its end values exactly and every control point inside the
    joint ranges [lo, hi] (per axis): so the linear programmes' trust regions, however small, hold an answer.

    At rest at q(0) = q0: c_0 = c_2 and (c_0 + 4 c_1 + c_2) / 6 = q0, so c_0 = c_2 = 3 q0 - 2 c_1, inside the
    range where c_1 is inside [(3 q0 - hi) / 2, (3 q0 - lo) / 2]; the same at the far end. The free control
    points (c_1, the inner ones, c_{P-2}) then have bounds only: bounded least squares (SciPy's lsq_linear)."""
    from scipy.optimize import lsq_linear

    p = segments + 3
    tau = np.linspace(0.0, 1.0, 4 * segments + 1)
    fit = design(tau, segments).toarray()
    target = first.spline()(tau * first.duration)
    free = np.r_[1, 3:p - 3, p - 2]
    # c = ends_map @ x + ends_offset (x the free control points), per axis.
    ends_map = np.zeros((p, len(free)))
    ends_map[free, np.arange(len(free))] = 1.0
    ends_map[[0, 2], 0] = -2.0
    ends_map[[p - 3, p - 1], -1] = -2.0
    out = np.empty((p, first.q.shape[1]))
    for j, (q0, q1) in enumerate(first.q[[0, -1]].T):
        offset = np.zeros(p)
        offset[[0, 2]], offset[[p - 3, p - 1]] = 3.0 * q0, 3.0 * q1
        lower = np.full(len(free), lo[j])
        upper = np.full(len(free), hi[j])
        for k, q in ((0, q0), (-1, q1)):
            lower[k] = max(lo[j], (3.0 * q - hi[j]) / 2.0)
            upper[k] = min(hi[j], (3.0 * q - lo[j]) / 2.0)
        x = lsq_linear(fit @ ends_map, target[:, j] - fit @ offset, bounds=(lower, upper), method="bvls").x
        out[:, j] = ends_map @ x + offset
    return out


def fastest(cell: Cell, first: Trajectory, lift: float, share: float, gap: Gap | None = None,
            clearance: float = 0.0) -> Trajectory | None:
    """The fastest link near ``first`` (a link found otherwise: at rest at both ends), on uniform knots: on
    the tool axes for ``share`` of its time at each end, ``lift`` out along them at the share's end; with
    ``gap`` (the smallest distance between the bodies at axis values (N, axes), the roller's contact with
    the part allowed where the mask (N,) is true: within the link lift of either end) every sample
    ``clearance`` apart. None when none is found that keeps to the tool axes (the caller compares its time).
    The answer keeps the limits, the tool axes within _MISS and the clearance at its samples; the caller
    checks it as it checks any link."""
    q_end, q_start = first.q[0], first.q[-1]
    # No knot segment under MIN_SEGMENT_S at the time the first link takes (a faster one gets fewer).
    segments = int(max(8, min(SEGMENTS, first.duration / (MIN_SEGMENT_S * 1.6))))
    lp = _Programme(cell, q_end, q_start, lift, share, segments, gap, clearance)
    lim = cell.limit_arrays()
    c = _refit(first, segments, lim["min"], lim["max"])
    move = np.abs(q_start - q_end)
    radius = np.maximum(_RADIUS * move, _RADIUS_MIN)
    t_k = lp.duration(c)
    miss = lp.miss(c)
    merit = t_k + MU * miss
    tolerance = _MISS * cell.path_tolerance
    best = (t_k, c) if miss <= tolerance else None
    calm = 0
    for _ in range(_STEPS):
        found = lp.step(c, t_k, radius)
        if found is None:
            radius = radius * _SHRINK
            continue
        trial = found[0]
        t_new, miss_new = lp.duration(trial), lp.miss(trial)
        if t_new + MU * miss_new >= merit:        # the linearisation misled: a smaller step
            radius = radius * _SHRINK
            continue
        calm = calm + 1 if abs(t_new - t_k) < _SETTLED * t_k else 0
        c, t_k, miss, merit = trial, t_new, miss_new, t_new + MU * miss_new
        radius = radius * _GROW
        if miss <= tolerance and (best is None or t_k < best[0]):
            best = (t_k, c)
        if calm >= 2 and miss <= tolerance:
            break
    if best is None:
        return None
    t_k, c = best
    knots = lp.values @ c
    knots[0], knots[-1] = q_end, q_start
    # Knot times on whole microseconds as written, so that writing them does not move them.
    step = math.ceil(max(t_k / FIT_TARGET, segments * (MIN_SEGMENT_S + 2e-6)) / segments * 1e6) / 1e6
    times = np.round(np.arange(segments + 1) * step, 6)
    return Trajectory(cell.axes, times, np.full(segments + 1, -1, dtype=np.int64), knots).rounded()
