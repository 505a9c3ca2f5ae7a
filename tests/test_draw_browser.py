"""``usdanim draw`` in a real browser (Debian's headless Chromium, software WebGL2): the demo's strokes dragged
with the pointer on a scan photo and on the 3D view, each label read off the page, Animate played, the shot
saved and compared byte for byte with ``usdanim sketch`` on the saved strokes file. Screenshots are kept in
``test-artifacts/``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_data
from draw_helpers import ARTIFACTS, chrome, copy_stage, drag, screenshot, wait_for
from pxr import UsdGeom

from usdanim.cli import main
from usdanim.commands.demo_strokes import demo_strokes
from usdanim.draw.launch import prepare
from usdanim.draw.server import DrawServer, bind
from usdanim.sketch.strokes import load_strokes
from usdanim.usd.read import open_stage

MOTIONS = ["walk", "run", "jump", "frontflip", "backflip", "climb"]


@pytest.fixture(scope="module")
def browser():
    driver = chrome()
    yield driver
    driver.quit()


def _serve(stage, scan, shot):
    state = prepare(stage, shot, scan=scan)
    server = DrawServer(state, bind("127.0.0.1", 0))
    server.start()
    return server


def _floor_box(stage_path):
    stage = open_stage(stage_path)
    pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
    return pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0)


def _labels(driver) -> list[str]:
    return driver.execute_script(
        "return [...document.querySelectorAll('#stroke-list li .motion')].map(e => e.textContent.split(' ')[0])"
    )


def _select(driver, view: str) -> None:
    driver.execute_script(f"document.querySelector('#filmstrip .tile[data-view=\"{view}\"]').click()")
    wait_for(driver, f"window.usdanim.viewId === '{view}'")
    if view != "3d":
        wait_for(driver, "document.getElementById('photo').complete")


def test_draw_demo_strokes_on_a_photo_and_the_3d_view(browser, built_scene, synth_scan, tmp_path):
    ARTIFACTS.mkdir(exist_ok=True)
    stage = copy_stage(built_scene, tmp_path / "out")
    server = _serve(stage, synth_scan, "browser")
    try:
        session = server.state.session
        lo, hi = _floor_box(stage)
        photo_strokes, photo_id = None, None
        for k, photo in enumerate(server.state.photos.photos):
            try:
                photo_strokes = demo_strokes(session.rays, lo, hi, camera=photo.camera)
            except ValueError:
                continue
            photo_id = f"photo:{k}"
            break
        assert photo_strokes is not None, "no photo of the scan shows enough floor for the demo strokes"
        browser.get(server.url)
        wait_for(browser, "window.usdanim && window.usdanim.stats.ready")
        canvas = browser.find_element("id", "ink")
        _select(browser, photo_id)
        for s in photo_strokes.strokes:
            drag(browser, canvas, s.points)
            wait_for(browser, f"window.usdanim.stats.labelMs.length === {s.index + 1}")
        assert _labels(browser) == MOTIONS
        screenshot(browser, ARTIFACTS / "draw_photo.png")
        _select(browser, "3d")
        for s in demo_strokes(session.rays, lo, hi).strokes:  # the 3D view opens on the demo's camera
            drag(browser, canvas, s.points)
            wait_for(browser, f"window.usdanim.stats.labelMs.length === {len(MOTIONS) + s.index + 1}")
        assert _labels(browser) == MOTIONS + MOTIONS
        errors = browser.execute_script("return window.usdanim.stats.errors")
        assert errors == []
        browser.find_element("id", "animate").click()
        wait_for(browser, "window.usdanim.stats.animateMs !== null", 60)
        first = browser.execute_script("return window.usdanim.frame")
        wait_for(browser, f"window.usdanim.frame > {first} + 15", 30)  # playing
        frames = browser.execute_script("return window.usdanim.anim.frames")
        assert "30 fps" in browser.find_element("id", "frame").text
        browser.find_element("id", "play").click()  # pause: software WebGL rendering flat out starves the screenshot
        wait_for(browser, "!window.usdanim.playing")
        screenshot(browser, ARTIFACTS / "draw_3d_playing.png")
        _select(browser, photo_id)
        browser.execute_script("window.usdanim.playing = false; document.getElementById('scrub').value = 60;"
                               "document.getElementById('scrub').dispatchEvent(new Event('input'));")  # fmt: skip
        screenshot(browser, ARTIFACTS / "draw_photo_avatar.png")
        browser.find_element("id", "save").click()
        saved = wait_for(browser, "window.usdanim.stats.saved", 60)
        strokes_file = stage.parent / "shots" / "browser.strokes.json"
        assert saved["strokes_file"] == str(strokes_file)
        doc = json.loads(strokes_file.read_text())
        assert len(doc["strokes"]) == 12 and "camera" in doc["strokes"][6]  # the 3D view's strokes: their camera
        assert len(load_strokes(strokes_file).strokes) == 12
        layers = ["browser.usda", "browser/strokes.usda", "browser/animation.usda"]
        drawn = {p: (stage.parent / "shots" / p).read_bytes() for p in layers}
        assert main(["sketch", str(stage), str(strokes_file), "--name", "browser"]) == 0
        assert {p: (stage.parent / "shots" / p).read_bytes() for p in layers} == drawn
        shot = open_stage(stage.parent / "shots" / "browser.usda")
        assert shot.GetEndTimeCode() == frames - 1
    finally:
        server.stop()


def test_force_undo_and_delete_from_the_page(browser, built_scene, synth_scan, tmp_path):
    stage = copy_stage(built_scene, tmp_path / "out")
    server = _serve(stage, synth_scan, "edit")
    try:
        lo, hi = _floor_box(stage)
        strokes = demo_strokes(server.state.session.rays, lo, hi).strokes
        browser.get(server.url)
        wait_for(browser, "window.usdanim && window.usdanim.stats.ready")
        _select(browser, "3d")
        canvas = browser.find_element("id", "ink")
        for s in strokes[:3]:
            drag(browser, canvas, s.points)
            wait_for(browser, f"window.usdanim.stats.labelMs.length === {s.index + 1}")
        assert _labels(browser) == MOTIONS[:3]
        from selenium.webdriver.support.ui import Select

        Select(browser.find_elements("css selector", "#stroke-list li select")[2]).select_by_visible_text("backflip")
        wait_for(browser, "window.usdanim.strokes[2].forced === 'backflip'")
        assert _labels(browser) == ["walk", "run", "backflip"]
        browser.find_elements("css selector", "#stroke-list li button[data-act=del]")[0].click()
        wait_for(browser, "window.usdanim.strokes.length === 2")
        browser.find_element("id", "undo").click()
        wait_for(browser, "window.usdanim.strokes.length === 3")
        browser.find_elements("css selector", "#stroke-list li button[data-act=up]")[2].click()
        wait_for(browser, "window.usdanim.strokes[1].forced === 'backflip'")
        assert _labels(browser) == ["walk", "backflip", "run"]
        browser.find_element("id", "clear").click()
        wait_for(browser, "window.usdanim.strokes.length === 0")
    finally:
        server.stop()


def _floor_walk_and_jump(rays, camera, rng) -> tuple[np.ndarray, np.ndarray] | None:
    """A walk (a straight screen line whose every point lands on the floor) and a jump (a 0.5 m arc between the
    same two floor points, projected) drawn across ``camera``'s image, or None when it shows too little floor."""
    from usdanim.commands.demo_strokes import project

    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(20, w - 20, 40), np.linspace(h * 0.3, h - 20, 30))
    grid = np.stack([uu.ravel(), vv.ravel()], 1)
    origin, dirs = camera.rays(grid)
    hits, normals, ok = rays.cast(np.repeat(origin[None], len(dirs), 0), dirs)
    floor = grid[ok & (np.abs(hits[:, 1]) < 0.05) & (normals[:, 1] > 0.9)]
    for _ in range(2000):
        if len(floor) < 2:
            return None
        a, b = floor[rng.integers(len(floor), size=2)]
        if abs(b[0] - a[0]) < 150 or abs(b[0] - a[0]) < 1.5 * abs(b[1] - a[1]):
            continue
        line = a + (b - a) * np.linspace(0, 1, 40)[:, None]
        o, d = camera.rays(line)
        p, n, hit = rays.cast(np.repeat(o[None], len(d), 0), d)
        if not (hit.all() and np.all(np.abs(p[:, 1]) < 0.05) and np.all(n[:, 1] > 0.9)):
            continue
        t = np.linspace(0, 1, 60)[:, None]
        arc = p[0] + (p[-1] - p[0]) * t
        arc[:, 1] += 0.5 * 4 * t[:, 0] * (1 - t[:, 0])
        jump = project(camera, arc)
        if np.all((jump >= 0) & (jump < [w, h])):
            return line, jump
    return None


@pytest.mark.slow
def test_walk_and_jump_on_a_real_scan_photo(browser, tmp_path):
    """The 7-Scenes scan in ../shared/data/rgbd: a walk and a jump drawn on one of its photos land on its floor."""
    from usdanim.commands.build import BuildOptions, build

    scan = shared_data("rgbd/7scenes_redkitchen_0-299")
    scene = build(scan, tmp_path / "out", BuildOptions(frame_step=2))
    server = _serve(scene, scan, "real")
    try:
        rng = np.random.default_rng(0)
        chosen = None
        for k, photo in enumerate(server.state.photos.photos):
            strokes = _floor_walk_and_jump(server.state.session.rays, photo.camera, rng)
            if strokes is not None:
                chosen = (k, strokes)
                break
        assert chosen is not None, "no photo of the real scan shows enough floor"
        k, strokes = chosen
        browser.get(server.url)
        wait_for(browser, "window.usdanim && window.usdanim.stats.ready")
        _select(browser, f"photo:{k}")
        canvas = browser.find_element("id", "ink")
        for n, points in enumerate(strokes):
            drag(browser, canvas, points)
            wait_for(browser, f"window.usdanim.stats.labelMs.length === {n + 1}")
        assert _labels(browser) == ["walk", "jump"]
        paths = browser.execute_script("return window.usdanim.strokes.map(s => s.path)")
        walk, jump = np.array(paths[0]), np.array(paths[1])
        assert np.all(np.abs(walk[:, 1]) < 0.06)  # the walk is on the floor (y = 0)
        assert abs(jump[0, 1]) < 0.06 and abs(jump[-1, 1]) < 0.06 and jump[:, 1].max() > 0.25
        screenshot(browser, ARTIFACTS / "draw_real_scan.png")
    finally:
        server.stop()
