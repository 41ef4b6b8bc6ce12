"""Run inside Blender (``blender -b --factory-startup --python THIS -- ARGS_JSON``); used by
tests/test_export_blender.py. Imports a .glb and/or a .bvh with Blender's own importers and writes
what Blender sees: bone count, action frame range, and bone head world positions at given frames.

ARGS_JSON: {"glb": path|null, "bvh": path|null, "fps": 120, "frames": [k...],
            "bones": ["left_knee", ...], "out": path, "mesh_frames": [k...] (optional)}
Frames k are 0-based frame indices of the exported motion.
"""

import json
import sys

import bpy  # type: ignore[import-not-found]


def _patch_bvh_importer() -> None:
    """Blender 3.4's BVH importer opens files with mode 'rU', which Python 3.11 rejects (Debian
    builds Blender 3.4 against Python 3.11). Give that module an ``open`` that drops the 'U'."""
    import builtins

    import io_anim_bvh.import_bvh as ib  # type: ignore[import-not-found]

    def _open(file, mode="r", *a, **k):
        return builtins.open(file, mode.replace("U", ""), *a, **k)

    ib.open = _open


def clear() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def armature():
    arms = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise SystemExit(f"expected one armature, found {len(arms)}")
    return arms[0]


def sample(arm, frame_of, frames, bones):
    scene = bpy.context.scene
    out = {}
    for k in frames:
        f = frame_of(k)
        whole = int(f // 1)
        scene.frame_set(whole, subframe=float(f - whole))
        bpy.context.view_layer.update()
        out[str(k)] = {b: list(arm.matrix_world @ arm.pose.bones[b].head) for b in bones}
    return out


def mesh_vertices(frame_of, frames):
    """World positions of the evaluated (skinned, shape-keyed) mesh vertices at each frame."""
    scene = bpy.context.scene
    (obj,) = [o for o in scene.objects if o.type == "MESH"]
    out = {}
    for k in frames:
        f = frame_of(k)
        whole = int(f // 1)
        scene.frame_set(whole, subframe=float(f - whole))
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        me = ev.to_mesh()
        out[str(k)] = [list(ev.matrix_world @ v.co) for v in me.vertices]
        ev.to_mesh_clear()
    return out


def action_info(arm):
    act = arm.animation_data.action if arm.animation_data else None
    if act is None:
        return None
    keys = sorted({kp.co[0] for fc in act.fcurves for kp in fc.keyframe_points})
    return {
        "frame_range": list(act.frame_range),
        "num_keys": len(keys),
        "first": keys[0],
        "last": keys[-1],
    }


def main() -> None:
    args = json.loads(sys.argv[sys.argv.index("--") + 1])
    result = {"blender": bpy.app.version_string}
    fps = int(args["fps"])
    if args.get("glb"):
        clear()
        bpy.context.scene.render.fps = fps
        bpy.context.scene.render.fps_base = 1.0
        bpy.ops.import_scene.gltf(filepath=args["glb"])
        arm = armature()
        info = action_info(arm)
        first = info["first"]
        result["glb"] = {
            "bones": [b.name for b in arm.data.bones],
            "action": info,
            "meshes": sum(o.type == "MESH" for o in bpy.context.scene.objects),
            # the importer puts key k (time k / fps) on scene frame first + k
            "heads": sample(arm, lambda k: first + k, args["frames"], args["bones"]),
        }
        if args.get("widen_shape_keys"):
            # Blender 3.4's glTF importer widens a shape key's slider range from the first keyframe
            # only (gltf2_blender_animation_weight.py uses coords[1:2]), so later weights outside
            # [0, 1] are clamped. Pose-corrective weights are R - I entries in [-2, 2].
            for key in bpy.data.shape_keys:
                for kb in key.key_blocks:
                    kb.slider_min, kb.slider_max = -10.0, 10.0
        if args.get("mesh_frames"):
            result["glb"]["vertices"] = mesh_vertices(lambda k: first + k, args["mesh_frames"])
            keys = bpy.data.shape_keys
            result["glb"]["shape_keys"] = sum(len(k.key_blocks) for k in keys) if keys else 0
    if args.get("bvh"):
        clear()
        _patch_bvh_importer()
        bpy.ops.import_anim.bvh(
            filepath=args["bvh"], frame_start=1, use_fps_scale=False, update_scene_fps=True,
            update_scene_duration=True, global_scale=args.get("bvh_scale", 1.0),
        )  # fmt: skip
        arm = armature()
        result["bvh"] = {
            "bones": [b.name for b in arm.data.bones],
            "action": action_info(arm),
            "scene_fps": bpy.context.scene.render.fps / bpy.context.scene.render.fps_base,
            "heads": sample(arm, lambda k: 1 + k, args["frames"], args["bones"]),
        }
    with open(args["out"], "w") as fh:
        json.dump(result, fh)


main()
