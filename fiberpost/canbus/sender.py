"""``can --send``: the stream played to the positioner drive through python-canopen, every step confirmed.

Sequence (node n, EDS ``positioner.eds``): NMT pre-operational; SDO downloads,
each confirmed by the drive: 0x1017 producer heartbeat time (100 ms), then
every object of ``stream.configuration``; TPDO1's mapping read back (it must
carry 0x6041 statusword and 0x6064 position actual); NMT start, confirmed by
the heartbeat; then every cycle a SYNC and RPDO1 (controlword, target
position), the controlword 0x06, 0x07, 0x0F each held until TPDO1's statusword
shows ready to switch on 0x21, switched on 0x23, operation enabled 0x27
(mask 0x6F); the first set point held until the start trigger frame (one
seen from NMT start on counts, earlier ones do not); then the
stream file's own cycles (course, settling, 0x07, 0x06), set point for set
point, waiting again for the trigger before every later course of the stream
(``stream_courses``: one trigger per course, so that the clocks' drift does not
add up over a ply; a trigger that comes early is kept for the next wait; a
trigger is the frame's rising edge: the frame repeated, without another frame
on its identifier between, counts once).

Operational interlocks with the robot (not safety functions: E-stop and drive
faults belong in the cell's safety circuit, STO/SS1 on both): with a
``running`` frame, the robot's running output must arrive at least every
cycle while it runs a course (from each trigger to the course's, and its
link's, end, but its last ``RUNNING_END_CYCLES``); missing for more than
``RUNNING_LOST_CYCLES`` cycles, or with data 0, the drive gets its quick
stop. With a ``ready`` frame, the sender sends it every cycle while the drive
is operation enabled and following, and once with zero data when anything
stops the stream (the robot's positioner_ready input).

Watched throughout: the heartbeat (lost for 3 periods), EMCY (0x80 + n), the
statusword's fault bit and, in the course, its following error bit 13 and
operation enabled. Any stop before the end (those, an SDO abort or timeout, a
missing trigger, SIGINT or SIGTERM) sends a quick stop, controlword 0x0002 on
RPDO1 with a SYNC and by SDO, and raises one FiberpostError saying what
stopped it and where (cycle, time into the course, last set point of E1).
"""

from __future__ import annotations

import re
import signal
import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from ..errors import FiberpostError
from . import cia402 as co
from .emulator import eds_path
from .stream import (NAMES, SETTLE_S, STATE_CYCLES, Frame, StreamCourse, StreamSettings, check_trigger_id,
                     configuration)

HEARTBEAT_MS = 100
"""The drive's heartbeat producer time (0x1017) the sender sets."""
HEARTBEAT_LOST = 3
"""Heartbeat periods without one before the stream stops."""
STATE_TIMEOUT_S = 1.0
"""How long each power state (and NMT start) may take to show."""
TPDO_LOST_S = 0.1
"""How long without a TPDO1 (statusword) before the stream stops (25 cycles at 4 ms)."""
RUNNING_LOST_CYCLES = 1.5
"""Cycles without the robot's running frame before the quick stop: one frame missed, half a cycle of jitter
allowed; checked every cycle, so the quick stop goes out within one cycle of the missed frame."""
RUNNING_END_CYCLES = 2
"""The last cycles of a course (and its link) in which running is not watched: the robot, started by the
trigger up to its latency and a cycle before the sender, ends its course that much earlier."""

_ENABLING = [co.SHUTDOWN, co.SWITCH_ON, co.ENABLE_OPERATION]
_WANTED = {co.SHUTDOWN: co.READY_TO_SWITCH_ON, co.SWITCH_ON: co.SWITCHED_ON, co.ENABLE_OPERATION: co.OPERATION_ENABLED}
_OBJECT_NAMES = {**NAMES, co.PRODUCER_HEARTBEAT_TIME: "producer heartbeat time", co.CONTROLWORD: "controlword"}
_OPERATIONAL = 5                                # the NMT state a heartbeat reports
_TRIGGER = re.compile(r"([0-9A-Fa-f]{3})#((?:[0-9A-Fa-f]{2}\.?){0,8})")


@dataclass(frozen=True)
class Trigger:
    """The frame that starts the course: an 11-bit identifier and its data, exactly."""

    can_id: int
    data: bytes

    def __str__(self) -> str:
        return f"{self.can_id:03X}#{self.data.hex().upper()}"


def parse_trigger(text: object, source: str = "--trigger") -> Trigger:
    """``CANID#HEXDATA`` in candump's syntax (``1F0#01``; dots between bytes allowed), 11-bit identifier."""
    match = _TRIGGER.fullmatch(text) if isinstance(text, str) else None
    if match is None or match.group(2).endswith("."):
        raise FiberpostError(f"{source} {text!r} is not a CAN frame CANID#HEXDATA (candump syntax: an 11-bit "
                             "identifier in 3 hex digits, 0 to 8 data bytes in hex), for example 1F0#01")
    can_id = int(match.group(1), 16)
    if can_id > 0x7FF:
        raise FiberpostError(f"{source} {text!r}: 0x{can_id:03X} is not an 11-bit identifier (up to 0x7FF)")
    return Trigger(can_id, bytes.fromhex(match.group(2).replace(".", "")))


@dataclass(frozen=True)
class SendResult:
    """What the drive reported at the end: statusword, position actual (increments), cycles sent."""

    statusword: int
    position: int
    cycles: int


class _Stop(Exception):
    """Why the stream stops (the error's first part)."""


def send_to_drive(frames: list[Frame], settings: StreamSettings, interface: str, channel: str, trigger: Trigger,
                  trigger_timeout: float = 60.0, report: Callable[[str], None] | None = None,
                  courses: Sequence[StreamCourse] | None = None, running: Trigger | None = None,
                  ready: Trigger | None = None) -> SendResult:
    """Play ``build_stream``'s ``frames`` to the drive on the python-can bus ``interface:channel`` in real time,
    as the module docstring says; ``report`` gets a line when the drive waits for a trigger. ``courses``
    (``stream_courses`` of the stream's trajectory; default one course, the whole stream): where to wait for
    the trigger and while the robot runs; ``running`` and ``ready``: the interlock frames (None: not used).

    Raises FiberpostError, after a quick stop, when anything stops the stream before its end.
    """
    check_frames(settings, trigger, running, ready)
    words, targets = _cycles(frames, settings)
    if courses is None:
        enabled = sum(w == co.ENABLE_OPERATION for w in words)
        courses = (StreamCourse(0, max(1, enabled - int(round(SETTLE_S / settings.cycle)))),)
    link = _Link(settings, trigger, tuple(courses), running, ready)
    link.open(interface, channel)
    previous = {}
    if threading.current_thread() is threading.main_thread():
        # SIGINT and SIGTERM only note the cause: the stream stops at the next cycle, where it holds no lock.
        # (An exception raised by the signal inside python-can's or canopen's send could leave a lock held,
        # and the quick stop's own send then waited for it for ever.)
        for signum in _SIGNALS:
            previous[signum] = signal.signal(signum, link.on_signal)
    try:
        return link.run(words, targets, trigger_timeout, report or (lambda line: None))
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        link.close()


_SIGNALS = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}


def check_trigger(trigger: Trigger, s: StreamSettings, source: str = "start trigger") -> None:
    """The start trigger's identifier distinct from every one the stream and the drive use
    (:func:`fiberpost.canbus.stream.check_trigger_id`)."""
    check_trigger_id(trigger.can_id, s, f"{source} {trigger}")


def check_frames(s: StreamSettings, trigger: Trigger, running: Trigger | None = None,
                 ready: Trigger | None = None) -> None:
    """The trigger, running and ready frames each on an identifier of its own: none the stream or the drive
    uses, and no two the same."""
    given = [(what, f) for what, f in (("start trigger", trigger), ("running frame", running),
                                        ("ready frame", ready)) if f is not None]
    for what, frame in given:
        check_trigger(frame, s, what)
    for k, (what, frame) in enumerate(given):
        for other, second in given[k + 1:]:
            if frame.can_id == second.can_id:
                raise FiberpostError(f"the {what} {frame} and the {other} {second} share the identifier "
                                     f"0x{frame.can_id:03X}; each needs one of its own")


def _cycles(frames: list[Frame], s: StreamSettings) -> tuple[list[int], list[int]]:
    """The controlword and set point of every cycle after the stream's 0x06, 0x07, 0x0F enabling cycles
    (those the sender replaces with its statusword handshake), as the file has them."""
    cycles = [co.parse_rpdo1(f.data) for f in frames if f.can_id == s.rpdo_id]
    enabling = [w for w in _ENABLING for _ in range(STATE_CYCLES)]
    if [w for w, _ in cycles[:len(enabling)]] != enabling or len(cycles) <= len(enabling):
        raise FiberpostError("the frames are not a stream of build_stream (no enabling cycles 0x06, 0x07, 0x0F)")
    words, targets = zip(*cycles[len(enabling):])
    return list(words), [cycles[0][1], *targets]


class _Link:
    """The network, the drive's RemoteNode and what it last reported (set in the notifier thread)."""

    def __init__(self, settings: StreamSettings, trigger: Trigger, courses: tuple[StreamCourse, ...],
                 running: Trigger | None, ready: Trigger | None):
        self.s = settings
        self.trigger = trigger
        self.courses = courses
        self.running = running
        self.ready = ready
        self.running_at: float | None = None    # the last running frame (perf_counter), from the notifier thread
        self.running_off = False                # the last running frame had data 0
        self.watch_from: float | None = None    # running watched since (None: not watched)
        self.course = 0                         # the course the stream is in (0-based)
        self.enabled = False                    # ready may be sent
        self.network = None
        self.node = None
        self.heartbeat_at: float | None = None
        self.nmt_state: int | None = None
        self.statusword: int | None = None
        self.position: int | None = None
        self.tpdo_at = 0.0
        self.alarm: str | None = None           # an EMCY, from the notifier thread
        self.triggers = 0                       # triggers seen since NMT start, from the notifier thread
        self.used = 0                           # of them, those that started a course
        self.signalled: str | None = None       # SIGINT or SIGTERM came: the cause, raised at the next cycle
        self._trigger_last: bytes | None = None  # the last frame on the trigger's identifier since NMT start
        self.armed = False
        self.started = False                    # NMT start sent: PDOs count
        self.phase = "configuring the drive"
        self.course_cycle = 0
        self.course_cycles = 0
        self.target = 0
        self._next = 0.0                        # the next cycle's time (perf_counter)

    def open(self, interface: str, channel: str) -> None:
        import can
        import canopen

        network = canopen.Network()
        network.NOTIFIER_CYCLE = 0.05
        try:
            network.connect(interface=interface, channel=channel)
        except (can.CanError, ValueError, ImportError, OSError) as exc:
            raise FiberpostError(f"cannot open CAN bus {interface}:{channel}: {exc}") from None
        self.network = network
        node = canopen.RemoteNode(self.s.node_id, eds_path())
        network.add_node(node)
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)
        network.subscribe(self.trigger.can_id, self._on_trigger)
        if self.running is not None:
            network.subscribe(self.running.can_id, self._on_running)
        self.node = node

    def close(self) -> None:
        if self.network is not None:
            self.network.disconnect()

    def _on_heartbeat(self, state: int) -> None:
        self.nmt_state, self.heartbeat_at = state, time.perf_counter()

    def _on_emcy(self, emcy) -> None:
        if emcy.code & 0xFF00:                  # 0x00xx is an error reset
            self.alarm = (f"EMCY from node {self.s.node_id}: code 0x{emcy.code:04X} "
                          f"({emcy.get_desc() or 'unknown'}), error register 0x{emcy.register:02X}")

    def _on_trigger(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not self.armed:
            return
        data = bytes(data)
        if data == self.trigger.data and self._trigger_last != data:       # a rising edge: a new pulse
            self.triggers += 1
        self._trigger_last = data

    def _on_running(self, can_id: int, data: bytes, timestamp: float) -> None:
        data = bytes(data)
        if data == self.running.data:
            self.running_at = time.perf_counter()
        elif not any(data):                     # kept until the next course's trigger
            self.running_off = True

    def _on_tpdo(self, pdo_map) -> None:
        for var in pdo_map:
            if var.index == co.STATUSWORD:
                self.statusword = var.raw
            elif var.index == co.POSITION_ACTUAL:
                self.position = var.raw
        self.tpdo_at = time.perf_counter()

    def run(self, words: list[int], targets: list[int], trigger_timeout: float,
            report: Callable[[str], None]) -> SendResult:
        self.target = targets[0]
        self.course_cycles = len(words)
        try:
            self._configure()
            self._start()
            self.phase = "enabling the drive"
            for word in _ENABLING:
                self._enable(word)
            self.enabled = True
            firsts = {c.first: j for j, c in enumerate(self.courses)}
            for k, (word, target) in enumerate(zip(words, targets[1:])):
                if k in firsts:
                    self._await_trigger(firsts[k], trigger_timeout, report)
                course = self.courses[self.course]
                if k == max(course.first, course.end - RUNNING_END_CYCLES):
                    self.watch_from = None           # the robot's course (and link) is over: running not watched
                self._cycle(word, target, in_course=word == co.ENABLE_OPERATION)
                self.course_cycle, self.target = k + 1, target
            self._wait_cycle()
            self.enabled = False
            self._send_ready(False)
            return SendResult(self.statusword, self.position, len(words))
        except KeyboardInterrupt:
            raise FiberpostError(self._stopped("interrupted (SIGINT)")) from None
        except _Stop as stop:
            raise FiberpostError(self._stopped(str(stop))) from None

    def _await_trigger(self, j: int, timeout: float, report: Callable[[str], None]) -> None:
        """Hold the set point, operation enabled, until a trigger not yet used (course ``j``'s)."""
        self.course, self.watch_from = j, None
        self.phase = "waiting for the start trigger" if j == 0 else f"waiting for the trigger of course {j + 1}"
        which = "the start trigger" if j == 0 else f"the trigger of course {j + 1} of {len(self.courses)}"
        report(f"node {self.s.node_id} operation enabled at {self.s.position_text(self.target)}; waiting "
               f"for {which} {self.trigger} (up to {timeout:g} s)")
        self._hold(co.ENABLE_OPERATION, lambda: self.triggers > self.used, timeout,
                   lambda: f"no {'start ' if j == 0 else ''}trigger {self.trigger} on the bus within {timeout:g} s"
                           + ("" if j == 0 else f" for course {j + 1} of {len(self.courses)}"))
        self.used += 1
        self.phase = "course"
        if self.running is not None:
            self.watch_from, self.running_off = time.perf_counter(), False

    def _state(self) -> int | None:
        return None if self.statusword is None else self.statusword & co.STATUS_MASK

    # -- the steps -------------------------------------------------------------------------------------------

    def _download(self, index: int, subindex: int, value: int, size: int, signed: bool) -> None:
        from canopen.sdo import SdoAbortedError, SdoCommunicationError

        what = f"SDO download of 0x{index:04X}.{subindex} {_OBJECT_NAMES[index]} = {value}"
        try:
            self.node.sdo.download(index, subindex, co.encode(value, size, signed))
        except SdoAbortedError as exc:
            text = SdoAbortedError.CODES.get(exc.code, "an abort code CiA 301 does not list")
            raise _Stop(f"node {self.s.node_id} aborted the {what}: abort code 0x{exc.code:08X}, {text}") from None
        except SdoCommunicationError:
            raise _Stop(f"node {self.s.node_id} did not answer the {what} (no SDO response within "
                        f"{self.node.sdo.RESPONSE_TIMEOUT:g} s)") from None

    def _configure(self) -> None:
        from canopen.sdo.exceptions import SdoError

        n = self.s.node_id
        self.node.nmt.send_command(co.NMT_PRE_OPERATIONAL)
        self._download(co.PRODUCER_HEARTBEAT_TIME, 0, HEARTBEAT_MS, 2, False)
        self._wait(lambda: self.heartbeat_at is not None, HEARTBEAT_LOST * HEARTBEAT_MS / 1000,
                   f"no heartbeat from node {n} within {HEARTBEAT_LOST} periods of {HEARTBEAT_MS} ms after setting "
                   "0x1017.0 producer heartbeat time")
        for index, subindex, value, size, signed in configuration(self.s):
            self._download(index, subindex, value, size, signed)
        tpdo = self.node.tpdo[1]
        try:
            tpdo.read()
        except SdoError as exc:
            raise _Stop(f"node {n}: reading TPDO1's configuration (0x1800, 0x1A00) failed: {exc}") from None
        mapped = {var.index for var in tpdo}
        if not tpdo.enabled or not {co.STATUSWORD, co.POSITION_ACTUAL} <= mapped:
            raise _Stop(f"node {n}: TPDO1 (0x1800, 0x1A00) must be enabled and carry 0x6041 statusword and 0x6064 "
                        f"position actual; it maps {', '.join(f'0x{i:04X}' for i in sorted(mapped)) or 'nothing'}"
                        f"{'' if tpdo.enabled else ' and is disabled'}")
        tpdo.add_callback(self._on_tpdo)

    def _start(self) -> None:
        self.node.nmt.send_command(co.NMT_START)
        self.started = True
        self.armed = True                       # a trigger from now on starts the course once the drive is enabled
        self._wait(lambda: self.nmt_state == _OPERATIONAL, STATE_TIMEOUT_S,
                   f"node {self.s.node_id}'s heartbeat did not show NMT operational within {STATE_TIMEOUT_S:g} s of "
                   "NMT start")
        self._next = time.perf_counter()

    def _enable(self, word: int) -> None:
        """Controlword ``word`` every cycle until the statusword shows the state it leads to."""
        wanted = _WANTED[word]
        self._hold(word, lambda: self._state() == wanted, STATE_TIMEOUT_S,
                   lambda: f"node {self.s.node_id} did not reach {co.STATE_NAMES[wanted]} (statusword 0x{wanted:04X} "
                           f"under mask 0x{co.STATUS_MASK:04X}) within {STATE_TIMEOUT_S:g} s of controlword "
                           f"0x{word:02X}; statusword "
                           f"{'none' if self.statusword is None else f'0x{self.statusword:04X}'}")

    def on_signal(self, signum: int, frame) -> None:
        """A signal handler: the cause noted, the stop made at the next cycle or wait (:meth:`_signalled`)."""
        self.signalled = _SIGNALS.get(signum, f"signal {signum}")

    def _signalled(self) -> None:
        if self.signalled is not None:
            raise _Stop(self.signalled)

    def _wait(self, done: Callable[[], bool], timeout: float, failure: str) -> None:
        end = time.perf_counter() + timeout
        while not done():
            self._signalled()
            if time.perf_counter() > end:
                raise _Stop(failure)
            time.sleep(0.001)

    def _hold(self, word: int, done: Callable[[], bool], timeout: float, failure: Callable[[], str]) -> None:
        """Cycles of ``word`` at the first set point until ``done``; ``failure()`` says why not, at the timeout."""
        end = time.perf_counter() + timeout
        while True:
            self._cycle(word, self.target, in_course=False)
            if done():
                return
            if time.perf_counter() > end:
                raise _Stop(failure())

    def _wait_cycle(self) -> None:
        """Until the next cycle's time, checking the drive; a cycle late by more than one is not caught up."""
        now = time.perf_counter()
        if now < self._next:
            time.sleep(self._next - now)
        elif now > self._next + self.s.cycle:
            self._next = now
        self._next += self.s.cycle
        self._signalled()
        self._check()

    def _cycle(self, word: int, target: int, in_course: bool) -> None:
        self._wait_cycle()
        if in_course:
            self._check_course()
        self.network.send_message(co.SYNC, b"")
        self.network.send_message(self.s.rpdo_id, co.rpdo1(word, int(target)))
        if self.enabled and self._state() == co.OPERATION_ENABLED:
            self._send_ready(True)

    def _send_ready(self, on: bool) -> None:
        """The ready frame (its data, or zeros when ``on`` is False), when the stream has one."""
        if self.ready is not None:
            self.network.send_message(self.ready.can_id, self.ready.data if on else bytes(len(self.ready.data)))

    def _check(self) -> None:
        n, now = self.s.node_id, time.perf_counter()
        if self.alarm is not None:
            raise _Stop(self.alarm)
        if now - self.heartbeat_at > HEARTBEAT_LOST * HEARTBEAT_MS / 1000:
            raise _Stop(f"heartbeat of node {n} lost: none for {now - self.heartbeat_at:.2f} s (produced every "
                        f"{HEARTBEAT_MS} ms)")
        if self.nmt_state != _OPERATIONAL:
            raise _Stop(f"node {n} left NMT operational (its heartbeat reports state {self.nmt_state})")
        if self.statusword is not None and self.statusword & co.FAULT:
            raise _Stop(f"node {n} reports a fault (statusword 0x{self.statusword:04X}, bit 3)")
        if self.statusword is not None and now - self.tpdo_at > TPDO_LOST_S:
            raise _Stop(f"no TPDO1 (statusword) from node {n} for {now - self.tpdo_at:.3f} s")

    def _check_course(self) -> None:
        n, word = self.s.node_id, self.statusword
        if self.watch_from is not None:
            if self.running_off:
                raise _Stop(f"the robot's running frame {self.running} came with data 0 (the robot stopped)")
            gap = time.perf_counter() - max(self.running_at or 0.0, self.watch_from)
            if gap > RUNNING_LOST_CYCLES * self.s.cycle:
                raise _Stop(f"the robot's running frame {self.running} missing for {gap * 1000:.1f} ms (more than "
                            f"{RUNNING_LOST_CYCLES:g} cycles of {self.s.cycle * 1000:g} ms)")
        if word is not None and word & co.FOLLOWING_ERROR:
            raise _Stop(f"node {n} reports a following error (statusword 0x{word:04X}, bit 13; window "
                        f"{self.s.following_window} increments)")
        if self._state() != co.OPERATION_ENABLED:
            raise _Stop(f"node {n} left operation enabled (statusword 0x{word or 0:04X})")

    # -- stopping --------------------------------------------------------------------------------------------

    def _stopped(self, cause: str) -> str:
        """The error: the cause, where the stream stopped, and the quick stop."""
        if self.phase == "course":
            k = self.course_cycle
            first = self.courses[self.course].first
            which = "" if len(self.courses) == 1 else f"in course {self.course + 1} of {len(self.courses)}, "
            where = (f"stopped {which}after cycle {k} of {self.course_cycles} from the start trigger, "
                     f"{(k - first) * self.s.cycle:.3f} s into the course, last set point "
                     f"{self.s.position_text(self.target)}")
        elif self.course > 0:
            where = (f"stopped while {self.phase}, after course {self.course} (set point "
                     f"{self.s.position_text(self.target)})")
        else:
            where = (f"stopped while {self.phase}, before the course (set point {self.s.position_text(self.target)}, "
                     "the start)")
        return f"{cause}; {where}; {self._quick_stop()}"

    def _quick_stop(self) -> str:
        """Controlword 0x0002: on RPDO1 with a SYNC to apply it once PDOs run, and by SDO, confirmed."""
        import can
        from canopen.sdo.exceptions import SdoError

        try:
            if self.enabled:
                self.enabled = False
                self._send_ready(False)
            if self.started:
                self.network.send_message(self.s.rpdo_id, co.rpdo1(co.QUICK_STOP, int(self.target)))
                self.network.send_message(co.SYNC, b"")
            self.node.sdo.download(co.CONTROLWORD, 0, struct.pack("<H", co.QUICK_STOP))
        except SdoError as exc:
            sent = "sent on RPDO1, " if self.started else ""
            return f"quick stop (controlword 0x0002) {sent}not confirmed by SDO: {exc}"
        except (can.CanError, OSError) as exc:
            return f"quick stop (controlword 0x0002) could not be sent: {exc}"
        return "quick stop sent (controlword 0x0002)"
