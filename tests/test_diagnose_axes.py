"""`fiberpost diagnose` on cells with several redundant axes: every node of the grid of E1 (, E2) and T1 examined
at every task frame, counted and drawn, the grid's axes in their units (degrees, mm)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.resources import cells_dir

PLANAR = cells_dir() / "planar-2r-track.toml"
STEPS = ("--step", "5", "--track-step", "50")
"""E1 -180..180 deg at 5 deg: 73 samples; T1 -500..500 mm at 50 mm: 21 samples; 1533 nodes a frame."""


def _variant(tmp_path: Path, replace: dict[str, str], task: Path | None = None) -> Path:
    """planar-2r-track.toml with some text replaced, its URDF (and task) by absolute path."""
    text = PLANAR.read_text().replace('"planar-2r/', f'"{(cells_dir() / "planar-2r").as_posix()}/')
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    if task is not None:
        text = text.replace(f'"{(cells_dir() / "planar-2r").as_posix()}/ellipse.csv"', f'"{task.as_posix()}"')
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    out = tmp_path_factory.mktemp("diag") / "out"
    run = fiberpost("diagnose", str(PLANAR), "-o", str(out), *STEPS)
    assert run.returncode == 0, run.stderr
    return run, json.loads((out / "diagnose.json").read_text()), out


def test_every_node_of_the_grid_is_counted_at_every_frame(planar):
    run, report, _ = planar
    grid = report["summary"]["grid"]
    assert grid["axes"] == {
        "E1": {"unit": "deg", "step": 5.0, "samples": 73, "first": -180.0, "last": 180.0},
        "T1": {"unit": "mm", "step": 50.0, "samples": 21, "first": -500.0, "last": 500.0}}
    assert grid["nodes_per_frame"] == 73 * 21 and grid["coarse_factor"] == 1 and grid["cell_nodes_per_frame"] is None
    assert len(report["frames"]) == 100
    for frame in report["frames"]:
        removed = frame["removed"]
        total = (sum(frame["admissible_by_posture"].values()) + removed["out_of_reach"]
                 + sum(removed["joint_limit"].values()) + sum(removed["singularity_margin"].values())
                 + removed["collision"])
        assert total == 73 * 21 * 2                                        # nodes x postures, every one
    # The range ends of both redundant axes are left out of the search (a joint limit of E1 and of T1).
    assert set(report["frames"][0]["removed"]["joint_limit"]) >= {"E1", "T1"}
    assert report["summary"]["plannable"] and "FAIL" not in run.stdout
    header = run.stdout.splitlines()[1]
    assert "E1 range (deg)" in header and "T1 range (mm)" in header


def test_the_counts_are_the_planners_grid_graph(planar):
    """Frame 10's admissible nodes per posture are those of gridsearch.build_grid_graph at the same steps."""
    from dataclasses import replace

    from fiberpost.cellload import load_cell
    from fiberpost.planning.gridsearch import build_grid_graph
    from fiberpost.task import read_task

    _, report, _ = planar
    cell = load_cell(PLANAR)
    task = read_task(cell.default_task, cell.path_tolerance / 10.0)
    graph = build_grid_graph(cell, replace(task, frames=task.frames[10:11], feed=None), cell.grid_steps(
        np.radians(5.0), 0.05))
    want = [int(n) for n in np.sum(graph.cause[0] == 0, axis=0)]
    assert list(report["frames"][10]["admissible_by_posture"].values()) == want
    assert report["frames"][10]["admissible_nodes"] == int(np.any(graph.cause[0] == 0, axis=1).sum())


def test_the_admissible_ranges_are_in_degrees_and_millimetres(planar):
    """The robot's base sits at x = 1200 mm + T1 and the arm reaches 1300 mm: every T1 of the range reaches part
    of the 400 mm ellipse (T1 in mm, not m: values of hundreds); E1 turns the ellipse all round."""
    _, report, _ = planar
    ranges = [f["admissible_range"] for f in report["frames"]]
    assert all(set(r) == {"E1_deg", "T1_mm"} for r in ranges)
    t1 = np.array([r["T1_mm"] for r in ranges])
    assert np.all(t1[:, 0] >= -450) and np.all(t1[:, 1] <= 450) and np.all(t1[:, 1] - t1[:, 0] >= 500)
    e1 = np.array([r["E1_deg"] for r in ranges])
    assert np.all(e1[:, 0] >= -175) and np.all(e1[:, 1] <= 175)


def test_the_dp_path_lies_on_admissible_nodes(planar):
    """The diagnosis's own search (100 frames, 1533 nodes: the planner's graph) finds a path; each of its nodes is
    admissible in the drawn image."""
    from fiberpost.cellload import load_cell
    from fiberpost.diagnose import diagnose
    from fiberpost.task import read_task

    cell = load_cell(PLANAR)
    task = read_task(cell.default_task, cell.path_tolerance / 10.0)
    d = diagnose(cell, task, np.radians(5.0), track_step=0.05)
    layers, k = d.path
    assert list(layers) == list(range(100)) and np.all(d.cause[layers, k] == 0)
    assert d.cause.shape == (100, 73 * 21) and d.grid_axes == ("E1", "T1")


def test_on_a_grid_too_large_to_search_whole_the_path_is_the_planners(tmp_path):
    """1 deg x 10 mm: 361 x 101 nodes, over FULL_GRID_NODES: the path comes from the planner's coarse-to-fine
    search (plan_dp) at those steps; its nodes lie on the diagnosis's grid, every one admissible there."""
    from dataclasses import replace

    from fiberpost.cellload import load_cell
    from fiberpost.diagnose import diagnose
    from fiberpost.planning.gridsearch import FULL_GRID_NODES
    from fiberpost.task import read_task

    cell = load_cell(PLANAR)
    task = read_task(cell.default_task, cell.path_tolerance / 10.0)
    task = replace(task, frames=task.frames[::5], feed=None, tows=None)
    d = diagnose(cell, task, np.radians(1.0), track_step=0.01)
    assert d.grid.size == 361 * 101 > FULL_GRID_NODES
    layers, k = d.path
    assert list(layers) == list(range(20)) and np.all(d.cause[layers, k] == 0)


def test_reachability_png_draws_the_grid(planar):
    """A row of admissible shares (one panel per axis) above the E1 x T1 grid at four frames."""
    from PIL import Image

    _, _, out = planar
    image = Image.open(io.BytesIO((out / "reachability.png").read_bytes())).convert("RGB")
    pixels = np.asarray(image).reshape(-1, 3).astype(int)
    green = (pixels[:, 1] > 150) & (pixels[:, 0] < 120) & (pixels[:, 2] < 120)       # admissible, #4caf50
    grey = np.all(np.abs(pixels - 0xBD) < 6, axis=1)                                 # out of reach, #bdbdbd
    assert image.height > 500 and green.sum() > 20000 and grey.sum() > 5000


def test_a_frame_beyond_the_track_fails_and_says_how_far(tmp_path):
    """A frame 5 m from the positioner's axis: the base is at most 1.7 m from it, the arm reaches 1.3 m, so it is
    at least 2 m out of reach at every node of the grid."""
    lines = (cells_dir() / "planar-2r" / "ellipse.csv").read_text().splitlines()
    lines[8] = "5000.000000,0.000000"
    task = tmp_path / "far.csv"
    task.write_text("\n".join(lines) + "\n")
    run = fiberpost("diagnose", str(PLANAR), str(task), "-o", str(tmp_path / "out"), *STEPS)
    assert run.returncode == 0, run.stderr
    fail = [line for line in run.stdout.splitlines() if "FAIL" in line]
    assert len(fail) == 1 and fail[0].split()[0] == "7"
    report = json.loads((tmp_path / "out" / "diagnose.json").read_text())
    assert report["summary"]["frames_without_admissible_node"] == [7] and not report["summary"]["plannable"]
    frame = report["frames"][7]
    assert frame["admissible_nodes"] == 0 and frame["admissible_range"] is None
    assert frame["out_of_reach_by_mm_min"] > 1999


def test_the_cells_too_fine_grid_is_examined_coarse_and_said(tmp_path):
    """planar-2r-track's own grid (0.5 deg x 10 mm: 721 x 101 nodes) is over 20000 nodes: without --step and
    --track-step the planner's coarse grid (c x the steps, gridsearch.coarse_factor) is examined and a note
    says so."""
    from fiberpost.planning.gridsearch import coarse_factor

    factor = coarse_factor(np.array([721, 101]))
    assert factor > 1
    run = fiberpost("diagnose", str(PLANAR), "-o", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
    notes = [line for line in run.stderr.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "72821 nodes" in notes[0] and f"{factor} x its steps" in notes[0]
    assert "--step and --track-step" in notes[0]
    grid = json.loads((tmp_path / "out" / "diagnose.json").read_text())["summary"]["grid"]
    assert grid["coarse_factor"] == factor and grid["cell_nodes_per_frame"] == 721 * 101
    assert grid["axes"]["E1"]["step"] == 0.5 * factor and grid["axes"]["T1"]["step"] == 10.0 * factor
    assert grid["nodes_per_frame"] == int(np.prod(np.ceil(np.array([721, 101]) / factor)))


def test_a_grid_beyond_the_memory_budget_is_refused_naming_the_steps(tmp_path):
    """0.1 deg x 1 mm: 3601 x 1001 nodes a frame, about 2 GiB for one frame's graph and IK temporaries."""
    out = tmp_path / "out"
    run = fiberpost("diagnose", str(PLANAR), "-o", str(out), "--step", "0.1", "--track-step", "1",
                    "--max-memory", "200")
    assert run.returncode == 1 and run.stderr.count("\n") == 1, run.stderr
    message = run.stderr
    assert message.startswith("error: E1 step 0.1 deg (--step) x T1 step 1 mm (--track-step) gives 3.6e+06 nodes")
    assert "--max-memory" in message and not out.exists()


def test_bad_track_step_is_a_usage_error(tmp_path):
    run = fiberpost("diagnose", str(PLANAR), "-o", str(tmp_path / "out"), "--track-step", "-5")
    assert run.returncode == 2 and "--track-step" in run.stderr and "positive number of mm" in run.stderr


def test_a_second_positioner_axis_joins_the_grid(tmp_path):
    """E1 and E2 (both about Z, E2 100 mm off E1's axis, -10..10 deg) and T1: a grid of 73 x 5 x 21 nodes, each
    axis in its unit, and one reachability panel per pair of axes (three rows of them)."""
    from PIL import Image

    cell = _variant(tmp_path, {'axis = "z"\na = 0.0\nd = 0.0\n': "",
                               'drive = "controller"                    # E1 of the program\n':
                               'drive = "controller"\n\n[[positioner.axes]]\naxis = "z"\n'
                               'offset = { xyz = [0, 0, 0], abc = [0, 0, 0] }\n\n[[positioner.axes]]\naxis = "z"\n'
                               'offset = { xyz = [100, 0, 0], abc = [0, 0, 0] }\n',
                               "T1 = {": "E2 = { min = -10, max = 10, velocity = 60, acceleration = 150 }\nT1 = {"})
    run = fiberpost("diagnose", str(cell), "-o", str(tmp_path / "out"), *STEPS)
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "out" / "diagnose.json").read_text())
    grid = report["summary"]["grid"]
    assert list(grid["axes"]) == ["E1", "E2", "T1"] and grid["axes"]["E2"] == {
        "unit": "deg", "step": 5.0, "samples": 5, "first": -10.0, "last": 10.0}
    assert grid["nodes_per_frame"] == 73 * 5 * 21
    assert set(report["frames"][0]["admissible_range"]) == {"E1_deg", "E2_deg", "T1_mm"}
    assert "E2 range (deg)" in run.stdout.splitlines()[1]
    image = Image.open(tmp_path / "out" / "reachability.png")
    assert image.height >= 4 * 3.2 * 80                                   # the shares, then E1 x E2, E1 x T1, E2 x T1


# ------------------------------------------------------------------ T1 in mm beside the diagnosis: profiles, files


def test_profiles_png_says_what_plus_minus_one_is_on_the_redundant_axes():
    """Every axis is drawn as a fraction of its limits; on a cell with a track a line under the legend gives the
    redundant axes' limits in their units (T1 in mm, mm/s, mm/s^2) and the figure is 20 px taller; a one-axis
    cell's figure has no such line (520 px, as before)."""
    import matplotlib.image

    from fiberpost.cellload import load_cell
    from fiberpost.plots import redundant_limits, render_profiles

    cell = load_cell(PLANAR)
    assert redundant_limits(cell) == ("limits: E1 -180..180 deg, 60 deg/s, 150 deg/s^2; "
                                      "T1 -500..500 mm, 500 mm/s, 2000 mm/s^2")
    t = np.linspace(0.0, 1.0, 50)
    values = np.stack([np.sin(t * k) for k in range(1, 5)], axis=-1)
    data = {"axes": cell.axes, "title": "t", "limits": redundant_limits(cell),
            "rows": (("dp", (t, values), (t, values), (t, values)), ("final", (t, values), (t, values), (t, values)))}
    tall = matplotlib.image.imread(io.BytesIO(render_profiles(data)))
    assert tall.shape[:2] == (540, 1040)
    assert np.any(tall[515:530, :, :3] < 0.5)                                         # the limits line
    plain = matplotlib.image.imread(io.BytesIO(render_profiles({**data, "limits": None})))
    assert plain.shape[:2] == (520, 1040)


def test_the_rounded_trajectory_is_what_its_csv_reads_back_as_t1_in_mm():
    """Trajectory.rounded() keeps 6 decimals of mm on T1 (1e-9 m), as trajectory.csv writes it; before it kept 6
    decimals of T1's metres taken as radians, 1.7e-8 m."""
    import tempfile

    from fiberpost.trajectory import Trajectory, read_trajectory_csv, trajectory_csv

    axes = ("A1", "A2", "E1", "T1")
    q = np.array([[0.1, 0.2, 0.3, 0.123456789123], [0.2, 0.1, -0.3, -0.3333333333]])
    rounded = Trajectory(axes, np.array([0.0, 1.0]), np.array([0, 1]), q).rounded()
    assert rounded.q[0, 3] == pytest.approx(0.123456789, abs=1e-15)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "trajectory.csv"
        path.write_text(trajectory_csv(rounded))
        back = read_trajectory_csv(path, axes)
    np.testing.assert_allclose(back.q, rounded.q, rtol=0, atol=1e-15)


def test_cell_check_gives_the_track_in_mm(tmp_path):
    run = fiberpost("cell", "check", str(PLANAR))
    assert run.returncode == 0, run.stderr
    row = [line for line in run.stdout.splitlines() if line.strip().startswith("T1 ")]
    assert row == ["  T1       -500.000   500.000  500.00   2000.00    (mm, mm/s, mm/s^2)"]
    assert "track: T1 carries the robot's base along [1, 0, 0] from [0, 0, 0] mm; grid step 10 mm" in run.stdout
