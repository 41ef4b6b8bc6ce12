"""Feet on the floor (smplmocap.retargeting.feet): grounding, leg IK, the options and the fidelity figures.

Contacts are checked against the simple detector of tests/test_contacts.py, run on the
independent reference FK of tests/test_asf_amc.py, not against the code under test."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from conftest import trial_paths
from test_contacts import _simple_contacts, reference_positions

import smplmocap
from smplmocap import SMPLModel, fidelity, load_npz
from smplmocap.cli import main
from smplmocap.imitator import Imitator
from smplmocap.retargeting.contacts import FootContacts, foot_figures, foot_vertex_indices
from smplmocap.retargeting.feet import BLEND_S, two_bone_ik
from smplmocap.smpl_model import SMPL_JOINT_NAMES

LEG_JOINTS = [SMPL_JOINT_NAMES.index(n) for n in
              ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")]  # fmt: skip


@functools.lru_cache(maxsize=1)
def body() -> SMPLModel:
    return SMPLModel.load(None)


@functools.lru_cache(maxsize=1)
def reference():
    """(skeleton, reference FK positions, simple contacts (F, 2)) of the bundled walk."""
    skel, P = reference_positions()
    return skel, P, _simple_contacts(P, [b.name for b in skel.bones], 120.0)


def _lows(smpl, model=None):
    """(F, 2) the lowest left / right foot vertex height above the floor the motion stands on
    (a grounded capture's own, ``extra["floor"]``; else y = 0), posed independently of
    smplmocap.retargeting.feet."""
    model = model or body()
    v = np.asarray(model.forward(smpl.pose, smpl.betas, smpl.trans).vertices, np.float64)
    lows = np.stack([v[:, idx, 1].min(axis=1) for idx in foot_vertex_indices(model)], axis=1)
    return lows - smpl.extra.get("floor", 0.0)


@functools.cache
def _motions():
    motion = smplmocap.load(*trial_paths("07_05")[:2])
    raw = smplmocap.retarget(motion, body(), ground=False)
    grounded = smplmocap.retarget(motion, body())
    fixed = smplmocap.retarget(motion, body(), fix_feet=True)
    return motion, raw, grounded, fixed


# ---------------------------------------------------------------------------------- IK geometry


def test_two_bone_ik_reaches_keeps_lengths_and_the_knee_side():
    rng = np.random.default_rng(3)
    F = 300
    H = rng.normal(0, 0.3, (F, 3))
    thigh = rng.normal(0, 1, (F, 3))
    thigh *= rng.uniform(0.35, 0.45, (F, 1)) / np.linalg.norm(thigh, axis=1, keepdims=True)
    shin = rng.normal(0, 1, (F, 3))
    shin *= rng.uniform(0.35, 0.45, (F, 1)) / np.linalg.norm(shin, axis=1, keepdims=True)
    K, A = H + thigh, H + thigh + shin
    l1, l2 = np.linalg.norm(thigh, axis=1), np.linalg.norm(shin, axis=1)
    T = A + rng.normal(0, 0.05, (F, 3))  # targets near the ankle
    d = np.linalg.norm(T - H, axis=1)
    ok = (d < 0.99 * (l1 + l2)) & (d > 1.01 * np.abs(l1 - l2))
    hinge = np.cross(thigh, shin)
    K2, R1, R2 = two_bone_ik(H, K, A, T, hinge)
    for R in (R1, R2):  # proper rotations
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # the rotations carry the bones: knee' = H + R1 thigh, ankle' = knee' + R2 shin
    np.testing.assert_allclose(H + np.einsum("fij,fj->fi", R1, thigh), K2, atol=1e-12)
    A2 = K2 + np.einsum("fij,fj->fi", R2, shin)
    np.testing.assert_allclose(A2[ok], T[ok], atol=1e-9)  # the foot at the target
    np.testing.assert_allclose(np.linalg.norm(K2 - H, axis=1), l1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(A2 - K2, axis=1), l2, atol=1e-12)
    # the knee stays on its side of the hip-target line (it bends the way it bent)
    e = (T - H) / d[:, None]

    def side(k):
        off = k - H
        return off - np.sum(off * e, 1, keepdims=True) * e

    assert (np.sum(side(K)[ok] * side(K2)[ok], 1) > 0).all()
    # out of reach: the leg points at the target, stretched
    far = H + (T - H) / d[:, None] * 2.0
    K3, _R1f, R2f = two_bone_ik(H, K, A, far, hinge)
    A3 = K3 + np.einsum("fij,fj->fi", R2f, shin)
    np.testing.assert_allclose(np.linalg.norm(A3 - H, axis=1), l1 + l2, rtol=1e-6)
    cos = np.sum((A3 - H) * (far - H), 1) / np.linalg.norm(A3 - H, axis=1) / np.linalg.norm(far - H, axis=1)
    assert (cos > 1 - 1e-9).all()


# ---------------------------------------------------------------------------------- grounding


def _shifted_motion(dy: float):
    """The bundled walk with the root raised by dy metres (AMC root ty channel)."""
    motion = smplmocap.load(*trial_paths("07_05")[:2])
    skel = motion.skeleton
    ty = skel.channel_slices[0].start + list(skel.channels[0]).index("ty")
    ch = motion.channels.copy()
    ch[:, ty] += dy / skel.scale
    return dataclasses.replace(motion, channels=ch)


def test_grounding_puts_the_contacts_on_the_floor():
    _, _, simple = reference()
    _motion, raw, grounded, _ = _motions()
    # one vertical offset, nothing else
    np.testing.assert_array_equal(grounded.pose, raw.pose)
    shift = np.asarray(grounded.trans, np.float64) - raw.trans
    np.testing.assert_allclose(shift - shift[0], 0.0, atol=1e-6)
    assert shift[0, 0] == 0 and shift[0, 2] == 0
    assert abs(np.median(_lows(grounded)[simple])) < 0.004  # (contacts detected another way)
    # a capture 40 mm higher: its floor is 40 mm higher, and the grounded body stands on it
    # (the capture's world is kept), as the raw body (no grounding) does
    up = _shifted_motion(0.04)
    up_raw = smplmocap.retarget(up, body(), ground=False)
    up_grounded = smplmocap.retarget(up, body())
    assert np.median(_lows(up_raw)[simple]) == pytest.approx(np.median(_lows(raw)[simple]) + 0.04, abs=0.002)
    assert abs(np.median(_lows(up_grounded)[simple])) < 0.004
    assert up_grounded.extra["floor"] == pytest.approx(grounded.extra["floor"] + 0.04, abs=0.002)
    assert up_grounded.extra["ground_offset"] == pytest.approx(grounded.extra["ground_offset"], abs=0.002)


# ---------------------------------------------------------------------------------- --fix-feet


def test_fix_feet_pins_contacts_and_leaves_the_rest():
    _, _, simple = reference()
    motion, _raw, grounded, fixed = _motions()
    h_fixed, h_grounded = _lows(fixed)[simple], _lows(grounded)[simple]
    assert np.percentile(np.abs(h_fixed), 95) <= 0.010
    assert np.percentile(np.abs(h_grounded), 95) > 0.020  # the capture floor is tilted
    # skate at the independent contacts: no worse than the grounded body's + 1 mm/frame
    li, ri = foot_vertex_indices(body())

    def skate(m):
        v = np.asarray(body().forward(m.pose, m.betas, m.trans).vertices, np.float64)
        return foot_figures(v[:, li], v[:, ri], simple).skate_mean

    assert skate(fixed) <= skate(grounded) + 1.0
    # far from every contact of a leg, that leg keeps its pose exactly; non-leg joints always
    blend = round(BLEND_S * 120)
    others = [j for j in range(24) if j not in LEG_JOINTS]
    np.testing.assert_array_equal(fixed.pose[:, others], grounded.pose[:, others])
    contacts = fixed_contacts(motion)
    for side, joints in ((0, (1, 4, 7)), (1, (2, 5, 8))):
        c = contacts.contact[:, side]
        near = np.convolve(c, np.ones(2 * blend + 3), mode="same") > 0
        far = ~near
        assert far.sum() > 50
        np.testing.assert_array_equal(fixed.pose[far][:, list(joints)], grounded.pose[far][:, list(joints)])
    # the ankle (foot) keeps its world rotation; bone lengths kept; the knee bends forward
    og = body().forward(grounded.pose, grounded.betas, grounded.trans)
    of = body().forward(fixed.pose, fixed.betas, fixed.trans)
    for ankle in (7, 8):
        Ra, Rb = og.glob_transforms[:, ankle, :3, :3], of.glob_transforms[:, ankle, :3, :3]
        cos = (np.trace(np.swapaxes(Ra, 1, 2) @ Rb, axis1=1, axis2=2) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.05
    for a, b in ((1, 4), (4, 7), (2, 5), (5, 8)):
        np.testing.assert_allclose(np.linalg.norm(of.joints[:, a] - of.joints[:, b], axis=-1),
                                   np.linalg.norm(og.joints[:, a] - og.joints[:, b], axis=-1), atol=1e-5)  # fmt: skip
    forward = og.glob_transforms[:, 0, :3, 2]  # the pelvis' +z: where the body faces
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        H, K, A = (np.asarray(of.joints[:, j], np.float64) for j in (hip, knee, ankle))
        e = (A - H) / np.linalg.norm(A - H, axis=1, keepdims=True)
        off = (K - H) - np.sum((K - H) * e, 1, keepdims=True) * e
        bent = np.linalg.norm(off, axis=1) > 0.02
        assert (np.sum(off[bent] * forward[bent], 1) > 0).mean() > 0.99
    assert smplmocap.imitator.count_flips(fixed.pose) == 0


def fixed_contacts(motion) -> FootContacts:
    from smplmocap.asf_amc import forward_kinematics
    from smplmocap.retargeting.feet import capture_contacts

    fk = forward_kinematics(motion.skeleton, motion)
    return capture_contacts(motion.skeleton, fk.positions, motion.fps)


def test_fidelity_reports_the_feet():
    motion, raw, grounded, fixed = _motions()
    reps = {name: fidelity(motion.skeleton, motion, m, body()) for name, m in
            (("raw", raw), ("grounded", grounded), ("fixed", fixed))}  # fmt: skip
    for rep in reps.values():
        assert isinstance(rep.contacts, FootContacts) and rep.contacts.frames == 517
        src = rep.feet_source
        assert src.contact_frames == rep.feet_body.contact_frames > 300
        assert src.abs_p95 < 15 and 0 < src.skate_mean < 2
    # the body's figures follow the body: independent lows at the report's own contacts
    for name, m in (("grounded", grounded), ("fixed", fixed)):
        c = reps[name].contacts.contact
        h = _lows(m)[c] * 1000
        assert reps[name].feet_body.penetration_mean == pytest.approx(np.maximum(-h, 0).mean(), abs=0.01)
        assert reps[name].feet_body.float_p95 == pytest.approx(np.percentile(np.maximum(h, 0), 95), abs=0.01)
    assert reps["fixed"].feet_body.abs_p95 <= 10 < reps["grounded"].feet_body.abs_p95
    assert reps["fixed"].limb_direction_mean < reps["raw"].limb_direction_mean + 2.0


# ---------------------------------------------------------------------------------- options


def test_convert_ground_and_fix_feet_options(tmp_path):
    asf, amc, _n = trial_paths("07_05")
    outs = {}
    for tag, extra in (("default", []), ("raw", ["--no-ground"]), ("fix", ["--fix-feet"]),
                       ("fixz", ["--fix-feet", "--up", "z"])):  # fmt: skip
        out = tmp_path / f"{tag}.npz"
        assert main(["convert", str(asf), str(amc), "-o", str(out), *extra]) == 0
        outs[tag] = load_npz(out)
    motion = smplmocap.load(asf, amc)
    imitated = Imitator(motion.skeleton, body()).retarget(motion)
    np.testing.assert_allclose(outs["raw"].trans, imitated.trans, atol=1e-6)
    np.testing.assert_array_equal(outs["default"].pose, imitated.pose)
    assert np.ptp(outs["default"].trans[:, 1] - imitated.trans[:, 1]) < 1e-6
    others = [j for j in range(24) if j not in LEG_JOINTS]
    np.testing.assert_array_equal(outs["fix"].pose[:, others], imitated.pose[:, others])
    assert np.abs(outs["fix"].pose[:, LEG_JOINTS] - imitated.pose[:, LEG_JOINTS]).max() > 0.01
    # the Z-up file is the same body turned
    back = outs["fixz"].to_up("y")
    np.testing.assert_allclose(_lows(back), _lows(outs["fix"]), atol=1e-5)
    for command in ("export", "render", "view"):
        assert main([command, "--help"]) == 0  # the options parse everywhere


# ---------------------------------------------------------------------------------- viewer


def test_c_key_toggles_contacts_in_the_state_and_help():
    from smplmocap.view.controls import HELP_LINES, ViewerState, hud_lines

    assert any(k == "C" and "contact" in d for k, d in HELP_LINES)
    st = ViewerState(show_contacts=True)

    class Seq:
        has_body, is_standin, num_frames, fps, duration = True, False, 10, 120.0, 10 / 120

    lines = hud_lines(st, Seq(), asf_name="a.asf", amc_name="b.amc", model_name="m", feet="feet: x")
    assert "contacts" in lines[1] and lines[2] == "feet: x"
