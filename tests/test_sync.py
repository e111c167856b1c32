"""The robot and the positioner drive kept in step: one trigger per course, the drift budget, the running and
ready interlocks, on python-can virtual buses against the emulated drive (a python-canopen LocalNode).

Trajectories are short rest-to-rest moves of E1 from the kr210-mandrel course's start; each test sends for
well under a second of course. The interlock tests run the drive at an 8 ms cycle and the robot stand-in at
4 ms (threads of one Python process on a loaded machine jitter by a few ms; a 4 ms drive cycle would leave the
running frame 2 ms of it).
"""

from __future__ import annotations

import math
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
from fiberpost.canbus.drift import drift_budget
from fiberpost.canbus.emulator import DriveEmulator
from fiberpost.canbus.sender import RUNNING_LOST_CYCLES, Trigger, send_to_drive
from fiberpost.canbus.stream import build_stream, settings_for, stream_courses
from fiberpost.errors import FiberpostError
from fiberpost.ply import Timeline
from fiberpost.trajectory import Trajectory, read_trajectory_csv

TRAJ = Path(__file__).parent / "snapshots" / "kr210-mandrel-trajectory.csv"
TRIGGER = Trigger(0x1F0, b"\x01")
RUNNING = Trigger(0x1F1, b"\x01")
READY = Trigger(0x1F2, b"\x01")
CYCLE = 0.008                 # the drive's, in the interlock tests
ROBOT_CYCLE = 0.004           # the robot stand-in's: running sent, ready looked at
IPO = 0.012                   # the robot controller's interpolation cycle


def _move(kr210, q0: np.ndarray, degrees: float, seconds: float) -> Trajectory:
    q1 = q0.copy()
    q1[-1] += math.radians(degrees)
    return Trajectory(kr210.axes, np.array([0.0, seconds]), np.array([-1, -1]), np.vstack([q0, q1]))


@pytest.fixture(scope="module")
def course(kr210) -> Trajectory:
    return _move(kr210, read_trajectory_csv(TRAJ, kr210.axes).q[0], -3.0, 0.4)


@pytest.fixture(scope="module")
def two_courses(kr210) -> Timeline:
    """Course 1 (0.2 s, -2 deg), its link (0.1 s, -1 deg), course 2 (0.2 s, -2 deg)."""
    first = _move(kr210, read_trajectory_csv(TRAJ, kr210.axes).q[0], -2.0, 0.2)
    link = _move(kr210, first.q[-1], -1.0, 0.1)
    return Timeline((first, link, _move(kr210, link.q[-1], -2.0, 0.2)))


@pytest.fixture(autouse=True, scope="module")
def switch_often():
    """The drive, the sender, the robot and the recorder share one interpreter here: threads take the GIL in
    turn, by default every 5 ms, more than half a cycle; every 0.5 ms keeps each end's timing within a ms."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(before)


@pytest.fixture()
def channel() -> str:
    return f"fiberpost-sync-{uuid.uuid4().hex[:8]}"


class Recorder:
    """Every frame on the bus, with python-can's time stamp (time.time() at sending, on a virtual bus)."""

    def __init__(self, channel: str):
        self.frames: list[tuple[float, int, bytes]] = []
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.01)

    def _on(self, msg: can.Message) -> None:
        self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def times(self, can_id: int, data: bytes | None = None) -> list[float]:
        return [t for t, i, d in list(self.frames) if i == can_id and (data is None or d == data)]

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


class Robot:
    """A stand-in for the robot controller on the bus: once started it runs ``cycles`` interpolation cycles of
    ``period`` s, pulsing the sync trigger at the first, sending the running frame at every one. With
    ``needs_ready`` it starts once ready is on and stops (and stops sending running) when the drive's ready
    frame has been missing for more than one drive cycle (1.5, half a cycle of jitter allowed); ``stop_after``
    cycles stops it on its own (a robot stopped at the pendant)."""

    def __init__(self, channel: str, cycles: int, period: float = ROBOT_CYCLE, needs_ready: bool = False,
                 stop_after: int | None = None):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.cycles, self.period, self.needs_ready, self.stop_after = cycles, period, needs_ready, stop_after
        self.ready_at: float | None = None       # the last ready frame with its data (time.time())
        self.stopped_at: float | None = None
        self.last_running: float | None = None
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.01)
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _on(self, msg: can.Message) -> None:
        if msg.arbitration_id == READY.can_id and bytes(msg.data) == READY.data:
            self.ready_at = msg.timestamp

    def start(self) -> Robot:
        self.thread.start()
        return self

    def _send(self, frame: Trigger) -> None:
        self.bus.send(can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=False))

    def _run(self) -> None:
        end = time.time() + 1.0
        while self.needs_ready and self.ready_at is None and time.time() < end:   # the program waits for ready
            time.sleep(0.001)
        self._send(TRIGGER)
        due = time.perf_counter()
        for k in range(self.cycles):
            now = time.time()
            if self.needs_ready and (self.ready_at is None or now - self.ready_at > 1.5 * CYCLE):
                self.stopped_at = now
                return
            if k == self.stop_after:
                self.stopped_at = now
                return
            self._send(RUNNING)
            self.last_running = time.time()
            due += self.period
            time.sleep(max(0.0, due - time.perf_counter()))
        self.stopped_at = time.time()

    def close(self) -> None:
        self.thread.join(timeout=5)
        self.notifier.stop()
        self.bus.shutdown()


def _send(frames, settings, channel: str, **options) -> Future:
    return send_in_background(frames, settings, channel, TRIGGER, 5.0, **options)


def test_running_stopping_mid_course_quick_stops_the_drive_within_one_cycle(kr210, course, channel):
    settings = settings_for(kr210, cycle_ms=CYCLE * 1000)
    frames, targets = build_stream(course, settings)
    bus = Recorder(channel)
    try:
        with DriveEmulator(channel, settings.node_id) as drive:
            future = _send(frames, settings, channel, courses=stream_courses(course, settings), running=RUNNING)
            wait_for(lambda: drive.status == co.OPERATION_ENABLED)
            robot = Robot(channel, cycles=100, stop_after=20).start()      # stops 0.08 s into the 0.4 s course
            message = sender_error(future)
            robot.close()
            time.sleep(0.02)
            assert message.startswith(f"the robot's running frame {RUNNING} missing for "), message
            assert "stopped after cycle " in message and message.endswith("quick stop sent (controlword 0x0002)")
            assert drive.status == co.QUICK_STOP_ACTIVE and drive.controlwords[-1] == co.QUICK_STOP
            assert 10 < len(drive.positions) and drive.position not in (targets[0], targets[-1])   # mid-course
            quick_stop = [t for t, i, d in bus.frames if i == settings.rpdo_id
                          and co.parse_rpdo1(d)[0] == co.QUICK_STOP][0]
            # The running frame is due a cycle after the last one; it counts as missing half a cycle later
            # (jitter), and the check runs every cycle: the quick stop within one cycle of that.
            late = quick_stop - robot.last_running
            assert CYCLE < late <= (RUNNING_LOST_CYCLES + 1) * CYCLE + 0.002, late
    finally:
        bus.close()


def test_running_with_data_0_quick_stops_the_drive(kr210, course, channel):
    settings = settings_for(kr210, cycle_ms=CYCLE * 1000)
    frames, _ = build_stream(course, settings)
    with DriveEmulator(channel, settings.node_id) as drive:
        future = _send(frames, settings, channel, courses=stream_courses(course, settings), running=RUNNING)
        wait_for(lambda: drive.status == co.OPERATION_ENABLED)
        robot = Robot(channel, cycles=100).start()
        wait_for(lambda: len(drive.positions) > 15)
        with can.Bus(interface="virtual", channel=channel) as bus:
            bus.send(can.Message(arbitration_id=RUNNING.can_id, data=b"\x00", is_extended_id=False))
        message = sender_error(future)
        robot.close()
        assert message.startswith("the robot's running frame 1F1#01 came with data 0 (the robot stopped)"), message
        time.sleep(0.02)
        assert drive.status == co.QUICK_STOP_ACTIVE


LATE_STAND_IN = "the robot's running frame 1F1#01 missing for"
"""What the sender says when the robot stand-in's thread ran late on a loaded machine (it missed its cycle by
more than the watchdog's 1.5 cycles): not the fault a test plays, so that test plays it again (at most 3 times)."""


def test_a_drive_fault_stops_ready_within_one_cycle_and_the_robot_within_one_ipo_cycle(kr210, course, channel):
    for attempt in range(3):
        late = _drive_fault_stops_ready(kr210, course, f"{channel}-{attempt}")
        if not late:
            return
    pytest.fail("the robot stand-in ran late three times in a row: " + late)


def _drive_fault_stops_ready(kr210, course, channel: str) -> str:
    """The drive-fault scenario on its own bus; "" when it ran, the sender's message when the stand-in was late."""
    settings = settings_for(kr210, cycle_ms=CYCLE * 1000)
    frames, _ = build_stream(course, settings)
    bus = Recorder(channel)
    try:
        with DriveEmulator(channel, settings.node_id, emcy_cycles=15) as drive:   # early in the course
            future = _send(frames, settings, channel, courses=stream_courses(course, settings), running=RUNNING,
                           ready=READY)
            wait_for(lambda: drive.status == co.OPERATION_ENABLED)
            wait_for(lambda: bus.times(READY.can_id, READY.data))
            robot = Robot(channel, cycles=200, needs_ready=True).start()
            message = sender_error(future)
            robot.close()
            if message.startswith(LATE_STAND_IN):
                return message
            assert message.startswith("EMCY from node 1: code 0x8611"), message
            emcy = bus.times(co.EMCY + settings.node_id)[0]
            ready = bus.times(READY.can_id, READY.data)
            assert ready[-1] <= emcy + CYCLE + 0.002, (ready[-1] - emcy)          # no ready after the fault
            assert bus.times(READY.can_id, b"\x00")                               # and once off
            # The robot misses ready a cycle after the last one and stops within its 12 ms IPO cycle.
            assert robot.stopped_at is not None and robot.stopped_at - (ready[-1] + CYCLE) <= IPO, (
                robot.stopped_at - ready[-1])
            assert np.all(np.diff(ready[len(ready) // 2:]) < 2 * CYCLE)            # every cycle while enabled
    finally:
        bus.close()
    return ""


def test_a_two_course_stream_waits_for_the_trigger_before_each_course(kr210, two_courses, channel):
    settings = settings_for(kr210)
    frames, targets = build_stream(two_courses, settings)
    courses = stream_courses(two_courses, settings)
    assert [c.first for c in courses] == [0, 75] and [c.end for c in courses] == [75, 125]   # 0.3 s, then 0.2 s
    second = targets[courses[1].first]                     # course 2's start: the end of the link
    with DriveEmulator(channel, settings.node_id) as drive:
        future = _send(frames, settings, channel, courses=courses)
        wait_for(lambda: drive.status == co.OPERATION_ENABLED)
        with can.Bus(interface="virtual", channel=channel) as bus:
            bus.send(can.Message(arbitration_id=TRIGGER.can_id, data=TRIGGER.data, is_extended_id=False))
            bus.send(can.Message(arbitration_id=TRIGGER.can_id, data=TRIGGER.data, is_extended_id=False))
            # The frame repeated (sync still on) is the same pulse: it does not start course 2.
            wait_for(lambda: drive.position == second)
            reached = len(drive.positions)
            time.sleep(0.3)                                  # 75 cycles: course 2 would be over by now
            assert not future.done()
            held = drive.positions[reached:]
            assert len(held) > 25 and set(held) == {second}  # nothing of course 2 sent
            bus.send(can.Message(arbitration_id=TRIGGER.can_id, data=b"\x00", is_extended_id=False))   # sync off
            bus.send(can.Message(arbitration_id=TRIGGER.can_id, data=TRIGGER.data, is_extended_id=False))
            result = future.result(timeout=10)
    assert result.position == targets[-1] == drive.position
    after = np.array(drive.positions)
    after = after[np.flatnonzero(after == second)[-1] + 1:]
    np.testing.assert_array_equal(after[:49], targets[courses[1].first + 1:courses[1].first + 50])


def test_the_drift_budget_is_the_clocks_drift_and_the_latency_at_the_surface_speed(kr210, cell_copy):
    from fiberpost.cellload import load_cell

    course = read_trajectory_csv(TRAJ, kr210.axes)
    budget = drift_budget(kr210, [("the course", course)]).record()
    speed = budget["per_course"][0]["surface_speed_mm_s"]
    assert speed == pytest.approx(368.7, abs=0.1)
    assert budget["drift_mm"] == pytest.approx(course.duration * 100e-6 * speed, rel=1e-4)      # 0.121 mm
    assert budget["latency_mm"] == pytest.approx(0.002 * speed, rel=1e-4)                       # 0.737 mm
    assert budget["total_mm"] == pytest.approx(budget["drift_mm"] + budget["latency_mm"], abs=1e-6)
    assert (budget["clock_ppm"], budget["trigger_latency_ms"], budget["limit_mm"]) == (100, 2, 0.5)
    better = load_cell(cell_copy("kr210-mandrel", {"max_tcp_deviation_mm = 0.5":
                                                   "max_tcp_deviation_mm = 0.5\nclock_ppm = 10\n"
                                                   "trigger_latency_ms = 0.5"}))
    assert drift_budget(better, [("the course", course)]).problems() == []


def test_a_course_beyond_the_drift_budget_is_refused_with_both_figures(cell_copy, tmp_path):
    cell = cell_copy("kr210-mandrel", {'drive = "controller"': 'drive = "canopen"'})
    run = fiberpost("can", str(TRAJ), "--cell", str(cell), "-o", str(tmp_path / "s.log"), cwd=tmp_path)
    assert run.returncode == 1 and not (tmp_path / "s.log").exists()
    assert run.stderr == (
        "error: the drift budget refuses the stream, nothing written or sent: the course: the clocks' drift over "
        "its 3.282 s (100 ppm, 0.3282 ms) moves the TCP by 0.1210 mm and the trigger latency (2 ms) by 0.7374 mm "
        "at the positioner's surface speed 368.7 mm/s: 0.8584 mm, more than [drive] max_tcp_deviation_mm = 0.5; "
        "shorten the course, resync per course (a ply's stream waits for the trigger before every course), or "
        "lower [drive] clock_ppm (a better clock, or a clock synchronized with the robot's) or "
        "trigger_latency_ms\n")


def test_interlock_frames_need_identifiers_of_their_own(kr210, course):
    settings = settings_for(kr210)
    frames, _ = build_stream(course, settings)
    with pytest.raises(FiberpostError, match=r"^the start trigger 1F0#01 and the ready frame 1F0#02 share the "
                                             r"identifier 0x1F0; each needs one of its own$"):
        send_to_drive(frames, settings, "virtual", "unused", TRIGGER, ready=Trigger(0x1F0, b"\x02"))
    with pytest.raises(FiberpostError, match=r"^running frame 181#01: 0x181 is the drive's TPDO1 \(node 1\)"):
        send_to_drive(frames, settings, "virtual", "unused", TRIGGER, running=Trigger(0x181, b"\x01"))
