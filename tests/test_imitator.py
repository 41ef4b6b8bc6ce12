"""Imitator tests: fidelity on the real CMU trials, anatomical bending, shape fit, continuity.

Expected values come from independent paths: the SMPL model's own skinning forward pass
(``model.forward``), bone vectors taken from forward-kinematics *positions* (not the rotations the
imitator uses), formulas typed into the test, synthetic cases with known answers.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import TRIALS, trial_paths
from scipy.spatial.transform import Rotation

import smplmocap
from smplmocap.asf_amc import forward_kinematics, read_asf
from smplmocap.errors import RetargetError
from smplmocap.imitator import (
    BETA_LIMIT,
    CMU_JOINT_MAP,
    CMU_JOINT_POSITIONS,
    Imitator,
    align_frames,
    continuous_rotvecs_from_rotmats,
    count_flips,
    fidelity,
    fit_betas,
    smpl_joints,
)
from smplmocap.smpl_model import SMPL_JOINT_NAMES, SMPLModel

NAMES = list(SMPL_JOINT_NAMES)
LIMBS = {  # SMPL joint -> (child joint, ASF bone)
    "left_hip": ("left_knee", "lfemur"),
    "right_hip": ("right_knee", "rfemur"),
    "left_knee": ("left_ankle", "ltibia"),
    "right_knee": ("right_ankle", "rtibia"),
    "left_ankle": ("left_foot", "lfoot"),
    "right_ankle": ("right_foot", "rfoot"),
    "left_shoulder": ("left_elbow", "lhumerus"),
    "right_shoulder": ("right_elbow", "rhumerus"),
    "left_elbow": ("left_wrist", "lradius"),
    "right_elbow": ("right_wrist", "rradius"),
}
STEP = 7  # frames subsampled for the skinned (vertex) forward pass


@functools.lru_cache(maxsize=1)
def body() -> SMPLModel:
    return SMPLModel.load()


@functools.cache
def retargeted(name: str):
    asf, amc, n = trial_paths(name)
    motion = smplmocap.load(asf, amc)
    assert motion.num_frames == n
    smpl = Imitator(motion.skeleton, body()).retarget(motion)
    return motion, smpl


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angle_deg(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def _capture_points(motion, names):
    """Capture position of SMPL joints from FK positions, written out from CMU_JOINT_POSITIONS."""
    sk = motion.skeleton
    pos = forward_kinematics(sk, motion).positions
    out = {}
    for n in names:
        bone, frac = CMU_JOINT_POSITIONS[n]
        b = sk.bone_index(bone)
        end = pos[:, b]
        start = end if b == 0 else pos[:, sk.parents[b]]
        out[n] = start + frac * (end - start)
    return out


# --------------------------------------------------------------------------------------------
# Fidelity on every shared trial
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(TRIALS))
def test_fidelity_limits_on_real_trials(name):
    motion, smpl = retargeted(name)
    model = body()
    F = motion.num_frames
    assert smpl.pose.shape == (F, 24, 3) and smpl.pose.dtype == np.float32
    assert smpl.trans.shape == (F, 3) and smpl.betas.shape == (model.num_betas,)
    assert (
        np.isfinite(smpl.pose).all()
        and np.isfinite(smpl.trans).all()
        and np.isfinite(smpl.betas).all()
    )

    # independent check on subsampled frames: joints from the model's skinning forward pass,
    # ASF bone vectors from FK positions (far end - start), not from the rotations
    frames = np.arange(0, F, STEP)
    out = model.forward(smpl.pose[frames], smpl.betas, smpl.trans[frames])
    J = out.joints.astype(np.float64)
    sk = motion.skeleton
    pos = forward_kinematics(sk, motion).positions[frames]
    errs = []
    for joint, (child, bone) in LIMBS.items():
        b = sk.bone_index(bone)
        asf_vec = pos[:, b] - pos[:, sk.parents[b]]
        smpl_vec = J[:, NAMES.index(child)] - J[:, NAMES.index(joint)]
        errs.append(_angle_deg(smpl_vec, asf_vec))
    errs = np.concatenate(errs)
    assert errs.mean() <= 2.0
    assert np.percentile(errs, 95) <= 5.0

    pts = _capture_points(motion, CMU_JOINT_MAP)
    pos_err = np.stack(
        [np.linalg.norm(J[:, NAMES.index(n)] - pts[n][frames], axis=-1) for n in CMU_JOINT_MAP]
    )
    assert pos_err.mean() * 1000 <= 30.0

    # the public report agrees with the independent figures and meets the same limits
    rep = fidelity(sk, motion, smpl, model)
    assert rep.frames == F and not rep.any_nan
    assert rep.limb_direction_mean <= 2.0 and rep.limb_direction_p95 <= 5.0
    assert rep.position_mean <= 30.0
    assert abs(rep.position_mean - pos_err.mean() * 1000) < 2.0
    assert abs(rep.limb_direction_mean - errs.mean()) < 0.5
    # continuity: no axis-angle flip between neighbouring frames, and the report counts the same
    assert_no_flips(smpl.pose, UNAVOIDABLE_FLIPS.get(name, 0))
    assert rep.flips == flips(smpl.pose)


#: non-root flips no axis-angle can avoid: in 135_06 the right wrist turns on through 180 degrees
#: to 45 degrees past it within 60 frames (a full turn relative to the elbow); staying continuous
#: would park it at |v| = 5.5, next to the 2 pi sphere, so it jumps once at the band edge
UNAVOIDABLE_FLIPS = {"135_06": 1}


def flips(pose):
    """(frame, joint) steps of non-root joints where the vector moves more than 1 rad while
    the rotation turns less than 30 degrees, written out with matrices (slow and obvious)."""
    r = np.asarray(pose, np.float64)  # (F, J, 3)
    R = Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(r.shape[:-1] + (3, 3))
    rel = np.einsum("fjki,fjkl->fjil", R[:-1], R[1:])  # R_f-1^T R_f
    turn = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))
    step = np.linalg.norm(np.diff(r, axis=0), axis=-1)
    return int(np.count_nonzero(((step > 1.0) & (turn < np.radians(30.0)))[:, 1:]))


def assert_no_flips(pose, allowed=0):
    """No non-root joint's axis-angle flips (see :func:`flips`); the rotations themselves may
    jump where the capture does (CMU hand bones turn 180 degrees within a frame in 135_06), and
    the root jumps once per full turn, by design."""
    n = flips(pose)
    assert n <= allowed, n


def test_fidelity_report_is_documented_and_short():
    motion, smpl = retargeted("07_05")
    rep = fidelity(motion.skeleton, motion, smpl, body())
    assert fidelity.__doc__ and "degrees" in fidelity.__doc__ and "mm" in fidelity.__doc__
    assert len(repr(rep)) < 300 and "limb direction" in repr(rep)
    assert {j.joint for j in rep.joints} == set(CMU_JOINT_MAP)
    assert rep.joint("left_knee").bone == "ltibia"
    assert "left_elbow" in rep.table()
    with pytest.raises(AttributeError):
        rep.position_mean = 0.0  # frozen


def test_fidelity_detects_a_bad_retarget():
    """The report is not a constant: zeroing the knees must show up as direction error."""
    motion, smpl = retargeted("07_05")
    pose = smpl.pose.copy()
    pose[:, NAMES.index("left_knee")] = 0.0
    import dataclasses

    bad = dataclasses.replace(smpl, pose=pose)
    rep = fidelity(motion.skeleton, motion, bad, body())
    assert rep.joint("left_knee").direction_mean > 10.0  # a walk bends the knee a lot
    assert rep.limb_direction_mean > 2.0


def test_smpl_joints_match_model_forward():
    motion, smpl = retargeted("07_05")
    frames = np.arange(0, motion.num_frames, 37)
    ref = body().forward(smpl.pose[frames], smpl.betas, smpl.trans[frames]).joints
    got = smpl_joints(body(), smpl.pose[frames], smpl.betas, smpl.trans[frames])
    np.testing.assert_allclose(got, ref, atol=2e-5)


def test_world_rotations_are_transferred_without_drift():
    """Every mapped SMPL joint's global rotation is W_bone @ align_R, in every frame."""
    motion, smpl = retargeted("07_05")
    model = body()
    im = Imitator(motion.skeleton, model)
    A = im.align_rotmats(smpl.betas)
    W = forward_kinematics(motion.skeleton, motion).glob_rotmats
    rel = (
        Rotation.from_rotvec(smpl.pose.reshape(-1, 3).astype(np.float64))
        .as_matrix()
        .reshape(-1, 24, 3, 3)
    )
    glob = np.empty_like(rel)
    for k in range(24):  # chain written out here, parents from the model
        p = model.parents[k]
        glob[:, k] = rel[:, k] if p < 0 else glob[:, p] @ rel[:, k]
    for name, bone in CMU_JOINT_MAP.items():
        k = NAMES.index(name)
        expect = W[:, motion.skeleton.bone_index(bone)] @ A[k]
        assert np.abs(glob[:, k] - expect).max() < 2e-4, name  # float32 pose


@pytest.mark.parametrize("name", ["07_05", "02_01", "09_06"])
def test_feet_reach_the_captured_floor(name):
    """CMU floors are at y ~ 0: the lowest foot vertex sits there when a foot is planted."""
    model = body()
    feet = np.isin(
        np.argmax(model.weights, axis=1),
        [NAMES.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")],
    )
    motion, smpl = retargeted(name)
    frames = np.arange(0, motion.num_frames, 3)
    v = model.forward(smpl.pose[frames], smpl.betas, smpl.trans[frames]).vertices
    lowest = v[:, feet, 1].min(axis=1)  # (F,) metres
    assert abs(np.median(lowest)) < 0.03, name
    # the pelvis follows the root: a constant offset in the root's frame
    off = smpl.extra["root_offset"]
    assert np.linalg.norm(off) < 0.1


# --------------------------------------------------------------------------------------------
# Anatomy: knees and elbows
# --------------------------------------------------------------------------------------------


def _glob_rotmats(smpl):
    rel = (
        Rotation.from_rotvec(smpl.pose.reshape(-1, 3).astype(np.float64))
        .as_matrix()
        .reshape(-1, 24, 3, 3)
    )
    glob = np.empty_like(rel)
    for k in range(24):
        p = body().parents[k]
        glob[:, k] = rel[:, k] if p < 0 else glob[:, p] @ rel[:, k]
    return glob


@pytest.mark.parametrize("name", ["07_05", "02_01"])
def test_knees_bend_forward_on_a_walk(name):
    _motion, smpl = retargeted(name)
    J = smpl_joints(body(), smpl.pose, smpl.betas, smpl.trans)
    glob = _glob_rotmats(smpl)
    pelvis_left = glob[:, 0, :, 0]  # SMPL +x = the body's left, turned with the pelvis
    for side in ("left", "right"):
        hip, knee, ankle = (NAMES.index(f"{side}_{j}") for j in ("hip", "knee", "ankle"))
        thigh, shin = J[:, knee] - J[:, hip], J[:, ankle] - J[:, knee]
        bend = _angle_deg(thigh, shin)
        sel = bend > 20.0
        assert sel.sum() > 0.1 * len(sel)  # a walk bends the knees
        axis = _unit(np.cross(thigh[sel], shin[sel]))
        # shin swings backwards: bend axis along the pelvis's left-right axis, not against it
        assert np.mean(np.sum(axis * pelvis_left[sel], axis=-1) > 0.7) > 0.95
        # the mesh's knee hinge (SMPL +x of the thigh) is that same axis: twist is right
        hinge = glob[sel, hip, :, 0]
        assert np.mean(np.sum(axis * hinge, axis=-1)) > 0.95
        rv = smpl.pose[sel, knee].astype(np.float64)
        assert np.mean(rv[:, 0] / np.linalg.norm(rv, axis=-1)) > 0.9  # flexion = +x rotation


def _elbow_hinge_cosines(smpl, side):
    J = smpl_joints(body(), smpl.pose, smpl.betas, smpl.trans)
    glob = _glob_rotmats(smpl)
    sh, el, wr = (NAMES.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
    upper, fore = J[:, el] - J[:, sh], J[:, wr] - J[:, el]
    sel = _angle_deg(upper, fore) > 20.0
    axis = _unit(np.cross(upper[sel], fore[sel]))
    smpl_hinge = np.array([0.0, -1.0, 0.0]) if side == "left" else np.array([0.0, 1.0, 0.0])
    mesh_hinge = glob[sel, sh] @ smpl_hinge  # SMPL's elbow flexion axis, in the world
    rv = smpl.pose[sel, el].astype(np.float64)
    return sel, np.sum(axis * mesh_hinge, axis=-1), (rv @ smpl_hinge) / np.linalg.norm(rv, axis=-1)


@pytest.mark.parametrize("name", ["07_05", "131_04"])
def test_elbows_bend_the_right_way(name):
    _motion, smpl = retargeted(name)
    for side in ("left", "right"):
        sel, geo, rel = _elbow_hinge_cosines(smpl, side)
        assert sel.sum() > 20
        assert np.mean(geo > 0.9) > 0.95  # forearm folds towards the front, about SMPL's hinge
        assert np.mean(rel) > 0.95  # the elbow's own rotation is (nearly) a pure hinge


def test_elbow_twist_needs_the_hinge_alignment():
    """Negative control: aligning the arms by direction only (CMU's arm frames are twisted by
    30 degrees) makes the SMPL elbow rotate about a tilted axis, which the check above sees."""
    motion, _ = retargeted("07_05")
    hinges = {
        k: v
        for k, v in Imitator(motion.skeleton, body()).hinges.items()
        if "shoulder" not in k and "elbow" not in k
    }
    smpl = Imitator(motion.skeleton, body(), hinges=hinges).retarget(motion)
    for side in ("left", "right"):
        _, geo, rel = _elbow_hinge_cosines(smpl, side)
        assert np.mean(rel) < 0.93  # the elbow rotation leaves SMPL's hinge (with it: > 0.97)
        assert np.mean(geo > 0.9) < 0.5  # and the mesh hinge misses the bend axis


# --------------------------------------------------------------------------------------------
# Alignment, continuity, shape fit (synthetic cases)
# --------------------------------------------------------------------------------------------


def test_align_frames_fixes_direction_and_twist():
    ds = np.array([0.02, -1.0, 0.05])
    da = np.array([np.sin(np.radians(20)), -np.cos(np.radians(20)), 0.0])
    hinge_asf = Rotation.from_euler("xyz", [0, 0, 20], degrees=True).apply([1.0, 0, 0])
    A = align_frames(ds, da, [1.0, 0, 0], hinge_asf)
    np.testing.assert_allclose(A @ A.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(A) == pytest.approx(1.0)
    np.testing.assert_allclose(A @ _unit(ds), _unit(da), atol=1e-12)
    # the SMPL hinge, made perpendicular to the bone, lands on the ASF hinge
    hs = np.array([1.0, 0, 0]) - np.dot([1.0, 0, 0], _unit(ds)) * _unit(ds)
    assert np.dot(A @ _unit(hs), hinge_asf) == pytest.approx(1.0, abs=1e-9)
    # a twisted ASF hinge (CMU elbow: 30 degrees about the bone) is followed
    tw = Rotation.from_rotvec(np.radians(30) * _unit(da)).apply(hinge_asf)
    A2 = align_frames(ds, da, [1.0, 0, 0], tw)
    np.testing.assert_allclose(A2 @ _unit(ds), _unit(da), atol=1e-12)
    assert np.dot(A2 @ _unit(hs), tw) == pytest.approx(1.0, abs=1e-9)


def test_continuous_rotvecs_through_180_degrees_and_full_turns():
    F = 1500
    t = np.linspace(0.0, 5.5 * np.pi, F)
    rv = np.zeros((F, 3, 3))
    rv[:, 0, 1] = t  # the root spinning 2.75 turns about y
    axis = _unit(np.column_stack([np.cos(t), np.sin(t), 0.3 * np.ones(F)]))
    rv[:, 1] = axis * (np.pi + 0.1 * np.sin(7 * t))[:, None]  # wobbling across 180 deg
    rv[:, 2] = np.random.default_rng(1).normal(0, 0.4, (F, 3)).cumsum(axis=0) * 0.02
    R = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(F, 3, 3, 3)
    scipy_rv = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(F, 3, 3)
    assert np.linalg.norm(np.diff(scipy_rv, axis=0), axis=-1).max() > 3.0  # the raw output flips
    got = continuous_rotvecs_from_rotmats(R)
    back = Rotation.from_rotvec(got.reshape(-1, 3)).as_matrix().reshape(F, 3, 3, 3)
    np.testing.assert_allclose(back, R, atol=1e-9)  # same rotations
    assert np.linalg.norm(np.diff(got[:, 1:], axis=0), axis=-1).max() < 0.1  # no flips
    assert_no_flips(got)
    with pytest.raises(AssertionError):
        assert_no_flips(scipy_rv)  # the check sees the raw flips
    assert count_flips(scipy_rv) > 0 and count_flips(got) == 0  # and so does the report's count
    # the root: one jump per full turn (at 1.5 pi, 3.5 pi, 5.5 pi is not passed), |v| <= 1.5 pi
    jumps = np.flatnonzero(np.linalg.norm(np.diff(got[:, 0], axis=0), axis=-1) > 1.0) + 1
    np.testing.assert_allclose(t[jumps], [1.5 * np.pi, 3.5 * np.pi], atol=0.02)
    assert np.linalg.norm(got[:, 0], axis=-1).max() <= 1.5 * np.pi + 1e-9


def test_fit_betas_recovers_lengths_with_10_and_300_betas():
    rng = np.random.default_rng(3)
    J0 = body().rest_joints(np.zeros(10)).astype(np.float64)
    segs = [(k, int(p)) for k, p in enumerate(body().parents) if p >= 0]
    for B in (10, 300):
        S = rng.normal(0, 0.01, (24, 3, B))
        true = rng.uniform(-1.5, 1.5, B) * (1.0 if B == 10 else 0.1)
        Jt = J0 + S @ true
        L = np.array([np.linalg.norm(Jt[i] - Jt[j]) for i, j in segs])
        beta = fit_betas(J0, S, segs, L, reg=1e-8)
        Jf = J0 + S @ beta
        Lf = np.array([np.linalg.norm(Jf[i] - Jf[j]) for i, j in segs])
        assert np.abs(Lf - L).max() < 1e-4, B
        assert np.abs(beta).max() <= BETA_LIMIT + 1e-9


def test_fit_betas_stays_bounded_for_absurd_targets():
    J0 = body().rest_joints(np.zeros(10)).astype(np.float64)
    S = body().joint_shapedirs.astype(np.float64)
    segs = [(k, int(p)) for k, p in enumerate(body().parents) if p >= 0]
    L = np.array([np.linalg.norm(J0[i] - J0[j]) for i, j in segs]) * 3.0  # a 5 m giant
    beta = fit_betas(J0, S, segs, L)
    assert np.isfinite(beta).all() and np.abs(beta).max() <= BETA_LIMIT + 1e-9


def test_shape_fit_brings_segment_lengths_closer():
    asf, amc, _ = trial_paths("07_05")
    motion = smplmocap.load(asf, amc)
    im = Imitator(motion.skeleton, body())
    segs, L = im.segments()
    assert len(segs) >= 12

    def rms(betas):
        J = body().rest_joints(betas)
        return np.sqrt(
            np.mean([(np.linalg.norm(J[i] - J[j]) - l) ** 2 for (i, j), l in zip(segs, L)])
        )

    fitted = im.fit_betas()
    assert rms(fitted) < 0.6 * rms(np.zeros(10))
    smpl0 = im.retarget(motion, fit_shape=False)
    assert not smpl0.betas.any()
    rep0 = fidelity(motion.skeleton, motion, smpl0, body())
    rep1 = fidelity(motion.skeleton, motion, im.retarget(motion), body())
    assert rep1.position_mean < rep0.position_mean


# --------------------------------------------------------------------------------------------
# API and errors
# --------------------------------------------------------------------------------------------


def test_notebook_three_lines(tmp_path):
    asf, amc, n = trial_paths("07_05")
    motion = smplmocap.load(asf, amc)
    smpl = smplmocap.retarget(motion)
    path = smpl.save(tmp_path / "out.npz")
    back = smplmocap.load_npz(path)
    assert back.num_frames == n and back.source_amc == amc.name and back.source_asf == asf.name
    np.testing.assert_array_equal(back.pose, smpl.pose)
    assert "standin" in (smpl.model_name or "")
    assert "SMPLMotion(SMPL, 517 frames" in repr(smpl)


def _renamed_asf(old: str, new: str) -> str:
    asf, _, _ = trial_paths("07_05")
    text = asf.read_text()
    return (
        text.replace(f"name {old}\n", f"name {new}\n")
        .replace(f" {old}\n", f" {new}\n")
        .replace(f" {old} ", f" {new} ")
    )


def test_missing_bones_give_a_readable_error():
    sk = read_asf(_renamed_asf("lhand", "lpaw"))
    assert "lpaw" in [b.name for b in sk.bones]
    with pytest.raises(RetargetError) as err:
        Imitator(sk, body())
    msg = str(err.value)
    assert "lhand" in msg and "left_wrist" in msg and "joint_map" in msg


def test_custom_joint_map_handles_renamed_bones():
    _asf, amc, _ = trial_paths("07_05")
    sk = read_asf(_renamed_asf("lhand", "lpaw"))
    motion = smplmocap.read_amc(amc.read_text().replace("\nlhand ", "\nlpaw "), sk)
    jm = dict(CMU_JOINT_MAP, left_wrist="lpaw")
    smpl = Imitator(sk, body(), joint_map=jm).retarget(motion)
    _, ref = retargeted("07_05")
    np.testing.assert_allclose(smpl.pose, ref.pose, atol=1e-6)


def test_unknown_smpl_joint_in_map_is_an_error():
    asf, _, _ = trial_paths("07_05")
    with pytest.raises(RetargetError, match="left_paw"):
        Imitator(read_asf(asf), body(), joint_map={"left_paw": "lhand"})


def test_load_missing_file_names_it(tmp_path):
    _, amc, _ = trial_paths("07_05")
    with pytest.raises(FileNotFoundError, match="nope.asf"):
        smplmocap.load(tmp_path / "nope.asf", amc)


def test_retarget_with_more_betas_and_a_model_file(tmp_path):
    """A model with 16 shape components (SMPL-H files have 16), saved to a file and loaded."""
    d = body().to_dict()
    sd = np.asarray(d["shapedirs"], np.float64)
    extra = np.random.default_rng(5).normal(0, 2e-3, sd.shape[:2] + (6,))
    d["shapedirs"] = np.concatenate([sd, extra], axis=2)
    d.pop("is_standin", None)
    big = SMPLModel.from_dict(d, num_betas=16)
    path = big.save_npz(tmp_path / "sixteen.npz")
    asf, amc, _ = trial_paths("07_05")
    motion = smplmocap.load(asf, amc)
    smpl = smplmocap.retarget(motion, path)  # a path works as the model
    assert smpl.betas.shape == (10,)  # load() keeps 10 by default
    model16 = SMPLModel.load(path, num_betas=16)
    smpl16 = smplmocap.retarget(motion, model16)
    assert smpl16.betas.shape == (16,) and np.abs(smpl16.betas).max() <= BETA_LIMIT + 1e-6
    # the joints as fitted, at the captured root height: grounding then lifts the whole body by
    # CMU's foot bone ends' height above y = 0 (the capture's floor, 4.6 cm), which says
    # nothing about the fit
    rep = fidelity(motion, smplmocap.retarget(motion, model16, ground=False), model16)
    assert rep.limb_direction_mean <= 2.0 and rep.position_mean <= 30.0 and rep.flips == 0
    assert smpl16.model_name == "sixteen.npz"


def _bend_excess(motion, smpl) -> dict[str, float]:
    """Mean SMPL torso bend minus the capture's mean bends of the ASF bones it stands for
    (angles of W_parent^T W_bone from forward kinematics), degrees."""
    sk = motion.skeleton
    W = forward_kinematics(sk, motion).glob_rotmats

    def capture_bend(bone):
        i = sk.bone_index(bone)
        rel = np.einsum("fji,fjk->fik", W[:, sk.parents[i]], W[:, i])
        return np.degrees(np.linalg.norm(Rotation.from_matrix(rel).as_rotvec(), axis=-1)).mean()

    merged = {"spine1": ["lowerback"], "spine2": ["upperback"], "spine3": ["thorax"],
              "neck": ["lowerneck"], "head": ["upperneck", "head"]}  # fmt: skip
    out = {}
    for joint, bones in merged.items():
        smpl_bend = np.degrees(
            np.linalg.norm(smpl.pose[:, NAMES.index(joint)].astype(np.float64), axis=-1)
        ).mean()
        out[joint] = smpl_bend - sum(capture_bend(b) for b in bones)
    return out


@pytest.mark.parametrize("name", sorted(TRIALS))
def test_torso_bends_stay_natural(name):
    """The SMPL spine and neck must not zig-zag to chase capture points: each SMPL torso joint
    bends (on average) at most 25 degrees more than the captured bones it stands for. Matching
    SMPL's neck rest direction to CMU's neck bones would bend the SMPL neck by ~57 degrees on
    average against the capture's 6-25, which this catches (next test)."""
    motion, smpl = retargeted(name)
    for joint, excess in _bend_excess(motion, smpl).items():
        assert excess < 25.0, joint


def test_torso_check_catches_the_direction_matched_neck():
    motion, _ = retargeted("07_05")
    smpl = Imitator(motion.skeleton, body(), aim=(), inherit=()).retarget(motion)
    assert max(_bend_excess(motion, smpl).values()) > 25.0
