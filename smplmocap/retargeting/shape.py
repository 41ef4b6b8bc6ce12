"""The shape fit: betas whose rest-joint segment lengths match a capture's.

- :func:`fit_betas`      regularised, bounded least squares on the segment lengths (Gauss-Newton)
- :func:`bounded_ridge`  the exact bounded ridge solution for a wide system (SMPL-X's 300 betas)
- :func:`smpl_joints`    (F, J, 3) posed joints of any family's body without skinning a vertex

Rest joints are linear in betas (``J(beta) = J_0 + joint_shapedirs . beta``), so the lengths,
linearised about the current estimate, give a small regularised least-squares problem with
bounds ``|beta| <= BETA_LIMIT`` (a few Gauss-Newton steps, exact for that objective).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import lsq_linear  # type: ignore[import-untyped]

from ..capture.joint_map import BETA_LIMIT, capture_points
from ..capture.mocap import offsets_from_positions
from ..geometry.kinematics import chain_positions, compose_chain
from ..geometry.rotations import rotvecs_to_rotmats
from ..geometry.rotations import unit_vectors as _unit

__all__ = ["BETA_LIMIT", "bounded_ridge", "fit_betas", "segment_targets", "smpl_joints"]


def smpl_joints(
    model, pose: ArrayLike, betas: ArrayLike | None = None, trans: ArrayLike | None = None
) -> NDArray[np.float64]:
    """(F, J, 3) posed joint positions (metres) of any family's body, without skinning any vertex.

    Same joints as ``model.forward(pose, betas, trans).joints`` (the kinematic chain of the rest
    joints ``model.rest_joints(betas)``), but cheap enough for long trials.
    pose : (F, J, 3) rotvecs or (F, 3J); trans : (F, 3) or None.
    """
    pose = np.asarray(pose, np.float64)
    pose = pose.reshape(pose.shape[0], -1, 3)
    parents = np.asarray(model.parents)
    J = np.asarray(model.rest_joints(None if betas is None else np.asarray(betas)), np.float64)
    glob = compose_chain(rotvecs_to_rotmats(pose), parents)  # (F, 24, 3, 3)
    pos = chain_positions(glob, offsets_from_positions(J, parents), parents)  # (F, 24, 3)
    if trans is not None:
        pos = pos + np.asarray(trans, np.float64)[:, None, :]
    return pos


def fit_betas(
    rest_joints0: NDArray[np.float64],
    joint_shapedirs: NDArray[np.float64],
    segments: Sequence[tuple[int, int]],
    targets: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    reg: float = 1e-5,
    limit: float = BETA_LIMIT,
    iterations: int = 4,
) -> NDArray[np.float64]:
    """Betas whose rest-joint segment lengths match ``targets`` (regularised, bounded least squares).

    rest_joints0 : (J, 3) joints at beta = 0; joint_shapedirs : (J, 3, B) (J is linear in beta);
    segments : (i, j) joint index pairs; targets : (S,) metres; weights : (S,) or None.
    Minimises sum_s w_s (|J_i(b) - J_j(b)| - L_s)^2 + reg |b|^2 subject to |b_m| <= limit, by
    Gauss-Newton on the lengths (each step a ridge least squares; if a bound is hit, the exact
    bounded solution by scipy lsq_linear, method "bvls"; with more betas than segments, as
    SMPL-X's 300, both in the segments' space: :func:`bounded_ridge`).
    Returns (B,) float64.
    """
    J0 = np.asarray(rest_joints0, np.float64)
    S = np.asarray(joint_shapedirs, np.float64)
    B = S.shape[-1]
    seg = np.asarray(segments, dtype=np.int64).reshape(-1, 2)
    L = np.asarray(targets, np.float64)
    w = np.sqrt(np.ones(len(L)) if weights is None else np.asarray(weights, np.float64))
    dJ0 = J0[seg[:, 0]] - J0[seg[:, 1]]  # (S, 3)
    dS = S[seg[:, 0]] - S[seg[:, 1]]  # (S, 3, B)
    beta = np.zeros(B)
    sreg = np.sqrt(reg) * np.eye(B)
    for _ in range(iterations):
        d = dJ0 + dS @ beta  # (S, 3) current segment vectors
        u = _unit(d)  # (S, 3)
        # |d(b)| ~ u . (dJ0 + dS b): linear in b
        A = np.einsum("si,sib->sb", u, dS) * w[:, None]  # (S, B)
        y = (L - np.einsum("si,si->s", u, dJ0)) * w  # (S,)
        if B > len(L):  # wide (SMPL-X's 300 betas): solved in the segments' space
            x = bounded_ridge(A, y, reg, limit, x0=beta)  # from the last step's bounds
        else:
            M, rhs = np.vstack([A, sreg]), np.concatenate([y, np.zeros(B)])
            x = np.linalg.lstsq(M, rhs, rcond=None)[0]  # unconstrained ridge solution
            if np.abs(x).max() > limit:  # bounds active: exact bounded least squares
                x = lsq_linear(M, rhs, bounds=(-limit, limit), method="bvls").x
        step = x - beta
        beta = x
        if np.max(np.abs(step)) < 1e-6:
            break
    return beta


def _ridge(A: NDArray[np.float64], y: NDArray[np.float64], reg: float) -> NDArray[np.float64]:
    """argmin |A x - y|^2 + reg |x|^2 for a wide A (S, B), S <= B: ``A^T (A A^T + reg I)^-1 y``."""
    return A.T @ np.linalg.solve(A @ A.T + reg * np.eye(A.shape[0]), y)


def bounded_ridge(
    A: ArrayLike,
    y: ArrayLike,
    reg: float,
    limit: float,
    *,
    x0: ArrayLike | None = None,
    max_steps: int | None = None,
) -> NDArray[np.float64]:
    """argmin |A x - y|^2 + reg |x|^2 subject to |x_m| <= limit, exactly, for a wide A (S, B).

    An active-set method (the bounded variant of Lawson and Hanson's, as BVLS): from x = 0
    (or ``x0``, clipped, its entries at a bound fixed there: a warm start), solve for the free
    variables with the bound ones fixed, step towards that solution as far as the bounds allow
    and fix the variable that reaches one; when the free solution is feasible, free the bound
    variable whose gradient points most inwards, until none does (the KKT conditions). Each solve works in the S-dimensional space of the rows
    (:func:`_ridge`), so 300 betas and 20 segments cost 20 x 20 systems, not 320 x 300 ones.
    Falls back to scipy's ``lsq_linear(method="bvls")`` after ``max_steps`` (default 4 B)
    steps. Returns (B,) float64.
    """
    A = np.asarray(A, np.float64)
    y = np.asarray(y, np.float64)
    B = A.shape[1]
    x = np.zeros(B) if x0 is None else np.clip(np.asarray(x0, np.float64), -limit, limit)
    free = np.abs(x) < limit
    tol = 1e-12 * max(1.0, float(np.abs(A).max()) ** 2 * limit)
    for _ in range(max_steps or 4 * B):
        z = x.copy()
        if free.any():
            z[free] = _ridge(A[:, free], y - A[:, ~free] @ x[~free], reg)
        over = free & (np.abs(z) > limit)
        if over.any():  # step towards z as far as the bounds allow, fix who gets there first
            idx = np.flatnonzero(over)
            bound = np.sign(z[idx]) * limit
            t = (bound - x[idx]) / (z[idx] - x[idx])
            k = int(np.argmin(t))
            x[free] += t[k] * (z[free] - x[free])
            x[idx[k]] = bound[k]
            free[idx[k]] = False
            continue
        x = z
        grad = A.T @ (A @ x - y) + reg * x  # half the gradient
        push = np.where(free, 0.0, grad * np.sign(x))  # > 0: moving inwards lowers the cost
        k = int(np.argmax(push))
        if push[k] <= tol:
            return x
        free[k] = True
    M = np.vstack([A, np.sqrt(reg) * np.eye(B)])
    return lsq_linear(M, np.concatenate([y, np.zeros(B)]), bounds=(-limit, limit), method="bvls").x


def segment_targets(im: Any) -> tuple[list[tuple[int, int]], NDArray[np.float64]]:
    """Segments the shape fit matches for an imitator ``im``: SMPL joint pairs and the
    capture's rest lengths (metres).

    Each mapped SMPL joint with a mapped parent gives the rest distance between the two
    capture points (CMU_JOINT_POSITIONS), except segments touching the pelvis, the collars or
    the hands (the ASF root sits behind the hips, the clavicles start at the midline, CMU
    hands are short marker segments); the hip width and the shoulder width are added.
    """
    names = im.joint_names
    pairs: list[tuple[int, int]] = []
    for k in im.bone_of:
        p = int(im.parents[k])
        if p < 0 or p not in im.bone_of:
            continue
        if {names[p], names[k]} & {
            "pelvis",
            "left_collar",
            "right_collar",
            "left_hand",
            "right_hand",
        }:
            continue
        pairs.append((k, p))
    for a, c in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")):
        if (
            a in names
            and c in names
            and names.index(a) in im.bone_of
            and names.index(c) in im.bone_of
        ):
            pairs.append((names.index(a), names.index(c)))
    P = capture_points(im.point_of, im.rig.parents, im._rest_ends, len(im.joint_names))  # (24, 3)
    L = np.array([np.linalg.norm(P[i] - P[j]) for i, j in pairs])
    keep = L > 1e-6
    return [pr for pr, k in zip(pairs, keep) if k], L[keep]
