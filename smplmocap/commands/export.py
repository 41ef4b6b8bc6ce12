"""`smplmocap export`: a trial as animated glTF (.glb), FBX, BVH, or a mesh sequence (.obj/.ply/.npz).

smplmocap export SUBJECT.asf MOTION.amc -o walk.glb [--up z]
smplmocap export MOTION.fbx -o walk.fbx [--up z]      # FBX through Blender, centimetres
smplmocap export SUBJECT.asf MOTION.amc -o walk.bvh [--bvh-units cm] [--out-fps 30]
smplmocap export SUBJECT.asf MOTION.amc -o walk_obj/ [--format ply] [--frames 0:240:2]
smplmocap export SUBJECT.asf MOTION.amc -o walk_vertices.npz
smplmocap export MOTION.npz -o walk.glb [-m MODEL]  # a stored SMPL / SMPL+H / SMPL-X motion
smplmocap export SUBJECT.asf MOTION.amc -o walk.html  # the interactive player, one offline file

A stored motion (``convert``'s or AMASS's) is fitted to the model first
(:func:`smplmocap.body.body_match.match_motion`: the joints they share, betas padded or cut, Y-up);
what differs from the file is a warning on stderr.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

from .._io import check_can_write
from ..body.resample import resample_motion
from ..export import export_bvh, export_glb, export_mesh_sequence, frame_indices, parse_frames
from ..export._util import ExportError, progress_bar
from ..export.fbx import blender_program, export_fbx
from ..limits import WARN_OUTPUT_BYTES
from ..pipeline import input_kind, load_trial, read_motion, resolve_model, retarget_motion
from ..view.player import DEFAULT_FPS, Player
from ._args import (
    add_capture_arguments,
    add_model_argument,
    add_out_fps_argument,
    check_positive,
    feet_options,
    trial_options,
)

log = logging.getLogger(__name__)

FORMATS = ("glb", "bvh", "fbx", "obj", "ply", "npz", "html")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "asf", help="subject skeleton (.asf), one motion .bvh or .fbx, or an SMPL, SMPL+H or SMPL-X motion .npz"
    )
    parser.add_argument("amc", nargs="?", help="motion (.amc); not used with an .npz input")
    add_model_argument(parser)
    parser.add_argument(
        "-o", "--output", required=True,
        help="OUT.glb, OUT.bvh, OUT.fbx (through Blender), OUT.npz, OUT.html (the 3D player), or a folder OUT_DIR/ for one "
        "mesh file per frame",
    )  # fmt: skip
    parser.add_argument(
        "--format", choices=FORMATS,
        help="output format (default: from the -o suffix; a folder gets obj)",
    )  # fmt: skip
    add_capture_arguments(parser)
    add_out_fps_argument(parser)
    parser.add_argument(
        "--frames", metavar="START:STOP[:STEP]", help="export only these frames (Python slice)"
    )
    parser.add_argument(
        "--up", choices=("y", "z"), default="y", help="up axis of the output (default y)"
    )
    parser.add_argument(
        "--bvh-units", choices=("m", "cm"), default="m", help="BVH length unit (default m)"
    )
    parser.add_argument(
        "--interpolation",
        choices=("linear", "step"),
        default="linear",
        help="glTF keyframe interpolation",
    )
    parser.add_argument(
        "--pose-correctives", action="store_true",
        help="glTF: also write SMPL's pose blend shapes as 207 animated morph targets (large file)",
    )  # fmt: skip
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _infer_format(args: argparse.Namespace) -> str:
    out = str(args.output)
    suffix = Path(out).suffix.lower().lstrip(".")
    if args.format:
        fmt = args.format
        if fmt in ("glb", "bvh", "fbx", "html") and suffix != fmt:
            raise ExportError(f"{out}: --format {fmt} needs an output name ending in .{fmt}")
        if fmt in ("obj", "ply") and suffix in ("glb", "bvh", "fbx", "npz", "obj", "ply", "html"):
            raise ExportError(
                f"{out}: --format {fmt} writes one file per frame; -o must be a folder"
            )
        return fmt
    if suffix in ("glb", "bvh", "fbx", "npz", "html"):
        return suffix
    folder = out.endswith(("/", os.sep)) or Path(out).is_dir()
    if suffix in ("gltf", "obj", "ply") or (suffix and not folder):
        # a mistyped suffix (walk.glbb) would otherwise become a folder of OBJ files
        raise ExportError(
            f"{out}: cannot write .{suffix}; use OUT.glb, OUT.bvh, OUT.fbx, OUT.npz, OUT.html or a folder OUT_DIR/ "
            "(with --format obj|ply)"
        )
    return "obj"


def _motion(args: argparse.Namespace, progress: bool) -> tuple[Any, Any]:
    """(the SMPL motion to export, its body model): a capture retargeted, or a stored motion
    fitted to the model (:func:`smplmocap.pipeline.retarget_motion` does either)."""
    src = Path(args.asf)
    kind = input_kind(src)
    if not args.amc and kind == "asf":
        raise ExportError(
            f"{src}: need the motion file too: smplmocap export SUBJECT.asf MOTION.amc -o ..."
        )
    model = None if kind == "npz" else resolve_model(args.model)
    stages = _stage_bar(progress)
    stages.set_description("parse")
    motion = read_motion(src, args.amc, scale=args.scale, fps=args.fps, capture_up=args.capture_up,
                         take=args.take)
    stages.update(1)
    if model is None:  # a stored motion: the model read with as many betas as it has
        model = resolve_model(args.model, for_motion=motion)
    stages.set_description("retarget")
    smpl = retarget_motion(motion, model, joint_map_overrides=args.joint_map, hands=args.hands,
                           **feet_options(args))
    stages.update(1)
    stages.close()
    return smpl, model


def _stage_bar(progress: bool) -> Any:
    return progress_bar(progress, total=2, unit="step", leave=False,
                        bar_format="{desc}: {n}/{total} {bar} {elapsed}")  # fmt: skip


def _bytes_per_frame(fmt: str, model: Any) -> int:
    """About how many bytes one output frame takes (glTF: a rotation per joint and the root
    translation; BVH: the channels as text; meshes: every vertex)."""
    joints = len(model.parents)
    verts = int(getattr(model, "num_vertices", 6890))
    return {"glb": 16 * joints + 16, "fbx": 40 * joints + 40, "bvh": 10 * 3 * (joints + 1)}.get(
        fmt, 12 * verts + 64
    )


def _warn_size(fmt: str, frames: int, model: Any, out: Path) -> None:
    size = frames * _bytes_per_frame(fmt, model)
    if size > WARN_OUTPUT_BYTES:
        log.warning("%s: %d frames make an output of about %.0f MB", out, frames, size / 1e6)


def _export_html(args: argparse.Namespace, out: Path) -> int:
    """The player (:mod:`smplmocap.view.player`) of the trial, body and skeleton, as one HTML file;
    at ``--out-fps`` (default 30)."""
    if not args.amc and input_kind(args.asf) == "asf":
        raise ExportError(f"{args.asf}: need the motion file too: smplmocap export SUBJECT.asf MOTION.amc -o ...")
    trial = load_trial(args.asf, args.amc, args.model, **trial_options(args))
    if trial.message:
        log.warning("%s", trial.message)
    player = Player(trial, fps=args.out_fps or DEFAULT_FPS, frames=args.frames)
    path = player.save(out, overwrite=args.overwrite)
    d = player.data
    print(f"smplmocap export: wrote {path} ({d.num_frames} frames @ {d.fps:g} Hz, html, "
          f"{path.stat().st_size / 1e6:.1f} MB)", file=sys.stderr)  # fmt: skip
    return 0


def run(args: argparse.Namespace) -> int:
    check_positive(args, "fps", "out_fps")
    fmt = _infer_format(args)
    out = Path(args.output)
    # fail before the (slow) retargeting if the output is refused anyway
    if fmt in ("glb", "bvh", "fbx", "html") or (fmt == "npz" and out.suffix.lower() == ".npz"):
        if out.is_dir():
            raise ExportError(f"{out}: is a directory, expected a .{fmt} file name")
        check_can_write(out, overwrite=args.overwrite)
    if fmt == "fbx":
        blender_program()  # no Blender: say so before the retargeting
    if args.frames is not None:
        parse_frames(args.frames)
    if fmt == "html":
        return _export_html(args, out)
    progress = not args.no_progress and sys.stderr.isatty()
    smpl, model = _motion(args, progress)
    if args.out_fps is not None:
        smpl = resample_motion(smpl, args.out_fps)
    _warn_size(fmt, frame_indices(args.frames, smpl.num_frames).size, model, out)
    if fmt == "glb":
        path = export_glb(
            smpl, model, out, up=args.up, frames=args.frames, interpolation=args.interpolation,
            overwrite=args.overwrite, pose_correctives=args.pose_correctives,
        )  # fmt: skip
    elif fmt == "fbx":
        path = export_fbx(smpl, model, out, up=args.up, frames=args.frames, overwrite=args.overwrite)
    elif fmt == "bvh":
        path = export_bvh(
            smpl,
            model,
            out,
            units=args.bvh_units,
            up=args.up,
            frames=args.frames,
            overwrite=args.overwrite,
        )
    else:
        path = export_mesh_sequence(
            smpl, model, out, format=fmt, frames=args.frames, up=args.up, overwrite=args.overwrite,
            progress=progress,
        )  # fmt: skip
    idx = frame_indices(args.frames, smpl.num_frames)
    step = abs(int(idx[1] - idx[0])) if idx.size > 1 else 1  # --frames A:B:STEP
    print(f"smplmocap export: wrote {path} ({idx.size} frames @ {smpl.fps / step:g} Hz, {fmt})",
          file=sys.stderr)  # fmt: skip
    return 0
