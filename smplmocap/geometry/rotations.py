"""Rotation conventions and batched conversions, shared by every module.

Conventions:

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

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "JOINT_BAND",
    "ROOT_BAND",
    "angles_deg",
    "continuous_quats",
    "continuous_rotvecs",
    "continuous_rotvecs_from_rotmats",
    "euler_to_rotmats",
    "flip_steps",
    "rotation_between",
    "rotmats_to_rotvecs",
    "rotvecs_to_rotmats",
    "unit_vectors",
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


#: how far past pi (radians) a non-root joint's axis-angle may go before it returns to the
#: principal branch: a joint hovering at 180 degrees stays continuous, none is parked near 2 pi
JOINT_BAND: float = 0.3
#: the same for a free root (a body spinning), which turns through 180 degrees for real: it
#: jumps back a quarter turn past the crossing, so that |v| <= 3 pi / 2, far from the 2 pi
#: sphere where the vector is ill-conditioned (every point of it is the identity)
ROOT_BAND: float = 0.5 * np.pi
#: a step of the vector larger than this (radians) is a flip unless the rotation itself moved
#: at least half as far: twice the geodesic step allows for the stretch of the map near pi
FLIP_STEP: float = 1.0

_TWO_PI = 2.0 * np.pi


def _principal_and_steps(quats: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(F, J, 4) unit quaternions (x y z w) -> principal rotvecs (F, J, 3) with |v| <= pi and
    the geodesic angle (F-1, J) radians between neighbouring frames."""
    F, J = quats.shape[:2]
    p = Rotation.from_quat(quats.reshape(-1, 4)).as_rotvec().reshape(F, J, 3)
    dots = np.abs(np.einsum("fjc,fjc->fj", quats[1:], quats[:-1]))
    steps = 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))  # (F-1, J)
    return p, steps


def _dist(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.linalg.norm(a - b, axis=-1)


def _branch_states(
    p: NDArray[np.float64], steps: NDArray[np.float64], band: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """(F, J) True where a joint uses the branch past pi, ``p - 2 pi p/|p|``, instead of the
    principal ``p``: a two-state machine whose transitions depend only on neighbouring frames.

    principal -> past pi at frame f: the principal vector would jump (more than ``FLIP_STEP``
    and twice the rotation's own step) and the other one would not, and it lies within
    ``band`` of pi. past pi -> principal: as soon as the principal is no jump (the rotation
    crossed back, or itself jumped), or the other one is no longer continuous or within the band.
    """
    F, J = p.shape[:2]
    th = np.linalg.norm(p, axis=-1)  # (F, J) in [0, pi]
    unit = p / np.where(th > 1e-12, th, 1.0)[..., None]
    alt = p - _TWO_PI * unit  # (F, J, 3) |alt| = 2 pi - th
    allowed = _TWO_PI - th <= np.pi + band[None, :]  # (F, J)
    thr = np.maximum(FLIP_STEP, 2.0 * steps)  # (F-1, J)
    pp, ap = _dist(p[1:], p[:-1]), _dist(alt[1:], p[:-1])  # from the principal
    pa, aa = _dist(p[1:], alt[:-1]), _dist(alt[1:], alt[:-1])  # from the other branch
    leave = allowed[1:] & (pp > thr) & (ap <= thr) & (ap < pp)  # (F-1, J)
    back = ~allowed[1:] | (pa <= thr) | (aa > thr) | (pa <= aa)  # (F-1, J)
    state = np.zeros((F, J), dtype=bool)
    for j in np.flatnonzero(leave.any(axis=0)):
        ups, downs = np.flatnonzero(leave[:, j]) + 1, np.flatnonzero(back[:, j]) + 1
        f = 0
        while True:  # one pass per branch change: few, where the joint crosses pi
            i = np.searchsorted(ups, f, side="right")
            if i == len(ups):
                break
            start = ups[i]
            k = np.searchsorted(downs, start, side="right")
            end = downs[k] if k < len(downs) else F
            state[start:end, j] = True
            if end >= F:
                break
            f = end
    return state


def _quats(rots: Rotation, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """(F, J, 4) quaternions (x y z w) of ``rots`` laid out (F, J)."""
    return rots.as_quat().reshape(shape + (4,))


def _branches(quats: NDArray[np.float64], roots: Sequence[int]) -> NDArray[np.float64]:
    F, J = quats.shape[:2]
    band = np.full(J, JOINT_BAND)
    band[[r for r in roots if -J <= r < J]] = ROOT_BAND
    p, steps = _principal_and_steps(quats)
    if F < 2:
        return p
    state = _branch_states(p, steps, band)
    th = np.linalg.norm(p, axis=-1, keepdims=True)
    alt = p - _TWO_PI * p / np.where(th > 1e-12, th, 1.0)
    return np.where(state[..., None], alt, p)


def continuous_rotvecs(rotvecs: ArrayLike, *, roots: Sequence[int] = (0,)) -> NDArray[np.float64]:
    """Axis-angle sequences (frames on axis 0) that can be interpolated: same rotations, no flips.

    A rotation has many axis-angle vectors: ``w`` with angle ``t`` equals ``w/|w| (t + 2 pi k)``
    for every integer k. Each joint gets, frame by frame:

    - the principal vector (``|v| <= pi``), except that where the rotation passes through
      180 degrees (the principal vector would flip to the far side of the pi sphere while the
      rotation moves little), it goes on along the branch past pi, ``v - 2 pi v/|v|``;
    - it returns to the principal branch as soon as that is no jump (the rotation crosses back,
      or the rotation itself jumps, as in a capture glitch), or when it would go more than a
      band past pi: :data:`JOINT_BAND` (0.3 rad) for joints, :data:`ROOT_BAND` (pi / 2) for the
      ``roots``. So non-root norms stay <= pi + 0.3 and no vector is parked near 2 pi, where
      tiny changes of the rotation move the vector by radians.
    - A joint jumps (by 2 pi along its axis) only where it leaves the band: a root spinning
      steadily jumps once per full turn, a quarter turn past each 180 degree crossing, and
      between two jumps a root turns through at least 180 degrees. No branch can avoid this:
      a full turn about a wobbling axis has no continuous axis-angle. Use
      :func:`continuous_quats` for a root orientation without jumps.
    - Where the rotation itself jumps (more than half the vector's step: capture glitches), the
      principal vector is kept.

    rotvecs : (F, ..., 3) radians. roots : indices, on the joint axes flattened, of free roots
    (default joint 0, the SMPL root). Returns the same shape, float64.
    """
    r = np.asarray(rotvecs, dtype=np.float64)
    if r.shape[0] == 0:
        return r.copy()
    flat = r.reshape(r.shape[0], -1, 3)
    quats = _quats(Rotation.from_rotvec(flat.reshape(-1, 3)), flat.shape[:2])
    return _branches(quats, roots).reshape(r.shape)


def continuous_rotvecs_from_rotmats(
    rotmats: ArrayLike, *, roots: Sequence[int] = (0,)
) -> NDArray[np.float64]:
    """(F, J, 3) axis-angle of (F, J, 3, 3) rotations, as :func:`continuous_rotvecs` chooses it."""
    m = np.asarray(rotmats, np.float64)
    F, J = m.shape[:2]
    if F == 0:
        return np.zeros((0, J, 3))
    quats = _quats(Rotation.from_matrix(m.reshape(-1, 3, 3)), (F, J))
    return _branches(quats, roots)


def continuous_quats(rotvecs: ArrayLike) -> NDArray[np.float64]:
    """(F, ..., 4) unit quaternions ``(w, x, y, z)`` of (F, ..., 3) axis-angle, sign-continuous
    over frames: frame 0 has ``w >= 0`` and each frame the sign nearer the previous one
    (``q_f . q_f-1 >= 0``). Unlike axis-angle this stays continuous through full turns, so it
    suits learning code (the npz key ``root_orient_quat``)."""
    r = np.asarray(rotvecs, dtype=np.float64)
    q = Rotation.from_rotvec(r.reshape(-1, 3)).as_quat().reshape(r.shape[:-1] + (4,))
    q = q[..., [3, 0, 1, 2]]  # (w, x, y, z)
    if q.shape[0] == 0:
        return q
    q[0] *= np.where(q[0, ..., :1] < 0, -1.0, 1.0)
    if q.shape[0] > 1:
        flip = np.sum(q[1:] * q[:-1], axis=-1) < 0  # (F-1, ...)
        q[1:] *= np.cumprod(np.where(flip, -1.0, 1.0), axis=0)[..., None]
    return q


#: a flip, as users of the vectors see it: a step of more than FLIP_STEP radians while the
#: rotation itself turns less than this (radians, 30 degrees)
FLIP_TURN: float = np.radians(30.0)


def flip_steps(rotvecs: ArrayLike) -> NDArray[np.bool_]:
    """(F-1, ...) True where the axis-angle (F, ..., 3) moves more than :data:`FLIP_STEP`
    (1 rad) between neighbouring frames while the rotation turns less than :data:`FLIP_TURN`
    (30 degrees): what interpolating, filtering or learning on the vectors gets wrong."""
    r = np.asarray(rotvecs, dtype=np.float64)
    if r.shape[0] < 2:
        return np.zeros((0,) + r.shape[1:-1], dtype=bool)
    q = Rotation.from_rotvec(r.reshape(-1, 3)).as_quat().reshape(r.shape[:-1] + (4,))
    turn = 2.0 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=-1)), 0.0, 1.0))
    return (np.linalg.norm(np.diff(r, axis=0), axis=-1) > FLIP_STEP) & (turn < FLIP_TURN)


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


def unit_vectors(v: ArrayLike) -> NDArray[np.float64]:
    """(..., 3) ``v`` made unit length (vectors shorter than 1e-12 are left as they are)."""
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def angles_deg(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Angle in degrees between (..., 3) vectors, robust near 0 and 180."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(np.asarray(a) * np.asarray(b), axis=-1)
    return np.degrees(np.arctan2(cross, dot))

