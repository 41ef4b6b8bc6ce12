"""Reading untrusted ``.npz`` archives: only the members asked for, each header checked first.

``numpy.load`` allocates whatever shape a member's header claims before reading its data, and
decompresses a member whole when it is accessed. A file of a few kilobytes can therefore ask
for terabytes. Here each member's header is read and checked against the member's real
(uncompressed) size in the zip directory before anything is allocated, object arrays are
refused without unpickling, and members nobody asked for are never decompressed.
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

from .errors import SmplmocapError

__all__ = ["read_npz"]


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
    and the member) for a broken archive, a forged header, an object array or too much data.
    """
    p = Path(path)
    wanted = None if keys is None else set(keys)
    out: dict[str, Any] = {}
    try:
        with zipfile.ZipFile(p) as zf:
            members = [i for i in zf.infolist() if i.filename.endswith(".npy")
                       and (wanted is None or i.filename[:-4] in wanted)]  # fmt: skip
            total = sum(i.file_size for i in members)
            if total > max_bytes:
                raise error(f"{p}: the arrays to read hold {total:,} bytes uncompressed, more than "
                            f"the {max_bytes:,} this reader allows")  # fmt: skip
            for info in members:
                key = info.filename[:-4]
                out[key] = _member(zf, info, f"{p}: {key!r}", error)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, NotImplementedError) as exc:
        raise error(f"{p}: not a readable .npz file ({exc})") from None
    return out


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, error: type[SmplmocapError]) -> Any:
    with zf.open(info) as fh:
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
        count = math.prod(shape)
        nbytes = count * dtype.itemsize
        header = fh.tell()
        if nbytes != info.file_size - header:
            raise error(f"{where}: header claims {shape} {dtype} ({nbytes:,} bytes) but the member "
                        f"holds {max(info.file_size - header, 0):,} bytes")  # fmt: skip
        arr = np.empty(count, dtype=dtype)
        raw = arr.view(np.uint8) if nbytes else np.empty(0, np.uint8)  # (nbytes,) the same memory
        got = 0
        while got < nbytes:
            n = fh.readinto(raw[got:])
            if not n:
                raise error(f"{where}: truncated: {got:,} of {nbytes:,} bytes")
            got += n
        fh.read(1)  # reaching the end makes zipfile check the member's CRC
    if fortran:
        return arr.reshape(shape[::-1]).transpose()
    return arr.reshape(shape)
