"""The executable trajectory: knots of a clamped cubic spline in time, its CSV form and its sampling.

DESIGN.md: the motion that ``trajectory.csv`` stands for is, per axis, the
cubic spline through its knots in time with zero velocity at both ends
(``CubicSpline(t, q, bc_type="clamped")``). Everything downstream rebuilds it
this way from the file's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from .errors import FiberpostError
from .spline import CubicSpline
from .textfile import read_text
from .units import from_user_array, to_user_array

DECIMALS = 6  # t in s and axis values in degrees (mm on a linear axis) are written with 6 decimals
MAX_INDEX = 2**53
MAX_TIME = 1e7        # s
MAX_DEGREES = 1e6


class TrajectoryError(FiberpostError):
    """A trajectory file is missing, malformed or does not fit the cell."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Knots: times ``t`` (K,) s from 0, ``task_index`` (K,) (-1 off the task frames), ``q`` (K, axes) rad."""

    axes: tuple[str, ...]
    t: np.ndarray
    task_index: np.ndarray
    q: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def knots(self) -> int:
        return len(self.t)

    def spline(self) -> CubicSpline:
        """The motion: per axis the clamped cubic spline through the knots (rad over s)."""
        return CubicSpline(self.t, self.q, "clamped")

    def sample_times(self, dt: float) -> np.ndarray:
        """Times every ``dt`` from 0, the end included."""
        count = int(math.floor(self.duration / dt + 1e-9))
        t = self.t[0] + dt * np.arange(count + 1)
        if self.t[-1] - t[-1] > 1e-9:
            t = np.append(t, self.t[-1])
        return t

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times every ``dt`` from 0 (the end included) and the axis values there."""
        t = self.sample_times(dt)
        return t, self.spline()(t)

    def rounded(self) -> "Trajectory":
        """The trajectory as its CSV stores it (6 decimals of s and of degrees, of mm on a linear axis)."""
        t = np.round(self.t, DECIMALS)
        q = from_user_array(self.axes, np.round(to_user_array(self.axes, self.q), DECIMALS))
        return Trajectory(self.axes, t, self.task_index.copy(), q)


def speed_scale_problem(factor: object) -> str | None:
    """Why ``factor`` is no speed scale (a number with 0 < F <= 1), or None when it is one."""
    if isinstance(factor, bool) or not isinstance(factor, (int, float)):
        return f"{factor!r} is not a number"
    if not math.isfinite(factor) or not 0 < factor <= 1:
        return f"{factor!r} is not in (0, 1]: a speed scale slows the motion down, 1 is full speed"
    return None


def scaled_trajectory(traj: Trajectory, factor: float) -> Trajectory:
    """The same path re-timed uniformly: the same knots at times ``t / F`` (``0 < F <= 1``).

    The clamped spline through the same knots at times t / F is q(F t), so
    every velocity scales by F and every acceleration by F^2, exactly; the
    path, the task rows and the clearance stay. The times are rounded to the
    file's resolution (:data:`DECIMALS`), so the result is what its CSV
    stores: its times equal the unscaled ones / F within 0.5e-6 s. ``F = 1``
    returns ``traj`` itself.
    """
    problem = speed_scale_problem(factor)
    if problem is not None:
        raise FiberpostError(f"speed scale: {problem}")
    if factor == 1:
        return traj
    return Trajectory(traj.axes, np.round(traj.t / factor, DECIMALS), traj.task_index.copy(), traj.q.copy())


def _fmt(value: float) -> str:
    text = f"{value:.{DECIMALS}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def joint_csv(axes: tuple[str, ...], t: np.ndarray, task_index: np.ndarray | None, q: np.ndarray) -> str:
    """CSV rows ``t[,task_index],A1..,E1``: s and degrees (mm for a track's T1) with 6 decimals."""
    head = ("t", "task_index") if task_index is not None else ("t",)
    lines = [",".join(head + tuple(axes))]
    deg = to_user_array(tuple(axes), q)
    for n, row in enumerate(deg):
        first = [_fmt(t[n])] + ([str(int(task_index[n]))] if task_index is not None else [])
        lines.append(",".join(first + [_fmt(v) for v in row]))
    return "\n".join(lines) + "\n"


def trajectory_csv(traj: Trajectory) -> str:
    """The text of ``trajectory.csv``: ``t``, ``task_index`` and the axes in degrees, 6 decimals."""
    return joint_csv(traj.axes, traj.t, traj.task_index, traj.q)


def read_trajectory_csv(path: str | Path, axes: tuple[str, ...]) -> Trajectory:
    """Read ``trajectory.csv`` (or ``dp.csv``) for a cell with the given axes; errors name the line."""
    path = Path(path)
    lines = read_text(path, "trajectory file", TrajectoryError).splitlines()
    expected = ["t", "task_index", *axes]
    if not lines or [h.strip() for h in lines[0].split(",")] != expected:
        got = lines[0] if lines else "(empty file)"
        raise TrajectoryError(f"{path}:1: header {got!r} does not match the cell's axes ({','.join(expected)})")
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != len(expected):
            raise TrajectoryError(f"{path}:{lineno}: {len(fields)} fields, the header has {len(expected)}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise TrajectoryError(f"{path}:{lineno}: a field is not a number: {line!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise TrajectoryError(f"{path}:{lineno}: NaN or inf in {line!r}")
        if values[1] != int(values[1]) or not -1 <= values[1] <= MAX_INDEX:
            raise TrajectoryError(f"{path}:{lineno}: task_index must be an integer from -1 to {MAX_INDEX}, got "
                                  f"{fields[1]}")
        if abs(values[0]) > MAX_TIME or max(abs(v) for v in values[2:]) > MAX_DEGREES:
            raise TrajectoryError(f"{path}:{lineno}: a value beyond any trajectory (t up to {MAX_TIME:g} s, axes up "
                                  f"to {MAX_DEGREES:g} deg, or mm on a linear axis): {line!r}")
        rows.append((lineno, values))
    if len(rows) < 2:
        raise TrajectoryError(f"{path}: {len(rows)} knot(s); a trajectory needs at least 2")
    data = np.array([v for _, v in rows])
    dt = np.diff(data[:, 0])
    if np.any(dt <= 0):
        n = int(np.flatnonzero(dt <= 0)[0])
        raise TrajectoryError(f"{path}:{rows[n + 1][0]}: t = {data[n + 1, 0]} does not increase "
                              f"(previous knot t = {data[n, 0]})")
    if data[0, 0] != 0:
        raise TrajectoryError(f"{path}:{rows[0][0]}: the first knot must be at t = 0, got {data[0, 0]}")
    return Trajectory(tuple(axes), data[:, 0], data[:, 1].astype(np.int64), from_user_array(tuple(axes), data[:, 2:]))
