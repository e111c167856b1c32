"""profiles.png in the manner of the paper's Fig. 4: displacement, velocity and acceleration of every axis."""

from __future__ import annotations

import io

import numpy as np

from .cell import Cell
from .planning.planner import Plan
from .trajectory import Trajectory


def _dp_profiles(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Velocity on each DP segment (at its middle) and the second difference of eq. (14) at inner frames."""
    dt = np.diff(t)
    vel = np.diff(q, axis=0) / dt[:, None]
    t_mid = (t[:-1] + t[1:]) / 2
    h1, h2 = dt[:-1, None], dt[1:, None]
    acc = 2.0 * (h1 * (q[2:] - q[1:-1]) - h2 * (q[1:-1] - q[:-2])) / (h1 * h2 * (h1 + h2))
    return t_mid, vel, t[1:-1], acc


def profile_data(cell: Cell, plan: Plan, dt: float = 0.004) -> dict:
    """What profiles.png shows, as plain arrays (fractions of the limits) and labels."""
    traj: Trajectory = plan.trajectory
    t, q = traj.sample(dt)
    spline = traj.spline()
    lim = cell.limit_arrays()
    mid, half = (lim["max"] + lim["min"]) / 2, (lim["max"] - lim["min"]) / 2
    tv_dp, v_dp, ta_dp, a_dp = _dp_profiles(plan.dp.t, plan.dp.best.q)
    return {
        "axes": cell.axes,
        "title": f"{cell.name}: profiles of every axis as a fraction of its limit (dashed)",
        "limits": redundant_limits(cell) if cell.multi_axis else None,
        "rows": (
            (f"DP path {plan.dp.best.time_s:.3f} s (velocity limits only)",
             (plan.dp.t, (plan.dp.best.q - mid) / half), (tv_dp, v_dp / lim["velocity"]),
             (ta_dp, a_dp / lim["acceleration"])),
            (f"final trajectory {traj.duration:.3f} s",
             (t, (q - mid) / half), (t, spline(t, 1) / lim["velocity"]), (t, spline(t, 2) / lim["acceleration"])),
        ),
    }


def redundant_limits(cell: Cell) -> str:
    """The line under profiles.png's legend on a cell with several redundant axes: what +-1 stands for on each of
    them, in its unit ("E1 -270..270 deg, 90 deg/s, 120 deg/s^2; T1 -3000..3000 mm, 1000 mm/s, 1500 mm/s^2")."""
    from .units import to_user, unit

    parts = []
    for limit in cell.limits[cell.robot_dof:]:
        a = limit.name
        parts.append(f"{a} {to_user(a, limit.min):.6g}..{to_user(a, limit.max):.6g} {unit(a)}, "
                     f"{to_user(a, limit.velocity):.6g} {unit(a, 1)}, {to_user(a, limit.acceleration):.6g} "
                     f"{unit(a, 2)}")
    return "limits: " + "; ".join(parts)


def render_profiles(data: dict) -> bytes:
    """The figure of :func:`profile_data` as PNG bytes (drawn by :mod:`fiberpost.chart`).

    Columns: displacement, velocity, acceleration; rows: the DP path (eq. 12
    timing, finite differences) and the final trajectory. Every axis is drawn
    as a fraction of its limit (displacement: -1 at min, +1 at max), so the
    limits are the dashed lines at +-1 for all axes at once.
    """
    from .chart import BLACK, PALETTE, Canvas, Panel, nice_ticks, text_width

    axes = data["axes"]
    limits = data.get("limits")
    canvas = Canvas(1040, 520 if limits is None else 540)
    canvas.text(520, 10, data["title"], scale=2, align="center")
    left, right, top, bottom, gap_x, gap_y = 78, 1030, 62, 452, 42, 58
    width = (right - left - 2 * gap_x) // 3
    height = (bottom - top - gap_y) // 2
    columns = ("displacement / range", "velocity / limit", "acceleration / limit")
    yticks = np.array([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5])
    for r, (label, *cols) in enumerate(data["rows"]):
        y0 = top + r * (height + gap_y)
        canvas.text(12, y0 + height / 2, label, vertical=True, align="center")
        for c, (tx, values) in enumerate(cols):
            x0 = left + c * (width + gap_x)
            end = float(tx[-1]) if len(tx) else 1.0
            panel = Panel(x0, y0, x0 + width, y0 + height, (0.0, max(end, 1e-6)), (-1.6, 1.6))
            for bound in (-1.0, 1.0):
                panel.plot(canvas, [0.0, end], [bound, bound], BLACK, dash=4.0)
            for j in range(len(axes)):
                panel.plot(canvas, tx, values[:, j], PALETTE[j % len(PALETTE)])
            panel.frame(canvas, nice_ticks(0.0, end, 5), yticks, "t [s]", columns[c] if r == 0 else "")
    # Legend: a short line of each axis's colour and its name, centred below the panels.
    entries = [(name, PALETTE[j % len(PALETTE)]) for j, name in enumerate(axes)]
    span = sum(24 + text_width(name) + 18 for name, _ in entries)
    x = 520 - span / 2
    for name, color in entries:
        canvas.line([x, x + 18], [503, 503], color, width=2)
        canvas.text(x + 24, 500, name)
        x += 24 + text_width(name) + 18
    if limits is not None:
        canvas.text(520, 520, limits, align="center")
    return canvas.png()


def profiles_png(cell: Cell, plan: Plan, dt: float = 0.004) -> bytes:
    return render_profiles(profile_data(cell, plan, dt))
