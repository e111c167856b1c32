"""Linking moves between the courses of a ply: one continuous, time-optimal move from rest to rest.

From the end of one course (at rest, after the cut) to the start of the next
(at rest, before the feed) the head lifts along the tool axis (the task
frame's outward normal) for the lift height, transfers above the part and
descends along the next course's tool axis: one path through all of it,
timed time-optimally from rest to rest under the joint velocity and
acceleration limits (TOPP-RA and the knot fit of :mod:`fiberpost.planning.timing`;
the lay-up speed does not apply off the part), with no stop at the lifted
points or anywhere between. The lifts are IK along their straight lines (the
TCP stays within the path tolerance of the tool axis); the transfer goes
through corner points, straight in joint space between them, and the spline
rounds the corners. The timed motion is checked for collisions on samples no
farther apart than the edge bound of :meth:`~fiberpost.collision.Scene.edge_samples`
(the roller may touch the part only within the link lift of either end) and
against every joint limit before it is returned.

Where the first way collides, others are tried in order: the lifted points
at the positioner angle nearest the course's whose pose is clear (and the
tool tilted by up to 30 degrees where none is); a transfer straight in joint
space, or the positioner first (the part turns under the lifted head), or
the robot first; through the midpoint with the wrist straightened and the arm
raised (6-axis robots), through midpoints moved by random offsets of growing
spread (fixed seed: the same input gives the same link). All of it first at
the cell's link lift (:attr:`~fiberpost.cell.Cell.link_lift`, ``[process]
link_lift_mm``: by default twice the collision clearance, the roller clear of
the part with as much again to spare), then at ``approach_mm``, then 3 and 6
times as high (:func:`lift_heights`). The first clear way is taken; a link
that takes more than SHAPE_ABOVE times its bound at the link lift (a detour
where a higher lift may pass straight) is planned at ``approach_mm`` too, and
the faster kept.

A link that takes more than SHAPE_ABOVE times its bound so is shaped anew
(:func:`fiberpost.ply.fastest.fastest`: the clamped spline on uniform knots
by sequential linear programming under the same limits, lifts and
clearance), from the straight way even where that collides, and kept where
it is faster and passes every check. Every axis of the cell moves in a link:
the robot's, every positioner axis and a track's.

A link's lower bound is the slowest axis's rest-to-rest time over the
axis displacement from the one course's end to the next one's start
(:func:`link_bound`; the lifts are not counted: between close course ends
they make most of a link, hence the low link lift).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..cell import Cell
from ..check import check_trajectory, lift_problems, segment_extrema
from ..collision import Scene, gap_text
from ..errors import PlanningError
from ..planning.timing import FIT_TARGET, MIN_SEGMENT_S, fit_knots, time_optimal
from ..trajectory import Trajectory
from ..units import to_user_array

LIFTS = (1.0, 3.0, 6.0)  # lift heights tried after the link lift, in multiples of approach_mm, in this order
LIFT_SHARE = 0.08        # of the straight way's time: each end's part bent to rise or descend along the tool axis
LEG_KNOTS = 8            # knots along each straight leg of the transfer, its ends included
_LIFT_KNOTS = (9, 17, 33)      # knots along each lift, both ends included: more until the spline keeps to the axis
_PROJECT_ROUNDS = 30
_CHORD_ROUNDS = 8
CONTROLLER_ZONE = 0.001  # m: the corner zone of a link's moves in RAPID (z1)
_LIFT_POWER = 1.5      # the lift's height grows as the 1.5th power of its share of the time
_SLACK_MIN = 0.02     # the slowest axis's share of the bend
_TRANSFER_KNOTS = 48   # knots of the straight way between its lifts, their ends included
_PROJECT_TOL = 1e-8      # m
_JACOBIAN_STEP = 1e-7    # rad
SHAPE_ABOVE = 1.1        # a smooth way's link slower than this many times its bound is shaped anew (fastest)
SHAPE_LIFT_SHARE = 0.25  # of the shaped link's time: each end's part along the tool axis


@dataclass(frozen=True, eq=False)
class Link:
    """The move from the end of one course to the start of the next, the smallest clearance on it (m; None
    without collision geometry) and its pair, the lift height (m: the cell's link lift, or approach_mm or more
    where that collides or is slow), the link's lower bound (s), how far a
    straight joint move between its knots strays from it at most (m, :func:`chord_deviation`) and whether it
    was shaped anew (:func:`~fiberpost.ply.fastest.fastest`)."""

    trajectory: Trajectory
    clearance_min: float | None
    pair: str
    lift: float
    bound: float
    chord: float = 0.0
    shaped: bool = False

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def rest_to_rest(distance: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """The shortest time from rest to rest over each distance: a triangle, 2 sqrt(D / a), when the velocity
    limit is not reached (D <= v^2 / a), else a trapezoid, D / v + v / a."""
    d = np.abs(np.asarray(distance, dtype=float))
    return np.where(d <= velocity ** 2 / acceleration, 2.0 * np.sqrt(d / acceleration), d / velocity + velocity / acceleration)


def link_bound(cell: Cell, q_from: np.ndarray, q_to: np.ndarray) -> float:
    """No link from q_from to q_to is faster than its slowest axis from rest to rest."""
    lim = cell.limit_arrays()
    return float(np.max(rest_to_rest(np.asarray(q_to) - np.asarray(q_from), lim["velocity"], lim["acceleration"])))


def plan_link(cell: Cell, q_end: np.ndarray, q_start: np.ndarray, scene: Scene | None, label: str) -> Link:
    """The link from a course's last knot ``q_end`` to the next course's first knot ``q_start`` (axis values,
    rad). ``label`` names the two courses in errors. Raises PlanningError when every way collides or the lifted
    points cannot be reached."""
    if cell.approach <= 0 and not in_plane(cell):
        raise PlanningError(f"link {label}: the cell's [process] approach_mm is {cell.approach * 1000:g}; linking "
                            "courses needs the head lifted off the part (approach_mm > 0)")
    problems = []
    contact = scene
    scene = None if scene is None else scene.off_the_part()

    def clear(q: np.ndarray) -> np.ndarray:
        return scene.distances(q, cutoff=scene.clearance)[0] >= scene.clearance

    accept = None if scene is None else clear
    bound = link_bound(cell, q_end, q_start)
    found = None
    for lift in lift_heights(cell):
        failures = []
        for way in _ways(cell, q_end, q_start, lift, accept, failures):
            try:
                traj, best, pair, chord, shaped = _continuous(cell, q_end, q_start, way, lift, scene, contact, bound)
            except _Collides as exc:
                failures.append(str(exc))
                continue
            if found is None or traj.duration < found.duration:
                found = Link(traj, best, pair, lift, bound, chord, shaped)
            break
        else:
            problems.append(f"lifted {lift * 1000:.0f} mm: {failures[0]} ({len(failures)} ways tried)")
        # A clear link within SHAPE_ABOVE times its bound stands, as does any at approach_mm or higher; one
        # slower at the link lift (a detour, where approach_mm may pass straight) is tried at approach_mm too,
        # and the faster kept.
        if found is not None and (found.duration <= SHAPE_ABOVE * bound or lift >= cell.approach):
            break
    if found is None:
        raise PlanningError(f"link {label}: no clear linking move; " + "; ".join(problems)
                            + "; move the fixture or change the course order")
    return found


def lift_heights(cell: Cell) -> tuple[float, ...]:
    """The lift heights (m) a link tries, in order: the link lift (:attr:`~fiberpost.cell.Cell.link_lift`), then
    LIFTS times approach_mm, each higher than the one before; none (0) for a planar arm without an approach."""
    if cell.approach <= 0:
        return (0.0,)
    heights = [cell.link_lift]
    for factor in LIFTS:
        if factor * cell.approach > heights[-1]:
            heights.append(factor * cell.approach)
    return tuple(heights)


def in_plane(cell: Cell) -> bool:
    """A planar arm (``ik = "planar2r"``) without an approach: it cannot leave its plane, so its links have no
    lifts; they run in the plane from rest to rest (collision-checked, the roller against the part all the
    way)."""
    return cell.ik == "planar2r" and cell.approach <= 0


class _Collides(Exception):
    """Why a link cannot be made along this way (the next way is tried; the reasons are reported if none works)."""


def _too_close(pair: str, distance: float, clearance: float, where: str) -> _Collides:
    """A link's sample closer than the clearance: the pair, the gap, the clearance and where."""
    return _Collides(f"the link collides: {pair} {gap_text(distance)}, below the clearance {clearance * 1000:g} mm, "
                     f"{where}")


@dataclass(frozen=True, eq=False)
class _Way:
    """How a link goes: smooth (the synchronized move, bulged at its middle by ``bulge``, axis values) when
    ``corners`` is empty, else through the corners (axis values), straight between them."""

    bulge: np.ndarray | None = None
    corners: tuple[np.ndarray, ...] = ()


def _ways(cell: Cell, q_end: np.ndarray, q_start: np.ndarray, lift: float, accept, failures: list[str]):
    """The ways tried, in order (a generator: the lifted points are found only when the smooth ways have
    failed): the synchronized move, then bulged towards each via (:func:`_vias`); then through points ``lift``
    above both ends: directly, positioner first, robot first, through each via."""
    from ..post.base import LIFT_TILTS, PostError, lifted_point, posture_of

    yield _Way()
    middle = (q_end + q_start) / 2
    for via in _vias(cell, q_end, q_start):
        yield _Way(bulge=via - middle)
    if lift <= 0:                  # no lifted points to go through
        return
    try:
        if cell.multi_axis:
            retract, approach = (_lifted(cell, q, lift, accept) for q in (q_end, q_start))
        else:
            retract = lifted_point(cell, q_end, posture_of(cell, q_end), lift, accept, LIFT_TILTS)
            approach = lifted_point(cell, q_start, posture_of(cell, q_start), lift, accept, LIFT_TILTS)
    except (PostError, _Collides) as exc:
        failures.append(str(exc))
        return
    dof = cell.robot_dof
    yield _Way(corners=(retract, approach))
    # The part (every redundant axis: the positioner's, the track) first, then the robot; and the other way.
    yield _Way(corners=(retract, np.concatenate([retract[:dof], approach[dof:]]), approach))
    yield _Way(corners=(retract, np.concatenate([approach[:dof], retract[dof:]]), approach))
    for via in _vias(cell, retract, approach):
        yield _Way(corners=(retract, via, approach))


_VIA_A2_DEG = (0.0, -15.0, -30.0)     # the arm raised (KUKA/ABB A2 towards the back)
_VIA_A5_SCALE = (0.5, 0.0)           # the wrist straightened: the head in line with the forearm
_VIA_SPREAD = (0.1, 0.2, 0.35)       # random vias: offsets as fractions of each robot axis's range
_VIA_SAMPLES = 24                    # per spread
_VIA_SEED = 20170101                 # fixed: the same input gives the same link


def _vias(cell: Cell, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """Intermediate configurations for a transfer from a to b that keeps colliding, in the order tried: the
    midpoint with the wrist straightened (A5 halved, then zero) and the arm raised (A2 0, 15, 30 deg back)
    (6-axis robots), then the midpoint moved by random offsets of growing spread (a fixed seed), each inside
    the limits."""
    lim = cell.limit_arrays()
    mid = (a + b) / 2
    out = []
    if cell.robot_dof == 6:
        for d_a2 in _VIA_A2_DEG:
            for scale in _VIA_A5_SCALE:
                via = mid.copy()
                via[1] += np.radians(d_a2)
                via[4] *= scale
                out.append(np.clip(via, lim["min"], lim["max"]))
    rng = np.random.default_rng(_VIA_SEED)
    dof = cell.robot_dof
    span = (lim["max"] - lim["min"])[:dof]
    for spread in _VIA_SPREAD:
        for offset in rng.uniform(-1.0, 1.0, (_VIA_SAMPLES, dof)):
            via = mid.copy()
            via[:dof] += spread * span * offset
            out.append(np.clip(via, lim["min"], lim["max"]))
    return out


def _lifted(cell: Cell, q: np.ndarray, lift: float, accept) -> np.ndarray:
    """Axis values ``lift`` (m) out along the tool axis from the course end q, every axis moved the least
    (weighted by its velocity limit: :func:`_project`); _Collides when ``accept`` refuses it (a cell of several
    redundant axes, whose lifted points the programs' :func:`~fiberpost.post.base.lifted_point` does not find)."""
    lifted = _lift(cell, np.stack([q, q]), q, np.array([0.0, lift]), cell.limit_arrays()["velocity"] ** 2)[1]
    if accept is not None and not accept(lifted[None])[0]:
        raise _Collides(f"the point {lift * 1000:.0f} mm out along the tool axis from "
                        f"{_values(cell, q)} is not clear of collisions")
    return lifted


def _project(cell: Cell, reference: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Axis values nearest the reference ones (axis j's deviation weighted by 1 / weight[j]) whose TCP is at
    the target points (workpiece frame), inside the joint ranges: Gauss-Newton on the linearized constraint,
    the minimum-norm step each round; an axis that would leave its range is held at its bound (weight 0) and
    the others make up for it. _Collides when it does not converge."""
    from ..check import reached_points

    lim = cell.limit_arrays()
    reference = np.clip(reference, lim["min"], lim["max"])
    weights = np.broadcast_to(weight, reference.shape).copy()
    q = reference.copy()
    eye = _JACOBIAN_STEP * np.eye(q.shape[1])
    for _ in range(_PROJECT_ROUNDS):
        p = reached_points(cell, q)
        c = p - target
        if np.max(np.abs(c)) < _PROJECT_TOL:
            return q
        shifted = reached_points(cell, (q[:, None, :] + eye).reshape(-1, q.shape[1])).reshape(len(q), -1, 3)
        jac = np.transpose(shifted - p[:, None, :], (0, 2, 1)) / _JACOBIAN_STEP          # (n, 3, axes)
        pull = reference - q
        rhs = np.einsum("nij,nj->ni", jac, pull) + c
        gram = np.einsum("nij,nj,nkj->nik", jac, weights, jac)
        try:
            lam = np.linalg.solve(gram, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        q = q + pull - weights * np.einsum("nij,ni->nj", jac, lam)
        out = (q < lim["min"]) | (q > lim["max"])
        if out.any():           # held at the bound from now on: the reference there, and no more freedom
            reference = np.where(out, np.clip(q, lim["min"], lim["max"]), reference)
            weights[out] = 0.0
            q = np.clip(q, lim["min"], lim["max"])
    raise _Collides("the head cannot follow the tool axis off the part there")


def _lift(cell: Cell, reference: np.ndarray, q_course: np.ndarray, height: np.ndarray,
          weight: np.ndarray) -> np.ndarray:
    """Knots of a lift: the reference axis values (the first at the course end) moved the least so that the
    TCP is ``height`` (m) along the course end's tool axis (the task frame's Z) in the workpiece frame."""
    from ..check import reached_frames

    end = reached_frames(cell, q_course[None])[0]
    target = end[:3, 3] + height[:, None] * end[:3, 2]
    q = _project(cell, reference, target, weight)
    q[0] = q_course
    return q


def _slack_weight(cell: Cell, q_end: np.ndarray, q_start: np.ndarray) -> np.ndarray:
    """How freely each axis may leave the straight move to keep the TCP on the tool axis: in proportion to its
    velocity limit and to its slack (1 - its rest-to-rest time / the slowest axis's), squared; the slowest
    axis keeps to the straight move."""
    lim = cell.limit_arrays()
    own = rest_to_rest(q_start - q_end, lim["velocity"], lim["acceleration"])
    slack = 1.0 - own / max(float(own.max()), 1e-9)
    return (lim["velocity"] * np.maximum(slack, _SLACK_MIN)) ** 2


def _hermite(u: np.ndarray, y0: np.ndarray, d0: np.ndarray, y1: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """The cubic with values y0, y1 and slopes d0, d1 (per unit of u) at u = 0 and 1."""
    u = u[:, None]
    return ((2 * u ** 3 - 3 * u ** 2 + 1) * y0 + (u ** 3 - 2 * u ** 2 + u) * d0
            + (-2 * u ** 3 + 3 * u ** 2) * y1 + (u ** 3 - u ** 2) * d1)


def _synchronized(cell: Cell, q_from: np.ndarray, q_to: np.ndarray):
    """The motion in which every axis moves from rest to rest in the time of the slowest (the link bound), each
    on its own fastest profile slowed uniformly in time to that duration: axis values as a function of the
    time fraction (N,) -> (N, axes). Every axis keeps its limits on it, so the bound is reached exactly."""
    lim = cell.limit_arrays()
    d = q_to - q_from
    own = rest_to_rest(d, lim["velocity"], lim["acceleration"])
    total = max(float(own.max()), 1e-12)

    def at(fraction: np.ndarray) -> np.ndarray:
        tau = np.clip(np.asarray(fraction, dtype=float), 0.0, 1.0)[:, None] * own      # each axis's own clock
        return q_from + d * _profile(tau, np.abs(d), lim["velocity"], lim["acceleration"], own)

    del total
    return at


def _profile(tau: np.ndarray, distance: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray,
             duration: np.ndarray) -> np.ndarray:
    """The fraction of the distance covered at time tau of the fastest rest-to-rest profile (triangle or
    trapezoid) of the given duration; 0 where nothing moves."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = np.minimum(velocity, np.sqrt(distance * acceleration))     # the peak velocity
        ramp = cruise / acceleration
        x = np.where(tau < ramp, 0.5 * acceleration * tau ** 2,
                     np.where(tau > duration - ramp, distance - 0.5 * acceleration * (duration - tau) ** 2,
                              0.5 * acceleration * ramp ** 2 + cruise * (tau - ramp)))
        return np.where(distance > 0, x / distance, 0.0)


def _knots(cell: Cell, q_end: np.ndarray, q_start: np.ndarray, way: _Way, lift: float,
           lift_knots: int) -> np.ndarray:
    """The knots of one way from a course end to the next course's start.

    Smooth (no corners): the synchronized move (:func:`_synchronized`, plus
    the bulge times sin^2(pi f) at time fraction f), its first and last
    LIFT_SHARE of the time bent the least (the axes with slack first, the
    slowest hardly) so that the TCP rises and descends ``lift`` along the tool
    axes while every axis already moves; in between, the bend fades out and in
    along a cubic, so that the path's direction never jumps. Otherwise the
    polyline end, corners..., start, whose first and last legs are the lifts
    (to and from points ``lift`` above the ends) and whose legs between the
    corners are straight."""
    velocity = cell.limit_arrays()["velocity"]
    u = np.linspace(0.0, 1.0, lift_knots)
    corners = way.corners
    if not corners:
        weight = _slack_weight(cell, q_end, q_start)
        synchronized = _synchronized(cell, q_end, q_start)
        bulge = np.zeros_like(q_end) if way.bulge is None else way.bulge

        def reference(f: np.ndarray) -> np.ndarray:
            return synchronized(f) + np.sin(np.pi * np.asarray(f))[:, None] ** 2 * bulge

        if lift <= 0:
            return reference(np.linspace(0.0, 1.0, _TRANSFER_KNOTS))
        up_ref, down_ref = reference(LIFT_SHARE * u), reference(1.0 - LIFT_SHARE * u)
        up = _lift(cell, up_ref, q_end, u ** _LIFT_POWER * lift, weight)
        down = _lift(cell, down_ref, q_start, u ** _LIFT_POWER * lift, weight)
        du = LIFT_SHARE / (lift_knots - 1)
        bend_up, bend_down = up - up_ref, down - down_ref
        span = 1.0 - 2 * LIFT_SHARE
        slope_up = (bend_up[-1] - bend_up[-2]) / du * span
        slope_down = -(bend_down[-1] - bend_down[-2]) / du * span
        v = np.linspace(0.0, 1.0, _TRANSFER_KNOTS)[1:-1]
        inner = reference(LIFT_SHARE + v * span) + _hermite(v, bend_up[-1], slope_up, bend_down[-1], slope_down)
        lim = cell.limit_arrays()
        return np.vstack([up, np.clip(inner, lim["min"], lim["max"]), down[::-1]])
    weight = velocity ** 2
    up = _lift(cell, corners[0] * u[:, None] + q_end * (1 - u[:, None]), q_end, u * lift, weight)
    down = _lift(cell, corners[-1] * u[:, None] + q_start * (1 - u[:, None]), q_start, u * lift, weight)
    inner = [up[-1], *corners[1:-1], down[-1]]
    middle = []
    for a, b in zip(inner[:-1], inner[1:]):
        middle += [a + np.linspace(0.0, 1.0, LEG_KNOTS)[1:-1, None] * (b - a), b[None]]
    middle.pop()                               # the last leg ends at the descent's top knot
    return np.vstack([up, *middle, down[::-1]])


def _continuous(cell: Cell, q_end: np.ndarray, q_start: np.ndarray, way: _Way, lift: float,
                scene: Scene | None, contact: Scene | None,
                bound: float = 0.0) -> tuple[Trajectory, float | None, str, float, bool]:
    """One rest-to-rest motion along a way (:func:`_knots`): timed, checked against the limits and the lifts'
    lines (knots added along the lifts until the spline keeps to them), and for collisions (_Collides). A
    smooth way that takes more than SHAPE_ABOVE times the link's ``bound`` is shaped anew by
    :func:`~fiberpost.ply.fastest.fastest` (the first spline kept where the faster one collides). With a
    scene, knots added where a straight joint move between two knots would leave the spline by more than the
    chord budget (:func:`chord_budget`, :func:`chord_deviation`). Returns the trajectory, its clearance and
    pair, the chord deviation (m, 0 without a scene) and whether it was shaped anew."""
    from .fastest import fastest

    free = dataclasses.replace(cell, layup_speed=None)
    lim = cell.limit_arrays()
    collided = None
    for lift_knots in _LIFT_KNOTS:
        q = _knots(cell, q_end, q_start, way, lift, lift_knots)
        if np.any(q < lim["min"]) or np.any(q > lim["max"]):
            raise _Collides("the way leaves the joint limits")
        if scene is not None:
            try:
                _clear_corners(q, cell, scene, contact)
            except _Collides as exc:
                if way.corners or way.bulge is not None:
                    raise
                collided = exc             # the straight way: shaped clear of it below, if it can be
        traj = _timed(free, q)
        off = lift_problems(cell, traj)
        if not off:
            break
    else:
        raise _Collides(off[0])
    if collided is not None or traj.duration > SHAPE_ABOVE * bound:
        gap = None if scene is None else _gap(scene, contact)
        share = SHAPE_LIFT_SHARE if not way.corners else _lift_share(cell, traj, lift)
        shaped = fastest(cell, traj, lift, share, gap, 0.0 if scene is None else scene.clearance)
        if shaped is not None and (collided is not None or shaped.duration < traj.duration) \
                and not lift_problems(cell, shaped):
            try:
                return (*_finished(free, shaped, cell, scene, contact, retime=False), True)
            except _Collides:
                pass
    if collided is not None:
        raise collided
    return (*_finished(free, traj, cell, scene, contact, retime=True), False)


def _slowed(cell: Cell, traj: Trajectory) -> Trajectory:
    """The trajectory slowed uniformly in time (every knot time times f: velocities / f, accelerations / f^2)
    until its worst velocity ratio and the square root of its worst acceleration ratio are at most
    FIT_TARGET, its knot times and values rounded as written."""
    lim = cell.limit_arrays()
    for _ in range(4):
        ext = segment_extrema(traj)
        velocity = np.maximum(np.abs(ext["velocity"][0]), np.abs(ext["velocity"][1])) / lim["velocity"]
        acceleration = np.maximum(np.abs(ext["acceleration"][0]), np.abs(ext["acceleration"][1])) / lim["acceleration"]
        worst = max(float(velocity.max()), math.sqrt(float(acceleration.max())))
        if worst <= FIT_TARGET:
            break
        factor = (worst / FIT_TARGET) * (1 + 1e-6)
        # The slowed spline's own points at knot times on whole microseconds, so that writing them moves nothing.
        times = np.round(traj.t * factor, 6)
        traj = Trajectory(traj.axes, times, traj.task_index, traj.spline()(times / factor)).rounded()
    return traj


def _lift_share(cell: Cell, traj: Trajectory, lift: float) -> float:
    """The share of a link's time in which its TCP gets ``lift`` away from the nearer course end (the larger of
    its two ends), at least 5 % and at most SHAPE_LIFT_SHARE: a way through corners lifts in its first leg."""
    from ..check import reached_points

    t = np.linspace(0.0, traj.duration, 401)
    p = reached_points(cell, traj.spline()(t))
    up = np.argmax(np.linalg.norm(p - p[0], axis=1) >= lift * 0.999)
    down = np.argmax(np.linalg.norm(p - p[-1], axis=1)[::-1] >= lift * 0.999)
    return float(np.clip(max(up, down) / (len(t) - 1), 0.05, SHAPE_LIFT_SHARE))


def _gap(scene: Scene, contact: Scene):
    """The smallest distance between the bodies at axis values q (N, axes), the roller's contact with the part
    allowed where ``in_lift`` (N,) (exact below three times the clearance)."""
    cutoff = 3 * scene.clearance

    def gap(q: np.ndarray, in_lift: np.ndarray) -> np.ndarray:
        out = np.empty(len(q))
        for which, mask in ((contact, in_lift), (scene, ~in_lift)):
            if mask.any():
                out[mask] = which.distances(q[mask], cutoff=cutoff)[0]
        return out

    return gap


def _finished(free: Cell, traj: Trajectory, cell: Cell, scene: Scene | None, contact: Scene | None,
              retime: bool) -> tuple[Trajectory, float | None, str, float]:
    """A timed link with knots added until straight joint moves between them keep to the chord budget (the
    spline's own midpoints: re-timed by TOPP-RA with ``retime``, else at the midpoint times, which leaves
    the clamped spline as it was), checked against every limit and for collisions (_Collides)."""
    chord = 0.0
    if scene is not None:
        budget = chord_budget(scene.clearance)
        for _ in range(_CHORD_ROUNDS):
            deviation = chord_deviation(traj, scene.motion_radius)
            chord = float(deviation.max())
            if chord <= budget:
                break
            # The spline's own midpoints where the chord strays: the same curve, in more and shorter moves.
            wide = np.flatnonzero(deviation > budget)
            # (On whole microseconds: a point of the spline anywhere inside a segment leaves it as it was.)
            times = np.round((traj.t[wide] + traj.t[wide + 1]) / 2, 6)
            middles = traj.spline()(times)
            if retime:
                traj = _timed(free, np.insert(traj.q, wide + 1, middles, axis=0))
                continue
            if np.min(np.diff(traj.t)) / 2 < MIN_SEGMENT_S + 2e-6:
                raise _Collides("the link's knots cannot be split into moves of 12 ms or more")
            traj = Trajectory(traj.axes, np.insert(traj.t, wide + 1, times), np.full(traj.knots + len(wide), -1),
                              np.insert(traj.q, wide + 1, middles, axis=0)).rounded()
        else:
            raise _Collides(f"the straight moves between the link's knots stray {chord * 1000:.1f} mm from its "
                            f"spline, more than {budget * 1000:g} mm")
        if not retime:
            traj = _slowed(free, traj)
        off = lift_problems(cell, traj)
        if off:
            raise _Collides(off[0])
    result = check_trajectory(traj, free, None, collision=False)
    if not result.ok:
        if not retime:              # a shaped link that rounding took over a limit: the first one instead
            raise _Collides("; ".join(result.violations))
        raise PlanningError("a link breaks the cell's limits (a fiberpost bug; please report): "
                            + "; ".join(result.violations))
    best, pair = (None, "") if scene is None else _clearance(traj, cell, scene, contact)
    return traj, best, pair, chord


def _timed(free: Cell, q: np.ndarray) -> Trajectory:
    """The knots timed from rest to rest: TOPP-RA along them, then the knot fit (_Collides where the spline
    would overshoot a joint range)."""
    lim = free.limit_arrays()
    # The path parameter: each knot step's time at the slowest axis's speed (well scaled for TOPP-RA).
    s = np.concatenate([[0.0], np.cumsum(np.max(np.abs(np.diff(q, axis=0)) / lim["velocity"], axis=1))])
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    s, q = s[keep], q[keep]
    timing = time_optimal(free, s, q, layup=None)
    try:
        return fit_knots(free, timing.time_at(s), q, np.full(len(s), -1, dtype=np.int64))
    except PlanningError as exc:          # the spline overshoots a joint range near a limit
        raise _Collides(str(exc)) from None


def chord_budget(clearance: float) -> float:
    """How far (m) straight joint moves between a link's knots may stray from its spline: half the clearance
    less the controller's corner zone, so that a controller moving so stays within half the clearance of the
    planned, checked motion; a quarter of the clearance when that is more (clearances under 4 mm)."""
    return max(clearance / 2 - CONTROLLER_ZONE, clearance / 4)


def chord_deviation(traj: Trajectory, motion_radius: np.ndarray, samples: int = 32) -> np.ndarray:
    """Per knot segment, a bound on how far any body point strays between the planned spline and the straight
    joint move between the same two knots (m): the largest axis-value difference on ``samples`` points,
    weighted by each axis's motion radius (:attr:`~fiberpost.collision.Scene.motion_radius`), summed. A
    controller that moves straight in joint space between the points (RAPID MoveAbsJ) stays this close to the
    planned motion, plus its corner zone."""
    u = np.arange(1, samples) / samples
    t = (traj.t[:-1, None] + np.diff(traj.t)[:, None] * u).ravel()
    curve = traj.spline()(t).reshape(traj.knots - 1, len(u), -1)
    chord = traj.q[:-1, None, :] + u[None, :, None] * np.diff(traj.q, axis=0)[:, None, :]
    return (np.abs(curve - chord).max(axis=1)) @ motion_radius


def _clear_corners(q: np.ndarray, cell: Cell, scene: Scene, contact: Scene) -> None:
    """A cheap first test of a way: its knots' straight legs (every 8th edge sample), _Collides when one
    collides; the spline's own check comes after timing."""
    samples = np.vstack([np.vstack([a, scene.edge_samples(a, b)]) for a, b in zip(q[:-1], q[1:])] + [q[-1:]])
    coarse = samples[::8]
    _collides(coarse, _in_lift(cell, coarse), scene, contact, lambda k: f"at {_values(cell, coarse[k])}")


def _values(cell: Cell, q: np.ndarray) -> str:
    """Axis values as messages give them: degrees, mm for a linear axis (:func:`~fiberpost.units.to_user`)."""
    linear = [a for a, is_linear in zip(cell.axes, cell.linear()) if is_linear]
    return f"{np.round(to_user_array(cell.axes, q), 2).tolist()} deg" + (f" ({', '.join(linear)} in mm)" if linear else "")


def _in_lift(cell: Cell, q: np.ndarray) -> np.ndarray:
    """Samples whose TCP is within the link lift of either end (the first and last of q), where the roller may
    still touch the part (:func:`~fiberpost.check.in_lift`)."""
    from ..check import in_lift, reached_points

    p = reached_points(cell, q)
    return in_lift(cell, p, p[[0, -1]])


def _collides(q: np.ndarray, in_lift: np.ndarray, scene: Scene, contact: Scene, where) -> tuple[float, str]:
    """The smallest distance and its pair over the samples, the roller's contact with the part allowed within
    the lifts; _Collides (``where(k)`` naming sample k) below the clearance."""
    best, pair = math.inf, ""
    for which, mask in ((contact, in_lift), (scene, ~in_lift)):
        if not mask.any():
            continue
        index = np.flatnonzero(mask)
        distance, pairs = which.distances(q[index], cutoff=which.clearance)
        worst = int(np.argmin(distance))
        if distance[worst] < which.clearance:
            raise _too_close(pairs[worst], distance[worst], which.clearance, where(int(index[worst])))
        if distance[worst] < best:
            best, pair = float(distance[worst]), pairs[worst]
    return best, pair


def _clearance(traj: Trajectory, cell: Cell, scene: Scene, contact: Scene) -> tuple[float, str]:
    """The timed link's smallest distance and pair, on samples no farther apart than the edge bound: within the
    lifts with the roller's contact allowed, between them with the roller checked against the part; _Collides
    below the clearance."""
    from ..check import link_samples

    t, q, in_lift = link_samples(traj, cell, scene)
    best, pair = math.inf, ""
    for which, mask in ((contact, in_lift), (scene, ~in_lift)):
        if not mask.any():
            continue
        # Scene.distances is exact below its cutoff: the exact distance of the sample whose bound is least is
        # a cutoff the smallest distance lies below.
        bound, names = which.distances(q[mask], cutoff=which.clearance)
        first = int(np.argmin(bound))
        if bound[first] < which.clearance:
            raise _too_close(names[first], bound[first], which.clearance, f"at t = {t[mask][first]:.3f} s")
        cutoff = float(np.nextafter(which.distances(q[mask][first:first + 1])[0][0], math.inf))
        found, names = which.distances(q[mask], cutoff=cutoff)
        k = int(np.argmin(found))
        if found[k] < best:
            best, pair = float(found[k]), names[k]
    return best, pair
