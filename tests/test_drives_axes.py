"""Drives per axis (issue 26): [drive.E1] and [drive.T1] tables, one FMU per axis, one CAN stream per drive.

The cell is the bundled KR 210 on its track (E1 + T1) with a drive table for each axis; its trajectory is the
one `fiberpost plan cells/kr210-track-mandrel.toml --step 10 --track-step 100` writes, stored under
tests/snapshots.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from conftest import COUNTS, E1_DRIVE, LEAD_M, T1_DRIVE, T1_INCREMENT_M, bundled_paths_absolute, write_cell
from fiberpost.cellload import load_cell
from fiberpost.errors import CellError, FiberpostError
from fiberpost.resources import cells_dir
from fiberpost.trajectory import read_trajectory_csv

SNAPSHOTS = Path(__file__).parent / "snapshots"
TRACK_TRAJ = SNAPSHOTS / "kr210-track-mandrel-trajectory.csv"
def track_cell(folder: Path, name: str, drives: str | None = None, replace: dict[str, str] | None = None) -> Path:
    """kr210-track-mandrel with its drive tables replaced by ``drives`` (default [drive.E1] and [drive.T1]),
    ``replace`` applied, written into ``folder`` with absolute paths to the bundled URDF and task."""
    text = (cells_dir() / "kr210-track-mandrel.toml").read_text()
    text = bundled_paths_absolute(text)
    start, end = text.index("[drive."), text.index("[collision]")
    text = text[:start] + (E1_DRIVE + "\n" + T1_DRIVE if drives is None else drives) + "\n" + text[end:]
    return write_cell(folder / f"{name}.toml", text, replace)


NO_PROGRAM = {'vendor = "kuka"\n': ""}
T1_CANOPEN = {"step_mm = 10.0\n": 'step_mm = 10.0\ndrive = "canopen"\n'}
E1_CANOPEN = {'drive = "controller"                    # E1': 'drive = "canopen"                    # E1'}
KRL_SIGNALS = "signals = { feed = 1, cut = 2, compaction = 3 }"
INTERLOCKS = {KRL_SIGNALS: "signals = { feed = 1, cut = 2, compaction = 3, sync = 4, running = 5 }\n"
                           "inputs = { positioner_ready = 7 }",
              'compaction = "doCompact" }': 'compaction = "doCompact", sync = "doSync", running = "doRunning" }\n'
                                            'inputs = { positioner_ready = "diReady" }'}
"""The interlocks of a cell with one axis on its own drive: sync, running and the drive's positioner_ready,
KRL's in [controller], RAPID's in [controller.rapid]."""
TWO_READY = {"inputs = { positioner_ready = 7 }": "inputs = { positioner_ready = { E1 = 7, T1 = 8 } }",
             'inputs = { positioner_ready = "diReady" }':
                 'inputs = { positioner_ready = { E1 = "diReadyE1", T1 = "diReadyT1" } }'}
"""One positioner_ready input per drive, for a cell with E1 and T1 on their own drives."""
T1_FRAMES = {"trigger_latency_ms = 0.5\n": 'trigger_latency_ms = 0.5\nstart_trigger = "1F0#01"\n'
                                           'running_frame = "1F1#01"\nready_frame = "1F2#01"\n'}


@pytest.fixture(scope="module")
def cells(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("cells")
    return {"drives": track_cell(folder, "drives"),
            "t1-canopen": track_cell(folder, "t1-canopen", replace={**T1_CANOPEN, **INTERLOCKS, **T1_FRAMES}),
            "both-canopen": track_cell(folder, "both-canopen",
                                       replace={**T1_CANOPEN, **E1_CANOPEN, **INTERLOCKS, **TWO_READY})}


@pytest.fixture(scope="module")
def fmu_cache(axis_fmu):
    """The axis FMU's private cache as FIBERPOST_CACHE for the module (the default FMU is found there)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("FIBERPOST_CACHE", str(axis_fmu.parent))
        yield axis_fmu


@pytest.fixture(scope="module")
def cosims(cells, fmu_cache):
    from fiberpost.cosim.run import cosimulate_drives

    cell = load_cell(cells["drives"])
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    return cell, traj, cosimulate_drives(cell, traj)


# The cell's drives.

def test_drive_tables_per_axis_give_each_axis_its_drive_and_the_controller_drives_both(cells):
    cell = load_cell(cells["drives"])
    assert [(d.axis, d.where, d.linear) for d in cell.drives] == [("E1", "[drive.E1]", False),
                                                                 ("T1", "[drive.T1]", True)]
    assert cell.driver("E1") == cell.driver("T1") == "controller"
    assert cell.drive == cell.drive_of("E1").table       # [drive] consumers still see E1's table
    assert load_cell(cells["t1-canopen"]).on_canopen("T1")


def test_a_linear_drive_moves_lead_mm_per_motor_revolution(cells):
    from fiberpost.canbus.stream import settings_for

    cell = load_cell(cells["drives"])
    t1 = cell.drive_of("T1")
    assert t1.gear(cell.path, "a test") == pytest.approx(2 * math.pi / LEAD_M)        # motor rad per m
    assert t1.increments_per_unit(cell.path, "a test") == pytest.approx(COUNTS / LEAD_M)
    s = settings_for(cell, axis="T1")
    assert (s.axis, s.column, s.linear, s.node_id, s.rpdo_id) == ("T1", 7, True, 2, 0x202)
    assert s.max_position == math.floor(3.0 * COUNTS / LEAD_M)             # T1 max 3000 mm
    assert s.position_text(s.max_position) == "3000.0000 mm of T1"
    assert settings_for(cell, axis="E1").rpdo_id == 0x201


@pytest.mark.parametrize("drives, replace, message", [
    (E1_DRIVE + "\n" + T1_DRIVE.replace("lead_mm = 20.0", "gear_ratio = 20.0"), {},
     "[drive.T1] gear_ratio: T1 is a linear axis (a track): give lead_mm (mm of travel per motor revolution) in "
     "place of gear_ratio"),
    (E1_DRIVE.replace("load_inertia_kgm2 = 25.0", "load_mass_kg = 25.0") + "\n" + T1_DRIVE, {},
     "[drive.E1] load_mass_kg: E1 is a rotary axis: give load_inertia_kgm2 (the inertia about the axis) in "
     "place of load_mass_kg"),
    (E1_DRIVE + "\n" + T1_DRIVE.replace("[drive.T1]", "[drive.T2]"), {},
     "[drive.T2]: 'T2' is no redundant axis of the cell (its redundant axes: E1, T1); a drive table is "
     "[drive.<axis>] for one of them"),
    (E1_DRIVE + "\n" + T1_DRIVE.replace("node_id = 2", "node_id = 1"), {},
     "[drive.T1] node_id: 1 is also [drive.E1] node_id: every drive is a node of its own on the bus (give each "
     "a distinct node id, 1..127)"),
    (E1_DRIVE + "\n" + T1_DRIVE.replace("node_id = 2", "node_id = 2\nrpdo_cob_id = 0x201"), {},
     "[drive.T1] rpdo_cob_id: 0x201 is also the RPDO1 of [drive.E1]: every drive needs an RPDO1 identifier of "
     "its own on the bus"),
    (E1_DRIVE + "\n" + T1_DRIVE.replace("lead_mm = 20.0", "lead_mm = 20.0\nlead_angle = 1"), {},
     "[drive.T1]: unknown key 'lead_angle' (known: "),
    ("[drive]\nnode_id = 1\n\n" + T1_DRIVE, {},
     "[drive]: gives both drive keys (node_id) and per-axis tables ([drive.T1]): give the one drive of the "
     "positioner's E1 as [drive], or every drive as [drive.<axis>]"),
    (E1_DRIVE.replace("[drive.E1]", "[drive]"), T1_CANOPEN,
     "[track] drive: is \"canopen\" and the cell has no drive table for T1 ([drive.T1] with node_id, cycle_ms, "
     "encoder_counts, lead_mm, ...) ([drive] alone is the positioner's E1 drive): give the drive, or drive = "
     "\"controller\""),
    (E1_DRIVE + "\n" + T1_DRIVE, {"step_mm = 10.0\n": 'step_mm = 10.0\ndrive = "belt"\n'},
     "[track] drive: must be \"controller\" (T1 an external axis of the robot controller) or \"canopen\" (its "
     "own drive, [drive.T1]), got 'belt'"),
], ids=["gear-on-linear", "mass-on-rotary", "no-such-axis", "same-node", "same-rpdo", "unknown-key",
        "both-forms", "canopen-without-table", "unknown-driver"])
def test_a_bad_drive_table_is_one_error_naming_the_file_the_key_and_the_cause(tmp_path, drives, replace,
                                                                             message):
    path = track_cell(tmp_path, "bad", drives, replace)
    with pytest.raises(CellError) as err:
        load_cell(path, check_kinematics=False)
    assert str(err.value).startswith(f"{path}: {message}")
    problems = fiberpost("cell", "check", str(path))
    assert problems.returncode == 1 and message in problems.stdout + problems.stderr


def test_a_drive_value_is_checked_where_it_is_used_naming_its_table(cells, tmp_path, fmu_cache):
    from fiberpost.cosim.run import cosimulate

    path = track_cell(tmp_path, "lead0", E1_DRIVE + "\n" + T1_DRIVE.replace("lead_mm = 20.0", "lead_mm = 0"))
    cell = load_cell(path)
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    with pytest.raises(FiberpostError, match=r"\[drive\.T1\] lead_mm must be a positive number for the "
                                             r"co-simulation, got 0$"):
        cosimulate(cell, traj, axis="T1")


# The programs of a cell with axes on their own drives.

def test_a_t1_canopen_cells_programs_carry_e1_alone_and_read_back_as_the_trajectory(cells):
    from fiberpost.canbus.stream import check_program_drives
    from fiberpost.post import post_program, program_axis_problems, read_program

    cell = load_cell(cells["t1-canopen"])
    assert cell.external_axes == {"E1": 1}
    check_program_drives(cell)                 # nothing the programs cannot do
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    for target in ("krl", "rapid"):
        _, files = post_program(cell, traj, target)
        program = read_program(cell, files, target, "FP_TRACK_HELIX20")
        assert program.axes == ("A1", "A2", "A3", "A4", "A5", "A6", "E1") and program.q.shape == (traj.knots, 7)
        assert program_axis_problems(cell, [traj], files, target, "FP_TRACK_HELIX20") == []
    dat = post_program(cell, traj, "krl")[1]["FP_TRACK_HELIX20.dat"]
    assert "DECL E6AXIS XP1={A1 " in dat and " E2 " not in dat
    mod = post_program(cell, traj, "rapid")[1]["FP_TRACK_HELIX20.mod"]
    assert "ActUnit STN1;" in mod and "TRACK1" not in mod
    assert "the positioner is mechanical unit STN1, external axis eax_a; T1 is on its own drive (streamed on CAN)" \
        in mod
    e1 = math.degrees(traj.q[0, 6])
    assert re.search(rf"CONST jointtarget jP1 := \[\[[^\]]*\], \[{e1:.3f}, 9E9, 9E9, 9E9, 9E9, 9E9\]\];", mod)


def test_the_programs_guard_the_motion_for_the_drive_of_t1(cells):
    from fiberpost.post import krl, rapid

    cell = load_cell(cells["t1-canopen"])
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    src = krl.emit(cell, traj)["FP_TRACK_HELIX20.src"].splitlines()
    for line in ("INTERRUPT DECL 22 WHEN NOT $IN[7] DO FP_NOT_READY()", "; Wait for the drive of T1: positioner_ready.",
                 "WAIT FOR $IN[7]", "FP_COURSE_ON = TRUE",
                 "TRIGGER WHEN PATH = 0 ONSTART DELAY = 0 DO $OUT[4] = TRUE ; sync: the stream of T1 starts",
                 "; STOPPED: the drive of T1 is not ready. Cancel the program; cut, lift, restart from a course."):
        assert line in src, line
    mod = rapid.emit(cell, traj)["FP_TRACK_HELIX20.mod"]
    for line in ("WaitDI diReady, 1;", "ISignalDI diReady, 0, fpReady;", "TriggIO trigS, 0 \\Start \\DOp:=doSync, 1;",
                 'ErrWrite "fiberpost: drive of T1 not ready"'):
        assert line in mod, line


def test_with_e1_and_t1_on_their_own_drives_the_points_are_the_robots_and_each_drive_is_watched(cells):
    from fiberpost.post import krl, post_program, program_axis_problems, rapid

    cell = load_cell(cells["both-canopen"])
    assert cell.external_axes == {}
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    _, files = post_program(cell, traj)
    assert program_axis_problems(cell, [traj], files, "krl", "FP_TRACK_HELIX20") == []
    program = krl.read(files, "FP_TRACK_HELIX20", cell.axes, cell.external_axes)
    assert program.axes == cell.axes[:6] and program.q.shape == (traj.knots, 6)
    dat, src = files["FP_TRACK_HELIX20.dat"], files["FP_TRACK_HELIX20.src"].splitlines()
    assert "DECL AXIS XP1={A1 " in dat and "E6AXIS" not in dat and not any("$VEL_EXTAX" in line for line in src)
    assert "; Axis values in degrees (A1..A6; E1 and T1 are on their own drives, streamed on CAN); segment times " \
           "imposed with TIME_BLOCK." in src
    for line in ("INTERRUPT DECL 22 WHEN NOT $IN[7] DO FP_NOT_READY()",
                 "INTERRUPT DECL 23 WHEN NOT $IN[8] DO FP_NOT_READY()", "WAIT FOR $IN[7]", "WAIT FOR $IN[8]",
                 "INTERRUPT ON 23", "INTERRUPT OFF 23"):
        assert line in src, line
    _, files = post_program(cell, traj, "rapid")
    assert program_axis_problems(cell, [traj], files, "rapid", "FP_TRACK_HELIX20") == []
    mod = files["FP_TRACK_HELIX20.mod"]
    assert "ActUnit" not in mod
    for line in ("VAR intnum fpReadyE1;", "VAR intnum fpReadyT1;", "ISignalDI diReadyE1, 0, fpReadyE1;",
                 "ISignalDI diReadyT1, 0, fpReadyT1;", "IDelete fpReadyT1;", "WaitDI diReadyT1, 1;"):
        assert line in mod, line
    assert len(rapid.read_sync(mod)) == 1


def test_a_robtarget_on_a_track_on_its_own_drive_is_the_tcp_in_the_robots_base_frame_unshifted(cells):
    from fiberpost.kinematics import forward
    from fiberpost.post import rapid
    from fiberpost.post.base import printed_point

    cell = load_cell(cells["t1-canopen"])
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    point = printed_point(cell, "jP1", traj.q[0], 0.0)
    assert abs(point.values[7]) > 1000                       # the track stands 1.5 m and more from its zero
    target = rapid.robtarget(cell, point, 6)
    trans = np.array([float(v) for v in re.match(r"\[\[([^\]]*)\]", target).group(1).split(",")])
    tcp = forward(cell, np.radians(point.values[:6])) @ cell.tcp
    np.testing.assert_allclose(trans, tcp[:3, 3] * 1000.0, atol=5e-4 + 1e-9)    # the controller knows no track
    assert target.endswith(f"[{point.values[6]:.3f}, 9E9, 9E9, 9E9, 9E9, 9E9]]")


@pytest.mark.parametrize("inputs, message", [
    ("{ positioner_ready = 7 }", r"\[controller\] inputs\.positioner_ready: 7 is one input and 2 axes are on their "
                                 r"own drives \(E1, T1\): give one per drive, \{ E1 = \.\.\., T1 = \.\.\. \}"),
    ("{ positioner_ready = { E1 = 7 } }", r"inputs\.positioner_ready\.T1: missing: one input per axis on its own "
                                          r"drive \(E1, T1\)"),
    ("{ positioner_ready = { E1 = 7, T1 = 8, E2 = 9 } }",
     r"inputs\.positioner_ready\.E2: is no axis on its own drive \(those: E1, T1\)"),
    ("{ positioner_ready = { E1 = 7, T1 = 7 } }",
     r"inputs\.positioner_ready\.E1 and \[controller\] inputs\.positioner_ready\.T1: both are 7"),
], ids=["one-for-two", "missing", "unknown-axis", "same-input"])
def test_positioner_ready_is_one_input_per_drive(tmp_path, inputs, message):
    path = track_cell(tmp_path, "ready", replace={**T1_CANOPEN, **E1_CANOPEN, **INTERLOCKS, **TWO_READY})
    path.write_text(path.read_text().replace("inputs = { positioner_ready = { E1 = 7, T1 = 8 } }", f"inputs = {inputs}"))
    with pytest.raises(CellError, match=message):
        load_cell(path, check_kinematics=False)


@pytest.mark.parametrize("frames, message", [
    ('start_trigger = "1F3#01"\n', r"\[drive\.T1\] start_trigger: 1F3#01 is not \[drive\.E1\]'s 1F0#01: the robot "
                                   r"program's one sync output makes one frame on the bus"),
    ('ready_frame = "1F2#02"\n', r"\[drive\.T1\] ready_frame: 1F2#02 shares the identifier 0x1F2 with "
                                 r"\[drive\.E1\]'s ready_frame 1F2#01: each drive's ready frame feeds its own "
                                 r"positioner_ready input"),
    ('ready_frame = "181#01"\n', r"\[drive\.T1\] ready_frame: 181#01 is on 0x181, the identifier of \[drive\.E1\] node "
                                 r"1's TPDO1"),
], ids=["two-triggers", "one-ready-id", "another-nodes-id"])
def test_the_drives_frames_must_agree_with_the_one_program(tmp_path, frames, message):
    from fiberpost.canbus.stream import check_program_drives

    e1 = E1_DRIVE + 'start_trigger = "1F0#01"\nready_frame = "1F2#01"\n'
    t1 = T1_DRIVE + frames + ("" if "start_trigger" in frames else 'start_trigger = "1F0#01"\n')
    cell = load_cell(track_cell(tmp_path, "frames", e1 + "\n" + t1,
                                {**T1_CANOPEN, **E1_CANOPEN, **INTERLOCKS, **TWO_READY}), check_kinematics=False)
    with pytest.raises(CellError, match=message):
        check_program_drives(cell)


# One FMU per axis.

def test_each_drive_is_cosimulated_by_its_own_fmu_within_max_tcp_deviation(cosims, fmu_cache):
    cell, traj, results = cosims
    assert list(results) == ["E1", "T1"]
    for axis, r in results.items():
        report = r.report
        assert report["passed"], (axis, report["failures"])
        assert report["tcp_deviation_mm"]["limit"] == 0.5
        assert 0 < report["tcp_deviation_mm"]["max"] < 0.5
        assert 0 < report["torque"]["peak_fraction"] < 1 and report["torque"]["saturated_s"] == 0
        assert report["fmu"] == fmu_cache.name                 # one FMU source, built once and cached
    assert "following_error_deg" in results["E1"].report and "following_error_mm" in results["T1"].report


def test_the_linear_axis_model_runs_in_metres_and_its_error_is_the_tcp_deviation(cosims):
    cell, traj, results = cosims
    t1 = results["T1"]
    column = cell.axes.index("T1")
    spline = traj.spline()
    np.testing.assert_allclose(t1.setpoint, spline(np.minimum(t1.t, traj.t[-1]))[:, column], atol=1e-12)
    np.testing.assert_array_equal(t1.tcp_deviation, np.abs(t1.error))
    assert np.max(np.abs(t1.error)) < 1e-4                     # within 0.1 mm all along the 3 m helix
    assert t1.report["following_error_mm"]["max"] == pytest.approx(np.max(np.abs(t1.error)) * 1000, abs=1e-9)


def test_the_rotary_axis_error_moves_the_tcp_by_its_radius_with_the_track_carrying_the_robot(cosims):
    from fiberpost.cosim.run import tcp_radius

    cell, traj, results = cosims
    e1 = results["E1"]
    q = traj.spline()(np.minimum(e1.t, traj.t[-1]))
    radius = tcp_radius(cell, q, "E1")
    # The TCP lays on the 250 mm mandrel wherever the track stands (within the 0.1 mm path tolerance).
    assert np.all(np.abs(radius[e1.t <= traj.duration] - 0.25) < 2e-4)
    np.testing.assert_allclose(e1.tcp_deviation, np.abs(e1.error) * radius, rtol=1e-12)


def test_cosim_writes_a_csv_and_a_plot_per_axis_and_one_report(cells, tmp_path, fmu_cache):
    run = fiberpost("cosim", str(TRACK_TRAJ), "--cell", str(cells["drives"]), "-o", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir() if p.name != ".fiberpost") == ["E1.csv", "E1.png", "T1.csv",
                                                                             "T1.png", "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] and report["failures"] == [] and list(report["axes"]) == ["E1", "T1"]
    t1 = np.loadtxt(out / "T1.csv", delimiter=",", skiprows=1)
    first_t1_mm = float(TRACK_TRAJ.read_text().splitlines()[1].split(",")[-1])
    assert t1[0, 1] == pytest.approx(first_t1_mm, abs=1e-6)      # mm, as the trajectory file gives T1
    assert "T1:" in run.stdout and "following error max" in run.stdout and " mm, rms " in run.stdout


def test_a_failing_axis_fails_the_cosimulation_naming_it(cells, tmp_path, fmu_cache):
    tight = track_cell(tmp_path, "tight", E1_DRIVE + "\n" + T1_DRIVE.replace("max_tcp_deviation_mm = 0.5",
                                                                              "max_tcp_deviation_mm = 0.001"))
    run = fiberpost("cosim", str(TRACK_TRAJ), "--cell", str(tight), "-o", str(tmp_path / "out"))
    assert run.returncode == 1
    assert "error: T1: the track lag moves the TCP by" in run.stderr and "E1:" not in run.stderr


# One CAN stream per drive.

def test_a_t1_stream_decodes_back_to_the_trajectorys_t1_within_one_increment(cells, tmp_path):
    import can

    from fiberpost.canbus import cia402 as co
    from fiberpost.canbus.stream import STATE_CYCLES, settings_for

    cell = load_cell(cells["t1-canopen"])
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    out = tmp_path / "can" / "T1.log"
    run = fiberpost("can", str(TRACK_TRAJ), "--cell", str(cells["t1-canopen"]), "--axis", "T1", "-o", str(out))
    assert run.returncode == 0, run.stderr
    settings = settings_for(cell, axis="T1")
    rpdo = [co.parse_rpdo1(bytes(m.data)) for m in can.LogReader(str(out)) if m.arbitration_id == 0x202]
    sent = np.array([p for w, p in rpdo if w == co.ENABLE_OPERATION])
    # After the enabling cycles, the RPDO sent with SYNC k carries the set point for SYNC k + 1.
    course = sent[STATE_CYCLES:-1] / settings.increments_per_rad
    t = settings.cycle * np.arange(1, len(course) + 1)
    t1 = traj.spline()(np.minimum(t, traj.t[-1]))[:, cell.axes.index("T1")]
    assert len(course) == math.ceil((traj.duration + 0.5) / settings.cycle - 1e-9)
    assert np.max(np.abs(course - t1)) <= 0.5 * T1_INCREMENT_M + 1e-12
    assert np.ptp(course) > 1.5                               # the track does travel: over 1.5 m


def test_can_check_finds_the_drive_by_its_node_and_checks_it_against_its_axis_limits(cells, tmp_path):
    out = tmp_path / "T1.log"
    assert fiberpost("can", str(TRACK_TRAJ), "--cell", str(cells["t1-canopen"]), "--axis", "T1",
                     "-o", str(out)).returncode == 0
    ok = fiberpost("can-check", str(out), "--cell", str(cells["t1-canopen"]), "--trajectory", str(TRACK_TRAJ))
    assert ok.returncode == 0 and "node 2 (T1)" in ok.stdout and "check passed" in ok.stdout
    # Against E1's drive the identifiers are not its own; against a shorter track the set points leave it.
    assert fiberpost("can-check", str(out), "--cell", str(cells["t1-canopen"]), "--axis", "E1").returncode == 1
    short = track_cell(tmp_path, "short", replace={"T1 = { min = -3000": "T1 = { min = -2000", **NO_PROGRAM})
    bad = fiberpost("can-check", str(out), "--cell", str(short))
    assert bad.returncode == 1 and "is outside the software limits" in bad.stderr


def test_can_asks_for_the_axis_when_the_cell_has_several_drives(cells, tmp_path):
    run = fiberpost("can", str(TRACK_TRAJ), "--cell", str(cells["drives"]), "-o", str(tmp_path / "x.log"))
    assert run.returncode == 1 and "the cell has drives for E1, T1: name the axis (--axis)" in run.stderr


@pytest.fixture(scope="module")
def short_run(cells, tmp_path_factory, fmu_cache):
    """`fiberpost run` of the T1-on-CANopen cell along the first 40 frames of its helix: program, co-simulation
    and stream."""
    folder = tmp_path_factory.mktemp("run")
    task = folder / "short.csv"
    task.write_text("\n".join((cells_dir() / "kr210-track-mandrel" / "helix20_3m.csv").read_text()
                              .splitlines()[:41]) + "\n")
    run = fiberpost("run", str(cells["t1-canopen"]), str(task), "-o", str(folder / "out"), "--step", "10",
                    "--track-step", "100", "--quiet")
    return run, folder / "out"


def test_run_writes_the_stream_of_the_canopen_axis_only_and_cosimulates_both(short_run):
    run, out = short_run
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in (out / "can").iterdir()) == ["T1.log"]
    assert sorted(p.name for p in (out / "cosim").iterdir()) == ["E1.csv", "E1.png", "T1.csv", "T1.png",
                                                                  "report.json"]
    summary = json.loads((out / "summary.json").read_text())
    record = summary["can"]["axes"]["T1"]
    assert list(summary["can"]["axes"]) == ["T1"] and record["file"] == "can/T1.log" and record["node_id"] == 2
    assert record["drift_budget"]["within"] and "drive_deceleration_mm_s2" in record["quick_stop_slip"]
    assert list(summary["cosim"]["axes"]) == ["E1", "T1"]
    assert "CAN stream for the T1 drive (node 2)" in run.stdout


def test_runs_program_carries_the_controllers_e1_alone_and_starts_the_t1_stream_on_sync(short_run, cells):
    from fiberpost.post import krl, program_axis_problems

    run, out = short_run
    cell = load_cell(cells["t1-canopen"])
    traj = read_trajectory_csv(out / "plan" / "trajectory.csv", cell.axes)
    files = {p.name: p.read_text() for p in (out / "krl").iterdir()}
    assert sorted(files) == ["FP_TRACK_HELIX20.dat", "FP_TRACK_HELIX20.src", "FP_TRACK_HELIX20_sps.txt"]
    assert program_axis_problems(cell, [traj], files, "krl", "FP_TRACK_HELIX20") == []
    program = krl.read(files, "FP_TRACK_HELIX20", cell.axes, cell.external_axes)
    assert program.axes == cell.axes[:7] and program.sync == ((0, 4),)     # sync at the first timed point
    assert json.loads((out / "summary.json").read_text())["program"]["target"] == "krl"


def test_runs_t1_stream_is_the_planned_trajectorys_t1(short_run, cells):
    from fiberpost.canbus.check import check_stream
    from fiberpost.canbus.files import read_stream
    from fiberpost.canbus.stream import settings_for

    run, out = short_run
    cell = load_cell(cells["t1-canopen"])
    traj = read_trajectory_csv(out / "plan" / "trajectory.csv", cell.axes)
    assert check_stream(read_stream(out / "can" / "T1.log"), settings_for(cell, axis="T1"), traj) == []


def test_run_with_can_streams_every_drive_of_a_controller_driven_cell(cells, tmp_path, fmu_cache):
    from fiberpost.canbus.record import drive_streams

    cell = load_cell(cells["drives"])
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    streams, summary = drive_streams(cell, traj, [("the course", traj)], can=True)
    assert list(streams) == ["E1.log", "T1.log"] and list(summary["axes"]) == ["E1", "T1"]
    record = summary["axes"]["E1"]
    # E1's drift budget is recorded (warned of when beyond, not refused, as the controller drives E1).
    budget = record["drift_budget"]
    assert record["file"] == "can/E1.log" and record["node_id"] == 1
    assert budget["within"] == (budget["total_mm"] <= budget["limit_mm"])


# Cells with one drive, the positioner's E1, as before.

def test_a_one_drive_cell_keeps_its_drive_table_and_its_files(kr210, irb2400):
    from fiberpost.drives import positioner_only, stream_file

    for cell in (kr210, irb2400):
        assert [(d.axis, d.where, d.linear) for d in cell.drives] == [("E1", "[drive]", False)]
        assert positioner_only(cell.drives) and stream_file(cell.drives, "E1") == "positioner.log"


def test_the_bundled_track_cell_cosimulates_each_axis_on_its_own_column(fmu_cache):
    from fiberpost.cosim.run import cosimulate_drives, drives_files

    cell = load_cell(cells_dir() / "kr210-track-mandrel.toml")
    assert [(d.axis, d.where) for d in cell.drives] == [("E1", "[drive.E1]"), ("T1", "[drive.T1]")]
    traj = read_trajectory_csv(TRACK_TRAJ, cell.axes)
    results = cosimulate_drives(cell, traj)
    assert list(results) == ["E1", "T1"]
    assert sorted(drives_files(cell, results)) == ["E1.csv", "E1.png", "T1.csv", "T1.png", "report.json"]
    # Each FMU follows its own axis, not the trajectory's last column.
    for axis in ("E1", "T1"):
        np.testing.assert_allclose(results[axis].setpoint[0], traj.q[0, cell.axes.index(axis)], atol=1e-12)


# A second positioner axis: its line is carried by E1.

def _two_axis_positioner(cell_copy) -> Path:
    """kr210-mandrel on a two-axis positioner: E1 about z, then E2 about its own x, tilted and offset."""
    return cell_copy("kr210-mandrel", {
        'axis = "x"\na = 250.0\nd = 1100.0\ndrive = "controller"                    # E1 of the KRL program; '
        '[drive] for run --can, cosim and can\n':
            'drive = "controller"\n\n'
            '[[positioner.axes]]\naxis = "z"\noffset = { xyz = [0, 0, 800], abc = [0, 0, 0] }\n\n'
            '[[positioner.axes]]\naxis = "x"\noffset = { xyz = [250, 40, 300], abc = [0, 20, 0] }\n',
        "E1 = { min = -270, max = 270, velocity = 90.0, acceleration = 120.0 }":
            "E1 = { min = -270, max = 270, velocity = 90.0, acceleration = 120.0 }\n"
            "E2 = { min = -90, max = 90, velocity = 60.0, acceleration = 100.0 }"})


def test_each_positioner_axis_line_is_the_one_its_axis_turns_the_workpiece_about(cell_copy):
    from fiberpost.kinematics.chain import positioner_axis_line, workpiece_in_world

    cell = load_cell(_two_axis_positioner(cell_copy), check_kinematics=False)
    assert cell.redundant == ("E1", "E2")
    rng = np.random.default_rng(26)
    q_x, delta = rng.uniform(-1.0, 1.0, (5, 2)), 1e-4
    for k, axis in enumerate(("E1", "E2")):
        origin, direction = positioner_axis_line(cell, q_x, axis)
        turned = q_x.copy()
        turned[:, k] += delta
        moved = workpiece_in_world(cell, turned)[:, :3, 3]
        before = workpiece_in_world(cell, q_x)[:, :3, 3]
        # Turning about the line by delta moves the workpiece origin by delta x (direction x (p - origin)).
        expected = before + delta * np.cross(np.broadcast_to(direction, before.shape), before - origin)
        np.testing.assert_allclose(moved, expected, atol=1e-7)
        np.testing.assert_allclose(np.linalg.norm(direction, axis=-1), 1.0, atol=1e-12)


def test_an_e2_drive_is_the_positioners_and_canopen_needs_it(cell_copy, tmp_path):
    text = _two_axis_positioner(cell_copy).read_text()          # with kr210-mandrel's [drive]
    e2 = E1_DRIVE.replace("[drive.E1]", "[drive.E2]").replace("node_id = 1", "node_id = 3")
    path = tmp_path / "e2.toml"
    path.write_text(text.replace("\n[drive]", "\n[drive.E1]") + "\n" + e2)
    cell = load_cell(path, check_kinematics=False)
    assert [(d.axis, d.where, d.linear) for d in cell.drives] == [("E1", "[drive.E1]", False),
                                                                 ("E2", "[drive.E2]", False)]
    path.write_text(text.replace('drive = "controller"', 'drive = "canopen"'))
    with pytest.raises(CellError, match=r'\[positioner\] drive: is "canopen" and the cell has no drive table for '
                                        r"E2 \(\[drive\.E2\] with node_id, cycle_ms, encoder_counts, gear_ratio"):
        load_cell(path, check_kinematics=False)


# cell check and cell new know the tables.

def test_cell_check_says_what_each_drive_is_and_refuses_frames_the_program_cannot_make(cells, tmp_path):
    run = fiberpost("cell", "check", str(cells["t1-canopen"]))
    assert run.returncode == 0, run.stderr
    assert "drive [drive.T1] of T1: node 2, lead 20.0 mm, load 2000.0 kg; the axis is on this drive" in run.stdout
    e1 = E1_DRIVE + 'start_trigger = "1F5#01"\n'
    two = track_cell(tmp_path, "two-triggers", e1 + "\n" + T1_DRIVE,
                     {**T1_CANOPEN, **E1_CANOPEN, **INTERLOCKS, **TWO_READY, **T1_FRAMES})
    run = fiberpost("cell", "check", str(two))
    assert run.returncode == 1 and "the robot program's one sync output makes one frame on the bus" in run.stderr


def test_cell_new_like_a_cell_with_drives_per_axis_keeps_the_positioners(cells, tmp_path):
    urdf = tmp_path / "kr210_r2700_2.urdf"
    urdf.write_text((cells_dir() / "kr210-mandrel" / "kr210_r2700_2.urdf").read_text())
    out = tmp_path / "new.toml"
    run = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", str(cells["drives"]))
    assert run.returncode == 0, run.stderr
    text = out.read_text()
    assert "[drive.E1]\nnode_id = 1\n" in text and "\n[drive.T1]" not in text   # the track is not carried over
    cell = load_cell(out)
    assert [(d.axis, d.where) for d in cell.drives] == [("E1", "[drive.E1]")]
    assert cell.drive == load_cell(cells["drives"]).drive
