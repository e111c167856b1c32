"""Several redundant axes (issue 26): the grid search against an independent shortest path, the task reached
with every axis, the cell's [track] and [[positioner.axes]] read and refused.

The explicit product graph: a source joined to every admissible node of the first layer (cost 0), every
admissible node of layer i to every one of layer i + 1 by eq. (12) over every axis (robot joints and redundant
axes, turn variants as nodes of their own), the last layer to a sink; SciPy's Dijkstra finds its shortest
path. It shares nothing with fp_solve_grid but the nodes' IK.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.check import reached_frames
from fiberpost.errors import CellError
from fiberpost.planning.gridsearch import build_grid_graph, solve_grid_posture
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task
from fiberpost.trajectory import read_trajectory_csv

TOL_S = 1e-9


def _dijkstra(graph, posture: int) -> float | None:
    """The shortest path through the explicit layered graph of one posture (None: no path)."""
    nodes = []
    for i in range(graph.frames):
        k, var = np.nonzero(graph.node_mask(posture)[i])
        nodes.append(graph.node_values(posture, np.full(len(k), i), k, var))
    if any(len(x) == 0 for x in nodes):
        return None
    offsets = np.cumsum([0] + [len(x) for x in nodes])
    source, sink = offsets[-1], offsets[-1] + 1
    rows, cols, weights = [np.full(len(nodes[0]), source)], [np.arange(len(nodes[0]))], [np.zeros(len(nodes[0]))]
    for i in range(graph.frames - 1):
        a, b = nodes[i], nodes[i + 1]
        cost = np.max(np.abs(b[None, :, :] - a[:, None, :]) / graph.velocity, axis=-1)
        ia, ib = np.meshgrid(np.arange(len(a)), np.arange(len(b)), indexing="ij")
        rows.append(offsets[i] + ia.ravel())
        cols.append(offsets[i + 1] + ib.ravel())
        weights.append(cost.ravel() + 1e-300)          # an explicit zero would be no edge for csr_matrix
    last = np.arange(len(nodes[-1]))
    rows.append(offsets[-2] + last)
    cols.append(np.full(len(last), sink))
    weights.append(np.full(len(last), 1e-300))
    matrix = csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(sink + 1, sink + 1))
    distance = float(dijkstra(matrix, indices=source)[sink])
    return None if not math.isfinite(distance) else distance


def _two_axis_planar_cell(tmp_path: Path) -> Path:
    """The planar arm with a positioner of two parallel axes (E1 at the base, E2 200 mm out along its arm),
    both about Z so the course stays in the arm's plane."""
    text = (cells_dir() / "planar-2r.toml").read_text()
    text = text.replace('name = "planar-2r"', 'name = "planar-2r-two-axes"')
    text = text.replace('urdf = "planar-2r/', f'urdf = "{cells_dir() / "planar-2r"}/')
    text = text.replace('default_task = "planar-2r/', f'default_task = "{cells_dir() / "planar-2r"}/')
    text = text.replace('axis = "z"\na = 0.0\nd = 0.0\n', textwrap.dedent('''\
        [[positioner.axes]]
        axis = "z"
        [[positioner.axes]]
        axis = "z"
        offset = { xyz = [200, 0, 0], abc = [0, 0, 0] }
        '''))
    text = text.replace('drive = "controller"                    # E1 of the program\n', '')
    text = text.replace("[positioner]\n", '[positioner]\ndrive = "controller"\n')
    text = text.replace("E1 = { min = -180, max = 180, velocity = 60, acceleration = 150 }",
                        "E1 = { min = -180, max = 180, velocity = 60, acceleration = 150 }\n"
                        "E2 = { min = -90, max = 90, velocity = 90, acceleration = 200 }")
    path = tmp_path / "planar-2r-two-axes.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def two_axes(tmp_path_factory) -> Path:
    return _two_axis_planar_cell(tmp_path_factory.mktemp("two-axes"))


def test_a_two_axis_positioner_and_a_track_are_read_in_the_cells_order(two_axes):
    cell = load_cell(two_axes)
    assert cell.axes == ("A1", "A2", "E1", "E2") and cell.multi_axis and cell.track is None
    track = load_cell(cells_dir() / "planar-2r-track.toml")
    assert track.axes == ("A1", "A2", "E1", "T1") and track.linear().tolist() == [False, False, False, True]
    assert track.limits[-1].max == pytest.approx(0.5) and track.limits[-1].acceleration == pytest.approx(2.0)
    np.testing.assert_allclose(track.grid_steps(), [math.radians(0.5), 0.010])


@pytest.mark.parametrize("cell_name, steps", [("planar-2r-track", (10.0, 100.0)), ("two-axes", (20.0, 20.0)),
                                               ("irb2400-tilt-rotate", (20.0, 20.0))])
def test_grid_search_equals_dijkstra_over_the_explicit_product_graph(cell_name, steps, two_axes):
    cell = load_cell(two_axes if cell_name == "two-axes" else cells_dir() / f"{cell_name}.toml")
    task = read_task(cell.default_task, cell)
    if len(task) > 100:        # the tilt-rotate spiral: every 8th frame (40 mm apart), the whole turn
        task = Task(task.name, None, task.frames[::8], task.position_only)
    second = steps[1] / 1000.0 if cell.track is not None else math.radians(steps[1])
    graph = build_grid_graph(cell, task, np.array([math.radians(steps[0]), second]))
    feasible = 0
    for posture in range(graph.postures):
        found = solve_grid_posture(graph, posture)
        expected = _dijkstra(graph, posture)
        if expected is None:
            assert found.time_s is None
            continue
        feasible += 1
        assert found.exact and abs(found.time_s - expected) <= TOL_S, (posture, found.time_s, expected)
        assert found.lower_bound_s == pytest.approx(found.time_s, abs=TOL_S)
        # The path it returns costs what it says (eq. 13 over every axis).
        cost = np.sum(np.max(np.abs(np.diff(found.q, axis=0)) / graph.velocity, axis=-1))
        assert cost == pytest.approx(found.time_s, abs=1e-9)
    assert feasible >= 1


def test_plan_of_the_track_cell_at_the_done_when_grid_is_dijkstras_optimum(tmp_path):
    out = tmp_path / "out"
    run = fiberpost("plan", "planar-2r-track", "-o", str(out), "--step", "10", "--track-step", "100", "--quiet")
    assert run.returncode == 0, run.stderr
    import json

    report = json.loads((out / "report.json").read_text())
    cell = load_cell(cells_dir() / "planar-2r-track.toml")
    graph = build_grid_graph(cell, read_task(cell.default_task, cell), np.array([math.radians(10.0), 0.1]))
    best = min(t for t in (_dijkstra(graph, p) for p in range(graph.postures)) if t is not None)
    assert abs(report["dp"]["time_s"] - best) <= TOL_S
    grid = report["settings"]["grid"]
    assert grid["method"] == "whole grid" and grid["exact"] and grid["axes"]["T1"] == {
        "step": 100.0, "unit": "mm", "samples": 11}
    assert (out / "trajectory.csv").read_text().splitlines()[0] == "t,task_index,A1,A2,E1,T1"


@pytest.mark.parametrize("which", ["track", "two-axes"])
def test_every_task_frame_is_reached_with_the_tracks_offset_and_both_positioner_axes(which, two_axes, tmp_path):
    """Eq. (7): at every task row the robot, carried by the track, reaches the task frame on the part turned
    by every positioner axis (FK of the written trajectory)."""
    cell_path = cells_dir() / "planar-2r-track.toml" if which == "track" else two_axes
    out = tmp_path / "out"
    run = fiberpost("plan", str(cell_path), "-o", str(out), "--step", "10", "--track-step", "100", "--quiet")
    assert run.returncode == 0, run.stderr
    cell = load_cell(cell_path)
    task = read_task(cell.default_task, cell)
    traj = read_trajectory_csv(out / "trajectory.csv", cell.axes)
    rows = traj.task_index >= 0
    reached = reached_frames(cell, traj.q[rows])
    want = task.frames[traj.task_index[rows]]
    # 6 decimals of a degree (or of a mm) in the file: within 0.02 mm of the frame in position.
    assert np.max(np.linalg.norm(reached[:, :3, 3] - want[:, :3, 3], axis=-1)) < 2e-5
    moving = np.ptp(traj.q[:, cell.robot_dof:], axis=0)
    assert np.all(moving > 1e-3), "every redundant axis moves along the course"


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("direction = [1, 0, 0]", "direction = [0, 0, 0]"), "[track] direction: must not be zero"),
    (lambda t: t.replace("T1 = { min = -500", "X1 = { min = -500"), "[limits]: unknown key 'X1'"),
    (lambda t: t.replace("step_mm = 10.0", "step_mm = 2000.0"), "[track] step_mm: 2000 is larger than the T1 range"),
    (lambda t: t.replace("step_mm = 10.0", "step_mm = 10.0\nspeed = 3"), "[track]: unknown key 'speed'"),
    (lambda t: t.replace('drive = "controller"                    # E1 of the program',
                         'drive = "controller"\naxes = [{ axis = "z" }]'), "[positioner] axes: and 'a' are both given"),
    (lambda t: t.replace("T1 = { min = -500, max = 500, velocity = 500,", "T1 = { min = -500, max = 500, velocity = 0,"),
     "[limits.T1] velocity: must be positive"),
])
def test_bad_track_and_positioner_tables_get_one_clear_error(tmp_path, edit, message):
    text = (cells_dir() / "planar-2r-track.toml").read_text()
    text = text.replace('urdf = "planar-2r/', f'urdf = "{cells_dir() / "planar-2r"}/')
    text = text.replace('default_task = "planar-2r/', f'default_task = "{cells_dir() / "planar-2r"}/')
    path = tmp_path / "bad.toml"
    path.write_text(edit(text))
    with pytest.raises(CellError) as caught:
        load_cell(path)
    assert message in str(caught.value) and str(path) in str(caught.value)
