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
  default); a command that writes at another rate calls that ``--out-fps``. The shared options
  live in :mod:`smplmocap.commands._args` (re-exported here) so the names and checks stay the same.
- Commands raise :class:`~smplmocap.errors.UsageError` for refused values
  (:func:`~smplmocap.commands._args.check_positive` does the common check).

Start-up stays quick: the top level knows the commands from :data:`SUBCOMMANDS` alone, and a
command's module (with NumPy, SciPy and the rest of what it runs) is imported only when that
command is parsed, so ``smplmocap --help`` and ``--version`` load neither.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import select
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from ._io import Terminated, unwind_on_signals
from ._version import __version__
from .commands import _args
from .commands._args import *  # re-exported: the commands' shared options lived here
from .errors import SmplmocapError

__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "SUBCOMMANDS",
    "build_parser",
    "main",
]
__all__ += _args.__all__

#: subcommand name -> (module under smplmocap.commands, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "info": ("info", "summarise a skeleton and motion (ASF/AMC, BVH) or a stored SMPL .npz"),
    "convert": ("convert", "retarget ASF/AMC or BVH to SMPL, SMPL+H or SMPL-X parameters (AMASS .npz)"),
    "view": ("view", "play a trial in a window (default: the bundled sample)"),
    "render": ("render", "render a trial offscreen to MP4, GIF or PNG frames"),
    "export": ("export", "export a trial or a stored .npz as .glb, .bvh, a mesh sequence or a 3D player .html"),
    "fidelity": ("fidelity", "how closely the body follows the capture: text, or a picture (-o .png/.html)"),
}

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a reader that left early


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: a refused or missing argument prints
    ``PROG: error: ...`` and a pointer to ``--help``, not the whole usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _CommandParser(_Parser):
    """The parser of one subcommand, completed on first use: its module under
    :mod:`smplmocap.commands` is imported, its ``add_arguments`` run and its ``run`` set as
    the ``_run`` default only when the command is parsed or its help is asked for. The top
    level's help lists the commands from :data:`SUBCOMMANDS` without importing any of them."""

    def __init__(self, *args: Any, command_module: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._command_module = command_module
        self._completed = False

    def _complete(self) -> None:
        if self._completed:
            return
        mod = importlib.import_module(f"smplmocap.commands.{self._command_module}")
        mod.add_arguments(self)
        self.set_defaults(_run=mod.run)
        self._completed = True

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self._complete()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._complete()
        return super().format_usage()

    def format_help(self) -> str:
        self._complete()
        return super().format_help()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="smplmocap",
        description="Motion capture (ASF/AMC, BVH) as animated SMPL bodies.",
    )
    parser.add_argument("--version", action="version", version=f"smplmocap {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_CommandParser)
    for name, (module, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, description=help_text, command_module=module)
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
    """NumPy's LinAlgError, or an exception nothing raises when NumPy is not loaded: --help and
    --version never import NumPy, and only a loaded NumPy can have raised its error."""
    numpy = sys.modules.get("numpy")
    return numpy.linalg.LinAlgError if numpy is not None else _NoNumPyError


class _NoNumPyError(Exception):
    """Raised by nothing: what :func:`_linalg_error` catches while NumPy is not loaded."""


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
