"""Plies: reading, batch planning (cores and a Dask cluster), linking moves, one program and one CAN stream."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.errors import TaskError
from fiberpost.ply import course_csv, read_ply, turned_courses, write_ply_folder


@pytest.fixture(scope="module")
def three(tmp_path_factory, kr210):
    """Three turns of the bundled helix, 30 degrees apart round the mandrel, as a ply folder."""
    from fiberpost.task import read_task

    folder = tmp_path_factory.mktemp("ply") / "three"
    return write_ply_folder(folder, turned_courses(read_task(kr210.default_task), 3, 30.0))


@pytest.fixture(scope="module")
def planned(three, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "jobs2"
    run = fiberpost("ply", "kr210-mandrel", str(three), "-o", str(out), "--jobs", "2", "--can")
    assert run.returncode == 0, run.stderr
    return out, run


def test_read_ply_folder_and_course_column(tmp_path, three):
    folder = read_ply(three)
    assert [c.name for c in folder.courses] == ["helix45_001", "helix45_002", "helix45_003"]
    # The same courses in one CSV with a course column and explicit events.
    rows = ["course,event,x,y,z,nx,ny,nz,tx,ty,tz"]
    for task in folder.courses:
        lines = course_csv(task).splitlines()[1:]
        rows += [f"{task.name},{'feed' if n == 0 else 'cut' if n == len(lines) - 1 else ''},{line}"
                 for n, line in enumerate(lines)]
    (tmp_path / "ply.csv").write_text("\n".join(rows) + "\n")
    one = read_ply(tmp_path / "ply.csv")
    assert [c.name for c in one.courses] == [c.name for c in folder.courses]
    for a, b in zip(one.courses, folder.courses):
        np.testing.assert_allclose(a.frames, b.frames, atol=1e-6)    # 6 decimals written again


@pytest.mark.parametrize("edit, message", [
    (lambda rows: rows[:2] + [rows[2].replace(",,", ",cut,", 1)] + rows[3:], "only possible on the course's last"),
    (lambda rows: rows[:2] + [rows[2].replace(",,", ",glue,", 1)] + rows[3:], "unknown event 'glue'"),
    (lambda rows: rows + [rows[1]], "continues after another course"),
    (lambda rows: [rows[0].replace("course,", "lane,")] + rows[1:], "needs a 'course' column"),
    (lambda rows: rows[:1] + [rows[1].replace("helix45_001", "a/b", 1)] + rows[2:], r"bad.csv:2: course name 'a/b'"),
    (lambda rows: rows[:3] + [",".join(rows[3].split(",")[:2] + ["nan"] + rows[3].split(",")[3:])] + rows[4:],
     r"bad.csv:4: column 'x'"),
])
def test_ply_file_errors_name_the_line(tmp_path, three, edit, message):
    folder = read_ply(three)
    rows = ["course,event,x,y,z,nx,ny,nz,tx,ty,tz"]
    for task in folder.courses[:2]:
        rows += [f"{task.name},,{line}" for line in course_csv(task).splitlines()[1:]]
    (tmp_path / "bad.csv").write_text("\n".join(edit(rows)) + "\n")
    with pytest.raises(TaskError, match=message):
        read_ply(tmp_path / "bad.csv")


def test_ply_end_to_end(planned, three, kr210):
    out, run = planned
    summary = json.loads((out / "summary.json").read_text())
    assert summary["courses"] == 3 and len(summary["links"]) == 2 and summary["collision_checked"]
    assert summary["ply_time_s"] == pytest.approx(summary["lay_up_time_s"] + summary["linking_time_s"], abs=1e-5)
    for course in summary["per_course"]:
        assert 3.2 < course["course_time_s"] < 3.4 and course["velocity_ratio_max"] <= 1.0
    for link in summary["links"]:
        assert link["clearance_min_mm"] >= 10.0 and link["time_s"] >= link["bound_s"] > 0
        assert link["ratio"] == pytest.approx(link["time_s"] / link["bound_s"], abs=1e-4)
    assert summary["linking_bound_s"] == pytest.approx(sum(link["bound_s"] for link in summary["links"]), abs=1e-5)
    assert "timing_s" not in summary and "planned in" in run.stdout and "s wall" in run.stdout
    assert "ply three: 3 courses" in run.stdout and "planning 3 courses and their links" in run.stderr
    assert (out / "replay.html").read_text().count('"kind":"link"') == 2          # the links, another colour
    # Every file checks on its own: courses against the limits, links as linking moves.
    for csv in sorted((out / "courses").glob("*.csv")):
        check = fiberpost("check", str(csv), "--cell", "kr210-mandrel", "--task",
                          str(three / (csv.stem.split("_", 1)[1] + ".csv")))
        assert check.returncode == 0, check.stderr
    links = sorted((out / "links").glob("*.csv"))
    assert [p.name for p in links] == ["1-2.csv", "2-3.csv"]             # one continuous move per link
    for csv in links:
        check = fiberpost("check", str(csv), "--cell", "kr210-mandrel", "--link")
        assert check.returncode == 0, check.stderr
    can = fiberpost("can-check", str(out / "can" / "ply.log"), "--cell", "kr210-mandrel")
    assert can.returncode == 0, can.stderr
    # The one drive, the positioner's E1: one stream, can/ply.log, and one record (no "axes").
    assert sorted(p.name for p in (out / "can").iterdir()) == ["ply.log"]
    assert summary["can"]["file"] == "can/ply.log" and summary["can"]["node_id"] == 1 and "axes" not in summary["can"]


def test_ply_program_reads_back_as_the_timeline(planned, kr210):
    # The KRL program (main + a part per course), parsed back, is the ply's timeline: every course and linking
    # move, knot by knot, within the printed decimals (0.0005 deg, 1e-6 s per segment).
    from fiberpost.ply import Timeline
    from fiberpost.post import krl
    from fiberpost.trajectory import read_trajectory_csv

    out, _ = planned
    files = {p.name: p.read_text() for p in (out / "krl").iterdir()}
    program = krl.read(files, "FP_HELIX45", kr210.axes)
    courses = [read_trajectory_csv(p, kr210.axes) for p in sorted((out / "courses").glob("*.csv"))]
    pieces = [courses[0]]
    for k in range(1, 3):
        pieces += [read_trajectory_csv(out / "links" / f"{k}-{k + 1}.csv", kr210.axes), courses[k]]
    timeline = Timeline(tuple(pieces))
    assert len(program.t) == len(timeline.t)
    np.testing.assert_allclose(program.t, timeline.t, atol=1e-6 * len(timeline.t))
    np.testing.assert_allclose(np.degrees(program.q), np.degrees(timeline.q), atol=5e-4)
    src2 = files["FP_HELIX45_2.src"]
    assert src2.index("Link from course 1 to course 2, one timed move") < src2.index("feed on") < src2.index(
        "The course, knots") < src2.index("cut, feed off")


def _planned_pieces(planned, kr210):
    from types import SimpleNamespace

    from fiberpost.trajectory import read_trajectory_csv

    out, _ = planned
    courses = [read_trajectory_csv(p, kr210.axes) for p in sorted((out / "courses").glob("*.csv"))]
    links = [SimpleNamespace(trajectory=read_trajectory_csv(out / "links" / f"{k}-{k + 1}.csv", kr210.axes))
             for k in range(1, len(courses))]
    return courses, links


@pytest.mark.parametrize("target", ["krl", "rapid"])
def test_ply_parts_longer_than_the_limit_are_split_as_one_course_is(planned, kr210, target):
    # With --max-lines below a part's length, KRL splits a ply part where the motion stops (between the link,
    # which ends at rest, and the course) and RAPID also within the course at any knot; the program read back
    # is still the timeline, and every file keeps to the limit.
    from fiberpost.ply import Timeline
    from fiberpost.post import PostOptions, krl, post_ply, rapid

    import dataclasses

    courses, links = _planned_pieces(planned, kr210)
    limit = 260 if target == "krl" else 120
    cell = kr210 if target == "krl" else dataclasses.replace(    # RAPID names its outputs
        kr210, controller={**kr210.controller, "signals": {"feed": "doFeed", "cut": "doCut"}})
    _, whole = post_ply(cell, courses, links, target)
    _, split = post_ply(cell, courses, links, target, PostOptions(max_lines=limit))
    assert len(split) > len(whole)
    assert max(text.count("\n") for text in split.values()) <= limit
    timeline = Timeline(tuple(x for pair in zip(courses, [l.trajectory for l in links] + [None]) for x in pair
                              if x is not None))
    if target == "krl":
        program = krl.read(split, "FP_HELIX45", kr210.axes)
    else:
        program = rapid.read_modules(split, "FP_HELIX45", kr210.robot_dof)
    np.testing.assert_allclose(program.t, timeline.t, atol=1e-6 * len(timeline.t))
    np.testing.assert_allclose(np.degrees(program.q), np.degrees(timeline.q), atol=5e-4)


def test_the_programs_first_approach_and_last_retract_are_checked(planned, kr210):
    # The program's first approach (onto course 1) and last retract (off course 3) are straight joint moves at
    # a safe speed: a ball on either is found, and the program refused naming the pair; without it both are
    # the plain points approach_mm along tool -Z.
    from fiberpost.collision import scene_for
    from fiberpost.post import PostError, PostOptions, post_ply
    from fiberpost.post.base import end_point, lifted_point, posture_of

    courses, links = _planned_pieces(planned, kr210)
    for q in (courses[0].q[0], courses[-1].q[-1]):
        posture = posture_of(kr210, q)
        plain = lifted_point(kr210, q, posture)
        assert np.allclose(end_point(kr210, q, posture, scene_for(kr210)), plain)
        cell = _with_ball(kr210, (plain + q) / 2, "ball")
        with pytest.raises(PostError, match=r"no clear approach or retract move .*head / ball"):
            post_ply(cell, courses, links, "krl")
        post_ply(cell, courses, links, "krl", PostOptions(collision=False))   # --no-collision: not checked


def test_ply_output_is_the_same_on_one_core_and_on_a_dask_cluster(planned, three, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, _ = planned
    serial = fiberpost("ply", "kr210-mandrel", str(three), "-o", str(tmp_path / "one"), "--jobs", "1", "--quiet",
                       "--can")
    assert serial.returncode == 0, serial.stderr
    assert "planning" not in serial.stderr
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) \
            as cluster:
        dask = fiberpost("ply", "kr210-mandrel", str(three), "-o", str(tmp_path / "dask"), "--scheduler",
                         cluster.scheduler_address, "--quiet", "--can")
    assert dask.returncode == 0, dask.stderr

    def tree(root: Path) -> dict[str, bytes]:
        """Every file, byte for byte (summary.json holds no wall times)."""
        return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}

    assert tree(tmp_path / "one") == tree(out) == tree(tmp_path / "dask")


def _link_ends(planned, kr210):
    from fiberpost.trajectory import read_trajectory_csv

    out, _ = planned
    courses = [read_trajectory_csv(p, kr210.axes) for p in sorted((out / "courses").glob("*.csv"))]
    return courses[0].q[-1], courses[1].q[0]


def _with_ball(cell, q, name):
    """The cell with a 60 mm ball where its head is at axis values q (250 mm out from the flange)."""
    import dataclasses

    from fiberpost.kinematics import forward

    head = (cell.robot_base @ forward(cell, q[None, :-1]))[0] @ np.array([0, 0, 0.25, 1])
    ball = {"name": name, "frame": "world", "shape": "sphere", "radius": 60.0,
            "xyz": (head[:3] * 1000).tolist(), "abc": [0.0, 0.0, 0.0]}
    return dataclasses.replace(cell, collision={**cell.collision, "fixtures": [*cell.collision["fixtures"], ball]})


def test_a_link_goes_round_an_obstacle_on_its_path(planned, kr210):
    from fiberpost.check import check_link
    from fiberpost.collision import scene_for
    from fiberpost.ply.links import plan_link

    q_end, q_start = _link_ends(planned, kr210)
    free = plan_link(kr210, q_end, q_start, scene_for(kr210), "1 -> 2").trajectory
    assert check_link(free, kr210).ok
    # A ball where the head passes half way: the link as it was now collides with it ...
    cell = _with_ball(kr210, free.spline()(free.duration / 2), "ball")
    blocked = check_link(free, cell)
    assert any(v.startswith("collision clearance") and "/ ball" in v for v in blocked.violations)
    # ... and the link planned with it goes another way, passing check --link (limits, lifts along the tool
    # axis, every pair at least the clearance apart on the edge bound's samples, the ball included).
    around = plan_link(cell, q_end, q_start, scene_for(cell), "1 -> 2")
    result = check_link(around.trajectory, cell)
    assert result.ok, result.violations
    assert around.clearance_min >= scene_for(cell).clearance and result.clearance[0] >= scene_for(cell).clearance
    assert around.trajectory.q.shape != free.q.shape or not np.allclose(around.trajectory.q, free.q)


def test_a_link_whose_way_is_blocked_is_refused(planned, kr210):
    from fiberpost.collision import scene_for
    from fiberpost.errors import PlanningError
    from fiberpost.ply.links import plan_link

    q_end, q_start = _link_ends(planned, kr210)
    # A ball on the head where the course ends: no way out, every way is tried and the refusal names the pair.
    cell = _with_ball(kr210, q_end, "ball 9")
    with pytest.raises(PlanningError, match=r"link 1 -> 2: no clear linking move.*head / ball 9"):
        plan_link(cell, q_end, q_start, scene_for(cell), "1 -> 2")


def test_a_failing_course_is_named_and_nothing_is_written(tmp_path, three):
    folder = tmp_path / "ply"
    folder.mkdir()
    for p in sorted(three.iterdir()):
        (folder / p.name).write_text(p.read_text())
    lines = (folder / "helix45_002.csv").read_text().splitlines()
    lines[5] = "9000,0,0,0,0,1,1,0,0"
    (folder / "helix45_002.csv").write_text("\n".join(lines) + "\n")
    run = fiberpost("ply", "kr210-mandrel", str(folder), "-o", str(tmp_path / "out"), "--quiet", "--jobs", "2")
    assert run.returncode == 1 and "1 of 3 courses" in run.stderr and "course 2 (helix45_002)" in run.stderr
    assert not (tmp_path / "out").exists()


def test_links_check_the_roller_off_the_part_and_need_a_lift(planned, kr210):
    import dataclasses

    from fiberpost.collision import scene_for
    from fiberpost.errors import PlanningError
    from fiberpost.ply.links import plan_link
    from fiberpost.trajectory import read_trajectory_csv

    scene = scene_for(kr210)
    assert "roller / part" not in scene.pair_names() and "roller / part" in scene.off_the_part().pair_names()
    out, _ = planned
    courses = [read_trajectory_csv(p, kr210.axes) for p in sorted((out / "courses").glob("*.csv"))]
    flat = dataclasses.replace(kr210, approach=0.0)
    with pytest.raises(PlanningError, match=r"approach_mm is 0; linking courses needs the head lifted"):
        plan_link(flat, courses[0].q[-1], courses[1].q[0], scene, "1 -> 2")


def test_write_ply_replaces_an_earlier_larger_ply_whole(tmp_path):
    from fiberpost.errors import FiberpostError
    from fiberpost.ply import write_ply

    out = tmp_path / "out"
    write_ply(out, {"courses": {"1_a.csv": "a", "2_b.csv": "b", "3_c.csv": "c"}}, {"ply": "big"}, None)
    write_ply(out, {"courses": {"1_a.csv": "a", "2_b.csv": "b"}}, {"ply": "p"}, None)
    assert sorted(p.name for p in (out / "courses").iterdir()) == ["1_a.csv", "2_b.csv"]
    assert json.loads((out / "summary.json").read_text()) == {"ply": "p"}
    # A folder fiberpost did not write is refused, whole, unless forced.
    mine = tmp_path / "mine"
    (mine / "courses").mkdir(parents=True)
    (mine / "notes.txt").write_text("the user's")
    with pytest.raises(FiberpostError, match="was not written by fiberpost"):
        write_ply(mine, {"courses": {"1_a.csv": "a"}}, {"ply": "p"}, None)
    assert (mine / "notes.txt").read_text() == "the user's"
    # Forced, it writes beside the user's files and never over them: their own courses/ is a clash, refused.
    with pytest.raises(FiberpostError, match="courses: exists and was not written by fiberpost"):
        write_ply(mine, {"courses": {"1_a.csv": "a"}}, {"ply": "p"}, None, force=True)
    (mine / "courses").rmdir()
    write_ply(mine, {"courses": {"1_a.csv": "a"}}, {"ply": "p"}, None, force=True)
    assert (mine / "notes.txt").read_text() == "the user's" and (mine / "courses" / "1_a.csv").read_text() == "a"


def test_a_link_that_cannot_be_made_is_not_chosen_again():
    """The variants' Viterbi choice (fiberpost.ply.variants.choose) never picks a refused link, and otherwise
    keeps its optimum; three courses of one axis, two variants each (as planned, and a turn up)."""
    from fiberpost.ply.variants import choose

    class OneAxis:                     # the one thing choose() asks of a cell
        def limit_arrays(self):
            return {"velocity": np.array([1.0]), "acceleration": np.array([1.0])}

    def ends(first, last):
        return np.array(first, dtype=float)[:, None], np.array(last, dtype=float)[:, None]

    courses = [ends([0.0, 6.0], [1.0, 7.0]), ends([1.0, 7.0], [2.0, 8.0]), ends([2.0, 8.0], [3.0, 9.0])]
    assert choose(OneAxis(), courses) == [0, 0, 0]
    assert choose(OneAxis(), courses, frozenset({(0, 0, 0)})) == [1, 1, 1]      # the cheapest way round it
    assert choose(OneAxis(), courses, frozenset({(1, 0, 0)})) == [1, 1, 1]


def test_a_ply_larger_than_a_controller_holds_is_split_into_programs(planned, kr210, monkeypatch):
    # With the controller's program memory lowered to 60 kB, the 3-course ply's KRL becomes programs run one
    # after another, each within the limit, each after the first starting with a block coincidence move where
    # the previous one ends (no motion); read back in order, they are the timeline.
    from fiberpost.ply import Timeline
    from fiberpost.post import krl, post_ply

    courses, links = _planned_pieces(planned, kr210)
    _, whole = post_ply(kr210, courses, links, "krl")
    monkeypatch.setattr(krl, "PROGRAM_BYTES", 60_000)
    _, split = post_ply(kr210, courses, links, "krl")
    mains = sorted(n for n in split if n.count("_") == 2 and n.endswith(".src"))
    assert "FP_HELIX45.src" not in split and mains == [f"FP_HELIX45_{j + 1}.src" for j in range(len(mains))]
    assert len(mains) >= 2 and sum(len(t) for t in whole.values()) > 60_000
    for j in range(1, len(mains) + 1):
        own = {n: t for n, t in split.items() if n.startswith(f"FP_HELIX45_{j}")}
        assert sum(len(t.encode()) for t in own.values()) <= 60_000
        assert f"Program {j} of {len(mains)} of the ply" in split[f"FP_HELIX45_{j}.src"]
    second = split["FP_HELIX45_2_1.src"]
    assert second.index("; where the previous program ends") < second.index("Link from course")
    timeline = Timeline(tuple(x for pair in zip(courses, [l.trajectory for l in links] + [None]) for x in pair
                              if x is not None))
    program = krl.read(split, "FP_HELIX45", kr210.axes)
    np.testing.assert_allclose(program.t, timeline.t, atol=1e-6 * len(timeline.t))
    np.testing.assert_allclose(np.degrees(program.q), np.degrees(timeline.q), atol=5e-4)
