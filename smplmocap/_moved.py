"""Old import paths of modules that moved into subpackages, kept working for users' code.

``import smplmocap.pipeline`` still works; ``import smplmocap.export_gltf`` gives the module that
is now :mod:`smplmocap.export.gltf` (the same module object, so patching it patches the real one)
with a :class:`DeprecationWarning` naming the new path. The table is the changelog of the move;
nothing in the package itself imports an old path.

``smplmocap.export_bvh`` is not kept: that name is the public function, and a module imported
under it would replace the function on the package (``smplmocap.export_bvh(...)`` then raised
"'module' object is not callable"). The BVH writer is :mod:`smplmocap.export.bvh`.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from importlib.machinery import ModuleSpec
from types import ModuleType

__all__ = ["MOVED", "install"]

#: old module (under smplmocap) -> where it lives now
MOVED: dict[str, str] = {
    "rotations": "geometry.rotations",
    "kinematics": "geometry.kinematics",
    "lbs": "body.lbs",
    "forward": "body.forward",
    "body_params": "body.body_params",
    "model_files": "body.model_files",
    "model_load": "body.model_load",
    "families": "body.families",
    "standin": "body.standin",
    "smpl_motion": "body.smpl_motion",
    "body_match": "body.body_match",
    "resample": "body.resample",
    "mocap": "capture.mocap",
    "fk": "capture.fk",
    "glitches": "capture.glitches",
    "joint_map": "capture.joint_map",
    "bvh": "formats.bvh",
    "fbx": "formats.fbx",
    "alignment": "retargeting.alignment",
    "shape": "retargeting.shape",
    "fingers": "retargeting.fingers",
    "feet": "retargeting.feet",
    "contacts": "retargeting.contacts",
    "scene": "view.scene",
    "render": "view.render",
    "controls": "view.controls",
    "window": "view.window",
    "gl": "view.gl",
    "player": "view.player",
    "export_gltf": "export.gltf",
    "export_mesh": "export.mesh",
    "export_fbx": "export.fbx",
    "cluster": "batch.cluster",
}


class _OldPaths:
    """A meta-path finder for ``smplmocap.<old>``: the loader hands back the moved module."""

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> ModuleSpec | None:
        prefix, _, rest = fullname.partition(".")
        if prefix != "smplmocap" or rest.split(".")[0] not in MOVED:
            return None
        return ModuleSpec(fullname, self)

    def create_module(self, spec: ModuleSpec) -> ModuleType:
        old = spec.name[len("smplmocap."):]
        head, _, tail = old.partition(".")
        new = f"smplmocap.{MOVED[head]}" + (f".{tail}" if tail else "")
        warnings.warn(f"smplmocap.{old} moved to {new}; import it from there", DeprecationWarning,
                      stacklevel=2)
        module = importlib.import_module(new)
        spec.loader_state = module.__spec__  # the import system sets __spec__ to this alias's
        return module

    def exec_module(self, module: ModuleType) -> None:
        """The module ran already, under its new name; it keeps its own spec (importlib.resources
        and reload read it)."""
        module.__spec__ = module.__spec__.loader_state


def install() -> None:
    """Put the finder last on ``sys.meta_path`` (once): it answers only names no file has."""
    if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
        sys.meta_path.append(_OldPaths())
