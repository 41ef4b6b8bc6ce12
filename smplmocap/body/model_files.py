"""Body-model files: the safe unpickler, reading ``.pkl`` / ``.npz`` into arrays, validation.

Model files are untrusted. Pickles are read with an unpickler that resolves only the handful of
classes that body-model files contain (NumPy arrays and dtypes, a stand-in for ``chumpy.ch.Ch``, a
stand-in for ``scipy.sparse`` matrices) and refuses everything else, naming the refused class,
before anything runs. ``chumpy`` is never imported. NumPy never sees a file's dtype or array
state: each dtype, array and scalar is checked part by part and made afresh from those parts.

:func:`read_model_dict` gives ``{key: array or str}``; :func:`model_arrays` checks the SMPL, SMPL+H or SMPL-X layout
and returns the keyword arguments of :class:`smplmocap.smpl_model.SMPLModel`.
"""

from __future__ import annotations

import functools
import io
import math
import pickle
import pickletools
import re
import struct
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._npz import read_npz
from ..errors import ModelFormatError
from .families import FAMILIES, BodyFamily, family_by_joints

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


def _text_keys(state: Any) -> Any:
    """A state dict with Python 2 byte-string keys (read as bytes) keyed by text."""
    if not isinstance(state, dict):
        return state
    return {(k.decode("latin1") if isinstance(k, bytes) else k): v for k, v in state.items()}


class _ChumpyStandIn:
    """Receives the pickled state of a ``chumpy.ch.Ch``; the array is under ``'x'``.

    Other chumpy classes (expression nodes such as ``chumpy.ch_ops.add``) get a subclass that
    only remembers the name: their state refers to other nodes and has no values of its own.
    """

    qualname = "chumpy.ch.Ch"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = _text_keys(state)


class _SparseStandIn:
    """Receives the pickled state of a ``scipy.sparse`` csc/csr/coo matrix (never runs scipy code)."""

    fmt = "csc"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = _text_keys(state)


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


def _items_of(kind: type) -> Any:
    """``set`` / ``frozenset`` as Python 2 pickles call them: from a list (or nothing), never from
    an array (iterating one makes a Python object of every element)."""

    def make(items: Any = ()) -> Any:
        if type(items) not in (list, tuple):
            raise pickle.UnpicklingError(f"{kind.__name__}() of a {type(items).__name__} refused")
        return kind(items)

    return make


_SET, _FROZENSET = _items_of(set), _items_of(frozenset)


def _empty_bytes() -> bytes:
    """``bytes()``: how Python 3 pickles b'' (an empty array's data) under protocol 2; no arguments."""
    return b""


class _NDArrayName:
    """What ``GLOBAL numpy ndarray`` resolves to: a name to pass to ``_reconstruct``, not callable."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "numpy.ndarray"


_NDARRAY = _NDArrayName()


def _allowed_globals() -> dict[tuple[str, str], Any]:
    table: dict[tuple[str, str], Any] = {("numpy", "ndarray"): _NDARRAY, ("chumpy.ch", "Ch"): _ChumpyStandIn}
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
        table[(mod, "set")] = _SET
        table[(mod, "frozenset")] = _FROZENSET
        table[(mod, "bytes")] = _empty_bytes
    table[("_codecs", "encode")] = _safe_codecs_encode
    return table


# ---- NumPy objects, built from checked parts ---------------------------------------------
#
# NumPy pickles a dtype as dtype('f8', False, True) + BUILD (byte order, subarray, fields,
# element size, alignment, flags), an array as _reconstruct(ndarray, (0,), b'b') + BUILD
# (shape, dtype, order, bytes), a scalar as scalar(dtype, bytes) and, under protocol 5, an
# array as _frombuffer(bytes, dtype, shape, order). NumPy's own dtype and array __setstate__
# trust that state: a file can set the "holds Python references" flag on a uint32, or give
# an element size its type does not have, and NumPy's internals break (internal errors at
# garbage collection, SystemError, a crash at exit). So no file data reaches those setters:
# each part is compared with what NumPy writes for a plain dtype, and the objects are made
# afresh by np.dtype(type string) and np.frombuffer. A part that does not pass becomes a
# _Refused marker, and the load ends in an error naming the model key it sits under.

#: the dtypes a model array may have, as NumPy's pickles name them (the byte order comes in
#: the state): booleans, integers, floats, complex numbers, byte and Unicode text
_PLAIN_TYPE = re.compile(r"b1|[iu][1248]|f[248]|c(?:8|16)|[SU][1-9][0-9]{0,5}")
MAX_ARRAY_DIMS = 32
#: the items of NumPy's dtype state (version 3), for the messages
_DTYPE_STATE = ("version", "byte order", "subarray", "field names", "fields", "element size",
                "alignment", "flags")  # fmt: skip


class _Refused:
    """Stands where a file described a dtype, array or scalar that is not plain NumPy data.

    Inert and, like an array, unhashable; :func:`safe_load_pickle` raises for it once the
    load ends, naming the model key it sits under.
    """

    __slots__ = ("reason",)
    __hash__ = None  # type: ignore[assignment]

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def __repr__(self) -> str:
        return f"<refused: {self.reason}>"


class _Pending:
    """A dtype or array between its REDUCE and its BUILD; BUILD puts the real object in its place."""

    __slots__ = ("result", "type_str")
    __hash__ = None  # type: ignore[assignment]

    def __init__(self, type_str: str | None = None) -> None:
        self.type_str = type_str  # a dtype: its checked type string ('f8', 'U3'); an array: None
        self.result: Any = None


def _text(value: Any) -> str | None:
    """A short name as a pickle holds it: text, or a Python 2 string read as bytes."""
    if type(value) is bytes:
        return value.decode("latin1")
    return value if type(value) is str else None


def _is_bit(value: Any) -> bool:
    """True/False as Python 3 (bool) or Python 2's NumPy (the integers 0 and 1) pickle it."""
    return type(value) is bool or (type(value) is int and value in (0, 1))


def _describe(value: Any) -> str:
    """A short, safe description of a value from the file (no deep or huge repr)."""
    plain = (str, bytes, float, bool, type(None))
    if type(value) is int:
        return repr(value) if value.bit_length() <= 64 else "a very large integer"
    if isinstance(value, plain):
        text = repr(value)
        return text if len(text) <= 40 else text[:37] + "..."
    if type(value) is tuple and len(value) <= 8 and all(
        isinstance(v, plain) or (type(v) is int and v.bit_length() <= 64) for v in value
    ):  # fmt: skip
        text = repr(value)
        return text if len(text) <= 60 else text[:57] + "..."
    if isinstance(value, np.dtype):
        return f"dtype {value}"
    if isinstance(value, _Pending):
        return "a NumPy object without its state"
    if isinstance(value, _Refused):
        return "a refused NumPy object"
    return f"a {type(value).__name__}"


@functools.lru_cache(maxsize=64)
def _plain_dtype(type_str: str, order: str) -> tuple[np.dtype, tuple]:
    """The plain dtype of a checked type string in a byte order, and the state NumPy pickles for it."""
    base = np.dtype(type_str)
    dt = base if order == "|" else base.newbyteorder(order)
    return dt, dt.__reduce__()[2]


def _is_plain(dt: np.dtype) -> bool:
    """A dtype as :func:`_plain_dtype` makes them (checked again wherever one is used)."""
    name = dt.str
    return (dt.fields is None and dt.subdtype is None and dt.metadata is None
            and _PLAIN_TYPE.fullmatch(name[1:]) is not None and name[0] in "<>|"
            and _plain_dtype(name[1:], name[0])[0] == dt and dt.flags == np.dtype(name).flags)  # fmt: skip


def _buffer_bytes(raw: Any) -> bytes | bytearray | None:
    """An array's bytes as pickles hold them: bytes, a protocol-5 bytearray or memoryview, or
    (a Python 2 file read with encoding="latin1") text standing for bytes."""
    if type(raw) in (bytes, bytearray):
        return raw
    if type(raw) is str:
        try:
            return raw.encode("latin1")
        except UnicodeEncodeError:
            return None
    if type(raw) is memoryview:
        return raw.tobytes()
    return None


class _RefusedClass(Exception):
    def __init__(self, module: str, name: str):
        super().__init__(f"{module}.{name}")
        self.qualname = f"{module}.{name}"


#: the NumPy callables of NumPy's pickles: each resolves to a method of the unpickler below
_NUMPY_CALLS = {("numpy", "dtype"): "_np_dtype"}
for _mod in ("numpy.core", "numpy._core"):
    _NUMPY_CALLS[(f"{_mod}.multiarray", "_reconstruct")] = "_np_reconstruct"
    _NUMPY_CALLS[(f"{_mod}.multiarray", "scalar")] = "_np_scalar"
    _NUMPY_CALLS[(f"{_mod}.numeric", "_frombuffer")] = "_np_frombuffer"


class _SafeUnpickler(pickle._Unpickler):  # type: ignore[name-defined]
    """Resolves only the classes body-model files need; anything else stops the load at once.

    This is Python's own unpickler in Python (``pickle._Unpickler``), not the C one, because
    its opcode table can be extended: BUILD on a NumPy placeholder builds the dtype or array
    from checked parts and puts it in the placeholder's place, on the stack and (through the
    GET opcodes) wherever the memo refers to it. BUILD on anything else that is not one of the
    stand-ins is refused: nothing in a model file sets state on other objects.
    """

    _table = _allowed_globals()
    dispatch: ClassVar[dict[int, Any]] = dict(pickle._Unpickler.dispatch)  # type: ignore[attr-defined]

    def __init__(self, file: io.BytesIO, *, encoding: str) -> None:
        super().__init__(file, encoding=encoding)
        self.refused: list[_Refused] = []
        self.pending: list[_Pending] = []

    def find_class(self, module: str, name: str) -> Any:
        method = _NUMPY_CALLS.get((module, name))
        if method is not None:
            return getattr(self, method)
        try:
            return self._table[(module, name)]
        except KeyError:
            if module.startswith("chumpy.") and module.replace(".", "").isidentifier() \
                    and name.isidentifier():  # fmt: skip
                return _chumpy_class(f"{module}.{name}")
            raise _RefusedClass(module, name) from None

    def persistent_load(self, pid: Any) -> Any:
        raise _RefusedClass("<persistent id>", repr(pid)[:40])

    # ---- the NumPy callables ----------------------------------------------------------------

    def _refuse(self, reason: str) -> _Refused:
        marker = _Refused(reason)
        self.refused.append(marker)
        return marker

    def _np_dtype(self, *args: Any) -> _Pending | _Refused:
        """``numpy.dtype(type, align, copy)``: the type string checked; the state comes by BUILD."""
        if not 1 <= len(args) <= 3:
            return self._refuse(f"numpy.dtype is called with {len(args)} arguments, NumPy writes 3")
        type_str = _text(args[0])
        if type_str is None or _PLAIN_TYPE.fullmatch(type_str) is None:
            return self._refuse(f"its dtype {_describe(args[0])} is not a plain numeric, boolean or "
                                "text type")  # fmt: skip
        # official Python 2 files pass the integer 0 (NumPy 1.x wrote ints), Python 3 False
        if len(args) > 1 and not (args[1] is False or (type(args[1]) is int and args[1] == 0)):
            return self._refuse(f"its dtype {type_str} has align={_describe(args[1])}, expected False or 0")
        if len(args) > 2 and not _is_bit(args[2]):
            return self._refuse(f"its dtype {type_str} has copy={_describe(args[2])}, expected True or 1")
        pending = _Pending(type_str)
        self.pending.append(pending)
        return pending

    def _dtype_from_state(self, type_str: str, state: Any) -> np.dtype | _Refused:
        if type(state) is not tuple or len(state) != len(_DTYPE_STATE):
            return self._refuse(f"its dtype {type_str} has the state {_describe(state)}, expected "
                                f"NumPy's {len(_DTYPE_STATE)} items")  # fmt: skip
        order = _text(state[1])
        if order not in ("<", ">", "|"):
            return self._refuse(f"its dtype {type_str} has byte order {_describe(state[1])}")
        dt, expected = _plain_dtype(type_str, order)
        for what, got, want in zip(_DTYPE_STATE, (state[0], order, *state[2:]), expected):
            if type(got) is not type(want) or got != want:
                return self._refuse(f"its dtype {dt} has {what} {_describe(got)} in its state, "
                                    f"NumPy writes {want!r} for a plain {dt}")  # fmt: skip
        return dt

    def _np_reconstruct(self, subtype: Any, shape: Any, code: Any) -> _Pending | _Refused:
        # NumPy pickles an array as _reconstruct(ndarray, (0,), b'b') and then BUILD; the
        # class is only ever an argument there. Handing out numpy.ndarray itself would let a
        # file REDUCE ndarray(shape, dtype, buffer, offset, strides): a view of a few bytes
        # with zero strides that claims a million vertices.
        if subtype is not _NDARRAY:
            raise pickle.UnpicklingError("numpy _reconstruct is only allowed for numpy.ndarray")
        if not (type(shape) is tuple and len(shape) == 1 and type(shape[0]) is int and shape[0] == 0) \
                or _text(code) != "b":  # fmt: skip
            return self._refuse(f"numpy _reconstruct is called with {_describe(shape)}, {_describe(code)}; "
                                "NumPy writes (0,), b'b'")  # fmt: skip
        pending = _Pending()
        self.pending.append(pending)
        return pending

    def _array_from_state(self, state: Any) -> NDArray | _Refused:
        if type(state) is not tuple or len(state) != 5 or type(state[0]) is not int or state[0] != 1:
            return self._refuse(f"its array state is {_describe(state)}, expected NumPy's "
                                "(1, shape, dtype, is_fortran, bytes)")  # fmt: skip
        _, shape, dt, fortran, raw = state
        if not _is_bit(fortran):
            return self._refuse(f"its array order flag is {_describe(fortran)}, expected True or False")
        # NumPy's __setstate__ hands back a big-endian array in native order (_frombuffer does not)
        return self._array(dt, shape, bool(fortran), raw, native=True)

    def _array(self, dt: Any, shape: Any, fortran: bool, raw: Any, *, native: bool = False) -> NDArray | _Refused:
        """An array of a checked dtype and shape from exactly the bytes they take (copied).

        native : give it in the machine's byte order (the values kept), as NumPy's own
        ``ndarray.__setstate__`` does.
        """
        if isinstance(dt, _Refused):
            return dt
        if not (isinstance(dt, np.dtype) and _is_plain(dt)):
            return self._refuse(f"its array has {_describe(dt)} where NumPy writes a dtype")
        if type(shape) is not tuple or len(shape) > MAX_ARRAY_DIMS \
                or not all(type(n) is int and n >= 0 for n in shape):  # fmt: skip
            return self._refuse(f"its array shape {_describe(shape)} is not a tuple of at most "
                                f"{MAX_ARRAY_DIMS} sizes")  # fmt: skip
        # bounds the shape of an empty array too, whose bytes do not
        if math.prod(n for n in shape if n) * dt.itemsize > MAX_MODEL_FILE_BYTES:
            return self._refuse(f"its array claims a shape of {len(shape)} dimensions of {dt} beyond any "
                                "body model")  # fmt: skip
        data = _buffer_bytes(raw)
        if data is None:
            return self._refuse(f"its array data is {_describe(raw)}, expected bytes")
        need = math.prod(shape) * dt.itemsize
        if len(data) != need:
            return self._refuse(f"its array data holds {len(data):,} bytes; shape {shape} of {dt} "
                                f"takes {need:,}")  # fmt: skip
        order = "F" if fortran else "C"
        if need == 0:  # (a reshaped empty buffer would have zero strides)
            return np.empty(shape, dtype=dt.newbyteorder("=") if native else dt, order=order)
        array = np.frombuffer(data, dtype=dt).reshape(shape, order=order)
        if native and not dt.isnative:
            return array.astype(dt.newbyteorder("="), order="K")
        return array.copy(order="K")

    def _np_scalar(self, *args: Any) -> np.generic | _Refused:
        """``multiarray.scalar(dtype, bytes)``: a NumPy scalar from exactly ``itemsize`` bytes."""
        if len(args) != 2:
            return self._refuse(f"numpy scalar is called with {len(args)} arguments, NumPy writes 2")
        dt, raw = args
        if isinstance(dt, _Refused):
            return dt
        if not (isinstance(dt, np.dtype) and _is_plain(dt)):
            return self._refuse(f"its scalar has {_describe(dt)} where NumPy writes a dtype")
        data = _buffer_bytes(raw)
        if data is None or len(data) != dt.itemsize:
            got = f"{len(data):,} bytes" if data is not None else _describe(raw)
            return self._refuse(f"its {dt} scalar holds {got}, expected {dt.itemsize} bytes")
        return np.frombuffer(data, dtype=dt)[0]

    def _np_frombuffer(self, *args: Any) -> NDArray | _Refused:
        """``numeric._frombuffer(bytes, dtype, shape, order)`` (protocol 5)."""
        if len(args) != 4:
            return self._refuse(f"numpy _frombuffer is called with {len(args)} arguments, NumPy writes 4")
        raw, dt, shape, order = args
        if _text(order) not in ("C", "F"):
            return self._refuse(f"its array order is {_describe(order)}, expected 'C' or 'F'")
        return self._array(dt, shape, _text(order) == "F", raw)

    # ---- opcodes ------------------------------------------------------------------------------

    def load_build(self) -> None:
        stack = self.stack
        state = stack.pop()
        inst = stack[-1]
        if isinstance(inst, (_ChumpyStandIn, _SparseStandIn)):
            inst.__setstate__(state)
        elif isinstance(inst, _Pending):
            if inst.result is not None:
                stack[-1] = self._refuse("the state of one of its NumPy objects is set twice")
            else:
                inst.result = (self._array_from_state(state) if inst.type_str is None
                               else self._dtype_from_state(inst.type_str, state))  # fmt: skip
                stack[-1] = inst.result
        elif isinstance(inst, (np.ndarray, np.generic, np.dtype)):
            stack[-1] = self._refuse(f"the state of one of its NumPy {type(inst).__name__} objects is set twice")
        elif not isinstance(inst, _Refused):
            raise pickle.UnpicklingError(f"BUILD (setting the state) of {type(inst).__name__} refused")

    dispatch[pickle.BUILD[0]] = load_build

    def _resolve_top(self) -> None:
        """A memo reference to a placeholder stands for what its BUILD made."""
        top = self.stack[-1]
        if isinstance(top, _Pending):
            self.stack[-1] = top.result if top.result is not None else self._refuse(
                "it refers to one of its NumPy objects before that object's state")  # fmt: skip

    def load_get(self) -> None:
        pickle._Unpickler.load_get(self)  # type: ignore[attr-defined]
        self._resolve_top()

    def load_binget(self) -> None:
        pickle._Unpickler.load_binget(self)  # type: ignore[attr-defined]
        self._resolve_top()

    def load_long_binget(self) -> None:
        pickle._Unpickler.load_long_binget(self)  # type: ignore[attr-defined]
        self._resolve_top()

    def load_dup(self) -> None:
        pickle._Unpickler.load_dup(self)  # type: ignore[attr-defined]
        self._resolve_top()

    # The C unpickler insists on a tuple of arguments; Python's would unpack any iterable (a
    # large array into millions of scalars)
    def load_reduce(self) -> None:
        if type(self.stack[-1]) is not tuple:
            raise pickle.UnpicklingError("REDUCE arguments are not a tuple")
        pickle._Unpickler.load_reduce(self)  # type: ignore[attr-defined]

    def load_newobj(self) -> None:
        if type(self.stack[-1]) is not tuple:
            raise pickle.UnpicklingError("NEWOBJ arguments are not a tuple")
        pickle._Unpickler.load_newobj(self)  # type: ignore[attr-defined]

    def load_newobj_ex(self) -> None:
        if type(self.stack[-1]) is not dict or type(self.stack[-2]) is not tuple:
            raise pickle.UnpicklingError("NEWOBJ_EX arguments are not a tuple and a dict")
        pickle._Unpickler.load_newobj_ex(self)  # type: ignore[attr-defined]

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex
    dispatch[pickle.GET[0]] = load_get
    dispatch[pickle.BINGET[0]] = load_binget
    dispatch[pickle.LONG_BINGET[0]] = load_long_binget
    dispatch[pickle.DUP[0]] = load_dup


def _find_refused(root: Any, bad: dict[int, str]) -> str | None:
    """The reason of the first refused or unfinished NumPy object reachable from ``root``."""
    seen: set[int] = set()
    todo = [root]
    while todo:
        value = todo.pop()
        if id(value) in bad:
            return bad[id(value)]
        if id(value) in seen:
            continue
        seen.add(id(value))
        if isinstance(value, dict):
            todo.extend(value.values())
            todo.extend(value.keys())
        elif isinstance(value, (list, tuple, set, frozenset)):
            todo.extend(value)
        elif isinstance(value, (_ChumpyStandIn, _SparseStandIn)):
            todo.append(value.state)
    return None


def _refusal(obj: Any, unpickler: _SafeUnpickler, source: str) -> ModelFormatError | None:
    """The error for a load that met a refused NumPy object, naming the model key it is under."""
    bad = {id(m): m.reason for m in unpickler.refused}
    bad.update((id(p), "one of its NumPy objects has no state") for p in unpickler.pending if p.result is None)
    if not bad:
        return None
    if isinstance(obj, dict):
        for key, value in obj.items():
            reason = _find_refused(value, bad)
            if reason is not None:
                name = key.decode("latin1") if isinstance(key, bytes) else key
                return ModelFormatError(
                    f"{source}: {_describe(name)}: refused to load: {reason} (model files are untrusted; "
                    "an array must be a plain numeric, boolean or text NumPy array as NumPy pickles it)"
                )
    reason = bad.get(id(obj)) or next(iter(bad.values()))
    return ModelFormatError(f"{source}: not a readable model pickle ({reason})")


#: Limits on a model pickle's opcode stream, checked before anything is unpickled. Real body-model
#: files nest a few levels deep (dict -> chumpy object -> state dict -> array) and Python's
#: pickler puts at most 1000 items of a container on the stack at once; these bounds are far
#: above that and stop deep-nesting and memo-size attacks (one LONG_BINPUT could otherwise make
#: the unpickler allocate a memo of 2**32 slots).
MAX_PICKLE_MARKS = 64
MAX_PICKLE_STACK = 10_000
MAX_PICKLE_OPCODES = 5_000_000
_NO_OPCODES = {"PERSID", "BINPERSID", "EXT1", "EXT2", "EXT4"}  # other tables, never in a model


_OPCODES = {ord(op.code): op for op in pickletools.opcodes}
_LENGTH_PREFIX = {pickletools.TAKEN_FROM_ARGUMENT1: ("<B", 1), pickletools.TAKEN_FROM_ARGUMENT4: ("<i", 4),
                  pickletools.TAKEN_FROM_ARGUMENT4U: ("<I", 4), pickletools.TAKEN_FROM_ARGUMENT8U: ("<Q", 8)}  # fmt: skip


def _prescan(data: bytes, source: str) -> None:
    """Walk the opcode stream (no object is built) and refuse what no model file contains.

    Arguments are skipped by their length, not decoded (``pickletools.genops`` would decode
    every array's bytes as text), so this costs a small fraction of the unpickling itself.
    """

    def unreadable(why: str) -> ModelFormatError:
        return ModelFormatError(f"{source}: not a readable model pickle ({why})")

    depth, marks, ops, pos, end = 0, [], 0, 0, len(data)
    while True:
        if pos >= end:
            raise unreadable("truncated: no STOP opcode")
        start = pos
        op = _OPCODES.get(data[pos])
        if op is None:
            raise unreadable(f"unknown opcode {data[pos]:#04x} at byte {pos}")
        pos += 1
        ops += 1
        if ops > MAX_PICKLE_OPCODES:
            raise ModelFormatError(f"{source}: refused to load: more than {MAX_PICKLE_OPCODES:,} "
                                   "pickle opcodes, far beyond any body-model file")  # fmt: skip
        if op.name in _NO_OPCODES:
            raise _RefusedClass("<opcode>", op.name)
        arg = op.arg
        if arg is not None:
            if arg.n >= 0:
                size = arg.n
            elif arg.n == pickletools.UP_TO_NEWLINE:  # GLOBAL and INST carry two lines
                lines = 2 if arg.name == "stringnl_noescape_pair" else 1
                stop = pos
                for _ in range(lines):
                    stop = data.find(b"\n", stop) + 1
                    if stop == 0:
                        raise unreadable(f"truncated {op.name} at byte {start}")
                size = stop - pos
            else:
                fmt, width = _LENGTH_PREFIX[arg.n]
                if pos + width > end:
                    raise unreadable(f"truncated {op.name} at byte {start}")
                size = width + struct.unpack_from(fmt, data, pos)[0]
            if size < 0 or pos + size > end:
                raise unreadable(f"truncated {op.name} at byte {start}")
            if op.name in ("BINPUT", "LONG_BINPUT", "PUT"):
                index = int(data[pos:pos + size]) if op.name == "PUT" else int.from_bytes(
                    data[pos:pos + size], "little")  # fmt: skip
                if index > ops:  # real picklers number memo entries in order
                    raise unreadable(f"memo index {index} at byte {start}")
            pos += size
        before = op.stack_before
        if pickletools.markobject in before:  # pops down to the last MARK
            if not marks:
                raise unreadable(f"{op.name} without a MARK at byte {start}")
            depth = marks.pop() - before.index(pickletools.markobject)
        else:
            depth -= len(before)
        if depth < 0:
            raise unreadable(f"{op.name} on an empty stack at byte {start}")
        if op.name == "STOP":
            return
        if op.name == "MARK":
            marks.append(depth)
        else:
            depth += len(op.stack_after)
        if len(marks) > MAX_PICKLE_MARKS or depth > MAX_PICKLE_STACK:
            raise ModelFormatError(f"{source}: refused to load: objects nested deeper than any "
                                   f"body-model file (at byte {start})")  # fmt: skip


def safe_load_pickle(data: bytes, *, source: str = "<bytes>", encoding: str = "latin1") -> Any:
    """Unpickle untrusted model data: NumPy arrays, chumpy ``Ch`` and scipy sparse stand-ins only.

    encoding : how Python 2 strings are read, as in :func:`pickle.loads`: "latin1" (text) or
    "bytes" (what :func:`read_model_dict` uses: an array's data is then taken as it is, not
    decoded to text and encoded back; the stand-ins' state keys are text either way).
    The opcode stream is checked first
    (:data:`MAX_PICKLE_STACK`, :data:`MAX_PICKLE_MARKS`, memo indices, no persistent ids or extension codes). Raises
    :class:`ModelFormatError` naming the refused class for anything outside the allow-list,
    before it can run, and naming the top-level key for a NumPy dtype, array or scalar that is
    not plain data exactly as NumPy pickles it (a plain numeric, boolean or text dtype in its
    byte order, no fields or subarray, NumPy's own flags, element size and alignment; a shape
    within bounds; exactly the bytes that shape takes).
    """
    try:
        _prescan(data, source)
        unpickler = _SafeUnpickler(io.BytesIO(data), encoding=encoding)
        obj = unpickler.load()
    except _RefusedClass as exc:
        raise ModelFormatError(
            f"{source}: refused to load: the pickle asks for {exc.qualname}, which a body-model "
            "file never needs (model files are untrusted; only NumPy arrays, chumpy.ch.Ch, "
            "scipy.sparse matrices and plain containers are allowed)"
        ) from None
    # struct.error: a truncated argument, as Python's own unpickler reports it
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError,
            KeyError, MemoryError, OverflowError, UnicodeDecodeError, struct.error) as exc:  # fmt: skip
        raise ModelFormatError(f"{source}: not a readable model pickle ({type(exc).__name__}: {exc})") from None
    refused = _refusal(obj, unpickler, source)
    if refused is not None:
        raise refused
    return obj


#: largest dense size (elements) a sparse matrix in a model file may claim; SMPL-X's biggest
#: regressor is 55 x 10475 (0.6 M), so this leaves room for any real body while refusing headers that
#: would make toarray() allocate gigabytes
_MAX_SPARSE_DENSE = 1 << 24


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


def _plain(value: Any, key: str, source: str, file_bytes: int | None = None) -> Any:
    """Turn stand-ins into arrays: Ch -> its 'x', sparse -> scipy matrix; strings decoded.

    file_bytes : size of the pickle; an array claiming more bytes than that was not stored in
    the file (zero strides, a forged shape) and is refused.
    """
    for _ in range(8):  # a Ch whose 'x' is a Ch ...: real files have one level
        if not isinstance(value, _ChumpyStandIn):
            break
        st = value.state
        if not isinstance(st, dict) or "x" not in st:
            return value  # an expression node: fine in a key the body does not need (see _array)
        value = st["x"]
    else:
        raise ModelFormatError(f"{source}: {key!r} is a chain of chumpy objects, expected an array")
    if isinstance(value, np.ndarray) and file_bytes is not None and value.nbytes > file_bytes:
        raise ModelFormatError(
            f"{source}: {key!r} claims {value.shape} {value.dtype} ({value.nbytes:,} bytes), "
            f"more than the whole file holds ({file_bytes:,} bytes)"
        )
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


#: keys of a body-model ``.npz`` that are read; others (landmark tables, UV maps, pickled dicts
#: in SMPL-X files) are never decompressed
MODEL_KEYS = (
    "v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f", "J",
    "gender", "is_standin", "model_name", "shape_names", "bs_style", "bs_type",
    "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr",
    "hands_coeffsl", "hands_coeffsr", "expr_dirs",
)  # fmt: skip
#: the most vertices a body may have: 10x SMPL-X, and the derived layouts of the forward pass
#: stay under a few GB
MAX_VERTICES = 100_000
#: a pickle is read whole into memory; the official SMPL-X pickle is about 0.5 GB
MAX_MODEL_FILE_BYTES = 2 << 30


def read_model_dict(path: Path) -> dict[str, Any]:
    """Read any supported model file into {key: array or str}, without running code from it.

    ``.npz`` archives: only :data:`MODEL_KEYS` are read, each after its header is checked.
    """
    with path.open("rb") as fh:
        head = fh.read(4)
    npz = head == b"PK\x03\x04" or (head[:2] == b"PK" and path.suffix == ".npz")
    data = b""
    if npz:
        raw = read_npz(path, MODEL_KEYS, error=ModelFormatError, max_bytes=MAX_MODEL_FILE_BYTES)
    elif head[:1] == b"\x80" or path.suffix in (".pkl", ".pickle"):
        if path.stat().st_size > MAX_MODEL_FILE_BYTES:
            raise ModelFormatError(f"{path}: {path.stat().st_size:,} bytes, larger than any body "
                                   f"model ({MAX_MODEL_FILE_BYTES:,} bytes at most)")  # fmt: skip
        data = path.read_bytes()
        raw = safe_load_pickle(data, source=str(path), encoding="bytes")
    else:
        raise ModelFormatError(
            f"{path}: not a body-model file (expected an SMPL .pkl pickle or .npz archive)"
        )
    if not isinstance(raw, dict):
        raise ModelFormatError(f"{path}: expected a dict of model arrays, found {type(raw).__name__}")
    out: dict[str, Any] = {}
    for k, v in raw.items():
        key = k.decode("latin1") if isinstance(k, bytes) else str(k)
        out[key] = _plain(v, key, str(path), None if npz else len(data))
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
    if path is not None and path.parent.name.lower() in ("female", "male", "neutral"):
        return path.parent.name.lower()  # AMASS's smplh/{female,male,neutral}/model.npz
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


def _flag(d: dict[str, Any], key: str, source: str) -> bool:
    """A true/false value stored as a 0-d or 1-element array (False when absent)."""
    if key not in d:
        return False
    a = _array(d, key, source)
    if a.size != 1:
        raise ModelFormatError(f"{source}: {key!r} has shape {a.shape}, expected one true/false value")
    return bool(a.reshape(-1)[0])


def _check_shape(a: NDArray, expected: tuple, key: str, source: str) -> None:
    ok = a.ndim == len(expected) and all(e is None or s == e for s, e in zip(a.shape, expected))
    if not ok:
        exp = "(" + ", ".join("*" if e is None else str(e) for e in expected) + ")"
        raise ModelFormatError(f"{source}: {key!r} has shape {a.shape}, expected {exp}")


def _num_joints(d: dict[str, Any], source: str) -> int | None:
    if "kintree_table" in d:
        kt = _array(d, "kintree_table", source)
        if kt.ndim == 2 and kt.shape[0] == 2:
            return int(kt.shape[1])
    w = d.get("weights")
    if isinstance(w, np.ndarray) and w.ndim == 2:
        return int(w.shape[1])
    return None


def _family(d: dict[str, Any], source: str, accept: tuple[str, ...]) -> BodyFamily:
    """Which body this file holds, refused by name when the caller does not drive that body."""
    nj = _num_joints(d, source)
    vt = d.get("v_template")
    nv = vt.shape[0] if isinstance(vt, np.ndarray) and vt.ndim == 2 else None
    family = family_by_joints(nj) if nj is not None else FAMILIES["smpl"]
    if family is not None and family.name in accept:
        return family
    if nj == 16 or nv == 778:
        what = "a MANO hand model (16 joints, 778 vertices)"
    elif nj == 52:
        what = "an SMPL-H model (52 joints: body plus articulated fingers)"
    elif nj == 55 or nv == 10475:
        what = "an SMPL-X model (55 joints, 10475 vertices)"
    elif nj == 24:
        what = "an SMPL model (24 joints)"
    else:
        what = f"a model with {nj} joints"
    wanted = " / ".join(FAMILIES[a].label for a in accept)
    hint = (" Use the SMPL file (basicModel_*.pkl / SMPL_*.pkl) of the same release." if accept == ("smpl",)
            else "")  # fmt: skip
    raise ModelFormatError(f"{source}: this is {what}; smplmocap drives {wanted} bodies here.{hint}")


def _parents_from_kintree(kt: NDArray, source: str, num_joints: int = NUM_JOINTS) -> NDArray[np.int64]:
    _check_shape(kt, (2, num_joints), "kintree_table", source)
    if kt.dtype.kind == "f" and not (np.all(np.isfinite(kt)) and np.all(kt == np.round(kt))
                                     and np.all(np.abs(kt) <= ROOT_PARENT_U32)):  # fmt: skip
        raise ModelFormatError(f"{source}: 'kintree_table' holds non-integer values, expected joint indices")
    par = kt[0].astype(np.int64)
    par[(par == ROOT_PARENT_U32) | (par == -1)] = -1
    if par[0] != -1 or np.any(par[1:] < 0) or np.any(par[1:] >= np.arange(1, num_joints)):
        raise ModelFormatError(
            f"{source}: kintree_table parents {par.tolist()} are not a tree rooted at joint 0 "
            "with parents before children"
        )
    return par



#: SMPL-X files keep the expression blend shapes after the shape columns: after 10 of them in the
#: 20-column release, after 300 in the 400-column one (smplx reads them the same way)
_SMPLX_SHAPE_COLUMNS = ((400, 300), (20, 10))
_HAND_KEYS = ("hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr")


def _hands(d: dict[str, Any], src: str) -> dict[str, Any]:
    """Hand PCA of SMPL+H / SMPL-X files: components (45, 45) per hand (rows), means (45,)."""
    if not all(k in d for k in _HAND_KEYS):
        return {"hand_components": None, "hand_mean": None}
    comps, means = [], []
    for side in "lr":
        c = _array(d, f"hands_components{side}", src)
        m = _array(d, f"hands_mean{side}", src).reshape(-1)
        if c.ndim != 2 or c.shape[1] != 45 or c.shape[0] < 1 or m.shape != (45,):
            raise ModelFormatError(f"{src}: 'hands_components{side}' {c.shape} / 'hands_mean{side}' "
                                   f"{m.shape}: expected (K, 45) and (45,)")  # fmt: skip
        _check_values(c, f"hands_components{side}", src)
        _check_values(m, f"hands_mean{side}", src)
        comps.append(c)
        means.append(m)
    return {"hand_components": tuple(comps), "hand_mean": tuple(means)}


def _check_values(a: NDArray, key: str, src: str) -> None:
    """Refuse NaN, infinities and values past float32's range, in two reductions and no copy.

    The smallest and largest value tell all three: NaN propagates through both, an infinity
    is one of them. Integers of any width are finite and inside float32's range.
    """
    if a.size == 0 or a.dtype.kind != "f":
        return
    lo, hi = float(a.min()), float(a.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ModelFormatError(f"{src}: {key!r} holds NaN or infinite values")
    # the model computes in float32 by default: a value past its range would become inf
    peak = max(-lo, hi)
    if peak > _FLOAT32_MAX:
        raise ModelFormatError(f"{src}: {key!r} holds values beyond float32's range "
                               f"({peak:.3g}), expected a body model in metres")  # fmt: skip


def model_arrays(
    d: dict[str, Any],
    *,
    path: str | None = None,
    num_betas: int | None = 10,
    num_expression: int = 10,
    accept: tuple[str, ...] = ("smpl",),
) -> dict[str, Any]:
    """Validate a dict with the official keys; the keyword arguments of ``SMPLModel(...)``.

    accept : the families ("smpl", "smplh", "smplx") the caller drives; a file of another is
    refused by name. For SMPL the result holds exactly ``SMPLModel``'s arguments; for SMPL+H
    and SMPL-X it adds ``family``, ``expr_dirs`` (N, 3, E) or None, ``hand_components``
    ((K, 45), (K, 45)) or None and ``hand_mean`` ((45,), (45,)) or None.
    """
    src = path or "<dict>"
    family = _family(d, src, accept)
    nj = family.num_joints
    vt = _array(d, "v_template", src)
    if vt.ndim != 2 or vt.shape[1] != 3 or vt.shape[0] < 1:
        raise ModelFormatError(f"{src}: 'v_template' has shape {vt.shape}, expected (N, 3)")
    n = vt.shape[0]
    if n > MAX_VERTICES:
        raise ModelFormatError(f"{src}: 'v_template' has {n:,} vertices; smplmocap reads bodies of "
                               f"up to {MAX_VERTICES:,} (SMPL has 6,890, SMPL-X 10,475)")  # fmt: skip
    sd = _array(d, "shapedirs", src)
    if sd.ndim == 2:  # a single component, as some SMPL-X exports store it
        sd = sd[:, :, None]
    _check_shape(sd, (n, 3, None), "shapedirs", src)
    expr = None
    if family.name == "smplx":
        if "expr_dirs" in d:
            expr = _array(d, "expr_dirs", src)
            _check_shape(expr, (n, 3, None), "expr_dirs", src)
        else:
            split = next((k for cols, k in _SMPLX_SHAPE_COLUMNS if sd.shape[2] >= cols), None)
            if split is None:
                raise ModelFormatError(f"{src}: SMPL-X 'shapedirs' has {sd.shape[2]} columns, expected "
                                       "20 (10 shape + 10 expression) or 400 (300 + 100)")  # fmt: skip
            sd, expr = sd[:, :, :split], sd[:, :, split:]
        if num_expression < 0 or expr.shape[2] < num_expression:
            raise ModelFormatError(f"{src}: asked for {num_expression} expression components but "
                                   f"the file has {expr.shape[2]}")  # fmt: skip
        expr = expr[:, :, :num_expression]
    if num_betas is None:  # the file's own shape space (SMPL: the customary first 10)
        num_betas = min(10, sd.shape[2]) if family.name == "smpl" else sd.shape[2]
    if num_betas < 0 or sd.shape[2] < num_betas:
        raise ModelFormatError(
            f"{src}: asked for num_betas={num_betas} but the file has {sd.shape[2]} shape components"
        )
    pd = _array(d, "posedirs", src)
    _check_shape(pd, (n, 3, 9 * (nj - 1)), "posedirs", src)
    jr = _array(d, "J_regressor", src)
    _check_shape(jr, (nj, n), "J_regressor", src)
    w = _array(d, "weights", src)
    _check_shape(w, (n, nj), "weights", src)
    parents = _parents_from_kintree(_array(d, "kintree_table", src), src, nj)
    f = _array(d, "f", src)
    if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
        raise ModelFormatError(f"{src}: 'f' (faces) has shape {f.shape} dtype {f.dtype}, expected (M, 3) integers")
    if f.size and (f.min() < 0 or f.max() >= n):
        raise ModelFormatError(f"{src}: 'f' refers to vertex {int(f.max())}, the model has {n}")
    for key, a in (("v_template", vt), ("shapedirs", sd), ("posedirs", pd), ("J_regressor", jr),
                   ("weights", w), ("expr_dirs", expr)):  # fmt: skip
        if a is not None:
            _check_values(a, key, src)
    sums = w.sum(axis=1)  # (N,) each vertex's weights blend rigid transforms: they sum to 1
    bad = np.flatnonzero((np.abs(sums - 1.0) > 1e-3) | np.any(w < -1e-6, axis=1))
    if bad.size:
        i = int(bad[0])
        raise ModelFormatError(f"{src}: 'weights' of vertex {i} sum to {float(sums[i]):.4g} (min "
                               f"{float(w[i].min()):.3g}); skinning weights must be >= 0 and sum to 1")  # fmt: skip
    out = {
        "v_template": vt, "shapedirs": sd[:, :, :num_betas], "posedirs": pd, "J_regressor": jr, "weights": w,
        "parents": parents, "faces": f, "gender": _guess_gender(Path(src) if path else None, d),
        "path": path, "is_standin": _flag(d, "is_standin", src),
        "model_name": _to_str(d["model_name"]) if "model_name" in d else None,
    }  # fmt: skip
    if family.name != "smpl":
        out.update(family=family.name, expr_dirs=expr, **_hands(d, src))
    return out
