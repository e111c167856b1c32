"""The main job: plan, post, co-simulate and stream in one go, everything checked before anything is written."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .canbus.record import drive_streams, streamed_drives
from .canbus.stream import check_program_drives
from .cell import Cell
from .drives import drives_record
from .errors import FiberpostError
from .jsonfile import to_json
from .output import write_folder
from .placement import placement_record
from .planning.planner import Plan, PlanOptions, plan
from .progress import Progress, report, scaled
from .post import PostOptions, check_names, post_program
from .report import plan_files, tows_record
from .task import Task

if TYPE_CHECKING:
    from .cosim.run import CosimOptions


@dataclass(frozen=True, eq=False)
class Job:
    """Everything ``fiberpost run`` produces, in memory: folder -> {file name: content}, and the summary."""

    plan: Plan
    target: str | None
    files: dict[str, dict[str, str | bytes]]
    stream: list | None          # the one stream of a cell whose one drive is E1 (can/positioner.log)
    summary: dict[str, Any] = field(default_factory=dict)
    cosim_report: dict[str, Any] | None = None
    replay: str | None = None
    streams: dict[str, list] = field(default_factory=dict)   # can/ file name -> frames, one per drive streamed


def run_job(cell: Cell, task: Task, options: PlanOptions = PlanOptions(), target: str | None = None,
            post_options: PostOptions = PostOptions(), dt: float = 0.004,
            progress: Progress | None = None, cosim_options: CosimOptions | None = None, can: bool = False) -> Job:
    """Plan the course; post the program for the cell's controller (or ``target``); co-simulate every axis
    with a drive table, one FMU each (with ``cosim_options``: a drive FMU and its mapping; None: fiberpost's
    axis model); build the CAN stream of every axis on its own drive (``[positioner] drive``, ``[track]
    drive`` = "canopen"), of every axis with a drive when ``can`` asks for it; all from the one trajectory
    (at ``options.speed_scale``: the program and the streams agree by construction). Raises FiberpostError
    when any check fails, so that nothing is written. ``progress`` sees the job's progress."""
    if can and not cell.drives:
        raise FiberpostError(f"{cell.path}: --can needs the cell's [drive] table (node_id, cycle_ms, encoder_counts, "
                             "gear_ratio, ...) for the stream's settings; nothing written")
    if target is not None or "vendor" in cell.controller:
        check_program_drives(cell)
    check_names(cell, target, post_options, tows=task.tows is not None)
    post_options = replace(post_options, speed_scale=options.speed_scale)   # the header says the plan's scale
    if cosim_options is not None and cosim_options.fmu is not None:
        from .cosim.run import check_fmu

        if not cell.drives:
            raise FiberpostError(f"{cell.path}: --fmu {cosim_options.fmu} needs the cell's [drive] table (its cycle "
                                 "and tolerance) for the co-simulation; nothing written")
        for drive in cell.drives:             # a wrong FMU or mapping before the planning, not after it
            check_fmu(cell, cosim_options, drive.axis)
    t0 = time.perf_counter()
    result = plan(cell, task, options, progress=scaled(progress, 0.0, 0.7))
    timing = dict(result.timing_s, total=time.perf_counter() - t0)
    traj, check = result.trajectory, result.check
    files: dict[str, dict[str, str | bytes]] = {"plan": plan_files(cell, task, result, options, dt, timing)}
    replay = files["plan"].pop("replay.html")          # one replay, beside summary.json
    chosen = None
    report(progress, 0.75, "robot program")
    if target is not None or "vendor" in cell.controller:
        chosen, programs = post_program(cell, traj, target, post_options, task=task)
        files[chosen] = programs
    cosim_report = stream = can_record = cosim_record = None
    streams: dict[str, list] = {}
    if cell.drives:
        from .cosim.run import CosimOptions, cosimulate_drives, drives_files, drives_report

        report(progress, 0.8, "co-simulation")
        cosims = cosimulate_drives(cell, traj, cosim_options or CosimOptions())
        cosim_report = drives_report(cell, cosims)
        if not cosim_report["passed"]:
            raise FiberpostError("co-simulation: " + "; ".join(cosim_report["failures"]) + "; nothing written")
        files["cosim"] = drives_files(cell, cosims)
        cosim_record = drives_record(cell.drives, {axis: {key: r.report[key] for key in _COSIM_KEYS
                                                          if key in r.report} for axis, r in cosims.items()})
    if streamed_drives(cell, can):
        report(progress, 0.95, "CAN stream")
        streams, can_record = drive_streams(cell, traj, [("the course", traj)], can)
        stream = streams.get("positioner.log")
    summary = {
        "cell": cell.name, "task": task.name, "frames": len(task), "placement": placement_record(task),
        "speed_scale": options.speed_scale,
        "dp_time_s": round(result.dp.best.time_s, 6), "course_time_s": round(traj.duration, 6),
        "knots": traj.knots, "method": result.method,
        "velocity_ratio_max": round(max(check.velocity_ratio.values()), 6),
        "acceleration_ratio_max": round(max(check.acceleration_ratio.values()), 6),
        "tcp_speed_max_mm_s": None if check.tcp_speed_max is None else round(check.tcp_speed_max * 1000, 3),
        "path_deviation_max_mm": round((check.path_deviation_max or 0.0) * 1000, 6),
        "checks": "passed",
        "tows": tows_record(result),
        "program": None if chosen is None else {"target": chosen, "files": sorted(files[chosen])},
        "baselines": {k: None if v is None else round(v, 6) for k, v in result.baselines.items()},
        "can": can_record,
        "cosim": cosim_record,
    }
    report(progress, 1.0, f"course {traj.duration:.3f} s")
    return Job(result, chosen, files, stream, summary, cosim_report, replay, streams)


_COSIM_KEYS = ("following_error_deg", "following_error_mm", "tcp_deviation_mm", "torque", "fmu")
"""What summary.json's ``cosim`` gives of each axis's co-simulation report."""


def job_tree(job: Job) -> dict:
    """The folder a job writes: plan/, the program's folder, cosim/, can/ (positioner.log, or a stream per
    drive: E1.log, T1.log), replay.html and summary.json."""
    tree: dict = dict(job.files)
    if job.replay is not None:
        tree["replay.html"] = job.replay
    streams = job.streams or ({} if job.stream is None else {"positioner.log": job.stream})
    if streams:
        from .canbus.files import stream_writers

        tree["can"] = stream_writers(streams)
    tree["summary.json"] = to_json(job.summary, "summary.json")
    return tree


def write_job(job: Job, out: Path, force: bool = False, inputs: tuple = ()) -> list[Path]:
    """Write a job's folder at ``out``, whole, in place of an earlier output there (fiberpost.output)."""
    return write_folder(out, job_tree(job), "run", force, inputs)
