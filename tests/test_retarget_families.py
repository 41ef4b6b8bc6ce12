"""Captures retargeted onto SMPL+H (52 joints) and SMPL-X (55): checked with smplx and by hand.

The bodies are synthetic files in the official layouts (tests/family_models.py: AMASS's SMPL+H
``model.npz`` with 16 betas, SMPL-X ``.npz`` with 300 + 100 components at SMPL-X's 10,475
vertices), their rest joints moved onto a human skeleton (the stand-in body's, with fingers,
jaw and eyes added) so that shape fit and joint positions mean something. Independent checks:

- smplx (``smplx.SMPLH`` / ``smplx.SMPLX``) poses the retargeted parameters itself, reading the
  model file itself; its joints give the limb directions and the vertices must equal smplmocap's;
- the capture's joints come from forward kinematics written here, straight from the Acclaim
  definition (``W_b = W_parent C_b M_b C_b^T``), and for BVH the definition FK of tests/test_bvh.py;
- the finger poses are compared with the ``hands_mean{l,r}`` arrays read from the file.
"""

from __future__ import annotations

import functools
import json
import os
import pickle
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SHARED_DATA, require_module
from family_models import write_smplh_amass_npz, write_smplx_npz, write_smplx_pkl
from scipy.spatial.transform import Rotation
from test_bvh import _definition_fk as definition_fk  # the BVH definition, per joint
from test_official_pickles import NO_CHUMPY_LOADER

import smplmocap
from smplmocap.body.families import SMPLH, SMPLX
from smplmocap.imitator import CMU_JOINT_POSITIONS, fidelity
from smplmocap.pipeline import resolve_model
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPLModel

TOL = 2e-5  # metres: smplmocap and smplx on the same parameters (float64 on both sides)
STEP = 9  # frames subsampled for the skinned forward passes
#: SMPL joint -> child joint: the limb bones whose directions are compared
LIMBS = {
    "left_hip": "left_knee", "right_hip": "right_knee", "left_knee": "left_ankle",
    "right_knee": "right_ankle", "left_ankle": "left_foot", "right_ankle": "right_foot",
    "left_shoulder": "left_elbow", "right_shoulder": "right_elbow", "left_elbow": "left_wrist",
    "right_elbow": "right_wrist",
}  # fmt: skip


# ---- bodies -------------------------------------------------------------------------------------


def _human_joints(family) -> np.ndarray:
    """(J, 3) a human rest skeleton for ``family``: the stand-in body's 22 body joints, fingers
    spread along the arms (thumb forward), jaw and eyes in front of the head."""
    body = np.asarray(SMPLModel.load().rest_joints(), np.float64)[:22]
    names = family.joint_names
    out = np.zeros((len(names), 3))
    out[:22] = body
    spread = {"index": 0.025, "middle": 0.005, "ring": -0.012, "pinky": -0.028, "thumb": 0.04}
    for j, n in enumerate(names[22:], start=22):
        head = body[names.index("head")]
        if n == "jaw":
            out[j] = head + (0.0, -0.03, 0.05)
        elif n.endswith("eye_smplhf"):
            out[j] = head + (0.03 if n.startswith("left") else -0.03, 0.05, 0.08)
        else:
            side, finger, k = re.fullmatch(r"(left|right)_([a-z]+)(\d)", n).groups()
            sign = 1.0 if side == "left" else -1.0
            wrist = body[names.index(f"{side}_wrist")]
            reach = (0.03 if finger == "thumb" else 0.09) + 0.03 * (int(k) - 1)
            out[j] = wrist + (sign * reach, -0.01 if finger == "thumb" else 0.0, spread[finger])
    return out


def _on_skeleton(d: dict, family) -> dict:
    """``d`` with ``v_template`` moved (least change) so that its regressor gives the human joints."""
    jr = np.asarray(
        d["J_regressor"].toarray() if hasattr(d["J_regressor"], "toarray") else d["J_regressor"],
        np.float64,
    )
    v = np.asarray(d["v_template"], np.float64)
    delta = jr.T @ np.linalg.solve(jr @ jr.T, _human_joints(family) - jr @ v)  # (N, 3)
    out = dict(d)
    out["v_template"] = (v + delta).astype(np.asarray(d["v_template"]).dtype)
    out["J"] = jr @ out["v_template"]
    return out


def _rewrite_npz(path: Path, family) -> None:
    with np.load(path, allow_pickle=True) as z:
        d = {k: z[k] for k in z.files}
    np.savez(path, **_on_skeleton(d, family))


@pytest.fixture(scope="module")
def bodies(tmp_path_factory) -> dict[str, Path]:
    """{"smplh": AMASS SMPL+H model.npz (16 betas), "smplx": SMPLX_NEUTRAL.npz (300 + 100)}."""
    d = tmp_path_factory.mktemp("family_bodies")
    (d / "smplh").mkdir()
    files = {"smplh": d / "smplh" / "model.npz", "smplx": d / "SMPLX_NEUTRAL.npz"}
    write_smplh_amass_npz(files["smplh"], n=300, seed=21)
    write_smplx_npz(files["smplx"], n=10475, shape_cols=400, seed=22, dtype=np.float32)
    _rewrite_npz(files["smplh"], SMPLH)
    _rewrite_npz(files["smplx"], SMPLX)
    return files


# ---- the capture, by definition -----------------------------------------------------------------


def _axes(angles_rad: np.ndarray, letters: str) -> np.ndarray:
    """(F, 3, 3): the first listed axis applied first, about fixed axes."""
    R = np.broadcast_to(np.eye(3), angles_rad.shape[:1] + (3, 3)).copy()
    for a, ax in zip(angles_rad.T, letters):
        R = Rotation.from_euler(ax.lower(), a[:, None]).as_matrix() @ R
    return R


def capture_fk(skeleton, motion) -> np.ndarray:
    """(F, B, 3) metres: far end of every ASF bone, ``W_b = W_parent C_b M_b C_b^T``, the root at
    ``root_position + translation``, each bone ``length * direction`` from its parent's end."""
    ch = np.asarray(motion.channels, np.float64)
    to_rad = np.pi / 180 if motion.angle_unit == "deg" else 1.0
    F, B = ch.shape[0], len(skeleton.bones)
    s = skeleton.scale
    W, P = np.zeros((F, B, 3, 3)), np.zeros((F, B, 3))
    for b, bone in enumerate(skeleton.bones):
        vals = ch[:, skeleton.channel_slices[b]]
        rot = [(vals[:, i] * to_rad, d[1]) for i, d in enumerate(bone.dof) if d[0] == "r"]
        M = (
            _axes(np.stack([r[0] for r in rot], 1), "".join(r[1] for r in rot))
            if rot
            else np.eye(3)
        )
        C = _axes(np.asarray(bone.axis, np.float64)[None], bone.axis_order)[0]
        L = C @ M @ C.T
        if b == 0:
            t = np.zeros((F, 3))
            for i, d in enumerate(bone.dof):
                if d[0] == "t":
                    t[:, "xyz".index(d[1])] = vals[:, i]
            W[:, 0], P[:, 0] = L, (np.asarray(skeleton.root_position) + t) * s
            continue
        p = skeleton.parents[b]
        W[:, b] = W[:, p] @ L
        P[:, b] = P[:, p] + W[:, b] @ (bone.length * s * np.asarray(bone.direction))
    return P


def _capture_points(skeleton, ends: np.ndarray) -> dict[str, np.ndarray]:
    """SMPL joint -> (F, 3) where it sits on the capture (CMU_JOINT_POSITIONS, written out)."""
    names = [b.name for b in skeleton.bones]
    out = {}
    for joint, (bone, frac) in CMU_JOINT_POSITIONS.items():
        b = names.index(bone)
        start = ends[:, b] if b == 0 else ends[:, skeleton.parents[b]]
        out[joint] = start + frac * (ends[:, b] - start)
    return out


# ---- smplx ----------------------------------------------------------------------------------------


def _t(torch, a):
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


def smplx_forward(path: Path, family, pose: np.ndarray, betas: np.ndarray, trans: np.ndarray):
    """(vertices (F, N, 3), joints (F, J, 3)) posed by smplx from full axis-angle ``pose``
    (F, J, 3): hands as given (``flat_hand_mean=True``: AMASS stores the mean in the pose)."""
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    from smplx.vertex_ids import vertex_ids

    F, nb = pose.shape[0], betas.shape[0]
    common = {"model_path": str(path), "ext": "npz", "num_betas": nb, "use_pca": False, "flat_hand_mean": True,
                  "batch_size": F, "dtype": torch.float64}  # fmt: skip
    if family is SMPLX:
        ref = smplx.SMPLX(**common, num_expression_coeffs=10, use_face_contour=False)
        parts = {"jaw_pose": pose[:, 22], "leye_pose": pose[:, 23], "reye_pose": pose[:, 24],
                     "left_hand_pose": pose[:, 25:40], "right_hand_pose": pose[:, 40:55]}  # fmt: skip
    else:
        ref = smplx.SMPLH(**common, vertex_ids={k: 0 for k in vertex_ids["smplh"]})
        # smplx keeps 10 shape components of a file with fewer than 300; AMASS's SMPL+H body
        # uses all 16 of its file's: give smplx all of them
        with np.load(path) as z:
            ref.register_buffer("shapedirs", _t(torch, z["shapedirs"][:, :, :nb]))
        parts = {"left_hand_pose": pose[:, 22:37], "right_hand_pose": pose[:, 37:52]}
    with torch.no_grad():
        out = ref(betas=_t(torch, np.broadcast_to(betas, (F, nb))), global_orient=_t(torch, pose[:, 0]),
                  body_pose=_t(torch, pose[:, 1:22].reshape(F, 63)), transl=_t(torch, trans),
                  **{k: _t(torch, v.reshape(F, -1)) for k, v in parts.items()})  # fmt: skip
    return out.vertices.numpy(), out.joints.numpy()[:, : family.num_joints]


def _limb_errors(
    joints: np.ndarray, names, ends: np.ndarray, skeleton, bone_of: dict
) -> np.ndarray:
    """Degrees between each posed limb bone (joint to child) and its capture bone, all frames."""
    errs = []
    for joint, child in LIMBS.items():
        b = [x.name for x in skeleton.bones].index(bone_of[joint])
        cap = ends[:, b] - ends[:, skeleton.parents[b]]
        ours = joints[:, names.index(child)] - joints[:, names.index(joint)]
        errs.append(
            np.degrees(
                np.arctan2(np.linalg.norm(np.cross(cap, ours), axis=-1), np.sum(cap * ours, -1))
            )
        )
    return np.concatenate(errs)


@functools.cache
def _bundled():
    return smplmocap.load(sample_asf(), sample_amc())


# ---- the bundled CMU trial ------------------------------------------------------------------------


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
def test_cmu_trial_onto_the_family(bodies, family):
    path = bodies[family.name]
    motion = _bundled()
    model = resolve_model(path)  # the file's own shape space: AMASS SMPL+H 16, SMPL-X 300
    assert (model.family, model.num_betas) == (family.name, 16 if family is SMPLH else 300)
    smpl = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    F, J = motion.num_frames, family.num_joints
    assert smpl.pose.shape == (F, J, 3) and smpl.betas.shape == (model.num_betas,)
    assert smpl.family is family and smpl.extra["hands"] == "mean"
    assert np.isfinite(smpl.pose).all() and np.isfinite(smpl.trans).all()
    # hands: the file's mean hand, full axis-angle; jaw and eyes neutral
    with np.load(path) as z:
        mean = {"left_hand": z["hands_meanl"], "right_hand": z["hands_meanr"]}
    for side, m in mean.items():
        want = np.broadcast_to(m.reshape(15, 3).astype(np.float32), (F, 15, 3))
        np.testing.assert_array_equal(smpl.pose[:, family.segment(side)], want)
    if family is SMPLX:
        assert not smpl.pose[:, 22:25].any()

    # smplx poses the parameters: the same body as smplmocap's, limbs along the capture's
    frames = np.arange(0, F, STEP)
    pose, trans = smpl.pose[frames].astype(np.float64), smpl.trans[frames].astype(np.float64)
    betas = smpl.betas.astype(np.float64)
    verts, joints = smplx_forward(path, family, pose, betas, trans)
    mine = SMPLModel.load(path, num_betas=None, dtype=np.float64).forward(pose, betas, trans)
    assert np.abs(mine.vertices - verts).max() <= TOL
    assert np.abs(mine.joints - joints).max() <= TOL
    ends = capture_fk(motion.source.skeleton, motion)[frames]
    errs = _limb_errors(joints, family.joint_names, ends, motion.source.skeleton, smpl.extra["joint_map"])
    assert errs.mean() <= 2.0 and np.percentile(errs, 95) <= 5.0
    # joint error after the shape fit: the report agrees with the figure computed here
    pts = _capture_points(motion.source.skeleton, ends)
    names = [n for n in family.joint_names[:22]]
    pos = (
        np.stack([np.linalg.norm(joints[:, names.index(n)] - pts[n], axis=-1) for n in names])
        * 1000
    )
    rep = fidelity(motion.source.skeleton, motion, smpl, model)
    assert rep.frames == F and not rep.any_nan and rep.flips == 0
    assert [j.joint for j in rep.joints] == names
    assert rep.limb_direction_mean <= 2.0 and abs(rep.limb_direction_mean - errs.mean()) < 0.5
    assert abs(rep.position_mean - pos.mean()) < 3.0 and rep.position_mean <= 40.0
    for j in rep.joints:
        assert abs(j.position_mean - pos[names.index(j.joint)].mean()) < 5.0, j.joint


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
def test_shape_fit_in_the_models_own_shape_space(bodies, family):
    """The fitted betas (all the file's components) bring the body's segment lengths, posed at
    rest by smplx, closer to the capture's than zero betas do."""
    path = bodies[family.name]
    motion = _bundled()
    model = resolve_model(path)
    smpl = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    zero = np.zeros(model.num_betas)
    rest = np.zeros((2, family.num_joints, 3))
    _, joints = smplx_forward(path, family, rest, smpl.betas.astype(np.float64), np.zeros((2, 3)))
    _, joints0 = smplx_forward(path, family, rest, zero, np.zeros((2, 3)))
    ends = capture_fk(motion.source.skeleton, motion)[:1]  # rest lengths do not change over frames
    pts = _capture_points(motion.source.skeleton, ends)
    names = family.joint_names
    segs = [(a, b) for a, b in LIMBS.items() if a not in ("left_ankle", "right_ankle")]
    want = np.array([np.linalg.norm(pts[a] - pts[b]) for a, b in segs])
    got = np.array(
        [np.linalg.norm(joints[0, names.index(a)] - joints[0, names.index(b)]) for a, b in segs]
    )
    got0 = np.array(
        [np.linalg.norm(joints0[0, names.index(a)] - joints0[0, names.index(b)]) for a, b in segs]
    )
    assert np.abs(got - want).mean() < 0.7 * np.abs(got0 - want).mean()
    assert np.abs(smpl.betas[10:]).max() > 0  # components past the first ten are used


def test_flat_hands_and_smpl_left_alone(bodies):
    motion = _bundled()
    model = resolve_model(bodies["smplx"])
    mean = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    flat = smplmocap.retarget(motion, model, hands="flat", ground=False)
    assert flat.extra["hands"] == "flat" and not flat.pose[:, 25:].any()
    np.testing.assert_array_equal(flat.pose[:, :25], mean.pose[:, :25])  # only the fingers change
    np.testing.assert_array_equal(flat.trans, mean.trans)
    with pytest.raises(ValueError, match="hands"):
        smplmocap.pipeline.retarget_motion(motion, model, hands="open")
    smpl = smplmocap.retarget(motion)  # the stand-in SMPL body: 24 joints, the CMU map as before
    assert smpl.pose.shape[1] == 24 and "left_hand" in smpl.extra["joint_map"]


# ---- BVH and other skeletons ----------------------------------------------------------------------


def _bvh_cases(tmp: Path) -> dict[str, Path]:
    """The bundled trial written as BVH by the package's writer (SMPL's skeleton, metres), and
    a real BVH from the shared data when present."""
    from smplmocap.export import export_bvh

    motion = _bundled()
    cases = {"writer": export_bvh(smplmocap.retarget(motion), None, tmp / "walk.bvh")}
    real = SHARED_DATA / "bvh" / "cmu_cgspeed_example.bvh"
    if real.is_file():
        cases["cgspeed"] = real
    return cases


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
def test_bvh_onto_the_family(bodies, tmp_path, family):
    from smplmocap.formats.bvh import detect_scale, read_bvh

    path = bodies[family.name]
    model = resolve_model(path)
    for name, bvh in _bvh_cases(tmp_path).items():
        motion = smplmocap.load(bvh)
        assert motion.orientation.up == "+y" and motion.orientation.yaw_deg == 0, name
        smpl = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
        assert smpl.pose.shape == (motion.num_frames, family.num_joints, 3), name
        frames = np.arange(0, motion.num_frames, STEP)
        pose, trans = smpl.pose[frames].astype(np.float64), smpl.trans[frames].astype(np.float64)
        _, joints = smplx_forward(path, family, pose, smpl.betas.astype(np.float64), trans)
        b = read_bvh(bvh)
        ref = definition_fk(b)[frames] * detect_scale(b)[0]
        jm, prim, names = smpl.extra["joint_map"], b.primary_children(), family.joint_names
        errs = []
        for joint, child in LIMBS.items():
            j = b.index(jm[joint])
            cap = ref[:, prim[j]] - ref[:, j]
            ours = joints[:, names.index(child)] - joints[:, names.index(joint)]
            errs.append(
                np.degrees(
                    np.arctan2(np.linalg.norm(np.cross(cap, ours), axis=-1), np.sum(cap * ours, -1))
                )
            )
        assert np.mean(errs) <= 2.0, (name, np.mean(errs))
        rep = fidelity(motion, smpl, model)
        assert (
            rep.limb_direction_mean <= 2.0 and np.isfinite(rep.position_mean) and rep.flips == 0
        ), name


#: CMU bone -> the name another exporter gives it (the automatic joint map must find them)
OTHER_NAMES = {
    "lfemur": "LeftUpLeg", "rfemur": "RightUpLeg", "ltibia": "LeftLeg", "rtibia": "RightLeg",
    "lfoot": "LeftFoot", "rfoot": "RightFoot", "ltoes": "LeftToeBase", "rtoes": "RightToeBase",
    "lowerback": "Spine", "upperback": "Spine1", "thorax": "Spine2", "lowerneck": "Neck",
    "upperneck": "Neck1", "head": "Head", "lclavicle": "LeftShoulder", "rclavicle": "RightShoulder",
    "lhumerus": "LeftArm", "rhumerus": "RightArm", "lradius": "LeftForeArm", "rradius": "RightForeArm",
    "lhand": "LeftHand", "rhand": "RightHand",
}  # fmt: skip


def test_other_asf_onto_smplx(bodies, tmp_path):
    """An ASF/AMC pair whose bones have another exporter's names: mapped automatically, limbs
    along the capture's on SMPL-X."""
    pattern = re.compile(r"\b(" + "|".join(OTHER_NAMES) + r")\b")
    for src, dst in ((sample_asf(), "other.asf"), (sample_amc(), "other.amc")):
        (tmp_path / dst).write_text(pattern.sub(lambda m: OTHER_NAMES[m.group(1)], src.read_text()))
    motion = smplmocap.load(tmp_path / "other.asf", tmp_path / "other.amc")
    model = resolve_model(bodies["smplx"])
    smpl = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    assert smpl.extra["joint_map"]["left_hip"] == "LeftUpLeg"
    frames = np.arange(0, motion.num_frames, STEP)
    pose, trans = smpl.pose[frames].astype(np.float64), smpl.trans[frames].astype(np.float64)
    _, joints = smplx_forward(bodies["smplx"], SMPLX, pose, smpl.betas.astype(np.float64), trans)
    ends = capture_fk(motion.source.skeleton, motion)[frames]
    errs = _limb_errors(joints, SMPLX.joint_names, ends, motion.source.skeleton, smpl.extra["joint_map"])
    assert errs.mean() <= 2.0 and np.percentile(errs, 95) <= 5.0


# ---- the command line -----------------------------------------------------------------------------


@pytest.mark.parametrize("hands", ["mean", "flat"])
def test_convert_and_export_with_a_smplx_model(bodies, tmp_path, hands):
    """``convert -m SMPLX_*.npz --hands``: the file smplx poses; ``export`` to .glb and .bvh
    follows the 55-joint tree."""
    from smplmocap.cli import main
    from smplmocap.export import read_bvh

    path = bodies["smplx"]
    asf, amc = str(sample_asf()), str(sample_amc())
    out = tmp_path / "walk.npz"
    assert (
        main(["convert", asf, amc, "-o", str(out), "-m", str(path), "--hands", hands, "--up", "y"])
        == 0
    )
    with np.load(out) as z:
        poses, trans, betas = z["poses"], z["trans"], z["betas"]
    F = poses.shape[0]
    assert poses.shape == (517, 165) and betas.shape == (300,)
    with np.load(path) as z:
        mean = np.concatenate([z["hands_meanl"], z["hands_meanr"]]).astype(np.float32)
    np.testing.assert_array_equal(
        poses[:, 75:], np.broadcast_to(mean if hands == "mean" else 0 * mean, (F, 90))
    )
    frames = np.arange(0, F, STEP)
    pose = poses[frames].reshape(-1, 55, 3).astype(np.float64)
    _, joints = smplx_forward(
        path, SMPLX, pose, betas.astype(np.float64), trans[frames].astype(np.float64)
    )
    motion = _bundled()
    ends = capture_fk(motion.source.skeleton, motion)[frames]
    from smplmocap.imitator import CMU_JOINT_MAP

    errs = _limb_errors(joints, SMPLX.joint_names, ends, motion.source.skeleton, CMU_JOINT_MAP)
    assert errs.mean() <= 2.0

    common = ["-m", str(path), "--hands", hands, "--no-progress"]
    for fmt in ("glb", "bvh"):
        assert main(["export", asf, amc, "-o", str(tmp_path / f"walk.{fmt}"), *common]) == 0
    b = read_bvh(tmp_path / "walk.bvh")
    model = resolve_model(path)
    parent = {n: (b.names[q] if q >= 0 else None) for n, q in zip(b.names, b.parents)}
    want = {
        n: (SMPLX.joint_names[q] if q >= 0 else None)
        for n, q in zip(SMPLX.joint_names, model.parents)
    }
    assert parent == want and b.num_frames == 517  # the 55-joint tree, depth first
    pygltflib = require_module("pygltflib")
    g = pygltflib.GLTF2().load(str(tmp_path / "walk.glb"))
    assert [g.nodes[j].name for j in g.skins[0].joints] == list(SMPLX.joint_names)


@pytest.mark.parametrize("command", ["convert", "export", "view", "render"])
def test_hands_option_is_on_every_command_that_takes_a_model(command, capsys):
    from smplmocap.cli import main

    assert main([command, "--help"]) == 0
    assert "--hands {auto,capture,mean,flat}" in capsys.readouterr().out
    assert main([command, "x.asf", "--hands", "open", "-o", "x"]) == 2
    assert "invalid choice: 'open'" in capsys.readouterr().err


# ---- without chumpy ---------------------------------------------------------------------------------

#: the lines of test_official_pickles' loader that make chumpy and chumpy_fork unimportable
BLOCK_CHUMPY = NO_CHUMPY_LOADER[: NO_CHUMPY_LOADER.index("from pathlib import Path")]
assert "chumpy_fork" in BLOCK_CHUMPY and "chumpy importable" in BLOCK_CHUMPY

NO_CHUMPY_RETARGET = (
    BLOCK_CHUMPY
    + r"""
import json, sys
import numpy as np
import smplmocap
from smplmocap.imitator import fidelity
from smplmocap.pipeline import resolve_model
from smplmocap.samples import sample_amc, sample_asf

motion = smplmocap.load(sample_asf(), sample_amc())
info = {}
for path in sys.argv[1:]:
    model = resolve_model(path)
    smpl = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    rep = fidelity(motion.source.skeleton, motion, smpl, model)
    hands = smpl.pose[:, model.segment("left_hand")]
    info[path] = {"family": model.family, "shape": list(smpl.pose.shape), "betas": int(smpl.betas.size),
                  "limb": rep.limb_direction_mean, "flips": rep.flips,
                  "hands": float(np.abs(hands - model.hand_mean[0].reshape(15, 3)).max())}
info["chumpy_loaded"] = sorted(k for k, v in sys.modules.items() if "chumpy" in k and v is not None)
print(json.dumps(info))
"""
)


def test_family_files_retarget_without_chumpy(tmp_path):
    """The MANO site's chumpy SMPL+H pickle and SMPL-X .pkl / .npz files, in a process where
    neither chumpy nor chumpy_fork imports."""
    mano = ROOT / "tests" / "data" / "official_pickles" / "py2_mano_smplh.pkl"
    pkl, npz = tmp_path / "SMPLX_MALE.pkl", tmp_path / "SMPLX_FEMALE.npz"
    write_smplx_pkl(pkl, n=80, shape_cols=20, seed=31)
    write_smplx_npz(npz, n=80, shape_cols=400, seed=32)
    with open(pkl, "rb") as fh:  # plain pickle of arrays and a scipy matrix: no chumpy inside
        assert "chumpy" not in repr(pickle.load(fh)).lower()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", NO_CHUMPY_RETARGET, str(mano), str(pkl), str(npz)],
                       capture_output=True, text=True, env=env, timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info.pop("chumpy_loaded") == []
    want = {str(mano): ("smplh", 52, 10), str(pkl): ("smplx", 55, 10), str(npz): ("smplx", 55, 300)}
    for path, (family, joints, betas) in want.items():
        got = info[path]
        assert (got["family"], got["shape"][1:], got["betas"]) == (family, [joints, 3], betas), path
        # no flips check: these random-joint bodies' knees rest near 180 degrees from the capture's,
        # where axis-angle must jump; flips are checked on human-shaped bodies above
        assert got["limb"] <= 2.0 and got["hands"] < 1e-6, path


def test_bounded_ridge_equals_scipys_bvls():
    """The wide-problem solver of the SMPL-X shape fit against scipy's own bounded least squares,
    with no bound, some and nearly all of them active, cold and warm started."""
    from scipy.optimize import lsq_linear

    from smplmocap.imitator import bounded_ridge

    rng = np.random.default_rng(1313)
    active = set()
    for case in range(40):
        S, B = int(rng.integers(3, 24)), int(rng.integers(25, 301))
        A = rng.normal(size=(S, B)) * 10.0 ** rng.uniform(-5, 0)
        y = rng.normal(size=S) * 10.0 ** rng.uniform(-3, 0)
        reg, limit = 10.0 ** rng.uniform(-7, -2), 3.0
        M, rhs = np.vstack([A, np.sqrt(reg) * np.eye(B)]), np.concatenate([y, np.zeros(B)])
        ref = lsq_linear(M, rhs, bounds=(-limit, limit), method="bvls").x
        x0 = rng.uniform(-2 * limit, 2 * limit, B) if case % 2 else None
        x = bounded_ridge(A, y, reg, limit, x0=x0)

        assert np.abs(x).max() <= limit
        cost = [float(np.sum((A @ v - y) ** 2) + reg * np.sum(v * v)) for v in (x, ref)]
        assert cost[0] <= cost[1] * (1 + 1e-9), case
        np.testing.assert_allclose(x, ref, atol=1e-6 * limit)
        n = int(np.sum(np.abs(ref) >= limit - 1e-9))
        active.add("none" if n == 0 else "most" if n > B // 2 else "some")
    assert active == {"none", "some", "most"}


def test_smplx_bvh_export_reads_back_onto_its_body(bodies, tmp_path):
    """A SMPL-X motion written as BVH (55 joints) is the body's own skeleton when read back: the
    joint map is the identity on the 22 body joints and the rotations come back unchanged."""
    from smplmocap.export import export_bvh

    model = resolve_model(bodies["smplx"])
    smpl = smplmocap.retarget(_bundled(), model)
    path = export_bvh(smpl, model, tmp_path / "smplx.bvh")
    # this synthetic mesh's random vertices put the finger End Sites far out: give the unit
    motion = smplmocap.load(path, scale=1.0)
    back = smplmocap.retarget(motion, model, ground=False)  # random-mesh body: no feet to ground
    assert back.extra["joint_map"] == {n: n for n in SMPLX.joint_names[:22]}
    r0 = Rotation.from_rotvec(smpl.pose.reshape(-1, 3).astype(np.float64))
    r1 = Rotation.from_rotvec(back.pose.reshape(-1, 3).astype(np.float64))
    assert np.degrees((r0.inv() * r1).magnitude()).max() < 1e-3
    assert np.abs(back.trans - smpl.trans).max() < 5e-3  # the shape is refitted to the BVH's bones


def test_a_body_without_a_mean_hand_gets_flat_hands_and_says_so(tmp_path, caplog):
    path = tmp_path / "model.npz"
    d = write_smplh_amass_npz(path, n=80, seed=41)
    np.savez(path, **{k: v for k, v in d.items() if not k.startswith("hands_")})
    model = resolve_model(path)
    assert model.hand_mean is None
    with caplog.at_level("WARNING", logger="smplmocap.imitator"):
        smpl = smplmocap.retarget(_bundled(), model)
    assert not smpl.pose[:, 22:].any() and smpl.pose[:, 1:22].any()
    assert "no mean hand pose" in caplog.text and "flat" in caplog.text
