"""Generator of smplmocap's bundled stand-in body: a humanoid in the SMPL file layout (not SMPL).

The real SMPL files are licensed and cannot ship, so the package bundles a body model of its own,
made here from scratch and loaded through the same code path as the official files:

- SMPL's 24-joint tree, joints placed close to SMPL's neutral rest pose (Y-up, metres, T-pose,
  facing +Z, the body's left side at +X, pelvis near the origin);
- a closed, smooth surface: the zero level set of a smooth union of rounded cones and ellipsoids
  (torso, limbs, mitten hands, feet, head with a nose), polygonised by naive surface nets written
  here with NumPy, projected back onto the level set and relaxed;
- skin weights from partition planes at each joint with smooth falloff (at most 4 per vertex);
- a joint regressor: for each joint, weights on a ring of vertices around it, solved so that the
  regressed joint equals the designed joint exactly; shape changes therefore move the joints;
- 10 shape directions meant for bone-length fitting: 0 height (uniform scale), 1 girth,
  2 leg length, 3 arm length, 4 torso length, 5 shoulder width, 6 hip width, 7 neck length,
  8 head size, 9 foot length (one unit is roughly one standard deviation; they are not PCA
  components and not orthogonal);
- zero pose blend shapes.

Regenerate the bundled file with ``python -m smplmocap.body.standin`` (add ``--out PATH`` to write
elsewhere). Everything that shows this body should call it "stand-in body (not SMPL)".
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._io import atomic_open
from ..samples import standin_body_path
from .families import NUM_JOINTS, SMPL_JOINT_NAMES, SMPL_PARENTS

log = logging.getLogger(__name__)

STANDIN_NAME = "stand-in body (not SMPL)"

# Left-side joints (x > 0) and midline joints, metres; close to SMPL's neutral rest joints.
_HALF = {
    "pelvis": (0.0, -0.223, 0.028),
    "left_hip": (0.069, -0.314, 0.023),
    "spine1": (0.0, -0.114, 0.002),
    "left_knee": (0.104, -0.693, 0.016),
    "spine2": (0.0, 0.021, 0.003),
    "left_ankle": (0.090, -1.091, -0.028),
    "spine3": (0.0, 0.074, 0.028),
    "left_foot": (0.120, -1.144, 0.094),
    "neck": (0.0, 0.288, -0.015),
    "left_collar": (0.080, 0.196, -0.009),
    "head": (0.0, 0.353, 0.037),
    "left_shoulder": (0.174, 0.226, -0.019),
    "left_elbow": (0.430, 0.212, -0.042),
    "left_wrist": (0.683, 0.221, -0.046),
    "left_hand": (0.767, 0.214, -0.058),
}


def standin_joints() -> NDArray[np.float64]:
    """(24, 3) designed rest joints of the stand-in body, metres, SMPL order."""
    out = np.zeros((NUM_JOINTS, 3))
    for i, name in enumerate(SMPL_JOINT_NAMES):
        if name.startswith("right_"):
            x, y, z = _HALF["left_" + name[6:]]
            out[i] = (-x, y, z)
        else:
            out[i] = _HALF[name]
    return out


# --------------------------------------------------------------------------------------------
# The implicit body: smooth union of primitives
# --------------------------------------------------------------------------------------------


def _round_cone(p: NDArray, a, b, ra: float, rb: float, scale=(1.0, 1.0, 1.0)) -> NDArray:
    """Approximate distance to a capsule from a (radius ra) to b (radius rb); p (..., 3)."""
    s = np.asarray(scale, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    q = (p - a) / s  # (..., 3) in the scaled frame
    ab = (b - a) / s
    t = np.clip(q @ ab / (ab @ ab), 0.0, 1.0)  # (...,)
    d = np.linalg.norm(q - t[..., None] * ab, axis=-1)
    return (d - (ra + t * (rb - ra))) * s.min()


def _ellipsoid(p: NDArray, c, r) -> NDArray:
    """Approximate signed distance to an axis-aligned ellipsoid (centre c, radii r)."""
    r = np.asarray(r, dtype=np.float64)
    q = p - np.asarray(c, dtype=np.float64)
    k0 = np.linalg.norm(q / r, axis=-1)
    k1 = np.linalg.norm(q / (r * r), axis=-1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def _smin(a: NDArray, b: NDArray, k: float) -> NDArray:
    """Polynomial smooth minimum (blend radius k)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _mirror(v, side: float):
    return (side * v[0], v[1], v[2])


def _leg(p: NDArray, side: float) -> NDArray:
    m = lambda v: _mirror(v, side)
    thigh = _round_cone(p, m((0.078, -0.29, 0.018)), m((0.104, -0.693, 0.020)), 0.088, 0.056)
    shin = _round_cone(p, m((0.104, -0.693, 0.016)), m((0.092, -1.075, -0.030)), 0.054, 0.038)
    calf = _ellipsoid(p, m((0.102, -0.84, -0.028)), (0.050, 0.12, 0.052))
    foot = _round_cone(p, m((0.091, -1.128, -0.060)), m((0.118, -1.133, 0.100)), 0.040, 0.040,
                       scale=(1.2, 0.85, 1.0))  # fmt: skip
    toes = _round_cone(p, m((0.118, -1.135, 0.100)), m((0.126, -1.140, 0.152)), 0.036, 0.026,
                       scale=(1.3, 0.75, 1.0))  # fmt: skip
    ankle = _ellipsoid(p, m((0.091, -1.085, -0.028)), (0.040, 0.045, 0.045))
    lower = _smin(_smin(shin, calf, 0.04), ankle, 0.03)
    f = _smin(foot, toes, 0.02)
    return _smin(_smin(thigh, lower, 0.03), _smin(f, lower, 0.025), 0.02)


def _arm(p: NDArray, side: float) -> NDArray:
    m = lambda v: _mirror(v, side)
    delt = _ellipsoid(p, m((0.170, 0.222, -0.020)), (0.075, 0.062, 0.062))
    upper = _round_cone(p, m((0.17, 0.222, -0.020)), m((0.430, 0.212, -0.042)), 0.054, 0.040)
    fore = _round_cone(p, m((0.430, 0.212, -0.042)), m((0.683, 0.219, -0.046)), 0.040, 0.030)
    hand = _ellipsoid(p, m((0.770, 0.213, -0.050)), (0.092, 0.024, 0.050))
    wrist = _ellipsoid(p, m((0.690, 0.217, -0.047)), (0.030, 0.024, 0.036))
    thumb = _round_cone(p, m((0.700, 0.206, -0.015)), m((0.760, 0.198, 0.030)), 0.019, 0.016)
    h = _smin(_smin(hand, wrist, 0.02), thumb, 0.025)
    a = _smin(_smin(delt, upper, 0.04), fore, 0.02)
    return _smin(a, h, 0.015)


def _torso(p: NDArray) -> NDArray:
    pelvis = _ellipsoid(p, (0.0, -0.275, 0.005), (0.165, 0.105, 0.115))
    butt = np.minimum(_ellipsoid(p, (0.072, -0.30, -0.045), (0.085, 0.095, 0.080)),
                      _ellipsoid(p, (-0.072, -0.30, -0.045), (0.085, 0.095, 0.080)))  # fmt: skip
    waist = _ellipsoid(p, (0.0, -0.120, 0.012), (0.140, 0.120, 0.100))
    belly = _ellipsoid(p, (0.0, 0.010, 0.020), (0.148, 0.130, 0.105))
    chest = _ellipsoid(p, (0.0, 0.135, 0.010), (0.160, 0.115, 0.110))
    yoke = _round_cone(p, (-0.16, 0.215, -0.020), (0.16, 0.215, -0.020), 0.058, 0.058)
    neck = _round_cone(p, (0.0, 0.225, -0.018), (0.0, 0.375, 0.005), 0.056, 0.050)
    t = _smin(_smin(_smin(pelvis, butt, 0.03), waist, 0.06), belly, 0.06)
    t = _smin(_smin(t, chest, 0.05), yoke, 0.05)
    return _smin(t, neck, 0.03)


def _head(p: NDArray) -> NDArray:
    skull = _ellipsoid(p, (0.0, 0.440, 0.012), (0.080, 0.105, 0.097))
    jaw = _ellipsoid(p, (0.0, 0.385, 0.040), (0.062, 0.048, 0.068))
    nose = _round_cone(p, (0.0, 0.445, 0.095), (0.0, 0.420, 0.112), 0.010, 0.012)
    ears = np.minimum(_ellipsoid(p, (0.080, 0.435, 0.005), (0.012, 0.030, 0.020)),
                      _ellipsoid(p, (-0.080, 0.435, 0.005), (0.012, 0.030, 0.020)))  # fmt: skip
    return _smin(_smin(_smin(skull, jaw, 0.04), nose, 0.012), ears, 0.01)


def body_sdf(p: NDArray) -> NDArray:
    """Approximate signed distance (metres, negative inside) of the stand-in body at p (..., 3)."""
    p = np.asarray(p, dtype=np.float64)
    body = _smin(_torso(p), _head(p), 0.03)
    legs = np.minimum(_leg(p, 1.0), _leg(p, -1.0))  # hard min: thighs do not web together
    arms = np.minimum(_arm(p, 1.0), _arm(p, -1.0))
    body = _smin(body, legs, 0.035)
    return _smin(body, arms, 0.03)


# --------------------------------------------------------------------------------------------
# Naive surface nets
# --------------------------------------------------------------------------------------------


def surface_nets(sdf, lo, hi, h: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Polygonise the zero level set of ``sdf`` on a grid of spacing h over the box [lo, hi].

    One vertex per grid cell that the surface crosses (the mean of its edge crossings), one quad
    per crossed grid edge joining the four cells around it, split into two triangles along the
    shorter diagonal; faces are counter-clockwise seen from outside (sdf > 0). The box must
    enclose the surface so that the mesh is closed.
    Returns vertices (V, 3) and faces (M, 3).
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    shape = tuple(int(np.ceil((hi[i] - lo[i]) / h)) + 1 for i in range(3))
    axes = [lo[i] + h * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)  # (nx, ny, nz, 3)
    s = sdf(grid.reshape(-1, 3)).reshape(shape)  # (nx, ny, nz)
    inside = s < 0
    if inside[0].any() or inside[-1].any() or inside[:, 0].any() or inside[:, -1].any() \
            or inside[:, :, 0].any() or inside[:, :, -1].any():  # fmt: skip
        raise ValueError("the surface touches the grid boundary; enlarge the box")
    cshape = tuple(n - 1 for n in shape)
    ncell = int(np.prod(cshape))
    acc = np.zeros((ncell, 3))
    cnt = np.zeros(ncell)
    quads = []
    flips = []
    for ax in range(3):
        sl0 = [slice(None)] * 3
        sl1 = [slice(None)] * 3
        sl0[ax] = slice(0, shape[ax] - 1)
        sl1[ax] = slice(1, shape[ax])
        s0, s1 = s[tuple(sl0)], s[tuple(sl1)]
        cross = inside[tuple(sl0)] != inside[tuple(sl1)]
        idx = np.argwhere(cross)  # (E, 3) lower end of each crossed edge
        t = s0[cross] / (s0[cross] - s1[cross])  # (E,)
        pos = lo + idx * h  # (E, 3)
        pos[:, ax] += t * h
        o1, o2 = [a for a in range(3) if a != ax]
        # the 4 cells around the edge, in counter-clockwise order about +ax
        cells = []
        for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
            c = idx.copy()
            c[:, o1] -= 1 - d1
            c[:, o2] -= 1 - d2
            cells.append(c)
        for c in cells:
            ok = np.all((c >= 0) & (c < np.array(cshape)), axis=1)
            flat = np.ravel_multi_index(tuple(c[ok].T), cshape)
            acc += np.stack([np.bincount(flat, pos[ok, i], ncell) for i in range(3)], axis=1)
            cnt += np.bincount(flat, None, ncell)
        cflat = np.stack([np.ravel_multi_index(tuple(c.T), cshape) for c in cells], axis=1)  # (E, 4)
        # (o1, o2, ax) is a right-handed cyclic order when ax=0: (1,2); ax=1: (0,2) is left-handed
        right_handed = (o1, o2) in ((1, 2), (2, 0), (0, 1))
        outward_plus = inside[tuple(sl0)][cross]  # inside at lower end: normal along +ax
        flip = outward_plus != right_handed
        quads.append(cflat)
        flips.append(flip)
    quads_a = np.concatenate(quads)
    flip_a = np.concatenate(flips)
    quads_a[flip_a] = quads_a[flip_a][:, ::-1]
    used = np.flatnonzero(cnt > 0)
    remap = -np.ones(ncell, dtype=np.int64)
    remap[used] = np.arange(used.size)
    verts = acc[used] / cnt[used, None]
    q = remap[quads_a]  # (Q, 4)
    if np.any(q < 0):
        raise RuntimeError("surface nets: a quad refers to an empty cell")
    d02 = np.linalg.norm(verts[q[:, 0]] - verts[q[:, 2]], axis=1)
    d13 = np.linalg.norm(verts[q[:, 1]] - verts[q[:, 3]], axis=1)
    a = d02 <= d13
    tri = np.concatenate([
        np.where(a[:, None], q[:, [0, 1, 2]], q[:, [0, 1, 3]]),
        np.where(a[:, None], q[:, [0, 2, 3]], q[:, [1, 2, 3]]),
    ])  # fmt: skip
    return verts, tri


def _project(sdf, v: NDArray, iters: int = 6, eps: float = 1e-4) -> NDArray:
    """Move points onto the zero level set along the numerical gradient."""
    for _ in range(iters):
        d = sdf(v)
        g = np.stack([(sdf(v + eps * e) - sdf(v - eps * e)) / (2 * eps) for e in np.eye(3)], axis=1)
        v = v - (d / np.maximum(np.einsum("ij,ij->i", g, g), 1e-12))[:, None] * g
    return v


def _adjacency(faces: NDArray, n: int) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """The mesh's vertex adjacency (n, n) (1.0 where an edge joins two vertices) and each
    vertex's degree (n,), from its triangles ``faces`` (M, 3)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.float64)
    return adj, np.asarray(adj.sum(axis=1)).ravel()


def _relax(sdf, v: NDArray, faces: NDArray, iters: int = 4, lam: float = 0.5) -> NDArray:
    """Tangential Laplacian smoothing, reprojected onto the surface after each step."""
    adj, deg = _adjacency(faces, v.shape[0])
    for _ in range(iters):
        avg = (adj @ v) / deg[:, None]
        v = _project(sdf, v + lam * (avg - v), iters=3)
    return v


# --------------------------------------------------------------------------------------------
# Rig: weights, joint regressor, shape directions
# --------------------------------------------------------------------------------------------


def _ss(x: NDArray, e0: float, e1: float) -> NDArray:
    """Smoothstep from 0 at e0 to 1 at e1."""
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _chain(ts: list[NDArray]) -> list[NDArray]:
    """Split weight 1 along a chain: boundary fractions t_1..t_m -> m+1 segment weights."""
    out = []
    carry = np.ones_like(ts[0])
    for t in ts:
        out.append(carry * (1.0 - t))
        carry = carry * t
    out.append(carry)
    return out


def skin_weights(v: NDArray, joints: NDArray) -> NDArray[np.float64]:
    """(N, 24) skin weights from partition planes at each joint (T-pose), <= 4 per vertex."""
    J = {name: joints[i] for i, name in enumerate(SMPL_JOINT_NAMES)}
    idx = {name: i for i, name in enumerate(SMPL_JOINT_NAMES)}
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    ax = np.abs(x)
    w = np.zeros((v.shape[0], NUM_JOINTS))
    # torso chain along +y: pelvis | spine1 | spine2 | spine3 | neck | head
    tor = _chain([
        _ss(y, J["spine1"][1] - 0.06, J["spine1"][1] + 0.06),
        _ss(y, J["spine2"][1] - 0.06, J["spine2"][1] + 0.05),
        _ss(y, J["spine3"][1] - 0.04, J["spine3"][1] + 0.07),
        _ss(y, J["neck"][1] - 0.05, J["neck"][1] + 0.02),
        _ss(y, J["head"][1] - 0.015, J["head"][1] + 0.03),
    ])  # fmt: skip
    arm_frac = _ss(ax, 0.09, 0.15) * _ss(y, 0.10, 0.16)
    hip_y = J["left_hip"][1]
    leg_frac = 1.0 - _ss(y, hip_y - 0.08, hip_y + 0.05)
    torso_frac = 1.0 - arm_frac - leg_frac
    for name, wt in zip(("pelvis", "spine1", "spine2", "spine3", "neck", "head"), tor):
        w[:, idx[name]] += torso_frac * wt
    left = _ss(x, -0.025, 0.025)
    for side, frac in (("left", left), ("right", 1.0 - left)):
        sh, el, wr, ha = (J[f"{side}_{n}"] for n in ("shoulder", "elbow", "wrist", "hand"))
        arm = _chain([
            _ss(ax, abs(sh[0]) - 0.02, abs(sh[0]) + 0.04),
            _ss(ax, abs(el[0]) - 0.04, abs(el[0]) + 0.04),
            _ss(ax, abs(wr[0]) - 0.025, abs(wr[0]) + 0.02),
            _ss(ax, abs(ha[0]) - 0.02, abs(ha[0]) + 0.02),
        ])  # fmt: skip
        for n, wt in zip(("collar", "shoulder", "elbow", "wrist", "hand"), arm):
            w[:, idx[f"{side}_{n}"]] += arm_frac * frac * wt
        kn, an, ft = (J[f"{side}_{n}"] for n in ("knee", "ankle", "foot"))
        leg = _chain([
            _ss(-y, -kn[1] - 0.05, -kn[1] + 0.05),
            _ss(-y, -an[1] - 0.03, -an[1] + 0.015),
            _ss(z, ft[2] - 0.025, ft[2] + 0.02),
        ])  # fmt: skip
        for n, wt in zip(("hip", "knee", "ankle", "foot"), leg):
            w[:, idx[f"{side}_{n}"]] += leg_frac * frac * wt
    # keep the 4 largest, renormalise
    order = np.argsort(-w, axis=1)
    keep = np.zeros_like(w, dtype=bool)
    np.put_along_axis(keep, order[:, :4], True, axis=1)
    w = np.where(keep & (w > 1e-4), w, 0.0)
    return w / w.sum(axis=1, keepdims=True)


def _ring_axes(joints: NDArray) -> list[tuple[NDArray, float, float]]:
    """Per joint: (slab normal, slab half-thickness, max distance from the joint) for its ring."""
    ex, ey, ez = np.eye(3)
    out = []
    for name in SMPL_JOINT_NAMES:
        base = name.replace("left_", "").replace("right_", "")
        if base in ("shoulder", "elbow", "wrist", "hand"):
            out.append((ex, 0.012, 0.09))
        elif base == "collar":
            out.append((ex, 0.015, 0.13))
        elif base == "foot":
            out.append((ez, 0.012, 0.07))
        elif base in ("hip", "knee", "ankle"):
            out.append((ey, 0.012, 0.10 if base == "hip" else 0.075))
        elif base == "head":
            out.append((ey, 0.012, 0.11))
        elif base == "neck":
            out.append((ey, 0.012, 0.10))
        else:  # pelvis, spine
            out.append((ey, 0.012, 0.22))
    return out


def joint_regressor(v: NDArray, joints: NDArray) -> NDArray[np.float64]:
    """(24, N) regressor: weights on a ring of vertices around each joint, summing to 1, solved
    (least-norm correction of uniform weights) so that ``J_regressor @ v == joints`` exactly."""
    n = v.shape[0]
    jr = np.zeros((NUM_JOINTS, n))
    for k, (normal, half, reach) in enumerate(_ring_axes(joints)):
        d = v - joints[k]
        along = d @ normal
        lateral = np.linalg.norm(d - along[:, None] * normal, axis=1)
        name = SMPL_JOINT_NAMES[k]
        sel = (np.abs(along) < half) & (lateral < reach)
        if name.startswith(("left_", "right_")):  # stay on the joint's own side
            sel &= np.sign(v[:, 0]) == np.sign(joints[k, 0])
        ids = np.flatnonzero(sel)
        if ids.size < 8:
            raise RuntimeError(f"joint {name}: only {ids.size} ring vertices")
        a = np.vstack([v[ids].T, np.ones(ids.size)])  # (4, m)
        b = np.append(joints[k], 1.0)  # (4,)
        w0 = np.full(ids.size, 1.0 / ids.size)
        w = w0 + a.T @ np.linalg.solve(a @ a.T, b - a @ w0)
        jr[k, ids] = w
    return jr


def _smooth_field(field: NDArray, faces: NDArray, iters: int) -> NDArray:
    """Uniform Laplacian smoothing of a per-vertex field (N, 3) over the mesh."""
    adj, deg = _adjacency(faces, field.shape[0])
    for _ in range(iters):
        field = 0.5 * field + 0.5 * (adj @ field) / deg[:, None]
    return field


def shape_directions(
    v: NDArray, joints: NDArray, weights: NDArray, faces: NDArray | None = None
) -> NDArray[np.float64]:
    """(N, 3, 10) displacement fields, one per named shape direction (see module docstring)."""
    J = {name: joints[i] for i, name in enumerate(SMPL_JOINT_NAMES)}
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    ax, sx = np.abs(x), np.sign(x)
    n = v.shape[0]
    dirs = np.zeros((n, 3, 10))
    # 0 height: uniform scale about the origin (pelvis near it), 4 % per unit
    dirs[:, :, 0] = 0.04 * v
    # 1 girth: push away from the bone axes (weighted closest points), 8 % per unit, not the head
    axis_pt = np.zeros_like(v)
    for k in range(NUM_JOINTS):
        p = joints[k]
        kids = np.flatnonzero(SMPL_PARENTS == k)
        if kids.size == 0:
            tip = p
        else:
            tip = joints[kids].mean(axis=0)
        if SMPL_JOINT_NAMES[k] in ("pelvis", "spine1", "spine2", "spine3"):
            tip = p + np.array([0.0, 0.1, 0.0])  # torso: a vertical axis
            p = p * np.array([0.0, 1.0, 0.0]) + np.array([0.0, 0.0, 0.01])
        seg = tip - p
        L2 = max(seg @ seg, 1e-12)
        t = np.clip((v - p) @ seg / L2, 0.0, 1.0)
        if SMPL_JOINT_NAMES[k] in ("pelvis", "spine1", "spine2", "spine3"):
            t = (v - p) @ seg / L2  # unbounded vertical line
        axis_pt += weights[:, k : k + 1] * (p + t[:, None] * seg)
    head_w = weights[:, SMPL_JOINT_NAMES.index("head")]
    hand_w = weights[:, [SMPL_JOINT_NAMES.index("left_hand"), SMPL_JOINT_NAMES.index("right_hand")]].sum(1)
    girth = 0.08 * (v - axis_pt) * (1.0 - head_w - hand_w)[:, None]
    dirs[:, :, 1] = girth if faces is None else _smooth_field(girth, faces, 10)
    # 2 leg length: stretch the legs between hip and ankle level, feet move rigidly, 3 % per unit
    hip_y, ank_y = J["left_hip"][1], J["left_ankle"][1]
    dirs[:, 1, 2] = 0.03 * (np.clip(y, ank_y, hip_y) - hip_y)
    # 3 arm length: stretch between shoulder and wrist, hands move rigidly, 3 % per unit
    sh_x, wr_x = J["left_shoulder"][0], J["left_wrist"][0]
    arm_mask = _ss(y, 0.0, 0.10)
    dirs[:, 0, 3] = sx * 0.03 * (np.clip(ax, sh_x, wr_x) - sh_x) * arm_mask
    # 4 torso length: stretch between pelvis and neck level, upper body moves up, 3 % per unit
    pel_y, neck_y = J["pelvis"][1], J["neck"][1]
    dirs[:, 1, 4] = 0.03 * (np.clip(y, pel_y, neck_y) - pel_y)
    # 5 shoulder width: arms and shoulders 1.5 cm per unit further out
    dirs[:, 0, 5] = sx * 0.015 * _ss(ax, 0.02, J["left_shoulder"][0]) * _ss(y, 0.0, 0.12)
    # 6 hip width: legs 1.2 cm per unit further out
    dirs[:, 0, 6] = sx * 0.012 * _ss(ax, 0.0, 0.035) * (1.0 - _ss(y, J["spine1"][1] - 0.05, J["spine1"][1] + 0.05))
    # 7 neck length: head 1.5 cm per unit higher, neck stretches
    head_y = J["head"][1]
    dirs[:, 1, 7] = 0.015 * _ss(y, neck_y - 0.02, head_y) * (1.0 - _ss(ax, 0.14, 0.2))
    # 8 head size: scale the head about its centre, 5 % per unit
    hc = np.array([0.0, 0.44, 0.012])
    dirs[:, :, 8] = 0.05 * (v - hc) * _ss(y, head_y - 0.01, head_y + 0.04)[:, None] * (1.0 - _ss(ax, 0.14, 0.2))[:, None]
    # 9 foot length: stretch the feet forward/back about the ankle, 5 % per unit
    foot_mask = 1.0 - _ss(y, ank_y - 0.01, ank_y + 0.03)
    dirs[:, 2, 9] = 0.05 * (z - J["left_ankle"][2]) * foot_mask
    return dirs


def build_standin(h: float = 0.018) -> dict[str, NDArray]:
    """Build the stand-in body as a dict with the official SMPL keys (+ ``is_standin``, ``model_name``)."""
    joints = standin_joints()
    half = h * (np.ceil(0.95 / h) + 0.5)  # grid symmetric about x = 0, so is the mesh
    lo = (-half, -1.25, -0.22)
    hi = (half, 0.62, 0.26)
    v, f = surface_nets(body_sdf, lo, hi, h)
    v = _project(body_sdf, v, iters=8)
    v = _relax(body_sdf, v, f, iters=4)
    w = skin_weights(v, joints)
    jr = joint_regressor(v, joints)
    sd = shape_directions(v, joints, w, f)
    kt = np.stack([SMPL_PARENTS, np.arange(NUM_JOINTS)]).astype(np.int64)
    return {
        "v_template": v.astype(np.float64),
        "shapedirs": sd,
        "posedirs": np.zeros((v.shape[0], 3, 207)),
        "J_regressor": jr,
        "weights": w,
        "kintree_table": kt,
        "f": f.astype(np.int32),
        "J": jr @ v,
        "gender": np.array("neutral"),
        "is_standin": np.array(True),
        "model_name": np.array(STANDIN_NAME),
        "shape_names": np.array(["height", "girth", "leg_length", "arm_length", "torso_length",
                                 "shoulder_width", "hip_width", "neck_length", "head_size",
                                 "foot_length"]),
    }


def write_standin(path: str | Path, *, overwrite: bool = True, h: float = 0.018) -> Path:
    """Build the stand-in body and write it as a compressed ``.npz`` (float64 arrays, no pickles)."""
    d = build_standin(h)
    # float64 throughout, so that a float64 load is exact (weights sum to 1 to 1e-16)
    out = {k: np.asarray(a) for k, a in d.items()}
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        np.savez_compressed(fh, **out)
    return Path(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m smplmocap.body.standin", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=standin_body_path(), help="output .npz")
    ap.add_argument("--spacing", type=float, default=0.018, help="grid spacing, metres")
    args = ap.parse_args(argv)
    p = write_standin(args.out, h=args.spacing)
    with np.load(p) as z:
        print(f"wrote {p}: {z['v_template'].shape[0]} vertices, {z['f'].shape[0]} faces, "
              f"{p.stat().st_size / 1e6:.2f} MB")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
