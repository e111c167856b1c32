"""Who drives the positioner ([positioner] drive): the programs' axes, the CAN stream of `run`, and the KRL
frame (the INI fold's interrupt, TIME_BLOCK START after a block's first point, every output off through a
ply's links)."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.errors import CellError
from fiberpost.post import PostOptions, krl, rapid
from fiberpost.resources import cells_dir
from fiberpost.trajectory import Trajectory

PRINTED = 0.0005 + 1e-9        # degrees: programs print 3 decimals
SECONDS = 0.5e-6 + 1e-12       # a segment's time as printed (6 decimals)
STOPMESS = "GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )"


def _canopen(cell):
    return dataclasses.replace(cell, positioner_drive="canopen")


def _cell_file(tmp_path: Path, positioner_line: str, with_drive: bool) -> Path:
    """kr210-mandrel with a `[positioner] drive` line (or none) and with or without its [drive] table."""
    text = (cells_dir() / "kr210-mandrel.toml").read_text()
    text = re.sub(r'^drive = .*$', positioner_line, text, count=1, flags=re.MULTILINE)
    if not with_drive:
        text = re.sub(r"^\[drive\].*?\n\n", "", text, count=1, flags=re.MULTILINE | re.DOTALL)
    text = text.replace('"kr210-mandrel/', f'"{cells_dir() / "kr210-mandrel"}/')
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("line", "with_drive", "kind"), [
    ("", True, "canopen"), ("", False, "controller"),
    ('drive = "controller"', True, "controller"), ('drive = "canopen"', True, "canopen"),
    ('drive = "controller"', False, "controller"),
])
def test_the_drive_kind_defaults_to_the_presence_of_a_drive_table(tmp_path, line, with_drive, kind):
    cell = load_cell(_cell_file(tmp_path, line, with_drive), check_kinematics=False)
    assert cell.positioner_drive == kind and bool(cell.drive) == with_drive


def test_canopen_without_a_drive_table_is_refused_naming_the_key(tmp_path):
    with pytest.raises(CellError, match=r'\[positioner\] drive: is "canopen" and the cell has no \[drive\] table'):
        load_cell(_cell_file(tmp_path, 'drive = "canopen"', False), check_kinematics=False)
    with pytest.raises(CellError, match=r"\[positioner\] drive: must be \"controller\" or \"canopen\", got 'can'"):
        load_cell(_cell_file(tmp_path, 'drive = "can"', True), check_kinematics=False)


def test_the_bundled_cells_say_who_drives_their_positioner():
    for name in ("kr210-mandrel", "irb2400-mandrel", "planar-2r"):
        assert re.search(r'^drive = "controller"', (cells_dir() / f"{name}.toml").read_text(), re.MULTILINE), name


def test_a_canopen_cells_krl_carries_the_robot_axes_only_and_reads_back(kr210, kr210_traj):
    files = krl.emit(_canopen(kr210), kr210_traj)
    src, dat = files["FP_HELIX45.src"], files["FP_HELIX45.dat"]
    assert "E1 " not in src + dat and "E6AXIS" not in dat and "$VEL_EXTAX" not in src and "$ACC_EXTAX" not in src
    assert len(re.findall(r"^DECL AXIS XP\d+=\{A1 [^}]*A6 [-0-9.]+\}$", dat, re.MULTILINE)) == kr210_traj.knots
    program = krl.read(files, "FP_HELIX45", kr210.axes)
    assert program.q.shape == (kr210_traj.knots, 6) and program.approach.shape == (6,)
    assert np.max(np.abs(np.degrees(program.q - kr210_traj.q[:, :6]))) <= PRINTED
    np.testing.assert_allclose(np.diff(program.t), np.diff(kr210_traj.t), rtol=0, atol=SECONDS)


def test_a_canopen_cells_rapid_holds_9e9_in_eax_a_and_no_unit_and_reads_back(irb2400, irb_traj):
    mod = rapid.emit(_canopen(irb2400), irb_traj)["FP_SMALL45.mod"]
    assert "ActUnit" not in mod and "DeactUnit" not in mod and "MoveAbsJ" in mod
    externals = re.findall(r"CONST jointtarget \w+ := \[\[[^\]]*\], \[([^\]]*)\]\];", mod)
    assert len(externals) == irb_traj.knots + 2 and set(externals) == {", ".join(["9E9"] * 6)}
    program = rapid.read(mod, irb2400.robot_dof)
    assert program.q.shape == (irb_traj.knots, 6)
    assert np.max(np.abs(np.degrees(program.q - irb_traj.q[:, :6]))) <= PRINTED
    np.testing.assert_allclose(np.diff(program.t), np.diff(irb_traj.t), rtol=0, atol=SECONDS)


def test_a_canopen_positioners_approach_and_retract_points_keep_e1_where_its_stream_holds_it(irb2400, irb_traj):
    """The program moves the robot alone onto the course start and off its end; E1's stream holds the course's
    first (last) E1 meanwhile, so the approach and retract points found and collision-checked are at that E1:
    on this course the straight lift at the start leaves A5's range, and the tool tilts instead."""
    from fiberpost.check import reached_frames
    from fiberpost.collision import scene_for
    from fiberpost.post.base import end_point, posture_of

    cell = _canopen(irb2400)
    scene = scene_for(cell)
    for q in (irb_traj.q[0], irb_traj.q[-1]):
        point = end_point(cell, q, posture_of(cell, q), scene)
        assert point[-1] == q[-1]                                  # E1 exactly the course end's
        lifted = reached_frames(cell, point[None])[0][:3, 3] - reached_frames(cell, q[None])[0][:3, 3]
        assert np.linalg.norm(lifted) == pytest.approx(cell.approach, abs=1e-6)
        assert scene.off_the_part().distances(point[None])[0][0] >= scene.clearance
    controller = end_point(irb2400, irb_traj.q[0], posture_of(irb2400, irb_traj.q[0]), scene_for(irb2400))
    assert abs(np.degrees(controller[-1] - irb_traj.q[0][-1])) >= 1.0   # the controller's E1 turns to reach it


def test_a_controller_cell_keeps_e1_in_both_languages(kr210, kr210_traj, irb2400, irb_traj):
    files = krl.emit(kr210, kr210_traj)
    assert "$VEL_EXTAX[1] = 100" in files["FP_HELIX45.src"] and "$ACC_EXTAX[1] = 100" in files["FP_HELIX45.src"]
    assert files["FP_HELIX45.dat"].count("DECL E6AXIS") == kr210_traj.knots + 2
    assert krl.read(files, "FP_HELIX45", kr210.axes).q.shape == (kr210_traj.knots, 7)
    mod = rapid.emit(irb2400, irb_traj)["FP_SMALL45.mod"]
    assert "ActUnit STN1;" in mod and "DeactUnit STN1;" in mod
    program = rapid.read(mod, irb2400.robot_dof)
    assert program.q.shape == (irb_traj.knots, 7)
    assert np.max(np.abs(np.degrees(program.q - irb_traj.q))) <= PRINTED


def test_run_on_a_controller_cell_writes_no_can_stream_unless_asked(tmp_path, axis_fmu, monkeypatch):
    monkeypatch.setenv("FIBERPOST_CACHE", str(axis_fmu.parent))
    out = tmp_path / "out"
    run = fiberpost("run", "irb2400-mandrel", "-o", str(out))
    assert run.returncode == 0, run.stderr
    assert not (out / "can").exists() and (out / "cosim" / "report.json").is_file()   # co-simulated all the same
    assert json.loads((out / "summary.json").read_text())["can"] is None
    refused = fiberpost("run", "planar-2r", "-o", str(tmp_path / "planar"), "--can")
    assert refused.returncode != 0 and "--can needs the cell's [drive] table" in refused.stderr
    assert not (tmp_path / "planar").exists()


def test_run_on_a_canopen_cell_builds_the_stream(irb2400, small_helix, axis_fmu, monkeypatch):
    from fiberpost.job import run_job

    monkeypatch.setenv("FIBERPOST_CACHE", str(axis_fmu.parent))
    job = run_job(_canopen(irb2400), small_helix)
    assert job.stream is not None and job.summary["can"]["file"] == "can/positioner.log"
    assert "ActUnit" not in job.files["rapid"]["FP_SMALL45.mod"]


def _lines(files: dict[str, str], name: str) -> list[str]:
    """The .src lines of a program, parts in the order the main program calls them."""
    main = files[f"{name}.src"].splitlines()
    calls = [line.strip()[:-2] for line in main if re.fullmatch(r"\s*\w+\(\)\s*", line)]
    return [line.strip() for c in calls for line in files[f"{c}.src"].splitlines()] if calls else main


def test_the_krl_header_switches_the_stopmess_interrupt_on_before_the_first_motion(kr210, kr210_traj):
    lines = krl.emit(kr210, kr210_traj)["FP_HELIX45.src"].splitlines()
    first_motion = min(i for i, line in enumerate(lines) if re.match(r"(S?PTP|PTP_SPLINE)\b", line))
    assert lines.index(STOPMESS) < lines.index("INTERRUPT ON 3") < lines.index("BAS(#INITMOV, 0)") < first_motion


def _blocks(lines: list[str]) -> list[list[str]]:
    """Each PTP_SPLINE block's lines (comments left out), PTP_SPLINE to ENDSPLINE."""
    out, block = [], None
    for line in lines:
        if line.startswith(";"):
            continue
        if line == "PTP_SPLINE":
            block = []
        if block is not None:
            block.append(line)
        if line == "ENDSPLINE":
            out.append(block)
            block = None
    return out


def _ply(cell, traj: Trajectory):
    """Two passes of the course linked by a joint-space move back to its start, 10 s over 5 segments."""
    from types import SimpleNamespace

    t = np.linspace(0.0, 10.0, 6)
    q = traj.q[-1] + (traj.q[0] - traj.q[-1]) * (t / t[-1])[:, None]
    link = Trajectory(traj.axes, t, np.full(len(t), -1), q)
    return [traj, traj], [SimpleNamespace(trajectory=link)]


@pytest.mark.parametrize("ply", [False, True])
def test_time_block_start_follows_the_first_sptp_of_every_block_and_the_times_round_trip(kr210, kr210_traj, ply):
    if ply:
        courses, links = _ply(kr210, kr210_traj)
        files = krl.emit_ply(kr210, courses, links, PostOptions(collision=False))
        pieces = [courses[0], links[0].trajectory, courses[1]]
    else:
        files, pieces = krl.emit(kr210, kr210_traj), [kr210_traj]
    blocks = _blocks(_lines(files, "FP_HELIX45"))
    assert len(blocks) == len(pieces)
    for block, piece in zip(blocks, pieces):
        assert block[1].startswith("SPTP ") and block[2] == "TIME_BLOCK START"
        assert sum(line.startswith("TIME_BLOCK PART") for line in block) == piece.knots - 1
        assert block[-2] == f"TIME_BLOCK END = {piece.duration:.6f}"
    program = krl.read(files, "FP_HELIX45", kr210.axes)
    planned = np.concatenate([np.diff(p.t) for p in pieces])
    np.testing.assert_allclose(np.diff(program.t), planned, rtol=0, atol=SECONDS)
    assert len(program.t) == 1 + sum(p.knots - 1 for p in pieces)


def test_no_krl_process_output_is_on_during_a_link(kr210, kr210_traj):
    courses, links = _ply(kr210, kr210_traj)
    files = krl.emit_ply(kr210, courses, links, PostOptions(collision=False))
    process = {1, 2, 3, *range(11, 19)}               # feed, cut, compaction; the tows' outputs 11..18
    state: dict[int, bool] = {}
    in_link = links_seen = 0
    for line in _lines(files, "FP_HELIX45"):
        if line.startswith("; Link from course"):
            in_link = 1
            links_seen += 1
            assert not any(state.get(o, False) for o in process), f"on at the link: {state}"
        if (m := re.match(r"\$OUT\[(\d+)\] = (TRUE|FALSE)", line)) is not None:
            state[int(m.group(1))] = m.group(2) == "TRUE"
            assert not (in_link and state[int(m.group(1))]), line
        if in_link and line == "ENDSPLINE":
            in_link = 0
    assert links_seen == 1 and state.get(2) is False


def test_no_rapid_process_output_is_on_during_a_link(irb2400, irb_traj):
    courses, links = _ply(irb2400, irb_traj)
    files = rapid.emit_ply(irb2400, courses, links, PostOptions(collision=False))
    text = rapid.module_text(files, "FP_SMALL45")
    state: dict[str, int] = {}
    in_link = links_seen = 0
    for line in (line.strip() for line in text.splitlines()):
        if line.startswith("! Link from course"):
            in_link = 1
            links_seen += 1
        elif line.startswith("!"):
            in_link = 0
        if (m := re.match(r"SetDO (\w+), ([01]);", line)) is not None:
            state[m.group(1)] = int(m.group(2))
        if in_link and line.startswith("MoveAbsJ"):
            assert not any(state.values()), f"on during the link: {state}"
    assert links_seen == 1 and state == {"doFeed": 0, "doCut": 0, "doCompact": 0}


def test_report_json_gives_a_canopen_courses_drift_budget(kr210, kr210_traj, helix):
    """The budget of the bundled course on a CANopen positioner: 100 ppm over 3.28 s and 2 ms of trigger latency
    at the positioner's surface speed, against max_tcp_deviation_mm 0.5; nothing for the controller's E1."""
    from fiberpost.canbus.drift import surface_speed
    from fiberpost.report import drift_record

    assert drift_record(kr210, helix, kr210_traj) is None
    record = drift_record(_canopen(kr210), helix, kr210_traj)
    speed = float(np.max(surface_speed(kr210, kr210_traj)[1]))
    assert record["drift_mm"] == pytest.approx(kr210_traj.duration * 100e-6 * speed * 1000, rel=1e-5)
    assert record["latency_mm"] == pytest.approx(0.002 * speed * 1000, rel=1e-5)
    assert record["total_mm"] == pytest.approx(record["drift_mm"] + record["latency_mm"], abs=2e-6)
    assert record["limit_mm"] == 0.5 and record["within"] is (record["total_mm"] <= 0.5)


def test_report_json_gives_a_canopen_courses_quick_stop_slip(kr210, kr210_traj, helix):
    from fiberpost.report import slip_record

    assert slip_record(kr210, helix, kr210_traj) is None
    slip = slip_record(_canopen(kr210), helix, kr210_traj)
    assert slip["slip_mm"] > 0 and slip["drive_deceleration_deg_s2"] == pytest.approx(120.0)
    assert 0 <= slip["at_s"] <= kr210_traj.duration and slip["course"] == helix.name
