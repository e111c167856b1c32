"""report.json and the CSV files of a plan, as DESIGN.md defines them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .cell import DEFAULT_CLEARANCE_MM, Cell
from .jsonfile import to_json
from .planning.graph import CAUSE_NAMES
from .planning.planner import DPPlan, Plan, PlanOptions
from .task import Task
from .trajectory import joint_csv, trajectory_csv


def dp_csv(cell: Cell, plan: DPPlan) -> str:
    return joint_csv(cell.axes, plan.t, plan.layers, plan.best.q)


def _ratios(axes: tuple[str, ...], values: np.ndarray) -> dict[str, float]:
    return {a: round(float(v), 6) for a, v in zip(axes, values)}


def plan_report(cell: Cell, task: Task, plan: DPPlan, options: PlanOptions,
                timing_s: dict[str, float]) -> dict[str, Any]:
    graph = plan.graph
    margin = cell.singularity_margin if options.singularity_margin is None else options.singularity_margin
    removed = np.bincount(graph.cause.ravel(), minlength=len(CAUSE_NAMES))
    record = {
        "cell": cell.name,
        "task": task.name,
        "frames": len(task),
        "settings": {
            "step_deg": round(math.degrees(graph.step), 9),
            "q_p_samples": len(graph.q_p),
            "singularity_margin_deg": round(math.degrees(margin), 9),
            "shoulder_margin_mm": round(cell.shoulder_margin * 1000.0 if margin > 0 else 0.0, 9),
            "collision_checked": False,      # set by full_report when the trajectory's clearance was checked
            "speed_scale": options.speed_scale,
        },
        "dp": {
            "time_s": round(plan.best.time_s, 9),
            "layers": len(plan.layers),
            "posture": plan.best.posture,
            "posture_name": plan.best.name,
            "nodes": int(graph.cause.size),
            "admissible": graph.admissible_count(),
            "postures": [
                {"posture": o.posture, "name": o.name,
                 "time_s": None if o.time_s is None else round(o.time_s, 9)}
                for o in plan.postures
            ],
            "acceleration_ratio": _ratios(cell.axes, plan.acceleration_ratio),
        },
        "nodes_removed": {
            name.replace(" ", "_"): int(removed[code])
            for code, name in enumerate(CAUSE_NAMES) if code > 0
        },
        "nodes_removed_by_frame": {
            name.replace(" ", "_"): np.sum(graph.cause == code, axis=(1, 2)).astype(int).tolist()
            for code, name in enumerate(CAUSE_NAMES) if code > 0
        },
        "timing_s": {k: round(v, 4) for k, v in timing_s.items()},
    }
    if plan.grid_search is not None:
        record["settings"]["grid"] = _grid_record(cell, plan.grid_search)
    return record


def _grid_record(cell: Cell, found) -> dict[str, Any]:
    """report.json's settings.grid: the redundant axes' grid and how it was searched (several axes only)."""
    from .units import to_user, unit

    axes = cell.redundant
    out: dict[str, Any] = {
        "axes": {a: {"step": round(to_user(a, s), 9), "unit": unit(a), "samples": c}
                 for a, s, c in zip(axes, found.steps, found.counts)},
        "method": found.method,
        "nodes_evaluated": found.nodes,
        "exact": found.exact,
        "lower_bound_s": None if found.lower_bound_s is None else round(found.lower_bound_s, 9),
    }
    if found.method == "coarse to fine":
        out.update({"coarse_factor": found.factor, "band_samples": 2 * found.band + 1, "band_rounds": found.rounds})
    return out


def _seconds(value: float | None) -> float | None:
    return None if value is None else round(float(value), 6)


def full_report(cell: Cell, task: Task, plan: Plan, options: PlanOptions,
                timing_s: dict[str, float]) -> dict[str, Any]:
    """report.json of ``fiberpost plan``: placement, part_distance_mm, settings, dp, trajectory, search,
    baselines, timing_s."""
    from .placement import distance_record, part_distance, placement_record

    report = plan_report(cell, task, plan.dp, options, timing_s)
    report = {"cell": report.pop("cell"), "task": report.pop("task"), "frames": report.pop("frames"),
              "placement": placement_record(task), "part_distance_mm": distance_record(part_distance(cell, task)),
              **report}
    timing = report.pop("timing_s")
    check = plan.check
    report["settings"]["smooth"] = options.smooth
    report["settings"]["collision_checked"] = check.clearance is not None
    report["settings"]["clearance_mm"] = (float(cell.collision.get("clearance_mm", DEFAULT_CLEARANCE_MM))
                                          if check.clearance is not None else None)
    report["trajectory"] = {
        "time_s": _seconds(plan.trajectory.duration),
        "knots": plan.trajectory.knots,
        "posture": plan.path.posture,
        "method": plan.method,
        "smoothing_degree": plan.smoothing_degree,
        "velocity_ratio": {a: round(v, 6) for a, v in check.velocity_ratio.items()},
        "acceleration_ratio": {a: round(v, 6) for a, v in check.acceleration_ratio.items()},
        "tcp_speed_max_mm_s": None if check.tcp_speed_max is None else round(check.tcp_speed_max * 1000, 4),
        "layup_speed_mm_s": None if cell.layup_speed is None else round(cell.layup_speed * 1000, 4),
        "cam_feed_mm_s": cam_feed_mm_s(task),
        "path_deviation_max_mm": None if check.path_deviation_max is None
        else round(check.path_deviation_max * 1000, 6),
        "path_tolerance_mm": round(cell.path_tolerance * 1000, 6),
        "clearance_min_mm": None if check.clearance is None else round(check.clearance[0] * 1000, 3),
        "clearance_pair": None if check.clearance is None else check.clearance[1],
        "check": "passed" if check.ok else list(check.violations),
    }
    report["course_smoothing"] = course_smoothing_record(cell, plan)
    report["tows"] = tows_record(plan)
    report["events"] = [e.record() for e in plan.events]
    report["heater"] = heater_record(cell, plan.trajectory)
    report["drift_budget"] = drift_record(cell, task, plan.trajectory)
    report["quick_stop_slip"] = slip_record(cell, task, plan.trajectory)
    report["search"] = {name: _seconds(value) for name, value in plan.variants.items()}
    report["baselines"] = {name: _seconds(value) for name, value in plan.baselines.items()}
    report["timing_s"] = timing
    return report


def tows_record(plan: Plan) -> dict[str, Any] | None:
    """The process course of a course with tows (:mod:`fiberpost.tows`): its leads, the cutting windows and
    the course time without them; None for a course without tows."""
    process = plan.process
    if process is None:
        return None
    head = process.head
    windows = sorted({(float(a), float(b)) for a, b in process.windows()})
    landed = max((abs(e.landed - e.at) for e in plan.events), default=0.0)
    return {"tows": head.tows, "ends": len(process.ends), "lead_in_mm": round(process.lead_in * 1000, 4),
            "lead_out_mm": round((process.arc[-1] - process.arc[process.rows[-1]]) * 1000, 4),
            "cut_speed_max_mm_s": round(head.cut_speed_max * 1000, 4),
            "windows_mm": [[round(a * 1000, 4), round(b * 1000, 4)] for a, b in windows],
            "landed_off_max_mm": round(landed * 1000, 6),
            "actuation_speed_max_mm_s": round(max((e.speed for e in plan.events), default=0.0) * 1000, 3),
            "time_without_windows_s": _seconds(plan.duration_without_windows)}


def drift_record(cell: Cell, task: Task, trajectory) -> dict[str, Any] | None:
    """The drift budget of an axis on its own CANopen drive (:func:`fiberpost.canbus.drift.drift_budget`: the
    clocks' drift and the trigger latency at the axis's speed under the TCP against the drive's
    max_tcp_deviation_mm); None when the controller drives every axis. A cell whose one drive is the
    positioner's E1 gets its record; a cell with other drives one per CANopen axis (axis -> record)."""
    from .canbus.drift import drift_budget

    def one(axis: str) -> dict[str, Any]:
        budget = drift_budget(cell, [(task.name, trajectory)], axis)
        return dict(budget.record(), within=not budget.problems())

    return _per_canopen_axis(cell, one)


def slip_record(cell: Cell, task: Task, trajectory) -> dict[str, Any] | None:
    """The worst TCP slip between a robot stop and the CANopen drive's quick stop along the trajectory
    (:func:`fiberpost.canbus.drift.quick_stop_slip`, as summary.json's can record gives it); None when the
    controller drives every axis; per CANopen axis as :func:`drift_record`."""
    from .canbus.drift import course_slip
    from .canbus.stream import settings_for

    return _per_canopen_axis(cell, lambda axis: course_slip(cell, settings_for(cell, axis=axis), task.name,
                                                            trajectory))


def _per_canopen_axis(cell: Cell, record) -> dict[str, Any] | None:
    from .drives import positioner_only

    drives = getattr(cell, "drives", ())
    canopen = [d.axis for d in drives if cell.on_canopen(d.axis)]
    if not canopen:
        return None
    if positioner_only(drives):
        return record("E1")
    return {axis: record(axis) for axis in canopen}


def heater_record(cell: Cell, trajectory) -> dict[str, Any] | None:
    """The heater's command along the trajectory (:func:`fiberpost.post.krl.heater_commands`): its output, the
    command at the lay-up speed and the range written; None without a [heater]."""
    if cell.heater is None:
        return None
    from .post.krl import heater_commands

    values = heater_commands(cell, trajectory)
    return {"output": cell.heater.output, "at_layup_speed": cell.heater.at_layup_speed,
            "command_min": float(values.min()), "command_max": float(values.max())}


def tows_line(record: dict[str, Any] | None) -> str | None:
    """One line on the tows of a plan (:func:`tows_record`), None for a course without tows."""
    if record is None:
        return None
    return (f"tows: {record['ends']} tow ends land within {record['landed_off_max_mm']:.4f} mm of CAM's positions, "
            f"knife and feed at {record['actuation_speed_max_mm_s']:.1f} mm/s at most (limit "
            f"{record['cut_speed_max_mm_s']:g}); lead-in {record['lead_in_mm']:.1f} mm, lead-out "
            f"{record['lead_out_mm']:.1f} mm; {record['time_without_windows_s']:.3f} s without the cutting windows")


def course_smoothing_record(cell: Cell, plan: Plan) -> dict[str, Any] | None:
    """How the course's jittering orientations were smoothed (:mod:`fiberpost.planning.jitter`), None when it
    was planned as written."""
    from .planning.jitter import BANDWIDTH

    even = plan.course_smoothing
    if even is None:
        return None
    return {"frames_moved": int(even.moved.sum()),
            "orientation_max_deg": round(math.degrees(even.orientation_max), 6),
            "orientation_tolerance_deg": round(math.degrees(cell.orientation_tolerance), 6),
            "orientation_tolerance_left_deg": round(math.degrees(even.cell.orientation_tolerance), 6),
            "bandwidth_mm": round(BANDWIDTH * 1000, 6)}


def cam_feed_mm_s(task: Task) -> float | None:
    """The lowest CAM feed of the course (mm/s), None when the course has none."""
    if task.feed is None or not np.isfinite(task.feed).any():
        return None
    return round(float(np.min(task.feed)) * 1000, 4)


def samples_csv(cell: Cell, plan: Plan, dt: float) -> str:
    t, q = plan.trajectory.sample(dt)
    return joint_csv(cell.axes, t, None, q)


def plan_files(cell: Cell, task: Task, plan: Plan, options: PlanOptions, dt: float,
               timing_s: dict[str, float]) -> dict[str, str | bytes]:
    """Every file ``fiberpost plan`` writes, by name."""
    from .plots import profile_data, render_profiles
    from .replay import Piece, replay_html

    data = profile_data(cell, plan, dt)
    replay = replay_html(cell, [Piece(plan.trajectory, "course", task)], plan.check.clearance,
                         f"{cell.name} / {task.name}", collision_checked=options.collision)
    return {
        "dp.csv": dp_csv(cell, plan.dp),
        "trajectory.csv": trajectory_csv(plan.trajectory),
        "samples.csv": samples_csv(cell, plan, dt),
        "profiles.png": render_profiles(data),
        "report.json": to_json(full_report(cell, task, plan, options, timing_s)),
        "replay.html": replay.html,
    }
