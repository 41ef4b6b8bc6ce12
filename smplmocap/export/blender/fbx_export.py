"""Run inside Blender by :func:`smplmocap.export.fbx.export_fbx` (not imported by the package):

    blender --background --factory-startup --python-exit-code 1 --python fbx_export.py -- \
        IN.glb OUT.fbx --up y|z --fps HZ --frames N

Imports the glTF (Blender's importer, at the motion's rate) and writes it with Blender's FBX
exporter: the armature and the skinned mesh, one baked take of every frame (no curve
simplification, no leaf bones), Y-up or Z-up, in centimetres (the file's unit is 1 cm and its
values are centimetres, no node scaled: as Unity and Unreal read FBX).
"""

import argparse
import sys

import bpy  # type: ignore[import-not-found]


def _numpy_aliases() -> None:
    """Blender 3.4's glTF importer uses ``np.bool``, which NumPy 1.24 to 1.26 do not have
    (Debian's Blender runs with Debian's NumPy 1.24); it is ``np.bool_``."""
    import numpy as np

    if not hasattr(np, "bool"):
        np.bool = np.bool_


def to_centimetres(scene, arm, action) -> None:
    """Make the scene's data centimetres with a unit of 1 cm, so that the exporter writes the
    file's unit as centimetres (UnitScaleFactor 1) and every value in centimetres, with no scale
    on any node (a root scaled by 100 is what Unreal and Unity import badly)."""
    from mathutils import Matrix  # type: ignore[import-not-found]

    k = 100.0
    grow = Matrix.Scale(k, 4)
    for obj in scene.objects:
        if obj.type == "MESH":
            obj.data.transform(grow)  # vertices and shape keys, in the armature's space
        if obj.parent is None:
            obj.location = obj.location * k
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for bone in arm.data.edit_bones:
        bone.transform(grow, scale=True, roll=False)
    bpy.ops.object.mode_set(mode="OBJECT")
    for fc in action.fcurves:  # pose-bone translations are lengths too
        if fc.data_path.endswith(".location"):
            for key in fc.keyframe_points:
                key.co[1] *= k
                key.handle_left[1] *= k
                key.handle_right[1] *= k
            fc.update()
    scene.unit_settings.system = "METRIC"
    scene.unit_settings.scale_length = 1.0 / k


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1 :]
    ap = argparse.ArgumentParser(prog="fbx_export.py")
    ap.add_argument("glb")
    ap.add_argument("fbx")
    ap.add_argument("--up", choices=("y", "z"), default="y")
    ap.add_argument("--fps", type=float, required=True)
    ap.add_argument("--frames", type=int, required=True)
    ap.add_argument("--name", default="smplmocap")
    args = ap.parse_args(argv)

    _numpy_aliases()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    whole = max(1, round(args.fps))
    scene.render.fps = whole
    scene.render.fps_base = whole / args.fps  # the exact rate for a non-integer one
    # glTF keyframe times -> frames at the scene rate: key k lands on frame k
    bpy.ops.import_scene.gltf(filepath=args.glb)
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise SystemExit(f"{args.glb}: expected one armature after the glTF import, got {len(arms)}")
    arm = arms[0]
    action = arm.animation_data.action if arm.animation_data else None
    if action is None:
        raise SystemExit(f"{args.glb}: the glTF import gave no action")
    first = round(action.frame_range[0])
    scene.frame_start = first
    scene.frame_end = first + args.frames - 1
    action.name = args.name
    scene.name = args.name  # the FBX take is named after the scene
    to_centimetres(scene, arm, action)
    kwargs = dict(  # noqa: C408 - the exporter's keyword arguments, as documented
        filepath=args.fbx,
        use_selection=False,
        object_types={"ARMATURE", "MESH"},
        apply_unit_scale=True,
        apply_scale_options="FBX_SCALE_NONE",
        global_scale=1.0,
        add_leaf_bones=False,
        bake_anim=True,
        bake_anim_use_all_bones=True,
        bake_anim_use_nla_strips=False,
        bake_anim_use_all_actions=False,
        bake_anim_force_startend_keying=True,
        bake_anim_step=1.0,
        bake_anim_simplify_factor=0.0,
        mesh_smooth_type="OFF",
        use_armature_deform_only=False,
        path_mode="AUTO",
        embed_textures=False,
    )
    if args.up == "y":
        kwargs.update(axis_forward="-Z", axis_up="Y")
    else:
        kwargs.update(axis_forward="Y", axis_up="Z")
    bpy.ops.export_scene.fbx(**kwargs)


main()
