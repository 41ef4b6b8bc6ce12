"""Axis-angle branches users can interpolate (smplmocap.geometry.rotations.continuous_rotvecs): synthetic
paths against the true rotations, and every shared trial converted, checked for flips with
transforms3d (an independent rotation library)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA, TRIALS, require_module

from smplmocap.geometry.rotations import (
    JOINT_BAND,
    ROOT_BAND,
    continuous_quats,
    continuous_rotvecs,
    continuous_rotvecs_from_rotmats,
)

t3d_quat = require_module("transforms3d.quaternions", "pip install transforms3d (test extra)")

PI = np.pi


def _quats_t3d(rotvecs: np.ndarray) -> np.ndarray:
    """(F, J, 4) w x y z quaternions, one transforms3d call per vector."""
    r = np.asarray(rotvecs, np.float64)
    out = np.empty(r.shape[:-1] + (4,))
    for idx in np.ndindex(r.shape[:-1]):
        v = r[idx]
        n = float(np.linalg.norm(v))
        out[idx] = t3d_quat.axangle2quat(v / n if n > 1e-12 else [1.0, 0, 0], n)
    return out


def turns(rotvecs: np.ndarray) -> np.ndarray:
    """(F-1, J) radians each joint's rotation turns between neighbouring frames (transforms3d)."""
    q = _quats_t3d(rotvecs)
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=-1)), 0.0, 1.0))


def flip_mask(rotvecs: np.ndarray) -> np.ndarray:
    """(F-1, J) the vector moves > 1 rad while its rotation turns < 30 degrees."""
    step = np.linalg.norm(np.diff(rotvecs, axis=0), axis=-1)
    return (step > 1.0) & (turns(rotvecs) < np.radians(30.0))


def same_rotations(a: np.ndarray, b: np.ndarray) -> None:
    qa, qb = _quats_t3d(a), _quats_t3d(b)
    np.testing.assert_allclose(np.abs(np.sum(qa * qb, axis=-1)), 1.0, atol=1e-9)


def principal(rotvecs: np.ndarray) -> np.ndarray:
    """The |v| <= pi equivalent of each vector, by hand."""
    n = np.linalg.norm(rotvecs, axis=-1, keepdims=True)
    wrapped = np.mod(n + PI, 2 * PI) - PI  # angle in [-pi, pi)
    return rotvecs / np.where(n > 0, n, 1.0) * wrapped


def _axis(t: np.ndarray, wobble: float) -> np.ndarray:
    a = np.stack([wobble * np.sin(3 * t), np.ones_like(t), wobble * np.cos(2 * t)], axis=-1)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def assert_root_jumps_spaced(rotvecs: np.ndarray) -> int:
    """The root (a (F, 3) path) turns through at least 180 degrees between two jumps; returns
    the number of jumps."""
    r = rotvecs[:, None]
    jumps = np.flatnonzero(flip_mask(r)[:, 0])
    travel = np.concatenate([[0.0], np.cumsum(turns(r)[:, 0])])
    assert np.all(np.diff(travel[jumps]) >= PI - 1e-6), travel[jumps]
    return len(jumps)


# -------------------------------------------------------------------------------- synthetic


def test_slow_spin_of_a_joint_stays_principal_and_exact():
    t = np.linspace(0, 1, 400)
    true = _axis(t, 0.4) * (0.2 + 2.6 * np.sin(PI * t))[:, None]  # up to 160 deg and back
    got = continuous_rotvecs(principal(true)[:, None] * np.array([1.0]), roots=())[:, 0]
    np.testing.assert_allclose(got, true, atol=1e-9)  # never near pi: the true vector itself


def test_root_spinning_about_a_wobbling_axis_jumps_once_per_turn_and_ends_near_identity():
    F = 2000
    t = np.linspace(0, 1, F)
    angle = (3 * 2 * PI + 0.15) * t  # three full turns and a bit: ends 0.15 rad from identity
    true = _axis(t, 0.3) * angle[:, None]
    got = continuous_rotvecs(principal(true))  # (F, 3): joint 0, the root
    same_rotations(got[:, None], true[:, None])
    assert np.linalg.norm(got, axis=-1).max() <= PI + ROOT_BAND + 1e-9  # never parked near 2 pi
    assert np.linalg.norm(got[-1]) == pytest.approx(0.15, abs=1e-6)  # near identity: near zero
    assert assert_root_jumps_spaced(got) == 3  # one per full turn
    step = np.linalg.norm(np.diff(got, axis=0), axis=-1)
    assert np.sort(step)[-4] < 0.1  # elsewhere smooth


def test_pi_crossings_with_a_wobbling_axis_never_flip():
    F = 1500
    t = np.linspace(0, 1, F)
    true = np.stack(
        [
            _axis(t, 0.5) * (PI - 0.05 + 0.25 * np.sin(40 * t))[:, None],  # to and fro across pi
            _axis(t + 1, 0.8) * (PI - 0.05 + 0.25 * np.sin(13 * t))[:, None],
        ],
        axis=1,
    )  # (F, 2, 3)
    raw = principal(true)
    assert flip_mask(raw).sum() > 10  # the principal vectors flip at every crossing
    got = continuous_rotvecs(raw, roots=())
    same_rotations(got, true)
    assert not flip_mask(got).any()
    assert np.linalg.norm(got, axis=-1).max() <= PI + JOINT_BAND
    np.testing.assert_allclose(got, true, atol=1e-9)  # within the band: the true path itself


def test_a_joint_past_pi_returns_to_the_principal_branch_as_soon_as_it_crosses_back():
    t = np.linspace(0, 1, 300)
    angle = PI - 0.5 + 0.7 * np.sin(PI * t)  # to pi + 0.2 and back below pi
    true = _axis(t, 0.2) * angle[:, None]
    got = continuous_rotvecs(principal(true)[:, None], roots=())[:, 0]
    np.testing.assert_allclose(got, true, atol=1e-9)
    assert np.all(np.linalg.norm(got[angle < PI - 1e-6], axis=-1) <= PI)


def test_a_150_degree_one_frame_glitch_is_no_reason_to_leave_the_principal_branch():
    F, g = 200, 90
    t = np.linspace(0, 1, F)
    true = _axis(t, 0.2) * np.radians(40.0)  # a 40 degree joint
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(true)
    glitch = Rotation.from_rotvec(_axis(t[g : g + 1], 0.2)[0] * np.radians(150.0))
    rots = R.as_matrix()
    rots[g] = (glitch * R[g]).as_matrix()  # 190 degrees about the same axis, for one frame
    got = continuous_rotvecs_from_rotmats(rots[:, None])[:, 0]
    np.testing.assert_allclose(np.delete(got, g, axis=0), np.delete(true, g, axis=0), atol=1e-9)
    assert np.linalg.norm(got, axis=-1).max() <= PI + 1e-9
    same_rotations(got[:, None], Rotation.from_matrix(rots).as_rotvec()[:, None])
    # the same glitch on the root: also back at once
    got_root = continuous_rotvecs_from_rotmats(rots[:, None], roots=(0,))[:, 0]
    np.testing.assert_allclose(np.delete(got_root, g, 0), np.delete(true, g, 0), atol=1e-9)


def test_a_joint_that_keeps_turning_past_the_band_jumps_once():
    t = np.linspace(0, 1, 500)
    true = _axis(t, 0.3) * (2 * PI * t)[:, None]  # a full turn (impossible for a real joint)
    got = continuous_rotvecs(principal(true)[:, None], roots=())[:, 0]
    same_rotations(got[:, None], true[:, None])
    assert np.linalg.norm(got, axis=-1).max() <= PI + JOINT_BAND + 1e-9
    assert flip_mask(got[:, None]).sum() == 1


def test_continuous_quats_are_sign_continuous_through_full_turns():
    t = np.linspace(0, 1, 700)
    true = _axis(t, 0.3) * (4 * PI * t)[:, None]
    q = continuous_quats(principal(true))  # (F, 4) w x y z
    assert q.shape == (700, 4) and q[0, 0] >= 0
    np.testing.assert_allclose(np.abs(np.sum(q * _quats_t3d(true), axis=-1)), 1.0, atol=1e-9)
    assert np.linalg.norm(np.diff(q, axis=0), axis=-1).max() < 0.05


# ------------------------------------------------------------------------------- real trials

#: see tests/test_imitator.py UNAVOIDABLE_FLIPS: 135_06's right wrist turns on past 180 degrees
UNAVOIDABLE_FLIPS = {"135_06": 1}
REAL = sorted(TRIALS) + sorted(
    p.name for p in (SHARED_DATA / "bvh").glob("*.bvh")
) if (SHARED_DATA / "bvh").is_dir() else sorted(TRIALS)


@pytest.mark.parametrize("name", REAL)
def test_every_shared_trial_converts_to_vectors_without_flips(shared_data, name):
    from smplmocap.pipeline import load_trial

    if name in TRIALS:
        asf, amc, _ = TRIALS[name]
        trial = load_trial(shared_data / asf, shared_data / amc)
    else:
        trial = load_trial(shared_data / "bvh" / name)
    pose = np.asarray(trial.smpl.pose, np.float64)  # (F, 24, 3)
    flips = flip_mask(pose)
    assert flips[:, 1:].sum() <= UNAVOIDABLE_FLIPS.get(name, 0), np.argwhere(flips[:, 1:])
    norms = np.linalg.norm(pose[:, 1:], axis=-1)
    assert norms.max() <= PI + JOINT_BAND + 1e-4  # float32 storage
    assert np.linalg.norm(pose[:, 0], axis=-1).max() <= PI + ROOT_BAND + 1e-4
    assert_root_jumps_spaced(pose[:, 0])


@pytest.mark.parametrize("up", ["y", "z"])
def test_npz_carries_the_root_orientation_as_sign_continuous_quaternions(tmp_path, up):
    import smplmocap
    from smplmocap.samples import sample_amc, sample_asf

    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()))
    path = smpl.save(tmp_path / "m.npz", up=up)
    with np.load(path) as z:
        q, poses = z["root_orient_quat"], z["poses"]
    assert q.shape == (smpl.num_frames, 4) and q.dtype == np.float32
    ref = _quats_t3d(poses[:, :3].astype(np.float64))  # the stored root, either sign
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=-1)), 1.0, atol=1e-5)
    assert q[0, 0] >= 0 and np.all(np.sum(q[1:] * q[:-1], axis=-1) > 0)
