"""`fiberpost plan` end to end: files, contracts, determinism, and failures that write nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.planning.dp import edge_time
from fiberpost.planning.graph import build_graph
from fiberpost.resources import cells_dir
from fiberpost.task import read_task_csv




@pytest.fixture(scope="module")
def kr210_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "out"
    run = fiberpost("plan", str(cells_dir() / "kr210-mandrel.toml"), "-o", str(out), "--no-collision")
    assert run.returncode == 0, run.stderr
    return out, run


def _read_csv(path: Path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def test_plan_writes_dp_csv_and_report(kr210_plan, kr210):
    out, run = kr210_plan
    assert sorted(p.name for p in out.iterdir()) == [".fiberpost", "dp.csv", "profiles.png", "replay.html",
                                                     "report.json", "samples.csv", "trajectory.csv"]
    header, rows = _read_csv(out / "dp.csv")
    assert header == ["t", "task_index", "A1", "A2", "A3", "A4", "A5", "A6", "E1"]
    assert rows.shape == (100, 9)
    np.testing.assert_array_equal(rows[:, 1], np.arange(100))
    q = np.radians(rows[:, 2:])
    lim = kr210.limit_arrays()
    assert np.all(q >= lim["min"] - 1e-8) and np.all(q <= lim["max"] + 1e-8)
    # t is the cumulative eq. (12) time of the written (rounded) joint values, to the printed precision.
    t = np.concatenate([[0], np.cumsum(edge_time(q[:-1], q[1:], lim["velocity"]))])
    np.testing.assert_allclose(rows[:, 0], t, atol=2e-6)
    report = json.loads((out / "report.json").read_text())
    assert report["cell"] == "kr210-mandrel" and report["task"] == "helix45" and report["frames"] == 100
    dp = report["dp"]
    assert dp["time_s"] == pytest.approx(rows[-1, 0], abs=1e-6)
    assert dp["posture"] == 0 and dp["posture_name"] == "front-up-noflip"
    assert [p["posture"] for p in dp["postures"]] == list(range(8))
    assert dp["postures"][1]["time_s"] is None
    assert set(dp["acceleration_ratio"]) == set(kr210.axes)
    assert dp["nodes"] == 100 * 541 * 8 and 0 < dp["admissible"]
    assert set(report["timing_s"]) == {"graph", "search", "smooth", "time", "total"}
    assert "DP time 1.649 s" in run.stdout


def test_plan_output_is_byte_identical_across_runs(kr210_plan, tmp_path):
    out, _ = kr210_plan
    again = tmp_path / "again"
    assert fiberpost("plan", "kr210-mandrel", "-o", str(again), "--no-collision").returncode == 0
    for name in ("dp.csv", "trajectory.csv", "samples.csv", "profiles.png", "replay.html"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    first, second = (json.loads((d / "report.json").read_text()) for d in (out, again))
    first.pop("timing_s"), second.pop("timing_s")
    assert first == second


def test_bundled_cell_is_found_by_name_from_any_folder(tmp_path):
    run = fiberpost("plan", "planar-2r", "-o", "o", "--step", "2", "--no-smooth", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "o" / "dp.csv").is_file()


def test_singularity_margin_zero_keeps_exactly_the_in_limit_nodes(kr210, helix, tmp_path):
    out = tmp_path / "o"
    run = fiberpost("plan", "kr210-mandrel", "-o", str(out), "--singularity-margin", "0", "--step", "5",
                    "--no-smooth", "--no-collision")
    assert run.returncode == 0, run.stderr
    report = json.loads((out / "report.json").read_text())
    # Independent count: every IK branch and turn value inside the limits is a node.
    from fiberpost import kinematics as K
    from fiberpost.planning.graph import q_p_samples
    lim = kr210.limit_arrays()
    q_p = q_p_samples(lim["min"][-1], lim["max"][-1], np.radians(5))
    branches = K.inverse(kr210, K.flange_targets(kr210, helix.frames, q_p))
    count = np.ones(branches.shape[:-1], dtype=int)
    for j in range(6):
        a = branches[..., j]
        n_j = sum(((a + 2 * np.pi * t >= lim["min"][j] - 1e-12) & (a + 2 * np.pi * t <= lim["max"][j] + 1e-12))
                  for t in range(-3, 4))
        count *= n_j
    assert report["dp"]["admissible"] == int(count.sum())
    assert report["nodes_removed"]["singularity_margin"] == 0


def test_singularity_margin_drops_nodes_near_the_wrist_singularity(kr210, helix):
    graph = build_graph(kr210, helix)
    a5 = graph.axis_values[4][..., 0]
    ok = graph.cause == 0
    assert np.all(np.abs(a5[ok]) >= np.radians(5.0))


def test_unreachable_frame_fails_naming_it_and_writes_nothing(tmp_path):
    task = tmp_path / "far.csv"
    lines = (cells_dir() / "kr210-mandrel" / "helix45.csv").read_text().splitlines()
    lines[8] = "10000.000000,250.000000,0.000000,0.000000,-45.000000,-90.000000"
    task.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    run = fiberpost("plan", "kr210-mandrel", str(task), "-o", str(out))
    assert run.returncode == 1
    assert "1 task frame has no admissible node" in run.stderr and ": 7 (0-based)" in run.stderr
    assert "out of reach 100%" in run.stderr
    assert len([line for line in run.stderr.splitlines() if line.startswith("error:")]) == 1
    assert not out.exists()


def test_joint_limits_are_named_when_they_block_a_frame(cell_copy, tmp_path):
    cell = cell_copy("kr210-mandrel", {"A3 = { min = -120, max = 168": "A3 = { min = 166, max = 168"})
    run = fiberpost("plan", str(cell), "-o", str(tmp_path / "out"), "--step", "5")
    assert run.returncode == 1
    assert "100 task frames have no admissible node" in run.stderr
    assert "joint limit A3" in run.stderr
    assert not (tmp_path / "out").exists()


def test_no_posture_for_the_whole_course_says_where_each_fails(cell_copy, tmp_path):
    path = cell_copy("planar-2r", {"A1 = { min = -170, max = 170": "A1 = { min = -10, max = 10",
                                   "E1 = { min = -180, max = 180": "E1 = { min = -30, max = 30"})
    cell = load_cell(path)
    ellipse = read_task_csv(cell.default_task)
    ok = np.any(build_graph(cell, ellipse).cause == 0, axis=1)      # (frames, postures)
    only0 = int(np.flatnonzero(ok[:, 0] & ~ok[:, 1])[0])
    only1 = int(np.flatnonzero(ok[:, 1] & ~ok[:, 0])[0])
    xy = ellipse.frames[[only0, only1], :2, 3] * 1000
    task = tmp_path / "two.csv"
    task.write_text("x,y\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in xy) + "\n")
    run = fiberpost("plan", str(path), str(task), "-o", str(tmp_path / "out"))
    assert run.returncode == 1
    assert "no posture admits the whole course" in run.stderr
    assert "posture 0 (A2+) fails at frame 1" in run.stderr
    assert "posture 1 (A2-) fails at frame 0" in run.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["plan", "no-such-cell", "-o", "x"], "cell file not found"),
        (["plan", "kr210-mandrel", "missing.csv", "-o", "x"], "missing.csv: task file not found"),
        (["plan", "kr210-mandrel", "-o", "x", "--step", "0"], "--step"),
        (["plan", "kr210-mandrel", "-o", "x", "--singularity-margin", "-1"], "--singularity-margin"),
        (["plan", "kr210-mandrel", str(cells_dir() / "planar-2r" / "ellipse.csv"), "-o", "x"],
         "needs orientations"),
    ],
)
def test_bad_arguments_fail_with_one_clear_line(tmp_path, args, expected):
    run = fiberpost(*args, cwd=tmp_path)
    assert run.returncode != 0
    assert expected in run.stderr
    assert "Traceback" not in run.stderr
    assert not (tmp_path / "x").exists()
