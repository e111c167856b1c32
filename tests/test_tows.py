"""Tows cut and added mid-course (issue 24): the process course, every tow end placed on the timed trajectory,
KRL spline triggers that land them, and the checks that catch a moved trigger, a delay left out, a short tow.

One plan of the bundled staggered drop (cells/kr210-mandrel/helix45_drop.csv: 8 tows, tows 1..7 cut one by
one, 1 and 2 added back) on the bundled KR 210 cell's head (120 mm cutter-to-nip, 150 mm feed-to-nip, 20/30 ms,
300 mm/s, 150 mm shortest tow) serves the module.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

import fiberpost as fp
from fiberpost.cellload import load_cell
from fiberpost.check import check_trajectory
from fiberpost.cli import main
from fiberpost.errors import CellError, TaskError
from fiberpost.post import post_program, program_process_problems
from fiberpost.post.krl import read as read_krl
from fiberpost.tows import (EVENT_TOLERANCE, actuation_at, arc_length, motion, process_course, process_trajectory,
                            tow_ends, tow_switches)
from fiberpost.trajectory import trajectory_csv

from fiberpost.resources import cells_dir

COURSE = cells_dir() / "kr210-mandrel" / "helix45_drop.csv"
NAME = "FP_HELIX45"


@pytest.fixture(scope="module")
def drop(kr210):
    task = fp.read_task(COURSE)
    return task, fp.plan(kr210, task, with_baselines=False)


def test_the_course_reads_its_tow_ends(kr210):
    ends = tow_ends(fp.read_task(COURSE), kr210.head)
    assert [(e.tow, e.kind, e.frame) for e in ends if e.frame not in (0, 99)] == [
        (1, "cut", 30), (2, "cut", 34), (3, "cut", 38), (4, "cut", 42), (5, "cut", 46), (6, "cut", 50),
        (7, "cut", 54), (1, "add", 70), (2, "add", 70)]
    assert sum(e.kind == "add" and e.frame == 0 for e in ends) == 8
    assert sorted(e.tow for e in ends if e.frame == 99) == [1, 2, 8]


def test_the_process_course_runs_on_the_course_with_leads_and_windows(kr210):
    task = fp.read_task(COURSE)
    process = process_course(kr210, task)
    head = kr210.head
    # The written frames stand unchanged among the process course's.
    np.testing.assert_array_equal(process.task.frames[process.rows], task.frames)
    # The lead-in covers the first feeds (150 mm before the first frame), their window and delay.
    first_act = -head.add_to_nip
    assert process.lead_in >= -first_act + head.cut_window
    assert process.arc[0] == pytest.approx(-process.lead_in, abs=1e-12)
    # Every added frame lies on the course polyline (or the leads' straight lines): the polyline is the same.
    arc = arc_length(process.task.frames[:, :3, 3])
    np.testing.assert_allclose(arc - arc[0], process.arc - process.arc[0], atol=1e-9)
    # The windows are segments at the cutting speed, and nothing else is slowed.
    middle = (process.arc[:-1] + process.arc[1:]) / 2
    inside = np.zeros(len(middle), dtype=bool)
    for lo, hi in process.windows():
        assert np.min(np.abs(process.arc - lo)) < 1e-3 and np.min(np.abs(process.arc - hi)) < 1e-3
        inside |= (middle > lo) & (middle < hi)
    feed = process.task.feed
    assert np.all(feed[inside] == head.cut_speed_max)
    assert np.all(np.isinf(feed[~inside]))
    assert process.geometry.feed is None


def test_every_tow_end_lands_where_cam_put_it(kr210, drop):
    task, plan = drop
    assert len(plan.events) == 20
    for e in plan.events:
        assert abs(e.landed - e.at) <= EVENT_TOLERANCE
        assert e.speed <= kr210.head.cut_speed_max * (1 + 1e-3)
        assert e.signal_s > 0
    # Landed again from a dense sampling of the trajectory, independently of the planner's own figures.
    process = plan.process
    traj = process_trajectory(process, plan.trajectory)
    m = motion(kr210, process, traj, dt=1e-4)
    for e, end in zip(plan.events, process.ends):
        delay = kr210.head.cut_delay if e.kind == "cut" else kr210.head.add_delay
        landed = np.interp(e.signal_s + delay, m.t, m.s) + (end.at - actuation_at(kr210.head, end))
        assert landed == pytest.approx(end.at, abs=EVENT_TOLERANCE)


def test_the_head_is_at_the_cutting_speed_over_every_window_and_the_course_only_as_much_slower(kr210, drop):
    task, plan = drop
    process = plan.process
    m = motion(kr210, process, process_trajectory(process, plan.trajectory), dt=5e-4)
    for lo, hi in process.windows():
        inside = (m.s > lo) & (m.s < hi)
        assert inside.any()
        assert m.speed[inside].max() <= kr210.head.cut_speed_max * 1.001
    assert plan.duration_without_windows < plan.trajectory.duration < 1.5 * plan.duration_without_windows
    # Outside the windows the head goes faster than the cutting speed (the slow-down is where it is needed).
    assert m.speed.max() > 1.5 * kr210.head.cut_speed_max


def test_the_trajectory_names_the_course_rows_as_written_and_checks(kr210, drop):
    task, plan = drop
    traj = plan.trajectory
    rows = traj.task_index[traj.task_index >= 0]
    assert rows.size > 10 and rows.min() >= 0 and rows.max() <= len(task) - 1 and np.all(np.diff(rows) > 0)
    assert traj.task_index[0] == -1 and traj.task_index[-1] == -1          # on the lead-in and the lead-out
    assert check_trajectory(traj, kr210, task).ok
    assert check_trajectory(traj.rounded(), kr210, task).ok          # as trajectory.csv stores it, too


def _program(kr210, drop):
    task, plan = drop
    return post_program(kr210, plan.trajectory, task=task)[1]


def test_krl_has_one_trigger_per_tow_end_that_reads_back_to_the_same_landing(kr210, drop):
    task, plan = drop
    files = _program(kr210, drop)
    src = files[f"{NAME}.src"]
    triggers = re.findall(r"^TRIGGER WHEN PATH = ([0-9.]+) ONSTART DELAY = 0 DO \$OUT\[(\d+)\] = (TRUE|FALSE)", src,
                          re.MULTILINE)
    assert len(triggers) == len(plan.events) == 20
    assert {int(o) for _, o, _ in triggers} == set(range(11, 19))
    program = read_krl(files, NAME, kr210.axes)
    assert len(program.triggers) == 20
    assert program_process_problems(kr210, task, plan.trajectory, files, "krl", NAME) == []
    # Inside the spline block, between TIME_BLOCK START and END, each before the SPTP of its segment's end.
    block = src[src.index("TIME_BLOCK START"):src.index("TIME_BLOCK END")]
    assert block.count("TRIGGER WHEN PATH") == 20
    for line_before, line in zip(src.splitlines(), src.splitlines()[1:]):
        if line_before.startswith("TRIGGER"):
            assert line.startswith(("TRIGGER", "SPTP"))
    # The feed and cut outputs are not switched: the tows' outputs replace them.
    assert "$OUT[1] =" not in src and "$OUT[2] =" not in src


def _shift(src: str, tow: int, kind: str, mm: float) -> str:
    lines = src.splitlines()
    i = next(k for k, line in enumerate(lines) if line.endswith(f"; tow {tow} {kind}"))
    value = float(re.search(r"PATH = ([0-9.]+)", lines[i]).group(1))
    lines[i] = re.sub(r"PATH = [0-9.]+", f"PATH = {value + mm:.3f}", lines[i])
    return "\n".join(lines) + "\n"


def test_check_catches_a_trigger_moved_by_1_mm(kr210, drop):
    task, plan = drop
    files = dict(_program(kr210, drop))
    files[f"{NAME}.src"] = _shift(files[f"{NAME}.src"], 3, "cut", 1.0)
    problems = program_process_problems(kr210, task, plan.trajectory, files, "krl", NAME)
    assert len(problems) == 1 and problems[0].startswith("tow 3: its cut lands at")


def test_check_catches_a_delay_left_out(kr210, drop):
    """Triggers placed where the knife must act, as if it acted the moment its output switches."""
    task, plan = drop
    files = dict(_program(kr210, drop))
    process = plan.process
    m = motion(kr210, process, process_trajectory(process, plan.trajectory))
    src = files[f"{NAME}.src"]
    for e in plan.events:
        if e.kind == "cut" and e.frame == 38:
            late = (m.travel_at(e.signal_s + kr210.head.cut_delay) - m.travel_at(e.signal_s)) * 1000
            src = _shift(src, e.tow, "cut", late)
    files[f"{NAME}.src"] = src
    problems = program_process_problems(kr210, task, plan.trajectory, files, "krl", NAME)
    assert len(problems) == 1 and re.match(r"tow 3: its cut lands at .* \+[0-9.]+ mm from CAM's", problems[0])
    off = float(re.search(r"([+-][0-9.]+) mm from", problems[0]).group(1))
    assert off == pytest.approx(kr210.head.cut_delay * plan.events[10].speed * 1000, rel=0.2)


def test_check_catches_a_missing_trigger(kr210, drop):
    task, plan = drop
    files = dict(_program(kr210, drop))
    files[f"{NAME}.src"] = "\n".join(line for line in files[f"{NAME}.src"].splitlines()
                                     if not line.endswith("; tow 5 cut")) + "\n"
    problems = program_process_problems(kr210, task, plan.trajectory, files, "krl", NAME)
    assert len(problems) == 1 and problems[0].startswith("tow 5: no cut switching in the program for its cut at "
                                                         "frame 46")


def test_a_tow_shorter_than_the_head_lays_is_refused_naming_it(kr210):
    task = fp.read_task(COURSE)
    tows = task.tows.copy()
    tows[60:, 3] = True           # tow 4 back on at frame 60 ...
    tows[65:, 3] = False          # ... and cut at 65: 71 mm
    with pytest.raises(TaskError, match=r"tow 4 from frame 60 to frame 65 is 71\.\d mm long, shorter than the "
                                        r"head's shortest tow 150 mm"):
        tow_ends(replace(task, tows=tows), kr210.head)
    with pytest.raises(TaskError, match="tow 4 from frame 60"):
        fp.plan(kr210, replace(task, tows=tows))


def test_check_command_passes_the_plan_and_its_program_and_names_a_moved_trigger(kr210, drop, tmp_path):
    task, plan = drop
    (tmp_path / "trajectory.csv").write_text(trajectory_csv(plan.trajectory.rounded()))
    files = _program(kr210, drop)
    prog = tmp_path / "krl"
    prog.mkdir()
    for name, text in files.items():
        (prog / name).write_text(text)
    args = ["check", str(tmp_path / "trajectory.csv"), "--cell", str(kr210.path), "--task", str(COURSE)]
    result = CliRunner().invoke(main, args + ["--program", str(prog)])
    assert result.exit_code == 0, result.output
    assert "check passed" in result.output
    (prog / f"{NAME}.src").write_text(_shift(files[f"{NAME}.src"], 6, "cut", -1.0))
    result = CliRunner().invoke(main, args + ["--program", str(prog)])
    assert result.exit_code == 1
    assert re.search(r"violation: tow 6: its cut lands at .* -[01]\.\d+ mm from CAM's", result.output)


def test_a_head_shorter_than_its_cutter_is_refused(cell_copy):
    path = cell_copy("kr210-mandrel", {"min_tow_mm = 150.0": "min_tow_mm = 100.0"})
    with pytest.raises(CellError, match=r"\[head\] min_tow_mm: 100 mm is shorter than cut_to_nip_mm 120 mm"):
        load_cell(path)


def test_tows_on_a_cell_without_a_head_are_refused(irb2400):
    task = fp.read_task(COURSE)
    with pytest.raises(TaskError, match="the course has a tows column and the cell irb2400-mandrel no \\[head\\]"):
        process_course(irb2400, task)


def test_a_course_without_tows_plans_as_before(kr210, helix):
    assert process_course(kr210, helix) is None
    assert tow_switches(kr210, helix, fp.plan(kr210, helix, with_baselines=False).trajectory) is None


def test_a_ply_lays_each_courses_tows_and_switches_nothing_through_its_links(kr210, tmp_path):
    import json

    from fiberpost.ply import turned_courses, write_ply_folder

    folder = write_ply_folder(tmp_path / "two", turned_courses(fp.read_task(COURSE), 2, 30.0))
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["ply", "kr210-mandrel", str(folder), "-o", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    src = {p.name: p.read_text() for p in (out / "krl").glob("*.src")}
    parts = [name for name in sorted(src) if re.fullmatch(rf"{NAME}_\d+\.src", name)]
    assert len(parts) == 2
    for name in parts:
        text = src[name]
        assert text.count("TRIGGER WHEN PATH") == 20
        # The link into the second course is a spline block without a trigger; every tow output is off after
        # each course's end (the link switches nothing).
        blocks = re.findall(r"^; (Link from|The course)[^\n]*\n(?:.*?\n)*?PTP_SPLINE\n(.*?)ENDSPLINE", text, re.M | re.S)
        assert [kind for kind, _ in blocks].count("The course") >= 1
        for kind, block in blocks:
            assert block.count("TRIGGER") == (0 if kind == "Link from" else 20)
        assert (name == parts[0]) == ("Link from" not in [kind for kind, _ in blocks])
        end = text[text.rindex("ENDSPLINE"):]
        assert all(f"$OUT[{o}] = FALSE" in end for o in range(11, 19))
    summary = json.loads((out / "summary.json").read_text())
    assert all(c["course_time_s"] > 5.0 for c in summary["per_course"])
    for course in summary["per_course"]:            # each course's entry holds its tow ends
        assert len(course["events"]) == 20 and course["tows"]["ends"] == 20
        assert all(abs(e["landed_mm"] - e["at_mm"]) <= 0.1 for e in course["events"])


def test_a_lead_in_out_of_reach_is_named_as_the_lead_in(cell_copy):
    """A feed 4 m before the nip needs a lead-in of 4.2 m: off the robot's reach, and the error says
    which frames are the lead-in's."""
    from fiberpost.errors import PlanningError

    cell = load_cell(cell_copy("kr210-mandrel", {"add_to_nip_mm = 150.0": "add_to_nip_mm = 4000.0"}))
    with pytest.raises(PlanningError, match=r"the course the head runs for its tows: \d+ lead-in frames, the "
                                            r"course's frames 0\.\.99 as \d+\.\.\d+"):
        fp.plan(cell, fp.read_task(COURSE), with_baselines=False)


def test_check_names_a_tow_shorter_than_the_head_lays_in_one_line(kr210, drop, tmp_path):
    task, plan = drop
    tows = task.tows.copy()
    tows[60:, 3] = True
    tows[65:, 3] = False
    course = tmp_path / "short.csv"
    fp.write_task_csv(course, replace(task, tows=tows))
    (tmp_path / "trajectory.csv").write_text(trajectory_csv(plan.trajectory.rounded()))
    result = CliRunner().invoke(main, ["check", str(tmp_path / "trajectory.csv"), "--cell", str(kr210.path),
                                       "--task", str(course)])
    assert result.exit_code != 0
    errors = [line for line in result.output.splitlines() if "tow 4" in line]
    assert len(errors) == 1 and "from frame 60 to frame 65 is 71." in errors[0] and "150 mm" in errors[0]
