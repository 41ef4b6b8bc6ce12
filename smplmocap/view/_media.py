"""Writing rendered frames: an H.264 MP4, a GIF, or a folder of PNG frames, never a broken one.

Each output is written to a hidden temporary file beside the target (:func:`~smplmocap._io.atomic_path`),
flushed to the disk and checked complete before it is renamed into place, so a full disk, a
failing encoder or a kill leaves the target as it was (absent, or the previous good file):

- MP4: frames are piped raw to the ffmpeg that imageio-ffmpeg ships; its exit code is checked,
  then the file's top-level boxes must tile it exactly and hold a readable ``moov`` (the index a
  player needs, written last, so a cut-off file has none).
- GIF and PNG are encoded in memory (imageio) and written with a check that every byte is there.
- PNG frames go to a hidden folder inside the target folder and are moved in only once all of
  them are written.

Every failure is a :class:`~smplmocap.errors.RenderError` naming the target, not the temporary.
"""

from __future__ import annotations

import contextlib
import errno
import io
import math
import os
import re
import shutil
import struct
import subprocess
import tempfile
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._io import atomic_path, fsync_path
from .._optional import require
from ..errors import OutputExistsError, RenderError

__all__ = [
    "MAX_GIF_BYTES",
    "MIN_FPS",
    "check_fps",
    "check_gif_size",
    "check_mp4",
    "write_gif",
    "write_mp4",
    "write_png_frames",
]

#: Slowest output rate: one frame per 100 s. A GIF frame's delay is a 16-bit count of hundredths
#: of a second (at most 655 s) and ffmpeg takes the MP4 rate as a fraction with a denominator of at
#: most 10^6; 0.01 fps is well inside both. (Fast rates are bounded by the number of frames.)
MIN_FPS = 0.01

#: Most frame pixels a GIF may hold: imageio keeps every frame (3 bytes a pixel) until the file is
#: written, so a GIF's memory is its frames x width x height x 3. 1 GiB is a 20 s 1280x720 clip at
#: 30 fps or several minutes at 320x240; longer or larger videos belong in an MP4 or PNG frames,
#: which are written one frame at a time.
MAX_GIF_BYTES = 1 << 30

Images = Iterable[NDArray[np.uint8]]

#: libx264 constant rate factor: imageio's quality 8 of 10 (int((1 - 8 / 10) * 51)), as before
_CRF = 10


def check_fps(fps: float) -> float:
    """``fps`` if a video can be written at that rate (finite, at least :data:`MIN_FPS`), else
    :class:`RenderError`."""
    if not (math.isfinite(fps) and fps >= MIN_FPS):
        raise RenderError(f"output frame rate {fps:g}: a video needs at least {MIN_FPS:g} frames per second")
    return fps


def check_gif_size(count: int, size: tuple[int, int]) -> None:
    """:class:`RenderError` if ``count`` frames of ``size`` = (W, H) exceed :data:`MAX_GIF_BYTES`."""
    w, h = size
    need = int(count) * int(w) * int(h) * 3
    if need > MAX_GIF_BYTES:
        raise RenderError(
            f"a GIF of {count} frames at {w}x{h} would hold {need / 2**30:.1f} GiB in memory (the "
            f"limit is {MAX_GIF_BYTES / 2**30:g} GiB); write an MP4 or PNG frames, or lower --size, "
            "--out-fps or --frames"
        )


def _failed(out: Path, exc: OSError) -> RenderError:
    reason = exc.strerror or str(exc)
    return RenderError(f"{out}: could not write it: {reason}")


@contextlib.contextmanager
def _written(out: Path, overwrite: bool):
    """``atomic_path`` whose OS errors (a full disk, no permission) name ``out``, not the temporary."""
    try:
        with atomic_path(out, overwrite=overwrite) as tmp:
            yield tmp
    except OutputExistsError:
        raise
    except OSError as exc:
        raise _failed(out, exc) from None


def write_mp4(out: Path, images: Images, size: tuple[int, int], fps: float, *, overwrite: bool = False) -> None:
    """H.264 (yuv420p) MP4 of (H, W, 3) uint8 ``images`` of ``size`` = (W, H) (both even) at ``fps``."""
    imageio_ffmpeg = require("imageio_ffmpeg", "render", why="MP4 output", package="imageio-ffmpeg")

    w, h = size
    fps = check_fps(fps)
    with _written(out, overwrite) as tmp:
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-hide_banner",
            "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}", "-pix_fmt", "rgb24",
            "-r", str(Fraction(fps).limit_denominator()), "-i", "-", "-an",
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(_CRF), str(tmp),
        ]  # fmt: skip
        with tempfile.TemporaryFile() as log:
            rc = _pipe(cmd, images, (h, w, 3), log)
            if rc != 0:
                log.seek(0)
                text = log.read().decode("utf-8", "replace").replace(str(tmp), str(out))
                raise RenderError(f"{out}: the video encoder (ffmpeg) failed with exit code {rc}: {_reason(text)}")
        fsync_path(tmp)
        check_mp4(tmp, name=out)


def _pipe(cmd: list[str], images: Images, shape: tuple[int, int, int], log: Any) -> int:
    """Run ``cmd`` with the raw images on its stdin; its exit code. Killed if we are interrupted."""
    # its own session: a Ctrl-C in the terminal reaches us, and we stop the encoder ourselves
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log,
                            start_new_session=True)  # fmt: skip
    assert proc.stdin is not None
    try:
        try:
            for img in images:
                if img.shape != shape or img.dtype != np.uint8:
                    raise RenderError(f"frame of shape {img.shape} {img.dtype}, expected {shape} uint8")
                proc.stdin.write(np.ascontiguousarray(img).data)
            proc.stdin.close()
        except BrokenPipeError:  # the encoder stopped early; its exit code and log say why
            with contextlib.suppress(OSError):
                proc.stdin.close()
        return proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise


def _reason(log: str) -> str:
    """ffmpeg's first error line without its ``[component @ 0x...]`` prefix."""
    for line in log.splitlines():
        line = re.sub(r"^(\[[^\]]*\]\s*)+", "", line).strip()
        if line:
            return line
    return "no message"


def check_mp4(path: Path, *, name: Path | None = None) -> None:
    """:class:`RenderError` unless ``path`` is an MP4 whose top-level boxes are complete and tile
    the file, starting with ``ftyp``, with ``mdat`` and a ``moov`` that holds ``mvhd`` and ``trak``.

    ``name`` is the file named in the message (default ``path``).
    """
    shown = name or path
    size = path.stat().st_size
    with open(path, "rb") as f:
        top = _boxes(f, 0, size)
        if top is None or not top or top[0][0] != b"ftyp":
            raise RenderError(f"{shown}: the video is incomplete (its boxes do not add up to the file)")
        kinds = {k: (start, length) for k, start, length in reversed(top)}
        if b"moov" not in kinds or b"mdat" not in kinds:
            raise RenderError(f"{shown}: the video is incomplete (no {'moov' if b'moov' not in kinds else 'mdat'} box)")
        start, length = kinds[b"moov"]
        inner = _boxes(f, start, start + length)
        if inner is None or not {b"mvhd", b"trak"} <= {k for k, _, _ in inner}:
            raise RenderError(f"{shown}: the video is incomplete (its moov box is unreadable)")


def _boxes(f: Any, begin: int, end: int) -> list[tuple[bytes, int, int]] | None:
    """(type, payload start, payload length) of the ISO-BMFF boxes between ``begin`` and ``end``;
    None unless they tile that span exactly."""
    out = []
    pos = begin
    while pos < end:
        f.seek(pos)
        head = f.read(16)
        if len(head) < 8:
            return None
        n, kind = struct.unpack(">I4s", head[:8])
        hdr = 8
        if n == 1:  # 64-bit size follows
            if len(head) < 16:
                return None
            n, hdr = struct.unpack(">Q", head[8:16])[0], 16
        elif n == 0:  # to the end
            n = end - pos
        if n < hdr or pos + n > end:
            return None
        out.append((kind, pos + hdr, n - hdr))
        pos += n
    return out


def write_gif(out: Path, images: Images, fps: float, *, overwrite: bool = False) -> None:
    """Looping GIF of (H, W, 3) uint8 ``images`` at ``fps`` (imageio)."""
    imageio = require("imageio.v2", "render", why="GIF output", package="imageio")

    fps = check_fps(fps)
    # encoded in memory (imageio's GIF writer holds every frame until it closes anyway), so that
    # a disk error is ours to report, not one in imageio's writer that it retries at exit
    buf = io.BytesIO()
    writer = imageio.get_writer(buf, format="GIF", mode="I", duration=1000.0 / fps, loop=0)
    try:
        for img in images:
            writer.append_data(img)
    finally:
        writer.close()
    with _written(out, overwrite) as tmp:
        _write_all(tmp, buf.getbuffer())


def _write_all(path: Path, data: bytes | memoryview) -> None:
    """Write ``data`` to ``path`` and flush it to the disk; an OSError unless all of it is there."""
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
        size = os.fstat(f.fileno()).st_size
    if size != len(data):  # a short write that no layer reported
        raise OSError(errno.EIO, f"short write ({size} of {len(data)} bytes)")


def write_png_frames(folder: Path, images: Images, count: int, *, overwrite: bool = False) -> list[Path]:
    """``folder/frame_00000.png`` ... for ``count`` images; all of them or none are put in place.

    Existing frames of those names are refused without ``overwrite``; other files are left alone.
    """
    iio = require("imageio.v3", "render", why="PNG frames", package="imageio")

    names = [f"frame_{k:05d}.png" for k in range(count)]
    clash = [folder / n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    if clash and not overwrite:
        raise OutputExistsError(f"{clash[0]}: already exists (pass --overwrite to replace it)")
    made = not folder.exists()
    tmp: Path | None = None
    done = False
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".frames.", suffix=".part", dir=folder))
        written = 0
        for name, img in zip(names, images):
            _write_all(tmp / name, iio.imwrite("<bytes>", img, extension=".png"))
            written += 1
        if written != count:
            raise RenderError(f"{folder}: {written} frames made, expected {count}")
        for name in names:
            os.replace(tmp / name, folder / name)
        done = True
    except OSError as exc:
        if isinstance(exc, OutputExistsError):
            raise
        raise _failed(folder, exc) from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if made and not done:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty: we made it for these frames
    return [folder / n for n in names]
