"""Exports that open in other tools: animated glTF (``.glb``), FBX (through Blender), BVH, and
mesh sequences.

All three take an in-memory :class:`~smplmocap.body.smpl_motion.SMPLMotion` and the
:class:`~smplmocap.smpl_model.SMPLModel` it was retargeted to (``None`` = the bundled stand-in)::

    import smplmocap
    from smplmocap.export import export_glb, export_bvh, export_mesh_sequence

    smpl = smplmocap.retarget(smplmocap.load("07.asf", "07_05.amc"))
    export_glb(smpl, None, "07_05.glb")                      # skinned, animated, Y-up
    export_bvh(smpl, None, "07_05.bvh", units="cm")           # ZXY Euler channels, degrees
    export_mesh_sequence(smpl, None, "07_05_obj", format="obj", frames="0:120:4")

Details of each format are in :mod:`smplmocap.export.gltf`, :mod:`smplmocap.export.bvh` and
:mod:`smplmocap.export.mesh`. Writes are atomic and never replace an existing file unless
``overwrite=True``. Only the glTF writer needs an extra package (``pygltflib``, imported when
used); BVH and mesh sequences need NumPy and SciPy only.
"""

from __future__ import annotations

from ..body.resample import resample_motion
from ._util import ExportError, frame_indices, parse_frames
from .bvh import BVH, BVHParseError, bvh_joint_positions, bvh_text, export_bvh, read_bvh
from .fbx import export_fbx
from .gltf import build_gltf, export_glb, gltf_skinned_vertices
from .mesh import MESH_FORMATS, export_mesh_sequence, obj_bytes, ply_bytes

__all__ = [
    "BVH",
    "MESH_FORMATS",
    "BVHParseError",
    "ExportError",
    "build_gltf",
    "bvh_joint_positions",
    "bvh_text",
    "export_bvh",
    "export_fbx",
    "export_glb",
    "export_mesh_sequence",
    "frame_indices",
    "gltf_skinned_vertices",
    "obj_bytes",
    "parse_frames",
    "ply_bytes",
    "read_bvh",
    "resample_motion",
]
