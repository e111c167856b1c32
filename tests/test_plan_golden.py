"""The bundled one-axis cells plan byte for byte as they did before the planner learnt several redundant axes
(issue 26): dp.csv, trajectory.csv and report.json of ``fiberpost plan CELL`` against the files stored in
tests/snapshots/plans (written by the commit before that change; report.json's ``timing_s``, wall-clock
figures, left out on both sides)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cli_helper import fiberpost

GOLDEN = Path(__file__).parent / "snapshots" / "plans"
CELLS = ("planar-2r", "kr210-mandrel", "irb2400-mandrel")


def _without_timing(text: str) -> str:
    stripped = re.sub(r'"timing_s": \{[^}]*\}', '"timing_s": {}', text)
    assert stripped != text, "report.json has no timing_s record"
    return stripped


@pytest.mark.parametrize("name", CELLS)
def test_one_axis_cell_plans_byte_identical_to_before(tmp_path, name):
    out = tmp_path / "out"
    run = fiberpost("plan", name, "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    for file in ("dp.csv", "trajectory.csv"):
        assert (out / file).read_bytes() == (GOLDEN / name / file).read_bytes(), f"{name}: {file} changed"
    assert _without_timing((out / "report.json").read_text()) == (GOLDEN / name / "report.json").read_text(), \
        f"{name}: report.json changed"
