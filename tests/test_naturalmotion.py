"""NaturalMotion (endorphin) ASF/AMC exports: mapped automatically onto SMPL, read at a human's
height, and retargeted so that the body's limbs point and bend as the capture's do.

The pair is written in the test from the Acclaim definition with endorphin's layout
(``naturalmotion_fixture``): ``_dum`` offset bones, a zero-length ``UpperSpineJoint``, the head
segment ``UpperNeckJoint``, forearm twist bones, left limbs whose ``rx`` axis points to -x,
``length 0.01`` with lengths in metres. Its motion is the bundled CMU 07_05 walk carried bone
for bone, so what the capture does is known without the reader: the checks compare with the
fixture's own world rotations and with the CMU capture itself.
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from naturalmotion_fixture import BONES, EXPECTED_MAP, nm_world_rotations, write_amc, write_asf

from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf
from smplmocap.capture.joint_map import _HELPER, auto_joint_map
from smplmocap.errors import RetargetError

FRAMES = slice(0, 120)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """unit -> (asf path, amc path): endorphin's metres, and the same body in centimetres."""
    folder = tmp_path_factory.mktemp("endorphin")
    out = {}
    for unit in ("m", "cm"):
        asf, amc = folder / f"walk_{unit}.asf", folder / f"walk_{unit}.amc"
        asf.write_text(write_asf(unit))
        amc.write_text(write_amc(unit, FRAMES))
        out[unit] = (asf, amc)
    return out


@pytest.fixture(scope="module")
def model():
    from smplmocap.smpl_model import SMPLModel

    return SMPLModel.load(None)


@pytest.fixture(scope="module")
def retargeted(files, model):
    """(motion, SMPLMotion) of the metre file, the joint map chosen automatically."""
    from smplmocap.imitator import load, retarget

    motion = load(*files["m"])
    return motion, retarget(motion, model)


def _rest_height_by_hand(k: float = 1.0) -> float:
    """Rest height from the bone table: each far end = parent's + length * direction."""
    ends = {"root": np.zeros(3)}
    for name, parent, d, length, *_ in BONES:
        d = np.asarray(d, float) / np.linalg.norm(d)
        ends[name] = ends[parent] + d * length * k
    y = np.array([e[1] for e in ends.values()])
    return float(y.max() - y.min())


# ------------------------------------------------------------------------------------ the map


def test_the_fixture_reads_back_as_written(files):
    """The reader's world rotations of the endorphin walk are the ones the fixture wrote."""
    from naturalmotion_fixture import cmu_world_rotations

    asf, amc = files["m"]
    skel = read_asf(asf, scale=1.0)
    fk = forward_kinematics(skel, read_amc(amc, skel))
    cmu_skel, _, cmu_fk = cmu_world_rotations(FRAMES)
    want = nm_world_rotations(cmu_skel, cmu_fk)
    for name, W in want.items():
        got = fk.glob_rotmats[:, skel.bone_index(name)]
        assert np.abs(got - W).max() < 1e-4, name


def test_endorphin_skeleton_maps_every_smpl_joint(files):
    skel = read_asf(files["m"][0], scale=1.0)
    m = auto_joint_map(skel)
    assert m.joint_map == EXPECTED_MAP
    low = {k: c for k, c in m.confidence.items() if c < 0.9}
    assert not low, low
    assert m.how["head"] == "name" and m.how["left_knee"] == "name"
    # the _dum offsets and the twist bones are never chosen
    assert not {b for b in m.joint_map.values() if "_dum" in b or "Twist" in b}


def test_head_without_a_head_name_is_the_top_of_the_chain_above_the_arms(files):
    text = files["m"][0].read_text().replace("UpperNeckJoint", "Cranium")
    m = auto_joint_map(read_asf(text, scale=1.0))
    assert m.joint_map["head"] == "Cranium" and m.how["head"] == "topology"
    assert m.joint_map["neck"] == "LowerNeckJoint" and m.joint_map["spine3"] == "UpperSpineJoint"
    assert m.confidence["head"] >= 0.8


def test_upper_neck_is_no_head_when_a_bone_goes_on_above_it(files):
    """``UpperNeckJoint`` is the head only as the top of its chain: with a bone above it
    (a rig with its own head bone under another name) the top bone is the head."""
    text = files["m"][0].read_text()
    extra = (
        "  begin\n    id 99\n    name Skull\n    direction 0 1 0\n    length 0.1\n"
        "    axis 0 0 0 XYZ\n    dof rx ry rz\n  end\n:hierarchy"
    )
    text = text.replace(":hierarchy", extra, 1).replace(
        "    LowerNeckJoint UpperNeckJoint\n",
        "    LowerNeckJoint UpperNeckJoint\n    UpperNeckJoint Skull\n",
    )
    m = auto_joint_map(read_asf(text, scale=1.0))
    assert m.joint_map["head"] == "Skull" and m.joint_map["neck"] == "LowerNeckJoint"


def test_dum_helpers_are_recognised():
    for name in ("LeftHipJoint_dum", "LowerNeckJoint_DUM", "Spine_dum1", "Hip_dum_L"):
        assert _HELPER.search(name), name
    for name in ("LeftHipJoint", "Dumbbell", "Spine_dumbo"):
        assert not _HELPER.search(name), name


def test_a_lone_hipjoint_keeps_a_low_confidence():
    """The NaturalMotion boost needs the whole scheme: a skeleton that merely has bones named
    ``*HipJoint`` (as CMU's BVH pelvis bones are) is not given confidence 1 for them."""
    text = write_asf("m")
    for old, new in (("KneeJoint", "Shin"), ("ElbowJoint", "Forearm")):
        text = text.replace(old, new)
    m = auto_joint_map(read_asf(text, scale=1.0))
    assert m.joint_map["left_hip"] == "LeftHipJoint" and m.confidence["left_hip"] < 0.9
    assert m.joint_map["left_knee"] == "LeftShin"


def test_cmu_keeps_its_map():
    from smplmocap.imitator import CMU_JOINT_MAP
    from smplmocap.samples import sample_asf

    m = auto_joint_map(read_asf(sample_asf()))
    assert m.joint_map == CMU_JOINT_MAP and m.how["head"] == "name" and m.confidence["head"] == 1.0


def test_without_arms_there_is_no_head_to_find(files):
    """No head name and no arms: the head cannot be told from the topology, one clear error."""
    text = files["m"][0].read_text().replace("UpperNeckJoint", "Cranium")
    for i, old in enumerate(("ClavicleJoint", "ShoulderJoint", "ElbowJoint", "WristJoint",
                             "FingersJoint")):  # fmt: skip
        text = text.replace(old, f"Segment{i}")
    with pytest.raises(RetargetError, match="not a humanoid.*head"):
        auto_joint_map(read_asf(text, scale=1.0))


# ---------------------------------------------------------------------------------- units


@pytest.mark.parametrize("unit", ["m", "cm"])
def test_units_give_a_person(files, unit, caplog):
    """``length 0.01`` with lengths in metres (as endorphin writes) or centimetres: a 1.83 m
    person either way, with no height warning."""
    from smplmocap.imitator import load

    expected = _rest_height_by_hand()
    assert 1.8 < expected < 1.85
    with caplog.at_level(logging.WARNING):
        motion = load(*files[unit])
    assert motion.skeleton.rest_height() == pytest.approx(expected, abs=1e-6)
    assert not [r for r in caplog.records if "human range" in r.getMessage()]
    root = forward_kinematics(motion.skeleton, motion).root_position
    assert 0.85 < float(np.median(root[:, 1])) < 1.0  # the pelvis at a walking person's height


# ---------------------------------------------------------------------------- command line


def test_cli_info_lists_the_map_and_convert_needs_none(files, tmp_path, capsys):
    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.cli import main

    asf, amc = files["m"]
    assert main(["info", str(asf), str(amc), "--joint-map"]) == 0
    out = capsys.readouterr().out
    assert "rest height   1.825 m" in out
    listed = {("spine3", "UpperSpineJoint"), ("head", "UpperNeckJoint"),
              ("left_knee", "LeftKneeJoint"), ("right_hand", "RightFingersJoint")}  # fmt: skip
    for smpl, bone in sorted(listed):
        assert any(line.split()[:2] == [smpl, bone] for line in out.splitlines()), smpl
    assert main(["info", str(asf), "--json", "--joint-map"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {k: v["bone"] for k, v in info["joint_map"].items()} == EXPECTED_MAP
    dst = tmp_path / "out.npz"
    assert main(["convert", str(asf), str(amc), "-o", str(dst)]) == 0
    smpl = load_npz(dst)
    assert smpl.pose.shape == (FRAMES.stop, 24, 3) and np.isfinite(smpl.pose).all()


# ------------------------------------------------------------------------------ retargeting


def test_body_follows_the_capture(files, model, retargeted):
    """The fidelity report: limbs point where the capture's do, and the SMPL hinges bend in the
    capture's bending planes (a left knee turned half a turn about its shin would show here)."""
    from smplmocap.imitator import fidelity

    motion, smpl = retargeted
    assert smpl.extra["joint_map"] == EXPECTED_MAP
    rep = fidelity(motion.skeleton, motion, smpl, model)
    assert rep.limb_direction_mean <= 2.0 and rep.limb_direction_max <= 5.0
    assert rep.limb_twist_max <= 5.0
    assert not rep.any_nan and rep.flips == 0 and rep.root_jumps == 0
    # joint positions as fitted, at the captured root height (grounding then lifts the body by
    # the capture's foot-joint height above its y = 0, which says nothing about the fit)
    from smplmocap.imitator import retarget

    raw = fidelity(motion.skeleton, motion, retarget(motion, model, ground=False), model)
    legs = [j for j in raw.joints if j.joint.endswith(("hip", "knee", "ankle"))]
    assert max(j.position_mean for j in legs) < 40.0  # mm


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angle_deg(a, b):
    """(F,) degrees between the (F, 3) vectors a and b."""
    return np.degrees(np.arccos(np.clip(np.sum(_unit(a) * _unit(b), -1), -1.0, 1.0)))


def test_limbs_and_knees_follow_the_walk(model, retargeted):
    """Against the fixture's own rotations (not the reader's): every SMPL limb bone points along
    its endorphin bone, the knees bend as much as CMU's knees do in the walk, and they bend
    forward (SMPL knee rotations about +x, the shin going back)."""
    from naturalmotion_fixture import cmu_world_rotations

    from smplmocap.imitator import smpl_joints
    from smplmocap.smpl_model import SMPL_JOINT_NAMES as N

    _, smpl = retargeted
    nb = int(model.num_betas)
    J = smpl_joints(model, np.asarray(smpl.pose, float), np.asarray(smpl.betas, float)[:nb],
                    np.asarray(smpl.trans, float))  # fmt: skip
    cmu_skel, _, cmu_fk = cmu_world_rotations(FRAMES)
    W = nm_world_rotations(cmu_skel, cmu_fk)
    bones = {b[0]: b for b in BONES}
    pairs = [(f"{s}_{a}", f"{s}_{b}") for s in ("left", "right")
             for a, b in (("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow"),
                          ("elbow", "wrist"))]  # fmt: skip
    for a, b in pairs:
        bone = EXPECTED_MAP[a]
        want = W[bone] @ _unit(np.asarray(bones[bone][2], float))  # (F, 3) capture direction
        err = _angle_deg(J[:, N.index(b)] - J[:, N.index(a)], want)
        assert err.mean() < 2.0, (a, err.mean())
    P = np.asarray(cmu_fk.positions)  # (F, B, 3) CMU far ends
    at = {n: P[:, cmu_skel.bone_index(n)] for n in cmu_skel.bone_names}
    pose = np.asarray(smpl.pose, float).reshape(len(J), 24, 3)
    for side, s in (("left", "l"), ("right", "r")):
        hip, knee, ankle = (J[:, N.index(f"{side}_{j}")] for j in ("hip", "knee", "ankle"))
        cmu_flex = _angle_deg(
            at[f"{s}femur"] - at[f"{s}hipjoint"], at[f"{s}tibia"] - at[f"{s}femur"]
        )
        smpl_flex = _angle_deg(knee - hip, ankle - knee)
        assert np.abs(smpl_flex - cmu_flex).mean() < 2.0, side
        assert cmu_flex.max() > 30.0  # the walk bends the knees
        rotvec = pose[:, N.index(f"{side}_knee")]  # (F, 3) axis-angle in the thigh's frame
        angle = np.linalg.norm(rotvec, axis=-1)
        bent = angle > np.radians(15.0)
        assert bent.sum() > 10, side
        # about +x, the SMPL knee's flexion axis, the positive way: the shin swings back
        assert np.all(rotvec[bent, 0] / angle[bent] > 0.9), side
