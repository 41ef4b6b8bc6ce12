"""The tree walks of smplmocap.geometry.kinematics against per-joint loops written from the definitions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smplmocap.geometry import kinematics as kin
from smplmocap.smpl_model import SMPL_PARENTS


def _random_tree(rng, j):
    par = [-1] + [int(rng.integers(0, k)) for k in range(1, j)]
    return np.array(par)


@pytest.mark.parametrize("seed", range(5))
def test_compose_chain_matches_loop(seed):
    rng = np.random.default_rng(seed)
    par = SMPL_PARENTS if seed == 0 else _random_tree(rng, int(rng.integers(2, 40)))
    j = len(par)
    local = Rotation.random(6 * j, random_state=seed).as_matrix().reshape(6, j, 3, 3)
    ref = np.empty_like(local)
    for k in range(j):
        ref[:, k] = local[:, k] if par[k] < 0 else ref[:, par[k]] @ local[:, k]
    glob = kin.compose_chain(local, par)
    np.testing.assert_allclose(glob, ref, atol=1e-12)
    np.testing.assert_allclose(kin.relative_from_global(glob, par), local, atol=1e-12)


def test_compose_chain_homogeneous_and_positions():
    rng = np.random.default_rng(7)
    par = SMPL_PARENTS
    rot = Rotation.random(3 * 24, random_state=1).as_matrix().reshape(3, 24, 3, 3)
    off = rng.normal(size=(24, 3))
    root = rng.normal(size=(3, 3))
    pos = kin.chain_positions(kin.compose_chain(rot, par), off, par, root)
    # homogeneous transforms [R_k | offset_k] composed give the same positions
    T = np.zeros((3, 24, 4, 4))
    T[..., :3, :3] = rot
    T[..., :3, 3] = off
    T[:, 0, :3, 3] = root
    T[..., 3, 3] = 1
    np.testing.assert_allclose(kin.compose_chain(T, par)[..., :3, 3], pos, atol=1e-12)


def test_levels_and_depth_first():
    par = [-1, 0, 1, 0, 3, 3]
    levels = kin.tree_levels(par)
    assert [k.tolist() for k, _ in levels] == [[1, 3], [2, 4, 5]]
    assert [p.tolist() for _, p in levels] == [[0, 0], [1, 3, 3]]
    assert kin.depth_first(par) == [0, 1, 2, 3, 4, 5]
    assert kin.depth_first([-1, 0, 0, 1]) == [0, 1, 3, 2]


@pytest.mark.parametrize("bad", [[0, 0], [-1, 1], [-1, 2, 0], [-1, -5]])
def test_check_parents_refuses(bad):
    with pytest.raises(ValueError, match="parent"):
        kin.check_parents(bad)


def test_deep_chain_is_linear():
    # a 20,000-joint chain: one level per joint, so the walk is still linear in the joints
    par = np.arange(-1, 19_999)
    levels = kin.tree_levels(par)
    assert len(levels) == 19_999
    pos = kin.chain_positions(np.broadcast_to(np.eye(3), (1, 20_000, 3, 3)),
                              np.tile([0.0, 1.0, 0.0], (20_000, 1)), par)  # fmt: skip
    assert pos[0, -1, 1] == pytest.approx(20_000.0)  # the root sits at its own offset
