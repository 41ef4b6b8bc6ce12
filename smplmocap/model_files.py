"""Body-model files: the safe unpickler, reading ``.pkl`` / ``.npz`` into arrays, validation.

Model files are untrusted. Pickles are read with an unpickler that resolves only the handful of
classes that body-model files contain (NumPy arrays and dtypes, a stand-in for ``chumpy.ch.Ch``, a
stand-in for ``scipy.sparse`` matrices) and refuses everything else, naming the refused class,
before anything runs. ``chumpy`` is never imported.

:func:`read_model_dict` gives ``{key: array or str}``; :func:`model_arrays` checks the SMPL layout
and returns the keyword arguments of :class:`smplmocap.smpl_model.SMPLModel`.
"""

from __future__ import annotations

import functools
import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import ModelFormatError

__all__ = ["ROOT_PARENT_U32", "model_arrays", "read_model_dict", "safe_load_pickle"]

NUM_JOINTS = 24
NUM_POSE_FEATURES = 9 * (NUM_JOINTS - 1)  # 207
ROOT_PARENT_U32 = 4294967295  # 2**32 - 1, the root's parent in official kintree_table
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_REQUIRED_KEYS = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights",
                  "kintree_table", "f")  # fmt: skip


# --------------------------------------------------------------------------------------------
# Safe unpickling
# --------------------------------------------------------------------------------------------


class _ChumpyStandIn:
    """Receives the pickled state of a ``chumpy.ch.Ch``; the array is under ``'x'``.

    Other chumpy classes (expression nodes such as ``chumpy.ch_ops.add``) get a subclass that
    only remembers the name: their state refers to other nodes and has no values of its own.
    """

    qualname = "chumpy.ch.Ch"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _SparseStandIn:
    """Receives the pickled state of a ``scipy.sparse`` csc/csr/coo matrix (never runs scipy code)."""

    fmt = "csc"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state


def _sparse_class(fmt: str) -> type:
    return type(f"_{fmt}_matrix_standin", (_SparseStandIn,), {"fmt": fmt})


_SPARSE_CLASSES = {fmt: _sparse_class(fmt) for fmt in ("csc", "csr", "coo")}


@functools.lru_cache(maxsize=256)
def _chumpy_class(qualname: str) -> type:
    """An inert stand-in for any chumpy class: no chumpy code is imported or run."""
    return type("_ChumpyNode", (_ChumpyStandIn,), {"qualname": qualname})


def _safe_reconstructor(cls: Any, base: Any, state: Any) -> Any:
    """``copy_reg._reconstructor`` (Python 2 protocol 0/1 pickles), for stand-in classes only."""
    if base is not object or not (isinstance(cls, type) and issubclass(cls, (_ChumpyStandIn, _SparseStandIn))):
        raise pickle.UnpicklingError(f"copy_reg._reconstructor refused for {cls!r}")
    obj = cls.__new__(cls)
    obj.state = None
    return obj


def _safe_codecs_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` as Python 3 pickles of bytes (protocol < 3) use it: text codecs only."""
    if not isinstance(obj, str) or encoding.lower().replace("_", "-") not in (
        "latin1", "latin-1", "iso-8859-1", "utf-8", "utf8", "ascii",
    ):  # fmt: skip
        raise pickle.UnpicklingError(f"_codecs.encode refused for encoding {encoding!r}")
    return obj.encode(encoding, errors)


def _allowed_globals() -> dict[tuple[str, str], Any]:
    try:
        from numpy._core import multiarray as _ma
        from numpy._core import numeric as _num
    except ImportError:  # NumPy < 2
        from numpy.core import multiarray as _ma  # type: ignore[no-redef]
        from numpy.core import numeric as _num  # type: ignore[no-redef]
    table: dict[tuple[str, str], Any] = {}
    for mod in ("numpy.core", "numpy._core"):
        table[(f"{mod}.multiarray", "_reconstruct")] = _ma._reconstruct
        table[(f"{mod}.multiarray", "scalar")] = _ma.scalar
        table[(f"{mod}.numeric", "_frombuffer")] = _num._frombuffer
    table[("numpy", "ndarray")] = np.ndarray
    table[("numpy", "dtype")] = np.dtype
    table[("chumpy.ch", "Ch")] = _ChumpyStandIn
    for mod in ("scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse.csr", "scipy.sparse._csr",
                "scipy.sparse.coo", "scipy.sparse._coo"):  # fmt: skip
        fmt = mod.rsplit(".", 1)[1].lstrip("_")
        table[(mod, f"{fmt}_matrix")] = _SPARSE_CLASSES[fmt]
        table[(mod, f"{fmt}_array")] = _SPARSE_CLASSES[fmt]
    table[("copy_reg", "_reconstructor")] = _safe_reconstructor
    table[("copyreg", "_reconstructor")] = _safe_reconstructor
    # chumpy's Ch.__getstate__ copies the object's __dict__, whose _dirty_vars is a set: every
    # official file that stores an array as a Ch carries GLOBAL '__builtin__ set'. Building a
    # set or frozenset from already-unpickled items runs no code of the file's choosing.
    for mod in ("__builtin__", "builtins"):
        table[(mod, "object")] = object
        table[(mod, "set")] = set
        table[(mod, "frozenset")] = frozenset
    table[("_codecs", "encode")] = _safe_codecs_encode
    return table


class _RefusedClass(Exception):
    def __init__(self, module: str, name: str):
        super().__init__(f"{module}.{name}")
        self.qualname = f"{module}.{name}"


class _SafeUnpickler(pickle.Unpickler):
    """Resolves only the classes body-model files need; anything else stops the load at once."""

    _table = _allowed_globals()

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._table[(module, name)]
        except KeyError:
            if module.startswith("chumpy.") and module.replace(".", "").isidentifier() \
                    and name.isidentifier():  # fmt: skip
                return _chumpy_class(f"{module}.{name}")
            raise _RefusedClass(module, name) from None

    def persistent_load(self, pid: Any) -> Any:
        raise _RefusedClass("<persistent id>", repr(pid)[:40])


def safe_load_pickle(data: bytes, *, source: str = "<bytes>") -> Any:
    """Unpickle untrusted model data: NumPy arrays, chumpy ``Ch`` and scipy sparse stand-ins only.

    Python 2 pickles are read with latin-1 strings. Raises :class:`ModelFormatError` naming the
    refused class for anything outside the allow-list, before it can run.
    """
    try:
        return _SafeUnpickler(io.BytesIO(data), encoding="latin1").load()
    except _RefusedClass as exc:
        raise ModelFormatError(
            f"{source}: refused to load: the pickle asks for {exc.qualname}, which a body-model "
            "file never needs (model files are untrusted; only NumPy arrays, chumpy.ch.Ch, "
            "scipy.sparse matrices and plain containers are allowed)"
        ) from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError,
            KeyError, MemoryError, OverflowError, UnicodeDecodeError) as exc:  # fmt: skip
        raise ModelFormatError(f"{source}: not a readable model pickle ({type(exc).__name__}: {exc})") from None


#: largest dense size (elements) a sparse matrix in a model file may claim; SMPL-X's biggest
#: regressor is 55 x 10475, so this leaves room for any real body while refusing headers that
#: would make toarray() allocate gigabytes
_MAX_SPARSE_DENSE = 1 << 28


def _index_array(st: dict[str, Any], name: str) -> NDArray[np.int64]:
    a = np.asarray(st[name])
    if a.ndim != 1 or a.dtype.kind not in "iu":
        raise ValueError(f"{name} is not a 1-D integer array")
    return a.astype(np.int64, copy=False)


def _sparse_from_state(value: _SparseStandIn, key: str, source: str) -> sp.spmatrix:
    """A scipy sparse matrix from a pickled state, its structure checked before SciPy sees it.

    SciPy trusts the index arrays it is given (its compiled kernels index memory with them), so
    a corrupt file could crash the process; every index is checked against the shape first.
    """
    st = value.state
    if not isinstance(st, dict):
        raise ModelFormatError(f"{source}: {key!r} is a sparse matrix without a state dict")
    try:
        shape = tuple(int(s) for s in st.get("_shape", st.get("shape")))
        if len(shape) != 2 or min(shape) < 0 or shape[0] * shape[1] > _MAX_SPARSE_DENSE:
            raise ValueError(f"shape {shape} is not a plausible body-model matrix")
        data = np.asarray(st["data"])
        if data.ndim != 1 or data.dtype.kind not in "biuf":
            raise ValueError("data is not a 1-D array of numbers")
        if value.fmt == "coo":
            row, col = _index_array(st, "row"), _index_array(st, "col")
            if not (len(row) == len(col) == len(data)):
                raise ValueError("row, col and data differ in length")
            if row.size and (row.min() < 0 or row.max() >= shape[0] or col.min() < 0
                             or col.max() >= shape[1]):  # fmt: skip
                raise ValueError("an index lies outside the shape")
            return sp.coo_matrix((data, (row, col)), shape=shape)
        indices, indptr = _index_array(st, "indices"), _index_array(st, "indptr")
        major, minor = (shape[1], shape[0]) if value.fmt == "csc" else shape
        if len(indptr) != major + 1 or indptr[0] != 0 or indptr[-1] != len(indices) \
                or len(indices) != len(data) or np.any(np.diff(indptr) < 0):  # fmt: skip
            raise ValueError("indptr does not describe the index arrays")
        if indices.size and (indices.min() < 0 or indices.max() >= minor):
            raise ValueError("an index lies outside the shape")
        cls = sp.csc_matrix if value.fmt == "csc" else sp.csr_matrix
        return cls((data, indices, indptr), shape=shape)
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise ModelFormatError(f"{source}: {key!r} is a broken sparse matrix ({exc})") from None


def _plain(value: Any, key: str, source: str) -> Any:
    """Turn stand-ins into arrays: Ch -> its 'x', sparse -> scipy matrix; strings decoded."""
    if isinstance(value, _ChumpyStandIn):
        st = value.state
        if not isinstance(st, dict) or "x" not in st:
            return value  # an expression node: fine in a key the body does not need (see _array)
        return _plain(st["x"], key, source)
    if isinstance(value, _SparseStandIn):
        return _sparse_from_state(value, key, source)
    if isinstance(value, bytes):
        return value.decode("latin1")
    if isinstance(value, np.ndarray) and value.dtype == object:
        raise ModelFormatError(f"{source}: {key!r} is an object array, expected numbers")
    return value


# --------------------------------------------------------------------------------------------
# Reading model files into a dict of arrays
# --------------------------------------------------------------------------------------------


def _read_npz(path: Path) -> dict[str, Any]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as exc:  # object arrays need pickle: refused
        raise ModelFormatError(f"{path}: npz holds pickled objects, refused ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ModelFormatError(f"{path}: not a readable .npz file ({exc})") from None


def read_model_dict(path: Path) -> dict[str, Any]:
    """Read any supported model file into {key: array or str}, without running code from it."""
    data = path.read_bytes()
    if data[:4] == b"PK\x03\x04" or (data[:2] == b"PK" and path.suffix == ".npz"):
        raw = _read_npz(path)
    elif data[:1] == b"\x80" or path.suffix in (".pkl", ".pickle"):
        raw = safe_load_pickle(data, source=str(path))
    else:
        raise ModelFormatError(
            f"{path}: not a body-model file (expected an SMPL .pkl pickle or .npz archive)"
        )
    if not isinstance(raw, dict):
        raise ModelFormatError(f"{path}: expected a dict of model arrays, found {type(raw).__name__}")
    out: dict[str, Any] = {}
    for k, v in raw.items():
        key = k.decode("latin1") if isinstance(k, bytes) else str(k)
        out[key] = _plain(v, key, str(path))
    return out


def _to_str(value: Any) -> str:
    if isinstance(value, np.ndarray):
        value = value.item() if value.size == 1 else value.tolist()
    if isinstance(value, bytes):
        value = value.decode("latin1")
    return str(value)


def _guess_gender(path: Path | None, d: dict[str, Any]) -> str:
    if "gender" in d:
        return _to_str(d["gender"]).lower()
    name = path.name.lower() if path is not None else ""
    for g, tags in (("female", ("female", "_f_", "_f.", "smpl_f")),
                    ("male", ("_male", "male_", "_m_", "_m.", "smpl_m")),
                    ("neutral", ("neutral", "_n_", "_n."))):  # fmt: skip
        if any(t in name for t in tags):
            return g
    return "unknown"


def _array(d: dict[str, Any], key: str, source: str) -> NDArray:
    try:
        v = d[key]
    except KeyError:
        raise ModelFormatError(f"{source}: missing key {key!r} (an SMPL model needs {', '.join(_REQUIRED_KEYS)})") from None
    if isinstance(v, _ChumpyStandIn):
        raise ModelFormatError(
            f"{source}: {key!r} is a chumpy expression ({v.qualname}), not stored values; "
            "save the model with the evaluated arrays (chumpy's .r) instead"
        )
    if sp.issparse(v):
        v = v.toarray()
    try:
        a = np.asarray(v)
    except (TypeError, ValueError) as exc:
        raise ModelFormatError(f"{source}: {key!r} is not an array ({exc})") from None
    if a.dtype.kind not in "biuf":
        raise ModelFormatError(f"{source}: {key!r} has dtype {a.dtype}, expected numbers")
    return a


def _check_shape(a: NDArray, expected: tuple, key: str, source: str) -> None:
    ok = a.ndim == len(expected) and all(e is None or s == e for s, e in zip(a.shape, expected))
    if not ok:
        exp = "(" + ", ".join("*" if e is None else str(e) for e in expected) + ")"
        raise ModelFormatError(f"{source}: {key!r} has shape {a.shape}, expected {exp}")


def _identify_variant(d: dict[str, Any], source: str) -> None:
    """Refuse SMPL-H / SMPL-X / MANO files by name instead of mis-reading them."""
    kt = d.get("kintree_table")
    nj = None
    if kt is not None:
        kt = np.asarray(kt)
        if kt.ndim == 2 and kt.shape[0] == 2:
            nj = kt.shape[1]
    w = d.get("weights")
    if nj is None and w is not None and np.ndim(w) == 2:
        nj = np.shape(w)[1]
    if nj is None or nj == NUM_JOINTS:
        return
    nv = np.shape(d.get("v_template", np.zeros((0, 3))))[0]
    if nj == 52 or "hands_components" in d or "hands_mean" in d and nj != 55:
        what = "an SMPL-H model (52 joints: body plus articulated fingers)"
    elif nj == 55 or nv == 10475:
        what = "an SMPL-X model (55 joints, 10475 vertices)"
    elif nj == 16:
        what = "a MANO hand model (16 joints)"
    else:
        what = f"a model with {nj} joints"
    raise ModelFormatError(
        f"{source}: this is {what}; smplmocap drives the 24-joint SMPL body only. "
        "Use the SMPL file (basicModel_*.pkl / SMPL_*.pkl) of the same release."
    )


def _parents_from_kintree(kt: NDArray, source: str) -> NDArray[np.int64]:
    _check_shape(kt, (2, NUM_JOINTS), "kintree_table", source)
    par = kt[0].astype(np.int64)
    par[(par == ROOT_PARENT_U32) | (par == -1)] = -1
    if par[0] != -1 or np.any(par[1:] < 0) or np.any(par[1:] >= np.arange(1, NUM_JOINTS)):
        raise ModelFormatError(
            f"{source}: kintree_table parents {par.tolist()} are not a tree rooted at joint 0 "
            "with parents before children"
        )
    return par



def model_arrays(d: dict[str, Any], *, path: str | None = None, num_betas: int = 10) -> dict[str, Any]:
    """Validate a dict with the official keys; the keyword arguments of ``SMPLModel(...)``."""
    src = path or "<dict>"
    _identify_variant(d, src)
    vt = _array(d, "v_template", src)
    if vt.ndim != 2 or vt.shape[1] != 3 or vt.shape[0] < 1:
        raise ModelFormatError(f"{src}: 'v_template' has shape {vt.shape}, expected (N, 3)")
    n = vt.shape[0]
    sd = _array(d, "shapedirs", src)
    _check_shape(sd, (n, 3, None), "shapedirs", src)
    if num_betas < 0 or sd.shape[2] < num_betas:
        raise ModelFormatError(
            f"{src}: asked for num_betas={num_betas} but the file has {sd.shape[2]} shape components"
        )
    pd = _array(d, "posedirs", src)
    _check_shape(pd, (n, 3, NUM_POSE_FEATURES), "posedirs", src)
    jr = _array(d, "J_regressor", src)
    _check_shape(jr, (NUM_JOINTS, n), "J_regressor", src)
    w = _array(d, "weights", src)
    _check_shape(w, (n, NUM_JOINTS), "weights", src)
    parents = _parents_from_kintree(_array(d, "kintree_table", src), src)
    f = _array(d, "f", src)
    if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
        raise ModelFormatError(f"{src}: 'f' (faces) has shape {f.shape} dtype {f.dtype}, expected (M, 3) integers")
    if f.size and (f.min() < 0 or f.max() >= n):
        raise ModelFormatError(f"{src}: 'f' refers to vertex {int(f.max())}, the model has {n}")
    for key, a in (("v_template", vt), ("shapedirs", sd), ("posedirs", pd), ("J_regressor", jr), ("weights", w)):
        if not np.all(np.isfinite(a)):
            raise ModelFormatError(f"{src}: {key!r} holds NaN or infinite values")
        # the model computes in float32 by default: a value past its range would become inf
        if a.size and np.abs(a).max() > _FLOAT32_MAX:
            raise ModelFormatError(f"{src}: {key!r} holds values beyond float32's range "
                                   f"({float(np.abs(a).max()):.3g}), expected a body model in metres")
    is_standin = bool(np.asarray(d["is_standin"]).item()) if "is_standin" in d else False
    model_name = _to_str(d["model_name"]) if "model_name" in d else None
    return {
        "v_template": vt, "shapedirs": sd[:, :, :num_betas], "posedirs": pd, "J_regressor": jr, "weights": w,
        "parents": parents, "faces": f, "gender": _guess_gender(Path(src) if path else None, d),
        "path": path, "is_standin": is_standin, "model_name": model_name,
    }  # fmt: skip
