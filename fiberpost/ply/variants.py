"""Courses planned for their neighbours: each course's wrist and turn variant chosen for the ply's links.

A planned course can be run in other axis values that give the same TCP
path at the same times, and so the same lay-up time to the microsecond:

- **turns**: any axis whose range exceeds a turn (A4 and A6 of the bundled
  robots, a positioner of more than 360 degrees) shifted by whole turns, where
  the course's whole motion (each spline segment's extrema) stays inside the
  range;
- **wrist flip** (6-axis robots): the other wrist solution of the same flange
  pose, theta4 + 180, -theta5, theta6 + 180 degrees in the kinematic model's
  angles (A5 mirrored about its zero), the same speeds and accelerations on
  every axis; used only where the forward kinematics confirm the same flange
  pose on every knot, and (collision-aware planning) where the flipped course
  is clear, checked as the course itself was.

The planner picks among these only by the course's own time (they tie), so
which one it returns is an accident; for the ply it matters: it decides how
far A4, A6 and the positioner travel between one course's end and the next
one's start. :func:`choose` picks one variant per course so that the sum of
the links' lower bounds (:func:`~fiberpost.ply.links.link_bound`, the slowest
axis from rest to rest) is least: dynamic programming over the courses in
their CAM order (Viterbi), exact for that sum. Courses keep their order,
direction, posture of the arm (shoulder, elbow), positioner profile and times.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..cell import Cell
from ..check import segment_extrema
from ..trajectory import Trajectory

_TURN = 2 * math.pi


@dataclass(frozen=True)
class Variant:
    """A course run flipped at the wrist or not, each axis shifted by whole turns."""

    flip: bool
    turns: tuple[int, ...]

    @property
    def identity(self) -> bool:
        return not self.flip and not any(self.turns)


def apply(cell: Cell, traj: Trajectory, variant: Variant) -> Trajectory:
    """The course's trajectory in the variant's axis values: the same times and task indices."""
    if variant.identity:
        return traj
    q = traj.q.copy()
    if variant.flip:
        q = _flipped(cell, q)
    q = q + _TURN * np.asarray(variant.turns, dtype=float)
    return Trajectory(traj.axes, traj.t.copy(), traj.task_index.copy(), q).rounded()


def _flipped(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The other wrist solution: A4 and A6 half a turn on (in the model's angles, so +-180 deg on the axes),
    A5 mirrored about the model's zero; (q (K, axes))."""
    p = cell.opw
    signs, offsets = np.asarray(p.signs, dtype=float), np.asarray(p.offsets, dtype=float)
    out = q.copy()
    out[:, 3] = q[:, 3] + math.pi * signs[3]
    out[:, 4] = -q[:, 4] + 2.0 * offsets[4] * signs[4]
    out[:, 5] = q[:, 5] + math.pi * signs[5]
    return out


def flip_exists(cell: Cell, traj: Trajectory) -> bool:
    """Whether the wrist flip of the course reaches the same flange poses (the cell's kinematics are the
    6-axis model whose wrist flips so)."""
    if cell.ik != "opw":
        return False
    from ..kinematics import forward

    a = forward(cell, traj.q[:, :6])
    b = forward(cell, _flipped(cell, traj.q)[:, :6])
    return bool(np.max(np.abs(a - b)) < 1e-9)


def course_variants(cell: Cell, traj: Trajectory, flip_clear: bool) -> list[Variant]:
    """Every variant of the course inside the axis ranges, the planned one first. ``flip_clear``: whether
    the flipped course may be used at all (it exists and is clear of collisions)."""
    lim = cell.limit_arrays()
    out = []
    for flip in (False, True) if flip_clear else (False,):
        q = _flipped(cell, traj.q) if flip else traj.q
        hi, lo, _ = segment_extrema(Trajectory(traj.axes, traj.t, traj.task_index, q))["position"]
        top, bottom = hi.max(axis=0), lo.min(axis=0)
        choices = []
        for j in range(len(cell.axes)):
            down = math.floor((bottom[j] - lim["min"][j]) / _TURN + 1e-9)
            up = math.floor((lim["max"][j] - top[j]) / _TURN + 1e-9)
            choices.append(sorted(range(-down, up + 1), key=lambda k: (abs(k), k)) if down >= 0 and up >= 0 else [])
        # The flipped course may need a turn on A4 or A6 to fit: 'turns' then holds it.
        for turns in itertools.product(*choices) if all(choices) else ():
            variant = Variant(flip, tuple(turns))
            hi, lo, _ = segment_extrema(apply(cell, traj, variant))["position"]
            if np.all(hi <= lim["max"] + 1e-9) and np.all(lo >= lim["min"] - 1e-9):   # as printed, too
                out.append(variant)
    return out


def choose(cell: Cell, ends: list[tuple[np.ndarray, np.ndarray]],
           refused: frozenset[tuple[int, int, int]] = frozenset()) -> list[int]:
    """For each course, the index of its variant that makes the sum of the link bounds least. ``ends``: per
    course, its variants' first and last knots ((V, axes), (V, axes)); ``refused``: links (k, i, j) from
    variant i of course k to variant j of course k + 1 that cannot be made, never chosen. Ties go to the
    lower index."""
    from .links import rest_to_rest

    lim = cell.limit_arrays()
    cost = np.zeros(len(ends[0][0]))
    back = []
    for k, ((_, last), (first, _)) in enumerate(zip(ends[:-1], ends[1:])):
        # bound[i, j]: from variant i's end of this course to variant j's start of the next.
        bound = rest_to_rest(first[None, :, :] - last[:, None, :], lim["velocity"], lim["acceleration"]).max(axis=-1)
        for kk, i, j in refused:
            if kk == k:
                bound[i, j] = np.inf
        total = cost[:, None] + bound
        best = np.argmin(total, axis=0)
        back.append(best)
        cost = total[best, np.arange(total.shape[1])]
    pick = [int(np.argmin(cost))]
    for best in reversed(back):
        pick.append(int(best[pick[-1]]))
    return pick[::-1]
