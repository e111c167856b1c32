"""Collision clearance (eq. 9) with python-fcl: the reference cells clear, a fixture in the way is caught."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.collision import scene_for
from fiberpost.kinematics import forward
from fiberpost.trajectory import read_trajectory_csv

SNAPSHOTS = Path(__file__).parent / "snapshots"
LAST_COLLISION_LINE = "roller = { radius = 40.0, width = 90.0 }   # the compaction roller; its contact with the part is allowed\n"
"""The last line of kr210-mandrel.toml's [collision] table: fixtures and keys are added after it."""


def test_scene_of_the_reference_cell(kr210):
    scene = scene_for(kr210)
    assert [b.name for b in scene.robot] == ["link_1", "link_2", "link_3", "link_5", "head", "roller"]
    assert [b.name for b in scene.obstacles] == ["part", "headstock"] and scene.floor_z == 0.0
    assert scene.clearance == pytest.approx(0.01)


def test_distances_are_those_of_the_geometry(kr210):
    # At A = (0, -90, 90, 0, 0, 0) the arm stands straight: the turret cylinder (r 320 mm) starts 75 mm above
    # the floor, the closest pair.
    scene = scene_for(kr210)
    q = np.radians([[0, -90, 90, 0, 0, 0, 0]])
    distance, pairs = scene.distances(q)
    assert distance[0] == pytest.approx(0.075, abs=1e-6) and pairs[0] == "link_1 / floor"


@pytest.mark.parametrize("cell", ["kr210-mandrel", "irb2400-mandrel"])
def test_reference_trajectories_keep_the_clearance(tmp_path, cell):
    run = fiberpost("plan", cell, "-o", str(tmp_path), "--no-smooth")
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["settings"]["collision_checked"] is True and report["settings"]["clearance_mm"] == 10.0
    assert report["trajectory"]["clearance_min_mm"] >= 10.0


def _fixture_in_the_way(cell_copy, kr210):
    """A 200 mm box where the wrist is halfway along the snapshot course."""
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)
    q = traj.spline()(traj.duration / 2)
    wrist = (kr210.robot_base @ forward(kr210, q[None, :-1]))[0, :3, 3] * 1000
    fixture = (f"\n[[collision.fixtures]]\nname = \"clamp\"\nframe = \"world\"\n"
               f"xyz = [{wrist[0]:.1f}, {wrist[1]:.1f}, {wrist[2]:.1f}]\nsize = [200, 200, 200]\n")
    return cell_copy("kr210-mandrel", {LAST_COLLISION_LINE:
                                       LAST_COLLISION_LINE + fixture})


def test_check_catches_a_fixture_in_the_way(tmp_path, cell_copy, kr210):
    cell = _fixture_in_the_way(cell_copy, kr210)
    assert "clamp" in [b.name for b in scene_for(load_cell(cell)).obstacles]
    run = fiberpost("check", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell))
    assert run.returncode == 1 and "collision clearance:" in run.stderr and "clamp" in run.stderr
    skip = fiberpost("check", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell), "--no-collision")
    assert skip.returncode == 0, skip.stderr


def test_post_refuses_a_colliding_trajectory(tmp_path, cell_copy, kr210):
    cell = _fixture_in_the_way(cell_copy, kr210)
    run = fiberpost("post", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(cell),
                    "-o", str(tmp_path / "out"))
    assert run.returncode == 1 and "collision clearance" in run.stderr
    assert not (tmp_path / "out").exists()


def test_fixture_keys_are_checked(cell_copy):
    from fiberpost.errors import CellError
    bad = cell_copy("kr210-mandrel", {LAST_COLLISION_LINE:
                                      LAST_COLLISION_LINE + '[[collision.fixtures]]\n'
                                      'frame = "moon"\nsize = [1, 1, 1]\n'})
    with pytest.raises(CellError, match=r"\[collision.fixtures\[0\]\] frame: must be \"world\" or \"workpiece\""):
        load_cell(bad)


def test_plan_goes_around_a_fixture_in_the_way(tmp_path, cell_copy, kr210):
    # The clamp sits where the unobstructed plan's wrist passes: the search drops the colliding nodes and the
    # trajectory keeps the clearance; the DP optimum over fewer nodes cannot be faster than the free one.
    free = fiberpost("plan", "kr210-mandrel", "-o", str(tmp_path / "free"), "--no-smooth")
    assert free.returncode == 0, free.stderr
    cell = _fixture_in_the_way(cell_copy, kr210)
    run = fiberpost("plan", str(cell), "-o", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    free_report = json.loads((tmp_path / "free" / "report.json").read_text())
    # (the free cell drops a few nodes too: the head would hit the forearm at large A5)
    assert report["nodes_removed"]["collision"] > free_report["nodes_removed"]["collision"]
    assert report["dp"]["time_s"] >= free_report["dp"]["time_s"] - 1e-9
    assert report["trajectory"]["clearance_min_mm"] >= 10.0
    check = fiberpost("check", str(tmp_path / "out" / "trajectory.csv"), "--cell", str(cell))
    assert check.returncode == 0, check.stderr


def test_plan_refuses_an_unavoidable_collision_and_writes_nothing(tmp_path, cell_copy):
    # A sleeve around the whole part, turning with it: the head can reach no task frame.
    sleeve = ('\n[[collision.fixtures]]\nname = "sleeve"\nframe = "workpiece"\nxyz = [750, 0, 0]\n'
              'size = [1600, 700, 700]\n')
    cell = cell_copy("kr210-mandrel", {LAST_COLLISION_LINE:
                                       LAST_COLLISION_LINE + sleeve})
    run = fiberpost("plan", str(cell), "-o", str(tmp_path / "out"))
    assert run.returncode == 1 and "collision" in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert not (tmp_path / "out").exists()
    assert fiberpost("plan", str(cell), "-o", str(tmp_path / "out2"), "--no-collision").returncode == 0


def test_lazy_collision_search_finds_the_optimum_of_the_eager_filter(cell_copy, kr210):
    # On a coarse grid every node can be checked up front (the NodeFilter): the lazy search must find the same
    # optimal time over the collision-free nodes, on a path that keeps the clearance at every node.
    import math

    from fiberpost.planning.planner import PlanOptions, plan_dp
    from fiberpost.task import read_task

    task = read_task(kr210.default_task)
    coarse = PlanOptions(step_deg=5.0, collision=False)
    free = plan_dp(kr210, task, coarse)
    q = free.best.q[len(task) // 2]
    wrist = (kr210.robot_base @ forward(kr210, q[None, :-1]))[0, :3, 3] * 1000
    fixture = (f"\n[[collision.fixtures]]\nname = \"clamp\"\nframe = \"world\"\n"
               f"xyz = [{wrist[0]:.1f}, {wrist[1]:.1f}, {wrist[2]:.1f}]\nsize = [200, 200, 200]\n")
    cell = load_cell(cell_copy("kr210-mandrel", {LAST_COLLISION_LINE:
                                                 LAST_COLLISION_LINE + fixture}))
    scene = scene_for(cell)
    lazy = plan_dp(cell, task, PlanOptions(step_deg=coarse.step_deg))
    eager = plan_dp(cell, task, coarse,
                    node_filter=lambda q, q_p: scene.distances(np.column_stack([q, q_p]))[0] >= scene.clearance)
    assert free.best.time_s < lazy.best.time_s - 1e-3          # the clamp is in the way of the free optimum
    assert lazy.best.time_s == pytest.approx(eager.best.time_s, abs=1e-9)
    assert scene.distances(lazy.best.q)[0].min() >= scene.clearance
    assert 0 < np.sum(lazy.graph.cause == 4) < np.sum(eager.graph.cause == 4)


def test_clearance_option_overrides_the_cell(tmp_path):
    # The snapshot trajectory's closest pair is link_3 / head (self-collision) at 67.4 mm: clear at 60 mm,
    # not at 70 mm.
    snapshot = str(SNAPSHOTS / "kr210-mandrel-trajectory.csv")
    assert fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", "60").returncode == 0
    tight = fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", "70")
    assert tight.returncode == 1 and "link_3 / head 67.4 mm apart" in tight.stderr and "below 70 mm" in tight.stderr
    for bad in ("-1", "nan"):
        run = fiberpost("check", snapshot, "--cell", "kr210-mandrel", "--clearance", bad)
        assert run.returncode == 2 and "--clearance" in run.stderr and "non-negative" in run.stderr


def _stl_cylinder(path: Path, radius_mm: float, length_mm: float, segments: int = 96, binary: bool = True) -> Path:
    """A closed cylinder along X from 0 to length, radius to the vertices, as an STL file in mm."""
    a = np.linspace(0, 2 * np.pi, segments + 1)
    ring = np.column_stack([np.zeros(segments + 1), radius_mm * np.cos(a), radius_mm * np.sin(a)])
    far = ring + [length_mm, 0, 0]
    tris = []
    for n in range(segments):
        tris += [[ring[n], ring[n + 1], far[n]], [far[n], ring[n + 1], far[n + 1]],
                 [[0, 0, 0], ring[n + 1], ring[n]], [[length_mm, 0, 0], far[n], far[n + 1]]]
    tris = np.array(tris, dtype=float)
    if binary:
        import struct

        with open(path, "wb") as f:
            f.write(b"\0" * 80 + struct.pack("<I", len(tris)))
            for t in tris:
                f.write(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0))
    else:
        lines = ["solid cylinder"]
        for t in tris:
            lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in t]
            lines += ["endloop", "endfacet"]
        path.write_text("\n".join(lines + ["endsolid cylinder"]) + "\n")
    return path


def _brute_distances(scene, q):
    """Every checked pair with fcl, no pruning, and the floor as a 40 m box: an independent reference."""
    import fcl

    poses = scene.poses(q)
    floor = fcl.CollisionObject(fcl.Box(40.0, 40.0, 1.0), fcl.Transform(np.eye(3), [0, 0, scene.floor_z - 0.5]))
    objects = [fcl.CollisionObject(b.geometry) for b in scene.bodies]
    out = []
    for n in range(len(q)):
        for body, obj in zip(range(len(objects)), objects):
            obj.setTransform(fcl.Transform(poses[n, body, :3, :3], poses[n, body, :3, 3]))
        d = [fcl.distance(objects[a], objects[b], fcl.DistanceRequest(), fcl.DistanceResult()) for a, b in scene.pairs]
        d += [fcl.distance(objects[a], floor, fcl.DistanceRequest(), fcl.DistanceResult()) for a in scene.floor_bodies]
        out.append(min(d))
    return np.array(out)


def _scene_with_every_shape(tmp_path, cell_copy):
    mesh = _stl_cylinder(tmp_path / "post.stl", 60, 400)
    fixtures = ('\n[[collision.fixtures]]\nname = "block"\nxyz = [1500, 300, 1400]\nsize = [200, 150, 300]\n'
                '\n[[collision.fixtures]]\nname = "post"\nshape = "cylinder"\nxyz = [1300, -400, 1200]\n'
                'abc = [0, 30, 0]\nradius = 80\nlength = 500\n'
                '\n[[collision.fixtures]]\nname = "ball"\nshape = "sphere"\nxyz = [1600, -200, 1800]\nradius = 90\n'
                f'\n[[collision.fixtures]]\nname = "bar"\nshape = "mesh"\nmesh = "{mesh.as_posix()}"\n'
                'frame = "workpiece"\nxyz = [200, 0, 300]\n')
    cell = load_cell(cell_copy("kr210-mandrel", {LAST_COLLISION_LINE:
                                                 LAST_COLLISION_LINE + fixtures}))
    return cell, scene_for(cell)


def test_pruned_distances_equal_every_pair_by_brute_force(tmp_path, cell_copy):
    cell, scene = _scene_with_every_shape(tmp_path, cell_copy)
    assert [b.name for b in scene.obstacles] == ["part", "block", "post", "ball", "bar", "headstock"]
    lim = cell.limit_arrays()
    rng = np.random.default_rng(7)
    q = lim["min"] + (lim["max"] - lim["min"]) * rng.random((300, 7))
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", cell.axes)
    q = np.vstack([q, traj.spline()(np.linspace(0, traj.duration, 100))])
    distance, pairs = scene.distances(q)
    reference = _brute_distances(scene, q)
    touching = reference <= 0
    assert 0 < touching.sum() < len(q) and np.all(distance[touching] <= 0)    # fcl says -1 or 0 when they touch
    np.testing.assert_allclose(distance[~touching], reference[~touching], atol=1e-6)
    cut, _ = scene.distances(q, cutoff=scene.clearance)
    np.testing.assert_array_equal(cut < scene.clearance, distance < scene.clearance)


def test_edge_samples_keep_every_point_within_the_step(kr210):
    # Points on every robot body (bounding-sphere centres and the ends of three axes at the radius) and on the
    # part move at most the step between consecutive samples, measured on a 20x finer subdivision.
    scene = scene_for(kr210)
    lim = kr210.limit_arrays()
    rng = np.random.default_rng(3)
    step = max(scene.clearance, 0.002)
    offsets = np.vstack([np.zeros(3), np.eye(3), -np.eye(3)])
    for _ in range(5):
        a, b = (lim["min"] + (lim["max"] - lim["min"]) * rng.random((2, 7))) * 0.3
        samples = np.vstack([a, scene.edge_samples(a, b), b])
        assert len(samples) > 10
        fine = np.vstack([samples[n] + np.linspace(0, 1, 21)[:-1, None] * (samples[n + 1] - samples[n])
                          for n in range(len(samples) - 1)] + [b])
        poses = scene.poses(fine)
        travel = []
        for i, body in enumerate(scene.bodies):
            points = body.center + body.radius * offsets                                      # (7, 3)
            world = np.einsum("nij,pj->npi", poses[:, i, :3, :3], points) + poses[:, i, None, :3, 3]
            moved = np.linalg.norm(np.diff(world, axis=0), axis=-1).reshape(len(samples) - 1, 20, -1).sum(axis=1)
            travel.append(moved.max())
        assert max(travel) <= step + 1e-9


def test_search_removes_colliding_edges_and_finds_the_brute_force_optimum(kr210):
    # Three task frames far apart and a 30 mm ball where the free path's head passes between frames 0 and 1:
    # the nodes stay clear, the motion does not. Every path of the returned posture, cheapest first, is
    # checked node by node and edge by edge: the first clear one must cost what the search returned.
    import dataclasses
    import math

    from fiberpost.planning.dp import edge_time
    from fiberpost.planning.planner import PlanOptions, plan_dp
    from fiberpost.task import Task, read_task

    helix = read_task(kr210.default_task)
    task = Task("sparse", None, helix.frames[[0, 25, 50]], False)
    step = math.radians(10.0)
    free = plan_dp(kr210, task, PlanOptions(step_deg=math.degrees(step), collision=False))
    mid = (free.best.q[0] + free.best.q[1]) / 2
    ball = (kr210.robot_base @ forward(kr210, mid[None, :-1]))[0] @ np.array([0, 0, 0.3, 1])
    fixture = {"name": "ball", "frame": "world", "shape": "sphere", "radius": 30.0,
               "xyz": (ball[:3] * 1000).tolist(), "abc": [0, 0, 0]}
    cell = dataclasses.replace(kr210, collision={**kr210.collision, "fixtures": [fixture]})
    scene = scene_for(cell)
    assert scene.distances(free.best.q)[0].min() >= scene.clearance          # the free path's nodes are clear

    lazy = plan_dp(cell, task, PlanOptions(step_deg=math.degrees(step)))
    assert lazy.graph.banned and lazy.best.time_s > free.best.time_s + 1e-3
    path_edges = np.vstack([scene.edge_samples(lazy.best.q[i], lazy.best.q[i + 1]) for i in range(2)])
    assert scene.distances(path_edges)[0].min() >= scene.clearance

    g, posture = free.graph, lazy.best.posture
    mask = g.node_mask(posture)
    layers = []
    for i in range(3):
        k, v = np.nonzero(mask[i])
        q = g.node_values(posture, np.full(len(k), i), k, v)
        layers.append(q[scene.distances(q)[0] >= scene.clearance])
    cost = [edge_time(layers[i][:, None], layers[i + 1][None], g.velocity) for i in range(2)]
    total = cost[0][:, :, None] + cost[1][None]
    checked = {}

    def clear(i, a, b):
        if (i, a, b) not in checked:
            s = scene.edge_samples(layers[i][a], layers[i + 1][b])
            checked[i, a, b] = len(s) == 0 or scene.distances(s)[0].min() >= scene.clearance
        return checked[i, a, b]

    for flat in np.argsort(total, axis=None, kind="stable"):
        a, b, c = np.unravel_index(flat, total.shape)
        if clear(0, a, b) and clear(1, b, c):
            break
    assert lazy.best.time_s == pytest.approx(total[a, b, c], abs=1e-9)


def test_allowed_pairs_self_collision_switch_and_names(tmp_path, cell_copy, kr210):
    snapshot = str(SNAPSHOTS / "kr210-mandrel-trajectory.csv")
    head = LAST_COLLISION_LINE
    allowed = cell_copy("kr210-mandrel", {head: head + 'allowed = [["link_3", "head"]]\n'})
    # link_3 / head (67.4 mm) no longer counts: the next pair is link_1 / floor at 75 mm.
    assert fiberpost("check", snapshot, "--cell", str(allowed), "--clearance", "70").returncode == 0
    assert "link_3 / head" not in scene_for(load_cell(allowed)).pair_names()
    off = load_cell(cell_copy("kr210-mandrel", {head: head + "self_collision = false\n"}))
    assert all(name.endswith((" / part", " / headstock")) for name in scene_for(off).pair_names())
    on = scene_for(kr210).pair_names()
    assert "link_3 / head" in on and "link_5 / head" not in on and "link_2 / link_3" not in on   # adjacent
    assert "link_3 / link_5" not in on           # one joint apart once the bodiless link_4 is merged
    unknown = cell_copy("kr210-mandrel", {head: head + 'allowed = [["head", "mandrel"]]\n'})
    run = fiberpost("check", snapshot, "--cell", str(unknown))
    assert run.returncode == 1 and "no body named 'mandrel'" in run.stderr and "Traceback" not in run.stderr


def test_mesh_part_and_stl_formats(tmp_path, cell_copy, kr210):
    # The bundled mandrel as a 96-segment STL (binary and ASCII): the same distances as the cylinder within the
    # tessellation's sagitta, r (1 - cos(pi / 96)) = 0.13 mm, and the same size.
    from fiberpost.mesh import read_stl

    binary = _stl_cylinder(tmp_path / "mandrel.stl", 250, 1500)
    ascii_ = _stl_cylinder(tmp_path / "mandrel-ascii.stl", 250, 1500, binary=False)
    np.testing.assert_allclose(read_stl(binary).triangles, read_stl(ascii_).triangles, atol=1e-6)
    part = 'shape = "cylinder"\nradius = 250.0\nlength = 1500.0\n'
    cell = load_cell(cell_copy("kr210-mandrel", {part: f'shape = "mesh"\nmesh = "{binary.as_posix()}"\n'}))
    assert cell.part.radius == pytest.approx(0.25) and cell.part.length == pytest.approx(1.5)
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)
    q = traj.spline()(np.linspace(0, traj.duration, 60))
    scene, reference = scene_for(cell), scene_for(kr210)
    part_pairs = [n for n, name in enumerate(scene.pair_names()) if name.endswith("/ part")]
    mesh_scene = dataclass_replace(scene, pairs=scene.pairs[part_pairs], floor_bodies=scene.floor_bodies[:0])
    cyl_scene = dataclass_replace(reference, pairs=reference.pairs[part_pairs],
                                  floor_bodies=reference.floor_bodies[:0])
    np.testing.assert_allclose(mesh_scene.distances(q)[0], cyl_scene.distances(q)[0], atol=0.14e-3)
    (tmp_path / "bad.stl").write_text("solid x\nfacet normal 0 0 0\nouter loop\nvertex 1 2\n")
    bad = cell_copy("kr210-mandrel", {part: f'shape = "mesh"\nmesh = "{(tmp_path / "bad.stl").as_posix()}"\n'})
    run = fiberpost("check", str(SNAPSHOTS / "kr210-mandrel-trajectory.csv"), "--cell", str(bad))
    assert run.returncode == 1 and "bad.stl, line 4" in run.stderr and "three numbers" in run.stderr


def dataclass_replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


def test_roller_touches_the_part_and_that_contact_is_allowed(kr210):
    import fcl

    scene = scene_for(kr210)
    names = [b.name for b in scene.bodies]
    assert "roller / part" not in scene.pair_names() and "roller / link_3" not in scene.pair_names()
    assert "link_3 / roller" in scene.pair_names()
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)
    poses = scene.poses(traj.q)
    roller, part = (fcl.CollisionObject(scene.bodies[names.index(n)].geometry) for n in ("roller", "part"))
    for pose in poses:
        for obj, name in ((roller, "roller"), (part, "part")):
            p = pose[names.index(name)]
            obj.setTransform(fcl.Transform(p[:3, :3], p[:3, 3]))
        # touching at every task frame: fcl reports contact (-1) or a gap below 0.1 mm
        assert fcl.distance(roller, part, fcl.DistanceRequest(), fcl.DistanceResult()) < 1e-4


def test_urdf_mesh_collision_elements(tmp_path, cell_copy, kr210):
    # link_5's wrist sphere replaced by an STL box of the same size around the wrist centre (URDF in metres,
    # the STL in mm with scale 0.001): its distances are those of an fcl box.
    import fcl

    urdf = Path(kr210.urdf).read_text()
    sphere = '<geometry><sphere radius="0.13"/></geometry>'
    assert sphere in urdf
    box = 260.0
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * box / 2
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
             (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    lines = ["solid box"] + ["facet normal 0 0 0\nouter loop\n" + "\n".join(
        f"vertex {x} {y} {z}" for x, y, z in corners[list(f)]) + "\nendloop\nendfacet" for f in faces]
    (tmp_path / "wrist.stl").write_text("\n".join(lines + ["endsolid box"]) + "\n")
    (tmp_path / "robot.urdf").write_text(urdf.replace(
        sphere, '<geometry><mesh filename="wrist.stl" scale="0.001 0.001 0.001"/></geometry>'))
    cell = load_cell(cell_copy("kr210-mandrel", {f'urdf = "{Path(kr210.urdf).parent.as_posix()}/{Path(kr210.urdf).name}"':
                                                 f'urdf = "{(tmp_path / "robot.urdf").as_posix()}"'}))
    scene = scene_for(cell)
    wrist = scene.robot[[b.name for b in scene.robot].index("link_5")]
    assert wrist.shape == "mesh" and wrist.radius == pytest.approx(np.sqrt(3) * 0.13)
    traj = read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kr210.axes)
    pose = scene.poses(traj.q[:1])[0, [b.name for b in scene.bodies].index("link_5")]
    part_pose = scene.poses(traj.q[:1])[0, [b.name for b in scene.bodies].index("part")]
    mesh_obj = fcl.CollisionObject(wrist.geometry, fcl.Transform(pose[:3, :3], pose[:3, 3]))
    box_obj = fcl.CollisionObject(fcl.Box(0.26, 0.26, 0.26), fcl.Transform(pose[:3, :3], pose[:3, 3]))
    part = fcl.CollisionObject(scene.obstacles[0].geometry, fcl.Transform(part_pose[:3, :3], part_pose[:3, 3]))
    d_mesh = fcl.distance(mesh_obj, part, fcl.DistanceRequest(), fcl.DistanceResult())
    d_box = fcl.distance(box_obj, part, fcl.DistanceRequest(), fcl.DistanceResult())
    assert d_mesh == pytest.approx(d_box, abs=1e-5) and d_mesh > 0.1


def test_malformed_collision_input_names_the_key(tmp_path, cell_copy, kr210):
    from fiberpost.errors import CellError

    shape = cell_copy("kr210-mandrel", {LAST_COLLISION_LINE: LAST_COLLISION_LINE + '[[collision.fixtures]]\n'
                                        'shape = ["box"]\nsize = [1, 1, 1]\n'})
    with pytest.raises(CellError, match=r"\[collision.fixtures\[0\]\] shape: unknown shape \['box'\]"):
        load_cell(shape)
    urdf = Path(kr210.urdf).read_text().replace('<geometry><sphere radius="0.13"/></geometry>',
                                                '<geometry><mesh filename="w.stl" scale="0.001 x"/></geometry>')
    (tmp_path / "robot.urdf").write_text(urdf)
    bundled = f'urdf = "{Path(kr210.urdf).parent.as_posix()}/{Path(kr210.urdf).name}"'
    cell = load_cell(cell_copy("kr210-mandrel", {bundled: f'urdf = "{(tmp_path / "robot.urdf").as_posix()}"'}))
    with pytest.raises(CellError, match=r"link link_5: mesh 'w.stl': scale must be three positive numbers"):
        scene_for(cell)


@pytest.mark.parametrize("old, new, expected", [
    ('<sphere radius="0.13"/>', '<sphere radius="nan"/>', "<sphere radius> must be 1 finite positive number(s), got 'nan'"),
    ('<sphere radius="0.13"/>', '<sphere radius="-0.1"/>', "<sphere radius> must be 1 finite positive number(s), got '-0.1'"),
    ('<sphere radius="0.13"/>', '<sphere/>', "<sphere radius> must be 1 finite positive number(s), got None"),
    ('<sphere radius="0.13"/>', '<box size="0.1 0.1"/>', "<box size> must be 3 finite positive number(s), got '0.1 0.1'"),
    ('<sphere radius="0.13"/>', '<cylinder radius="0.1" length="x"/>',
     "<cylinder length> must be 1 finite positive number(s), got 'x'"),
])
def test_malformed_urdf_collision_geometry_names_the_link_and_attribute(tmp_path, cell_copy, kr210, old, new, expected):
    """What the fuzzing of URDF files found: a collision element's numbers that do not parse, are not finite or
    are missing give one CellError naming the file, the link and the attribute (not a ValueError)."""
    from fiberpost.errors import CellError

    urdf = Path(kr210.urdf).read_text()
    assert old in urdf
    (tmp_path / "robot.urdf").write_text(urdf.replace(old, new, 1))
    bundled = f'urdf = "{Path(kr210.urdf).parent.as_posix()}/{Path(kr210.urdf).name}"'
    cell = load_cell(cell_copy("kr210-mandrel", {bundled: f'urdf = "{(tmp_path / "robot.urdf").as_posix()}"'}))
    with pytest.raises(CellError) as err:
        scene_for(cell)
    assert str(err.value) == f"{tmp_path / 'robot.urdf'}: link link_5: {expected}"


def test_the_head_runs_along_a6_when_the_urdfs_flange_has_x_along_it(kr210):
    """[robot.opw] flange_rotation [0, -90, 0] (a tool0 with X along A6): the head cylinder lies along the flange
    frame's X, which is A6, not along its Z, which then points sideways."""
    import dataclasses

    from fiberpost.geometry import transform

    turned = dataclasses.replace(kr210, opw=dataclasses.replace(kr210.opw, flange_rotation=(0.0, -math.pi / 2, 0.0)))
    head = next(b for b in scene_for(turned).bodies if b.name == "head")
    length = kr210.collision["head"]["length"] / 1000.0
    np.testing.assert_allclose(head.local[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)      # the cylinder's axis: flange X
    np.testing.assert_allclose(head.local[:3, 3], [length / 2, 0.0, 0.0], atol=1e-12)
    plain = next(b for b in scene_for(kr210).bodies if b.name == "head")
    np.testing.assert_allclose(plain.local, transform(None, [0, 0, length / 2]), atol=1e-15)
