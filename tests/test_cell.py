"""Cell files: parsing into SI units and one clear error per problem."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.errors import CellError


def test_kr210_is_parsed_in_si_units(kr210):
    assert kr210.axes == ("A1", "A2", "A3", "A4", "A5", "A6", "E1")
    a2 = kr210.limits[1]
    assert a2.min == pytest.approx(math.radians(-140)) and a2.max == pytest.approx(math.radians(-5))
    assert a2.velocity == pytest.approx(math.radians(111.4))
    assert a2.acceleration == pytest.approx(math.radians(72.2))
    assert kr210.tcp[:3, 3] == pytest.approx([0, 0, 0.45])
    assert kr210.opw.c2 == pytest.approx(1.15) and kr210.opw.offsets[1] == pytest.approx(-math.pi / 2)
    assert kr210.step == pytest.approx(math.radians(1.0))
    assert kr210.layup_speed == pytest.approx(0.5)
    # Positioner base Trans(1800, -750, 0) Rz(90): its X axis along world +Y.
    assert kr210.positioner_base[:3, 3] == pytest.approx([1.8, -0.75, 0])
    assert kr210.positioner_base[:3, 0] == pytest.approx([0, 1, 0], abs=1e-12)
    # Task alignment Rx(180): tool Z into the part.
    assert kr210.task_alignment[:3, :3] == pytest.approx(np.diag([1, -1, -1]), abs=1e-12)


def test_planar_cell_numbers(planar):
    assert planar.axes == ("A1", "A2", "E1")
    assert planar.planar.l1 == pytest.approx(0.7) and planar.planar.l2 == pytest.approx(0.6)
    assert planar.robot_base[:3, 3] == pytest.approx([1.2, 0, 0])
    assert planar.robot_base[:3, 0] == pytest.approx([-1, 0, 0], abs=1e-12)
    assert planar.step == pytest.approx(math.radians(0.5))
    assert planar.layup_speed is None


@pytest.mark.parametrize(
    ("replace", "expected"),
    [
        ({"c2 = 1150.0\n": ""}, r"\[robot.opw\] c2: missing key"),
        ({"A2 = { min = -140, max = -5,": "A2 = { min = -5, max = -140,"}, r"\[limits\] A2: min \(-5\) must be less than max \(-140\)"),
        ({"velocity = 111.4": "velocity = 0"}, r"\[limits.A2\] velocity: must be positive, got 0"),
        ({"acceleration = 147.3": "acceleration = -1"}, r"\[limits.A3\] acceleration: must be positive"),
        ({"A6 = { min = -350, max = 350, velocity = 220.0, acceleration = 107.1 }\n": ""}, r"\[limits\] A6: missing"),
        ({'ik = "opw"': 'ik = "kdl"'}, r"\[robot\] ik: unknown solver 'kdl'"),
        ({"[planning]\n": "[planning]\nstep_dg = 1\n"}, r"\[planning\]: unknown key 'step_dg'"),
        ({'flange = "flange"': 'flange = "tool0"'}, r"URDF has no frame named 'tool0'"),
        ({'"a5", "a6"]': '"a5", "joint_6"]'}, r"URDF has no joint named 'joint_6'"),
        ({"c2 = 1150.0": "c2 = 1350.0"}, r"\[robot.opw\] disagrees with the URDF's forward kinematics"),
        ({"offsets = [0, -90, 0, 0, 0, 0]": "offsets = [0, 0, 0, 0, 0, 0]"}, r"disagrees with the URDF"),
        ({"step_deg = 1.0": "step_deg = nan"}, r"\[planning\] step_deg: must be finite"),
        ({"a = 250.0": 'a = "250"'}, r"\[positioner\] a: must be a number"),
        ({"approach_mm = 100.0": "approach_mm = 100.0\nlink_lift_mm = 0"},
         r"\[process\] link_lift_mm: must be positive"),
        ({"approach_mm = 100.0": "approach_mm = 100.0\nlink_lift_mm = 150"},
         r"\[process\] link_lift_mm: 150 is more than \[process\] approach_mm \(100\)"),
    ],
)
def test_bad_cell_files_name_the_key_and_the_problem(cell_copy, replace, expected):
    path = cell_copy("kr210-mandrel", replace)
    with pytest.raises(CellError, match=expected) as info:
        load_cell(path)
    assert str(path) in str(info.value)


def test_the_link_lift_is_twice_the_clearance_unless_given_and_never_above_the_approach(kr210, cell_copy):
    assert kr210.clearance == pytest.approx(0.010) and kr210.link_lift == pytest.approx(0.020)
    given = load_cell(cell_copy("kr210-mandrel", {"approach_mm = 100.0": "approach_mm = 100.0\nlink_lift_mm = 35"}))
    assert given.link_lift == pytest.approx(0.035)
    wide = load_cell(cell_copy("kr210-mandrel", {"clearance_mm = 10.0": "clearance_mm = 60.0"}))
    assert wide.link_lift == pytest.approx(0.100)                   # 2 x 60 mm, held at approach_mm


def test_missing_urdf_is_named(cell_copy):
    path = cell_copy("kr210-mandrel", {"kr210_r2700_2.urdf": "missing.urdf"})
    with pytest.raises(CellError, match=r"\[robot\] urdf: file not found: .*missing.urdf"):
        load_cell(path)


def test_malformed_toml_is_reported(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("name = \n")
    with pytest.raises(CellError, match="not valid TOML"):
        load_cell(path)


def test_fiberpost_cells_lists_the_bundled_cells():
    run = fiberpost("cells")
    assert run.returncode == 0, run.stderr
    out = run.stdout.splitlines()
    names = [line.split()[0] for line in out]
    assert names == ["irb2400-mandrel", "irb2400-tilt-rotate", "kr210-mandrel", "kr210-track-mandrel",
                     "planar-2r-track", "planar-2r"]


def test_a_passed_urdf_check_is_remembered_but_never_hides_a_changed_cell(tmp_path, monkeypatch, cell_copy):
    from fiberpost.resources import cells_dir

    monkeypatch.setenv("FIBERPOST_CACHE", str(tmp_path / "cache"))
    original = cells_dir() / "kr210-mandrel" / "kr210_r2700_2.urdf"
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(original.read_text())
    moved = tmp_path / "moved.toml"
    moved.write_text(cell_copy("kr210-mandrel").read_text().replace(str(original), str(urdf)))
    load_cell(moved)
    checks = tmp_path / "cache" / "urdf-checks"
    assert len(list(checks.iterdir())) == 1
    load_cell(cells_dir() / "kr210-mandrel.toml")       # the same bytes elsewhere: the same check
    assert len(list(checks.iterdir())) == 1
    # The same URDF with a wrong OPW length: another key, checked again, refused and not remembered.
    with pytest.raises(CellError, match="disagrees with the URDF"):
        load_cell(cell_copy("kr210-mandrel", {"c3 = 1220.0": "c3 = 1221.0"}))
    assert len(list(checks.iterdir())) == 1
    # A URDF changed after its check passed: checked again.
    urdf.write_text(urdf.read_text().replace('<origin xyz="0 0 1.15"', '<origin xyz="0 0 1.16"', 1))
    with pytest.raises(CellError, match="disagrees with the URDF"):
        load_cell(moved)
