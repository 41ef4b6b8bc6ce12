"""The player file (``smplmocap.to_html`` / ``export -o walk.html``) in a real headless Chromium.

One browser for the module. The file is opened from disk with every non-local request aborted
and recorded; the checks are what a person would see: the body drawn where the camera puts it,
the slider and the play button moving it, the skeleton toggle, and the same picture as the
project's own offscreen renderer (``render_frames``) at the same camera, compared as
silhouettes segmented by colour.
"""

from __future__ import annotations

import numpy as np
import pytest
from browser_support import (
    Browser,
    body_mask,
    iou,
    save_png,
    skeleton_mask,
    snapshot,
    wait_ready,
    wait_until,
)
from conftest import require_module

import smplmocap
from smplmocap.cli import main
from smplmocap.pipeline import load_trial
from smplmocap.view.player import THREE_VERSION
from smplmocap.view.scene import MotionSequence, whole_motion_camera

pytestmark = pytest.mark.slow

W, H = 640, 360
#: capture frames (120 Hz) per player frame (30 fps): the resampled keys land on capture frames
STEP = 4


@pytest.fixture(scope="module")
def trial():
    return load_trial()  # the bundled 07_05 walk on the stand-in body, 517 frames


@pytest.fixture(scope="module")
def camera(trial):
    return whole_motion_camera(MotionSequence.from_trial(trial), W / H)


@pytest.fixture(scope="module")
def browser():
    require_module("PIL", "comes with imageio (the render extra)")
    with Browser() as b:
        yield b


@pytest.fixture(scope="module")
def walk(tmp_path_factory, trial, camera, browser):
    """walk.html of the trial (body and skeleton) opened in the browser: (page, path)."""
    path = tmp_path_factory.mktemp("player") / "walk.html"
    smplmocap.to_html(trial, path, width=W, height=H, autoplay=False, camera=camera)
    page = browser.page()
    browser.log.clear()
    page.goto(path.as_uri())
    wait_ready(page)
    yield page, path
    page.close()


def _project(camera, points):
    """(N, 3) world points -> (N, 2) pixel positions (x right, y down) in a W x H image."""
    m = camera.projection(W / H).astype(np.float64) @ camera.view().astype(np.float64)
    p = np.c_[points, np.ones(len(points))] @ m.T
    ndc = p[:, :2] / p[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) * 0.5 * W, (1 - ndc[:, 1]) * 0.5 * H]


def _body_box(trial, camera, capture_frame):
    out = trial.model.forward(trial.smpl.pose[capture_frame : capture_frame + 1],
                              trial.smpl.betas, trial.smpl.trans[capture_frame : capture_frame + 1])
    px = _project(camera, np.asarray(out.vertices[0], np.float64))
    lo, hi = np.floor(px.min(0)).astype(int), np.ceil(px.max(0)).astype(int)
    return lo, hi


def test_opens_offline_without_errors(walk, browser):
    page, path = walk
    assert browser.log.errors == []
    assert browser.log.remote == []  # nothing but file: and blob: URLs
    text = path.read_text(encoding="utf-8")
    assert "<script src" not in text and "<link" not in text
    assert page.evaluate("window.smplmocapPlayer.revision") == THREE_VERSION.split(".")[1]
    assert page.evaluate("window.smplmocapPlayer.numFrames") == 130  # 517 frames @ 120 -> 30 fps
    assert page.evaluate("window.smplmocapPlayer.canvasSize()") == [W, H]


def test_body_drawn_inside_its_projected_box(walk, trial, camera):
    page, _ = walk
    page.evaluate("window.smplmocapPlayer.setSkeleton(false)")
    img = snapshot(page)
    save_png(img, "player_frame0.png")
    mask = body_mask(img)
    lo, hi = _body_box(trial, camera, 0)
    assert 0 <= lo[0] < hi[0] <= W and 0 <= lo[1] < hi[1] <= H, (lo, hi)
    inside = mask[lo[1] : hi[1], lo[0] : hi[0]].sum()
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    # a standing body fills a good part of its box, and nothing body-coloured is drawn elsewhere
    assert inside > 0.2 * area, (inside, area)
    assert mask.sum() - inside <= 0.02 * mask.sum()


def test_matches_the_offscreen_render(walk, trial):
    """Player frame N and render_frames of capture frame 4N at the same camera: the silhouettes
    agree (IoU >= 0.9), so the body is the same size, in the same place and the same pose."""
    render_frames = require_module("smplmocap.view.render").render_frames
    page, _ = walk
    page.evaluate("window.smplmocapPlayer.setSkeleton(false)")
    scores = {}
    for n in (0, 50, 120):
        page.evaluate(f"window.smplmocapPlayer.setFrame({n})")
        img = snapshot(page)
        # the same sequence the player frames (body and capture skeleton: the camera fits both),
        # the skeleton not drawn
        ref = render_frames(trial.smpl, trial.model, size=(W, H), camera="fixed", fps=None,
                            frames=f"{STEP * n}:{STEP * n + 1}", caption="",
                            skeleton_positions=trial.skeleton_positions,
                            skeleton_parents=trial.skeleton.parents, skeleton=False)[0]  # fmt: skip
        save_png(img, f"player_frame{n}.png")
        save_png(ref, f"render_frame{STEP * n}.png")
        scores[n] = iou(body_mask(img), body_mask(ref))
    print("silhouette IoU player vs render_frames:", scores)
    assert min(scores.values()) >= 0.9, scores
    # and a different frame does not match as well: the test can tell poses apart
    page.evaluate("window.smplmocapPlayer.setFrame(0)")
    img0 = snapshot(page)
    page.evaluate("window.smplmocapPlayer.setFrame(120)")
    assert iou(body_mask(img0), body_mask(snapshot(page))) < 0.5


def test_slider_play_and_overlay_controls(walk, browser):
    page, _ = walk
    api = "window.smplmocapPlayer"
    page.evaluate(f"{api}.setFrame(0)")
    page.evaluate(f"{api}.setSkeleton(false)")
    before = snapshot(page)
    # the slider, dragged by the mouse to three quarters
    slider = page.locator(".smp-slider")
    box = slider.bounding_box()
    slider.click(position={"x": 0.75 * box["width"], "y": box["height"] / 2})
    frame = page.evaluate(f"{api}.frame()")
    assert 0.6 * 129 < frame < 0.9 * 129, frame
    assert page.locator(".smp-frame").inner_text() == f"{frame + 1} / 130"
    after = snapshot(page)
    assert iou(body_mask(before), body_mask(after)) < 0.5  # the body moved on
    # play advances the frames, pause stops them
    page.locator(".smp-play").click()
    assert page.evaluate(f"{api}.playing()")
    assert wait_until(lambda: page.evaluate(f"{api}.frame()") != frame, 5.0)
    page.locator(".smp-play").click()
    stopped = page.evaluate(f"{api}.frame()")
    page.wait_for_timeout(300)
    assert page.evaluate(f"{api}.frame()") == stopped and not page.evaluate(f"{api}.playing()")
    # skeleton overlay on: green pixels; body off: no body pixels left
    page.locator(".smp-skeleton").check()
    with_skel = snapshot(page)
    assert skeleton_mask(with_skel).sum() > 200
    page.locator(".smp-body").uncheck()
    bare = snapshot(page)
    save_png(bare, "player_skeleton_only.png")
    assert body_mask(bare).sum() < 20 and skeleton_mask(bare).sum() > 200
    page.locator(".smp-body").check()
    # orbiting with the mouse changes the view
    page.evaluate(f"{api}.setSkeleton(false)")
    still = snapshot(page)
    canvas = page.locator("canvas").bounding_box()
    page.mouse.move(canvas["x"] + 300, canvas["y"] + 200)
    page.mouse.down()
    page.mouse.move(canvas["x"] + 420, canvas["y"] + 210, steps=5)
    page.mouse.up()
    assert iou(body_mask(still), body_mask(snapshot(page))) < 0.9
    page.locator(".smp-reset").click()
    assert iou(body_mask(still), body_mask(snapshot(page))) > 0.98
    assert browser.log.errors == [] and browser.log.remote == []


def test_cli_html_opens(tmp_path, browser, capsys):
    """``smplmocap export ... -o walk.html``: the default player (autoplay, filling the window)."""
    from smplmocap.samples import sample_amc, sample_asf

    out = tmp_path / "walk.html"
    assert main(["export", str(sample_asf()), str(sample_amc()), "-o", str(out), "--frames", "0:240"]) == 0
    assert "60 frames @ 30 Hz, html" in capsys.readouterr().err
    page = browser.page()
    browser.log.clear()
    page.goto(out.as_uri())
    wait_ready(page)
    assert wait_until(lambda: page.evaluate("window.smplmocapPlayer.frame()") > 0, 5.0)  # autoplays
    img = snapshot(page)
    assert body_mask(img).sum() > 500
    from browser_support import shots_dir

    if shots_dir():
        page.screenshot(path=f"{shots_dir()}/cli_walk_html.png")
    assert browser.log.errors == [] and browser.log.remote == []
    page.close()


def test_smplx_body_with_expression_plays(tmp_path, browser):
    """An SMPL-X motion (55 joints, an animated expression: glTF morph targets) on an SMPL-X
    model file (synthetic, in the layout SMPL-X ships) loads and plays in three.js."""
    from family_models import write_smplx_npz

    from smplmocap.body.smpl_motion import SMPLMotion
    from smplmocap.smpl_model import SMPLModel
    from smplmocap.view.player import Player, player_data

    write_smplx_npz(tmp_path / "SMPLX_NEUTRAL.npz")
    model = SMPLModel.load(tmp_path / "SMPLX_NEUTRAL.npz")
    f = 60
    rng = np.random.default_rng(0)
    pose = np.zeros((f, 55, 3), np.float32)
    pose[:, 1:22] = 0.2 * np.sin(np.linspace(0, 3, f))[:, None, None] * rng.standard_normal((21, 3))
    motion = SMPLMotion(pose=pose, trans=np.zeros((f, 3)), betas=np.zeros(10), fps=30.0,
                        expression=rng.standard_normal((f, 10)).astype(np.float32))  # fmt: skip
    data = player_data(motion, model)
    assert data.num_frames == f
    one = player_data(motion, model, frames="0:1")
    print(f"SMPL-X glb: {(len(data.glb) - len(one.glb)) / (f - 1):.0f} bytes a frame")
    path = tmp_path / "smplx.html"
    Player(motion, model, autoplay=False, width=W, height=H).save(path)
    page = browser.page()
    browser.log.clear()
    page.goto(path.as_uri())
    wait_ready(page)
    page.evaluate("window.smplmocapPlayer.setFrame(30)")
    assert page.evaluate("window.smplmocapPlayer.frame()") == 30
    snapshot(page)
    assert browser.log.errors == [] and browser.log.remote == []
    page.close()
