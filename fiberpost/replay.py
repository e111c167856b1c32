"""replay.html: a self-contained 3D replay of a cell's motion, in meshcat's three.js viewer (inlined).

The page holds meshcat's viewer bundle (``meshcat/viewer/dist/main.min.js``,
MIT) and a list of meshcat commands built here as JSON: ``set_object`` (three.js
JSON of every body), ``set_transform`` (fixed poses) and one
``set_animation`` whose tracks are the world poses of the moving frames (the
robot's links, the positioner flange and the TCP), sampled at up to
:data:`FPS` frames per second of motion. Its own controls (play/pause, the
time slider ``#time`` in seconds, the speed) set the animation time; the
viewer interpolates between samples (positions linearly, rotations by
slerp). Everything is drawn in the cell's world frame, metres, Z up.

What is drawn: the robot (the URDF's visual elements where they are STL
meshes or primitives, else its collision bodies; without any collision
geometry, cylinders between the joint origins), the placement head and the
roller, the positioner's faceplate (and the frame of each positioner axis after the
first, carried by the one before), the track's rail under the robot (the robot's base
carried along it by T1), the part, the fixtures, each course (its
task frames' origins) as a line on the part that turns with it, the laid tows
of a course with tows on a cell with a ``[head]`` as bands on the part
(:func:`tow_band`), the TCP's trace in the world (courses and links in two
colours) and the smallest clearance (its pair's nearest points, shown around
its time). The courses and the bands are drawn whole from the first frame on;
only the trace grows with the time. The camera starts on the part
(:func:`_camera`).

The same input gives the same bytes: no random ids, numbers rounded to 0.01 mm
(the bands' vertices to 1e-7 m) and 1e-6.
"""

from __future__ import annotations

import html
import importlib.util
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .cell import Cell
from .errors import CellError, FiberpostError
from .geometry import rot_x, rot_y, rot_z, transform
from .kinematics import forward, redundant_values, robot_base_in_world
from .kinematics.chain import positioner_axis_frames, positioner_pose
from .kinematics.links import read_chain
from .mesh import read_stl
from .packages import resolve_uri
from .task import Task
from .tows import TowEnd, arc_length, tow_ends, tow_pieces
from .trajectory import Trajectory

FPS = 50
"""Samples per second of motion, lowered for long motions so that there are at most :data:`MAX_FRAMES`."""
MAX_FRAMES = 30000
DECIMALS = 5            # m: 0.01 mm
QUAT_DECIMALS = 6
BAND_DECIMALS = 7       # m: a band's edge is where CAM puts the tow's edge, kept to 0.1 um
BAND_LIFT = 0.0005
"""m a tow's band lies off the course along the task frames' Z (the outward normal), so the part does not hide it."""
BAND_OPACITY = 0.85
CAMERA_FOV_DEG = 75.0
"""meshcat's default camera: its vertical field of view."""
CAMERA_ELEVATIONS_DEG = (20.0, 40.0, 60.0)
"""Tried in turn for the first view of the part: how far above the horizontal the camera looks down."""
CLEARANCE_SHOWN_S = 0.25
"""s either side of the smallest clearance's time during which its marker is shown."""
RAIL_WIDTH = 0.5
RAIL_HEIGHT = 0.06
RAIL_END = 0.4
"""m: the track's rail, as wide and high as this, reaches this far past the base at either end of T1's range."""

COLOURS = {
    "robot": 0xF28C28, "tool": 0x505050, "part": 0xD9C7A3, "positioner": 0x8A8F98, "fixture": 0x7A8CA8,
    "course": 0x0044DD, "tow": 0x16A34A, "tow_alt": 0x0E7490, "trace_course": 0xFFD400, "trace_link": 0xFF33CC,
    "tcp": 0xFF2020, "clearance": 0xFF0000, "track": 0x5A5F66,
}
"""tow, tow_alt: the bands of odd and of even tows, so that neighbouring tows stay apart."""


class ReplayError(FiberpostError):
    """A replay cannot be made (the viewer is missing, a file is not HTML)."""


@dataclass(frozen=True, eq=False)
class Piece:
    """One part of the motion: a course (its task drawn on the part) or a link between courses."""

    trajectory: Trajectory
    kind: str = "course"
    task: Task | None = None


@dataclass(frozen=True)
class Replay:
    """The page and what could not be drawn as given (one line each, for ``warning:`` lines)."""

    html: str
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class _Item:
    """A drawn shape: its name, the frame that carries it (a URDF link, "workpiece", "positioner" (its
    flange) or "world"), its pose there (4x4), the shape ("box", "cylinder" along local Z, "sphere",
    "mesh") and its size (m; a mesh's triangles (M, 3, 3)) and its colour."""

    name: str
    carrier: str
    local: np.ndarray
    shape: str
    size: dict
    colour: int


# ---------------------------------------------------------------------------------------------- the cell


def _visual_items(cell: Cell) -> tuple[dict[str, list[_Item]], list[str]]:
    """The URDF's visual elements per link (STL meshes and primitives) and a warning for each link whose
    visual cannot be drawn (a mesh in another format or not found, a size or origin that does not parse): that
    link is drawn from its collision bodies. An empty dict when no visual element is an STL mesh."""
    from .collision import primitive_size, urdf_geometry, urdf_numbers

    root = ET.parse(cell.urdf).getroot()
    visuals: dict[str, list[_Item]] = {}
    warnings: list[str] = []
    meshes = root.iterfind("link/visual/geometry/mesh")
    if not any((m.get("filename") or "").lower().endswith(".stl") for m in meshes):
        return {}, []
    for link in root.findall("link"):
        name = link.get("name")
        items: list[_Item] = []
        for n, visual in enumerate(link.findall("visual")):
            where, shape = f"link {name}", None
            try:
                local, shape = urdf_geometry(visual, where)
                if shape is None:
                    continue
                size = primitive_size(shape, where)
                if size is None and shape.tag == "mesh":
                    path = resolve_uri(shape.get("filename", ""), Path(cell.urdf).parent, cell.package_paths, where)
                    if path.suffix.lower() != ".stl":
                        raise CellError(f"{where}: not an STL file")
                    scale = urdf_numbers(shape, "scale", 3, where, "1 1 1", positive=True)
                    size = {"triangles": read_stl(path, scale).triangles}
            except CellError as exc:
                what = f"visual mesh {shape.get('filename', '')!r}" if shape is not None and shape.tag == "mesh" \
                    else "visual"
                warnings.append(f"{cell.urdf}: link {name}: {what} cannot be drawn ({exc}); the replay draws its "
                                "collision bodies instead")
                items = []
                break
            if size is not None:
                items.append(_Item(f"{name}.visual" + (f"#{n}" if n else ""), name, local, shape.tag, size,
                                   COLOURS["robot"]))
        if items:
            visuals[name] = items
    return visuals, warnings


def replay_warnings(cell: Cell) -> list[str]:
    """What the replay of this cell cannot draw as the URDF gives it (visual meshes not in STL)."""
    return _visual_items(cell)[1]


def _robot_chain_items(cell: Cell) -> list[_Item]:
    """Without collision geometry: a cylinder from each link's origin to the next joint's, up to the flange,
    and a ball at each moving joint."""
    path = read_chain(cell.urdf).path(cell.flange)
    reach = sum(float(np.linalg.norm(j.origin[:3, 3])) for j in path) or 1.0
    radius = 0.03 * reach
    items = []
    for joint in path:
        end = joint.origin[:3, 3]
        length = float(np.linalg.norm(end))
        if length > 1e-9:
            items.append(_Item(joint.parent, joint.parent, _along_z(np.zeros(3), end), "cylinder",
                               {"radius": radius, "length": length}, COLOURS["robot"]))
        if joint.kind != "fixed":
            items.append(_Item(f"{joint.child}.joint", joint.child, np.eye(4), "sphere", {"radius": 1.4 * radius},
                               COLOURS["tool"]))
    return items


def _along_z(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The pose of a cylinder (along its local Z, centred) from ``start`` to ``end``."""
    axis = (end - start) / np.linalg.norm(end - start)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    return transform(np.stack([x, np.cross(axis, x), axis], axis=-1), (start + end) / 2)


def _body_item(cell: Cell, body, colour: int) -> _Item:
    """A collision body drawn as it is; "flange" (the head, the roller) is the robot's flange link."""
    carrier = cell.flange if body.carrier == "flange" else body.carrier
    return _Item(body.name, carrier, body.local, body.shape, body.size, colour)


def _cell_items(cell: Cell, scene, tasks: Sequence[Task]) -> tuple[list[_Item], list[str]]:
    """Everything drawn of the cell, and the warnings."""
    visuals, warnings = _visual_items(cell)
    items: list[_Item] = []
    if scene is None:
        items += _robot_chain_items(cell)
    else:
        drawn = set()
        for body in scene.robot:
            if body.carrier in visuals:
                if body.carrier not in drawn:
                    items += visuals[body.carrier]
                    drawn.add(body.carrier)
                continue
            tool = body.carrier == "flange"
            items.append(_body_item(cell, body, COLOURS["tool"] if tool else COLOURS["robot"]))
        for link, extra in visuals.items():       # visual links without collision bodies
            if link not in drawn and not any(b.carrier == link for b in scene.robot):
                items += extra
    # The positioner's faceplate: a hexagonal plate at its flange, across its axis, behind the part and as wide
    # as the part or the courses.
    axis = np.eye(3)[{"x": 0, "y": 1, "z": 2}[_part_axis(cell)]]
    reach = [cell.part.radius] if cell.part is not None else []
    for task in tasks:
        p = (cell.part_mount @ task.frames)[:, :3, 3]
        reach.append(float(np.max(np.linalg.norm(p - np.outer(p @ axis, axis), axis=1))))
    radius = 1.15 * max(reach) if reach and max(reach) > 0 else 0.2
    thickness = 0.04
    items.append(_Item("faceplate", "positioner", _along_z(-thickness * axis, np.zeros(3)), "cylinder",
                       {"radius": radius, "length": thickness, "segments": 6}, COLOURS["positioner"]))
    items += _positioner_axis_items(cell, radius)
    if cell.track is not None:
        items.append(_rail_item(cell))
    obstacles = scene.obstacles if scene is not None else ()
    for body in obstacles:
        items.append(_body_item(cell, body, COLOURS["part"] if body.name == "part" else COLOURS["fixture"]))
    if scene is None and cell.part is not None and cell.part.shape == "cylinder":
        items.append(_Item("part", "workpiece", transform(rot_y(math.pi / 2), [cell.part.length / 2, 0, 0]),
                           "cylinder", {"radius": cell.part.radius, "length": cell.part.length}, COLOURS["part"]))
    return items, warnings


def _part_axis(cell: Cell) -> str:
    """The letter of the axis that turns the part in the positioner's flange frame: its last axis's."""
    return cell.positioner_axes[-1].axis if cell.positioner_axes else cell.positioner_axis


def _positioner_axis_items(cell: Cell, radius: float) -> list[_Item]:
    """The frame of each positioner axis after the first (E2, carried by E1): a hub along its axis, half the
    faceplate's ``radius`` wide, and an arm from the frame before it where the axis stands off it."""
    items = []
    for axis in cell.positioner_axes[1:]:
        carrier = f"positioner-{axis.name}"
        direction = np.eye(3)[{"x": 0, "y": 1, "z": 2}[axis.axis]]
        length = 0.6 * radius
        items.append(_Item(f"{axis.name}-hub", carrier, _along_z(-length / 2 * direction, length / 2 * direction),
                           "cylinder", {"radius": radius / 2, "length": length, "segments": 6},
                           COLOURS["positioner"]))
        back = -axis.offset[:3, :3].T @ axis.offset[:3, 3]              # the frame before, seen from this one
        if np.linalg.norm(back) > 1e-3:
            items.append(_Item(f"{axis.name}-arm", carrier, _along_z(back, np.zeros(3)), "cylinder",
                               {"radius": radius / 6, "length": float(np.linalg.norm(back))},
                               COLOURS["positioner"]))
    return items


def _rail_item(cell: Cell) -> _Item:
    """The track's rail in the world: a box along the track's direction under the robot's base (its top at the
    base's origin, across the base's Z), from T1's minimum to its maximum and :data:`RAIL_END` beyond."""
    track = cell.track
    limit = cell.limits[cell.axes.index(track.name)]
    x = track.direction
    up = cell.robot_base[:3, 2]
    z = up - (up @ x) * x
    z = z / np.linalg.norm(z) if np.linalg.norm(z) > 1e-6 else np.cross(x, [1.0, 0.0, 0.0] if abs(x[0]) < 0.9
                                                                           else [0.0, 1.0, 0.0])
    z = z / np.linalg.norm(z)
    centre = cell.robot_base[:3, 3] + track.origin + (limit.min + limit.max) / 2 * x - RAIL_HEIGHT / 2 * z
    pose = transform(np.stack([x, np.cross(z, x), z], axis=-1), centre)
    return _Item("track-rail", "world", pose, "box",
                 {"size": [limit.max - limit.min + 2 * RAIL_END, RAIL_WIDTH, RAIL_HEIGHT]}, COLOURS["track"])


# ------------------------------------------------------------------------------------------------ the tows


def tow_band(task: Task, tows: int, tow_width: float, add: TowEnd, cut: TowEnd) -> np.ndarray:
    """The band of one laid piece of tow, from its ``add`` to its ``cut`` end: its vertices (2m, 3) in the
    workpiece frame, the tow's two edges in turn (left, right, left, ...) at m stations along the course.

    The stations are the arc lengths s of the two ends and of the course frames between them; at each, the
    course polyline's point p(s) and the frames' Y (across the travel) and Z (the outward normal), linear
    between frames and made unit. Tow j of k lies across the course at o_j = (j - (k + 1) / 2) · w (w the tow
    width), its edges at p(s) + (o_j ∓ w / 2) · Y(s) + BAND_LIFT · Z(s).
    """
    frames = task.frames
    points = frames[:, :3, 3]
    arc = arc_length(points)
    inside = arc[(arc > add.at) & (arc < cut.at)]
    s = np.concatenate([[add.at], inside, [cut.at]])
    seg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(arc) - 2)
    length = arc[seg + 1] - arc[seg]
    u = np.divide(s - arc[seg], length, out=np.zeros_like(s), where=length > 0)[:, None]

    def along(values: np.ndarray) -> np.ndarray:
        return values[seg] + u * (values[seg + 1] - values[seg])

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    centre, across, normal = along(points), unit(along(frames[:, :3, 1])), unit(along(frames[:, :3, 2]))
    offset = (add.tow - (tows + 1) / 2) * tow_width
    edges = np.stack([centre + (offset + side * tow_width / 2) * across + BAND_LIFT * normal
                      for side in (-1.0, 1.0)], axis=1)
    return edges.reshape(-1, 3)


def _course_bands(task: Task, head) -> tuple[list[tuple[str, int, np.ndarray]], str | None]:
    """The bands of a course's laid tows (their names' tail "tow-n", the tow, the vertices) and a warning
    when its tows cannot be drawn (their count is not the head's, or they do not read as tow ends)."""
    where = task.path or task.name
    if task.tows.shape[1] != head.tows:
        return [], (f"{where}: the tows column gives {task.tows.shape[1]} tows per frame, the cell's [head] has "
                    f"{head.tows}; the replay draws no tows on this course")
    try:
        pieces = tow_pieces(tow_ends(task))
    except FiberpostError as exc:
        return [], f"{exc}; the replay draws no tows on this course"
    bands, count = [], {}
    for add, cut in pieces:
        count[add.tow] = count.get(add.tow, 0) + 1
        bands.append((f"{add.tow}-{count[add.tow]}", add.tow,
                      tow_band(task, head.tows, head.tow_width, add, cut)))
    return bands, None


# ------------------------------------------------------------------------------------------------ poses


_FIXED = ("world", "workpiece")
"""Carriers drawn at fixed poses: the world, and the workpiece inside the positioner's flange frame."""


def _carrier_poses(cell: Cell, carriers: list[str], q: np.ndarray) -> np.ndarray:
    """World poses (N, len(carriers), 4, 4) of carriers (URDF links, "positioner", "workpiece", "world", the
    frame "positioner-E2" of a positioner axis after the first) for axis values q (N, axes)."""
    out = np.empty((len(q), len(carriers), 4, 4))
    axes = [c for c in carriers if c.startswith("positioner-")]
    links = [c for c in carriers if c not in ("world", "workpiece", "positioner") and c not in axes]
    if links:
        base = robot_base_in_world(cell, redundant_values(cell, q))
        base = base[:, None] if base.ndim == 3 else base
        link_poses = base @ read_chain(cell.urdf).poses(links, cell.joints, q[:, :cell.robot_dof])
    flange = cell.positioner_base @ positioner_pose(cell, redundant_values(cell, q))
    if axes:
        frames = dict(zip((a.name for a in cell.positioner_axes),
                          positioner_axis_frames(cell, redundant_values(cell, q))))
    for k, carrier in enumerate(carriers):
        if carrier in axes:
            out[:, k] = cell.positioner_base @ frames[carrier.removeprefix("positioner-")]
        elif carrier == "world":
            out[:, k] = np.eye(4)
        elif carrier == "positioner":
            out[:, k] = flange
        elif carrier == "workpiece":
            out[:, k] = flange @ cell.part_mount
        else:
            out[:, k] = link_poses[:, links.index(carrier)]
    return out


def _frame_path(carrier: str) -> str:
    """The meshcat path of a carrier's frame."""
    if carrier.startswith("positioner-"):
        return f"/fiberpost/{carrier}"
    return {"world": "/fiberpost/world", "positioner": "/fiberpost/positioner",
            "workpiece": "/fiberpost/positioner/workpiece"}.get(carrier, f"/fiberpost/robot/{carrier}")


def tcp_in_world(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The TCP's world position (N, 3) for axis values q (N, axes)."""
    flange = robot_base_in_world(cell, redundant_values(cell, q)) @ forward(cell, q[:, :cell.robot_dof])
    return flange[:, :3, :3] @ cell.tcp[:3, 3] + flange[:, :3, 3]


def _quaternions(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) as three.js orders them (x, y, z, w) of rotation matrices (N, 3, 3), each with
    the sign nearer its predecessor (so that interpolation takes the short way)."""
    m = rot
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cand = np.stack([
        np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1], 1 + trace], -1),
        np.stack([1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0],
                  m[:, 2, 1] - m[:, 1, 2]], -1),
        np.stack([m[:, 0, 1] + m[:, 1, 0], 1 + m[:, 1, 1] - m[:, 0, 0] - m[:, 2, 2], m[:, 1, 2] + m[:, 2, 1],
                  m[:, 0, 2] - m[:, 2, 0]], -1),
        np.stack([m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1], 1 + m[:, 2, 2] - m[:, 0, 0] - m[:, 1, 1],
                  m[:, 1, 0] - m[:, 0, 1]], -1),
    ], axis=1)                                                   # (N, 4 candidates, 4)
    # The candidate of the largest magnitude (Shepperd): 4w^2 = 1 + trace, 4x^2 = 1 + 2 m00 - trace, ...
    diagonal = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], -1)
    best = np.argmax(np.concatenate([trace[:, None], 2 * diagonal - trace[:, None]], -1), -1)
    quat = cand[np.arange(len(m)), best]
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    flips = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], -1) < 0, -1.0, 1.0))
    quat[1:] *= flips[:, None]
    return quat


# ------------------------------------------------------------------------------------ three.js JSON


def _round(values: np.ndarray, decimals: int) -> list:
    return (np.round(np.asarray(values, dtype=float), decimals) + 0.0).tolist()


def _column_major(matrix: np.ndarray) -> list:
    """A 4x4 pose as three.js stores it (column by column)."""
    return _round(np.asarray(matrix, dtype=float).T.ravel(), 6)


def _geometry(item: _Item, uid: str) -> tuple[dict, np.ndarray]:
    """The three.js JSON geometry of an item and the matrix that puts it in the item's frame."""
    size = item.size
    if item.shape == "box":
        w, h, d = (float(v) for v in size["size"])
        return {"uuid": uid, "type": "BoxGeometry", "width": w, "height": h, "depth": d}, np.eye(4)
    if item.shape == "cylinder":
        # three.js cylinders stand along their Y: turned onto Z.
        return ({"uuid": uid, "type": "CylinderGeometry", "radiusTop": size["radius"], "radiusBottom": size["radius"],
                 "height": size["length"], "radialSegments": size.get("segments", 32)},
                transform(rot_x(math.pi / 2)))
    if item.shape == "sphere":
        return ({"uuid": uid, "type": "SphereGeometry", "radius": size["radius"], "widthSegments": 24,
                 "heightSegments": 16}, np.eye(4))
    positions = np.asarray(size["triangles"], dtype=float).reshape(-1)
    return ({"uuid": uid, "type": "BufferGeometry", "data": {"attributes": {"position": {
        "itemSize": 3, "type": "Float32Array", "array": _round(positions, DECIMALS), "normalized": False}}}},
            np.eye(4))


def _object(name: str, geometry: dict, material: dict, kind: str = "Mesh",
            matrix: np.ndarray | None = None) -> dict:
    return {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [geometry], "materials": [material],
            "object": {"uuid": f"o-{geometry['uuid']}", "type": kind, "name": name, "geometry": geometry["uuid"],
                       "material": material["uuid"], "matrix": _column_major(np.eye(4) if matrix is None else matrix)}}


def _mesh_material(uid: str, colour: int, opacity: float = 1.0, **extra: Any) -> dict:
    return {"uuid": uid, "type": "MeshPhongMaterial", "color": colour, "side": 2, "transparent": opacity < 1,
            "opacity": opacity, **extra}


def _line(name: str, uid: str, points: np.ndarray, colour: int, colours: np.ndarray | None = None) -> dict:
    attributes = {"position": {"itemSize": 3, "type": "Float32Array", "array": _round(points.reshape(-1), DECIMALS),
                               "normalized": False}}
    if colours is not None:
        attributes["color"] = {"itemSize": 3, "type": "Float32Array", "array": _round(colours.reshape(-1), 3),
                               "normalized": False}
    geometry = {"uuid": uid, "type": "BufferGeometry", "data": {"attributes": attributes}}
    material = {"uuid": f"m-{uid}", "type": "LineBasicMaterial", "color": 0xFFFFFF if colours is not None else colour,
                "vertexColors": colours is not None}
    return _object(name, geometry, material, "Line")


def _band(name: str, uid: str, vertices: np.ndarray, colour: int) -> dict:
    """A band (a triangle strip of vertices (2m, 3), its two edges in turn) as an indexed three.js mesh."""
    first = np.arange(0, len(vertices) - 2, 2)
    index = np.stack([first, first + 1, first + 2, first + 1, first + 3, first + 2], axis=-1).reshape(-1)
    geometry = {"uuid": uid, "type": "BufferGeometry", "data": {
        "attributes": {"position": {"itemSize": 3, "type": "Float32Array",
                                    "array": _round(vertices.reshape(-1), BAND_DECIMALS), "normalized": False}},
        "index": {"type": "Uint32Array", "array": index.tolist()}}}
    material = {"uuid": f"m-{uid}", "type": "MeshBasicMaterial", "color": colour, "side": 2, "transparent": True,
                "opacity": BAND_OPACITY, "depthWrite": False}
    return _object(name, geometry, material)


def _rgb(colour: int) -> np.ndarray:
    return np.array([(colour >> 16) & 255, (colour >> 8) & 255, colour & 255], dtype=float) / 255.0


# ------------------------------------------------------------------------------------------ the page


def smallest_clearance(cell: Cell, trajectory: Trajectory, scene,
                       link: bool = False) -> tuple[float, str, float] | None:
    """The smallest distance (m) of the checked pairs along a trajectory, the pair and when (s), as
    ``fiberpost check`` (or ``check --link``) measures it; None without collision geometry."""
    if scene is None:
        return None
    from .check import check_link, check_trajectory

    if link:
        return check_link(trajectory, cell).clearance
    return check_trajectory(trajectory, cell, None).clearance


def _nearest_points(cell: Cell, scene, q: np.ndarray, pair: str) -> np.ndarray | None:
    """World points (2, 3) nearest to each other on the pair's bodies at axis values q (axes,)."""
    import fcl

    names = [b.name for b in scene.bodies]
    first, _, second = pair.partition(" / ")
    if first not in names:
        return None
    poses = scene.poses(q[None])[0]
    a = names.index(first)
    if second == "floor":
        body = scene.bodies[a]
        centre = (poses[a] @ np.append(body.center, 1.0))[:3]
        low = float(body.lowest_z(poses[a][None])[0])
        return np.array([[centre[0], centre[1], low], [centre[0], centre[1], scene.floor_z]])
    if second not in names:
        return None
    b = names.index(second)
    objects = [fcl.CollisionObject(scene.bodies[k].geometry, fcl.Transform(poses[k, :3, :3], poses[k, :3, 3]))
               for k in (a, b)]
    result = fcl.DistanceResult()
    fcl.distance(objects[0], objects[1], fcl.DistanceRequest(enable_nearest_points=True), result)
    return np.array(result.nearest_points, dtype=float)


def _viewer_js() -> tuple[str, str]:
    """meshcat's viewer bundle and its licence notes, from the installed package (not imported: its Python
    side pulls in zmq and tornado)."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise ReplayError("replay.html needs the meshcat package's viewer (pip install meshcat)")
    dist = Path(list(spec.submodule_search_locations)[0]) / "viewer" / "dist"
    try:
        js = (dist / "main.min.js").read_text(encoding="utf-8")
        notes = (dist / "main.min.js.LICENSE.txt").read_text(encoding="utf-8")
    except OSError as exc:
        raise ReplayError(f"meshcat's viewer is not where it should be ({dist}): {exc.strerror}") from None
    if "</script" in js.lower():
        raise ReplayError(f"{dist / 'main.min.js'} cannot be inlined in HTML (it holds '</script')")
    return js, notes.replace("*/", "* /")


def replay_html(cell: Cell, pieces: Sequence[Piece] | Trajectory, clearance: tuple[float, str, float] | None = None,
                title: str | None = None, collision_checked: bool = True) -> Replay:
    """The replay page of ``pieces`` played one after another (a ply's courses and links, or one trajectory).

    ``clearance``: the smallest clearance (m, "a / b", t in s from the start of the whole motion), as the
    checks found it; ``collision_checked`` False says that collisions were not checked (nothing is marked).
    """
    from .collision import scene_for
    from .ply.job import Timeline

    if isinstance(pieces, Trajectory):
        pieces = [Piece(pieces)]
    pieces = list(pieces)
    scene = scene_for(cell)
    tasks = [p.task for p in pieces if p.task is not None]
    items, warnings = _cell_items(cell, scene, tasks)
    timeline = Timeline(tuple(p.trajectory for p in pieces))
    duration = timeline.duration
    fps = max(1, min(FPS, int(MAX_FRAMES / max(duration, 1e-9))))
    count = int(math.floor(duration * fps + 1e-9)) + 1
    t = np.arange(count) / fps
    if duration - t[-1] > 1e-9:
        t = np.append(t, duration)
    q = timeline.spline()(t)

    commands: list[dict] = []
    animations: list[dict] = []
    frame_keys = _round(t * fps, 4)

    def animate(path: str, poses: np.ndarray, rotation: bool = True) -> None:
        tracks = [{"name": ".position", "type": "vector3", "times": frame_keys,
                   "values": _round(poses[:, :3, 3].reshape(-1), DECIMALS)}]
        if rotation:
            tracks.append({"name": ".quaternion", "type": "quaternion", "times": frame_keys,
                           "values": _round(_quaternions(poses[:, :3, :3]).reshape(-1), QUAT_DECIMALS)})
        animations.append({"path": path, "clip": {"fps": fps, "name": "default", "tracks": tracks}})

    # Frames: each moving carrier animated, the workpiece fixed in the positioner's flange frame, the items
    # inside their carriers at their fixed poses.
    moving = sorted({item.carrier for item in items if item.carrier not in _FIXED} | {"positioner"})
    poses = _carrier_poses(cell, moving, q)
    for k, carrier in enumerate(moving):
        animate(_frame_path(carrier), poses[:, k])
    commands.append({"type": "set_transform", "path": _frame_path("workpiece"),
                     "matrix": _column_major(cell.part_mount)})
    for n, item in enumerate(items):
        uid = f"g{n}"
        geometry, matrix = _geometry(item, uid)
        opacity = 0.6 if item.colour == COLOURS["fixture"] else 1.0
        extra = {"polygonOffset": True, "polygonOffsetFactor": 1, "polygonOffsetUnits": 1} \
            if item.name == "part" else {}
        path = f"{_frame_path(item.carrier)}/{item.name}"
        commands.append({"type": "set_transform", "path": path, "matrix": _column_major(item.local)})
        commands.append({"type": "set_object", "path": path,
                         "object": _object(f"{item.name}-shape", geometry, _mesh_material(f"m{n}", item.colour, opacity,
                                                                                         **extra), matrix=matrix)})
    # The courses on the part.
    for k, task in enumerate(tasks):
        commands.append({"type": "set_object", "path": f"{_frame_path('workpiece')}/course/{k + 1}",
                         "object": _line(f"course-{k + 1}", f"c{k}", task.frames[:, :3, 3], COLOURS["course"])})
    # The laid tows on the part, each piece a band (odd and even tows in two colours).
    has_tows = False
    for k, task in enumerate(tasks):
        if cell.head is None or task.tows is None:
            continue
        bands, problem = _course_bands(task, cell.head)
        if problem is not None:
            warnings.append(problem)
        for tail, tow, vertices in bands:
            has_tows = True
            commands.append({"type": "set_object", "path": f"{_frame_path('workpiece')}/tows/{k + 1}/{tail}",
                             "object": _band(f"tow-{k + 1}-{tail}", f"t{k}-{tail}", vertices,
                                             COLOURS["tow" if tow % 2 else "tow_alt"])})
    # The TCP: a ball and its trace in the world, coloured by the piece it belongs to.
    tcp = tcp_in_world(cell, q)
    offsets = timeline.offsets
    which = np.clip(np.searchsorted(offsets, t, side="right") - 1, 0, len(pieces) - 1)
    kinds = np.array([pieces[k].kind == "link" for k in which])
    colours = np.where(kinds[:, None], _rgb(COLOURS["trace_link"]), _rgb(COLOURS["trace_course"]))
    commands.append({"type": "set_object", "path": "/fiberpost/trace", "object": _line("trace-line", "trace", tcp,
                                                                                          0, colours)})
    tcp_size = 0.015
    commands.append({"type": "set_object", "path": "/fiberpost/tcp", "object": _object(
        "tcp-ball", {"uuid": "tcp", "type": "SphereGeometry", "radius": tcp_size, "widthSegments": 16,
                     "heightSegments": 12}, _mesh_material("m-tcp", COLOURS["tcp"]))})
    tcp_poses = np.broadcast_to(np.eye(4), (len(t), 4, 4)).copy()
    tcp_poses[:, :3, 3] = tcp
    animate("/fiberpost/tcp", tcp_poses, rotation=False)

    # The smallest clearance: a segment between the pair's nearest points at its time.
    clearance_info = None
    if clearance is not None:
        distance, pair, at = clearance
        points = None
        if scene is not None:
            q_at = timeline.spline()(np.array([min(max(at, 0.0), duration)]))[0]
            points = _nearest_points(cell, scene, q_at, pair)
        if points is not None:
            commands.append({"type": "set_object", "path": "/fiberpost/clearance/segment",
                             "object": _line("clearance-segment", "cl", points, COLOURS["clearance"])})
            for k, point in enumerate(points):
                commands.append({"type": "set_transform", "path": f"/fiberpost/clearance/end{k}",
                                 "matrix": _column_major(transform(None, point))})
                commands.append({"type": "set_object", "path": f"/fiberpost/clearance/end{k}", "object": _object(
                    f"clearance-end{k}", {"uuid": f"cle{k}", "type": "SphereGeometry", "radius": 0.012,
                                          "widthSegments": 12, "heightSegments": 8},
                    _mesh_material(f"m-cle{k}", COLOURS["clearance"]))})
        clearance_info = {"distance_mm": round(distance * 1000, 1), "pair": pair, "t": round(at, 3),
                          "marked": points is not None}

    commands.append({"type": "set_animation", "animations": animations, "options": {"play": True, "repetitions": 1}})
    commands += _camera(cell, items, q[0], tasks)
    data = {"duration": round(duration, 6), "fps": fps, "frames": len(t), "commands": commands,
            "clearance": clearance_info, "pieces": [{"kind": p.kind, "start": round(float(o), 6)}
                                                    for p, o in zip(pieces, offsets)]}
    page_title = title or f"{cell.name} replay"
    if clearance_info is not None:
        about = (f"smallest clearance {clearance_info['distance_mm']:.1f} mm, {clearance_info['pair']}, at "
                 f"t = {clearance_info['t']:.3f} s")
    elif scene is None:
        about = "no collision geometry in the cell"
    else:
        about = "collisions not checked" if not collision_checked else "no clearance measured"
    return Replay(_page(page_title, about, data, any(p.kind == "link" for p in pieces), has_tows), tuple(warnings))


def _camera(cell: Cell, items: list[_Item], q0: np.ndarray, tasks: Sequence[Task]) -> list[dict]:
    """The orbit camera at the first frame: looking at the centre of the part's and the courses' bounding box,
    across the positioner's axis from a little above, far enough that the box fills about 60 % of the view.

    Of the two sides across the axis (either horizontal direction perpendicular to it) and the elevations
    :data:`CAMERA_ELEVATIONS_DEG`, the first view is the one whose sight lines to the part's axis pass through
    the fewest bodies of the positioner and the fixtures, then of the robot, then the lowest, then the one that
    sees more of the courses' outward normals. On a cell with a track the box holds the track's rail and the
    robot too (the whole cell). Without a part or a course: the whole cell from the front left.
    """
    carriers = sorted({i.carrier for i in items} | {"positioner", "workpiece"})
    poses = _carrier_poses(cell, carriers, q0[None])[0]
    world = [poses[carriers.index(item.carrier)] @ item.local for item in items]
    workpiece = poses[carriers.index("workpiece")]
    courses = [workpiece @ task.frames for task in tasks]
    points = [_corners(item, pose) for item, pose in zip(items, world) if item.name == "part"]
    points += [frames[:, :3, 3] for frames in courses]
    if not points:
        return _whole_cell(world)
    if cell.track is not None:            # the whole cell: the track's rail and the robot on it too
        points += [_corners(item, pose) for item, pose in zip(items, world)
                   if item.name == "track-rail" or item.carrier not in _FIXED + ("positioner",)]
    points = np.concatenate(points)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2
    size = max(float(np.linalg.norm(high - low)), 0.2)
    distance = 0.6 * size / math.tan(math.radians(CAMERA_FOV_DEG) / 2)

    axis = poses[carriers.index("positioner")][:3, :3] @ np.eye(3)[{"x": 0, "y": 1, "z": 2}[_part_axis(cell)]]
    level = np.array([axis[0], axis[1], 0.0])
    if np.linalg.norm(level) < 1e-6:                        # a vertical axis: every horizontal side is across it
        sides = [np.array(v, dtype=float) for v in ((0, -1, 0), (-1, 0, 0), (0, 1, 0), (1, 0, 0))]
    else:
        across = np.cross([0.0, 0.0, 1.0], level)
        across /= np.linalg.norm(across)
        sides = [across, -across]
    reach = (points - centre) @ axis
    targets = centre + np.outer(np.linspace(0.9 * reach.min(), 0.9 * reach.max(), 5), axis)
    normals = np.concatenate([frames[:, :3, 2] for frames in courses]) if courses else np.zeros((0, 3))
    held = [(item, pose) for item, pose in zip(items, world) if item.name != "part"]
    best = None
    for rank, elevation in enumerate(CAMERA_ELEVATIONS_DEG):
        e = math.radians(elevation)
        for n, side in enumerate(sides):
            direction = math.cos(e) * side + np.array([0.0, 0.0, math.sin(e)])
            eye = centre + distance * direction
            hits = [item.carrier in _FIXED or item.carrier == "positioner" or item.carrier.startswith("positioner-")
                    for item, pose in held
                    if _blocks(item, pose, eye, targets)]
            seen = int(np.sum(normals @ direction > 0))
            key = (sum(hits), len(hits) - sum(hits), rank, -seen, n)
            if best is None or key < best[0]:
                best = (key, direction)
    return _camera_view(centre, best[1] * distance)


def _whole_cell(world: list[np.ndarray]) -> list[dict]:
    """The first view without a part or a course: the middle of the items' origins from the front left, above,
    far enough to see them all."""
    points = np.array([pose[:3, 3] for pose in world]) if world else np.zeros((1, 3))
    low, high = points.min(axis=0), points.max(axis=0)
    direction = np.array([-0.55, -1.0, 0.6])
    size = max(float(np.linalg.norm(high - low)), 1.0)
    return _camera_view((low + high) / 2, direction / np.linalg.norm(direction) * 1.6 * size)


def _camera_view(centre: np.ndarray, offset: np.ndarray) -> list[dict]:
    """meshcat's commands that put the orbit camera at ``centre + offset``, and the target the page's script
    gives the orbit controls (``centre``: the camera looks at it and turns about it).

    The camera's frame stays at the world's origin: three.js's orbit controls look at their target as a world
    point but orbit about it in the camera's parent frame, and these agree only there. That frame is turned by
    +90 degrees about X (three.js is Y-up) inside the scene's -90: world (x, y, z) is (x, z, -y) there."""
    eye = centre + offset
    return [{"type": "set_transform", "path": "/Cameras/default", "matrix": _column_major(np.eye(4))},
            {"type": "set_property", "path": "/Cameras/default/rotated/<object>", "property": "position",
             "value": _round([eye[0], eye[2], -eye[1]], DECIMALS)},
            {"type": "camera_target", "target": _round(centre, DECIMALS)}]


def _local_box(item: _Item) -> tuple[np.ndarray, np.ndarray]:
    """The item's bounding box in its own frame (low, high corners)."""
    size = item.size
    if item.shape == "box":
        half = np.asarray(size["size"], dtype=float) / 2
    elif item.shape == "cylinder":
        half = np.array([size["radius"], size["radius"], size["length"] / 2])
    elif item.shape == "sphere":
        half = np.full(3, float(size["radius"]))
    else:
        triangles = np.asarray(size["triangles"], dtype=float).reshape(-1, 3)
        return triangles.min(axis=0), triangles.max(axis=0)
    return -half, half


def _corners(item: _Item, pose: np.ndarray) -> np.ndarray:
    """The world corners (8, 3) of the item's bounding box at its world pose."""
    low, high = _local_box(item)
    corners = np.array([[(low, high)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
    return corners @ pose[:3, :3].T + pose[:3, 3]


def _blocks(item: _Item, pose: np.ndarray, eye: np.ndarray, targets: np.ndarray, samples: int = 200) -> bool:
    """Whether the item (a box, a cylinder of its radius, a ball; a mesh as its bounding box) holds a point of
    any sight line from ``eye`` to ``targets`` (sampled every 1/``samples`` of its length)."""
    u = np.linspace(0.0, 1.0, samples)[:, None, None]
    points = (eye + u * (targets - eye)).reshape(-1, 3)
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    low, high = _local_box(item)
    if item.shape == "cylinder":
        inside = (np.hypot(local[:, 0], local[:, 1]) <= item.size["radius"]) & (np.abs(local[:, 2]) <= high[2])
    elif item.shape == "sphere":
        inside = np.linalg.norm(local, axis=1) <= item.size["radius"]
    else:
        inside = np.all((local >= low) & (local <= high), axis=1)
    return bool(inside.any())


_STYLE = """
html, body { margin: 0; height: 100%; overflow: hidden; font: 13px/1.4 system-ui, sans-serif; }
#viewer { width: 100vw; height: 100vh; }
.dg.main { display: none; }      /* meshcat's own panel: the bar below drives the time */
#bar { position: fixed; left: 0; right: 0; bottom: 0; display: flex; gap: 10px; align-items: center;
       padding: 6px 10px; background: rgba(20, 20, 30, 0.78); color: #eee; }
#bar input[type=range] { flex: 1; }
#bar button, #bar select { font: inherit; }
#info { position: fixed; left: 10px; top: 8px; padding: 4px 8px; background: rgba(20, 20, 30, 0.7); color: #eee;
        border-radius: 4px; }
.key { display: inline-block; width: 18px; height: 3px; vertical-align: middle; margin: 0 4px 0 10px; }
"""

_SCRIPT = """
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("replay-data").textContent);
  var viewer = new MeshCat.Viewer(document.getElementById("viewer"));
  data.commands.forEach(function (cmd) {
    if (cmd.type === "camera_target") {         // fiberpost's own: the orbit controls' target, world (x, y, z)
      viewer.controls.target.set(cmd.target[0], cmd.target[2], -cmd.target[1]);
      viewer.controls.update();
    } else { viewer.handle_command(cmd); }
  });
  viewer.animator.pause();                       // the page's own controls set the time
  var scene = viewer.scene;
  var trace = scene.getObjectByName("trace-line");
  var marker = scene.getObjectByName("clearance");
  var slider = document.getElementById("time");
  var readout = document.getElementById("readout");
  var button = document.getElementById("play");
  var speed = document.getElementById("speed");
  var time = 0, playing = false, last = null;

  function setTime(t) {
    time = Math.min(Math.max(Number(t), 0), data.duration);
    viewer.animator.seek(time);
    trace.geometry.setDrawRange(0, Math.min(data.frames, Math.floor(time * data.fps + 1e-6) + 1));
    if (marker && data.clearance) { marker.visible = Math.abs(time - data.clearance.t) <= %(shown)s; }
    slider.value = String(time);
    readout.textContent = time.toFixed(3) + " / " + data.duration.toFixed(3) + " s";
    viewer.set_dirty();
  }
  function play() {
    if (time >= data.duration) { setTime(0); }
    playing = true; last = null; button.textContent = "Pause";
  }
  function pause() { playing = false; button.textContent = "Play"; }
  function tick(now) {
    if (playing) {
      if (last !== null) { setTime(time + (now - last) / 1000 * Number(speed.value)); }
      last = now;
      if (time >= data.duration) { pause(); }
    }
    requestAnimationFrame(tick);
  }
  button.addEventListener("click", function () { if (playing) { pause(); } else { play(); } });
  slider.addEventListener("input", function () { pause(); setTime(slider.value); });
  document.addEventListener("keydown", function (e) {
    if (e.key === " " && e.target.tagName !== "SELECT") { e.preventDefault(); button.click(); }
  });
  var jump = document.getElementById("jump");
  if (jump) { jump.addEventListener("click", function () { pause(); setTime(data.clearance.t); }); }
  setTime(0);
  viewer.set_3d_pane_size();
  viewer.render();
  window.fiberpost = {duration: data.duration, fps: data.fps, viewer: viewer, scene: scene, THREE: MeshCat.THREE,
                      setTime: setTime, play: play, pause: pause, time: function () { return time; }};
  requestAnimationFrame(function () {
    window.fiberpost.firstFrameMs = performance.now();
    requestAnimationFrame(tick);
  });
})();
"""


def _page(title: str, about: str, data: dict, has_links: bool, has_tows: bool = False) -> str:
    js, notes = _viewer_js()
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    duration = data["duration"]
    speeds = "".join(f'<option value="{s}"{" selected" if s == 1 else ""}>{s:g}x</option>'
                     for s in (0.1, 0.25, 0.5, 1, 2, 4, 10))
    key = (f'<span class="key" style="background:#{COLOURS["trace_course"]:06x}"></span>course'
           + (f'<span class="key" style="background:#{COLOURS["trace_link"]:06x}"></span>link' if has_links else "")
           + (" &middot; laid tows:" + "".join(f'<span class="key" style="background:#{COLOURS[c]:06x}"></span>{w}'
                                             for c, w in (("tow", "odd"), ("tow_alt", "even"))) if has_tows else ""))
    jump = ' <button id="jump" type="button">show</button>' if data["clearance"] and data["clearance"]["marked"] else ""
    script = _SCRIPT % {"shown": CLEARANCE_SHOWN_S}
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<div id="viewer"></div>
<div id="info"><b>{html.escape(title)}</b> &middot; TCP trace:{key} &middot; {html.escape(about)}{jump}</div>
<div id="bar">
<button id="play" type="button">Play</button>
<input type="range" id="time" min="0" max="{duration:.6f}" step="any" value="0" aria-label="time (s)">
<span id="readout">0.000 / {duration:.3f} s</span>
<label>speed <select id="speed">{speeds}</select></label>
</div>
<script type="application/json" id="replay-data">{payload}</script>
<script>
/* meshcat's three.js viewer (MIT), from the meshcat Python package; its bundled licences:
{notes}
*/
{js}
</script>
<script>{script}</script>
</body>
</html>
"""


def ply_replay(cell: Cell, result) -> Replay:
    """The replay of a planned ply (:class:`fiberpost.ply.PlyPlan`): its courses and links in order, each
    course drawn on the part, the smallest clearance of them all (the piece's own check found it; its pair and
    time are measured again on that piece alone)."""
    courses, links = result.courses, result.links
    pieces = []
    for k, course in enumerate(courses):
        if k:
            pieces.append(Piece(links[k - 1].trajectory, "link"))
        pieces.append(Piece(course.trajectory, "course", result.ply.courses[course.index]))
    checked = bool(result.summary.get("collision_checked", True))
    clearance = None
    from .collision import scene_for

    scene = scene_for(cell) if checked else None
    if scene is not None:
        found = [(c.figures.get("clearance_min_mm"), 2 * k) for k, c in enumerate(courses)]
        found += [(None if link.clearance_min is None else link.clearance_min * 1000, 2 * k + 1)
                  for k, link in enumerate(links)]
        found = [(mm, n) for mm, n in found if mm is not None]
        if found:
            _, n = min(found)
            piece = pieces[n]
            own = smallest_clearance(cell, piece.trajectory, scene, link=piece.kind == "link")
            if own is not None:
                start = sum(p.trajectory.duration for p in pieces[:n])
                clearance = (own[0], own[1], start + own[2])
    return replay_html(cell, pieces, clearance, f"{cell.name} / ply {result.ply.name}", collision_checked=checked)
