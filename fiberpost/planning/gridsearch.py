"""The layered graph and dynamic programme over several redundant axes (a track, a two-axis positioner).

The seed paper discretizes one redundant variable (eq. 10); its follow-up (Gao, Pashkevich, Cicellini, Caro,
ICINCO 2018) discretizes every redundant axis of the cell and searches the same way. Here each layer's nodes
are the product grid of the redundant axes (:class:`~fiberpost.planning.graph.Grid`), IK on each (eq. 11),
the edge weight eq. (12) over every axis and the check of eq. (14) over every axis.

The search (``_dp.c``'s ``fp_solve_grid``) relaxes a node's predecessors in ascending order of the redundant
axes' share of eq. (12), ext(delta) = max_a |delta_a| step_a / v_a, a lower bound of any edge at that grid
offset. Offsets up to ``tau`` are listed; a node whose best value is reached before lmin + ext(delta) exceeds
it is exact, the others keep a proven lower bound. The upper value (a real path) and the lower bound run
through the layers side by side; where they meet at the last layer the optimum over the graph is proven
(``exact``), otherwise ``tau`` doubles and the search runs again, up to :data:`MAX_OFFSETS` offsets, and the
result says its gap to the lower bound. docs/planner.md says what is exact and what is not.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..cell import Cell
from ..kinematics import posture_names
from ..task import Task
from .dp import PostureOptimum, variant_columns
from .graph import ADMISSIBLE, JOINT_LIMIT, Grid, LayeredGraph, NodeFilter, classify_nodes, q_p_samples

MAX_OFFSETS = 400_000
"""The most grid offsets a node's scan lists (tau doubles up to it); beyond, the result keeps its gap."""
GAP_TOLERANCE = 1e-12
"""Relative gap under which upper value and lower bound count as equal (the optimum proven)."""


def grid_counts(cell: Cell, steps: np.ndarray) -> np.ndarray:
    """Samples per redundant axis at the given steps (SI): eq. (10) on each."""
    lim = cell.limit_arrays()
    dof = cell.robot_dof
    return np.array([len(q_p_samples(lim["min"][dof + a], lim["max"][dof + a], steps[a]))
                     for a in range(len(steps))], dtype=np.int64)


def build_grid_graph(cell: Cell, task: Task, steps: np.ndarray, singularity_margin: float | None = None,
                     node_filter: NodeFilter | None = None, origin: np.ndarray | None = None,
                     dims: tuple[int, ...] | None = None, prove: bool = True) -> LayeredGraph:
    """IK of eq. (11) for every task frame, every node of the redundant axes' grid (the whole grid, or each
    layer's box of ``dims`` samples at ``origin`` (n, r)) and every posture; inadmissible nodes marked, the
    samples at the ends of a redundant axis's range among them (a joint limit). ``prove`` False: the search
    runs one pass and keeps its gap (a coarse grid that only seeds the fine search).

    ``node_filter`` sees (q (N, dof), q_x (N, r)) of the nodes that passed the cheaper filters.
    """
    lim = cell.limit_arrays()
    dof = cell.robot_dof
    steps = np.asarray(steps, dtype=float)
    margin = cell.singularity_margin if singularity_margin is None else singularity_margin
    n = len(task.frames)
    count = grid_counts(cell, steps)
    if origin is None:
        origin, dims = np.zeros((n, len(steps)), dtype=np.int64), tuple(int(c) for c in count)
    grid = Grid(lo=lim["min"][dof:].copy(), step=steps, count=count, dims=tuple(int(d) for d in dims),
                origin=np.asarray(origin, dtype=np.int64), prove=prove)
    m = grid.size
    axis_values, cause, limit_axis, singularity = classify_nodes(
        cell, task.frames, m, grid.layer_values, margin, node_filter, lambda idx: grid.values(idx[0], idx[1]))
    # The range ends themselves are left out: a path resting on one makes the fitted spline ring past it.
    index = grid.indices(np.arange(n)[:, None], np.arange(m)[None, :])            # (n, m, r)
    for a in range(len(steps)):
        if count[a] >= 3:
            end = (index[..., a] == 0) | (index[..., a] == count[a] - 1)
            at_end = end[:, :, None] & (cause == ADMISSIBLE)
            cause[at_end] = JOINT_LIMIT
            limit_axis[at_end] = dof + a
    return LayeredGraph(
        q_p=q_p_samples(grid.lo[0], lim["max"][dof], steps[0]), step=float(steps[0]),
        axis_values=tuple(axis_values), cause=cause, limit_axis=limit_axis, singularity=singularity,
        posture_names=posture_names(cell), velocity=lim["velocity"], acceleration=lim["acceleration"],
        axes=cell.axes, grid=grid,
    )


def grid_offsets(weights: np.ndarray, span: np.ndarray, tau: float, one_at_a_time: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Every grid offset delta with ext(delta) = max_a |delta_a| w_a <= tau and |delta_a| <= span_a (the box
    |delta_a| <= half_a), in ascending ext (ties in lexicographic order: deterministic), their ext, the least
    ext of any offset left out (inf when none is) and the box's half widths."""
    half = np.minimum(np.floor(tau / weights + 1e-9), span).astype(np.int64)
    axes = [np.arange(-h, h + 1) for h in half]
    offsets = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(half))
    if one_at_a_time:         # the edges that move one axis only (a subset: every bound stays valid)
        offsets = offsets[np.count_nonzero(offsets, axis=-1) <= 1]
    cost = np.max(np.abs(offsets) * weights, axis=-1)
    order = np.lexsort(tuple(offsets[:, a] for a in range(len(half) - 1, -1, -1)) + (cost,))
    left = [(h + 1) * w for h, s, w in zip(half, span, weights) if h < s]
    return (np.ascontiguousarray(offsets[order]), np.ascontiguousarray(cost[order]), min(left, default=math.inf),
            np.ascontiguousarray(half))


def solve_grid_posture(graph: LayeredGraph, posture: int, segment_floor: np.ndarray | None = None,
                       tau: float | None = None) -> PostureOptimum:
    """Eq. (15) over the grid of the redundant axes, one posture, free first and last node; the optimum with
    its proven lower bound (``lower_bound_s``; equal to ``time_s`` when ``exact``)."""
    grid = graph.grid
    name = graph.posture_names[posture]
    cause = graph.cause[:, :, posture]
    n, m = cause.shape
    if not np.all(np.any(cause == 0, axis=1)):
        return PostureOptimum(posture, name, None)
    nv, column = variant_columns(graph)
    dof = len(graph.axis_values)
    inv_v = np.ascontiguousarray(1.0 / graph.velocity[:dof])
    weights = grid.step / graph.velocity[dof:]
    jumps = np.max(np.abs(np.diff(grid.origin, axis=0)), axis=0) if n > 1 else np.zeros(len(grid.dims), np.int64)
    span = np.array(grid.dims, dtype=np.int64) - 1 + jumps
    floor = np.zeros(n - 1) if segment_floor is None else np.asarray(segment_floor, dtype=float)
    bans = sorted((b_layer, b_from, b_to) for b_posture, b_layer, b_from, b_to in graph.banned
                  if b_posture == posture)
    ban = np.array(bans, dtype=np.int64).reshape(-1, 3)
    ban_start = np.searchsorted(ban[:, 0], np.arange(n + 1)).astype(np.int64)
    dims = np.array(grid.dims, dtype=np.int64)
    origin = np.ascontiguousarray(grid.origin, dtype=np.int64)
    if tau is None:
        # A band (a box smaller than the grid) is scanned whole: one pass, exact over it. A whole grid starts
        # at four steps an axis and doubles until proven.
        whole = tuple(grid.dims) == tuple(int(c) for c in grid.count)
        tau = 4.0 * float(np.max(weights)) if whole else float(np.max(span * weights))
    while True:
        offsets, cost, beyond, half = grid_offsets(weights, span, tau, grid.one_at_a_time)
        du, dl = np.empty((m, nv)), np.empty((m, nv))
        pred = np.empty((n, m, nv), dtype=np.int64)
        exact_nodes = np.zeros(1, dtype=np.int64)
        status = _GRID(n, m, graph.postures, int(sum(graph.turn_counts)), nv, dof, len(dims), graph.packed_values,
                       np.ascontiguousarray(graph.cause), posture, column, inv_v, dims, origin, len(cost), offsets,
                       cost, beyond, half, np.ascontiguousarray(weights), np.ascontiguousarray(floor), ban_start,
                       np.ascontiguousarray(ban[:, 1]), np.ascontiguousarray(ban[:, 2]), du, dl, pred,
                       np.empty((m, nv, dof)), np.empty((m, nv, dof)), np.empty((m, nv), dtype=np.uint8),
                       np.empty((m, nv)), np.empty((m, nv)), exact_nodes)
        if status >= 2:
            raise MemoryError("fp_solve_grid: more than 8 redundant axes or 64 turn variants, or out of memory")
        upper = float(np.min(du)) if status == 0 else math.inf
        lower = float(np.min(dl)) if status == 0 else math.inf
        proven = (math.isfinite(upper) and upper - lower <= GAP_TOLERANCE * max(upper, 1.0)) \
            or not math.isfinite(beyond)
        if proven or not grid.prove or 2 * len(cost) * (2 ** len(dims)) > MAX_OFFSETS:
            break
        tau *= 2.0
    if not math.isfinite(upper):
        return PostureOptimum(posture, name, None, lower_bound_s=None if not math.isfinite(lower) else lower)
    flat = int(np.argmin(du))
    k = np.empty(n, dtype=np.int64)
    var = np.empty(n, dtype=np.int64)
    k[-1], var[-1] = divmod(flat, nv)
    for i in range(n - 1, 0, -1):
        k[i - 1], var[i - 1] = divmod(int(pred[i, k[i], var[i]]), nv)
    q = graph.node_values(posture, np.arange(n), k, var)
    return PostureOptimum(posture, name, upper, k, var, q, lower_bound_s=min(lower, upper), exact=proven)


_GRID = kernels.load("fiberpost.planning._dp", "fp_solve_grid", ctypes.c_int, [
    ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
    kernels.F64, kernels.I8, ctypes.c_int, kernels.I64, kernels.F64, kernels.I64, kernels.I64, ctypes.c_int,
    kernels.I64, kernels.F64, ctypes.c_double, kernels.I64, kernels.F64, kernels.F64, kernels.I64, kernels.I64,
    kernels.I64, kernels.F64, kernels.F64, kernels.I64, kernels.F64, kernels.F64, kernels.U8, kernels.F64, kernels.F64,
    kernels.I64,
])


FULL_GRID_NODES = 20_000
"""Grids of up to this many nodes a layer are searched whole (exact over the grid); larger ones coarse to fine."""
COARSE_NODES = 3_000
"""The coarse grid of a coarse-to-fine search has up to this many nodes a layer."""
REFINE_ROUNDS = 20


@dataclass(frozen=True)
class GridSearch:
    """How the grid of several redundant axes was searched (report.json ``search_grid``).

    ``steps`` (SI) and ``counts`` of the grid asked for; ``method`` "whole grid" or "coarse to fine" (then the
    coarse grid's ``factor`` and the band's half width ``band`` in grid steps, ``rounds`` of the band moved to
    the last optimum); ``nodes`` every node evaluated (IK solved: grid nodes times postures, every graph
    built); ``lower_bound_s`` the search's proven lower bound over the graph it searched last and
    ``exact`` whether it meets the optimum.
    """

    steps: tuple[float, ...]
    counts: tuple[int, ...]
    method: str
    nodes: int
    factor: int = 1
    band: int = 0
    rounds: int = 0
    coarse_time_s: float | None = None
    time_s: float | None = None
    lower_bound_s: float | None = None
    exact: bool = True


def coarse_factor(counts: np.ndarray) -> int:
    """The step multiple of the coarse grid: the smallest integer c with prod(ceil(counts / c)) <= COARSE_NODES."""
    c = 1
    while np.prod(np.ceil(counts / c)) > COARSE_NODES:
        c += 1
    return c


def refine_factors(factor: int) -> list[int]:
    """The step multiples of a coarse-to-fine search: the coarse one, then a third of it at a time, down to 1
    (11 -> 11, 3, 1)."""
    levels = [factor]
    while levels[-1] > 1:
        levels.append(max(1, levels[-1] // 3))
    return levels


def band_half_width(f_prev: int, f: int) -> int:
    """The band of a level at step multiple f spans two steps of the level before (f_prev) either side of its
    path, in this level's steps (at least 2)."""
    return max(2, math.ceil(2 * f_prev / f))


def band_origin(graph: LayeredGraph, k: np.ndarray, fine_counts: np.ndarray, fine_steps: np.ndarray,
                band: int) -> np.ndarray:
    """Per layer, the origin (fine grid indices) of a box of 2 band + 1 samples centred on the node k of a path
    through ``graph`` (its values put on the fine grid), kept inside the grid."""
    values = graph.grid.values(np.arange(graph.frames), k)                         # (n, r)
    centre = np.round((values - graph.grid.lo) / fine_steps).astype(np.int64)
    return np.clip(centre - band, 0, np.maximum(fine_counts - (2 * band + 1), 0))


def held_axis_graphs(cell: Cell, task: Task, steps: np.ndarray, held: int, singularity_margin: float | None,
                     node_filter: NodeFilter | None, every: int = 1):
    """For the redundant axis ``held`` (index among the redundant axes) held still at each of its samples
    (every ``every``-th), the graph over the other axes: a box one sample wide on that axis. Samples where some
    layer is out of the arm's reach at every value of the other axes (a cheap test of the flange targets)
    are left out. Yields (sample, graph)."""
    from ..kinematics import flange_targets, reach_excess

    count = grid_counts(cell, steps)
    dims = tuple(1 if a == held else int(c) for a, c in enumerate(count))
    n = len(task.frames)
    for j in range(1, int(count[held]) - 1, every):            # the range ends are out of the search
        origin = np.zeros((n, len(count)), dtype=np.int64)
        origin[:, held] = j
        grid = Grid(lo=cell.limit_arrays()["min"][cell.robot_dof:].copy(), step=steps, count=count, dims=dims,
                    origin=origin)
        values = grid.layer_values(slice(0, n))                                    # (n, m, r)
        reach = reach_excess(cell, flange_targets(cell, task.frames, values))     # (n, m)
        if np.any(np.all(reach > 0, axis=1)):
            continue
        yield j, build_grid_graph(cell, task, steps, singularity_margin, node_filter, origin, dims)


def axis_aligned(graph: LayeredGraph) -> LayeredGraph:
    """The graph whose edges move one redundant axis at a time (the others held): the axes moved one after
    the other, the comparison of Gao et al. 2018."""
    from dataclasses import replace

    return replace(graph, grid=replace(graph.grid, one_at_a_time=True))
