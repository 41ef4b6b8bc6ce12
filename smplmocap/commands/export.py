"""`smplmocap export`: a trial as animated glTF (.glb), BVH, or a mesh sequence (.obj/.ply/.npz).

smplmocap export SUBJECT.asf MOTION.amc -o walk.glb [--up z]
smplmocap export SUBJECT.asf MOTION.amc -o walk.bvh [--bvh-units cm] [--out-fps 30]
smplmocap export SUBJECT.asf MOTION.amc -o walk_obj/ [--format ply] [--frames 0:240:2]
smplmocap export SUBJECT.asf MOTION.amc -o walk_vertices.npz
smplmocap export RETARGETED.npz -o walk.glb          # an SMPLMotion saved by `convert`
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from .._optional import require
from ..cli import (
    add_capture_up_argument,
    add_feet_arguments,
    add_fps_argument,
    add_joint_map_argument,
    add_model_argument,
    add_out_fps_argument,
    check_positive,
    feet_options,
)

log = logging.getLogger(__name__)

FORMATS = ("glb", "bvh", "obj", "ply", "npz")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "asf", help="subject skeleton (.asf), or an SMPL motion .npz from `convert`"
    )
    parser.add_argument("amc", nargs="?", help="motion (.amc); not used with an .npz input")
    add_model_argument(parser)
    parser.add_argument(
        "-o", "--output", required=True,
        help="OUT.glb, OUT.bvh, OUT.npz, or a folder OUT_DIR/ for one mesh file per frame",
    )  # fmt: skip
    parser.add_argument(
        "--format", choices=FORMATS,
        help="output format (default: from the -o suffix; a folder gets obj)",
    )  # fmt: skip
    add_fps_argument(parser)
    add_joint_map_argument(parser)
    add_capture_up_argument(parser)
    add_feet_arguments(parser)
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
    from smplmocap._export_util import ExportError

    out = str(args.output)
    suffix = Path(out).suffix.lower().lstrip(".")
    if args.format:
        fmt = args.format
        if fmt in ("glb", "bvh") and suffix != fmt:
            raise ExportError(f"{out}: --format {fmt} needs an output name ending in .{fmt}")
        if fmt in ("obj", "ply") and suffix in ("glb", "bvh", "npz", "obj", "ply"):
            raise ExportError(
                f"{out}: --format {fmt} writes one file per frame; -o must be a folder"
            )
        return fmt
    if suffix in ("glb", "bvh", "npz"):
        return suffix
    if suffix in ("gltf", "obj", "ply", "fbx"):
        raise ExportError(
            f"{out}: cannot write .{suffix}; use OUT.glb, OUT.bvh, OUT.npz or a folder with --format obj|ply"
        )
    return "obj"


def _motion(args: argparse.Namespace, model: Any, progress: bool) -> Any:
    from smplmocap._export_util import ExportError

    src = Path(args.asf)
    if src.suffix.lower() == ".npz":
        if args.amc:
            raise ExportError(f"{args.amc}: an .npz input is already an SMPL motion; give no AMC")
        from smplmocap.smpl_motion import load_npz

        smpl = load_npz(src)
        return smpl if args.fps is None else replace(smpl, fps=float(args.fps))
    from smplmocap.bvh import is_bvh

    if not args.amc and not is_bvh(src):
        raise ExportError(
            f"{src}: need the motion file too: smplmocap export SUBJECT.asf MOTION.amc -o ..."
        )
    from smplmocap.pipeline import read_motion, retarget_motion

    stages = _stage_bar(progress)
    stages.set_description("parse")
    motion = read_motion(src, args.amc, fps=args.fps, capture_up=args.capture_up)
    stages.update(1)
    stages.set_description("retarget")
    smpl = retarget_motion(motion, model, joint_map_overrides=args.joint_map, **feet_options(args))
    stages.update(1)
    stages.close()
    return smpl


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def set_description(self, s: str) -> None:
        pass

    def close(self) -> None:
        pass


def _stage_bar(progress: bool) -> Any:
    if not progress:
        return _NoBar()
    tqdm = require("tqdm", "export", why="progress bars").tqdm
    return tqdm(total=2, unit="step", leave=False, bar_format="{desc}: {n}/{total} {bar} {elapsed}")


def _bytes_per_frame(fmt: str, model: Any) -> int:
    """About how many bytes one output frame takes (glTF: a rotation per joint and the root
    translation; BVH: the channels as text; meshes: every vertex)."""
    joints = len(model.parents)
    verts = int(getattr(model, "num_vertices", 6890))
    return {"glb": 16 * joints + 16, "bvh": 10 * 3 * (joints + 1)}.get(fmt, 12 * verts + 64)


def _warn_size(fmt: str, frames: int, model: Any, out: Path) -> None:
    from smplmocap.limits import WARN_OUTPUT_BYTES

    size = frames * _bytes_per_frame(fmt, model)
    if size > WARN_OUTPUT_BYTES:
        log.warning("%s: %d frames make an output of about %.0f MB", out, frames, size / 1e6)


def run(args: argparse.Namespace) -> int:
    from smplmocap import export as ex
    from smplmocap._export_util import resample_motion
    from smplmocap._io import check_can_write
    from smplmocap.pipeline import resolve_model

    check_positive(args, "fps", "out_fps")
    fmt = _infer_format(args)
    out = Path(args.output)
    # fail before the (slow) retargeting if the output is refused anyway
    if fmt in ("glb", "bvh") or (fmt == "npz" and out.suffix.lower() == ".npz"):
        if out.is_dir():
            raise ex.ExportError(f"{out}: is a directory, expected a .{fmt} file name")
        check_can_write(out, overwrite=args.overwrite)
    if args.frames is not None:
        ex.parse_frames(args.frames)
    progress = not args.no_progress and sys.stderr.isatty()
    model = resolve_model(args.model)
    smpl = _motion(args, model, progress)
    if args.out_fps is not None:
        smpl = resample_motion(smpl, args.out_fps)
    _warn_size(fmt, ex.frame_indices(args.frames, smpl.num_frames).size, model, out)
    if fmt == "glb":
        path = ex.export_glb(
            smpl, model, out, up=args.up, frames=args.frames, interpolation=args.interpolation,
            overwrite=args.overwrite, pose_correctives=args.pose_correctives,
        )  # fmt: skip
    elif fmt == "bvh":
        path = ex.export_bvh(
            smpl,
            model,
            out,
            units=args.bvh_units,
            up=args.up,
            frames=args.frames,
            overwrite=args.overwrite,
        )
    else:
        path = ex.export_mesh_sequence(
            smpl, model, out, format=fmt, frames=args.frames, up=args.up, overwrite=args.overwrite,
            progress=progress,
        )  # fmt: skip
    n = ex.frame_indices(args.frames, smpl.num_frames).size
    print(f"smplmocap export: wrote {path} ({n} frames @ {smpl.fps:g} Hz, {fmt})", file=sys.stderr)
    return 0
