"""Kinematic trees: the one home of "world = parent · local".

A tree is a ``parents`` array, ``(J,)`` int, ``-1`` for a root, every parent before its children
(the order SMPL's files, Acclaim's hierarchy and BVH's nesting all give). Every walk of a tree in
the package goes through these functions, batched over frames and over all joints of one depth at
a time, so a walk costs one NumPy call per level of the tree, not per joint.

- :func:`check_parents`    validate a parents array (linear time)
- :func:`tree_levels`      joints grouped by depth, for level-by-level walks
- :func:`depth_first`      joint order of a depth-first walk (children in index order)
- :func:`compose_chain`    ``glob_k = glob_parent(k) @ local_k`` for (…, J, M, M) transforms
- :func:`relative_from_global`   the inverse for rotation matrices: ``rel_k = glob_parent(k)^T glob_k``
- :func:`chain_positions`  joint positions from world rotations and rest offsets
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "chain_positions",
    "check_parents",
    "compose_chain",
    "depth_first",
    "relative_from_global",
    "tree_levels",
]


def check_parents(parents: ArrayLike) -> NDArray[np.int64]:
    """``parents`` as (J,) int64 after checking that every parent comes before its child.

    Roots are ``-1`` (joint 0 must be one). Raises ValueError otherwise.
    """
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    if par.size == 0 or par[0] != -1:
        raise ValueError(f"parents {par.tolist()[:8]}...: joint 0 must be a root (-1)")
    k = np.arange(par.size)
    bad = (par < -1) | (par >= k)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"parents: joint {j} has parent {int(par[j])}; every parent must come before its child"
        )
    return par


@functools.lru_cache(maxsize=64)
def _levels(parents: tuple[int, ...]) -> tuple[tuple[NDArray[np.intp], NDArray[np.intp]], ...]:
    par = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(par), dtype=np.int64)
    for j in range(1, len(par)):  # parents come first, so one pass is enough
        depth[j] = 0 if par[j] < 0 else depth[par[j]] + 1
    order = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[order], np.arange(1, int(depth.max()) + 2))
    out = []
    for lo, hi in itertools.pairwise(bounds):
        kids = order[lo:hi].astype(np.intp)
        kids.setflags(write=False)
        pk = par[kids].astype(np.intp)
        pk.setflags(write=False)
        out.append((kids, pk))
    return tuple(out)


def tree_levels(parents: ArrayLike) -> tuple[tuple[NDArray[np.intp], NDArray[np.intp]], ...]:
    """Non-root joints grouped by depth: ``((joints, their parents), ...)``, shallowest first.

    Cached per tree; the arrays are read-only.
    """
    return _levels(tuple(int(p) for p in check_parents(parents)))


def depth_first(parents: ArrayLike) -> list[int]:
    """Joint indices in depth-first order from the roots, children in index order (BVH nesting)."""
    par = check_parents(parents)
    children: list[list[int]] = [[] for _ in par]
    roots = []
    for j, p in enumerate(par.tolist()):
        (roots if p < 0 else children[p]).append(j)
    order: list[int] = []
    stack = roots[::-1]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def compose_chain(local: ArrayLike, parents: ArrayLike) -> NDArray[np.floating]:
    """World transforms from parent-relative ones: ``glob_k = glob_parent(k) @ local_k``.

    local : (..., J, M, M) transforms (rotation matrices M = 3, homogeneous M = 4), roots as is.
    Returns (..., J, M, M) in the dtype of ``local``.
    """
    glob = np.array(local, copy=True)
    if not np.issubdtype(glob.dtype, np.floating):
        glob = glob.astype(np.float64)
    for kids, par in tree_levels(parents):
        glob[..., kids, :, :] = glob[..., par, :, :] @ glob[..., kids, :, :]  # (..., L, M, M)
    return glob


def relative_from_global(glob_rotmats: ArrayLike, parents: ArrayLike) -> NDArray[np.floating]:
    """Parent-relative rotations from world ones: ``rel_k = glob_parent(k)^T glob_k``.

    glob_rotmats : (..., J, 3, 3) orthonormal. Returns (..., J, 3, 3); roots keep their world rotation.
    """
    glob = np.asarray(glob_rotmats)
    rel = glob.copy()
    par = check_parents(parents)
    kids = np.flatnonzero(par >= 0)
    rel[..., kids, :, :] = np.swapaxes(glob[..., par[kids], :, :], -1, -2) @ glob[..., kids, :, :]
    return rel


def chain_positions(
    glob_rotmats: ArrayLike,
    offsets: ArrayLike,
    parents: ArrayLike,
    root_positions: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Joint positions of a posed tree: ``p_k = p_parent(k) + glob_parent(k) @ offset_k``.

    glob_rotmats : (F, J, 3, 3) world rotations; offsets : (J, 3) or (F, J, 3) rest offset of
    each joint from its parent, in the parent's rest frame (roots: ignored);
    root_positions : (F, 3) or (F, R, 3) for the R roots (default: the roots' ``offsets``).
    Returns (F, J, 3) float64.
    """
    G = np.asarray(glob_rotmats, dtype=np.float64)
    f, j = G.shape[:2]
    off = np.broadcast_to(np.asarray(offsets, dtype=np.float64), (f, j, 3))
    par = check_parents(parents)
    roots = np.flatnonzero(par < 0)
    pos = np.empty((f, j, 3))
    if root_positions is None:
        pos[:, roots] = off[:, roots]
    else:
        pos[:, roots] = np.asarray(root_positions, dtype=np.float64).reshape(f, -1, 3)
    for kids, pk in tree_levels(par):
        pos[:, kids] = pos[:, pk] + (G[:, pk] @ off[:, kids, :, None])[..., 0]  # (F, L, 3)
    return pos

