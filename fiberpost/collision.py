"""The collision scene (eq. 9) with python-fcl.

Robot bodies: the URDF's collision elements (cylinder, sphere, box, STL
mesh), the placement head and the compaction roller on the flange.
Obstacles: the part on the positioner (cylinder or STL mesh), fixtures and
the floor from the cell file. Pairs checked: every robot body against every
obstacle, and robot bodies against each other (self-collision) unless their
links are adjacent; pairs in ``[collision] allowed`` (and the roller with the
part) are never checked.

Adjacent links: links joined by a fixed joint are one rigid body, links
without collision geometry are merged into their parent (a wrist's bodiless
intermediate link), and two bodies are adjacent when one moving joint joins
their merged links.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cell import Cell
from .errors import CellError
from .geometry import euler_zyx_to_matrix, frame, rot_x, rot_y, rot_z, transform
from .kinematics import redundant_values, robot_base_in_world, workpiece_in_world
from .kinematics.links import read_chain
from .mesh import read_stl
from .packages import resolve_uri

EDGE_STEP_MIN = 0.002
"""m: the smallest interpolation step of :meth:`Scene.edge_samples` (used when the clearance is below it)."""


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance between segments p0-p1 and q0-q1 (arrays (..., 3)), elementwise; points are segments too.

    The closest points minimize |p0 + s d1 - q0 - t d2| over s, t in [0, 1]: s
    from the unconstrained optimum, clamped, t for that s, clamped, then s
    again for the clamped t (Ericson, Real-Time Collision Detection, 5.1.9).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0

    def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]

    a, e, f, c, b = dot(d1, d1), dot(d2, d2), dot(d2, r), dot(d1, r), dot(d1, d2)
    tiny = 1e-15
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = a * e - b * b
        s = np.where(denom > tiny, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        s = np.where(e > tiny, s, np.clip(-c / a, 0.0, 1.0))          # q a point: the foot on p
        s = np.where(a > tiny, s, 0.0)                                  # p a point
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        s = np.where(t < 0.0, np.where(a > tiny, np.clip(-c / a, 0.0, 1.0), 0.0), s)
        s = np.where(t > 1.0, np.where(a > tiny, np.clip((b - c) / a, 0.0, 1.0), 0.0), s)
        t = np.clip(t, 0.0, 1.0)
    gap = r + s[..., None] * d1 - t[..., None] * d2
    return np.sqrt(dot(gap, gap))


def gap_text(distance: float) -> str:
    """A distance as the messages print it: "12.3 mm apart", or "in contact" when the bodies touch."""
    return "in contact" if distance <= 0 else f"{distance * 1000:.1f} mm apart"


@dataclass(frozen=True, eq=False)
class Body:
    """A collision shape: its name, what carries it (a URDF link, "flange", "world" or "workpiece"), its pose
    there (4x4), the fcl geometry and a bounding sphere (centre in the shape's own frame, radius), m.

    ``capsule`` bounds the shape more tightly: a segment (two points in the shape's frame) and a radius, the
    shape lying within that distance of the segment (a cylinder's axis and radius; a box's longest axis and
    the half-diagonal across it; the bounding sphere for a sphere or mesh).
    """

    name: str
    carrier: str
    local: np.ndarray
    geometry: object
    center: np.ndarray
    radius: float
    shape: str = ""
    size: dict | None = None
    capsule: tuple[np.ndarray, np.ndarray, float] | None = None

    def bounding_capsule(self) -> tuple[np.ndarray, np.ndarray, float]:
        return self.capsule if self.capsule is not None else (self.center, self.center, self.radius)

    def lowest_z(self, poses: np.ndarray) -> np.ndarray:
        """The lowest world z (m) of the body at world poses (N, 4, 4) of its shape frame."""
        rot, z = poses[:, :3, :3], poses[:, 2, 3]
        if self.shape == "sphere":
            return z - self.size["radius"]
        if self.shape == "cylinder":
            a_z = np.abs(rot[:, 2, 2])
            return z - self.size["length"] / 2 * a_z - self.size["radius"] * np.sqrt(np.maximum(0.0, 1 - a_z ** 2))
        if self.shape == "box":
            return z - np.abs(rot[:, 2, :]) @ (np.asarray(self.size["size"]) / 2)
        vertices = self.size["triangles"].reshape(-1, 3)
        return np.min(rot[:, 2, :] @ vertices.T, axis=1) + z


def _body(name: str, carrier: str, local: np.ndarray, shape: str, size: dict) -> Body:
    """A body of a primitive (box: size (3,), cylinder: radius, length along local Z, sphere: radius) or mesh
    (triangles (M, 3, 3) in the local frame), all centred on the local origin except the mesh."""
    import fcl

    center = np.zeros(3)
    capsule = None
    if shape == "box":
        geo, radius = fcl.Box(*size["size"]), float(np.linalg.norm(size["size"]) / 2)
        half = np.asarray(size["size"], dtype=float) / 2
        axis = int(np.argmax(half))
        end = np.zeros(3)
        end[axis] = half[axis]
        capsule = (-end, end, float(np.hypot(*np.delete(half, axis))))
    elif shape == "cylinder":
        geo, radius = fcl.Cylinder(size["radius"], size["length"]), math.hypot(size["radius"], size["length"] / 2)
        end = np.array([0.0, 0.0, size["length"] / 2])
        capsule = (-end, end, float(size["radius"]))
    elif shape == "sphere":
        geo, radius = fcl.Sphere(size["radius"]), size["radius"]
    else:
        triangles = size["triangles"]
        vertices = triangles.reshape(-1, 3)
        geo = fcl.BVHModel()
        geo.beginModel(len(vertices), len(triangles))
        geo.addSubModel(vertices, np.arange(len(vertices)).reshape(-1, 3))
        geo.endModel()
        center = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
        radius = float(np.max(np.linalg.norm(vertices - center, axis=-1)))
    return Body(name, carrier, local, geo, center, radius, shape, size, capsule)


def urdf_numbers(element, attribute: str, count: int, where: str, default: str | None = None,
             positive: bool = False) -> np.ndarray:
    """The ``count`` finite numbers of an attribute of a URDF element (positive ones where asked); CellError
    naming the link, the element, the attribute and its text otherwise."""
    text = element.get(attribute, default)
    try:
        values = np.array([float(v) for v in (text or "").split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,) or not np.all(np.isfinite(values)) or (positive and np.any(values <= 0)):
        raise CellError(f"{where}: <{element.tag} {attribute}> must be {count} finite{' positive' if positive else ''} "
                        f"number(s), got {text!r}")
    return values


def urdf_geometry(element, where: str) -> tuple[np.ndarray, Any]:
    """A URDF ``<collision>`` or ``<visual>`` element: its local frame (from ``<origin>``) and its geometry's
    shape element (None when it has none); CellError naming ``where`` for an origin that does not parse."""
    origin = element.find("origin")
    xyz = np.zeros(3) if origin is None else urdf_numbers(origin, "xyz", 3, where, "0 0 0")
    rpy = np.zeros(3) if origin is None else urdf_numbers(origin, "rpy", 3, where, "0 0 0")
    geometry = element.find("geometry")
    shape = geometry[0] if geometry is not None and len(geometry) else None
    return transform(rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0]), xyz), shape


def primitive_size(shape, where: str) -> dict | None:
    """The size of a URDF ``<cylinder>`` (radius, length), ``<sphere>`` (radius) or ``<box>`` (size), all
    positive; None for another shape; CellError naming ``where`` for a size that does not parse."""
    if shape.tag == "cylinder":
        return {"radius": float(urdf_numbers(shape, "radius", 1, where, positive=True)[0]),
                "length": float(urdf_numbers(shape, "length", 1, where, positive=True)[0])}
    if shape.tag == "sphere":
        return {"radius": float(urdf_numbers(shape, "radius", 1, where, positive=True)[0])}
    if shape.tag == "box":
        return {"size": urdf_numbers(shape, "size", 3, where, positive=True)}
    return None


def _urdf_bodies(cell: Cell) -> list[Body]:
    bodies = []
    root = ET.parse(cell.urdf).getroot()
    for link in root.findall("link"):
        for n, collision in enumerate(link.findall("collision")):
            where = f"{cell.urdf}: link {link.get('name')}"
            local, shape = urdf_geometry(collision, where)
            if shape is None:
                continue
            name = f"{link.get('name')}" + (f"#{n}" if n else "")
            size = primitive_size(shape, where)
            if size is None and shape.tag == "mesh":
                size = _mesh_size(cell, shape, where)
            elif size is None:
                raise CellError(f"{where}: collision geometry <{shape.tag}> is not supported (cylinder, sphere, box, "
                                "mesh)")
            bodies.append(_body(name, link.get("name"), local, shape.tag, size))
    return bodies


def _mesh_size(cell: Cell, shape, where: str) -> dict:
    """The triangles of a collision ``<mesh>``: an STL file (a path, package:// or file://), scaled."""
    filename = shape.get("filename", "")
    mesh_path = resolve_uri(filename, Path(cell.urdf).parent, cell.package_paths, f"{where}: mesh")
    try:
        scale = np.array([float(v) for v in shape.get("scale", "1 1 1").split()])
    except ValueError:
        scale = np.zeros(0)
    if scale.shape != (3,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise CellError(f"{where}: mesh {filename!r}: scale must be three positive numbers, got "
                        f"{shape.get('scale')!r}")
    if mesh_path.suffix.lower() != ".stl":
        raise CellError(f"{where}: collision mesh {filename!r}: only STL files can be read (every "
                        "trajectory is collision-checked; convert it to STL)")
    return {"triangles": read_stl(mesh_path, scale).triangles}


def _link_groups(cell: Cell, carriers: set[str]) -> tuple[dict[str, str], set[frozenset[str]]]:
    """Each URDF link's merged link (fixed joints and bodiless links merged into the parent) and the adjacent
    pairs of merged links (one moving joint apart)."""
    root = ET.parse(cell.urdf).getroot()
    parent_of = {}
    moving = {}
    for joint in root.findall("joint"):
        child, parent = joint.find("child").get("link"), joint.find("parent").get("link")
        parent_of[child] = parent
        moving[child] = joint.get("type") != "fixed"
    links = [link.get("name") for link in root.findall("link")]

    def has_geometry(link: str) -> bool:
        return link in carriers or any(parent_of.get(c) == link and not moving[c] and has_geometry(c)
                                       for c in parent_of)

    group = {}

    def merged(link: str) -> str:
        if link not in group:
            parent = parent_of.get(link)
            if parent is None:
                group[link] = link
            elif not moving[link] or not has_geometry(link):
                group[link] = merged(parent)
            else:
                group[link] = link
        return group[link]

    for link in links:
        merged(link)
    adjacent = {frozenset((group[c], group[p])) for c, p in parent_of.items() if moving[c]}
    return group, adjacent


@dataclass(frozen=True, eq=False)
class Scene:
    """Moving bodies (robot links, head, roller), obstacles (part, fixtures) and the body pairs checked
    (indices into robot + obstacles); the floor, a plane at ``floor_z``, is checked in closed form against
    the robot bodies ``floor_bodies``; ``clearance`` in m."""

    cell: Cell
    robot: tuple[Body, ...]
    obstacles: tuple[Body, ...]
    clearance: float
    pairs: np.ndarray
    motion_radius: np.ndarray
    floor_z: float | None = None
    floor_bodies: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def bodies(self) -> tuple[Body, ...]:
        return self.robot + self.obstacles

    def off_the_part(self) -> "Scene":
        """The scene for motions away from the course (the transfers between courses): the compaction
        roller is checked against the part too, since it only touches it while laying."""
        names = [b.name for b in self.bodies]
        if "roller" not in names or "part" not in names:
            return self
        pair = (names.index("roller"), names.index("part"))
        if any(tuple(p) == pair for p in self.pairs):
            return self
        return dataclasses.replace(self, pairs=np.vstack([self.pairs, np.array([pair], dtype=np.int64)]))

    def pair_names(self) -> list[str]:
        bodies = self.bodies
        return [f"{bodies[a].name} / {bodies[b].name}" for a, b in self.pairs]

    def poses(self, q: np.ndarray) -> np.ndarray:
        """World poses (N, bodies, 4, 4) of every body for axis values q (N, axes)."""
        cell = self.cell
        out = np.empty((len(q), len(self.bodies), 4, 4))
        if self.robot:
            dof = cell.robot_dof
            links = read_chain(cell.urdf).poses([_carrier(cell, b) for b in self.robot], cell.joints, q[:, :dof])
            base = robot_base_in_world(cell, redundant_values(cell, q))
            base = base[:, None] if base.ndim == 3 else base
            out[:, :len(self.robot)] = base @ links @ np.stack([b.local for b in self.robot])
        world = workpiece_in_world(cell, redundant_values(cell, q))
        for b, body in enumerate(self.obstacles, start=len(self.robot)):
            out[:, b] = (world if body.carrier == "workpiece" else np.eye(4)) @ body.local
        return out

    def lower_bounds(self, poses: np.ndarray) -> np.ndarray:
        """A lower bound (N, pairs) of every checked pair's distance at body poses (N, bodies, 4, 4): the
        distance of their bounding capsules' segments less both radii (at most their true distance)."""
        ends = np.stack([np.stack(b.bounding_capsule()[:2]) for b in self.bodies])          # (B, 2, 3)
        radius = np.array([b.bounding_capsule()[2] for b in self.bodies])
        world = np.swapaxes(poses[:, :, :3, :3] @ np.swapaxes(ends, 1, 2), 2, 3) + poses[:, :, None, :3, 3]
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        return (segment_distance(world[:, a, 0], world[:, a, 1], world[:, b, 0], world[:, b, 1])
                - radius[a] - radius[b])

    def distances(self, q: np.ndarray, cutoff: float = math.inf) -> tuple[np.ndarray, list[str]]:
        """Smallest distance (m) over the checked pairs for axis values q (N, axes), and that pair, per
        configuration (0 or negative when they touch).

        Pairs are computed nearest bounding capsules first (:meth:`lower_bounds`)
        and skipped once their bound exceeds the smallest distance found, so the
        result is exact below ``cutoff``; a configuration whose smallest distance
        is at or above it gets some value at or above it (the pair "" when no
        pair's bounding capsules came that close).
        """
        import fcl

        q = np.atleast_2d(np.asarray(q, dtype=float))
        bodies = self.bodies
        poses = self.poses(q)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        gap = self.lower_bounds(poses)                                                          # (N, P)
        order = np.argsort(gap, axis=1, kind="stable")
        objects = [fcl.CollisionObject(body.geometry) for body in bodies]
        request = fcl.DistanceRequest()
        names = self.pair_names()
        floor = np.full(len(q), math.inf)
        floor_body = np.zeros(len(q), dtype=np.int64)
        if self.floor_z is not None and len(self.floor_bodies):
            heights = np.stack([self.robot[i].lowest_z(poses[:, i]) for i in self.floor_bodies], axis=1)
            floor_body = self.floor_bodies[np.argmin(heights, axis=1)]
            floor = heights.min(axis=1) - self.floor_z
        # Where no pair's bound comes below both the floor's distance and the cutoff, no pair is computed.
        nearest = gap.min(axis=1) if gap.shape[1] else np.full(len(q), math.inf)
        out = np.minimum(floor, nearest)
        pairs = [f"{bodies[floor_body[n]].name} / floor" if math.isfinite(floor[n]) and floor[n] <= nearest[n]
                 else "" for n in range(len(q))]
        for n in np.flatnonzero(nearest < np.minimum(floor, cutoff)):
            best, pair = float(floor[n]), f"{bodies[floor_body[n]].name} / floor" if floor[n] < math.inf else ""
            placed = set()
            for p in order[n]:
                if gap[n, p] >= min(best, cutoff):
                    if best >= cutoff and best > gap[n, p]:
                        best, pair = float(gap[n, p]), ""
                    break
                for body in self.pairs[p]:
                    if body not in placed:
                        placed.add(body)
                        objects[body].setTransform(fcl.Transform(poses[n, body, :3, :3], poses[n, body, :3, 3]))
                d = fcl.distance(objects[a[p]], objects[b[p]], request, fcl.DistanceResult())
                if d < best:
                    best, pair = float(d), names[p]
            out[n] = best
            pairs[n] = pair
        return out, pairs

    @property
    def edge_step(self) -> float:
        """m: the most any body point may move between consecutive collision samples (the clearance, at least
        2 mm)."""
        return max(self.clearance, EDGE_STEP_MIN)

    def edge_samples(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """Configurations strictly between q_from and q_to (axis values, linear in joint space) so that no
        point of any body moves more than the step (the clearance, at least 2 mm) relative to any other body
        between consecutive configurations.

        The bound: a point at distance r from a joint's axis moves r |dq|
        for a rotation dq, and r is at most ``motion_radius`` of that joint
        (the joint origins' distances down the chain, plus the farthest
        bounding sphere beyond; for E1 the workpiece bodies' distance from
        the positioner axis), so a point moves at most sum_j R_j |dq_j|.
        With every sample at least the clearance c apart and a step s, two
        bodies are at least c - s / 2 apart anywhere on the motion: for
        c >= 2 mm, s = c and they are at least c / 2 apart (never touching);
        below 2 mm the step stays 2 mm (so a clearance under 1 mm does not
        guarantee that they never touch between samples).
        """
        step = self.edge_step
        travel = float(np.sum(self.motion_radius * np.abs(np.asarray(q_to) - np.asarray(q_from))))
        count = math.ceil(travel / step)
        u = np.arange(1, count)[:, None] / count
        return q_from + u * (np.asarray(q_to) - q_from)


def _carrier(cell: Cell, body: Body) -> str:
    """The URDF link a robot body moves with."""
    return cell.flange if body.carrier == "flange" else body.carrier


def _motion_radius(cell: Cell, robot: list[Body], obstacles: list[Body]) -> np.ndarray:
    """R_j (m) per axis: the farthest any robot body point can be from joint j's axis (bound along the chain),
    and for E1 the farthest workpiece body point from the positioner axis."""
    chain = read_chain(cell.urdf)
    zero = np.zeros((1, cell.robot_dof))
    radius = np.zeros(len(cell.axes))
    for body in robot:
        # The moving joints from the body up to the root, their origins (the axes pass through them) and the
        # body's sphere centre, at zero.
        moving = [j for j in chain.path(_carrier(cell, body)) if j.kind != "fixed"][::-1]
        poses = chain.poses([j.child for j in moving] + [_carrier(cell, body)], cell.joints, zero)[0]
        point = (poses[-1] @ body.local @ np.append(body.center, 1.0))[:3]
        reach = body.radius
        for joint, origin in zip(moving, poses[:-1, :3, 3]):     # up the chain: add each link's length
            reach += float(np.linalg.norm(point - origin))
            point = origin
            if joint.name in cell.joints:
                a = cell.joints.index(joint.name)
                radius[a] = max(radius[a], reach)
    h = 1e-6
    dof, redundant = cell.robot_dof, len(cell.redundant)
    last = len(cell.positioner_axes) - 1
    q0 = np.zeros((2, redundant))
    q0[1, last] = h
    w0, w1 = workpiece_in_world(cell, q0[:, 0] if redundant == 1 else q0)
    # Axis origins at home (a point on each axis line): an outer axis j moves a body point at most by its
    # distance from o_j, at most |o_j+1 - o_j| + ... + |c - o_last| + the body's radius whatever the inner
    # axes' angles (rotations about the inner axes keep |c - o_last| and the origins' distances).
    origins, pose = [], cell.positioner_base
    for axis in cell.positioner_axes:
        pose = pose @ axis.offset
        origins.append(pose[:3, 3])
    for body in obstacles:
        if body.carrier == "workpiece":
            c = body.local @ np.append(body.center, 1.0)
            moved = np.linalg.norm((w1 @ c)[:3] - (w0 @ c)[:3]) / h
            radius[dof + last] = max(radius[dof + last], moved + body.radius)
            reach = float(np.linalg.norm((w0 @ c)[:3] - origins[last])) + body.radius
            for j in range(last - 1, -1, -1):
                reach += float(np.linalg.norm(origins[j + 1] - origins[j]))
                radius[dof + j] = max(radius[dof + j], reach)
    if cell.track is not None:
        radius[-1] = 1.0          # the track moves every robot point by as much as it moves (m per m)
    return radius


def _flange_turn(cell: Cell) -> np.ndarray:
    """The rotation (3, 3) from the cell's flange frame to one whose Z is along A6: R(flange_rotation)^T."""
    if cell.opw is None or not any(cell.opw.flange_rotation):
        return np.eye(3)
    return euler_zyx_to_matrix(np.asarray(cell.opw.flange_rotation)).T


def scene_for(cell: Cell) -> Scene | None:
    """The cell's scene, or None when neither its URDF nor its [collision] table gives any geometry."""
    table = cell.collision
    robot = _urdf_bodies(cell)
    head = table.get("head")
    if head:
        # Along A6 from the flange: the flange frame's Z, or where [robot.opw] flange_rotation turns the URDF's
        # flange off it (an X or Y along A6), that frame's axis along A6.
        radius, length = head["radius"] / 1000.0, head["length"] / 1000.0
        along = _flange_turn(cell)
        robot.append(_body("head", "flange", transform(along, along @ [0.0, 0.0, length / 2]), "cylinder",
                           {"radius": radius, "length": length}))
    roller = table.get("roller")
    if roller:
        # Its axis along the tool Y (across the course), touching the part at the TCP from the flange side.
        radius, width = roller["radius"] / 1000.0, roller["width"] / 1000.0
        local = cell.tcp @ transform(rot_x(math.pi / 2), [0, 0, -radius])
        robot.append(_body("roller", "flange", local, "cylinder", {"radius": radius, "length": width}))
    obstacles = []
    part = cell.part
    if part is not None and part.shape == "cylinder":
        # Along workpiece X from 0 to length; fcl's cylinder is along its Z, centred.
        local = transform(rot_y(math.pi / 2), [part.length / 2, 0, 0])
        obstacles.append(_body("part", "workpiece", local, "cylinder", {"radius": part.radius, "length": part.length}))
    elif part is not None and part.shape == "sphere":
        obstacles.append(_body("part", "workpiece", np.eye(4), "sphere", {"radius": part.radius}))
    elif part is not None and part.shape == "mesh":
        obstacles.append(_body("part", "workpiece", np.eye(4), "mesh",
                               {"triangles": read_stl(part.mesh, part.mesh_scale).triangles}))
    for fixture in table.get("fixtures", []):
        local = frame(np.array(fixture["xyz"], dtype=float) / 1000.0, np.radians(np.array(fixture["abc"], dtype=float)))
        shape = fixture.get("shape", "box")
        if shape == "box":
            size = {"size": np.array(fixture["size"], dtype=float) / 1000.0}
        elif shape == "mesh":
            size = {"triangles": read_stl(fixture["mesh"], fixture["mesh_scale"]).triangles}
        else:
            size = {k: fixture[k] / 1000.0 for k in ("radius", "length") if k in fixture}
        obstacles.append(_body(fixture["name"], fixture["frame"], local, shape, size))
    floor_z = float(table["floor_z_mm"]) / 1000.0 if "floor_z_mm" in table else None
    if not robot or not (obstacles or floor_z is not None):
        return None
    carriers = {b.carrier if b.carrier != "flange" else cell.flange for b in robot}
    pairs, floor_bodies = _pairs(cell, robot, obstacles, carriers, table)
    clearance = cell.clearance
    return Scene(cell, tuple(robot), tuple(obstacles), clearance, pairs, _motion_radius(cell, robot, obstacles),
                 floor_z, floor_bodies)


def _pairs(cell: Cell, robot: list[Body], obstacles: list[Body], carriers: set[str],
           table: dict) -> tuple[np.ndarray, np.ndarray]:
    """The body pairs checked (indices into robot + obstacles) and the robot bodies checked against the floor."""
    names = [b.name for b in robot + obstacles] + (["floor"] if "floor_z_mm" in table else [])
    allowed = {frozenset(p) for p in table.get("allowed", [])}
    if any(b.name == "roller" for b in robot) and any(b.name == "part" for b in obstacles):
        allowed.add(frozenset(("roller", "part")))          # the compaction roller presses on the part
    for pair in sorted(allowed, key=sorted):
        for name in pair:
            if name not in names:
                raise CellError(f"{cell.path}: [collision] allowed: no body named {name!r} (bodies: "
                                f"{', '.join(names)})")
    group, adjacent = _link_groups(cell, carriers)
    link = [group.get(b.carrier if b.carrier != "flange" else cell.flange, b.carrier) for b in robot]
    pairs = []
    n_robot = len(robot)
    for a in range(n_robot):
        for b in range(n_robot, n_robot + len(obstacles)):
            if frozenset((names[a], names[b])) not in allowed:
                pairs.append((a, b))
    if table.get("self_collision", True):
        for a in range(n_robot):
            for b in range(a + 1, n_robot):
                if (link[a] == link[b] or frozenset((link[a], link[b])) in adjacent
                        or frozenset((names[a], names[b])) in allowed):
                    continue
                pairs.append((a, b))
    floor = [a for a in range(n_robot) if frozenset((names[a], "floor")) not in allowed]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(floor, dtype=np.int64)
