"""Run inside Blender (``blender -b --factory-startup --python THIS -- ARGS_JSON``); used by
tests/test_export_blender.py. Imports a .glb and/or a .bvh with Blender's own importers and writes
what Blender sees: bone count, action frame range, and bone head world positions at given frames.

ARGS_JSON: {"glb": path|null, "bvh": path|null, "fps": 120, "frames": [k...],
            "bones": ["left_knee", ...], "out": path}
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
