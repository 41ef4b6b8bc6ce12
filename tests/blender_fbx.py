"""Run inside Blender (``blender -b --factory-startup --python THIS -- JOBS_JSON``): the second,
independent FBX reader of tests/test_fbx.py and bench/fbx_convert.py.

JOBS_JSON is a list of jobs done in order in one Blender process (each starts from an empty
scene):

- ``{"op": "dump", "fbx": path, "take": name|null, "out": path.npz}``: import the FBX with
  Blender's importer (default options) and write, for every frame of the take's action, each
  bone's head world position and world rotation in the FBX's own Y-up frame (Blender's
  importer turns a Y-up file into its Z-up world, ``(x, y, z) -> (x, -z, y)``; this turns it
  back), in metres: ``names (B,)``, ``heads (F, B, 3)``, ``rotmats (F, B, 3, 3)``, ``fps``.
- ``{"op": "bvh_to_fbx", "bvh": path, "fbx": path}``: import a BVH (Blender's importer, its
  default scale) and export it with Blender's FBX exporter, animation baked, with a small cube
  skinned to the armature (as a character's mesh is) so that the file has a bind pose.
- ``{"op": "no_armature", "fbx": path}``: an animated cube and no armature.
- ``{"op": "chain", "fbx": path}``: a four-bone chain (not a human), two animated takes.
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
    first, last = (round(v) for v in action.frame_range)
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


def skin_a_cube(arm) -> None:
    """A small cube bound to the armature (empty vertex groups for every bone)."""
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_cube_add(size=0.1)
    cube = bpy.context.active_object
    bpy.ops.object.select_all(action="DESELECT")
    cube.select_set(True)
    arm.select_set(True)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.parent_set(type="ARMATURE_NAME")


def chain(path) -> None:
    """A non-humanoid armature: a chain of four bones (a tail), two animated actions, written
    with both as takes ``wag`` and ``curl``."""
    bpy.ops.object.armature_add(enter_editmode=True)
    arm = bpy.context.active_object
    eb = arm.data.edit_bones
    bones = [eb[0]]
    bones[0].name = "seg0"
    for k in range(1, 4):
        b = eb.new(f"seg{k}")
        b.head = bones[-1].tail
        b.tail = b.head + (bones[-1].tail - bones[-1].head)
        b.parent = bones[-1]
        b.use_connect = True
        bones.append(b)
    bpy.ops.object.mode_set(mode="POSE")
    arm.animation_data_create()
    for name, axis in (("wag", 0), ("curl", 2)):
        action = bpy.data.actions.new(name)
        action.use_fake_user = True
        arm.animation_data.action = action
        for f, ang in ((1, 0.0), (10, 0.5), (20, 0.0)):
            for pb in arm.pose.bones:
                pb.rotation_mode = "XYZ"
                pb.rotation_euler = (0, 0, 0)
                pb.rotation_euler[axis] = ang
                pb.keyframe_insert("rotation_euler", frame=f)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 20
    bpy.ops.export_scene.fbx(filepath=path, bake_anim=True, add_leaf_bones=False,
                             bake_anim_use_all_actions=True, bake_anim_use_nla_strips=False)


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
            arm = bpy.context.active_object
            first, last = (round(v) for v in arm.animation_data.action.frame_range)
            scene = bpy.context.scene
            scene.frame_start, scene.frame_end = first, last  # the importer adds one frame
            skin_a_cube(arm)  # so that the exporter writes a bind pose: the rig's rest
            bpy.ops.export_scene.fbx(filepath=job["fbx"], bake_anim=True, add_leaf_bones=False,
                                     bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False)
        elif job["op"] == "no_armature":
            bpy.ops.mesh.primitive_cube_add(size=1.0)
            cube = bpy.context.active_object
            cube.keyframe_insert("location", frame=1)
            cube.location.x = 2.0
            cube.keyframe_insert("location", frame=20)
            bpy.ops.export_scene.fbx(filepath=job["fbx"], bake_anim=True)
        elif job["op"] == "chain":
            chain(job["fbx"])
        elif job["op"] == "time":
            t0 = time.perf_counter()
            arm, action = import_fbx(job["fbx"], job.get("take"))
            world_matrices(arm, action)
            print(f"BLENDER_SECONDS {time.perf_counter() - t0:.6f}", flush=True)
        else:
            raise SystemExit(f"unknown job {job['op']!r}")


main()
