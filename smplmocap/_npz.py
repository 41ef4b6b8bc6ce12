"""Reading untrusted ``.npz`` archives: only the members asked for, each header checked first.

``numpy.load`` allocates whatever shape a member's header claims before reading its data, and
decompresses a member whole when it is accessed. A file of a few kilobytes can therefore ask
for terabytes. Here each member's header is read and checked against the member's real
(uncompressed) size in the zip directory before anything is allocated, object arrays are
refused without unpickling, and members nobody asked for are never decompressed.

Members stored uncompressed (what ``numpy.savez`` writes, and how the official body-model
files ship) are read straight from the file into the array, with one CRC-32 over the result;
compressed ones go through :mod:`zipfile`.

Whatever NumPy's header parser or :mod:`zipfile` raises on a malformed archive or header
(``ValueError``, ``SyntaxError``, ``tokenize.TokenError`` from a header that needs NumPy's
Python 2 clean-up, ``zlib.error`` from a damaged compressed stream, ``RuntimeError`` for an
encrypted member, ``OverflowError`` from a 64-bit offset, ...) becomes the caller's error type,
one line naming the file and the member.
"""

from __future__ import annotations

import io
import logging
import lzma
import math
import os
import struct
import tokenize
import warnings
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.lib import format as npy_format

from .errors import SmplmocapError

__all__ = ["read_npz"]

log = logging.getLogger(__name__)

#: a member's leading bytes read to parse its .npy header (NumPy itself refuses headers over
#: 10,000 characters)
_HEADER_PREFIX = 1 << 16
_LOCAL_HEADER = struct.Struct("<4s22xHH")  # signature, then the name and extra field lengths
_LOCAL_SIGNATURE = b"PK\x03\x04"

#: what NumPy's .npy header parser raises for a malformed header: ValueError for most, and from
#: the Python it parses with, SyntaxError (ast.literal_eval), tokenize.TokenError (the clean-up
#: of Python 2 headers), RecursionError / MemoryError (deep nesting), TypeError, LookupError and
#: AttributeError (a ``descr`` of the wrong structure), struct.error, OverflowError
_HEADER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, TypeError, SyntaxError, tokenize.TokenError, struct.error, OverflowError,
    MemoryError, RecursionError, LookupError, AttributeError, EOFError,
)  # fmt: skip
#: what reading a damaged archive or member raises in :mod:`zipfile` and its decompressors:
#: BadZipFile (bad directory, CRC), zlib.error / lzma.LZMAError / OSError (a damaged compressed
#: stream), EOFError (a stream cut short), NotImplementedError (an unknown compression method),
#: RuntimeError (an encrypted member), UnicodeDecodeError (a name flagged UTF-8 that is not),
#: OverflowError (a 64-bit offset past what seek takes), struct.error, ValueError
_ZIP_ERRORS: tuple[type[BaseException], ...] = (
    zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, lzma.LZMAError, OSError, EOFError,
    NotImplementedError, RuntimeError, ValueError, OverflowError, struct.error,
)  # fmt: skip


def _reason(exc: BaseException, limit: int = 200) -> str:
    """``exc`` as a short single line (NumPy's messages can span lines and quote a whole header)."""
    kind = type(exc)
    name = kind.__qualname__
    if kind.__module__ != "builtins":
        name = f"{kind.__module__}.{name}"
    text = " ".join(str(exc).split()) or name
    if not isinstance(exc, (ValueError, zipfile.BadZipFile)):  # say what failed: "zlib.error: ..."
        text = f"{name}: {text}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_npz(
    path: str | os.PathLike[str],
    keys: Iterable[str] | None = None,
    *,
    error: type[SmplmocapError] = SmplmocapError,
    max_bytes: int = 1 << 30,
) -> dict[str, Any]:
    """``{key: array}`` for the members of ``path`` named in ``keys`` (None: all of them).

    max_bytes : the most the chosen members may hold uncompressed, together (checked against
    the zip directory before anything is decompressed, so a small file of compressed zeros
    cannot make the reader allocate gigabytes).
    Missing keys are simply absent from the result. Raises ``error`` (one line, naming the file
    and the member) for a broken archive, a forged header, an object array, a damaged member
    (CRC-32), too much data, or anything NumPy's header parser or :mod:`zipfile` raises on
    damage.
    """
    p = Path(path)
    wanted = None if keys is None else set(keys)
    out: dict[str, Any] = {}
    try:
        with p.open("rb") as raw, zipfile.ZipFile(p) as zf:
            size = os.fstat(raw.fileno()).st_size
            members = [i for i in zf.infolist() if i.filename.endswith(".npy")
                       and (wanted is None or i.filename[:-4] in wanted)]  # fmt: skip
            total = sum(i.file_size for i in members)
            if total > max_bytes:
                raise error(f"{p}: the arrays to read hold {total:,} bytes uncompressed, more than "
                            f"the {max_bytes:,} this reader allows")  # fmt: skip
            for info in members:
                key = info.filename[:-4]
                where = f"{p}: {key!r}"
                try:
                    if info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 1:
                        out[key] = _stored_member(raw, size, info, where, error)
                    else:
                        out[key] = _member(zf, info, where, error)
                except error:
                    raise
                except _ZIP_ERRORS as exc:
                    raise error(f"{where}: a damaged member ({_reason(exc)})") from None
    except error:
        raise
    except _ZIP_ERRORS as exc:
        raise error(f"{p}: not a readable .npz file ({_reason(exc)})") from None
    return out


def _header(fh: IO[bytes], where: str, error: type[SmplmocapError]) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of the .npy header at ``fh``'s position; object dtypes,
    negative dimensions and elements of zero bytes (``|S0``: NumPy would allocate one byte per
    claimed element) refused."""
    try:
        with warnings.catch_warnings(record=True) as caught:  # a Python 2 header: read, noted
            warnings.simplefilter("always")
            version = npy_format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = npy_format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = npy_format.read_array_header_2_0(fh)
    except _HEADER_ERRORS as exc:
        raise error(f"{where}: not a NumPy array member ({_reason(exc)})") from None
    for w in caught:
        log.debug("%s: %s", where, w.message)
    if dtype.hasobject:
        raise error(f"{where}: holds pickled Python objects, refused (expected numbers or text)")
    if any(d < 0 for d in shape):
        raise error(f"{where}: header claims shape {shape}, a negative dimension")
    if dtype.itemsize == 0 and math.prod(shape):
        raise error(f"{where}: header claims {shape} elements of {dtype}, zero bytes each")
    return shape, fortran, dtype


def _allocate(shape: tuple[int, ...], dtype: np.dtype, data_bytes: int, where: str,
              error: type[SmplmocapError]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(array (count,), its bytes (nbytes,) uint8), once the header's claim matches the member."""
    count = math.prod(shape)
    nbytes = count * dtype.itemsize
    if nbytes != data_bytes:
        raise error(f"{where}: header claims {shape} {dtype} ({nbytes:,} bytes) but the member "
                    f"holds {max(data_bytes, 0):,} bytes")  # fmt: skip
    arr = np.empty(count, dtype=dtype)
    return arr, (arr.view(np.uint8) if nbytes else np.empty(0, np.uint8))  # the same memory


def _fill(fh: IO[bytes], buf: np.ndarray, where: str, error: type[SmplmocapError]) -> None:
    got = 0
    while got < buf.size:
        n = fh.readinto(buf[got:])
        if not n:
            raise error(f"{where}: truncated: {got:,} of {buf.size:,} bytes")
        got += n


def _shaped(arr: np.ndarray, shape: tuple[int, ...], fortran: bool, where: str,
            error: type[SmplmocapError]) -> np.ndarray:  # fmt: skip
    try:  # (10**30, 0) holds no elements, yet NumPy takes no dimension past 2**63
        return arr.reshape(shape[::-1]).transpose() if fortran else arr.reshape(shape)
    except ValueError as exc:
        raise error(f"{where}: header claims shape {shape}, which NumPy refuses "
                    f"({_reason(exc)})") from None  # fmt: skip


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, error: type[SmplmocapError]) -> Any:
    with zf.open(info) as fh:
        shape, fortran, dtype = _header(fh, where, error)
        arr, buf = _allocate(shape, dtype, info.file_size - fh.tell(), where, error)
        _fill(fh, buf, where, error)
        fh.read(1)  # reaching the end makes zipfile check the member's CRC
    return _shaped(arr, shape, fortran, where, error)


def _stored_member(raw: IO[bytes], file_size: int, info: zipfile.ZipInfo, where: str,
                   error: type[SmplmocapError]) -> Any:  # fmt: skip
    """An uncompressed member read in place: no chunked copies, one CRC-32 over the bytes."""
    raw.seek(info.header_offset)
    local = raw.read(_LOCAL_HEADER.size)
    if len(local) != _LOCAL_HEADER.size or local[:4] != _LOCAL_SIGNATURE:
        raise error(f"{where}: damaged archive: no local header at byte {info.header_offset:,}")
    _, name_len, extra_len = _LOCAL_HEADER.unpack(local)
    start = info.header_offset + _LOCAL_HEADER.size + name_len + extra_len
    if info.compress_size != info.file_size or start + info.file_size > file_size:
        raise error(f"{where}: truncated: the member's {info.file_size:,} bytes run past the end "
                    f"of the file")  # fmt: skip
    raw.seek(start)
    prefix = raw.read(min(info.file_size, _HEADER_PREFIX))
    head = io.BytesIO(prefix)
    shape, fortran, dtype = _header(head, where, error)
    header = head.tell()
    arr, buf = _allocate(shape, dtype, info.file_size - header, where, error)
    raw.seek(start + header)
    _fill(raw, buf, where, error)
    if zlib.crc32(buf, zlib.crc32(prefix[:header])) != info.CRC:
        raise error(f"{where}: damaged: its CRC-32 does not match the archive's (a corrupt or "
                    "partial download?)")  # fmt: skip
    return _shaped(arr, shape, fortran, where, error)
