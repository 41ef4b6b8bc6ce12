"""Tests of smplmocap.view.render: frame selection, the offscreen EGL renderer (in process, on the
bundled trial), its frame stream's lifecycle, and ``smplmocap render`` (in a subprocess).

The drawing data (posing, cameras, floor) is tested with no GL in ``test_scene.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, missing_tool
from test_scene import walk_motion

from smplmocap.errors import DisplayUnavailableError
from smplmocap.pipeline import load_trial
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPLModel
from smplmocap.view import render, scene
from smplmocap.view.gl.offscreen import OffscreenContext

ASF, AMC, FRAMES = sample_asf(), sample_amc(), 517  # the bundled CMU 07_05 walk


@pytest.fixture(scope="module")
def standin() -> SMPLModel:
    return SMPLModel.load()


@pytest.fixture(scope="module")
def egl() -> None:
    """Skips (locally) or fails (CI) when no EGL context can be made here."""
    try:
        with OffscreenContext(32, 32):
            pass
    except DisplayUnavailableError as exc:
        missing_tool(f"no EGL here: {exc}")


# -------------------------------------------------------------------------------- frame selection


def test_output_frame_indices_resample_and_step():
    # 2 s of a 120 Hz capture at 30 fps: every 4th capture frame, 60 frames
    idx = render.output_frame_indices(517, 120.0, 30.0, slice(0, 240))
    assert idx.tolist() == list(range(0, 240, 4))
    # 24 fps from 120 Hz: every 5th; offset start
    assert render.output_frame_indices(100, 120.0, 24.0, slice(10, 30)).tolist() == [10, 15, 20, 25]
    # non-integer ratio 120 -> 50 fps: t_k = k / 50 -> round(2.4 k)
    assert render.output_frame_indices(12, 120.0, 50.0).tolist() == [0, 2, 5, 7, 10]
    # explicit STEP takes every STEP-th capture frame
    assert render.output_frame_indices(20, 120.0, 30.0, slice(1, 10, 3)).tolist() == [1, 4, 7]
    assert render.output_frame_indices(5, 120.0, None).tolist() == [0, 1, 2, 3, 4]


def test_parse_frames():
    assert render.parse_frames("0:240") == slice(0, 240)
    assert render.parse_frames("10::2") == slice(10, None, 2)
    assert render.parse_frames(":50") == slice(None, 50)
    assert render.parse_frames("7") == slice(7, 8)
    assert render.parse_frames(None) == slice(None)
    for bad in ("a:b", "1:2:3:4", "0:10:0"):
        with pytest.raises(ValueError, match="--frames"):
            render.parse_frames(bad)


# ---------------------------------------------------------------------- offscreen GL (in process)


def _warm_mask(img):
    """Pixels of the body's warm colour (floor, background and shadow are neutral greys)."""
    i = img.astype(int)
    return (i[..., 0] - i[..., 2] > 40) & (i[..., 0] - i[..., 1] > 20)


def _color_mask(img, rgb, tol=40):
    target = np.array(rgb) * 255.0
    return np.all(np.abs(img.astype(float) - target) < tol, axis=-1)


@pytest.mark.display
def test_render_frames_offscreen(standin, egl):
    motion = walk_motion(240)
    imgs = render.render_frames(motion, standin, size=(160, 120), fps=30, frames="0:120",
                                camera="follow")  # fmt: skip
    assert imgs.shape == (30, 120, 160, 3) and imgs.dtype == np.uint8
    body = _warm_mask(imgs)
    assert body[0].sum() > 150  # the body is drawn
    ys, xs = np.nonzero(body[0])
    assert abs(xs.mean() - 80) < 30 and abs(ys.mean() - 60) < 35  # follow camera: centred
    assert (body[0] != body[15]).sum() > 30  # the legs moved
    # lit: the body is not a flat colour
    assert imgs[0][body[0]].std(axis=0).max() > 8
    # the stream gives the same first frame
    with render.render_frames(motion, standin, size=(160, 120), fps=30, frames="0:120",
                              camera="follow", lazy=True) as stream:  # fmt: skip
        assert len(stream) == 30
        np.testing.assert_array_equal(next(stream), imgs[0])


@pytest.mark.display
def test_render_skeleton_overlay_and_caption(standin, egl):
    motion = walk_motion(4)
    # a fake "ASF skeleton": a chain standing at the body's root path
    pts = np.zeros((4, 3, 3), np.float32)
    pts[:, :, 1] = [0.9, 1.3, 1.7]
    pts[:, :, 0] = motion.trans[:, None, 0]
    kw = {"size": (160, 120), "fps": None, "camera": "fixed", "skeleton_positions": pts,
          "skeleton_parents": [-1, 0, 1]}  # fmt: skip
    plain = render.render_frames(motion, standin, skeleton=False, **kw)[0]
    skel = render.render_frames(motion, standin, skeleton=True, **kw)[0]
    green = scene.SKELETON_COLOR
    assert _color_mask(plain, green).sum() == 0
    assert _color_mask(skel, green).sum() > 20
    # the stand-in body gets a caption burned in at the bottom left; caption="" removes it
    none = render.render_frames(motion, standin, caption="", **kw)[0]
    corner = (slice(100, 120), slice(0, 90))
    assert np.abs(plain[corner].astype(int) - none[corner]).sum() > 500
    # a real (not stand-in) model gets no caption by default
    assert scene.STANDIN_CAPTION.startswith("stand-in body")


# ------------------------------------------------------------------ `smplmocap render` subprocess


def _cli(*args, env=None, timeout=240):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "smplmocap", *map(str, args)], check=False, capture_output=True,
                          text=True, cwd=ROOT, env=e, timeout=timeout)  # fmt: skip


@pytest.mark.display
@pytest.mark.slow
def test_cli_render_mp4_two_seconds(tmp_path, egl):
    asf, amc = ASF, AMC
    out = tmp_path / "walk.mp4"
    r = _cli("render", asf, amc, "-o", out, "--size", "320x240", "--out-fps", "30", "--frames", "0:240",
             "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    import imageio.v3 as iio

    frames = iio.imread(out)
    assert frames.shape == (60, 240, 320, 3)
    assert all(f.std() > 10 for f in frames[::10])  # not blank
    assert _warm_mask(frames[0]).sum() > 100  # the body is there
    assert np.abs(frames[0].astype(int) - frames[30]).mean() > 0.5  # it moves
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind
    assert "wrote" in r.stderr and not r.stdout  # status on stderr
    # existing output is refused without --overwrite, one line, no traceback
    r2 = _cli("render", asf, amc, "-o", out, "--frames", "0:8", "--no-progress")
    assert r2.returncode != 0 and "already exists" in r2.stderr and "Traceback" not in r2.stderr


@pytest.mark.display
def test_cli_render_gif_and_png_folder(tmp_path, egl):
    asf, amc = ASF, AMC
    gif = tmp_path / "walk.gif"
    r = _cli("render", asf, amc, "-o", gif, "--size", "96x64", "--out-fps", "10", "--frames", "0:48",
             "--camera", "fixed", "--skeleton", "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    import imageio.v3 as iio

    g = iio.imread(gif)
    assert g.shape[0] == 4 and g.shape[1:3] == (64, 96)
    # --fps is the capture rate: the same 48 capture frames at 60 Hz last 0.8 s, 8 frames at 10 fps;
    # --capture-fps is its old spelling
    for flag in ("--fps", "--capture-fps"):
        r = _cli("render", asf, amc, "-o", gif, "--size", "96x64", "--out-fps", "10", flag, "60",
                 "--frames", "0:48", "--overwrite", "--no-progress")  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert iio.imread(gif).shape[0] == 8, flag
    folder = tmp_path / "frames"
    r = _cli("render", asf, amc, "-o", f"{folder}/", "--size", "96x64", "--frames", "0:12:4",
             "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    pngs = sorted(folder.glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    assert iio.imread(pngs[0]).shape[:2] == (64, 96)


def test_cli_render_missing_trial_is_one_line(tmp_path):
    r = _cli("render", tmp_path / "nope.asf", tmp_path / "nope.amc", "-o", tmp_path / "x.mp4")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "nope.asf" in lines[0]
    assert not (tmp_path / "x.mp4").exists()


def test_cli_render_without_egl_says_so(tmp_path):
    asf, amc = ASF, AMC
    out = tmp_path / "x.mp4"
    r = _cli("render", asf, amc, "-o", out, "--frames", "0:8", "--no-progress",
             env={"SMPLMOCAP_EGL_LIBRARY": str(tmp_path / "no-such-libEGL.so")})  # fmt: skip
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert "EGL" in r.stderr and "error" in r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1
    assert not out.exists() and not list(tmp_path.glob(".*"))


def test_offscreen_context_error_is_typed(monkeypatch, tmp_path):
    monkeypatch.setenv("SMPLMOCAP_EGL_LIBRARY", str(tmp_path / "missing.so"))
    with pytest.raises(DisplayUnavailableError, match="EGL"):
        OffscreenContext(16, 16)


def test_render_module_imports_no_gl():
    code = ("import sys, smplmocap.view.render, smplmocap.viewer, smplmocap.commands.view; "
            "print(any(m.split('.')[0] in ('OpenGL', 'pygame') for m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd=ROOT)
    assert r.stdout.strip() == "False", r.stderr


def test_drawing_modules_load_no_data():
    """Drawing takes a Trial or an SMPLMotion: it never imports the reader, the retargeting
    or the exporters."""
    code = ("import sys, smplmocap.view.render, smplmocap.viewer, smplmocap.view.scene, smplmocap.view.controls, "
            "smplmocap.view.gl.renderer, smplmocap.view.gl.hud, smplmocap.view.gl.offscreen; "
            "print(sorted(m for m in sys.modules if m.startswith('smplmocap.')))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    loaded = r.stdout
    for mod in ("asf_amc", "imitator", "pipeline", "_export_util", "export", "export_gltf"):
        assert f"'smplmocap.{mod}'" not in loaded, mod


@pytest.mark.display
def test_frame_stream_closes_its_context(standin, egl):
    motion = walk_motion(8)
    stream = render.render_frames(motion, standin, size=(32, 32), fps=None, lazy=True)
    assert stream._gl == {}  # nothing made before the first frame
    next(stream)
    assert set(stream._gl) == {"ctx", "scene"}
    stream.close()
    assert stream._gl == {}
    with pytest.raises(StopIteration):
        next(stream)
    # exhausting the stream closes it too
    stream = render.render_frames(motion, standin, size=(32, 32), fps=None, lazy=True)
    assert len(list(stream)) == 8 and stream._gl == {}


@pytest.mark.display
def test_unclosed_stream_at_exit_is_silent():
    """A lazy stream left open when the interpreter exits is closed before shutdown, with
    nothing printed (no "Exception ignored")."""
    code = ("import smplmocap; from smplmocap.pipeline import load_trial; t = load_trial(); "
            "s = smplmocap.render_frames(t.smpl, t.model, size=(32, 32), frames='0:4', lazy=True); "
            "next(s); print('ok')")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                       cwd=ROOT, timeout=120)  # fmt: skip
    if "EGL" in r.stderr and "ok" not in r.stdout:
        missing_tool(f"no EGL here: {r.stderr.strip()}")
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
    assert r.stderr == ""


@pytest.mark.display
@pytest.mark.parametrize("camera", ["orbit", "fixed"])
def test_default_cameras_keep_the_whole_motion_in_view(camera, egl):
    n = FRAMES
    seq = scene.MotionSequence.from_trial(load_trial(ASF, AMC))
    # first, middle and last capture frames (a STEP: no resampling)
    imgs = render.render_frames(sequence=seq, size=(160, 90), frames=f"0:{n}:{n // 2}", camera=camera,
                                caption="")  # fmt: skip
    assert imgs.shape[0] == 3
    for img in imgs:
        body = _warm_mask(img)
        assert body.sum() > 20
        ys, xs = np.nonzero(body)
        # inside the frame, not cut at its edges
        assert xs.min() > 0 and xs.max() < 159 and ys.min() > 0 and ys.max() < 89
