"""`smplmocap render ASF AMC -o OUT.mp4|OUT.gif|OUT_DIR/`: draw a trial offscreen (EGL, no display).

``render MOTION.bvh`` draws one BVH file, ``render MOTION.npz [-m MODEL]`` a stored SMPL, SMPL+H
or SMPL-X motion (as ``view`` plays it; what differs from the file is a warning on stderr).

Capture time (at ``--fps``, the capture rate) is resampled to ``--out-fps``. The default camera
keeps the whole motion in view. Videos of the bundled stand-in body carry the caption
"stand-in body (not SMPL)".

Limits and failures: both rates must be finite and above 0, and one render makes at most
:data:`smplmocap.view.render.MAX_OUTPUT_FRAMES` frames, a GIF at most
:data:`smplmocap.view._media.MAX_GIF_BYTES` of frame pixels (both checked before drawing). The output is written
to a hidden temporary beside the target, checked complete, and only then renamed into place
(:mod:`smplmocap.view._media`): a full disk or a failing encoder is a one-line error and leaves the
target as it was. SIGTERM and SIGHUP unwind like Ctrl-C: the temporary is removed, the exit code
is 128 + the signal number (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import itertools
import logging
import os
import sys
from pathlib import Path

from .._optional import optional, require
from ..errors import OutputExistsError, SmplmocapError, UsageError
from ..pipeline import input_kind, load_trial
from ..view._media import MIN_FPS, check_gif_size, write_gif, write_mp4, write_png_frames
from ..view.render import output_frame_indices, parse_frames, render_frames
from ..view.scene import MotionSequence
from ._args import (
    add_capture_arguments,
    add_out_fps_argument,
    check_positive,
    trial_options,
)

log = logging.getLogger(__name__)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1280x720, got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError(f"size {w}x{h} is out of range (16..8192)")
    return w, h


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("asf", help="ASF skeleton file, or one motion .bvh, .fbx or .npz")
    parser.add_argument("amc", nargs="?", help="AMC motion file (none for a .bvh, .fbx or .npz)")
    parser.add_argument("-m", "--model", help="SMPL model .pkl/.npz (default: bundled stand-in body)")
    parser.add_argument("-o", "--output", required=True,
                        help="OUT.mp4, OUT.gif, or a folder (OUT_DIR/) for PNG frames")  # fmt: skip
    parser.add_argument("--size", type=_size, default=(1280, 720), help="WIDTHxHEIGHT (default 1280x720)")
    add_out_fps_argument(parser, default=30.0)
    add_capture_arguments(parser)
    parser.add_argument("--frames", default=None, metavar="START:STOP[:STEP]",
                        help="capture frames to render (0-based, end excluded); with STEP every "
                        "STEP-th capture frame is taken instead of resampling to --out-fps")  # fmt: skip
    parser.add_argument("--camera", choices=("orbit", "follow", "fixed"), default="orbit",
                        help="orbit around the whole motion (default), follow the body, or fixed")  # fmt: skip
    parser.add_argument("--skeleton", action="store_true", help="draw the ASF skeleton on top")
    parser.add_argument("--joints", action="store_true", help="draw the SMPL joints on top")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _kind(output: str) -> str:
    if output.endswith(("/", os.sep)) or Path(output).is_dir():
        return "dir"
    suffix = Path(output).suffix.lower()
    if suffix in (".mp4", ".gif"):
        return suffix[1:]
    raise SmplmocapError(f"{output}: output must end in .mp4 or .gif, or be a folder (OUT_DIR/) for PNG frames")


def run(args: argparse.Namespace) -> int:
    check_positive(args, "fps", "out_fps")
    if args.out_fps < MIN_FPS:
        raise UsageError(f"--out-fps {args.out_fps:g}: the slowest video is {MIN_FPS:g} frames per second")
    kind = _kind(args.output)
    out = Path(args.output)
    w, h = args.size
    out_fps = args.out_fps
    if kind == "mp4" and (w % 2 or h % 2):
        raise SmplmocapError(f"--size {w}x{h}: MP4 (H.264) needs an even width and height")
    if kind != "dir" and (out.exists() or out.is_symlink()) and not args.overwrite:
        raise OutputExistsError(f"{out}: already exists (pass --overwrite to replace it)")
    try:
        frames = parse_frames(args.frames)
    except ValueError as exc:
        raise SmplmocapError(str(exc)) from None
    require("imageio.v2", "render", why="rendering", package="imageio")
    if kind == "mp4":
        require("imageio_ffmpeg", "render", why="MP4 output", package="imageio-ffmpeg")
    tqdm_module = optional("tqdm")  # the progress bar is a nicety
    tqdm = tqdm_module.tqdm if tqdm_module is not None else None


    if args.amc is None and input_kind(args.asf) == "asf":
        raise UsageError(f"{args.asf}: need the motion too: ASF AMC, or one .bvh or .npz file")
    trial = load_trial(args.asf, args.amc, args.model, **trial_options(args))
    seq = MotionSequence.from_trial(trial)
    skeleton = bool(args.skeleton)
    if trial.message:
        log.warning("%s; rendering the skeleton only", trial.message)
        skeleton = True
    idx = output_frame_indices(seq.num_frames, seq.fps, out_fps, frames)
    if idx.size == 0:
        raise SmplmocapError(f"--frames {args.frames}: no frames selected (the trial has {seq.num_frames})")
    if kind == "gif":
        check_gif_size(int(idx.size), (w, h))
    stream = render_frames(
        sequence=seq, lazy=True, size=(w, h), fps=out_fps, frames=frames, camera=args.camera,
        skeleton=skeleton, joints=bool(args.joints),
    )  # fmt: skip
    with stream:
        # the first frame creates the EGL context: fail with its message before any progress bar
        images = itertools.chain([next(stream)], stream)
        bar = None
        if tqdm is not None and not args.no_progress:
            bar = tqdm(images, total=int(idx.size), unit="frame", desc=out.name or "render")
            images = bar
        try:
            if kind == "dir":
                write_png_frames(out, images, int(idx.size), overwrite=args.overwrite)
            elif kind == "mp4":
                write_mp4(out, images, (w, h), out_fps, overwrite=args.overwrite)
            else:
                write_gif(out, images, out_fps, overwrite=args.overwrite)
        finally:
            if bar is not None:
                bar.close()  # ends the bar's line, so that an error starts on its own
    print(f"smplmocap render: wrote {out} ({idx.size} frames, {w}x{h}, {out_fps:g} fps)", file=sys.stderr)
    return 0
