"""The ``smplmocap`` command line: ``info``, ``convert``, ``view``, ``render``, ``export``.

Each subcommand lives in :mod:`smplmocap.commands` as a module with ``add_arguments(parser)`` and
``run(args) -> int``. This module only dispatches and turns library exceptions into a one-line
message and an exit code; the library itself never prints or exits.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from . import __version__
from .errors import SmplmocapError

#: subcommand name -> (module under smplmocap.commands, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "info": ("info", "summarise an ASF skeleton and, optionally, an AMC motion"),
    "convert": ("convert", "retarget ASF/AMC to SMPL parameters (AMASS-style .npz)"),
    "view": ("view", "play a trial in a window (default: the bundled sample)"),
    "render": ("render", "render a trial offscreen to MP4, GIF or PNG frames"),
    "export": ("export", "export a trial as .glb, .bvh or a mesh sequence"),
}

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smplmocap",
        description="CMU motion capture (ASF/AMC) as animated SMPL bodies.",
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
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("smplmocap: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (SmplmocapError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"smplmocap {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
