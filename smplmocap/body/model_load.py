"""Body-model files in and out, and the checks a model's arrays pass: what
:meth:`smplmocap.smpl_model.SMPLModel.load`, ``from_dict``, ``to_dict``, ``save_npz`` and
``save_pkl`` do.

Reading and validating the file's content is :mod:`smplmocap.body.model_files` (the safe unpickler,
the ``.npz`` reader, :func:`~smplmocap.body.model_files.model_arrays`); this module finds the file,
turns its arrays into a model's constructor keywords, writes a model back in the official
layouts, and checks arrays handed to the constructor directly (the joint tree, the expression
blend shapes).
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._io import atomic_open
from ..errors import ModelFormatError
from ..samples import standin_body_path
from .families import BodyFamily, family_by_joints
from .model_files import ROOT_PARENT_U32, model_arrays, read_model_dict

__all__ = [
    "body_layout",
    "check_expr_dirs",
    "model_dict",
    "model_file",
    "model_keywords",
    "read_model_keywords",
    "write_npz",
    "write_pkl",
]


def model_file(path: str | os.PathLike[str] | None) -> Path:
    """The model file ``path`` names (None: the bundled stand-in body), checked to be a file.

    Raises FileNotFoundError for a missing file, :class:`ModelFormatError` for a folder.
    """
    p = standin_body_path() if path is None else Path(os.fspath(path)).expanduser()
    if not p.is_file():
        if p.is_dir():
            raise ModelFormatError(f"{p}: is a folder; give the model file itself (.pkl or .npz)")
        raise FileNotFoundError(f"body model not found: looked for {p.resolve()}")
    return p


def model_keywords(d: dict[str, Any], *, path: str | None, num_betas: int | None, num_expression: int,
                   families: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    """The constructor keywords of a model from a dict with the official keys (validated by
    :func:`~smplmocap.body.model_files.model_arrays`; a family not in ``families`` is refused)."""
    return model_arrays(d, path=path, num_betas=num_betas, num_expression=num_expression,
                        accept=tuple(families))  # fmt: skip


def read_model_keywords(path: str | os.PathLike[str] | None, *, num_betas: int | None, num_expression: int,
                        families: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    """:func:`model_file` read (never running code from it) and turned into constructor keywords."""
    p = model_file(path)
    return model_keywords(read_model_dict(p), path=str(p), num_betas=num_betas,
                          num_expression=num_expression, families=families)  # fmt: skip


def body_layout(parents: NDArray[np.int64], family: str | None) -> BodyFamily:
    """The family whose joint tree ``parents`` (J,) is: 24, 52 or 55 joints rooted at joint 0,
    every parent before its children; ``family``, when given, must name it (ValueError)."""
    k = np.arange(len(parents))
    layout = family_by_joints(len(parents)) if parents.ndim == 1 else None
    if layout is None or parents[0] != -1 or np.any(parents[1:] < 0) \
            or np.any(parents[1:] >= k[1:]):  # fmt: skip
        raise ValueError(f"parents {parents.tolist()} are not a tree of 24, 52 or 55 joints "
                         "(SMPL, SMPL+H, SMPL-X) rooted at joint 0 with every parent before its "
                         "children")  # fmt: skip
    if family is not None and family != layout.name:
        raise ValueError(f"family {family!r} does not match the {layout.num_joints} joints of "
                         f"parents ({layout.label})")  # fmt: skip
    return layout


def check_expr_dirs(expr_dirs: NDArray | None, num_vertices: int) -> None:
    """ValueError unless the expression blend shapes are None or (N, 3, E)."""
    if expr_dirs is not None and (expr_dirs.ndim != 3 or expr_dirs.shape[:2] != (num_vertices, 3)):
        raise ValueError(f"expr_dirs have shape {expr_dirs.shape}, expected ({num_vertices}, 3, E)")


def model_dict(model: Any) -> dict[str, Any]:
    """A model as the official keys (kintree_table with -1 root parent in row 0); see
    :meth:`smplmocap.smpl_model.SMPLModel.to_dict`."""
    kt = np.stack([model.parents, np.arange(model.num_joints)]).astype(np.int64)
    d: dict[str, Any] = {
        "v_template": np.asarray(model.v_template), "shapedirs": np.asarray(model.shapedirs),
        "posedirs": np.asarray(model.posedirs), "J_regressor": np.asarray(model.J_regressor),
        "weights": np.asarray(model.weights), "kintree_table": kt, "f": np.asarray(model.faces),
        "J": model._j_template.copy(), "gender": model.gender,
    }  # fmt: skip
    if model.is_standin:
        d["is_standin"] = True
        d["model_name"] = model.name
    if model.expr_dirs is not None:
        if (model.num_betas, model.num_expression) in ((10, 10), (300, 100)):
            d["shapedirs"] = np.concatenate([model.shapedirs, model.expr_dirs], axis=2)
        else:
            d["expr_dirs"] = np.asarray(model.expr_dirs)
    if model.hand_components is not None:
        for side, c in zip("lr", model.hand_components, strict=True):
            d[f"hands_components{side}"] = np.asarray(c)
    if model.hand_mean is not None:
        for side, m in zip("lr", model.hand_mean, strict=True):
            d[f"hands_mean{side}"] = np.asarray(m)
    return d


def write_npz(model: Any, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """The smplx-style ``.npz`` of a model (same keys as the official files, no pickled objects)."""
    d = model_dict(model)
    d["gender"] = np.array(model.gender)
    if "model_name" in d:
        d["model_name"] = np.array(d["model_name"])
        d["is_standin"] = np.array(True)
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        np.savez(fh, **d)
    return Path(path)


def write_pkl(model: Any, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """A pickle of a model in the official layout without chumpy: plain arrays, J_regressor as
    a scipy csc matrix, kintree_table root parent 4294967295, ``bs_style`` / ``bs_type`` strings."""
    d = model_dict(model)
    d["kintree_table"] = d["kintree_table"].astype(np.uint32)
    d["kintree_table"][0, 0] = ROOT_PARENT_U32
    d["J_regressor"] = sp.csc_matrix(d["J_regressor"].astype(np.float64))
    d["f"] = d["f"].astype(np.uint32)
    d["bs_style"] = "lbs"
    d["bs_type"] = "lrotmin"
    for k in ("v_template", "shapedirs", "posedirs", "weights", "J"):
        d[k] = d[k].astype(np.float64)
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        pickle.dump(d, fh, protocol=2)
    return Path(path)
