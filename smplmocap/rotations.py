"""Rotation conventions and batched conversions, shared by every module.

Conventions (see ``DESIGN.md``):

- Column vectors: a rotation matrix ``R`` maps ``v`` to ``R @ v``.
- Euler angles ``(a, b, c)`` with axis order ``"XYZ"`` mean: rotate about fixed X by ``a`` first,
  then fixed Y by ``b``, then fixed Z by ``c``; ``R = Rz(c) @ Ry(b) @ Rx(a)``. This is SciPy's
  *extrinsic* (lower-case) convention, and what the CMU player computes for Acclaim ``axis`` and
  ``dof`` orders. Fewer than three axes are allowed (``"XZ"`` gives ``Rz @ Rx``).
- ``rotvecs`` are axis-angle vectors (radians), ``rotmats`` are 3x3 matrices; arrays are
  frames-first, for example ``rotvecs : (F, 24, 3)``.

Batched work goes through :mod:`scipy.spatial.transform`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "continuous_rotvecs",
    "continuous_rotvecs_from_rotmats",
    "euler_to_rotmats",
    "rotation_between",
    "rotmats_to_rotvecs",
    "rotvecs_to_rotmats",
]


def euler_to_rotmats(angles: ArrayLike, order: str, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation matrices from Euler angles about fixed axes, first axis applied first.

    angles : (..., len(order)) angles in ``order``'s order.
    order : axis letters, e.g. ``"XYZ"``, ``"ZYX"``, ``"XZ"``; case-insensitive; may be empty.
    Returns (..., 3, 3) float64.
    """
    order = order.lower()
    a = np.asarray(angles, dtype=np.float64)
    if a.shape[-1:] != (len(order),):
        raise ValueError(f"angles have shape {a.shape}, expected (..., {len(order)}) for order {order!r}")
    lead = a.shape[:-1]
    if not order:
        return np.broadcast_to(np.eye(3), lead + (3, 3)).copy()
    flat = a.reshape(-1, len(order))
    if degrees:
        flat = np.deg2rad(flat)
    mats = Rotation.from_euler(order, flat).as_matrix()
    return mats.reshape(lead + (3, 3))


def rotvecs_to_rotmats(rotvecs: ArrayLike) -> NDArray[np.float64]:
    """(..., 3) axis-angle (radians) -> (..., 3, 3) rotation matrices. Stable at zero."""
    r = np.asarray(rotvecs, dtype=np.float64)
    return Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(r.shape[:-1] + (3, 3))


def rotmats_to_rotvecs(rotmats: ArrayLike) -> NDArray[np.float64]:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle with angle in [0, pi]."""
    m = np.asarray(rotmats, dtype=np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec().reshape(m.shape[:-2] + (3,))


def continuous_rotvecs(rotvecs: ArrayLike) -> NDArray[np.float64]:
    """Make axis-angle sequences continuous over frames (axis 0), vectorised over frames.

    A rotation has many axis-angle vectors: ``w`` with angle ``t`` equals ``w/|w| * (t + 2 pi k)``
    for every integer k (k = -1 gives ``-w/|w| * (2 pi - t)``). For every joint this picks,
    frame after frame, the equivalent closest to the previous frame's, so that learning code and
    interpolation see no 2 pi flips; frame 0 and frames already continuous are kept as given.

    How, without a loop over frames: with unit axes ``a_f`` made sign-consistent
    (``s_f = prod sign(a_g . a_g-1)``; frames with angle ~0 take the previous axis), a smooth
    sequence's equivalents are ``s_f a_f (s_f t_f + 2 pi k)``, so choosing k is unwrapping the
    signed angle ``s_f t_f`` with period 2 pi (``np.unwrap``). Where the rotation itself jumps
    (the axis turns within a frame, as CMU hand bones do), the nearest equivalent is
    ``a_f (t_f + 2 pi k)`` with k = round((a_f . r_f-1 - t_f) / 2 pi); the first such frame of each
    joint is corrected and the rest re-unwrapped from it, once per jump.

    rotvecs : (F, ..., 3) radians. Returns the same shape, float64.
    """
    r = np.array(rotvecs, dtype=np.float64, copy=True)
    F = r.shape[0]
    if F < 2:
        return r
    flat = r.reshape(F, -1, 3)  # (F, J, 3) view of r
    theta = np.linalg.norm(flat, axis=-1)  # (F, J) angles as given
    defined = theta > 1e-9
    axis = flat / np.where(defined, theta, 1.0)[..., None]  # (F, J, 3), ~0 where undefined
    # frames with no axis take the last defined one (a forward fill over frames)
    last = np.maximum.accumulate(np.where(defined, np.arange(F)[:, None], 0), axis=0)  # (F, J)
    axis = np.take_along_axis(axis, last[..., None], axis=0)  # (F, J, 3)
    cos = np.einsum("fjc,fjc->fj", axis[1:], axis[:-1])  # (F-1, J) a_f . a_f-1
    sign = np.ones_like(theta)  # (F, J) s_f
    sign[1:] = np.cumprod(np.where(cos < 0, -1.0, 1.0), axis=0)
    alpha = sign * theta  # (F, J) signed angle along s_f a_f
    alpha_u = np.unwrap(alpha, period=2.0 * np.pi, axis=0)  # (F, J) plus 2 pi k
    lifted = sign * alpha_u  # (F, J) chosen angle along a_f: the output is a_f * lifted
    two_pi = 2.0 * np.pi
    for _ in range(F):  # one pass per rotation jump, each vectorised over frames and joints
        target = cos * lifted[:-1]  # (F-1, J) previous output projected on the current axis
        best = theta[1:] + two_pi * np.round((target - theta[1:]) / two_pi)  # (F-1, J)
        # |a L - p|^2 = (L - a.p)^2 + const: compare the distances along the axis
        bad = np.abs(lifted[1:] - target) > np.abs(best - target) + 1e-9  # (F-1, J)
        if not bad.any():
            break
        cols = np.flatnonzero(bad.any(axis=0))  # joints still with a jump to fix
        f0 = np.argmax(bad[:, cols], axis=0) + 1  # (K,) first bad frame of each
        shift = sign[f0, cols] * (best[f0 - 1, cols] - lifted[f0, cols])  # (K,) in alpha
        later = np.arange(F)[:, None] >= f0[None, :]  # (F, K)
        lifted[:, cols] += np.where(later, sign[:, cols] * shift[None, :], 0.0)
    step = lifted - theta  # (F, J): 2 pi k, mostly exactly 0
    moved = np.abs(step) > 1e-12
    if np.any(moved):
        flat += np.where(moved[..., None], step[..., None] * axis, 0.0)  # (F, J, 3)
    return r


def continuous_rotvecs_from_rotmats(rotmats: ArrayLike) -> NDArray[np.float64]:
    """(F, J, 3) axis-angle of (F, J, 3, 3) rotations, continuous over frames, vectorised.

    Quaternions are made sign-continuous (q_f . q_f-1 >= 0, by a cumulative product of sign
    flips, frame 0 with w >= 0), then turned into axis-angle with angles in [0, 2 pi], which is
    continuous wherever the quaternion is, including through 180 degrees. Where a joint's
    angle crosses 2 pi (a joint turning over a full turn), :func:`continuous_rotvecs` picks the
    2 pi k equivalents.
    """
    m = np.asarray(rotmats, np.float64)
    F, J = m.shape[:2]
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat().reshape(F, J, 4)  # (F, J, 4) x y z w
    q[0] *= np.where(q[0, :, 3:] < 0, -1.0, 1.0)  # frame 0: angle <= pi
    if F > 1:
        flip = np.einsum("fjc,fjc->fj", q[1:], q[:-1]) < 0  # (F-1, J)
        q[1:] *= np.cumprod(np.where(flip, -1.0, 1.0), axis=0)[..., None]
    v, w = q[..., :3], q[..., 3]
    n = np.linalg.norm(v, axis=-1)  # (F, J) = |sin(angle / 2)|
    angle = 2.0 * np.arctan2(n, w)  # (F, J) in [0, 2 pi]
    ratio = np.where(
        n > 1e-9, angle / np.where(n > 1e-9, n, 1.0), 2.0 / np.where(np.abs(w) > 0.5, w, 1.0)
    )
    rotvecs = v * ratio[..., None]  # (F, J, 3)
    if F > 1 and np.any(np.linalg.norm(np.diff(rotvecs, axis=0), axis=-1) > 1.0):
        rotvecs = continuous_rotvecs(rotvecs)
    return rotvecs


def rotation_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """The smallest rotation taking direction ``a`` to direction ``b``.

    a, b : (..., 3) non-zero vectors (need not be unit). Returns (..., 3, 3).
    Antiparallel inputs get a 180 degree turn about an axis perpendicular to ``a``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    ua = a / np.linalg.norm(a, axis=-1, keepdims=True)
    ub = b / np.linalg.norm(b, axis=-1, keepdims=True)
    cross = np.cross(ua, ub)
    s = np.linalg.norm(cross, axis=-1, keepdims=True)
    c = np.sum(ua * ub, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    axis = np.where(s > 1e-12, cross / np.where(s > 1e-12, s, 1.0), 0.0)
    # antiparallel: pick any axis perpendicular to ua
    anti = (s[..., 0] <= 1e-12) & (c[..., 0] < 0)
    if np.any(anti):
        trial = np.where(np.abs(ua[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = np.cross(ua, trial)
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        axis = np.where(anti[..., None], perp, axis)
    return rotvecs_to_rotmats(axis * angle)
