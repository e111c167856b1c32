"""The two-axis tilt-rotate cell (issue 26): `fiberpost run` end to end with E1 and E2 in the RAPID program, the
dome as a sphere part, and the search again with the clearance a condition of every smoothed candidate where the
first ones all collide."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.check import reached_frames
from fiberpost.collision import scene_for
from fiberpost.post import program_axis_problems, rapid
from fiberpost.resources import cells_dir
from fiberpost.surface import nearest_on_part
from fiberpost.task import read_task
from fiberpost.trajectory import read_trajectory_csv
from fiberpost.units import to_user_array

CELL = cells_dir() / "irb2400-tilt-rotate.toml"
PRINTED = 0.0005 + 1e-9
"""Degrees: programs print 3 decimals."""


@pytest.fixture(scope="module")
def run_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tilt") / "out"
    run = fiberpost("run", str(CELL), "-o", str(out), "--step", "10", "--quiet")
    assert run.returncode == 0, run.stderr
    return out


def test_run_lays_the_spiral_with_both_positioner_axes_in_the_rapid_program(run_out):
    cell = load_cell(CELL)
    assert cell.axes[6:] == ("E1", "E2") and cell.part.shape == "sphere"
    traj = read_trajectory_csv(run_out / "plan" / "trajectory.csv", cell.axes)
    files = {p.name: p.read_text() for p in (run_out / "rapid").iterdir()}
    program = rapid.read_modules(files, "FP_DOME", 6, cell.axes, cell.external_axes)
    assert program.axes == cell.axes
    offset = np.abs(to_user_array(cell.axes, program.q) - to_user_array(cell.axes, traj.q))
    assert offset.max() <= PRINTED                      # E1 in eax_a, E2 in eax_b, every knot
    assert program_axis_problems(cell, [traj], files, "rapid", "FP_DOME") == []
    first = re.search(r"jP1 := \[\[.*?\], \[(.*?)\]\];", files["FP_DOME.mod"]).group(1).split(", ")
    e1, e2 = to_user_array(cell.axes, traj.q[0])[6:]
    assert first == [f"{e1:.3f}", f"{e2:.3f}", "9E9", "9E9", "9E9", "9E9"]
    # Both positioner axes move along the course (the DP path at 10 degrees: E1 about 60, E2 about 80 degrees).
    assert np.all(np.ptp(np.degrees(traj.q[:, 6:]), axis=0) > 20.0)
    # Eq. (7) at every task row with both positioner axes (6 printed decimals: within 0.02 mm).
    task = read_task(cell.default_task, cell)
    rows = traj.task_index >= 0
    reached = reached_frames(cell, traj.q[rows])
    assert np.max(np.linalg.norm(reached[:, :3, 3] - task.frames[traj.task_index[rows], :3, 3], axis=-1)) < 2e-5
    report = json.loads((run_out / "plan" / "report.json").read_text())
    assert report["settings"]["grid"]["method"] == "whole grid" and report["settings"]["grid"]["exact"]
    course = report["trajectory"]["time_s"]
    assert all(course < v for v in report["baselines"].values() if v is not None)
    assert report["baselines"]["fixed_positioner_s"] is None       # one robot place cannot lay the spiral


def test_the_sphere_part_is_the_dome_the_course_lies_on(run_out):
    cell = load_cell(CELL)
    task = read_task(cell.default_task, cell)
    points = task.frames[:, :3, 3]
    near = nearest_on_part(cell.part, points)
    assert np.max(near.distance) < 1e-6                               # every frame on the 400 mm sphere
    np.testing.assert_allclose(near.normal, task.frames[:, :3, 2], atol=1e-6)
    # The head (150 mm from the flange, the TCP 200 mm out) ends 50 mm above the surface along the normal.
    scene = scene_for(cell)
    names = [b.name for b in scene.bodies]
    only = dataclasses.replace(scene, pairs=np.array([[names.index("head"), names.index("part")]]))
    traj = read_trajectory_csv(run_out / "plan" / "trajectory.csv", cell.axes)
    distance, pair = only.distances(traj.q[traj.task_index >= 0])
    assert set(pair) == {"head / part"}
    np.testing.assert_allclose(distance, 0.050, atol=2e-4)


def test_a_refused_sphere_length_and_an_unknown_shape_name_the_key(tmp_path):
    from conftest import bundled_paths_absolute

    text = bundled_paths_absolute(CELL.read_text())
    for edit, message in (("radius = 400.0\n", "[part] length: a sphere part has a radius only"),
                          ('shape = "sphere"', "unknown shape 'ball' (known: cylinder, sphere, mesh)")):
        bad = text.replace("radius = 400.0\n", "radius = 400.0\nlength = 10.0\n") if edit.startswith("radius") \
            else text.replace(edit, 'shape = "ball"')
        path = tmp_path / "bad.toml"
        path.write_text(bad)
        run = fiberpost("cell", "check", str(path))
        assert run.returncode != 0 and message in run.stderr, run.stderr


def _meridian(path: Path, radius_mm: float, half_deg: float) -> None:
    """A meridian over the dome's pole, one frame a degree (x,y,z,a,b,c: Z the outward normal, X the travel)."""
    lines = ["x,y,z,a,b,c"]
    for theta in np.arange(-half_deg, half_deg + 1e-9, 1.0):
        r = math.radians(theta)
        x, z = radius_mm * math.sin(r), radius_mm * math.cos(r)
        lines.append(f"{x:.6f},0.000000,{z:.6f},0.000000,{theta:.6f},0.000000")
    path.write_text("\n".join(lines) + "\n")


def test_where_every_smoothed_candidate_collides_they_are_searched_again_with_the_clearance(tmp_path):
    """A 250 mm dome and a meridian from 85 degrees to 85 degrees over its pole: the DP path keeps the head 10 mm
    off the robot's forearm by a hair, every smoothed candidate of the first round comes closer (link_3 / head),
    and the DP path itself re-times to more than 9 s. Searched again with the clearance a condition of every
    candidate (at its search frames), the trajectory is a smoothed one, clear and under 3 s."""
    from conftest import bundled_paths_absolute

    course = tmp_path / "meridian.csv"
    _meridian(course, 250.0, 85.0)
    text = bundled_paths_absolute(CELL.read_text()).replace("radius = 400.0", "radius = 250.0")
    text = text.replace(f'"{cells_dir().as_posix()}/irb2400-tilt-rotate/spiral.csv"', f'"{course.as_posix()}"')
    cell_path = tmp_path / "dome250.toml"
    cell_path.write_text(text)
    out = tmp_path / "out"
    run = fiberpost("plan", str(cell_path), "-o", str(out), "--step", "10", "--quiet")
    assert run.returncode == 0, run.stderr
    report = json.loads((out / "report.json").read_text())
    trajectory, search = report["trajectory"], report["search"]
    assert trajectory["method"].endswith("_clear") and trajectory["check"] == "passed"
    assert trajectory["clearance_min_mm"] >= 10.0 and trajectory["time_s"] < 3.0
    assert search["dp"] > 9.0 and any(k.endswith("_clear") for k in search)
