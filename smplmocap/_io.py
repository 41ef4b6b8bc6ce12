"""Atomic file output: write to a temporary file in the target folder, then rename.

The temporary file is ``.NAME.PID.RANDOM.partSUFFIX`` beside the output: hidden, never taken for
a finished output, and carrying the writer's process id so that a cleanup removes only the
temporaries of processes that are gone (:func:`is_stale_temp`), never those of a run still
writing into the same folder. An ``OSError`` while writing (a full disk, a read-only folder) is
raised as :class:`~smplmocap.errors.OutputWriteError` naming the output; a file shorter than
what was written is refused before the rename.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import OutputExistsError, OutputWriteError


def check_writable(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists (a symbolic link, even a dangling one,
    counts) and ``overwrite`` is false."""
    p = Path(path)
    if (p.exists() or p.is_symlink()) and not overwrite:
        raise OutputExistsError(
            f"{p}: already exists (pass overwrite=True / --overwrite to replace it)"
        )
    return p


def check_can_write(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """:func:`check_writable`, then create and remove a temporary file beside ``path``, so that a
    forbidden or read-only folder is reported (as :class:`OutputWriteError` naming ``path``)
    before any slow work rather than after it."""
    p = check_writable(path, overwrite=overwrite)
    with _temp_file(p):
        pass
    return p


#: ``.NAME.PID.RANDOM.part...`` (mkstemp's RANDOM has no dots)
_TEMP_NAME = re.compile(r"^\..+\.(?P<pid>\d+)\.[a-z0-9_]+\.part(\.[^.]*)?$")


def temp_owner(path: str | os.PathLike[str]) -> int | None:
    """The process id in an atomic writer's temporary file name, None if it has none."""
    m = _TEMP_NAME.match(Path(path).name)
    return int(m.group("pid")) if m else None


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (on this machine)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    # a killed process stays a zombie until its parent reaps it, and in a container whose first
    # process reaps nothing that can be forever: a zombie writes nothing, so it counts as gone
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[1].split()[0]
        return state not in (b"Z", b"X")
    except (OSError, IndexError):
        return True


def is_stale_temp(path: str | os.PathLike[str]) -> bool:
    """A temporary file whose writer is gone: its pid is dead, or an old-style name has none
    (``.NAME.RANDOM.part...``, from before pids were recorded)."""
    pid = temp_owner(path)
    return pid is None or (pid != os.getpid() and not pid_alive(pid))


_WRITE_ERRNOS = {
    errno.ENOSPC,
    errno.EDQUOT,
    errno.EFBIG,
    errno.EROFS,
    errno.EACCES,
    errno.EPERM,
    errno.EIO,
}


def _write_error(p: Path, exc: OSError) -> OutputWriteError:
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "disk full (No space left on device)"
    return OutputWriteError(f"{p}: cannot write: {reason}; nothing was written")


@contextlib.contextmanager
def write_errors(p: Path) -> Iterator[None]:
    """Raise an ``OSError`` of writing (disk full, read-only, forbidden) in the block as
    :class:`OutputWriteError` naming ``p``, the output the user asked for."""
    try:
        yield
    except OSError as exc:
        if isinstance(exc, (FileExistsError, FileNotFoundError)) or exc.errno not in _WRITE_ERRNOS:
            raise
        raise _write_error(p, exc) from None


@contextlib.contextmanager
def _temp_file(p: Path) -> Iterator[Path]:
    """A new temporary file beside ``p`` (its folder created), removed on exit unless renamed."""
    with write_errors(p):
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{p.name}.{os.getpid()}.", suffix=f".part{p.suffix}", dir=p.parent
        )
        os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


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
    with _temp_file(p) as tmp_path:
        with write_errors(p):
            yield tmp_path
        if not overwrite and (p.exists() or p.is_symlink()):
            raise OutputExistsError(f"{p}: appeared while writing; not overwritten")
        if tmp_path.is_file():
            # mkstemp creates 0600; give the output the usual permissions (0666 less the umask)
            os.chmod(tmp_path, 0o666 & ~_current_umask())
        os.replace(tmp_path, p)


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "wb", *, overwrite: bool = False, **kwargs
) -> Iterator[IO]:
    """Open a temporary file for writing; it replaces ``path`` only when the block succeeds."""
    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh
        fsync_complete(fh, Path(path))


def fsync_complete(fh: IO, path: Path) -> None:
    """Flush and fsync ``fh`` (open for sequential writing), then check that the file on disk is
    as long as what was written: a short write raises :class:`OutputWriteError` naming ``path``."""
    fh.flush()
    os.fsync(fh.fileno())
    written = fh.buffer.tell() if hasattr(fh, "buffer") else fh.tell()
    on_disk = os.fstat(fh.fileno()).st_size
    if on_disk != written:
        raise OutputWriteError(
            f"{path}: short write ({on_disk:,} of {written:,} bytes reached the disk); nothing was written"
        )


def fsync_path(path: str | os.PathLike[str]) -> None:
    """Flush a finished file to the disk, so that a full disk shows now, as an OSError, and not
    after it was renamed into place (file systems with delayed allocation report it on sync)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Terminated(SystemExit):
    """SIGTERM or SIGHUP, raised in the main thread by :func:`unwind_on_signals`.

    A ``SystemExit`` (code 128 + the signal) so that it unwinds: ``finally`` blocks and the
    atomic writers' clean-up run, no ``except Exception`` swallows it, and, unlike Ctrl-C's
    ``KeyboardInterrupt``, a batch stops its workers at once instead of letting them finish.
    ``signum`` is the signal.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(128 + signum)

    def __str__(self) -> str:
        return f"terminated by {signal.Signals(self.signum).name}"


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


def read_head(path: str | os.PathLike[str], size: int = 64) -> bytes:
    """The first ``size`` bytes of ``path`` (what the format sniffers look at); b"" when it
    cannot be opened."""
    try:
        with open(path, "rb") as fh:
            return fh.read(size)
    except OSError:
        return b""
