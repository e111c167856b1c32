"""The geometric path: task frames interpolated along the course, the q_p profile, and IK along it.

Between task frames i and i+1 the course is the straight segment between
their origins with the orientation interpolated by slerp (DESIGN.md); a
fractional index s = i + u stands for that point. Along a q_p profile the
robot joints are re-solved by IK at every point with the posture kept, so the
task (eq. 7) holds exactly wherever the path is evaluated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cell import Cell
from ..geometry import rotation_exp, rotation_log, transform
from ..kinematics import flange_targets_along, inverse, singularity_distances
from ..task import Task


def course_frames(task: Task, s: np.ndarray) -> np.ndarray:
    """Task frames at fractional indices s (N,): lerp of origins, slerp of orientations."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, len(task) - 1)
    whole = np.round(s)
    if np.array_equal(whole, s):                       # on the frames themselves
        return task.frames[whole.astype(np.int64)].copy()
    i = np.minimum(np.floor(s).astype(int), len(task) - 2)
    u = (s - i)[:, None]
    a, b = task.frames[i], task.frames[i + 1]
    rel = rotation_log(np.swapaxes(a[:, :3, :3], -1, -2) @ b[:, :3, :3])
    rot = a[:, :3, :3] @ rotation_exp(rel * u)
    return transform(rot, a[:, :3, 3] + u * (b[:, :3, 3] - a[:, :3, 3]))


@dataclass(frozen=True, eq=False)
class PathSolution:
    """Axis values along a path (N, axes) in radians (E1 last) and where they are admissible."""

    q: np.ndarray
    ok: np.ndarray

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.ok))


def solve_path(cell: Cell, frames: np.ndarray, q_p: np.ndarray, posture: int, reference: np.ndarray,
               singularity_margin: float | None = None) -> PathSolution:
    """IK of eq. (7) at every (frame, q_p) pair with the posture kept (q_p (N,) on one redundant axis, the
    redundant values (N, r) on several).

    Each axis takes the value equivalent modulo 2 pi nearest to ``reference``
    (N, robot axes), so turn variants stay continuous along the path. A point
    is admissible when it is reachable, inside the joint limits and outside
    the singularity margins, as for the graph's nodes.
    """
    lim = cell.limit_arrays()
    margin = cell.singularity_margin if singularity_margin is None else singularity_margin
    q_p = np.asarray(q_p, dtype=float)
    targets = flange_targets_along(cell, frames, q_p)
    branch = inverse(cell, targets, posture)                          # (N, dof)
    dof = cell.robot_dof
    q_r = branch + 2 * np.pi * np.round((reference - branch) / (2 * np.pi))
    ok = np.all(np.isfinite(q_r), axis=-1)
    ok &= np.all((q_r >= lim["min"][:dof] - 1e-12) & (q_r <= lim["max"][:dof] + 1e-12), axis=-1)
    if q_p.ndim == 1:
        ok &= (q_p >= lim["min"][-1] - 1e-12) & (q_p <= lim["max"][-1] + 1e-12)
    else:
        ok &= np.all((q_p >= lim["min"][dof:] - 1e-12) & (q_p <= lim["max"][dof:] + 1e-12), axis=-1)
    if margin > 0:
        for name, value in singularity_distances(cell, q_r, targets).items():
            bound = cell.shoulder_margin if name == "shoulder" else margin
            ok &= ~(value < bound)
    return PathSolution(np.concatenate([q_r, q_p[:, None] if q_p.ndim == 1 else q_p], axis=-1), ok)
