"""The ``smplmocap`` command line: ``info``, ``convert``, ``view``, ``render``, ``export``.

Each subcommand lives in :mod:`smplmocap.commands` as a module with ``add_arguments(parser)`` and
``run(args) -> int``. This module dispatches, and is the one place that turns an exception into
a message and an exit code; the library and the commands never print errors or exit.

The convention every command follows:

- exit codes: 0 done; 1 a user mistake the command refused (a bad option value, a missing or
  malformed input file, an existing output, a missing optional dependency): one line
  ``smplmocap COMMAND: error: ...`` on stderr; 2 a command line argparse cannot parse;
  130 interrupted (Ctrl-C), 143 terminated (SIGTERM; 129 SIGHUP); either way no partial
  output is left. A command that processes many items (``convert --batch``) returns 1 when
  any item failed.
- stdout carries data only (``info`` and its ``--json``); status ("wrote ...", warnings,
  progress bars) goes to stderr.
- ``--fps`` is always the capture rate of the input motion (AMC stores none: CMU's 120 by
  default); a command that writes at another rate calls that ``--out-fps``. Define them with
  :func:`add_fps_argument` / :func:`add_out_fps_argument` so the names and checks stay the same.
- Commands raise :class:`~smplmocap.errors.UsageError` for refused values
  (:func:`check_positive` does the common check).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from . import __version__
from ._io import Terminated, unwind_on_signals
from .errors import SmplmocapError, UsageError

#: subcommand name -> (module under smplmocap.commands, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "info": ("info", "summarise a skeleton and motion (ASF/AMC, BVH) or a stored SMPL .npz"),
    "convert": ("convert", "retarget ASF/AMC or BVH to SMPL, SMPL+H or SMPL-X parameters (AMASS .npz)"),
    "view": ("view", "play a trial in a window (default: the bundled sample)"),
    "render": ("render", "render a trial offscreen to MP4, GIF or PNG frames"),
    "export": ("export", "export a trial or a stored .npz as .glb, .bvh or a mesh sequence"),
    "fidelity": ("fidelity", "how closely the body follows the capture: text, or a picture (-o .png/.html)"),
}

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a reader that left early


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
    from .asf_amc import CMU_FPS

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
    the feet at the capture's foot contacts (:mod:`smplmocap.feet`)."""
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


def add_capture_arguments(parser: argparse.ArgumentParser, *, hands: bool = True) -> None:
    """How a capture is read and put on the body, the same in every command that retargets:
    ``--fps``, ``--scale``, ``--joint-map``, ``--capture-up``, ``--no-ground``, ``--fix-feet``,
    ``--face`` and (``hands``) ``--hands``. :func:`trial_options` turns them into ``load_trial`` keywords."""
    if hands:
        add_hands_argument(parser)
    add_fps_argument(parser)
    add_scale_argument(parser)
    add_joint_map_argument(parser)
    add_capture_up_argument(parser)
    add_feet_arguments(parser)
    add_face_argument(parser)


def add_face_argument(parser: argparse.ArgumentParser) -> None:
    """``--face +z|-z|+x|-x``: turn the trial so the body faces that way in its first frame."""
    parser.add_argument(
        "--face", choices=("+z", "-z", "+x", "-x"), default=None,
        help="turn the trial about the vertical through its first-frame pelvis so that the body "
        "faces this way in frame 0 (default: the capture's own heading and path, kept)",
    )  # fmt: skip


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
    """``--hands mean|flat``: the fingers of an SMPL+H or SMPL-X body (SMPL has none to pose)."""
    parser.add_argument(
        "--hands", choices=("mean", "flat"), default="mean",
        help="fingers of an SMPL+H / SMPL-X body: the model's mean hand pose (default) or flat",
    )  # fmt: skip


def check_positive(args: argparse.Namespace, *names: str) -> None:
    """Raise UsageError unless each option in ``names`` (dest names) is None or a finite positive
    number; the frame rates ``fps`` and ``out_fps`` must also be at most
    :data:`~smplmocap.limits.MAX_FPS` (a higher rate only multiplies frames), and ``scale``
    within :data:`~smplmocap.limits.SCALE_RANGE`."""
    import math

    from .limits import MAX_FPS, check_scale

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


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: a refused or missing argument prints
    ``PROG: error: ...`` and a pointer to ``--help``, not the whole usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="smplmocap",
        description="Motion capture (ASF/AMC, BVH) as animated SMPL bodies.",
    )
    parser.add_argument("--version", action="version", version=f"smplmocap {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        mod = importlib.import_module(f"smplmocap.commands.{module}")
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (never calls sys.exit itself)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits on --help / usage errors
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="smplmocap: %(levelname)s: %(message)s",
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        with unwind_on_signals():
            return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("smplmocap: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError as exc:
        if not _stdout_gone():  # a pipe of our own (an encoder) broke: say so
            print(f"smplmocap {args.command}: error: {exc}", file=sys.stderr)
            return EXIT_ERROR
        return EXIT_BROKEN_PIPE  # `smplmocap info ... | head`: the reader has what it wanted
    except Terminated as exc:  # SIGTERM / SIGHUP, after every clean-up ran
        print(f"smplmocap {args.command}: {exc}", file=sys.stderr)
        return int(exc.code or EXIT_TERMINATED)
    except (SmplmocapError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"smplmocap {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except MemoryError:
        print(f"smplmocap {args.command}: error: out of memory (is the input far larger than a "
              "real capture?)", file=sys.stderr)  # fmt: skip
        return EXIT_ERROR
    except (OverflowError, FloatingPointError, _linalg_error()) as exc:
        # input values that pass every check but break the numerics: one line, not a traceback
        print(f"smplmocap {args.command}: error: the numbers overflowed or did not converge "
              f"({type(exc).__name__}: {exc}); are the input's values out of range?", file=sys.stderr)  # fmt: skip
        return EXIT_ERROR


def _stdout_gone() -> bool:
    """True when stdout is a pipe whose reader has left (the pipe reports an error); stdout then
    points at /dev/null, so that Python's flush at exit does not raise a second time."""
    import os
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        gone = any(ev & select.POLLERR for _, ev in poller.poll(0))
        if gone:
            os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
        return gone
    except (OSError, ValueError, AttributeError):  # no descriptor (captured), or no poll here
        return False


def _linalg_error() -> type[Exception]:
    import numpy as np

    return np.linalg.LinAlgError


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
