"""Stream files through python-can's own writers and readers, chosen by suffix (.log candump, .asc, .blf)."""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

from ..errors import FiberpostError
from .stream import Frame

SUFFIXES = (".log", ".asc", ".blf")
START_TIME = 1767225600.0
"""The stream's first frame in a file, in seconds since 1970 (2026-01-01 00:00:00 UTC; ``can --start-time``
for another): a fixed date keeps the files byte-identical from run to run, and a start away from 0 is what
can-utils' log2asc needs (it takes a zero time for the start of a new log)."""


def parse_start_time(text: str) -> float:
    """``--start-time``: seconds since 1970, or an ISO 8601 date and time (UTC unless it names a zone)."""
    from datetime import datetime, timezone

    try:
        value = float(text)
    except ValueError:
        try:
            when = datetime.fromisoformat(text.replace("Z", "+00:00"))
        except ValueError:
            raise FiberpostError(f"--start-time {text!r}: give seconds since 1970 or an ISO date and time such "
                                 "as 2026-01-01T00:00:00Z") from None
        value = (when if when.tzinfo else when.replace(tzinfo=timezone.utc)).timestamp()
    if not (0.0 < value < 4102444800.0):          # after 1970, before 2100
        raise FiberpostError(f"--start-time {text!r}: must lie between 1970 and 2100")
    return round(value, 6)


def check_suffix(path: Path) -> None:
    if path.suffix.lower() not in SUFFIXES:
        raise FiberpostError(f"{path}: unknown CAN log format {path.suffix!r} (use {', '.join(SUFFIXES)})")


def write_stream(path: str | Path, frames: list[Frame], start_time: float = START_TIME) -> None:
    """Write the frames whole or not at all, in the format of the suffix (.log candump, .asc, .blf): to a
    temporary file of the same suffix, then renamed. Frame times are written from ``start_time`` (seconds
    since 1970); an ASC file's two header dates are that time, in UTC."""
    import can

    path = Path(path)
    check_suffix(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        with can.Logger(tmp) as logger:
            for f in frames:
                logger.on_message_received(can.Message(timestamp=round(start_time + f.t, 6), arbitration_id=f.can_id,
                                                       data=f.data, is_extended_id=False, is_rx=False, channel=0))
        if path.suffix.lower() == ".asc":
            _date_asc(Path(tmp), start_time)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def stream_writers(streams: dict[str, list[Frame]]) -> dict:
    """A can/ folder for :func:`fiberpost.output.write_folder`: file name -> the writer of its frames
    (:func:`write_stream`)."""
    return {name: (lambda frames: lambda path: write_stream(path, frames))(frames) for name, frames in streams.items()}


def _date_asc(path: Path, start_time: float) -> None:
    """python-can dates an ASC file's ``date`` line now and its ``Begin Triggerblock`` line in local time:
    both become the stream's start, in UTC, so that they agree and the file is the same on every run."""
    from datetime import datetime, timezone

    import can

    when = datetime.fromtimestamp(start_time, timezone.utc)
    stamp = when.strftime(can.ASCWriter.FORMAT_DATE.format(f"{when.microsecond // 1000:03d}"))   # CANoe: 3 digits
    lines = path.read_text().split("\n")
    for k, line in enumerate(lines[:6]):
        if line.startswith("date "):
            lines[k] = f"date {stamp}"
        elif line.startswith("Begin Triggerblock "):
            lines[k] = f"Begin Triggerblock {stamp}"
    path.write_text("\n".join(lines))


def read_stream(path: str | Path) -> list[Frame]:
    """Every data frame of a log file, as python-can reads it back, times from the first frame's."""
    import can

    path = Path(path)
    check_suffix(path)
    if not path.is_file():
        raise FiberpostError(f"{path}: CAN log not found")
    frames = []
    quiet = logging.getLogger("can")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)           # python-can logs what it cannot read; the error says it once
    read = 0
    try:
        t0 = None
        for msg in can.LogReader(str(path)):
            read += 1
            if msg.is_error_frame:
                continue
            t0 = float(msg.timestamp) if t0 is None else t0
            can_id = msg.arbitration_id | (1 << 31 if msg.is_extended_id else 0)
            frames.append(Frame(round(float(msg.timestamp) - t0, 6), can_id, bytes(msg.data[: msg.dlc])))
    except Exception as exc:  # python-can's readers raise many kinds for a broken file
        raise FiberpostError(f"{_place(path, read)}: not a readable CAN log: {_reason(exc)}") from None
    finally:
        quiet.setLevel(level)
    return frames


def _place(path: Path, read: int) -> str:
    """Where a log stopped being readable after ``read`` frames: the line (a canutils .log holds one frame per
    non-empty line), else the frame that follows them."""
    if path.suffix.lower() == ".log":
        seen = 0
        with open(path, encoding="utf-8", errors="replace") as log:
            for number, line in enumerate(log, start=1):
                if line.strip():
                    seen += 1
                    if seen == read + 1:
                        return f"{path} line {number}"
    return f"{path} (after frame {read})"


def _reason(exc: Exception) -> str:
    """python-can's error, said of the file (a line split into too few fields is a line cut short)."""
    text = str(exc)
    if isinstance(exc, ValueError) and text.startswith("not enough values to unpack"):
        return "the line is cut short (expected (TIME) CHANNEL ID#DATA)"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
