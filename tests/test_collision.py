"""Collision clearance (eq. 9) with python-fcl: the reference cells clear, a fixture in the way is caught."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cell import load_cell
from fiberpost.collision import scene_for
from fiberpost.kinematics import forward
from fiberpost.trajectory import read_trajectory_csv

SNAPSHOTS = Path(__file__).parent / "snapshots"


def test_scene_of_the_reference_cell(kr210):
    scene = scene_for(kr210)
    assert [b.name for b in scene.robot] == ["link_1", "link_2", "link_3", "link_5", "head"]
    assert [b.name for b in scene.obstacles] == ["part"] and scene.floor_z == 0.0
    assert scene.clearance == pytest.approx(0.01)


def test_distances_are_those_of_the_geometry(kr210):
    # At A = (0, -90, 90, 0, 0, 0) the arm stands straight: the turret cylinder (r 320 mm) starts 75 mm above
    # the floor, the closest pair.
    scene = scene_for(kr210)
    q = np.radians([[0, -90, 90, 0, 0, 0, 0]])
    distance, pairs = scene.distances(q)
    assert distance[0] == pytest.approx(0.075, abs=1e-6) and pairs[0] == "link_1 / floor"


@pytest.mark.parametrize("cell", ["kr210-mandrel", "irb2400-mandrel"])
def test_reference_trajectories_keep_the_clearance(tmp_path, cell):
    run = fiberpost("plan", cell, "-o", str(tmp_path), "--no-smooth")
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["settings"]["collision_checked"] is True and report["settings"]["clearance_mm"] == 10.0
    assert report["trajectory"]["clearance_min_mm"] >= 10.0


def _fixture_in_the_way(cell_copy, kr210):
    """A 200 mm box where the wrist is halfway along the snapshot course."""
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)
    q = traj.spline()(traj.duration / 2)
    wrist = (kr210.robot_base @ forward(kr210, q[None, :-1]))[0, :3, 3] * 1000
    fixture = (f"\n[[collision.fixtures]]\nname = \"clamp\"\nframe = \"world\"\n"
               f"xyz = [{wrist[0]:.1f}, {wrist[1]:.1f}, {wrist[2]:.1f}]\nsize = [200, 200, 200]\n")
    return cell_copy("kr210-mandrel", {'head = { radius = 80.0, length = 350.0 }\n':
                                       'head = { radius = 80.0, length = 350.0 }\n' + fixture})


def test_check_catches_a_fixture_in_the_way(tmp_path, cell_copy, kr210):
    cell = _fixture_in_the_way(cell_copy, kr210)
    assert "clamp" in [b.name for b in scene_for(load_cell(cell)).obstacles]
    run = fiberpost("check", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell))
    assert run.returncode == 1 and "collision clearance:" in run.stderr and "clamp" in run.stderr
    skip = fiberpost("check", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell), "--no-collision")
    assert skip.returncode == 0, skip.stderr


def test_post_refuses_a_colliding_trajectory(tmp_path, cell_copy, kr210):
    cell = _fixture_in_the_way(cell_copy, kr210)
    run = fiberpost("post", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell),
                    "-o", str(tmp_path / "out"))
    assert run.returncode == 1 and "collision clearance" in run.stderr
    assert not (tmp_path / "out").exists()


def test_fixture_keys_are_checked(cell_copy):
    from fiberpost.errors import CellError
    bad = cell_copy("kr210-mandrel", {'head = { radius = 80.0, length = 350.0 }\n':
                                      'head = { radius = 80.0, length = 350.0 }\n[[collision.fixtures]]\n'
                                      'frame = "moon"\nsize = [1, 1, 1]\n'})
    with pytest.raises(CellError, match=r"\[collision.fixtures\[0\]\] frame: must be \"world\" or \"workpiece\""):
        load_cell(bad)


def test_plan_goes_around_a_fixture_in_the_way(tmp_path, cell_copy, kr210):
    # The clamp sits where the unobstructed plan's wrist passes: the search drops the colliding nodes and the
    # trajectory keeps the clearance; the DP optimum over fewer nodes cannot be faster than the free one.
    free = fiberpost("plan", "kr210-mandrel", "-o", str(tmp_path / "free"), "--no-smooth")
    assert free.returncode == 0, free.stderr
    cell = _fixture_in_the_way(cell_copy, kr210)
    run = fiberpost("plan", str(cell), "-o", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    free_report = json.loads((tmp_path / "free" / "report.json").read_text())
    # (the free cell drops a few nodes too: the head would hit the forearm at large A5)
    assert report["nodes_removed"]["collision"] > free_report["nodes_removed"]["collision"]
    assert report["dp"]["time_s"] >= free_report["dp"]["time_s"] - 1e-9
    assert report["trajectory"]["clearance_min_mm"] >= 10.0
    check = fiberpost("check", str(tmp_path / "out" / "trajectory.csv"), "--cell", str(cell))
    assert check.returncode == 0, check.stderr


def test_plan_refuses_an_unavoidable_collision_and_writes_nothing(tmp_path, cell_copy):
    # A sleeve around the whole part, turning with it: the head can reach no task frame.
    sleeve = ('\n[[collision.fixtures]]\nname = "sleeve"\nframe = "workpiece"\nxyz = [750, 0, 0]\n'
              'size = [1600, 700, 700]\n')
    cell = cell_copy("kr210-mandrel", {'head = { radius = 80.0, length = 350.0 }\n':
                                       'head = { radius = 80.0, length = 350.0 }\n' + sleeve})
    run = fiberpost("plan", str(cell), "-o", str(tmp_path / "out"))
    assert run.returncode == 1 and "collision" in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert not (tmp_path / "out").exists()
    assert fiberpost("plan", str(cell), "-o", str(tmp_path / "out2"), "--no-collision").returncode == 0


def test_lazy_collision_search_finds_the_optimum_of_the_eager_filter(cell_copy, kr210):
    # On a coarse grid every node can be checked up front (the NodeFilter): the lazy search must find the same
    # optimal time over the collision-free nodes, on a path that keeps the clearance at every node.
    import math

    from fiberpost.planning.planner import PlanOptions, plan_dp
    from fiberpost.task import read_task

    task = read_task(kr210.default_task)
    coarse = PlanOptions(step=math.radians(5.0), collision=False)
    free = plan_dp(kr210, task, coarse)
    q = free.best.q[len(task) // 2]
    wrist = (kr210.robot_base @ forward(kr210, q[None, :-1]))[0, :3, 3] * 1000
    fixture = (f"\n[[collision.fixtures]]\nname = \"clamp\"\nframe = \"world\"\n"
               f"xyz = [{wrist[0]:.1f}, {wrist[1]:.1f}, {wrist[2]:.1f}]\nsize = [200, 200, 200]\n")
    cell = load_cell(cell_copy("kr210-mandrel", {'head = { radius = 80.0, length = 350.0 }\n':
                                                 'head = { radius = 80.0, length = 350.0 }\n' + fixture}))
    scene = scene_for(cell)
    lazy = plan_dp(cell, task, PlanOptions(step=coarse.step))
    eager = plan_dp(cell, task, coarse,
                    node_filter=lambda q, q_p: scene.distances(np.column_stack([q, q_p]))[0] >= scene.clearance)
    assert free.best.time_s < lazy.best.time_s - 1e-3          # the clamp is in the way of the free optimum
    assert lazy.best.time_s == pytest.approx(eager.best.time_s, abs=1e-9)
    assert scene.distances(lazy.best.q)[0].min() >= scene.clearance
    assert 0 < np.sum(lazy.graph.cause == 4) < np.sum(eager.graph.cause == 4)


def test_clearance_option_overrides_the_cell(tmp_path):
    # The snapshot trajectory's closest pair is link_3 / head (self-collision) at 67.4 mm: clear at 60 mm,
    # not at 70 mm.
    snapshot = str(SNAPSHOTS / "kr210-mandrel-trajectory.csv")
    assert fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", "60").returncode == 0
    tight = fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", "70")
    assert tight.returncode == 1 and "link_3 / head 67.4 mm apart" in tight.stderr and "below 70 mm" in tight.stderr
    for bad in ("-1", "nan"):
        run = fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", bad)
        assert run.returncode == 2 and "--clearance" in run.stderr and "non-negative" in run.stderr
