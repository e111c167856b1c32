"""replay.html of a course with tows: every laid piece of tow a band on the part where CAM put it, the course and
the bands drawn whole from the first frame on, and a first view that frames the part clear of the positioner."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import fiberpost as fp
from fiberpost.cell import Cell
from fiberpost.cellload import load_cell
from fiberpost.collision import scene_for
from fiberpost.kinematics.chain import positioner_pose, workpiece_in_world
from fiberpost.replay import BAND_LIFT, Piece, replay_html, tow_band
from fiberpost.resources import cells_dir
from fiberpost.tows import TowEnd, arc_length, tow_ends, tow_pieces
from fiberpost.trajectory import read_trajectory_csv

SNAPSHOT = Path(__file__).parent / "snapshots" / "kr210-mandrel-trajectory.csv"
CUT_FRAMES = [30, 34, 38, 42, 46, 50, 54]      # tow k + 1 cut at CUT_FRAMES[k]; tow 8 runs through
ADDED_AGAIN = 70                               # tows 1 and 2 added again here
ON_COURSE = 1e-6                               # m, a band's vertex from where the course and the offset put it
TARGET = 1e-5                                  # m, the page's numbers are rounded to 0.01 mm


def states() -> np.ndarray:
    on = np.ones((100, 8), dtype=bool)
    for k, frame in enumerate(CUT_FRAMES):
        on[frame:, k] = False
    on[ADDED_AGAIN:, :2] = True
    return on


@pytest.fixture(scope="module")
def cell(tmp_path_factory) -> Cell:
    """The bundled kr210 mandrel cell: an 8-tow head of 6.35 mm tows."""
    cell = load_cell(cells_dir() / "kr210-mandrel.toml")
    assert cell.head is not None and cell.head.tows == 8 and cell.head.tow_width == pytest.approx(0.00635)
    return cell


@pytest.fixture(scope="module")
def task(cell):
    return dataclasses.replace(fp.read_task(cells_dir() / "kr210-mandrel" / "helix45.csv"), tows=states())


@pytest.fixture(scope="module")
def trajectory(cell):
    return read_trajectory_csv(SNAPSHOT, cell.axes)


@pytest.fixture(scope="module")
def page(cell, task, trajectory) -> str:
    return replay_html(cell, [Piece(trajectory, "course", task)]).html


def commands(html: str) -> list[dict]:
    text = re.search(r'<script type="application/json" id="replay-data">(.*?)</script>', html, re.S).group(1)
    return json.loads(text.replace("<\\/", "</"))["commands"]


def bands(html: str) -> dict[str, np.ndarray]:
    """Every band's vertices (2m, 3) in the workpiece frame by its name (tow-COURSE-TOW-N)."""
    out = {}
    for command in commands(html):
        if command["type"] == "set_object" and "/workpiece/tows/" in command["path"]:
            obj = command["object"]
            out[obj["object"]["name"]] = np.array(obj["geometries"][0]["data"]["attributes"]["position"]["array"]
                                                  ).reshape(-1, 3)
    return out


def expected_edges(task, tow: int, frames: np.ndarray) -> np.ndarray:
    """Tow ``tow`` of 8, 6.35 mm wide, at the course frames ``frames``: its edges (2m, 3), left then right."""
    width = 0.00635
    offset = (tow - 4.5) * width
    f = task.frames[frames]
    return np.stack([f[:, :3, 3] + (offset + side * width / 2) * f[:, :3, 1] + BAND_LIFT * f[:, :3, 2]
                     for side in (-1, 1)], axis=1).reshape(-1, 3)


# --------------------------------------------------------------------------------------------------- bands


def test_every_laid_piece_of_tow_is_one_band(page, task):
    """8 tows from frame 0, tows 1 and 2 again from frame 70: 10 pieces, 10 bands, named by course, tow, piece."""
    pieces = tow_pieces(tow_ends(task))
    assert len(pieces) == 10
    names = sorted(f"tow-1-{add.tow}-{1 + sum(a.tow == add.tow for a, _ in pieces[:n])}"
                   for n, (add, _) in enumerate(pieces))
    assert sorted(bands(page)) == names


def test_each_band_runs_from_its_add_to_its_cut_at_its_tow_offset_across_the_course(page, task):
    """Vertices at every course frame from the add to the cut: the course point + (o_j -/+ w/2) Y + 0.5 mm Z,
    o_j = (j - 4.5) * 6.35 mm, within 1e-6 m; the course under the band is cut.at - add.at long."""
    drawn = bands(page)
    seen: dict[int, int] = {}
    arc = arc_length(task.frames[:, :3, 3])
    for add, cut in tow_pieces(tow_ends(task)):
        seen[add.tow] = seen.get(add.tow, 0) + 1
        vertices = drawn[f"tow-1-{add.tow}-{seen[add.tow]}"]
        frames = np.arange(add.frame, cut.frame + 1)
        assert np.abs(vertices - expected_edges(task, add.tow, frames)).max() < ON_COURSE
        f = task.frames[frames]
        course = vertices.reshape(-1, 2, 3).mean(axis=1) - (add.tow - 4.5) * 0.00635 * f[:, :3, 1] \
            - BAND_LIFT * f[:, :3, 2]
        assert arc_length(course)[-1] == pytest.approx(cut.at - add.at, abs=ON_COURSE)
        assert arc[add.frame] == add.at and arc[cut.frame] == cut.at


def test_the_staggered_cuts_end_the_bands_at_frames_30_to_54_and_tow_8_runs_to_the_last(page, task):
    ends = {name: len(v) // 2 for name, v in bands(page).items()}
    assert [ends[f"tow-1-{k + 1}-1"] for k in range(7)] == [f + 1 for f in CUT_FRAMES]
    assert ends["tow-1-8-1"] == 100
    assert ends["tow-1-1-2"] == ends["tow-1-2-2"] == 100 - ADDED_AGAIN


def test_a_band_end_between_frames_lies_on_the_course_polyline(task):
    """An add 40 % along the segment from frame 10 to 11 and a cut 25 % along 20 to 21: the band's first and
    last stations are on those segments (the frames' Y and Z interpolated there and made unit), with the frames
    11 to 20 between (12 stations)."""
    arc = arc_length(task.frames[:, :3, 3])
    start, end = arc[10] + 0.4 * (arc[11] - arc[10]), arc[20] + 0.25 * (arc[21] - arc[20])
    vertices = tow_band(task, 8, 0.00635, TowEnd(3, "add", 10, start), TowEnd(3, "cut", 20, end))
    assert len(vertices) == 2 * 12
    f = task.frames
    assert np.abs(vertices[2:-2] - expected_edges(task, 3, np.arange(11, 21))).max() < ON_COURSE
    centre = vertices.reshape(-1, 2, 3).mean(axis=1)
    for station, (a, u) in ((centre[0], (10, 0.4)), (centre[-1], (20, 0.25))):
        on_line = f[a, :3, 3] + u * (f[a + 1, :3, 3] - f[a, :3, 3])
        across, normal = (f[a, :3, i] + u * (f[a + 1, :3, i] - f[a, :3, i]) for i in (1, 2))
        tow_3 = on_line + (3 - 4.5) * 0.00635 * across / np.linalg.norm(across) \
            + BAND_LIFT * normal / np.linalg.norm(normal)
        assert np.linalg.norm(station - tow_3) < ON_COURSE


def test_the_page_is_byte_identical_for_the_same_input(cell, task, trajectory, page):
    assert replay_html(cell, [Piece(trajectory, "course", task)]).html == page


def test_a_course_without_tows_or_a_cell_without_a_head_has_no_bands(cell, kr210, task, trajectory):
    plain = dataclasses.replace(task, tows=None)
    assert bands(replay_html(cell, [Piece(trajectory, "course", plain)]).html) == {}
    headless = dataclasses.replace(kr210, head=None)
    assert bands(replay_html(headless, [Piece(trajectory, "course", task)]).html) == {}


def test_the_course_line_is_whole_and_only_the_trace_grows_with_the_time(page, task):
    """The course line holds all 100 frames; the page's script sets a draw range on the trace alone."""
    line = [c for c in commands(page) if c.get("path") == "/fiberpost/positioner/workpiece/course/1"][0]
    points = np.array(line["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]).reshape(-1, 3)
    assert np.abs(points - task.frames[:, :3, 3]).max() < TARGET
    script = page.rsplit("<script>", 1)[-1]                 # the page's own code, after the viewer's
    assert script.count("setDrawRange") == 1 and "trace.geometry.setDrawRange" in script


# -------------------------------------------------------------------------------------------------- camera


def first_view(html: str) -> tuple[np.ndarray, np.ndarray]:
    """The orbit camera's target and position (world) as the page sets them."""
    target = position = None
    for command in commands(html):
        if command.get("path") == "/Cameras/default":
            assert command["matrix"] == np.eye(4).ravel().tolist()      # the camera's frame is the world's
        if command.get("path") == "/Cameras/default/rotated/<object>":
            x, y, z = command["value"]           # meshcat's camera frame is turned +90 degrees about X
            position = np.array([x, -z, y])
        if command["type"] == "camera_target":
            target = np.array(command["target"])
    return target, position


def test_the_camera_looks_at_the_middle_of_the_part_from_across_its_axis_a_little_above(cell, trajectory, page):
    q_p = trajectory.spline()(np.array([0.0]))[:, -1]
    workpiece = workpiece_in_world(cell, q_p)[0]
    middle = (workpiece @ [cell.part.length / 2, 0, 0, 1])[:3]
    axis = workpiece[:3, 0]
    target, eye = first_view(page)
    assert np.linalg.norm(target - middle) < TARGET
    sight = (eye - target) / np.linalg.norm(eye - target)
    assert abs(sight @ axis) < 1e-4
    assert 0.1 < sight[2] < 0.9                  # above the part, not from straight above
    # The part's length fits in meshcat's 75-degree vertical field of view, and fills more than a third of it.
    half_angle = math.degrees(math.atan(cell.part.length / 2 / np.linalg.norm(eye - target)))
    assert 12.5 < half_angle < 37.5


def test_the_sight_line_to_the_part_passes_through_no_body_of_the_positioner(cell, trajectory, page):
    """Sampled every 1 mm from the camera to the part's middle: no point inside the headstock's box (the cell's
    fixture) nor inside the faceplate (the page's hexagonal plate, taken as the cylinder around it)."""
    target, eye = first_view(page)
    steps = int(np.linalg.norm(eye - target) / 0.001) + 1
    line = eye + np.linspace(0, 1, steps)[:, None] * (target - eye)
    headstock = [b for b in scene_for(cell).obstacles if b.name == "headstock"][0]
    local = (line - headstock.local[:3, 3]) @ headstock.local[:3, :3]
    assert not np.any(np.all(np.abs(local) <= np.asarray(headstock.size["size"]) / 2, axis=1))
    plate = [c for c in commands(page) if c.get("path") == "/fiberpost/positioner/faceplate"
             and c["type"] == "set_object"][0]["object"]["geometries"][0]
    q_p = trajectory.spline()(np.array([0.0]))[:, -1]
    flange = (cell.positioner_base @ positioner_pose(cell, q_p))[0]
    local = (line - flange[:3, 3]) @ flange[:3, :3]      # the positioner's axis is the flange's X
    inside = (local[:, 0] >= -plate["height"]) & (local[:, 0] <= 0) \
        & (np.hypot(local[:, 1], local[:, 2]) <= plate["radiusTop"])
    assert not inside.any()


# ------------------------------------------------------------------------------------------- in a browser


@pytest.fixture(scope="module")
def browser():
    chromium = shutil.which("chromium")
    if chromium is None:
        message = "the replay's browser test needs Debian's chromium: apt-get install chromium"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"], headless=True)
        yield browser
        browser.close()


def test_at_time_0_the_page_shows_the_part_and_the_bands(browser, page, tmp_path):
    """The first picture, before anything plays: its middle is the part, at least a tenth of it is the part and
    some of it the bands' green; no console error; the bands are in the scene, drawn whole."""
    from PIL import Image

    path = tmp_path / "replay.html"
    path.write_text(page, encoding="utf-8")
    tab = browser.new_page(viewport={"width": 1000, "height": 700})
    errors = []
    tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.goto(path.resolve().as_uri())
    tab.wait_for_function("window.fiberpost && window.fiberpost.firstFrameMs !== undefined", timeout=30000)
    drawn = tab.evaluate("""() => { const o = window.fiberpost.scene.getObjectByName("tow-1-8-1");
                                    return [o.visible, o.geometry.index.count, o.geometry.drawRange.count]; }""")
    assert drawn == [True, 6 * 99, math.inf]
    # The middle of the picture is the part: the first mesh on the ray through it.
    middle = tab.evaluate("""() => { const fp = window.fiberpost; const ray = new fp.THREE.Raycaster();
        ray.setFromCamera(new fp.THREE.Vector2(0, 0), fp.viewer.camera);
        const hit = ray.intersectObjects(fp.scene.children, true).filter((h) => h.object.type === "Mesh")[0];
        return hit ? hit.object.name : null; }""")
    assert middle == "part-shape"
    pixels = np.asarray(Image.open(io.BytesIO(tab.screenshot())).convert("RGB")).reshape(-1, 3).astype(int)
    r, g, b = pixels.T
    part = (r > 90) & (r - b > 25) & (g - b > 15) & (b > 60)          # the lit part's sand colour
    green = (g > r + 40) & (g > b + 20)
    assert part.sum() > len(pixels) / 10
    assert green.sum() > 200
    assert errors == []
    tab.close()


def test_tows_that_do_not_match_the_head_are_named_in_a_warning_and_not_drawn(cell, task, trajectory):
    six = dataclasses.replace(task, tows=states()[:, :6])
    replay = replay_html(cell, [Piece(trajectory, "course", six)])
    assert bands(replay.html) == {}
    assert len(replay.warnings) == 1 and "gives 6 tows per frame, the cell's [head] has 8" in replay.warnings[0]
