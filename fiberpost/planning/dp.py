"""Dynamic programming over the layered graph (the paper's eq. 12-15) and the check of eq. (14).

The search is exact for the node set. For each layer it relaxes the edges
from predecessors at q_p offset delta = 0, +-1, +-2, ... and stops as soon as
no farther predecessor can improve a node: an edge costs at least
|delta| * step / v_E1 (the E1 term of eq. 12), so with dmin[k'] the best
cost-to-come of sample k', a node (k, variant) is settled at offset s once
min over |k' - k| >= s of (dmin[k'] + |k' - k| * step / v_E1) >= its best
value. The bound comes from prefix and suffix minima computed with numpy;
the scan itself is a small C kernel (``_dp.c``), so nothing loops over nodes
in Python.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from . import kernels
from .graph import LayeredGraph

_SENTINEL = 1e6  # stands for a missing axis value; such nodes are masked out or have d = inf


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
    """Solve eq. (15) for every posture (kept along the whole course); the best posture wins."""
    return best_of(tuple(solve_posture(graph, p) for p in range(graph.postures)))


def best_of(optima: tuple[PostureOptimum, ...]) -> SearchResult:
    """The search result of every posture's optimum: the fastest feasible one wins (ties: lower posture)."""
    feasible = [o for o in optima if o.time_s is not None]
    best = min(feasible, key=lambda o: (o.time_s, o.posture)) if feasible else None
    return SearchResult(best=best, postures=optima)


def solve_posture(graph: LayeredGraph, posture: int, segment_floor: np.ndarray | None = None) -> PostureOptimum:
    """d_k,i+1 = min_k' { d_k',i + dist(L^(k,i+1), L^(k',i)) } (eq. 15), free first and last node, backtracking.

    ``segment_floor`` (n - 1,) optionally puts a lower bound on each segment's
    time (a further term of the edge weight: dist = max(eq. 12, floor_i)).
    """
    name = graph.posture_names[posture]
    cause = graph.cause[:, :, posture]
    n, m = cause.shape
    if not np.all(np.any(cause == 0, axis=1)):
        return PostureOptimum(posture, name, None)
    nv = graph.variants
    turns = np.unravel_index(np.arange(nv), graph.turn_counts)
    columns = [(values[:, :, posture], t) for values, t in zip(graph.axis_values, turns)]

    def layer(i: int) -> tuple[np.ndarray, np.ndarray]:
        """Nodes of layer i: axis values (m, V, dof) with missing ones as a sentinel, admissible (m, V)."""
        q = np.stack([values[i][:, t] for values, t in columns], axis=-1)
        ok = np.isfinite(q).all(axis=-1) & (cause[i] == 0)[:, None]
        return np.ascontiguousarray(np.nan_to_num(q, nan=_SENTINEL)), ok

    inv_v = np.ascontiguousarray(1.0 / graph.velocity[:-1])
    e1_cost = graph.step / graph.velocity[-1]
    floor = np.zeros(n - 1) if segment_floor is None else np.asarray(segment_floor, dtype=float)
    idx = np.arange(m)
    bans: dict[int, list[tuple[int, int]]] = {}
    for b_posture, b_layer, b_from, b_to in sorted(graph.banned):
        if b_posture == posture:
            bans.setdefault(b_layer, []).append((b_from, b_to))

    q_prev, ok = layer(0)
    d = np.ascontiguousarray(np.where(ok, 0.0, np.inf))
    pred = np.full((n, m, nv), -1, dtype=np.int64)
    for i in range(n - 1):
        q_next, ok = layer(i + 1)
        if not ok.any():
            return PostureOptimum(posture, name, None)
        dmin = d.min(axis=1)
        right = np.ascontiguousarray(np.minimum.accumulate((dmin + idx * e1_cost)[::-1])[::-1])
        left = np.minimum.accumulate(dmin - idx * e1_cost)
        d_next = np.empty((m, nv))
        ban = np.array(bans.get(i, []), dtype=np.int64).reshape(-1, 2)
        _KERNEL(m, nv, q_next.shape[-1], q_prev, q_next, d, np.ascontiguousarray(ok, dtype=np.uint8), inv_v,
                e1_cost, float(floor[i]), dmin, left, right, np.ascontiguousarray(ban[:, 0]),
                np.ascontiguousarray(ban[:, 1]), len(ban), d_next, pred[i + 1])
        d, q_prev = d_next, q_next
        if not np.isfinite(d).any():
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


_KERNEL = kernels.load("_dp", "fp_relax_layer", None, [
    ctypes.c_int, ctypes.c_int, ctypes.c_int, kernels.F64, kernels.F64, kernels.F64, kernels.U8, kernels.F64,
    ctypes.c_double, ctypes.c_double, kernels.F64, kernels.F64, kernels.F64, kernels.I64, kernels.I64, ctypes.c_int,
    kernels.F64, kernels.I64,
])
