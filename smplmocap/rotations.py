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
    "euler_to_rotmats",
    "rotvecs_to_rotmats",
    "rotmats_to_rotvecs",
    "continuous_rotvecs",
    "rotation_between",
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
    """Make axis-angle sequences continuous over frames (axis 0).

    A rotation has many axis-angle vectors: ``w`` with angle ``t`` equals ``w/|w| * (t + 2 pi k)``
    and ``-w/|w| * (2 pi - t)``. Frame by frame this picks, for every joint, the equivalent vector
    closest to the previous frame's, so that learning code and interpolation see no 2 pi flips.

    rotvecs : (F, ..., 3) radians. Returns the same shape, float64.
    """
    r = np.array(rotvecs, dtype=np.float64, copy=True)
    if r.shape[0] < 2:
        return r
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    axis = r / safe
    # Work per frame (a loop over frames is unavoidable: each choice depends on the previous one),
    # but vectorised over joints, with a fast path for the common case of no wrap at all.
    ks = np.arange(-2, 3, dtype=np.float64)  # candidate 2 pi multiples
    out = r
    for f in range(1, r.shape[0]):
        prev = out[f - 1]
        cur = out[f]
        if np.all(np.sum((cur - prev) ** 2, axis=-1) < 1.0):  # no joint moved by > 1 rad
            continue
        ax = axis[f]
        th = angle[f]
        cands = ax[..., None, :] * (th[..., None, :] + 2.0 * np.pi * ks[:, None])  # (..., 5, 3)
        d = np.sum((cands - prev[..., None, :]) ** 2, axis=-1)  # (..., 5)
        best = np.argmin(d, axis=-1)
        out[f] = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    return out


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
