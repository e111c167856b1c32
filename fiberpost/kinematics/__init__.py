"""Kinematics of the cell: analytic FK/IK of the robot, URDF FK with pinocchio, the closed loop."""

from __future__ import annotations

import numpy as np

from .. import cache
from ..cell import Cell
from . import opw, planar
from .chain import (flange_targets, flange_targets_along, positioner_pose, redundant_values, robot_base_in_world,
                    task_frame_in_workpiece, workpiece_in_world)

__all__ = [
    "check_urdf", "flange_targets", "flange_targets_along", "forward", "inverse", "posture_names", "positioner_pose",
    "reach_excess", "redundant_values", "robot_base_in_world",
    "singularity_distances", "task_frame_in_workpiece", "workpiece_in_world",
]


def _solver(cell: Cell):
    return (opw, cell.opw) if cell.ik == "opw" else (planar, cell.planar)


def forward(cell: Cell, q_r: np.ndarray) -> np.ndarray:
    """rob(q_r) of eq. (2): flange in the robot base frame, analytic, (..., 4, 4)."""
    module, params = _solver(cell)
    return module.forward(params, q_r)


def inverse(cell: Cell, flange: np.ndarray, posture: int | None = None) -> np.ndarray:
    """Every IK branch (posture) of flange poses (..., 4, 4): (..., postures, dof), NaN where none; or, with
    ``posture``, that branch only: (..., dof)."""
    module, params = _solver(cell)
    return module.inverse(params, flange, posture)


def posture_names(cell: Cell) -> tuple[str, ...]:
    return _solver(cell)[0].POSTURE_NAMES


def singularity_distances(cell: Cell, q_r: np.ndarray, flange: np.ndarray) -> dict[str, np.ndarray]:
    """Distances from the arm's singular configurations (see the solver module for each key)."""
    module, params = _solver(cell)
    return module.singularity_distances(params, q_r, flange)


def reach_excess(cell: Cell, flange: np.ndarray) -> np.ndarray:
    """How far (m) flange poses lie outside the arm's reach (0 inside), whatever the posture."""
    module, params = _solver(cell)
    return module.reach_excess(params, flange)


_URDF_CHECKS = "urdf-checks"


def check_urdf(cell: Cell) -> str | None:
    """Compare the URDF (pinocchio) with the analytic model on a few configurations; None if they agree.

    A check that passed is remembered in fiberpost's cache by the hash of
    everything it depends on (the URDF's bytes, the joints, the flange, the
    analytic model and the limits), so that an unchanged cell is not checked
    (nor pinocchio imported) again.
    """
    key = _urdf_check_key(cell)
    if key is not None and cache.known(_URDF_CHECKS, key):
        return None
    problem = _compare_with_urdf(cell)
    if problem is None and key is not None:
        cache.record(_URDF_CHECKS, key)
    return problem


def _urdf_check_key(cell: Cell) -> str | None:
    try:
        urdf = cell.urdf.read_bytes()
    except OSError:
        return None
    lim = cell.limit_arrays()
    return cache.digest("urdf-check 1", urdf, repr(cell.joints), cell.flange, cell.ik, repr(cell.opw),
                        repr(cell.planar), lim["min"].tobytes(), lim["max"].tobytes())


def _compare_with_urdf(cell: Cell) -> str | None:
    from .urdf import flange_poses as urdf_flange_poses

    try:
        rng = np.random.default_rng(7)
        lim = cell.limit_arrays()
        dof = cell.robot_dof
        q = rng.uniform(lim["min"][:dof], lim["max"][:dof], size=(8, dof))
        q[0] = 0.0
        got = urdf_flange_poses(cell.urdf, cell.joints, cell.flange, q)
    except ValueError as exc:
        return f"[robot] urdf {cell.urdf.name}: {exc}"
    except RuntimeError as exc:  # pinocchio's parser errors
        return f"[robot] urdf {cell.urdf.name}: cannot be loaded: {exc}"
    want = forward(cell, q)
    err_pos = np.linalg.norm(got[:, :3, 3] - want[:, :3, 3], axis=-1)
    err_rot = np.linalg.norm(got[:, :3, :3] - want[:, :3, :3], axis=(-2, -1))
    worst = int(np.argmax(err_pos + err_rot))
    if not (err_pos[worst] <= 1e-6 and err_rot[worst] <= 1e-6):        # a NaN disagrees too
        where = ", ".join(f"{a}={v:.1f}" for a, v in zip(cell.axes, np.degrees(q[worst])))
        table = "[robot.opw]" if cell.ik == "opw" else "[robot.planar]"
        return (f"{table} disagrees with the URDF's forward kinematics at {where}: flange off by "
                f"{err_pos[worst] * 1000:.3f} mm, rotation by {err_rot[worst]:.2e}")
    return None
