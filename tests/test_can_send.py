"""``can --send`` on python-canopen against the emulated drive (a LocalNode), both ends of a virtual bus.

The trajectory is a 0.6 s link turning E1 by 6 degrees from the kr210-mandrel course's start (150 course
cycles at 4 ms, 125 more settling): a full send takes about 1.3 s in real time.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from concurrent.futures import Future
from pathlib import Path

import can
import numpy as np
import pytest

from can_helper import send_in_background, sender_error, wait_for
from cli_helper import fiberpost
from fiberpost.canbus import cia402 as co
from fiberpost.canbus.emulator import DriveEmulator
from fiberpost.canbus.sender import HEARTBEAT_MS, Trigger, parse_trigger, send_to_drive
from fiberpost.canbus.stream import STATE_CYCLES, build_stream, settings_for
from fiberpost.errors import FiberpostError
from fiberpost.trajectory import Trajectory, read_trajectory_csv, trajectory_csv

TRAJ = Path(__file__).parent / "snapshots" / "kr210-mandrel-trajectory.csv"
TRIGGER = Trigger(0x1F0, b"\x01")


@pytest.fixture(scope="module")
def link(kr210) -> Trajectory:
    q0 = read_trajectory_csv(TRAJ, kr210.axes).q[0]
    q1 = q0.copy()
    q1[-1] -= math.radians(6.0)
    return Trajectory(kr210.axes, np.array([0.0, 0.6]), np.array([-1, -1]), np.vstack([q0, q1]))


@pytest.fixture(scope="module")
def stream(kr210, link):
    settings = settings_for(kr210)
    frames, targets = build_stream(link, settings)
    return settings, frames, targets


@pytest.fixture(scope="module")
def long_stream(kr210):
    """A 2.4 s move of E1 (600 cycles): the faults below come early in it, so that a drive emulated in a thread
    of a loaded machine, some cycles behind, still faults well before the stream ends."""
    q0 = read_trajectory_csv(TRAJ, kr210.axes).q[0]
    q1 = q0.copy()
    q1[-1] -= math.radians(24.0)
    settings = settings_for(kr210)
    frames, targets = build_stream(Trajectory(kr210.axes, np.array([0.0, 2.4]), np.array([-1, -1]),
                                              np.vstack([q0, q1])), settings)
    return settings, frames, targets


@pytest.fixture()
def channel() -> str:
    return f"fiberpost-send-{uuid.uuid4().hex[:8]}"


def _send(stream, channel: str, trigger_timeout: float = 10.0) -> Future:
    settings, frames, _ = stream
    return send_in_background(frames, settings, channel, TRIGGER, trigger_timeout)


def _frame(channel: str, can_id: int, data: bytes) -> None:
    with can.Bus(interface="virtual", channel=channel) as bus:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))


def test_send_holds_the_start_until_the_trigger_then_follows_every_set_point(stream, channel):
    settings, _, targets = stream
    with DriveEmulator(channel, settings.node_id) as drive:
        future = _send(stream, channel)
        wait_for(lambda: drive.status == co.OPERATION_ENABLED)
        time.sleep(0.1)                                    # 25 cycles enabled, waiting for the trigger
        assert not future.done()
        assert len(drive.positions) >= 20 and set(drive.positions) == {targets[0]}
        _frame(channel, 0x1F0, b"\x01")
        result = future.result(timeout=10)
        time.sleep(0.02)

        assert drive.value(co.PRODUCER_HEARTBEAT_TIME) == HEARTBEAT_MS
        assert drive.value(co.MODES_OF_OPERATION) == co.CSP
        assert drive.value(co.INTERPOLATION_PERIOD, 1) == 4
        assert drive.value(co.SOFTWARE_LIMITS, 1) == settings.min_position
        # Every set point of the stream, each on its own SYNC, after the held start.
        followed = np.array(drive.positions)
        expected = np.append(targets[1:], targets[-1])
        followed, expected = (p[np.argmax(p != targets[0]):] for p in (followed, expected))
        np.testing.assert_array_equal(followed, expected)
        assert drive.position == result.position == targets[-1]
        assert drive.controlwords[0] == co.SHUTDOWN and co.QUICK_STOP not in drive.controlwords
        assert result.statusword & co.STATUS_MASK == co.READY_TO_SWITCH_ON == drive.status
        assert result.cycles == len(targets) + 2 * STATE_CYCLES          # the course, settling, 0x07, 0x06


def test_a_refused_sdo_write_stops_before_anything_moves_naming_the_object_and_the_abort_code(stream, channel):
    settings, _, _ = stream
    with DriveEmulator(channel, settings.node_id, abort={(co.MODES_OF_OPERATION, 0): 0x06090030}) as drive:
        message = sender_error(_send(stream, channel))
        assert message.startswith("node 1 aborted the SDO download of 0x6060.0 modes of operation = 8: abort code "
                                  "0x06090030, Value range of parameter exceeded; stopped while configuring the "
                                  "drive, before the course")
        assert message.endswith("quick stop sent (controlword 0x0002)")
        assert drive.controlwords == [co.QUICK_STOP] and drive.positions == []


def _stopped_in_the_course(stream, channel: str, drive: DriveEmulator) -> str:
    """Send to the drive, start it with the trigger once it is enabled, and return the error it stopped with."""
    future = _send(stream, channel)
    wait_for(lambda: drive.status == co.OPERATION_ENABLED)
    _frame(channel, 0x1F0, b"\x01")
    return sender_error(future)


def test_a_heartbeat_lost_mid_motion_stops_the_course_with_a_quick_stop_saying_where(long_stream, channel):
    settings, _, targets = long_stream
    with DriveEmulator(channel, settings.node_id, heartbeat_cycles=40) as drive:
        message = _stopped_in_the_course(long_stream, channel, drive)
        time.sleep(0.02)
        found = re.search(r"stopped after cycle (\d+) of (\d+) from the start trigger, ([0-9.]+) s into the course, "
                          r"last set point ([-0-9.]+) deg of E1; quick stop sent \(controlword 0x0002\)$", message)
        assert message.startswith("heartbeat of node 1 lost: none for 0.3") and found, message
        k = int(found.group(1))
        assert 40 < k < 600                                        # in the course: E1 still turning
        assert float(found.group(3)) == pytest.approx(k * 0.004, abs=1e-9)
        assert float(found.group(4)) == pytest.approx(math.degrees(targets[k] / settings.increments_per_rad),
                                                      abs=1e-4)
        assert drive.controlwords[-1] == co.QUICK_STOP and drive.status == co.QUICK_STOP_ACTIVE
        # The quick stop came in place of the last set point: the drive holds the one before.
        assert drive.position == targets[k - 1]


def test_an_emcy_stops_the_course(long_stream, channel):
    settings, _, _ = long_stream
    with DriveEmulator(channel, settings.node_id, emcy_cycles=30) as drive:
        message = _stopped_in_the_course(long_stream, channel, drive)
        assert message.startswith("EMCY from node 1: code 0x8611 (Monitoring), error register 0x01; stopped after "
                                  "cycle "), message
        assert drive.controlwords[-1] == co.QUICK_STOP


def test_a_following_error_in_the_course_stops_it(long_stream, channel):
    settings, _, _ = long_stream
    with DriveEmulator(channel, settings.node_id, following_error_cycles=30) as drive:
        message = _stopped_in_the_course(long_stream, channel, drive)
        time.sleep(0.02)
        assert re.match(r"node 1 reports a following error \(statusword 0x2027, bit 13; window \d+ increments\); "
                        r"stopped after cycle \d+ of \d+ from the start trigger", message), message
        assert message.endswith("quick stop sent (controlword 0x0002)")
        assert drive.controlwords[-1] == co.QUICK_STOP and drive.status == co.QUICK_STOP_ACTIVE


def test_a_drive_that_does_not_enable_is_named_with_its_state(stream, channel):
    """Safe torque off, say: the drive stays switched on; nothing moves and the error names the state wanted."""
    settings, _, _ = stream
    with DriveEmulator(channel, settings.node_id, no_enable=True) as drive:
        message = sender_error(_send(stream, channel))
        assert message.startswith("node 1 did not reach operation enabled (statusword 0x0027 under mask 0x006F) "
                                  "within 1 s of controlword 0x0F; statusword 0x0023"), message
        assert drive.positions == [] and drive.controlwords[-1] == co.QUICK_STOP


STARVED = "no TPDO1 (statusword) from node 1"
"""What the sender says when the emulated drive's thread, or its own, ran late on a loaded machine while it enabled
the drive (CI saw 0.235 s without a TPDO): not the timeout this test plays, so it plays it again (at most 3 times)."""


def test_no_trigger_times_out_at_the_start_and_other_frames_do_not_start_it(stream, channel):
    settings, _, targets = stream
    for attempt in range(3):
        with DriveEmulator(f"{channel}-{attempt}", settings.node_id) as drive:
            future = _send(stream, f"{channel}-{attempt}", trigger_timeout=0.3)
            wait_for(lambda: drive.status == co.OPERATION_ENABLED or future.done())
            _frame(f"{channel}-{attempt}", 0x1F0, b"\x00")                # the output off
            _frame(f"{channel}-{attempt}", 0x1F1, b"\x01")                # another identifier
            message = sender_error(future)
            time.sleep(0.02)
            if message.startswith(STARVED) and "while enabling the drive" in message:
                continue
            assert message == ("no start trigger 1F0#01 on the bus within 0.3 s; stopped while waiting for the "
                               f"start trigger, before the course (set point "
                               f"{math.degrees(targets[0] / settings.increments_per_rad):.4f} deg of E1, the "
                               "start); quick stop sent (controlword 0x0002)")
            assert set(drive.positions) == {targets[0]} and drive.status == co.QUICK_STOP_ACTIVE
            return
    pytest.fail("the drive's or the sender's thread ran late three times in a row: " + message)


def test_no_drive_on_the_bus_is_one_error_naming_the_first_write(stream, channel):
    message = sender_error(_send(stream, channel))
    assert message.startswith("node 1 did not answer the SDO download of 0x1017.0 producer heartbeat time = 100 "
                              "(no SDO response within 0.3 s); stopped while configuring the drive")
    assert "quick stop (controlword 0x0002) not confirmed by SDO" in message


_SIGNALLED = """
import sys, time
from fiberpost.cellload import load_cell
from fiberpost.resources import cells_dir
from fiberpost.canbus.emulator import DriveEmulator
from fiberpost.canbus.sender import Trigger, send_to_drive
from fiberpost.canbus.stream import build_stream, settings_for
from fiberpost.errors import FiberpostError
from fiberpost.trajectory import read_trajectory_csv

cell = load_cell(cells_dir() / "kr210-mandrel.toml")
settings = settings_for(cell)
frames, _ = build_stream(read_trajectory_csv(sys.argv[1], cell.axes), settings)
with DriveEmulator("signalled", 1) as drive:
    try:
        send_to_drive(frames, settings, "virtual", "signalled", Trigger(0x1F0, b"\\x01"), 30,
                      report=lambda line: print("waiting", flush=True))
    except FiberpostError as exc:
        time.sleep(0.02)
        print(exc)
        print(f"0x{drive.controlwords[-1]:04X} 0x{drive.status:04X}")
"""


@pytest.mark.parametrize(("signum", "cause"), [(signal.SIGTERM, "terminated (SIGTERM)"),
                                               (signal.SIGINT, "interrupted (SIGINT)")])
def test_a_signal_while_waiting_stops_with_a_quick_stop(link, tmp_path, signum, cause):
    path = tmp_path / "link.csv"
    path.write_text(trajectory_csv(link))
    run = subprocess.Popen([sys.executable, "-c", _SIGNALLED, str(path)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, cwd=Path(__file__).parent)   # the installed package
    assert run.stdout.readline() == "waiting\n", run.stderr.read() if run.poll() is not None else ""
    run.send_signal(signum)
    # Under the trigger wait's 30 s: a sender that ignored the signal would still be waiting then (a loaded
    # machine once took over 10 s to see the signal handled).
    out, err = run.communicate(timeout=25)
    assert run.returncode == 0, err
    message, words = out.splitlines()
    assert message.startswith(f"{cause}; stopped while waiting for the start trigger, before the course")
    assert message.endswith("quick stop sent (controlword 0x0002)")
    assert words == "0x0002 0x0007"                     # quick stop active


@pytest.mark.parametrize(("text", "can_id", "data"), [
    ("1F0#01", 0x1F0, b"\x01"), ("1f0#", 0x1F0, b""), ("7FF#11.22.33", 0x7FF, b"\x11\x22\x33"),
    ("001#0102030405060708", 0x001, bytes(range(1, 9))),
])
def test_trigger_frames_in_candump_syntax(text, can_id, data):
    assert parse_trigger(text) == Trigger(can_id, data)


@pytest.mark.parametrize("text", ["1F0", "1F0#0", "1F0#01.", "1F#01", "12345678#01", "1F0#010203040506070809",
                                  "1F0#R", "800#01", 1])
def test_a_trigger_that_is_not_a_frame(text):
    with pytest.raises(FiberpostError, match=r"^--trigger .*(candump syntax|not an 11-bit identifier)"):
        parse_trigger(text)


@pytest.mark.parametrize(("can_id", "what"), [(0x080, "SYNC"), (0x701, "the drive's heartbeat"),
                                              (0x181, "the drive's TPDO1"), (0x081, "the drive's EMCY")])
def test_a_trigger_on_an_identifier_of_the_stream_is_refused(stream, can_id, what):
    settings, frames, _ = stream
    with pytest.raises(FiberpostError, match=f"is {what} \\(node 1\\); the trigger needs an identifier of its own"):
        send_to_drive(frames, settings, "virtual", "unused", Trigger(can_id, b"\x01"))


def test_the_cli_sends_to_the_drive_once_triggered(kr210, link, tmp_path, channel):
    """In-process (a virtual bus reaches only its own process): ``can --send`` with ``--trigger``."""
    from click.testing import CliRunner

    from fiberpost.cli import main

    path = tmp_path / "link.csv"
    path.write_text(trajectory_csv(link))
    with DriveEmulator(channel, 1) as drive:
        def trigger() -> None:
            wait_for(lambda: drive.status == co.OPERATION_ENABLED)
            _frame(channel, 0x1F0, b"\x01")

        threading.Thread(target=trigger, daemon=True).start()
        result = CliRunner().invoke(main, ["can", str(path), "--cell", "kr210-mandrel", "--link", "--send",
                                           f"virtual:{channel}", "--trigger", "1F0#01", "--trigger-timeout", "10"])
        assert result.exit_code == 0, result.output
        assert "waiting for the start trigger 1F0#01 (up to 10 s)" in result.output
        assert "ends at 44.6491 deg of E1, statusword 0x0021" in result.output
        per_rad = settings_for(kr210).increments_per_rad
        assert math.degrees(drive.position / per_rad) == pytest.approx(44.649057, abs=1e-4)


@pytest.mark.parametrize(("args", "expected"), [
    (["--send", "virtual:x"], "error: --send needs the start trigger, the frame the robot's sync output puts on "
                              "the bus: give --trigger CANID#HEXDATA (for example 1F0#01) or [drive] start_trigger "
                              "in the cell\n"),
    (["--send", "virtual:x", "--trigger", "1F0"], "error: --trigger '1F0' is not a CAN frame CANID#HEXDATA"),
    (["--send", "virtual:x", "--trigger", "1F0#01", "--trigger-timeout", "0"],
     "error: --trigger-timeout 0: must be a positive number of seconds\n"),
])
def test_send_argument_errors_are_one_line(args, expected, link, tmp_path):
    path = tmp_path / "link.csv"
    path.write_text(trajectory_csv(link))
    run = fiberpost("can", str(path), "--cell", "kr210-mandrel", "--link", *args, cwd=tmp_path)
    assert run.returncode == 1 and run.stderr.startswith(expected) and run.stderr.count("\n") == 1, run.stderr


def test_a_bad_start_trigger_in_the_cell_is_named(cell_copy, link, tmp_path):
    cell = cell_copy("kr210-mandrel", {"max_tcp_deviation_mm = 0.5": 'max_tcp_deviation_mm = 0.5\n'
                                                                     'start_trigger = "1F0-01"'})
    path = tmp_path / "link.csv"
    path.write_text(trajectory_csv(link))
    run = fiberpost("can", str(path), "--cell", str(cell), "--link", "--send", "virtual:x", cwd=tmp_path)
    assert run.returncode == 1
    assert run.stderr == (f"error: {cell}: [drive] start_trigger '1F0-01' is not a CAN frame CANID#HEXDATA "
                          "(candump syntax: an 11-bit identifier in 3 hex digits, 0 to 8 data bytes in hex), for "
                          "example 1F0#01\n")


def test_trigger_options_go_with_send(tmp_path):
    run = fiberpost("can", str(TRAJ), "--cell", "kr210-mandrel", "-o", "x.log", "--trigger", "1F0#01", cwd=tmp_path)
    assert run.returncode == 2 and "--trigger and --trigger-timeout go with --send" in run.stderr
