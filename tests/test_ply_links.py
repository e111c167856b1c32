"""Links between the courses of a ply: within 1.3 times their rest-to-rest bound, every axis moving, limits kept."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fiberpost.cellload import load_cell
from fiberpost.check import check_link
from fiberpost.errors import PlanningError
from fiberpost.geometry import rot_z, transform
from fiberpost.planning.planner import PlanOptions
from fiberpost.ply import Ply, mandrel_helix, plan_ply, turned_courses
from fiberpost.ply.links import link_bound, plan_link
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task
from fiberpost.trajectory import Trajectory, trajectory_csv

RATIO = 1.3     # every link within this many times its lower bound (issue 26)


@pytest.fixture(scope="module")
def helix30(kr210):
    """Six courses of a 30-degree helix, 10 degrees apart round the mandrel: a short ply of close courses."""
    ply = Ply("helix30", None, tuple(turned_courses(mandrel_helix(100, winding_deg=30.0), 6, 10.0)))
    return plan_ply(kr210, ply, PlanOptions(), jobs=2)


@pytest.fixture(scope="module")
def track_cell():
    return load_cell(cells_dir() / "planar-2r-track.toml")


@pytest.fixture(scope="module")
def track_ply(track_cell):
    """Three turns of the planar cell's ellipse, 10 degrees apart about the positioner's axis (workpiece Z)."""
    task = read_task(track_cell.default_task)
    courses = [Task(f"ellipse_{k + 1}", None, transform(rot_z(np.radians(10.0 * k)), [0, 0, 0]) @ task.frames,
                    task.position_only) for k in range(3)]
    return plan_ply(track_cell, Ply("ellipses", None, tuple(courses)), PlanOptions(), jobs=2)


def test_every_link_of_a_short_ply_of_close_courses_is_within_1_3_of_its_bound(helix30, kr210):
    links = helix30.summary["links"]
    assert len(links) == 5
    for record, link in zip(links, helix30.links):
        # The bound: the slowest axis from rest to rest over the link's displacement at its limits.
        q = link.trajectory.q
        assert record["bound_s"] == pytest.approx(link_bound(kr210, q[0], q[-1]), abs=1e-6)
        assert record["bound_s"] <= record["time_s"] <= RATIO * record["bound_s"], record
        result = check_link(link.trajectory, kr210)          # limits, lifts along the tool axis, clearance
        assert result.ok, result.violations
        assert result.clearance[0] >= 0.010


def test_links_of_a_multi_axis_cell_move_every_axis_within_their_bound(track_ply, track_cell):
    cell = track_cell
    assert cell.axes == ("A1", "A2", "E1", "T1") and cell.multi_axis
    lim = cell.limit_arrays()
    for record, link in zip(track_ply.summary["links"], track_ply.links):
        traj = link.trajectory
        assert traj.axes == cell.axes
        moved = np.ptp(traj.q, axis=0)
        assert np.all(moved > 1e-3), moved                    # the track and the positioner move too
        assert record["bound_s"] <= record["time_s"] <= RATIO * record["bound_s"], record
        assert check_link(traj, cell).ok
        # Every axis within its own limits (the track's in m/s and m/s^2 inside).
        t = np.linspace(0.0, traj.duration, 2001)
        assert np.all(np.abs(traj.spline()(t, 1)) <= lim["velocity"] * 1.0001)
        assert np.all(np.abs(traj.spline()(t, 2)) <= lim["acceleration"] * 1.0001)
        # The link's CSV gives T1 in mm, the rotary axes in degrees.
        rows = [line.split(",") for line in trajectory_csv(traj).splitlines()]
        assert rows[0] == ["t", "task_index", "A1", "A2", "E1", "T1"]
        last = np.array(rows[-1][2:], dtype=float)
        np.testing.assert_allclose(last, [*np.degrees(traj.q[-1, :3]), traj.q[-1, 3] * 1000.0], atol=1e-5)


def test_a_link_beyond_a_limit_is_refused(helix30, kr210):
    from fiberpost.collision import scene_for

    q_end, q_start = helix30.links[0].trajectory.q[[0, -1]]
    beyond = q_start.copy()
    beyond[4] = kr210.limit_arrays()["max"][4] + np.radians(1.0)         # A5 one degree past its range
    with pytest.raises(PlanningError, match=r"link 1 -> 2: no clear linking move.*joint limits"):
        plan_link(kr210, q_end, beyond, scene_for(kr210), "1 -> 2")
    # A link run faster than planned breaks the limits: check --link says which.
    link = helix30.links[0].trajectory
    fast = Trajectory(link.axes, link.t * 0.9, link.task_index, link.q)
    assert any("acceleration" in v or "velocity" in v for v in check_link(fast, kr210).violations)


def test_a_shaped_link_is_the_clamped_spline_through_its_knots(helix30, kr210):
    """fiberpost.ply.fastest shapes a link as a uniform cubic B-spline in time: its knots on whole
    microseconds are the clamped spline's, at rest at both ends, within every limit (as written, rounded)."""
    from fiberpost.ply.fastest import fastest

    link = helix30.links[0].trajectory
    first = Trajectory(link.axes, link.t * 1.5, link.task_index, link.q)     # the same path, slower
    shaped = fastest(dataclasses.replace(kr210, layup_speed=None), first, kr210.approach, 0.25)
    assert shaped is not None and shaped.duration < first.duration
    assert np.all(np.abs(shaped.t * 1e6 - np.round(shaped.t * 1e6)) < 1e-6)
    np.testing.assert_allclose(shaped.spline()(shaped.t[[0, -1]], 1), 0.0, atol=1e-12)
    np.testing.assert_allclose(shaped.q[[0, -1]], first.q[[0, -1]], atol=1e-8)
    assert check_link(shaped, kr210, collision=False).ok
