"""The viewer in a real window under Xvfb: keys, mouse, timing, screenshots; and its command line.

Xvfb is started here on a free display number (a missing ``Xvfb`` skips locally and fails under
CI=true). Events are real pygame events posted to the queue. Every test gets its own window on
the bundled CMU 07_05 walk.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, require_program

from smplmocap.pipeline import load_trial
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.view import scene
from smplmocap.view.controls import SPEEDS
from smplmocap.viewer import Viewer, main

pytestmark = pytest.mark.display


# ------------------------------------------------------------------------------------- Xvfb


@pytest.fixture(scope="module")
def walk():
    """The bundled 07_05 trial and its sequence (data only: no window state in it)."""
    trial = load_trial()
    return trial, scene.MotionSequence.from_trial(trial)


@pytest.fixture
def viewer(xvfb, walk):
    """A 640x480 window of its own on 07_05, closed after the test."""
    trial, seq = walk
    window = Viewer(trial, sequence=seq, size=(640, 480))
    yield window
    window.close()


def _key(v, key, mod=0, unicode=""):
    pg = v.pygame
    pg.event.post(pg.event.Event(pg.KEYDOWN, key=key, mod=mod, unicode=unicode, scancode=0))
    v.tick(0.0)  # handle the event; no time passes


def _mouse(v, kind, **kw):
    pg = v.pygame
    pg.event.post(pg.event.Event(kind, **kw))
    v.tick(0.0)


def _shot(v, tmp_path, name, hud=False):
    import imageio.v3 as iio

    path = v.screenshot(tmp_path / name, hud=hud)
    assert path.is_file()
    return iio.imread(path)[..., :3]


def _body(img):
    i = img.astype(int)
    return (i[..., 0] - i[..., 2] > 40) & (i[..., 0] - i[..., 1] > 20)


def _colour(img, rgb, tol=40):
    return np.all(np.abs(img.astype(float) - np.array(rgb) * 255.0) < tol, axis=-1)


# ---------------------------------------------------------------------------------- keys


def test_keys_change_frame_and_state(viewer):
    pg = viewer.pygame
    st = viewer.state
    assert st.playing and st.frame == 0 and st.speed == 1.0 and not st.show_skeleton
    _key(viewer, pg.K_SPACE, unicode=" ")
    assert st.playing is False and st.frame == 0
    _key(viewer, pg.K_RIGHT)
    assert st.frame == 1
    _key(viewer, pg.K_RIGHT, mod=pg.KMOD_LSHIFT)
    assert st.frame == 11
    _key(viewer, pg.K_RIGHTBRACKET, unicode="]")
    assert st.speed == 2.0
    _key(viewer, pg.K_k, unicode="k")
    assert st.show_skeleton is True
    # the rest of the keys
    _key(viewer, pg.K_PERIOD, unicode=".")
    assert st.frame == 12
    _key(viewer, pg.K_COMMA, unicode=",")
    _key(viewer, pg.K_LEFT)
    assert st.frame == 10
    _key(viewer, pg.K_LEFT, mod=pg.KMOD_RSHIFT)
    assert st.frame == 0
    _key(viewer, pg.K_END)
    assert st.frame == viewer.seq.num_frames - 1
    _key(viewer, pg.K_HOME)
    assert st.frame == 0
    for _ in range(10):
        _key(viewer, pg.K_LEFTBRACKET, unicode="[")
    assert st.speed == SPEEDS[0] == 0.125
    for _ in range(10):
        _key(viewer, pg.K_RIGHTBRACKET, unicode="]")
    assert st.speed == SPEEDS[-1] == 8.0
    for key, attr in ((pg.K_l, "loop"), (pg.K_j, "show_joints"), (pg.K_m, "show_mesh"),
                      (pg.K_f, "follow"), (pg.K_h, "show_help")):  # fmt: skip
        before = getattr(st, attr)
        _key(viewer, key, unicode=chr(key))
        assert getattr(st, attr) is (not before), attr
    _key(viewer, pg.K_SLASH, mod=pg.KMOD_LSHIFT, unicode="?")
    assert st.show_help is False
    _key(viewer, pg.K_q, unicode="q")
    assert st.running is False


def test_play_runs_in_real_time(viewer):
    viewer.step(0.25)  # playing at x1, 120 Hz
    assert viewer.state.frame == 30
    viewer.state.speed = 4.0
    viewer.step(0.25)
    assert viewer.state.frame == 150
    viewer.state.playing = False
    viewer.step(1.0)
    assert viewer.state.frame == 150


def test_escape_and_window_close_end_run(viewer):
    pg = viewer.pygame
    pg.event.post(pg.event.Event(pg.KEYDOWN, key=pg.K_ESCAPE, mod=0, unicode="\x1b", scancode=0))
    viewer.tick(0.0)
    assert viewer.state.running is False
    viewer.state.running = True
    pg.event.post(pg.event.Event(pg.QUIT))
    viewer.tick(0.0)
    assert viewer.state.running is False


def test_p_saves_timestamped_png_and_tells_its_path(viewer, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    told: list[str] = []
    viewer.notify = told.append
    _key(viewer, viewer.pygame.K_p, unicode="p")
    pngs = list(tmp_path.glob("smplmocap-*.png"))
    assert len(pngs) == 1 and "07_05" in pngs[0].name
    assert len(told) == 1 and str(pngs[0]) in told[0]
    assert capsys.readouterr() == ("", "")  # the library prints nothing


# ---------------------------------------------------------------------------------- mouse


def test_slider_click_and_drag_scrub(viewer):
    pg = viewer.pygame
    w, h = viewer.size
    n = viewer.seq.num_frames
    y = h - 12
    _mouse(viewer, pg.MOUSEBUTTONDOWN, pos=(w // 2, y), button=1)
    assert abs(viewer.state.frame - (n - 1) / 2) <= 2
    _mouse(viewer, pg.MOUSEMOTION, pos=(16, y), rel=(0, 0), buttons=(1, 0, 0))
    assert viewer.state.frame == 0
    _mouse(viewer, pg.MOUSEMOTION, pos=(w - 16, y), rel=(0, 0), buttons=(1, 0, 0))
    assert viewer.state.frame == n - 1
    _mouse(viewer, pg.MOUSEBUTTONUP, pos=(w - 16, y), button=1)
    _mouse(viewer, pg.MOUSEMOTION, pos=(w // 4, y), rel=(0, 0), buttons=(0, 0, 0))
    assert viewer.state.frame == n - 1  # released: no more scrubbing


def test_orbit_pan_zoom(viewer):
    pg = viewer.pygame
    cam0 = viewer.camera.copy()
    _mouse(viewer, pg.MOUSEBUTTONDOWN, pos=(300, 200), button=1)
    _mouse(viewer, pg.MOUSEMOTION, pos=(360, 220), rel=(60, 20), buttons=(1, 0, 0))
    _mouse(viewer, pg.MOUSEBUTTONUP, pos=(360, 220), button=1)
    assert viewer.camera.yaw != pytest.approx(cam0.yaw)
    assert viewer.camera.pitch > cam0.pitch
    assert np.allclose(viewer.camera.target, cam0.target)
    _mouse(viewer, pg.MOUSEBUTTONDOWN, pos=(300, 200), button=3)
    _mouse(viewer, pg.MOUSEMOTION, pos=(340, 200), rel=(40, 0), buttons=(0, 0, 1))
    _mouse(viewer, pg.MOUSEBUTTONUP, pos=(340, 200), button=3)
    assert not np.allclose(viewer.camera.target, cam0.target)
    d = viewer.camera.distance
    _mouse(viewer, pg.MOUSEWHEEL, x=0, y=2, flipped=False)
    assert viewer.camera.distance == pytest.approx(d * 0.81)
    _key(viewer, pg.K_r, unicode="r")
    assert viewer.camera.distance == pytest.approx(cam0.distance)


# ------------------------------------------------------------------------------ screenshots


def test_screenshots_body_centred_walk_moves_skeleton_coloured(viewer, tmp_path):
    pg = viewer.pygame
    _key(viewer, pg.K_SPACE, unicode=" ")  # pause
    _key(viewer, pg.K_f, unicode="f")  # follow camera: the body in the middle
    viewer.seek(100)
    viewer.tick(0.0)
    a = _shot(viewer, tmp_path, "a.png")
    h, w = a.shape[:2]
    assert (w, h) == viewer.size
    body = _body(a)
    assert body.sum() > 0.01 * w * h, "body pixels present"
    ys, xs = np.nonzero(body)
    assert abs(xs.mean() - w / 2) < 0.15 * w and abs(ys.mean() - h / 2) < 0.2 * h, "centred"
    # feet on the floor: the lowest body pixels are in the lower part of the image
    assert ys.max() > h * 0.55
    viewer.seek(160)  # half a stride later
    viewer.tick(0.0)
    b = _shot(viewer, tmp_path, "b.png")
    assert (_body(a) != _body(b)).sum() > 0.002 * w * h, "two frames of the walk differ"
    green = scene.SKELETON_COLOR
    assert _colour(b, green).sum() < 20
    _key(viewer, pg.K_k, unicode="k")
    c = _shot(viewer, tmp_path, "c.png")
    assert _colour(c, green).sum() > 150, "the skeleton overlay adds pixels of its colour"
    # the skeleton lies on the body
    _, gx = np.nonzero(_colour(c, green))
    assert abs(gx.mean() - xs.mean()) < 0.1 * w
    # M hides the mesh, J shows SMPL joints in their colour
    _key(viewer, pg.K_m, unicode="m")
    _key(viewer, pg.K_j, unicode="j")
    d = _shot(viewer, tmp_path, "d.png")
    # the mesh is gone: what is left of its colour is the SMPL joints' magenta (which stand a
    # few centimetres above the capture's on CMU: the body's soles are on the capture's floor)
    assert (_body(d) & ~_colour(d, scene.JOINT_COLOR)).sum() < 0.1 * body.sum()
    assert _colour(d, scene.JOINT_COLOR).sum() > 50


def test_hud_and_help_overlay(viewer, tmp_path):
    lines = viewer.hud_lines()
    assert lines[0].startswith("07_05.amc | 07.asf") and "stand-in body" in lines[0]
    assert "frame 1/517" in lines[1] and "speed x1" in lines[1] and "fps" in lines[1]
    assert "stand-in body" in viewer.title
    plain = _shot(viewer, tmp_path, "hud.png", hud=True)
    _key(viewer, viewer.pygame.K_h, unicode="h")
    helped = _shot(viewer, tmp_path, "help.png", hud=True)
    middle = (slice(160, 320), slice(140, 500))
    assert helped[middle].mean() < plain[middle].mean() - 80  # the dark help panel


def test_resized_window_keeps_aspect(viewer, tmp_path):
    require_program("xdotool", "apt install xdotool")
    wid = viewer.pygame.display.get_wm_info().get("window")
    subprocess.run(["xdotool", "windowsize", str(wid), "800", "400"], check=True)
    for _ in range(250):  # up to ~5 s on a busy machine
        viewer.tick(0.0)
        if viewer.size == (800, 400):
            break
        time.sleep(0.02)
    assert viewer.size == (800, 400)
    img = _shot(viewer, tmp_path, "wide.png")
    assert img.shape[:2] == (400, 800)
    # the whole-motion camera is refitted for the new aspect: the body is still in view
    _key(viewer, viewer.pygame.K_r, unicode="r")
    assert _body(_shot(viewer, tmp_path, "wide2.png")).sum() > 200


def test_run_loop_returns_after_max_frames(xvfb):
    # an ASF alone shows the rest pose: one frame, with a body
    trial = load_trial(sample_asf(), None)
    seq = scene.MotionSequence.from_trial(trial)
    assert seq.num_frames == 1 and seq.has_body
    v = Viewer(trial, size=(320, 240))
    assert v.run(max_frames=5) == 0
    # closing the window (the QUIT event) ends run() cleanly
    v = Viewer(trial, size=(320, 240))
    v.pygame.event.post(v.pygame.event.Event(v.pygame.QUIT))
    t0 = time.perf_counter()
    assert v.run() == 0
    assert time.perf_counter() - t0 < 30 and v._closed  # returns at once, not on a timeout


# --------------------------------------------------------------------- loading and the command line


def test_unmappable_skeleton_plays_as_skeleton(xvfb, tmp_path):
    asf = tmp_path / "stick.asf"
    asf.write_text(
        ":version 1.10\n:name stick\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n"
        ":root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n"
        ":bonedata\n  begin\n    id 1\n    name pole\n    direction 0 1 0\n    length 20\n"
        "    axis 0 0 0 XYZ\n    dof rx ry rz\n    limits (-180 180)\n (-180 180)\n (-180 180)\n  end\n"
        ":hierarchy\n  begin\n    root pole\n  end\n"
    )
    amc = tmp_path / "stick.amc"
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n" + "".join(
        f"{i}\nroot 0 17 0 0 {3 * i} 0\npole {10 * i} 0 0\n" for i in range(1, 6)))  # fmt: skip
    trial = load_trial(asf, amc)
    assert trial.smpl is None and trial.message and trial.message.startswith("no body")
    v = Viewer(trial, size=(320, 240))
    try:
        assert "skeleton only" in v.title
        assert " ".join(v.hud_lines()[2:]).startswith("no body: ")
        assert v.state.show_skeleton  # shown without asking: there is nothing else to see
        v.seek(4)
        img = v.read_image(hud=False)
        assert _colour(img, scene.SKELETON_COLOR).sum() > 30
    finally:
        v.close()


def _viewer_cli(*args, env=None):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "smplmocap.viewer", *map(str, args)], check=False,
                          capture_output=True, text=True, cwd=ROOT, env=e, timeout=120)  # fmt: skip


def test_missing_file_is_one_line_error_no_traceback(tmp_path):
    r = _viewer_cli(tmp_path / "missing.asf", tmp_path / "missing.amc")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "missing.asf" in lines[0]
    assert main([str(tmp_path / "missing.asf")]) == 1  # in process too


def test_missing_pygame_says_what_to_install(tmp_path):
    code = ("import sys; sys.modules['pygame'] = None; from smplmocap.viewer import main; "
            "sys.exit(main([]))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                       cwd=ROOT, timeout=60)  # fmt: skip
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "pip install 'smplmocap[viewer]'" in r.stderr


def test_no_arguments_plays_bundled_sample(xvfb, tmp_path):
    png = tmp_path / "start.png"
    r = _viewer_cli("--screenshot", png, "--frame", "200")
    assert r.returncode == 0, r.stderr
    assert f"screenshot saved: {png}" in r.stderr and not r.stdout  # status on stderr
    import imageio.v3 as iio

    assert _body(iio.imread(png)[..., :3]).sum() > 500
    r = _viewer_cli("--max-frames", "3")
    assert r.returncode == 0, r.stderr
    # `smplmocap view` is the same command
    r = subprocess.run([sys.executable, "-m", "smplmocap", "view", "--max-frames", "2"], check=False,
                       capture_output=True, text=True, cwd=ROOT, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr


def test_model_option_is_the_model_positional(xvfb, tmp_path):
    """``view ASF AMC -m MODEL`` (as convert/render/export take it) shows the same window as the
    MODEL positional, and not the stand-in body; two different models are a one-line error."""
    import imageio.v3 as iio

    model = ROOT / "tests" / "data" / "official_pickles" / "py2_smpl10.pkl"
    asf, amc = sample_asf(), sample_amc()
    shots = {}
    for name, extra in {"positional": [model], "option": ["-m", model], "long": ["--model", model],
                        "both": [model, "-m", model], "standin": []}.items():  # fmt: skip
        png = tmp_path / f"{name}.png"
        r = _viewer_cli(asf, amc, *extra, "--frame", "120", "--size", "320x240", "--screenshot", png)
        assert r.returncode == 0, r.stderr
        shots[name] = iio.imread(png)[..., :3]
    for name in ("option", "long", "both"):
        np.testing.assert_array_equal(shots[name], shots["positional"], err_msg=name)
    assert np.abs(shots["option"].astype(int) - shots["standin"]).sum() > 1000  # not the stand-in
    other = ROOT / "tests" / "data" / "official_pickles" / "py3_smpl11.pkl"
    r = _viewer_cli(asf, amc, model, "-m", other, "--screenshot", tmp_path / "x.png")
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 1 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "two different models" in lines[0] and not (tmp_path / "x.png").exists()


def test_no_display_is_a_clear_error():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    r = subprocess.run([sys.executable, "-m", "smplmocap.viewer", "--max-frames", "2"], check=False,
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)  # fmt: skip
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "no display" in r.stderr and "smplmocap render" in r.stderr
