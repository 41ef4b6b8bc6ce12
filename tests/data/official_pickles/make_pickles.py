# -*- coding: utf-8 -*-
"""Write tiny SMPL model pickles the way the official files were written: by chumpy itself.

The official SMPL files (SMPL 1.0 ``basicModel_{f,m}_lbs_10_207_0_v1.0.0.pkl``, SMPL 1.1
``SMPL_{NEUTRAL,MALE,FEMALE}.pkl`` with 300 betas, SMPLify's ``basicModel_neutral_lbs_10_207_0
_v1.0.0.pkl``) are Python 2 pickles (protocol 2) of a dict holding real ``chumpy.ch.Ch`` objects,
a real ``scipy.sparse.csc_matrix`` and NumPy arrays. This script makes files of the same layout
with small meshes (8 vertices, SMPL's 24 joints), pickling *real* objects of those libraries, so
the project's reader is tested on what those libraries emit, not on what the project thinks they
emit. Beside each ``NAME.pkl`` it writes ``NAME.expected.npz``: every array as the writing
library itself reports it (``Ch.r`` for chumpy objects, ``toarray()`` for sparse matrices).

It runs under two toolchains, and the files of both are committed (tests never need chumpy):

* Python 2.7 with the original ``chumpy`` 0.70, NumPy 1.16 and SciPy 1.2: the toolchain of the
  official files. Writes ``py2_*``: module paths ``numpy.core.multiarray`` and
  ``scipy.sparse.csc``, Python 2 byte strings, ``copy_reg``/``__builtin__`` names::

      pip2 install --target /tmp/py27pkgs numpy==1.16.6 scipy==1.2.3 chumpy==0.70
      PYTHONPATH=/tmp/py27pkgs python2.7 tests/data/official_pickles/make_pickles.py

* Python 3 with ``chumpy-fork`` (the maintained fork, importable as ``chumpy_fork``), a current
  NumPy (``numpy._core``) and SciPy (``scipy.sparse._csc``), pickled with protocol 2 and
  ``fix_imports=True`` (Python 2 names ``__builtin__`` and ``copy_reg``). Writes ``py3_*``::

      pip install chumpy-fork
      python tests/data/official_pickles/make_pickles.py

The arrays come from ``numpy.random.RandomState`` (a stream NumPy keeps stable across versions)
and the stand-in body's joints, so both toolchains write the same numbers.
"""

from __future__ import print_function

import inspect
import os
import pickle
import sys

import numpy as np
import scipy.sparse as sp

if sys.version_info[0] >= 3:
    # chumpy-fork still calls inspect.getargspec, removed in Python 3.11
    if not hasattr(inspect, "getargspec"):
        inspect.getargspec = inspect.getfullargspec
    import chumpy_fork as chumpy
    import chumpy_fork.ch as _ch_module

    # Official files name the class chumpy.ch.Ch; the fork's real class is pickled under that
    # name (its own __reduce_ex__ and __getstate__ still write everything else).
    _ch_module.Ch.__module__ = "chumpy.ch"
    sys.modules["chumpy"] = chumpy
    sys.modules["chumpy.ch"] = _ch_module
    PREFIX = "py3_"
else:
    import chumpy

    PREFIX = "py2_"

HERE = os.path.dirname(os.path.abspath(__file__))

#: SMPL's kinematic tree (parent of each of the 24 joints; the root's is 2**32 - 1 in the files)
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]

#: rest joints of a humanoid (metres, Y-up, pelvis near the origin), from the bundled stand-in body
JOINTS = np.array([
    [0.0, -0.223, 0.028], [0.069, -0.314, 0.023], [-0.069, -0.314, 0.023], [0.0, -0.114, 0.002],
    [0.104, -0.693, 0.016], [-0.104, -0.693, 0.016], [0.0, 0.021, 0.003], [0.09, -1.091, -0.028],
    [-0.09, -1.091, -0.028], [0.0, 0.074, 0.028], [0.12, -1.144, 0.094], [-0.12, -1.144, 0.094],
    [0.0, 0.288, -0.015], [0.08, 0.196, -0.009], [-0.08, 0.196, -0.009], [0.0, 0.353, 0.037],
    [0.174, 0.226, -0.019], [-0.174, 0.226, -0.019], [0.43, 0.212, -0.042], [-0.43, 0.212, -0.042],
    [0.683, 0.221, -0.046], [-0.683, 0.221, -0.046], [0.767, 0.214, -0.058],
    [-0.767, 0.214, -0.058],
])

#: the 8 vertices sit at these joints (head, wrists, ankles, pelvis, shoulders), slightly offset
LANDMARKS = [15, 20, 21, 7, 8, 0, 16, 17]
FACES = [[5, 3, 4], [5, 6, 7], [6, 0, 7], [6, 1, 0], [7, 0, 2], [5, 6, 3], [5, 4, 7], [1, 6, 5]]


#: SMPL-H (MANO site): SMPL's first 22 joints, then 3 joints for each of 5 fingers per hand
SMPLH_PARENTS = PARENTS[:22] + [
    p for wrist in (20, 21) for f in range(5) for p in (wrist, 22 + 15 * (wrist - 20) + 3 * f,
                                                         23 + 15 * (wrist - 20) + 3 * f)
]  # fmt: skip


def smplh_joints():
    """(52, 3) rest joints: SMPL's body, fingers spread from the wrists."""
    out = list(JOINTS[:22])
    for wrist, side in ((20, 1.0), (21, -1.0)):
        for f in range(5):
            for k in range(3):
                out.append(JOINTS[wrist] + [side * 0.03 * (k + 1), 0.0, 0.02 * (f - 2)])
    return np.array(out)


#: MANO's right hand: the wrist, then 3 joints for each of 5 fingers
MANO_PARENTS = [-1] + [p for f in range(5) for p in (0, 1 + 3 * f, 2 + 3 * f)]


def arrays(num_betas, seed, parents=PARENTS, joints=JOINTS):
    """The model's numbers: a dict of float64/uint32 arrays in the official shapes."""
    rs = np.random.RandomState(seed)
    n, nj = len(LANDMARKS), len(parents)
    v_template = JOINTS[LANDMARKS] + rs.uniform(-0.02, 0.02, size=(n, 3))
    # joint regressor: affine weights (rows sum to 1) reproducing the humanoid joints exactly
    aug = np.hstack([v_template, np.ones((n, 1))])  # (N, 4)
    rhs = np.hstack([joints, np.ones((nj, 1))])  # (J, 4)
    j_regressor = rhs.dot(np.linalg.pinv(aug))  # (24, N) minimal-norm solution
    j_regressor[np.abs(j_regressor) < 1e-3] = 0.0
    weights = np.zeros((n, nj))
    for i, k in enumerate(LANDMARKS):
        k = k % nj  # a hand model has fewer joints than the landmarks name
        weights[i, k] = 0.7
        weights[i, max(parents[k], 0)] += 0.3
    kintree = np.array([parents, list(range(nj))], dtype=np.int64)
    kintree[0, 0] = 4294967295
    return {
        "v_template": v_template,
        "shapedirs": rs.normal(scale=0.01, size=(n, 3, num_betas)),
        "posedirs": rs.normal(scale=0.002, size=(n, 3, 9 * (nj - 1))),
        "J_regressor": j_regressor,
        "weights": weights,
        "kintree_table": kintree.astype(np.uint32),
        "f": np.array(FACES, dtype=np.uint32),
        "J": j_regressor.dot(v_template),
    }


def layout(name, a):
    """The dict of one official layout: which keys are chumpy, sparse or plain, and the extras."""
    rs = np.random.RandomState(7)
    d = dict(a)
    d["shapedirs"] = chumpy.array(a["shapedirs"])
    d["J_regressor"] = sp.csc_matrix(a["J_regressor"])
    d["bs_style"] = "lbs"  # Python 2 str: byte strings in the py2_ files
    d["bs_type"] = "lrotmin"
    if name in ("smpl10", "smpl11"):
        d["J_regressor_prior"] = sp.csc_matrix(np.abs(a["J_regressor"]) > 0.1, dtype=np.float64)
        d["weights_prior"] = a["weights"] + rs.uniform(0, 0.01, size=a["weights"].shape)
        d["vert_sym_idxs"] = np.array([0, 2, 1, 4, 3, 5, 7, 6], dtype=np.int64)
        d["pose_training_info"] = {  # a plain dict with NumPy scalars, a set and a frozenset
            "num_subjects": np.int64(1), "mean_error": np.float64(0.125), "data_set": "fixture",
            "tags": ["a", "b"], "subjects": set(["s1"]), "frozen": frozenset([1, 2]),
        }  # fmt: skip
    if name == "smplify_neutral":
        d["cocoplus_regressor"] = sp.csr_matrix(a["J_regressor"][:19])
        if hasattr(sp, "csc_array"):  # SciPy's newer sparse arrays
            d["J_regressor_prior"] = sp.csc_array(a["J_regressor"])
    if name == "mano_right":  # MANO_RIGHT.pkl: one hand, hand PCA without the l/r suffix
        d["hands_components"] = rs.normal(size=(45, 45))
        d["hands_mean"] = rs.normal(scale=0.1, size=45)
        d["hands_coeffs"] = rs.normal(size=(3, 45))
    if name == "mano_smplh":  # SMPL-H as the MANO site ships it: hand PCA beside the body
        for side in "lr":
            d["hands_components" + side] = rs.normal(size=(45, 45))
            d["hands_mean" + side] = rs.normal(scale=0.1, size=45)
            d["hands_coeffs" + side] = rs.normal(size=(3, 12))
    if name in ("posed_extras", "expression_template"):
        # a model saved from a live chumpy session: its parameters, and derived expressions
        betas = chumpy.zeros(a["shapedirs"].shape[2])
        d["betas"], d["pose"], d["trans"] = betas, chumpy.zeros(72), chumpy.zeros(3)
        d["v_shaped"] = d["shapedirs"].dot(betas) + a["v_template"]  # chumpy expression nodes
    if name == "expression_template":  # a key the body needs holds an expression, not values
        d["v_template"] = chumpy.array(a["v_template"]) * 1.0
    if name == "all_ch":  # every array a chumpy object
        for k in ("posedirs", "v_template", "J", "weights"):
            d[k] = chumpy.array(a[k])
    return d


def expected(d):
    """Every array as the writing library reports it."""
    out = {}
    for k, v in d.items():
        if type(v) is chumpy.Ch:  # a stored array (expression nodes hold no values)
            out[k] = np.asarray(v.r)
        elif sp.issparse(v):
            out[k] = v.toarray()
        elif isinstance(v, np.ndarray):
            out[k] = v
        elif isinstance(v, str):
            out[k] = np.array(v)
    return out


LAYOUTS = {"smpl10": (10, 1), "smpl11": (300, 2), "smplify_neutral": (10, 3), "all_ch": (10, 4),
           "mano_smplh": (10, 5), "posed_extras": (10, 6), "expression_template": (10, 7),
           "mano_right": (10, 8)}  # fmt: skip
#: written by the Python 2 toolchain only (the MANO site's files are Python 2 pickles; chumpy's
#: expression classes would carry the fork's module name under Python 3)
PY2_ONLY = ("mano_smplh", "posed_extras", "expression_template", "mano_right")


def main():
    for name, (num_betas, seed) in sorted(LAYOUTS.items()):
        if name in PY2_ONLY and PREFIX != "py2_":
            continue
        if name == "mano_smplh":
            a = arrays(num_betas, seed, SMPLH_PARENTS, smplh_joints())
        elif name == "mano_right":
            a = arrays(num_betas, seed, MANO_PARENTS, JOINTS[[21] * 16] + 0.01 * np.arange(16)[:, None])
        else:
            a = arrays(num_betas, seed)
        d = layout(name, a)
        base = os.path.join(HERE, PREFIX + name)
        with open(base + ".pkl", "wb") as fh:
            if sys.version_info[0] >= 3:
                pickle.dump(d, fh, protocol=2, fix_imports=True)
            else:  # cPickle, as the official files were written
                import cPickle

                cPickle.dump(d, fh, protocol=2)
        np.savez(base + ".expected.npz", **expected(d))
        print("wrote", base + ".pkl", os.path.getsize(base + ".pkl"), "bytes")


if __name__ == "__main__":
    main()
