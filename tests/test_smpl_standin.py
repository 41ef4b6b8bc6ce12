"""The bundled stand-in body: a closed humanoid in the SMPL layout that bends cleanly."""

from __future__ import annotations

import numpy as np
import pytest

from smplmocap.body import standin
from smplmocap.samples import standin_body_path
from smplmocap.smpl_model import SMPL_JOINT_NAMES, SMPL_PARENTS, SMPLModel

J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}

# SMPL's neutral rest joints (metres), as published with the model: used only to check that the
# stand-in's skeleton is close to SMPL's (within a few centimetres), not copied from a file.
SMPL_NEUTRAL_APPROX = {
    "pelvis": (0.0, -0.22, 0.03), "left_hip": (0.07, -0.31, 0.02), "left_knee": (0.10, -0.69, 0.02),
    "left_ankle": (0.09, -1.09, -0.03), "neck": (0.0, 0.29, -0.01), "head": (0.0, 0.35, 0.04),
    "left_shoulder": (0.17, 0.23, -0.02), "left_elbow": (0.43, 0.21, -0.04),
    "left_wrist": (0.68, 0.22, -0.04),
}  # fmt: skip


@pytest.fixture(scope="module")
def body() -> SMPLModel:
    return SMPLModel.load(dtype=np.float64)


def edges_of(faces):
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def test_bundled_file_is_small_and_loads_by_default(body):
    p = standin_body_path()
    assert p.is_file() and p.stat().st_size < 4e6
    assert body.is_standin and body.name == "stand-in body (not SMPL)"
    assert body.path == str(p)
    assert 3000 <= body.num_vertices <= 12000
    assert body.shapedirs.shape[2] == 10 and not body.posedirs.any()
    np.testing.assert_array_equal(body.parents, SMPL_PARENTS)


def test_surface_is_closed_oriented_and_one_piece(body):
    f = body.faces
    e = edges_of(f)
    # every directed edge exactly once and its reverse exactly once: closed and consistently wound
    key = e[:, 0].astype(np.int64) * body.num_vertices + e[:, 1]
    rkey = e[:, 1].astype(np.int64) * body.num_vertices + e[:, 0]
    assert np.unique(key).size == key.size
    assert np.array_equal(np.sort(key), np.sort(rkey))
    # outward normals: positive enclosed volume (divergence theorem)
    v = body.v_template
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0
    assert 0.05 < vol < 0.09  # m^3, a person of about 60-90 kg
    # one connected component (union-find over edges)
    parent = np.arange(body.num_vertices)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in e:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    roots = {find(i) for i in range(body.num_vertices)}
    assert len(roots) == 1
    # Euler characteristic 2: a sphere-like closed surface, no handles
    n_edges = key.size // 2
    assert body.num_vertices - n_edges + f.shape[0] == 2


def test_proportions_match_smpl_rest_pose(body):
    v = body.v_template
    height = v[:, 1].max() - v[:, 1].min()
    assert 1.6 < height < 1.8
    span = v[:, 0].max() - v[:, 0].min()
    assert 1.55 < span < 1.85  # T-pose arm span, fingertip to fingertip
    joints = body.rest_joints()
    for name, want in SMPL_NEUTRAL_APPROX.items():
        assert np.linalg.norm(joints[J[name]] - want) < 0.03, name
        mirror = name.replace("left_", "right_")
        if mirror != name:
            np.testing.assert_allclose(joints[J[mirror]] * [-1, 1, 1], joints[J[name]], atol=1e-6)
    # facing +Z: the nose and toes are the most forward points of head and feet
    head = v[v[:, 1] > 0.38]
    assert abs(head[np.argmax(head[:, 2]), 0]) < 0.02
    feet = v[v[:, 1] < -1.1]
    assert feet[:, 2].max() > 0.13 and feet[:, 2].min() > -0.13
    # the regressor reproduces the designed joints
    np.testing.assert_allclose(joints, standin.standin_joints(), atol=1e-6)


def test_weights_and_regressor_are_well_formed(body):
    w = body.weights
    assert np.all(w >= 0) and np.all((w > 0).sum(1) <= 4)
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-9)
    jr = body.J_regressor
    np.testing.assert_allclose(jr.sum(1), 1.0, atol=1e-9)
    assert np.all((jr != 0).sum(1) >= 8)
    # each joint's ring sits near the joint
    joints = body.rest_joints()
    for k in range(24):
        ids = np.flatnonzero(jr[k])
        assert np.linalg.norm(body.v_template[ids] - joints[k], axis=1).max() < 0.25, SMPL_JOINT_NAMES[k]


def _edge_stretch(body, pose):
    e = np.unique(np.sort(edges_of(body.faces), axis=1), axis=0)
    v0 = body.v_template
    v1 = body.forward(pose).vertices[0]
    l0 = np.linalg.norm(v0[e[:, 0]] - v0[e[:, 1]], axis=1)
    l1 = np.linalg.norm(v1[e[:, 0]] - v1[e[:, 1]], axis=1)
    return l1 / l0


# Limits on the longest edge after the bend: the stand-in's smooth weights stay below them, while
# the same body with hard (argmax) weights exceeds every one (measured: knee 7.9, elbow 5.2,
# shoulder 6.8, hip 44, spine2 5.4, neck 10, wrist 2.8, ankle 3.3).
@pytest.mark.parametrize(
    "joint, rotvec, max_stretch",
    [
        ("left_knee", (1.7, 0, 0), 3.0),  # 100 degrees, shin backwards
        ("right_knee", (1.7, 0, 0), 3.0),
        ("left_elbow", (0, -1.7, 0), 3.0),  # forearm forwards
        ("right_elbow", (0, 1.7, 0), 3.0),
        ("left_shoulder", (0, 0, -1.2), 3.5),  # arm down
        ("right_shoulder", (0, 0, 1.2), 3.5),
        ("left_hip", (-1.4, 0, 0), 4.5),  # thigh forwards 80 degrees
        ("spine2", (0.5, 0, 0), 3.0),
        ("neck", (0, 0.8, 0), 3.0),
        ("left_wrist", (0, 0, 0.9), 2.4),
        ("left_ankle", (0.6, 0, 0), 2.6),
    ],
)
def test_bends_cleanly(body, joint, rotvec, max_stretch):
    pose = np.zeros((24, 3))
    pose[J[joint]] = rotvec
    s = _edge_stretch(body, pose)
    # no triangle edge torn apart or collapsed to nothing: the weights fall off smoothly
    assert s.max() < max_stretch and s.min() > 0.1, (s.min(), s.max())
    assert np.percentile(s, 0.2) > 0.4
    # the part beyond the joint really moved (the weights follow the right joint)
    out = body.forward(pose).vertices[0]
    moved = np.linalg.norm(out - body.v_template, axis=1)
    below = [J[joint]]
    for k in range(24):
        if SMPL_PARENTS[k] in below:
            below.append(k)
    distal = body.weights[:, below].sum(1) > 0.99
    assert distal.sum() > 20
    assert np.median(moved[distal]) > 0.02
    assert moved[body.weights[:, below].sum(1) == 0].max() < 1e-9  # the rest stays put


def test_arm_down_does_not_drag_the_torso(body):
    pose = np.zeros((24, 3))
    pose[J["left_shoulder"]] = (0, 0, -1.3)
    out = body.forward(pose).vertices[0]
    moved = np.linalg.norm(out - body.v_template, axis=1)
    right_side = body.v_template[:, 0] < -0.05
    assert moved[right_side].max() < 1e-9
    legs = body.v_template[:, 1] < -0.35
    assert moved[legs].max() < 1e-9


def bone_lengths(joints):
    return np.linalg.norm(joints[1:] - joints[SMPL_PARENTS[1:]], axis=1)


def test_shape_directions_change_what_they_say(body):
    names = ["height", "girth", "leg_length", "arm_length", "torso_length", "shoulder_width",
             "hip_width", "neck_length", "head_size", "foot_length"]  # fmt: skip
    with np.load(standin_body_path()) as z:
        assert list(z["shape_names"]) == names
    j0 = body.rest_joints()
    L0 = bone_lengths(j0)
    v0 = body.v_template

    def delta(i, amount=2.0):
        b = np.zeros(10)
        b[i] = amount
        return body.rest_joints(b), bone_lengths(body.rest_joints(b)) - L0, body.shaped_vertices(b)

    # height: every bone longer by the same factor (a uniform scale)
    _, dl, v = delta(0)
    ratio = (dl + L0) / L0
    assert np.all(ratio > 1.05) and np.ptp(ratio) < 1e-6
    assert np.ptp(v[:, 1]) > np.ptp(v0[:, 1]) + 0.1
    # girth: wider body, skeleton nearly unchanged
    _, dl, v = delta(1)
    waist = np.abs(v0[:, 1] + 0.1) < 0.02
    assert np.ptp(v[waist, 0]) > np.ptp(v0[waist, 0]) + 0.02
    assert np.abs(dl).max() < 0.015
    # segment lengths: the named bones get longer, the rest stay within a few millimetres
    def bone(name):
        return J[name] - 1

    checks = {
        2: (["left_knee", "left_ankle", "right_knee", "right_ankle"], 0.015),
        3: (["left_elbow", "left_wrist", "right_elbow", "right_wrist"], 0.01),
        4: (["spine1", "spine2", "spine3", "neck", "left_collar", "right_collar"], 0.002),
        5: (["left_shoulder", "right_shoulder"], 0.015),
        6: (["left_hip", "right_hip"], 0.008),
        7: (["head"], 0.015),
        9: (["left_foot", "right_foot"], 0.008),
    }
    for i, (bones, min_gain) in checks.items():
        _, dl, _ = delta(i)
        ids = [bone(b) for b in bones]
        assert np.all(dl[ids] > min_gain), (names[i], dl[ids])
        others = np.setdiff1d(np.arange(23), ids)
        assert np.abs(dl[others]).max() < max(0.7 * dl[ids].min(), 0.004), (names[i], dl[others].max())
    # head size: a bigger head, skeleton unchanged
    _, dl, v = delta(8)
    top = v0[:, 1] > 0.35
    assert np.ptp(v[top, 1]) > np.ptp(v0[top, 1]) + 0.01
    assert np.abs(dl).max() < 0.005
    # symmetric: left and right bones change alike
    for i in range(10):
        _, dl, _ = delta(i)
        jl = [J[n] - 1 for n in SMPL_JOINT_NAMES if n.startswith("left_")]
        jr = [J[n.replace("left_", "right_")] - 1 for n in SMPL_JOINT_NAMES if n.startswith("left_")]
        np.testing.assert_allclose(dl[jl], dl[jr], atol=1e-5)


def test_surface_nets_on_a_sphere_is_closed_and_round():
    v, f = standin.surface_nets(lambda p: np.linalg.norm(p, axis=-1) - 0.5, (-1, -1, -1), (1, 1, 1), 0.1)
    r = np.linalg.norm(v, axis=1)
    assert np.abs(r - 0.5).max() < 0.05
    e = edges_of(f)
    key = e[:, 0] * len(v) + e[:, 1]
    assert np.unique(key).size == key.size
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0
    assert abs(vol - 4 / 3 * np.pi * 0.125) < 0.05
    with pytest.raises(ValueError, match="boundary"):
        standin.surface_nets(lambda p: np.linalg.norm(p, axis=-1) - 2.0, (-1, -1, -1), (1, 1, 1), 0.1)


@pytest.mark.slow
def test_generator_reproduces_the_bundled_file(tmp_path):
    out = standin.write_standin(tmp_path / "body.npz")
    with np.load(out) as a, np.load(standin_body_path()) as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            if a[k].dtype.kind == "f":
                np.testing.assert_allclose(a[k], b[k], atol=1e-9, err_msg=k)
            else:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
