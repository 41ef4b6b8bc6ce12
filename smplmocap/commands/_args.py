"""The options the ``smplmocap`` commands share, defined once so that names and checks agree.

Every command module under :mod:`smplmocap.commands` builds its parser from these helpers; the
command line (:mod:`smplmocap.cli`) re-exports them for older imports. This module sits below
both and stays light (the standard library, :mod:`smplmocap.errors` and :mod:`smplmocap.limits`):
building a parser must not load NumPy or SciPy, so that ``smplmocap --help`` answers at once.

- ``--fps`` is always the capture rate of the input motion (AMC stores none: CMU's 120 by
  default); a command that writes at another rate calls that ``--out-fps``
  (:func:`add_fps_argument` / :func:`add_out_fps_argument`).
- Commands raise :class:`~smplmocap.errors.UsageError` for refused values
  (:func:`check_positive` does the common check).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import UsageError
from ..limits import CMU_FPS, MAX_FPS, check_scale

__all__ = [
    "add_capture_arguments",
    "add_capture_up_argument",
    "add_face_argument",
    "add_feet_arguments",
    "add_fps_argument",
    "add_hands_argument",
    "add_joint_map_argument",
    "add_model_argument",
    "add_out_fps_argument",
    "add_scale_argument",
    "check_positive",
    "feet_options",
    "number",
    "trial_options",
]


def number(text: str) -> float:
    """argparse type of the numeric options: a plain ASCII decimal such as ``30``, ``0.5`` or
    ``1e-3`` (``float`` alone would also take ``1_000`` and other scripts' digits). Whether the
    value is allowed is :func:`check_positive`'s business: not a number = the command line does
    not parse (exit 2); a number out of range = a refused value (exit 1)."""
    try:
        if not text.isascii() or "_" in text:
            raise ValueError(text)
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number such as 30 or 0.5, got {text!r}") from None


def add_fps_argument(parser: argparse.ArgumentParser) -> None:
    """``--fps``: the capture rate of the input (default: the motion's own, CMU 120 for AMC).

    ``--capture-fps`` is kept as a hidden alias (the name ``export`` and ``render`` used).
    """
    parser.add_argument(
        "--fps", type=number, default=None, metavar="HZ",
        help=f"capture rate of the motion in frames/s (AMC stores none; default {CMU_FPS:g}, CMU's)",
    )  # fmt: skip
    parser.add_argument("--capture-fps", dest="fps", type=number, help=argparse.SUPPRESS)


def add_out_fps_argument(parser: argparse.ArgumentParser, *, default: float | None = None) -> None:
    """``--out-fps``: the frame rate written (resampled by slerp from the capture rate)."""
    what = f"default {default:g}" if default is not None else "default: the capture rate"
    parser.add_argument(
        "--out-fps", type=number, default=default, metavar="HZ",
        help=f"frame rate of the output in frames/s, resampled by slerp ({what})",
    )  # fmt: skip


def add_scale_argument(parser: argparse.ArgumentParser) -> None:
    """``--scale``: metres per ASF length unit (default: the CMU convention)."""
    parser.add_argument(
        "--scale", type=number, default=None, metavar="M",
        help="metres per ASF length unit (default: CMU's convention, 0.0254 / units.length)",
    )  # fmt: skip


def add_joint_map_argument(parser: argparse.ArgumentParser) -> None:
    """``--joint-map FILE.json``: overrides of the automatic SMPL joint map."""
    parser.add_argument(
        "--joint-map", default=None, metavar="FILE.json",
        help='SMPL joint -> bone name overrides of the automatic map, e.g. {"left_hip": "Thigh_L"}',
    )  # fmt: skip


def add_capture_up_argument(parser: argparse.ArgumentParser) -> None:
    """``--capture-up``: the up axis of a BVH input (default: detected from its spine), and
    ``--take``: an FBX input's animation stack."""
    parser.add_argument(
        "--capture-up", default=None, metavar="AXIS",
        choices=("x", "y", "z", "+x", "+y", "+z", "-x", "-y", "-z"),
        help="up axis of a BVH input: y, z, -z ... (default: detected from the rest pose's spine)",
    )  # fmt: skip
    parser.add_argument(
        "--take", default=None, metavar="NAME",
        help="the animation stack (take) of an FBX input, by its FBX name (default: the only "
        "one with animation curves)",
    )  # fmt: skip


def add_feet_arguments(parser: argparse.ArgumentParser) -> None:
    """``--no-ground`` (dest ``ground``) and ``--fix-feet`` (dest ``fix_feet``): what happens to
    the feet at the capture's foot contacts (:mod:`smplmocap.retargeting.feet`)."""
    parser.add_argument(
        "--no-ground", dest="ground", action="store_false",
        help="keep the root height as captured (default: one vertical offset per trial puts the "
        "feet at the capture's contacts on the floor)",
    )  # fmt: skip
    parser.add_argument(
        "--fix-feet", action="store_true",
        help="pin every foot contact to the floor by leg IK (hip and knee; the foot keeps its "
        "angle), blended over 0.1 s; the capture floor's tilt is levelled",
    )  # fmt: skip


def feet_options(args: argparse.Namespace) -> dict[str, Any]:
    """``ground=`` / ``fix_feet=`` (and ``face=``, where given) keywords of the retarget path,
    from :func:`add_feet_arguments` and :func:`add_face_argument`: where the body is put."""
    out: dict[str, Any] = {"ground": bool(getattr(args, "ground", True)),
                           "fix_feet": bool(getattr(args, "fix_feet", False))}  # fmt: skip
    if getattr(args, "face", None) is not None:
        out["face"] = args.face
    return out


def add_face_argument(parser: argparse.ArgumentParser) -> None:
    """``--face +z|-z|+x|-x``: turn the trial so the body faces that way in its first frame."""
    parser.add_argument(
        "--face", choices=("+z", "-z", "+x", "-x"), default=None,
        help="turn the trial about the vertical through its first-frame pelvis so that the body "
        "faces this way in frame 0 (default: the capture's own heading and path, kept)",
    )  # fmt: skip


def add_capture_arguments(parser: argparse.ArgumentParser, *, hands: bool = True) -> None:
    """How a capture is read and put on the body, the same in every command that retargets:
    ``--fps``, ``--scale``, ``--joint-map``, ``--capture-up``, ``--no-ground``, ``--fix-feet``,
    ``--face`` and (``hands``) ``--hands``. :func:`trial_options` turns them into ``load_trial``
    keywords."""
    if hands:
        add_hands_argument(parser)
    add_fps_argument(parser)
    add_scale_argument(parser)
    add_joint_map_argument(parser)
    add_capture_up_argument(parser)
    add_feet_arguments(parser)
    add_face_argument(parser)


def trial_options(args: argparse.Namespace) -> dict[str, Any]:
    """The :func:`smplmocap.pipeline.load_trial` keywords of :func:`add_capture_arguments`."""
    options: dict[str, Any] = {"fps": args.fps, "scale": args.scale, "joint_map": args.joint_map,
                               "capture_up": args.capture_up, **feet_options(args)}  # fmt: skip
    if getattr(args, "take", None) is not None:
        options["take"] = args.take
    if hasattr(args, "hands"):
        options["hands"] = args.hands
    return options


def add_model_argument(parser: argparse.ArgumentParser) -> None:
    """``-m/--model``: the body model file (default: the bundled stand-in body)."""
    parser.add_argument(
        "-m", "--model", default=None,
        help="body model file, SMPL, SMPL+H or SMPL-X (.pkl/.npz); default: the bundled stand-in body",
    )  # fmt: skip


def add_hands_argument(parser: argparse.ArgumentParser) -> None:
    """``--hands auto|capture|mean|flat``: the fingers of an SMPL+H or SMPL-X body (SMPL has
    none to pose)."""
    parser.add_argument(
        "--hands", choices=("auto", "capture", "mean", "flat"), default="auto",
        help="fingers of an SMPL+H / SMPL-X body: auto (default) the captured fingers where the "
        "capture has a chain of two or more joints per finger, else the model's mean hand; "
        "capture: every captured finger (CMU's one-bone fingers and thumbs too); mean; flat",
    )  # fmt: skip


def check_positive(args: argparse.Namespace, *names: str) -> None:
    """Raise UsageError unless each option in ``names`` (dest names) is None or a finite positive
    number; the frame rates ``fps`` and ``out_fps`` must also be at most
    :data:`~smplmocap.limits.MAX_FPS` (a higher rate only multiplies frames), and ``scale``
    within :data:`~smplmocap.limits.SCALE_RANGE`."""
    for name in names:
        value: Any = getattr(args, name, None)
        flag = "--" + name.replace("_", "-")
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise UsageError(f"{flag} must be a positive number, got {value:g}")
        if value is not None and name in ("fps", "out_fps") and value > MAX_FPS:
            raise UsageError(f"{flag} {value:g} is above the {MAX_FPS:g} frames/s accepted")
        if value is not None and name == "scale":
            try:
                check_scale(value)
            except ValueError as exc:
                raise UsageError(f"{flag}: {exc}") from None
