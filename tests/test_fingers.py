"""Captured fingers onto SMPL+H and SMPL-X hands (smplmocap.retargeting.fingers, issue 23).

Independent checks:
- the capture's finger bones come from bvhio's world positions (the samba BVH) and from
  Blender's FBX importer (the samba FBX, tests/blender_fbx.py), never from the package's FK;
- smplx poses the written ``.npz`` alone (``smplx.SMPLH`` / ``smplx.SMPLX`` reading the model
  file); the third segment of each finger (joint 3 to the fingertip, which has no joint) is
  posed by a forward kinematics of the .npz pose written here (scipy rotations);
- the synthetic grasp is a BVH written here straight from the format's definition, every
  finger closing 90 degrees (30 per joint) in one second about an axis chosen here.
The bodies are the synthetic SMPL+H / SMPL-X files of tests/test_retarget_families.py (official
layouts, rest joints on a human skeleton with flat hands, palms down, fingers along the arm).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, require_module
from scipy.spatial.transform import Rotation
from test_retarget_families import bodies, smplx_forward  # noqa: F401  (the fixture)

import smplmocap
from smplmocap.body.families import SMPLH, SMPLX
from smplmocap.pipeline import resolve_model
from smplmocap.retargeting.fingers import FINGERS, detect_fingers, parse_finger_name

SAMBA_BVH = SHARED_DATA / "bvh" / "blender_mixamo_samba.bvh"
SAMBA_FBX = SHARED_DATA / "fbx" / "mixamo_samba_dancing.fbx"
MIXAMO = {"index": "Index", "middle": "Middle", "ring": "Ring", "pinky": "Pinky", "thumb": "Thumb"}
STEP = 3


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


def _globals(pose: np.ndarray, parents) -> np.ndarray:
    """(F, J, 3, 3) world rotations of an axis-angle pose (F, J, 3), by the SMPL definition."""
    R = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(pose.shape[:2] + (3, 3))
    G = np.empty_like(R)
    for j, p in enumerate(parents):
        G[:, j] = R[:, j] if p < 0 else G[:, p] @ R[:, j]
    return G


def _posed(npz: Path, model_path: Path, family, frames):
    """(joints (F, J, 3) from smplx, globals (F, J, 3, 3), rest joints (J, 3)) of the written file."""
    with np.load(npz) as z:
        poses, trans, betas = z["poses"], z["trans"], z["betas"]
    pose = poses[frames].reshape(len(frames), -1, 3).astype(np.float64)
    assert pose.shape[1] == family.num_joints
    _, joints = smplx_forward(model_path, family, pose, betas.astype(np.float64),
                              trans[frames].astype(np.float64))  # fmt: skip
    model = resolve_model(model_path)
    return joints, _globals(pose, model.parents), np.asarray(model.rest_joints(betas), np.float64)


def _finger_errors(joints, G, J0, family, cap) -> dict[str, np.ndarray]:
    """"left_index" ... -> degrees of every posed segment (3 per finger) against the captured
    bones ``cap[(side, finger)]`` = 4 points (F, 3): joints 1, 2, 3 and the tip."""
    names = family.joint_names
    out = {}
    for (side, finger), pts in cap.items():
        m = [names.index(f"{side}_{finger}{k}") for k in (1, 2, 3)]
        e = [_angles(pts[1] - pts[0], joints[:, m[1]] - joints[:, m[0]]),
             _angles(pts[2] - pts[1], joints[:, m[2]] - joints[:, m[1]]),
             # the fingertip has no joint: joint 3's rest segment (joint 2 to 3) as posed
             _angles(pts[3] - pts[2], G[:, m[2]] @ (J0[m[2]] - J0[m[1]]))]  # fmt: skip
        out[f"{side}_{finger}"] = np.concatenate(e)
    return out


# ---- names and trees ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, want",
    [
        ("mixamorig:LeftHandIndex1", ("left", "index", 1, "joint")),
        ("mixamorig:RightHandPinky4", ("right", "pinky", 4, "joint")),
        ("LeftHandThumb3", ("left", "thumb", 3, "joint")),  # Rokoko, MotionBuilder
        ("LeftInHandIndex", ("left", "index", None, "meta")),  # Neuron's metacarpal helper
        ("RightHandMiddle3_End", ("right", "middle", None, "end")),
        ("LeftSecondPP", ("left", "index", 1, "joint")),  # Xsens gloves
        ("LeftFifthDP", ("left", "pinky", 3, "joint")),
        ("LeftFirstMC", ("left", "thumb", 1, "joint")),  # Xsens thumb: MC PP DP
        ("LeftSecondMC", ("left", "index", 0, "meta")),
        ("LThumb", ("left", "thumb", None, "joint")),  # cgspeed
        ("lIndex1", ("left", "index", 1, "joint")),  # DAZ
        ("rPinky2", ("right", "pinky", 2, "joint")),
        ("LeftHandRing2Joint", ("left", "ring", 2, "joint")),  # NaturalMotion
        ("lfingers", ("left", "fingers", None, "joint")),  # CMU
        ("rthumb", ("right", "thumb", None, "joint")),
        ("index_01_l", ("left", "index", 1, "joint")),  # Unreal
        ("thumb_03_r", ("right", "thumb", 3, "joint")),
    ],
)
def test_finger_names(name, want):
    assert parse_finger_name(name) == want


@pytest.mark.parametrize("name", ["LeftHand", "LeftFingerBase", "LeftForeArm", "Spine1", "lhand", "Head"])
def test_other_bones_are_no_fingers(name):
    assert parse_finger_name(name) is None


def _points(bvh_path: Path):
    """(names, parents, rest (B, 3) metres, wrists) of a BVH's joints with End Sites as points."""
    from smplmocap.formats.bvh import read_bvh

    b = read_bvh(bvh_path)
    names, parents = list(b.names), list(b.parents)
    rest = list(b.rest_positions() * 0.01)
    for j, e in enumerate(b.end_sites):
        if np.isfinite(e[0]):
            names.append(f"{b.names[j]}/end")
            parents.append(j)
            rest.append(rest[j] + np.asarray(e) * 0.01)
    wrists = {s: names.index(f"mixamorig:{s.title()}Hand") for s in ("left", "right")}
    return names, np.array(parents), np.array(rest), wrists


def test_mixamo_fingers_by_name_and_by_topology():
    """Every Mixamo finger: joints 1, 2, 3 and 4 as the tip, by name; the same chains found by
    topology once the names say nothing; an override and a null override."""
    if not SAMBA_BVH.is_file():
        pytest.skip("shared data missing")
    names, parents, rest, wrists = _points(SAMBA_BVH)
    hc = detect_fingers(names, parents, rest, wrists=wrists)
    assert len(hc.chains) == 10 and not hc.shared
    for (side, finger), c in hc.chains.items():
        want = [f"mixamorig:{side.title()}Hand{MIXAMO[finger]}{k}" for k in (1, 2, 3, 4)]
        assert list(c.names) == want and c.how == "name" and c.confidence >= 0.9
    anon = [f"bone{i}" for i in range(len(names))]
    ht = detect_fingers(anon, parents, rest, wrists=wrists)
    assert {k: (c.joints, c.tip) for k, c in ht.chains.items()} == {
        k: (c.joints, c.tip) for k, c in hc.chains.items()
    }
    assert all(c.how == "topology" for c in ht.chains.values())
    over = detect_fingers(names, parents, rest, wrists=wrists,
                          overrides={"left_index1": None, "right_thumb2": "mixamorig:RightHandThumb3"})  # fmt: skip
    assert ("left", "index") not in over.chains
    assert over.chains[("right", "thumb")].names[:3] == (
        "mixamorig:RightHandThumb1", "mixamorig:RightHandThumb3", "mixamorig:RightHandThumb4")  # fmt: skip


def test_rokoko_neuron_and_cmu_trees():
    """Neuron's InHand metacarpals are skipped; CMU's two bones give a shared chain and a
    one-joint thumb, used only on request."""
    names = ["Hips", "LeftHand"]
    parents = [-1, 0]
    rest = [[0, 1, 0], [0.5, 1.4, 0]]
    for i, f in enumerate(("Index", "Middle", "Ring", "Pinky")):
        base = len(names)
        names += [f"LeftInHand{f}", f"LeftHand{f}1", f"LeftHand{f}2", f"LeftHand{f}3", f"LeftHand{f}3_End"]
        parents += [1, base, base + 1, base + 2, base + 3]
        z = 0.02 - 0.013 * i
        rest += [[0.51, 1.4, z], [0.59, 1.4, z], [0.63, 1.4, z], [0.66, 1.4, z], [0.68, 1.4, z]]
    base = len(names)
    names += ["LeftHandThumb1", "LeftHandThumb2", "LeftHandThumb3", "LeftHandThumb3_End"]
    parents += [1, base, base + 1, base + 2]
    rest += [[0.52, 1.39, 0.03], [0.55, 1.39, 0.05], [0.57, 1.39, 0.07], [0.59, 1.39, 0.09]]
    hc = detect_fingers(names, parents, np.array(rest, float), wrists={"left": 1})
    assert hc.chains[("left", "index")].names == ("LeftHandIndex1", "LeftHandIndex2", "LeftHandIndex3", "LeftHandIndex3_End")
    assert hc.chains[("left", "thumb")].names[0] == "LeftHandThumb1"
    anon = detect_fingers([f"b{i}" for i in range(len(names))], parents, np.array(rest, float), wrists={"left": 1})
    assert {k: c.joints for k, c in anon.chains.items()} == {k: c.joints for k, c in hc.chains.items()}

    cmu = detect_fingers(["root", "lhand", "lfingers", "lfingers_end", "lthumb", "lthumb_end"],
                         [-1, 0, 1, 2, 1, 4], np.zeros((6, 3)), wrists={"left": 1})  # fmt: skip
    assert cmu.shared["left"].names == ("lfingers", "lfingers_end")
    assert cmu.usable(2) == {}
    assert set(cmu.usable(1, use_shared=True)) == {("left", f) for f in FINGERS}


# ---- real captures: every finger segment on the captured finger bone ----------------------------


def _bvhio_fingers(path: Path, frames) -> dict:
    from test_world_frame import bvhio_world

    from smplmocap.formats.bvh import read_bvh

    data = read_bvh(path)
    tips = {n: e for n, e in zip(data.names, data.end_sites) if np.isfinite(e[0])}
    names, world = bvhio_world(path, tips)
    world = world[frames]
    return {(s, f): [world[:, names.index(f"mixamorig:{s.title()}Hand{MIXAMO[f]}{k}")] for k in (1, 2, 3, 4)]
            for s in ("left", "right") for f in FINGERS}  # fmt: skip


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
def test_samba_bvh_fingers_follow_the_capture(bodies, tmp_path, family):  # noqa: F811
    """convert (default --hands auto) onto SMPL+H / SMPL-X; smplx poses the .npz: every finger
    segment within 5 degrees (mean) of bvhio's finger bone, thumbs included; --hands mean
    is far off (the issue's 60-94 degrees)."""
    if not SAMBA_BVH.is_file():
        pytest.skip("shared data missing")
    from smplmocap.cli import main

    path = bodies[family.name]
    out = tmp_path / "samba.npz"
    assert main(["convert", str(SAMBA_BVH), "-o", str(out), "-m", str(path), "--up", "y", "--no-progress"]) == 0
    frames = np.arange(0, 595, STEP)
    cap = _bvhio_fingers(SAMBA_BVH, frames)
    errs = _finger_errors(*_posed(out, path, family, frames), family, cap)
    for k, e in errs.items():
        assert e.mean() <= 5.0 and np.percentile(e, 95) <= 10.0, (k, e.mean(), np.percentile(e, 95))
    mean_out = tmp_path / "samba_mean.npz"
    assert main(["convert", str(SAMBA_BVH), "-o", str(mean_out), "-m", str(path), "--up", "y",
                 "--no-progress", "--hands", "mean"]) == 0  # fmt: skip
    far = _finger_errors(*_posed(mean_out, path, family, frames), family, cap)
    assert np.mean([e.mean() for e in far.values()]) > 20.0


@pytest.fixture(scope="module")
def samba_fbx_dump(tmp_path_factory):
    """Blender's reading of the samba FBX: every bone's head per frame (tests/blender_fbx.py)."""
    if not SAMBA_FBX.is_file():
        pytest.skip("shared data missing")
    require_module("ufbx", "pip install 'smplmocap[fbx]'")
    from test_fbx import run_blender

    out = tmp_path_factory.mktemp("fingers_fbx") / "samba.npz"
    run_blender([{"op": "dump", "fbx": str(SAMBA_FBX), "out": str(out)}])
    return out


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
def test_samba_fbx_fingers_follow_blenders_reading(bodies, samba_fbx_dump, tmp_path, family):  # noqa: F811
    """The same for the samba FBX (read through ufbx, in its own child process:
    smplmocap.formats.fbx), against Blender's reading of it."""
    from smplmocap.cli import main

    path = bodies[family.name]
    out = tmp_path / "samba_fbx.npz"
    assert main(["convert", str(SAMBA_FBX), "-o", str(out), "-m", str(path), "--up", "y", "--no-progress"]) == 0
    ref = np.load(samba_fbx_dump)
    names = [str(n) for n in ref["names"]]
    frames = np.arange(0, ref["heads"].shape[0], STEP)
    heads = ref["heads"][frames]
    cap = {(s, f): [heads[:, names.index(f"mixamorig:{s.title()}Hand{MIXAMO[f]}{k}")] for k in (1, 2, 3, 4)]
           for s in ("left", "right") for f in FINGERS}  # fmt: skip
    errs = _finger_errors(*_posed(out, path, family, frames), family, cap)
    for k, e in errs.items():
        assert e.mean() <= 5.0 and np.percentile(e, 95) <= 10.0, (k, e.mean(), np.percentile(e, 95))


# ---- a synthetic grasp ----------------------------------------------------------------------------

GRASP_FRAMES = 31  # one second at 30 fps
#: (finger, base offset from the wrist, phalanx direction, tilt of the flexion axis about it), cm
HAND = {
    "index": ((8.0, 0.0, 3.0), (1.0, 0.0, 0.0), 15.0),
    "middle": ((8.5, 0.0, 1.0), (1.0, 0.0, 0.0), 0.0),
    "ring": ((8.0, 0.0, -1.0), (1.0, 0.0, -0.1), -10.0),
    "pinky": ((7.0, 0.0, -3.0), (1.0, 0.0, -0.2), -20.0),
    "thumb": ((2.0, -1.0, 3.0), (1.0, -0.3, 1.0), 25.0),
}


def _grasp_axis(finger: str, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """(phalanx direction, flexion axis) of a finger of the left (sign 1) or right (-1) hand, in
    the world of the grasp: the axis perpendicular to the finger and the palm normal (-y),
    tilted about the finger, so that no rest convention could guess it."""
    _, d, tilt = HAND[finger]
    d = np.array([sign * d[0], d[1], d[2]])
    d /= np.linalg.norm(d)
    a = np.cross(d, [0.0, -1.0, 0.0])
    a /= np.linalg.norm(a)
    return d, Rotation.from_rotvec(np.radians(sign * tilt) * d).apply(a)


def write_grasp_bvh(path: Path) -> None:
    """A T-pose body (cm, Y-up) standing still, every finger closing 30 degrees per joint over
    one second about its :func:`_grasp_axis`; written from the BVH definition (ZXY channels,
    ``R = Rz Rx Ry``, a joint's rotation about its parent's axes)."""
    lines = ["HIERARCHY"]
    channels: list[tuple[str, tuple | None]] = []  # (joint, (side sign, finger) or None)

    def joint(name, offset, kids, key=None, end=None, root=False, depth=0):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]:.4f} {offset[1]:.4f} {offset[2]:.4f}")
        lines.append(f"{pad}  CHANNELS {'6 Xposition Yposition Zposition' if root else '3'} Zrotation Xrotation Yrotation")
        channels.append((name, key))
        for k in kids:
            joint(*k, depth=depth + 1) if len(k) <= 5 else None
        if end is not None:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {end[0]:.4f} {end[1]:.4f} {end[2]:.4f}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    def finger_chain(side, sign, finger):
        base = HAND[finger][0]
        dd, _ = _grasp_axis(finger, sign)
        lengths = (4.0, 3.0, 2.5, 2.0) if finger != "thumb" else (3.5, 3.0, 2.5, 2.0)
        off = [(sign * base[0], base[1], base[2])] + [tuple(dd * L) for L in lengths[:2]]
        S, F = side.title(), MIXAMO[finger]

        def link(k):
            name = f"{S}Hand{F}{k}"
            if k == 3:
                return (name, off[2], [], (sign, finger), tuple(dd * lengths[2]))
            return (name, off[k - 1], [link(k + 1)], (sign, finger), None)

        return link(1)

    def arm(side, sign):
        hand = (f"{side.title()}Hand", (sign * 25.0, 0, 0), [finger_chain(side, sign, f) for f in FINGERS])
        fore = (f"{side.title()}ForeArm", (sign * 28.0, 0, 0), [hand])
        upper = (f"{side.title()}Arm", (sign * 12.0, 0, 0), [fore])
        return (f"{side.title()}Shoulder", (sign * 6.0, 12.0, 0), [upper])

    def leg(side, sign):
        toe = (f"{side.title()}ToeBase", (0, -6.0, 12.0), [], None, (0, 0, 6.0))
        foot = (f"{side.title()}Foot", (0, -42.0, 0), [toe])
        knee = (f"{side.title()}Leg", (0, -42.0, 0), [foot])
        return (f"{side.title()}UpLeg", (sign * 9.0, -5.0, 0), [knee])

    head = ("Head", (0, 10.0, 0), [], None, (0, 18.0, 0))
    neck = ("Neck", (0, 14.0, 0), [head])
    spine1 = ("Spine1", (0, 15.0, 0), [neck, arm("left", 1.0), arm("right", -1.0)])
    spine = ("Spine", (0, 10.0, 0), [spine1])
    joint("Hips", (0, 100.0, 0), [spine, leg("left", 1.0), leg("right", -1.0)], root=True)
    t = np.linspace(0.0, 1.0, GRASP_FRAMES)
    rows = []
    for f in range(GRASP_FRAMES):
        vals: list[float] = [0.0, 100.0, 0.0]
        for name, key in channels:
            if key is None:
                vals += [0.0, 0.0, 0.0]
                continue
            _, a = _grasp_axis(key[1], key[0])
            z, x, y = Rotation.from_rotvec(np.radians(30.0 * t[f]) * a).as_euler("ZXY", degrees=True)
            vals += [z, x, y]
        rows.append(" ".join(f"{v:.6f}" for v in vals))
    lines += ["MOTION", f"Frames: {GRASP_FRAMES}", "Frame Time: 0.0333333"] + rows
    path.write_text("\n".join(lines) + "\n")


def test_grasp_closes_the_fingers_about_the_captured_axis(bodies, tmp_path):  # noqa: F811
    """The SMPL+H fingers close as the captured ones: each joint's turn since frame 0, seen in
    the world, is about the capture's flexion axis (within 10 degrees) by 30 degrees (within 1),
    and the model's own flexion axis (across its flat, palm-down finger) lands on it."""
    from smplmocap.cli import main

    bvh = tmp_path / "grasp.bvh"
    write_grasp_bvh(bvh)
    path = bodies["smplh"]
    out = tmp_path / "grasp.npz"
    assert main(["convert", str(bvh), "-o", str(out), "-m", str(path), "--up", "y", "--no-progress"]) == 0
    frames = np.arange(GRASP_FRAMES)
    _, G, J0 = _posed(out, path, SMPLH, frames)
    model = resolve_model(path)
    names = SMPLH.joint_names
    worst_turn, worst_axis, worst_hinge = 0.0, 0.0, 0.0
    for side, sign in (("left", 1.0), ("right", -1.0)):
        for finger in FINGERS:
            _, a = _grasp_axis(finger, sign)
            for k in (1, 2, 3):
                j = names.index(f"{side}_{finger}{k}")
                p = model.parents[j]
                # the joint's own turn since frame 0, in the world: G_p R_k(t) R_k(0)^T G_p^T
                R = np.swapaxes(G[:, p], -1, -2) @ G[:, j]
                turn = Rotation.from_matrix(G[-1, p] @ R[-1] @ R[0].T @ G[-1, p].T).as_rotvec()
                worst_turn = max(worst_turn, abs(np.degrees(np.linalg.norm(turn)) - 30.0))
                worst_axis = max(worst_axis, float(_angles(turn, a)))
                # the model's flexion axis: across its rest finger, in the palm's plane
                # (joint k's rest segment: to joint k + 1; joint 3's continues joint 2's)
                d = J0[names.index(f"{side}_{finger}{min(k + 1, 3)}")] - J0[names.index(f"{side}_{finger}{min(k, 2)}")]
                h = np.cross(d, [0.0, -1.0, 0.0])
                worst_hinge = max(worst_hinge, float(_angles(G[-1, j] @ h, a)))
    assert worst_turn <= 1.0 and worst_axis <= 10.0 and worst_hinge <= 10.0, (worst_turn, worst_axis, worst_hinge)


# ---- the defaults ---------------------------------------------------------------------------------


def test_cmu_keeps_the_mean_hand_by_default_and_capture_drives_it(bodies):  # noqa: F811
    """CMU's two-bone hands: auto keeps the mean hand exactly; --hands capture poses all five
    fingers from lfingers / lthumb (segment 1 along the captured bone)."""
    from smplmocap.samples import sample_amc, sample_asf

    path = bodies["smplh"]
    model = resolve_model(path)
    motion = smplmocap.load(sample_asf(), sample_amc())
    auto = smplmocap.retarget(motion, model, ground=False)
    with np.load(path) as z:
        mean = np.concatenate([z["hands_meanl"], z["hands_meanr"]]).reshape(30, 3).astype(np.float32)
    assert auto.extra["hands"] == "mean"
    np.testing.assert_array_equal(auto.pose[:, 22:52], np.broadcast_to(mean, (motion.num_frames, 30, 3)))
    cap = smplmocap.retarget(motion, model, ground=False, hands="capture")
    assert cap.extra["hands"] == "capture" and not np.array_equal(cap.pose[:, 22:52], auto.pose[:, 22:52])
    rep = smplmocap.fidelity(motion, cap, model)
    assert rep.hands == "capture" and set(rep.fingers) == {f"{s}_{f}" for s in ("left", "right") for f in FINGERS}
    # segment 1 of each finger along the CMU bone (the others keep the model's rest curl)
    from test_retarget_families import capture_fk

    skel = motion.source.skeleton  # the ASF's own bones (an independent FK of them)
    ends = capture_fk(skel, motion)[::20]
    bones = [b.name for b in skel.bones]
    joints = model.forward(cap.pose[::20].astype(np.float64), cap.betas, cap.trans[::20]).joints
    for side, s in (("left", "l"), ("right", "r")):
        for finger, bone in (("index", "fingers"), ("pinky", "fingers"), ("thumb", "thumb")):
            b = bones.index(s + bone)
            want = ends[:, b] - ends[:, skel.parents[b]]
            j1, j2 = SMPLH.joint_names.index(f"{side}_{finger}1"), SMPLH.joint_names.index(f"{side}_{finger}2")
            assert _angles(want, joints[:, j2] - joints[:, j1]).mean() <= 3.0, (side, finger)


def test_joint_map_file_overrides_fingers_and_info_lists_them(bodies, tmp_path, capsys):  # noqa: F811
    if not SAMBA_BVH.is_file():
        pytest.skip("shared data missing")
    from smplmocap.cli import main

    jm = tmp_path / "map.json"
    jm.write_text(json.dumps({"left_index1": None}))
    motion = smplmocap.load(SAMBA_BVH)
    model = resolve_model(bodies["smplh"])
    from smplmocap.pipeline import retarget_motion

    smpl = retarget_motion(motion, model, ground=False, joint_map_overrides=str(jm))
    assert smpl.extra["hands"] == "capture+mean" and "left_index" not in smpl.extra["fingers"]
    with np.load(bodies["smplh"]) as z:
        np.testing.assert_array_equal(smpl.pose[:, 22:25], np.broadcast_to(
            z["hands_meanl"].reshape(15, 3)[:3].astype(np.float32), (motion.num_frames, 3, 3)))  # fmt: skip
    assert main(["info", str(SAMBA_BVH), "--joint-map"]) == 0
    text = capsys.readouterr().out
    assert "left_index1" in text and "mixamorig:LeftHandIndex1" in text and "right_thumb3" in text


def test_export_carries_the_fingers(bodies, tmp_path):  # noqa: F811
    """``export`` to .bvh and .glb has the 52 joints; the .bvh read back onto the body gives the
    captured finger rotations back (the body's own skeleton: carried over as they are)."""
    if not SAMBA_BVH.is_file():
        pytest.skip("shared data missing")
    from smplmocap.cli import main
    from smplmocap.pipeline import retarget_motion

    path = bodies["smplh"]
    for fmt in ("glb", "bvh"):
        assert main(["export", str(SAMBA_BVH), "-o", str(tmp_path / f"s.{fmt}"), "-m", str(path), "--no-progress"]) == 0
    model = resolve_model(path)
    src = retarget_motion(smplmocap.load(SAMBA_BVH), model)
    back = retarget_motion(smplmocap.load(tmp_path / "s.bvh", scale=1.0), model, ground=False)
    assert src.extra["hands"] == back.extra["hands"] == "capture"
    a = Rotation.from_rotvec(src.pose[:, 22:52].reshape(-1, 3).astype(np.float64))
    b = Rotation.from_rotvec(back.pose[:, 22:52].reshape(-1, 3).astype(np.float64))
    assert np.degrees((a.inv() * b).magnitude()).max() < 1e-3
    pygltflib = require_module("pygltflib")
    g = pygltflib.GLTF2().load(str(tmp_path / "s.glb"))
    assert [g.nodes[j].name for j in g.skins[0].joints] == list(SMPLH.joint_names)
