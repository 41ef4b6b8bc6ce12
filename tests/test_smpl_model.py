"""SMPL forward pass against a slow reference written here from the paper's formulas."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
import transforms3d
from conftest import require_module

from smplmocap.smpl_model import (
    SMPL_JOINT_NAMES,
    SMPL_PARENTS,
    SMPLModel,
    StatefulSMPL,
    batch_rodrigues,
    vertex_normals,
)

RNG = np.random.default_rng(1234)


@pytest.fixture(autouse=True, params=["numba", "numpy"])
def backend(request):
    """Every test here runs on both backends: the optional Numba kernels and NumPy alone."""
    from smplmocap import smpl_model

    assert smpl_model.set_backend(request.param) == request.param
    yield request.param
    smpl_model.set_backend("auto")


def synthetic_model(n: int = 60, num_betas: int = 10, seed: int = 0, dtype=np.float64) -> SMPLModel:
    """A small random model in the SMPL layout (random dense posedirs, <= 4 weights per vertex)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(scale=0.3, size=(n, 3))
    w = np.zeros((n, 24))
    for i in range(n):
        ks = rng.choice(24, size=4, replace=False)
        w[i, ks] = rng.random(4)
    w /= w.sum(1, keepdims=True)
    jr = rng.random((24, n)) * (rng.random((24, n)) < 0.3)
    jr[:, 0] += 1e-3
    jr /= jr.sum(1, keepdims=True)
    faces = np.array([rng.choice(n, 3, replace=False) for _ in range(2 * n)], dtype=np.int32)
    return SMPLModel(
        v_template=v, shapedirs=rng.normal(scale=0.02, size=(n, 3, num_betas)),
        posedirs=rng.normal(scale=0.01, size=(n, 3, 207)), J_regressor=jr, weights=w,
        parents=SMPL_PARENTS, faces=faces, gender="neutral", dtype=dtype,
    )  # fmt: skip


# ---- the slow reference, straight from the formulas (loops over vertices and joints) ---------


def ref_rodrigues(w) -> np.ndarray:
    """exp(omega) = I + sin(t) K + (1 - cos t) K^2 with K the cross matrix of the unit axis."""
    t = math.sqrt(sum(float(c) * float(c) for c in w))
    if t == 0.0:
        return np.eye(3)
    kx, ky, kz = (float(c) / t for c in w)
    K = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(t) * K + (1.0 - math.cos(t)) * (K @ K)


def ref_forward(model: SMPLModel, rotvecs, betas, trans, vertex_ids):
    """Paper eqs.: v_shaped, J from the regressor, pose blend shapes from R - I of joints 1..23,
    G_k = prod over the chain of [R_j | j_j], G'_k = G_k(theta) G_k(theta*)^-1, v' = sum_k w G' v."""
    T = np.asarray(model.v_template, np.float64)
    S = np.asarray(model.shapedirs, np.float64)
    P = np.asarray(model.posedirs, np.float64)
    JR = np.asarray(model.J_regressor, np.float64)
    W = np.asarray(model.weights, np.float64)
    n = T.shape[0]
    v_shaped = T.copy()
    for b in range(S.shape[2]):
        v_shaped += betas[b] * S[:, :, b]
    J = np.zeros((24, 3))
    for k in range(24):
        for i in range(n):
            J[k] += JR[k, i] * v_shaped[i]
    R = [ref_rodrigues(rotvecs[k]) for k in range(24)]

    def rt(rot, t):
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = t
        return m

    parents = [int(p) for p in model.parents]  # any order: parents are composed on demand
    G = [None] * 24
    G_rest = [None] * 24

    def chain(k):
        if G[k] is None:
            p = parents[k]
            off = J[k] if p < 0 else J[k] - J[p]
            local, local_rest = rt(R[k], off), rt(np.eye(3), off)
            if p >= 0:
                chain(p)
            G[k] = local if p < 0 else G[p] @ local
            G_rest[k] = local_rest if p < 0 else G_rest[p] @ local_rest

    for k in range(24):
        chain(k)
    Gp = [G[k] @ np.linalg.inv(G_rest[k]) for k in range(24)]
    out = []
    for i in vertex_ids:
        vp = v_shaped[i].copy()
        for k in range(1, 24):
            for a in range(3):
                for c in range(3):
                    vp += P[i, :, 9 * (k - 1) + 3 * a + c] * (R[k][a, c] - (1.0 if a == c else 0.0))
        acc = np.zeros(4)
        for k in range(24):
            acc += W[i, k] * (Gp[k] @ np.append(vp, 1.0))
        out.append(acc[:3] + trans)
    joints = np.array([G[k][:3, 3] + trans for k in range(24)])
    return np.array(out), joints


def test_rodrigues_matches_transforms3d_and_reference():
    r = RNG.normal(size=(50, 3)) * 1.5
    r[0] = 0.0
    r[1] = [1e-9, 0, 0]
    r[2] = [0, math.pi, 0]
    got = batch_rodrigues(r)
    for i in range(len(r)):
        t = np.linalg.norm(r[i])
        want = np.eye(3) if t == 0 else transforms3d.axangles.axangle2mat(r[i] / t, t)
        np.testing.assert_allclose(got[i], want, atol=1e-12)
        np.testing.assert_allclose(got[i], ref_rodrigues(r[i]), atol=1e-12)
    assert np.array_equal(batch_rodrigues(np.zeros(3)), np.eye(3))
    assert batch_rodrigues(np.zeros((4, 2, 3), np.float32)).dtype == np.float32


@pytest.mark.parametrize("which", ["synthetic", "standin"])
def test_forward_matches_slow_reference(which):
    if which == "synthetic":
        model = synthetic_model(n=60, dtype=np.float64)
        ids = list(range(model.num_vertices))
    else:
        model = SMPLModel.load(dtype=np.float64)
        ids = sorted(RNG.choice(model.num_vertices, 150, replace=False).tolist())
    frames = 3
    pose = RNG.normal(scale=0.6, size=(frames, 24, 3))
    betas = RNG.normal(size=(frames, model.num_betas))
    trans = RNG.normal(size=(frames, 3))
    out = model.forward(pose, betas, trans)
    for f in range(frames):
        want_v, want_j = ref_forward(model, pose[f], betas[f], trans[f], ids)
        np.testing.assert_allclose(out.vertices[f, ids], want_v, atol=1e-6, rtol=0)
        np.testing.assert_allclose(out.joints[f], want_j, atol=1e-6, rtol=0)
        np.testing.assert_allclose(out.glob_transforms[f, :, :3, 3], want_j, atol=1e-6)
    # the posedirs of the synthetic model matter: without them the answer would differ
    if which == "synthetic":
        assert np.abs(model.posedirs).max() > 0


def test_float32_close_to_float64():
    m32, m64 = synthetic_model(dtype=np.float32), synthetic_model(dtype=np.float64)
    pose = RNG.normal(scale=0.5, size=(4, 72))
    betas = RNG.normal(size=10)
    a = m32.forward(pose, betas).vertices
    b = m64.forward(pose, betas).vertices
    assert a.dtype == np.float32 and b.dtype == np.float64
    np.testing.assert_allclose(a, b, atol=2e-6)
    v32, _ = m32.pose_frame(pose[1], betas)
    assert v32.dtype == np.float32
    np.testing.assert_allclose(v32, b[1], atol=2e-6)


def test_zero_pose_zero_betas_gives_template_exactly():
    for model in (SMPLModel.load(), SMPLModel.load(dtype=np.float64), synthetic_model()):
        out = model.forward(np.zeros((2, 72)))
        assert np.array_equal(out.vertices[0], model.v_template)
        assert np.array_equal(out.vertices[1], model.v_template)
        np.testing.assert_allclose(out.joints[0], model.J_regressor @ model.v_template, atol=1e-6)


def test_root_rotation_moves_mesh_rigidly():
    model = SMPLModel.load(dtype=np.float64)
    pose = np.zeros((24, 3))
    pose[0] = [0.3, -1.1, 0.5]
    out = model.forward(pose, trans=[0.1, 0.2, -0.3])
    R = transforms3d.axangles.axangle2mat(pose[0] / np.linalg.norm(pose[0]), np.linalg.norm(pose[0]))
    j0 = (model.J_regressor @ model.v_template)[0]
    want = (model.v_template - j0) @ R.T + j0 + [0.1, 0.2, -0.3]
    np.testing.assert_allclose(out.vertices[0], want, atol=1e-9)
    np.testing.assert_allclose(out.glob_transforms[0, 5, :3, :3], R, atol=1e-12)


def test_pose_forms_agree_and_single_frame():
    model = synthetic_model()
    rv = RNG.normal(scale=0.7, size=(5, 24, 3))
    rm = np.stack([[ref_rodrigues(r) for r in f] for f in rv])
    betas = RNG.normal(size=10)
    a = model.forward(rv, betas).vertices
    np.testing.assert_allclose(model.forward(rv.reshape(5, 72), betas).vertices, a, atol=1e-12)
    np.testing.assert_allclose(model.forward(rm, betas).vertices, a, atol=1e-12)
    np.testing.assert_allclose(model.forward(rv, np.tile(betas, (5, 1))).vertices, a, atol=1e-12)
    single = model.forward(rv[2], betas)
    assert single.vertices.shape == (1, model.num_vertices, 3)
    np.testing.assert_allclose(single.vertices[0], a[2], atol=1e-12)
    np.testing.assert_allclose(model.forward(rv[2].reshape(72), betas).vertices[0], a[2], atol=1e-12)
    np.testing.assert_allclose(model.forward(rm[2], betas).vertices[0], a[2], atol=1e-12)
    # per-frame translation is a plain offset
    t = RNG.normal(size=(5, 3))
    np.testing.assert_allclose(model.forward(rv, betas, t).vertices, a + t[:, None], atol=1e-12)
    # fewer betas than num_betas: the rest are zero
    b3 = np.zeros(10)
    b3[:3] = betas[:3]
    np.testing.assert_allclose(model.forward(rv, betas[:3]).vertices, model.forward(rv, b3).vertices)
    v, j = model.pose_frame(rv[1], betas, t[1])
    np.testing.assert_allclose(v, a[1] + t[1], atol=1e-12)
    np.testing.assert_allclose(j, model.forward(rv[1], betas, t[1]).joints[0], atol=1e-12)


def test_chunking_does_not_change_results():
    model = synthetic_model()
    pose = RNG.normal(scale=0.5, size=(23, 72))
    betas = RNG.normal(size=(23, 10))
    a = model.forward(pose, betas, chunk=4)
    b = model.forward(pose, betas, chunk=1000)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-12)
    np.testing.assert_allclose(a.glob_transforms, b.glob_transforms, atol=1e-12)


@pytest.mark.parametrize(
    "pose, betas, trans",
    [
        (np.zeros((3, 70)), None, None),
        (np.zeros((3, 24, 4)), None, None),
        (np.zeros((24, 3, 3, 1)), None, None),
        (np.full((2, 72), np.nan), None, None),
        (np.zeros((2, 72)), np.zeros(11), None),
        (np.zeros((2, 72)), np.zeros((3, 10)), None),
        (np.zeros((2, 72)), None, np.zeros((3, 3))),
        (np.array([["a"] * 72]), None, None),
    ],
)
def test_bad_inputs_raise_value_error(pose, betas, trans):
    with pytest.raises(ValueError):
        synthetic_model().forward(pose, betas, trans)


def test_rest_joints_and_joint_shapedirs_are_linear_in_betas():
    model = SMPLModel.load(dtype=np.float64)
    b = RNG.normal(size=10)
    want = model.J_regressor @ (model.v_template + model.shapedirs @ b)
    np.testing.assert_allclose(model.rest_joints(b), want, atol=1e-12)
    np.testing.assert_allclose(
        model.rest_joints(b), model.rest_joints() + np.einsum("kib,b->ki", model.joint_shapedirs, b), atol=1e-12
    )
    assert model.joint_shapedirs.shape == (24, 3, 10)
    out = model.forward(np.zeros(72), b)
    np.testing.assert_allclose(out.joints[0], want, atol=1e-9)


def test_seed_stateful_layer():
    model = StatefulSMPL(synthetic_model())
    pose = RNG.normal(scale=0.5, size=(24, 3))
    beta = RNG.normal(size=10)
    trans = np.array([0.5, -0.1, 2.0])
    verts = model.set_params(pose=pose, beta=beta, trans=trans)
    want = model.forward(pose, beta, trans)
    np.testing.assert_allclose(verts, want.vertices[0], atol=1e-12)
    np.testing.assert_allclose(model.verts, want.vertices[0], atol=1e-12)
    np.testing.assert_allclose(model.J, want.joints[0], atol=1e-12)
    assert model.R.shape == (24, 3, 3)
    np.testing.assert_allclose(model.R[3], ref_rodrigues(pose[3]), atol=1e-12)
    np.testing.assert_allclose(model.rodrigues(pose[7]), ref_rodrigues(pose[7]), atol=1e-12)
    G = model.compute_R_G()
    assert G.shape == (24, 4, 4)
    np.testing.assert_allclose(G[:, :3, 3] + trans, want.joints[0], atol=1e-12)
    np.testing.assert_allclose(model.do_skinning(G), want.vertices[0], atol=1e-12)
    model.set_params(trans=np.zeros(3))  # keeps pose and beta
    np.testing.assert_allclose(model.verts, want.vertices[0] - trans, atol=1e-12)
    assert model.parent[4] == 1 and 0 not in model.parent
    with pytest.raises(ValueError):
        model.set_params(pose=np.zeros(10))


def test_joint_names_and_parents():
    assert len(SMPL_JOINT_NAMES) == 24 and SMPL_JOINT_NAMES[0] == "pelvis"
    assert SMPL_JOINT_NAMES[SMPL_PARENTS[SMPL_JOINT_NAMES.index("left_elbow")]] == "left_shoulder"
    assert SMPL_PARENTS[0] == -1 and all(SMPL_PARENTS[k] < k for k in range(1, 24))


def ref_vertex_normals(v, faces):
    acc = np.zeros_like(v)
    for a, b, c in faces:
        fn = np.cross(v[b] - v[a], v[c] - v[a])
        acc[a] += fn
        acc[b] += fn
        acc[c] += fn
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(norm > 0, acc / np.where(norm > 0, norm, 1), 0)


def test_vertex_normals_match_loop_reference():
    model = SMPLModel.load(dtype=np.float64)
    out = model.forward(RNG.normal(scale=0.4, size=(2, 72)))
    want = ref_vertex_normals(out.vertices[1], model.faces)
    got = vertex_normals(out.vertices, model.faces)
    assert got.shape == out.vertices.shape
    np.testing.assert_allclose(got[1], want, atol=1e-9)
    np.testing.assert_allclose(model.vertex_normals(out.vertices[1]), want, atol=1e-9)
    n32 = SMPLModel.load().vertex_normals(out.vertices[0].astype(np.float32))
    assert n32.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(n32, axis=1), 1.0, atol=1e-5)


def test_long_sequence_memory_is_bounded():
    model = SMPLModel.load()
    frames = 1000
    pose = RNG.normal(scale=0.3, size=(frames, 72)).astype(np.float32)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        out = model.forward(pose, chunk=64)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    result = out.vertices.nbytes + out.joints.nbytes + out.glob_transforms.nbytes
    # the result plus chunk temporaries; never F x N x 3 x 4 at once (that alone would be 4x verts)
    assert peak < result + 64 * model.num_vertices * 12 * 4 * 8, (peak, result)


def test_matches_smplx_on_the_same_file(tmp_path):
    """An independent implementation: smplx (PyTorch) on the bundled body (required under CI)."""
    torch = require_module("torch", "pip install 'smplmocap[bench]'")
    smplx = require_module("smplx", "pip install 'smplmocap[bench]'")
    model = SMPLModel.load(dtype=np.float64)
    # posedirs of the stand-in are zero: give it random ones so the pose blend shapes count too
    rng = np.random.default_rng(7)
    with_pd = SMPLModel(
        v_template=model.v_template, shapedirs=model.shapedirs, J_regressor=model.J_regressor,
        posedirs=rng.normal(scale=0.01, size=model.posedirs.shape), weights=model.weights,
        parents=model.parents, faces=model.faces, dtype=np.float64,
    )  # fmt: skip
    path = with_pd.save_pkl(tmp_path / "SMPL_NEUTRAL.pkl")  # smplx reads .pkl files
    ours = SMPLModel.load(path, dtype=np.float64)
    frames = 4
    pose = rng.normal(scale=0.5, size=(frames, 72))
    betas = rng.normal(size=(frames, 10))
    trans = rng.normal(size=(frames, 3))
    ref = smplx.SMPL(model_path=str(path), batch_size=frames, num_betas=10, dtype=torch.float64)
    with torch.no_grad():
        out = ref(betas=torch.from_numpy(betas), global_orient=torch.from_numpy(pose[:, :3]),
                  body_pose=torch.from_numpy(pose[:, 3:]), transl=torch.from_numpy(trans))  # fmt: skip
    mine = ours.forward(pose, betas, trans)
    # smplx's batch_rodrigues adds 1e-8 to the rotation vector before the norm: ~1e-7 m here
    np.testing.assert_allclose(mine.vertices, out.vertices.numpy(), atol=1e-6)
    np.testing.assert_allclose(mine.joints, out.joints.numpy()[:, :24], atol=1e-6)
    assert np.abs(mine.vertices - ours.v_template).max() > 0.05  # the poses did something


def test_threaded_batches_match_serial_and_restore_blas_threads(monkeypatch):
    from smplmocap import smpl_model
    from smplmocap.body import _parallel

    model = synthetic_model(n=80, dtype=np.float32)
    frames = 3 * max(smpl_model._PIPELINE_MIN_FRAMES.values()) + 5  # enough frames for three pipelines
    pose = RNG.normal(scale=0.5, size=(frames, 72))
    betas = RNG.normal(size=10)
    fns = _parallel.numpy_openblas()
    before = fns[0]() if fns else None
    monkeypatch.setenv("SMPLMOCAP_THREADS", "1")
    serial = model.forward(pose, betas, chunk=16)
    monkeypatch.setenv("SMPLMOCAP_THREADS", "3")
    threaded = model.forward(pose, betas, chunk=16)
    # the same math; only float32 rounding differs (BLAS blocking, chunk borders)
    np.testing.assert_allclose(threaded.vertices, serial.vertices, atol=2e-6)
    np.testing.assert_allclose(threaded.glob_transforms, serial.glob_transforms, atol=2e-6)
    per_frame = model.forward(pose, np.tile(betas, (frames, 1)), chunk=16)
    np.testing.assert_allclose(per_frame.vertices, serial.vertices, atol=1e-5)
    if fns:
        assert fns[0]() == before


def test_mid_batches_split_by_vertices_match_the_pure_core(monkeypatch):
    """Batches of _VERTEX_SPLIT_FRAMES frames run (with Numba) one pipeline per core over vertex
    ranges; their borders and the batch sizes next to them must give lbs.lbs's answer."""
    from smplmocap import smpl_model
    from smplmocap.body import lbs

    model = synthetic_model(n=80, dtype=np.float64)
    lo, hi = smpl_model._VERTEX_SPLIT_FRAMES
    monkeypatch.setenv("SMPLMOCAP_THREADS", "2")
    for frames in (lo - 1, lo, hi, hi + 1):
        pose = RNG.normal(scale=0.5, size=(frames, 72))
        trans = RNG.normal(size=(frames, 3))
        for betas in (RNG.normal(size=10), RNG.normal(size=(frames, 10))):  # shared, per frame
            want_v, want_j, _ = lbs.lbs(lbs.batch_rodrigues(pose.reshape(frames, 24, 3)), betas,
                                        model.v_template, model.shapedirs, model.posedirs,
                                        model.J_regressor, model.weights, model.parents)  # fmt: skip
            got = model.forward(pose, betas, trans)
            np.testing.assert_allclose(got.vertices, want_v + trans[:, None], atol=1e-10)
            np.testing.assert_allclose(got.joints, want_j + trans[:, None], atol=1e-10)


def test_threaded_forward_works_in_a_forked_child():
    """The worker pool made in the parent must not be reused (dead) in a forked child."""
    import multiprocessing as mp
    import os

    if not hasattr(os, "fork"):
        pytest.skip("no fork on this platform")
    from smplmocap import smpl_model

    model = synthetic_model(n=30, dtype=np.float32)
    pose = RNG.normal(scale=0.5, size=(2 * max(smpl_model._PIPELINE_MIN_FRAMES.values()) + 88, 72))
    os.environ["SMPLMOCAP_THREADS"] = "2"
    try:
        want = model.forward(pose).vertices  # creates the pool in this process
        ctx = mp.get_context("fork")
        with ctx.Pool(1) as pool:
            got = pool.apply_async(_forward_in_child, (model, pose)).get(timeout=30)
    finally:
        del os.environ["SMPLMOCAP_THREADS"]
    np.testing.assert_allclose(got, want, atol=2e-6)


def _forward_in_child(model, pose):
    return model.forward(pose).vertices


def test_pointer_doubling_chain_matches_parent_by_parent_products():
    """pose_frame composes transforms by pointer doubling; check it on random trees of any depth
    against the obvious loop G_k = G_parent(k) A_k."""
    from smplmocap.smpl_model import _doubling_steps

    for depth_bias in (0.0, 0.9):  # bushy trees and long chains
        k = 24
        parents = np.array([-1] + [j - 1 if RNG.random() < depth_bias else int(RNG.integers(0, j))
                                   for j in range(1, k)])  # fmt: skip
        local = RNG.normal(size=(k, 4, 4))
        want = local.copy()
        for j in range(1, k):
            want[j] = want[parents[j]] @ local[j]
        a = np.concatenate([local, np.eye(4)[None]])  # row k: the identity
        steps = _doubling_steps(parents)
        for anc in steps:
            a = a[anc] @ a
        np.testing.assert_allclose(a[:k], want, rtol=1e-9, atol=1e-9)
        depth = np.zeros(k, int)
        for j in range(1, k):
            depth[j] = depth[parents[j]] + 1
        assert len(steps) == int(np.ceil(np.log2(depth.max() + 1)))


def test_rodrigues_of_one_frame_matches_transforms3d_and_exact_identity():
    """The single-frame path's Rodrigues: an independent oracle (transforms3d), tiny angles, zero."""
    import transforms3d.axangles as t3d

    rv = RNG.normal(scale=1.5, size=(24, 3))
    rv[3] = 0.0
    rv[4] = [1e-9, -2e-9, 3e-9]
    got = batch_rodrigues(rv)
    for k in range(24):
        angle = np.linalg.norm(rv[k])
        want = np.eye(3) if angle == 0 else t3d.axangle2mat(rv[k] / angle, angle)
        np.testing.assert_allclose(got[k], want, atol=1e-12)
    np.testing.assert_array_equal(got[3], np.eye(3))


# ---- the backends ------------------------------------------------------------------------------


def test_sparse_skinning_weights_rebuild_the_dense_weights_exactly():
    model = synthetic_model(n=50)
    dense = np.zeros_like(model.weights)
    np.put_along_axis(dense, model._ell_idx.astype(np.intp), model._ell_val, axis=1)
    assert np.array_equal(dense, model.weights)
    assert model._ell_idx.shape == (50, 4)  # the synthetic model has 4 weights per vertex


def test_dense_weights_match_the_reference(backend):
    """Every joint weighting every vertex (24 weight slots): both backends against the loop
    reference; and a tree with a child before its parent is refused, not mis-posed."""
    base = synthetic_model(n=40)
    rng = np.random.default_rng(5)
    weights = rng.random((40, 24)) + 0.01
    weights /= weights.sum(1, keepdims=True)
    arrays = {"v_template": base.v_template, "shapedirs": base.shapedirs, "posedirs": base.posedirs,
                  "J_regressor": base.J_regressor, "faces": base.faces, "dtype": np.float64}  # fmt: skip
    model = SMPLModel(weights=weights, parents=SMPL_PARENTS, **arrays)
    assert model._ell_idx.shape[1] == 24
    pose = RNG.normal(scale=0.6, size=(3, 24, 3))
    betas = RNG.normal(size=10)
    trans = RNG.normal(size=(3, 3))
    ids = list(range(40))
    out = model.forward(pose, betas, trans)
    for f in range(3):
        want_v, want_j = ref_forward(model, pose[f], betas, trans[f], ids)
        np.testing.assert_allclose(out.vertices[f], want_v, atol=1e-9)
        np.testing.assert_allclose(out.joints[f], want_j, atol=1e-9)
        v, j = model.pose_frame(pose[f], betas, trans[f])
        np.testing.assert_allclose(v, want_v, atol=1e-9)
        np.testing.assert_allclose(j, want_j, atol=1e-9)
    parents = SMPL_PARENTS.copy()
    parents[1] = 5  # joint 1 below joint 5, which comes after it
    with pytest.raises(ValueError, match="every parent before its children"):
        SMPLModel(weights=weights, parents=parents, **arrays)


def test_backends_agree_on_every_entry_point():
    from smplmocap import smpl_model

    model = synthetic_model(n=70, dtype=np.float32)
    pose = RNG.normal(scale=0.6, size=(150, 72))  # enough frames for the per-core pipelines
    betas, per_frame = RNG.normal(size=10), RNG.normal(size=(150, 10))
    trans = RNG.normal(size=(150, 3))
    rotmats = batch_rodrigues(pose[7].reshape(24, 3))
    results = {}
    for name in ("numba", "numpy"):
        smpl_model.set_backend(name)
        results[name] = (
            model.forward(pose, betas, trans).vertices,
            model.forward(pose, per_frame, trans).vertices,
            model.forward(pose[:5], betas).vertices,
            *model.pose_frame(pose[7], betas, trans[7]),
            *model.pose_frame(rotmats, betas),
        )
    for a, b in zip(results["numba"], results["numpy"], strict=True):
        np.testing.assert_allclose(a, b, atol=2e-6)
    assert np.abs(results["numba"][0] - model.v_template).max() > 0.05  # the poses did something


def test_backend_choice_env_and_missing_numba(monkeypatch):
    import os
    import subprocess
    import sys

    from smplmocap import smpl_model
    from smplmocap.errors import MissingDependencyError

    code = "from smplmocap import smpl_model; print(smpl_model.backend())"
    for env, want in (("numpy", "numpy"), ("auto", "numba"), ("bogus", "numba")):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env={**os.environ, "SMPLMOCAP_BACKEND": env})  # fmt: skip
        assert res.stdout.strip() == want, (env, res.stdout, res.stderr)
    with pytest.raises(ValueError, match="not one of"):
        smpl_model.set_backend("torch")
    # without Numba: "numba" is refused with what to install, "auto" falls back to NumPy
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "smplmocap.body._kernels", raising=False)
    monkeypatch.delattr(sys.modules["smplmocap"], "_kernels", raising=False)
    smpl_model.set_backend("numpy")
    with pytest.raises(MissingDependencyError, match=r"pip install 'smplmocap\[fast\]'"):
        smpl_model.set_backend("numba")
    assert smpl_model.backend() == "numpy"  # the failed choice changed nothing
    assert smpl_model.set_backend("auto") == "numpy"


def test_auto_backend_runs_each_batch_size_on_the_chosen_backend():
    """Under "auto" every batch size runs exactly the code of the backend backend_for names."""
    from smplmocap import smpl_model
    from smplmocap.body import _parallel

    model = synthetic_model(n=50, dtype=np.float32)
    sizes = sorted({1, 2, 8, 32, 33, 64, 300} | {lo for lo, _ in _parallel._AUTO_NUMBA_FRAMES})
    chosen = set()
    for f in sizes:
        pose = RNG.normal(scale=0.6, size=(f, 72))
        forced = {}
        for name in ("numba", "numpy"):
            smpl_model.set_backend(name)
            assert smpl_model.backend_for(f) == name
            forced[name] = model.forward(pose).vertices
        smpl_model.set_backend("auto")
        name = smpl_model.backend_for(f)
        chosen.add(name)
        np.testing.assert_array_equal(model.forward(pose).vertices, forced[name])
    assert smpl_model.backend() == "numba"  # Numba is installed: "auto" uses it where it is faster
    assert "numba" in chosen


def test_joints_from_a_regressor_touching_few_vertices_and_layouts_built_on_first_use():
    """The rest joints are regressed over the vertices the regressor uses (SMPL-X, expression
    included): the same as the regressor applied to the shaped vertices; the forward pass's
    vertex-last copies exist only once a forward pass asked for them."""
    from family_models import family_dict

    from smplmocap.body.families import SMPLX

    d = family_dict(SMPLX, n=400, shape_cols=12, seed=5)
    jr = d["J_regressor"] * (RNG.random(400) < 0.1)  # most columns zero, as in the official files
    jr[:, 0] += 1e-3
    jr /= jr.sum(1, keepdims=True)
    kt = d["kintree_table"].astype(np.int64)
    kt[0, 0] = -1
    model = SMPLModel(v_template=d["v_template"], shapedirs=d["shapedirs"][:, :, :8],
                      expr_dirs=d["shapedirs"][:, :, 8:], posedirs=d["posedirs"], J_regressor=jr,
                      weights=d["weights"], parents=kt[0], faces=d["f"], dtype=np.float64)  # fmt: skip
    assert not {"_posedirs_t", "_shapedirs_t", "_weights_t", "_ell"} & set(vars(model))
    b, e = RNG.normal(size=8), RNG.normal(size=4)
    np.testing.assert_allclose(model.rest_joints(b, e), jr @ model.shaped_vertices(b, e), atol=1e-12)
    np.testing.assert_allclose(model.rest_joints(), jr @ d["v_template"], atol=1e-12)
    out = model.forward(np.zeros((1, 55, 3)), b, expression=e)
    np.testing.assert_allclose(out.joints[0], jr @ model.shaped_vertices(b, e), atol=1e-9)
    assert "_posedirs_t" in vars(model)
