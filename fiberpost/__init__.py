"""fiberpost: time-optimal motion planning and post-processing for robotic fiber-placement cells.

``import fiberpost as fp`` gives everything a user or a CAM integration needs
(``fp.load_cell``, ``fp.read_task``, ``fp.plan``, ``fp.check_trajectory``,
``fp.post_program``, ``fp.run_job``, ...); docs/api.md documents each name.
The names are loaded on first use, so ``import fiberpost`` (which the command
line does on every start) stays cheap.
"""

from __future__ import annotations

import importlib

from .errors import CellError, FiberpostError, PlanningError, TaskError

__version__ = "0.1.0"

# name -> (module, attribute): what ``fp.name`` loads on first use.
_LAZY: dict[str, tuple[str, str]] = {
    # cells
    "Cell": (".cell", "Cell"),
    "CellProblems": (".cell", "CellProblems"),
    "bundled_cells": (".resources", "bundled_cells"),
    "new_cell": (".cellfile", "new_cell"),
    "check_cell": (".cellfile", "check_cell"),
    # courses (tasks) and plies
    "Task": (".task", "Task"),
    "read_task": (".task", "read_task"),
    "read_task_csv": (".task", "read_task_csv"),
    "read_task_apt": (".task", "read_task_apt"),
    "Ply": (".ply.read", "Ply"),
    "read_ply": (".ply.read", "read_ply"),
    "mandrel_helix": (".ply.examples", "mandrel_helix"),
    "turned_courses": (".ply.examples", "turned_courses"),
    "course_csv": (".ply.examples", "course_csv"),
    "write_ply_folder": (".ply.examples", "write_ply_folder"),
    "Placement": (".placement", "Placement"),
    "place_task": (".placement", "place_task"),
    "parse_placement": (".placement", "parse_placement"),
    "normals_from_part": (".placement", "normals_from_part"),
    "describe_course_file": (".coursefile", "describe_course_file"),
    "write_task_csv": (".coursefile", "write_task_csv"),
    # tows cut and added along a course
    "Head": (".cell", "Head"),
    "Heater": (".cell", "Heater"),
    "TowEnd": (".tows", "TowEnd"),
    "tow_ends": (".tows", "tow_ends"),
    "ProcessCourse": (".tows", "ProcessCourse"),
    "process_course": (".tows", "process_course"),
    "Event": (".tows", "Event"),
    "tow_switches": (".tows", "tow_switches"),
    "TowError": (".tows", "TowError"),
    "program_process_problems": (".post", "program_process_problems"),
    # planning
    "PlanOptions": (".planning.planner", "PlanOptions"),
    "Plan": (".planning.planner", "Plan"),
    "plan": (".planning.planner", "plan"),
    "PlyPlan": (".ply.job", "PlyPlan"),
    "plan_ply": (".ply.job", "plan_ply"),
    # trajectories and their check
    "Trajectory": (".trajectory", "Trajectory"),
    "read_trajectory_csv": (".trajectory", "read_trajectory_csv"),
    "trajectory_csv": (".trajectory", "trajectory_csv"),
    "CheckResult": (".check", "CheckResult"),
    "check_trajectory": (".check", "check_trajectory"),
    "check_link": (".check", "check_link"),
    # robot programs
    "PostOptions": (".post.base", "PostOptions"),
    "post_program": (".post", "post_program"),
    "post_ply": (".post", "post_ply"),
    # positioner drive: co-simulation and CAN stream
    "CosimOptions": (".cosim.run", "CosimOptions"),
    "CosimResult": (".cosim.run", "CosimResult"),
    "cosimulate": (".cosim.run", "cosimulate"),
    "cosimulate_drives": (".cosim.run", "cosimulate_drives"),
    "StreamSettings": (".canbus.stream", "StreamSettings"),
    "settings_for": (".canbus.stream", "settings_for"),
    "build_stream": (".canbus.stream", "build_stream"),
    "check_stream": (".canbus.check", "check_stream"),
    "write_stream": (".canbus.files", "write_stream"),
    "read_stream": (".canbus.files", "read_stream"),
    "send_to_drive": (".canbus.sender", "send_to_drive"),
    # the 3D replay
    "replay_html": (".replay", "replay_html"),
    # whole jobs, as the commands run them
    "Job": (".job", "Job"),
    "run_job": (".job", "run_job"),
    "write_job": (".job", "write_job"),
    "ply_files": (".ply.files", "ply_files"),
    "ply_stream": (".ply.job", "ply_stream"),
    "ply_streams": (".ply.job", "ply_streams"),
    "write_ply": (".ply.files", "write_ply"),
    # the other errors
    "TrajectoryError": (".trajectory", "TrajectoryError"),
    "PostError": (".post.base", "PostError"),
    "OutputError": (".output", "OutputError"),
    "MemoryBudgetError": (".memory", "MemoryBudgetError"),
}

__all__ = sorted(["CellError", "FiberpostError", "PlanningError", "TaskError", "__version__", "load_cell",
                  "write_plan", "write_program", *_LAZY])


def load_cell(cell: str | Path, check_kinematics: bool = True) -> "Cell":
    """Load a cell: a cell file (TOML) or the name of a bundled cell (``"kr210-mandrel"``).

    Checks every key, the URDF and that its forward kinematics agree with the
    analytic model; raises :class:`CellError` naming the file and key.
    """
    from .cellload import load_cell as load
    from .resources import resolve_cell

    return load(resolve_cell(cell), check_kinematics=check_kinematics)


def write_plan(out: str | Path, cell: "Cell", task: "Task", plan: "Plan", options: "PlanOptions | None" = None,
               dt: float = 0.004, force: bool = False) -> list[Path]:
    """Write the folder ``fiberpost plan`` writes (trajectory.csv, samples.csv, profiles.png, dp.csv,
    report.json) for a plan, whole; return the files written.

    ``options`` are the ones the plan was made with (for report.json); ``dt``
    the sampling interval of samples.csv (s); ``force`` writes into a folder that
    fiberpost did not write, beside its files (never over one).
    """
    from pathlib import Path

    from .output import write_folder
    from .planning.planner import PlanOptions
    from .report import plan_files

    files = plan_files(cell, task, plan, PlanOptions() if options is None else options, dt, dict(plan.timing_s))
    return write_folder(Path(out), files, "plan", force)


def write_program(folder: str | Path, files: dict[str, str]) -> list[Path]:
    """Write a robot program (the files :func:`post_program` or :func:`post_ply` returned) into ``folder``,
    each file by rename, as ``fiberpost post`` does; parts an earlier, larger program of the same name left
    there are removed when its ``.fiberpost`` manifest says fiberpost wrote them; a file of the same name
    that fiberpost did not write is refused. Returns the files written."""
    from pathlib import Path

    from .output import write_beside
    from .post import program_files

    return write_beside(Path(folder), files, program_files(files), record=True)


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'fiberpost' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module, __name__), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


TYPE_CHECKING = False   # not typing's: importing typing would double the import time
if TYPE_CHECKING:  # for type checkers and editors; at run time the names load on first use
    from pathlib import Path
    from typing import Any

    from .canbus.check import check_stream
    from .canbus.files import read_stream, write_stream
    from .canbus.stream import StreamSettings, build_stream, settings_for
    from .cell import Cell
    from .check import CheckResult, check_link, check_trajectory
    from .cosim.run import CosimOptions, CosimResult, cosimulate, cosimulate_drives
    from .job import Job, run_job, write_job
    from .memory import MemoryBudgetError
    from .coursefile import describe_course_file, write_task_csv
    from .output import OutputError
    from .placement import Placement, normals_from_part, parse_placement, place_task
    from .planning.planner import Plan, PlanOptions, plan
    from .ply.examples import course_csv, mandrel_helix, turned_courses, write_ply_folder
    from .ply.files import ply_files, write_ply
    from .ply.job import PlyPlan, plan_ply, ply_stream, ply_streams
    from .ply.read import Ply, read_ply
    from .post import post_ply, post_program
    from .post.base import PostError, PostOptions
    from .resources import bundled_cells
    from .task import Task, read_task, read_task_apt, read_task_csv
    from .trajectory import Trajectory, TrajectoryError, read_trajectory_csv, trajectory_csv
