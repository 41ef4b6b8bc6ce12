"""Typed exceptions raised by the library.

Only the command line (:mod:`smplmocap.cli`) turns these into a one-line message and an exit code.
"""

from __future__ import annotations

import os


class SmplmocapError(Exception):
    """Base class of every error this package raises on purpose."""


class LocatedError(SmplmocapError, ValueError):
    """Bad content at a place in an input file: the message starts ``path:line: ``.

    ``path`` (None for text given directly, shown as ``<text>``), ``line`` (1-based, or None)
    and ``reason`` (the message without the location) are kept as attributes. Base of the
    parse errors of every text format read here.
    """

    def __init__(
        self, message: str, *, path: str | os.PathLike[str] | None = None, line: int | None = None
    ):
        self.path = str(path) if path is not None else None
        self.line = line
        where = self.path or "<text>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")
        self.reason = message


class AcclaimParseError(LocatedError):
    """An ASF or AMC file that does not follow the Acclaim format.

    The message names the file, the line number (1-based) and what was expected.
    """


class ModelFormatError(SmplmocapError, ValueError):
    """A body-model file that cannot be read (bad layout, truncated, refused pickle content)."""


class RetargetError(SmplmocapError, ValueError):
    """A skeleton the imitator cannot map onto SMPL (for example, bones the joint map needs are missing)."""


class OutputExistsError(SmplmocapError, FileExistsError):
    """An output file exists and overwriting was not asked for."""


class DisplayUnavailableError(SmplmocapError, RuntimeError):
    """No window system / OpenGL / EGL context could be created, or a GUI dependency is missing."""


class MissingDependencyError(SmplmocapError, ImportError):
    """An optional dependency is needed for this feature; the message says what to install."""


class UsageError(SmplmocapError, ValueError):
    """A command-line value or combination of options that is refused (``--fps 0``, ``-o x.txt``)."""


class ExportError(SmplmocapError, ValueError):
    """An export that cannot be done as asked (bad frame range, unknown format, bad motion)."""


class RenderError(SmplmocapError, ValueError):
    """Something that cannot be drawn or written as a video/images: non-finite motion values, a
    frame rate that is not finite and positive, too many output frames, an output that could not
    be written completely (full disk, the encoder failed)."""


class OutputWriteError(SmplmocapError, OSError):
    """An output could not be written (disk full, read-only or forbidden folder, short write).

    The message names the output the user asked for, not the hidden temporary file; nothing is
    left behind and an existing file at that path is untouched.
    """


class ClusterError(SmplmocapError, RuntimeError):
    """A Dask cluster that cannot run a batch: the scheduler cannot be reached, its scheduler file
    is missing, no worker joined in time, or a worker runs other versions than the client."""


class NoFramesError(SmplmocapError, ValueError):
    """A motion with no frames (a BVH with ``Frames: 0``: its rest pose only) given to something
    that needs frames (retargeting, export, rendering). ``smplmocap view`` shows the rest pose."""
