"""Reading untrusted ``.npz`` archives: only the members asked for, each header checked first.

``numpy.load`` allocates whatever shape a member's header claims before reading its data, and
decompresses a member whole when it is accessed. A file of a few kilobytes can therefore ask
for terabytes. Here each member's header is read and checked against the member's real
(uncompressed) size in the zip directory before anything is allocated, object arrays are
refused without unpickling, and members nobody asked for are never decompressed.

Members stored uncompressed (what ``numpy.savez`` writes, and how the official body-model
files ship) are read straight from the file into the array, with one CRC-32 over the result;
compressed ones go through :mod:`zipfile`.
"""

from __future__ import annotations

import io
import math
import os
import struct
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.lib import format as npy_format

from .errors import SmplmocapError

__all__ = ["read_npz"]

#: a member's leading bytes read to parse its .npy header (NumPy itself refuses headers over
#: 10,000 characters)
_HEADER_PREFIX = 1 << 16
_LOCAL_HEADER = struct.Struct("<4s22xHH")  # signature, then the name and extra field lengths
_LOCAL_SIGNATURE = b"PK\x03\x04"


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
    (CRC-32) or too much data.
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
                if info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 1:
                    out[key] = _stored_member(raw, size, info, where, error)
                else:
                    out[key] = _member(zf, info, where, error)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, NotImplementedError) as exc:
        raise error(f"{p}: not a readable .npz file ({exc})") from None
    return out


def _header(fh: IO[bytes], where: str, error: type[SmplmocapError]) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of the .npy header at ``fh``'s position; object dtypes refused."""
    try:
        version = npy_format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(fh)
        else:
            shape, fortran, dtype = npy_format.read_array_header_2_0(fh)
    except (ValueError, TypeError, SyntaxError) as exc:
        raise error(f"{where}: not a NumPy array member ({exc})") from None
    if dtype.hasobject:
        raise error(f"{where}: holds pickled Python objects, refused (expected numbers or text)")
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


def _shaped(arr: np.ndarray, shape: tuple[int, ...], fortran: bool) -> np.ndarray:
    return arr.reshape(shape[::-1]).transpose() if fortran else arr.reshape(shape)


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, error: type[SmplmocapError]) -> Any:
    with zf.open(info) as fh:
        shape, fortran, dtype = _header(fh, where, error)
        arr, buf = _allocate(shape, dtype, info.file_size - fh.tell(), where, error)
        _fill(fh, buf, where, error)
        fh.read(1)  # reaching the end makes zipfile check the member's CRC
    return _shaped(arr, shape, fortran)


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
    return _shaped(arr, shape, fortran)
