"""Co-simulation of a drive's axis along a trajectory (one FMU per axis with a drive), and what its lag does
to the fiber path."""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import memory
from ..cell import Cell
from ..drives import Drive, drive_for, positioner_only
from ..errors import FiberpostError
from ..jsonfile import to_json
from ..kinematics import forward
from ..kinematics.chain import positioner_axis_line, redundant_values, robot_base_in_world
from ..trajectory import Trajectory
from ..units import is_linear
from .fmu import default_fmu
from .simulate import read_description, real_scalar, simulate

SETTLE_S = 1.0        # the last set point is held this long after the course
SETTLED_AFTER_S = 0.5   # the loop must be back within the TCP tolerance this long after the motion ends
SATURATED_MAX = 0.05    # the motor may sit at its torque limit for at most this fraction of the motion
DEFAULT_GAINS = {"position_gain": 50.0, "speed_bandwidth": 300.0, "speed_integral_time": 0.01,
                 "viscous_friction": 0.0, "coulomb_friction": 0.0}
"""Loop gains and friction of the default axis FMU; a cell's drive table may set each (a linear axis's friction
in N s/m and N)."""
PURPOSE = "the co-simulation"


@dataclass(frozen=True)
class CosimOptions:
    """The FMU to run, its position input and output (radians; metres for a linear axis) and its motor torque
    output (N m); ``fmu`` None: fiberpost's own axis model (every axis with a drive runs its own instance). ``torque`` None maps the FMU's output named "torque" when it has one
    (a Real output); without one, torque saturation is not checked and the report says so."""

    fmu: Path | None = None                 # None: the default axis FMU (built and cached)
    input: str = "position_setpoint"
    output: str = "position"
    feedforward: str | None = "velocity_feedforward"   # the default FMU's; None for a user's FMU
    torque: str | None = None


@dataclass(frozen=True, eq=False)
class CosimResult:
    """The co-simulation of one axis (``axis``: E1, E2, T1) on the drive cycle (set point, actual, error, torque,
    TCP deviation), the FMU run and report.json's figures; ``ok`` when the TCP deviation stayed within the
    drive's ``max_tcp_deviation_mm``, the
    motor sat at its torque limit for at most 5 % of the motion, and the loop settled within the tolerance
    0.5 s after the motion's end (``report["failures"]`` says which of these failed)."""

    t: np.ndarray              # s, the drive cycle
    setpoint: np.ndarray       # rad (m for a linear axis)
    actual: np.ndarray         # rad (m)
    error: np.ndarray          # rad (m), planned minus actual at the same instant
    torque: np.ndarray         # N m (NaN when the FMU has no torque output)
    tcp_deviation: np.ndarray  # m
    fmu: Path
    report: dict = field(default_factory=dict)
    torque_output: str | None = None       # the FMU's torque output, None when torque was not checked
    torque_unchecked: str | None = None    # why it was not checked
    messages: tuple[str, ...] = ()         # what the FMU and FMPy said (fiberpost.cosim.simulate)
    axis: str = "E1"

    @property
    def ok(self) -> bool:
        return self.report["passed"]


def tcp_radius(cell: Cell, q: np.ndarray, axis: str = "E1") -> np.ndarray:
    """Distance (m) of the TCP from the line of the positioner axis ``axis`` (E1, E2), for axis values q
    (N, axes); the robot base where the track carries it."""
    q_x = redundant_values(cell, q)
    tcp = (robot_base_in_world(cell, q_x) @ forward(cell, q[:, :cell.robot_dof]) @ cell.tcp)[:, :3, 3]
    origin, direction = positioner_axis_line(cell, q_x, axis)
    return np.linalg.norm(np.cross(tcp - origin, direction), axis=-1)


def tcp_lever(cell: Cell, q: np.ndarray, axis: str = "E1") -> np.ndarray:
    """How far the TCP moves per unit error of ``axis``, for axis values q (N, axes): a rotary axis's error
    e (rad) moves it by r e (m per rad, r :func:`tcp_radius`), a linear axis's error (m) by the error itself
    (the track carries the robot base: 1)."""
    if is_linear(axis):
        return np.ones(len(q))
    return tcp_radius(cell, q, axis)


def fmu_seconds(duration: float) -> float:
    """The FMU's wall time along a course of ``duration`` s: ten times it plus 30 s, or
    FIBERPOST_FMU_SECONDS."""
    from ..child import env_seconds

    return env_seconds("FIBERPOST_FMU_SECONDS", 10.0 * duration + 30.0)


def torque_mapping(cell: Cell, description, options: CosimOptions, axis: str | None = None
                   ) -> tuple[str | None, str | None]:
    """The FMU's torque output and, when there is none to check, why: (name, None) or (None, reason); the
    limit is ``axis``'s drive's (:func:`fiberpost.drives.drive_for`)."""
    if options.torque is not None:
        name = options.torque
    else:
        found = [v for v in description.modelVariables if v.name == "torque"]
        if not found:
            return None, "the FMU has no output named 'torque' (give --torque-output NAME to map one)"
        if found[0].causality != "output" or not real_scalar(found[0]):
            return None, (f"the FMU's 'torque' is a {found[0].type} {found[0].causality}, not a Real output (give "
                          "--torque-output NAME to map one)")
        name = "torque"
    drive = drive_for(cell, axis)
    limit = drive.get("max_motor_torque_nm")
    if limit is None:
        return None, f"{cell.path}: {drive.where} has no max_motor_torque_nm to compare the FMU's {name!r} with"
    drive.number(cell.path, "max_motor_torque_nm", PURPOSE)
    return name, None


def check_fmu(cell: Cell, options: CosimOptions, axis: str | None = None) -> tuple[Path, str | None, str | None]:
    """The FMU to run, its torque output and why torque is not checked (None, None when it is), with the
    FMU's file, its inputs and outputs checked (:func:`~fiberpost.cosim.simulate.check_variables`), before
    anything is simulated."""
    from .simulate import check_variables

    fmu = Path(options.fmu or default_fmu())
    if not fmu.is_file():
        raise FiberpostError(f"{fmu}: FMU not found")
    description = read_description(fmu)
    torque_name, unchecked = torque_mapping(cell, description, options, axis)
    inputs = [options.input] + ([options.feedforward] if options.fmu is None and options.feedforward else [])
    check_variables(fmu, description, inputs, [options.output] + ([torque_name] if torque_name else []))
    return fmu, torque_name, unchecked


_STEP_BYTES = 2000
"""Bytes per co-simulation step: the inputs, FMPy's result record and the report's arrays."""


def cosimulate(cell: Cell, traj: Trajectory, options: CosimOptions = CosimOptions(),
               axis: str | None = None) -> CosimResult:
    """Drive the axis FMU with the trajectory's ``axis`` (None: the positioner's E1, or the cell's one drive)
    at its drive's cycle; measure following error and TCP deviation (:func:`tcp_lever`). A linear axis runs
    the same model in metres: its drive's gear is 2 pi / lead (motor rad per m) and its load the mass
    (:class:`fiberpost.drives.Drive`)."""
    drive = drive_for(cell, axis)
    column = cell.axes.index(drive.axis)
    cycle = drive.number(cell.path, "cycle_ms", PURPOSE) / 1000.0
    tolerance = drive.number(cell.path, "max_tcp_deviation_mm", PURPOSE) / 1000.0
    fmu, torque_name, unchecked = check_fmu(cell, options, drive.axis)
    count = int(math.ceil((traj.duration + SETTLE_S) / cycle - 1e-9))
    memory.require(count * _STEP_BYTES, f"co-simulating {traj.duration:.6g} s at the {cycle * 1000:g} ms drive cycle "
                                        f"({count} steps)")
    t = cycle * np.arange(count + 1)
    spline = traj.spline()
    q = spline(np.minimum(t, traj.t[-1]))
    setpoint = q[:, column]
    # As in CSP, the value sent at a cycle is the set point for the next one: the stream starts one cycle
    # early (at rest, at the first set point) and every value is the one for a cycle later.
    sim_t = np.concatenate([[-cycle], t])
    sent = spline(np.clip(sim_t + cycle, 0.0, traj.t[-1]))[:, column]
    inputs = {options.input: sent}
    outputs = [options.output] + ([torque_name] if torque_name is not None else [])
    parameters: dict[str, float] = {}
    if options.fmu is None:
        ahead = sim_t + cycle
        inputs[options.feedforward] = np.where(ahead <= traj.t[-1],
                                               spline(np.clip(ahead, 0.0, traj.t[-1]), 1)[:, column], 0.0)
        parameters = {
            "motor_inertia": drive.number(cell.path, "motor_inertia_kgm2", PURPOSE),
            "load_inertia": drive.load(cell.path, PURPOSE), "gear_ratio": drive.gear(cell.path, PURPOSE),
            "max_motor_torque": drive.number(cell.path, "max_motor_torque_nm", PURPOSE),
            "encoder_counts": drive.number(cell.path, "encoder_counts", PURPOSE),
            "max_speed": float(cell.limits[column].velocity) * 1.5,
            "initial_position": float(setpoint[0]),
        }
        for key, default in DEFAULT_GAINS.items():
            parameters[key] = float(drive.get(key, default))
    response = simulate(Path(fmu), sim_t, inputs, outputs, parameters, fmu_seconds(traj.duration))
    actual = response.outputs[options.output][1:]
    torque = response.outputs[torque_name][1:] if torque_name is not None else np.full_like(t, np.nan)
    error = setpoint - actual
    deviation = np.abs(error) * tcp_lever(cell, q, drive.axis)
    result = CosimResult(t, setpoint, actual, error, torque, deviation, Path(fmu), torque_output=torque_name,
                         torque_unchecked=unchecked, messages=response.messages, axis=drive.axis)
    return CosimResult(**{**result.__dict__, "report": _report(cell, traj, result, tolerance, drive)})


def _report(cell: Cell, traj: Trajectory, r: CosimResult, tolerance: float, drive: Drive) -> dict:
    worst = int(np.argmax(r.tcp_deviation))
    rows = np.flatnonzero(traj.task_index >= 0)
    before = rows[np.searchsorted(traj.t[rows], r.t[worst], side="right") - 1] if rows.size else 0
    has_torque = r.torque_output is not None
    tau_max = float(drive.table["max_motor_torque_nm"]) if has_torque else math.nan
    peak = float(np.max(np.abs(r.torque))) if has_torque else None
    moving = r.t <= traj.duration
    saturated = (float(np.sum(np.abs(r.torque[moving]) >= tau_max * (1 - 1e-9)) * (r.t[1] - r.t[0])) if has_torque
                 else None)           # during the motion; a loop still saturated after it does not settle
    sha = hashlib.sha256(Path(r.fmu).read_bytes()).hexdigest()
    dev_worst = float(r.tcp_deviation[worst])
    failures = []
    lag = "track" if drive.linear else "positioner"
    if dev_worst > tolerance:
        failures.append(f"the {lag} lag moves the TCP by {dev_worst * 1000:.4f} mm at t = {r.t[worst]:.3f} s "
                        f"(after task frame {int(traj.task_index[before]) if rows.size else '-'}), more than "
                        f"max_tcp_deviation_mm = {tolerance * 1000:g}")
    if saturated is not None and saturated > SATURATED_MAX * traj.duration:
        failures.append(f"the motor is at its torque limit max_motor_torque_nm = {tau_max:g} for {saturated:.3f} s, "
                        f"{saturated / traj.duration * 100:.1f} % of the {traj.duration:.3f} s motion (at most "
                        f"{SATURATED_MAX * 100:g} %)")
    late = r.t >= traj.duration + SETTLED_AFTER_S
    unsettled = None
    if late.any() and np.max(r.tcp_deviation[late]) > tolerance:
        k = int(np.flatnonzero(late)[np.argmax(r.tcp_deviation[late])])
        unsettled = float(r.tcp_deviation[k])
        failures.append(f"the axis does not settle: {SETTLED_AFTER_S:g} s after the motion ends the {lag} lag "
                        f"still moves the TCP by {unsettled * 1000:.4f} mm at t = {r.t[k]:.3f} s (more than "
                        f"max_tcp_deviation_mm = {tolerance * 1000:g})")
    return {
        "cell": cell.name,
        "cycle_ms": round((r.t[1] - r.t[0]) * 1000, 6),
        "duration_s": round(float(r.t[-1]), 6),
        **_following_error(r, drive.linear),
        "tcp_deviation_mm": {"max": round(float(r.tcp_deviation[worst]) * 1000, 6),
                             "at_s": round(float(r.t[worst]), 6), "after_task_frame": int(traj.task_index[before])
                             if rows.size else None, "limit": round(tolerance * 1000, 6)},
        "torque": {"checked": has_torque, "output": r.torque_output, "not_checked_because": r.torque_unchecked,
                   "peak_nm": None if peak is None else round(peak, 6),
                   "peak_fraction": None if peak is None else round(peak / tau_max, 6),
                   "saturated_s": None if saturated is None else round(saturated, 6),
                   "saturated_fraction": None if saturated is None else round(saturated / traj.duration, 6)},
        "fmu": Path(r.fmu).name,
        "fmu_sha256": sha,
        "fmu_messages": list(r.messages),
        "settled": unsettled is None,
        "not_checked": [] if has_torque else [f"torque saturation: {r.torque_unchecked}"],
        "failures": failures,
        "passed": not failures,
    }


def _following_error(r: CosimResult, linear: bool) -> dict:
    """report.json's following error: ``following_error_deg`` of a rotary axis, ``following_error_mm`` of a
    linear one (max and rms)."""
    peak, rms = float(np.max(np.abs(r.error))), float(np.sqrt(np.mean(r.error ** 2)))
    if linear:
        return {"following_error_mm": {"max": round(peak * 1000, 9), "rms": round(rms * 1000, 9)}}
    return {"following_error_deg": {"max": round(math.degrees(peak), 9), "rms": round(math.degrees(rms), 9)}}


def following_text(report: dict) -> str:
    """The summary's words on the following error, in the axis's unit."""
    if "following_error_mm" in report:
        return f"following error max {report['following_error_mm']['max']:.5f} mm"
    return f"following error max {report['following_error_deg']['max']:.5f} deg"


def cosimulate_drives(cell: Cell, traj: Trajectory, options: CosimOptions = CosimOptions()
                      ) -> dict[str, CosimResult]:
    """Every redundant axis with a drive table co-simulated along the trajectory, each by its own instance of
    the FMU (the one file, built and cached once) with its drive's parameters: axis -> result, in the cell's
    axis order. A cell without a drive table: FiberpostError naming the first key the co-simulation needs."""
    if not cell.drives:
        cosimulate(cell, traj, options)
    return {d.axis: cosimulate(cell, traj, options, d.axis) for d in cell.drives}


def drives_report(cell: Cell, results: dict[str, CosimResult]) -> dict:
    """report.json of the co-simulation: the one axis's report for a cell whose one drive is the positioner's
    E1 (as before drives per axis); otherwise ``axes`` (axis -> its report), every axis's ``failures``
    prefixed by its name, and ``passed`` when every axis passed."""
    if positioner_only(cell.drives):
        return results["E1"].report
    failures = [f"{axis}: {line}" for axis, r in results.items() for line in r.report["failures"]]
    return {"cell": cell.name, "axes": {axis: r.report for axis, r in results.items()}, "failures": failures,
            "passed": not failures}


def drives_files(cell: Cell, results: dict[str, CosimResult]) -> dict[str, str | bytes]:
    """The co-simulation's files: cosim.csv, cosim.png and report.json for a cell whose one drive is the
    positioner's E1; otherwise <axis>.csv and <axis>.png per axis (E1.csv, T1.csv: degrees or mm) and one
    report.json (:func:`drives_report`)."""
    if positioner_only(cell.drives):
        return cosim_files(cell, results["E1"])
    files: dict[str, str | bytes] = {}
    for axis, r in results.items():
        files[f"{axis}.csv"] = _csv(r)
        files[f"{axis}.png"] = _plot(cell, r)
    files["report.json"] = to_json(drives_report(cell, results), "report.json")
    return files


def torque_text(report: dict) -> str:
    """The summary's words on torque: its peak and time at the limit, or that saturation was not checked."""
    torque = report["torque"]
    if not torque["checked"]:
        return f"torque saturation not checked: {torque['not_checked_because']}"
    return (f"peak torque {torque['peak_fraction'] * 100:.0f} % of max_motor_torque_nm ({torque['output']}), at the "
            f"limit {torque['saturated_s']:.3f} s")


def messages_text(report: dict, where: str) -> str:
    """"" or, when the FMU or FMPy said something, how many messages and where they are."""
    count = len(report["fmu_messages"])
    return "" if count == 0 else f"; {count} message{'s' * (count != 1)} from the FMU and FMPy in {where} (fmu_messages)"


def cosim_files(cell: Cell, result: CosimResult) -> dict[str, str | bytes]:
    """cosim.csv (degrees, N m), cosim.png and report.json."""
    return {"cosim.csv": _csv(result), "cosim.png": _plot(cell, result),
            "report.json": to_json(result.report, "report.json")}


def _csv(result: CosimResult) -> str:
    """t, set point, actual, error (degrees; mm for a linear axis) and torque (N m), one row per cycle."""
    user = (lambda v: v * 1000.0) if is_linear(result.axis) else np.degrees
    lines = ["t,setpoint,actual,error,torque"]
    for row in zip(result.t, user(result.setpoint), user(result.actual), user(result.error), result.torque):
        lines.append(",".join(f"{v:.9f}" if np.isfinite(v) else "nan" for v in row))
    return "\n".join(lines) + "\n"


def _plot(cell: Cell, r: CosimResult) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    linear = is_linear(r.axis)
    user = (lambda v: v * 1000.0) if linear else np.degrees
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    axes[0].plot(r.t, user(r.setpoint), label="set point")
    axes[0].plot(r.t, user(r.actual), "--", label="actual")
    axes[0].set_ylabel(f"{r.axis} [{'mm' if linear else 'deg'}]")
    axes[0].legend(fontsize=8)
    axes[1].plot(r.t, user(r.error) * 1000, color="C3")
    axes[1].set_ylabel(f"following error [{'um' if linear else 'mdeg'}]")
    axes[2].plot(r.t, r.tcp_deviation * 1000, color="C2", label="TCP deviation")
    axes[2].axhline(r.report["tcp_deviation_mm"]["limit"], color="k", ls="--", lw=0.8, label="limit")
    axes[2].set_ylabel("TCP deviation [mm]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=8)
    what = "track" if linear else "positioner" if r.axis == "E1" else f"positioner {r.axis}"
    fig.suptitle(f"{cell.name}: {what} co-simulation ({r.report['fmu']})", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.93, bottom=0.08, hspace=0.15)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


