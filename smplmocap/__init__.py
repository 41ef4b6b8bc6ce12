"""smplmocap: CMU motion capture (Acclaim ASF/AMC) as animated SMPL bodies.

Notebook use::

    import smplmocap
    motion = smplmocap.load("07.asf", "07_05.amc")   # a mocap.Capture: rig, channels, fps
    smpl = smplmocap.retarget(motion)                 # SMPLMotion, bundled stand-in body by default
    smpl.save("07_05.npz")
    smpl                                              # last line of a cell: the 3D player
    smplmocap.to_html(smpl, "walk.html")              # the player as one offline file

The core needs only NumPy and SciPy; the viewer, renderer and exporters import their optional
dependencies when first used.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from . import _moved
from ._version import __version__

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
    "CMU_JOINT_MAP": ("capture.joint_map", "CMU_JOINT_MAP"),
    "Capture": ("capture.mocap", "Capture"),
    "fidelity": ("fidelity_report", "fidelity"),
    "load": ("pipeline", "load"),
    "retarget": ("pipeline", "retarget"),
    "SMPLMotion": ("body.smpl_motion", "SMPLMotion"),
    "load_npz": ("body.smpl_motion", "load_npz"),
    "render_frames": ("view.render", "render_frames"),
    "show": ("view.player", "show"),
    "to_html": ("view.player", "to_html"),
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
    "to_html",
    "write_amc",
]


_moved.install()  # old module paths (smplmocap.export_gltf, ...) keep working, with a warning


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'smplmocap' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"smplmocap.{module}"), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


def _ipython_shell() -> Any:
    """The running IPython shell, or None; IPython itself is never imported here."""
    ipython = sys.modules.get("IPython")
    get_ipython = getattr(ipython, "get_ipython", None)
    return None if get_ipython is None else get_ipython()


# In a notebook (or an IPython shell) every motion, trial and capture displays as a player: the
# player registers its own formatters, the data classes know nothing of it. Elsewhere (a
# script, the command line) neither IPython nor the player is imported.
if _ipython_shell() is not None:
    from .view.player import register_formatters

    register_formatters(_ipython_shell())
