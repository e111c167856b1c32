"""A ply carries every redundant axis, CAN included (issue 26): one stream per drive streamed, as `run` writes them.

The cell is the bundled planar-2r-track (A1, A2, E1, T1) with a drive table for E1 and one for T1, both axes
driven by the controller; the ply two turns of its ellipse 10 degrees apart about the positioner's axis (about
5 s of planning).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from conftest import E1_DRIVE, T1_DRIVE, T1_INCREMENT_M, bundled_paths_absolute, write_cell
from fiberpost.cellload import load_cell
from fiberpost.resources import cells_dir

T1_CANOPEN = {"step_mm = 10.0\n": 'step_mm = 10.0\ndrive = "canopen"\n'}
T1_LATENCY = {"trigger_latency_ms = 0.5\n": "trigger_latency_ms = 2.0\n"}
"""T1's trigger latency at 2 ms (E1's default) instead of 0.5: the ellipse's drift budget over T1 goes from
about 0.17 mm to 0.58-0.65 mm, beyond max_tcp_deviation_mm 0.5."""


def drive_cell(folder: Path, name: str, replace: dict[str, str] | None = None) -> Path:
    """planar-2r-track with [drive.E1] and [drive.T1], ``replace`` applied, written into ``folder``."""
    text = bundled_paths_absolute((cells_dir() / "planar-2r-track.toml").read_text())
    return write_cell(folder / f"{name}.toml", text + "\n" + E1_DRIVE + "\n" + T1_DRIVE, replace)


def ellipses(folder: Path) -> Path:
    """Two turns of the planar cell's ellipse (its default task, x,y), 10 degrees apart about workpiece Z."""
    xy = np.loadtxt(cells_dir() / "planar-2r" / "ellipse.csv", delimiter=",", skiprows=1)
    folder.mkdir()
    for k in range(2):
        a = np.radians(10.0 * k)
        turned = xy @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        (folder / f"ellipse_{k + 1}.csv").write_text("x,y\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in turned))
    return folder


@pytest.fixture(scope="module")
def ply(tmp_path_factory):
    """`fiberpost ply CELL PLY --can` of the two ellipses on the cell whose controller drives E1 and T1."""
    folder = tmp_path_factory.mktemp("ply")
    cell, courses = drive_cell(folder, "drives"), ellipses(folder / "ellipses")
    run = fiberpost("ply", str(cell), str(courses), "-o", str(folder / "out"), "--can", "--quiet", "--jobs", "2")
    assert run.returncode == 0, run.stderr
    return run, cell, folder / "out"


def _timeline(cell, out: Path):
    """The ply's timeline as its files give it: course 1, link 1-2, course 2."""
    from fiberpost.ply import Timeline
    from fiberpost.trajectory import read_trajectory_csv

    courses, links = sorted((out / "courses").glob("*.csv")), sorted((out / "links").glob("*.csv"))
    pieces = [courses[0], links[0], courses[1]]
    return Timeline(tuple(read_trajectory_csv(p, cell.axes) for p in pieces))


def test_ply_with_can_writes_a_stream_per_drive_and_a_record_per_axis(ply):
    run, _, out = ply
    assert sorted(p.name for p in (out / "can").iterdir()) == ["E1.log", "T1.log"]
    summary = json.loads((out / "summary.json").read_text())
    records = summary["can"]["axes"]
    assert list(records) == ["E1", "T1"]
    for axis, node in (("E1", 1), ("T1", 2)):
        record = records[axis]
        assert record["file"] == f"can/{axis}.log" and record["node_id"] == node and record["cycle_ms"] == 4.0
        assert [w["course"] for w in record["trigger_waits"]] == [1, 2]          # a wait before each course
        assert record["drift_budget"]["limit_mm"] == 0.5
        assert f"CAN stream for the {axis} drive (node {node})" in run.stdout
    # Each stream's own drift budget: T1's (20 ppm, 0.5 ms) within; E1's (100 ppm, 2 ms) beyond, recorded and
    # warned of, not refused, as the controller drives E1.
    assert records["T1"]["drift_budget"]["within"] is True and records["E1"]["drift_budget"]["within"] is False
    assert "[drive.E1] max_tcp_deviation_mm = 0.5 (not refused: the robot controller drives this cell's " \
        "positioner" in run.stderr and "[drive.T1]" not in run.stderr


@pytest.mark.parametrize("axis", ["E1", "T1"])
def test_each_ply_stream_checks_against_its_own_drive(ply, axis):
    from fiberpost.canbus.check import check_stream
    from fiberpost.canbus.files import read_stream
    from fiberpost.canbus.stream import settings_for

    _, cell_path, out = ply
    check = fiberpost("can-check", str(out / "can" / f"{axis}.log"), "--cell", str(cell_path))
    assert check.returncode == 0, check.stderr
    assert f"({axis})" in check.stdout and "check passed" in check.stdout
    cell = load_cell(cell_path)
    frames = read_stream(out / "can" / f"{axis}.log")
    assert check_stream(frames, settings_for(cell, axis=axis), _timeline(cell, out)) == []
    other = "T1" if axis == "E1" else "E1"                         # not the other drive's stream
    assert check_stream(frames, settings_for(cell, axis=other), _timeline(cell, out)) != []


def test_the_ply_t1_stream_is_the_timelines_t1_within_one_increment(ply):
    import can

    from fiberpost.canbus import cia402 as co
    from fiberpost.canbus.stream import STATE_CYCLES, settings_for

    _, cell_path, out = ply
    cell = load_cell(cell_path)
    timeline = _timeline(cell, out)
    settings = settings_for(cell, axis="T1")
    rpdo = [co.parse_rpdo1(bytes(m.data)) for m in can.LogReader(str(out / "can" / "T1.log"))
            if m.arbitration_id == 0x202]
    sent = np.array([p for w, p in rpdo if w == co.ENABLE_OPERATION])
    # After the enabling cycles the RPDO sent with SYNC k carries the set point of course cycle k + 1; each
    # course's cycles count from its own trigger (summary.json's trigger_waits), at its start on the timeline.
    waits = json.loads((out / "summary.json").read_text())["can"]["axes"]["T1"]["trigger_waits"]
    first = [w["cycle"] for w in waits]
    cycle = np.arange(1, len(sent) - STATE_CYCLES)
    k = np.searchsorted(first, cycle, side="right") - 1
    t = np.asarray(timeline.course_starts)[k] + settings.cycle * (cycle - np.asarray(first)[k])
    t1 = timeline.spline()(np.minimum(t, timeline.duration))[:, cell.axes.index("T1")]
    got = sent[STATE_CYCLES:-1] / settings.increments_per_rad
    # Half an increment of rounding, and the files' 6 decimals of a mm against the timeline streamed.
    assert np.max(np.abs(got - t1)) <= T1_INCREMENT_M
    assert np.ptp(got) > 0.05                                     # the track does travel (over 50 mm)
    assert t[-1] > timeline.duration                              # through the second course and the settling


@pytest.mark.parametrize("latency, written", [(False, True), (True, False)])
def test_a_ply_streams_an_axis_on_its_own_drive_and_refuses_its_drift_beyond_the_budget(tmp_path, latency,
                                                                                      written):
    # T1 on its own drive, E1 the controller's, no --can: T1's stream alone, within its drift budget at 0.5 ms
    # trigger latency; at 2 ms (0.58-0.65 mm over each course, against 0.5) it refuses the ply, naming T1, and
    # nothing is written.
    cell = drive_cell(tmp_path, "t1", {**T1_CANOPEN, **(T1_LATENCY if latency else {})})
    out = tmp_path / "out"
    run = fiberpost("ply", str(cell), str(ellipses(tmp_path / "ellipses")), "-o", str(out), "--quiet",
                    "--jobs", "2")
    if not written:
        assert run.returncode == 1 and not out.exists()
        assert "the drift budget refuses the ply's CAN stream of T1, nothing written: course 1" in run.stderr
        return
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in (out / "can").iterdir()) == ["T1.log"]
    records = json.loads((out / "summary.json").read_text())["can"]["axes"]
    assert list(records) == ["T1"] and records["T1"]["drift_budget"]["within"] is True

