"""Smoothing of the positioner profile (paper section 6): a polynomial approximation of q_p along the course.

The DP path's q_p oscillates from layer to layer (the paper's Fig. 4 shows
it); a polynomial q_p of low degree along the course (in the course
fraction u: the course measure of :func:`fiberpost.course.course_measure`
from 0 at the first frame to 1 at the last) removes the oscillation. The robot joints are re-solved by IK at every point with the
posture kept (:func:`fiberpost.planning.path.solve_path`), so the task
(eq. 7) still holds exactly. The degree is chosen automatically: among the
degrees whose smoothed q_p keeps an admissible IK solution of the same
posture at every task frame, the one whose path re-times fastest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..cell import Cell
from ..errors import PlanningError
from ..task import Task
from ..task import segment_speed_limits
from .layers import search_frames
from .path import course_frames, solve_path
from .timing import segment_layup, time_optimal

MAX_DEGREE = 12
QUICK_STRIDE = 2
Profile = Callable[[np.ndarray], np.ndarray]
"""q_p (rad) at course fractions u in [0, 1] (:meth:`fiberpost.task.Task.fraction`): (N,), or (N, r) on a cell
with several redundant axes (radians and metres)."""


@dataclass(frozen=True, eq=False)
class CoursePath:
    """A geometric path along the course: a q_p profile, the posture, and the DP path as reference for turns.

    ``layers`` (L,): the task frames of the search's layers, where ``reference``
    (L, robot axes) holds the DP's node values (their turns are kept). ``clear``: where given, a test of
    axis values (N, axes) -> (N,) bool (the collision clearance kept) that every candidate's configurations
    at the search frames must pass too (:meth:`quick_time`).
    """

    cell: Cell
    task: Task
    posture: int
    profile: Profile
    reference: np.ndarray
    layers: np.ndarray
    singularity_margin: float | None = None
    clear: Callable[[np.ndarray], np.ndarray] | None = None

    def reference_at(self, s: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(s, self.layers, col) for col in self.reference.T], axis=-1)

    def solve(self, s: np.ndarray, offsets: np.ndarray | None = None):
        frames = course_frames(self.task, s)
        if offsets is not None:
            frames[:, :3, 3] += offsets
        return solve_path(self.cell, frames, self.profile(self.task.fraction(s)), self.posture, self.reference_at(s),
                          self.singularity_margin)

    def __call__(self, s: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
        """Axis values along the path; PlanningError naming the first inadmissible point."""
        sol = self.solve(s, offsets)
        if not sol.feasible:
            bad = int(np.flatnonzero(~sol.ok)[0])
            raise PlanningError(f"the q_p profile has no admissible IK solution of posture {self.posture} "
                                f"at course position {s[bad]:.2f} (task frame index)")
        return sol.q

    def with_profile(self, profile: Profile) -> "CoursePath":
        return CoursePath(self.cell, self.task, self.posture, profile, self.reference, self.layers,
                          self.singularity_margin, self.clear)

    def admissible(self, frames: np.ndarray | None = None) -> np.ndarray:
        """Where the path has an admissible IK solution: bool at the given task frames (default every frame)."""
        s = np.arange(len(self.task), dtype=float) if frames is None else frames.astype(float)
        return self.solve(s).ok

    def quick_time(self) -> float | None:
        """TOPP-RA's time of the path, the search's measure of a candidate; None if inadmissible.

        Admissibility (and ``clear``, where given) is checked at the search
        frames (every task frame of a course of up to
        :data:`~fiberpost.planning.layers.SEARCH_FRAMES` frames); the timing uses every other layer as a knot (and the last),
        one gridpoint per segment, which ranks candidates as the full timing
        does at half the cost.
        """
        checked = search_frames(self.task, self.layers)
        sol = self.solve(checked.astype(float))
        if not sol.feasible or (self.clear is not None and not np.all(self.clear(sol.q))):
            return None
        count = len(self.layers)
        pick = np.unique(np.append(np.arange(0, count, QUICK_STRIDE), count - 1))
        s = self.layers[pick].astype(float)
        at = np.searchsorted(checked, self.layers[pick])
        try:
            return time_optimal(self.cell, self.task.position(s), sol.q[at], grid_per_segment=1,
                                layup=self.layup(s)).duration
        except PlanningError:
            return None

    def layup(self, s: np.ndarray) -> np.ndarray | None:
        """The TCP speed limit of each knot segment between the course positions s (None: no limit)."""
        return segment_layup(segment_speed_limits(self.cell.layup_speed, self.task), s)


def linear_profile(u: np.ndarray, q_p: np.ndarray) -> Profile:
    """The DP path itself: q_p interpolated linearly between the layers (at course fractions u); on several
    redundant axes q_p (L, r) and the profile's values (N, r)."""
    if q_p.ndim == 2:
        return lambda x: np.stack([np.interp(x, u, col) for col in q_p.T], axis=-1)
    return lambda x: np.interp(x, u, q_p)


def polynomial_profile(u: np.ndarray, q_p: np.ndarray, degree: int) -> Profile:
    """Least-squares polynomial of the given degree through q_p at the layers' course fractions u (scaled to
    [-1, 1]; Chebyshev basis)."""
    coef = np.polynomial.chebyshev.chebfit(2.0 * u - 1.0, q_p, degree)
    if q_p.ndim == 2:      # one polynomial per redundant axis, (N, r)
        return lambda x: np.polynomial.chebyshev.chebval(2.0 * np.asarray(x, dtype=float) - 1.0, coef).T
    return lambda x: np.polynomial.chebyshev.chebval(2.0 * np.asarray(x, dtype=float) - 1.0, coef)


@dataclass(frozen=True, eq=False)
class Smoothing:
    """The chosen degree and path, and the quick time of every degree tried (None: inadmissible)."""

    degree: int
    path: CoursePath
    times: dict[int, float | None] = field(default_factory=dict)


def smooth(raw: CoursePath, q_p: np.ndarray, max_degree: int = MAX_DEGREE) -> Smoothing:
    """Fit q_p (the DP path's, at the layers) by polynomials of degree 1..max_degree; keep the
    admissible one that re-times fastest."""
    times: dict[int, float | None] = {}
    best: tuple[float, int, CoursePath] | None = None
    for degree in range(1, min(max_degree, len(raw.layers) - 1) + 1):
        path = raw.with_profile(polynomial_profile(raw.task.fraction(raw.layers), q_p, degree))
        duration = path.quick_time()
        times[degree] = duration
        if duration is not None and (best is None or duration < best[0]):
            best = (duration, degree, path)
    if best is None:
        raise PlanningError(f"no polynomial q_p profile of degree 1..{max_degree} keeps an admissible IK "
                            f"solution of posture {raw.posture} at every task frame; try --no-smooth")
    return Smoothing(best[1], best[2], times)
