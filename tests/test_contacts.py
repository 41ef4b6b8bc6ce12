"""Foot contacts (smplmocap.retargeting.contacts): a synthetic walk with hand-computed contacts, and the
bundled 07_05 walk against a simple detector written here on an independent FK."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import trial_paths
from test_asf_amc import reference_fk

from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.retargeting.contacts import (
    FootContacts,
    detect_contacts,
    foot_figures,
    foot_vertex_indices,
    ground_offset,
    skeleton_foot_points,
)

FPS = 120.0
STEP = 0.5  # metres per swing
SWING = 30  # frames per swing
#: foot points relative to the foot's floor point: ankle above the heel, ball, toe tip
FOOT = np.array([[0.0, 0.08, -0.05], [0.0, 0.0, 0.10], [0.0, 0.0, 0.15]])


def _floor(z, base=0.03, slope=0.02):
    return base + slope * z


def _foot(stances, frames, x, z0, *, hold=None):
    """(F, 3, 3) points of one foot standing still during ``stances`` [(a, b)] and swinging
    STEP forward (constant speed, an arc 0.15 m high) between them; ``hold``: held still
    that high above the floor all trial."""
    z = np.full(frames, z0, float)
    lift = np.zeros(frames)
    if hold is None:
        pos = z0
        for (_, b), (c, _) in itertools.pairwise(stances):
            n = c - b + 1  # from the last stance frame to the first of the next
            s = np.arange(1, n) / n
            z[b:c] = pos + STEP * s
            lift[b:c] = 0.15 * np.sin(np.pi * s)
            pos += STEP
            z[c:] = pos
        for a, b in stances:
            z[a:b] = z[a]
    else:
        lift[:] = hold
    pts = np.zeros((frames, 3, 3))
    for k, (dx, dy, dz) in enumerate(FOOT):
        pts[:, k, 0] = x + dx
        pts[:, k, 2] = z + dz
        pts[:, k, 1] = _floor(z + dz) + dy + lift
    return pts


LEFT_STANCES = [(0, 50), (79, 140), (169, 240)]
RIGHT_STANCES = [(0, 95), (124, 185), (214, 240)]
FRAMES = 240


def _expected(stances, frames):
    """Hand-computed: a stance frame next to a swing frame is seen moving (central differences:
    half a swing step in one frame, 1 m/s), so each stance loses its first and last frame,
    except at the ends of the trial."""
    want = np.zeros(frames, bool)
    for a, b in stances:
        want[a + (a > 0) : b - (b < frames)] = True
    return want


def test_synthetic_walk_contacts_and_tilted_floor():
    left = _foot(LEFT_STANCES, FRAMES, 0.1, -1.0)
    right = _foot(RIGHT_STANCES, FRAMES, -0.1, -0.75)
    c = detect_contacts(left, right, FPS)
    np.testing.assert_array_equal(c.contact[:, 0], _expected(LEFT_STANCES, FRAMES))
    np.testing.assert_array_equal(c.contact[:, 1], _expected(RIGHT_STANCES, FRAMES))
    assert c.runs(0) == [(0, 49), (80, 139), (170, 240)]
    # the floor rises 2 cm per metre along z; the feet are 0.2 m apart sideways: level across
    # (the walk's principal direction is a hair off z: the feet stand at different z)
    np.testing.assert_allclose(c.slope, [0.0, 0.02], atol=1e-4)
    probe = np.array([[0.3, 0.0, 1.7], [-1.0, 5.0, -0.4]])
    np.testing.assert_allclose(c.floor_at(probe), _floor(probe[:, 2]), atol=2e-4)
    assert c.tilt_deg == pytest.approx(np.degrees(np.arctan(0.02)), rel=1e-3)
    # heights: the lowest foot point (ball or toe) sits on the floor at contact
    np.testing.assert_allclose(c.heights[c.contact], 0.0, atol=1e-4)
    swing = ~c.contact[:, 0] & (np.arange(FRAMES) > 60) & (np.arange(FRAMES) < 70)
    assert (c.heights[swing, 0] > 0.1).all()  # mid-swing the foot is 0.15 m up
    assert "floor" in repr(c) and len(repr(c)) < 120
    figs = foot_figures(left, right, c.contact, floor=c)
    assert figs.penetration_p95 == pytest.approx(0.0, abs=0.1)  # mm
    assert figs.float_p95 == pytest.approx(0.0, abs=0.1)
    assert figs.skate_mean == pytest.approx(0.0, abs=1e-6)
    assert figs.contact_frames == int(c.contact.sum())


def test_held_foot_is_not_a_contact_and_floor_stays_low():
    left = _foot(LEFT_STANCES, FRAMES, 0.1, -1.0)
    right = _foot(RIGHT_STANCES, FRAMES, -0.1, -0.75, hold=0.30)  # still, 0.3 m up all trial
    c = detect_contacts(left, right, FPS)
    assert not c.contact[:, 1].any()
    np.testing.assert_array_equal(c.contact[:, 0], _expected(LEFT_STANCES, FRAMES))
    np.testing.assert_allclose(c.heights[:, 1], 0.30, atol=1e-9)


def test_a_sunk_stance_stays_a_contact_and_does_not_move_the_floor():
    """One stance 80 mm into the floor (a capture glitch, CMU's 131_04 dance has such): still
    a contact, and the floor stays where the other stances are (swings of half a second)."""
    frames = 290
    lstances, rstances = [(0, 50), (110, 170), (230, 290)], [(0, 80), (140, 200), (260, 290)]
    left = _foot(lstances, frames, 0.1, -1.0)
    right = _foot(rstances, frames, -0.1, -0.75)
    a, b = lstances[1]
    left[a - 3 : b + 3, :, 1] -= 0.08
    c = detect_contacts(left, right, FPS)
    np.testing.assert_array_equal(c.contact[:, 0], _expected(lstances, frames))
    np.testing.assert_array_equal(c.contact[:, 1], _expected(rstances, frames))
    np.testing.assert_allclose(c.heights[a + 1 : b - 1, 0], -0.08, atol=2e-3)
    np.testing.assert_allclose(c.heights[c.contact[:, 1], 1], 0.0, atol=2e-3)


def test_level_floor_at_height_and_up_axis_z():
    """Z-up points and a level floor at 1.1 m (a capture with another origin)."""
    left = _foot(LEFT_STANCES, FRAMES, 0.1, -1.0)
    right = _foot(RIGHT_STANCES, FRAMES, -0.1, -0.75)
    for pts in (left, right):
        pts[..., 1] -= _floor(pts[..., 2]) - 1.1  # level floor at 1.1 m
    zl, zr = (p[..., [0, 2, 1]] for p in (left, right))  # (x, y, z) -> (x, z, y): z is up
    c = detect_contacts(zl, zr, FPS, up="z")
    assert c.up == 2
    assert c.floor == pytest.approx(1.1, abs=1e-9)
    np.testing.assert_allclose(c.slope, 0.0, atol=1e-9)
    np.testing.assert_array_equal(c.contact[:, 0], _expected(LEFT_STANCES, FRAMES))
    # ground_offset: the points sit 1.1 m above a floor at 0
    assert ground_offset(zl, zr, c.contact, floor=0.0, up="z") == pytest.approx(-1.1, abs=1e-9)
    assert ground_offset(zl, zr, c.contact, floor=c, up="z") == pytest.approx(0.0, abs=1e-9)


def test_figures_of_a_sunk_and_sliding_foot():
    left = _foot(LEFT_STANCES, FRAMES, 0.1, -1.0)
    right = _foot(RIGHT_STANCES, FRAMES, -0.1, -0.75)
    c = detect_contacts(left, right, FPS)
    sunk = left.copy()
    sunk[..., 1] -= 0.02  # 20 mm into the floor
    slide = np.where(c.contact[:, 0])[0]
    sunk[slide, :, 0] += 0.001 * np.arange(slide.size)[:, None]  # slides 1 mm a frame sideways
    f = foot_figures(sunk, right, c.contact, floor=c)
    n_left, n_right = c.contact.sum(axis=0)
    assert f.penetration_mean == pytest.approx(20.0 * n_left / (n_left + n_right), rel=1e-3)
    assert f.penetration_p95 == pytest.approx(20.0, rel=1e-3)
    assert f.float_p95 == pytest.approx(0.0, abs=0.1) and f.abs_p95 == pytest.approx(20.0, rel=1e-3)
    # skate: 1 mm per frame within each left run (runs jump between each other: not counted)
    steps = sum(b - a - 1 for a, b in c.runs(0))
    assert f.skate_mean == pytest.approx(1.0 * steps / (steps + sum(b - a - 1 for a, b in c.runs(1))), rel=1e-6)
    assert "sink" in f.line()


def test_bad_input_is_refused():
    pts = np.zeros((10, 3, 3))
    with pytest.raises(ValueError, match="left"):
        detect_contacts(np.zeros((10, 3)), pts, FPS)
    with pytest.raises(ValueError, match="frames"):
        detect_contacts(pts, np.zeros((9, 3, 3)), FPS)
    with pytest.raises(ValueError, match="fps"):
        detect_contacts(pts, pts, 0.0)
    with pytest.raises(ValueError, match="up axis"):
        detect_contacts(pts, pts, FPS, up="w")
    empty = detect_contacts(np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), FPS)
    assert empty.frames == 0 and isinstance(empty, FootContacts)
    still = detect_contacts(pts[:4], pts[:4], FPS)  # four still frames: shorter than a contact
    assert not still.contact.any()
    assert detect_contacts(pts, pts, FPS).contact.all()  # ten (83 ms): a contact


# ---------------------------------------------------------------------------------- real data


def _simple_contacts(P, names, fps):
    """(F, 2) a simple detector: the ball of the foot (far end of lfoot / rfoot) moves less than
    0.15 m/s and is within 40 mm of its lowest over the neighbouring second."""
    out = []
    for bone in ("lfoot", "rfoot"):
        p = P[:, names.index(bone)]
        v = np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps
        h = p[:, 1]
        w = int(fps // 2)
        low = np.array([h[max(0, f - w) : f + w + 1].min() for f in range(len(h))])
        out.append((v < 0.15) & (h < low + 0.04))
    return np.stack(out, axis=1)


def reference_positions(name="07_05"):
    asf, amc, _ = trial_paths(name)
    skel = read_asf(asf)
    motion = read_amc(amc, skel)
    _, P = reference_fk(skel, motion.channels, motion.angle_unit, skel.scale)
    return skel, P


def test_bundled_walk_contacts_against_a_simple_detector():
    skel, P = reference_positions()
    names = [b.name for b in skel.bones]
    left, right = skeleton_foot_points(skel, P)
    c = detect_contacts(left, right, FPS)
    simple = _simple_contacts(P, names, FPS)
    # every frame the simple detector calls planted is a contact, and the contacts add little
    assert (c.contact[simple]).mean() > 0.97
    assert c.contact.sum() < 1.6 * simple.sum()
    # a walk: 3-5 stances per foot over 517 frames (the first and last cut by the trial's
    # ends; the right toe-off at the start flickers), the whole ones about a second
    for side in range(2):
        runs = c.runs(side)
        assert 3 <= len(runs) <= 5, runs
        long = [b - a for a, b in runs if b - a > 60]
        assert len(long) >= 2 and all(80 <= n <= 130 for n in long), runs
    assert not (c.contact[:, 0] & c.contact[:, 1]).all()
    # the capture floor rises along the walk: fitted here from the ball's height at each
    # simple-detector contact against its z, by a straight line
    ball = np.concatenate([P[simple[:, i], names.index(b)] for i, b in enumerate(("lfoot", "rfoot"))])
    slope_z = np.polyfit(ball[:, 2], ball[:, 1], 1)[0]
    assert 0.01 < slope_z < 0.03
    assert c.slope[1] == pytest.approx(slope_z, abs=0.004)
    assert abs(c.slope[0]) < 0.01
    # at contact the lowest foot point keeps to that floor within a few mm
    figs = foot_figures(left, right, c.contact, floor=c)
    assert figs.abs_p95 < 15.0 and figs.skate_mean < 2.0


def test_foot_vertices_of_the_stand_in_are_its_feet():
    from smplmocap import SMPLModel

    model = SMPLModel.load(None)
    li, ri = foot_vertex_indices(model)
    v = np.asarray(model.v_template)
    J = np.asarray(model.rest_joints())
    assert 50 < li.size < 2000 and 50 < ri.size < 2000
    assert (v[li, 0] > 0).all() and (v[ri, 0] < 0).all()  # the left side is +x
    assert v[li, 1].max() < J[4, 1]  # below the left knee
    assert v[li, 1].min() == pytest.approx(v[:, 1].min(), abs=0.01)  # the soles are the lowest


def test_posed_feet_match_the_full_forward_pass():
    """posed_feet skins only the feet; the whole body's forward pass is the reference (a body
    with pose blend shapes, and the stand-in)."""
    from smplmocap import SMPLModel
    from smplmocap._synthetic import synthetic_model
    from smplmocap.retargeting.contacts import posed_feet

    rng = np.random.default_rng(5)
    pose = rng.normal(0, 0.4, (7, 24, 3))
    trans = rng.normal(0, 1, (7, 3))
    for model in (synthetic_model(), SMPLModel.load(None)):
        betas = rng.normal(0, 1, model.num_betas)
        left, right, joints, rot = posed_feet(model, pose, betas, trans)
        out = model.forward(pose, betas, trans)
        li, ri = foot_vertex_indices(model)
        np.testing.assert_allclose(left, out.vertices[:, li], atol=2e-5)
        np.testing.assert_allclose(right, out.vertices[:, ri], atol=2e-5)
        np.testing.assert_allclose(joints, out.joints, atol=2e-5)
        np.testing.assert_allclose(rot, out.glob_transforms[..., :3, :3], atol=2e-5)
