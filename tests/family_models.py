"""Synthetic SMPL+H and SMPL-X model files in the layouts their publishers ship.

- SMPL+H as AMASS ships it: ``smplh/{male,female,neutral}/model.npz``, 16 betas, dense
  ``J_regressor``, hand PCA ``hands_components{l,r}`` (45, 45) and ``hands_mean{l,r}`` (45,).
- SMPL+H as the MANO site ships it is a chumpy pickle: ``tests/data/official_pickles/py2_mano_smplh.pkl``.
- SMPL-X ``SMPLX_{NEUTRAL,MALE,FEMALE}.npz``: ``shapedirs`` with 20 columns (10 shape + 10
  expression) or 400 (300 + 100), face landmark tables, and pickled dicts (``joint2num``,
  ``part2num``) in keys a body never needs; ``.pkl``: the same dict pickled.

Written with NumPy's own ``savez`` and Python's pickler, so the readers meet what those write.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from smplmocap.body.families import SMPLH, SMPLX


def _parents(family) -> list[int]:
    names = family.joint_names
    par = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
    for j in range(22, len(names)):
        n = names[j]
        if n in ("jaw", "left_eye_smplhf", "right_eye_smplhf"):
            par.append(15)
        elif n.endswith("1"):
            par.append(20 if n.startswith("left") else 21)
        else:
            par.append(j - 1)
    return par


def family_dict(family, n: int = 60, shape_cols: int = 16, seed: int = 0, dtype=np.float64) -> dict:
    """The arrays every file of ``family`` holds (SMPL-style keys; float64 unless ``dtype``).

    Every vertex has one to a dozen skinning weights; n = 10,475 gives a body the size of SMPL-X (smplx
    picks extra joints and face landmarks at SMPL-X's own vertex ids, so it needs that many).
    """
    rng = np.random.default_rng(seed)
    nj = family.num_joints
    par = _parents(family)
    v = rng.normal(scale=0.3, size=(n, 3))
    w = rng.random((n, nj)) * (rng.random((n, nj)) < 0.2)
    w[np.arange(n), rng.integers(0, nj, n)] += 1.0
    w /= w.sum(1, keepdims=True)
    jr = rng.random((nj, n)) * (rng.random((nj, n)) < 0.3)
    jr[:, 0] += 1e-3
    jr /= jr.sum(1, keepdims=True)
    kt = np.array([par, list(range(nj))], dtype=np.int64)
    kt[0, 0] = 4294967295
    d = {
        "v_template": v,
        "shapedirs": rng.normal(scale=0.01, size=(n, 3, shape_cols)),
        "posedirs": rng.normal(scale=0.005, size=(n, 3, 9 * (nj - 1))),
        "J_regressor": jr,
        "weights": w,
        "kintree_table": kt.astype(np.uint32),
        "f": rng.integers(0, n, size=(2 * n, 3)).astype(np.uint32),
        "J": jr @ v,
        "hands_componentsl": rng.normal(size=(45, 45)),
        "hands_componentsr": rng.normal(size=(45, 45)),
        "hands_meanl": rng.normal(scale=0.2, size=45),
        "hands_meanr": rng.normal(scale=0.2, size=45),
        "hands_coeffsl": rng.normal(size=(10, 45)),
        "hands_coeffsr": rng.normal(size=(10, 45)),
    }
    return {k: (v.astype(dtype) if k not in ("kintree_table", "f") else v) for k, v in d.items()}


def write_smplh_amass_npz(path: Path, n: int = 60, seed: int = 0) -> dict:
    d = family_dict(SMPLH, n, 16, seed)
    d.update(bs_style=np.array("lbs"), bs_type=np.array("lrotmin"), gender=np.array("female"),
             J_regressor_prior=d["J_regressor"], weights_prior=d["weights"],
             vert_sym_idxs=np.arange(n))  # fmt: skip
    np.savez(path, **d)
    return d


def smplx_dict(n: int = 60, shape_cols: int = 20, seed: int = 0, dtype=np.float64) -> dict:
    d = family_dict(SMPLX, n, shape_cols, seed, dtype)
    rng = np.random.default_rng(seed + 1)
    d.update(
        lmk_faces_idx=rng.integers(0, 2 * n, size=51), lmk_bary_coords=rng.dirichlet([1, 1, 1], size=51),
        dynamic_lmk_faces_idx=rng.integers(0, 2 * n, size=(79, 17)),
        dynamic_lmk_bary_coords=rng.dirichlet([1, 1, 1], size=(79, 17)),
        vt=rng.random((n, 2)), ft=d["f"].copy(),
        joint2num=np.array({"pelvis": 0}, dtype=object), part2num=np.array({"body": 0}, dtype=object),
        allow_pickle=np.array(True),
    )  # fmt: skip
    return d


def write_smplx_npz(path: Path, n: int = 60, shape_cols: int = 20, seed: int = 0, dtype=np.float64) -> dict:
    d = smplx_dict(n, shape_cols, seed, dtype)
    np.savez(path, **d)
    return d


def write_smplx_pkl(path: Path, n: int = 60, shape_cols: int = 20, seed: int = 0, dtype=np.float64) -> dict:
    d = smplx_dict(n, shape_cols, seed, dtype)
    d = {k: (v.item() if isinstance(v, np.ndarray) and v.dtype == object else v) for k, v in d.items()}
    d["J_regressor"] = sp.csc_matrix(d["J_regressor"])
    path.write_bytes(pickle.dumps(d, protocol=2))
    return d
