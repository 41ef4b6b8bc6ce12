"""Tests of smplmocap.render: the fast per-frame posing, normals, camera maths, frame selection,
the offscreen EGL renderer (in process) and ``smplmocap render`` (in a subprocess)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, trial_paths

from smplmocap import render
from smplmocap._synthetic import synthetic_model
from smplmocap.errors import DisplayUnavailableError
from smplmocap.smpl_model import SMPLModel
from smplmocap.smpl_motion import SMPLMotion


@pytest.fixture(scope="module")
def standin() -> SMPLModel:
    return SMPLModel.load()


@pytest.fixture(scope="module")
def synth() -> SMPLModel:
    return synthetic_model()


# ------------------------------------------------------------------------------ posing, normals


@pytest.mark.parametrize("which", ["standin", "synth"])
def test_body_poser_matches_model_forward(which, request):
    model = request.getfixturevalue(which)
    rng = np.random.default_rng(3)
    betas = rng.normal(0, 1, model.num_betas)
    poser = render.BodyPoser(model, betas)
    for _ in range(3):
        pose = rng.normal(0, 0.5, (24, 3))
        trans = rng.normal(0, 1, 3)
        v, j = poser.pose(pose, trans)
        ref = model.forward(pose, betas, trans)
        assert v.shape == (model.num_vertices, 3) and j.shape == (24, 3)
        np.testing.assert_allclose(v, ref.vertices[0], atol=2e-5)
        np.testing.assert_allclose(j, ref.joints[0], atol=2e-5)


def _normals_slow(v, f):
    """The obvious implementation: accumulate each face's cross product on its corners."""
    v = v.astype(np.float64)
    out = np.zeros_like(v)
    for a, b, c in f:
        fn = np.cross(v[b] - v[a], v[c] - v[a])
        out[a] += fn
        out[b] += fn
        out[c] += fn
    with np.errstate(invalid="ignore"):  # vertices in no face
        return out / np.linalg.norm(out, axis=1, keepdims=True)


def test_vertex_normals_against_loop_and_sphere(synth):
    rng = np.random.default_rng(0)
    v = synth.v_template + rng.normal(0, 0.003, synth.v_template.shape)
    f = synth.faces[:3000]
    used = np.unique(f)
    got = render.vertex_normals(v, f)
    np.testing.assert_allclose(got[used], _normals_slow(v, f)[used], atol=5e-4)  # float32 inside
    # on the undeformed unit sphere, smooth normals point radially
    sphere = (synth.v_template - [0, 0.9, 0]) / [0.25, 0.85, 0.15]
    nrm = render.vertex_normals(sphere, synth.faces)
    cos = np.sum(nrm * sphere / np.linalg.norm(sphere, axis=1, keepdims=True), axis=1)
    assert cos.min() > 0.99
    # batched over frames = one by one
    batch = render.vertex_normals(np.stack([v, 2 * v]), synth.faces)
    np.testing.assert_allclose(batch[1], render.vertex_normals(2 * v, synth.faces), atol=1e-6)


# ----------------------------------------------------------------------------------- camera maths


def _project(cam, aspect, p):
    clip = cam.projection(aspect) @ cam.view() @ np.append(p, 1.0)
    return clip[:3] / clip[3]


def test_look_at_and_perspective_hand_case():
    # camera at (0, 0, 5) looking at the origin: a point at (1, 0, 0) sits at x_ndc = f/aspect/5
    view = render.look_at([0, 0, 5], [0, 0, 0])
    proj = render.perspective(90.0, 2.0, 0.1, 100.0)
    clip = proj @ view @ np.array([1.0, 0.0, 0.0, 1.0])
    ndc = clip[:3] / clip[3]
    assert ndc[0] == pytest.approx(1.0 / 2.0 / 5.0, abs=1e-6)  # f = 1 / tan(45 deg) = 1
    assert ndc[1] == pytest.approx(0.0, abs=1e-6)
    # the target projects to the centre
    cam = render.Camera(target=np.array([1.0, 2.0, 3.0]), distance=4.0, yaw=0.7, pitch=0.3)
    assert np.allclose(_project(cam, 1.5, cam.target)[:2], 0.0, atol=1e-6)
    assert np.linalg.norm(cam.eye() - cam.target) == pytest.approx(4.0)


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5])
@pytest.mark.parametrize("aspect", [16 / 9, 0.6])
def test_fit_camera_sees_every_corner_tightly(yaw, aspect):
    lo, hi = np.array([-3.0, 0.0, -0.5]), np.array([2.0, 1.8, 1.5])
    cam = render.fit_camera(lo, hi, aspect, yaw=yaw, margin=1.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    ndc = np.array([_project(cam, aspect, c) for c in corners])
    assert np.all(np.abs(ndc[:, :2]) <= 1.0 + 1e-5)
    assert np.max(np.abs(ndc[:, :2])) > 0.999  # tight: some corner touches the frame


def test_shadow_matrix_projects_along_light_onto_floor():
    light = np.array([0.3, 1.0, -0.2])
    m = render.shadow_matrix(light, 0.25)
    p = np.array([1.0, 2.0, 3.0])
    q = (m @ np.append(p, 1.0))[:3]
    assert q[1] == pytest.approx(0.25)
    d = p - q
    assert np.allclose(np.cross(d, light), 0.0, atol=1e-6)  # moved along the light direction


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


# ---------------------------------------------------------------------------- sequence, memory


def _walk_motion(frames: int = 240) -> SMPLMotion:
    """A synthetic walk-like motion: swinging hips and knees, moving forward along +x."""
    t = np.arange(frames) / 120.0
    pose = np.zeros((frames, 24, 3), np.float32)
    pose[:, 1, 0] = 0.5 * np.sin(2 * np.pi * t)  # left hip
    pose[:, 2, 0] = -0.5 * np.sin(2 * np.pi * t)  # right hip
    pose[:, 4, 0] = 0.4 * (1 + np.sin(2 * np.pi * t))  # knees
    pose[:, 5, 0] = 0.4 * (1 - np.sin(2 * np.pi * t))
    trans = np.zeros((frames, 3), np.float32)
    trans[:, 0] = 1.2 * t
    return SMPLMotion(pose=pose, trans=trans, betas=np.zeros(10, np.float32), fps=120.0)


def test_sequence_frames_equal_forward_and_cache_is_bounded(standin):
    motion = _walk_motion(300)
    seq = render.MotionSequence(motion, standin, cache_size=5)
    for i in range(0, 300, 7):
        seq.frame(i)
    assert len(seq._cache) <= 5
    fd = seq.frame(123)
    ref = standin.forward(motion.pose[123], motion.betas, motion.trans[123])
    np.testing.assert_allclose(fd.vertices, ref.vertices[0], atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(fd.normals, axis=1), 1.0, atol=1e-4)
    # nothing F x N is kept: the arrays the sequence owns are of parameter size
    owned = sum(a.nbytes for a in vars(seq).values() if isinstance(a, np.ndarray))
    assert owned < 300 * standin.num_vertices * 3 * 4 / 20
    # the floor is the 10th percentile of each frame's lowest point (checked on all frames),
    # snapped to y = 0 when within 10 cm of it
    all_v = standin.forward(motion.pose, motion.betas, motion.trans).vertices
    lows = all_v[..., 1].min(axis=1)  # (F,)
    level = float(np.percentile(lows, 10))
    assert abs(level) > 0.1  # this synthetic motion does not stand on y = 0
    assert seq.floor_height() == pytest.approx(level, abs=5e-3)
    lifted = SMPLMotion(pose=motion.pose, trans=motion.trans + [0, 0.05 - level, 0], betas=motion.betas)
    assert render.MotionSequence(lifted, standin).floor_height() == 0.0
    lo, hi = seq.bounds()
    assert np.all(all_v.reshape(-1, 3).min(0) >= lo - 0.02)
    assert np.all(all_v.reshape(-1, 3).max(0) <= hi + 0.02)


# ---------------------------------------------------------------------- offscreen GL (in process)


def _egl_or_skip():
    try:
        with render.OffscreenContext(32, 32):
            pass
    except DisplayUnavailableError as exc:
        pytest.skip(f"no EGL here: {exc}")


def _warm_mask(img):
    """Pixels of the body's warm colour (floor, background and shadow are neutral greys)."""
    i = img.astype(int)
    return (i[..., 0] - i[..., 2] > 40) & (i[..., 0] - i[..., 1] > 20)


def _color_mask(img, rgb, tol=40):
    target = np.array(rgb) * 255.0
    return np.all(np.abs(img.astype(float) - target) < tol, axis=-1)


@pytest.mark.display
def test_render_frames_offscreen(standin):
    _egl_or_skip()
    motion = _walk_motion(240)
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
    # the iterator gives the same first frame
    it = render.render_frames(motion, standin, size=(160, 120), fps=30, frames="0:120",
                              camera="follow", lazy=True)  # fmt: skip
    np.testing.assert_array_equal(next(iter(it)), imgs[0])


@pytest.mark.display
def test_render_skeleton_overlay_and_caption(standin):
    _egl_or_skip()
    motion = _walk_motion(4)
    # a fake "ASF skeleton": a chain standing at the body's root path
    pts = np.zeros((4, 3, 3), np.float32)
    pts[:, :, 1] = [0.9, 1.3, 1.7]
    pts[:, :, 0] = motion.trans[:, None, 0]
    kw = {"size": (160, 120), "fps": None, "camera": "fixed", "skeleton_positions": pts,
          "skeleton_parents": [-1, 0, 1]}  # fmt: skip
    plain = render.render_frames(motion, standin, skeleton=False, **kw)[0]
    skel = render.render_frames(motion, standin, skeleton=True, **kw)[0]
    green = render.SKELETON_COLOR
    assert _color_mask(plain, green).sum() == 0
    assert _color_mask(skel, green).sum() > 20
    # the stand-in body gets a caption burned in at the bottom left; caption="" removes it
    none = render.render_frames(motion, standin, caption="", **kw)[0]
    corner = (slice(100, 120), slice(0, 90))
    assert np.abs(plain[corner].astype(int) - none[corner]).sum() > 500
    # a real (not stand-in) model gets no caption by default
    assert render.STANDIN_CAPTION.startswith("stand-in body")


# ------------------------------------------------------------------ `smplmocap render` subprocess


def _cli(*args, env=None, timeout=240):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "smplmocap", *map(str, args)], check=False, capture_output=True,
                          text=True, cwd=ROOT, env=e, timeout=timeout)  # fmt: skip


@pytest.mark.display
@pytest.mark.slow
def test_cli_render_mp4_two_seconds(tmp_path):
    _egl_or_skip()
    asf, amc, _ = trial_paths("07_05")
    out = tmp_path / "walk.mp4"
    r = _cli("render", asf, amc, "-o", out, "--size", "320x240", "--fps", "30", "--frames", "0:240",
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
    # existing output is refused without --overwrite, one line, no traceback
    r2 = _cli("render", asf, amc, "-o", out, "--frames", "0:8", "--no-progress")
    assert r2.returncode != 0 and "already exists" in r2.stderr and "Traceback" not in r2.stderr


@pytest.mark.display
def test_cli_render_gif_and_png_folder(tmp_path):
    _egl_or_skip()
    asf, amc, _ = trial_paths("07_05")
    gif = tmp_path / "walk.gif"
    r = _cli("render", asf, amc, "-o", gif, "--size", "96x64", "--fps", "10", "--frames", "0:48",
             "--camera", "fixed", "--skeleton", "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    import imageio.v3 as iio

    g = iio.imread(gif)
    assert g.shape[0] == 4 and g.shape[1:3] == (64, 96)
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
    asf, amc, _ = trial_paths("07_05")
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
        render.OffscreenContext(16, 16)


def test_render_module_imports_no_gl():
    code = ("import sys, smplmocap.render, smplmocap.viewer; "
            "print(any(m.split('.')[0] in ('OpenGL', 'pygame') for m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd=ROOT)
    assert r.stdout.strip() == "False", r.stderr



@pytest.mark.display
@pytest.mark.parametrize("camera", ["orbit", "fixed"])
def test_default_cameras_keep_the_whole_motion_in_view(camera):
    _egl_or_skip()
    asf, amc, n = trial_paths("07_05")
    seq = render.load_trial(asf, amc).sequence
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
