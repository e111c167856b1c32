"""Start a cell for your own robot (``fiberpost cell new``) and see what a cell file holds (``fiberpost cell check``).

``cell new`` reads a URDF (or a xacro, expanded with the ``xacro`` package), derives the robot's OPW
parameters (:mod:`fiberpost.kinematics.derive`), verifies them against pinocchio, and writes a complete
cell file: the robot part filled in, every other value either taken from a cell given with ``--like`` or
set to the kr210-mandrel cell's value as an example and marked ``# TO FILL``. A cell with such marks does
not load (so that no example value is planned with by mistake); ``cell check`` lists them.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cell import PROGRAM_LANGUAGES, to_fill
from .errors import CellError, FiberpostError
from .units import is_linear, to_user

TO_FILL = "# TO FILL"

# What each table is, for the comments of a written cell file.
_ABOUT = {
    "robot": "The robot: its URDF, the joints A1..A6 and the analytic (OPW) kinematics, derived from the URDF.",
    "robot.opw": "OPW parameters (mm, deg) derived from the URDF and verified against it; do not edit.",
    "positioner": "The positioner: where its base is (world frame, mm, deg), its axis, a and d (mm).",
    "tool": "The placement head: TCP and task alignment from the flange (mm, deg), mass and centre of gravity.",
    "part": "The part on the positioner: a cylinder (mm) or an STL mesh.",
    "limits": "Axis limits (deg, deg/s, deg/s^2). Ranges and velocities of A1..A6 are the URDF's <limit>s.",
    "planning": "Planning: the positioner's sampling step, the default task, singularity margins.",
    "process": "Lay-up: speed, path tolerance, the lift distance of links.",
    "controller": "The robot controller: vendor (kuka or abb), program name, process output numbers.",
    "controller.krl": "The names the KRL programs print where they differ from [controller]'s (--target krl).",
    "controller.rapid": "The names the RAPID programs print where they differ from [controller]'s (--target rapid).",
    "drive": "The positioner's CANopen drive (CiA 402) and its co-simulation model.",
    "drive.axis": "The CANopen drive (CiA 402) of one axis and its co-simulation model ([drive.E1], [drive.T1], ...).",
    "collision": "Collision checking: clearance, floor, the head and roller around the TCP, fixtures.",
    "head": "The placement head's tows: count, width, cutter- and feed-to-nip distances (mm), delays (ms), cutting speed.",
    "heater": "The heater: its analog output and the command at the lay-up speed (it follows the speed over the part).",
}
_LIKE_TABLES = ("positioner", "tool", "part", "planning", "process", "controller", "head", "heater", "drive",
                "collision")
_PATH_KEYS = {("planning", "default_task"), ("part", "mesh")}


@dataclass(frozen=True)
class NewCell:
    """What ``cell new`` writes: the cell file's text, and the expanded URDF's (for a xacro) with its file
    name relative to the cell file; the robot's name, the FK check's worst error and the lines to fill."""

    toml: str
    urdf_name: str | None
    urdf_text: str | None
    robot: str
    fk_error_m: float
    to_fill: tuple[str, ...]
    fk_rotation: float = 0.0
    axes_off_rad: float = 0.0
    axes_off_m: float = 0.0
    flange_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_kg: float | None = None
    warnings: tuple[str, ...] = ()


def read_robot_description(path: Path, package_paths: tuple[Path, ...] = (),
                           xacro_args: dict[str, str] | None = None) -> str:
    """The URDF text of a .urdf file, or of a .xacro file expanded with ``$(find pkg)`` resolved on the
    package paths and ``$(arg NAME)`` from ``xacro_args``; CellError naming the file and the cause."""
    if not path.is_file():
        raise CellError(f"{path}: file not found")
    if path.suffix.lower() != ".xacro":
        if xacro_args:
            raise CellError(f"{path}: --xacro-arg is for a .xacro file; this is a URDF")
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CellError(f"{path}: cannot be read: {exc}") from None
    return expand_xacro(path, package_paths, xacro_args)


def parse_xacro_arg(text: str) -> tuple[str, str]:
    """``NAME:=VALUE`` (as ``xacro`` and ``roslaunch`` take it) as (NAME, VALUE); CellError otherwise."""
    name, sep, value = text.partition(":=")
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise CellError(f"--xacro-arg {text!r}: must be NAME:=VALUE")
    return name, value


def expand_xacro(path: Path, package_paths: tuple[Path, ...] = (), xacro_args: dict[str, str] | None = None) -> str:
    """A xacro file expanded to URDF text with the ``xacro`` package; ``$(find pkg)`` is the package's folder
    on the package paths (:mod:`fiberpost.packages`), ``$(arg NAME)`` the value given in ``xacro_args`` (else
    the file's ``<xacro:arg default>``). CellError naming the argument a failure comes from, when it does."""
    import xacro
    import xacro.substitution_args as args

    from .packages import find_package, search_paths

    missing: list[CellError] = []

    def find(name: str) -> str:
        folder = find_package(name, package_paths)
        if folder is None:
            searched = ", ".join(str(p) for p in search_paths(package_paths)) or "none given"
            missing.append(CellError(f"{path}: $(find {name}): package {name!r} not found on the package paths "
                                     f"({searched}); give its folder with --package-path"))
            raise missing[-1]
        return str(folder)

    saved = args._eval_find, args._eval_dict["find"]
    args._eval_find = args._eval_dict["find"] = find
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
            doc = xacro.process_file(str(path), mappings=dict(xacro_args or {}))
    except Exception as exc:   # xacro raises its own exceptions (wrapping ours), XML parser errors, NameError, ...
        if missing:
            raise missing[0] from None
        argument = _xacro_argument_fault(path, exc, xacro_args or {})
        if argument:
            raise CellError(f"{path}: xacro cannot expand it: {argument}") from None
        detail = " ".join(said.getvalue().split())
        raise CellError(f"{path}: xacro cannot expand it: {exc}" + (f" ({detail})" if detail else "")) from None
    finally:
        args._eval_find, args._eval_dict["find"] = saved
    for node in list(doc.childNodes):
        if node.nodeType == node.COMMENT_NODE:      # xacro's banner, which names the input path
            doc.removeChild(node)
    return doc.toprettyxml(indent="  ")


def _xacro_argument_fault(path: Path, exc: BaseException, given: dict[str, str]) -> str | None:
    """What to say when xacro failed for want of an argument: one ``$(arg NAME)`` without a value (no
    default, none given), or a path that is a folder because an argument it is made of is empty."""
    from xacro.substitution_args import ArgException

    causes, suffixes = [], []
    while exc is not None:
        causes.append(exc)
        suffixes.append(str(getattr(exc, "suffix", "") or ""))
        exc = getattr(exc, "exc", None)
    undefined = next((c for c in causes if isinstance(c, ArgException)), None)
    if undefined is not None:
        name = undefined.args[0] if undefined.args else "?"
        return (f"the xacro argument {name!r} has no value (no default in the file); give it with "
                f"--xacro-arg {name}:=VALUE")
    folder = next((c for c in causes if isinstance(c, IsADirectoryError)), None)
    if folder is None:
        return None
    used = re.findall(r"\$\(arg\s+([A-Za-z0-9_]+)\s*\)", " ".join(suffixes))
    try:
        declared = re.findall(r'<xacro:arg\s+name="([^"]+)"\s+default=""', path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        declared = []
    empty = [name for name in dict.fromkeys(used + declared)
             if given.get(name) == "" or (name in declared and name not in given)]
    if not empty:
        return None
    return (f"{folder.strerror}: {folder.filename!r}, a file path made from an empty xacro argument "
            f"({', '.join(empty)}); give it with --xacro-arg {empty[0]}:=FILE")


def _limits_from_urdf(root: ET.Element, joints: tuple[str, ...], source: Path) -> list[dict[str, Any]]:
    """Per joint: min, max (deg) and velocity (deg/s) from its <limit>, None where the URDF has none; CellError
    naming the joint and both values when its lower limit is above its upper one."""
    by_name = {j.get("name"): j for j in root.iter("joint")}
    out = []
    for name in joints:
        limit = by_name[name].find("limit")
        entry: dict[str, Any] = {"min": None, "max": None, "velocity": None}
        for key, attribute, digits in (("min", "lower", 4), ("max", "upper", 4), ("velocity", "velocity", 3)):
            text = None if limit is None else limit.get(attribute)
            try:
                value = float(text) if text is not None else math.nan
            except ValueError:
                value = math.nan
            if math.isfinite(value) and (key != "velocity" or value > 0):
                entry[key] = round(math.degrees(value), digits) + 0.0
        if entry["min"] is not None and entry["max"] is not None and entry["min"] > entry["max"]:
            raise CellError(f"{source}: joint {name!r}: <limit> lower=\"{limit.get('lower')}\" is above "
                            f"upper=\"{limit.get('upper')}\" ({entry['min']:g} > {entry['max']:g} deg)")
        out.append(entry)
    return out


def new_cell(robot_path: Path, out: Path, flange: str | None = None, package_paths: tuple[Path, ...] = (),
             like: Path | None = None, xacro_args: dict[str, str] | None = None) -> NewCell:
    """Everything ``fiberpost cell new ROBOT -o OUT`` writes, derived and verified; nothing is written here.
    CellError naming the file and the condition when the robot is not of OPW form."""
    import tempfile

    from .kinematics.derive import FK_TOL, figure, find_chain, fit_opw, verify_opw
    from .kinematics.urdf import load_model
    from .makers import rated_payload

    text = read_robot_description(robot_path, package_paths, xacro_args)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise CellError(f"{robot_path}: not XML: {exc}") from None
    if root.tag != "robot":
        raise CellError(f"{robot_path}: not a URDF (the root element is <{root.tag}>, not <robot>)")
    robot_name = root.get("name") or robot_path.stem.split(".")[0]
    xacro = robot_path.suffix.lower() == ".xacro"
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / "robot.urdf" if xacro else robot_path
        if xacro:
            urdf.write_text(text, encoding="utf-8")
        try:
            load_model(urdf)                       # urdfdom's own checks first: links, joints, numbers
            chain = find_chain(urdf, flange)
            fit = fit_opw(urdf, chain)
            opw = fit.params
            position, rotation = verify_opw(urdf, chain, opw)
        except CellError as exc:
            raise CellError(str(exc).replace(str(urdf), str(robot_path))) from None
        except (RuntimeError, ValueError) as exc:   # pinocchio's parser, numbers it let through
            raise CellError(f"{robot_path}: cannot be read as a URDF: {exc}") from None
    if not (position <= FK_TOL and rotation <= FK_TOL):     # NaN fails too
        raise CellError(f"{robot_path}: the derived OPW model misses the URDF's flange by {figure(position)} m "
                        f"(rotation {figure(rotation)}) on random configurations, more than {figure(FK_TOL)}; the "
                        f"URDF's axes are off the OPW form by up to {figure(fit.angle_off)} rad and "
                        f"{figure(fit.length_off)} m, within its rounding, but that adds up over the arm")
    out_dir = out.resolve().parent
    urdf_name = f"{out.stem}/{robot_name}.urdf" if xacro else None
    limits = _limits_from_urdf(root, chain.joints, robot_path)
    example, example_dir = _raw_cell(like)
    payload = rated_payload(robot_name)
    kept = _kept_allowed(example, like, out)
    compose = dict(robot_path=robot_path, out=out, robot_name=robot_name, chain=chain, opw=opw, position=position,
                   rotation=rotation, fit=fit, payload=payload, limits=limits, example=example,
                   example_dir=example_dir, like=like, package_paths=package_paths)
    allowed: list[tuple[tuple[str, str], str]] = []
    if isinstance(example.get("collision"), dict):
        with tempfile.TemporaryDirectory() as tmp:
            # A draft of the same cell beside the URDF as it will be, its paths relative to the draft, to sample.
            urdf = Path(tmp) / "robot.urdf"
            if xacro:
                urdf.write_text(text, encoding="utf-8")
            draft = Path(tmp) / out.name
            draft.write_text(_compose(**compose, out_dir=Path(tmp),
                                      urdf_ref=str(urdf if xacro else robot_path.resolve()), allowed=[]),
                             encoding="utf-8")
            allowed = _allowed_entries(draft, kept)
    toml = _compose(**compose, out_dir=out_dir,
                    urdf_ref=urdf_name if xacro else _relative(robot_path.resolve(), out_dir), allowed=allowed)
    marks = tuple(f"line {n}: {key}" for n, key in to_fill(toml))
    tool = example.get("tool") if isinstance(example.get("tool"), dict) else {}
    controller = example.get("controller") if isinstance(example.get("controller"), dict) else {}
    mass = tool.get("mass_kg")
    warnings = cell_warnings(_robot_names(root), payload, mass if isinstance(mass, (int, float)) else 0.0,
                             controller.get("vendor") if like is not None else None)
    flange_rotation = tuple(round(math.degrees(a), 9) + 0.0 for a in opw.flange_rotation)
    return NewCell(toml, urdf_name, text if xacro else None, robot_name, position, marks, rotation, fit.angle_off,
                   fit.length_off, flange_rotation, payload, tuple(warnings))


def _compose(robot_path: Path, out: Path, out_dir: Path, urdf_ref: str, robot_name: str, chain, opw,
             position: float, rotation: float, fit, payload: float | None, limits: list[dict[str, Any]],
             example: dict[str, Any], example_dir: Path, like: Path | None, package_paths: tuple[Path, ...],
             allowed: list[tuple[tuple[str, str], str]]) -> str:
    """The cell file's text; its file paths relative to ``out_dir``; ``allowed`` the pairs of
    ``[collision] allowed`` with the comment written after each."""
    from .kinematics.derive import figure

    filled = like is not None
    lines = [f"# Written by `fiberpost cell new` from {robot_path.name}: the robot part is derived from the",
             "# URDF and verified (forward kinematics against pinocchio, 200 random configurations,",
             f"# worst {figure(position)} m, rotation {figure(rotation)}; the URDF's axes square within "
             f"{figure(fit.angle_off)} rad, {figure(fit.length_off)} m)."]
    if filled:
        lines += [f"# Everything else is taken from the cell {example.get('name', like.stem)!r} ({like.name})."]
    else:
        lines += ["# Every line marked TO FILL holds the kr210-mandrel cell's value as an example: put in your",
                  "# cell's value and delete the mark. The cell does not load while marks are left;",
                  f"# `fiberpost cell check {out.name}` lists them."]
    description = (f"{robot_name} (from {robot_path.name})"
                   + (f", the rest as in {example.get('name', like.stem)}" if filled else ""))
    lines += ["", f"name = {_value(out.stem)}", f"description = {_value(description)}", ""]
    robot: dict[str, Any] = {"urdf": urdf_ref, "flange": chain.flange, "joints": list(chain.joints), "ik": "opw",
                             "base": example.get("robot", {}).get("base", {"xyz": [0, 0, 0], "abc": [0, 0, 0]})}
    if package_paths:
        robot["package_paths"] = [_relative(Path(p).resolve(), out_dir) for p in package_paths]
    if payload is not None:
        robot["payload_kg"] = payload
    lines += _table("robot", robot, fill=set() if filled else {"base"})
    if payload is None:
        lines.insert(-1, "# payload_kg = ...   (the robot's rated payload, kg, not known for this URDF: give it so "
                         "that `cell check` compares [tool] mass_kg with it)")
    opw_table = {k: round(getattr(opw, k) * 1000.0, 9) + 0.0 for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4")}
    opw_table["offsets"] = [round(math.degrees(o), 9) + 0.0 for o in opw.offsets]
    opw_table["signs"] = [int(s) for s in opw.signs]
    flange_rotation = tuple(round(math.degrees(a), 9) + 0.0 for a in opw.flange_rotation)
    if any(flange_rotation):
        opw_table["flange_rotation"] = list(flange_rotation)
    lines += _table("robot.opw", opw_table, fill=set())
    for name in _LIKE_TABLES:
        table = example.get(name)
        if not isinstance(table, dict):
            continue
        table = _rebased(name, table, example_dir, out_dir)
        if name == "drive" and any(isinstance(v, dict) for v in table.values()):
            # The drives per axis of the positioner's axes: the track is not carried over, nor its drive.
            for axis, entry in table.items():
                if isinstance(entry, dict) and axis.startswith("E"):
                    lines += _table(f"drive.{axis}", entry, fill=set() if filled else set(entry))
            continue
        if name == "controller":
            # The names per language as tables of their own after [controller]'s keys: [controller.rapid].
            languages = [k for k in PROGRAM_LANGUAGES if isinstance(table.get(k), dict)]
            lines += _table(name, {k: v for k, v in table.items() if k not in languages},
                            fill=set() if filled else set(table) - set(languages))
            for language in languages:
                lines += _table(f"{name}.{language}", table[language],
                                fill=set() if filled else set(table[language]))
            continue
        if name == "collision":
            table = {k: v for k, v in table.items() if k != "allowed"}
        lines += _table(name, table, fill=set() if filled else set(table),
                        extra=_allowed_lines(allowed) if name == "collision" else ())
        if name == "part":
            lines += _limits(limits, example.get("limits", {}), filled)
    if "part" not in example:
        lines += _limits(limits, example.get("limits", {}), filled)
    toml = "\n".join(lines).rstrip("\n") + "\n"
    tomllib.loads(toml)                               # what was written reads back as TOML
    return toml


def _kept_allowed(example: dict[str, Any], like: Path | None, out: Path) -> list[tuple[tuple[str, str], str]]:
    """The allowed pairs a user gave: those of the --like cell and of the cell being rewritten (``out``, when
    it exists), each with where it came from (the first that gives it). Pairs an earlier ``cell new`` found by
    sampling (written with its reasons) are not the user's: they are sampled again for this robot, never
    carried over from another."""
    kept = []
    sources = [(like, example)] if like is not None else []
    sources += [(out, None)] if out.is_file() else []
    for path, raw in sources:
        try:
            text = path.read_text(encoding="utf-8")
            raw = tomllib.loads(text) if raw is None else raw
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        sampled = _sampled_pairs(text)
        pairs = raw.get("collision", {}).get("allowed", []) if isinstance(raw.get("collision"), dict) else []
        for pair in pairs if isinstance(pairs, list) else []:
            if (isinstance(pair, list) and len(pair) == 2 and all(isinstance(n, str) for n in pair)
                    and frozenset(pair) not in sampled):
                kept.append(((pair[0], pair[1]), f"given in {path.name}"))
    return kept


def _sampled_pairs(text: str) -> set[frozenset[str]]:
    """The pairs of a cell file's ``allowed`` that ``cell new`` wrote with the reason sampling gave them
    (:data:`fiberpost.allowed.SAMPLED_WORDS`)."""
    from .allowed import SAMPLED_WORDS

    reasons = "|".join(re.escape(words) for words in SAMPLED_WORDS.values())
    pair = re.compile(rf'^\s*\[\s*"([^"]+)"\s*,\s*"([^"]+)"\s*\]\s*,?\s*#\s*({reasons})')
    found = (pair.match(line) for line in text.splitlines())
    return {frozenset(m.group(1, 2)) for m in found if m}


def _allowed_entries(draft: Path, kept: list[tuple[tuple[str, str], str]]) -> list[tuple[tuple[str, str], str]]:
    """The pairs ``cell new`` allows, with why: the sampled collision matrix of the draft cell
    (:func:`fiberpost.allowed.collision_matrix`), then the user's own pairs (``kept``) that name bodies of
    this cell."""
    from .allowed import collision_matrix
    from .cell import read_cell
    from .collision import scene_for

    cell = read_cell(draft, allow_to_fill=True)
    try:
        matrix = collision_matrix(cell)
        scene = scene_for(cell)
    except CellError:        # geometry fiberpost cannot read: `cell check` names it; the user's pairs are kept
        return kept
    out = [(record.pair, record.why()) for record in (matrix.pairs if matrix is not None else ())]
    seen = {frozenset(pair) for pair, _ in out}
    names = {b.name for b in scene.bodies} | {"floor"} if scene is not None else set()
    for pair, why in kept:
        if frozenset(pair) not in seen and set(pair) <= names:
            out.append((pair, why))
            seen.add(frozenset(pair))
    return out


def _allowed_lines(allowed: list[tuple[tuple[str, str], str]]) -> list[str]:
    """``allowed = [...]`` over several lines, each pair followed by why it is allowed."""
    if not allowed:
        return []
    width = max(len(_value(list(pair))) for pair, _ in allowed) + 1
    body = [f"    {(_value(list(pair)) + ','):<{width}}   # {why}" for pair, why in allowed]
    from .allowed import SAMPLES

    return [f"# Pairs never checked: found by sampling {SAMPLES + 1} poses (`fiberpost cell check` shows them), "
            "and yours.",
            "allowed = [", *body, "]"]


def _robot_names(root: ET.Element) -> list[str]:
    """The names that tell who made a robot: the URDF's robot name, then its packages' (package://NAME/)."""
    names = [root.get("name") or ""]
    for element in root.iter("mesh"):
        found = re.match(r"package://([^/]+)/", element.get("filename") or "")
        if found and found.group(1) not in names:
            names.append(found.group(1))
    return [n for n in names if n]


def cell_warnings(names: list[str], payload_kg: float | None, tool_mass_kg: float, vendor: str | None) -> list[str]:
    """What ``cell new`` and ``cell check`` warn of (the cell still loads and plans): a head heavier than the
    robot's rated payload, and a ``[controller] vendor`` whose language is not the robot maker's."""
    from .makers import MAKERS, maker_of

    out = []
    if payload_kg is not None and tool_mass_kg > payload_kg:
        out.append(f"[tool] mass_kg {tool_mass_kg:g} kg exceeds the robot's payload ([robot] payload_kg "
                   f"{payload_kg:g} kg)")
    maker = maker_of(names)
    if vendor in ("kuka", "abb") and maker is not None and maker != vendor:
        language = {"kuka": "KRL for a KUKA controller", "abb": "RAPID for an ABB controller"}[vendor]
        out.append(f"[controller] vendor = {vendor!r}, but the robot is a {MAKERS[maker]} arm ({names[0]}): the "
                   f"programs are {language}")
    return out


def _relative(path: Path, folder: Path) -> str:
    return os.path.relpath(path, folder).replace(os.sep, "/")


def _raw_cell(like: Path | None) -> tuple[dict[str, Any], Path]:
    """The raw TOML of the cell given with --like, or of the bundled kr210-mandrel (the examples)."""
    from .resources import resolve_cell

    path = resolve_cell(like if like is not None else "kr210-mandrel")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")), path.resolve().parent
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CellError(f"{path}: cannot be read as TOML: {exc}") from None


def _rebased(name: str, table: dict[str, Any], old_dir: Path, new_dir: Path) -> dict[str, Any]:
    """A table whose file paths (relative to the old cell file) are made relative to the new one."""
    out = dict(table)
    for key in list(out):
        if (name, key) in _PATH_KEYS and isinstance(out[key], str):
            out[key] = _relative((old_dir / out[key]).resolve(), new_dir)
    if name == "collision" and isinstance(out.get("fixtures"), list):
        out["fixtures"] = [dict(f, mesh=_relative((old_dir / f["mesh"]).resolve(), new_dir))
                           if isinstance(f, dict) and isinstance(f.get("mesh"), str) else f for f in out["fixtures"]]
    return out


def _limits(urdf: list[dict[str, Any]], example: dict[str, Any], filled: bool) -> list[str]:
    """[limits]: A1..A6 ranges and velocities from the URDF (the example's where the URDF has none, marked),
    accelerations, E1 and a second positioner axis's E2 from the example cell (marked unless it came with
    --like)."""
    lines = [f"# {_ABOUT['limits']}", "[limits]"]
    for k, entry in enumerate(urdf):
        axis = f"A{k + 1}"
        given = example.get(axis) if isinstance(example.get(axis), dict) else {}
        values = {key: entry[key] if entry[key] is not None else given.get(key, 0.0)
                  for key in ("min", "max", "velocity")}
        values["acceleration"] = given.get("acceleration", 0.0)
        missing = [key for key in ("min", "max", "velocity") if entry[key] is None]
        if not filled or "acceleration" not in given:
            missing.append("acceleration")
        lines.append(f"{axis} = {_value(values)}" + (f"   {TO_FILL}: {', '.join(missing)}" if missing else ""))
    e1 = example.get("E1", {"min": -270, "max": 270, "velocity": 90.0, "acceleration": 120.0})
    lines.append(f"E1 = {_value(e1)}" + ("" if filled else f"   {TO_FILL}"))
    for axis in ("E2",):              # a second positioner axis of the example's (its [[positioner.axes]] come too)
        if isinstance(example.get(axis), dict):
            lines.append(f"{axis} = {_value(example[axis])}" + ("" if filled else f"   {TO_FILL}"))
    return lines + [""]


def _table(name: str, table: dict[str, Any], fill: set[str], extra: Any = ()) -> list[str]:
    """A TOML table: simple values and inline tables first (then the lines ``extra``), arrays of tables after;
    ``fill`` keys marked."""
    about = _ABOUT.get(name, _ABOUT["drive.axis"] if name.startswith("drive.") else None)
    lines = [f"# {about}"] if about else []
    lines.append(f"[{name}]")
    later: list[str] = []
    for key, value in table.items():
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for item in value:
                later += ["", f"[[{name}.{key}]]"]
                later += [f"{k} = {_value(v)}" + (f"   {TO_FILL}" if key in fill else "") for k, v in item.items()]
            continue
        lines.append(f"{_key(key)} = {_value(value)}" + (f"   {TO_FILL}" if key in fill else ""))
    return lines + list(extra) + later + [""]


def _key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_\-]+", key) else json.dumps(key)


def _value(value: Any) -> str:
    """A value in TOML: numbers as Python writes them (no exponent for ordinary figures), strings quoted,
    lists and inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if value.is_integer() and abs(value) < 1e15:
            return f"{value:.1f}"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {value!r}")


def check_cell(spec: str) -> tuple[list[str], list[str], list[str], list[str]]:
    """What ``fiberpost cell check`` prints: (what the cell holds, lines still to fill, problems, warnings)."""
    from .cell import CellProblems
    from .cellload import load_cell
    from .resources import resolve_cell

    path = resolve_cell(spec)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return [], [], [f"{path}: cannot be read: {exc}"], []
    marks = [f"{path} line {n}: {key}" for n, key in to_fill(text)]
    try:
        cell = load_cell(path, allow_to_fill=True, collect=True)
    except CellProblems as exc:
        return [], marks, exc.problems, []
    except CellError as exc:
        return [], marks, [str(exc)], []
    found, problems = describe(cell)
    problems += _program_problems(cell)
    try:
        names = _robot_names(ET.parse(cell.urdf).getroot())
    except (OSError, ET.ParseError):
        names = []
    warnings = [f"{path}: {w}" for w in cell_warnings(names, cell.payload, cell.tool_mass,
                                                      cell.controller.get("vendor"))]
    return found, marks, problems, warnings


_STREAM_KEYS = ("node_id", "cycle_ms", "encoder_counts", "max_tcp_deviation_mm")


def _stream_problems(cell) -> list[str]:
    """What the CAN streams' settings refuse (resolution, following error window, identifiers), for every
    drive whose table has the keys its stream needs (a rotary axis's gear_ratio, a linear one's lead_mm)."""
    from .canbus.stream import settings_for

    problems = []
    for drive in cell.drives:
        keys = _STREAM_KEYS + (("lead_mm",) if drive.linear else ("gear_ratio",))
        if any(drive.get(key) is None for key in keys):
            continue
        try:
            settings_for(cell, axis=drive.axis)
        except FiberpostError as exc:
            problems.append(str(exc))
    return problems


def _program_problems(cell) -> list[str]:
    """What `post` would refuse in the cell's programs (the vendor, program and signal names, the output
    numbers: :func:`fiberpost.post.check_names`) for the vendor's language and every language the cell gives
    names of its own for ([controller.rapid]), so that `cell check` says it before anything is planned."""
    from .canbus.stream import check_program_drives
    from .post import check_names

    problems = []
    for target in [None, *(t for t in PROGRAM_LANGUAGES if t in cell.controller)]:
        try:
            if target is not None or "vendor" in cell.controller:
                check_program_drives(cell)
            check_names(cell, target, tows=cell.head is not None)
        except FiberpostError as exc:
            if str(exc) not in problems:
                problems.append(str(exc))
    return problems


def describe(cell) -> tuple[list[str], list[str]]:
    """Lines that say what a loaded cell holds, and the problems met on the way (meshes, the task)."""
    from .kinematics.derive import RobotChain, verify_opw

    mm = lambda v: "[" + ", ".join(f"{x:g}" for x in np.round(np.asarray(v) * 1000, 3)) + "]"  # noqa: E731
    deg = lambda v: "[" + ", ".join(f"{x:g}" for x in np.round(np.degrees(np.asarray(v)), 4)) + "]"  # noqa: E731
    from .geometry import matrix_to_euler_zyx

    lines = [f"cell {cell.name}: {cell.description}" if cell.description else f"cell {cell.name}",
             f"file: {cell.path}"]
    problems: list[str] = []
    joints = ", ".join(f"{a}={j}" for a, j in zip(cell.axes, cell.joints))
    lines.append(f"robot: {cell.urdf.name}, flange {cell.flange}, joints {joints}, kinematics {cell.ik}"
                 + (f", payload {cell.payload:g} kg" if cell.payload is not None else ""))
    if cell.opw is not None:
        p = cell.opw
        lines.append("  OPW: " + ", ".join(f"{k} {getattr(p, k) * 1000:g}" for k in ("a1", "a2", "b", "c1", "c2", "c3",
                                                                                    "c4"))
                     + f" mm; offsets {deg(p.offsets)} deg; signs {[int(s) for s in p.signs]}"
                     + (f"; flange_rotation {deg(p.flange_rotation)} deg" if any(p.flange_rotation) else ""))
        try:
            position, _ = verify_opw(cell.urdf, RobotChain("", cell.flange, cell.joints), p)
            lines.append(f"  matches the URDF's forward kinematics (200 random configurations, worst {position:.1e} m)")
        except (ValueError, RuntimeError, CellError) as exc:
            problems.append(f"[robot] urdf: {exc}")
        arm = p.c2 + math.hypot(p.a2, p.c3)
        lines.append(f"  reach: the wrist centre up to {arm:.3f} m from axis 2; the flange up to "
                     f"{p.a1 + abs(p.b) + arm + p.c4:.3f} m from axis 1")
    elif cell.planar is not None:
        arm = cell.planar
        lines.append(f"  planar 2R: l1 {arm.l1 * 1000:g} mm, l2 {arm.l2 * 1000:g} mm; reach {arm.l1 + arm.l2:.3f} m")
    lines.append(f"  base: {mm(cell.robot_base[:3, 3])} mm, abc {deg(matrix_to_euler_zyx(cell.robot_base[:3, :3]))} deg")
    lines.append("limits:       min deg   max deg   deg/s   deg/s^2")
    for limit in cell.limits:
        a = limit.name
        lines.append(f"  {a:<6} {to_user(a, limit.min):10.3f} {to_user(a, limit.max):9.3f} "
                     f"{to_user(a, limit.velocity):7.2f} {to_user(a, limit.acceleration):9.2f}"
                     + ("    (mm, mm/s, mm/s^2)" if is_linear(a) else ""))
    lines.append(f"positioner: axis {cell.positioner_axis}, a {cell.positioner_a * 1000:g} mm, d "
                 f"{cell.positioner_d * 1000:g} mm, base {mm(cell.positioner_base[:3, 3])} mm, abc "
                 f"{deg(matrix_to_euler_zyx(cell.positioner_base[:3, :3]))} deg")
    for before, axis in zip(cell.positioner_axes, cell.positioner_axes[1:]):
        lines.append(f"  {axis.name}: about {axis.axis}, offset {mm(axis.offset[:3, 3])} mm, abc "
                     f"{deg(matrix_to_euler_zyx(axis.offset[:3, :3]))} deg from {before.name}")
    if cell.track is not None:
        track = cell.track
        lines.append(f"track: {track.name} carries the robot's base along [{', '.join(f'{x:g}' for x in np.round(track.direction, 6))}] "
                     f"from {mm(track.origin)} mm; grid step {track.step * 1000:g} mm")
    lines.append(f"tool: TCP {mm(cell.tcp[:3, 3])} mm from the flange, abc {deg(matrix_to_euler_zyx(cell.tcp[:3, :3]))}"
                 f" deg; {cell.tool_mass:g} kg, centre of gravity {mm(cell.tool_cog)} mm")
    if cell.part is not None:
        part = cell.part
        lines.append(f"part: {part.shape}" + (f" {part.mesh.name}" if part.mesh is not None else "")
                     + f", radius {part.radius * 1000:g} mm"
                     + (f", length {part.length * 1000:g} mm" if part.shape != "sphere" else ""))
    if cell.head is not None:
        h = cell.head
        lines.append(f"head: {h.tows} tows of {h.tow_width * 1000:g} mm; knife {h.cut_to_nip * 1000:g} mm and feed "
                     f"{h.add_to_nip * 1000:g} mm before the nip, acting {h.cut_delay * 1000:g} / "
                     f"{h.add_delay * 1000:g} ms after their outputs, at {h.cut_speed_max * 1000:g} mm/s at most "
                     f"({h.cut_window * 1000:g} mm either side); shortest tow {h.min_tow * 1000:g} mm; lead-out "
                     f"{h.lead_out * 1000:g} mm"
                     + (f"; outputs from {cell.controller['tow_outputs']}" if "tow_outputs" in cell.controller else
                        "; no [controller] tow_outputs (post refuses a course with tows)"))
    if cell.controller:
        lines.append(_controller_text(cell))
    if cell.heater is not None:
        lines.append(f"heater: output {cell.heater.output}, command {cell.heater.at_layup_speed:g} at the lay-up "
                     "speed, in proportion to the head's speed over the part")
    if cell.cam_frame is not None:
        lines.append(f"CAM frame (courses placed by it): {mm(cell.cam_frame[:3, 3])} mm, abc "
                     f"{deg(matrix_to_euler_zyx(cell.cam_frame[:3, :3]))} deg in the workpiece frame")
    from .drives import positioner_only

    for drive in () if positioner_only(cell.drives) else cell.drives:
        kind = (f"lead {drive.get('lead_mm')!r} mm, load {drive.get('load_mass_kg')!r} kg" if drive.linear else
                f"gear {drive.get('gear_ratio')!r}, load {drive.get('load_inertia_kgm2')!r} kg m^2")
        lines.append(f"drive {drive.where} of {drive.axis}: node {drive.get('node_id')!r}, {kind}; "
                     + ("the axis is on this drive (its CAN stream)" if cell.on_canopen(drive.axis) else
                        "the controller drives the axis (the table serves cosim, can and run --can)"))
    problems += _stream_problems(cell)
    try:
        from .collision import scene_for

        scene = scene_for(cell)
    except CellError as exc:
        problems.append(str(exc))
        scene = None
    if scene is None:
        lines.append("collision: no geometry (nothing is collision-checked)")
    else:
        bodies = []
        for body in scene.bodies:
            shape = body.shape if body.shape != "mesh" else f"mesh of {len(body.size['triangles'])} triangles"
            bodies.append(f"{body.name} ({shape})")
        lines.append(f"collision: clearance {scene.clearance * 1000:g} mm; {len(bodies)} bodies: " + ", ".join(bodies))
        matrix_lines, matrix_problems = collision_matrix_text(cell)
        lines += matrix_lines
        problems += matrix_problems
    lines += frozen_text(cell)
    if cell.default_task is not None:
        from .task import read_task

        try:
            task = read_task(cell.default_task)
            lines.append(f"default task: {cell.default_task.name}, {len(task)} frames")
        except FiberpostError as exc:      # a TaskError names the file and the line
            problems.append(str(exc))
    return lines, problems


def _controller_text(cell) -> str:
    """What ``cell check`` says of [controller]: the vendor and its language, the program name, and the
    languages with names of their own ([controller.rapid])."""
    vendor = cell.controller.get("vendor")
    language = {"kuka": "KRL", "abb": "RAPID"}.get(str(vendor).lower())
    text = "controller: " + (f"{vendor} ({language})" if language else "no vendor (no program unless --target)")
    if cell.controller.get("program") is not None:
        text += f", program {cell.controller['program']}"
    for target in PROGRAM_LANGUAGES:
        own = cell.controller.get(target)
        if isinstance(own, dict):
            text += f"; [controller.{target}] gives the {target.upper()} names of {', '.join(own)}"
    return text


def collision_matrix_text(cell) -> tuple[list[str], list[str]]:
    """What ``cell check`` says of the collision matrix: every pair never checked and why (adjacent, allowed
    for its sampled distances, given), and as problems the pairs closer than the clearance in every sampled
    pose that the cell does not allow (every pose would collide), each with how to allow it."""
    from .allowed import ADJACENT, GIVEN, PairRecord, collision_matrix, given_ranges

    try:
        matrix = collision_matrix(cell)
    except CellError as exc:
        return [], [str(exc)]
    if matrix is None:
        return [], []
    given = {frozenset(p): tuple(p) for p in cell.collision.get("allowed", [])}
    lines = [f"  collision matrix ({matrix.poses} sampled poses, `fiberpost cell new` finds it):"]
    problems = []
    found = set()
    for record in matrix.pairs:
        key = frozenset(record.pair)
        found.add(key)
        a, b = record.pair
        if record.reason == ADJACENT:
            lines.append(f"    {a} / {b}: {record.why()}, never checked")
        elif key in given:
            lines.append(f"    {a} / {b}: allowed, {record.why()}")
        else:
            problems.append(f"[collision] allowed: {a} / {b} is closer than the {matrix.clearance * 1000:g} mm "
                            f"clearance in every one of {matrix.poses} sampled poses ({record.why()}), so every pose "
                            f"collides; allow it: [collision] allowed = [[{_value(a)}, {_value(b)}]]")
    rest = [pair for key, pair in given.items() if key not in found]
    ranges = given_ranges(cell, rest)
    for a, b in rest:
        closest, farthest = ranges.get(frozenset((a, b)), (math.nan, math.nan))
        lines.append(f"    {a} / {b}: allowed, {PairRecord((a, b), GIVEN, closest, farthest).why()}")
    return lines, problems


def frozen_text(cell) -> list[str]:
    """A note per moving URDF joint that no axis and no ``<mimic>`` drives, naming the links that stay where
    the zero pose puts them (in the collision model, the replay and the FK): a closed linkage, say, whose
    loop a URDF's tree cannot close."""
    from .kinematics.links import read_chain

    chain = read_chain(cell.urdf)
    out = []
    for joint in chain.frozen(cell.joints):
        links = sorted(link for link in chain.joints if joint in chain.path(link))
        out.append(f"note: URDF joint {joint.name!r} is driven by no axis and no <mimic>: link(s) {', '.join(links)} "
                   "stay frozen at its zero (a closed linkage a <mimic> cannot express?); give the joint a <mimic> "
                   "of the joint that drives it if it follows one")
    return out
