"""`fiberpost cell new` and `cell check`: OPW parameters derived from URDFs and xacros, verified, refused
when the robot is not of OPW form; the written cell file, its TO FILL marks and its check."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fiberpost.cell import OpwParameters
from fiberpost.cellload import load_cell
from fiberpost.errors import CellError
from fiberpost.geometry import rot_y, rot_z, rotation_exp
from fiberpost.kinematics import opw
from fiberpost.kinematics.derive import derive_opw, find_chain, verify_opw
from fiberpost.resources import cells_dir

from cli_helper import fiberpost

BUNDLED = [("kr210-mandrel", "kr210-mandrel/kr210_r2700_2.urdf"), ("irb2400-mandrel", "irb2400-mandrel/irb2400_10.urdf"),
           ("irb2400-tilt-rotate", "irb2400-mandrel/irb2400_10.urdf")]      # E1 and E2 of a two-axis positioner
LENGTHS = ("a1", "a2", "b", "c1", "c2", "c3", "c4")


def _raw(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


@pytest.mark.parametrize("name, urdf", BUNDLED)
def test_cell_new_reproduces_the_bundled_robot_parts(tmp_path, name, urdf):
    """On the bundled URDFs: the bundled cells' [robot] and [robot.opw] (lengths within 1e-6 mm, offsets and
    signs equal), and with --like the whole cell loads and holds the same limits."""
    out = tmp_path / "mine.toml"
    done = fiberpost("cell", "new", str(cells_dir() / urdf), "-o", str(out), "--like", name)
    assert done.returncode == 0, done.stderr
    mine, theirs = _raw(out), _raw(cells_dir() / f"{name}.toml")
    for key in LENGTHS:
        assert mine["robot"]["opw"][key] == pytest.approx(theirs["robot"]["opw"][key], abs=1e-6)
    assert mine["robot"]["opw"]["offsets"] == theirs["robot"]["opw"]["offsets"]
    assert mine["robot"]["opw"]["signs"] == theirs["robot"]["opw"]["signs"]
    for key in ("flange", "joints", "ik", "base"):
        assert mine["robot"][key] == theirs["robot"][key]
    assert (out.parent / mine["robot"]["urdf"]).resolve() == (cells_dir() / urdf).resolve()
    cell, bundled = load_cell(out), load_cell(cells_dir() / f"{name}.toml")
    for a, b in zip(cell.limits, bundled.limits):      # the URDF's ranges and velocities, within its rounding
        assert (a.name, a.acceleration) == (b.name, b.acceleration)
        assert np.allclose([a.min, a.max, a.velocity], [b.min, b.max, b.velocity], atol=math.radians(0.01))
    assert cell.default_task == bundled.default_task and cell.drive == bundled.drive
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0, check.stderr
    assert "matches the URDF's forward kinematics" in check.stdout and check.stdout.endswith("cell check passed\n")


def test_a_new_cell_is_marked_to_fill_and_loads_once_filled(tmp_path):
    """Without --like: the robot part filled, the rest kr210-mandrel's values marked TO FILL; the file does
    not load while marks are left, cell check lists each with its line, and once the marks are gone
    (the values accepted) it loads and passes."""
    out = tmp_path / "new.toml"
    done = fiberpost("cell", "new", str(cells_dir() / BUNDLED[0][1]), "-o", str(out))
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    marked = [n for n, line in enumerate(text.splitlines(), start=1) if "# TO FILL" in line]
    assert len(marked) > 30 and not any("[robot.opw]" in line for line in text.splitlines() if "TO FILL" in line)
    with pytest.raises(CellError, match=rf"new.toml line {marked[0]}: \[robot\] base is still marked TO FILL "
                                        rf"\({len(marked)} line\(s\) to fill"):
        load_cell(out)
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 1
    listed = re.findall(r"^to fill: .*new\.toml line (\d+): ", check.stderr, re.M)
    assert [int(n) for n in listed] == marked
    assert "to fill: " in check.stderr and f"error: {len(marked)} line(s) to fill" in check.stderr
    assert "[limits] A1 (acceleration)" in check.stderr
    again = fiberpost("cell", "new", str(cells_dir() / BUNDLED[0][1]), "-o", str(out))
    assert again.returncode == 1 and "exists; give --force" in again.stderr
    out.write_text(re.sub(r"\s*# TO FILL.*", "", text))
    assert load_cell(out).opw == load_cell(cells_dir() / "kr210-mandrel.toml").opw
    assert fiberpost("cell", "check", str(out)).returncode == 0


def _edited(tmp_path: Path, joint: str, attribute: str, element: str, value: str) -> Path:
    """The bundled KR 210 URDF with one joint's <origin> or <axis> attribute changed."""
    text = (cells_dir() / BUNDLED[0][1]).read_text()
    start = text.index(f'<joint name="{joint}"')
    end = text.index("</joint>", start)
    body = re.sub(rf'<{element} ([^/]*){attribute}="[^"]*"', rf'<{element} \g<1>{attribute}="{value}"',
                  text[start:end], count=1)
    path = tmp_path / "edited.urdf"
    path.write_text(text[:start] + body + text[end:])
    return path


@pytest.mark.parametrize("joint, element, attribute, value, reason", [
    ("a3", "axis", "xyz", "0.01 1 0", "the axes of A3 and A2 are not parallel (0.5729 deg off)"),
    ("a3", "axis", "xyz", "0.00001 1 0", "the axes of A3 and A2 are not parallel (1e-5 rad off)"),
    ("a1", "origin", "xyz", "0.002 0 0", "A1's axis misses base_link's origin by 2 mm"),
    ("a1", "origin", "xyz", "0.0000021 0 0", "A1's axis misses base_link's origin by 0.0021 mm"),
    ("a4", "axis", "xyz", "0 0.2 -1", "the axes of A4 and A3 are not perpendicular"),
])
def test_a_robot_not_of_opw_form_is_refused_with_the_condition(tmp_path, joint, element, attribute, value, reason):
    """Each condition names its figure in significant digits (never 0.0000): beyond 1e-6 rad and 1e-6 m."""
    urdf = _edited(tmp_path, joint, attribute, element, value)
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1 and not (tmp_path / "x.toml").exists()
    assert done.stderr.startswith(f"error: {urdf}: not an OPW robot (ortho-parallel arm with a spherical wrist): "
                                  f"{reason}"), done.stderr
    assert len(done.stderr.splitlines()) == 1


def test_chains_that_are_not_six_revolute_joints(tmp_path):
    urdf = _edited(tmp_path, "a4", "type", "joint", "fixed")
    text = urdf.read_text().replace('<joint name="a4" type="revolute">', '<joint name="a4" type="fixed">')
    urdf.write_text(text)
    with pytest.raises(CellError, match=r"the chain from base_link to flange has 5 revolute joints \(a1, a2, a3, a5, "
                                        r"a6\); an OPW robot has 6"):
        find_chain(urdf)
    with pytest.raises(CellError, match="has no link named 'tool9' \\(--flange\\)"):
        find_chain(cells_dir() / BUNDLED[0][1], "tool9")


# Random OPW robots written as URDFs with arbitrary joint frames: the derived model has the URDF's
# forward kinematics (1e-9 m), whatever the frames, offsets and signs.

def _opw_axes(p: OpwParameters, theta: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """The six joint axes (direction, a point on it) of the OPW model at joint angles theta, and the flange."""
    t1, t2, t3, t4, t5, t6 = theta
    ey, ez = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    r1 = rot_z(t1)
    flange = opw.forward(p, (theta + np.asarray(p.offsets)) * np.asarray(p.signs))
    centre = flange[:3, 3] - p.c4 * flange[:3, 2]
    forearm = r1 @ rot_y(t2 + t3)
    axes = [(ez, np.zeros(3)), (r1 @ ey, r1 @ np.array([p.a1, 0.0, p.c1])),
            (r1 @ ey, r1 @ np.array([p.a1 + p.c2 * math.sin(t2), 0.0, p.c1 + p.c2 * math.cos(t2)])),
            (forearm @ ez, centre), (forearm @ rot_z(t4) @ ey, centre), (flange[:3, 2], centre)]
    return axes, flange


def _random_urdf(rng: np.random.Generator, p: OpwParameters) -> str:
    """A URDF of the OPW robot p: each joint frame turned at random, placed at random along its axis."""
    axes, flange = _opw_axes(p, -np.asarray(p.offsets))
    frames = []
    for k, (u, point) in enumerate(axes):
        pose = np.eye(4)
        pose[:3, :3] = rotation_exp(rng.normal(size=3))
        pose[:3, 3] = point + rng.uniform(-0.3, 0.3) * u
        frames.append((pose, pose[:3, :3].T @ (p.signs[k] * u)))
    parts = ['<robot name="random">', '<link name="base_link"/>']
    parent = np.eye(4)
    for k, (pose, axis) in enumerate(frames + [(flange @ np.diag([1.0, 1.0, 1.0, 1.0]), None)]):
        local = np.linalg.inv(parent) @ pose
        rpy = _rpy(local[:3, :3])
        child = f"link_{k + 1}" if axis is not None else "tool0"
        kind = "revolute" if axis is not None else "fixed"
        parts.append(f'<link name="{child}"/>')
        parts.append(f'<joint name="j{k + 1}" type="{kind}"><parent link="{"base_link" if k == 0 else f"link_{k}"}"/>'
                     f'<child link="{child}"/><origin xyz="{" ".join(repr(float(v)) for v in local[:3, 3])}" '
                     f'rpy="{" ".join(repr(float(v)) for v in rpy)}"/>'
                     + (f'<axis xyz="{" ".join(repr(float(v)) for v in axis)}"/>'
                        f'<limit lower="-3.1" upper="3.1" effort="0" velocity="2"/>' if axis is not None else "")
                     + "</joint>")
        parent = pose
    return "\n".join(parts + ["</robot>"])


def _rpy(rot: np.ndarray) -> np.ndarray:
    """URDF roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.atan2(-rot[2, 0], math.hypot(rot[0, 0], rot[1, 0]))
    return np.array([math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])])


@pytest.mark.parametrize("seed", range(12))
def test_random_opw_robots_in_random_joint_frames(tmp_path, seed):
    rng = np.random.default_rng(seed)
    p = OpwParameters(a1=rng.uniform(0.0, 0.5), a2=rng.uniform(-0.3, 0.3), b=rng.uniform(-0.2, 0.2) * (seed % 3 == 0),
                      c1=rng.uniform(0.3, 0.9), c2=rng.uniform(0.4, 1.3), c3=rng.uniform(0.4, 1.3),
                      c4=rng.uniform(0.0, 0.3), offsets=tuple(rng.choice([0, -math.pi / 2, math.pi / 2, 0.3], 6)),
                      signs=tuple(rng.choice([-1.0, 1.0], 6)))
    urdf = tmp_path / "random.urdf"
    urdf.write_text(_random_urdf(rng, p))
    chain = find_chain(urdf)
    assert chain.flange == "tool0" and chain.joints == tuple(f"j{k}" for k in range(1, 7))
    derived = derive_opw(urdf, chain)
    position, rotation = verify_opw(urdf, chain, derived)
    assert position < 1e-9 and rotation < 1e-9
    assert derived.c2 == pytest.approx(p.c2, abs=1e-12) and derived.c3 == pytest.approx(p.c3, abs=1e-12)
    assert abs(derived.b) == pytest.approx(abs(p.b), abs=1e-12)


def test_a_flange_with_no_axis_along_a6_is_refused_naming_the_links_that_are(tmp_path):
    """The flange turned 45 deg about its X: no axis of it along A6; the hint names link_6 (fixed to A6, Z along
    its axis), a link of the URDF, and not the flange itself."""
    text = (cells_dir() / BUNDLED[0][1]).read_text().replace('<origin xyz="0 0 0.215" rpy="0 0 0"/>',
                                                             '<origin xyz="0 0 0.215" rpy="0.7853981633974483 0 0"/>')
    urdf = tmp_path / "rosi.urdf"
    urdf.write_text(text)
    with pytest.raises(CellError, match=r"no axis of flange's frame is along A6's axis \(its Z is 45 deg off\); "
                                        r"choose a flange frame with an axis along A6: --flange link_6$"):
        derive_opw(urdf, find_chain(urdf))


STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0 0.1 0
endloop
endfacet
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0 0.1 0
vertex 0 0 0.1
endloop
endfacet
endsolid t
"""


def _support_package(root: Path) -> Path:
    """A ROS support package: package.xml, a macro xacro with the KR 210's joints and a package:// mesh."""
    package = root / "src" / "kr210_support"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").mkdir()
    (package / "package.xml").write_text("<package format='3'><name>kr210_support</name></package>")
    (package / "meshes" / "link_1.stl").write_text(STL)
    urdf = (cells_dir() / BUNDLED[0][1]).read_text()
    body = urdf[urdf.index("<robot"):urdf.index("</robot>")]
    body = body[body.index(">") + 1:]
    body = body.replace('<link name="link_1">', '<link name="link_1"><visual><geometry><mesh '
                        'filename="package://kr210_support/meshes/link_1.stl"/></geometry></visual>'
                        '<collision><origin xyz="0 0 1.2"/><geometry><mesh '
                        'filename="package://kr210_support/meshes/link_1.stl"/></geometry></collision>', 1)
    body = re.sub(r'name="(a\d)"', r'name="${prefix}\1"', body)
    body = re.sub(r'<limit lower="([-0-9.e]+)" upper', r'<limit lower="${\1 * 1}" upper', body)
    (package / "urdf" / "kr210_macro.xacro").write_text(
        '<?xml version="1.0"?>\n<robot xmlns:xacro="http://wiki.ros.org/xacro">\n'
        f'<xacro:macro name="kr210" params="prefix">{body}</xacro:macro>\n</robot>\n')
    top = package / "urdf" / "kr210.xacro"
    top.write_text('<?xml version="1.0"?>\n<robot xmlns:xacro="http://wiki.ros.org/xacro" name="kr210_r2700_2">\n'
                   '  <xacro:include filename="$(find kr210_support)/urdf/kr210_macro.xacro"/>\n'
                   '  <xacro:kr210 prefix=""/>\n</robot>\n')
    return top


def test_a_xacro_with_find_includes_gives_the_cell_of_its_expanded_urdf(tmp_path):
    top = _support_package(tmp_path / "ws")
    out = tmp_path / "cells" / "from_xacro.toml"
    done = fiberpost("cell", "new", str(top), "-o", str(out), "--package-path", str(tmp_path / "ws"),
                     "--like", "kr210-mandrel")
    assert done.returncode == 0, done.stderr
    expanded = out.parent / "from_xacro" / "kr210_r2700_2.urdf"
    assert expanded.is_file() and "$(find" not in expanded.read_text() and "package://" in expanded.read_text()
    again = fiberpost("cell", "new", str(expanded), "-o", str(tmp_path / "cells" / "from_urdf.toml"),
                      "--package-path", str(tmp_path / "ws"), "--like", "kr210-mandrel")
    assert again.returncode == 0, again.stderr
    a, b = _raw(out), _raw(tmp_path / "cells" / "from_urdf.toml")
    assert a["robot"]["opw"] == b["robot"]["opw"] and a["limits"] == b["limits"]
    assert a["robot"]["package_paths"] == ["../ws"]
    cell = load_cell(out)
    from fiberpost.collision import scene_for

    mesh = next(body for body in scene_for(cell).bodies if body.shape == "mesh")
    assert mesh.name == "link_1" and len(mesh.size["triangles"]) == 2
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0 and "link_1 (mesh of 2 triangles)" in check.stdout


def test_xacro_and_package_faults_name_the_package(tmp_path):
    top = _support_package(tmp_path / "ws")
    done = fiberpost("cell", "new", str(top), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1
    assert done.stderr.startswith(f"error: {top}: $(find kr210_support): package 'kr210_support' not found on the "
                                  "package paths"), done.stderr
    broken = tmp_path / "broken.xacro"
    broken.write_text('<robot xmlns:xacro="http://wiki.ros.org/xacro" name="r"><xacro:nosuchmacro/></robot>')
    done = fiberpost("cell", "new", str(broken), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1 and done.stderr.startswith(f"error: {broken}: xacro cannot expand it: ")
    assert len(done.stderr.splitlines()) == 1 and not (tmp_path / "x.toml").exists()


def test_a_collision_mesh_that_is_not_stl_is_an_error(tmp_path):
    """Every trajectory is collision-checked, so a collision mesh fiberpost cannot read is refused (a visual
    one only gets a warning in the replay)."""
    (tmp_path / "arm.dae").write_text("<COLLADA/>")
    text = (cells_dir() / BUNDLED[0][1]).read_text().replace(
        '<link name="link_4"/>', '<link name="link_4"><collision><geometry><mesh filename="arm.dae"/></geometry>'
                                 '</collision></link>')
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text)
    out = tmp_path / "cell.toml"
    assert fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel").returncode == 0
    from fiberpost.collision import scene_for

    with pytest.raises(CellError, match=r"link link_4: collision mesh 'arm.dae': only STL files can be read"):
        scene_for(load_cell(out))
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 1 and "only STL files can be read" in check.stderr


def test_cell_check_lists_every_problem_at_once(cell_copy):
    """Four faults in four tables: cell check names each, while load_cell (every other command) stops at the
    first as before."""
    cell = cell_copy("kr210-mandrel", {'axis = "x"': 'axis = "w"',
                                       "A3 = { min = -120, max = 168": "A3 = { min = 170, max = 168",
                                       "path_tolerance_mm = 0.1": "path_tolerance_mm = -1",
                                       "mass_kg = 150.0": "mass_kg = 150.0\nweight = 3"})
    check = fiberpost("cell", "check", str(cell))
    assert check.returncode == 1
    assert check.stderr.splitlines() == [
        f"problem: {cell}: [tool]: unknown key 'weight' (known: cog, inertia_kgm2, mass_kg, task_alignment, tcp)",
        f"problem: {cell}: [positioner] axis: must be \"x\", \"y\" or \"z\", got 'w'",
        f"problem: {cell}: [limits] A3: min (170) must be less than max (168)",
        f"problem: {cell}: [process] path_tolerance_mm: must be positive, got -1",
        "error: 4 problem(s)"]
    with pytest.raises(CellError, match=r"\[tool\]: unknown key 'weight'") as caught:
        load_cell(cell)
    assert not hasattr(caught.value, "problems")
    from fiberpost.cell import CellProblems

    with pytest.raises(CellProblems) as every:
        load_cell(cell, collect=True)
    assert len(every.value.problems) == 4 and str(every.value) == every.value.problems[0]


def test_a_joint_without_an_axis_is_named(tmp_path):
    """<axis xyz="0 0 0">: urdfdom takes it, nothing can turn about it; the derivation names the joint."""
    urdf = _edited(tmp_path, "a2", "xyz", "axis", "0 0 0")
    done = fiberpost("cell", "new", str(urdf), "-o", str(tmp_path / "x.toml"))
    assert done.returncode == 1 and done.stderr == (f"error: {urdf}: joint 'a2' has no axis to turn about "
                                                    "(<axis xyz> of length 0)\n")
