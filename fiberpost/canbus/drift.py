"""What the two clocks and the sync trigger do to the TCP: the drift budget, and the slip of a stop.

The robot controller and the sender run on clocks of their own from each
course's sync trigger. Over a course of duration T they drift apart by at
most T x clock_ppm x 1e-6 s; the trigger reaches the sender up to
trigger_latency_ms late. A time error dt moves the part under the TCP by
dt x v_s, v_s = max over the course of |dq_p/dt| x r(t), the positioner's
surface speed under the TCP (r: the TCP's distance from the positioner axis);
for a linear axis's drive (a track) v_s is the axis's own speed. Both against
the drive's max_tcp_deviation_mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..cell import Cell
from ..drives import drive_for
from ..errors import FiberpostError
from ..trajectory import Trajectory

DEFAULT_CLOCK_PPM = 100.0
DEFAULT_TRIGGER_LATENCY_MS = 2.0
_SAMPLE_S = 0.002        # the course sampled this finely for its surface speed


def _tcp_lever(cell: Cell, q: np.ndarray, axis: str) -> np.ndarray:
    from ..cosim.run import tcp_lever

    return tcp_lever(cell, q, axis)


def surface_speed(cell: Cell, traj: Trajectory, axis: str = "E1") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times t, |dq/dt| x r(t) (m/s) there for ``axis`` (a linear axis: |dq/dt|), and q there, sampled every
    2 ms over the trajectory."""
    t = np.linspace(traj.t[0], traj.t[-1], max(2, int(math.ceil(traj.duration / _SAMPLE_S)) + 1))
    spline = traj.spline()
    q, dq = spline(t), spline(t, 1)
    return t, np.abs(dq[:, cell.axes.index(axis)]) * _tcp_lever(cell, q, axis), q


def _setting(cell: Cell, key: str, default: float, axis: str | None = None) -> float:
    drive = drive_for(cell, axis)
    value = drive.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise FiberpostError(f"{cell.path}: {drive.where} {key} must be a number of at least 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class CourseDrift:
    """One course: its duration (s), the worst surface speed (m/s) and the TCP errors (m) it gives."""

    name: str
    duration: float
    speed: float
    drift: float
    latency: float

    @property
    def total(self) -> float:
        return self.drift + self.latency


@dataclass(frozen=True)
class DriftBudget:
    """The budget over every course, each started on its own trigger; ``limit`` max_tcp_deviation_mm (m)."""

    clock_ppm: float
    trigger_latency: float       # s
    limit: float                 # m
    courses: tuple[CourseDrift, ...]
    axis: str = "E1"
    where: str = "[drive]"

    @property
    def worst(self) -> CourseDrift:
        return max(self.courses, key=lambda c: c.total)

    def record(self) -> dict:
        """summary.json's ``drift_budget``: the worst course's figures (mm), and every course's."""
        w = self.worst
        mm = lambda v: round(v * 1000, 6)  # noqa: E731
        return {"clock_ppm": self.clock_ppm, "trigger_latency_ms": round(self.trigger_latency * 1000, 6),
                "drift_mm": mm(w.drift), "latency_mm": mm(w.latency), "total_mm": mm(w.total),
                "limit_mm": mm(self.limit), "worst_course": w.name, "resync": "per course",
                "per_course": [{"course": c.name, "duration_s": round(c.duration, 6),
                                "surface_speed_mm_s": round(c.speed * 1000, 3), "drift_mm": mm(c.drift),
                                "latency_mm": mm(c.latency), "total_mm": mm(c.total)} for c in self.courses]}

    def problems(self) -> list[str]:
        """One line per course beyond the budget, with both figures and what to change."""
        out = []
        for c in self.courses:
            if c.total > self.limit + 1e-12:
                out.append(
                    f"{c.name}: the clocks' drift over its {c.duration:.3f} s ({self.clock_ppm:g} ppm, "
                    f"{c.duration * self.clock_ppm * 1e-3:.4g} ms) moves the TCP by {c.drift * 1000:.4f} mm and the "
                    f"trigger latency ({self.trigger_latency * 1000:g} ms) by {c.latency * 1000:.4f} mm at the "
                    f"{self._speed_name()} {c.speed * 1000:.1f} mm/s: {c.total * 1000:.4f} mm, more than "
                    f"{self.where} max_tcp_deviation_mm = {self.limit * 1000:g}")
        return out

    def _speed_name(self) -> str:
        return f"{self.axis} speed" if self.axis.startswith("T") else "positioner's surface speed"

    def check(self, what: str) -> None:
        """FiberpostError naming every course beyond the budget and what to change."""
        problems = self.problems()
        if problems:
            raise FiberpostError(
                f"the drift budget refuses {what}: " + "; ".join(problems) + "; shorten the course, resync "
                f"per course (a ply's stream waits for the trigger before every course), or lower {self.where} "
                "clock_ppm (a better clock, or a clock synchronized with the robot's) or trigger_latency_ms")


def drift_budget(cell: Cell, courses: list[tuple[str, Trajectory]], axis: str | None = None) -> DriftBudget:
    """The budget of ``courses`` (name, trajectory), each started on its own sync trigger, for ``axis``'s
    drive (None: the positioner's E1, or the cell's one drive): its clock_ppm (default 100),
    trigger_latency_ms (default 2) and max_tcp_deviation_mm."""
    drive = drive_for(cell, axis)
    ppm = _setting(cell, "clock_ppm", DEFAULT_CLOCK_PPM, drive.axis)
    latency = _setting(cell, "trigger_latency_ms", DEFAULT_TRIGGER_LATENCY_MS, drive.axis) / 1000.0
    limit = drive.get("max_tcp_deviation_mm")
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
        raise FiberpostError(f"{cell.path}: {drive.where} max_tcp_deviation_mm must be a positive number for the "
                             f"drift budget, got {limit!r}")
    found = []
    for name, traj in courses:
        _, speed, _ = surface_speed(cell, traj, drive.axis)
        v = float(np.max(speed))
        found.append(CourseDrift(name, traj.duration, v, traj.duration * ppm * 1e-6 * v, latency * v))
    return DriftBudget(ppm, latency, float(limit) / 1000.0, tuple(found), drive.axis, drive.where)


def quick_stop_slip(cell: Cell, traj: Trajectory, deceleration: float, detect: float, axis: str = "E1") -> dict:
    """The worst TCP slip (m) between a robot stop and the drive's quick stop along ``traj``.

    The robot stops on its path in t_r = max_j |dq_j/dt| / a_j (the acceleration limits of every axis but
    the drive's, as braking); the drive ramps ``axis`` down in t_p = |dq_p/dt| / ``deceleration`` (rad/s^2,
    m/s^2 for a linear axis: 0x6085 quick stop deceleration, or 0x60C6 max deceleration), starting
    ``detect`` s later (the running frame missed, then a cycle). Each covers half its stopping time of the
    trajectory's time, so the part runs ahead of the TCP by |detect + (t_p - t_r) / 2| of the trajectory's
    time, times the surface speed there.
    """
    t, speed, q = surface_speed(cell, traj, axis)
    dq = traj.spline()(t, 1)
    column = cell.axes.index(axis)
    others = [j for j in range(len(cell.axes)) if j != column]
    braking = np.array([cell.limits[j].acceleration for j in others])
    t_r = np.max(np.abs(dq[:, others]) / braking, axis=1)
    t_p = np.abs(dq[:, column]) / deceleration
    slip = np.abs(detect + (t_p - t_r) / 2) * speed
    k = int(np.argmax(slip))
    ramp = ({"drive_deceleration_mm_s2": round(deceleration * 1000, 6)} if cell.linear()[column] else
            {"drive_deceleration_deg_s2": round(math.degrees(deceleration), 6)})
    return {"slip_mm": round(float(slip[k]) * 1000, 6), "at_s": round(float(t[k]), 6),
            "detect_ms": round(detect * 1000, 6), **ramp,
            "robot_stop_s": round(float(t_r[k]), 6), "drive_stop_s": round(float(t_p[k]), 6)}


def stream_records(cell: Cell, settings, courses: list[tuple[str, Trajectory]], what: str,
                   refuse: bool = True, warn=None) -> dict:
    """summary.json's ``drift_budget`` and ``quick_stop_slip`` for a stream over ``courses``, each started on
    its own trigger. A course beyond the budget: FiberpostError (``what``: the stream refused) when ``refuse``
    (the stream drives the positioner), else ``warn`` gets the problem and the record says
    ``"within": false``. The drive's quick stop ramp: 0x60C6 max deceleration (the stream configures no
    0x6085 quick stop deceleration), from the running frame's loss (``RUNNING_LOST_CYCLES`` and a cycle)."""
    budget = drift_budget(cell, courses, settings.axis)
    if refuse:
        budget.check(what)
    elif budget.problems() and warn is not None:
        owner = ("track, [track] drive" if settings.linear else "positioner, [positioner] drive")
        warn("drift budget: " + "; ".join(budget.problems()) + " (not refused: the robot controller drives this "
             f"cell's {owner} = \"controller\")")
    slips = [course_slip(cell, settings, name, traj) for name, traj in courses]
    return {"drift_budget": dict(budget.record(), within=not budget.problems()),
            "quick_stop_slip": max(slips, key=lambda s: s["slip_mm"])}


def course_slip(cell: Cell, settings, name: str, traj: Trajectory) -> dict:
    """:func:`quick_stop_slip` of one course as the stream's settings make it: the drive ramping E1 down at
    0x60C6 max deceleration (the stream configures no 0x6085), from the running frame's loss
    (``RUNNING_LOST_CYCLES`` and a cycle); the record names the course."""
    from .sender import RUNNING_LOST_CYCLES

    deceleration = settings.max_acceleration / settings.increments_per_rad
    detect = (RUNNING_LOST_CYCLES + 1) * settings.cycle
    return dict(quick_stop_slip(cell, traj, deceleration, detect, settings.axis), course=name)
