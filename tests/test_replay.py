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
