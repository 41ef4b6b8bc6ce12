"""Mesh sequences: one ``.obj`` or binary ``.ply`` per frame, or one ``.npz`` of all vertices.

The vertices are the full SMPL forward pass (``model.forward``: shape and pose blend shapes,
linear blend skinning, translation), in metres, Y-up unless ``up="z"`` (baked rotation).

- ``obj`` / ``ply``: ``OUT_DIR/frame_000123.obj`` (or ``.ply``), named by the frame's index in
  the motion, zero-padded to the width of the largest index (at least 4 digits). OBJ is text
  (``v x y z`` with 6 decimals, ``f a b c`` 1-based); PLY is binary little-endian (float32
  x y z, uchar count + int32 indices per face).
- ``npz``: ``vertices`` (F, N, 3) float32, ``joints`` (F, J, 3) float32, ``faces`` (M, 3) int32,
  ``frame_indices`` (F,), ``fps``, ``up``.

Writing is atomic: a new folder is filled under a hidden temporary name and renamed when complete;
into an existing folder every file is written atomically, nothing is written if any target file
exists (unless ``overwrite``), and the files already written are removed if the export fails.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._io import atomic_open, atomic_path, check_writable, fsync_complete, write_errors
from ..errors import OutputExistsError
from ..pipeline import resolve_model
from ._util import ExportError, prepare_motion, progress_bar, up_rotation

log = logging.getLogger(__name__)

__all__ = ["MESH_FORMATS", "export_mesh_sequence", "obj_bytes", "ply_bytes", "posed_vertices"]

MESH_FORMATS = ("obj", "ply", "npz")


def _faces_obj(faces: NDArray[np.integer]) -> str:
    f = np.asarray(faces, dtype=np.int64) + 1  # OBJ is 1-based
    return ("f %d %d %d\n" * f.shape[0]) % tuple(f.ravel().tolist())


def obj_bytes(
    vertices: NDArray[np.floating], faces: NDArray[np.integer], *, _faces_text: str | None = None
) -> bytes:
    """OBJ text of one mesh. vertices (N, 3), faces (M, 3) 0-based. Vectorised formatting."""
    v = np.asarray(vertices, dtype=np.float64)
    text = ("v %.6f %.6f %.6f\n" * v.shape[0]) % tuple(v.ravel().tolist())
    return (text + (_faces_text if _faces_text is not None else _faces_obj(faces))).encode("ascii")


def _ply_faces(faces: NDArray[np.integer]) -> bytes:
    f = np.asarray(faces)
    rec = np.empty(f.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    return rec.tobytes()


def ply_bytes(
    vertices: NDArray[np.floating], faces: NDArray[np.integer], *, _faces_bin: bytes | None = None
) -> bytes:
    """Binary little-endian PLY of one mesh. vertices (N, 3), faces (M, 3) 0-based."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment smplmocap\n"
        f"element vertex {v.shape[0]}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    return header + v.tobytes() + (_faces_bin if _faces_bin is not None else _ply_faces(faces))


def posed_vertices(
    motion: Any, model: Any, *, chunk: int = 128, up: str = "y"
) -> Iterator[tuple[int, NDArray[np.float32], NDArray[np.float32]]]:
    """Yield (first frame, vertices (K, N, 3) float32, joints (K, J, 3) float32) chunk by chunk."""
    U = up_rotation(up).astype(np.float32)
    pose = np.asarray(motion.pose)
    trans = np.asarray(motion.trans)
    expr = getattr(motion, "expression", None)
    if getattr(model, "expr_dirs", None) is None:
        expr = None  # the model has no face expression (prepare_motion's fit dropped it)
    for start in range(0, pose.shape[0], chunk):
        face = {} if expr is None else {"expression": expr[start : start + chunk]}
        out = model.forward(
            pose[start : start + chunk], betas=motion.betas, trans=trans[start : start + chunk], **face
        )
        v = np.asarray(out.vertices, dtype=np.float32)  # (K, N, 3)
        j = np.asarray(out.joints, dtype=np.float32)  # (K, J, 3)
        if up != "y":
            v, j = v @ U.T, j @ U.T
        yield start, v, j


@contextlib.contextmanager
def _output_dir(out: Path, names: list[str], overwrite: bool) -> Iterator[tuple[Path, bool]]:
    """Yield (folder to write into, write-each-file-atomically?)."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out}: exists and is not a directory")
    if out.is_dir():
        clash = [n for n in names if (out / n).exists()]
        if clash and not overwrite:
            raise OutputExistsError(
                f"{out / clash[0]}: already exists ({len(clash)} of the {len(names)} files);"
                " pass overwrite=True / --overwrite to replace them"
            )
        yield out, True
        return
    with write_errors(out):
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    try:
        with write_errors(out):
            yield tmp, False
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def export_mesh_sequence(
    motion: Any,
    model: Any = None,
    out: str | os.PathLike[str] = "meshes",
    *,
    format: str = "obj",
    frames: str | slice | None = None,
    up: str = "y",
    overwrite: bool = False,
    progress: bool = False,
    chunk: int = 128,
) -> Path:
    """Write the posed body of every selected frame; returns the folder (or the ``.npz`` path).

    format : ``"obj"`` or ``"ply"`` (``out`` is a folder, one file per frame) or ``"npz"``
        (``out`` is the ``.npz`` file, or a folder that receives ``vertices.npz``).
    frames : ``"START:STOP[:STEP]"``; file names keep the frame's index in the motion.
    progress : show a tqdm bar (one step per frame).
    """
    fmt = str(format).lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise ExportError(f"mesh format must be one of {', '.join(MESH_FORMATS)}, got {format!r}")
    model = resolve_model(model)
    up_rotation(up)
    sel, idx = prepare_motion(motion, model, frames)
    out_p = Path(out)
    faces = np.asarray(model.faces)
    bar = progress_bar(progress, total=idx.size, unit="frame", desc=f"export {out_p.name}",
                       leave=False)  # fmt: skip
    try:
        if fmt == "npz":
            return _export_npz(sel, model, out_p, idx, faces, up, overwrite, chunk, bar)
        width = max(4, len(str(int(idx[-1]))))
        names = [f"frame_{int(k):0{width}d}.{fmt}" for k in idx]
        faces_cache: Any = _faces_obj(faces) if fmt == "obj" else _ply_faces(faces)
        written: list[Path] = []
        with _output_dir(out_p, names, overwrite) as (folder, each_atomic):
            try:
                for start, verts, _ in posed_vertices(sel, model, chunk=chunk, up=up):
                    for k in range(verts.shape[0]):  # one file per frame
                        data = (
                            obj_bytes(verts[k], faces, _faces_text=faces_cache)
                            if fmt == "obj"
                            else ply_bytes(verts[k], faces, _faces_bin=faces_cache)
                        )
                        target = folder / names[start + k]
                        if each_atomic:
                            with atomic_open(target, "wb", overwrite=overwrite) as fh:
                                fh.write(data)
                            written.append(target)
                        else:
                            target.write_bytes(data)
                        bar.update(1)
            except BaseException:
                if each_atomic and not overwrite:  # leave an existing folder as it was
                    for w in written:
                        with contextlib.suppress(OSError):
                            w.unlink()
                raise
        log.info("wrote %d %s files to %s", len(names), fmt, out_p)
        return out_p
    finally:
        bar.close()


def _export_npz(
    sel: Any,
    model: Any,
    out_p: Path,
    idx: NDArray[np.int64],
    faces: Any,
    up: str,
    overwrite: bool,
    chunk: int,
    bar: Any,
) -> Path:
    if out_p.suffix.lower() != ".npz":
        if out_p.exists() and not out_p.is_dir():
            raise ExportError(f"{out_p}: expected a .npz file name or a folder")
        out_p = out_p / "vertices.npz"
    check_writable(out_p, overwrite=overwrite)
    nf = idx.size
    n_verts = np.asarray(model.weights).shape[0]
    vertices = np.empty((nf, n_verts, 3), np.float32)  # (F, N, 3)
    joints = np.empty((nf, len(model.parents), 3), np.float32)  # (F, J, 3)
    for start, v, j in posed_vertices(sel, model, chunk=chunk, up=up):
        vertices[start : start + v.shape[0]] = v
        joints[start : start + j.shape[0]] = j
        bar.update(v.shape[0])
    with atomic_path(out_p, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh,
            vertices=vertices,
            joints=joints,
            faces=np.asarray(faces, dtype=np.int32),
            frame_indices=idx,
            fps=np.float64(sel.fps),
            up=np.str_(up),
        )
        fsync_complete(fh, out_p)
    log.info("wrote %s", out_p)
    return out_p


