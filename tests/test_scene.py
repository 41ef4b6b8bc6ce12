"""Tests of smplmocap.view.scene, the drawing data with no GL: per-frame posing and normals, camera
maths, the sequence and its bounded cache, the floor, and the default cameras."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_smpl_model import ref_vertex_normals  # the obvious per-face loop

from smplmocap._synthetic import synthetic_model
from smplmocap.body.smpl_motion import SMPLMotion
from smplmocap.pipeline import load_trial
from smplmocap.smpl_model import SMPLModel
from smplmocap.view import scene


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
    poser = scene.BodyPoser(model, betas)
    for _ in range(3):
        pose = rng.normal(0, 0.5, (24, 3))
        trans = rng.normal(0, 1, 3)
        v, j = poser.pose(pose, trans)
        ref = model.forward(pose, betas, trans)
        assert v.shape == (model.num_vertices, 3) and j.shape == (24, 3)
        np.testing.assert_allclose(v, ref.vertices[0], atol=2e-5)
        np.testing.assert_allclose(j, ref.joints[0], atol=2e-5)


def test_vertex_normals_against_loop_and_sphere(synth):
    rng = np.random.default_rng(0)
    v = synth.v_template + rng.normal(0, 0.003, synth.v_template.shape)
    f = synth.faces[:3000]
    used = np.unique(f)
    got = scene.vertex_normals(v, f)
    np.testing.assert_allclose(got[used], ref_vertex_normals(v.astype(np.float64), f)[used], atol=5e-4)  # float32 inside
    # on the undeformed unit sphere, smooth normals point radially
    sphere = (synth.v_template - [0, 0.9, 0]) / [0.25, 0.85, 0.15]
    nrm = scene.vertex_normals(sphere, synth.faces)
    cos = np.sum(nrm * sphere / np.linalg.norm(sphere, axis=1, keepdims=True), axis=1)
    assert cos.min() > 0.99
    # batched over frames = one by one
    batch = scene.vertex_normals(np.stack([v, 2 * v]), synth.faces)
    np.testing.assert_allclose(batch[1], scene.vertex_normals(2 * v, synth.faces), atol=1e-6)


# ----------------------------------------------------------------------------------- camera maths


def _project(cam, aspect, p):
    clip = cam.projection(aspect) @ cam.view() @ np.append(p, 1.0)
    return clip[:3] / clip[3]


def test_look_at_and_perspective_hand_case():
    # camera at (0, 0, 5) looking at the origin: a point at (1, 0, 0) sits at x_ndc = f/aspect/5
    view = scene.look_at([0, 0, 5], [0, 0, 0])
    proj = scene.perspective(90.0, 2.0, 0.1, 100.0)
    clip = proj @ view @ np.array([1.0, 0.0, 0.0, 1.0])
    ndc = clip[:3] / clip[3]
    assert ndc[0] == pytest.approx(1.0 / 2.0 / 5.0, abs=1e-6)  # f = 1 / tan(45 deg) = 1
    assert ndc[1] == pytest.approx(0.0, abs=1e-6)
    # the target projects to the centre
    cam = scene.Camera(target=np.array([1.0, 2.0, 3.0]), distance=4.0, yaw=0.7, pitch=0.3)
    assert np.allclose(_project(cam, 1.5, cam.target)[:2], 0.0, atol=1e-6)
    assert np.linalg.norm(cam.eye() - cam.target) == pytest.approx(4.0)


@pytest.mark.parametrize("yaw", [0.0, 1.0, 2.5])
@pytest.mark.parametrize("aspect", [16 / 9, 0.6])
def test_fit_camera_sees_every_corner_tightly(yaw, aspect):
    lo, hi = np.array([-3.0, 0.0, -0.5]), np.array([2.0, 1.8, 1.5])
    cam = scene.fit_camera(lo, hi, aspect, yaw=yaw, margin=1.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    ndc = np.array([_project(cam, aspect, c) for c in corners])
    assert np.all(np.abs(ndc[:, :2]) <= 1.0 + 1e-5)
    assert np.max(np.abs(ndc[:, :2])) > 0.999  # tight: some corner touches the frame


def test_shadow_matrix_projects_along_light_onto_floor():
    light = np.array([0.3, 1.0, -0.2])
    m = scene.shadow_matrix(light, 0.25)
    p = np.array([1.0, 2.0, 3.0])
    q = (m @ np.append(p, 1.0))[:3]
    assert q[1] == pytest.approx(0.25)
    d = p - q
    assert np.allclose(np.cross(d, light), 0.0, atol=1e-6)  # moved along the light direction


# ---------------------------------------------------------------------------- sequence, memory


def walk_motion(frames: int = 240) -> SMPLMotion:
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
    motion = walk_motion(300)
    seq = scene.MotionSequence(motion, standin, cache_size=5)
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
    assert scene.MotionSequence(lifted, standin).floor_height() == 0.0
    lo, hi = seq.bounds()
    assert np.all(all_v.reshape(-1, 3).min(0) >= lo - 0.02)
    assert np.all(all_v.reshape(-1, 3).max(0) <= hi + 0.02)


@pytest.fixture(scope="module")
def bundled_trial():
    return load_trial()  # the bundled 07_05 walk on the stand-in body


def test_sequence_from_trial_is_the_trial(bundled_trial, standin):
    t = bundled_trial
    seq = scene.MotionSequence.from_trial(t)
    assert seq.num_frames == 517 == len(t.skeleton_positions) and seq.fps == 120.0
    assert seq.has_body and seq.is_standin
    fd = seq.frame(200)
    ref = standin.forward(t.smpl.pose[200], t.smpl.betas, t.smpl.trans[200])
    np.testing.assert_allclose(fd.vertices, ref.vertices[0], atol=2e-5)
    np.testing.assert_allclose(fd.skeleton, t.skeleton_positions[200], atol=1e-6)
    np.testing.assert_array_equal(seq.skeleton_parents, t.skeleton.parents)


def test_render_cameras_orbit_follow_fixed(bundled_trial):
    seq = scene.MotionSequence.from_trial(bundled_trial)
    idx = np.arange(0, 517, 4)
    fixed = scene.render_cameras(seq, idx, 16 / 9, "fixed", 30.0)
    assert len(fixed) == idx.size
    assert all(np.allclose(c.target, fixed[0].target) and c.yaw == fixed[0].yaw for c in fixed)
    orbit = scene.render_cameras(seq, idx, 16 / 9, "orbit", 30.0)
    # one turn per 12 s of output; output frame k is shown at k / 30 s
    assert orbit[30].yaw - orbit[0].yaw == pytest.approx(2 * math.pi * 1.0 / 12.0)
    assert orbit[0].distance >= fixed[0].distance - 1e-9  # far enough from every angle
    follow = scene.render_cameras(seq, idx, 16 / 9, "follow", 30.0)
    targets = seq.follow_targets()
    np.testing.assert_allclose(follow[10].target, targets[idx[10]])
    with pytest.raises(ValueError, match="camera"):
        scene.render_cameras(seq, idx, 1.0, "dolly", 30.0)


def test_floor_layout_covers_the_motion(bundled_trial):
    seq = scene.MotionSequence.from_trial(bundled_trial)
    y, center, radius = scene.floor_layout(seq)
    lo, hi = seq.bounds()
    # the capture's own floor (its foot contacts' plane, a few cm above y = 0 for CMU), not snapped
    assert y == seq.floor_height() == bundled_trial.smpl.extra["floor"] > 0.02
    assert np.all(np.abs(np.array([lo[0], hi[0]]) - center[0]) < radius)
    assert np.all(np.abs(np.array([lo[2], hi[2]]) - center[2]) < radius)
