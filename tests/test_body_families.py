"""SMPL+H and SMPL-X bodies posed by SMPLModel: against smplx.SMPLH / smplx.SMPLX on synthetic files
in the official layouts, against smplmocap.body.lbs.lbs on both backends, and the full-pose API.

smplx is the independent implementation: it reads the same file itself, builds its own full pose
(PCA hands, the mean or flat hand, jaw, eyes) and adds the expression to the shape. smplx picks
extra joints and face landmarks at SMPL-X's own vertex ids, so the SMPL-X files here have SMPL-X's
10,475 vertices (written once per session); only the first J joints are compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import require_module
from family_models import family_dict, write_smplh_amass_npz, write_smplx_npz, write_smplx_pkl

from smplmocap.body import lbs as L
from smplmocap.body.families import SMPLH, SMPLX
from smplmocap.errors import ModelFormatError
from smplmocap.smpl_model import SMPLModel, StatefulSMPL

FIXTURES = Path(__file__).resolve().parent / "data" / "official_pickles"
RNG = np.random.default_rng(1313)
TOL = 2e-5  # metres, vertices and joints (the bound; float32 models)


@pytest.fixture(scope="session")
def smplx_files(tmp_path_factory) -> dict:
    """{layout: (path, num_betas, num_expression)}: 10,475-vertex SMPL-X files, float32 arrays."""
    d = tmp_path_factory.mktemp("smplx_bodies")
    files = {"npz400": (d / "SMPLX_NEUTRAL.npz", 300, 100), "pkl20": (d / "SMPLX_FEMALE.pkl", 10, 10)}
    write_smplx_npz(files["npz400"][0], n=10475, shape_cols=400, seed=3, dtype=np.float32)
    write_smplx_pkl(files["pkl20"][0], n=10475, shape_cols=20, seed=4, dtype=np.float32)
    return files


def _t(torch, a):
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


@pytest.fixture(params=["numba", "numpy"])
def backend(request):
    from smplmocap import smpl_model

    assert smpl_model.set_backend(request.param) == request.param
    yield request.param
    smpl_model.set_backend("auto")


# ---- against smplx ------------------------------------------------------------------------------

#: (file layout, PCA components or None for axis-angle hands, hand mean): every hand convention
#: appears, and each layout meets both PCA and axis-angle hands, mean and flat
SMPLX_CASES = [("npz400", 6, "mean"), ("npz400", None, "flat"), ("pkl20", 12, "flat"), ("pkl20", None, "mean")]


@pytest.mark.parametrize("layout, pca, hand_mean", SMPLX_CASES)
def test_smplx_bodies_match_smplx(smplx_files, backend, layout, pca, hand_mean):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    path, nb, ne = smplx_files[layout]
    frames = 3
    model = SMPLModel.load(path, num_betas=nb, num_expression=ne)  # float32, as users load it
    assert (model.family, model.num_joints, model.num_vertices) == ("smplx", 55, 10475)
    assert model.joint_names == SMPLX.joint_names and (model.num_betas, model.num_expression) == (nb, ne)
    parts = {
        "global_orient": RNG.normal(scale=0.5, size=(frames, 3)),
        "body": RNG.normal(scale=0.5, size=(frames, 63)),
        "jaw": RNG.normal(scale=0.3, size=(frames, 3)),
        "left_eye": RNG.normal(scale=0.3, size=(frames, 3)),
        "right_eye": RNG.normal(scale=0.3, size=(frames, 3)),
        "left_hand": RNG.normal(scale=0.5 if pca is None else 1.0, size=(frames, pca or 45)),
        "right_hand": RNG.normal(scale=0.5 if pca is None else 1.0, size=(frames, pca or 45)),
    }
    betas = RNG.normal(size=(frames, nb))
    expression = RNG.normal(size=(frames, ne))
    trans = RNG.normal(size=(frames, 3))
    ref = smplx.SMPLX(model_path=str(path), ext=path.suffix[1:], num_betas=nb, num_expression_coeffs=ne,
                      use_pca=pca is not None, num_pca_comps=pca or 6, flat_hand_mean=hand_mean == "flat",
                      batch_size=frames, dtype=torch.float64)  # fmt: skip
    names = {"body": "body_pose", "jaw": "jaw_pose", "left_eye": "leye_pose", "right_eye": "reye_pose",
             "left_hand": "left_hand_pose", "right_hand": "right_hand_pose"}  # fmt: skip
    with torch.no_grad():
        out = ref(betas=_t(torch, betas), expression=_t(torch, expression), transl=_t(torch, trans),
                  **{names.get(k, k): _t(torch, v) for k, v in parts.items()})  # fmt: skip
    want_v, want_j = out.vertices.numpy(), out.joints.numpy()[:, :55]
    pose = model.full_pose(hand_mean=hand_mean, pca=pca, **parts)  # (F, 55, 3)
    mine = model.forward(pose, betas, trans, expression=expression)
    assert np.abs(mine.vertices - want_v).max() <= TOL
    assert np.abs(mine.joints - want_j).max() <= TOL
    v, j = model.pose_frame(pose[1], betas[1], trans[1], expression=expression[1])
    assert np.abs(v - want_v[1]).max() <= TOL and np.abs(j - want_j[1]).max() <= TOL
    # shared shape and expression (the cached path) against smplx with the same rows repeated
    with torch.no_grad():
        shared = ref(betas=_t(torch, np.tile(betas[0], (frames, 1))), transl=_t(torch, trans),
                     expression=_t(torch, np.tile(expression[0], (frames, 1))),
                     **{names.get(k, k): _t(torch, v) for k, v in parts.items()})  # fmt: skip
    mine = model.forward(pose, betas[0], trans, expression=expression[0])
    assert np.abs(mine.vertices - shared.vertices.numpy()).max() <= TOL
    assert np.abs(want_v - model.v_template).max() > 0.1  # the pose, shape and expression did something


@pytest.mark.parametrize("pca, hand_mean", [(9, "mean"), (None, "flat"), (45, "flat"), (None, "mean")])
def test_smplh_amass_body_matches_smplx(tmp_path, backend, pca, hand_mean):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    from smplx.vertex_ids import vertex_ids

    p = tmp_path / "model.npz"
    write_smplh_amass_npz(p, n=300, seed=5)
    model = SMPLModel.load(p, num_betas=16)
    assert (model.family, model.num_joints, model.num_betas, model.gender) == ("smplh", 52, 16, "female")
    assert model.expr_dirs is None and model.name == "SMPL+H female"
    frames = 4
    go, body = RNG.normal(scale=0.5, size=(frames, 3)), RNG.normal(scale=0.5, size=(frames, 21, 3))
    lh, rh = (RNG.normal(scale=0.5, size=(frames, pca or 45)) for _ in range(2))
    # smplx keeps 10 of a 16-column SMPL+H file's shape components (all 16: the lbs test below)
    betas, trans = RNG.normal(size=(frames, 10)), RNG.normal(size=(frames, 3))
    # this small body has none of SMPL+H's extra-joint vertex ids: point them at vertex 0
    ref = smplx.SMPLH(model_path=str(p), ext="npz", num_betas=16, use_pca=pca is not None,
                      num_pca_comps=pca or 6, flat_hand_mean=hand_mean == "flat", batch_size=frames,
                      vertex_ids={k: 0 for k in vertex_ids["smplh"]}, dtype=torch.float64)  # fmt: skip
    with torch.no_grad():
        out = ref(betas=_t(torch, betas), global_orient=_t(torch, go), body_pose=_t(torch, body.reshape(frames, 63)),
                  left_hand_pose=_t(torch, lh), right_hand_pose=_t(torch, rh), transl=_t(torch, trans))  # fmt: skip
    pose = model.full_pose(global_orient=go, body=body, left_hand=lh, right_hand=rh, pca=pca, hand_mean=hand_mean)
    mine = model.forward(pose, betas, trans)
    assert np.abs(mine.vertices - out.vertices.numpy()).max() <= TOL
    assert np.abs(mine.joints - out.joints.numpy()[:, :52]).max() <= TOL
    assert np.abs(out.vertices.numpy() - model.v_template).max() > 0.1


def test_mano_site_chumpy_smplh_pickle_loads_and_poses(backend):
    """The MANO site's SMPL+H pickle (chumpy objects, read without chumpy) poses as smplx poses the
    arrays chumpy itself reported for it (tests/data/official_pickles/*.expected.npz)."""
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    from smplx.utils import Struct
    from smplx.vertex_ids import vertex_ids

    p = FIXTURES / "py2_mano_smplh.pkl"
    model = SMPLModel.load(p, dtype=np.float64)
    assert (model.family, model.num_joints, model.num_vertices) == ("smplh", 52, 8)
    frames, pca = 3, 12
    go, body = RNG.normal(scale=0.5, size=(frames, 3)), RNG.normal(scale=0.5, size=(frames, 63))
    lh, rh = RNG.normal(size=(frames, pca)), RNG.normal(size=(frames, pca))
    betas, trans = RNG.normal(size=(frames, 10)), RNG.normal(size=(frames, 3))
    expected = FIXTURES / "py2_mano_smplh.expected.npz"
    with np.load(expected) as z:
        data = Struct(**{k: z[k] for k in z.files})
    ref = smplx.SMPLH(model_path=str(expected), data_struct=data, num_betas=10, use_pca=True, num_pca_comps=pca,
                      batch_size=frames, vertex_ids={k: 0 for k in vertex_ids["smplh"]}, dtype=torch.float64)  # fmt: skip
    with torch.no_grad():
        out = ref(betas=_t(torch, betas), global_orient=_t(torch, go), body_pose=_t(torch, body),
                  left_hand_pose=_t(torch, lh), right_hand_pose=_t(torch, rh), transl=_t(torch, trans))  # fmt: skip
    mine = model.forward(model.full_pose(global_orient=go, body=body, left_hand=lh, right_hand=rh, pca=pca),
                         betas, trans)  # fmt: skip
    np.testing.assert_allclose(mine.vertices, out.vertices.numpy(), atol=1e-6)
    np.testing.assert_allclose(mine.joints, out.joints.numpy()[:, :52], atol=1e-6)


# ---- every fast path against lbs(), 52 and 55 joints -------------------------------------------


def _small(family, tmp_path: Path, dtype=np.float64) -> tuple[SMPLModel, dict]:
    if family is SMPLX:
        p = tmp_path / "SMPLX_MALE.npz"
        write_smplx_npz(p, n=70, shape_cols=20, seed=8)
        model = SMPLModel.load(p, dtype=dtype)
    else:
        p = tmp_path / "model.npz"
        write_smplh_amass_npz(p, n=70, seed=9)
        model = SMPLModel.load(p, num_betas=16, dtype=dtype)
    d = family_dict(family, 70, 20 if family is SMPLX else 16, 8 if family is SMPLX else 9)
    body = {"v_template": d["v_template"], "shapedirs": d["shapedirs"], "posedirs": d["posedirs"],
            "j_regressor": d["J_regressor"], "weights": d["weights"],
            "parents": model.parents}  # fmt: skip
    return model, body


@pytest.mark.parametrize("family", [SMPLH, SMPLX], ids=["smplh", "smplx"])
@pytest.mark.parametrize("frames", [1, 5, 40])  # one thread, split skinning, per-core pipelines
def test_forward_pose_frame_and_stateful_match_lbs(tmp_path, backend, family, frames):
    model, body = _small(family, tmp_path)
    nj = family.num_joints
    pose = RNG.normal(scale=0.6, size=(frames, nj, 3))
    nb = body["shapedirs"].shape[2]  # SMPL-X: 10 betas then 10 expression columns, as the file
    coeffs = RNG.normal(size=(frames, nb))
    betas, expr = (coeffs[:, :10], coeffs[:, 10:]) if family is SMPLX else (coeffs, None)
    trans = RNG.normal(size=(frames, 3))
    want_v, want_j, want_g = L.lbs(L.batch_rodrigues(pose), coeffs, **body)
    out = model.forward(pose, betas, trans, expression=expr, chunk=16)
    np.testing.assert_allclose(out.vertices, want_v + trans[:, None], atol=1e-10)
    np.testing.assert_allclose(out.joints, want_j + trans[:, None], atol=1e-10)
    np.testing.assert_allclose(out.glob_transforms[..., :3, :3], want_g[..., :3, :3], atol=1e-12)
    assert out.joints.shape == (frames, nj, 3) and out.glob_transforms.shape == (frames, nj, 4, 4)
    shared, shared_j, _ = L.lbs(L.batch_rodrigues(pose), coeffs[0], **body)
    got = model.forward(pose.reshape(frames, 3 * nj), betas[0], expression=None if expr is None else expr[0])
    np.testing.assert_allclose(got.vertices, shared, atol=1e-10)
    e0 = None if expr is None else expr[0]
    for p in (pose[0], pose[0].reshape(3 * nj), L.batch_rodrigues(pose[0])):
        v, j = model.pose_frame(p, betas[0], trans[0], expression=e0)
        np.testing.assert_allclose(v, shared[0] + trans[0], atol=1e-10)
        np.testing.assert_allclose(j, shared_j[0] + trans[0], atol=1e-10)
    st = StatefulSMPL(model)
    verts = st.set_params(pose=pose[0], beta=betas[0], trans=trans[0], expression=e0)
    np.testing.assert_allclose(verts, shared[0] + trans[0], atol=1e-10)
    assert st.R.shape == (nj, 3, 3) and st.J.shape == (nj, 3)
    np.testing.assert_allclose(st.do_skinning(st.compute_R_G()), shared[0] + trans[0], atol=1e-10)
    np.testing.assert_allclose(model.rest_joints(betas[0], e0), L.regress_joints(
        body["j_regressor"], L.shape_blend(body["v_template"], body["shapedirs"], coeffs[0])), atol=1e-12)  # fmt: skip


def test_pose_frame_with_a_new_shape_every_frame_matches_lbs(tmp_path, backend):
    """A viewer playing an SMPL-X expression (or betas) that changes every frame."""
    model, body = _small(SMPLX, tmp_path)
    for k in range(4):
        pose, coeffs, trans = RNG.normal(scale=0.6, size=(55, 3)), RNG.normal(size=20), RNG.normal(size=3)
        want_v, want_j, _ = L.lbs(L.batch_rodrigues(pose)[None], coeffs, **body)
        rep = 2 if k == 2 else 1  # the same shape twice in a row as well
        for _ in range(rep):
            v, j = model.pose_frame(pose, coeffs[:10], trans, expression=coeffs[10:])
            np.testing.assert_allclose(v, want_v[0] + trans, atol=1e-10)
            np.testing.assert_allclose(j, want_j[0] + trans, atol=1e-10)


def test_float32_families_close_to_lbs(tmp_path, backend):
    for family in (SMPLH, SMPLX):
        model, body = _small(family, tmp_path, np.float32)
        pose = RNG.normal(scale=0.6, size=(50, family.num_joints * 3))
        want = L.lbs(L.batch_rodrigues(pose.reshape(50, -1, 3)), np.zeros(body["shapedirs"].shape[2]), **body)[0]
        np.testing.assert_allclose(model.forward(pose).vertices, want, atol=2e-6)
        np.testing.assert_allclose(model.pose_frame(pose[3])[0], want[3], atol=2e-6)


# ---- the full-pose API ---------------------------------------------------------------------------


def test_full_pose_puts_each_part_in_its_joints_and_adds_the_mean_hand(tmp_path):
    p = tmp_path / "SMPLX_NEUTRAL.npz"
    d = write_smplx_npz(p, n=60)
    model = SMPLModel.load(p)
    assert model.pose_parts == ("global_orient", "body", "jaw", "left_eye", "right_eye", "left_hand", "right_hand")
    flat = model.full_pose(hand_mean="flat")
    assert flat.shape == (1, 55, 3) and not flat.any()
    mean = model.full_pose()  # smplx's default: zero hands are the mean hand
    np.testing.assert_array_equal(mean[0, 25:40].reshape(45), d["hands_meanl"])
    np.testing.assert_array_equal(mean[0, 40:55].reshape(45), d["hands_meanr"])
    assert not mean[0, :25].any()
    jaw = np.array([0.1, 0.2, 0.3])
    coeffs = RNG.normal(size=(2, 5))
    got = model.full_pose(jaw=jaw, right_hand=coeffs, pca=5, hand_mean="flat")  # F from the hands
    assert got.shape == (2, 55, 3)
    np.testing.assert_array_equal(got[:, 22], [jaw, jaw])
    want = np.stack([sum(c[k] * d["hands_componentsr"][k] for k in range(5)) for c in coeffs])  # (2, 45)
    np.testing.assert_allclose(got[:, 40:].reshape(2, 45), want, atol=1e-12)
    assert not got[:, 25:40].any()
    body = RNG.normal(size=(4, 21, 3))
    np.testing.assert_array_equal(model.full_pose(body=body)[:, 1:22], body)
    np.testing.assert_array_equal(model.full_pose(frames=3, hand_mean="flat", body=body[0].reshape(63))[2, 1:22],
                                  body[0])  # fmt: skip


def test_full_pose_and_forward_refuse_what_the_family_lacks(tmp_path):
    p = tmp_path / "model.npz"
    write_smplh_amass_npz(p)
    smplh = SMPLModel.load(p, num_betas=16)
    smpl = SMPLModel.load()
    with pytest.raises(ValueError, match="SMPL\\+H has no pose part 'jaw'"):
        smplh.full_pose(jaw=np.zeros(3))
    with pytest.raises(ValueError, match="left_hand has shape \\(2, 44\\)"):
        smplh.full_pose(left_hand=np.zeros((2, 44)))
    with pytest.raises(ValueError, match="pca=46: the model has 45"):
        smplh.full_pose(pca=46)
    with pytest.raises(ValueError, match="different frame counts"):
        smplh.full_pose(body=np.zeros((2, 63)), global_orient=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="not 'mean' or 'flat'"):
        smplh.full_pose(hand_mean="relaxed")
    with pytest.raises(ValueError, match="no hand PCA"):
        smpl.full_pose(pca=6)
    assert smpl.pose_parts == ("global_orient", "body", "hands") and smpl.full_pose().shape == (1, 24, 3)
    with pytest.raises(ValueError, match="no expression blend shapes"):
        smplh.forward(np.zeros(156), expression=np.zeros(10))
    with pytest.raises(ValueError, match="24-joint SMPL pose and this model is SMPL\\+H with 52"):
        smplh.forward(np.zeros((3, 72)))
    with pytest.raises(ValueError, match="52-joint SMPL\\+H pose and this model is SMPL with 24"):
        smpl.pose_frame(np.zeros((52, 3)))
    d = dict(np.load(p))
    for k in ("hands_meanl", "hands_meanr", "hands_componentsl", "hands_componentsr"):
        del d[k]
    np.savez(tmp_path / "nohands.npz", **d)
    bare = SMPLModel.load(tmp_path / "nohands.npz")
    assert bare.hand_mean is None and bare.full_pose(hand_mean="flat").shape == (1, 52, 3)
    with pytest.raises(ValueError, match="no mean hand pose"):
        bare.full_pose()


def test_description_and_smpl_unchanged(tmp_path):
    smpl = SMPLModel.load()
    assert (smpl.family, smpl.num_joints, smpl.expr_dirs, smpl.hand_components) == ("smpl", 24, None, None)
    assert smpl.name == "stand-in body (not SMPL)" and smpl.is_standin
    assert repr(smpl).startswith("SMPLModel(name='stand-in body (not SMPL)', gender=") and "joints=" not in repr(smpl)
    assert smpl.joint_names[22:] == ("left_hand", "right_hand")
    p = tmp_path / "SMPLX_NEUTRAL.npz"
    write_smplx_npz(p)
    x = SMPLModel.load(p)
    assert "joints=55" in repr(x) and "num_expression=10" in repr(x) and x.name == "SMPL-X neutral"
    assert x.segment("left_hand") == slice(25, 40)
    with pytest.raises(ModelFormatError, match="this is an SMPL-X model.*drives SMPL / SMPL\\+H bodies"):
        SMPLModel.load(p, families=("smpl", "smplh"))
    with pytest.raises(ValueError, match="not a tree of 24, 52 or 55 joints"):
        SMPLModel(**{**_arrays(x), "parents": x.parents[:30]})
    with pytest.raises(ValueError, match="family 'smplh' does not match the 55 joints"):
        SMPLModel(**_arrays(x), family="smplh")


def _arrays(m: SMPLModel) -> dict:
    return {k: getattr(m, k) for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights",
                                       "parents", "faces")}  # fmt: skip


@pytest.mark.parametrize("nb, ne, columns", [(10, 10, 20), (300, 100, 400), (7, 3, None)])
def test_smplx_round_trips_through_npz_and_pkl(tmp_path, nb, ne, columns):
    src = tmp_path / "SMPLX_NEUTRAL.npz"
    write_smplx_npz(src, n=40, shape_cols=400)
    model = SMPLModel.load(src, num_betas=nb, num_expression=ne, dtype=np.float64)
    pose = model.full_pose(body=RNG.normal(scale=0.5, size=(2, 63)), left_hand=RNG.normal(size=(2, 4)), pca=4)
    betas, expr = RNG.normal(size=nb), RNG.normal(size=ne)
    want = model.forward(pose, betas, expression=expr).vertices
    for save in (model.save_npz, model.save_pkl):
        back = SMPLModel.load(save(tmp_path / f"copy.{save.__name__[-3:]}", overwrite=True), num_betas=nb,
                              num_expression=ne, dtype=np.float64)  # fmt: skip
        assert (back.family, back.num_betas, back.num_expression) == ("smplx", nb, ne)
        np.testing.assert_array_equal(back.full_pose(left_hand=np.ones(4), pca=4),
                                      model.full_pose(left_hand=np.ones(4), pca=4))  # fmt: skip
        np.testing.assert_allclose(back.forward(pose, betas, expression=expr).vertices, want, atol=1e-12)
    d = model.to_dict()
    if columns:  # the layouts smplx reads: expression after the shape columns
        assert d["shapedirs"].shape[2] == columns and "expr_dirs" not in d
    else:
        assert d["shapedirs"].shape[2] == nb and d["expr_dirs"].shape[2] == ne
