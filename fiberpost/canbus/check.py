"""The check of a CSP command stream against the cell: framing, sequence, timing, positions and their rates."""

from __future__ import annotations

import numpy as np

from ..trajectory import Trajectory
from . import cia402 as co
from .stream import NAMES, Frame, StreamSettings, configuration, setpoints

_MAX_LISTED = 5


def stream_axis(cell, frames: list[Frame], source: object = "the stream") -> str:
    """The axis whose drive a stream addresses: the drive whose node id its first frame (NMT pre-operational
    for node n) names; FiberpostError when none of the cell's drives has that node id."""
    from ..drives import node_number
    from ..errors import FiberpostError

    first = frames[0] if frames else None
    if first is None or first.can_id != co.NMT or len(first.data) != 2:
        raise FiberpostError(f"{source}: the stream does not start with an NMT frame naming its node; give --axis "
                             f"({', '.join(d.axis for d in cell.drives)})")
    node = first.data[1]
    for drive in cell.drives:
        if node_number(drive.get("node_id")) == node:
            return drive.axis
    raise FiberpostError(f"{source}: the stream addresses node {node}, the node of none of the cell's drives ("
                         + ", ".join(f"{d.axis} {d.get('node_id')!r}" for d in cell.drives) + "); give --axis")


def check_stream(frames: list[Frame], settings: StreamSettings, traj: Trajectory | None = None) -> list[str]:
    """Every problem found (empty when the stream is right); cycles are numbered from the first SYNC."""
    problems: list[str] = []
    n = settings.node_id
    expected_dlc = {co.NMT: 2, co.SYNC: 0, settings.sdo_id: 8, settings.rpdo_id: 6}
    for k, f in enumerate(frames):
        if f.can_id not in expected_dlc:
            problems.append(f"frame {k} at {f.t:.6f} s: identifier 0x{f.can_id:X} is not one of the stream's "
                            f"(NMT 0x000, SYNC 0x080, SDO 0x{settings.sdo_id:X}, RPDO1 0x{settings.rpdo_id:X})")
        elif len(f.data) != expected_dlc[f.can_id]:
            problems.append(f"frame {k} at {f.t:.6f} s: 0x{f.can_id:X} has DLC {len(f.data)}, "
                            f"expected {expected_dlc[f.can_id]}")
        if len(problems) > _MAX_LISTED:
            return problems + ["... (stopped listing framing problems)"]
    if problems:
        return problems

    ids = np.array([f.can_id for f in frames])
    times = np.array([f.t for f in frames])
    if np.any(np.diff(times) < 0):
        k = int(np.flatnonzero(np.diff(times) < 0)[0])
        problems.append(f"frame {k + 1}: time goes back from {times[k]:.6f} to {times[k + 1]:.6f} s")
    nmt = [k for k, f in enumerate(frames) if f.can_id == co.NMT]
    first_sync = int(np.argmax(ids == co.SYNC)) if np.any(ids == co.SYNC) else len(frames)
    if not nmt or frames[0].data != bytes([co.NMT_PRE_OPERATIONAL, n]):
        problems.append("the stream must start with NMT pre-operational for node %d" % n)
    starts = [k for k in nmt if frames[k].data == bytes([co.NMT_START, n])]
    sdos = np.flatnonzero(ids == settings.sdo_id)
    if len(starts) != 1 or not (sdos.size and sdos.max() < starts[0] < first_sync):
        problems.append("NMT start must come once, after the SDO configuration and before the first SYNC")
    # The configuration as the drive holds it after the downloads (the last one of each object wins),
    # against the one the cell asks for (stream.configuration), object by object.
    wanted = {(index, sub): (value, signed) for index, sub, value, _, signed in configuration(settings)}
    config = {}
    for k in sdos:
        try:
            index, sub, data = co.parse_sdo_download(frames[k].data)
        except ValueError:
            problems.append(f"frame {k}: SDO request is not an expedited download")
            continue
        if (index, sub) not in wanted:
            problems.append(f"frame {k}: SDO download to 0x{index:04X}.{sub}, an object the stream does not "
                            "configure")
            continue
        config[(index, sub)] = int.from_bytes(data, "little", signed=wanted[(index, sub)][1])
    for (index, sub), (want, _) in wanted.items():
        found = config.get((index, sub))
        if found != want:
            identifier = (index, sub) == (co.RPDO1_COMMUNICATION, 1) or (index == co.RPDO1_MAPPING and sub >= 1)
            shown = (lambda v: f"0x{v:X}") if identifier else str      # COB-IDs and mapping entries in hex
            problems.append(f"configuration: 0x{index:04X}.{sub} {NAMES[index]} is "
                            f"{'missing' if found is None else shown(found)}, expected {shown(want)}")

    sync = np.flatnonzero(ids == co.SYNC)
    rpdo = np.flatnonzero(ids == settings.rpdo_id)
    if sync.size < 2:
        return problems + ["fewer than 2 SYNC frames"]
    period = np.diff(times[sync])
    off = np.flatnonzero(np.abs(period - settings.cycle) > 1e-6)
    if off.size:
        problems.append(f"SYNC period not constant: cycle {int(off[0]) + 1} is {period[off[0]] * 1000:.3f} ms "
                        f"(expected {settings.cycle * 1000:g}; {off.size} cycles off)")
    owner = np.searchsorted(sync, rpdo) - 1          # the SYNC each RPDO follows
    per_sync = np.bincount(owner[owner >= 0], minlength=sync.size)
    wrong = np.flatnonzero(per_sync != 1)
    if np.any(owner < 0) or wrong.size:
        where = "before the first SYNC" if np.any(owner < 0) else f"cycle {int(wrong[0])} has {per_sync[wrong[0]]}"
        problems.append(f"exactly one RPDO must follow every SYNC ({where})")
        return problems

    words, targets = zip(*(co.parse_rpdo1(frames[k].data) for k in rpdo))
    words, targets = np.array(words), np.array(targets, dtype=np.int64)
    order = [w for i, w in enumerate(words) if i == 0 or w != words[i - 1]]
    if order != [co.SHUTDOWN, co.SWITCH_ON, co.ENABLE_OPERATION, co.SWITCH_ON, co.SHUTDOWN]:
        problems.append("controlword sequence must be 0x06, 0x07, 0x0F (the course), 0x07, 0x06; found "
                        + ", ".join(f"0x{w:02X}" for w in order))
    problems += _limits(targets, settings)
    if traj is not None:
        problems += _against_trajectory(words, targets, settings, traj)
    return problems


def _limits(targets: np.ndarray, s: StreamSettings) -> list[str]:
    out = []
    outside = np.flatnonzero((targets < s.min_position) | (targets > s.max_position))
    if outside.size:
        k = int(outside[0])
        out.append(f"cycle {k}: set point {targets[k]} increments is outside the software limits "
                   f"[{s.min_position}, {s.max_position}] ({outside.size} cycles)")
    velocity = np.abs(np.diff(targets)) / s.cycle
    allowed_v = s.max_velocity + 1.0 / s.cycle                   # one increment of quantization per cycle
    fast = np.flatnonzero(velocity > allowed_v)
    if fast.size:
        k = int(fast[np.argmax(velocity[fast])])
        out.append(f"cycle {k + 1}: set point velocity {velocity[k]:.0f} increments/s is above the limit "
                   f"{s.max_velocity} (+1 increment per cycle) ({fast.size} cycles)")
    acceleration = np.abs(np.diff(targets, 2)) / s.cycle**2
    allowed_a = s.max_acceleration + 2.0 / s.cycle**2
    hard = np.flatnonzero(acceleration > allowed_a)
    if hard.size:
        k = int(hard[np.argmax(acceleration[hard])])
        out.append(f"cycle {k + 1}: set point acceleration {acceleration[k]:.0f} increments/s^2 is above the "
                   f"limit {s.max_acceleration} (+2 increments per cycle^2) ({hard.size} cycles)")
    return out


def _against_trajectory(words: np.ndarray, targets: np.ndarray, s: StreamSettings, traj: Trajectory) -> list[str]:
    """The first set point is the trajectory's start; the enabled cycles carry the trajectory, each the
    set point for the next SYNC, within one increment."""
    _, expected = setpoints(traj, s)
    out = []
    if targets[0] != expected[0]:
        out.append(f"the first set point {targets[0]} is not the trajectory's start {expected[0]} increments")
    sent = targets[words == co.ENABLE_OPERATION]
    waiting = len(sent) - len(expected)          # enabled cycles at the start position before the course
    if waiting < 0:
        return out + [f"the stream has {len(sent)} enabled cycles; the trajectory needs {len(expected)}"]
    want = np.concatenate([np.full(waiting, expected[0]), expected[1:], expected[-1:]])
    diff = np.abs(sent - want)
    bad = np.flatnonzero(diff > 1)
    if bad.size:
        k = int(bad[0])
        out.append(f"enabled cycle {k}: set point {sent[k]} differs from the trajectory's {want[k]} by "
                   f"{diff[k]} increments (more than one; {bad.size} cycles)")
    return out
