"""Dynamic programming over the layered graph (the paper's eq. 12-15) and the check of eq. (14).

The search is exact for the node set. For each layer it relaxes the edges
from predecessors at q_p offset delta = 0, +-1, +-2, ... and stops as soon as
no farther predecessor can improve a node: an edge costs at least
|delta| * step / v_E1 (the E1 term of eq. 12), so with dmin[k'] the best
cost-to-come of sample k', a node (k, variant) is settled at offset s once
min over |k' - k| >= s of (dmin[k'] + |k' - k| * step / v_E1) >= its best
value. The bound comes from prefix and suffix minima; the layers, the
bounds and the scan run in a small C kernel (``_dp.c``), so nothing loops
over layers or nodes in Python.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..parallel import both
from .graph import LayeredGraph


@dataclass(frozen=True, eq=False)
class PostureOptimum:
    """The optimum of eq. (13) with the posture fixed; ``time_s`` None when infeasible.

    ``k`` (n,) q_p sample indices, ``variant`` (n,) turn-variant indices and
    ``q`` (n, dof + 1) axis values (rad, E1 last) of the optimal path.
    """

    posture: int
    name: str
    time_s: float | None
    k: np.ndarray | None = None
    variant: np.ndarray | None = None
    q: np.ndarray | None = None
    lower_bound_s: float | None = None     # several redundant axes: the search's proven lower bound
    exact: bool = True                     # time_s proven optimal over the graph (always on one axis)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """The best posture's optimum and every posture's."""

    best: PostureOptimum | None
    postures: tuple[PostureOptimum, ...]


def edge_time(q_from: np.ndarray, q_to: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """dist = max_j |q_j,i - q_j,i+1| / qdot_j^max, the slowest joint's time (eq. 12)."""
    return np.max(np.abs(np.asarray(q_to) - np.asarray(q_from)) / velocity, axis=-1)


def path_time(q: np.ndarray, velocity: np.ndarray) -> float:
    """T = sum of eq. (12) over the path (eq. 13)."""
    return float(np.sum(edge_time(q[:-1], q[1:], velocity)))


def acceleration_ratio(q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Worst |qddot_j| / qddot_j^max along a path timed by eq. (12), per axis (the check of eq. 14).

    qddot_j,i = 2 |dt_i (q_j,i+1 - q_j,i) - dt_i+1 (q_j,i - q_j,i-1)| / (dt_i+1 dt_i (dt_i+1 + dt_i)),
    with dt_i = dist(i-1, i) and dt_i+1 = dist(i, i+1).
    """
    dt = edge_time(q[:-1], q[1:], velocity)
    if len(dt) < 2:
        return np.zeros(q.shape[-1])
    h1, h2 = dt[:-1, None], dt[1:, None]
    num = 2.0 * np.abs(h1 * (q[2:] - q[1:-1]) - h2 * (q[1:-1] - q[:-2]))
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(num > 0, num / (h2 * h1 * (h2 + h1)), 0.0)
    return np.max(acc, axis=0) / acceleration


def search(graph: LayeredGraph) -> SearchResult:
    """Solve eq. (15) for every posture (kept along the whole course); the best posture wins.

    Every other posture is solved on the other core (the same optima either way).
    """
    postures = list(range(graph.postures))
    even, odd = both(lambda: [solve_posture(graph, p) for p in postures[0::2]],
                     lambda: [solve_posture(graph, p) for p in postures[1::2]])
    optima = [None] * graph.postures
    optima[0::2], optima[1::2] = even, odd
    return best_of(tuple(optima))


def best_of(optima: tuple[PostureOptimum, ...]) -> SearchResult:
    """The search result of every posture's optimum: the fastest feasible one wins (ties: lower posture)."""
    feasible = [o for o in optima if o.time_s is not None]
    best = min(feasible, key=lambda o: (o.time_s, o.posture)) if feasible else None
    return SearchResult(best=best, postures=optima)


def variant_columns(graph: LayeredGraph) -> tuple[int, np.ndarray]:
    """The turn variants' count and, per variant and robot axis, the column of ``packed_values`` it takes
    (nv, dof): the kernels' view of the variants."""
    nv = graph.variants
    turns = np.unravel_index(np.arange(nv), graph.turn_counts)
    starts = np.cumsum([0] + list(graph.turn_counts[:-1]))
    column = np.ascontiguousarray(np.stack([start + t for start, t in zip(starts, turns)], axis=-1), dtype=np.int64)
    return nv, column


def solve_posture(graph: LayeredGraph, posture: int, segment_floor: np.ndarray | None = None) -> PostureOptimum:
    """d_k,i+1 = min_k' { d_k',i + dist(L^(k,i+1), L^(k',i)) } (eq. 15), free first and last node, backtracking.

    ``segment_floor`` (n - 1,) optionally puts a lower bound on each segment's
    time (a further term of the edge weight: dist = max(eq. 12, floor_i)).
    """
    if graph.grid is not None:
        from .gridsearch import solve_grid_posture

        return solve_grid_posture(graph, posture, segment_floor)
    name = graph.posture_names[posture]
    cause = graph.cause[:, :, posture]
    n, m = cause.shape
    if not np.all(np.any(cause == 0, axis=1)):
        return PostureOptimum(posture, name, None)
    nv, column = variant_columns(graph)
    inv_v = np.ascontiguousarray(1.0 / graph.velocity[:-1])
    e1_cost = graph.step / graph.velocity[-1]
    floor = np.zeros(n - 1) if segment_floor is None else np.asarray(segment_floor, dtype=float)
    bans = sorted((b_layer, b_from, b_to) for b_posture, b_layer, b_from, b_to in graph.banned
                  if b_posture == posture)
    ban = np.array(bans, dtype=np.int64).reshape(-1, 3)
    ban_start = np.searchsorted(ban[:, 0], np.arange(n + 1)).astype(np.int64)
    dof = len(graph.axis_values)
    d = np.empty((m, nv))
    pred = np.empty((n, m, nv), dtype=np.int64)
    infeasible = _COURSE(n, m, graph.postures, int(sum(graph.turn_counts)), nv, dof,
                         graph.packed_values, np.ascontiguousarray(graph.cause), posture, column, inv_v, e1_cost,
                         np.ascontiguousarray(floor), ban_start, np.ascontiguousarray(ban[:, 1]),
                         np.ascontiguousarray(ban[:, 2]), d, pred, np.empty((m, nv, dof)), np.empty((m, nv, dof)),
                         np.empty((m, nv), dtype=np.uint8), np.empty((m, nv)), np.empty(m), np.empty(m), np.empty(m))
    if infeasible:
        return PostureOptimum(posture, name, None)

    flat = int(np.argmin(d))
    total = float(d.flat[flat])
    k = np.empty(n, dtype=np.int64)
    var = np.empty(n, dtype=np.int64)
    k[-1], var[-1] = divmod(flat, nv)
    for i in range(n - 1, 0, -1):
        k[i - 1], var[i - 1] = divmod(int(pred[i, k[i], var[i]]), nv)
    q = graph.node_values(posture, np.arange(n), k, var)
    return PostureOptimum(posture, name, total, k, var, q)


_COURSE = kernels.load("fiberpost.planning._dp", "fp_solve_course", ctypes.c_int, [
    ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, kernels.F64, kernels.I8,
    ctypes.c_int, kernels.I64, kernels.F64, ctypes.c_double, kernels.F64, kernels.I64, kernels.I64, kernels.I64,
    kernels.F64, kernels.I64, kernels.F64, kernels.F64, kernels.U8, kernels.F64, kernels.F64, kernels.F64,
    kernels.F64,
])
