"""SMPL+H and SMPL-X model files: read in their publishers' layouts, checked against smplx.

The body-model arrays smplmocap reads (shape and expression blend shapes, pose blend shapes,
regressor, weights, tree, hand PCA) must equal what smplx itself loads from the same file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import require_module
from family_models import write_smplh_amass_npz, write_smplx_npz, write_smplx_pkl

from smplmocap.body.families import FAMILIES, SMPLH, SMPLX, family_by_joints
from smplmocap.body.model_files import model_arrays, read_model_dict
from smplmocap.errors import ModelFormatError
from smplmocap.smpl_model import SMPLModel

FIXTURES = Path(__file__).resolve().parent / "data" / "official_pickles"
ALL = ("smpl", "smplh", "smplx")


def test_family_layouts():
    assert [f.num_joints for f in FAMILIES.values()] == [24, 52, 55]
    assert family_by_joints(52) is SMPLH and family_by_joints(55) is SMPLX and family_by_joints(16) is None
    assert SMPLX.joint_names[SMPLX.segment("left_hand")][0] == "left_index1"
    assert SMPLX.joint_names[22:25] == ("jaw", "left_eye_smplhf", "right_eye_smplhf")
    assert SMPLH.joint_names[SMPLH.segment("right_hand")][-1] == "right_thumb3"
    for f in FAMILIES.values():  # the body joints are SMPL's in every member
        assert f.joint_names[:22] == FAMILIES["smpl"].joint_names[:22]


def _smplx_buffers(model) -> dict:
    b = {k: v.detach().numpy() for k, v in model.named_buffers()}
    return b


def _compare(ours: dict, theirs: dict, n: int, nj: int) -> None:
    np.testing.assert_allclose(ours["v_template"], theirs["v_template"], atol=1e-12)
    nb = theirs["shapedirs"].shape[-1]  # smplx keeps at most 10 of a 16-column SMPL+H file
    np.testing.assert_allclose(ours["shapedirs"][..., :nb], theirs["shapedirs"], atol=1e-12)
    # smplx keeps posedirs as (9 (J-1), 3N)
    np.testing.assert_allclose(ours["posedirs"].reshape(n * 3, -1).T, theirs["posedirs"], atol=1e-12)
    np.testing.assert_allclose(ours["J_regressor"], theirs["J_regressor"], atol=1e-12)
    np.testing.assert_allclose(ours["weights"], theirs["lbs_weights"], atol=1e-12)
    assert ours["parents"].tolist() == theirs["parents"].tolist() and len(ours["parents"]) == nj


def test_smplh_amass_npz_matches_smplx(tmp_path):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    p = tmp_path / "model.npz"
    d = write_smplh_amass_npz(p, n=60)
    ours = model_arrays(read_model_dict(p), path=str(p), num_betas=16, accept=ALL)
    assert ours["family"] == "smplh" and ours["shapedirs"].shape == (60, 3, 16) and ours["expr_dirs"] is None
    from smplx.vertex_ids import vertex_ids

    ref = smplx.SMPLH(model_path=str(p), ext="npz", num_betas=16, use_pca=True, num_pca_comps=12,
                      vertex_ids={k: 0 for k in vertex_ids["smplh"]}, dtype=torch.float64)  # fmt: skip
    b = _smplx_buffers(ref)
    _compare(ours, b, 60, 52)
    np.testing.assert_allclose(ours["hand_components"][0][:12], b["left_hand_components"], atol=1e-12)
    np.testing.assert_allclose(ours["hand_components"][1][:12], b["right_hand_components"], atol=1e-12)
    np.testing.assert_allclose(np.concatenate(ours["hand_mean"]), b["pose_mean"][66:], atol=1e-12)
    np.testing.assert_array_equal(ours["hand_mean"][0], d["hands_meanl"])
    assert ours["gender"] == "female"


@pytest.mark.parametrize("shape_cols, nshape, nexpr", [(20, 10, 10), (400, 300, 100)])
@pytest.mark.parametrize("ext", ["npz", "pkl"])
def test_smplx_files_match_smplx(tmp_path, shape_cols, nshape, nexpr, ext):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    p = tmp_path / f"SMPLX_NEUTRAL.{ext}"
    (write_smplx_npz if ext == "npz" else write_smplx_pkl)(p, n=60, shape_cols=shape_cols)
    ours = model_arrays(read_model_dict(p), path=str(p), num_betas=nshape, num_expression=nexpr,
                        accept=ALL)  # fmt: skip
    assert ours["family"] == "smplx" and ours["gender"] == "neutral"
    assert ours["shapedirs"].shape == (60, 3, nshape) and ours["expr_dirs"].shape == (60, 3, nexpr)
    ref = smplx.SMPLX(model_path=str(p), ext=ext, num_betas=nshape, num_expression_coeffs=nexpr,
                      use_pca=True, num_pca_comps=6, dtype=torch.float64)  # fmt: skip
    b = _smplx_buffers(ref)
    _compare(ours, b, 60, 55)
    np.testing.assert_allclose(ours["expr_dirs"], b["expr_dirs"], atol=1e-12)
    np.testing.assert_allclose(ours["hand_components"][0][:6], b["left_hand_components"], atol=1e-12)
    np.testing.assert_allclose(np.concatenate(ours["hand_mean"]), b["pose_mean"][75:], atol=1e-12)


def test_smplx_expression_columns_and_counts(tmp_path):
    p = tmp_path / "SMPLX_MALE.npz"
    write_smplx_npz(p, shape_cols=20)
    d = read_model_dict(p)
    assert "joint2num" not in d  # pickled dicts in keys a body never needs are not read
    with pytest.raises(ModelFormatError, match="11 expression components but the file has 10"):
        model_arrays(d, path=str(p), num_expression=11, accept=ALL)
    d["shapedirs"] = d["shapedirs"][:, :, :15]
    with pytest.raises(ModelFormatError, match="15 columns, expected 20"):
        model_arrays(d, path=str(p), accept=ALL)


def test_mano_site_smplh_chumpy_pickle():
    p = FIXTURES / "py2_mano_smplh.pkl"
    ours = model_arrays(read_model_dict(p), path=str(p), num_betas=10, accept=ALL)
    with np.load(FIXTURES / "py2_mano_smplh.expected.npz") as exp:
        np.testing.assert_array_equal(ours["shapedirs"], exp["shapedirs"])
        np.testing.assert_array_equal(ours["hand_components"][0], exp["hands_componentsl"])
        np.testing.assert_array_equal(ours["hand_mean"][1], exp["hands_meanr"])
    assert ours["family"] == "smplh" and ours["parents"].shape == (52,)


@pytest.mark.parametrize("writer, what", [(write_smplh_amass_npz, "an SMPL-H model"),
                                          (write_smplx_npz, "an SMPL-X model")])  # fmt: skip
def test_the_smpl_reader_names_other_families(tmp_path, writer, what):
    p = tmp_path / "model.npz"
    writer(p)
    with pytest.raises(ModelFormatError, match=f"this is {what}.*drives SMPL bodies"):
        SMPLModel.load(p, families=("smpl",))
