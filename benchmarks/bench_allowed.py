"""The cost of sampling the collision matrix (fiberpost/allowed.py) in `fiberpost cell new`.

    python benchmarks/bench_allowed.py

On the stock-style robot of tests/stock_robot.py (the bundled KR 210 with a base on the floor, nesting wrist
housings, a balancer and a rod), as primitives and with link_4 and link_6 as STL meshes of 2,000 triangles
each (the wrist pair that survives the bounding capsules is then measured by python-fcl between meshes at every
sampled pose): the time of `collision_matrix()` (the API) and the whole-process wall time of `fiberpost cell new
--like kr210-mandrel`, against the bundled URDF's (which has no pair to measure). Median of 3 runs each.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fiberpost.allowed import SAMPLES, collision_matrix  # noqa: E402
from fiberpost.cellload import load_cell  # noqa: E402
from fiberpost.resources import cells_dir  # noqa: E402
from stock_robot import stock_urdf  # noqa: E402

RUNS = 3


def _sphere_stl(path: Path, radius: float, centre: tuple[float, float, float], n: int = 32) -> None:
    """An ASCII STL of a UV sphere: n x n / 2 quads, 2 triangles each (about 2,000 for n = 32)."""
    theta = np.linspace(0, np.pi, n // 2 + 1)
    phi = np.linspace(0, 2 * np.pi, n + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1) * radius + centre
    lines = ["solid s"]
    for i in range(n // 2):
        for j in range(n):
            for tri in ((v[i, j], v[i + 1, j], v[i + 1, j + 1]), (v[i, j], v[i + 1, j + 1], v[i, j + 1])):
                lines += ["facet normal 0 0 0", "outer loop", *(f"vertex {a:.6f} {b:.6f} {c:.6f}" for a, b, c in tri),
                          "endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid s"]) + "\n")


def _mesh_robot(folder: Path) -> Path:
    urdf = stock_urdf(folder)
    _sphere_stl(folder / "link_4.stl", 0.137, (0.0, 0.0, -0.01))
    _sphere_stl(folder / "link_6.stl", 0.056, (0.0, 0.0, 0.19))
    text = urdf.read_text()
    text = text.replace('<origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><sphere radius="0.137"/>',
                        '<geometry><mesh filename="link_4.stl"/>')
    text = text.replace('<origin xyz="0 0 0.19" rpy="0 0 0"/><geometry><sphere radius="0.056"/>',
                        '<geometry><mesh filename="link_6.stl"/>')
    path = folder / "mesh.urdf"
    path.write_text(text)
    return path


def _median(fn) -> float:
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        robots = {"bundled": cells_dir() / "kr210-mandrel/kr210_r2700_2.urdf", "stock": stock_urdf(folder),
                  "stock, wrist meshes": _mesh_robot(folder)}
        print(f"{'robot':<22} {'matrix (s)':>10} {'cell new (s)':>12}  pairs found ({SAMPLES + 1} poses)")
        for name, urdf in robots.items():
            out = folder / f"{urdf.stem}.toml"

            def new() -> None:
                subprocess.run(["fiberpost", "cell", "new", str(urdf), "-o", str(out), "--like", "kr210-mandrel",
                                "--force"], check=True, capture_output=True)

            wall = _median(new)
            cell = load_cell(out)
            matrix = collision_matrix(cell)
            api = _median(lambda: collision_matrix(cell))
            found = ", ".join(f"{'/'.join(r.pair)} {r.reason}" for r in matrix.pairs if r.reason != "adjacent")
            print(f"{name:<22} {api:10.3f} {wall:12.3f}  {found or '-'}")


if __name__ == "__main__":
    main()
