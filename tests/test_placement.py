"""Placing a course on the part: --place and [part] cam_frame, normals from the part's surface, the distance
from it, and `fiberpost task`."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.coursefile import frame_difference, write_task_csv
from fiberpost.errors import FiberpostError, TaskError
from fiberpost.placement import (Placement, normals_from_part, parse_placement, place_task, placement_record,
                                 prepare_course)
from fiberpost.ply import mandrel_helix, read_ply
from fiberpost.resources import cells_dir
from fiberpost.task import Task, read_task_csv

PLACE = "100,-50,30,20,10,-15"
"""A placement of the CAM frame in the workpiece frame: mm and Z-Y-X Euler degrees."""
CAM_FRAME = "cam_frame = { xyz = [100, -50, 30], abc = [20, 10, -15] }"


def _position_csv(path, frames_m: np.ndarray):
    """A position-only task CSV (x,y,z in mm, 9 decimals)."""
    rows = ["x,y,z"] + [",".join(f"{v:.9f}" for v in p) for p in frames_m[:, :3, 3] * 1000.0]
    path.write_text("\n".join(rows) + "\n")
    return path


def _box_stl(path, low_mm, high_mm, inside_out=False):
    """A binary STL of an axis-aligned box, wound counter-clockwise seen from outside (or the other way)."""
    lo, hi = np.array(low_mm, float), np.array(high_mm, float)
    corner = lambda i: np.where([i & 1, i & 2, i & 4], hi, lo)  # noqa: E731
    quads = [(0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1), (2, 3, 7, 6), (0, 1, 3, 2), (4, 6, 7, 5)]
    triangles = []
    for a, b, c, d in quads:          # each face's corners counter-clockwise seen from outside
        triangles += [(a, b, c), (a, c, d)]
    data = bytearray(80) + struct.pack("<I", len(triangles))
    for tri in triangles:
        tri = tri[::-1] if inside_out else tri
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *corner(i)) for i in tri) + b"\0\0"
    path.write_bytes(bytes(data))
    return path


@pytest.fixture(scope="module")
def moved(tmp_path_factory, kr210):
    """The bundled helix written in a CAM frame: moved by the inverse of PLACE, as a task CSV."""
    folder = tmp_path_factory.mktemp("moved")
    helix = read_task_csv(kr210.default_task)
    return write_task_csv(folder / "cam_helix.csv", place_task(helix, np.linalg.inv(parse_placement(PLACE).matrix)))


@pytest.fixture(scope="module")
def plans(tmp_path_factory, moved):
    """Two plans of the kr210 helix: the bundled course as written, and the moved course with --place."""
    out = tmp_path_factory.mktemp("plans")
    base = fiberpost("plan", "kr210-mandrel", "-o", str(out / "base"), "--quiet")
    placed = fiberpost("plan", "kr210-mandrel", str(moved), "--place", PLACE, "-o", str(out / "placed"), "--quiet")
    assert base.returncode == 0, base.stderr
    assert placed.returncode == 0, placed.stderr
    return {name: json.loads((out / name / "report.json").read_text()) for name in ("base", "placed")} | {
        "out": out}


def test_placing_by_p_then_by_its_inverse_gives_the_frames_back_within_1e_12_m(helix):
    p = parse_placement("250,-1200,75.5,33,-71,140").matrix
    back = place_task(place_task(helix, p), np.linalg.inv(p))
    assert np.abs(back.frames - helix.frames).max() < 1e-12
    np.testing.assert_allclose(back.placement.matrix, np.eye(4), atol=1e-12)


def test_a_placed_task_remembers_its_placement_and_moves_every_frame(helix):
    placed = place_task(helix, parse_placement(PLACE))
    assert helix.placement is None and placed.placement.source == "--place"
    np.testing.assert_allclose(placed.frames, parse_placement(PLACE).matrix @ helix.frames, atol=0)
    assert placement_record(placed) == {"xyz_mm": [100.0, -50.0, 30.0], "abc_deg": [20.0, 10.0, -15.0],
                                        "source": "--place", "normals": "course"}
    assert placement_record(helix)["source"] == "none"


def test_a_placement_that_is_not_rigid_is_refused(helix):
    with pytest.raises(FiberpostError, match="not a rigid transform"):
        place_task(helix, np.diag([2.0, 1.0, 1.0, 1.0]))


def test_place_on_plan_equals_the_course_moved_by_hand(plans):
    base, placed = plans["base"]["trajectory"], plans["placed"]["trajectory"]
    assert abs(placed["time_s"] - base["time_s"]) <= 0.005 * base["time_s"]
    assert abs(placed["knots"] - base["knots"]) <= 2


def test_report_json_records_the_placement_and_the_distance_from_the_part(plans):
    assert plans["placed"]["placement"] == {"xyz_mm": [100.0, -50.0, 30.0], "abc_deg": [20.0, 10.0, -15.0],
                                            "source": "--place", "normals": "course"}
    assert plans["base"]["placement"]["source"] == "none"
    # The moved course was written with 6 decimals in mm: back on the mandrel within 1e-5 mm.
    assert plans["placed"]["part_distance_mm"]["max"] < 1e-5
    assert plans["base"]["part_distance_mm"]["max"] < 1e-5


def test_cam_frame_gives_the_same_plan_as_place(plans, moved, cell_copy):
    cell = cell_copy("kr210-mandrel", {'shape = "cylinder"': f'{CAM_FRAME}\nshape = "cylinder"'})
    out = plans["out"] / "cam"
    run = fiberpost("plan", str(cell), str(moved), "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["placement"]["source"] == "[part] cam_frame"
    np.testing.assert_allclose(report["placement"]["xyz_mm"], [100, -50, 30], atol=1e-9)
    np.testing.assert_allclose(report["placement"]["abc_deg"], [20, 10, -15], atol=1e-9)
    assert (out / "trajectory.csv").read_text() == (plans["out"] / "placed" / "trajectory.csv").read_text()


def test_place_replaces_cam_frame(moved, cell_copy, tmp_path):
    wrong = cell_copy("kr210-mandrel", {'shape = "cylinder"': 'cam_frame = { xyz = [0, 0, 900] }\n'
                                                               'shape = "cylinder"'})
    run = fiberpost("task", str(moved), "--cell", str(wrong), "--place", PLACE, "-o", str(tmp_path / "t.csv"))
    assert run.returncode == 0, run.stderr
    assert "placement: --place: xyz [100, -50, 30] mm, abc [20, 10, -15] deg" in run.stdout
    assert "warning" not in run.stderr
    placed = read_task_csv(tmp_path / "t.csv")
    helix = read_task_csv(cells_dir() / "kr210-mandrel" / "helix45.csv")
    distance_mm, angle_deg = frame_difference(placed.frames, helix.frames)
    assert distance_mm < 2e-6 and angle_deg < 2e-6
    alone = fiberpost("task", str(moved), "--cell", str(wrong))
    assert "placement: [part] cam_frame: xyz [0, 0, 900] mm" in alone.stdout
    assert "warning: cam_helix: the course lies off the part's surface" in alone.stderr


def test_check_uses_the_recorded_placement_unless_place_is_given(plans, moved):
    trajectory = plans["out"] / "placed" / "trajectory.csv"
    run = fiberpost("check", str(trajectory), "--cell", "kr210-mandrel", "--task", str(moved))
    assert run.returncode == 0, run.stderr
    assert f"placement: as recorded in {trajectory.parent / 'report.json'}" in run.stdout
    assert "check passed" in run.stdout
    unplaced = fiberpost("check", str(trajectory), "--cell", "kr210-mandrel", "--task", str(moved),
                         "--place", "0,0,0,0,0,0")
    assert unplaced.returncode == 1
    assert "placement: xyz [0, 0, 0] mm, abc [0, 0, 0] deg (--place)" in unplaced.stdout
    assert "task rows off their frames" in unplaced.stderr


def test_normals_part_on_the_cylinder_gives_the_course_normals_within_1e_9(kr210, tmp_path):
    helix = mandrel_helix(100)                  # the analytic helix on the kr210 mandrel (radius 250 mm)
    course = read_task_csv(_position_csv(tmp_path / "points.csv", helix.frames))
    assert course.position_only
    oriented = normals_from_part(kr210, course)
    assert not oriented.position_only and oriented.normals == "part"
    assert np.abs(oriented.frames[:, :3, 2] - helix.frames[:, :3, 2]).max() < 1e-9
    np.testing.assert_allclose(np.linalg.det(oriented.frames[:, :3, :3]), 1.0, atol=1e-12)
    # X along the travel: within a degree of the helix tangent.
    cos = np.einsum("ij,ij->i", oriented.frames[:, :3, 0], helix.frames[:, :3, 0])
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0


def test_normals_part_after_placement(kr210, tmp_path):
    helix = mandrel_helix(100)
    p = parse_placement(PLACE)
    cam = place_task(helix, np.linalg.inv(p.matrix))
    course = read_task_csv(_position_csv(tmp_path / "points.csv", cam.frames))
    oriented = prepare_course(kr210, course, p, "part")
    assert np.abs(oriented.frames[:, :3, 2] - helix.frames[:, :3, 2]).max() < 1e-9


@pytest.mark.parametrize("inside_out", [False, True], ids=["outward", "inside-out"])
def test_a_mesh_part_gives_the_normal_of_the_nearest_triangle(cell_copy, tmp_path, inside_out):
    stl = _box_stl(tmp_path / "box.stl", [0, -200, -200], [1200, 200, 200], inside_out)
    cell = load_cell(cell_copy("kr210-mandrel", {'shape = "cylinder"\nradius = 250.0\nlength = 1500.0':
                                                 f'shape = "mesh"\nmesh = "{stl}"'}))
    x = np.linspace(100, 1100, 50)
    top = np.stack([x, 50 * np.sin(x / 200), np.full_like(x, 200.4)], axis=-1)        # 0.4 mm above the top
    side = np.stack([x, np.full_like(x, -199.0), 100 * np.cos(x / 300)], axis=-1)      # 1 mm inside a side
    for points, normal in ((top, [0, 0, 1]), (side, [0, -1, 0])):
        frames = np.tile(np.eye(4), (len(points), 1, 1))
        frames[:, :3, 3] = points / 1000.0
        oriented = normals_from_part(cell, Task("box", None, frames, True))
        np.testing.assert_allclose(oriented.frames[:, :3, 2], np.tile(normal, (len(points), 1)), atol=1e-12)


def test_a_mesh_course_off_the_surface_warns_naming_the_first_frame_and_the_worst(cell_copy, tmp_path):
    stl = _box_stl(tmp_path / "box.stl", [0, -200, -200], [1200, 200, 200])
    cell = cell_copy("kr210-mandrel", {'shape = "cylinder"\nradius = 250.0\nlength = 1500.0':
                                       f'shape = "mesh"\nmesh = "{stl}"'})
    z = [200, 201, 203, 206, 212, 204, 200]                     # frames 3 and 4 more than 5 mm above the top
    course = tmp_path / "course.csv"
    course.write_text("x,y,z\n" + "".join(f"{100 * (k + 1)},0,{v}\n" for k, v in enumerate(z)))
    run = fiberpost("task", str(course), "--cell", str(cell))
    assert run.returncode == 0, run.stderr
    assert ("the course lies off the part's surface: 2 of 7 frames farther than 5 mm from it, the first frame 3 "
            "(6.000 mm), the worst frame 4 (12.000 mm)") in run.stderr
    assert "course 1 0.000..12.000 mm from it" in run.stdout
    refused = fiberpost("task", str(course), "--cell", str(cell), "--normals", "part")
    assert refused.returncode == 1
    assert refused.stderr.strip().splitlines() == [
        f"error: {course}: --normals part: frame 3 is 6.000 mm from the part's surface (at most 5 mm; place the "
        "course with --place or [part] cam_frame)"]


def test_diagnose_warns_when_the_course_lies_off_the_cylinder(tmp_path):
    out = tmp_path / "diag"
    run = fiberpost("diagnose", "kr210-mandrel", "--place", "0,0,8,0,0,0", "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    assert "warning: helix45: the course lies off the part's surface: 50 of 100 frames" in run.stderr
    summary = json.loads((out / "diagnose.json").read_text())["summary"]
    assert summary["placement"]["source"] == "--place"
    assert summary["part_distance_mm"]["max"] == pytest.approx(8.0, abs=1e-3)


def test_fiberpost_task_shows_what_it_read_and_its_csv_reads_back_within_1e_6(tmp_path):
    course = cells_dir() / "kr210-mandrel" / "helix45.csv"
    out = tmp_path / "read.csv"
    run = fiberpost("task", str(course), "--cell", "kr210-mandrel", "--place", "0,0,0,0,0,30", "-o", str(out))
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0] == "helix45.csv: csv, units mm, 100 frames in 1 course"
    assert lines[1].startswith("  course 1 helix45: 100 frames, 1414.165 mm, no feed")
    assert "skipped: nothing" in lines and "dropped: nothing" in lines
    assert "placement: --place: xyz [0, 0, 0] mm, abc [0, 0, 30] deg" in lines
    assert lines[-2].startswith("part surface (cylinder of kr210-mandrel): course 1 0.000..0.000 mm")
    assert lines[-1] == f"wrote {out}"
    expected = place_task(read_task_csv(course), parse_placement("0,0,0,0,0,30"))
    distance_mm, angle_deg = frame_difference(read_task_csv(out).frames, expected.frames)
    assert distance_mm <= 1e-6 and angle_deg <= 1e-6


def test_several_courses_are_written_as_a_ply_csv_that_reads_back_within_1e_6(helix, tmp_path):
    import dataclasses

    second = dataclasses.replace(place_task(helix, parse_placement("0,0,0,0,0,90")), name="second course",
                                 feed=np.full(len(helix) - 1, 0.3))
    path = write_task_csv(tmp_path / "ply.csv", [helix, second])
    assert path.read_text().splitlines()[0] == "course,x,y,z,a,b,c,feed"
    ply = read_ply(path)
    assert [c.name for c in ply.courses] == ["helix45", "second_course"]
    for written, back in zip([helix, second], ply.courses):
        distance_mm, angle_deg = frame_difference(back.frames, written.frames)
        assert distance_mm <= 1e-6 and angle_deg <= 1e-6
    np.testing.assert_allclose(ply.courses[1].feed, 0.3, atol=1e-12)


def test_a_written_task_csv_is_whole_or_not_there(helix, tmp_path):
    with pytest.raises(TaskError, match="ending in .csv"):
        write_task_csv(tmp_path / "course.txt", helix)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("value", "expected"), [
    ("1,2,3,4,5", "expected 6 numbers X,Y,Z,A,B,C (mm, deg), got 5"),
    ("1,2,nan,4,5,6", "Z: nan is not finite"),
    ("1,2,3,four,5,6", "A: not a number: 'four'"),
])
def test_a_malformed_place_is_one_error_line_and_exit_1(value, expected):
    run = fiberpost("task", str(cells_dir() / "kr210-mandrel" / "helix45.csv"), "--place", value)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [f"error: --place {value!r}: {expected}"]


def test_a_malformed_place_on_plan_fails_before_planning(tmp_path):
    run = fiberpost("plan", "kr210-mandrel", "--place", "1,2,3", "-o", str(tmp_path / "out"))
    assert run.returncode == 1 and run.stderr.startswith("error: --place '1,2,3': expected 6 numbers")
    assert not (tmp_path / "out").exists()


def test_cam_frame_is_validated_like_other_frames_and_shown_by_cell_check(cell_copy):
    bad = cell_copy("kr210-mandrel", {'shape = "cylinder"': 'cam_frame = { xyz = [1, 2], abc = [0, 0, 0] }\n'
                                                             'shape = "cylinder"'})
    with pytest.raises(FiberpostError, match=r"\[part\] cam_frame.xyz: must be a list of 3 numbers"):
        load_cell(bad, check_kinematics=False)
    good = cell_copy("kr210-mandrel", {'shape = "cylinder"': f'{CAM_FRAME}\nshape = "cylinder"'})
    run = fiberpost("cell", "check", str(good))
    assert run.returncode == 0, run.stderr
    assert "CAM frame (courses placed by it): [100, -50, 30] mm, abc [20, 10, -15] deg" in run.stdout


def test_from_matrix_and_from_values_agree():
    p = Placement.from_values([100, -50, 30], [20, 10, -15], "test")
    q = Placement.from_matrix(p.matrix, "test")
    np.testing.assert_allclose(q.xyz_mm, p.xyz_mm, atol=1e-9)
    np.testing.assert_allclose(q.abc_deg, p.abc_deg, atol=1e-9)


def test_ply_places_every_course_and_its_summary_records_it(helix, tmp_path):
    from fiberpost.ply import turned_courses

    inverse = np.linalg.inv(parse_placement(PLACE).matrix)
    cam = [place_task(course, inverse) for course in turned_courses(helix, count=2, step_deg=30.0)]
    ply_csv = write_task_csv(tmp_path / "ply.csv", cam)
    out = tmp_path / "out"
    run = fiberpost("ply", "kr210-mandrel", str(ply_csv), "--place", PLACE, "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["placement"]["source"] == "--place" and summary["placement"]["xyz_mm"] == [100.0, -50.0, 30.0]
    # A course's trajectory is checked against its CAM course, placed as the ply's summary.json records.
    first = write_task_csv(tmp_path / "first.csv", cam[0])
    check = fiberpost("check", str(out / "courses" / "1_helix45_001.csv"), "--cell", "kr210-mandrel",
                      "--task", str(first))
    assert check.returncode == 0, check.stderr
    assert f"placement: as recorded in {out / 'summary.json'}" in check.stdout
