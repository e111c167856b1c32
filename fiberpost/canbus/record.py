"""The streams `run` and `ply` write, one per drive streamed, each checked, and summary.json's record of them."""

from __future__ import annotations

from ..cell import Cell
from ..drives import Drive, drives_record, stream_file
from ..errors import FiberpostError
from ..trajectory import Trajectory
from .stream import Frame


def streamed_drives(cell: Cell, can: bool = False) -> list[Drive]:
    """The drives whose streams are written: every axis on its own drive (:meth:`Cell.on_canopen`), and with
    ``can`` every axis with a drive table, in the cell's order."""
    return [d for d in cell.drives if can or cell.on_canopen(d.axis)]


def drive_stream(cell: Cell, traj: Trajectory, axis: str, courses: list[tuple[str, Trajectory]],
                 what: str, warn=None) -> tuple[list[Frame], dict]:
    """``axis``'s CAN stream along ``traj`` (a course's trajectory, or a ply's timeline waiting for each course's
    trigger), checked against its own drive's settings (:func:`~fiberpost.canbus.check.check_stream`), and
    summary.json's record of it but its file: frames, node, cycle, trigger waits, drift budget and quick stop
    slip over ``courses`` (name, trajectory), each started on its own trigger.

    The drift budget refuses (FiberpostError naming ``what``, "of T1" added for a cell of several drives:
    nothing written) the stream of an axis on its own drive and only records (``within: false``, ``warn``
    told) that of one the controller drives."""
    from .check import check_stream
    from .drift import stream_records
    from .stream import build_stream, settings_for, stream_courses, trigger_waits

    what = what if len(cell.drives) == 1 else f"{what} of {axis}"
    settings = settings_for(cell, axis=axis)
    records = stream_records(cell, settings, courses, f"{what}, nothing written", refuse=cell.on_canopen(axis),
                             warn=warn)
    frames, _ = build_stream(traj, settings)
    problems = check_stream(frames, settings, traj)
    if problems:
        raise FiberpostError(f"{what} would break the cell's limits, nothing written: " + "; ".join(problems))
    return frames, {"frames": len(frames), "node_id": settings.node_id, "cycle_ms": round(settings.cycle * 1000, 6),
                    "trigger_waits": trigger_waits(frames, stream_courses(traj, settings)), **records}


def drive_streams(cell: Cell, traj: Trajectory, courses: list[tuple[str, Trajectory]], can: bool = False,
                  what: str = "the CAN stream", one_file: str = "positioner.log",
                  warn=None) -> tuple[dict[str, list[Frame]], dict | None]:
    """Every streamed drive's stream (:func:`streamed_drives`, :func:`drive_stream`): can/ file name -> frames
    (``one_file`` for a cell whose one drive is the positioner's E1, ``<axis>.log`` otherwise:
    :func:`~fiberpost.drives.stream_file`), and summary.json's ``can`` record (None when no drive is streamed):
    the one stream's record, or ``{"axes": {axis: record}}`` (:func:`~fiberpost.drives.drives_record`)."""
    streams: dict[str, list[Frame]] = {}
    records: dict[str, dict] = {}
    for drive in streamed_drives(cell, can):
        name = stream_file(cell.drives, drive.axis, one_file)
        frames, record = drive_stream(cell, traj, drive.axis, courses, what, warn)
        streams[name] = frames
        records[drive.axis] = {"file": f"can/{name}", **record}
    return streams, drives_record(cell.drives, records) if records else None
