"""The operational interlocks of a positioner on its own drive ([positioner] drive = "canopen"): AUT/EXT and
100 % override before every synchronized block, the override and positioner_ready watched by interrupts during
it, sync switched by a trigger at the first timed point of every course, signals.running made of a program flag
(KRL: the submit interpreter's lines) - and nothing of it in a controller cell's programs."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fiberpost.cellload import load_cell
from fiberpost.errors import CellError
from fiberpost.post import PostOptions, krl, rapid
from fiberpost.post.base import PostError
from fiberpost.resources import cells_dir
from fiberpost.trajectory import Trajectory, read_trajectory_csv
from test_rapid_tows import abb_kr210_text

SNAPSHOTS = Path(__file__).parent / "snapshots"
PRINTED = 0.0005 + 1e-9        # degrees: programs print 3 decimals
SECONDS = 0.5e-6 + 1e-12       # a segment's time as printed (6 decimals)
KRL_SIGNALS = "signals = { feed = 1, cut = 2, compaction = 3 }"
RAPID_SIGNALS = 'signals = { feed = "doFeed", cut = "doCut", compaction = "doCompact" }'


def _kr210_text() -> str:
    text = (cells_dir() / "kr210-mandrel.toml").read_text()
    return text.replace('"kr210-mandrel/', f'"{(cells_dir() / "kr210-mandrel").as_posix()}/')


def _write(path: Path, text: str, drive: str = "canopen", signals: str | None = None,
           inputs: str | None = None) -> Path:
    """The cell text with ``[positioner] drive`` set and the signals line replaced, ``inputs`` added."""
    text = re.sub(r'^drive = .*$', f'drive = "{drive}"', text, count=1, flags=re.MULTILINE)
    old = KRL_SIGNALS if KRL_SIGNALS in text else RAPID_SIGNALS
    assert old in text
    text = text.replace(old, (signals or old) + (f"\ninputs = {inputs}" if inputs else ""))
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def kuka(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("kuka") / "cell.toml", _kr210_text(),
                  signals="signals = { feed = 1, cut = 2, compaction = 3, sync = 4, running = 5 }",
                  inputs="{ positioner_ready = 7 }")
    return load_cell(path, check_kinematics=False)


@pytest.fixture(scope="module")
def abb(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("abb") / "cell.toml", abb_kr210_text(),
                  signals='signals = { feed = "doFeed", cut = "doCut", compaction = "doCompact", sync = "doSync", '
                          'running = "doRunning" }', inputs='{ positioner_ready = "diReady" }')
    return load_cell(path, check_kinematics=False)


@pytest.fixture(scope="module")
def traj(kuka) -> Trajectory:
    return read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv", kuka.axes)


def _ply(traj: Trajectory):
    """Two passes of the course linked by a joint-space move back to its start, 10 s over 5 segments."""
    t = np.linspace(0.0, 10.0, 6)
    q = traj.q[-1] + (traj.q[0] - traj.q[-1]) * (t / t[-1])[:, None]
    return [traj, traj], [SimpleNamespace(trajectory=Trajectory(traj.axes, t, np.full(len(t), -1), q))]


def _src_lines(files: dict[str, str]) -> list[str]:
    return [line.strip() for name, text in files.items() if name.endswith(".src") for line in text.splitlines()]


def _krl_blocks(lines: list[str]) -> list[tuple[int, int]]:
    """(PTP_SPLINE line, ENDSPLINE line) of every spline block."""
    starts = [i for i, line in enumerate(lines) if line == "PTP_SPLINE"]
    ends = [i for i, line in enumerate(lines) if line == "ENDSPLINE"]
    assert len(starts) == len(ends)
    return list(zip(starts, ends))


def _assert_krl_guards(lines: list[str], blocks: int, files: int = 1) -> None:
    """Every block guarded; the interrupts declared once per .src file, each with its own routines."""
    spans = _krl_blocks(lines)
    assert len(spans) == blocks
    assert lines.count("INTERRUPT DECL 21 WHEN $OV_PRO < 100 DO FP_OVERRIDE()") == files
    assert lines.count("INTERRUPT DECL 22 WHEN NOT $IN[7] DO FP_NOT_READY()") == files
    assert lines.count("DEF FP_OVERRIDE()") == lines.count("DEF FP_NOT_READY()") == files
    for start, end in spans:
        assert lines[start - 3:start] == ["INTERRUPT ON 21", "INTERRUPT ON 22", "FP_COURSE_ON = TRUE"]
        assert lines[end + 1:end + 4] == ["INTERRUPT OFF 21", "INTERRUPT OFF 22", "FP_COURSE_ON = FALSE"]
        before = lines[max(0, start - 40):start]
        assert "WHILE ($MODE_OP <> #AUT) AND ($MODE_OP <> #EX)" in before and "WHILE $OV_PRO <> 100" in before
        assert before.index("WAIT FOR $IN[7]") > before.index("WHILE $OV_PRO <> 100")
    for routine in ("FP_OVERRIDE", "FP_NOT_READY"):
        at = lines.index(f"DEF {routine}()")
        assert "BRAKE" in lines[at:at + 4] and "HALT" in lines[at:at + 8]


def test_a_canopen_krl_course_checks_mode_and_override_and_watches_them_around_its_block(kuka, traj):
    files = krl.emit(kuka, traj)
    lines = _src_lines(files)
    _assert_krl_guards(lines, 1)
    start = lines.index("TIME_BLOCK START")
    assert lines[start + 1] == "TRIGGER WHEN PATH = 0 ONSTART DELAY = 0 DO $OUT[4] = TRUE ; sync: the positioner's " \
                               "stream starts"
    assert lines[start + 2] == "SPTP XP2"
    assert "$OUT[4] = TRUE" not in lines          # no plain sync output before the block any more
    program = krl.read(files, "FP_HELIX45", kuka.axes)
    assert program.sync == ((0, 4),) and program.triggers == ()
    np.testing.assert_allclose(np.diff(program.t), np.diff(traj.t), rtol=0, atol=SECONDS)
    np.testing.assert_allclose(np.degrees(program.q), np.degrees(traj.q[:, :6]), rtol=0, atol=PRINTED)


def test_the_krl_running_output_is_the_submit_interpreters_not_the_programs(kuka, traj):
    files = krl.emit(kuka, traj)
    sps = files["FP_HELIX45_sps.txt"]
    assert "DECL BOOL FP_COURSE_ON=FALSE" in sps
    assert "$OUT[5] = FP_COURSE_ON AND $PRO_ACT AND NOT $ROB_STOPPED" in sps
    assert not any("$OUT[5]" in line for line in _src_lines(files))


def test_a_two_course_krl_ply_triggers_sync_at_each_courses_first_timed_point(kuka, traj):
    courses, links = _ply(traj)
    files = krl.emit_ply(kuka, courses, links, PostOptions(collision=False))
    lines = _src_lines(files)
    _assert_krl_guards(lines, 3, files=2)          # course 1, the link, course 2; a part file per course
    syncs = [i for i, line in enumerate(lines) if line.startswith("TRIGGER WHEN") and "; sync" in line]
    assert len(syncs) == 2
    for i, course in zip(syncs, (1, 2)):
        assert lines[i - 1] == "TIME_BLOCK START" and lines[i + 1] == f"SPTP XC{course}P2"
    program = krl.read(files, "FP_HELIX45", kuka.axes)
    pieces = [courses[0], links[0].trajectory, courses[1]]
    assert program.sync == ((0, 4), (traj.knots - 1 + 5, 4))   # course 2 starts after 99 + 5 segments
    np.testing.assert_allclose(np.diff(program.t), np.concatenate([np.diff(p.t) for p in pieces]), rtol=0,
                               atol=SECONDS)
    # sync falls at each course's end, before the link
    cut = lines.index("; At the end of the course: cut, feed off; every process output off before the link.")
    assert "$OUT[4] = FALSE" in lines[cut:lines.index("; Link from course 1 to course 2, one timed move: "
                                                     "joint-space spline, each segment's time as planned.")]


def _rapid_lines(files: dict[str, str]) -> list[str]:
    return [line.strip() for line in rapid.module_text(files, "FP_HELIX45").splitlines()]


def _assert_rapid_guards(lines: list[str], blocks: int, one_module: bool = True) -> None:
    on = [i for i, line in enumerate(lines) if line == "CONNECT fpOverride WITH fpOverrideTrap;"]
    off = [i for i, line in enumerate(lines) if line == "IDelete fpOverride;"]
    assert len(on) == len(off) == blocks
    for a, b in zip(on, off):
        assert a < b
        before = lines[a - 9:a]
        assert "IF OpMode() <> OP_AUTO THEN" in before and "IF CSpeedOverride() <> 100 THEN" in before
        assert lines[a - 1] == "WaitDI diReady, 1;"
        assert lines[a + 1:a + 5] == ["ITimer 0.1, fpOverride;", "CONNECT fpReady WITH fpReadyTrap;",
                                      "ISignalDI diReady, 0, fpReady;", "SetDO doRunning, 1;"]
        assert lines[b + 1:b + 3] == ["IDelete fpReady;", "SetDO doRunning, 0;"]
        assert not one_module or all(line.startswith(("MoveAbsJ", "TriggJ", "TriggIO", "!")) for line in lines[a + 5:b])


def test_a_canopen_rapid_course_checks_mode_and_override_and_traps_them_during_its_moves(abb, traj):
    files = rapid.emit(abb, traj)
    text = files["FP_HELIX45.mod"]
    lines = _rapid_lines(files)
    _assert_rapid_guards(lines, 1)
    for trap in ("fpOverrideTrap", "fpReadyTrap"):
        body = text.split(f"TRAP {trap}")[1].split("ENDTRAP")[0]
        assert "StopMove;" in body and "ErrWrite" in body and "EXIT;" in body
    assert "IF CSpeedOverride() < 100 THEN" in text.split("TRAP fpOverrideTrap")[1]
    first = lines.index("TriggIO trigS, 0 \\Start \\DOp:=doSync, 1;")
    assert lines[first + 1].startswith("TriggJ jP2T, v1000 \\T:=") and ", trigS, z1," in lines[first + 1]
    assert "SetDO doSync, 1;" not in lines
    assert rapid.read_sync(text) == ((0, "doSync", 1, "jP2T"),)
    program = rapid.read(text, 6)
    np.testing.assert_allclose(np.diff(program.t), np.diff(traj.t), rtol=0, atol=SECONDS)
    np.testing.assert_allclose(np.degrees(program.q), np.degrees(traj.q[:, :6]), rtol=0, atol=PRINTED)


def test_a_two_course_rapid_ply_sets_sync_by_a_trigger_on_each_courses_first_move(abb, traj):
    courses, links = _ply(traj)
    files = rapid.emit_ply(abb, courses, links, PostOptions(collision=False))
    text = rapid.module_text(files, "FP_HELIX45")
    _assert_rapid_guards(_rapid_lines(files), 3)
    assert [(move, target) for move, _, _, target in rapid.read_sync(text)] == [
        (0, "jC1P2T"), (traj.knots - 1 + 5, "jC2P2T")]
    program = rapid.read(text, 6)
    pieces = [courses[0], links[0].trajectory, courses[1]]
    np.testing.assert_allclose(np.diff(program.t), np.concatenate([np.diff(p.t) for p in pieces]), rtol=0,
                               atol=SECONDS)


def test_a_split_rapid_program_keeps_its_interrupts_global_across_modules(abb, traj):
    files = rapid.emit(abb, traj, PostOptions(max_lines=150))
    assert len(files) > 2
    main = files["FP_HELIX45.mod"]
    assert "VAR intnum fpOverride;" in main and "TRAP fpOverrideTrap" in main
    _assert_rapid_guards(_rapid_lines(files), 1, one_module=False)
    assert not any("intnum" in text or "TRAP " in text for name, text in files.items() if name != "FP_HELIX45.mod")


def test_a_controller_cells_programs_carry_no_guards(kr210, traj):
    ktext = "\n".join(krl.emit(kr210, read_trajectory_csv(SNAPSHOTS / "kr210-mandrel-trajectory.csv",
                                                           kr210.axes)).values())
    for word in ("$MODE_OP", "$OV_PRO", "INTERRUPT DECL 21", "FP_COURSE_ON", "FP_OVERRIDE", "; sync"):
        assert word not in ktext


@pytest.mark.parametrize(("signals", "inputs", "message"), [
    ("signals = { feed = 1, cut = 2, running = 5 }", None,
     r"\[controller\] signals.running: is for a positioner on its own drive"),
    (KRL_SIGNALS, "{ positioner_ready = 7 }", r"\[controller\] inputs.positioner_ready: is for a positioner on its "
                                              "own drive"),
])
def test_running_and_the_interlock_input_are_refused_for_a_controller_cell_naming_the_key(tmp_path, signals,
                                                                                           inputs, message):
    path = _write(tmp_path / "cell.toml", _kr210_text(), drive="controller", signals=signals, inputs=inputs)
    with pytest.raises(CellError, match=message):
        load_cell(path, check_kinematics=False)


def test_an_unknown_interlock_input_is_refused(tmp_path):
    path = _write(tmp_path / "cell.toml", _kr210_text(), inputs="{ drive_ready = 7 }")
    with pytest.raises(CellError, match=r"\[controller\] inputs.drive_ready: unknown input"):
        load_cell(path, check_kinematics=False)


@pytest.mark.parametrize(("base", "inputs", "message"), [
    ("kuka", "{ positioner_ready = 5000 }", r"inputs.positioner_ready = 5000: a KRL input number \(1..4096\)"),
    ("abb", '{ positioner_ready = "doFeed" }', r"inputs.positioner_ready = 'doFeed' is also \[controller\] "
                                               r"signals.feed"),
    ("abb", '{ positioner_ready = "fpReady" }', r"'fpReady' is a name the RAPID program uses itself"),
])
def test_the_interlock_input_is_checked_like_the_signals(tmp_path, traj, base, inputs, message):
    text = _kr210_text() if base == "kuka" else abb_kr210_text()
    cell = load_cell(_write(tmp_path / "cell.toml", text, inputs=inputs), check_kinematics=False)
    with pytest.raises(PostError, match=message):
        (krl if base == "kuka" else rapid).emit(cell, traj)
