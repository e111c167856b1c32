"""The part's surface: how far points lie from it and its outward normal nearest to them (cylinder or STL mesh)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cell import Part
from .mesh import read_stl

OFF_SURFACE = 0.005
"""m: a course point farther than this from the part's surface is off it (a warning; an error for normals)."""
_CHUNK_PAIRS = 1 << 18
"""Point-triangle pairs measured at once (about 100 MB of temporaries)."""


@dataclass(frozen=True, eq=False)
class Nearest:
    """Per point: ``distance`` (n,) in m from the part's surface, unsigned, and ``normal`` (n, 3) the outward unit
    normal of the surface nearest to it (zero where there is none, on a cylinder's axis)."""

    distance: np.ndarray
    normal: np.ndarray


def nearest_on_part(part: Part, points: np.ndarray) -> Nearest:
    """The part's surface nearest to each of ``points`` (n, 3), in the workpiece frame, metres.

    The cylinder (along workpiece X, radius r): distance | |(y, z)| - r |,
    normal (0, y, z) / |(y, z)|; its end faces are not lay-up surface and are
    left out. The sphere (centre the workpiece origin): distance | |p| - r |, normal p / |p|. A mesh: the
    nearest triangle (:func:`nearest_triangle`), its
    normal by the STL's winding (counter-clockwise seen from outside), turned
    for every triangle when the mesh's signed volume is negative (wound the
    other way round throughout).
    """
    points = np.asarray(points, dtype=float)
    if part.shape == "cylinder":
        across = np.hypot(points[:, 1], points[:, 2])
        normal = np.zeros_like(points)
        on_axis = across < 1e-12
        normal[~on_axis, 1:] = points[~on_axis, 1:] / across[~on_axis, None]
        return Nearest(np.abs(across - part.radius), normal)
    if part.shape == "sphere":
        size = np.linalg.norm(points, axis=-1)
        normal = np.divide(points, size[:, None], out=np.zeros_like(points), where=size[:, None] > 1e-12)
        return Nearest(np.abs(size - part.radius), normal)
    triangles = read_stl(part.mesh, part.mesh_scale).triangles
    distance, index = nearest_triangle(triangles, points)
    return Nearest(distance, outward_normals(triangles)[index])


def outward_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit normals (M, 3) of triangles (M, 3, 3) by their winding, all turned when the signed volume
    sum(v0 . (v1 x v2)) / 6 is negative; zero for a degenerate triangle."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    normal = np.cross(b - a, c - a)
    size = np.linalg.norm(normal, axis=-1)
    normal = np.divide(normal, size[:, None], out=np.zeros_like(normal), where=size[:, None] > 0)
    volume = np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0
    return -normal if volume < 0 else normal


def nearest_triangle(triangles: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (n,) in m from each point (n, 3) to the nearest of the triangles (M, 3, 3), and that
    triangle's index (n,).

    A point's distance to a triangle is its distance to the plane where its
    projection falls inside the triangle, else to the nearest of the three
    edges. Points are measured in chunks of about 2^18 point-triangle pairs.
    """
    points = np.asarray(points, dtype=float)
    a, b, c = (triangles[:, k][None] for k in range(3))                  # (1, M, 3)
    normal = np.cross(b - a, c - a)
    area2 = np.sum(normal * normal, axis=-1)                              # (1, M): twice the area, squared
    solid = area2 > 0
    safe = np.where(solid, area2, 1.0)
    chunk = max(1, _CHUNK_PAIRS // len(triangles))
    distance = np.empty(len(points))
    index = np.empty(len(points), dtype=int)
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk, None, :]                          # (k, 1, 3)
        height = np.sum((p - a) * normal, axis=-1)                        # (k, M)
        foot = p - (height / safe)[..., None] * normal                    # the projection on the plane
        inside = solid & np.all([np.sum(np.cross(v - u, foot - u) * normal, axis=-1) >= 0
                                 for u, v in ((a, b), (b, c), (c, a))], axis=0)
        edges = np.minimum(np.minimum(_to_segment(p, a, b), _to_segment(p, b, c)), _to_segment(p, c, a))
        d = np.where(inside, np.abs(height) / np.sqrt(safe), edges)
        best = np.argmin(d, axis=1)
        distance[start:start + chunk] = d[np.arange(len(p)), best]
        index[start:start + chunk] = best
    return distance, index


def _to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (k, M) of points p (k, 1, 3) from segments a-b (1, M, 3)."""
    ab = b - a
    length2 = np.sum(ab * ab, axis=-1)
    t = np.sum((p - a) * ab, axis=-1)
    t = np.clip(np.divide(t, length2, out=np.zeros_like(t), where=length2 > 0), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1)
