"""Hostile model files: bounded memory and nesting, forged headers, malformed metadata.

Each case is a reproduction of something that once gave a traceback, a hang or a huge
allocation. Every one must end in a one-line :class:`ModelFormatError` naming the file.
"""

from __future__ import annotations

import io
import pickle
import struct
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from test_smpl_loading import _ChumpyNamed, _evil_dump, _good_npz_dict

from smplmocap._npz import read_npz
from smplmocap.body.model_files import _plain, safe_load_pickle
from smplmocap.errors import ModelFormatError
from smplmocap.smpl_model import SMPLModel

FIXTURES = Path(__file__).resolve().parent / "data" / "official_pickles"


def _refused(path: Path, match: str) -> str:
    with pytest.raises(ModelFormatError, match=match) as info:
        SMPLModel.load(path)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg, msg
    return msg


def _pkl(tmp_path: Path, obj, name: str = "m.pkl", protocol: int = 2) -> Path:
    p = tmp_path / name
    p.write_bytes(pickle.dumps(obj, protocol=protocol))
    return p


# ---- pickles -----------------------------------------------------------------------------


def test_deeply_nested_pickle_is_refused_without_recursion(tmp_path):
    n = 200_000
    p = tmp_path / "deep.pkl"
    p.write_bytes(b"\x80\x02" + b"]" * n + b"a" * (n - 1) + b".")  # lists nested 200,000 deep
    _refused(p, "nested deeper")
    marks = tmp_path / "marks.pkl"
    marks.write_bytes(b"\x80\x02" + b"(" * 5000 + b"N" + b"t" * 5000 + b".")  # tuples via MARK
    _refused(marks, "nested deeper")


def test_deep_and_self_referencing_chumpy_objects(tmp_path):
    d = _good_npz_dict()
    ch = _ChumpyNamed({"x": d["shapedirs"]})
    for _ in range(20):  # a Ch whose 'x' is a Ch whose 'x' is ...
        ch = _ChumpyNamed({"x": ch})
    p = tmp_path / "chain.pkl"
    p.write_bytes(_evil_dump(dict(d, shapedirs=ch), 2))
    _refused(p, "'shapedirs' is a chain of chumpy objects")
    loop = _ChumpyNamed({})
    loop.state["x"] = loop  # refers to itself through the pickle memo
    p = tmp_path / "loop.pkl"
    p.write_bytes(_evil_dump(dict(d, shapedirs=loop), 2))
    _refused(p, "'shapedirs' is a chain of chumpy objects")


def test_memo_index_attack_is_refused_before_allocating(tmp_path):
    p = tmp_path / "memo.pkl"
    p.write_bytes(b"\x80\x02N" + b"r" + struct.pack("<I", 2**32 - 1) + b".")  # LONG_BINPUT 4e9
    _refused(p, "memo index")


def test_persistent_ids_and_extension_codes_are_refused(tmp_path):
    p = tmp_path / "pid.pkl"
    p.write_bytes(b"\x80\x02N" + b"Q" + b".")  # BINPERSID
    _refused(p, "refused")
    p.write_bytes(b"\x80\x02" + b"\x82\x01" + b".")  # EXT1 1
    _refused(p, "refused")


def test_zero_stride_array_claiming_a_million_vertices():
    # REDUCE numpy.ndarray((1000000, 3), 'f8', <24 bytes>, 0, (0, 8)): a zero-stride view of a
    # few bytes. NumPy's own pickles only pass ndarray to _reconstruct, so calling it is refused.
    payload = (b"\x80\x02cnumpy\nndarray\n(J\x40\x42\x0f\x00K\x03\x86"
               b"cnumpy\ndtype\nU\x02f8K\x00K\x01\x87R" + b"C\x18" + b"\x00" * 24
               + b"K\x00K\x00K\x08\x86tR.")  # fmt: skip
    arr = pickle.loads(payload)  # what the standard unpickler builds from it
    assert arr.shape == (1_000_000, 3) and arr.strides == (0, 8)
    with pytest.raises(ModelFormatError, match="z.pkl: not a readable model pickle"):
        safe_load_pickle(payload, source="z.pkl")


def test_array_claiming_more_bytes_than_the_file(tmp_path):
    # a huge subarray dtype with a 0-length outer shape holds nothing; one with length 1 would
    # need the bytes in the file. Arrays can never hold more than the file did.
    big = np.broadcast_to(np.zeros(3), (1_000_000, 3))  # zero strides, 24 MB claimed
    with pytest.raises(ModelFormatError, match="more than the whole file holds"):
        _plain(big, "v_template", "x.pkl", 1000)


def test_sparse_matrix_with_a_huge_shape(tmp_path):
    d = _good_npz_dict()
    d["J_regressor"] = sp.csc_matrix(d["J_regressor"])
    d["J_regressor"]._shape = (24, 10**11)
    d["J_regressor"].indptr = np.zeros(10, dtype=np.int32)  # the state as a forger writes it
    p = _pkl(tmp_path, d)
    _refused(p, "'J_regressor' is a broken sparse matrix")


def test_sparse_index_out_of_range_never_reaches_scipy(tmp_path):
    d = _good_npz_dict()
    m = sp.csc_matrix(d["J_regressor"])
    m.indices = m.indices.copy()
    m.indices[3] = 10**6  # SciPy's kernels would index memory with this
    d["J_regressor"] = m
    _refused(_pkl(tmp_path, d), "an index lies outside the shape")


def test_corrupt_chumpy_pickles_never_crash(tmp_path):
    """Random byte changes in real chumpy files: a model or a one-line error, never a crash."""
    rng = np.random.default_rng(11)
    for name in ("py2_smpl10", "py3_smpl11", "py2_all_ch"):
        data = (FIXTURES / f"{name}.pkl").read_bytes()
        for i in range(60):
            b = bytearray(data)
            for at in rng.integers(2, len(b), size=rng.integers(1, 6)):
                b[at] = int(rng.integers(0, 256))
            p = tmp_path / f"{name}_{i}.pkl"
            p.write_bytes(bytes(b))
            try:
                m = SMPLModel.load(p)
            except ModelFormatError as exc:
                assert "\n" not in str(exc) and str(p) in str(exc)
            else:
                assert np.all(np.isfinite(m.v_template)) and np.all(np.isfinite(m.shapedirs))


# ---- npz ---------------------------------------------------------------------------------


def test_npz_header_claiming_terabytes(tmp_path):
    d = _good_npz_dict()
    v = d.pop("v_template")
    p = tmp_path / "forged.npz"
    # the header of the magic-prefixed member says (10**12, 3); the member holds 40 x 3
    hdr = io.BytesIO()
    np.lib.format.write_array(hdr, v)
    raw = hdr.getvalue().replace(b"(40, 3)", b"(1000000000000, 3)")
    buf = io.BytesIO()
    np.savez(buf, **d)
    with zipfile.ZipFile(p, "w") as zf:
        with zipfile.ZipFile(io.BytesIO(buf.getvalue())) as src:
            for info in src.infolist():
                zf.writestr(info.filename, src.read(info))
        zf.writestr("v_template.npy", raw)
    tracemalloc.start()
    try:
        msg = _refused(p, "header claims")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "'v_template'" in msg and peak < 50e6


def test_npz_unused_member_is_never_decompressed(tmp_path):
    d = _good_npz_dict()
    p = tmp_path / "bomb.npz"
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in d.items():
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asarray(v))
            zf.writestr(f"{k}.npy", b.getvalue())
        # 400 MB of zeros that compress to well under 1 MB, in a key no body needs
        b = io.BytesIO()
        np.lib.format.write_array_header_1_0(b, {"descr": "<f8", "fortran_order": False,
                                                 "shape": (50_000_000,)})  # fmt: skip
        with zf.open("landmarks.npy", "w", force_zip64=True) as fh:
            fh.write(b.getvalue())
            chunk = bytes(1 << 22)
            for _ in range(100):
                fh.write(chunk)
    assert p.stat().st_size < 5e6
    tracemalloc.start()
    try:
        m = SMPLModel.load(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert m.num_vertices == 40 and peak < 50e6, peak


def test_npz_reader_budget_and_object_arrays(tmp_path):
    p = tmp_path / "a.npz"
    np.savez(p, a=np.zeros(1000), o=np.array([{"k": 1}], dtype=object))
    assert read_npz(p, ["a"])["a"].shape == (1000,)
    with pytest.raises(Exception, match="more than the 100 this reader allows"):
        read_npz(p, ["a"], max_bytes=100)
    with pytest.raises(Exception, match="'o': holds pickled Python objects"):
        read_npz(p)


def test_npz_members_read_in_place_match_numpy_and_damage_is_caught(tmp_path):
    """Stored members are read straight from the file: same arrays as numpy.load (C and Fortran
    order, compressed or not), and a flipped byte, a truncated file or a forged header is refused."""
    d = {"c": np.arange(24.0).reshape(2, 3, 4), "f": np.asfortranarray(np.arange(12).reshape(3, 4)),
         "s": np.array("female"), "e": np.zeros((0, 3))}  # fmt: skip
    for name, save in (("stored.npz", np.savez), ("deflated.npz", np.savez_compressed)):
        p = tmp_path / name
        save(p, **d)
        got = read_npz(p)
        with np.load(p) as ref:
            for k in d:
                assert got[k].dtype == ref[k].dtype and np.array_equal(got[k], ref[k]), k
    p = tmp_path / "stored.npz"
    data = bytearray(p.read_bytes())
    with zipfile.ZipFile(p) as zf:
        info = zf.getinfo("c.npy")
    at = data.find(np.arange(24.0).tobytes(), info.header_offset)
    assert at > 0
    bad = tmp_path / "flipped.npz"
    data[at + 100] ^= 0x40
    bad.write_bytes(bytes(data))
    with pytest.raises(ModelFormatError, match=r"flipped.npz: 'c': damaged: its CRC-32"):
        read_npz(bad, ["c"], error=ModelFormatError)
    short = tmp_path / "short.npz"
    short.write_bytes(p.read_bytes()[: at + 50])
    with pytest.raises(ModelFormatError, match="short.npz"):
        read_npz(short, ["c"], error=ModelFormatError)


# ---- malformed metadata and values ----------------------------------------------------------


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(is_standin=np.array([1, 2])), "'is_standin' has shape"),
        (lambda d: d.update(kintree_table=[list(range(24)), list(range(23))]), "'kintree_table' is not an array"),
        (lambda d: d.update(weights=np.zeros_like(d["weights"])), "'weights' of vertex 0 sum to 0"),
        (lambda d: d.update(weights=d["weights"] * 100), "sum to 100"),
        (lambda d: d.update(weights=d["weights"] - 0.5 * (d["weights"] > 0.3)), "must be >= 0"),
        (lambda d: d.update(posedirs=d["posedirs"] * 1e300), "beyond float32"),
        (lambda d: d.update(v_template=np.full_like(d["v_template"], np.nan)), "NaN or infinite"),
    ],
)  # fmt: skip
def test_malformed_metadata_and_values(tmp_path, mutate, match):
    d = _good_npz_dict()
    mutate(d)
    _refused(_pkl(tmp_path, d), match)


def test_too_many_vertices(tmp_path, monkeypatch):
    from smplmocap.body import model_files

    monkeypatch.setattr(model_files, "MAX_VERTICES", 30)
    _refused(_pkl(tmp_path, _good_npz_dict()), "40 vertices; smplmocap reads bodies of up to 30")



# ---- NumPy state a file must not hand to NumPy (issue 19) -------------------------------------
#
# NumPy's own dtype and array __setstate__ trust the state a pickle gives them: a uint32 whose
# state sets the "holds Python references" flag got through `convert` with NumPy internal errors
# printed, and crashed at exit. These files are written by ``pickle`` itself from real arrays:
# ``_Reduced`` makes the pickler write NumPy's own reduce value (callable, arguments, state)
# with one part altered, so the opcodes are exactly NumPy's.

try:
    from numpy._core import multiarray as _multiarray
except ImportError:  # NumPy < 2
    from numpy.core import multiarray as _multiarray  # type: ignore[no-redef]

_DTYPE_STATE = ("version", "order", "subarray", "names", "fields", "elsize", "alignment", "flags")


class _Reduced:
    """Pickles as the reduce value it is given."""

    def __init__(self, *value):
        self.value = value

    def __reduce__(self):
        return self.value


def _dtype(dt: np.dtype, args: tuple | None = None, **state) -> _Reduced:
    """``dt`` as NumPy pickles it, with named items of its state (or its arguments) replaced."""
    func, dargs, st = dt.__reduce__()
    st = list(st)
    for name, value in state.items():
        st[_DTYPE_STATE.index(name)] = value
    return _Reduced(func, dargs if args is None else args, tuple(st))


def _array(a: np.ndarray, dtype=None, data: bytes | None = None, shape: tuple | None = None) -> _Reduced:
    """``a`` as NumPy pickles it (_reconstruct + state), with its dtype, bytes or shape replaced."""
    func, args, (version, shp, dt, fortran, raw) = a.__reduce__()
    return _Reduced(func, args, (version, shp if shape is None else shape, dt if dtype is None else dtype,
                                 fortran, raw if data is None else data))  # fmt: skip


def _buffer(a: np.ndarray, dtype) -> _Reduced:
    """``a`` as NumPy pickles it under protocol 5 (_frombuffer), with its dtype replaced."""
    func, (buf, _, shape, order) = a.__reduce_ex__(5)
    return _Reduced(func, (buf, dtype, shape, order))


def _scalar(a: np.ndarray, dtype=None, data: bytes | None = None) -> _Reduced:
    func, (dt, raw) = a.flat[0].__reduce__()
    assert func is _multiarray.scalar
    return _Reduced(func, (dt if dtype is None else dtype, raw if data is None else data))


def _wide(a: np.ndarray) -> _Reduced:
    """A genuine subarray dtype as NumPy pickles it: rows of (3,) elements, shape (N,)."""
    return _array(a, dtype=np.dtype((a.dtype, a.shape[1:])), shape=a.shape[:1])


#: case -> (forge the array at a key, what the one-line error says)
# fmt: off
FORGED = {
    "reference flag": (lambda a: _array(a, _dtype(a.dtype, flags=1)), "has flags 1"),
    "object flags": (lambda a: _array(a, _dtype(a.dtype, flags=63)), "has flags 63"),
    "text flag on numbers": (lambda a: _array(a, _dtype(a.dtype, flags=8)), "has flags 8"),
    "field list": (lambda a: _array(a, _dtype(a.dtype, names=("x",), fields={"x": (a.dtype, 0)},
                                              elsize=a.itemsize, alignment=a.itemsize)), "has field names"),
    "element size": (lambda a: _array(a, _dtype(a.dtype, elsize=3)), "has element size 3"),
    "element size of a text type": (lambda a: _array(a, _dtype(np.dtype("U2"), elsize=5), data=a.tobytes()[:8 * (a.nbytes // 8)]),
                                    "has element size 5"),
    "text type without its flag": (lambda a: _array(a, _dtype(np.dtype("U2"), flags=0)), "has flags 0"),
    "align 137": (lambda a: _array(a, _dtype(a.dtype, args=(a.dtype.str[1:], 137, True))), "align=137"),
    "align True": (lambda a: _array(a, _dtype(a.dtype, args=(a.dtype.str[1:], True, True))), "align=True"),
    "subarray in the state": (lambda a: _array(a, _dtype(a.dtype, subarray=(a.dtype, (2,)), elsize=2 * a.itemsize,
                                                         alignment=a.itemsize)), "has subarray"),
    "subarray dtype": (_wide, "not a plain numeric"),
    "byte order": (lambda a: _array(a, _dtype(a.dtype, order="|")), "byte order '|'"),
    "too few bytes": (lambda a: _array(a, data=a.tobytes()[:-1]), "bytes; shape"),
    "too many bytes": (lambda a: _array(a, data=a.tobytes() + bytes(a.itemsize)), "bytes; shape"),
    "protocol-5 buffer, reference flag": (lambda a: _buffer(a, _dtype(a.dtype, flags=1)), "has flags 1"),
    "scalar, reference flag": (lambda a: _scalar(a, _dtype(a.dtype, flags=1)), "has flags 1"),
    "scalar, align 137": (lambda a: _scalar(a, _dtype(a.dtype, args=(a.dtype.str[1:], 137, True))), "align=137"),
    "scalar, wrong byte count": (lambda a: _scalar(a, data=bytes(a.itemsize + 1)), "scalar holds"),
    "in a chumpy Ch, reference flag": (lambda a: _ChumpyNamed({"x": _array(a, _dtype(a.dtype, flags=1))}), "has flags 1"),
}
# fmt: on
FORGED_KEYS = ("f", "weights", "kintree_table", "v_template")


def _forged_model(tmp_path: Path, case: str, key: str, protocol: int) -> Path:
    d = _good_npz_dict()
    d[key] = FORGED[case][0](d[key])
    p = tmp_path / f"{key}_{protocol}_{case.replace(' ', '_').replace(',', '')}.pkl"
    p.write_bytes(_evil_dump(d, protocol))  # pickle.dumps, with chumpy.ch.Ch resolvable
    return p


@pytest.fixture
def unraisable(monkeypatch):
    """What Python would print as "Exception ignored ..." (NumPy's internal errors when a broken
    dtype is freed; the arrays here hold no cycles, so that happens as soon as they are dropped)."""
    import sys

    seen: list = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    return seen


#: (case, key, protocol): each case under protocol 2 (as the official Python 2 files), 4 and 5;
#: NumPy's protocol-5 buffers only under 5
FORGED_FILES = [(case, key, protocol) for case in sorted(FORGED) for key in FORGED_KEYS
                for protocol in ((5,) if "protocol-5" in case else (2, 4, 5))]  # fmt: skip


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case, key, protocol", FORGED_FILES)
def test_forged_numpy_state_is_refused_naming_the_key(tmp_path, unraisable, case, key, protocol):
    p = _forged_model(tmp_path, case, key, protocol)
    msg = _refused(p, f"{p}: '{key}': refused to load: ")
    assert FORGED[case][1] in msg, msg
    assert unraisable == []


def test_forged_files_are_what_numpy_would_load_otherwise(tmp_path):
    """The forgeries are NumPy's own opcodes: with the part put back, the same file loads."""
    d = _good_npz_dict()
    for key in FORGED_KEYS:
        a = d[key]
        for protocol in (2, 4, 5):
            plain_forms = [_array(a, _dtype(a.dtype)), _ChumpyNamed({"x": _array(a)})]
            if protocol == 5:
                plain_forms.append(_buffer(a, _dtype(a.dtype)))
            for plain in plain_forms:
                data = _evil_dump(dict(d, **{key: plain}), protocol)
                if isinstance(plain, _ChumpyNamed):
                    got = _plain(safe_load_pickle(data)[key], key, "m.pkl")
                else:
                    got = pickle.loads(data)[key]  # the standard unpickler agrees
                    np.testing.assert_array_equal(got, a)
                    got = safe_load_pickle(data)[key]
                assert got.dtype == a.dtype and got.shape == a.shape and got.tobytes() == a.tobytes()
                assert got.flags.writeable and got.flags.owndata
        got = safe_load_pickle(_evil_dump(dict(d, **{key: _scalar(a)}), 2))[key]
        assert type(got) is type(a.flat[0]) and got == a.flat[0]
    # NumPy's own unpickler takes the reference flag without complaint: the bug this guards
    assert pickle.loads(pickle.dumps(_dtype(np.dtype("u4"), flags=1))).flags == 1


@pytest.mark.parametrize(
    "value",
    [np.array([1.5, -2.0], ">f8"), np.array([[1, 2], [3, 4]], "<i2", order="F"), np.array([True, False]),
     np.array(["lbs", "lrotmin"], "U7"), np.array([b"lbs", b"x"], "S3"), np.array(3 + 4j, ">c16"),
     np.zeros((0, 3), np.float32), np.float64(2.5), np.bytes_(b"abc"), np.str_("neutral"), np.uint8(7)],
    ids=lambda v: f"{type(v).__name__}-{v.dtype.str}",
)  # fmt: skip
@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_plain_numpy_values_load_as_numpy_loads_them(value, protocol):
    data = pickle.dumps({"x": value}, protocol=protocol)
    got, want = safe_load_pickle(data)["x"], pickle.loads(data)["x"]
    assert type(got) is type(want) and got.dtype == want.dtype and np.shape(got) == np.shape(want)
    assert np.asarray(got).tobytes(order="A") == np.asarray(want).tobytes(order="A")
    if isinstance(want, np.ndarray) and want.size:  # (an empty array's strides mean nothing)
        assert got.strides == want.strides


def test_numpy_placeholders_cannot_be_left_unbuilt_or_used_early():
    reconstruct = b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85U\x01b\x87R"
    state = (b"(K\x01K\x00\x85cnumpy\ndtype\nU\x02f8K\x00K\x01\x87R(K\x03U\x01<NNNJ\xff\xff\xff\xff"
             b"J\xff\xff\xff\xffK\x00tb\x89U\x00t")  # (1, (0,), dtype('f8') + its state, False, b'')
    head = b"\x80\x02}X\x01\x00\x00\x00v"
    assert pickle.loads(head + reconstruct + state + b"bs.")["v"].shape == (0,)  # NumPy's own form
    assert safe_load_pickle(head + reconstruct + state + b"bs.")["v"].shape == (0,)
    # _reconstruct(ndarray, (0,), b'b') with no BUILD: an array without its state
    with pytest.raises(ModelFormatError, match=r"x.pkl: 'v': refused to load: one of its NumPy objects has no state"):
        safe_load_pickle(head + reconstruct + b"s.", source="x.pkl")
    # v = [the placeholder fetched from the memo before its BUILD, the array it became]
    early = head + b"]q\x02" + reconstruct + b"q\x01h\x02h\x01a0" + state + b"bas."
    with pytest.raises(ModelFormatError, match=r"'v': refused to load: it refers to one of its NumPy objects before"):
        safe_load_pickle(early, source="x.pkl")
    # BUILD on an object that is not a stand-in (here the allowed builtin set) is refused
    with pytest.raises(ModelFormatError, match="BUILD"):
        safe_load_pickle(b"\x80\x02c__builtin__\nset\n)R}b.", source="x.pkl")


def _one_line_errors(err: str, count: int, command: str) -> list[str]:
    lines = err.splitlines()
    assert len(lines) == count, err[-3000:]
    assert all(ln.startswith(f"smplmocap {command}: error: ") for ln in lines), err[-3000:]
    return lines


@pytest.mark.filterwarnings("error")
def test_forged_numpy_state_through_the_command_line(tmp_path, capsys, unraisable):
    """`convert` and `export` answer each forged model with one line naming the key, exit 1 and write nothing."""
    import gc

    from smplmocap.cli import main
    from smplmocap.samples import sample_amc, sample_asf

    capsys.readouterr()
    for case, key, protocol in FORGED_FILES:
        if protocol == 4 or (protocol == 5 and "protocol-5" not in case):
            continue  # (every protocol: above, and in a fresh interpreter below)
        model = _forged_model(tmp_path, case, key, protocol)
        out = tmp_path / "walk.npz"
        rc = main(["convert", str(sample_asf()), str(sample_amc()), "-m", str(model), "-o", str(out)])
        (line,) = _one_line_errors(capsys.readouterr().err, 1, "convert")
        assert rc == 1 and f"{model}: '{key}': refused to load: " in line and FORGED[case][1] in line, line
        assert not out.exists() and not list(tmp_path.glob("*.part*"))
    gc.collect()
    assert unraisable == []
    for key in FORGED_KEYS:
        model = _forged_model(tmp_path, "reference flag", key, 2)
        rc = main(["export", str(sample_asf()), str(sample_amc()), "-m", str(model), "-o", str(tmp_path / "w.bvh")])
        (line,) = _one_line_errors(capsys.readouterr().err, 1, "export")
        assert rc == 1 and f"'{key}': refused to load: " in line and not (tmp_path / "w.bvh").exists()


# A fresh interpreter that runs `convert` on every forged model and exits: NumPy's broken dtypes
# showed as "Exception ignored" at garbage collection and an ImportError at interpreter exit.
CONVERT_ALL = r"""
import gc, sys
from smplmocap.cli import main
asf, amc, out, *models = sys.argv[1:]
codes = [main(["convert", asf, amc, "-m", m, "-o", out]) for m in models]
gc.collect()
print(codes)
"""


def test_forged_numpy_state_leaves_nothing_at_exit(tmp_path):
    import os
    import subprocess
    import sys

    from smplmocap.samples import sample_amc, sample_asf

    models = [str(_forged_model(tmp_path, *spec)) for spec in FORGED_FILES]
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    r = subprocess.run([sys.executable, "-W", "error", "-c", CONVERT_ALL, str(sample_asf()), str(sample_amc()),
                        str(tmp_path / "walk.npz"), *models], capture_output=True, text=True, env=env,
                       timeout=600, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == str([1] * len(models)), r.stdout[-2000:]
    lines = _one_line_errors(r.stderr, len(models), "convert")
    for line, model, (case, key, _) in zip(lines, models, FORGED_FILES):
        assert f"{model}: '{key}': refused to load: " in line and FORGED[case][1] in line, line
    assert not (tmp_path / "walk.npz").exists()


def test_calls_take_a_tuple_and_sets_take_a_list():
    """As the C unpickler: REDUCE's arguments are a tuple (Python's own would unpack any
    iterable); and a set is built from a list, not by iterating an array element by element."""
    reduce_list = b"\x80\x02c__builtin__\nset\n]R."  # set(*[])
    with pytest.raises(ModelFormatError, match="REDUCE arguments are not a tuple"):
        safe_load_pickle(reduce_list, source="x.pkl")
    array = pickle.dumps(np.arange(1000.0), protocol=2)[2:-1]  # NumPy's own opcodes of an array
    set_of_array = b"\x80\x02c__builtin__\nset\n" + array + b"\x85R."
    assert len(pickle.loads(set_of_array)) == 1000  # what the standard unpickler does
    with pytest.raises(ModelFormatError, match=r"set\(\) of a ndarray refused"):
        safe_load_pickle(set_of_array, source="x.pkl")
    assert safe_load_pickle(pickle.dumps({"s": {1, 2}, "f": frozenset({3})}, protocol=2)) == {"s": {1, 2}, "f": frozenset({3})}
