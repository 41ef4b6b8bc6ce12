"""Optional compiled kernels for the SMPL forward pass (Numba; ``pip install 'smplmocap[fast]'``).

:mod:`smplmocap.body._parallel` imports this module lazily; the model uses it when Numba is installed. Without
Numba (or with ``SMPLMOCAP_BACKEND=numpy``, or :func:`smplmocap.smpl_model.set_backend`) the same
math runs as NumPy code (:mod:`smplmocap.body.lbs`), and the tests check the two against each other.
The kernels do the steps that NumPy can only do in many small calls or with large temporaries:

- :func:`frame_prep_rotvecs` / :func:`frame_prep_rotmats`: one frame's Rodrigues formula, the
  pose-blend feature and the kinematic chain, for any joint count and tree (SMPL's 24, SMPL+H's
  52, SMPL-X's 55) in one call instead of about 60 NumPy calls;
- :func:`skin_ell`: linear blend skinning from sparse weights, one pass over the vertices, with
  no ``(12, N)`` per-vertex transform array written and read back.

The big pose-blend product ``feat @ posedirs`` stays a BLAS call: it is bound by memory
bandwidth, and OpenBLAS already streams it on every core.

All kernels release the GIL (``nogil``) so that :meth:`SMPLModel.forward` can run one pipeline
per core. Compiled code is cached next to this file (Numba's ``cache=True``), so only the first
run on a machine pays the compile time (once per dtype).
"""

from __future__ import annotations

from math import cos, sin, sqrt

import numba
import numpy as np

__all__ = ["frame_prep_rotmats", "frame_prep_rotvecs", "skin_ell"]

_jit = numba.njit(nogil=True, boundscheck=False, fastmath={"contract"}, cache=True)


@numba.njit(nogil=True, boundscheck=False, fastmath={"contract"}, cache=True, inline="always")
def _chain_into(rot, rest_j, parents, trans, feat, d, joints):  # type: ignore[no-untyped-def]
    """Shared body of the frame_prep kernels.

    rot : (J, 3, 3) float64 rotations relative to the parent; rest_j : (J, 3) rest joints;
    parents : (J,) int64, -1 for the root, every parent before its children; trans : (3,) float64.
    Writes feat (9 (J - 1) + 1,) = [flatten(R_k - I) for k = 1..J-1, 1.0] (208 for SMPL);
    d (J, 12) = top three rows of G'_k - [I | 0] with trans added to the last column (row-major
    3 x 4); joints (J, 3) = G'_k [J_k; 1] + trans. G'_k = G'_parent S_k with
    S_k = [R_k | J_k - R_k J_k], in float64.
    """
    gp = np.empty((rot.shape[0], 3, 4))  # G'_k, top three rows
    for k in range(rot.shape[0]):
        if k > 0:
            o = 9 * (k - 1)
            for i in range(3):
                for j in range(3):
                    feat[o + 3 * i + j] = rot[k, i, j] - (1.0 if i == j else 0.0)
        jx = rest_j[k, 0]
        jy = rest_j[k, 1]
        jz = rest_j[k, 2]
        s03 = jx - (rot[k, 0, 0] * jx + rot[k, 0, 1] * jy + rot[k, 0, 2] * jz)  # J_k - R_k J_k
        s13 = jy - (rot[k, 1, 0] * jx + rot[k, 1, 1] * jy + rot[k, 1, 2] * jz)
        s23 = jz - (rot[k, 2, 0] * jx + rot[k, 2, 1] * jy + rot[k, 2, 2] * jz)
        p = parents[k]
        if p < 0:  # the root: G'_0 = S_0
            for i in range(3):
                for j in range(3):
                    gp[k, i, j] = rot[k, i, j]
            gp[k, 0, 3] = s03
            gp[k, 1, 3] = s13
            gp[k, 2, 3] = s23
        else:  # G'_k = G'_parent S_k
            for i in range(3):
                q0 = gp[p, i, 0]
                q1 = gp[p, i, 1]
                q2 = gp[p, i, 2]
                for j in range(3):
                    gp[k, i, j] = q0 * rot[k, 0, j] + q1 * rot[k, 1, j] + q2 * rot[k, 2, j]
                gp[k, i, 3] = q0 * s03 + q1 * s13 + q2 * s23 + gp[p, i, 3]
        for i in range(3):
            joints[k, i] = (
                gp[k, i, 0] * jx + gp[k, i, 1] * jy + gp[k, i, 2] * jz + gp[k, i, 3] + trans[i]
            )
            for j in range(3):
                d[k, 4 * i + j] = gp[k, i, j] - (1.0 if i == j else 0.0)
            d[k, 4 * i + 3] = gp[k, i, 3] + trans[i]
    feat[feat.shape[0] - 1] = 1.0


@_jit
def frame_prep_rotvecs(rotvecs, rest_j, parents, trans, feat, d, joints):  # type: ignore[no-untyped-def]
    """One frame from axis-angle: rotvecs (J, 3) float64, radians; see :func:`_chain_into`.

    Rodrigues' formula ``R = (1 - b t^2) I + a [w]_x + b w w^T`` with ``a = sin t / t`` and
    ``b = (1 - cos t) / t^2``, Taylor terms below t^2 = 1e-12 (as ``batch_rodrigues``).
    """
    k_count = rotvecs.shape[0]
    rot = np.empty((k_count, 3, 3))
    for k in range(k_count):
        x = rotvecs[k, 0]
        y = rotvecs[k, 1]
        z = rotvecs[k, 2]
        t2 = x * x + y * y + z * z
        if t2 < 1e-12:
            a = 1.0 - t2 / 6.0
            b = 0.5 - t2 / 24.0
        else:
            t = sqrt(t2)
            a = sin(t) / t
            b = (1.0 - cos(t)) / t2
        c = 1.0 - b * t2
        rot[k, 0, 0] = c + b * x * x
        rot[k, 0, 1] = b * x * y - a * z
        rot[k, 0, 2] = b * x * z + a * y
        rot[k, 1, 0] = b * x * y + a * z
        rot[k, 1, 1] = c + b * y * y
        rot[k, 1, 2] = b * y * z - a * x
        rot[k, 2, 0] = b * x * z - a * y
        rot[k, 2, 1] = b * y * z + a * x
        rot[k, 2, 2] = c + b * z * z
    _chain_into(rot, rest_j, parents, trans, feat, d, joints)


@_jit
def frame_prep_rotmats(rotmats, rest_j, parents, trans, feat, d, joints):  # type: ignore[no-untyped-def]
    """One frame from rotation matrices: rotmats (J, 3, 3) float64; see :func:`_chain_into`."""
    _chain_into(rotmats, rest_j, parents, trans, feat, d, joints)


@_jit
def skin_ell(d, idx, val, v_posed_t, out, zero):  # type: ignore[no-untyped-def]
    """Linear blend skinning, ``v' = v + sum_s w_s (G'_k(s) - [I | 0]) [v; 1]``, sparse weights.

    d : (F, J, 12) per-joint G'_k - [I | 0] (row-major 3 x 4, translation included);
    idx : (N, S) uint8 joint of each of a vertex's S weight slots; val : (N, S) the weights
    (0 in unused slots, which then add exactly 0); v_posed_t : (F, 3, N) or (1, 3, N) shared
    by all frames; out : (F, N, 3) written; zero : 0 in the accumulation dtype.
    The same sum as the dense ``weights @ G'`` over the joints whose weight is not zero.
    """
    n_frames = d.shape[0]
    n = idx.shape[0]
    slots = idx.shape[1]
    shared = v_posed_t.shape[0] == 1
    for f in range(n_frames):
        df = d[f]
        vf = v_posed_t[0] if shared else v_posed_t[f]
        of = out[f]
        for i in range(n):
            t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = t8 = t9 = t10 = t11 = zero
            for s in range(slots):
                k = idx[i, s]
                w = val[i, s]
                t0 += w * df[k, 0]
                t1 += w * df[k, 1]
                t2 += w * df[k, 2]
                t3 += w * df[k, 3]
                t4 += w * df[k, 4]
                t5 += w * df[k, 5]
                t6 += w * df[k, 6]
                t7 += w * df[k, 7]
                t8 += w * df[k, 8]
                t9 += w * df[k, 9]
                t10 += w * df[k, 10]
                t11 += w * df[k, 11]
            x = vf[0, i]
            y = vf[1, i]
            z = vf[2, i]
            of[i, 0] = x + (t0 * x + t1 * y + t2 * z + t3)
            of[i, 1] = y + (t4 * x + t5 * y + t6 * z + t7)
            of[i, 2] = z + (t8 * x + t9 * y + t10 * z + t11)
