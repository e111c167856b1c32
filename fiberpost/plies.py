"""Example plies on the mandrel: the bundled helix turned about the mandrel axis, for tests, benchmarks and
the README's example."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .geometry import rot_x, transform
from .task import Task


def turned_courses(course: Task, count: int, step_deg: float) -> list[Task]:
    """``count`` copies of a course on a part turning about workpiece X, each ``step_deg`` further round."""
    return [Task(f"{course.name}_{k + 1:03d}", None,
                 transform(rot_x(np.radians(step_deg * k)), [0, 0, 0]) @ course.frames, course.position_only)
            for k in range(count)]


def course_csv(task: Task) -> str:
    """A course as point-normal-tangent CSV (mm): x,y,z, the outward normal (task Z), the travel (task X)."""
    f = task.frames
    rows = np.column_stack([f[:, :3, 3] * 1000.0, f[:, :3, 2], f[:, :3, 0]])
    lines = ["x,y,z,nx,ny,nz,tx,ty,tz"] + [",".join(f"{v:.6f}" for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_ply_folder(folder: Path, courses: list[Task]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for task in courses:
        (folder / f"{task.name}.csv").write_text(course_csv(task))
    return folder
