"""Damaged ``.npz`` archives and ``.npy`` headers (issue 19): whatever NumPy's header parser or
:mod:`zipfile` raises becomes one typed line naming the file and the member, for motion files
and body-model files alike, and a header never makes the reader allocate what it claims.

Every archive here is a real writer's output (``np.savez`` / ``np.savez_compressed``, the
bundled stand-in body) with bytes edited.
"""

from __future__ import annotations

import io
import struct
import tokenize
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from npz_support import motion_arrays, rewrite_member, with_header
from numpy.lib import format as npy_format

from smplmocap._npz import read_npz
from smplmocap.body.smpl_motion import load_npz
from smplmocap.cli import main
from smplmocap.errors import ModelFormatError
from smplmocap.samples import sample_amc, sample_asf, standin_body_path
from smplmocap.smpl_model import SMPLModel


def _savez(path: Path, compressed: bool = False) -> bytes:
    (np.savez_compressed if compressed else np.savez)(path, **motion_arrays())
    return path.read_bytes()


def _one_line_error(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 1 and "Traceback" not in err and len(lines) == 1, err
    assert lines[0].startswith(f"smplmocap {argv[0]}: error: "), err
    return lines[0]


# --------------------------------------------------------------------------------------------
# the header a fuzz run found: 'fortran_order'# False
# --------------------------------------------------------------------------------------------

OLD = b"'fortran_order': False"
HASH = b"'fortran_order'# False"  # a ':' flipped to '#': NumPy retries with tokenize, which fails


def test_numpy_itself_raises_tokenerror_on_that_header():
    """The premise: NumPy's own parser raises tokenize.TokenError, not ValueError, here (so the
    reader must catch more than ValueError)."""
    buf = io.BytesIO()
    np.save(buf, np.zeros((6, 72), np.float32))
    fh = io.BytesIO(buf.getvalue().replace(OLD, HASH))
    npy_format.read_magic(fh)
    with pytest.raises(tokenize.TokenError):
        npy_format.read_array_header_1_0(fh)


def test_motion_npz_with_the_hash_header(tmp_path, capsys):
    raw = _savez(tmp_path / "good.npz")
    assert raw.count(OLD) == len(motion_arrays())
    i = raw.index(OLD, raw.index(b"poses.npy"))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(raw[:i] + HASH + raw[i + len(HASH) :])  # np.savez's file, one byte flipped
    with pytest.raises(ModelFormatError, match=r"bad\.npz: 'poses': not a NumPy array member") as e:
        load_npz(bad)
    assert "\n" not in str(e.value)
    for argv in (["info", bad], ["export", bad, "-o", tmp_path / "o.glb"], ["view", bad]):
        msg = _one_line_error(capsys, argv)
        assert f"{bad}: 'poses': not a NumPy array member" in msg, msg
    assert not (tmp_path / "o.glb").exists()


def test_model_npz_with_the_hash_header(tmp_path, capsys):
    """The same header in the bundled stand-in body (a compressed .npz), in ``v_template``."""
    bad = tmp_path / "body.npz"
    rewrite_member(standin_body_path(), bad, "v_template.npy", lambda b: b.replace(OLD, HASH, 1))
    with pytest.raises(ModelFormatError, match=r"body\.npz: 'v_template': not a NumPy array"):
        SMPLModel.load(bad)
    trial = [sample_asf(), sample_amc()]
    msg = _one_line_error(capsys, ["convert", *trial, "-m", bad, "-o", tmp_path / "o.npz"])
    assert "'v_template'" in msg and str(bad) in msg
    assert not (tmp_path / "o.npz").exists()


# --------------------------------------------------------------------------------------------
# other damage a parser or decompressor reports with an exception of its own
# --------------------------------------------------------------------------------------------


def test_damaged_deflate_stream_in_a_model(tmp_path):
    """A byte flipped inside a compressed member: zlib.error from the decompressor (found with
    zlib itself) is a ModelFormatError naming the member."""
    src = standin_body_path()
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as zf:
        info = zf.getinfo("v_template.npy")
    at = info.header_offset
    name_len, extra_len = struct.unpack("<HH", data[at + 26 : at + 30])  # the local header's
    start = at + 30 + name_len + extra_len
    stream = bytes(data[start : start + info.compress_size])
    for k in range(16, len(stream)):
        flipped = stream[:k] + bytes([stream[k] ^ 0xFF]) + stream[k + 1 :]
        try:
            zlib.decompressobj(-15).decompress(flipped)
        except zlib.error:
            break
    else:  # pragma: no cover
        pytest.fail("no flip made zlib fail")
    data[start + k] ^= 0xFF
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ModelFormatError, match=r"flipped\.npz: 'v_template': a damaged member"):
        SMPLModel.load(bad)


def test_encrypted_flag_and_bad_utf8_name(tmp_path, capsys):
    raw = _savez(tmp_path / "good.npz")
    cd = raw.index(b"PK\x01\x02")  # the central directory entry of the first member, poses
    enc = bytearray(raw)
    enc[cd + 8] |= 0x01  # general purpose flag: encrypted
    (tmp_path / "enc.npz").write_bytes(bytes(enc))
    with pytest.raises(ModelFormatError, match=r"enc\.npz: 'poses': .*encrypted"):
        load_npz(tmp_path / "enc.npz")
    utf = bytearray(raw)
    utf[cd + 9] |= 0x08  # the name is UTF-8 ...
    utf[cd + 46] = 0xFF  # ... and is not
    (tmp_path / "utf.npz").write_bytes(bytes(utf))
    msg = _one_line_error(capsys, ["info", tmp_path / "utf.npz"])
    assert "utf.npz: not a readable .npz file" in msg and "utf-8" in msg


@pytest.mark.parametrize(
    "header, data, words",
    [
        # NumPy would allocate one byte per claimed '|S0' element: 100 GB
        ("{'descr': '|S0', 'fortran_order': False, 'shape': (100000000000,), }", b"", "zero bytes each"),
        ("{'descr': '<U0', 'fortran_order': False, 'shape': (100000000000, 72), }", b"", "zero bytes each"),
        ("{'descr': [], 'fortran_order': False, 'shape': (100000000000, 72), }", b"", "zero bytes each"),
        # two negative dimensions multiply to the member's real size
        ("{'descr': '<f4', 'fortran_order': False, 'shape': (-6, -72), }", None, "a negative dimension"),
        # holds no elements, but no dimension may exceed 2**63
        ("{'descr': '<f4', 'fortran_order': False, 'shape': (10000000000000000000000, 0), }", b"", "NumPy refuses"),
        ("{'descr': [5], 'fortran_order': False, 'shape': (6, 72), }", None, "not a NumPy array member"),
        ("{'descr': {'names': ['a'], 'formats': ['<f4']}, 'fortran_order': False, 'shape': (6, 72), }",
         None, "not a NumPy array member"),
        ("{'descr': '<f4', 'fortran_order': False, 'shape': (6, 72), " + " " * 12000 + "}", None,
         "not a NumPy array member"),  # NumPy's own message spans lines
    ],
    ids=["S0", "U0", "no-fields", "negative", "huge-empty", "descr-int", "descr-dict", "long"],
)  # fmt: skip
def test_forged_headers_are_one_line(tmp_path, capsys, header, data, words):
    good = tmp_path / "good.npz"
    _savez(good)
    bad = tmp_path / "bad.npz"
    rewrite_member(good, bad, "poses.npy", lambda raw: with_header(raw, header, data))
    tracemalloc.start()
    try:
        with pytest.raises(ModelFormatError, match=r"bad\.npz: 'poses'") as e:
            load_npz(bad)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert words in str(e.value) and "\n" not in str(e.value) and len(str(e.value)) < 400
    assert peak < 20e6, peak
    assert words in _one_line_error(capsys, ["export", bad, "-o", tmp_path / "o.bvh"])


def test_python2_header_is_read_quietly(tmp_path, capsys):
    """A header with Python 2 longs (``6L``) goes through NumPy's clean-up, which warns: the
    array is read as NumPy reads it, and nothing but the command's output is printed."""
    good = tmp_path / "good.npz"
    _savez(good, compressed=True)
    old = tmp_path / "old.npz"
    py2 = "{'descr': '<f4', 'fortran_order': False, 'shape': (6L, 72L), }"
    rewrite_member(good, old, "poses.npy", lambda raw: with_header(raw, py2))
    with np.load(old) as ref, pytest.warns(UserWarning):
        expected = ref["poses"]
    assert np.array_equal(read_npz(old, ["poses"])["poses"], expected)
    capsys.readouterr()
    assert main(["info", str(old)]) == 0
    assert capsys.readouterr().err == ""
