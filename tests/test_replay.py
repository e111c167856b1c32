"""replay.html: one self-contained page, byte for byte the same for the same input, that plays the motion in a real
browser with the TCP where the trajectory puts it."""

from __future__ import annotations

import io
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from cli_helper import fiberpost
from fiberpost.check import reached_points
from fiberpost.kinematics import workpiece_in_world
from fiberpost.replay import Piece, replay_html
from fiberpost.trajectory import read_trajectory_csv

SNAPSHOT = Path(__file__).parent / "snapshots" / "kr210-mandrel-trajectory.csv"
MAX_BYTES = 20 * 2**20
TCP_TOLERANCE = 1e-3            # m, between the page's TCP marker and the trajectory's TCP
RESOURCE_LOAD = re.compile(r"""(?:src|href)\s*=\s*["']?\s*https?:|url\(\s*["']?\s*https?:|import\s*\(?\s*["']https?:|"""
                           r"""fetch\(\s*["']https?:""", re.IGNORECASE)


@pytest.fixture(scope="module")
def trajectory(kr210):
    return read_trajectory_csv(SNAPSHOT, kr210.axes)


@pytest.fixture(scope="module")
def page_html(kr210, helix, trajectory) -> str:
    return replay_html(kr210, [Piece(trajectory, "course", helix)], (0.0674, "link_3 / head", 3.282279)).html


def test_the_replay_is_deterministic_small_and_loads_nothing_from_a_network(kr210, helix, trajectory, page_html):
    again = replay_html(kr210, [Piece(trajectory, "course", helix)], (0.0674, "link_3 / head", 3.282279)).html
    assert again == page_html
    assert len(page_html.encode()) < MAX_BYTES
    assert not RESOURCE_LOAD.search(page_html)
    assert page_html.count("<script") == 3 and "<link" not in page_html       # data, the viewer, the page's code


def test_a_visual_stl_mesh_is_drawn_and_a_dae_one_named_in_a_warning(tmp_path, cell_copy, trajectory):
    """Link 2 gets an STL visual (a 0.2 m tetrahedron), link 3 a DAE one: link 2 is drawn from its mesh, link 3
    from its collision cylinder, and the warning names the DAE file."""
    from fiberpost.cellload import load_cell
    from fiberpost.resources import cells_dir

    urdf = (cells_dir() / "kr210-mandrel" / "kr210_r2700_2.urdf").read_text()
    stl = "solid t\n" + "".join(
        f"facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {' '.join(map(str, v))}\n" for v in tri)
        + "endloop\nendfacet\n"
        for tri in ([(0, 0, 0), (0.2, 0, 0), (0, 0.2, 0)], [(0, 0, 0), (0, 0.2, 0), (0, 0, 0.2)],
                    [(0, 0, 0), (0, 0, 0.2), (0.2, 0, 0)], [(0.2, 0, 0), (0, 0.2, 0), (0, 0, 0.2)])) + "endsolid t\n"
    (tmp_path / "arm.stl").write_text(stl)
    visual = '<visual><geometry><mesh filename="{}"/></geometry></visual>'
    urdf = urdf.replace('<link name="link_2">', '<link name="link_2">' + visual.format("arm.stl"))
    urdf = urdf.replace('<link name="link_3">', '<link name="link_3">' + visual.format("forearm.dae"))
    (tmp_path / "robot.urdf").write_text(urdf)
    path = cell_copy("kr210-mandrel", {f'"{(cells_dir() / "kr210-mandrel").as_posix()}/kr210_r2700_2.urdf"':
                                       f'"{(tmp_path / "robot.urdf").as_posix()}"'})
    replay = replay_html(load_cell(path), trajectory)
    assert len(replay.warnings) == 1 and "link_3" in replay.warnings[0] and "forearm.dae" in replay.warnings[0]
    assert '"name":"link_2.visual-shape"' in replay.html and '"name":"link_2-shape"' not in replay.html
    assert '"name":"link_3-shape"' in replay.html


def test_view_refuses_a_file_that_is_not_html_and_writes_nothing(tmp_path):
    run = fiberpost("view", str(SNAPSHOT), "--cell", "kr210-mandrel", "-o", str(tmp_path / "replay.png"))
    assert run.returncode == 1 and run.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'replay.png'}: the replay is an HTML file; give -o FILE.html"]
    run = fiberpost("view", str(SNAPSHOT), "--cell", "planar-2r", "-o", str(tmp_path / "replay.html"))
    assert run.returncode == 1 and run.stderr.startswith("error: ") and "does not match the cell's axes" in run.stderr
    assert list(tmp_path.iterdir()) == []


def test_view_of_a_trajectory_that_does_not_pass_writes_it_and_says_so(tmp_path):
    """The kr210 course replayed in the IRB 2400 cell: the replay is what was asked for (to see why it fails),
    and a warning says the trajectory does not pass that cell's check."""
    out = tmp_path / "replay.html"
    run = fiberpost("view", str(SNAPSHOT), "--cell", "irb2400-mandrel", "-o", str(out))
    assert run.returncode == 0 and out.is_file()
    assert re.fullmatch(rf"warning: {re.escape(str(SNAPSHOT))} does not pass `fiberpost check` in irb2400-mandrel: "
                        r"\d+ violation\(s\), the first: .+\n", run.stderr), run.stderr
    good = fiberpost("view", str(SNAPSHOT), "--cell", "kr210-mandrel", "-o", str(out))
    assert good.returncode == 0 and good.stderr == ""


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


@pytest.fixture(scope="module")
def viewed(tmp_path_factory) -> Path:
    """`fiberpost view` of the bundled course's snapshot trajectory."""
    out = tmp_path_factory.mktemp("view") / "replay.html"
    run = fiberpost("view", str(SNAPSHOT), "--cell", "kr210-mandrel", "-o", str(out))
    assert run.returncode == 0, run.stderr
    assert "smallest clearance" in run.stdout
    return out


def test_the_replay_plays_the_trajectory_in_a_browser(browser, viewed, kr210, trajectory):
    """At T/2 on the page's own time slider the TCP marker is where the trajectory puts the TCP (1 mm); the
    robot's links are in the scene by name; no console error; nothing but the file itself is loaded; the
    picture is not blank (the robot's orange is in it)."""
    from PIL import Image

    from fiberpost.collision import scene_for

    page = browser.new_page(viewport={"width": 1000, "height": 700})
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(viewed.resolve().as_uri())
    page.wait_for_function("window.fiberpost && window.fiberpost.firstFrameMs !== undefined", timeout=30000)

    half = trajectory.duration / 2
    page.evaluate("""(t) => { const s = document.getElementById("time"); s.value = String(t);
                              s.dispatchEvent(new Event("input")); }""", half)
    shown = page.evaluate("""() => { const fp = window.fiberpost; const v = new fp.THREE.Vector3();
                                     fp.scene.getObjectByName("tcp").getWorldPosition(v);
                                     fp.scene.worldToLocal(v); return [fp.time(), v.x, v.y, v.z]; }""")
    q = trajectory.spline()(np.array([half]))
    want = (workpiece_in_world(kr210, q[:, -1])[0] @ np.append(reached_points(kr210, q)[0], 1.0))[:3]
    assert shown[0] == pytest.approx(half, abs=1e-3)
    assert np.linalg.norm(np.array(shown[1:]) - want) < TCP_TOLERANCE

    links = sorted({kr210.flange if b.carrier == "flange" else b.carrier for b in scene_for(kr210).robot})
    found = page.evaluate("(names) => names.filter((n) => window.fiberpost.scene.getObjectByName(n))", links)
    assert found == links and {"link_1", "link_2", "link_3", "link_5"} <= set(found)

    image = Image.open(io.BytesIO(page.screenshot())).convert("RGB")
    pixels = np.asarray(image).reshape(-1, 3).astype(int)
    assert len(np.unique(pixels, axis=0)) > 100
    orange = (pixels[:, 0] > 180) & (pixels[:, 1] > 80) & (pixels[:, 1] < 200) & (pixels[:, 2] < 100)
    assert orange.sum() > 1000
    assert errors == []
    assert requests == [viewed.resolve().as_uri()]
    page.close()


# ------------------------------------------------------------------------------- several redundant axes


def _track_motion(cell) -> "Trajectory":
    """kr210-track-mandrel: the arm still (A2 -90, A3 90 deg), E1 a quarter turn, T1 from -1000 to 1500 mm over
    4 s."""
    from fiberpost.trajectory import Trajectory

    q = np.zeros((3, len(cell.axes)))
    q[:, 1], q[:, 2] = np.radians(-90.0), np.radians(90.0)
    q[:, cell.axes.index("E1")] = np.radians([0.0, 45.0, 90.0])
    q[:, cell.axes.index("T1")] = [-1.0, 0.25, 1.5]
    return Trajectory(cell.axes, np.array([0.0, 2.0, 4.0]), np.array([-1, -1, -1]), q)


def test_the_track_carries_the_robot_and_the_camera_sees_the_whole_rail(browser, tmp_path):
    """On the page, at t = 0, 2 and 4 s, link_1 stands where the track puts the robot's base: its world position
    moves by T1's change along the track's direction (world X), within 0.01 mm (the page's rounding); the rail
    is in the scene, along X over T1's range (6 m) and 0.4 m beyond either end, and every corner of it is in the
    first view."""
    from fiberpost.cellload import load_cell
    from fiberpost.kinematics import robot_base_in_world
    from fiberpost.kinematics.links import read_chain
    from fiberpost.resources import resolve_cell

    cell = load_cell(resolve_cell("kr210-track-mandrel"))
    trajectory = _track_motion(cell)
    page_file = tmp_path / "replay.html"
    page_file.write_text(replay_html(cell, trajectory).html)
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(page_file.resolve().as_uri())
    page.wait_for_function("window.fiberpost && window.fiberpost.firstFrameMs !== undefined", timeout=30000)
    where = """(name) => { const fp = window.fiberpost; const v = new fp.THREE.Vector3();
                           fp.scene.getObjectByName(name).getWorldPosition(v); fp.scene.worldToLocal(v);
                           return [v.x, v.y, v.z]; }"""
    corners = """() => { const fp = window.fiberpost; const rail = fp.scene.getObjectByName("track-rail");
                         const box = new fp.THREE.Box3().setFromObject(rail); const out = [];
                         for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y])
                           for (const z of [box.min.z, box.max.z]) {
                             const v = new fp.THREE.Vector3(x, y, z).project(fp.viewer.camera);
                             out.push([v.x, v.y, v.z]); }
                         return out; }"""
    seen = np.array(page.evaluate(corners))
    shown = []
    for t in (0.0, 2.0, 4.0):
        page.evaluate("(t) => window.fiberpost.setTime(t)", t)
        shown.append(page.evaluate(where, "link_1"))
    rail = page.evaluate(where, "track-rail")
    page.close()
    shown = np.array(shown)
    t1 = trajectory.spline()(np.array([0.0, 2.0, 4.0]))[:, cell.axes.index("T1")]
    np.testing.assert_allclose(shown - shown[0], np.outer(t1 - t1[0], cell.track.direction), atol=1e-5)
    q = trajectory.spline()(np.array([0.0, 2.0, 4.0]))
    in_base = read_chain(cell.urdf).poses(["link_1"], cell.joints, q[:, :cell.robot_dof])[:, 0]
    want = (robot_base_in_world(cell, q[:, cell.robot_dof:]) @ in_base)[:, :3, 3]
    np.testing.assert_allclose(shown, want, atol=1e-5)
    assert rail[0] == pytest.approx(0.0, abs=1e-5) and rail[1] == pytest.approx(0.0, abs=1e-5)
    assert np.all(np.abs(seen[:, :2]) < 1.0) and np.all(np.abs(seen[:, 2]) < 1.0)        # inside the first view
    assert errors == []


def test_the_rail_spans_t1s_range_and_a_second_positioner_axis_has_its_frame(tmp_path):
    """The rail's box is 6.8 m long (T1 -3000..3000 mm and 0.4 m either side) along X; on a cell with E2, its
    frame is animated at the pose positioner_axis_frames gives, carried by E1."""
    import json

    from fiberpost.cellload import load_cell
    from fiberpost.kinematics.chain import positioner_axis_frames
    from fiberpost.resources import cells_dir, resolve_cell
    from fiberpost.trajectory import Trajectory

    cell = load_cell(resolve_cell("kr210-track-mandrel"))
    page = replay_html(cell, _track_motion(cell)).html
    data = json.loads(re.search(r'<script type="application/json" id="replay-data">(.*?)</script>', page,
                                re.S).group(1).replace("<\\/", "</"))
    rail = [c for c in data["commands"] if c.get("path") == "/fiberpost/world/track-rail" and c["type"] == "set_object"]
    geometry = rail[0]["object"]["geometries"][0]
    assert (geometry["width"], geometry["height"], geometry["depth"]) == pytest.approx((6.8, 0.5, 0.06))

    text = (cells_dir() / "planar-2r-track.toml").read_text().replace(
        '"planar-2r/', f'"{(cells_dir() / "planar-2r").as_posix()}/').replace('axis = "z"\na = 0.0\nd = 0.0\n', "")
    text = text.replace('drive = "controller"                    # E1 of the program\n',
                        'drive = "controller"\n\n[[positioner.axes]]\naxis = "z"\n'
                        'offset = { xyz = [0, 0, 0], abc = [0, 0, 0] }\n\n[[positioner.axes]]\naxis = "y"\n'
                        'offset = { xyz = [300, 0, 100], abc = [0, 0, 0] }\n')
    text = text.replace("T1 = {", "E2 = { min = -30, max = 30, velocity = 60, acceleration = 150 }\nT1 = {")
    (tmp_path / "e2.toml").write_text(text)
    e2 = load_cell(tmp_path / "e2.toml")
    q = np.zeros((2, 5))
    q[:, 2] = np.radians([0.0, 90.0])            # E1
    q[:, 3] = np.radians([0.0, 20.0])            # E2
    q[:, 4] = [0.0, 0.3]                         # T1
    page = replay_html(e2, Trajectory(e2.axes, np.array([0.0, 1.0]), np.array([-1, -1]), q)).html
    data = json.loads(re.search(r'<script type="application/json" id="replay-data">(.*?)</script>', page,
                                re.S).group(1).replace("<\\/", "</"))
    animations = {a["path"]: a for c in data["commands"] if c["type"] == "set_animation" for a in c["animations"]}
    frame = animations["/fiberpost/positioner-E2"]["clip"]["tracks"][0]
    position = np.array(frame["values"]).reshape(-1, 3)
    want = (e2.positioner_base @ positioner_axis_frames(e2, q[:, 2:4])[1])[:, :3, 3]
    np.testing.assert_allclose(position[[0, -1]], want, atol=1e-5)        # E2's axis 300 mm out, turned by E1
    assert any(c.get("path") == "/fiberpost/positioner-E2/E2-hub" for c in data["commands"])
