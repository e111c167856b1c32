"""The planner: layered graph, dynamic programme, smoothing, re-timing; and why a course cannot be planned."""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .. import memory
from ..cell import Cell
from ..check import CheckResult, check_trajectory
from ..collision import Scene, scene_for
from ..errors import FiberpostError, PlanningError
from ..parallel import Beside
from ..progress import Progress, report, scaled
from ..task import Task, segment_speed_limits
from ..trajectory import Trajectory, scaled_trajectory, speed_scale_problem
from ..tows import Event, ProcessCourse
from . import baselines
from .dp import PostureOptimum, SearchResult, acceleration_ratio, best_of, edge_time, search, solve_posture
from ..kinematics import posture_names
from .jitter import SmoothCourse, smooth_course
from .graph import (ADMISSIBLE, CAUSE_NAMES, COLLISION, JOINT_LIMIT, OUT_OF_REACH, SINGULAR, LayeredGraph, NodeFilter,
                    build_graph, graph_memory, node_memory, singularity_kinds)
from ..units import to_user, unit
from .gridsearch import (FULL_GRID_NODES, REFINE_ROUNDS, GridSearch, band_half_width, band_origin, build_grid_graph,
                         coarse_factor, grid_counts, refine_factors)
from .layers import choose_layers
from .refine import refine_profile, spline_profile
from .smoothing import CoursePath, linear_profile, smooth
from .timing import build_trajectory


@dataclass(frozen=True)
class PlanOptions:
    """Planner settings, in the units of the CLI; None means the cell's value.

    ``step_deg``: the positioner's grid step (deg, ``--step``);
    ``singularity_margin_deg``: the singularity margin (deg,
    ``--singularity-margin``; 0 switches the filters off); ``collision``: drop
    colliding nodes and check the clearance; ``smooth``: smooth the q_p profile
    (``--no-smooth`` is False); ``max_memory``: bytes, None for the budget in
    force (:mod:`fiberpost.memory`); ``speed_scale``: 0 < F <= 1, the planned
    trajectory re-timed uniformly, every knot time divided by F
    (``--speed-scale``, :func:`~fiberpost.trajectory.scaled_trajectory`), for
    commissioning at reduced speed. ``step`` and ``singularity_margin`` give
    the same angles in radians.
    """

    step_deg: float | None = None
    singularity_margin_deg: float | None = None
    collision: bool = True
    smooth: bool = True
    max_memory: int | None = None
    speed_scale: float = 1.0
    track_step_mm: float | None = None

    def __post_init__(self) -> None:
        problem = speed_scale_problem(self.speed_scale)
        if problem is not None:
            raise FiberpostError(f"PlanOptions speed_scale: {problem}")
        track = self.track_step_mm
        if track is not None and (isinstance(track, bool) or not isinstance(track, (int, float))
                                  or not math.isfinite(track) or track <= 0):
            raise FiberpostError(f"PlanOptions track_step_mm: {track!r} is not a positive number of mm")
        for name, low in (("step_deg", 0.0), ("singularity_margin_deg", None)):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise FiberpostError(f"PlanOptions {name}: {value!r} is not a finite number of degrees")
            if (low is not None and value <= low) or value < 0 or value >= 180:
                raise FiberpostError(f"PlanOptions {name}: {value:g} deg is out of range "
                                     f"({'above 0' if low is not None else 'from 0'} and below 180 deg)")

    @property
    def step(self) -> float | None:
        """The grid step in radians (None: the cell's)."""
        return None if self.step_deg is None else math.radians(self.step_deg)

    @property
    def track_step(self) -> float | None:
        """The track's grid step in metres (None: the cell's)."""
        return None if self.track_step_mm is None else self.track_step_mm / 1000.0

    @property
    def singularity_margin(self) -> float | None:
        """The singularity margin in radians (None: the cell's)."""
        return None if self.singularity_margin_deg is None else math.radians(self.singularity_margin_deg)


@dataclass(frozen=True, eq=False)
class DPPlan:
    """The paper's velocity-only result on the search's layers: the best posture's optimal path and every
    posture's optimum. ``layers`` (L,) are the task frames the layers stand on (all of them on courses of
    up to :data:`~fiberpost.planning.layers.MAX_LAYERS` frames)."""

    graph: LayeredGraph
    best: PostureOptimum
    postures: tuple[PostureOptimum, ...]
    t: np.ndarray                     # (L,) cumulative eq. (12) times, s
    acceleration_ratio: np.ndarray    # (dof + 1,) the check of eq. (14) on the chosen path
    layers: np.ndarray
    timing_s: dict[str, float] = field(default_factory=dict)
    grid_search: GridSearch | None = None      # several redundant axes: how their grid was searched


_LAYER_ROUNDS = 8


def plan_dp(cell: Cell, task: Task, options: PlanOptions = PlanOptions(),
            node_filter: NodeFilter | None = None, progress: Progress | None = None) -> DPPlan:
    """Build the layered graph on the search's layers and solve eq. (12)-(15); raise :class:`PlanningError`
    explaining any failure.

    The DP path (q_p linear between layers, the robot by IK at every task frame)
    must be admissible at every task frame: where it is not, those frames
    become layers too (the first, middle and last of each run of them) and the
    search runs again.
    """
    with memory.budget(options.max_memory):
        return _plan_dp(cell, task, options, node_filter, progress)


def _plan_dp(cell: Cell, task: Task, options: PlanOptions, node_filter: NodeFilter | None,
             progress: Progress | None) -> DPPlan:
    _check_task_fits_cell(cell, task)
    layers = choose_layers(task)
    timing = {"graph": 0.0, "search": 0.0}
    for _ in range(_LAYER_ROUNDS):
        _require_graph_memory(cell, task, len(layers), options)
        t1 = time.perf_counter()
        layer_task = replace(task, frames=task.frames[layers], feed=None)
        report(progress, 0.0, f"IK of {len(layers)} layers")
        grid_search = None
        if cell.multi_axis:
            result, graph, grid_search = _search_grid(cell, layer_task, options, node_filter, layers)
            t2 = time.perf_counter()
        else:
            graph = build_graph(cell, layer_task, options.step, options.singularity_margin, node_filter)
            t2 = time.perf_counter()
            report(progress, 0.6, "dynamic programme")
            result, graph = _search_clear(cell, graph, options.collision, layers)
        timing["graph"] += t2 - t1
        timing["search"] += time.perf_counter() - t2
        if result.best is None:  # every posture fails; say why: a frame without any node, or where each fails
            missing = ~np.any(graph.cause == ADMISSIBLE, axis=(1, 2))
            if missing.any():
                raise PlanningError(_describe_missing(cell, task, graph, np.flatnonzero(missing), layers))
            raise PlanningError(_describe_postures(cell, task, graph, layers))
        if len(layers) == len(task):
            break
        raw = CoursePath(cell, task, result.best.posture, linear_profile(task.fraction(layers), _redundant(cell, result.best.q)),
                         result.best.q[:, :cell.robot_dof], layers, options.singularity_margin)
        bad = np.flatnonzero(~raw.admissible())
        if bad.size == 0:
            break
        layers = np.union1d(layers, _run_marks(bad))
    best = result.best
    q = best.q
    t = np.concatenate([[0.0], np.cumsum(edge_time(q[:-1], q[1:], graph.velocity))])
    return DPPlan(
        graph=graph, best=best, postures=result.postures, t=t,
        acceleration_ratio=acceleration_ratio(q, graph.velocity, graph.acceleration), layers=layers,
        timing_s=timing, grid_search=grid_search,
    )


def _search_grid(cell: Cell, task: Task, options: PlanOptions, node_filter: NodeFilter | None,
                 layers: np.ndarray) -> tuple[SearchResult, LayeredGraph, GridSearch]:
    """The search over several redundant axes (:mod:`~fiberpost.planning.gridsearch`): the whole grid where it
    has up to FULL_GRID_NODES nodes a layer; else the grid at a coarse multiple c of the steps first, then at
    finer multiples down to the grid's own steps (:func:`~fiberpost.planning.gridsearch.refine_factors`), each
    in a band two steps of the level before wide either side of its optimum, moved to each new optimum until
    it stays (up to REFINE_ROUNDS a level). Each graph is searched with the collision check
    (:func:`_search_clear`); the band of the last level exactly (a proven optimum over the band)."""
    steps = cell.grid_steps(options.step, options.track_step)
    counts = grid_counts(cell, steps)
    margin = options.singularity_margin
    t0 = time.perf_counter()
    if int(np.prod(counts)) <= FULL_GRID_NODES:
        graph = build_grid_graph(cell, task, steps, margin, node_filter)
        result, graph = _search_clear(cell, graph, options.collision, layers)
        return result, graph, GridSearch(tuple(steps), tuple(int(c) for c in counts), "whole grid",
                                         int(graph.cause.size), time_s=time.perf_counter() - t0,
                                         **_bound(result))
    factor = coarse_factor(counts)
    coarse = build_grid_graph(cell, task, steps * factor, margin, node_filter, prove=False)
    result, coarse = _search_clear(cell, coarse, options.collision, layers)
    nodes = int(coarse.cause.size)
    coarse_time = time.perf_counter() - t0
    if result.best is None:
        return result, coarse, GridSearch(tuple(steps), tuple(int(c) for c in counts), "coarse to fine", nodes,
                                          factor, coarse_time_s=coarse_time, time_s=coarse_time, exact=False)
    graph, rounds, band = coarse, 0, 0
    levels = refine_factors(factor)
    for f_prev, f in zip(levels, levels[1:]):
        band = band_half_width(f_prev, f)
        level_counts = grid_counts(cell, steps * f)
        dims = tuple(int(d) for d in np.minimum(2 * band + 1, level_counts))
        origin = band_origin(graph, result.best.k, level_counts, steps * f, band)
        for _ in range(REFINE_ROUNDS):
            rounds += 1
            level = build_grid_graph(cell, task, steps * f, margin, node_filter, origin, dims)
            nodes += int(level.cause.size)
            found, level = _search_clear(cell, level, options.collision, layers)
            if found.best is None or found.best.time_s > result.best.time_s:
                break      # a band round a coarser level's path (rounded onto this grid) may hold none as good

            graph, result = level, found
            moved = band_origin(graph, result.best.k, level_counts, steps * f, band)
            if np.array_equal(moved, origin):
                break
            origin = moved
    return result, graph, GridSearch(tuple(steps), tuple(int(c) for c in counts), "coarse to fine", nodes,
                                     factor, band, rounds, coarse_time, time.perf_counter() - t0, **_bound(result))


def _bound(result: SearchResult) -> dict:
    """The best posture's proven lower bound and whether it is exact (GridSearch's fields)."""
    best = result.best
    if best is None:
        return {"exact": False}
    return {"lower_bound_s": best.lower_bound_s, "exact": best.exact}


_FRAME_BYTES = 3000
"""Bytes per task frame of a course (its frames, IK along the path at every frame, the passing checks)."""


def _require_graph_memory(cell: Cell, task: Task, layers: int, options: PlanOptions) -> None:
    """Refuse a graph (and course) that would not fit the memory budget, naming the step's setting."""
    step = cell.step if options.step is None else options.step
    if cell.multi_axis:
        _require_grid_memory(cell, task, layers, options)
        return
    need, nodes, samples = graph_memory(cell, layers, step)
    source = ("--step" if options.step is not None
              else f"{cell.path.name} [planning] step_deg =")
    memory.require(need + _FRAME_BYTES * len(task),
                   f"{source} {math.degrees(step):.6g} deg gives {nodes:.3g} nodes ({layers} layers x {samples} "
                   f"q_p samples x {len(posture_names(cell))} postures) for {len(task)} task frames")


def _require_grid_memory(cell: Cell, task: Task, layers: int, options: PlanOptions) -> None:
    """The same for the grid of several redundant axes: the largest graph the search builds at once (the whole
    grid, or the coarse grid and the bands of a coarse-to-fine search)."""
    steps = cell.grid_steps(options.step, options.track_step)
    counts = grid_counts(cell, steps)
    nodes = int(np.prod(counts))
    if nodes > FULL_GRID_NODES:
        factor = coarse_factor(counts)
        coarse = int(np.prod(grid_counts(cell, steps * factor)))
        levels = refine_factors(factor)
        band = max(int(np.prod(np.minimum(2 * band_half_width(f_prev, f) + 1, grid_counts(cell, steps * f))))
                   for f_prev, f in zip(levels, levels[1:]))
        nodes = max(coarse, band)
    need, cells = node_memory(cell, layers, nodes)
    grid = " x ".join(f"{a} {to_user(a, s):g} {unit(a)}" for a, s in zip(cell.redundant, steps))
    memory.require(need + _FRAME_BYTES * len(task),
                   f"the grid {grid} (--step, --track-step) gives {cells:.3g} nodes ({layers} layers x {nodes} "
                   f"grid nodes x {len(posture_names(cell))} postures) for {len(task)} task frames")


def _run_marks(frames: np.ndarray) -> np.ndarray:
    """The first, middle and last frame of every run of consecutive frames."""
    breaks = np.flatnonzero(np.diff(frames) > 1)
    first = frames[np.concatenate([[0], breaks + 1])]
    last = frames[np.concatenate([breaks, [len(frames) - 1]])]
    return np.unique(np.concatenate([first, (first + last) // 2, last]))


_LAZY_ROUNDS = 60


def _search_clear(cell: Cell, graph: LayeredGraph, collision: bool,
                  layers: np.ndarray | None = None) -> tuple[SearchResult, LayeredGraph]:
    """Eq. (15) over the nodes and edges that keep the collision clearance (eq. 9), checked lazily.

    Checking every node with python-fcl would cost more than the whole plan
    (~60 us per node), so only the optimal path is checked: where one of its
    nodes is closer than the clearance, every node of that frame and posture
    is checked and the colliding ones are dropped (cause "collision"); where
    its nodes are clear but the motion between two of them is not (sampled by
    :meth:`~fiberpost.collision.Scene.edge_samples`), that edge is removed.
    The posture is then solved again, until the optimum is clear. Nodes and
    edges never checked are only assumed clear, so each search's optimum is
    a lower bound and the first clear one is the exact optimum over the
    collision-free nodes and edges. When it gives up, the error names the task frames (``layers``: the frame
    of each layer) where the path kept colliding, and with what.
    """
    result = search(graph)
    scene = scene_for(cell) if collision else None
    if scene is None:
        return result, graph
    optima = list(result.postures)
    checked = np.zeros(graph.cause.shape[::2], dtype=bool)   # (frame, posture) whose every node was checked
    trouble: Counter[int] = Counter()                        # layers where the path collided, and how often
    pairs: Counter[str] = Counter()
    for _ in range(_LAZY_ROUNDS):
        best = result.best
        if best is None:
            return result, graph
        distance, pair = scene.distances(best.q, cutoff=scene.clearance)
        hit = np.flatnonzero(distance < scene.clearance)
        if hit.size:
            trouble.update(int(i) for i in hit)
            pairs.update(pair[i] for i in hit)
            graph = _drop_colliding_nodes(scene, graph, best, hit, checked)
        else:
            banned, pair = _colliding_edges(scene, graph, best)
            if not banned:
                return result, graph
            trouble.update(edge[1] for edge in banned)
            pairs.update(pair)
            graph = replace(graph, banned=graph.banned | banned)
        optima[best.posture] = solve_posture(graph, best.posture)
        result = best_of(tuple(optima))
    frame = (lambda i: int(layers[i])) if layers is not None else int
    where = ", ".join(f"{frame(i)} ({n} times)" for i, n in trouble.most_common(3))
    raise PlanningError(f"the collision-free search (eq. 9) gave up after {_LAZY_ROUNDS} rounds: the path kept "
                        f"colliding at task frames {where}, mostly {pairs.most_common(1)[0][0] if pairs else '?'}; "
                        "check those frames (fiberpost diagnose), move the fixture, or plan with --no-collision to "
                        "see the unconstrained path")


def _drop_colliding_nodes(scene: Scene, graph: LayeredGraph, best: PostureOptimum, hit: np.ndarray,
                          checked: np.ndarray) -> LayeredGraph:
    """The graph with the colliding nodes of the frames ``hit`` (of the path ``best``) dropped: on a frame's
    first hit all its nodes of the posture are checked, afterwards only the hit node."""
    cause = graph.cause.copy()
    for i in hit:
        if checked[i, best.posture]:
            cause[i, best.k[i], best.posture] = COLLISION
            continue
        checked[i, best.posture] = True
        ks = np.flatnonzero(cause[i, :, best.posture] == ADMISSIBLE)
        q = graph.geometry_values(i, ks, best.posture)
        d, _ = scene.distances(q, cutoff=scene.clearance)
        cause[i, ks[d < scene.clearance], best.posture] = COLLISION
        if not np.any(cause[i, :, best.posture] == ADMISSIBLE):
            break                                            # the posture cannot pass frame i
    return replace(graph, cause=cause)


def _colliding_edges(scene: Scene, graph: LayeredGraph, best: PostureOptimum) -> tuple[frozenset, list[str]]:
    """The edges of the path ``best`` whose motion comes closer than the clearance, as LayeredGraph.banned
    entries, and the closest pair of each colliding sample."""
    samples = [scene.edge_samples(best.q[i], best.q[i + 1]) for i in range(len(best.q) - 1)]
    counts = np.array([len(s) for s in samples])
    if counts.sum() == 0:
        return frozenset(), []
    distance, pair = scene.distances(np.concatenate(samples), cutoff=scene.clearance)
    close = distance < scene.clearance
    edge = np.repeat(np.arange(len(samples)), counts)[close]
    node = best.k * graph.variants + best.variant
    return (frozenset((best.posture, int(i), int(node[i]), int(node[i + 1])) for i in np.unique(edge)),
            [p for p, c in zip(pair, close) if c])


@dataclass(frozen=True, eq=False)
class Plan:
    """The whole plan: the paper's DP result, the executable trajectory and what was measured on the way.

    ``variants`` holds the TOPP-RA time (quick measure) of the path
    each search variant produced; ``method`` names the one the trajectory was
    built from. ``baselines`` are final course times (s) of the comparisons in
    :mod:`fiberpost.planning.baselines`.
    """

    dp: DPPlan
    trajectory: Trajectory
    check: CheckResult
    path: CoursePath
    method: str
    smoothing_degree: int | None
    variants: dict[str, float | None]
    baselines: dict[str, float | None]
    path_deviation_max: float
    timing_s: dict[str, float] = field(default_factory=dict)
    course_smoothing: SmoothCourse | None = None
    process: ProcessCourse | None = None
    events: tuple[Event, ...] = ()
    duration_without_windows: float | None = None   # s: a course with tows, before the cutting windows' slow-down


def plan(cell: Cell, task: Task, options: PlanOptions = PlanOptions(),
         node_filter: NodeFilter | None = None, with_baselines: bool = True,
         progress: Progress | None = None) -> Plan:
    """Plan the course: DP (eq. 10-15), smoothing and the re-timing-aware search, time-optimal timing.

    The trajectory is checked against every limit of the cell and the task
    before it is returned; a trajectory that fails is never returned.

    A course with tows (:mod:`fiberpost.tows`) is planned as its process
    course: lead-in, the course at the cutting speed around every actuation,
    lead-out; the trajectory's task indices are then rows of the course as
    written (-1 on the leads and the windows' frames), and ``events`` place
    every tow end on it, each checked to land within 0.1 mm.

    With ``options.speed_scale`` F < 1 the trajectory is the planned one
    re-timed uniformly (every knot time / F, the same knots), checked again,
    and the tow ends are placed on it; the DP, the search's variants and the
    baselines stay the figures of the full-speed plan.
    """
    from ..tows import TowError, placed_events, process_course, written_trajectory

    process = process_course(cell, task)
    with memory.budget(options.max_memory):
        if process is None:
            return _scaled(cell, task, _plan(cell, task, options, node_filter, with_baselines, progress), options)
        try:
            planned = _retimed(cell, _plan(cell, process.geometry, options, node_filter, with_baselines, progress),
                               process.task, options)
            planned = _scaled(cell, process.task, planned, options)
        except PlanningError as exc:
            rows = process.rows
            raise PlanningError(f"{exc} (the frames named are those of the course the head runs for its tows: "
                                f"{rows[0]} lead-in frames, the course's frames 0..{len(rows) - 1} as {rows[0]}.."
                                f"{rows[-1]} with {rows[-1] - rows[0] + 1 - len(rows)} added at the cutting windows' "
                                f"ends, then {len(process.task) - 1 - rows[-1]} lead-out frames)") from None
    events, problems = placed_events(cell, process, planned.trajectory)
    if problems:
        raise TowError("the planned tow ends miss their places (a fiberpost bug; please report): " + problems[0])
    return replace(planned, trajectory=written_trajectory(process, planned.trajectory), process=process,
                   events=events)


def _scaled(cell: Cell, task: Task, planned: Plan, options: PlanOptions) -> Plan:
    """The plan with its trajectory re-timed by ``options.speed_scale`` F (every knot time / F) and checked
    again against ``task``: its velocities are F times, its accelerations F^2 times the planned ones, and the
    speed limits over the part (lay-up, CAM feed, cutting windows) hold a fortiori."""
    factor = options.speed_scale
    if factor == 1:
        return planned
    trajectory = scaled_trajectory(planned.trajectory, factor)
    result = check_trajectory(trajectory, cell, task, collision=options.collision)
    if not result.ok:
        raise PlanningError(f"the trajectory at speed scale {factor:g} fails its check (a fiberpost bug; please "
                            "report): " + "; ".join(result.violations))
    without = planned.duration_without_windows
    return replace(planned, trajectory=trajectory, check=result,
                   duration_without_windows=None if without is None else without / factor)


def _retimed(cell: Cell, planned: Plan, timed: Task, options: PlanOptions) -> Plan:
    """The plan's geometric path timed again under the speed limits of ``timed`` (the same frames, a lower feed
    over some segments: a process course's windows), knots fitted and checked as by :func:`_plan`; the search's
    variants and baselines stay those of the path's own course."""
    path = planned.path
    course = replace(path.task, feed=timed.feed)
    trajectory, _, deviation = build_trajectory(path.cell, course, replace(path, task=course), path.layers)
    if planned.course_smoothing is not None:
        trajectory = _rows_as_written(trajectory, planned.course_smoothing)
    result = check_trajectory(trajectory, cell, timed, collision=options.collision)
    if not result.ok:
        raise PlanningError("the trajectory slowed for the tow ends fails its check: " + "; ".join(result.violations))
    return replace(planned, trajectory=trajectory, check=result, path_deviation_max=deviation,
                   duration_without_windows=planned.trajectory.duration)


def _plan(cell: Cell, written: Task, options: PlanOptions, node_filter: NodeFilter | None,
          with_baselines: bool, progress: Progress | None) -> Plan:
    """Plan the course as written, or, where its orientations jitter, the smooth course inside their tolerance
    (:mod:`fiberpost.planning.jitter`) with the tolerance left; the trajectory is checked against the course as
    written with the cell's own tolerances either way.

    Where the smoothing refuses the course, or its smooth course cannot be planned (a sharp turn of the
    orientation is no jitter, and the smoothing may round it off too far), the course is planned as written;
    if that fails too, the error says what the smoothing found as well.
    """
    try:
        even, jitter = smooth_course(cell, written), None
    except PlanningError as exc:
        even, jitter = None, exc
    if even is not None:
        try:
            return _plan_course(cell, written, even, options, node_filter, with_baselines, progress)
        except PlanningError as exc:
            jitter = exc
    try:
        return _plan_course(cell, written, None, options, node_filter, with_baselines, progress)
    except PlanningError as exc:
        if jitter is None:
            raise
        raise PlanningError(f"{exc}; and along smoothed orientations: {jitter}") from None


def _plan_course(full_cell: Cell, written: Task, even: SmoothCourse | None, options: PlanOptions,
                 node_filter: NodeFilter | None, with_baselines: bool, progress: Progress | None,
                 searched: DPPlan | None = None) -> Plan:
    """:func:`_plan` along the course as written (``even`` None) or along its smooth course. Where every
    smoothed candidate's trajectory collides (the DP path keeps the clearance by a hair, and the candidates run
    off it), the candidates are searched again with the clearance as a condition of each (``searched``: the
    DP plan of that first round, whose baselines stand)."""
    cell, task = (full_cell, written) if even is None else (even.cell, even.task)
    dp = searched if searched is not None else plan_dp(cell, task, options, node_filter, scaled(progress, 0.0, 0.4))
    t1 = time.perf_counter()
    best = dp.best
    layers = dp.layers
    raw = CoursePath(cell, task, best.posture, linear_profile(task.fraction(layers), _redundant(cell, best.q)),
                     best.q[:, :cell.robot_dof], layers, options.singularity_margin,
                     _clear_test(cell) if searched is not None else None)
    # The other core meanwhile: the baselines, and the search from the best constant-rate profile.
    side = Beside(lambda: _side_search(dp, raw, _redundant(cell, best.q), options.smooth, with_baselines,
                                       options.collision and cell.multi_axis))
    variants: dict[str, float | None] = {"dp": raw.quick_time()}
    degree = None
    if options.smooth:
        report(progress, 0.4, "smoothing")
        smoothed = smooth(raw, _redundant(cell, best.q))
        degree = smoothed.degree
        candidates = {"dp_smoothed": (smoothed.times[degree], smoothed.path)}
        floored = _floor_variant(cell, task, dp, options, raw.clear)
        if floored is not None:
            candidates["dp_floor_smoothed"] = floored
        start = min(candidates.values(), key=lambda c: c[0])[1]
        refined = refine_profile(start, progress=scaled(progress, 0.5, 0.75))
        candidates["profile_refined"] = (refined.time_s, refined.path)
        retimed = baselines.dp_path_retimed(raw) if with_baselines else None
        found = side.result()
        if found["rate"] is not None:
            rate, rate_time = found["rate"]
            candidates["constant_rate"] = (rate_time, raw.with_profile(baselines.rate_profile(rate)))
        if found["rate_refined"] is not None:
            control, control_time = found["rate_refined"]
            candidates["profile_refined_from_rate"] = (
                control_time, raw.with_profile(spline_profile(control)))
        variants.update({name: value[0] for name, value in candidates.items()})
        # The quick measure does not see the knots a path needs to stay on the course: build the best few.
        ranked = sorted((c[0], name) for name, c in candidates.items() if c[0] is not None)[:_BUILT_CANDIDATES]
        report(progress, 0.8, "knots of the best candidates")
        built = {name: _build(candidates[name][1]) for _, name in ranked}
        # Never slower than the constant-rate baseline: the side search built that path already; built here
        # too only when its trajectory beat every candidate's.
        rate_built = found["baselines"].get("constant_rate_positioner_s")
        if ("constant_rate" in candidates and "constant_rate" not in built and rate_built is not None
                and rate_built < min(b[0].duration for b in built.values())):
            built["constant_rate"] = _build(candidates["constant_rate"][1])
        candidates["dp"] = (variants["dp"], raw)
    else:
        retimed = None
        found = side.result()
        candidates = {"dp": (variants["dp"], raw)}
        built = {}
    t2 = time.perf_counter()
    # Fastest first; a smoothed profile may leave the clear nodes the DP kept to (eq. 9): the next one is taken,
    # down to the DP path itself.
    order = sorted(built, key=lambda name: (built[name][0].duration, name)) + ["dp"]
    report(progress, 0.95, "checking the trajectory")
    for method in order:
        if method not in built:
            built[method] = _build(candidates[method][1])
        trajectory, _, deviation = built[method]
        if even is not None:
            trajectory = _rows_as_written(trajectory, even)
        result = check_trajectory(trajectory, full_cell, written, collision=options.collision)
        collisions = [v for v in result.violations if v.startswith("collision")]
        if not collisions:
            break
    chosen = candidates[method][1]
    if searched is None and options.collision and method == "dp" and len(built) > 1:
        try:
            clear = _plan_course(full_cell, written, even, options, node_filter, False, None, dp)
        except PlanningError:        # no clear candidate at all (every degree refused): the DP path stands
            clear = None
        if clear is not None and clear.method != "dp" and (collisions or
                                                           clear.trajectory.duration < trajectory.duration):
            variants.update({f"{name}_clear": value for name, value in clear.variants.items() if name != "dp"})
            trajectory, chosen, method, degree, deviation = (clear.trajectory, clear.path, f"{clear.method}_clear",
                                                             clear.smoothing_degree, clear.path_deviation_max)
            result, collisions = clear.check, []
    if collisions:
        raise PlanningError(f"the planned trajectory would collide: {collisions[0]}; the collision-free nodes "
                            "(eq. 9) leave no clear path between them: move the fixture, or run fiberpost diagnose")
    if not result.ok:
        raise PlanningError("the planned trajectory fails its own check (a fiberpost bug; please report): "
                            + "; ".join(result.violations))
    t3 = time.perf_counter()
    report(progress, 1.0, f"{trajectory.duration:.3f} s, {trajectory.knots} knots")
    found_baselines: dict[str, float | None] = {}
    if with_baselines:
        found_baselines = dict(found["baselines"])
        found_baselines["constant_tcp_speed_s"] = baselines.constant_tcp_speed(chosen)
        found_baselines["dp_path_retimed_s"] = trajectory.duration if method == "dp" else retimed
        order = _BASELINE_ORDER
        if cell.multi_axis:
            found_baselines.update(_axes_baselines(cell, dp, raw, options, node_filter))
            order = _BASELINE_ORDER[:1] + tuple(k for k in _AXES_BASELINES if k in found_baselines) \
                + _BASELINE_ORDER[1:]
        found_baselines = {key: found_baselines[key] for key in order}
    timing = dict(dp.timing_s)
    timing.update({"smooth": t2 - t1, "time": t3 - t2})  # "smooth" includes building the best candidates
    return Plan(dp, trajectory, result, chosen, method, degree, variants, found_baselines, deviation, timing,
                even)


def _clear_test(cell: Cell) -> Callable[[np.ndarray], np.ndarray] | None:
    """Whether axis values (N, axes) keep the cell's collision clearance (None without collision geometry)."""
    scene = scene_for(cell)
    if scene is None:
        return None
    return lambda q: scene.distances(q, cutoff=scene.clearance)[0] >= scene.clearance


def _rows_as_written(trajectory: Trajectory, smoothed: SmoothCourse) -> Trajectory:
    """The trajectory with its knots at smoothed frames no longer task rows: a task row stands at its frame as
    written (DESIGN.md), and those knots stand within the tolerance of it, not at it."""
    index = trajectory.task_index
    off = (index >= 0) & smoothed.moved[np.maximum(index, 0)]
    return replace(trajectory, task_index=np.where(off, -1, index))


def _axes_baselines(cell: Cell, dp: DPPlan, raw: CoursePath, options: PlanOptions,
                    node_filter: NodeFilter | None) -> dict[str, float | None]:
    """The baselines of a cell with several redundant axes: the track held at its best place (a cell with a
    track), the axes moved one after the other."""
    out: dict[str, float | None] = {}
    if cell.track is not None:
        steps = cell.grid_steps(options.step, options.track_step)
        every = dp.grid_search.factor if dp.grid_search is not None else 1
        out["held_track_s"] = baselines.held_track(raw, steps, every, options.singularity_margin, node_filter,
                                                   options.collision)
    out["sequential_axes_s"] = baselines.sequential_axes(dp.graph, raw, options.collision)
    return out


_AXES_BASELINES = ("held_track_s", "sequential_axes_s")
_BUILT_CANDIDATES = 3
_BASELINE_ORDER = ("fixed_positioner_s", "constant_rate_positioner_s", "constant_tcp_speed_s", "dp_path_retimed_s")


def _side_search(dp: DPPlan, raw: CoursePath, q_p: np.ndarray, smooth_on: bool, with_baselines: bool,
                 collision: bool = False) -> dict:
    """The fixed and constant-rate baselines, and the search started from the best constant-rate profile.

    Returns plain numbers only (it may run in a forked child): ``rate`` the best
    linear q_p (intercept, slope) and its quick time, ``rate_refined`` the
    control values refined from it and their quick time (None when not better). With ``collision`` (the
    cells with several redundant axes; the one-axis cells' figures stay as they were, their constant-rate
    trajectory unchecked) the constant-rate baseline counts only when its trajectory keeps the clearance.
    """
    rate = baselines.best_constant_rate(raw, q_p) if (smooth_on or with_baselines) else None
    rate_path = None if rate is None else raw.with_profile(baselines.rate_profile(rate))
    out: dict = {"baselines": {}, "rate": None, "rate_refined": None}
    if with_baselines:
        out["baselines"] = {
            "fixed_positioner_s": baselines.fixed_positioner(dp.graph, raw),
            "constant_rate_positioner_s": None if rate_path is None else baselines.built_time(rate_path, collision),
        }
    if smooth_on and rate_path is not None:
        out["rate"] = (rate, rate_path.quick_time())
        refined = refine_profile(rate_path)
        if refined.control is not None:
            out["rate_refined"] = (refined.control, refined.time_s)
    return out


def _build(path: CoursePath):
    """The trajectory of a candidate path (knots from its layers), or PlanningError."""
    return build_trajectory(path.cell, path.task, path, path.layers)


def _floor_variant(cell: Cell, task: Task, dp: DPPlan, options: PlanOptions,
                   clear: Callable[[np.ndarray], np.ndarray] | None = None):
    """DP with the lay-up floor on every segment's time (the course between two layers at its lay-up speed),
    then smoothed (or None)."""
    limits = segment_speed_limits(cell.layup_speed, task)
    if limits is None:
        return None
    at_layup = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(task.frames[:, :3, 3], axis=0), axis=-1)
                                                / limits)])
    optimum = solve_posture(dp.graph, dp.best.posture, np.diff(at_layup[dp.layers]))
    if optimum.time_s is None:
        return None
    raw = CoursePath(cell, task, optimum.posture, linear_profile(task.fraction(dp.layers), _redundant(cell, optimum.q)),
                     optimum.q[:, :cell.robot_dof], dp.layers, options.singularity_margin, clear)
    try:
        smoothed = smooth(raw, _redundant(cell, optimum.q))
    except PlanningError:
        return None
    return smoothed.times[smoothed.degree], smoothed.path


def _redundant(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The redundant axes' columns of node values (L, axes): q_p (L,) on one axis, (L, r) on several."""
    return q[:, -1] if not cell.multi_axis else q[:, cell.robot_dof:]


def _check_task_fits_cell(cell: Cell, task: Task) -> None:
    if task.position_only and cell.ik != "planar2r":
        raise PlanningError(f"{task.path or task.name}: the task gives positions only; the cell "
                            f"{cell.name} ({cell.ik} robot) needs orientations (x,y,z,a,b,c or x,y,z,qw,qx,qy,qz), "
                            "or --normals part to take them from the part's surface")


def _frames_text(frames: np.ndarray) -> str:
    shown = ", ".join(str(int(i)) for i in frames[:8])
    more = f", ... ({len(frames)} in all)" if len(frames) > 8 else ""
    return f"{shown}{more}"


def _describe_missing(cell: Cell, task: Task, graph: LayeredGraph, missing: np.ndarray, layers: np.ndarray) -> str:
    """Name the frames (of the layers ``missing``) without any admissible node and why their nodes were
    dropped."""
    frames = layers[missing]
    cause = graph.cause[missing]
    parts: list[tuple[int, str]] = []
    for code in range(1, len(CAUSE_NAMES)):
        hit = cause == code
        if not hit.any():
            continue
        if code == JOINT_LIMIT:
            counts = np.bincount(graph.limit_axis[missing][hit], minlength=len(graph.axes))
            parts += [(int(c), f"joint limit {graph.axes[j]}") for j, c in enumerate(counts) if c]
        elif code == SINGULAR:
            kinds = singularity_kinds(cell)
            counts = np.bincount(graph.singularity[missing][hit], minlength=len(kinds))
            parts += [(int(c), f"singularity margin ({kinds[j]})") for j, c in enumerate(counts) if c]
        else:
            parts.append((int(hit.sum()), CAUSE_NAMES[code]))
    parts.sort(key=lambda part: -part[0])
    reasons = ", ".join(f"{label} {100.0 * count / cause.size:.0f}%" for count, label in parts)
    word = "frame has" if len(frames) == 1 else "frames have"
    hints = [_collision_hint(cell, graph, missing), _reach_hint(cell, task, graph, missing, layers)]
    return (f"{task.name}: {len(frames)} task {word} no admissible node at any q_p and posture: "
            f"{_frames_text(frames)} (0-based); their nodes were dropped for: {reasons}"
            + "".join(f"; {hint}" for hint in hints if hint))


def _describe_postures(cell: Cell, task: Task, graph: LayeredGraph, layers: np.ndarray) -> str:
    """Every frame has nodes, but no posture admits the whole course: say where each fails, and what the
    colliding nodes there meet."""
    lines = []
    first_fail = []
    for p, name in enumerate(graph.posture_names):
        ok = np.any(graph.cause[:, :, p] == ADMISSIBLE, axis=1)
        first_fail.append(int(np.argmin(ok)))
        lines.append(f"posture {p} ({name}) fails at frame {int(layers[first_fail[-1]])}")
    hint = _collision_hint(cell, graph, np.array(first_fail), np.arange(graph.postures))
    return (f"{task.name}: no posture admits the whole course (a posture is kept along a course): "
            + "; ".join(lines) + (f"; {hint}" if hint else ""))


def _collision_hint(cell: Cell, graph: LayeredGraph, frames: np.ndarray, postures: np.ndarray | None = None) -> str:
    """What the colliding nodes of the layers ``frames`` (of every posture, or frame n of posture
    ``postures[n]``) meet, and what to do: allow a pair that is closer than the clearance in every sampled
    pose (in contact by construction), or move the fixture, part or robot; "" without colliding nodes."""
    if postures is None:
        i, k, p = np.nonzero(graph.cause[frames] == COLLISION)
        i = frames[i]
    else:
        n, k = np.nonzero(graph.cause[frames, :, postures] == COLLISION)
        i, p = frames[n], postures[n]
    scene = scene_for(cell) if i.size else None
    if scene is None:
        return ""
    from ..allowed import SAMPLES, close_everywhere, given_ranges

    q = graph.geometry_values(i, k, p)
    _, pairs = scene.distances(q)
    counts = Counter(pairs)
    everywhere = close_everywhere(scene, q, [pair for pair, _ in counts.most_common()])
    if not everywhere:
        return "their colliding nodes meet " + ", ".join(f"{pair} ({n} nodes)" for pair, n in counts.most_common(3))
    pair = everywhere[0]
    a, b = pair.split(" / ")
    text = f"every colliding node meets {pair}"

    _, farthest = given_ranges(cell, [(a, b)]).get(frozenset((a, b)), (math.nan, math.nan))
    if farthest < scene.clearance:
        return (f"{text}, which is closer than the {scene.clearance * 1000:g} mm clearance in every one of "
                f"{SAMPLES + 1} sampled poses (in contact by construction): allow it in {cell.path.name}: "
                f'[collision] allowed = [["{a}", "{b}"]] (`fiberpost cell new` finds such pairs)')
    fixtures = {f.get("name") for f in cell.collision.get("fixtures", [])}
    moved = next((name for name in (a, b) if name in fixtures), None)
    if moved is not None:
        return f"{text}: move the fixture {moved!r} ({cell.path.name} [[collision.fixtures]])"
    if "part" in (a, b) or "floor" in (a, b):
        return f"{text}: move the part or the robot base ({cell.path.name} [positioner] base, [robot] base)"
    return f"{text} (the robot's own links): place the part where the arm need not fold so far"


def _reach_hint(cell: Cell, task: Task, graph: LayeredGraph, missing: np.ndarray, layers: np.ndarray) -> str:
    """For the layers ``missing`` that are out of reach at every q_p sample: how far (mm) their wrist
    centres lie beyond the arm's reach at their best sample, and the direction (world frame) from the robot
    base to them, along which the base would move (the part the other way); "" when none is."""
    from ..kinematics import flange_targets, reach_excess

    gone = missing[np.all(graph.cause[missing] == OUT_OF_REACH, axis=(1, 2))]
    if gone.size == 0:
        return ""
    samples = graph.q_p if graph.grid is None else graph.grid.layer_values(gone)   # (m,) or (n, m, r)
    flanges = flange_targets(cell, task.frames[layers[gone]], samples)                   # (n, m, 4, 4)
    excess = reach_excess(cell, flanges)                                                  # (n, m) m
    best = np.argmin(excess, axis=1)
    flange = flanges[np.arange(len(gone)), best]
    wrist = flange[:, :3, 3] - (cell.opw.c4 if cell.opw is not None else 0.0) * flange[:, :3, 2]
    world = (cell.robot_base[:3, :3] @ wrist.T).T                                          # from the base origin
    direction = world.mean(axis=0)
    direction = direction / max(float(np.linalg.norm(direction)), 1e-12)
    far = float(excess[np.arange(len(gone)), best].max())
    word = "it is" if len(gone) == 1 else "they are"
    along = ", ".join(f"{v:.2f}" for v in direction)
    return (f"frame(s) {_frames_text(layers[gone])} are out of reach at every q_p: at the best q_p {word} up to "
            f"{far * 1000:.1f} mm beyond the arm's reach (the wrist centre); move the robot base at least "
            f"{far * 1000:.0f} mm towards them, along [{along}] (world frame), or the part as far the other way")
