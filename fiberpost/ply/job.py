"""A whole ply: every course planned (in parallel), the linking moves between them, one program and one CAN
stream for the ply, and its summary; everything checked before anything is written."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..cell import Cell
from ..collision import scene_for
from ..errors import PlanningError
from ..parallel import can_fan_out, fan_out
from ..placement import placement_record
from ..planning.planner import PlanOptions
from ..trajectory import Trajectory, scaled_trajectory
from .courses import CourseResult, Progress, plan_courses
from .links import Link, plan_link
from .read import Ply


@dataclass(frozen=True, eq=False)
class Timeline:
    """Rest-to-rest trajectories played one after another: the ply's motion in time.

    Looks like a :class:`~fiberpost.trajectory.Trajectory` to what samples it
    (``duration``, ``t``, ``spline()``): each piece's clamped spline over its
    own time span; consecutive pieces meet at rest in the same axis values.
    A ply's timeline is course, link, course, ..., link, course: the courses are
    the pieces at even places.
    """

    pieces: tuple[Trajectory, ...]

    @property
    def course_starts(self) -> tuple[float, ...]:
        """The start of every course (the pieces at even places): where the robot pulses sync and the CAN
        stream waits for it (:func:`fiberpost.canbus.stream.stream_courses`)."""
        return tuple(float(o) for o in self.offsets[:-1:2])

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum([p.duration for p in self.pieces])])

    @property
    def duration(self) -> float:
        return float(self.offsets[-1])

    @property
    def t(self) -> np.ndarray:
        return np.concatenate([self.pieces[0].t[:1]] + [p.t[1:] - p.t[0] + o
                                                         for p, o in zip(self.pieces, self.offsets)])

    @property
    def q(self) -> np.ndarray:
        """The knots' axis values, each junction once (as :attr:`t`)."""
        return np.concatenate([self.pieces[0].q[:1]] + [p.q[1:] for p in self.pieces])

    def spline(self):
        splines = [p.spline() for p in self.pieces]
        offsets = self.offsets

        def evaluate(t, nu: int = 0):
            t = np.atleast_1d(np.asarray(t, dtype=float))
            which = np.clip(np.searchsorted(offsets, t, side="right") - 1, 0, len(splines) - 1)
            out = np.empty((len(t), self.pieces[0].q.shape[1]))
            for k in np.unique(which):
                sel = which == k
                out[sel] = splines[k](np.minimum(t[sel] - offsets[k] + self.pieces[k].t[0], self.pieces[k].t[-1]), nu)
            return out

        return evaluate


@dataclass(frozen=True, eq=False)
class PlyPlan:
    """Every course's result, the links between consecutive courses, the ply's timeline, its summary (what
    summary.json holds: the same for the same input, wherever it was planned) and the wall times of the
    planning's stages (s; courses, variants, links, total), which summary.json leaves out for that reason."""

    ply: Ply
    courses: tuple[CourseResult, ...]
    links: tuple[Link, ...]
    timeline: Timeline
    summary: dict[str, Any] = field(default_factory=dict)
    timing_s: dict[str, float] = field(default_factory=dict)


RECHOOSE_ROUNDS = 8   # choices of the variants made anew around links that cannot be made (or are slow)
RECHOOSE_ABOVE = 1.3  # a link slower than this many times its bound has the variants around it chosen anew


def plan_ply(cell: Cell, ply: Ply, options: PlanOptions = PlanOptions(), jobs: int | None = None,
             scheduler: str | None = None, progress: Progress | None = None) -> PlyPlan:
    """Plan every course of the ply and link them; raise PlanningError naming every course that failed. With
    ``options.speed_scale`` F < 1 every course and every link is re-timed by F (knot times / F)."""
    t0 = time.perf_counter()
    total = 2 * len(ply.courses) - 1                  # the bar counts courses and links
    counted = None if progress is None else (lambda done, _, name: progress(done, total, name))
    courses = plan_courses(cell, list(ply.courses), options, jobs, scheduler, counted)
    failed = [c for c in courses if c.error is not None]
    if failed:
        raise PlanningError(f"{len(failed)} of {len(courses)} courses of ply {ply.name} cannot be planned; "
                            "nothing written:\n" + "\n".join(f"  course {c.index + 1} ({c.name}): {c.error}"
                                                             for c in failed))
    t1 = time.perf_counter()
    local_jobs = jobs if scheduler is None else None
    planned = courses
    memo: dict = {}
    courses, chosen = neighbourly(cell, ply, planned, options, local_jobs, memo=memo)
    t_variants = time.perf_counter()
    scene = scene_for(cell) if options.collision else None
    linked = [0]

    def link_done(_) -> None:
        linked[0] += 1
        if progress is not None:
            progress(len(courses) + min(linked[0], len(courses) - 1), total,
                     f"link {min(linked[0], len(courses) - 1)} of {len(courses) - 1}")

    # A link that cannot be made between the chosen variants, or that takes more than RECHOOSE_ABOVE times its
    # bound (a detour round the part), is refused and the variants chosen anew, until no link is left so, or
    # no other choice is left, or after RECHOOSE_ROUNDS choices; the choice whose links are all made and take
    # the least time together is kept (laying takes as long whatever the variants).
    made: dict[tuple, Link | str] = {}
    refused: set[tuple] = set()
    best = None
    rounds = 0
    while True:
        keys = [(k, chosen[k], chosen[k + 1]) for k in range(len(courses) - 1)]
        todo = [k for k, key in enumerate(keys) if key not in made]
        for k, found in zip(todo, _plan_links(cell, courses, todo, scene, local_jobs, link_done)):
            made[keys[k]] = found
        failed = [key for key in keys if isinstance(made[key], str)]
        if not failed:
            linking = sum(made[key].duration for key in keys)
            if best is None or linking < best[0]:
                best = (linking, courses, keys)
        slow = [key for key in keys if not isinstance(made[key], str)
                and made[key].duration > RECHOOSE_ABOVE * made[key].bound]
        again = [key for key in failed + slow if key not in refused]
        if not again or rounds == RECHOOSE_ROUNDS:
            break
        rounds += 1
        refused.update(again)
        courses, chosen = neighbourly(cell, ply, planned, options, local_jobs, frozenset(refused), memo)
    if best is None:
        raise PlanningError(f"{len(failed)} of {len(keys)} links cannot be made clear; nothing written:\n"
                            + "\n".join(f"  {made[key]}" for key in failed))
    _, courses, keys = best
    links = tuple(_scaled_link(made[key], options.speed_scale) for key in keys)
    pieces: list[Trajectory] = []
    for k, course in enumerate(courses):
        if k:
            pieces.append(links[k - 1].trajectory)
        pieces.append(course.trajectory)
    timeline = Timeline(tuple(pieces))
    t2 = time.perf_counter()
    lay_up = sum(c.trajectory.duration for c in courses)
    linking = sum(link.duration for link in links)
    warnings = [f"course {c.index + 1} ({c.name}): closest pair {c.figures['clearance_min_mm']:.1f} mm apart"
                for c in courses if c.figures["clearance_min_mm"] is not None
                and c.figures["clearance_min_mm"] < 2 * (scene.clearance * 1000 if scene else 0)]
    summary = {
        "ply": ply.name, "cell": cell.name, "courses": len(courses),
        "placement": placement_record(ply.courses[0]),
        "ply_time_s": round(timeline.duration, 6), "lay_up_time_s": round(lay_up, 6),
        "linking_time_s": round(linking, 6),
        "per_course": [dict(index=c.index + 1, name=c.name,
                            **{k: v for k, v in c.figures.items() if k != "plan_s"}) for c in courses],
        "links": [{"from": k + 1, "to": k + 2, "time_s": round(link.duration, 6),
                   "bound_s": round(link.bound, 6), "ratio": round(link.duration / link.bound, 4) if link.bound else None,
                   "knots": link.trajectory.knots, "lift_mm": round(link.lift * 1000, 3),
                   "chord_mm": round(link.chord * 1000, 3), "shaped": link.shaped,
                   "clearance_min_mm": None if link.clearance_min is None else round(link.clearance_min * 1000, 3),
                   "pair": link.pair} for k, link in enumerate(links)],
        "linking_bound_s": round(sum(link.bound for link in links), 6),
        "warnings": warnings,
        "collision_checked": bool(options.collision),
        "speed_scale": options.speed_scale,
    }
    timing = {"courses": t1 - t0, "variants": t_variants - t1, "links": t2 - t_variants, "total": t2 - t0}
    return PlyPlan(ply, tuple(courses), links, timeline, summary, timing)


def _scaled_link(link: Link, factor: float) -> Link:
    """The link re-timed like the courses (every knot time / F, :func:`~fiberpost.trajectory.scaled_trajectory`):
    its path, lift, chord and clearance stay; its lower bound is the one at the scaled limits (velocities F,
    accelerations F^2 times the cell's), bound / F, so its ratio stays."""
    if factor == 1:
        return link
    return replace(link, trajectory=scaled_trajectory(link.trajectory, factor), bound=link.bound / factor)


def neighbourly(cell: Cell, ply: Ply, courses: list[CourseResult], options: PlanOptions, jobs: int | None,
                refused: frozenset[tuple] = frozenset(), memo: dict | None = None) -> tuple[list[CourseResult], list]:
    """The courses in the variants (:mod:`fiberpost.ply.variants`) that make the links' bounds least, and each
    one's variant, each flipped course that is chosen checked as its course was (collisions included, on
    ``jobs`` workers); one that fails is not offered again and the choice is made anew. ``refused``: links
    (k, variant of course k, variant of course k + 1) that cannot be made, not chosen again; ``memo`` keeps the
    flip checks from one call to the next."""
    import os

    from ..kinematics import posture_names
    from .variants import apply, choose, course_variants, flip_exists

    trajectories = [c.trajectory for c in courses]
    memo = {} if memo is None else memo
    if "flip_ok" not in memo:
        memo["flip_ok"] = [flip_exists(cell, t) for t in trajectories]
        memo["checked"] = [False] * len(courses)
    flip_ok, checked = memo["flip_ok"], memo["checked"]
    jobs = jobs or os.cpu_count() or 1
    while True:
        variants = [course_variants(cell, t, ok) for t, ok in zip(trajectories, flip_ok)]
        runs = [[apply(cell, t, v) for v in vs] for t, vs in zip(trajectories, variants)]
        ends = [(np.stack([r.q[0] for r in rs]), np.stack([r.q[-1] for r in rs])) for rs in runs]
        barred = frozenset((k, variants[k].index(a), variants[k + 1].index(b)) for k, a, b in refused
                           if a in variants[k] and b in variants[k + 1])
        pick = choose(cell, ends, barred)
        doubt = [k for k, i in enumerate(pick) if variants[k][i].flip and not checked[k]]
        if not doubt:
            break
        state = (cell, [ply.courses[k] for k in doubt], [runs[k][pick[k]] for k in doubt], options.collision)
        if can_fan_out(jobs, len(doubt)):
            clear = fan_out(_flip_clear, state, len(doubt), jobs)
        else:
            clear = [_flip_clear(state, n) for n in range(len(doubt))]
        for k, ok in zip(doubt, clear):
            checked[k] = True
            flip_ok[k] = flip_ok[k] and ok
    names = posture_names(cell)
    out = []
    for k, course in enumerate(courses):
        variant = variants[k][pick[k]]
        figures = dict(course.figures, turns=list(variant.turns), wrist_flipped=variant.flip)
        if variant.flip:
            figures["posture"] = names[(names.index(course.figures["posture"]) + len(names) // 2) % len(names)]
        out.append(replace(course, trajectory=runs[k][pick[k]], figures=figures))
    return out, [variants[k][i] for k, i in enumerate(pick)]


def _flip_clear(state: tuple, n: int) -> bool:
    """Whether flipped course n passes the check its course passed (limits, task, collisions)."""
    from ..check import check_trajectory

    cell, tasks, trajectories, collision = state
    return check_trajectory(trajectories[n], cell, tasks[n], collision=collision).ok


def _link(state: tuple, n: int) -> Link | str:
    cell, courses, scene, which = state
    a, b = courses[which[n]], courses[which[n] + 1]
    try:
        return plan_link(cell, a.trajectory.q[-1], b.trajectory.q[0], scene,
                         f"{a.index + 1} ({a.name}) -> {b.index + 1} ({b.name})")
    except PlanningError as exc:
        return str(exc)


def _plan_links(cell: Cell, courses: list[CourseResult], which: list[int], scene, jobs: int | None,
                done) -> list[Link | str]:
    """The links from course k to k + 1 for k in ``which``, on ``jobs`` forked workers (default every core):
    each a Link, or the error that says why it cannot be made."""
    import os

    jobs = jobs or os.cpu_count() or 1
    state = (cell, courses, scene, which)
    if can_fan_out(jobs, len(which)):
        return fan_out(_link, state, len(which), jobs, done)
    found = []
    for n in range(len(which)):
        found.append(_link(state, n))
        done(found[-1])
    return found


def ply_stream(cell: Cell, result: PlyPlan, warn=None, axis: str = "E1"):
    """``axis``'s CAN stream (CiA 402 CSP) over the ply's whole timeline, checked (:func:`ply_streams`); None
    without a drive table for it."""
    if cell.drive_of(axis) is None:
        return None
    from ..canbus.record import drive_stream

    return drive_stream(cell, result.timeline, axis, _named_courses(result), "the ply's CAN stream", warn)[0]


def ply_streams(cell: Cell, result: PlyPlan, can: bool = False, warn=None) -> tuple[dict[str, list], dict | None]:
    """The ply's CAN streams over its whole timeline, one per drive streamed as ``run`` streams a course's
    (every axis on its own drive, with ``can`` every axis with a drive table), each checked against its own
    drive: can/ file name -> frames (``ply.log`` for a cell whose one drive is the positioner's E1,
    ``<axis>.log`` otherwise), and summary.json's ``can`` record (None when no drive is streamed).

    Each stream waits for the sync trigger before every course (the robot pulses sync at each course's first
    timed block) and its timeline restarts there; the link after a course follows it without a wait (the
    robot runs it on). So the drift budget is per course: refused when a course is beyond it and the axis is
    on its own drive, else ``warn`` gets it and the record says ``within: false``.
    """
    from ..canbus.record import drive_streams

    return drive_streams(cell, result.timeline, _named_courses(result), can, "the ply's CAN stream", "ply.log",
                         warn)


def _named_courses(result: PlyPlan) -> list[tuple[str, Trajectory]]:
    return [(f"course {c.index + 1} ({c.name})", c.trajectory) for c in result.courses]

