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
from smplmocap.errors import ModelFormatError
from smplmocap.model_files import _plain, safe_load_pickle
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
    from smplmocap import model_files

    monkeypatch.setattr(model_files, "MAX_VERTICES", 30)
    _refused(_pkl(tmp_path, _good_npz_dict()), "40 vertices; smplmocap reads bodies of up to 30")

