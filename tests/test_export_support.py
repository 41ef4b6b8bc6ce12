"""Helpers shared by the export tests: a tiny synthetic SMPL-layout model with a reference forward
pass written from the SMPL formulas (Loper et al. 2015), and the real-trial motion.

Not a test module itself (pytest collects it but it holds no tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# SMPL's kinematic tree and names (from the SMPL paper / official kintree_table), typed in here as
# an independent reference.
REF_PARENTS = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
)
REF_NAMES = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip


def rodrigues(rotvecs: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) from the formula R = I + sin t K + (1 - cos t) K^2."""
    r = np.asarray(rotvecs, dtype=np.float64)
    t = np.linalg.norm(r, axis=-1)[..., None, None]
    k = r / np.where(t[..., 0, 0] > 1e-12, t[..., 0, 0], 1.0)[..., None]
    kx = np.zeros(r.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2] = -k[..., 2], k[..., 1]
    kx[..., 1, 0], kx[..., 1, 2] = k[..., 2], -k[..., 0]
    kx[..., 2, 0], kx[..., 2, 1] = -k[..., 1], k[..., 0]
    return np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * (kx @ kx)


@dataclass
class RefOutput:
    vertices: np.ndarray
    joints: np.ndarray
    glob_transforms: np.ndarray


class TinyModel:
    """A box per bone in the SMPL layout; forward() is the plain SMPL formulas, loop per joint."""

    joint_names = REF_NAMES

    def __init__(self, *, pose_correctives: bool = False, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.parents = REF_PARENTS.copy()
        nj = 24
        joints = np.zeros((nj, 3))
        joints[0] = [0.0, 0.9, 0.0]
        for j in range(1, nj):
            joints[j] = joints[self.parents[j]] + rng.normal(0, 0.12, 3)
        verts, faces, weights = [], [], []
        cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        for j in range(nj):
            p = self.parents[j]
            centre = joints[j] if p < 0 else 0.5 * (joints[j] + joints[p])
            base = len(verts)
            for c in cube:
                verts.append(centre + 0.03 * c)
                w = np.zeros(nj)
                # up to 4 influences: the joint, its parent, its grandparent, the root
                ids = [j] + ([p] if p >= 0 else []) + ([self.parents[p]] if p > 0 else [])
                ids = list(dict.fromkeys(ids + [0]))[:4]
                w[ids] = rng.uniform(0.1, 1.0, len(ids))
                weights.append(w / w.sum())
            for a, b, c2, d in quads:
                faces.append([base + a, base + b, base + c2])
                faces.append([base + a, base + c2, base + d])
        # one marker vertex per joint, the joint regressor picks it (so J = J_regressor @ v_shaped)
        marker0 = len(verts)
        for j in range(nj):
            verts.append(joints[j])
            w = np.zeros(nj)
            w[j] = 1.0
            weights.append(w)
        self.v_template = np.array(verts)
        n = self.v_template.shape[0]
        self.faces = np.array(faces, dtype=np.int32)
        self.weights = np.array(weights)
        self.J_regressor = np.zeros((nj, n))
        self.J_regressor[np.arange(nj), marker0 + np.arange(nj)] = 1.0
        self.num_betas = 10
        self.shapedirs = rng.normal(0, 0.01, (n, 3, 10))
        self.posedirs = (
            rng.normal(0, 0.002, (n, 3, 207)) if pose_correctives else np.zeros((n, 3, 207))
        )
        self.name = "tiny test model"

    def rest_joints(self, betas=None):
        return self.J_regressor @ self._shaped(betas)

    def _shaped(self, betas):
        b = np.zeros(10) if betas is None else np.asarray(betas, float)
        return self.v_template + self.shapedirs[:, :, : b.shape[0]] @ b

    def forward(self, pose, betas=None, trans=None):
        pose = np.asarray(pose, float).reshape(-1, 24, 3)
        nf = pose.shape[0]
        trans = np.zeros((nf, 3)) if trans is None else np.asarray(trans, float).reshape(nf, 3)
        v_shaped = self._shaped(betas)  # (N, 3)
        J = self.J_regressor @ v_shaped  # (24, 3)
        R = rodrigues(pose)  # (F, 24, 3, 3)
        feat = (R[:, 1:] - np.eye(3)).reshape(nf, 207)
        v_posed = v_shaped[None] + np.einsum("nck,fk->fnc", self.posedirs, feat)
        G = np.zeros((nf, 24, 4, 4))
        for j in range(24):
            local = np.zeros((nf, 4, 4))
            local[:, :3, :3] = R[:, j]
            local[:, :3, 3] = J[j] - (J[self.parents[j]] if self.parents[j] >= 0 else 0)
            local[:, 3, 3] = 1
            G[:, j] = local if self.parents[j] < 0 else G[:, self.parents[j]] @ local
        Gp = G.copy()
        Gp[:, :, :3, 3] -= np.einsum("fjab,jb->fja", G[:, :, :3, :3], J)
        T = np.einsum("nj,fjab->fnab", self.weights, Gp)  # (F, N, 4, 4)
        v = np.einsum("fnab,fnb->fna", T[..., :3, :3], v_posed) + T[..., :3, 3] + trans[:, None]
        return RefOutput(vertices=v, joints=G[:, :, :3, 3] + trans[:, None], glob_transforms=G)


@dataclass(frozen=True)
class FakeMotion:
    """Has the SMPLMotion fields the exporters use."""

    pose: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    fps: float = 120.0
    source_amc: str | None = "tiny.amc"
    gender: str = "neutral"
    up: str = "y"


def tiny_motion(frames: int = 12, seed: int = 1) -> FakeMotion:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, frames)[:, None, None]
    base = rng.normal(0, 0.6, (1, 24, 3))
    pose = (base * np.sin(2 * np.pi * t + rng.uniform(0, 6, (1, 24, 1)))).astype(np.float32)
    trans = np.stack(
        [np.linspace(0, 1, frames), 0.05 * np.sin(np.arange(frames)), np.zeros(frames)], 1
    )
    return FakeMotion(
        pose=pose, trans=trans.astype(np.float32), betas=rng.normal(0, 1, 10).astype(np.float32)
    )


@lru_cache(maxsize=4)
def real_motion(trial: str = "07_05", max_frames: int | None = 300):
    """(SMPLMotion retargeted onto the bundled stand-in body, that model) for a shared trial."""
    from conftest import trial_paths

    import smplmocap
    from smplmocap.smpl_model import SMPLModel

    asf, amc, _ = trial_paths(trial)
    model = SMPLModel.load()
    motion = smplmocap.retarget(smplmocap.load(asf, amc), model=model)
    if max_frames is not None and motion.num_frames > max_frames:
        from dataclasses import replace

        motion = replace(motion, pose=motion.pose[:max_frames], trans=motion.trans[:max_frames])
    return motion, model
