"""`smplmocap render ASF AMC -o OUT.mp4|OUT.gif|OUT_DIR/`: draw a trial offscreen (EGL, no display).

Capture time (at ``--fps``, the capture rate) is resampled to ``--out-fps``; the video is written with imageio-ffmpeg to a temporary
file beside the target and renamed when complete. The default camera keeps the whole motion in
view. Videos of the bundled stand-in body carry the caption "stand-in body (not SMPL)".
"""

from __future__ import annotations

import argparse
import itertools
import logging
import os
import sys
from pathlib import Path

from ..errors import MissingDependencyError, OutputExistsError, SmplmocapError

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
    parser.add_argument("asf", help="ASF skeleton file, or one motion .bvh")
    parser.add_argument("amc", nargs="?", help="AMC motion file (none for a .bvh)")
    parser.add_argument("-m", "--model", help="SMPL model .pkl/.npz (default: bundled stand-in body)")
    parser.add_argument("-o", "--output", required=True,
                        help="OUT.mp4, OUT.gif, or a folder (OUT_DIR/) for PNG frames")  # fmt: skip
    parser.add_argument("--size", type=_size, default=(1280, 720), help="WIDTHxHEIGHT (default 1280x720)")
    parser.add_argument("--out-fps", type=float, default=30.0, help="output frames per second (default 30)")
    parser.add_argument("--fps", type=float, default=None, help="capture frame rate (default 120, CMU)")
    parser.add_argument("--capture-fps", dest="fps", type=float, help=argparse.SUPPRESS)  # old name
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
    from ..pipeline import load_trial
    from ..render import output_frame_indices, parse_frames, render_frames
    from ..scene import MotionSequence

    kind = _kind(args.output)
    out = Path(args.output)
    w, h = args.size
    out_fps = args.out_fps
    if kind == "mp4" and (w % 2 or h % 2):
        raise SmplmocapError(f"--size {w}x{h}: MP4 (H.264) needs an even width and height")
    if kind != "dir" and out.exists() and not args.overwrite:
        raise OutputExistsError(f"{out}: already exists (pass --overwrite to replace it)")
    try:
        frames = parse_frames(args.frames)
    except ValueError as exc:
        raise SmplmocapError(str(exc)) from None
    try:
        import imageio.v2 as imageio
        if kind == "mp4":
            import imageio_ffmpeg  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(
            f"rendering needs imageio and imageio-ffmpeg ({exc}); install them with "
            "pip install 'smplmocap[render]'"
        ) from exc
    try:
        from tqdm import tqdm
    except ImportError:  # progress bar is optional
        tqdm = None

    from ..bvh import is_bvh
    from ..errors import UsageError

    if args.amc is None and not is_bvh(args.asf):
        raise UsageError(f"{args.asf}: need the motion too: ASF AMC, or one .bvh file")
    trial = load_trial(args.asf, args.amc, args.model, fps=args.fps,
                       joint_map=getattr(args, "joint_map", None))  # fmt: skip
    seq = MotionSequence.from_trial(trial)
    skeleton = bool(args.skeleton)
    if trial.message:
        log.warning("%s; rendering the skeleton only", trial.message)
        skeleton = True
    idx = output_frame_indices(seq.num_frames, seq.fps, out_fps, frames)
    if idx.size == 0:
        raise SmplmocapError(f"--frames {args.frames}: no frames selected (the trial has {seq.num_frames})")
    stream = render_frames(
        sequence=seq, lazy=True, size=(w, h), fps=out_fps, frames=frames, camera=args.camera,
        skeleton=skeleton, joints=bool(args.joints),
    )  # fmt: skip
    with stream:
        # the first frame creates the EGL context: fail with its message before any progress bar
        images = itertools.chain([next(stream)], stream)
        if tqdm is not None and not args.no_progress:
            images = tqdm(images, total=int(idx.size), unit="frame", desc=out.name or "render")
        _write(kind, out, images, idx.size, out_fps, args.overwrite, imageio)
    print(f"wrote {out} ({idx.size} frames, {w}x{h}, {out_fps:g} fps)", file=sys.stderr)
    return 0


def _write(kind: str, out: Path, images, count: int, out_fps: float, overwrite: bool, imageio) -> None:
    from .._io import atomic_path

    if kind == "dir":
        out.mkdir(parents=True, exist_ok=True)
        names = [out / f"frame_{k:05d}.png" for k in range(count)]
        clash = [p for p in names if p.exists()]
        if clash and not overwrite:
            raise OutputExistsError(f"{clash[0]}: already exists (pass --overwrite to replace it)")
        for p, img in zip(names, images):
            with atomic_path(p, overwrite=overwrite) as tmp:
                imageio.imwrite(tmp, img, format="png")
        return
    with atomic_path(out, overwrite=overwrite) as tmp:
        if kind == "mp4":
            writer = imageio.get_writer(tmp, format="FFMPEG", fps=out_fps, codec="libx264",
                                        quality=8, macro_block_size=2, pixelformat="yuv420p")  # fmt: skip
        else:  # gif
            writer = imageio.get_writer(tmp, format="GIF", mode="I", duration=1000.0 / out_fps, loop=0)
        try:
            for img in images:
                writer.append_data(img)
        finally:
            writer.close()
