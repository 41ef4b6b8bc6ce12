"""A synthetic SMPL-sized body for tests and benchmarks (not a body model anyone should animate).

:func:`synthetic_model` builds an ellipsoid with SMPL's array sizes and sparsity: 6890 vertices,
13776 outward faces, 10 random shape and 207 random pose blend shapes, at most 4 skinning joints
per vertex, 24 joints up the middle on SMPL's kinematic tree. Shared by ``tests/test_render.py``
and ``bench/viewer_frame.py`` (benchmarks import the package only, hence it lives here).
"""

from __future__ import annotations

import numpy as np

from .smpl_model import SMPL_PARENTS, SMPLModel

__all__ = ["ELLIPSOID_CENTER", "ELLIPSOID_RADII", "synthetic_model"]

#: the template is the unit sphere scaled by these radii (x, y, z) and moved to this centre, metres
ELLIPSOID_RADII = (0.25, 0.85, 0.15)
ELLIPSOID_CENTER = (0.0, 0.9, 0.0)


def synthetic_model(rings: int = 85, segs: int = 82, seed: int = 0) -> SMPLModel:
    """An SMPL-sized (6890 vertices, 13776 faces) ellipsoid body with random blend shapes.

    A UV sphere with ``rings`` rings of ``segs`` vertices: N = 2 + (rings - 1) segs and
    M = 2 segs (rings - 1), outward (counter-clockwise) faces; vertex 0 is the top pole, vertex
    N - 1 the bottom one. ``seed`` drives the random shapedirs (N, 3, 10) and posedirs
    (N, 3, 207). Joints are evenly spaced on the y axis from 0.1 m to 1.7 m.
    """
    rng = np.random.default_rng(seed)
    th = np.linspace(0, np.pi, rings + 1)[1:-1]  # (rings - 1,) polar angles
    ph = np.linspace(0, 2 * np.pi, segs, endpoint=False)  # (segs,)
    T, P = np.meshgrid(th, ph, indexing="ij")
    ring_pts = np.stack([np.sin(T) * np.cos(P), np.cos(T), np.sin(T) * np.sin(P)], -1).reshape(-1, 3)
    unit = np.concatenate([[[0, 1, 0]], ring_pts, [[0, -1, 0]]])  # (N, 3) unit sphere
    v = unit * ELLIPSOID_RADII + ELLIPSOID_CENTER  # (N, 3)
    n = v.shape[0]

    def ring(r: int) -> np.ndarray:
        return 1 + r * segs + np.arange(segs)

    a = ring(0)
    faces = [np.stack([np.zeros(segs, int), np.roll(a, -1), a], -1)]
    for r in range(rings - 2):
        a, b = ring(r), ring(r + 1)
        faces += [np.stack([a, np.roll(a, -1), b], -1), np.stack([b, np.roll(a, -1), np.roll(b, -1)], -1)]
    a = ring(rings - 2)
    faces.append(np.stack([np.full(segs, n - 1), a, np.roll(a, -1)], -1))
    joints = np.stack([np.zeros(24), np.linspace(0.1, 1.7, 24), np.zeros(24)], -1)  # (24, 3)
    d = np.linalg.norm(v[:, None] - joints[None], axis=-1)  # (N, 24)
    w = np.exp(-d / 0.08)
    w[d > np.sort(d, axis=1)[:, 3:4]] = 0.0  # like SMPL: at most 4 joints per vertex
    w /= w.sum(1, keepdims=True)
    jreg = np.exp(-d.T / 0.05)  # (24, N)
    jreg /= jreg.sum(1, keepdims=True)
    return SMPLModel(
        v_template=v, shapedirs=rng.normal(0, 0.01, (n, 3, 10)),
        posedirs=rng.normal(0, 0.002, (n, 3, 207)), J_regressor=jreg, weights=w,
        parents=SMPL_PARENTS, faces=np.concatenate(faces),
    )  # fmt: skip
