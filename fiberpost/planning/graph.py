"""The layered graph of the discretized search space (the paper's eq. 10-11, Fig. 2).

Layer i holds the nodes of task frame i: one per q_p sample (eq. 10), robot
posture (IK branch) and turn variant. Inadmissible nodes (out of reach, joint
limits (8a), near-singular, and later collisions (9)) are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from ..cell import Cell
from ..kinematics import flange_targets, inverse, posture_names, singularity_distances
from ..kinematics.turns import turn_count, turn_values
from ..parallel import both, can_share, shared_empty
from ..task import Task

# Cause codes of a (frame, q_p sample, posture) cell, in the order the filters run.
ADMISSIBLE, OUT_OF_REACH, JOINT_LIMIT, SINGULAR, COLLISION = 0, 1, 2, 3, 4
CAUSE_NAMES = ("admissible", "out of reach", "joint limit", "singularity margin", "collision")

_CHUNK_POSES = 16384

NodeFilter = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""A further admissibility filter: (q (N, dof), q_p (N,)) -> bool (N,) admissible."""


@dataclass(frozen=True, eq=False)
class LayeredGraph:
    """Nodes of every layer and posture.

    ``axis_values[j]`` (n, m, P, C_j): the in-limit values of robot axis j
    (radians, ascending, NaN padded; C_j > 1 for axes that can turn more than
    once). A node is (i, k, posture, variant) with the variant choosing one
    value per axis; it is admissible when ``cause[i, k, posture] == 0`` and
    every chosen value exists. ``banned`` lists edges left out of the search
    as (posture, i, node of layer i, node of layer i + 1), nodes numbered
    k * variants + variant: motions between two clear nodes that collide.
    """

    q_p: np.ndarray
    step: float
    axis_values: tuple[np.ndarray, ...]
    cause: np.ndarray
    limit_axis: np.ndarray
    singularity: np.ndarray
    posture_names: tuple[str, ...]
    velocity: np.ndarray
    acceleration: np.ndarray
    axes: tuple[str, ...]
    banned: frozenset[tuple[int, int, int, int]] = frozenset()
    grid: "Grid | None" = None       # several redundant axes: their grid (q_p is then its first axis's samples)

    @cached_property
    def packed_values(self) -> np.ndarray:
        """Every robot axis's values side by side, (n, m, P, sum of turn counts), C-contiguous (the DP kernel's
        input)."""
        return np.ascontiguousarray(np.concatenate(self.axis_values, axis=-1))

    @property
    def frames(self) -> int:
        return self.cause.shape[0]

    @property
    def postures(self) -> int:
        return self.cause.shape[2]

    @property
    def turn_counts(self) -> tuple[int, ...]:
        return tuple(v.shape[-1] for v in self.axis_values)

    @property
    def variants(self) -> int:
        return int(np.prod(self.turn_counts))

    def node_mask(self, posture: int) -> np.ndarray:
        """Admissible nodes of a posture: (n, m, variants) bool."""
        ok = self.cause[:, :, posture] == ADMISSIBLE
        mask = ok.reshape(ok.shape + (1,) * len(self.axis_values))
        for j, values in enumerate(self.axis_values):
            shape = [1] * len(self.axis_values)
            shape[j] = values.shape[-1]
            mask = mask & np.isfinite(values[:, :, posture]).reshape(ok.shape + tuple(shape))
        return mask.reshape(ok.shape + (-1,))

    def redundant_values(self, frame, k: np.ndarray) -> np.ndarray:
        """The redundant axes' values of the nodes at (frame, k): q_p[k] (N,) on one axis, the grid's values
        (N, r) on several (frame an index array like k, or a scalar)."""
        if self.grid is None:
            return self.q_p[k]
        return self.grid.values(frame, k)

    def node_values(self, posture: int, frame: np.ndarray, k: np.ndarray, variant: np.ndarray) -> np.ndarray:
        """Axis values (N, dof + r) of nodes given by frame, sample and variant index arrays (the redundant axes
        last)."""
        turns = np.unravel_index(variant, self.turn_counts)
        cols = [values[frame, k, posture, t] for values, t in zip(self.axis_values, turns)]
        if self.grid is not None:
            return np.concatenate([np.stack(cols, axis=-1), self.grid.values(frame, k)], axis=-1)
        return np.stack(cols + [self.q_p[k]], axis=-1)

    def geometry_values(self, frame, k: np.ndarray, posture) -> np.ndarray:
        """Axis values (N, dof + r) of the nodes at (frame, k, posture) (k an index array; frame and posture
        index arrays like it, or scalars) with variant 0: whole turns of an axis do not change the geometry, so these stand for every variant in collision
        checks (an admissible node has variant 0's values)."""
        if self.grid is not None:
            return np.concatenate([np.stack([values[frame, k, posture, 0] for values in self.axis_values], axis=-1),
                                   self.grid.values(frame, k)], axis=-1)
        return np.stack([values[frame, k, posture, 0] for values in self.axis_values] + [self.q_p[k]], axis=-1)

    def admissible_count(self) -> int:
        """Admissible nodes of every posture, each turn variant counted: per admissible location cell the
        product over the axes of their in-limit values."""
        variants = np.ones(self.cause.shape, dtype=np.int64)
        for values in self.axis_values:
            variants *= np.isfinite(values).sum(axis=-1)
        return int(variants[self.cause == ADMISSIBLE].sum())


@dataclass(frozen=True, eq=False)
class Grid:
    """The grid of several redundant axes (r of them): axis a's samples are lo[a] + step[a] * j, j = 0..count[a]
    - 1 (eq. 10 on every axis). Each layer holds a box of ``dims`` samples (C order, m = prod(dims) nodes per
    layer) starting at ``origin[i]`` (n, r): the whole grid (origin 0, dims = count), or a band around a
    path (the refinement of :mod:`fiberpost.planning.gridsearch`)."""

    lo: np.ndarray
    step: np.ndarray
    count: np.ndarray
    dims: tuple[int, ...]
    origin: np.ndarray
    prove: bool = True          # search until the optimum is proven (False: one pass, a coarse grid's seed)
    one_at_a_time: bool = False  # edges move one redundant axis only (the axes moved one after the other)

    @property
    def size(self) -> int:
        return int(np.prod(self.dims))

    def indices(self, frame, k: np.ndarray) -> np.ndarray:
        """Grid indices (N, r) of the nodes at (frame, k)."""
        local = np.stack(np.unravel_index(np.asarray(k), self.dims), axis=-1)
        return local + self.origin[frame]

    def values(self, frame, k: np.ndarray) -> np.ndarray:
        """Axis values (N, r) of the nodes at (frame, k)."""
        return self.lo + self.step * self.indices(frame, k)

    def layer_values(self, frames: slice | np.ndarray) -> np.ndarray:
        """Axis values (len(frames), m, r) of every node of the given layers."""
        local = np.stack(np.unravel_index(np.arange(self.size), self.dims), axis=-1)       # (m, r)
        return self.lo + self.step * (self.origin[frames][:, None, :] + local)


def graph_memory(cell: Cell, frames: int, step: float) -> tuple[float, float, int]:
    """Bytes that building the layered graph of ``frames`` layers at ``step`` and searching it take, the node
    count and the q_p samples: per location cell (frame, sample, posture) the axis values of every turn (twice:
    the graph and the DP's packed copy), three codes and the DP's predecessors; the IK temporaries of a chunk."""
    lim = cell.limit_arrays()
    samples = int(math.floor((lim["max"][-1] - lim["min"][-1]) / step + 1e-9)) + 1
    need, cells = node_memory(cell, frames, samples)
    return need, cells, samples


def node_memory(cell: Cell, frames: int, nodes: int) -> tuple[float, float]:
    """Bytes of a layered graph of ``frames`` layers of ``nodes`` redundant samples each (q_p samples, or the
    nodes of the redundant axes' grid) and of its search (:func:`graph_memory`), and its location cells."""
    lim = cell.limit_arrays()
    postures = len(posture_names(cell))
    counts = [turn_count(lim["min"][j], lim["max"][j]) for j in range(cell.robot_dof)]
    cells = float(frames) * nodes * postures
    per_cell = 16.0 * sum(counts) + 3.0 + 8.0 * math.prod(counts) / postures
    chunk = max(_CHUNK_POSES, nodes) * postures * _IK_TEMPORARY_BYTES
    return cells * per_cell + chunk, cells


_IK_TEMPORARY_BYTES = 200
"""Bytes of IK and filter temporaries per pose and posture while a chunk is classified (measured: about 150)."""


def q_p_samples(lo: float, hi: float, step: float) -> np.ndarray:
    """q_p^(k) = q_p^min + step * k, k = 0..m, m = floor((q_p^max - q_p^min) / step) (eq. 10)."""
    m = int(math.floor((hi - lo) / step + 1e-9))
    return lo + step * np.arange(m + 1)


def build_graph(cell: Cell, task: Task, step: float | None = None,
                singularity_margin: float | None = None,
                node_filter: NodeFilter | None = None) -> LayeredGraph:
    """Solve the IK of eq. (11) for every task frame, q_p sample and posture; mark inadmissible nodes.

    ``step`` and ``singularity_margin`` (radians) default to the cell's; a
    margin of 0 switches every singularity filter off (wrist, elbow and
    shoulder). ``node_filter`` is the place of the collision filter (eq. 9):
    it sees only nodes that passed the cheaper filters.
    """
    lim = cell.limit_arrays()
    step = cell.step if step is None else step
    margin = cell.singularity_margin if singularity_margin is None else singularity_margin
    q_p = q_p_samples(lim["min"][-1], lim["max"][-1], step)
    axis_values, cause, limit_axis, singularity = classify_nodes(
        cell, task.frames, len(q_p), lambda rows: q_p, margin, node_filter, lambda idx: q_p[idx[1]])

    return LayeredGraph(
        q_p=q_p, step=step, axis_values=tuple(axis_values), cause=cause, limit_axis=limit_axis,
        singularity=singularity, posture_names=posture_names(cell),
        velocity=lim["velocity"], acceleration=lim["acceleration"], axes=cell.axes,
    )


def classify_nodes(cell: Cell, frames: np.ndarray, m: int, values_of: Callable[[slice], np.ndarray], margin: float,
                   node_filter: NodeFilter | None, filter_values: Callable[[tuple], np.ndarray]) -> tuple:
    """The nodes of every frame and its m redundant samples, classified (IK of eq. 11 and the filters): axis
    values (per robot axis (n, m, P, turns)), cause, limit_axis and singularity codes (n, m, P).

    ``values_of(rows)``: the redundant values of the nodes of a slice of frames (q_p (m,) for every frame, or
    (rows, m, r)); ``filter_values(idx)``: those of the admissible nodes at ``idx`` (np.nonzero of cause), for
    ``node_filter`` (the collision filter of eq. 9). The second half of the frames is classified on the other
    core, into memory shared with it; chunks of frames keep the temporaries small (and in cache) whatever the
    course length.
    """
    lim = cell.limit_arrays()
    n, postures = len(frames), len(posture_names(cell))
    shape = (n, m, postures)
    axis_values = tuple(shared_empty(shape + (turn_count(lim["min"][j], lim["max"][j]),), float)
                        for j in range(cell.robot_dof))
    cause = shared_empty(shape, np.int8)
    limit_axis = shared_empty(shape, np.int8)
    singularity = shared_empty(shape, np.int8)
    chunk = max(1, _CHUNK_POSES // m)

    def classify(first: int, last: int) -> bool:
        for start in range(first, last, chunk):
            rows = slice(start, min(last, start + chunk))
            limit_axis[rows] = -1
            singularity[rows] = -1
            _classify(cell, frames[rows], values_of(rows), margin, lim, [v[rows] for v in axis_values],
                      cause[rows], limit_axis[rows], singularity[rows])
        return True

    middle = n // 2 if can_share() and n * m >= 2 * _CHUNK_POSES else n
    both(lambda: classify(0, middle), lambda: classify(middle, n))

    if node_filter is not None:
        idx = np.nonzero(cause == ADMISSIBLE)
        q = np.stack([v[idx + (0,)] for v in axis_values], axis=-1)
        keep = node_filter(q, filter_values(idx))
        cause[tuple(i[~keep] for i in idx)] = COLLISION
    return axis_values, cause, limit_axis, singularity


def _classify(cell: Cell, frames: np.ndarray, q_x: np.ndarray, margin: float, lim: dict[str, np.ndarray],
              axis_values: list[np.ndarray], cause: np.ndarray, limit_axis: np.ndarray,
              singularity: np.ndarray) -> None:
    """IK (eq. 11) and the cheap admissibility filters for a chunk of frames, written into the given views;
    ``q_x`` the redundant values of the nodes: q_p (m,) or (m, r) for every frame, or (n, m, r) each frame its
    own."""
    targets = flange_targets(cell, frames, q_x)            # (n, m, 4, 4)
    solutions = inverse(cell, targets)                     # (n, m, P, dof)
    if cell.ik == "planar2r":
        # The planar arm reaches only points in its plane.
        solutions[np.abs(targets[..., 2, 3]) > 1e-9] = np.nan
    cause[...] = np.where(np.isfinite(solutions[..., 0]), ADMISSIBLE, OUT_OF_REACH)
    for j, values in enumerate(axis_values):
        values[...] = turn_values(solutions[..., j], lim["min"][j], lim["max"][j])
        outside = (cause == ADMISSIBLE) & np.isnan(values[..., 0])
        cause[outside] = JOINT_LIMIT
        limit_axis[outside] = j
    if margin > 0:
        dist = singularity_distances(cell, solutions, targets[:, :, None])
        for kind, (name, value) in enumerate(dist.items()):
            bound = cell.shoulder_margin if name == "shoulder" else margin
            near = (cause == ADMISSIBLE) & (value < bound)
            cause[near] = SINGULAR
            singularity[near] = kind


def singularity_kinds(cell: Cell) -> tuple[str, ...]:
    """Names of the singularity codes in ``LayeredGraph.singularity``."""
    return ("wrist", "elbow", "shoulder") if cell.ik == "opw" else ("elbow",)
