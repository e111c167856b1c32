"""`fiberpost cell new` on robot descriptions as ROS-Industrial writes them: origins printed to 7 decimals,
flange frames with X along A6, no tool0, xacro arguments; the arms that are not OPW named for what they are;
the payload and the controller's vendor checked against the robot."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fiberpost.cellload import load_cell
from fiberpost.kinematics import forward, inverse
from fiberpost.kinematics.urdf import flange_poses
from fiberpost.resources import cells_dir

from cli_helper import fiberpost

LIMIT = '<limit lower="-2.9" upper="2.9" effort="100" velocity="3.0"/>'


def _joint(name: str, parent: str, child: str, xyz: str, axis: str | None = None, rpy: str = "0 0 0") -> str:
    kind = "revolute" if axis is not None else "fixed"
    body = f'<parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
    if axis is not None:
        body += f'<axis xyz="{axis}"/>{LIMIT}'
    return f'  <joint name="{name}" type="{kind}">{body}</joint>'


def _motoman(name: str = "motoman_mh5", tool0_rpy: str | None = "3.1415926 -1.570796 0",
             flange: str = "flange", flange_rpy: str = "0 0 0", forearm: str = "0.305") -> str:
    """A small Motoman-style OPW arm (S, L, U, R, B, T): the forearm and A6 along X, the ROS-I `flange` with
    X out of the flange and, unless None, `tool0` turned from it by ``tool0_rpy`` (Z out, as printed by the
    Motoman packages: 7 decimals)."""
    links = ["base_link", "link_1_s", "link_2_l", "link_3_u", "link_4_r", "link_5_b", "link_6_t", flange]
    joints = [_joint("joint_1_s", "base_link", "link_1_s", "0 0 0.33", "0 0 1"),
              _joint("joint_2_l", "link_1_s", "link_2_l", "0.088 0 0", "0 1 0"),
              _joint("joint_3_u", "link_2_l", "link_3_u", "0 0 0.31", "0 -1 0"),
              _joint("joint_4_r", "link_3_u", "link_4_r", "0.04 0 0.04", "-1 0 0"),
              _joint("joint_5_b", "link_4_r", "link_5_b", f"{forearm} 0 0", "0 -1 0"),
              _joint("joint_6_t", "link_5_b", "link_6_t", "0 0 0", "-1 0 0"),
              _joint(f"joint_6_t-{flange}", "link_6_t", flange, "0.08 0 0", rpy=flange_rpy)]
    if tool0_rpy is not None:
        links.append("tool0")
        joints.append(_joint(f"{flange}-tool0", flange, "tool0", "0 0 0", rpy=tool0_rpy))
    return "\n".join([f'<?xml version="1.0" ?>\n<robot name="{name}">', *(f'  <link name="{n}"/>' for n in links),
                      *joints, "</robot>"]) + "\n"


def _raw(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def test_a_flange_printed_to_seven_decimals_is_taken_with_its_figure(tmp_path):
    """tool0 rpy="3.1415926 -1.570796 0" is 3.3e-7 rad off Z along A6 (within 1e-6 rad): taken; the report
    names that figure and the FK agreement with pinocchio (under 1e-6 m and 1e-6 in rotation), and the cell
    loads (loading checks FK to 1e-6)."""
    urdf = tmp_path / "mh5.urdf"
    urdf.write_text(_motoman())
    out = tmp_path / "mh5.toml"
    done = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel")
    assert done.returncode == 0, done.stderr
    assert "the URDF's axes are square within 3.3e-7 rad" in done.stdout, done.stdout
    figures = done.stdout.split("agree within ")[1]
    position, rotation = float(figures.split(" m ")[0]), float(figures.split("(rotation ")[1].split(")")[0])
    assert position < 1e-6 and 1e-7 < rotation < 1e-6
    cell = load_cell(out)
    assert cell.flange == "tool0" and cell.opw.flange_rotation == (0.0, 0.0, 0.0)
    assert cell.opw.c3 == pytest.approx(0.345, abs=1e-12) and cell.opw.c4 == pytest.approx(0.08, abs=1e-12)


def test_a_flange_rounded_beyond_1e6_rad_is_refused_naming_the_links_that_fit(tmp_path):
    """rpy="3.14159 -1.5708 0" is 4.5e-6 rad off (3.7e-6 in pitch, 2.7e-6 in roll): refused with that figure
    (never "0.0000 deg"), and the hint names the links fixed to A6 with an axis along it (flange, link_6_t),
    both in the URDF."""
    urdf = tmp_path / "mh5.urdf"
    urdf.write_text(_motoman(tool0_rpy="3.14159 -1.5708 0"))
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1
    assert done.stderr == (f"error: {urdf}: not an OPW robot (ortho-parallel arm with a spherical wrist): no axis of "
                           "tool0's frame is along A6's axis (its Z is 4.5e-6 rad off); choose a flange frame with an "
                           "axis along A6: --flange flange, --flange link_6_t\n")


def test_a_flange_with_x_along_a6_is_taken_and_the_tcp_is_the_urdfs(tmp_path):
    """tool0 with X (not Z) along A6 (as the MA2010's): [robot.opw] flange_rotation = [0, -90, 0] and
    [tool] tcp stays relative to tool0 (the controller's flange). The TCP's pose from the cell's kinematics
    equals pinocchio's tool0 pose times the TCP within 1e-9 m and 1e-9 in rotation, on random axis values,
    and inverse kinematics finds the axis values back (1e-9 rad)."""
    urdf = tmp_path / "ma.urdf"
    urdf.write_text(_motoman(name="motoman_ma2010", tool0_rpy="0 0 0"))
    out = tmp_path / "ma.toml"
    done = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel")
    assert done.returncode == 0, done.stderr
    assert "[robot.opw] flange_rotation = [0, -90, 0] deg" in done.stdout
    assert _raw(out)["robot"]["opw"]["flange_rotation"] == [0.0, -90.0, 0.0]
    assert _raw(out)["tool"]["tcp"] == _raw(cells_dir() / "kr210-mandrel.toml")["tool"]["tcp"]
    cell = load_cell(out)
    q = np.random.default_rng(3).uniform(-2.5, 2.5, size=(50, 6))
    want = flange_poses(urdf, cell.joints, "tool0", q) @ cell.tcp
    got = forward(cell, q) @ cell.tcp
    assert np.max(np.abs(got[:, :3, 3] - want[:, :3, 3])) < 1e-9
    assert np.max(np.abs(got[:, :3, :3] - want[:, :3, :3])) < 1e-9
    branches = inverse(cell, forward(cell, q))                      # (50, 8, 6)
    wrapped = np.angle(np.exp(1j * (branches - q[:, None, :])))
    assert np.all(np.nanmin(np.max(np.abs(wrapped), axis=-1), axis=-1) < 1e-9)


def test_an_arm_without_tool0_is_told_links_it_has(tmp_path):
    """No tool0 and no `flange`: the chain's last link (mount, turned 45 deg) is taken and refused; the hint
    names link_6_t, never tool0."""
    urdf = tmp_path / "bare.urdf"
    urdf.write_text(_motoman(tool0_rpy=None, flange="mount", flange_rpy="0 0.7853981633974483 0"))
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1
    assert done.stderr.endswith("no axis of mount's frame is along A6's axis (its Z is 45 deg off); choose a flange "
                                "frame with an axis along A6: --flange link_6_t\n"), done.stderr
    assert "tool0" not in done.stderr.replace(str(urdf), "")


def _ur_style() -> str:
    """A UR-style arm: A4 parallel to A2 and A3, the wrist axes 95 mm apart (not meeting in a point)."""
    links = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
             "wrist_3_link", "tool0"]
    joints = [_joint("shoulder_pan_joint", "base_link", "shoulder_link", "0 0 0.089", "0 0 1"),
              _joint("shoulder_lift_joint", "shoulder_link", "upper_arm_link", "0 0.136 0", "0 1 0"),
              _joint("elbow_joint", "upper_arm_link", "forearm_link", "0 -0.12 0.425", "0 1 0"),
              _joint("wrist_1_joint", "forearm_link", "wrist_1_link", "0 0 0.392", "0 1 0"),
              _joint("wrist_2_joint", "wrist_1_link", "wrist_2_link", "0 0.093 0", "0 0 1"),
              _joint("wrist_3_joint", "wrist_2_link", "wrist_3_link", "0 0 0.095", "0 1 0"),
              _joint("ee_fixed_joint", "wrist_3_link", "tool0", "0 0.082 0", rpy="-1.5707963 0 0")]
    return "\n".join(['<robot name="ur5">', *(f'  <link name="{n}"/>' for n in links), *joints, "</robot>"])


def test_an_offset_wrist_is_refused_as_such(tmp_path):
    urdf = tmp_path / "ur5.urdf"
    urdf.write_text(_ur_style())
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1
    assert done.stderr == (f"error: {urdf}: offset wrist (not OPW): the axes of A4, A5 and A6 do not meet in one "
                           "point, 95 mm apart\n")


def test_a_seven_axis_arm_is_refused_as_such(tmp_path):
    text = _motoman().replace('<link name="tool0"/>', '<link name="tool0"/>\n  <link name="link_7"/>')
    text = text.replace('<child link="tool0"/>', '<child link="link_7"/>').replace("</robot>", _joint(
        "joint_7", "link_7", "tool0", "0 0 0.05", "0 0 1") + "\n</robot>")
    urdf = tmp_path / "seven.urdf"
    urdf.write_text(text)
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1
    assert done.stderr == (f"error: {urdf}: 7 revolute joints between base_link and tool0 (joint_1_s, joint_2_l, "
                           "joint_3_u, joint_4_r, joint_5_b, joint_6_t, joint_7): a 7-axis arm, not OPW (an OPW robot "
                           "has 6)\n")


def _xacro(tmp_path: Path) -> Path:
    """A xacro with a required argument (the forearm length, no default) and one whose default is an empty
    file name (the joint velocities, read from a YAML file in config/)."""
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "fast.yaml").write_text("a6: 5.5\n")
    body = _motoman(forearm="$(arg forearm_length)").split("\n", 1)[1]
    body = body.replace('<robot name="motoman_mh5">', '<robot xmlns:xacro="http://wiki.ros.org/xacro" '
                        'name="motoman_mh5">\n  <xacro:arg name="joint_velocities_file" default=""/>\n'
                        f'  <xacro:property name="speeds" value="${{xacro.load_yaml(\'{tmp_path}/config/\' + '
                        '\'$(arg joint_velocities_file)\')}"/>')
    body = body.replace('<axis xyz="-1 0 0"/><limit lower="-2.9" upper="2.9" effort="100" velocity="3.0"/></joint>\n'
                        '  <joint name="joint_6_t-flange"',
                        '<axis xyz="-1 0 0"/><limit lower="-2.9" upper="2.9" effort="100" '
                        'velocity="${speeds[\'a6\']}"/></joint>\n  <joint name="joint_6_t-flange"')
    assert "speeds['a6']" in body
    path = tmp_path / "mh5.xacro"
    path.write_text('<?xml version="1.0"?>\n' + body)
    return path


def test_a_xacro_argument_without_a_value_is_named_and_taken_with_xacro_arg(tmp_path):
    xacro = _xacro(tmp_path)
    out = tmp_path / "cells" / "mh5.toml"
    done = fiberpost("cell", "new", str(xacro), "-o", str(out))
    assert done.returncode == 1
    assert done.stderr == (f"error: {xacro}: xacro cannot expand it: the xacro argument 'forearm_length' has no value "
                           "(no default in the file); give it with --xacro-arg forearm_length:=VALUE\n")
    done = fiberpost("cell", "new", str(xacro), "-o", str(out), "--xacro-arg", "forearm_length:=0.5")
    assert done.returncode == 1
    assert done.stderr == (f"error: {xacro}: xacro cannot expand it: Is a directory: '{tmp_path}/config/', a file path "
                           "made from an empty xacro argument (joint_velocities_file); give it with --xacro-arg "
                           "joint_velocities_file:=FILE\n")
    done = fiberpost("cell", "new", str(xacro), "-o", str(out), "--xacro-arg", "forearm_length:=0.5",
                     "--xacro-arg", "joint_velocities_file:=fast.yaml")
    assert done.returncode == 0, done.stderr
    raw = _raw(out)
    assert raw["robot"]["opw"]["c3"] == pytest.approx(540.0, abs=1e-9)          # 40 mm + the 500 mm given
    assert raw["limits"]["A6"]["velocity"] == pytest.approx(math.degrees(5.5), abs=1e-3)
    bad = fiberpost("cell", "new", str(xacro), "-o", str(out), "--force", "--xacro-arg", "forearm_length=0.5")
    assert bad.returncode == 1 and bad.stderr == "error: --xacro-arg 'forearm_length=0.5': must be NAME:=VALUE\n"


def test_a_head_above_the_payload_and_a_vendor_not_the_makers_are_warned_of(tmp_path):
    """The Motoman MH5 (rated 5 kg) with kr210-mandrel's 150 kg head and KUKA controller: cell new fills
    [robot] payload_kg = 5 and warns twice; cell check warns the same and passes (warnings, not errors)."""
    urdf = tmp_path / "mh5.urdf"
    urdf.write_text(_motoman())
    out = tmp_path / "mh5.toml"
    done = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel")
    assert done.returncode == 0, done.stderr
    assert _raw(out)["robot"]["payload_kg"] == 5.0
    payload = "[tool] mass_kg 150 kg exceeds the robot's payload ([robot] payload_kg 5 kg)"
    vendor = ("[controller] vendor = 'kuka', but the robot is a Yaskawa Motoman arm (motoman_mh5): the programs are "
              "KRL for a KUKA controller")
    assert done.stderr.splitlines() == [f"warning: {payload}", f"warning: {vendor}"]
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0 and check.stdout.endswith("cell check passed\n")
    assert check.stderr.splitlines() == [f"warning: {out}: {payload}", f"warning: {out}: {vendor}"]
    assert "payload 5 kg" in check.stdout


def test_a_robot_of_unknown_payload_is_left_to_fill_and_the_bundled_cells_are_not_warned_of(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_motoman(name="my_arm"))
    out = tmp_path / "arm.toml"
    done = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel")
    assert done.returncode == 0 and done.stderr == ""
    assert "payload_kg" not in _raw(out)["robot"] and "# payload_kg = ..." in out.read_text()
    for name in ("kr210-mandrel", "irb2400-mandrel"):
        check = fiberpost("cell", "check", name)
        assert check.returncode == 0 and "warning" not in check.stderr
