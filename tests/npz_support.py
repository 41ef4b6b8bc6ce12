"""Damaged ``.npz`` files for the tests, written from the formats' definitions: a ``.npy``
member (format 1.0) is the magic ``\\x93NUMPY``, two version bytes, the header's length as a
little-endian uint16, the header (a Python dict literal, padded with spaces, ending in a
newline), then the data; the ``.npz`` around the members is the standard library's ``zipfile``.

Each patcher changes the header only, so the zip checksums stay valid and the data is as written.
"""

from __future__ import annotations

import io
import struct
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

#: bytes before a format 1.0 header: magic (6), version (2), header length (2)
HEADER_START = 10


def motion_arrays() -> dict[str, np.ndarray]:
    """A small valid motion ``.npz``'s arrays (6 frames, SMPL layout, Y-up, seeded)."""
    rng = np.random.default_rng(1)
    return {
        "poses": (rng.normal(size=(6, 72)) * 0.2).astype(np.float32),
        "trans": rng.normal(size=(6, 3)).astype(np.float32),
        "betas": np.zeros(10, np.float32),
        "gender": np.array("neutral"),
        "mocap_framerate": np.array(120.0),
        "up": np.array("y"),
        "rest_pelvis": np.array([0.0, 0.9, 0.0], np.float32),
    }


def npy_bytes(a: np.ndarray) -> bytes:
    """``a`` as NumPy writes a ``.npy`` file (no pickles)."""
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def header_length(raw: bytes) -> int:
    """The length of a format 1.0 member's header (after its first :data:`HEADER_START` bytes)."""
    return struct.unpack("<H", raw[8:HEADER_START])[0]


def with_header(raw: bytes, text: str, data: bytes | None = None) -> bytes:
    """The member ``raw`` with the header dict ``text`` (padded to a multiple of 64 bytes, never
    shorter than the old header) and ``data`` after it (None: the member's own data)."""
    hlen = header_length(raw)
    body = text.encode("latin-1")
    size = max(hlen, -(-(len(body) + 11) // 64) * 64 - 10)
    return raw[:8] + struct.pack("<H", size) + body.ljust(size - 1) + b"\n" + (
        raw[HEADER_START + hlen :] if data is None else data
    )


def patch_header(raw: bytes, start: int, stop: int, new: bytes) -> bytes:
    """The member ``raw`` with bytes ``start:stop`` of its header (counted from the header's
    first byte) replaced by ``new``, cut or padded with spaces to the same width: the header
    keeps its length."""
    a, b = HEADER_START + start, HEADER_START + stop
    return raw[:a] + new[: b - a].ljust(b - a, b" ") + raw[b:]


def with_shape(raw: bytes, shape: tuple[int, ...]) -> bytes:
    """The member ``raw`` with its header claiming ``shape`` (the header keeps its length)."""
    hlen = header_length(raw)
    header = raw[HEADER_START : HEADER_START + hlen].decode("latin-1")
    a = header.index("'shape': (") + len("'shape': (")
    b = header.index(")", a)
    new = header[:a] + ", ".join(map(str, shape)) + "," + header[b:]
    new = new.rstrip() + " " * (hlen - len(new.rstrip()) - 1) + "\n"
    assert len(new) == hlen, "the shape does not fit in the header"
    return raw[:HEADER_START] + new.encode("latin-1") + raw[HEADER_START + hlen :]


def npz_bytes(members: Mapping[str, bytes]) -> bytes:
    """An ``.npz`` (a stored zip) of the members ``name.npy -> bytes``."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def rewrite_member(src: Path, dst: Path, member: str, edit: Callable[[bytes], bytes]) -> None:
    """``src`` rewritten to ``dst`` with ``member``'s bytes passed through ``edit``, each member
    stored with its original compression (the zip checksums are valid: only the header is bad)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == member:
                data = edit(data)
            zout.writestr(info.filename, data, compress_type=info.compress_type)


def forge_shape(path: Path, member: str, shape: tuple[int, ...]) -> None:
    """Rewrite ``path`` in place (stored) with ``member``'s header claiming ``shape``
    (:func:`with_shape`), its data untouched."""
    with zipfile.ZipFile(path) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    members[member] = with_shape(members[member], shape)
    Path(path).write_bytes(npz_bytes(members))
