"""Driving ``can --send`` in the tests: the sender on a thread against a virtual bus, waiting for what the drive
emulator or the bus shows, and the sender's one-line error (tests/test_can_send.py, tests/test_sync.py)."""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor

import pytest

from fiberpost.canbus.sender import Trigger, send_to_drive
from fiberpost.errors import FiberpostError


def send_in_background(frames, settings, channel: str, trigger: Trigger, trigger_timeout: float,
                       **options) -> Future:
    """send_to_drive on a virtual bus in a thread of its own; its future."""
    pool = ThreadPoolExecutor(1)
    future = pool.submit(send_to_drive, frames, settings, "virtual", channel, trigger, trigger_timeout, **options)
    pool.shutdown(wait=False)
    return future


def wait_for(condition, timeout: float = 5.0) -> None:
    """Poll ``condition`` every millisecond until it holds; an assertion error after ``timeout`` s."""
    end = time.perf_counter() + timeout
    while not condition():
        assert time.perf_counter() < end, "timed out"
        time.sleep(0.001)


def sender_error(future: Future) -> str:
    """The FiberpostError the sender stopped with: one line."""
    with pytest.raises(FiberpostError) as caught:
        future.result(timeout=10)
    message = str(caught.value)
    assert "\n" not in message
    return message
