"""Every external axis in the programs: KRL E1..E6 and RAPID eax_a..eax_f by [controller] external_axes, read back
and compared with the trajectory; bad maps refused; one-axis programs unchanged."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.cellload import load_cell
from fiberpost.errors import CellError
from fiberpost.post import PostError, PostOptions, krl, post_program, program_axis_problems, rapid
from fiberpost.resources import cells_dir
from fiberpost.trajectory import read_trajectory_csv
from fiberpost.units import to_user_array

SNAPSHOTS = Path(__file__).parent / "snapshots"
TRACK_TRAJECTORY = SNAPSHOTS / "kr210-track-mandrel-trajectory.csv"
"""kr210-track-mandrel planned by fiberpost itself: `fiberpost plan cells/kr210-track-mandrel.toml --step 10
--track-step 100` (A1..A6, E1, T1; T1 in mm)."""
PRINTED = 0.0005 + 1e-9
"""Degrees and mm: programs print 3 decimals of both."""
RAPID_SIGNALS = {'vendor = "kuka"': 'vendor = "abb"',
                 "signals = { feed = 1, cut = 2, compaction = 3 }":
                     'signals = { feed = "doFeed", cut = "doCut", compaction = "doComp" }'}
CONTROLLER_LINE = 'program = "FP_TRACK_HELIX20"'


@pytest.fixture(scope="module")
def track():
    return load_cell(cells_dir() / "kr210-track-mandrel.toml")


@pytest.fixture(scope="module")
def track_traj(track):
    return read_trajectory_csv(TRACK_TRAJECTORY, track.axes)


def _abb(cell):
    """The cell with an ABB controller whose [controller] gives the RAPID names (no [controller.rapid])."""
    controller = {k: v for k, v in cell.controller.items() if k != "rapid"}
    return dataclasses.replace(cell, controller={**controller, "vendor": "abb",
                                                 "signals": {"feed": "doFeed", "cut": "doCut"}})


def _dat_points(text: str) -> dict[str, str]:
    return dict(re.findall(r"^DECL E6AXIS (\w+)=(\{[^}]*\})", text, re.MULTILINE))


def _jointtargets(text: str) -> dict[str, list[str]]:
    return {m.group(1): [v.strip() for v in m.group(2).split(",")]
            for m in re.finditer(r"CONST jointtarget (\w+) := \[\[[^\]]*\], \[([^\]]*)\]\]", text)}


def test_the_track_cells_default_map_numbers_its_axes_in_the_cells_order(track):
    assert track.redundant == ("E1", "T1")
    assert track.external_axes == {"E1": 1, "T1": 2}


def test_krl_points_carry_e1_and_the_track_as_e2_in_mm_and_read_back_as_the_trajectory(track, track_traj):
    _, files = post_program(track, track_traj)
    src, dat = files["FP_TRACK_HELIX20.src"], files["FP_TRACK_HELIX20.dat"]
    points = _dat_points(dat)
    first = points["XP1"]
    e1, t1 = to_user_array(track.axes, track_traj.q[0])[6:]
    assert f"E1 {e1:.3f}, E2 {t1:.3f}}}" in first            # T1 in mm: -2625.639, not radians or metres
    assert abs(t1) > 1000
    for line in ("$VEL_EXTAX[1] = 100", "$ACC_EXTAX[1] = 100", "$VEL_EXTAX[2] = 100", "$ACC_EXTAX[2] = 100",
                 "$VEL_EXTAX[1] = 20", "$VEL_EXTAX[2] = 20"):
        assert line in src
    assert "$VEL_EXTAX[3]" not in src
    program = krl.read(files, "FP_TRACK_HELIX20", track.axes, track.external_axes)
    assert program.axes == track.axes
    assert program.q.shape == track_traj.q.shape
    offset = np.abs(to_user_array(track.axes, program.q) - to_user_array(track.axes, track_traj.q))
    assert offset.max() <= PRINTED                       # every axis, E1 and T1 included
    np.testing.assert_allclose(np.diff(program.t), np.diff(track_traj.t), atol=0.5e-6 + 1e-9)
    assert program_axis_problems(track, [track_traj], files, "krl", "FP_TRACK_HELIX20") == []


def test_rapid_jointtargets_carry_e1_in_eax_a_and_the_track_in_eax_b_and_activate_both_units(track, track_traj):
    cell = _abb(track)
    _, files = post_program(cell, track_traj)
    mod = files["FP_TRACK_HELIX20.mod"]
    e1, t1 = to_user_array(track.axes, track_traj.q[0])[6:]
    assert _jointtargets(mod)["jP1"] == [f"{e1:.3f}", f"{t1:.3f}", "9E9", "9E9", "9E9", "9E9"]
    main = mod[mod.index("PROC main()"):]
    assert main.index("ActUnit STN1;") < main.index("ActUnit TRACK1;") < main.index("MoveAbsJ")
    assert main.index("DeactUnit TRACK1;") < main.index("DeactUnit STN1;")
    assert "the positioner is mechanical unit STN1, external axis eax_a; the track is mechanical unit TRACK1, " \
           "external axis eax_b, in mm" in mod
    program = rapid.read_modules(files, "FP_TRACK_HELIX20", 6, track.axes, track.external_axes)
    assert program.axes == track.axes
    offset = np.abs(to_user_array(track.axes, program.q) - to_user_array(track.axes, track_traj.q))
    assert offset.max() <= PRINTED
    assert program_axis_problems(cell, [track_traj], files, "rapid", "FP_TRACK_HELIX20") == []


def test_a_given_track_unit_is_activated_and_one_named_like_the_positioners_is_refused(track, track_traj):
    cell = dataclasses.replace(_abb(track), controller={**_abb(track).controller, "track_unit": "IRBT_7"})
    _, files = post_program(cell, track_traj)
    assert "ActUnit IRBT_7;" in files["FP_TRACK_HELIX20.mod"]
    same = dataclasses.replace(cell, controller={**cell.controller, "track_unit": "stn1"})
    with pytest.raises(PostError, match=r"\[controller\] track_unit = 'stn1' is also \[controller\] unit"):
        post_program(same, track_traj)
    bad = dataclasses.replace(cell, controller={**cell.controller, "track_unit": "MoveAbsJ"})
    with pytest.raises(PostError, match=r"\[controller\] track_unit = 'MoveAbsJ'"):
        post_program(bad, track_traj)


def test_a_custom_map_puts_each_axis_where_told(cell_copy, track_traj):
    # T1 = 1, E1 = 2: KRL E1 holds the track (mm) and E2 the positioner (deg); RAPID eax_a the track, eax_b E1.
    path = cell_copy("kr210-track-mandrel",
                     {CONTROLLER_LINE: CONTROLLER_LINE + "\nexternal_axes = { T1 = 1, E1 = 2 }"})
    cell = load_cell(path)
    assert cell.external_axes == {"E1": 2, "T1": 1}
    e1, t1 = to_user_array(cell.axes, track_traj.q[0])[6:]
    _, files = post_program(cell, track_traj)
    assert _dat_points(files["FP_TRACK_HELIX20.dat"])["XP1"].endswith(f", E1 {t1:.3f}, E2 {e1:.3f}}}")
    assert "(A1..A6, E1 = T1, E2 = E1)" in files["FP_TRACK_HELIX20.src"]
    program = krl.read(files, "FP_TRACK_HELIX20", cell.axes, cell.external_axes)
    assert np.abs(to_user_array(cell.axes, program.q) - to_user_array(cell.axes, track_traj.q)).max() <= PRINTED
    abb = _abb(cell)
    _, files = post_program(abb, track_traj)
    mod = files["FP_TRACK_HELIX20.mod"]
    assert _jointtargets(mod)["jP1"][:3] == [f"{t1:.3f}", f"{e1:.3f}", "9E9"]
    main = mod[mod.index("PROC main()"):]
    assert main.index("ActUnit TRACK1;") < main.index("ActUnit STN1;")   # in the order of their axis numbers
    program = rapid.read_modules(files, "FP_TRACK_HELIX20", 6, cell.axes, cell.external_axes)
    assert np.abs(to_user_array(cell.axes, program.q) - to_user_array(cell.axes, track_traj.q)).max() <= PRINTED


def test_a_map_with_a_gap_writes_the_numbers_given(cell_copy, track_traj):
    cell = load_cell(cell_copy("kr210-track-mandrel",
                               {CONTROLLER_LINE: CONTROLLER_LINE + "\nexternal_axes = { E1 = 1, T1 = 3 }"}))
    _, files = post_program(cell, track_traj)
    point = _dat_points(files["FP_TRACK_HELIX20.dat"])["XP1"]
    assert " E1 " in point and " E3 " in point and " E2 " not in point
    assert "$VEL_EXTAX[3] = 100" in files["FP_TRACK_HELIX20.src"]
    _, files = post_program(_abb(cell), track_traj)
    assert _jointtargets(files["FP_TRACK_HELIX20.mod"])["jP1"][1:3] == ["9E9", f"{track_traj.q[0, 7] * 1000:.3f}"]


def _edited(text: str, point: str, component: str, value: str) -> str:
    """The KRL .dat text with one component of one point replaced."""
    pattern = rf"(DECL E6AXIS {point}=\{{[^}}]*\b{component} )[-0-9.]+"
    out, count = re.subn(pattern, rf"\g<1>{value}", text)
    assert count == 1
    return out


def test_a_krl_e2_value_changed_by_hand_is_caught_naming_the_axis(track, track_traj):
    _, files = post_program(track, track_traj)
    edited = dict(files, **{"FP_TRACK_HELIX20.dat": _edited(files["FP_TRACK_HELIX20.dat"], "XP40", "E2", "0.000")})
    problems = program_axis_problems(track, [track_traj], edited, "krl", "FP_TRACK_HELIX20")
    assert len(problems) == 1
    assert problems[0].startswith("E2 (T1) at knot 40 is 0.000 mm in the program and ")


def test_a_rapid_eax_b_value_changed_by_hand_is_caught_naming_the_axis(track, track_traj):
    cell = _abb(track)
    _, files = post_program(cell, track_traj)
    mod = files["FP_TRACK_HELIX20.mod"]
    old = _jointtargets(mod)["jP7"]
    line = f"[{', '.join(old)}]]"
    edited = mod.replace(line, f"[{', '.join([old[0], '12.5'] + old[2:])}]]", 1)
    assert edited != mod
    problems = program_axis_problems(cell, [track_traj], {"FP_TRACK_HELIX20.mod": edited}, "rapid",
                                     "FP_TRACK_HELIX20")
    assert len(problems) == 1 and problems[0].startswith("eax_b (T1) at knot 7 is 12.500 mm in the program")


def test_points_without_the_track_are_caught(track, track_traj):
    _, files = post_program(track, track_traj)
    dat = re.sub(r", E2 [-0-9.]+\}", "}", files["FP_TRACK_HELIX20.dat"])
    problems = program_axis_problems(track, [track_traj], dict(files, **{"FP_TRACK_HELIX20.dat": dat}), "krl",
                                     "FP_TRACK_HELIX20")
    assert problems == ["the program's points give no E2 (T1)"]
    one = _edited(files["FP_TRACK_HELIX20.dat"], "XP3", "E2", "1.0").replace(", E2 1.0}", "}")
    with pytest.raises(PostError, match=r"do not all give the same axes \(some without E2 \(T1\)\)"):
        krl.read(dict(files, **{"FP_TRACK_HELIX20.dat": one}), "FP_TRACK_HELIX20", track.axes, track.external_axes)


def test_a_template_that_drops_the_track_is_refused_before_writing(tmp_path, track, track_traj):
    from fiberpost.resources import templates_dir

    template = (templates_dir() / "krl" / "program.dat.j2").read_text()
    (tmp_path / "program.dat.j2").write_text(template.replace("{{ point.e6axis }}",
                                                              "{{ point.e6axis.split(', E2')[0] }}}"))
    with pytest.raises(PostError, match=r"does not read back as the trajectory: the program's points give no E2"):
        post_program(track, track_traj, options=PostOptions(templates=tmp_path))


def test_check_program_compares_every_axis_of_a_multi_axis_cell(tmp_path, track_traj):
    cell = str(cells_dir() / "kr210-track-mandrel.toml")
    out = tmp_path / "krl"
    result = fiberpost("post", str(TRACK_TRAJECTORY), "--cell", cell, "-o", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    result = fiberpost("check", str(TRACK_TRAJECTORY), "--cell", cell, "--no-collision", "--program", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    dat = out / "FP_TRACK_HELIX20.dat"
    dat.write_text(_edited(dat.read_text(), "XP12", "E1", "1.000"))
    result = fiberpost("check", str(TRACK_TRAJECTORY), "--cell", cell, "--no-collision", "--program", str(out))
    assert result.returncode == 1
    assert "violation: E1 at knot 12 is 1.000 deg in the program" in result.stderr


@pytest.mark.parametrize(("line", "expected"), [
    ("external_axes = { E1 = 1, X7 = 2 }",
     r"\[controller\] external_axes\.X7: unknown axis: the cell's external axes are E1, T1"),
    ("external_axes = { E1 = 1, T1 = 7 }",
     r"\[controller\] external_axes\.T1: must be an external axis number 1\.\.6 \(KRL E1\.\.E6, RAPID "
     r"eax_a\.\.eax_f\), got 7"),
    ("external_axes = { E1 = 0, T1 = 2 }", r"\[controller\] external_axes\.E1: must be an external axis number"),
    ('external_axes = { E1 = 1, T1 = "2" }', r"external_axes\.T1: must be an external axis number .*got '2'"),
    ("external_axes = { E1 = true, T1 = 2 }", r"external_axes\.E1: must be an external axis number .*got True"),
    ("external_axes = { E1 = 2, T1 = 2 }",
     r"\[controller\] external_axes\.E1 and external_axes\.T1: both are 2: each axis needs an external axis of "
     r"its own"),
    ("external_axes = { E1 = 1 }",
     r"\[controller\] external_axes\.T1: missing: a given map names every external axis of the cell \(E1, T1\)"),
    ("external_axes = [1, 2]", r"\[controller\] external_axes: must be a table \{ E1 = 1, T1 = 2 \}"),
])
def test_a_bad_map_is_one_clear_error_naming_file_key_and_cause(cell_copy, line, expected):
    path = cell_copy("kr210-track-mandrel", {CONTROLLER_LINE: CONTROLLER_LINE + "\n" + line})
    with pytest.raises(CellError) as info:
        load_cell(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert re.search(expected, message), message


def test_a_map_naming_a_positioner_on_its_own_drive_is_refused(cell_copy):
    path = cell_copy("kr210-mandrel", {'program = "FP_HELIX45"': 'program = "FP_HELIX45"\nexternal_axes = { E1 = 1 }',
                                       'drive = "controller"': 'drive = "canopen"'})
    with pytest.raises(CellError, match=r"external_axes\.E1: E1 is on its own drive \(\[positioner\] drive = "
                                        r"\"canopen\"\), not an external axis of the robot controller"):
        load_cell(path)


def test_one_axis_cells_map_e1_to_1_and_post_as_the_snapshots_with_the_map_given(cell_copy, kr210, kr210_traj):
    assert kr210.external_axes == {"E1": 1}
    cell = load_cell(cell_copy("kr210-mandrel", {'program = "FP_HELIX45"':
                                                 'program = "FP_HELIX45"\nexternal_axes = { E1 = 1 }'}))
    _, files = post_program(cell, kr210_traj)
    for name, text in files.items():
        assert text == (SNAPSHOTS / "krl" / name).read_text(), f"{name} differs from its snapshot"


def test_one_axis_rapid_and_a_canopen_cell_keep_their_programs(irb2400, irb_traj, kr210, kr210_traj):
    _, files = post_program(irb2400, irb_traj)
    assert files["FP_SMALL45.mod"] == (SNAPSHOTS / "rapid" / "FP_SMALL45.mod").read_text()
    canopen = dataclasses.replace(kr210, positioner_drive="canopen")
    assert canopen.external_axes == {}
    _, files = post_program(canopen, kr210_traj)
    assert "DECL AXIS XP1={A1 " in files["FP_HELIX45.dat"] and " E1 " not in files["FP_HELIX45.dat"]


def test_a_rapid_robtarget_on_the_track_is_where_the_track_carries_the_tcp(track, track_traj):
    # The base frame where the track stands at 0: the TCP by the robot's FK, shifted by T1 along the track.
    from fiberpost.kinematics import forward
    from fiberpost.post.base import printed_point

    point = printed_point(track, "jP1", track_traj.q[0], 0.0)
    target = rapid.robtarget(track, point, 6)
    trans = np.array([float(v) for v in re.match(r"\[\[([^\]]*)\]", target).group(1).split(",")])
    tcp = forward(track, np.radians(point.values[:6])) @ track.tcp
    shift = track.robot_base[:3, :3].T @ (track.track.direction * point.values[7] / 1000.0)
    np.testing.assert_allclose(trans, (tcp[:3, 3] + shift) * 1000.0, atol=5e-4 + 1e-9)
    assert target.endswith(f"[{point.values[6]:.3f}, {point.values[7]:.3f}, 9E9, 9E9, 9E9, 9E9]]")


def test_a_planar_arm_on_a_track_gets_krl_with_both_external_axes_and_no_rapid():
    from fiberpost.trajectory import Trajectory

    cell = load_cell(cells_dir() / "planar-2r-track.toml")
    q = np.array([[0.3, -1.2, 1.5, -0.4], [0.31, -1.21, 1.52, -0.39]])
    traj = Trajectory(cell.axes, np.array([0.0, 1.0]), np.array([0, 1]), q)
    with pytest.raises(PostError, match=r"the cell planar-2r-track has 2 \(A1, A2\): no RAPID program"):
        rapid.emit(cell, traj)
    files = krl.emit(cell, traj, PostOptions(name="PLANAR_TRACK", collision=False))
    assert "; Axis values in degrees, T1 in mm (A1..A2, E1 = E1, E2 = T1);" in files["PLANAR_TRACK.src"]
    program = krl.read(files, "PLANAR_TRACK", cell.axes, cell.external_axes)
    assert np.abs(to_user_array(cell.axes, program.q) - to_user_array(cell.axes, q)).max() <= PRINTED


# One cell, both languages: [controller.rapid] holds the RAPID names of the KUKA track cell.

def test_the_track_cell_posts_rapid_with_its_controller_rapid_names_and_eax_a_e1_eax_b_t1(tmp_path, track,
                                                                                          track_traj):
    out = tmp_path / "rapid"
    result = fiberpost("post", str(TRACK_TRAJECTORY), "--cell", "kr210-track-mandrel", "--target", "rapid", "-o",
                       str(out))
    assert result.returncode == 0, result.stderr
    files = {p.name: p.read_text() for p in out.glob("*.mod")}
    assert list(files) == ["FP_TRACK_HELIX20.mod"]
    mod = files["FP_TRACK_HELIX20.mod"]
    for k, q in enumerate(track_traj.q, start=1):          # eax_a = E1 in degrees, eax_b = T1 in mm
        e1, t1 = to_user_array(track.axes, q)[6:]
        assert _jointtargets(mod)[f"jP{k}"] == [f"{e1:.3f}", f"{t1:.3f}", "9E9", "9E9", "9E9", "9E9"]
    for line in ("SetDO doFeed, 1;", "SetDO doCompact, 1;", "SetDO doCut, 1;", "ActUnit STN1;", "ActUnit TRACK1;"):
        assert line in mod
    assert program_axis_problems(track, [track_traj], files, "rapid", "FP_TRACK_HELIX20") == []
    krl_out = tmp_path / "krl"           # the vendor's language keeps [controller]'s output numbers
    assert fiberpost("post", str(TRACK_TRAJECTORY), "--cell", "kr210-track-mandrel", "-o", str(krl_out)).returncode == 0
    assert "$OUT[1] = TRUE" in (krl_out / "FP_TRACK_HELIX20.src").read_text()


def test_the_rapid_names_of_controller_rapid_are_merged_over_controllers_one_by_one(track):
    from fiberpost.post.names import program_names

    rapid_names = program_names(track, None, "rapid", tows=True)
    assert rapid_names["signals"] == {"feed": "doFeed", "cut": "doCut", "compaction": "doCompact"}
    assert (rapid_names["tow_outputs"], rapid_names["unit"], rapid_names["track_unit"]) == ("goTows", "STN1",
                                                                                             "TRACK1")
    assert rapid_names["program"] == "FP_TRACK_HELIX20"           # not given again: [controller]'s
    krl_names = program_names(track, None, "krl", tows=True)
    assert krl_names["signals"] == {"feed": 1, "cut": 2, "compaction": 3} and krl_names["tow_outputs"][0] == 11
    only_two = dataclasses.replace(track, controller={**track.controller,
                                                      "rapid": {"signals": {"feed": "doFeed", "cut": "doCut"}}})
    with pytest.raises(PostError, match=r"\[controller\] signals\.compaction = 3: a RAPID name is text .*; a RAPID "
                                        r"program of this kuka cell takes the names that differ from "
                                        r"\[controller\]'s from \[controller\.rapid\]$"):
        program_names(only_two, None, "rapid")


def test_a_bad_name_in_controller_rapid_is_refused_naming_that_key(cell_copy, tmp_path):
    path = cell_copy("kr210-track-mandrel", {'feed = "doFeed"': 'feed = "do Feed"'})
    result = fiberpost("post", str(TRACK_TRAJECTORY), "--cell", str(path), "--target", "rapid", "-o",
                       str(tmp_path / "out"))
    assert result.returncode == 1 and not (tmp_path / "out").exists()
    assert (f"error: {path}: [controller.rapid] signals.feed = 'do Feed' is not a RAPID name: a letter, then "
            "letters, digits and _, on one line") in result.stderr
    check = fiberpost("cell", "check", str(path))          # cell check says it before anything is planned
    assert check.returncode == 1 and "[controller.rapid] signals.feed = 'do Feed'" in check.stderr
    assert fiberpost("post", str(TRACK_TRAJECTORY), "--cell", str(path), "-o", str(tmp_path / "krl")).returncode == 0


@pytest.mark.parametrize(("old", "new", "expected"), [
    ('unit = "STN1"  ', 'vendor = "abb"\nunit = "STN1"  ',
     r"\[controller\.rapid\]: unknown key 'vendor' \(known: program, signals, inputs, tow_outputs, unit, "
     r"track_unit;"),
    ("[controller.rapid]", '[controller.krl]\nunit = "STN1"\n\n[controller.rapid]',
     r"\[controller\.krl\] unit: is a RAPID mechanical unit: give it in \[controller\.rapid\]"),
    ('compaction = "doCompact" }', 'compaction = "doCompact", glue = "doGlue" }',
     r"\[controller\.rapid\] signals\.glue: unknown output \(the programs switch feed, cut, compaction, sync, "
     r"running\)"),
    ('cut = "doCut"', 'cut = "DOFEED"',
     r"\[controller\.rapid\] signals\.feed and signals\.cut: both are 'DOFEED': each process output needs an "
     r"output of its own"),
    ('compaction = "doCompact" }', 'compaction = "doCompact", running = "doRunning" }',
     r"\[controller\.rapid\] signals\.running: is for a positioner on its own drive"),
    ("[controller.rapid]", "[controller.abb]\nunit = \"STN1\"\n\n[controller.rapid]",
     r"\[controller\]: unknown key 'abb' \(known: .*krl.*rapid"),
], ids=["vendor", "krl-unit", "unknown-signal", "same-output", "running", "unknown-language"])
def test_a_bad_controller_rapid_table_is_refused_when_the_cell_is_read(cell_copy, old, new, expected):
    path = cell_copy("kr210-track-mandrel", {old: new})
    with pytest.raises(CellError) as info:
        load_cell(path, check_kinematics=False)
    assert str(info.value).startswith(f"{path}: ") and re.search(expected, str(info.value)), str(info.value)


def test_a_heater_output_of_the_vendors_language_is_refused_in_the_other_saying_so(track):
    from fiberpost.cell import Heater
    from fiberpost.post.names import program_names

    heated = dataclasses.replace(track, heater=Heater(5, 0.8))
    assert program_names(heated, None, "krl")["heater"] == 5
    with pytest.raises(PostError, match=r"\[heater\] output = 5: a RAPID name is text .*\(\[heater\] output is in "
                                        r"the language of \[controller\] vendor = 'kuka'"):
        program_names(heated, None, "rapid")


def test_cell_new_like_the_track_cell_keeps_its_controller_rapid_table(tmp_path, track):
    urdf = tmp_path / "kr210_r2700_2.urdf"
    urdf.write_text((cells_dir() / "kr210-mandrel" / "kr210_r2700_2.urdf").read_text())
    out = tmp_path / "new.toml"
    run = fiberpost("cell", "new", str(urdf), "-o", str(out), "--like", "kr210-track-mandrel")
    assert run.returncode == 0, run.stderr
    assert '\n[controller.rapid]\nsignals = { feed = "doFeed", cut = "doCut", compaction = "doCompact" }\n' \
           in out.read_text()
    assert load_cell(out).controller["rapid"] == track.controller["rapid"]
    check = fiberpost("cell", "check", str(out))
    assert check.returncode == 0, check.stderr
    assert ("controller: kuka (KRL), program FP_TRACK_HELIX20; [controller.rapid] gives the RAPID names of signals, "
            "tow_outputs, unit, track_unit") in check.stdout
