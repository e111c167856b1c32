"""Reachability diagnostics: per task frame, the admissible nodes by posture and why the others were dropped.

On a cell with several redundant axes (a track, a second positioner axis) every frame is examined over the
whole grid of those axes (:func:`~fiberpost.planning.gridsearch.build_grid_graph`), as the planner's search
sees it.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from .cell import Cell
from .kinematics import flange_targets, posture_names, reach_excess
from .planning.graph import (ADMISSIBLE, CAUSE_NAMES, COLLISION, JOINT_LIMIT, OUT_OF_REACH, SINGULAR, Grid,
                             LayeredGraph, build_graph, q_p_samples, singularity_kinds)
from .planning.layers import MAX_LAYERS
from .placement import distance_record, part_distance, placement_record
from .progress import Progress, report
from .task import Task
from .units import to_user, unit


@dataclass(frozen=True, eq=False)
class Diagnosis:
    """Per task frame what the planner sees (``frames``), the cause image of reachability.png (``cause`` (n, m):
    admissible where any posture is, else the first filter that dropped the sample) and the DP path on its
    layers (``path``: layer frames and their q_p sample indices), when the course can be planned.

    With several redundant axes, ``grid`` is the grid every frame was examined on (its axes ``grid_axes``, in
    the cell's order), the m samples of ``cause`` are its nodes (C order: the last axis fastest), the path's
    indices are nodes of it and ``q_p`` holds the first axis's samples.
    """

    posture_names: tuple[str, ...]
    q_p: np.ndarray
    cause: np.ndarray
    frames: list[dict[str, Any]]
    path: tuple[np.ndarray, np.ndarray] | None
    summary: dict[str, Any]
    grid: Grid | None = None
    grid_axes: tuple[str, ...] = ()


_CHUNK_SHARE = 4
"""A chunk of frames takes at most a quarter of the memory budget."""


def diagnose(cell: Cell, task: Task, step: float | None = None, singularity_margin: float | None = None,
             collision: bool = True, progress: Progress | None = None, track_step: float | None = None
             ) -> Diagnosis:
    """What the planner sees at every task frame, and the DP path when there is one.

    With ``collision`` every node that survives the other filters is checked
    against the cell's collision scene (eq. 9), and the closest pair of each
    colliding node is counted per frame. A long task is examined in chunks of
    frames that fit the memory budget (:mod:`fiberpost.memory`). On a cell with
    several redundant axes, ``step`` (rad) is the positioner axes' grid step and
    ``track_step`` (m) the track's (:func:`diagnose_grid`).
    """
    if cell.multi_axis:
        return diagnose_grid(cell, task, step, track_step, singularity_margin, collision, progress)
    from . import memory
    from .planning.graph import graph_memory

    source = "--step" if step is not None else f"{cell.path.name} [planning] step_deg ="
    step = cell.step if step is None else step
    one, nodes, samples = graph_memory(cell, 1, step)
    memory.require(one + len(task) * (samples + _FRAME_RECORD_BYTES),
                   f"{source} {math.degrees(step):.6g} deg gives {nodes:.3g} nodes per task frame")
    chunk = int(max(1, min(len(task), memory.current_budget() // _CHUNK_SHARE // max(one, 1))))
    frames, image, feasible, graph = _examine(
        cell, task, chunk, samples, collision, progress, "",
        lambda chunk_task: build_graph(cell, chunk_task, step, singularity_margin), _frame_records)
    failing = [f["index"] for f in frames if f["q_p_admissible_deg"] is None]
    path = None
    search_problem = None
    report(progress, 0.8, "dynamic programme")
    if not failing:
        from .errors import PlanningError
        from .planning.planner import PlanOptions, _search_clear, plan_dp

        try:
            if chunk >= len(task) and len(task) <= MAX_LAYERS:     # the graph above is the planner's
                best = _search_clear(cell, graph, collision)[0].best
                path = None if best is None else (np.arange(len(task)), best.k)
            else:
                dp = plan_dp(cell, task, PlanOptions(step_deg=math.degrees(step),
                                                     singularity_margin_deg=None if singularity_margin is None
                                                     else math.degrees(singularity_margin),
                                                     collision=collision))
                path = (dp.layers, dp.best.k)
        except PlanningError as exc:           # the collision-free search gave up: say so, report the rest
            search_problem = str(exc)
    report(progress, 1.0, f"{len(failing)} frame(s) without an admissible node")
    names = posture_names(cell)
    summary = {"cell": cell.name, "task": task.name, "frames": len(task), "q_p_samples": samples,
               "frames_without_admissible_node": failing,
               "postures_feasible": [names[p] for p in range(len(names)) if feasible[p]],
               "plannable": bool(path is not None), "search_problem": search_problem,
               "placement": placement_record(task), "part_distance_mm": distance_record(part_distance(cell, task))}
    return Diagnosis(names, q_p_samples(cell.limits[-1].min, cell.limits[-1].max, step), image, frames, path,
                     summary)


def _examine(cell: Cell, task: Task, chunk: int, m: int, collision: bool, progress: Progress | None, label: str,
             build: Callable[[Task], LayeredGraph], records: Callable) -> tuple:
    """Every frame's graph, a chunk of frames at a time (``build``: the chunk's graph, one-axis or grid), the
    collisions of its nodes, its frames' records (``records``): the records, the cause image (frames, m), the
    postures feasible at every frame so far, and the last chunk's graph."""
    frames: list[dict[str, Any]] = []
    image = np.empty((len(task), m), dtype=np.int8)
    feasible = np.ones(len(posture_names(cell)), dtype=bool)
    graph = None
    for start in range(0, len(task), chunk):
        rows = slice(start, min(len(task), start + chunk))
        report(progress, 0.8 * start / len(task), f"frames {start}..{rows.stop - 1}{label}")
        graph = build(replace(task, frames=task.frames[rows], feed=None, tows=None))
        graph, pairs = _collisions(cell, graph) if collision else (graph, {})
        frames += records(cell, task.frames[rows], graph, pairs, start)
        cause = graph.cause
        image[rows] = np.where(np.any(cause == ADMISSIBLE, axis=2), ADMISSIBLE,
                               np.min(np.where(cause == ADMISSIBLE, 99, cause), axis=2))
        feasible &= np.all(np.any(cause == ADMISSIBLE, axis=1), axis=0)
    return frames, image, feasible, graph


_FRAME_RECORD_BYTES = 3000
"""Bytes of a frame's record (its dict in diagnose.json) and of its reach measure."""


def _causes(graph: LayeredGraph, i: int, kinds: tuple[str, ...]) -> tuple[np.ndarray, dict, dict]:
    """Frame i's admissible nodes (m, P), their count per posture and the other nodes' causes as
    diagnose.json records them (a joint limit by axis, a singularity by kind, each only when it drops a node)."""
    cause = graph.cause[i]
    ok = cause == ADMISSIBLE
    limit = {graph.axes[j]: int(np.sum((cause == JOINT_LIMIT) & (graph.limit_axis[i] == j)))
             for j in range(len(graph.axes))}
    singular = {kinds[s]: int(np.sum((cause == SINGULAR) & (graph.singularity[i] == s))) for s in range(len(kinds))}
    by_posture = {graph.posture_names[p]: int(ok[:, p].sum()) for p in range(graph.postures)}
    return ok, by_posture, {
        "out_of_reach": int(np.sum(cause == OUT_OF_REACH)),
        "joint_limit": {k: v for k, v in limit.items() if v},
        "singularity_margin": {k: v for k, v in singular.items() if v},
        "collision": int(np.sum(cause == COLLISION)),
    }


def _frame_records(cell: Cell, frames: np.ndarray, graph: LayeredGraph, pairs: dict[int, dict[str, int]],
                   first: int) -> list[dict[str, Any]]:
    """The diagnose.json records of a chunk of frames (numbered from ``first``)."""
    excess = np.stack([reach_excess(cell, flange_targets(cell, frames[i:i + 1], graph.q_p))[0]
                       for i in range(len(frames))])                          # (n, m) m
    kinds = singularity_kinds(cell)
    records = []
    for i in range(len(frames)):
        cause = graph.cause[i]                                               # (m, P)
        ok, by_posture, removed = _causes(graph, i, kinds)
        samples = np.flatnonzero(ok.any(axis=1))
        unreachable = np.all(cause == OUT_OF_REACH, axis=1)
        records.append({
            "index": first + i,
            "admissible_by_posture": by_posture,
            "removed": removed,
            "collision_pairs": pairs.get(i, {}),
            "collision_q_p_deg": None if not np.any(cause == COLLISION) else
            [round(math.degrees(graph.q_p[k]), 6) for k in np.flatnonzero(np.any(cause == COLLISION, axis=1))[[0, -1]]],
            "q_p_admissible_deg": None if samples.size == 0 else
            [round(math.degrees(graph.q_p[samples[0]]), 6), round(math.degrees(graph.q_p[samples[-1]]), 6)],
            "out_of_reach_by_mm_min": None if not unreachable.any() else
            round(float(excess[i][unreachable].min()) * 1000, 3),
        })
    return records


GRID_PROGRESS_CELLS = 2_000_000
"""Location cells of a chunk of frames on a grid at most, so that the progress bar moves."""


def diagnose_grid(cell: Cell, task: Task, step: float | None = None, track_step: float | None = None,
                  singularity_margin: float | None = None, collision: bool = True,
                  progress: Progress | None = None) -> Diagnosis:
    """:func:`diagnose` over the grid of several redundant axes: every node of the product grid of E1 (, E2)
    at ``step`` (rad) and T1 at ``track_step`` (m) (eq. 10 on each axis; default the cell's steps), IK of
    eq. (11) and every filter at each, for every task frame.

    Without ``step`` and ``track_step``, a grid of the cell's steps with more than
    :data:`~fiberpost.planning.gridsearch.FULL_GRID_NODES` nodes is examined at the planner's coarse grid
    (every axis's step times :func:`~fiberpost.planning.gridsearch.coarse_factor`, the grid its search starts
    on) and the summary says so; given steps are kept, a grid whose one frame does not fit the memory budget
    refused, naming them.
    """
    from . import memory
    from .planning.graph import node_memory
    from .planning.gridsearch import FULL_GRID_NODES, build_grid_graph, coarse_factor, grid_counts

    steps = cell.grid_steps(step, track_step)
    counts = grid_counts(cell, steps)
    factor, fine_nodes = 1, int(np.prod(counts))
    if step is None and track_step is None and fine_nodes > FULL_GRID_NODES:
        factor = coarse_factor(counts)
        steps = steps * factor
        counts = grid_counts(cell, steps)
    axes = cell.redundant
    lim = cell.limit_arrays()
    grid = Grid(lo=lim["min"][cell.robot_dof:].copy(), step=steps, count=counts, dims=tuple(int(c) for c in counts),
                origin=np.zeros((1, len(axes)), dtype=np.int64))
    m, postures = grid.size, len(posture_names(cell))
    one, _ = node_memory(cell, 1, m)
    memory.require(one + len(task) * (m + _FRAME_RECORD_BYTES),
                   f"{_grid_text(cell, steps, step, track_step, factor)} gives {m:.3g} nodes "
                   f"({' x '.join(str(int(c)) for c in counts)} samples x {postures} postures) per task frame")
    chunk = int(max(1, min(len(task), memory.current_budget() // _CHUNK_SHARE // max(one, 1),
                           GRID_PROGRESS_CELLS // (m * postures))))
    frames, image, feasible, graph = _examine(
        cell, task, chunk, m, collision, progress, f" x {m} grid nodes",
        lambda chunk_task: build_grid_graph(cell, chunk_task, steps, singularity_margin), _grid_frame_records)
    failing = [f["index"] for f in frames if f["admissible_nodes"] == 0]
    path = None
    search_problem = None
    report(progress, 0.8, "dynamic programme")
    if not failing:
        from .errors import PlanningError
        from .planning.planner import PlanOptions, _search_clear, plan_dp

        try:
            if chunk >= len(task) and len(task) <= MAX_LAYERS and m <= FULL_GRID_NODES:
                best = _search_clear(cell, graph, collision)[0].best                 # the planner's graph
                layers = np.arange(len(task))
            else:
                track = None if cell.track is None else steps[axes.index(cell.track.name)] * 1000.0
                dp = plan_dp(cell, task, PlanOptions(step_deg=math.degrees(steps[0]), track_step_mm=track,
                                                     singularity_margin_deg=None if singularity_margin is None
                                                     else math.degrees(singularity_margin),
                                                     collision=collision))
                best, layers = dp.best, dp.layers
            if best is not None:
                path = (layers, grid_nodes(grid, best.q[:, cell.robot_dof:]))
        except PlanningError as exc:
            search_problem = str(exc)
    report(progress, 1.0, f"{len(failing)} frame(s) without an admissible node")
    names = posture_names(cell)
    summary = {"cell": cell.name, "task": task.name, "frames": len(task),
               "grid": _grid_record(grid, axes, factor, fine_nodes),
               "frames_without_admissible_node": failing,
               "postures_feasible": [names[p] for p in range(len(names)) if feasible[p]],
               "plannable": bool(path is not None), "search_problem": search_problem,
               "placement": placement_record(task), "part_distance_mm": distance_record(part_distance(cell, task))}
    return Diagnosis(names, q_p_samples(grid.lo[0], lim["max"][cell.robot_dof], steps[0]), image, frames, path,
                     summary, grid, axes)


def grid_nodes(grid: Grid, values: np.ndarray) -> np.ndarray:
    """The nodes (flat indices, C order) of the whole grid nearest to redundant values (N, r)."""
    index = np.clip(np.round((np.asarray(values) - grid.lo) / grid.step).astype(np.int64), 0, grid.count - 1)
    return np.ravel_multi_index(tuple(index.T), tuple(int(c) for c in grid.count))


def _grid_text(cell: Cell, steps: np.ndarray, step: float | None, track_step: float | None, factor: int) -> str:
    """The grid's steps and where each came from: "E1 step 1 deg (--step) x T1 step 10 mm (--track-step)"."""
    parts = []
    for axis, s in zip(cell.redundant, steps):
        track = cell.track is not None and axis == cell.track.name
        given = track_step if track else step
        source = ("--track-step" if track else "--step") if given is not None else (
            "[track] step_mm" if track else f"{cell.path.name} [planning] step_deg")
        parts.append(f"{axis} step {to_user(axis, s):.6g} {unit(axis)} ({source}"
                     + (f" x {factor}" if factor > 1 else "") + ")")
    return " x ".join(parts)


def _grid_record(grid: Grid, axes: tuple[str, ...], factor: int, fine_nodes: int) -> dict[str, Any]:
    """diagnose.json's summary.grid: per axis its unit, step, samples and first and last sample (in its unit),
    the nodes per frame and, when the cell's grid was too fine to examine whole, the factor its steps were
    multiplied by and its nodes per frame (``coarse_factor`` 1 and ``cell_nodes_per_frame`` None otherwise)."""
    return {
        "axes": {a: {"unit": unit(a), "step": round(to_user(a, float(grid.step[j])), 9),
                     "samples": int(grid.count[j]), "first": round(to_user(a, float(grid.lo[j])), 6),
                     "last": round(to_user(a, float(grid.lo[j] + grid.step[j] * (grid.count[j] - 1))), 6)}
                 for j, a in enumerate(axes)},
        "nodes_per_frame": grid.size,
        "coarse_factor": factor,
        "cell_nodes_per_frame": fine_nodes if factor > 1 else None,
    }


def grid_note(d: Diagnosis) -> str | None:
    """What a coarsened grid's diagnosis says about it (None on one axis and on the grid asked for)."""
    record = d.summary.get("grid")
    if record is None or record["coarse_factor"] == 1:
        return None
    steps = " x ".join(f"{a} {v['step']:g} {v['unit']}" for a, v in record["axes"].items())
    return (f"the cell's grid has {record['cell_nodes_per_frame']} nodes a task frame; examined at "
            f"{record['coarse_factor']} x its steps ({steps}: {record['nodes_per_frame']} nodes), the coarse "
            "grid the planner searches first; --step and --track-step choose the grid")


def _ranges(axes: tuple[str, ...], values: np.ndarray) -> dict[str, list[float]] | None:
    """Per axis the least and largest of redundant values (N, r), in the axis's unit: {"E1_deg": [lo, hi],
    "T1_mm": [lo, hi]}; None without any value."""
    if len(values) == 0:
        return None
    return {f"{a}_{unit(a)}": [round(to_user(a, float(values[:, j].min())), 6),
                               round(to_user(a, float(values[:, j].max())), 6)] for j, a in enumerate(axes)}


def _grid_frame_records(cell: Cell, frames: np.ndarray, graph: LayeredGraph, pairs: dict[int, dict[str, int]],
                        first: int) -> list[dict[str, Any]]:
    """The diagnose.json records of a chunk of frames on the whole grid (numbered from ``first``): as on one
    axis, with the admissible nodes (any posture) counted and the admissible and colliding nodes' range on
    every axis instead of q_p's."""
    grid = graph.grid
    values = grid.values(0, np.arange(grid.size))                                    # (m, r)
    kinds = singularity_kinds(cell)
    records = []
    for i in range(len(frames)):
        cause = graph.cause[i]                                                      # (m, P)
        ok, by_posture, removed = _causes(graph, i, kinds)
        admissible = ok.any(axis=1)
        unreachable = np.all(cause == OUT_OF_REACH, axis=1)
        excess = None
        if unreachable.any():
            excess = reach_excess(cell, flange_targets(cell, frames[i:i + 1], values[unreachable]))[0]
        records.append({
            "index": first + i,
            "admissible_by_posture": by_posture,
            "admissible_nodes": int(admissible.sum()),
            "removed": removed,
            "collision_pairs": pairs.get(i, {}),
            "collision_range": _ranges(cell.redundant, values[np.any(cause == COLLISION, axis=1)]),
            "admissible_range": _ranges(cell.redundant, values[admissible]),
            "out_of_reach_by_mm_min": None if excess is None else round(float(excess.min()) * 1000, 3),
        })
    return records


def _collisions(cell: Cell, graph: LayeredGraph) -> tuple[LayeredGraph, dict[int, dict[str, int]]]:
    """The graph with every colliding node dropped (eq. 9), and per frame the count of colliding nodes by their
    closest pair (variant 0 standing for every turn, :meth:`LayeredGraph.geometry_values`)."""
    from .collision import scene_for

    scene = scene_for(cell)
    if scene is None:
        return graph, {}
    i, k, p = np.nonzero(graph.cause == ADMISSIBLE)
    q = graph.geometry_values(i, k, p)
    distance, pair = scene.distances(q, cutoff=scene.clearance)
    hit = np.flatnonzero(distance < scene.clearance)
    cause = graph.cause.copy()
    cause[i[hit], k[hit], p[hit]] = COLLISION
    counts: dict[int, dict[str, int]] = {}
    for n in hit:
        frame = counts.setdefault(int(i[n]), {})
        frame[pair[n]] = frame.get(pair[n], 0) + 1
    return replace(graph, cause=cause), {f: dict(sorted(c.items())) for f, c in counts.items()}


def table(d: Diagnosis) -> str:
    """One line per task frame; frames without any admissible node marked FAIL. On several redundant axes a
    range column per axis (the admissible nodes' least and largest value, in the axis's unit)."""
    if d.grid is not None:
        return _grid_table(d)
    names = d.posture_names
    lines = [f"postures: {', '.join(f'{p} {n}' for p, n in enumerate(names))}",
             f"{'frame':>5}  {'':4}  {' '.join(f'{p:>4}' for p in range(len(names)))}  {'q_p range (deg)':>15}  "
             "nodes dropped for"]
    for f in d.frames:
        counts = " ".join(f"{v:>4}" for v in f["admissible_by_posture"].values())
        mark = "FAIL" if f["q_p_admissible_deg"] is None else ""
        q_range = ("-" if f["q_p_admissible_deg"] is None
                   else f"{f['q_p_admissible_deg'][0]:.1f}..{f['q_p_admissible_deg'][1]:.1f}")
        collided = None if not f["removed"]["collision"] else "q_p {:.1f}..{:.1f}".format(*f["collision_q_p_deg"])
        lines.append(f"{f['index']:>5}  {mark:4}  {counts}  {q_range:>15}  {', '.join(_why(f, collided))}")
    lines.append(_table_end(d))
    return "\n".join(lines) + "\n"


def _why(f: dict[str, Any], collided: str | None) -> list[str]:
    """The table's "nodes dropped for" of a frame record (``collided``: where its colliding nodes lie)."""
    removed = f["removed"]
    why = [f"reach {removed['out_of_reach']}"]
    if f["out_of_reach_by_mm_min"] is not None:
        why[-1] += f" (out of reach by >= {f['out_of_reach_by_mm_min']:.1f} mm)"
    why += [f"{axis} limit {n}" for axis, n in removed["joint_limit"].items()]
    why += [f"{kind} {n}" for kind, n in removed["singularity_margin"].items()]
    if removed["collision"]:
        worst = max(f["collision_pairs"].items(), key=lambda item: (item[1], item[0]))[0]
        why.append(f"collision {removed['collision']} ({worst} most, {collided})")
    return why


def _table_end(d: Diagnosis) -> str:
    s = d.summary
    return (f"{len(s['frames_without_admissible_node'])} frame(s) without an admissible node; feasible "
            f"postures: {', '.join(s['postures_feasible']) or 'none'}")


def _range_text(ranges: dict[str, list[float]] | None) -> list[str]:
    """Per axis "lo..hi unit" of a record's ranges (``_ranges``)."""
    if ranges is None:
        return []
    return [f"{key.partition('_')[0]} {lo:.1f}..{hi:.1f} {key.partition('_')[2]}" for key, (lo, hi) in ranges.items()]


def _grid_table(d: Diagnosis) -> str:
    names = d.posture_names
    axes = d.grid_axes
    heads = [f"{a} range ({unit(a)})" for a in axes]
    width = max(4, len(str(d.grid.size)))              # a posture's admissible nodes: up to the grid's size
    lines = [f"postures: {', '.join(f'{p} {n}' for p, n in enumerate(names))}; "
             f"{d.grid.size} grid nodes ({' x '.join(axes)}) a frame",
             f"{'frame':>5}  {'':4}  {' '.join(f'{p:>{width}}' for p in range(len(names)))}  "
             + "  ".join(f"{h:>17}" for h in heads) + "  nodes dropped for"]
    for f in d.frames:
        counts = " ".join(f"{v:>{width}}" for v in f["admissible_by_posture"].values())
        mark = "FAIL" if f["admissible_nodes"] == 0 else ""
        ranges = f["admissible_range"]
        columns = ["-" if ranges is None else "{:.1f}..{:.1f}".format(*ranges[f"{a}_{unit(a)}"]) for a in axes]
        collided = ", ".join(_range_text(f["collision_range"]))
        lines.append(f"{f['index']:>5}  {mark:4}  {counts}  " + "  ".join(f"{c:>17}" for c in columns)
                     + f"  {', '.join(_why(f, collided))}")
    lines.append(_table_end(d))
    return "\n".join(lines) + "\n"


def reachability_png(d: Diagnosis) -> bytes:
    """Task index against q_p, each cell colored by its cause (admissible if any posture is); the DP path. On
    several redundant axes, the admissible set over their grid (:func:`_grid_png`)."""
    if d.grid is not None:
        return _grid_png(d)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    best = d.cause
    colors = ListedColormap(["#4caf50", "#bdbdbd", "#ef5350", "#ffb300", "#7e57c2"])
    fig, ax = plt.subplots(figsize=(10, 5))
    q = np.degrees(d.q_p)
    ax.imshow(best.T, origin="lower", aspect="auto", cmap=colors, vmin=-0.5, vmax=4.5, interpolation="nearest",
              extent=(-0.5, best.shape[0] - 0.5, q[0], q[-1]))
    if d.path is not None:
        ax.plot(d.path[0], q[d.path[1]], color="k", lw=1.5, label="DP path")
        ax.legend(loc="upper right", fontsize=8)
    failing = d.summary["frames_without_admissible_node"]
    for i in failing:
        ax.axvline(i, color="k", lw=0.6, ls=":")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors(c)) for c in range(5)]
    fig.legend(handles, CAUSE_NAMES, loc="lower center", ncol=5, fontsize=8, frameon=False)
    ax.set_xlabel("task frame")
    ax.set_ylabel("q_p = E1 [deg]")
    ax.set_title(f"{d.summary['cell']} / {d.summary['task']}: nodes by cause"
                 + (f"; {len(failing)} frames without an admissible node (dotted)" if failing else ""), fontsize=10)
    fig.subplots_adjust(bottom=0.18, top=0.92, left=0.08, right=0.98)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


SLICE_FRAMES = 4
"""Task frames whose grid reachability.png draws whole on several redundant axes: the first, the one with
the fewest admissible nodes, the middle and the last."""
_CAUSE_COLOURS = ("#4caf50", "#bdbdbd", "#ef5350", "#ffb300", "#7e57c2")


def shown_frames(d: Diagnosis) -> list[int]:
    """The task frames of reachability.png's grid panels (:data:`SLICE_FRAMES` at most, ascending)."""
    n = len(d.frames)
    admissible = np.array([f["admissible_nodes"] for f in d.frames])
    return sorted({0, int(np.argmin(admissible)), n // 2, n - 1})[:SLICE_FRAMES]


def _grid_png(d: Diagnosis) -> bytes:
    """Several redundant axes: per axis (top row) task frame against the axis's value, each cell the fraction of
    the grid's nodes at that value that are admissible (any posture), the DP path drawn; below, for each pair of
    axes and each of the :func:`shown_frames`, the grid at that frame coloured by cause (admissible where any
    node over the other axes and postures is, else the first filter that dropped them all), the DP path's node
    marked where the frame is one of its layers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LinearSegmentedColormap, ListedColormap

    grid, axes = d.grid, d.grid_axes
    counts = tuple(int(c) for c in grid.count)
    r, n = len(axes), len(d.frames)
    cause = d.cause.reshape((n,) + counts)
    samples = [np.array([to_user(a, v) for v in grid.lo[j] + grid.step[j] * np.arange(counts[j])])
               for j, a in enumerate(axes)]
    label = [f"{a} [{unit(a)}]" for a in axes]
    pairs = [(a, b) for a in range(r) for b in range(a + 1, r)]
    frames = shown_frames(d)
    path = None
    if d.path is not None:
        index = np.stack(np.unravel_index(d.path[1], counts), axis=-1)
        path = (d.path[0], np.stack([samples[j][index[:, j]] for j in range(r)], axis=-1))
    failing = d.summary["frames_without_admissible_node"]

    columns = max(r, len(frames))
    fig = plt.figure(figsize=(3.4 * columns, 3.2 * (1 + len(pairs)) + 0.8))
    spec = fig.add_gridspec(1 + len(pairs), columns, hspace=0.55, wspace=0.35, left=0.07, right=0.97, top=0.9,
                            bottom=0.12)
    share = LinearSegmentedColormap.from_list("admissible", ["#f2f2f2", _CAUSE_COLOURS[0]])
    for j in range(r):
        ax = fig.add_subplot(spec[0, j] if r == columns else spec[0, j * columns // r:(j + 1) * columns // r])
        other = tuple(1 + k for k in range(r) if k != j)
        fraction = np.mean(cause == ADMISSIBLE, axis=other)                         # (n, count_j)
        half = grid.step[j] / 2
        lo, hi = samples[j][0] - to_user(axes[j], half), samples[j][-1] + to_user(axes[j], half)
        shown = ax.imshow(fraction.T, origin="lower", aspect="auto", cmap=share, vmin=0, vmax=1,
                          interpolation="nearest", extent=(-0.5, n - 0.5, lo, hi))
        if path is not None:
            ax.plot(path[0], path[1][:, j], color="k", lw=1.2, label="DP path")
            ax.legend(loc="upper right", fontsize=7)
        for i in failing:
            ax.axvline(i, color="k", lw=0.6, ls=":")
        ax.set_xlabel("task frame", fontsize=8)
        ax.set_ylabel(label[j], fontsize=8)
        ax.set_title(f"admissible share over {' x '.join(a for k, a in enumerate(axes) if k != j)}", fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(shown, ax=ax, fraction=0.05, pad=0.02).ax.tick_params(labelsize=7)
    colours = ListedColormap(list(_CAUSE_COLOURS))
    for row, (a, b) in enumerate(pairs, start=1):
        other = tuple(1 + k for k in range(r) if k not in (a, b))
        for col, i in enumerate(frames):
            ax = fig.add_subplot(spec[row, col])
            codes = cause[i]
            worst = np.where(codes == ADMISSIBLE, 99, codes)
            image = np.where(np.any(codes == ADMISSIBLE, axis=tuple(k - 1 for k in other)), ADMISSIBLE,
                             np.min(worst, axis=tuple(k - 1 for k in other)))             # (count_a, count_b)
            extent = []
            for j in (a, b):
                half = to_user(axes[j], grid.step[j] / 2)
                extent += [samples[j][0] - half, samples[j][-1] + half]
            ax.imshow(image.T, origin="lower", aspect="auto", cmap=colours, vmin=-0.5, vmax=4.5,
                      interpolation="nearest", extent=tuple(extent))
            if path is not None and i in set(int(k) for k in path[0]):
                at = path[1][list(path[0]).index(i)]
                ax.plot([at[a]], [at[b]], marker="x", color="k", ms=8, mew=2)
            ax.set_xlabel(label[a], fontsize=8)
            ax.set_ylabel(label[b], fontsize=8)
            ax.set_title(f"frame {i}: {d.frames[i]['admissible_nodes']} admissible nodes", fontsize=8)
            ax.tick_params(labelsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours(c)) for c in range(5)]
    fig.legend(handles + [plt.Line2D([], [], color="k", marker="x", ls="", mew=2)], list(CAUSE_NAMES) + ["DP path"],
               loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle(f"{d.summary['cell']} / {d.summary['task']}: admissible nodes over the grid of "
                 f"{' x '.join(axes)} ({grid.size} nodes a frame)"
                 + (f"; {len(failing)} frames without an admissible node (dotted)" if failing else ""), fontsize=10)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()
