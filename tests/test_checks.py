"""The safety net, branch by branch: for every violation `check` can report, one broken input that it catches,
and the unbroken input that passes; the configuration values the CAN stream writes, each against its figure.

These are what stands between a bug and a robot, so each test breaks one thing by a small, stated amount and
asserts the violation that names it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from fiberpost.cell import AxisLimit
from fiberpost.check import check_trajectory, reached_frames
from fiberpost.geometry import rot_z
from fiberpost.planning.path import solve_path
from fiberpost.post.base import posture_of
from fiberpost.task import Task
from fiberpost.trajectory import Trajectory, read_trajectory_csv

SNAPSHOTS = Path(__file__).parent / "snapshots"


@pytest.fixture(scope="module")
def snapshot(kr210):
    """The planned kr210 trajectory of the bundled helix: it passes every check."""
    return read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)


def _relaxed(cell):
    """The cell with velocity and acceleration limits out of reach and no lay-up speed: only ranges, the task
    and the course are checked."""
    return dataclasses.replace(_scaled_limits(cell, 1e3, 1e3), layup_speed=None)


def _scaled_limits(cell, velocity: float = 1.0, acceleration: float = 1.0, axis: int | None = None):
    """The cell with its velocity and acceleration limits scaled (every axis, or one)."""
    limits = tuple(dataclasses.replace(lim, velocity=lim.velocity * (velocity if axis in (None, j) else 1.0),
                                       acceleration=lim.acceleration * (acceleration if axis in (None, j) else 1.0))
                   for j, lim in enumerate(cell.limits))
    return dataclasses.replace(cell, limits=limits)


def _shifted(traj: Trajectory, axis: int, by: float) -> Trajectory:
    q = traj.q.copy()
    q[:, axis] += by
    return Trajectory(traj.axes, traj.t, traj.task_index, q)


def test_the_snapshot_passes_every_check(kr210, helix, snapshot):
    result = check_trajectory(snapshot, kr210, helix)
    assert result.ok, result.violations
    assert result.task_error[0] < 1e-5 and result.task_error[1] < math.radians(0.01)
    assert 0.0 < result.path_deviation_max < kr210.path_tolerance
    assert max(result.velocity_ratio.values()) <= 1.0 and max(result.acceleration_ratio.values()) <= 1.0


def test_axes_of_another_cell(kr210, snapshot):
    other = Trajectory(("B1",) + snapshot.axes[1:], snapshot.t, snapshot.task_index, snapshot.q)
    assert check_trajectory(other, kr210, None, collision=False).violations == (
        "axes B1,A2,A3,A4,A5,A6,E1 do not match the cell's A1,A2,A3,A4,A5,A6,E1",)


@pytest.mark.parametrize("side", ["max", "min"])
def test_a_joint_range_left_by_a_thousandth_of_a_degree(kr210, snapshot, side):
    free = dataclasses.replace(kr210, layup_speed=None)
    j = 1                                                          # A2: -140..-5 deg
    lim = kr210.limits[j]
    edge = snapshot.q[:, j].max() if side == "max" else snapshot.q[:, j].min()
    bound = lim.max if side == "max" else lim.min
    inside = _shifted(snapshot, j, bound - edge - math.copysign(math.radians(1e-4), bound - edge))
    assert check_trajectory(inside, free, None, collision=False).ok
    outside = _shifted(snapshot, j, bound - edge + math.copysign(math.radians(1e-3), bound - edge))
    result = check_trajectory(outside, free, None, collision=False)
    assert result.violations == ({"max": "A2 range: -4.9990 deg > max -5.0000 near t = 3.121 s",
                                  "min": "A2 range: -140.0010 deg < min -140.0000 near t = 0.000 s"}[side],)


def test_a_range_left_only_between_knots_is_caught_by_the_segment_extrema(planar):
    # Two knots 0.5 ms apart near A1's max: the clamped spline bulges above them where no 1 ms sample falls.
    top = planar.limits[0].max
    t = np.array([0.0, 0.2, 0.2005, 0.4])
    q = np.zeros((4, 3))
    q[:, 0] = [top - 0.3, top - 1e-7, top - 1e-7, top - 0.3]
    q[:, 1] = 1.0
    traj = Trajectory(planar.axes, t, np.full(4, -1), q)
    assert np.max(traj.sample(0.001)[1][:, 0]) <= top + 1e-9      # no sample sees it ...
    free = _scaled_limits(planar, 1e6, 1e6)
    assert check_trajectory(traj, free, None, collision=False).violations == (     # ... the extrema do
        "A1 range: 170.0001 deg > max 170.0000 near t = 0.200 s",)


@pytest.mark.parametrize("kind", ["velocity", "acceleration"])
def test_a_velocity_or_an_acceleration_above_its_limit(kr210, snapshot, kind):
    ratios = check_trajectory(snapshot, kr210, None, collision=False)
    worst = max(getattr(ratios, f"{kind}_ratio"), key=getattr(ratios, f"{kind}_ratio").get)
    j = kr210.axes.index(worst)
    peak = getattr(ratios, f"{kind}_ratio")[worst]
    # The axis's limit lowered to 99.5 % of its peak, the other quantity's raised out of reach.
    tight = _scaled_limits(dataclasses.replace(kr210, layup_speed=None),
                           **{kind: 0.995 * peak, ("acceleration" if kind == "velocity" else "velocity"): 1e3},
                           axis=j)
    result = check_trajectory(snapshot, tight, None, collision=False)
    assert result.violations == ({
        "velocity": "E1 velocity: 84.503 deg/s > limit 84.080 at t = 1.662 s (7 segments between 1.556 and 1.756 s)",
        "acceleration": "A2 acceleration: 72.034 deg/s^2 > limit 71.673 at t = 3.282 s"}[kind],)
    assert check_trajectory(snapshot, tight, None, tolerance=0.006, collision=False).ok    # within 0.6 % widened


def test_the_tcp_speed_above_the_layup_speed(kr210, snapshot):
    speed = check_trajectory(snapshot, kr210, None, collision=False).tcp_speed_max
    slow = dataclasses.replace(kr210, layup_speed=0.995 * speed)
    result = check_trajectory(snapshot, slow, None, collision=False)
    assert result.violations == ("TCP speed: 499.49 mm/s > lay-up speed 496.99 mm/s at t = 2.562 s",)


@pytest.mark.parametrize("change, expected", [
    (lambda i: np.where(i == 99, 100, i), "task_index 100 is beyond the task's 100 frames"),
    (lambda i: np.where(i == 0, 5, i), "the first knot, a task row, must stand at task frame 0 (task_index 5)"),
    (lambda i: np.where(i == 99, 98, i), "the last knot, a task row, must stand at task frame 99 (task_index 98)"),
    (lambda i: np.where(i == 40, 60, np.where(i == 60, 40, i)),
     "task rows must name the frames in increasing order: knot 41 names frame 41 after frame 60"),
    (lambda i: np.where(i == 40, 39, i),
     "task rows must name the frames in increasing order: knot 40 names frame 39 after frame 39"),
])
def test_task_rows_that_do_not_stand_in_order_from_first_to_last(kr210, helix, snapshot, change, expected):
    broken = Trajectory(snapshot.axes, snapshot.t, change(snapshot.task_index), snapshot.q)
    result = check_trajectory(broken, kr210, helix, collision=False)
    assert result.violations == (expected,)


def test_a_task_row_off_its_frame_in_position(kr210, helix, snapshot):
    # A1 by 0.002 deg at knot 50 moves the tool point by about 0.06 mm: more than 0.01 mm.
    q = snapshot.q.copy()
    q[50, 0] += math.radians(0.002)
    result = check_trajectory(Trajectory(snapshot.axes, snapshot.t, snapshot.task_index, q), _relaxed(kr210), helix,
                              collision=False)
    assert result.violations == ("task rows off their frames in position by more than 0.01 mm: 1 row(s), first frame "
                                 "50 by 0.0611 mm",)


def test_a_task_row_off_its_frame_in_orientation_only(kr210, helix, snapshot):
    # A6 turns the head about the flange axis, on which the tool point lies: 0.02 deg of orientation, no position.
    q = snapshot.q.copy()
    q[50, 5] += math.radians(0.02)
    result = check_trajectory(Trajectory(snapshot.axes, snapshot.t, snapshot.task_index, q), _relaxed(kr210), helix,
                              collision=False)
    assert result.violations == ("task rows off their frames in orientation by more than 0.01 deg: 1 row(s), first "
                                 "frame 50 by 0.0200 deg",)


def _between(cell, traj: Trajectory, k: int, fractions) -> np.ndarray:
    """Frames (task frames, workpiece) the trajectory reaches between knots k and k + 1."""
    t = traj.t[k] + np.asarray(fractions) * (traj.t[k + 1] - traj.t[k])
    return reached_frames(cell, traj.spline()(t))


def _with_frames(task: Task, traj: Trajectory, after: int, frames: np.ndarray) -> tuple[Task, Trajectory]:
    """The task with frames inserted after frame ``after``, and the trajectory's task rows renumbered."""
    new = Task(task.name, None, np.concatenate([task.frames[:after + 1], frames, task.frames[after + 1:]]),
               task.position_only)
    index = np.where(traj.task_index > after, traj.task_index + len(frames), traj.task_index)
    return new, Trajectory(traj.axes, traj.t, index, traj.q)


def test_frames_on_the_path_between_knots_pass(kr210, helix, snapshot):
    task, traj = _with_frames(helix, snapshot, 50, _between(kr210, snapshot, 50, [0.3, 0.7]))
    assert check_trajectory(traj, kr210, task, collision=False).ok


def test_a_frame_the_path_passes_turned_by_0_2_degree(kr210, helix, snapshot):
    frames = _between(kr210, snapshot, 50, [0.5])
    frames[0, :3, :3] = frames[0, :3, :3] @ rot_z(math.radians(0.2))
    task, traj = _with_frames(helix, snapshot, 50, frames)
    result = check_trajectory(traj, kr210, task, collision=False)
    assert result.violations == ("task frame orientation: 1 frame(s) with the head more than 0.1000 deg off at the "
                                 "nearest point, worst frame 51 by 0.2000 deg",)


def test_two_frames_the_path_passes_in_the_wrong_order(kr210, helix, snapshot):
    task, traj = _with_frames(helix, snapshot, 50, _between(kr210, snapshot, 50, [0.7, 0.3]))
    result = check_trajectory(traj, kr210, task, collision=False)
    assert result.violations == ("task frames passed out of order: frame 52 at t = 1.6500 s before frame 51 at "
                                 "t = 1.6614 s (1 such pair(s))",)


def test_a_frame_the_path_misses_by_half_a_millimetre(kr210, helix, snapshot):
    frames = _between(kr210, snapshot, 50, [0.5])
    frames[0, :3, 3] += 0.0005 * frames[0, :3, 1]                   # beside the path, across the course
    task, traj = _with_frames(helix, snapshot, 50, frames)
    result = check_trajectory(traj, kr210, task, collision=False)
    assert result.violations == (
        "task frames off the TCP path: 1 frame(s) farther than the path tolerance 0.1000 mm, worst frame 51 by "
        "0.5000 mm (nearest at t = 1.656 s)",
        "path deviation: 0.4879 mm > path tolerance 0.1000 mm at t = 1.656 s (course segment 51)")


def test_the_path_bulging_off_the_course_between_its_frames(kr210, helix, snapshot):
    # A knot between the rows of frames 50 and 51, 0.3 mm beside the path: the rows stand at their frames.
    k = int(np.flatnonzero(snapshot.task_index == 50)[0])
    t_mid = (snapshot.t[k] + snapshot.t[k + 1]) / 2
    q_mid = snapshot.spline()(t_mid)
    target = reached_frames(kr210, q_mid[None])
    target[0, :3, 3] += 0.0003 * target[0, :3, 1]
    q_mid = solve_path(kr210, target, q_mid[-1:], posture_of(kr210, q_mid), q_mid[None, :-1]).q[0]
    bulged = Trajectory(snapshot.axes, np.insert(snapshot.t, k + 1, t_mid), np.insert(snapshot.task_index, k + 1, -1),
                        np.insert(snapshot.q, k + 1, q_mid, axis=0))
    result = check_trajectory(bulged, _relaxed(kr210), helix, collision=False)
    assert result.violations == (
        "path deviation: 0.3043 mm > path tolerance 0.1000 mm at t = 1.656 s (course segment 50)",)


def test_a_segment_faster_than_its_cam_feed(kr210, helix, snapshot):
    speed = check_trajectory(snapshot, kr210, helix, collision=False).tcp_speed_max
    feed = np.full(len(helix) - 1, np.inf)
    feed[60:70] = 0.99 * speed * 0.5                                # half the speed the path runs there, about
    result = check_trajectory(snapshot, kr210, dataclasses.replace(helix, feed=feed), collision=False)
    assert result.violations == (
        "TCP speed: 499.48 mm/s > CAM feed 247.25 mm/s of course segment 63 at t = 2.028 s",)


def test_tolerance_widens_the_limits_and_not_the_rows(kr210, helix, snapshot):
    q = snapshot.q.copy()
    q[50, 0] += math.radians(0.002)
    shifted = Trajectory(snapshot.axes, snapshot.t, snapshot.task_index, q)
    assert check_trajectory(shifted, kr210, helix, tolerance=10.0, collision=False).violations == (
        "task rows off their frames in position by more than 0.01 mm: 1 row(s), first frame 50 by 0.0611 mm",)
    tight = dataclasses.replace(kr210, path_tolerance=0.5 * check_trajectory(snapshot, kr210, helix,
                                                                             collision=False).path_deviation_max)
    assert check_trajectory(snapshot, tight, helix, collision=False).violations == (
        "path deviation: 0.0587 mm > path tolerance 0.0294 mm at t = 0.103 s (course segment 0)",)
    assert check_trajectory(snapshot, tight, helix, tolerance=1.01, collision=False).ok


def test_ratios_are_the_peaks_over_the_limits(planar):
    # E1 alone, at a constant acceleration: q = a t^2 / 2 as a clamped spline of one segment is a cubic; its
    # peaks are computed by hand here.
    t = np.array([0.0, 1.0])
    q = np.zeros((2, 3))
    q[:, 0], q[:, 1] = 0.3, 1.0
    q[1, 2] = 0.2
    traj = Trajectory(planar.axes, t, np.full(2, -1), q)
    result = check_trajectory(traj, planar, None, collision=False)
    # The clamped cubic from rest to rest: q = 0.2 (3 u^2 - 2 u^3); peak velocity 0.3 rad/s at u = 0.5,
    # peak acceleration 1.2 rad/s^2 at the ends.
    assert result.velocity_ratio["E1"] == pytest.approx(0.3 / planar.limits[2].velocity, rel=1e-9)
    assert result.acceleration_ratio["E1"] == pytest.approx(1.2 / planar.limits[2].acceleration, rel=1e-9)
    assert result.velocity_ratio["A1"] == 0.0 and result.acceleration_ratio["A2"] == 0.0


def test_limits_are_read_per_axis(kr210):
    assert all(isinstance(lim, AxisLimit) for lim in kr210.limits) and kr210.axes[-1] == "E1"


@pytest.mark.parametrize("replace, kind", [
    ({"shoulder_margin_mm = 50.0": "shoulder_margin_mm = 1500.0"}, "shoulder"),
    ({"singularity_margin_deg = 5.0": "singularity_margin_deg = 60.0"}, "elbow"),
])
def test_the_elbow_and_shoulder_filters_fire_on_a_cell_made_for_them(cell_copy, helix, replace, kind):
    """The bundled cells' courses stay far from the elbow and shoulder singularities: with the margins widened,
    the filters drop nodes, name their kind, and keep the nodes outside the margin."""
    from fiberpost.cellload import load_cell
    from fiberpost.kinematics import flange_targets, inverse, singularity_distances
    from fiberpost.planning.graph import SINGULAR, build_graph, singularity_kinds

    cell = load_cell(cell_copy("kr210-mandrel", replace))
    graph = build_graph(cell, helix, math.radians(5.0))
    code = singularity_kinds(cell).index(kind)
    dropped = (graph.cause == SINGULAR) & (graph.singularity == code)
    assert dropped.sum() > 100
    # Every node it dropped lies inside its margin, every node it kept outside: recomputed here.
    targets = flange_targets(cell, helix.frames, graph.q_p)
    distance = np.broadcast_to(singularity_distances(cell, inverse(cell, targets), targets[:, :, None])[kind],
                               graph.cause.shape)
    bound = cell.shoulder_margin if kind == "shoulder" else cell.singularity_margin
    assert np.all(distance[dropped] < bound)
    kept = graph.cause == 0
    assert np.all(distance[kept] >= bound)


def test_a_trajectory_of_another_cell_gets_no_figures(kr210, snapshot):
    other = Trajectory(("B1",) + snapshot.axes[1:], snapshot.t, snapshot.task_index, snapshot.q)
    result = check_trajectory(other, kr210, None)
    assert not result.ok and result.velocity_ratio == {} and result.acceleration_ratio == {}
    assert (result.tcp_speed_max, result.path_deviation_max, result.task_error, result.clearance) == (
        None, None, None, None)


def test_figures_of_a_check_without_a_task_or_a_scene(planar):
    t = np.array([0.0, 1.0])
    q = np.zeros((2, 3))
    q[:, 1], q[1, 2] = 1.0, 0.2
    result = check_trajectory(Trajectory(planar.axes, t, np.full(2, -1), q), planar, None)
    assert result.ok and result.tcp_speed_max is None and result.path_deviation_max is None
    assert result.task_error is None and result.clearance is None      # the planar cell has no collision scene


def test_a_fixture_where_the_head_passes_is_caught_between_knots(kr210, helix, snapshot):
    from fiberpost.collision import scene_for
    from fiberpost.kinematics import forward

    clear = check_trajectory(snapshot, kr210, helix)
    assert clear.ok and clear.clearance[0] > kr210.collision["clearance_mm"] / 1000.0
    # A 40 mm ball on the flange axis 150 mm behind the head, where it is 40 % along segment 50 (no knot there).
    k = 50
    t = snapshot.t[k] + 0.4 * (snapshot.t[k + 1] - snapshot.t[k])
    flange = (kr210.robot_base @ forward(kr210, snapshot.spline()(t)[None, :-1]))[0]
    centre = flange @ np.array([0.0, 0.0, -0.15, 1.0])
    ball = {"name": "ball", "frame": "world", "shape": "sphere", "radius": 40.0,
            "xyz": (centre[:3] * 1000).tolist(), "abc": [0.0, 0.0, 0.0]}
    cell = dataclasses.replace(kr210, collision={**kr210.collision, "fixtures": [ball]})
    assert "ball" in [b.name for b in scene_for(cell).obstacles]
    result = check_trajectory(snapshot, cell, helix)
    assert result.violations == ("collision clearance: link_5 / ball in contact at t = 1.210 s, below 10 mm "
                                 "(476 samples between 1.178 and 2.128 s)",)
    assert result.clearance[1].endswith("/ ball") and result.clearance[0] < 0.01
    low, high = (float(v) for v in result.violations[0].split("samples between ")[1].rstrip(" s)").split(" and "))
    assert low <= t <= high                                    # the colliding samples span where the ball is
    assert check_trajectory(snapshot, cell, helix, collision=False).ok


# The checks' own arithmetic, against brute force and hand figures.

def _random_trajectory(seed: int, knots: int = 7) -> Trajectory:
    """A clamped spline of random knots on the planar cell's three axes, starting at a random time."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.concatenate([[rng.uniform(0.5, 2.0)], rng.uniform(0.05, 1.0, knots - 1)]))
    return Trajectory(("A1", "A2", "E1"), t, np.full(knots, -1), rng.uniform(-2.0, 2.0, (knots, 3)))


@pytest.mark.parametrize("seed", range(6))
def test_segment_extrema_are_the_cubics_own(seed):
    """Per segment and axis, the max, min and the time of the largest magnitude of position, velocity and
    acceleration, against 20,001 samples of the segment (to 1e-6 of the value, 1e-3 of the segment's time)."""
    from fiberpost.check import segment_extrema

    traj = _random_trajectory(seed)
    ext = segment_extrema(traj)
    spline = traj.spline()
    for k in range(traj.knots - 1):
        t = np.linspace(traj.t[k], traj.t[k + 1], 20001)
        h = traj.t[k + 1] - traj.t[k]
        for order, kind in enumerate(("position", "velocity", "acceleration")):
            values = spline(t, order)
            hi, lo, t_worst = (e[k] for e in ext[kind])
            scale = np.abs(values).max()
            assert np.allclose(hi, values.max(axis=0), atol=1e-6 * scale, rtol=0), (kind, k)
            assert np.allclose(lo, values.min(axis=0), atol=1e-6 * scale, rtol=0), (kind, k)
            assert np.allclose(t_worst, t[np.argmax(np.abs(values), axis=0)], atol=1e-3 * h, rtol=0), (kind, k)


def test_segment_extrema_of_a_cubic_whose_leading_coefficient_is_one():
    """From rest at 1 rad to rest at 0.5 rad in 1 s: q = 1 - 0.5 (3 u^2 - 2 u^3) = u^3 - 1.5 u^2 + 1; the
    velocity 3 u^2 - 3 u is most negative (-0.75 rad/s) at u = 0.5."""
    from fiberpost.check import segment_extrema

    traj = Trajectory(("A1", "A2", "E1"), np.array([0.0, 1.0]), np.full(2, -1),
                      np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    assert traj.spline().c[0, 0, 0] == 1.0
    hi, lo, t_worst = segment_extrema(traj)["velocity"]
    assert (hi[0, 0], lo[0, 0], t_worst[0, 0]) == (0.0, -0.75, 0.5)
    hi, lo, t_worst = segment_extrema(traj)["position"]
    assert (hi[0, 0], lo[0, 0], t_worst[0, 0]) == (1.0, 0.5, 0.0)


class _Pieces(Trajectory):
    """A trajectory whose motion is given piece by piece (coefficients c0..c3 of tau^3..1 per segment, on
    A1; A2 and E1 still), for pieces a clamped spline through knots cannot make exactly."""

    coefficients: tuple = ()

    def spline(self):
        from scipy.interpolate import PPoly

        c = np.zeros((4, len(self.t) - 1, 3))
        c[:, :, 0] = np.array(self.coefficients).T
        return PPoly(c, self.t)


def _pieces(t, coefficients) -> Trajectory:
    traj = _Pieces(("A1", "A2", "E1"), np.asarray(t, dtype=float), np.full(len(t), -1), np.zeros((len(t), 3)))
    object.__setattr__(traj, "coefficients", tuple(coefficients))
    return traj


def test_segment_extrema_of_pieces_a_spline_does_not_make():
    """A parabola (no cubic term): (tau - 0.25)^2 on [0, 1] has its minimum 0 at 0.25. Cubics whose velocity
    3 c0 tau^2 + ... has a leading coefficient of exactly 1 (c0 = 1/3): on [0, 3], (tau - 0.5)(tau - 2) for a
    velocity has its minimum -1/3 at tau = 2 (the larger root); on [0, 2], (tau - 1)(tau - 2) has its maximum
    5/6 at tau = 1 (the smaller root)."""
    from fiberpost.check import segment_extrema

    hi, lo, t_worst = segment_extrema(_pieces([0.0, 1.0], [(0.0, 1.0, -0.5, 0.0625)]))["position"]
    assert (hi[0, 0], lo[0, 0], t_worst[0, 0]) == (0.5625, 0.0, 1.0)
    third = 1.0 / 3.0
    assert 3 * third == 1.0
    hi, lo, t_worst = segment_extrema(_pieces([0.0, 3.0, 5.0], [(third, -1.25, 1.0, 0.0),
                                                                (third, -1.5, 2.0, 0.0)]))["position"]
    assert lo[0, 0] == pytest.approx(-1.0 / 3.0, abs=1e-12) and t_worst[0, 0] == pytest.approx(3.0, abs=1e-12)
    assert hi[0, 0] == pytest.approx(0.75, abs=1e-12)
    assert hi[1, 0] == pytest.approx(5.0 / 6.0, abs=1e-12) and t_worst[1, 0] == pytest.approx(4.0, abs=1e-12)
    assert lo[1, 0] == 0.0


def test_reached_points_are_the_origins_of_the_reached_frames(planar):
    from fiberpost.check import reached_points

    cell = planar
    assert np.abs(cell.robot_base[:3, 3]).max() > 0.1          # the robot stands away from the world's origin
    lim = cell.limit_arrays()
    q = np.random.default_rng(7).uniform(lim["min"], lim["max"], (20, len(cell.axes)))
    assert np.allclose(reached_points(cell, q), reached_frames(cell, q)[:, :3, 3], atol=1e-12, rtol=0)


def test_frame_errors_of_planar_and_spatial_tasks():
    from fiberpost.check import frame_errors
    from fiberpost.geometry import rot_x

    want = np.tile(np.eye(4), (3, 1, 1))
    reached = want.copy()
    reached[:, :3, 3] = [[0.003, 0.004, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]]     # 5 mm in plane; 0.5 m off it
    reached[2, :3, :3] = rot_x(math.pi)                      # turned half a turn
    planar = Task("planar", None, want, position_only=True)
    spatial = Task("spatial", None, want, position_only=False)
    pos, ang = frame_errors(planar, reached, want)
    assert np.allclose(pos, [0.005, 0.0, 0.0], atol=1e-15) and np.all(ang == 0.0)
    pos, ang = frame_errors(spatial, reached, want)
    assert np.allclose(pos, [0.005, 0.5, 0.0], atol=1e-15)
    assert np.allclose(ang, [0.0, 0.0, math.pi], atol=1e-7) and not np.isnan(ang).any()
    # Rounding can put the cosine of half a turn just below -1: still half a turn, not NaN.
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    half = 2 * np.outer(axis, axis) - np.eye(3)              # the rotation by pi about axis
    turned = want[:1].copy()
    turned[0, :3, :3] = half
    assert frame_errors(spatial, turned, want[:1])[1][0] == pytest.approx(math.pi, abs=1e-7)


def test_the_check_results_are_frozen_and_their_types_resolve():
    import typing

    from fiberpost.check import CheckResult, Passing

    result = CheckResult((), {}, {})
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.violations = ("x",)
    for cls in (CheckResult, Passing):
        assert typing.get_type_hints(cls)


def test_the_checks_memory_estimate(planar, monkeypatch):
    """3 kB per dense sample (1 ms) and 1 kB per knot, asked of the memory budget before sampling."""
    from fiberpost import memory

    asked = []
    real = memory.require
    monkeypatch.setattr(memory, "require", lambda need, what: (asked.append((need, what)), real(need, what)))
    t = np.array([0.0, 0.5, 2.0])
    q = np.zeros((3, 3))
    q[:, 1] = 1.0
    check_trajectory(Trajectory(planar.axes, t, np.full(3, -1), q), planar, None, collision=False)
    assert asked[0] == (pytest.approx(2.0 / 0.001 * 3000 + 3 * 1000.0, rel=1e-12),
                        "checking 2 s of trajectory every 1 ms")


def _planar_run(planar, t, a1, e1=None) -> Trajectory:
    """A trajectory of the planar cell: A1 (and E1) through the given values (deg), A2 held at 30 deg."""
    n = len(t)
    q = np.zeros((n, 3))
    q[:, 0], q[:, 1] = np.radians(a1), np.radians(30.0)
    if e1 is not None:
        q[:, 2] = np.radians(e1)
    return Trajectory(planar.axes, np.asarray(t, dtype=float), np.full(n, -1), q)


def test_every_violation_of_a_run_that_breaks_range_velocity_and_acceleration(planar):
    """A1 through 0, 100, 171, 100 deg a second apart: above its range (at the segment from 1 s), its velocity
    and its acceleration, each with the segments where it is broken."""
    run = _planar_run(planar, [0, 1, 2, 3], [0, 100, 171, 100])
    assert check_trajectory(run, planar, None, collision=False).violations == (
        "A1 range: 173.0926 deg > max 170.0000 near t = 1.000 s",
        "A1 velocity: 140.476 deg/s > limit 90.000 at t = 0.861 s (3 segments between 0.000 and 3.000 s)",
        "A1 acceleration: 357.600 deg/s^2 > limit 300.000 at t = 3.000 s (2 segments between 0.000 and 3.000 s)")
    low = _planar_run(planar, [0, 1, 2, 3], [0, -100, -100, -172])
    assert check_trajectory(low, planar, None, collision=False).violations == (
        "A1 range: -172.0000 deg < min -170.0000 near t = 2.000 s",
        "A1 velocity: 136.268 deg/s > limit 90.000 at t = 0.581 s (2 segments between 0.000 and 3.000 s)",
        "A1 acceleration: 468.800 deg/s^2 > limit 300.000 at t = 0.000 s (3 segments between 0.000 and 3.000 s)")
    one = _planar_run(planar, [0, 1, 2, 3], [0, 0, 100, 100])             # one segment too fast
    assert check_trajectory(one, planar, None, collision=False).violations == (
        "A1 velocity: 120.000 deg/s > limit 90.000 at t = 1.500 s",)
    assert check_trajectory(one, planar, None, tolerance=0.25, collision=False).violations == (
        "A1 velocity: 120.000 deg/s > limit 112.500 at t = 1.500 s",)
    assert check_trajectory(one, planar, None, tolerance=0.34, collision=False).ok


@pytest.mark.parametrize("side", ["max", "min"])
def test_a_range_is_left_only_beyond_its_slack(planar, side):
    """A knot 1e-9 rad beyond a bound (the float slack of the range check) passes; 1.5e-9 rad does not."""
    from fiberpost.check import _RANGE_SLACK

    free = _scaled_limits(planar, 1e6, 1e6)
    lim = planar.limits[0]
    sign = 1.0 if side == "max" else -1.0
    bound = lim.max if side == "max" else lim.min
    for beyond, ok in ((_RANGE_SLACK, True), (1.5 * _RANGE_SLACK, False)):
        q = np.zeros((2, 3))
        q[:, 1] = 0.5
        q[:, 0] = [bound + sign * beyond, bound - sign * 0.5]
        traj = Trajectory(planar.axes, np.array([0.0, 1.0]), np.full(2, -1), q)
        assert check_trajectory(traj, free, None, collision=False).ok == ok, beyond
    assert _RANGE_SLACK == 1e-9


def test_a_velocity_and_an_acceleration_exactly_at_their_limits_pass(planar):
    """E1 from rest to rest through 1 rad in 1 s: the cubic 3 u^2 - 2 u^3 peaks at 1.5 rad/s (u = 0.5) and
    6 rad/s^2 (the ends), exactly; limits of exactly that pass, a hair less do not."""
    run = Trajectory(planar.axes, np.array([0.0, 1.0]), np.full(2, -1), np.array([[0.0, 0.5, 0.0], [0.0, 0.5, 1.0]]))

    def with_e1(velocity, acceleration):
        return dataclasses.replace(planar, limits=planar.limits[:2] + (dataclasses.replace(
            planar.limits[2], velocity=velocity, acceleration=acceleration),))

    exact = check_trajectory(run, with_e1(1.5, 6.0), None, collision=False)
    assert exact.ok and exact.velocity_ratio["E1"] == 1.0 and exact.acceleration_ratio["E1"] == 1.0
    assert check_trajectory(run, with_e1(1.5 * (1 - 1e-12), 6.0), None, collision=False).violations == (
        "E1 velocity: 85.944 deg/s > limit 85.944 at t = 0.500 s",)
    assert check_trajectory(run, with_e1(1.5, 6.0 * (1 - 1e-12)), None, collision=False).violations == (
        "E1 acceleration: 343.775 deg/s^2 > limit 343.775 at t = 0.000 s",)


# check --link: a linking move, planned from the bundled course's end back to its start (a snapshot).

@pytest.fixture(scope="module")
def link(kr210):
    return read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-link.csv", kr210.axes)


def _moved(traj: Trajectory, rows, axis: int, by: float) -> Trajectory:
    q = traj.q.copy()
    q[rows, axis] += by
    return Trajectory(traj.axes, traj.t, traj.task_index, q)


def test_the_link_snapshot_passes_check_link(kr210, link):
    from fiberpost.check import check_link

    result = check_link(link, kr210)
    assert result.ok and result.tcp_speed_max is None and result.task_error is None
    assert result.clearance[0] > kr210.collision["clearance_mm"] / 1000.0
    # Off the course the head moves faster than the lay-up speed, which check --link does not apply.
    assert check_trajectory(link, kr210, None, collision=False).violations[0].startswith("TCP speed")


def test_a_link_that_leaves_or_meets_the_part_off_its_tool_axis(kr210, link):
    from fiberpost.check import check_link, lift_problems

    lifted = int(np.argmax(np.linalg.norm(reached_frames(kr210, link.q)[:, :3, 3]
                                          - reached_frames(kr210, link.q[:1])[0, :3, 3], axis=-1) > 0.01))
    leaves = _moved(link, slice(1, lifted), 0, math.radians(0.01))
    result = check_link(leaves, kr210, collision=False)
    assert lift_problems(kr210, leaves) == list(EXPECTED_LINK["leaves"])       # the planner's call: no tolerance
    assert result.violations == EXPECTED_LINK["leaves"]
    meets = _moved(link, slice(-lifted, -1), 0, math.radians(0.01))
    result = check_link(meets, kr210, collision=False)
    assert result.violations == EXPECTED_LINK["meets"]
    assert check_link(leaves, kr210, tolerance=10.0, collision=False).ok


def test_a_link_of_another_cell_or_too_fast(kr210, link):
    from fiberpost.check import check_link

    other = Trajectory(("B1",) + link.axes[1:], link.t, link.task_index, link.q)
    assert check_link(other, kr210).violations == (
        "axes B1,A2,A3,A4,A5,A6,E1 do not match the cell's A1,A2,A3,A4,A5,A6,E1",)
    fast = Trajectory(link.axes, link.t * 0.9, link.task_index, link.q)
    result = check_link(fast, kr210, collision=False)
    assert result.violations == EXPECTED_LINK["fast"]


def test_a_fixture_on_the_links_way(kr210, link):
    from fiberpost.check import check_link
    from fiberpost.kinematics import forward

    t = link.t[len(link.t) // 2]
    flange = (kr210.robot_base @ forward(kr210, link.spline()(t)[None, :-1]))[0]
    ball = {"name": "ball", "frame": "world", "shape": "sphere", "radius": 40.0,
            "xyz": (flange[:3, 3] * 1000).tolist(), "abc": [0.0, 0.0, 0.0]}
    cell = dataclasses.replace(kr210, collision={**kr210.collision, "fixtures": [ball]})
    result = check_link(link, cell)
    assert result.violations == EXPECTED_LINK["ball"]
    assert result.clearance == (-1.0, "head / ball", 1.357)


EXPECTED_LINK = {
    "leaves": ("the link leaves the part off its tool axis: 0.3721 mm beside it 6.7 mm out (path tolerance "
               "0.1000 mm)",),
    "meets": ("the link meets the part off its tool axis: 0.3186 mm beside it 6.7 mm out (path tolerance "
              "0.1000 mm)",),
    "fast": ("E1 velocity: 99.800 deg/s > limit 90.000 at t = 1.546 s (31 segments between 0.668 and 1.957 s)",
             "A2 acceleration: 88.810 deg/s^2 > limit 72.200 at t = 0.000 s (3 segments between 0.000 and 2.647 s)",
             "A5 acceleration: 124.042 deg/s^2 > limit 100.800 at t = 2.323 s (26 segments between 0.128 and "
             "2.647 s)",
             "E1 acceleration: 147.679 deg/s^2 > limit 120.000 at t = 0.668 s (48 segments between 0.000 and "
             "2.587 s)"),
    "ball": ("collision clearance: head / ball in contact at t = 1.357 s, below 10 mm",),
}


# More of the check's branches, each found by a mutant that outlived the tests above.

def test_a_tolerance_widens_the_count_of_segments_too(planar):
    run = _planar_run(planar, [0, 1, 2, 3], [0, 100, 171, 100])
    free = dataclasses.replace(planar, limits=tuple(dataclasses.replace(lim, min=-np.pi, max=np.pi)
                                                    for lim in planar.limits))
    assert check_trajectory(run, free, None, tolerance=0.25, collision=False).violations == TOLERANT["segments"]


def test_the_tcp_speed_and_a_task_fault_are_both_reported(kr210, helix, snapshot):
    speed = check_trajectory(snapshot, kr210, None, collision=False).tcp_speed_max
    slow = dataclasses.replace(kr210, layup_speed=0.995 * speed)
    # A task without a CAM feed: the lay-up speed is checked once, not again as a feed.
    assert check_trajectory(snapshot, slow, helix, collision=False).violations == (
        "TCP speed: 499.49 mm/s > lay-up speed 496.99 mm/s at t = 2.562 s",)
    assert check_trajectory(snapshot, dataclasses.replace(kr210, layup_speed=0.99 * speed), None, tolerance=0.001,
                            collision=False).violations == TOLERANT["layup"]
    q = snapshot.q.copy()
    q[0, 0] += math.radians(0.02)                     # the row at frame 0 off its frame by about 0.6 mm
    moved = Trajectory(snapshot.axes, snapshot.t, snapshot.task_index, q)
    assert check_trajectory(moved, slow, helix, collision=False).violations == TOLERANT["two"]


def test_the_tcp_speed_is_measured_up_to_the_end(kr210):
    """One rest-to-rest segment: the TCP speed's peak (at mid-time) against finite differences of the TCP."""
    from fiberpost.check import reached_points

    q = np.zeros((2, 7))
    q[:, 1], q[:, 2], q[:, 4] = np.radians(-90.0), np.radians(90.0), np.radians(45.0)
    q[1, 0] = np.radians(2.0)
    traj = Trajectory(kr210.axes, np.array([0.0, 1.0]), np.full(2, -1), q)
    t = np.linspace(0.0, 1.0, 100001)
    p = reached_points(kr210, traj.spline()(t))
    expected = np.max(np.linalg.norm(np.diff(p, axis=0), axis=-1) / np.diff(t))
    found = check_trajectory(traj, dataclasses.replace(kr210, layup_speed=10.0), None, collision=False)
    assert found.tcp_speed_max == pytest.approx(expected, rel=1e-6)


def test_a_course_of_two_frames(planar):
    """The fewest task rows a trajectory can have: two, at its two knots."""
    q = np.zeros((2, 3))
    q[:, 0], q[:, 1] = 0.3, 1.0
    q[1, 0] += 0.001                                              # the TCP moves about 1.3 mm
    frames = reached_frames(planar, q)
    task = Task("two", None, frames, position_only=True)
    traj = Trajectory(planar.axes, np.array([0.0, 1.0]), np.array([0, 1]), q)
    assert check_trajectory(traj, planar, task, collision=False).ok
    # A planar course is checked in its plane: the frames 1 m above it pass too.
    lifted = frames.copy()
    lifted[:, 2, 3] += 1.0
    assert check_trajectory(traj, planar, Task("lifted", None, lifted, position_only=True), collision=False).ok
    # ... and its rows off their frames in the plane are caught, wherever the frames are.
    shifted = frames.copy()
    shifted[:, 0, 3] += 0.5
    assert check_trajectory(traj, planar, Task("off", None, shifted, position_only=True),
                            collision=False).violations[0] == (
        "task rows off their frames in position by more than 0.01 mm: 2 row(s), first frame 0 by 500.0000 mm")


def test_a_row_of_frame_0_after_a_first_knot_that_is_no_row_is_out_of_order(kr210, helix, snapshot):
    index = snapshot.task_index.copy()
    index[0], index[1] = -1, 0                  # the start stands for frame 0; knot 1 names it again
    broken = Trajectory(snapshot.axes, snapshot.t, index, snapshot.q)
    assert check_trajectory(broken, kr210, helix, collision=False).violations == (
        "task rows must name the frames in increasing order: knot 1 names frame 0 after frame 0",)


def test_end_knots_that_are_no_rows_stand_for_the_course_ends_and_are_checked_as_any_frame(kr210, helix, snapshot):
    """A course planned along smoothed orientations starts and ends within the tolerances of its end frames, not
    at them: its end knots are no rows, and frames 0 and 99 must lie near the path like every other frame."""
    index = snapshot.task_index.copy()
    index[[0, -1]] = -1
    assert check_trajectory(Trajectory(snapshot.axes, snapshot.t, index, snapshot.q), kr210, helix,
                            collision=False).ok
    q = snapshot.q.copy()
    q[0, 0] += math.radians(0.01)               # A1 at the start: the TCP about 0.3 mm off frame 0
    result = check_trajectory(Trajectory(snapshot.axes, snapshot.t, index, q), kr210, helix, collision=False)
    assert any(v.startswith("task frames off the TCP path:") and "worst frame 0 by" in v for v in result.violations)


def test_a_frame_given_twice_passes(kr210, helix, snapshot):
    """Two equal consecutive frames are passed at the same time: a tie, not frames out of order."""
    task, traj = _with_frames(helix, snapshot, 50, helix.frames[50:51])
    assert check_trajectory(traj, kr210, task, collision=False).ok


def test_an_orientation_tolerance_widened(kr210, helix, snapshot):
    frames = _between(kr210, snapshot, 50, [0.5])
    frames[0, :3, :3] = frames[0, :3, :3] @ rot_z(math.radians(0.2))
    task, traj = _with_frames(helix, snapshot, 50, frames)
    assert check_trajectory(traj, kr210, task, tolerance=0.5, collision=False).violations == TOLERANT["orientation"]


def test_the_cam_feed_on_the_last_segment_with_a_tolerance(kr210, helix, snapshot):
    feed = np.full(len(helix) - 1, np.inf)
    feed[-1] = 0.1
    result = check_trajectory(snapshot, kr210, dataclasses.replace(helix, feed=feed), tolerance=0.1,
                              collision=False)
    assert result.violations == TOLERANT["last feed"]


def test_the_cam_feed_inside_the_last_knot_segment(kr210, helix, snapshot):
    """Without the knot of frame 98 the last course segment lies inside the last knot segment, away from its
    knots: the TCP speed there is measured with central differences up to the trajectory's end."""
    keep = np.r_[0:len(snapshot.t) - 2, len(snapshot.t) - 1]
    dropped = Trajectory(snapshot.axes, snapshot.t[keep], snapshot.task_index[keep], snapshot.q[keep])
    feed = np.full(len(helix) - 1, np.inf)
    feed[-1] = 0.1
    result = check_trajectory(dropped, kr210, dataclasses.replace(helix, feed=feed), collision=False)
    assert result.violations == TOLERANT["inside the last knot segment"]


def test_the_worst_feed_violation_is_the_largest_ratio(kr210, helix, snapshot):
    speed = check_trajectory(snapshot, kr210, helix, collision=False).tcp_speed_max
    feed = np.full(len(helix) - 1, np.inf)
    feed[20:30] = 0.3 * speed                      # three times too fast, where it is slow
    feed[60:70] = 0.95 * speed                     # a little too fast, where the product speed x feed is larger
    result = check_trajectory(snapshot, kr210, dataclasses.replace(helix, feed=feed), collision=False)
    assert result.violations == TOLERANT["ratio"]


def test_pass_course_without_a_spline_and_passing_is_frozen(kr210, helix, snapshot):
    from fiberpost.check import dense_times, pass_course

    t = dense_times(snapshot, 0.01)
    q = snapshot.spline()(t)
    own = pass_course(kr210, helix, snapshot, t, q)
    given = pass_course(kr210, helix, snapshot, t, q, snapshot.spline())
    assert np.array_equal(own.frame_angle, given.frame_angle) and np.array_equal(own.frame_time, given.frame_time)
    assert hash(own) != hash(given)                            # identity, not array comparison
    with pytest.raises(dataclasses.FrozenInstanceError):
        own.t = t


def test_half_a_turn_whose_cosine_rounds_below_minus_one():
    from fiberpost.check import frame_errors

    rng = np.random.default_rng(1)
    for _ in range(100000):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        half = 2 * np.outer(axis, axis) - np.eye(3)
        if (np.trace(half) - 1) / 2 < -1:
            break
    else:
        pytest.fail("no rotation whose cosine rounds below -1 found")
    want = np.eye(4)[None]
    turned = want.copy()
    turned[0, :3, :3] = half
    angle = frame_errors(Task("t", None, want, position_only=False), turned, want)[1][0]
    assert angle == pytest.approx(math.pi, abs=1e-7)


def test_frame_errors_are_differences(kr210):
    from fiberpost.check import frame_errors

    want = np.tile(np.eye(4), (2, 1, 1))
    want[:, :3, 3] = [[1.0, 2.0, 3.0], [-1.0, 0.5, 2.0]]
    reached = want.copy()
    reached[:, :3, 3] += [[0.003, 0.004, 0.0], [0.0, 0.0, 0.002]]
    assert np.allclose(frame_errors(Task("p", None, want, True), reached, want)[0], [0.005, 0.0], atol=1e-12)
    assert np.allclose(frame_errors(Task("s", None, want, False), reached, want)[0], [0.005, 0.002], atol=1e-12)


def test_a_planar_course_as_planned_passes(planar, ellipse):
    from fiberpost.planning.planner import plan

    traj = plan(planar, ellipse, with_baselines=False).trajectory
    result = check_trajectory(traj, planar, ellipse, collision=False)
    assert result.ok and result.task_error[1] == 0.0 and 0.0 < result.path_deviation_max <= planar.path_tolerance


TOLERANT: dict[str, tuple[str, ...]] = {
    "segments": ("A1 velocity: 140.476 deg/s > limit 112.500 at t = 0.861 s (2 segments between 0.000 and "
                 "2.000 s)",),
    "layup": ("TCP speed: 499.49 mm/s > lay-up speed 494.99 mm/s at t = 2.562 s",),
    "two": ("TCP speed: 499.49 mm/s > lay-up speed 496.99 mm/s at t = 2.562 s",
            "task rows off their frames in position by more than 0.01 mm: 1 row(s), first frame 0 by 0.5825 mm",
            "task rows off their frames in orientation by more than 0.01 deg: 1 row(s), first frame 0 by 0.0200 deg",
            "task frames off the TCP path: 1 frame(s) farther than the path tolerance 0.1000 mm, worst frame 0 by "
            "0.3315 mm (nearest at t = 0.027 s)",
            "path deviation: 0.5825 mm > path tolerance 0.1000 mm at t = 0.000 s (course segment 0)"),
    "orientation": ("task frame orientation: 1 frame(s) with the head more than 0.1500 deg off at the nearest "
                    "point, worst frame 51 by 0.2000 deg",),
    "last feed": ("TCP speed: 176.12 mm/s > CAM feed 110.00 mm/s of course segment 98 at t = 3.121 s",),
    "inside the last knot segment": ("A2 acceleration: 72.935 deg/s^2 > limit 72.200 at t = 3.282 s",
                                     "TCP speed: 175.29 mm/s > CAM feed 100.00 mm/s of course segment 98 at "
                                     "t = 3.121 s"),
    "ratio": ("TCP speed: 499.48 mm/s > CAM feed 149.85 mm/s of course segment 26 at t = 0.983 s",),
}


def test_a_links_samples_keep_to_the_edge_bound(kr210, link):
    """check --link's samples (fiberpost.check.link_samples): the first and the last included, no body point
    moving more than the edge step between consecutive ones (the bound sum_j R_j |dq_j|), and the lift mask
    exactly the samples within the link lift ([process] link_lift_mm, here its default 20 mm) of either end."""
    from fiberpost.check import link_samples, reached_points
    from fiberpost.collision import scene_for

    scene = scene_for(kr210).off_the_part()
    t, q, in_lift = link_samples(link, kr210, scene)
    assert t[0] == link.t[0] and t[-1] == link.t[-1]
    assert np.allclose(q, link.spline()(t), atol=1e-12)
    moved = np.abs(np.diff(q, axis=0)) @ scene.motion_radius
    assert moved.max() <= scene.edge_step + 1e-12
    p = reached_points(kr210, q)
    near = (np.linalg.norm(p - reached_points(kr210, link.q[:1])[0], axis=-1) < kr210.link_lift) | (
        np.linalg.norm(p - reached_points(kr210, link.q[-1:])[0], axis=-1) < kr210.link_lift)
    assert np.array_equal(in_lift, near) and in_lift[0] and in_lift[-1] and not in_lift.all()


def test_a_links_samples_around_jumps_at_its_ends(kr210, link):
    """A link (knots 1 ms apart) that jumps 2.3 edge steps in its first millisecond, creeps 0.4 steps per
    millisecond to halfway, and jumps the rest in its last: consecutive samples are neighbours in time or
    within one edge step, and the lift mask is measured from the link's own ends, not from the samples
    next to them."""
    from fiberpost.check import LINK_DT, link_samples, reached_points
    from fiberpost.collision import scene_for

    scene = scene_for(kr210).off_the_part()
    a, b = link.q[0], link.q[-1]
    total = np.abs(b - a) @ scene.motion_radius
    creep = int(0.5 * total / (0.4 * scene.edge_step))
    s = np.concatenate([[0.0], 2.3 * scene.edge_step / total + 0.4 * scene.edge_step / total * np.arange(creep),
                        [1.0]])
    t = LINK_DT * np.arange(len(s))
    jumpy = Trajectory(link.axes, t, np.full(len(t), -1), a + s[:, None] * (b - a))
    kept, q, in_lift = link_samples(jumpy, kr210, scene)
    dense = np.searchsorted(t, kept)
    assert np.array_equal(t[dense], kept) and dense[0] == 0 and dense[-1] == len(t) - 1
    moved = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(jumpy.q, axis=0)) @ scene.motion_radius)])
    apart = np.diff(moved[dense])
    assert np.all((np.diff(dense) == 1) | (apart <= scene.edge_step + 1e-12))
    assert apart[0] == pytest.approx(2.3 * scene.edge_step)              # the first jump is kept as it is
    p = reached_points(kr210, q)
    near = (np.linalg.norm(p - reached_points(kr210, a[None])[0], axis=-1) < kr210.link_lift) | (
        np.linalg.norm(p - reached_points(kr210, b[None])[0], axis=-1) < kr210.link_lift)
    assert np.array_equal(in_lift, near) and 0 < near.sum() < len(near) // 2
