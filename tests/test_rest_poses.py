"""Rests that are no T-pose (smplmocap.imitator.Imitator.rest_frames) and the twist figure of
fidelity(). The bundled CMU trial (07_05) is written here as BVH, straight from the BVH
definition and independently of the package's reader and writer, with a T-pose rest, an A-pose
rest, every OFFSET along its parent joint's local +Y (the frames' rotations compensate, so the
world positions are the trial's), and a Z-up world; bvhio writes one more A-pose. Each is
converted and compared with the ASF/AMC conversion of the same trial."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import require_module
from scipy.spatial.transform import Rotation

from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf
from smplmocap.geometry.kinematics import compose_chain
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPL_JOINT_NAMES, SMPL_PARENTS

NAMES = list(SMPL_JOINT_NAMES)
LIMBS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
         "left_shoulder", "right_shoulder", "left_elbow", "right_elbow")  # fmt: skip


@pytest.fixture(scope="module")
def cmu():
    sk = read_asf(sample_asf())
    mo = read_amc(sample_amc(), sk)
    return sk, forward_kinematics(sk, mo)


@pytest.fixture(scope="module")
def reference():
    """The ASF/AMC conversion: global SMPL rotations (F, 24, 3, 3) and joints (F, 24, 3)."""
    from smplmocap.pipeline import load_trial

    return _smpl(load_trial(sample_asf(), sample_amc()))


def _smpl(trial):
    from smplmocap.imitator import smpl_joints

    s = trial.smpl
    rel = Rotation.from_rotvec(np.asarray(s.pose, float).reshape(-1, 3)).as_matrix()
    glob = compose_chain(rel.reshape(-1, 24, 3, 3), np.asarray(SMPL_PARENTS))
    return glob, smpl_joints(trial.model, s.pose, s.betas, s.trans)


def _write_bvh(path, cmu, rest=None, world=None, t_pose_frame=False) -> None:
    """The trial as BVH by the BVH definition: a joint per ASF bone at its start, the bone's
    frame turned by ``rest[b]`` (B, 3, 3: its world rotation becomes ``world W_b rest_b``, its
    children's OFFSETs ``rest_b^T seg_b``, in its own frame), the world turned by ``world``;
    local rotations ``G_parent^T G_b`` as Z X Y Euler angles (left to right). With
    ``t_pose_frame`` a frame reaching the T-pose comes first."""
    sk, fk = cmu
    B = len(sk.bones)
    K = np.tile(np.eye(3), (B, 1, 1)) if rest is None else np.asarray(rest, float)
    U = np.eye(3) if world is None else np.asarray(world, float)
    seg = np.array([b.direction * b.length * sk.scale for b in sk.bones])  # (B, 3) rest, world
    W = np.asarray(fk.glob_rotmats, float)  # (F, B, 3, 3)
    root = np.asarray(fk.positions, float)[:, 0]  # (F, 3)
    if t_pose_frame:
        W = np.concatenate([np.tile(np.eye(3), (1, B, 1, 1)), W])
        root = np.concatenate([root[:1], root])
    G = U @ W @ K  # (F, B, 3, 3) the joints' world rotations
    kids: dict[int, list[int]] = {i: [] for i in range(B)}
    for i, p in enumerate(sk.parents.tolist()):
        if p >= 0:
            kids[p].append(i)
    lines, order = ["HIERARCHY"], []

    def emit(b: int, depth: int) -> None:
        ind = "\t" * depth
        order.append(b)
        p = sk.parents[b]
        o = np.zeros(3) if p < 0 else K[p].T @ seg[p]
        chans = "6 Xposition Yposition Zposition" if p < 0 else "3"
        lines.extend([f"{ind}{'ROOT' if p < 0 else 'JOINT'} {sk.bones[b].name}", ind + "{",
                      f"{ind}\tOFFSET {o[0]:.9f} {o[1]:.9f} {o[2]:.9f}",
                      f"{ind}\tCHANNELS {chans} Zrotation Xrotation Yrotation"])  # fmt: skip
        if not kids[b]:
            e = K[b].T @ seg[b]
            lines.extend([ind + "\tEnd Site", ind + "\t{", f"{ind}\t\tOFFSET {e[0]:.9f} {e[1]:.9f} {e[2]:.9f}", ind + "\t}"])  # fmt: skip
        for c in kids[b]:
            emit(c, depth + 1)
        lines.append(ind + "}")

    emit(0, 0)
    cols = [root @ U.T]
    for b in order:
        p = sk.parents[b]
        L = G[:, b] if p < 0 else np.swapaxes(G[:, p], -1, -2) @ G[:, b]
        cols.append(Rotation.from_matrix(L).as_euler("ZXY", degrees=True))
    vals = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {len(vals)}", f"Frame Time: {1 / 120:.12f}"]
    path.write_text("\n".join(lines + [" ".join(f"{v:.9f}" for v in r) for r in vals]) + "\n")


def _along_y(cmu, seed=4) -> np.ndarray:
    """(B, 3, 3) rest turns putting every bone along its own +Y, rolled at random about it."""
    sk, _ = cmu
    rng = np.random.default_rng(seed)
    K = []
    for b in sk.bones:
        d = np.asarray(b.direction, float) if b.length > 0 else rng.normal(size=3)
        onto = Rotation.align_vectors([d / np.linalg.norm(d)], [[0.0, 1.0, 0.0]])[0]
        K.append(
            (onto * Rotation.from_euler("y", rng.uniform(-180, 180), degrees=True)).as_matrix()
        )
    return np.array(K)


def _a_pose(cmu, degrees=45.0, forward=0.0, elbows=0.0) -> np.ndarray:
    """(B, 3, 3) rest turns swinging both arms ``degrees`` down and ``forward`` degrees to the
    front, by the smallest turn from the T-pose (no twist about the arm), the forearms bent
    ``elbows`` degrees forward about SMPL's elbow axis."""
    sk, _ = cmu
    K = np.tile(np.eye(3), (len(sk.bones), 1, 1))
    names = [b.name for b in sk.bones]
    for side, sign in (("l", -1.0), ("r", 1.0)):
        to = Rotation.from_euler("zy", [sign * degrees, sign * forward], degrees=True)
        arm = np.array([-sign, 0.0, 0.0])  # the T-pose arm: +x on the left
        R = Rotation.align_vectors([to.apply(arm)], [arm])[0]
        bend = Rotation.from_rotvec(np.radians(elbows) * np.array([0.0, sign, 0.0]))
        for bone, turn in ((side + "humerus", R), (side + "radius", R * bend)):
            todo = [names.index(bone)]
            while todo:
                b = todo.pop()
                K[b] = turn.as_matrix().T
                todo += [i for i, p in enumerate(sk.parents.tolist()) if p == b]
    return K


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Degrees between rotations (..., 3, 3)."""
    rel = np.swapaxes(a, -1, -2) @ b
    return np.degrees(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()).reshape(a.shape[:-2])


def _per_joint_errors(reference, got) -> np.ndarray:
    """(24,) largest angle over frames between each joint's global rotation in the two
    conversions, after the one turn about the up axis that best puts the posed joints of
    ``got`` on the reference's (a rest taken from a frame faces where that frame's hips do)."""
    (G0, X0), (G1, X1) = reference, got
    a = (X1 - X1.mean(axis=(0, 1))).reshape(-1, 3)
    b = (X0 - X0.mean(axis=(0, 1))).reshape(-1, 3)
    H = a[:, [0, 2]].T @ b[:, [0, 2]]  # turn about y: 2-D Kabsch in the ground plane
    ang = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    Y = Rotation.from_euler("y", -ang).as_matrix()
    return _angles(G0, Y @ G1).max(axis=0)


def _knees_hinge_forward(smpl) -> None:
    pose = np.asarray(smpl.pose, float)
    for joint in ("left_knee", "right_knee"):
        rv = pose[:, NAMES.index(joint)]
        bent = np.linalg.norm(rv, axis=-1) > np.radians(20)
        along = rv[bent] @ np.array([1.0, 0.0, 0.0]) / np.linalg.norm(rv[bent], axis=-1)
        assert bent.sum() > 20 and np.median(along) > 0.95, (joint, np.median(along))


def _check_fidelity(trial) -> None:
    """Twist within 15 degrees on legs and arms and the pelvis facing within 10, measured by
    fidelity() from the capture's positions; no flips, no NaN, limbs on their bones."""
    from smplmocap.imitator import fidelity

    rep = fidelity(trial.skeleton, trial.motion, trial.smpl, trial.model)
    assert rep.flips == 0 and not rep.any_nan
    assert rep.limb_direction_mean < 0.5
    for j in LIMBS:
        assert rep.joint(j).twist_mean <= 15.0, (j, rep.joint(j).twist_mean)
    assert rep.pelvis_facing_mean <= 10.0


@pytest.mark.parametrize(
    "kind", ["t_pose", "a_pose", "a_pose_20", "relaxed", "along_y_t_pose_frame", "z_up"]
)
def test_rests_give_the_asf_motion(tmp_path, cmu, reference, kind):
    """A T-pose, A-poses (arms 45 and 20 degrees down), a relaxed rest (arms 80 degrees down
    and a little forward, elbows bent 20), bones along their own +Y reaching the T-pose in a
    first frame, a Z-up world: the SMPL motion is the ASF/AMC one to 2 degrees at every
    joint."""
    from smplmocap.pipeline import load_trial

    p = tmp_path / f"{kind}.bvh"
    if kind == "t_pose":
        _write_bvh(p, cmu)
    elif kind == "a_pose":
        _write_bvh(p, cmu, rest=_a_pose(cmu))
    elif kind == "a_pose_20":
        _write_bvh(p, cmu, rest=_a_pose(cmu, 20.0))
    elif kind == "relaxed":
        _write_bvh(p, cmu, rest=_a_pose(cmu, 80.0, 10.0, elbows=20.0))
    elif kind == "along_y_t_pose_frame":
        _write_bvh(p, cmu, rest=_along_y(cmu), t_pose_frame=True)
    else:  # the rest and the motion turned: y up becomes z up
        U = Rotation.from_euler("x", 90, degrees=True).as_matrix()
        _write_bvh(p, cmu, rest=np.tile(U.T, (len(cmu[0].bones), 1, 1)), world=U)
    trial = load_trial(p)
    assert trial.smpl is not None, trial.message
    o = trial.motion.orientation
    assert o.up == ("+z" if kind == "z_up" else "+y"), o
    assert o.t_pose == (kind in ("t_pose", "along_y_t_pose_frame", "z_up")), o
    got = _smpl(trial)
    if kind == "along_y_t_pose_frame":  # the T-pose frame in front
        got = (got[0][1:], got[1][1:])
        assert o.rest == "frame 0", o
    err = _per_joint_errors(reference, got)
    assert err.max() <= 2.0, dict(zip(NAMES, err.round(2)))
    _knees_hinge_forward(trial.smpl)
    _check_fidelity(trial)


@pytest.mark.filterwarnings("ignore:Importing PyGLM:PendingDeprecationWarning")
def test_bvhio_a_pose(tmp_path, cmu, reference):
    """An A-pose written by bvhio (the T-pose file read, its arms' rest turned down 45 degrees
    in the world, the keyframes kept in world space): every joint within 2 degrees of the
    ASF/AMC motion. bvhio writes End Sites of its own, along the incoming bone, so its toes
    and head say nothing about where they point: they keep their parents' frames."""
    bvhio = require_module("bvhio", "pip install bvhio (in the [test] extra)")
    glm = require_module("glm", "installed with bvhio")
    from smplmocap.formats.bvh import bvh_joint_positions, read_bvh
    from smplmocap.pipeline import load_trial

    src, out = tmp_path / "t_pose.bvh", tmp_path / "bvhio_a_pose.bvh"
    _write_bvh(src, cmu)
    root = bvhio.readAsHierarchy(str(src))
    root.loadRestPose(recursive=True)
    for name, deg in (("lhumerus", -45.0), ("rhumerus", 45.0)):
        joint = root.filter(name, isEqual=True)[0]
        turn = glm.angleAxis(glm.radians(deg), glm.vec3(0, 0, 1))
        parent = joint.Parent.RotationWorld
        joint.Rotation = glm.inverse(parent) * turn * parent * joint.Rotation
    root.writeRestPose(recursive=True, keep=["position", "rotation", "scale"])
    bvhio.writeHierarchy(str(out), root, 1 / 120)
    a, b = read_bvh(src), read_bvh(out)
    assert a.names == b.names
    assert np.abs(bvh_joint_positions(a) - bvh_joint_positions(b)).max() < 1e-5  # same motion
    rest = b.rest_positions()
    fore = rest[b.index("lhand")] - rest[b.index("lradius")]
    assert fore[1] / np.linalg.norm(fore) == pytest.approx(-np.sqrt(0.5), abs=0.02)  # arms down
    trial = load_trial(out)
    assert not trial.motion.orientation.t_pose
    ends = b.end_sites[b.index("ltoes")], b.offsets[b.index("ltoes")]
    assert np.degrees(np.arccos(ends[0] @ ends[1] / np.prod(np.linalg.norm(ends, axis=1)))) < 1
    err = _per_joint_errors(reference, _smpl(trial))
    assert err.max() <= 2.0, dict(zip(NAMES, err.round(2)))
    _knees_hinge_forward(trial.smpl)
    _check_fidelity(trial)


def test_bones_along_y_with_a_walking_first_frame(tmp_path, cmu, reference):
    """Every OFFSET along its parent's +Y and no frame in a T-pose: the rest becomes frame 0
    (a walking pose). What the motion fixes agrees with the ASF/AMC motion to 2 degrees: the
    limbs (directions, and twist from the knees' and elbows' hinges), the pelvis facing. What
    only a T-pose could say (how far frame 0's torso, head, hands and toes are from it about
    their bones, the pelvis tilt) is off by frame 0's own angles, bounded here."""
    from smplmocap.pipeline import load_trial

    p = tmp_path / "along_y.bvh"
    _write_bvh(p, cmu, rest=_along_y(cmu))
    trial = load_trial(p)
    o = trial.motion.orientation
    assert o.rest == "frame 0" and not o.t_pose, o
    got = _smpl(trial)
    err = dict(zip(NAMES, _per_joint_errors(reference, got)))
    assert max(err[j] for j in LIMBS) <= 2.0, {j: round(err[j], 2) for j in LIMBS}
    assert max(err.values()) <= 35.0, {k: round(v, 1) for k, v in err.items()}
    # the pelvis faces as the ASF/AMC one does (its hips' line, about the up axis)
    lh, rh = NAMES.index("left_hip"), NAMES.index("right_hip")
    flat = np.array([1.0, 0.0, 1.0])
    face0 = (reference[1][:, lh] - reference[1][:, rh]) * flat
    face1 = (got[1][:, lh] - got[1][:, rh]) * flat
    turn = np.arctan2(np.cross(face0, face1)[:, 1], np.sum(face0 * face1, -1))
    assert np.degrees(np.abs(turn - np.median(turn))).max() < 2.0  # one constant world turn
    _knees_hinge_forward(trial.smpl)
    _check_fidelity(trial)


def test_rest_that_is_no_body(tmp_path, cmu, reference):
    """The along-+Y file read without the BVH rebase (a rest with the legs pointing up): the
    hips' line, the up axis and the hinges come from the motion; limbs within 3 degrees."""
    from smplmocap.formats.bvh import Orientation, read_bvh
    from smplmocap.pipeline import resolve_model, retarget_motion

    p = tmp_path / "along_y.bvh"
    _write_bvh(p, cmu, rest=_along_y(cmu))
    data = read_bvh(p)
    motion = data.to_capture(1.0, rest_is_t_pose=False, orientation=Orientation(t_pose=False))
    smpl = retarget_motion(motion, resolve_model(None))
    from smplmocap.imitator import smpl_joints

    model = resolve_model(None)
    got = (_smpl_glob(smpl), smpl_joints(model, smpl.pose, smpl.betas, smpl.trans))
    err = dict(zip(NAMES, _per_joint_errors(reference, got)))
    assert max(err[j] for j in LIMBS) <= 3.0, {j: round(err[j], 2) for j in LIMBS}
    _knees_hinge_forward(smpl)


def _smpl_glob(smpl) -> np.ndarray:
    rel = Rotation.from_rotvec(np.asarray(smpl.pose, float).reshape(-1, 3)).as_matrix()
    return compose_chain(rel.reshape(-1, 24, 3, 3), np.asarray(SMPL_PARENTS))


def test_fidelity_twist_sees_a_twisted_arm_on_bvh(tmp_path, cmu):
    """The twist is measured against the capture's positions, not the alignment's axes: a
    BVH conversion with the left upper arm turned 20 degrees about itself afterwards shows
    20 degrees at the left shoulder, and nothing elsewhere on the legs."""
    from smplmocap.imitator import fidelity
    from smplmocap.pipeline import load_trial

    p = tmp_path / "t_pose.bvh"
    _write_bvh(p, cmu)
    trial = load_trial(p)
    smpl, model = trial.smpl, trial.model
    k = NAMES.index("left_shoulder")
    J = np.asarray(model.rest_joints(smpl.betas), float)
    bone = J[NAMES.index("left_elbow")] - J[k]
    spin = Rotation.from_rotvec(np.radians(20.0) * bone / np.linalg.norm(bone))
    pose = np.asarray(smpl.pose, float).copy()
    pose[:, k] = (Rotation.from_rotvec(pose[:, k]) * spin).as_rotvec()
    twisted = dataclasses.replace(smpl, pose=pose.astype(np.float32))
    good = fidelity(trial.skeleton, trial.motion, smpl, model)
    bad = fidelity(trial.skeleton, trial.motion, twisted, model)
    assert good.joint("left_shoulder").twist_mean < 0.5
    assert bad.joint("left_shoulder").twist_mean == pytest.approx(20.0, abs=1.0)
    for j in ("left_hip", "right_hip", "left_knee", "right_knee"):
        assert bad.joint(j).twist_mean < 0.5


def test_arms_that_never_bend_twist_alike_in_any_rest(tmp_path, cmu):
    """Elbows held straight over the whole trial give no hinge to measure: the arms then take
    SMPL's hinge carried into the rest, so a rest with the arms swung down and forward gives
    the T-pose's motion (without twist to measure, a rest's arms are taken as swung)."""
    from smplmocap.pipeline import load_trial

    sk, fk = cmu
    names = [b.name for b in sk.bones]
    W = np.asarray(fk.glob_rotmats, float).copy()
    for side in "lr":  # the forearm turns with the upper arm; the hand keeps its local rotation
        up, fore = names.index(side + "humerus"), names.index(side + "radius")
        below = [fore]
        for i, p in enumerate(sk.parents.tolist()):
            if p in below:
                below.append(i)
        turn = W[:, up] @ np.swapaxes(W[:, fore], -1, -2)  # (F, 3, 3) new W_fore W_fore^T
        W[:, below] = turn[:, None] @ W[:, below]
    straight = (sk, dataclasses.replace(fk, glob_rotmats=W))
    got = {}
    for kind, rest in (("t_pose", None), ("down_forward", _a_pose(straight, 60.0, 40.0))):
        p = tmp_path / f"{kind}.bvh"
        _write_bvh(p, straight, rest=rest)
        trial = load_trial(p)
        got[kind] = _smpl(trial)
        assert "left_elbow" not in _hinges(trial)
    err = _per_joint_errors(got["t_pose"], got["down_forward"])
    assert err.max() <= 2.0, dict(zip(NAMES, err.round(2)))


def _hinges(trial) -> dict:
    """The hinge axes measured from the trial's motion (SMPL joint -> axis)."""
    from smplmocap.imitator import Imitator, capture_hinge_axes

    im = Imitator(trial.skeleton, trial.model, joint_map=trial.smpl.extra["joint_map"])
    return capture_hinge_axes(im, forward_kinematics(trial.skeleton, trial.motion).glob_rotmats)
