"""The units axis values have where a user sees them: degrees for a rotary axis (A1..A6, the positioner's E1,
E2), millimetres for a linear one (the track's T1); inside, radians and metres."""

from __future__ import annotations

import math
import re

import numpy as np

_LINEAR = re.compile(r"T\d+")


def is_linear(axis: str) -> bool:
    """A linear axis (a track: T1, ...), by its name."""
    return _LINEAR.fullmatch(axis) is not None


def unit(axis: str, derivative: int = 0) -> str:
    """The unit of an axis's value (0), velocity (1) or acceleration (2) in files and messages."""
    base = "mm" if is_linear(axis) else "deg"
    return base + ("", "/s", "/s^2")[derivative]


def to_user(axis: str, value: float) -> float:
    """One value (SI) in the axis's unit (degrees or mm)."""
    return value * 1000.0 if is_linear(axis) else math.degrees(value)


def to_user_array(axes: tuple[str, ...], q: np.ndarray) -> np.ndarray:
    """Axis values (..., axes) in degrees, or mm for the linear axes (np.degrees exactly on the rotary ones)."""
    out = np.degrees(q)
    for j, axis in enumerate(axes):
        if is_linear(axis):
            out[..., j] = np.asarray(q)[..., j] * 1000.0
    return out


def from_user_array(axes: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    """Axis values (..., axes) from degrees (mm for the linear axes) to radians (metres)."""
    out = np.radians(values)
    for j, axis in enumerate(axes):
        if is_linear(axis):
            out[..., j] = np.asarray(values)[..., j] / 1000.0
    return out
