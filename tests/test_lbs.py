"""The body-model core (smplmocap.body.lbs) against a slow per-vertex loop written here from the formulas
and against smplx's lbs (PyTorch), on SMPL's tree and on other trees and joint counts; and every
fast path of SMPLModel (both backends, the single-frame path, the stateful layer) against lbs()."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import require_module
from scipy.spatial.transform import Rotation
from test_smpl_model import ref_rodrigues

from smplmocap.body import lbs as L
from smplmocap.smpl_model import SMPL_PARENTS, SMPLModel, StatefulSMPL

RNG = np.random.default_rng(2024)


def random_tree(j: int, rng: np.random.Generator) -> np.ndarray:
    """A random tree of j joints, every parent before its child, mixing long chains and fans."""
    par = [-1]
    for k in range(1, j):
        par.append(k - 1 if rng.random() < 0.5 else int(rng.integers(0, k)))
    return np.array(par)


def random_body(j: int, parents, n: int = 40, nb: int = 6, seed: int = 0) -> dict:
    """Arrays of a random body with j joints: posedirs (N, 3, 9 (j - 1)), weights (N, j), ..."""
    rng = np.random.default_rng(seed)
    w = rng.random((n, j)) * (rng.random((n, j)) < 0.3)
    w[np.arange(n), rng.integers(0, j, n)] += 0.5
    w /= w.sum(1, keepdims=True)
    jr = rng.random((j, n)) + 1e-3
    jr /= jr.sum(1, keepdims=True)
    return {
        "v_template": rng.normal(scale=0.3, size=(n, 3)),
        "shapedirs": rng.normal(scale=0.02, size=(n, 3, nb)),
        "posedirs": rng.normal(scale=0.01, size=(n, 3, 9 * (j - 1))),
        "j_regressor": jr,
        "weights": w,
        "parents": np.asarray(parents),
    }


# ---- the slow reference: per vertex, per joint, straight from the paper's equations ------------


def ref_lbs(body: dict, rotmats: np.ndarray, betas: np.ndarray):
    """One frame: rotmats (J, 3, 3), betas (B,). G_k = prod of [R | offset] down the chain,
    G'_k = G_k G_k(rest)^-1, v' = sum_k w_ik G'_k [v_posed_i; 1]. Returns verts (N, 3), joints (J, 3)."""
    T, S, P = body["v_template"], body["shapedirs"], body["posedirs"]
    JR, W, par = body["j_regressor"], body["weights"], [int(p) for p in body["parents"]]
    n, j = T.shape[0], len(par)
    v_shaped = np.array([T[i] + sum(S[i, :, b] * betas[b] for b in range(len(betas))) for i in range(n)])
    J = np.array([sum(JR[k, i] * v_shaped[i] for i in range(n)) for k in range(j)])

    def rt(rot, t):
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = rot, t
        return m

    G, G_rest = [None] * j, [None] * j
    for k in range(j):  # parents come first
        p = par[k]
        off = J[k] if p < 0 else J[k] - J[p]
        G[k] = rt(rotmats[k], off) if p < 0 else G[p] @ rt(rotmats[k], off)
        G_rest[k] = rt(np.eye(3), off) if p < 0 else G_rest[p] @ rt(np.eye(3), off)
    Gp = [G[k] @ np.linalg.inv(G_rest[k]) for k in range(j)]
    verts = []
    for i in range(n):
        vp = v_shaped[i].copy()
        for k in range(1, j):
            for a in range(3):
                for c in range(3):
                    vp += P[i, :, 9 * (k - 1) + 3 * a + c] * (rotmats[k][a, c] - (a == c))
        acc = sum(W[i, k] * (Gp[k] @ np.append(vp, 1.0)) for k in range(j))
        verts.append(acc[:3])
    return np.array(verts), np.array([G[k][:3, 3] for k in range(j)])


TREES = {"smpl24": SMPL_PARENTS, "smplh52": random_tree(52, RNG), "smplx55": random_tree(55, RNG)}


@pytest.mark.parametrize("tree", TREES)
def test_lbs_matches_the_slow_loop(tree):
    parents = TREES[tree]
    j = len(parents)
    body = random_body(j, parents, seed=j)
    frames = 3
    rotvecs = RNG.normal(scale=0.6, size=(frames, j, 3))
    rotmats = L.batch_rodrigues(rotvecs)
    betas = RNG.normal(size=(frames, 6))
    verts, joints, glob = L.lbs(rotmats, betas, **body)
    assert verts.shape == (frames, 40, 3) and joints.shape == (frames, j, 3) and glob.shape == (frames, j, 4, 4)
    for f in range(frames):
        want_v, want_j = ref_lbs(body, [ref_rodrigues(r) for r in rotvecs[f]], betas[f])
        np.testing.assert_allclose(verts[f], want_v, atol=1e-10)
        np.testing.assert_allclose(joints[f], want_j, atol=1e-10)
    # shared betas give the same as the same betas per frame
    shared = L.lbs(rotmats, betas[1], **body)[0]
    np.testing.assert_allclose(shared[1], verts[1], atol=1e-12)
    assert np.abs(verts - body["v_template"]).max() > 0.05  # the poses did something


@pytest.mark.parametrize("tree", TREES)
def test_lbs_matches_smplx(tree):
    """An independent implementation: smplx.lbs.lbs (PyTorch) on the same arrays, any tree."""
    torch = require_module("torch", "pip install 'smplmocap[bench]'")
    smplx_lbs = require_module("smplx.lbs", "pip install 'smplmocap[bench]'")
    parents = TREES[tree]
    j = len(parents)
    body = random_body(j, parents, n=50, seed=7 + j)
    frames = 4
    rotmats = L.batch_rodrigues(RNG.normal(scale=0.6, size=(frames, j, 3)))
    betas = RNG.normal(size=(frames, 6))
    verts, joints, _ = L.lbs(rotmats, betas, **body)
    t = torch.from_numpy
    n = body["v_template"].shape[0]
    posedirs = body["posedirs"].reshape(n * 3, -1).T.copy()  # smplx's (P, N * 3)
    with torch.no_grad():
        ref_v, ref_j = smplx_lbs.lbs(
            t(betas), t(rotmats.reshape(frames, j, 9)), t(body["v_template"]), t(body["shapedirs"]),
            t(posedirs), t(body["j_regressor"]), torch.tensor(np.array(parents), dtype=torch.long),
            t(body["weights"]), pose2rot=False,
        )  # fmt: skip
    np.testing.assert_allclose(verts, ref_v.numpy(), atol=1e-10)
    np.testing.assert_allclose(joints, ref_j.numpy(), atol=1e-10)


# ---- the steps ---------------------------------------------------------------------------------


def test_batch_rodrigues_matches_scipy_any_shape_and_dtype():
    r = RNG.normal(scale=1.5, size=(5, 7, 3))
    r[0, 0] = 0.0
    r[0, 1] = [1e-9, 0.0, -1e-9]
    r[0, 2] = [0.0, math.pi, 0.0]
    got = L.batch_rodrigues(r)
    assert got.shape == (5, 7, 3, 3) and got.dtype == np.float64
    want = Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(5, 7, 3, 3)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert np.array_equal(got[0, 0], np.eye(3))  # exactly the identity at zero
    assert L.batch_rodrigues(np.zeros(3)).shape == (3, 3)
    assert L.batch_rodrigues(r.astype(np.float32)).dtype == np.float32
    assert L.batch_rodrigues(np.zeros((2, 3), int)).dtype == np.float64


def test_steps_shapes_and_exact_rest_pose():
    j = 52
    parents = TREES["smplh52"]
    body = random_body(j, parents)
    eye = np.broadcast_to(np.eye(3), (2, j, 3, 3)).copy()
    feat = L.pose_feature(eye)
    assert feat.shape == (2, 9 * (j - 1)) and not feat.any()
    rest = L.regress_joints(body["j_regressor"], body["v_template"])
    glob, rel = L.rigid_chain(eye, rest, parents)
    eye34 = np.hstack([np.eye(3), np.zeros((3, 1))])
    assert np.array_equal(rel, np.broadcast_to(eye34, rel.shape))  # G'_k = [I | 0] exactly
    np.testing.assert_allclose(glob[..., :3, 3], np.broadcast_to(rest, (2, j, 3)), atol=1e-12)
    verts = L.skin(body["weights"], rel, body["v_template"])
    assert np.array_equal(verts[1], body["v_template"])
    # pose_feature keeps leading axes; shape_blend works in any vertex layout
    r = L.batch_rodrigues(RNG.normal(size=(3, 4, 5, 3)))
    np.testing.assert_array_equal(L.pose_feature(r)[1, 2], (r[1, 2, 1:] - np.eye(3)).reshape(-1))
    b = RNG.normal(size=(3, 6))
    a = L.shape_blend(body["v_template"], body["shapedirs"], b)  # (3, N, 3)
    vl = L.shape_blend(body["v_template"].T, body["shapedirs"].transpose(1, 0, 2), b)  # (3, 3, N)
    np.testing.assert_allclose(vl.transpose(0, 2, 1), a, atol=1e-14)


# ---- SMPLModel's fast paths against lbs() on the same inputs -----------------------------------


def smpl_body(dtype=np.float64) -> tuple[SMPLModel, dict]:
    body = random_body(24, SMPL_PARENTS, n=80, nb=10, seed=3)
    faces = np.arange(78, dtype=np.int32).reshape(-1, 3)
    model = SMPLModel(v_template=body["v_template"], shapedirs=body["shapedirs"], posedirs=body["posedirs"],
                      J_regressor=body["j_regressor"], weights=body["weights"], parents=SMPL_PARENTS,
                      faces=faces, dtype=dtype)  # fmt: skip
    return model, body


@pytest.fixture(params=["numba", "numpy"])
def backend(request):
    from smplmocap import smpl_model

    assert smpl_model.set_backend(request.param) == request.param
    yield request.param
    smpl_model.set_backend("auto")


@pytest.mark.parametrize("frames", [1, 5, 40, 1100])  # single thread, split skinning, per-core pipelines
@pytest.mark.parametrize("per_frame_betas", [False, True])
def test_forward_matches_lbs(backend, frames, per_frame_betas):
    model, body = smpl_body()
    pose = RNG.normal(scale=0.6, size=(frames, 24, 3))
    betas = RNG.normal(size=(frames, 10) if per_frame_betas else 10)
    trans = RNG.normal(size=(frames, 3))
    want_v, want_j, want_g = L.lbs(L.batch_rodrigues(pose), betas, **body)
    out = model.forward(pose, betas, trans, chunk=64)
    np.testing.assert_allclose(out.vertices, want_v + trans[:, None], atol=1e-10)
    np.testing.assert_allclose(out.joints, want_j + trans[:, None], atol=1e-10)
    np.testing.assert_allclose(out.glob_transforms[..., :3, :3], want_g[..., :3, :3], atol=1e-12)


def test_pose_frame_and_stateful_layer_match_lbs(backend):
    model, body = smpl_body()
    pose = RNG.normal(scale=0.6, size=(24, 3))
    betas = RNG.normal(size=10)
    trans = RNG.normal(size=3)
    rotmats = L.batch_rodrigues(pose)
    want_v, want_j, want_g = (a[0] for a in L.lbs(rotmats[None], betas, **body))
    for p in (pose, pose.reshape(72), rotmats):
        v, j = model.pose_frame(p, betas, trans)
        np.testing.assert_allclose(v, want_v + trans, atol=1e-10)
        np.testing.assert_allclose(j, want_j + trans, atol=1e-10)
    st = StatefulSMPL(model)
    np.testing.assert_allclose(st.set_params(pose=pose, beta=betas, trans=trans), want_v + trans, atol=1e-10)
    np.testing.assert_allclose(st.J, want_j + trans, atol=1e-10)
    G = st.compute_R_G()
    np.testing.assert_allclose(G, want_g, atol=1e-12)
    np.testing.assert_allclose(st.do_skinning(G), want_v + trans, atol=1e-10)


def test_float32_model_close_to_lbs(backend):
    model, body = smpl_body(np.float32)
    pose = RNG.normal(scale=0.6, size=(50, 72))
    betas = RNG.normal(size=10)
    want = L.lbs(L.batch_rodrigues(pose.reshape(50, 24, 3)), betas, **body)[0]
    np.testing.assert_allclose(model.forward(pose, betas).vertices, want, atol=2e-6)
    np.testing.assert_allclose(model.pose_frame(pose[3], betas)[0], want[3], atol=2e-6)
