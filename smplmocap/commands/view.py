"""`smplmocap view [ASF [AMC [MODEL]]] [-m MODEL]`: play a trial in a window (default: the bundled sample).

``view MOTION.bvh [MODEL]`` plays one BVH file, ``view MOTION.npz [-m MODEL]`` a stored SMPL,
SMPL+H or SMPL-X motion (smplmocap's or AMASS's, Z-up stood up): on the matching model as
stored, on a model of another family by the joints they share, on no model by the stand-in
body; what differs from the file is said on stderr and in the window.

The model may be given as the third positional or, like ``convert``/``render``/``export``, as
``-m/--model``; both at once must name the same file.

``python -m smplmocap.viewer ...`` is the same command. Keys and mouse: see :mod:`smplmocap.viewer`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._io import check_can_write
from ..errors import SmplmocapError, UsageError
from ..pipeline import input_kind, load_trial
from ..view.controls import HELP_LINES, SPEEDS
from ..view.scene import MotionSequence
from ..view.window import Viewer, require_pygame
from ._args import (
    add_capture_arguments,
    check_positive,
    trial_options,
)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 64 or h < 64:
        raise argparse.ArgumentTypeError(f"window size {w}x{h} is too small")
    return w, h


def _speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if v not in SPEEDS:
        raise argparse.ArgumentTypeError(f"speed must be one of {', '.join(f'{s:g}' for s in SPEEDS)}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "keys and mouse:\n" + "\n".join(f"  {k:<12} {d}" for k, d in HELP_LINES)
    parser.add_argument("asf", nargs="?",
                        help="ASF skeleton, or one motion .bvh, .fbx or .npz (default: bundled CMU 07)")  # fmt: skip
    parser.add_argument("amc", nargs="?", help="AMC motion (default: bundled 07_05; omit: rest pose)")
    parser.add_argument("model", nargs="?", help="SMPL model .pkl/.npz (default: bundled stand-in body)")
    parser.add_argument("-m", "--model", dest="model_option", metavar="MODEL",
                        help="SMPL model .pkl/.npz, as in convert/render/export (same as the MODEL positional)")  # fmt: skip
    add_capture_arguments(parser)
    parser.add_argument("--speed", type=_speed, default=1.0,
                        help="playback speed: 0.125, 0.25, 0.5, 1, 2, 4 or 8")  # fmt: skip
    parser.add_argument("--no-loop", action="store_true", help="stop at the last frame")
    parser.add_argument("--size", type=_size, default=(1280, 720), help="window size WxH")
    parser.add_argument("--frame", type=int, default=0, help="start at this frame (0-based)")
    parser.add_argument("--paused", action="store_true", help="start paused")
    parser.add_argument("--skeleton", action="store_true", help="start with the ASF skeleton shown")
    parser.add_argument("--follow", action="store_true", help="start with the follow camera")
    parser.add_argument("--screenshot", metavar="PNG", help="save one screenshot and exit")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --screenshot file")
    parser.add_argument("--max-frames", type=int, default=None, help=argparse.SUPPRESS)


def _status(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _model(positional: str | None, option: str | None) -> str | None:
    """The model named by the MODEL positional and/or ``-m``; both must name the same file."""
    if positional is None or option is None:
        return option if positional is None else positional
    if positional != option and Path(positional).resolve() != Path(option).resolve():
        raise SmplmocapError(f"two different models given: {positional} (MODEL) and {option} (-m); give one")
    return option


def run(args: argparse.Namespace) -> int:
    check_positive(args, "fps")

    require_pygame()  # say what to install before spending time loading the trial
    if args.screenshot:  # refused before the window opens, as every command refuses an output
        check_can_write(args.screenshot, overwrite=args.overwrite)
    if args.amc is None and args.asf is not None and Path(args.asf).suffix.lower() == ".amc":
        raise SmplmocapError(f"{args.asf}: an AMC motion needs its ASF skeleton first: ASF AMC [MODEL]")

    one_file = args.asf is not None and input_kind(args.asf) in ("bvh", "fbx", "npz")
    if one_file and args.amc is not None and args.model is None:
        args.amc, args.model = None, args.amc  # `view MOTION.bvh MODEL`: one motion file
    model = _model(args.model, args.model_option)
    # a BVH of its rest pose only (Frames: 0) plays that pose, as an ASF without AMC does
    trial = load_trial(args.asf, args.amc, model, rest_if_empty=True, **trial_options(args))
    if trial.message:
        _status(f"smplmocap view: {trial.message}")
    # trial.notes (a stored motion on another body) were logged as warnings: on stderr already
    seq = MotionSequence.from_trial(trial)
    if not 0 <= args.frame < seq.num_frames:  # was clamped silently
        raise UsageError(f"--frame {args.frame}: the trial has {seq.num_frames} frame(s), "
                         f"expected 0..{seq.num_frames - 1}")  # fmt: skip
    viewer = Viewer(trial, sequence=seq, size=args.size, speed=args.speed, loop=not args.no_loop,
                    start_frame=args.frame, notify=_status)  # fmt: skip
    viewer.state.playing = not args.paused and not args.screenshot
    viewer.state.show_skeleton = bool(args.skeleton) or not seq.has_body
    if args.follow:
        viewer.set_follow(True)
    if args.screenshot:
        try:
            viewer.tick(0.0)
            path = viewer.screenshot(args.screenshot, overwrite=args.overwrite)
            _status(f"screenshot saved: {path}")
        finally:
            viewer.close()
        return 0
    return viewer.run(max_frames=args.max_frames)
