"""A robot description as it comes (tests/stock_robot.py): `cell new` samples the collision matrix and writes the
allowed pairs with why, `cell check` shows them and flags what is missing, <mimic> joints follow their drivers,
a joint nothing drives is named, and such a robot plans as the bundled one does, with no edit by hand."""

from __future__ import annotations

import json
import math
import re
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.kinematics import flange_targets, reach_excess
from fiberpost.kinematics.derive import find_chain, verify_opw
from fiberpost.kinematics.links import read_chain
from fiberpost.kinematics.urdf import frame_poses
from fiberpost.task import read_task
from fiberpost.trajectory import read_trajectory_csv
from stock_robot import BALANCER_MULTIPLIER, BALANCER_OFFSET, stock_urdf

SNAPSHOTS = Path(__file__).parent / "snapshots"
PAIR_LINE = re.compile(r'^\s*\["([^"]+)", "([^"]+)"\],\s*# (.*)$', re.M)


def _new(tmp_path: Path, *extra: str, name: str = "stock.toml") -> tuple[Path, float]:
    """`cell new` of the stock robot like kr210-mandrel: the cell file and the seconds it took."""
    urdf = stock_urdf(tmp_path)
    out = tmp_path / name
    start = time.perf_counter()
    done = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel", *extra)
    assert done.returncode == 0, done.stderr
    return out, time.perf_counter() - start


def _allowed(cell: Path) -> dict[frozenset, str]:
    """The written allowed pairs and the comment after each."""
    return {frozenset((a, b)): why for a, b, why in PAIR_LINE.findall(cell.read_text())}


def test_cell_new_writes_the_allowed_pairs_with_their_reasons(tmp_path):
    """The base box stands on the floor (in contact at every pose); link_4 / link_6 are 0 to 7 mm apart over
    A5's range (gap(A5) = |0.01 e4 + 0.19 e6| - 0.193 m: 7.0 mm at A5 = 0, touching beyond 115 deg): both
    allowed with why, the numbers within 0.5 mm of the geometry's; every joint's links adjacent; the balancer
    and link_2 (at least 70 mm apart) stay checked. The whole `cell new` takes well under 5 s."""
    out, seconds = _new(tmp_path)
    allowed = _allowed(out)
    assert allowed[frozenset(("base_link", "floor"))] == "in contact in every sampled pose"
    near = re.fullmatch(r"never farther apart than the clearance \(closest ([\d.]+) mm, farthest ([\d.]+) mm\)",
                        allowed[frozenset(("link_4", "link_6"))])
    assert near and float(near.group(1)) == 0.0 and 6.5 <= float(near.group(2)) <= 7.0
    for pair in (("base_link", "link_1"), ("link_1", "link_2"), ("link_1", "balancer"), ("link_2", "rod"),
                 ("link_5", "link_6"), ("link_3", "link_4")):
        assert allowed[frozenset(pair)] == "adjacent"
    assert frozenset(("link_2", "balancer")) not in allowed and len(allowed) == 10
    assert tomllib.loads(out.read_text())["collision"]["allowed"][-1] == ["base_link", "floor"]
    assert seconds < 5.0


def test_cell_check_shows_the_matrix_and_flags_an_unallowed_pair_in_contact(tmp_path):
    out, _ = _new(tmp_path)
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0, check.stderr
    assert "collision matrix (2001 sampled poses" in check.stdout
    assert "    base_link / floor: allowed, in contact in every sampled pose\n" in check.stdout
    assert "    link_1 / link_2: adjacent, never checked\n" in check.stdout
    assert re.search(r"    link_4 / link_6: allowed, never farther apart than the clearance \(closest 0\.0 mm",
                     check.stdout)
    bad = tmp_path / "bad.toml"
    bad.write_text(re.sub(r'\s*\["base_link", "floor"\],.*', "", out.read_text()))
    check = fiberpost("cell", "check", str(bad))
    assert check.returncode == 1
    assert ("problem: [collision] allowed: base_link / floor is closer than the 10 mm clearance in every one of "
            "2001 sampled poses (in contact in every sampled pose), so every pose collides; allow it: "
            '[collision] allowed = [["base_link", "floor"]]\n') in check.stderr


def test_a_users_own_allowed_pairs_are_kept(tmp_path, cell_copy):
    """From the --like cell, and from the cell being rewritten (--force), each with where it came from; a
    pair naming no body of the new robot is not carried over."""
    like = cell_copy("kr210-mandrel", {"floor_z_mm = 0.0\n": 'floor_z_mm = 0.0\nallowed = [["link_2", "headstock"], '
                                                             '["wrist_cover", "link_3"]]\n'})
    urdf = stock_urdf(tmp_path)
    out = tmp_path / "mine.toml"
    assert fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", str(like)).returncode == 0
    allowed = _allowed(out)
    assert allowed[frozenset(("link_2", "headstock"))] == f"given in {like.name}"
    assert not any("wrist_cover" in pair for pair in allowed)
    out.write_text(out.read_text().replace('allowed = [\n', 'allowed = [\n    ["link_3", "part"],\n'))
    assert fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", str(like), "--force").returncode == 0
    allowed = _allowed(out)
    assert allowed[frozenset(("link_3", "part"))] == "given in mine.toml"
    assert allowed[frozenset(("link_2", "headstock"))] == f"given in {like.name}"
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0 and re.search(r"    link_3 / part: allowed, given in the cell \(sampled: closest "
                                               r"0\.0 mm, farthest \d+\.\d mm\)", check.stdout), check.stdout


def test_pairs_an_earlier_cell_new_sampled_are_sampled_again_not_kept_as_the_users(tmp_path):
    """Rewriting a cell (--force): the pairs the first run found by sampling (written with their reasons) are
    no user's pairs; they are sampled again, so that a robot or a layout changed since is not left with stale
    pairs switched off as "given"."""
    out, _ = _new(tmp_path)
    first = _allowed(out)
    again, _ = _new(tmp_path, "--force")
    assert _allowed(again) == first and not any(why.startswith("given in") for why in first.values())


def test_mimic_links_move_with_their_driver(tmp_path):
    """The balancer turns about its axis (link_1's Y) by multiplier * A2 + offset (1e-12 rad), in the link
    chain, pinocchio's FK, the replay and the collision model alike (1e-12 m and rad); the six driven
    joints' FK still matches the OPW model to 1e-9."""
    urdf = stock_urdf(tmp_path)
    chain = read_chain(urdf)
    robot = find_chain(urdf)
    q = np.random.default_rng(3).uniform(-2.0, 2.0, size=(50, 6))
    ours = chain.poses(["link_1", "balancer"], robot.joints, q)
    relative = np.linalg.inv(ours[:, 0]) @ ours[:, 1]
    turned = np.arctan2(relative[:, 0, 2], relative[:, 0, 0])         # a rotation about Y
    assert np.allclose(turned, BALANCER_MULTIPLIER * q[:, 1] + BALANCER_OFFSET, rtol=0, atol=1e-12)
    assert np.allclose(relative[:, :3, 3], [-0.2, 0.3, 0.6], atol=1e-12)
    theirs = frame_poses(urdf, robot.joints, ["balancer"], q)[:, 0]
    assert np.allclose(ours[:, 1], theirs, rtol=0, atol=1e-12)
    assert chain.values(robot.joints, q)["balancer_joint"] == pytest.approx(BALANCER_MULTIPLIER * q[:, 1]
                                                                            + BALANCER_OFFSET, abs=1e-15)
    cell = load_cell(_new(tmp_path)[0])
    assert max(verify_opw(urdf, robot, cell.opw)) <= 1e-9
    from fiberpost.collision import scene_for
    from fiberpost.replay import _carrier_poses

    axes = np.column_stack([q, np.zeros(len(q))])
    replayed = _carrier_poses(cell, ["balancer"], axes)[:, 0]
    assert np.allclose(replayed, cell.robot_base @ theirs, rtol=0, atol=1e-12)
    scene = scene_for(cell)
    b = [body.name for body in scene.bodies].index("balancer")
    assert np.allclose(scene.poses(axes)[:, b], replayed @ scene.bodies[b].local, rtol=0, atol=1e-12)


def test_a_joint_driven_by_no_axis_nor_mimic_is_named_with_its_frozen_links(tmp_path):
    out, _ = _new(tmp_path)
    check = fiberpost("cell", "check", str(out))
    assert ("note: URDF joint 'rod_joint' is driven by no axis and no <mimic>: link(s) rod stay frozen at its "
            "zero") in check.stdout
    assert "'balancer_joint'" not in check.stdout
    chain = read_chain(Path(load_cell(out).urdf))
    assert [j.name for j in chain.frozen(load_cell(out).joints)] == ["rod_joint"]


def test_a_stock_robot_plans_as_the_bundled_one_with_no_edit(tmp_path):
    """With the computed pairs allowed, the smoothed candidate keeps the clearance (no fall-back to the DP
    path) and the trajectory takes the bundled cell's time (the snapshot's, within 1 ms)."""
    out, _ = _new(tmp_path)
    run = fiberpost("plan", str(out), "-o", str(tmp_path / "plan"))
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "plan" / "report.json").read_text())["trajectory"]
    bundled = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", load_cell(out).axes)
    assert report["method"] != "dp" and report["clearance_min_mm"] >= 10.0
    assert report["time_s"] == pytest.approx(bundled.duration, abs=1e-3)


def test_plan_names_the_pair_in_contact_by_construction_and_how_to_allow_it(tmp_path):
    out, _ = _new(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(re.sub(r'\s*\["base_link", "floor"\],.*', "", out.read_text()))
    run = fiberpost("plan", str(bad), "-o", str(tmp_path / "plan"))
    assert run.returncode == 1
    assert ("every colliding node meets base_link / floor, which is closer than the 10 mm clearance in every one "
            "of 2001 sampled poses (in contact by construction): allow it in bad.toml: [collision] allowed = "
            '[["base_link", "floor"]]') in run.stderr, run.stderr


def test_plan_says_how_far_and_where_the_robot_base_would_move(tmp_path):
    """The base 2.5 m behind the bundled cell's: every frame out of reach; the error gives the largest of the
    frames' smallest reach excess over q_p (0.1 mm) and the direction from the base to their wrist centres,
    mostly +X (towards the part)."""
    out, _ = _new(tmp_path)
    far = tmp_path / "far.toml"
    far.write_text(out.read_text().replace("base = { xyz = [0, 0, 0]", "base = { xyz = [-2500, 0, 0]"))
    run = fiberpost("plan", str(far), "-o", str(tmp_path / "plan"))
    assert run.returncode == 1
    found = re.search(r"are out of reach at every q_p: at the best q_p they are up to ([\d.]+) mm beyond the arm's "
                      r"reach \(the wrist centre\); move the robot base at least \d+ mm towards them, along "
                      r"\[([-\d., ]+)\] \(world frame\), or the part as far the other way", run.stderr)
    assert found, run.stderr
    cell = load_cell(far)
    task = read_task(cell.default_task)
    from fiberpost.planning.graph import q_p_samples
    q_p = q_p_samples(cell.limit_arrays()["min"][-1], cell.limit_arrays()["max"][-1], cell.step)
    excess = reach_excess(cell, flange_targets(cell, task.frames, q_p)).min(axis=1)
    assert float(found.group(1)) == pytest.approx(excess.max() * 1000, abs=0.1)
    direction = np.array([float(v) for v in found.group(2).split(",")])
    assert np.linalg.norm(direction) == pytest.approx(1.0, abs=0.02) and direction[0] > 0.9
    assert math.isfinite(excess.max())


def test_the_posture_failure_names_the_pair_every_colliding_node_meets(tmp_path):
    """Every frame has nodes but each posture fails somewhere, all of its nodes there colliding (a graph of
    causes standing in for the planner's): the error names each posture's frame and the one pair."""
    from types import SimpleNamespace

    from fiberpost.planning.graph import ADMISSIBLE, COLLISION
    from fiberpost.planning.planner import _describe_postures

    out, _ = _new(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(re.sub(r'\s*\["base_link", "floor"\],.*', "", out.read_text()))
    cell = load_cell(bad)
    frames, samples, postures = 5, 4, 2
    cause = np.full((frames, samples, postures), ADMISSIBLE)
    cause[3, :, 0] = COLLISION
    cause[1, :, 1] = COLLISION
    home = np.radians([0.0, -90.0, 90.0, 0.0, 30.0, 0.0, 0.0])
    graph = SimpleNamespace(cause=cause, postures=postures, posture_names=("up", "down"),
                            geometry_values=lambda i, k, p: np.tile(home, (len(np.atleast_1d(k)), 1)))
    task = SimpleNamespace(name="course")
    text = _describe_postures(cell, task, graph, np.arange(frames))
    assert text.startswith("course: no posture admits the whole course (a posture is kept along a course): "
                           "posture 0 (up) fails at frame 3; posture 1 (down) fails at frame 1; every colliding "
                           "node meets base_link / floor, which is closer than the 10 mm clearance"), text
