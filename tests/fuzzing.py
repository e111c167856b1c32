"""Property-based fuzzing of every reader: any input gives a result or a FiberpostError, nothing else.

Each reader gets inputs made by hypothesis from a valid file of its kind: lines
dropped, repeated or swapped, fields replaced by other numbers (nan, inf,
huge, negative, zero), by words or by nothing, bytes flipped, the file cut
short, or arbitrary text and bytes. Shared by ``tests/test_fuzz.py`` (a few
hundred cases per reader in CI) and ``benchmarks/fuzz_readers.py`` (10,000
and more).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Callable

from hypothesis import strategies as st

from fiberpost.errors import FiberpostError
from fiberpost.resources import cells_dir

SNAPSHOTS = Path(__file__).parent / "snapshots"
KR210 = cells_dir() / "kr210-mandrel"

_NUMBERS = st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e-300", "0", "-0", "-1", "1e999", "0x10",
                            "1_000", "", " ", "12abc", "--1", "1e", ".", "+", "None", "true"])
_WORDS = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)


def _field(value: str) -> st.SearchStrategy[str]:
    return st.one_of(_NUMBERS, _WORDS, st.floats(allow_nan=True, allow_infinity=True).map(repr),
                     st.just(value))


@st.composite
def mutated_text(draw, base: str, separator: str = ",") -> str:
    """A valid text file changed in a few places, line- and field-wise."""
    lines = base.splitlines()
    for _ in range(draw(st.integers(0, 4))):
        if not lines:
            break
        kind = draw(st.sampled_from(["drop", "repeat", "swap", "field", "cut", "garbage", "fields"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "drop":
            del lines[i]
        elif kind == "repeat":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "field":
            fields = lines[i].split(separator)
            k = draw(st.integers(0, len(fields) - 1))
            fields[k] = draw(_field(fields[k]))
            lines[i] = separator.join(fields)
        elif kind == "fields":
            fields = lines[i].split(separator)
            lines[i] = separator.join(fields[:draw(st.integers(0, len(fields) + 1))] + draw(st.lists(_NUMBERS, max_size=2)))
        elif kind == "cut":
            lines = lines[:i + 1]
            lines[-1] = lines[-1][:draw(st.integers(0, len(lines[-1])))]
        else:
            lines.insert(i, draw(_WORDS))
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n", "\n\n"]))


@st.composite
def mutated_bytes(draw, base: bytes) -> bytes:
    """A valid binary file with bytes flipped, cut short or spliced."""
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 6))):
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        kind = draw(st.sampled_from(["flip", "cut", "splice"]))
        if kind == "flip":
            data[i] = draw(st.integers(0, 255))
        elif kind == "cut":
            del data[i:]
        else:
            data[i:i] = draw(st.binary(max_size=16))
    return bytes(data)


def any_input(text: st.SearchStrategy[str]) -> st.SearchStrategy[bytes]:
    """Mostly mutations of a valid file, sometimes arbitrary text or bytes."""
    return st.one_of(text.map(lambda t: t.encode("utf-8", "surrogatepass")),
                     st.text(max_size=200).map(lambda t: t.encode("utf-8", "surrogatepass")),
                     st.binary(max_size=200))


def only_fiberpost_errors(read: Callable[[Path], object], data: bytes, name: str) -> None:
    """Run ``read`` on a file holding ``data``; anything but a result or a FiberpostError fails the case."""
    with tempfile.TemporaryDirectory(prefix="fiberpost-fuzz-") as tmp:
        path = Path(tmp) / name
        path.write_bytes(data)
        try:
            read(path)
        except FiberpostError:
            pass


# The readers, each with its valid input ------------------------------------------------------------------

def _cell_text() -> str:
    text = (cells_dir() / "kr210-mandrel.toml").read_text()
    return text.replace('"kr210-mandrel/', f'"{KR210.as_posix()}/')


def read_cell(path: Path) -> object:
    from fiberpost.cellload import load_cell
    from fiberpost.collision import scene_for

    cell = load_cell(path, check_kinematics=False)
    return scene_for(cell)


def read_urdf(path: Path) -> object:
    """A cell whose URDF is the fuzzed file: parsed, checked against the cell, its collision bodies built."""
    from fiberpost.cellload import load_cell
    from fiberpost.collision import scene_for

    cell_file = path.with_suffix(".toml")
    cell_file.write_text(_cell_text().replace(f'"{KR210.as_posix()}/kr210_r2700_2.urdf"', f'"{path.as_posix()}"'))
    return scene_for(load_cell(cell_file, check_kinematics=True))


def new_cell(path: Path) -> object:
    """``fiberpost cell new`` on the fuzzed URDF or xacro: derived, verified and written as text."""
    from fiberpost.cellfile import new_cell as make

    return make(path, path.with_suffix(".toml"))


XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://wiki.ros.org/xacro" name="two">
  <xacro:property name="reach" value="0.5"/>
  <xacro:macro name="arm" params="prefix">
    <link name="${prefix}base"/><link name="${prefix}l1"/>
    <joint name="${prefix}j1" type="revolute"><parent link="${prefix}base"/><child link="${prefix}l1"/>
      <origin xyz="0 0 ${reach}" rpy="0 0 0"/><axis xyz="0 0 1"/>
      <limit lower="${-pi}" upper="${pi}" effort="0" velocity="2"/></joint>
  </xacro:macro>
  <xacro:arm prefix=""/>
</robot>
"""


def read_task(path: Path) -> object:
    from fiberpost.task import read_task as read

    return read(path)


def read_trajectory(path: Path) -> object:
    from fiberpost.trajectory import read_trajectory_csv

    return read_trajectory_csv(path, ("A1", "A2", "A3", "A4", "A5", "A6", "E1"))


def read_ply_csv(path: Path) -> object:
    from fiberpost.ply import read_ply

    return read_ply(path)


def read_ply_folder(path: Path) -> object:
    """A ply folder of two courses, the second the fuzzed file."""
    from fiberpost.ply import read_ply

    folder = path.parent / "ply"
    folder.mkdir()
    (folder / "1.csv").write_text((KR210 / "helix45.csv").read_text())
    path.rename(folder / f"2{path.suffix}")
    return read_ply(folder)


def read_can(path: Path) -> object:
    from fiberpost.canbus.files import read_stream

    return read_stream(path)


def _ply_csv() -> str:
    rows = (KR210 / "helix45.csv").read_text().splitlines()
    out = ["course,event," + rows[0]]
    for name in ("a", "b"):
        body = rows[1:12]
        out += [f"{name},{'feed' if n == 0 else 'cut' if n == len(body) - 1 else ''},{r}" for n, r in enumerate(body)]
    return "\n".join(out) + "\n"


def _apt() -> str:
    from fiberpost.task import read_task_csv

    lines = ["PARTNO/HELIX", "UNITS/MM", "MULTAX/ON", "FEDRAT/30000,MMPM", "RAPID", "GOTO/0,0,500,0,0,1"]
    for f in read_task_csv(KR210 / "helix45.csv").frames[:20]:
        p, z = f[:3, 3] * 1000, f[:3, 2]
        lines.append(f"GOTO/{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},{z[0]:.6f},{z[1]:.6f},{z[2]:.6f}")
    return "\n".join(lines + ["FINI"]) + "\n"


def _point_normal() -> str:
    from fiberpost.ply import course_csv, mandrel_helix

    return course_csv(mandrel_helix(20)).replace("tx,ty,tz", "tx,ty,tz,feed").replace(
        "\n", ",500\n").replace("feed,500", "feed", 1)


def _can_log(suffix: str) -> bytes:
    from fiberpost.canbus.files import write_stream
    from fiberpost.canbus.stream import build_stream, settings_for
    from fiberpost.cellload import load_cell
    from fiberpost.trajectory import Trajectory

    cell = load_cell(cells_dir() / "kr210-mandrel.toml", check_kinematics=False)
    traj = read_trajectory(SNAPSHOTS / "kr210-mandrel-trajectory.csv")
    short = Trajectory(traj.axes, traj.t[:5], traj.task_index[:5], traj.q[:5])
    frames, _ = build_stream(short, settings_for(cell))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"s{suffix}"
        write_stream(path, frames[:60])
        return path.read_bytes()


def readers() -> dict[str, tuple[Callable[[Path], object], st.SearchStrategy[bytes], str]]:
    """Every reader: (function, inputs, file name)."""
    return {
        "cell TOML": (read_cell, any_input(mutated_text(_cell_text(), "=")), "cell.toml"),
        "URDF": (read_urdf, any_input(mutated_text((KR210 / "kr210_r2700_2.urdf").read_text(), '"')), "robot.urdf"),
        "task CSV": (read_task, any_input(mutated_text((KR210 / "helix45.csv").read_text())), "task.csv"),
        "APT CL": (read_task, any_input(mutated_text(_apt())), "course.cl"),
        "point-normal CSV": (read_task, any_input(mutated_text(_point_normal())), "course.csv"),
        "trajectory CSV": (read_trajectory,
                           any_input(mutated_text((SNAPSHOTS / "kr210-mandrel-trajectory.csv").read_text())),
                           "trajectory.csv"),
        "ply CSV": (read_ply_csv, any_input(mutated_text(_ply_csv())), "ply.csv"),
        "ply folder": (read_ply_folder, any_input(mutated_text((KR210 / "helix45.csv").read_text())), "course.csv"),
        "CAN .log": (read_can, any_input(mutated_text(_can_log(".log").decode(), " ")), "s.log"),
        "CAN .asc": (read_can, any_input(mutated_text(_can_log(".asc").decode(), " ")), "s.asc"),
        "CAN .blf": (read_can, st.one_of(mutated_bytes(_can_log(".blf")), st.binary(max_size=300)), "s.blf"),
        "cell new URDF": (new_cell, any_input(mutated_text((KR210 / "kr210_r2700_2.urdf").read_text(), '"')),
                          "robot.urdf"),
        "cell new xacro": (new_cell, any_input(mutated_text(XACRO, '"')), "robot.xacro"),
    }


# Names that reach the programs (issue 23) ------------------------------------------------------------------

def hostile_names() -> st.SearchStrategy[str]:
    """Program, cell and signal names: legal identifiers, the languages' reserved words and the programs' own
    names in any case, and text with the characters that end a statement or a line in KRL and RAPID."""
    from fiberpost.post import names

    words = sorted(names.KRL_RESERVED | names.KRL_OWN | names.RAPID_RESERVED | names.RAPID_OWN)
    return st.one_of(
        st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,34}", fullmatch=True),
        st.sampled_from(words + ["XP1", "jP2", "XAPPROACH", "jRetract"]).flatmap(
            lambda w: st.sampled_from([w, w.lower(), w.capitalize()])),
        st.text(alphabet=st.sampled_from(list("AZaz09_$;!{}, \n\r\t\x00\x0b\x1b\u2028#&.'\"")), min_size=1,
                max_size=30),
        st.text(min_size=1, max_size=30))
