"""Run inside Blender (``blender -b --factory-startup --python THIS -- JOBS_JSON``): the second,
independent FBX reader of tests/test_fbx.py and bench/fbx_convert.py.

JOBS_JSON is a list of jobs done in order in one Blender process (each starts from an empty
scene):

- ``{"op": "dump", "fbx": path, "take": name|null, "out": path.npz}``: import the FBX with
  Blender's importer (default options) and write, for every frame of the take's action, each
  bone's head world position and world rotation in the FBX's own Y-up frame (Blender's
  importer turns a Y-up file into its Z-up world, ``(x, y, z) -> (x, -z, y)``; this turns it
  back), in metres: ``names (B,)``, ``heads (F, B, 3)``, ``rotmats (F, B, 3, 3)``, ``fps``.
- ``{"op": "bvh_to_fbx", "bvh": path, "fbx": path}``: import a BVH (Blender's importer) and
  export it with Blender's FBX exporter, animation baked.
- ``{"op": "time", "fbx": path}``: only the import and the per-frame world matrices; writes
  nothing (for the benchmark: the seconds taken are printed as ``BLENDER_SECONDS t``).
"""

import json
import sys
import time

import bpy  # type: ignore[import-not-found]
import numpy as np

# Blender Z-up world -> the FBX's Y-up (column vectors): (x, y, z)_blender = (x, -z, y)_fbx
TO_FBX = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


def _patch_bvh_importer() -> None:
    """Blender 3.4's BVH importer opens files with mode 'rU', which Python 3.11 rejects."""
    import builtins

    import io_anim_bvh.import_bvh as ib  # type: ignore[import-not-found]

    def _open(file, mode="r", *a, **k):
        return builtins.open(file, mode.replace("U", ""), *a, **k)

    ib.open = _open


def clear() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def import_fbx(path, take):
    bpy.ops.import_scene.fbx(filepath=path)
    arms = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise SystemExit(f"{path}: expected one armature, found {len(arms)}")
    arm = arms[0]
    actions = [a for a in bpy.data.actions if a.fcurves]
    if take is not None:
        actions = [a for a in actions if f"|{take}|" in a.name or a.name == take]
    # the take with the longest range (Mixamo files carry an empty "Take 001" too)
    action = max(actions, key=lambda a: a.frame_range[1] - a.frame_range[0])
    arm.animation_data.action = action
    return arm, action


def world_matrices(arm, action):
    scene = bpy.context.scene
    first, last = (int(round(v)) for v in action.frame_range)
    bones = list(arm.pose.bones)
    heads = np.empty((last - first + 1, len(bones), 3))
    rots = np.empty((last - first + 1, len(bones), 3, 3))
    for i, f in enumerate(range(first, last + 1)):
        scene.frame_set(f)
        mw = arm.matrix_world
        for b, pb in enumerate(bones):
            m = mw @ pb.matrix
            heads[i, b] = m.translation
            r = np.array(m.to_3x3().normalized())
            rots[i, b] = r
    return [b.name for b in bones], heads, rots


def main() -> None:
    jobs = json.loads(sys.argv[sys.argv.index("--") + 1])
    for job in jobs:
        clear()
        if job["op"] == "dump":
            arm, action = import_fbx(job["fbx"], job.get("take"))
            for obj in [o for o in bpy.context.scene.objects if o.type == "MESH"]:
                bpy.data.objects.remove(obj)  # skinning each frame is not needed for the bones
            names, heads, rots = world_matrices(arm, action)
            np.savez(
                job["out"],
                names=np.array(names),
                heads=heads @ TO_FBX.T,
                rotmats=TO_FBX @ rots,
                fps=bpy.context.scene.render.fps / bpy.context.scene.render.fps_base,
                action=action.name,
            )
        elif job["op"] == "bvh_to_fbx":
            _patch_bvh_importer()
            bpy.ops.import_anim.bvh(filepath=job["bvh"], update_scene_fps=True,
                                    update_scene_duration=True)
            bpy.ops.export_scene.fbx(filepath=job["fbx"], bake_anim=True, add_leaf_bones=False,
                                     bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False)
        elif job["op"] == "time":
            t0 = time.perf_counter()
            arm, action = import_fbx(job["fbx"], job.get("take"))
            world_matrices(arm, action)
            print(f"BLENDER_SECONDS {time.perf_counter() - t0:.6f}", flush=True)
        else:
            raise SystemExit(f"unknown job {job['op']!r}")


main()
