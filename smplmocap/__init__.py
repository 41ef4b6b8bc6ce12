"""smplmocap: CMU motion capture (Acclaim ASF/AMC) as animated SMPL bodies.

Notebook use::

    import smplmocap
    motion = smplmocap.load("07.asf", "07_05.amc")   # a mocap.Capture: rig, channels, fps
    smpl = smplmocap.retarget(motion)                 # SMPLMotion, bundled stand-in body by default
    smpl.save("07_05.npz")

The core needs only NumPy and SciPy; the viewer, renderer and exporters import their optional
dependencies when first used.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

# name -> (module, attribute); resolved on first access so that `import smplmocap` stays light
# and never touches OpenGL or pygame.
_LAZY: dict[str, tuple[str, str]] = {
    "read_asf": ("asf_amc", "read_asf"),
    "read_amc": ("asf_amc", "read_amc"),
    "write_amc": ("asf_amc", "write_amc"),
    "forward_kinematics": ("asf_amc", "forward_kinematics"),
    "Skeleton": ("asf_amc", "Skeleton"),
    "Bone": ("asf_amc", "Bone"),
    "Motion": ("asf_amc", "Motion"),
    "SMPLModel": ("smpl_model", "SMPLModel"),
    "Imitator": ("imitator", "Imitator"),
    "CMU_JOINT_MAP": ("joint_map", "CMU_JOINT_MAP"),
    "Capture": ("mocap", "Capture"),
    "fidelity": ("fidelity_report", "fidelity"),
    "load": ("pipeline", "load"),
    "retarget": ("pipeline", "retarget"),
    "SMPLMotion": ("smpl_motion", "SMPLMotion"),
    "load_npz": ("smpl_motion", "load_npz"),
    "render_frames": ("render", "render_frames"),
    "show": ("player", "show"),
    "export_glb": ("export", "export_glb"),
    "export_bvh": ("export", "export_bvh"),
    "export_mesh_sequence": ("export", "export_mesh_sequence"),
}

__all__ = [
    "CMU_JOINT_MAP",
    "Bone",
    "Capture",
    "Imitator",
    "Motion",
    "SMPLModel",
    "SMPLMotion",
    "Skeleton",
    "__version__",
    "export_bvh",
    "export_glb",
    "export_mesh_sequence",
    "fidelity",
    "forward_kinematics",
    "load",
    "load_npz",
    "read_amc",
    "read_asf",
    "render_frames",
    "retarget",
    "show",
    "write_amc",
]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'smplmocap' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(f"smplmocap.{module}"), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
