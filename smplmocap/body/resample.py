"""Changing a motion's frame rate: slerp of every joint rotation, linear translation.

One home for what ``convert --out-fps`` and ``export --out-fps`` do. Output frame k is at time
k / fps; between the two capture frames around it the rotation of every joint is the spherical
linear interpolation (the constant-speed shortest turn) and translation and expression are
linear. The capture rate survives in :attr:`SMPLMotion.capture_fps`, so a file written at the
new rate still says how it was recorded.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..errors import ExportError
from ..geometry.rotations import continuous_rotvecs
from ..limits import MAX_FRAMES
from .smpl_motion import SMPLMotion

__all__ = ["resample_motion", "resample_times"]


def resample_times(
    num_frames: int, src_fps: float, fps: float
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Where each output frame falls in the capture: (index, weight), both (F',).

    Output frame k is at time k / fps; it lies between capture frames ``index[k]`` and
    ``index[k] + 1``, ``weight[k]`` (0..1) of the way to the second. F' = floor(last capture
    time * fps) + 1, so the output never runs past the capture. Raises ExportError for a rate
    that is not positive and finite, or more than :data:`~smplmocap.limits.MAX_FRAMES` frames.
    """
    fps, src_fps = float(fps), float(src_fps)
    if not (fps > 0 and math.isfinite(fps)):
        raise ExportError(f"fps must be positive and finite, got {fps!r}")
    last = (num_frames - 1) / src_fps  # seconds
    n_out_f = math.floor(last * fps + 1e-9) + 1
    if not n_out_f <= MAX_FRAMES:  # before allocating (23 GB for --out-fps 1e7)
        raise ExportError(
            f"resampling {num_frames} frames at {src_fps:g} Hz to {fps:g} Hz gives {n_out_f:,.0f} "
            f"frames, more than the {MAX_FRAMES:,} allowed"
        )
    # in capture frames; k * src / fps is exact when the rates divide, so keys land on frames
    u = np.minimum(np.arange(n_out_f) * src_fps / fps, num_frames - 1.0)  # (F',)
    index = np.minimum(np.floor(u).astype(np.int64), max(num_frames - 2, 0))
    return index, u - index


def resample_motion(motion: SMPLMotion, fps: float) -> SMPLMotion:
    """The motion at ``fps`` frames per second (see the module doc); the same motion when
    ``fps`` is its own rate. ``capture_fps`` of the result is the rate of the original capture."""
    index, weight = resample_times(motion.num_frames, motion.fps, fps)
    if abs(float(fps) - float(motion.fps)) < 1e-9:
        return motion
    capture_fps = motion.capture_fps if motion.capture_fps is not None else float(motion.fps)
    if motion.num_frames == 1:
        return replace(motion, fps=float(fps), capture_fps=capture_fps)
    f, j = index.size, motion.num_joints
    nxt = np.minimum(index + 1, motion.num_frames - 1)
    # every joint of every output frame at once: a * exp(w log(a^-1 b)), the slerp from a to b
    a = Rotation.from_rotvec(motion.pose[index].reshape(-1, 3).astype(np.float64))
    b = Rotation.from_rotvec(motion.pose[nxt].reshape(-1, 3).astype(np.float64))
    w = np.repeat(weight, j)[:, None]  # (F' J, 1)
    pose = (a * Rotation.from_rotvec(w * (a.inv() * b).as_rotvec())).as_rotvec().reshape(f, j, 3)

    def lerp(x: NDArray) -> NDArray[np.float32]:
        x = np.asarray(x, dtype=np.float64)
        return ((1 - weight[:, None]) * x[index] + weight[:, None] * x[nxt]).astype(np.float32)

    expression = None if motion.expression is None else lerp(motion.expression)
    return replace(motion, pose=continuous_rotvecs(pose).astype(np.float32), trans=lerp(motion.trans),
                   expression=expression, fps=float(fps), capture_fps=capture_fps)  # fmt: skip
