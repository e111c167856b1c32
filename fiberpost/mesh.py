"""Triangle meshes from STL files (binary or ASCII), for mesh parts, fixtures and URDF collision meshes."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CellError


@dataclass(frozen=True, eq=False)
class Mesh:
    """Triangles as vertex coordinates: ``triangles`` (M, 3, 3), in metres."""

    path: Path
    triangles: np.ndarray

    @property
    def vertices(self) -> np.ndarray:
        return self.triangles.reshape(-1, 3)


def read_stl(path: str | Path, scale: float | np.ndarray = 1.0) -> Mesh:
    """Read an STL file, its coordinates multiplied by ``scale`` (0.001 for a file in mm).

    Raises :class:`CellError` naming the file for a missing, empty, truncated
    or non-finite mesh.
    """
    path = Path(path)
    if not path.is_file():
        raise CellError(f"{path}: mesh file not found")
    data = path.read_bytes()
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * count == len(data):
            records = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                    count=count, offset=84)
            return _finish(path, records["v"].astype(float), scale)
    if not data.lstrip().lower().startswith(b"solid"):
        raise CellError(f"{path}: not an STL file (neither binary with a matching triangle count nor ASCII "
                        "starting with 'solid')")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise CellError(f"{path}: an ASCII STL file must be ASCII text") from None
    vertices = []
    for line_no, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if words and words[0] == "vertex":
            try:
                if len(words) != 4:
                    raise ValueError
                vertices.append([float(w) for w in words[1:]])
            except ValueError:
                raise CellError(f"{path}, line {line_no}: a vertex needs three numbers, got {line.strip()!r}") \
                    from None
    if len(vertices) % 3:
        raise CellError(f"{path}: {len(vertices)} vertices do not make whole triangles")
    return _finish(path, np.array(vertices, dtype=float).reshape(-1, 3, 3), scale)


def _finish(path: Path, triangles: np.ndarray, scale: float | np.ndarray) -> Mesh:
    if len(triangles) == 0:
        raise CellError(f"{path}: the mesh has no triangles")
    if not np.all(np.isfinite(triangles)):
        raise CellError(f"{path}: the mesh has non-finite coordinates")
    return Mesh(path, triangles * np.asarray(scale, dtype=float))
