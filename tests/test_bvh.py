"""BVH reader (smplmocap.formats.bvh): an FK written here from the BVH definition, hand-built files with
CRLF, tabs, exponents and odd names, located errors, the writer round trip, automatic joint
maps, and every real BVH file in the shared data converted to SMPL."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smplmocap.capture.mocap import forward_kinematics
from smplmocap.errors import RetargetError
from smplmocap.formats.bvh import BVHParseError, detect_scale, read_bvh

TEXT = (
    "HIERARCHY\r\n"
    "ROOT mixamorig7:Hips\r\n{\r\n"
    "\tOFFSET 0 1.0e0 0\r\n"
    "\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\r\n"
    "\tJOINT Left Up Leg\r\n\t{\r\n"
    "\t\tOFFSET 0.1 -0.05 0\r\n"
    "\t\tCHANNELS 2 Xrotation Zrotation\r\n"
    "\t\tJOINT knee {\r\n"
    "\t\t\tOFFSET 0 -4.5E-1 0\r\n"
    "\t\t\tCHANNELS 4 Zrotation Yposition Xrotation Yrotation\r\n"
    "\t\t\tEnd Site\r\n\t\t\t{\r\n\t\t\t\tOFFSET 0 -0.4 0\r\n\t\t\t}\r\n"
    "\t\t}\r\n"
    "\t}\r\n"
    "\tJOINT chest\r\n\t{\r\n"
    "\t\tOFFSET 0 0.3 0\r\n"
    "\t\tCHANNELS 0\r\n"
    "\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 0.2 0\r\n\t\t}\r\n"
    "\t}\r\n"
    "}\r\n"
    "MOTION\r\n"
    "Frames:\t3\r\n"
    "Frame Time: 0.04\r\n"
)


def _rows(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.round(rng.uniform(-90, 90, (n, 12)), 4)


def _text(values: np.ndarray) -> str:
    return TEXT + "".join(" ".join(f"{v:.6e}" for v in row) + "\r\n" for row in values)


def reference_positions(values: np.ndarray) -> np.ndarray:
    """FK straight from the BVH definition for TEXT: local = T(t) R(channels, left to right),
    t the OFFSET with each position channel replacing its component (as Blender's importer,
    bvhio and MotionBuilder read it), world = parent @ local; one frame at a time with 4x4
    matrices."""
    out = []
    offsets = {0: [0, 1, 0], 1: [0.1, -0.05, 0], 2: [0, -0.45, 0], 3: [0, 0.3, 0]}
    parent = {0: -1, 1: 0, 2: 1, 3: 0}
    for row in values:
        chans = {
            0: [("Xp", row[0]), ("Yp", row[1]), ("Zp", row[2]), ("Yr", row[3]), ("Xr", row[4]), ("Zr", row[5])],
            1: [("Xr", row[6]), ("Zr", row[7])],
            2: [("Zr", row[8]), ("Yp", row[9]), ("Xr", row[10]), ("Yr", row[11])],
            3: [],
        }  # fmt: skip
        world = {}
        for j in range(4):
            T = np.eye(4)
            T[:3, 3] = offsets[j]
            R = np.eye(3)
            for name, v in chans[j]:
                if name[1] == "p":
                    T["XYZ".index(name[0]), 3] = v
                else:
                    R = R @ Rotation.from_euler(name[0].lower(), v, degrees=True).as_matrix()
            L = T.copy()
            L[:3, :3] = R
            world[j] = L if parent[j] < 0 else world[parent[j]] @ L
        out.append([world[j][:3, 3] for j in range(4)])
    return np.array(out)


def test_reader_layout_names_and_rate():
    b = read_bvh(_text(np.zeros((3, 12))))
    assert b.names == ("mixamorig7:Hips", "Left Up Leg", "knee", "chest")
    assert b.parents.tolist() == [-1, 0, 1, 0]
    assert b.channels[2] == ("Zrotation", "Yposition", "Xrotation", "Yrotation")
    assert b.num_frames == 3 and b.fps == pytest.approx(25.0)
    assert np.allclose(b.end_sites[2], [0, -0.4, 0]) and np.isnan(b.end_sites[1, 0])


def test_fk_matches_definition_both_paths():
    """The capture's segment rig posed by the fast batched FK (smplmocap.capture.fk) and by the
    per-frame reference (mocap.forward_kinematics): the joints where the definition puts them,
    each segment ending at its primary child, the joints' world rotations the same."""
    from smplmocap.capture.fk import forward_kinematics as fast_fk

    vals = _rows(np.random.default_rng(0), 3)
    b = read_bvh(_text(vals))
    ref = reference_positions(vals)
    cap = b.to_capture(1.0)
    rows = b.joint_rows()
    assert [cap.rig.names[r] for r in rows] == list(b.names)
    glob, starts, ends = forward_kinematics(cap)
    assert np.abs(starts[:, rows] - ref).max() < 1e-9
    fk = fast_fk(cap)
    assert np.abs(fk.starts[:, rows] - ref).max() < 1e-9
    assert np.abs(fk.glob_rotmats - glob).max() < 1e-12 and np.abs(fk.positions - ends).max() < 1e-12
    # a segment ends at its primary child (the knee moved by its Yposition channel: at its End Site)
    chest_end = ref[:, 3] + glob[:, rows[3]] @ np.array([0, 0.2, 0])
    assert np.abs(fk.positions[:, cap.rig.index("chest")] - chest_end).max() < 1e-9
    knee_end = ref[:, 2] + glob[:, rows[2]] @ np.array([0, -0.4, 0])
    assert np.abs(fk.positions[:, cap.rig.index("knee")] - knee_end).max() < 1e-9
    assert not cap.joint_axes and cap.rig.chained


@pytest.mark.parametrize(
    "mutate, line, match",
    [
        (lambda r: r[:1] + [r[1].rsplit(" ", 1)[0]] + r[2:], 33, "has 11 values"),
        (lambda r: r[:1] + [r[1] + " 1"] + r[2:], 33, "has 13 values"),
        (lambda r: r[:2] + [r[2].rsplit(" ", 3)[0]], 34, "short frame has 9 values"),
        (lambda r: r[:2], 33, "only 2 frame lines"),
        (lambda r: r + [r[0]], 35, "extra line"),
        (lambda r: [r[0].replace(r[0].split()[4], "nan", 1)] + r[1:], 32, "non-finite"),
        (lambda r: [r[0].replace(r[0].split()[4], "1.2.3", 1)] + r[1:], 32, "non-numeric"),
    ],
)  # fmt: skip
def test_frame_errors_name_file_and_line(tmp_path, mutate, line, match):
    rows = [" ".join(f"{v:.6e}" for v in row) for row in _rows(np.random.default_rng(1), 3)]
    p = tmp_path / "bad.bvh"
    p.write_text(TEXT + "\n".join(mutate(rows)) + "\n", newline="")
    with pytest.raises(BVHParseError, match=match) as ei:
        read_bvh(p)
    assert str(ei.value).startswith(f"{p}:{line}:"), str(ei.value)


def test_hierarchy_errors(tmp_path):
    p = tmp_path / "bad.bvh"
    p.write_text(_text(np.zeros((3, 12))).replace("OFFSET 0.1 -0.05 0", "OFFSET 0.1 inf 0"))
    with pytest.raises(BVHParseError, match="non-finite") as ei:
        read_bvh(p)
    assert str(ei.value).startswith(f"{p}:8:")
    p.write_text(_text(np.zeros((3, 12))).replace("Frame Time: 0.04", "Frame Time: 0"))
    with pytest.raises(BVHParseError, match="Frame Time"):
        read_bvh(p)


def test_writer_round_trip_and_export_reads_back(tmp_path):
    """The package's BVH of an SMPL motion reads back (values to 1e-6, CRLF too) and retargets
    to the same motion: SMPL's own joints drive SMPL."""
    from test_export_support import real_motion

    from smplmocap.export import bvh_text
    from smplmocap.imitator import Imitator
    from smplmocap.pipeline import choose_joint_map, read_motion

    motion, model = real_motion(max_frames=60)
    text = bvh_text(motion, model, frames="0:60")
    b = read_bvh(text)
    # values as written (6 decimals) read back exactly
    again = read_bvh(text.replace("\n", "\r\n"))
    assert np.abs(again.values - b.values).max() < 1e-6
    p = tmp_path / "x.bvh"
    p.write_text(text)
    read = read_motion(p, None, scale=1.0)
    imitator = Imitator(read.skeleton, model, joint_map=choose_joint_map(read.skeleton),
                        hinge_frame="world")  # fmt: skip
    back = imitator.retarget(read, betas=motion.betas)
    ref = Rotation.from_rotvec(np.asarray(motion.pose[:60], float).reshape(-1, 3))
    got = Rotation.from_rotvec(np.asarray(back.pose, float).reshape(-1, 3))
    err = np.degrees((ref.inv() * got).magnitude()).reshape(60, 24)
    assert err.max() < 0.01, err.max(axis=0)
    assert np.abs(back.trans - motion.trans[:60]).max() < 1e-4


# ---------------------------------------------------------------------------------- joint maps


def test_cmu_asf_gets_todays_cmu_map():
    from smplmocap.asf_amc import read_asf
    from smplmocap.capture.joint_map import auto_joint_map
    from smplmocap.imitator import CMU_JOINT_MAP
    from smplmocap.samples import sample_asf

    assert auto_joint_map(read_asf(sample_asf())).joint_map == CMU_JOINT_MAP


def _humanoid_bvh(names: dict[str, str], prefix: str = "") -> str:
    """A T-pose humanoid (Y-up, facing +z) with the given names for the canonical joints."""
    tree = [
        ("hips", None, (0, 1.0, 0)),
        ("spine", "hips", (0, 0.1, 0)), ("chest", "spine", (0, 0.15, 0)),
        ("neck", "chest", (0, 0.25, 0)), ("head", "neck", (0, 0.1, 0)),
        ("lcollar", "chest", (0.03, 0.2, 0)), ("lshoulder", "lcollar", (0.14, 0, 0)),
        ("lelbow", "lshoulder", (0.28, 0, 0)), ("lwrist", "lelbow", (0.25, 0, 0)),
        ("rcollar", "chest", (-0.03, 0.2, 0)), ("rshoulder", "rcollar", (-0.14, 0, 0)),
        ("relbow", "rshoulder", (-0.28, 0, 0)), ("rwrist", "relbow", (-0.25, 0, 0)),
        ("lhip", "hips", (0.09, -0.05, 0)), ("lknee", "lhip", (0, -0.42, 0)),
        ("lankle", "lknee", (0, -0.42, 0)), ("ltoe", "lankle", (0, -0.06, 0.12)),
        ("rhip", "hips", (-0.09, -0.05, 0)), ("rknee", "rhip", (0, -0.42, 0)),
        ("rankle", "rknee", (0, -0.42, 0)), ("rtoe", "rankle", (0, -0.06, 0.12)),
    ]  # fmt: skip
    kids: dict[str | None, list] = {}
    for n, p, o in tree:
        kids.setdefault(p, []).append((n, o))
    lines = ["HIERARCHY"]

    def emit(n, o, depth):
        ind = "  " * depth
        kw = "ROOT" if depth == 0 else "JOINT"
        lines.append(f"{ind}{kw} {prefix}{names.get(n, n)}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {o[0]} {o[1]} {o[2]}")
        ch = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if depth == 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{ind}  CHANNELS {ch}")
        if n not in kids:
            lines.extend(
                [f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 0.05 0", f"{ind}  }}"]
            )
        for c, co in kids.get(n, []):
            emit(c, co, depth + 1)
        lines.append(f"{ind}}}")

    emit("hips", (0, 1.0, 0), 0)
    nch = 6 + 3 * (len(tree) - 1)
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.0333333"]
    lines += [" ".join(["0"] * nch)] * 2
    return "\n".join(lines) + "\n"


MIXAMO = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head",
    "lcollar": "LeftShoulder", "lshoulder": "LeftArm", "lelbow": "LeftForeArm", "lwrist": "LeftHand",
    "rcollar": "RightShoulder", "rshoulder": "RightArm", "relbow": "RightForeArm", "rwrist": "RightHand",
    "lhip": "LeftUpLeg", "lknee": "LeftLeg", "lankle": "LeftFoot", "ltoe": "LeftToeBase",
    "rhip": "RightUpLeg", "rknee": "RightLeg", "rankle": "RightFoot", "rtoe": "RightToeBase",
}  # fmt: skip
DAZ = {
    "hips": "hip", "spine": "abdomen", "chest": "chest", "neck": "neck", "head": "head",
    "lcollar": "lCollar", "lshoulder": "lShldr", "lelbow": "lForeArm", "lwrist": "lHand",
    "rcollar": "rCollar", "rshoulder": "rShldr", "relbow": "rForeArm", "rwrist": "rHand",
    "lhip": "lThigh", "lknee": "lShin", "lankle": "lFoot", "ltoe": "lToe",
    "rhip": "rThigh", "rknee": "rShin", "rankle": "rFoot", "rtoe": "rToe",
}  # fmt: skip
XSENS = {
    "hips": "Hips", "spine": "Chest", "chest": "Chest2", "neck": "Neck", "head": "Head",
    "lcollar": "LeftCollar", "lshoulder": "LeftShoulder", "lelbow": "LeftElbow", "lwrist": "LeftWrist",
    "rcollar": "RightCollar", "rshoulder": "RightShoulder", "relbow": "RightElbow", "rwrist": "RightWrist",
    "lhip": "LeftHip", "lknee": "LeftKnee", "lankle": "LeftAnkle", "ltoe": "LeftToe",
    "rhip": "RightHip", "rknee": "RightKnee", "rankle": "RightAnkle", "rtoe": "RightToe",
}  # fmt: skip
#: what each canonical joint of _humanoid_bvh should drive
EXPECTED = {
    "pelvis": "hips", "spine1": "spine", "spine3": "chest", "neck": "neck", "head": "head",
    "left_collar": "lcollar", "left_shoulder": "lshoulder", "left_elbow": "lelbow", "left_wrist": "lwrist",
    "right_collar": "rcollar", "right_shoulder": "rshoulder", "right_elbow": "relbow", "right_wrist": "rwrist",
    "left_hip": "lhip", "left_knee": "lknee", "left_ankle": "lankle", "left_foot": "ltoe",
    "right_hip": "rhip", "right_knee": "rknee", "right_ankle": "rankle", "right_foot": "rtoe",
}  # fmt: skip


@pytest.mark.parametrize(
    "names, prefix",
    [
        (MIXAMO, "mixamorig:"),
        (MIXAMO, "mixamorig7:"),
        (MIXAMO, "Character1_"),
        (DAZ, ""),
        (XSENS, ""),
    ],
)
def test_auto_map_naming_schemes(names, prefix):
    from smplmocap.capture.joint_map import auto_joint_map

    skel = read_bvh(_humanoid_bvh(names, prefix)).to_capture(1.0).rig
    got = auto_joint_map(skel).joint_map
    for smpl, canon in EXPECTED.items():
        assert got[smpl] == prefix + names[canon], smpl


def test_sideless_names_by_topology_and_side_of_body():
    from smplmocap.capture.joint_map import auto_joint_map

    plain = {k: f"bone{i}" for i, k in enumerate(MIXAMO)} | {"head": "Head"}
    skel = read_bvh(_humanoid_bvh(plain)).to_capture(1.0).rig
    m = auto_joint_map(skel)
    for smpl, canon in EXPECTED.items():
        assert m.joint_map[smpl] == plain[canon], smpl
    assert m.how["left_knee"] == "topology" and m.confidence["left_knee"] < 1.0


def test_overrides():
    from smplmocap.capture.joint_map import auto_joint_map

    skel = read_bvh(_humanoid_bvh(MIXAMO)).to_capture(1.0).rig
    m = auto_joint_map(skel, {"left_foot": None, "neck": "Spine1"})
    assert "left_foot" not in m.joint_map and m.how["neck"] == "override"


def _quadruped_bvh() -> str:
    """A four-legged body with Mixamo names: the spine runs forward (+z), the arms become front
    legs pointing down."""
    text = _humanoid_bvh(MIXAMO)
    for a, b in (("OFFSET 0 0.1 0", "OFFSET 0 0 0.1"), ("OFFSET 0 0.15 0", "OFFSET 0 0 0.3"),
                 ("OFFSET 0 0.25 0", "OFFSET 0 0 0.25"), ("OFFSET 0.14 0 0", "OFFSET 0 -0.3 0"),
                 ("OFFSET -0.14 0 0", "OFFSET 0 -0.3 0")):  # fmt: skip
        text = text.replace(a, b)
    return text


def test_quadruped_is_refused_naming_the_joints():
    from smplmocap.capture.joint_map import auto_joint_map

    skel = read_bvh(_quadruped_bvh()).to_capture(1.0).rig
    with pytest.raises(RetargetError, match="not a humanoid.*left_hip"):
        auto_joint_map(skel)


# ---------------------------------------------------------------------------------- real files

REAL = [
    "cmu_cgspeed_example.bvh",
    "cmu_jumping_jacks.bvh",
    "mixamo_test_freebvh.bvh",
    "motionbuilder_walk.bvh",
    "mocapbank_test.bvh",
]


@pytest.mark.parametrize("name", REAL)
def test_real_bvh_converts(shared_data, name):
    from smplmocap.imitator import fidelity, smpl_joints
    from smplmocap.pipeline import load_trial

    path = shared_data / "bvh" / name
    b = read_bvh(path)
    scale, _ = detect_scale(b)
    trial = load_trial(path)
    assert trial.smpl is not None, trial.message
    smpl, model = trial.smpl, trial.model
    rep = fidelity(trial.skeleton, trial.motion, smpl, model)
    assert not rep.any_nan and rep.flips == 0
    assert rep.limb_direction_mean <= 2.0
    joints = smpl_joints(model, smpl.pose, smpl.betas, smpl.trans)  # (F, 24, 3)
    # limb directions against the FK written here from the BVH definition
    ref = _definition_fk(b) * scale  # (F, J, 3)
    jm = smpl.extra["joint_map"]
    prim = b.primary_children()
    errs = []
    for smpl_j, child in (("left_hip", "left_knee"), ("right_hip", "right_knee"),
                          ("left_knee", "left_ankle"), ("right_knee", "right_ankle"),
                          ("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow"),
                          ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist")):  # fmt: skip
        j = b.index(jm[smpl_j])
        cap = ref[:, prim[j]] - ref[:, j]
        ours = joints[:, model_index(child)] - joints[:, model_index(smpl_j)]
        cos = np.sum(cap * ours, -1) / np.linalg.norm(cap, axis=-1) / np.linalg.norm(ours, axis=-1)
        errs.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    assert np.mean(errs) <= 2.0
    # stands up (Y-up), plausible stature, pelvis follows the root
    rest = model.rest_joints(smpl.betas)
    stature = float(
        np.ptp(
            np.asarray(
                model.rest_vertices(smpl.betas) if hasattr(model, "rest_vertices") else rest
            )[:, 1]
        )
    )
    head_up = joints[:, model_index("head"), 1] - joints[:, 0, 1]
    assert np.median(head_up) > 0.3
    assert 1.4 <= stature <= 2.1 or 1.4 <= _capture_stature(ref) <= 2.1
    # knees and elbows hinge the right way: their SMPL rotation is flexion about SMPL's hinge
    pose = np.asarray(smpl.pose, float)
    for joint, axis in (("left_knee", (1, 0, 0)), ("right_knee", (1, 0, 0)),
                        ("left_elbow", (0, -1, 0)), ("right_elbow", (0, 1, 0))):  # fmt: skip
        rv = pose[:, model_index(joint)]
        bent = np.linalg.norm(rv, axis=-1) > np.radians(20)
        if bent.sum() < 5:
            continue
        along = rv[bent] @ np.asarray(axis, float) / np.linalg.norm(rv[bent], axis=-1)
        assert np.degrees(np.arccos(np.clip(np.median(along), -1, 1))) < 25, (
            joint,
            np.median(along),
        )
    # the pelvis faces where the capture's hips face (within 10 degrees)
    lh, rh = b.index(jm["left_hip"]), b.index(jm["right_hip"])
    up = np.array([0.0, 1.0, 0.0])
    cap_face = np.cross(ref[:, lh] - ref[:, rh], up)
    ours_face = np.cross(
        joints[:, model_index("left_hip")] - joints[:, model_index("right_hip")], up
    )
    cos = (
        np.sum(cap_face * ours_face, -1)
        / np.linalg.norm(cap_face, axis=-1)
        / np.linalg.norm(ours_face, axis=-1)
    )
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() < 10
    root = ref[:, 0]
    pelvis = joints[:, 0]
    dist = np.linalg.norm(pelvis - root, axis=-1)
    assert dist.max() < 0.25 and np.ptp(dist) < 0.1


def _capture_stature(pos: np.ndarray) -> float:
    return float(np.ptp(pos[0, :, 1]))


def model_index(name: str) -> int:
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    return list(SMPL_JOINT_NAMES).index(name)


def _definition_fk(b) -> np.ndarray:
    """(F, J, 3) joint positions by the BVH definition, frame by frame, file units (a position
    channel replaces the OFFSET's component, as Blender, bvhio and MotionBuilder read it)."""
    F, J = b.num_frames, len(b.names)
    out = np.zeros((F, J, 3))
    col = 0
    cols = []
    for ch in b.channels:
        cols.append(list(range(col, col + len(ch))))
        col += len(ch)
    R = np.zeros((F, J, 3, 3))
    for j in range(J):
        t = np.tile(b.offsets[j], (F, 1))
        rot = np.tile(np.eye(3), (F, 1, 1))
        for c, k in zip(b.channels[j], cols[j]):
            if c.endswith("position"):
                t[:, "XYZ".index(c[0])] = b.values[:, k]
            else:
                rot = (
                    rot
                    @ Rotation.from_euler(
                        c[0].lower(), b.values[:, k, None], degrees=True
                    ).as_matrix()
                )
        p = b.parents[j]
        if p < 0:
            R[:, j], out[:, j] = rot, t
        else:
            R[:, j] = R[:, p] @ rot
            out[:, j] = out[:, p] + np.einsum("fij,fj->fi", R[:, p], t)
    return out


# ---------------------------------------------------------------------------------- test pair


def _asf_named_bvh(asf, amc, path) -> None:
    """Write the trial as BVH with the ASF's bone names, independently of the package's writer:
    a joint per bone at its start, OFFSET = the parent bone's rest vector (metres), the local
    rotation ``W_parent^T W_bone`` as Z X Y Euler angles (BVH's left-to-right order)."""
    from smplmocap.asf_amc import forward_kinematics as acclaim_fk
    from smplmocap.asf_amc import read_amc, read_asf

    sk = read_asf(asf)
    mo = read_amc(amc, sk)
    fk = acclaim_fk(sk, mo)
    seg = np.array([b.direction * b.length * sk.scale for b in sk.bones])
    kids: dict[int, list[int]] = {i: [] for i in range(len(sk.bones))}
    for i, p in enumerate(sk.parents.tolist()):
        if p >= 0:
            kids[p].append(i)
    lines, order = ["HIERARCHY"], []

    def emit(b: int, depth: int) -> None:
        ind = "\t" * depth
        order.append(b)
        o = np.zeros(3) if depth == 0 else seg[sk.parents[b]]
        chans = "6 Xposition Yposition Zposition" if depth == 0 else "3"
        lines.extend([f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {sk.bones[b].name}", ind + "{",
                      f"{ind}\tOFFSET {o[0]:.9f} {o[1]:.9f} {o[2]:.9f}",
                      f"{ind}\tCHANNELS {chans} Zrotation Xrotation Yrotation"])  # fmt: skip
        if not kids[b]:
            e = seg[b]
            lines.extend([ind + "\tEnd Site", ind + "\t{", f"{ind}\t\tOFFSET {e[0]:.9f} {e[1]:.9f} {e[2]:.9f}", ind + "\t}"])  # fmt: skip
        for c in kids[b]:
            emit(c, depth + 1)
        lines.append(ind + "}")

    emit(0, 0)
    W = fk.glob_rotmats
    cols = [fk.positions[:, 0]]
    for b in order:
        p = sk.parents[b]
        L = W[:, b] if p < 0 else np.swapaxes(W[:, p], -1, -2) @ W[:, b]
        cols.append(Rotation.from_matrix(L).as_euler("ZXY", degrees=True))
    vals = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {len(vals)}", f"Frame Time: {1 / 120:.12f}"]
    rows = [" ".join(f"{v:.9f}" for v in r) for r in vals]
    path.write_text("\n".join(lines + rows) + "\n")


def test_cmu_trial_as_asf_writer_bvh_and_independent_bvh_agree(tmp_path):
    """The bundled CMU trial three ways: ASF/AMC, BVH from the package's writer (SMPL names),
    BVH written here with ASF bone names; the three SMPL motions agree to 1 degree per joint."""
    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.cli import main
    from smplmocap.samples import sample_amc, sample_asf

    asf, amc = sample_asf(), sample_amc()
    assert main(["convert", str(asf), str(amc), "-o", str(tmp_path / "asf.npz")]) == 0
    assert main(["export", str(asf), str(amc), "-o", str(tmp_path / "writer.bvh")]) == 0
    _asf_named_bvh(asf, amc, tmp_path / "names.bvh")
    for name in ("writer", "names"):
        bvh = str(tmp_path / f"{name}.bvh")
        assert main(["convert", bvh, "-o", str(tmp_path / f"{name}.npz")]) == 0
    ref = load_npz(tmp_path / "asf.npz")
    r0 = Rotation.from_rotvec(np.asarray(ref.pose, float).reshape(-1, 3))
    for name in ("writer", "names"):
        got = load_npz(tmp_path / f"{name}.npz")
        assert got.num_frames == ref.num_frames and got.fps == pytest.approx(120.0, rel=1e-6)
        r1 = Rotation.from_rotvec(np.asarray(got.pose, float).reshape(-1, 3))
        err = np.degrees((r0.inv() * r1).magnitude()).reshape(ref.num_frames, 24)
        assert err.max() <= 1.0, (name, err.max(axis=0).round(2))
        # each capture stands on its own floor (the plane of its foot contacts): the writer's rig
        # has SMPL's foot joints, a centimetre from CMU's foot bone ends, so its height may differ
        d = np.abs(np.asarray(got.trans) - np.asarray(ref.trans))
        assert d[:, [0, 2]].max() < 0.01 and d[:, 1].max() < 0.02, (name, d.max(axis=0))


def _variant_pose(path, tmp_path, name, world=None, rest_seed=None):
    """SMPL pose (F, 24, 3, 3) relative rotations of a variant of the BVH at ``path``:
    world turned by ``world``; with ``rest_seed``, a T-pose frame 0 prepended and every joint's
    rest frame turned at random (a rest that is no T-pose; frame 0 reaches it)."""
    from smplmocap.pipeline import load_trial

    b = read_bvh(path)
    if rest_seed is not None:
        t_pose = np.zeros((1, b.values.shape[1]))
        t_pose[0, :3] = b.values[0, :3]  # root position channels come first
        b = type(b)(b.names, b.parents, b.offsets, b.end_sites, b.channels,
                    np.concatenate([t_pose, b.values]), b.frame_time, b.path)  # fmt: skip
        K = Rotation.random(len(b.names), random_state=rest_seed).as_matrix()
        b = b.rebased(np.eye(3) if world is None else world, K)
    elif world is not None:
        b = b.rebased(world)
    p = tmp_path / f"{name}.bvh"
    p.write_text(b.text(9))
    trial = load_trial(p)
    assert trial.smpl is not None, trial.message
    pose = Rotation.from_rotvec(np.asarray(trial.smpl.pose, float).reshape(-1, 3))
    return pose.as_matrix().reshape(-1, 24, 3, 3), trial.motion.orientation


@pytest.mark.parametrize(
    "world, up",
    [
        (Rotation.from_euler("x", 90, degrees=True).as_matrix(), "+z"),  # Z-up, facing -y
        (Rotation.from_euler("x", -90, degrees=True).as_matrix(), "-z"),
        (Rotation.from_euler("y", 180, degrees=True).as_matrix(), "+y"),  # facing -z
        (Rotation.from_euler("zy", [90, 90], degrees=True).as_matrix(), "+z"),
    ],
)
def test_up_axis_and_facing_are_detected(tmp_path, world, up):
    """The bundled trial as BVH, turned: the same SMPL body motion (joint rotations exactly,
    pelvis up to the turn), the up axis named."""
    from smplmocap.samples import sample_amc, sample_asf

    src = tmp_path / "names.bvh"
    _asf_named_bvh(sample_asf(), sample_amc(), src)
    ref, o_ref = _variant_pose(src, tmp_path, "ref")
    got, o = _variant_pose(src, tmp_path, "turned", world=world)
    assert o_ref.up == "+y" and o.up == up, o
    rel = np.swapaxes(ref[:, 1:], -1, -2) @ got[:, 1:]
    err = np.degrees(
        np.linalg.norm(Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec(), axis=-1)
    )
    # exactly, the hands too: a bone without a hinge takes the smallest turn onto its capture
    # bone, not a world axis chosen by CMU's 1e-11 and 1e-26 components (0.6 degrees once)
    assert err.max() < 0.01, err.max()
    # the pelvis turns once by a constant: the world's turn, made upright, and nothing more (the
    # world is kept; the rest's facing is aligned per joint, not by turning the world back)
    pel = got[:, 0] @ np.swapaxes(ref[:, 0], -1, -2)
    assert np.abs(pel - pel[0]).max() < 1e-4
    up_in_file = world @ np.array([0.0, 1.0, 0.0])
    upright = Rotation.align_vectors([[0.0, 1.0, 0.0]], [up_in_file])[0].as_matrix()
    kept = upright @ world  # what is left of the world's turn once the file is Y-up: a yaw
    assert np.abs(kept @ [0.0, 1.0, 0.0] - [0.0, 1.0, 0.0]).max() < 1e-9
    assert np.abs(pel[0] - kept).max() < 1e-4


def test_rest_that_is_no_t_pose_is_replaced_by_frame_0(tmp_path):
    from smplmocap.samples import sample_amc, sample_asf

    src = tmp_path / "names.bvh"
    _asf_named_bvh(sample_asf(), sample_amc(), src)
    ref, _ = _variant_pose(src, tmp_path, "ref")
    got, o = _variant_pose(src, tmp_path, "odd_rest", rest_seed=3)
    assert o.rest == "frame 0", o
    got = got[1:]  # the T-pose frame added in front
    rel = np.swapaxes(ref, -1, -2) @ got
    err = np.degrees(
        np.linalg.norm(Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec(), axis=-1)
    )
    assert err.reshape(-1, 24).max(axis=0).max() < 1.0, err.reshape(-1, 24).max(axis=0).round(2)


def test_generic_writer_round_trip(tmp_path):
    vals = _rows(np.random.default_rng(2), 3)
    b = read_bvh(_text(vals))
    again = read_bvh(b.text(9))
    assert again.names == b.names and again.channels == b.channels
    assert np.abs(again.values - b.values).max() < 1e-6
    assert np.abs(again.offsets - b.offsets).max() < 1e-9


def test_fidelity_reports_limb_twist():
    """The CMU arm frames are turned 30 degrees about the bone: aligning the arms by SMPL's
    world hinge instead of the ASF bone axes shows as arm twist, the default as none. The
    twist is measured against the limbs' bending planes from the capture's positions only."""
    from smplmocap.asf_amc import read_amc, read_asf
    from smplmocap.imitator import CMU_JOINT_MAP, Imitator, fidelity
    from smplmocap.pipeline import resolve_model
    from smplmocap.samples import sample_amc, sample_asf

    model = resolve_model(None)
    sk = read_asf(sample_asf())
    mo = read_amc(sample_amc(), sk).crop(0, 60)
    good = fidelity(sk, mo, Imitator(sk, model).retarget(mo), model)
    assert good.limb_twist_max < 0.5
    bad_smpl = Imitator(sk, model, joint_map=CMU_JOINT_MAP, hinge_frame="world").retarget(mo)
    bad = fidelity(sk, mo, bad_smpl, model)
    assert abs(bad.joint("left_elbow").twist_mean - 30.0) < 1.0  # the CMU arm axis turn
    assert bad.joint("left_knee").twist_mean < 0.5  # the leg axes agree with SMPL's


# ---------------------------------------------------------------------------------- other ASF

NATURALMOTION = {
    "lhipjoint": "LeftHip_dum", "lfemur": "LeftHipJoint", "ltibia": "LeftKneeJoint",
    "lfoot": "LeftAnkleJoint", "ltoes": "LeftToeJoint", "rhipjoint": "RightHip_dum",
    "rfemur": "RightHipJoint", "rtibia": "RightKneeJoint", "rfoot": "RightAnkleJoint",
    "rtoes": "RightToeJoint", "lowerback": "Spine1Joint", "upperback": "Spine2Joint",
    "thorax": "Spine3Joint", "lowerneck": "NeckJoint", "upperneck": "Neck1Joint",
    "head": "HeadJoint", "lclavicle": "LeftCollarJoint", "lhumerus": "LeftShoulderJoint",
    "lradius": "LeftElbowJoint", "lwrist": "LeftWrist_dum", "lhand": "LeftWristJoint",
    "lfingers": "LeftFingersJoint", "lthumb": "LeftThumbJoint", "rclavicle": "RightCollarJoint",
    "rhumerus": "RightShoulderJoint", "rradius": "RightElbowJoint", "rwrist": "RightWrist_dum",
    "rhand": "RightWristJoint", "rfingers": "RightFingersJoint", "rthumb": "RightThumbJoint",
}  # fmt: skip


def test_naturalmotion_style_asf_in_metres_maps_and_matches_cmu(tmp_path):
    """The bundled CMU trial renamed NaturalMotion-style (``LeftHipJoint``, ``_dum`` helpers) and
    written in metres under ``length 0.01``: units detected, bones mapped, the same SMPL motion."""
    import re

    from smplmocap.asf_amc import read_amc, read_asf
    from smplmocap.pipeline import load_trial
    from smplmocap.samples import sample_amc, sample_asf

    m_per_unit = 0.0254 / 0.45
    asf_lines = []
    for line in sample_asf().read_text().splitlines():
        words = line.split()
        if words[:1] == ["length"] and "0.45" in words:
            line = "  length 0.01"
        elif words[:1] == ["length"] or words[:1] == ["position"]:
            line = f"  {words[0]} " + " ".join(f"{float(v) * m_per_unit:.9g}" for v in words[1:4])
        elif words[:1] == ["name"]:
            line = f"  name {NATURALMOTION.get(words[1], words[1])}"
        asf_lines.append(line)
    text = "\n".join(asf_lines) + "\n"
    for old, new in NATURALMOTION.items():  # the hierarchy section names bones too
        text = re.sub(rf"(?m)(?<=[ \t]){old}(?=[ \t]|$)", new, text)
    asf = tmp_path / "nm.asf"
    asf.write_text(text)
    amc_lines = []
    for line in sample_amc().read_text().splitlines():
        words = line.split()
        if words[:1] == ["root"]:
            vals = [float(v) * m_per_unit for v in words[1:4]] + [float(v) for v in words[4:]]
            line = "root " + " ".join(f"{v:.9g}" for v in vals)
        elif words and words[0] in NATURALMOTION:
            line = " ".join([NATURALMOTION[words[0]]] + words[1:])
        amc_lines.append(line)
    amc = tmp_path / "nm.amc"
    amc.write_text("\n".join(amc_lines) + "\n")

    trial = load_trial(asf, amc)
    assert trial.smpl is not None, trial.message
    assert trial.skeleton.scale == 1.0  # not 0.0254 / 0.01
    jm = trial.smpl.extra["joint_map"]
    assert jm["left_hip"] == "LeftHipJoint" and jm["left_wrist"] == "LeftWristJoint"
    assert jm["spine3"] == "Spine3Joint" and jm["head"] == "HeadJoint"
    assert "LeftHip_dum" not in jm.values() and "LeftWrist_dum" not in jm.values()
    ref = load_trial(sample_asf(), sample_amc()).smpl
    r0 = Rotation.from_rotvec(np.asarray(ref.pose, float).reshape(-1, 3))
    r1 = Rotation.from_rotvec(np.asarray(trial.smpl.pose, float).reshape(-1, 3))
    err = np.degrees((r0.inv() * r1).magnitude()).reshape(-1, 24)
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    limbs = [
        list(SMPL_JOINT_NAMES).index(n)
        for n in ("left_knee", "right_knee", "left_elbow", "right_elbow")
    ]
    assert err[:, limbs].max() < 1e-3
    assert err.max() < 0.01, err.max(axis=0).round(3)  # a renamed, rescaled CMU skeleton
    assert read_asf(asf).scale != 1.0 and read_amc(amc, read_asf(asf)).num_frames == ref.num_frames


# ---------------------------------------------------------------------------------- command line


def test_cli_info_convert_batch_and_joint_map_file(tmp_path, capsys):
    import json

    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.cli import main
    from smplmocap.samples import sample_amc, sample_asf

    src = tmp_path / "in" / "walk.bvh"
    src.parent.mkdir()
    _asf_named_bvh(sample_asf(), sample_amc(), src)
    (tmp_path / "in" / "mixamo.bvh").write_text(_humanoid_bvh(MIXAMO, "mixamorig:"))
    assert main(["info", str(src), "--joint-map"]) == 0
    out = capsys.readouterr().out
    assert "orientation   up +y (detected)" in out and "units         m:" in out
    assert "left_hip        lfemur" in out and "confidence" in out
    assert main(["info", str(src), "--json", "--joint-map"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "bvh" and info["frames"] == 517 and info["fps"] == pytest.approx(120)
    assert info["joint_map"]["left_knee"]["bone"] == "ltibia"
    override = tmp_path / "map.json"
    override.write_text(json.dumps({"left_foot": None}))
    assert (
        main(["convert", str(src), "-o", str(tmp_path / "one.npz"), "--joint-map", str(override)])
        == 0
    )
    assert not np.any(load_npz(tmp_path / "one.npz").pose[:, 10])  # left_foot left unmapped
    assert (
        main(
            [
                "convert",
                "--batch",
                str(tmp_path / "in"),
                "-o",
                str(tmp_path / "out"),
                "--no-progress",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["mixamo.npz", "walk.npz"]
    assert load_npz(tmp_path / "out" / "mixamo.npz").fps == pytest.approx(30.0, rel=1e-5)
    assert np.any(load_npz(tmp_path / "out" / "walk.npz").pose[:, 10])  # mapped by default
    capsys.readouterr()


def test_cli_refuses_a_quadruped_in_one_line(tmp_path, capsys):
    from smplmocap.cli import main

    p = tmp_path / "dog.bvh"
    p.write_text(_quadruped_bvh())
    assert main(["convert", str(p), "-o", str(tmp_path / "dog.npz")]) == 1
    err = capsys.readouterr().err
    assert "not a humanoid" in err and "left_hip" in err and "Traceback" not in err
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1
    assert not (tmp_path / "dog.npz").exists()


def test_rest_that_is_no_body_uses_a_standing_frame(tmp_path):
    """Every joint's rest frame turned at random (the rest is no body at all) and no T-pose
    frame: frame 0, a walking pose, becomes the rest. Limbs keep their directions and hinge the
    right way, the pelvis faces where the hips face, nothing flips."""
    from smplmocap.imitator import fidelity, smpl_joints
    from smplmocap.pipeline import load_trial
    from smplmocap.samples import sample_amc, sample_asf

    src = tmp_path / "names.bvh"
    _asf_named_bvh(sample_asf(), sample_amc(), src)
    b = read_bvh(src)
    odd = b.rebased(np.eye(3), Rotation.random(len(b.names), random_state=5).as_matrix())
    p = tmp_path / "odd.bvh"
    p.write_text(odd.text(9))
    trial = load_trial(p)
    o = trial.motion.orientation
    assert o.rest == "frame 0" and not o.t_pose, o
    smpl, model = trial.smpl, trial.model
    rep = fidelity(trial.skeleton, trial.motion, smpl, model)
    assert rep.limb_direction_mean < 0.1 and rep.flips == 0 and not rep.any_nan
    joints = smpl_joints(model, smpl.pose, smpl.betas, smpl.trans)
    ref = _definition_fk(odd)  # file frame: world turned by the small yaw only
    yaw = Rotation.from_euler("y", -o.yaw_deg, degrees=True).as_matrix()
    ref = ref @ yaw.T
    lh, rh = b.index("lfemur"), b.index("rfemur")
    up = np.array([0.0, 1.0, 0.0])
    cap = np.cross(ref[:, lh] - ref[:, rh], up)
    ours = np.cross(joints[:, model_index("left_hip")] - joints[:, model_index("right_hip")], up)
    cos = np.sum(cap * ours, -1) / np.linalg.norm(cap, axis=-1) / np.linalg.norm(ours, axis=-1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() < 10
    pose = np.asarray(smpl.pose, float)
    for joint, axis in (("left_knee", (1, 0, 0)), ("right_knee", (1, 0, 0))):
        rv = pose[:, model_index(joint)]
        bent = np.linalg.norm(rv, axis=-1) > np.radians(20)
        along = rv[bent] @ np.asarray(axis, float) / np.linalg.norm(rv[bent], axis=-1)
        assert bent.sum() > 20 and np.median(along) > 0.9, (joint, np.median(along))
