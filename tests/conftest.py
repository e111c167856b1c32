"""Shared fixtures: the bundled reference cells and their default tasks."""

from __future__ import annotations

from pathlib import Path

import pytest

from fiberpost.cell import Cell
from fiberpost.cellload import load_cell
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task_csv
from fiberpost.trajectory import Trajectory, read_trajectory_csv

SNAPSHOTS = Path(__file__).parent / "snapshots"


@pytest.fixture(scope="session")
def kr210() -> Cell:
    return load_cell(cells_dir() / "kr210-mandrel.toml")


@pytest.fixture(scope="session")
def planar() -> Cell:
    return load_cell(cells_dir() / "planar-2r.toml")


@pytest.fixture(scope="session")
def irb2400() -> Cell:
    return load_cell(cells_dir() / "irb2400-mandrel.toml")


@pytest.fixture(scope="session")
def small_helix(irb2400: Cell) -> Task:
    return read_task_csv(irb2400.default_task)


@pytest.fixture(scope="session")
def helix(kr210: Cell) -> Task:
    return read_task_csv(kr210.default_task)


@pytest.fixture(scope="session")
def ellipse(planar: Cell) -> Task:
    return read_task_csv(planar.default_task)


@pytest.fixture(scope="session")
def kr210_traj(kr210: Cell) -> Trajectory:
    """The bundled KR 210 course's trajectory as the snapshot stores it (tests/snapshots)."""
    return read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)


@pytest.fixture(scope="session")
def irb_traj(irb2400: Cell) -> Trajectory:
    """The bundled IRB 2400 course's trajectory as the snapshot stores it."""
    return read_trajectory_csv(SNAPSHOTS / "irb2400-mandrel-trajectory.csv", irb2400.axes)


# Drive tables per axis (issue 26), as the tests give kr210-track-mandrel and planar-2r-track.

E1_DRIVE = """[drive.E1]                 # the positioner's servo drive
node_id = 1
cycle_ms = 4.0
encoder_counts = 1048576
gear_ratio = 120.0
motor_inertia_kgm2 = 0.002
load_inertia_kgm2 = 25.0
max_motor_torque_nm = 5.0
max_tcp_deviation_mm = 0.5
"""
T1_DRIVE = """[drive.T1]                 # the track's: a rack and pinion, 20 mm of travel per motor revolution
node_id = 2
cycle_ms = 4.0
encoder_counts = 1048576
lead_mm = 20.0
motor_inertia_kgm2 = 0.005
load_mass_kg = 2000.0
max_motor_torque_nm = 20.0
max_tcp_deviation_mm = 0.5
clock_ppm = 20.0
trigger_latency_ms = 0.5
"""
LEAD_M, COUNTS = 0.020, 1048576
T1_INCREMENT_M = LEAD_M / COUNTS          # 1.9e-8 m: one encoder increment of T1


def bundled_paths_absolute(text: str) -> str:
    """A bundled cell file's text with its paths into the bundled cells' folders made absolute, for a copy
    written elsewhere (a cell may use another cell's folder: the track cell takes kr210-mandrel's URDF)."""
    for folder in sorted(p for p in cells_dir().iterdir() if p.is_dir()):
        text = text.replace(f'"{folder.name}/', f'"{folder.as_posix()}/')
    return text


@pytest.fixture()
def cell_copy(tmp_path: Path):
    """Write a variant of a bundled cell file next to absolute paths of its URDF and task.

    ``cell_copy(name, replace={old: new})`` returns the new cell file's path.
    """

    def make(name: str, replace: dict[str, str] | None = None) -> Path:
        text = bundled_paths_absolute((cells_dir() / f"{name}.toml").read_text())
        return write_cell(tmp_path / f"{name}-variant.toml", text, replace)

    return make


def write_cell(path: Path, text: str, replace: dict[str, str] | None = None) -> Path:
    """Write a cell file's ``text`` at ``path`` with every ``replace`` {old: new} applied (each old must be in
    it) and return the path."""
    for old, new in (replace or {}).items():
        assert old in text, f"{old!r} not in the cell file for {path.name}"
        text = text.replace(old, new)
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def axis_fmu(tmp_path_factory) -> Path:
    """The default axis FMU, built once per test run into a private cache."""
    from fiberpost.cosim.fmu import default_fmu

    return default_fmu(tmp_path_factory.mktemp("fmu-cache"))


def write_helix(path: Path, frames: int, feed_mm_s: float | None = None) -> Path:
    """The bundled KR 210 helix at any number of frames (:func:`fiberpost.ply.mandrel_helix`) as a
    point-normal-tangent CSV; ``feed_mm_s``: a CAM feed column."""
    import dataclasses

    import numpy as np

    from fiberpost.ply import course_csv, mandrel_helix

    task = mandrel_helix(frames)
    if feed_mm_s is not None:
        task = dataclasses.replace(task, feed=np.full(frames - 1, feed_mm_s / 1000.0))
    path.write_text(course_csv(task, decimals=9))
    return path
