"""Refinement of the q_p profile for the re-timed duration (the acceleration- and process-aware search).

The DP of eq. (15) prices a path by velocities only; what the cell needs is
the time of the path after time-optimal re-timing under velocity,
acceleration and lay-up speed limits. Here q_p(s) is a natural cubic spline
through a handful of control values along the course, started from the
smoothed DP profile, and Nelder-Mead moves the control values to minimize
the TOPP-RA time of the re-solved path. Every candidate keeps an admissible IK
solution of the posture at every task frame (others are rejected), so the
task still holds exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..spline import CubicSpline
from ..progress import Progress, report
from .neldermead import minimize
from .smoothing import CoursePath

CONTROL_POINTS = 4
MAX_EVALUATIONS = 90
_REJECTED = 1e6


@dataclass(frozen=True, eq=False)
class Refinement:
    """The best path found, its quick time and the start's; ``control`` None when the start was kept."""

    path: CoursePath
    start_s: float
    time_s: float
    evaluations: int
    control: np.ndarray | None = None


def spline_profile(control: np.ndarray):
    """q_p as the natural cubic spline through control values equally spaced along the course (fraction u)."""
    nodes = np.linspace(0.0, 1.0, len(control))
    spline = CubicSpline(nodes, control, "natural")
    return lambda u: spline(np.asarray(u, dtype=float))


def refine_profile(start: CoursePath, control_points: int = CONTROL_POINTS,
                   max_evaluations: int = MAX_EVALUATIONS, progress: Progress | None = None) -> Refinement:
    """Nelder-Mead over the control values of q_p; returns the best admissible path found (maybe the start)."""
    control0 = start.profile(np.linspace(0.0, 1.0, control_points))      # (C,), or (C, r) on several axes
    start_time = start.quick_time()
    cache: dict[bytes, float] = {}

    def candidate(control: np.ndarray) -> CoursePath:
        return start.with_profile(spline_profile(np.reshape(control, control0.shape)))

    def objective(control: np.ndarray) -> float:
        key = np.round(control, 12).tobytes()
        if key not in cache:
            report(progress, len(cache) / max_evaluations, "profile search")
            duration = candidate(control).quick_time()
            cache[key] = _REJECTED if duration is None else duration
        return cache[key]

    result = minimize(objective, control0, max_evaluations, xatol=1e-4, fatol=1e-4, adaptive=True)
    best_time = float(result.fun)
    if start_time is not None and start_time <= best_time:
        return Refinement(start, start_time, start_time, len(cache))
    return Refinement(candidate(result.x), start_time if start_time is not None else float("nan"),
                      best_time, len(cache), np.reshape(result.x, control0.shape))
