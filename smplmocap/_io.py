"""Atomic file output: write to a temporary file in the target folder, then rename."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import OutputExistsError


def check_writable(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists and ``overwrite`` is false."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise OutputExistsError(f"{p}: already exists (pass overwrite=True / --overwrite to replace it)")
    return p


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary name keeps the final suffix (so writers that look at the extension work) and
    starts with ``.`` so that it is hidden and never mistaken for a finished output. On any
    exception, including KeyboardInterrupt, the temporary file is removed and ``path`` is untouched.
    """
    p = check_writable(path, overwrite=overwrite)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=f".part{p.suffix}", dir=p.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if not overwrite and p.exists():
            raise OutputExistsError(f"{p}: appeared while writing; not overwritten")
        if tmp_path.is_file():
            # mkstemp creates 0600; give the output the usual permissions (0666 less the umask)
            os.chmod(tmp_path, 0o666 & ~_current_umask())
        os.replace(tmp_path, p)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "wb", *, overwrite: bool = False, **kwargs
) -> Iterator[IO]:
    """Open a temporary file for writing; it replaces ``path`` only when the block succeeds."""
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


def fsync_path(path: str | os.PathLike[str]) -> None:
    """Flush a finished file to the disk, so that a full disk shows now, as an OSError, and not
    after it was renamed into place (file systems with delayed allocation report it on sync)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread by :func:`unwind_on_signals`.

    A ``KeyboardInterrupt`` so that it unwinds like Ctrl-C: ``finally`` blocks and the atomic
    writers' clean-up run, and no ``except Exception`` swallows it. ``signum`` is the signal.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"terminated by {signal.Signals(signum).name}")


#: the signals that ask a process to end (SIGHUP: its terminal closed; Windows has no SIGHUP)
TERMINATING_SIGNALS = tuple(
    s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None
)


@contextlib.contextmanager
def unwind_on_signals(signums: tuple[int, ...] = TERMINATING_SIGNALS) -> Iterator[None]:
    """Within the block, the first of ``signums`` raises :class:`Terminated` in the main thread.

    By default these signals end the process at once and leave the hidden temporary files of
    :func:`atomic_path` behind; raised as an exception, the clean-up runs instead. Repeats are
    ignored while it runs. The previous handlers are restored on exit. Outside the main thread
    (where Python cannot handle signals) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        for s in signums:
            signal.signal(s, signal.SIG_IGN)
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in signums}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
