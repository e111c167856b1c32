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
from fiberpost.ply.links import lift_heights, link_bound, plan_link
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
def close_pair(kr210):
    """Two 200 mm courses of a 30-degree helix (11 frames), 10 degrees apart round the mandrel: one link whose
    ends are so close (its bound 0.62 s) that the lifts make most of it."""
    course = mandrel_helix(11, x_mm=(200.0, 400.0), winding_deg=30.0)
    return plan_ply(kr210, Ply("close", None, tuple(turned_courses(course, 2, 10.0))), PlanOptions(), jobs=1)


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


def test_the_lifts_tried_start_at_the_link_lift(kr210):
    # kr210-mandrel gives no link_lift_mm: twice its 10 mm clearance; then approach_mm (100 mm), 3 and 6 times it.
    assert kr210.link_lift == pytest.approx(0.020)
    assert lift_heights(kr210) == pytest.approx((0.020, 0.100, 0.300, 0.600))
    # link_lift_mm = approach_mm: the lifts as before the link lift; none for a cell without an approach.
    assert lift_heights(dataclasses.replace(kr210, link_lift_given=0.100)) == pytest.approx((0.100, 0.300, 0.600))
    assert lift_heights(dataclasses.replace(kr210, approach=0.0)) == (0.0,)


def test_a_link_between_close_short_courses_lifts_the_link_lift_within_1_3_of_its_bound(close_pair, kr210):
    (record,), (link,) = close_pair.summary["links"], close_pair.links
    assert record["lift_mm"] == 20.0 and link.lift == pytest.approx(kr210.link_lift)
    assert record["bound_s"] <= record["time_s"] <= RATIO * record["bound_s"], record
    # check --link: every limit, the TCP on the tool axis (within 0.1 mm) for the first and last 20 mm, the
    # roller clear of the part by 10 mm beyond them and every other pair everywhere.
    result = check_link(link.trajectory, kr210)
    assert result.ok, result.violations
    assert result.clearance[0] >= 0.010


def test_lifting_approach_mm_between_close_short_courses_is_slower_than_1_3_of_the_bound(close_pair, kr210):
    """Why the link lift: the same link lifted approach_mm (100 mm; link_lift_mm = approach_mm, every link
    before issue 26) takes more than 1.3 times its bound, which does not count the lifts."""
    from fiberpost.collision import scene_for

    high = dataclasses.replace(kr210, link_lift_given=kr210.approach)
    q = close_pair.links[0].trajectory.q
    link = plan_link(high, q[0], q[-1], scene_for(high), "1 -> 2")
    assert link.lift == pytest.approx(0.100) and link.bound == pytest.approx(close_pair.links[0].bound, abs=1e-9)
    assert link.duration > RATIO * link.bound > close_pair.links[0].duration


def test_a_shaped_links_first_spline_is_at_rest_and_inside_the_ranges_where_an_end_is_at_a_limit(kr210):
    """fiberpost.ply.fastest starts from the uniform spline nearest the first link, at rest at both ends in
    their values exactly and every control point inside the joint ranges (else a trust region that shrinks
    round it holds no answer): here A5 ends 0.1 degree short of its 125 degree limit, where the plain least
    squares fit's control points stray beyond it."""
    from fiberpost.ply.fastest import _refit, design

    lim = kr210.limit_arrays()
    q_end = np.radians([10.0, -60.0, 60.0, 0.0, 60.0, 0.0, 0.0])
    q_start = q_end.copy()
    q_start[4] = lim["max"][4] - np.radians(0.1)
    t = np.linspace(0.0, 1.0, 9)
    s = (1 - np.cos(np.pi * t)) / 2                                  # at rest at both ends
    first = Trajectory(kr210.axes, t, np.full(len(t), -1), q_end + s[:, None] ** 0.6 * (q_start - q_end))
    segments = 12
    tau = np.linspace(0.0, 1.0, 4 * segments + 1)
    plain = np.linalg.lstsq(design(tau, segments).toarray(), first.spline()(tau), rcond=None)[0]
    assert plain[:, 4].max() > lim["max"][4] + 1e-3                  # 0.12 degree beyond the range here
    c = _refit(first, segments, lim["min"], lim["max"])
    assert np.all(c >= lim["min"] - 1e-12) and np.all(c <= lim["max"] + 1e-12)
    ends = np.array([0.0, 1.0])
    np.testing.assert_allclose(design(ends, segments) @ c, first.q[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(design(ends, segments, 1) @ c, 0.0, atol=1e-12)
