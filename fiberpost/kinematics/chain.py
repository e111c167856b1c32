"""The closed kinematic loop of robot, positioner, tool and workpiece (the paper's eq. 3-5).

``q_x`` everywhere is the value of every redundant axis in the cell's order (the positioner's E1 (, E2), the
track's T1), radians and metres, with a trailing axis of length r = len(cell.redundant): (..., r); on a cell
with the seed's one redundant axis, q_p itself, without that axis: (...). With that one axis the formulas
are the paper's exactly. :func:`redundant_values` takes them out of full axis values.
"""

from __future__ import annotations

import numpy as np

from ..cell import Cell
from ..geometry import invert, rot_x, rot_y, rot_z, transform

_AXIS_ROTATIONS = {"x": rot_x, "y": rot_y, "z": rot_z}


def redundant_values(cell: Cell, q: np.ndarray) -> np.ndarray:
    """The redundant axes' values of full axis values q (..., axes): q_p (...) on a one-axis cell, (..., r)
    on others."""
    q = np.asarray(q)
    return q[..., cell.robot_dof] if len(cell.axes) == cell.robot_dof + 1 else q[..., cell.robot_dof:]


def _positioner_values(cell: Cell, q_x: np.ndarray) -> list[np.ndarray]:
    q_x = np.asarray(q_x, dtype=float)
    if len(cell.axes) == cell.robot_dof + 1:
        return [q_x]
    return [q_x[..., j] for j in range(len(cell.positioner_axes))]


def positioner_pose(cell: Cell, q_x: np.ndarray) -> np.ndarray:
    """pos(q) = offset_1 R(q_E1) offset_2 R(q_E2) ...: positioner base -> flange, (..., 4, 4); the seed's one
    axis: Trans(a, 0, d) R_axis(q_p)."""
    values = _positioner_values(cell, q_x)
    first = cell.positioner_axes[0]
    rot = _AXIS_ROTATIONS[first.axis](values[0])
    pose = transform(rot, first.offset[:3, 3]) if np.array_equal(first.offset[:3, :3], np.eye(3)) \
        else first.offset @ transform(rot, np.zeros(3))
    for axis, value in zip(cell.positioner_axes[1:], values[1:]):
        pose = pose @ axis.offset @ transform(_AXIS_ROTATIONS[axis.axis](value), np.zeros(3))
    return pose


def positioner_axis_frames(cell: Cell, q_x: np.ndarray) -> list[np.ndarray]:
    """Positioner base -> the frame of each positioner axis before it turns (its axis along its letter there):
    offset_1 for E1, offset_1 R(q_E1) offset_2 for E2, ...; (..., 4, 4) each. pos(q) is the last one turned by
    its axis."""
    frames: list[np.ndarray] = []
    turned = None                                     # the axis before, turned: the frame this axis sits in
    for axis, value in zip(cell.positioner_axes, _positioner_values(cell, q_x)):
        frame = np.broadcast_to(axis.offset if turned is None else turned @ axis.offset, np.shape(value) + (4, 4))
        frames.append(frame)
        turned = frame @ transform(_AXIS_ROTATIONS[axis.axis](value), np.zeros(3))
    return frames


def workpiece_in_world(cell: Cell, q_x: np.ndarray) -> np.ndarray:
    """0T_PB pos(q) PFT_W: world -> workpiece frame, the left part of eq. (4)."""
    return cell.positioner_base @ positioner_pose(cell, q_x) @ cell.part_mount


def robot_base_in_world(cell: Cell, q_x: np.ndarray) -> np.ndarray:
    """0T_RB: world -> robot base, carried by the track where the cell has one (Trans(origin + T1 direction)
    0T_RB), (..., 4, 4); the cell's robot base (4, 4) without a track."""
    if cell.track is None:
        return cell.robot_base
    shift = np.asarray(q_x, dtype=float)[..., -1, None] * cell.track.direction + cell.track.origin
    base = np.broadcast_to(cell.robot_base, shift.shape[:-1] + (4, 4)).copy()
    base[..., :3, 3] += shift
    return base


def flange_targets(cell: Cell, task_frames: np.ndarray, q_x: np.ndarray) -> np.ndarray:
    """rob(q_r) that closes the loop of eq. (5) for every task frame and redundant sample: (n, m, 4, 4) for
    q_x (m, r) (q_p (m,) on one axis); or, for per-frame samples q_x (n, m, r), each frame with its own.

    rob(q_r) = 0T_RB^-1 . 0T_PB . pos(q_p) . PFT_W . WT_TLi . (TT_TL)^-1 . (RFT_T)^-1.
    """
    q_x = np.asarray(q_x, dtype=float)
    left = invert(robot_base_in_world(cell, q_x)) @ workpiece_in_world(cell, q_x)   # (m, 4, 4) or (n, m, 4, 4)
    right = task_frames @ invert(cell.task_alignment) @ invert(cell.tcp)    # (n, 4, 4)
    if left.ndim == 4:
        return np.einsum("nmij,njk->nmik", left, right)
    return np.einsum("mij,njk->nmik", left, right)


def flange_targets_along(cell: Cell, task_frames: np.ndarray, q_x: np.ndarray) -> np.ndarray:
    """rob(q_r) of eq. (5) for paired task frames (N, 4, 4) and redundant values (N, r) (q_p (N,) on one
    axis): (N, 4, 4)."""
    left = invert(robot_base_in_world(cell, q_x)) @ workpiece_in_world(cell, q_x)
    return left @ task_frames @ invert(cell.task_alignment) @ invert(cell.tcp)


def task_frame_in_workpiece(cell: Cell, flange: np.ndarray, q_x: np.ndarray) -> np.ndarray:
    """The task frame that the robot side of eq. (5) reaches, expressed in the workpiece frame.

    flange: rob(q_r) in the robot base frame (..., 4, 4); q_x (..., r) (q_p (...) on one axis) broadcast
    against it.
    """
    world = robot_base_in_world(cell, q_x) @ flange @ cell.tcp @ cell.task_alignment      # eq. (3)
    return invert(workpiece_in_world(cell, q_x)) @ world


def positioner_axis_line(cell: Cell, q_x: np.ndarray, axis: str = "E1") -> tuple[np.ndarray, np.ndarray]:
    """The line a positioner axis (E1, E2) turns about, in the world: a point on it and its unit direction,
    (3,) each for E1 (fixed) and (..., 3) for a later axis (carried by the axes before it):
    0T_PB offset_1 R(q_E1) ... offset_k, its axis letter's column."""
    k = [a.name for a in cell.positioner_axes].index(axis)
    frame = cell.positioner_base
    if k:
        frame = frame @ positioner_pose_upto(cell, q_x, k)
    offset = cell.positioner_axes[k].offset
    column = "xyz".index(cell.positioner_axes[k].axis)
    rot = frame[..., :3, :3]
    rot = rot if np.array_equal(offset[:3, :3], np.eye(3)) else rot @ offset[:3, :3]
    if k == 0:
        origin = frame[:3, 3] + frame[:3, :3] @ offset[:3, 3]
    else:
        origin = frame[..., :3, 3] + np.einsum("...ij,j->...i", frame[..., :3, :3], offset[:3, 3])
    return origin, rot[..., :, column]


def positioner_pose_upto(cell: Cell, q_x: np.ndarray, k: int) -> np.ndarray:
    """offset_1 R(q_E1) ... offset_k R(q_Ek): positioner base -> the turning frame of its k-th axis (k >= 1),
    (..., 4, 4)."""
    values = _positioner_values(cell, q_x)
    pose = None
    for axis, value in zip(cell.positioner_axes[:k], values[:k]):
        step = axis.offset @ transform(_AXIS_ROTATIONS[axis.axis](value), np.zeros(3))
        pose = step if pose is None else pose @ step
    return pose
