"""The drawing code shared by the window (:mod:`smplmocap.viewer`) and headless rendering.

Two halves, split the way aitviewer splits them:

- **Data** (NumPy only, no GL): :class:`BodyPoser` poses one frame of an SMPL body fast with
  :meth:`SMPLModel.pose_frame` (betas fixed, so the shaped template and rest joints are computed
  once), :func:`vertex_normals` (the model module's) recomputes smooth normals vectorised, and
  :class:`MotionSequence` holds a trial's parameters (pose, trans, optional ASF joint positions)
  and produces frame ``i`` on demand with a small bounded cache. Nothing F x N is ever stored.
- **GL** (PyOpenGL, imported inside functions): :class:`Scene` owns shaders and vertex buffers
  (VBOs: the body is uploaded with ``glBufferSubData`` every frame, never drawn in immediate
  mode), draws a lit body, a grid floor at the floor height, a projected shadow with a soft
  contact blob, the ASF skeleton (lines and joints) and the SMPL joints.
  :class:`OffscreenContext` makes a surfaceless EGL context (Mesa works with no display) with a
  multisampled framebuffer; :func:`render_frames` / :func:`iter_frames` use it.

Coordinates: Y-up, metres. Matrices are NumPy (4, 4) float32, row-major, column vectors
(``p_clip = P @ V @ p``); they are uploaded with ``transpose=True``.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import sys
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DisplayUnavailableError, MissingDependencyError
from .smpl_model import batch_rodrigues, face_vertex_matrix, single_threaded_blas, vertex_normals

log = logging.getLogger(__name__)

__all__ = [
    "BACKGROUND_COLOR",
    "BODY_COLOR",
    "JOINT_COLOR",
    "SKELETON_COLOR",
    "STANDIN_CAPTION",
    "BodyPoser",
    "Camera",
    "DrawOptions",
    "FrameData",
    "LoadedTrial",
    "MotionSequence",
    "OffscreenContext",
    "Scene",
    "fit_camera",
    "iter_frames",
    "load_trial",
    "look_at",
    "output_frame_indices",
    "parse_frames",
    "perspective",
    "render_frames",
    "vertex_face_incidence",
    "vertex_normals",
]

STANDIN_CAPTION = "stand-in body (not SMPL)"

#: colours, linear 0..1 RGB. The overlays are drawn unlit so their pixels have exactly this colour.
BODY_COLOR = (0.80, 0.56, 0.42)
SKELETON_COLOR = (0.05, 0.80, 0.20)
JOINT_COLOR = (0.90, 0.10, 0.60)
BACKGROUND_COLOR = (0.86, 0.89, 0.93)
FLOOR_COLOR = (0.80, 0.80, 0.78)


# --------------------------------------------------------------------------------------------
# math (pure functions)
# --------------------------------------------------------------------------------------------


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> NDArray[np.float32]:
    """OpenGL perspective projection (4, 4), vertical field of view in degrees."""
    f = 1.0 / math.tan(math.radians(fovy_deg) / 2.0)
    m = np.zeros((4, 4), np.float32)
    m[0, 0] = f / max(aspect, 1e-6)
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def ortho(left: float, right: float, bottom: float, top: float) -> NDArray[np.float32]:
    """2-D orthographic projection (4, 4) mapping the rectangle to NDC, z passed through."""
    m = np.eye(4, dtype=np.float32)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    return m


def look_at(eye: Any, target: Any, up: Any = (0.0, 1.0, 0.0)) -> NDArray[np.float32]:
    """View matrix (4, 4) of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, np.float64)
    fwd = np.asarray(target, np.float64) - eye
    fwd /= max(np.linalg.norm(fwd), 1e-12)
    right = np.cross(fwd, np.asarray(up, np.float64))
    if np.linalg.norm(right) < 1e-9:  # looking straight up/down
        right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    upv = np.cross(right, fwd)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = right, upv, -fwd
    m[:3, 3] = -m[:3, :3] @ eye
    return m.astype(np.float32)


def vertex_face_incidence(faces: NDArray[np.integer], num_vertices: int):
    """Sparse (N, M) matrix with a 1 where vertex n is a corner of face m (scipy CSR, float32).

    The same as :func:`smplmocap.smpl_model.face_vertex_matrix` (kept as a name of this module);
    pass it to :func:`vertex_normals` as ``incidence=`` to reuse it per frame.
    """
    return face_vertex_matrix(faces, num_vertices, dtype=np.float32)


def shadow_matrix(light_dir: Any, floor_y: float) -> NDArray[np.float32]:
    """(4, 4) matrix projecting points along ``-light_dir`` onto the plane y = floor_y.

    light_dir : (3,) direction towards the light (y > 0).
    """
    lx, ly, lz = (float(c) for c in np.asarray(light_dir, np.float64))
    ly = max(ly, 1e-3)
    m = np.eye(4)
    # p' = p - (p.y - floor) / ly * l
    m[0, 1] = -lx / ly
    m[2, 1] = -lz / ly
    m[1, 1] = 0.0
    m[1, 3] = floor_y
    m[0, 3] = lx / ly * floor_y
    m[2, 3] = lz / ly * floor_y
    return m.astype(np.float32)


# --------------------------------------------------------------------------------------------
# data side: posing one frame fast, and a sequence with a bounded cache
# --------------------------------------------------------------------------------------------


class BodyPoser:
    """Poses single frames of one :class:`~smplmocap.smpl_model.SMPLModel` for fixed betas (the
    viewer's hot path); results equal ``model.forward(pose, betas, trans)``.

    The math is :meth:`SMPLModel.pose_frame <smplmocap.smpl_model.SMPLModel.pose_frame>` (it
    caches the shaped template and rest joints for the betas) and
    :func:`smplmocap.smpl_model.vertex_normals`. This class adds what a viewer needs around
    them: the betas fixed once (truncated / zero-padded to the model's B), the faces as uint32
    for GL, the vertex-face incidence matrix built once, float32 output, and OpenBLAS held
    single-threaded during the frame: waking its thread pool for the two small products costs
    milliseconds per frame on a busy 2-core machine (measured 10-16 ms instead of 1.8 ms).

    model : :class:`smplmocap.smpl_model.SMPLModel`. betas : (B',) shape coefficients.
    """

    def __init__(self, model: Any, betas: Any = None) -> None:
        self.model = model
        nb = int(model.num_betas)
        b = np.zeros(nb, model.dtype)
        if betas is not None and nb:
            src = np.asarray(betas, model.dtype).reshape(-1)[:nb]
            b[: src.shape[0]] = src
        self.betas = b  # (B,)
        self.rest_joints = np.asarray(model.rest_joints(b), np.float32)  # (24, 3) metres
        self.num_vertices = int(model.num_vertices)
        self.parents = np.array(model.parents, np.int64)  # (24,)
        self.num_joints = self.parents.shape[0]
        self.faces = np.ascontiguousarray(np.asarray(model.faces, np.uint32))  # (M, 3)
        self.incidence = vertex_face_incidence(self.faces, self.num_vertices)  # (N, M)

    def pose(
        self, rotvecs: Any, trans: Any = None
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """One frame. rotvecs : (24, 3) radians; trans : (3,) metres.

        Returns vertices (N, 3) float32 and joints (24, 3) float32 (posed, translated).
        """
        with single_threaded_blas():
            verts, joints = self.model.pose_frame(rotvecs, self.betas, trans)  # (N, 3), (24, 3)
        return verts.astype(np.float32, copy=False), joints.astype(np.float32, copy=False)

    def normals(self, vertices: NDArray[np.float32]) -> NDArray[np.float32]:
        """(N, 3) unit vertex normals of posed vertices."""
        v = np.asarray(vertices, np.float32)
        return vertex_normals(v, self.faces, incidence=self.incidence)


@dataclass(frozen=True, repr=False)
class FrameData:
    """Everything drawn for one frame (all metres, Y-up).

    vertices, normals : (N, 3) float32 or None (no body); joints : (24, 3) float32 SMPL joints
    or None; skeleton : (B, 3) float32 ASF bone end points or None.
    """

    index: int
    vertices: NDArray[np.float32] | None
    normals: NDArray[np.float32] | None
    joints: NDArray[np.float32] | None
    skeleton: NDArray[np.float32] | None

    def __repr__(self) -> str:
        n = 0 if self.vertices is None else self.vertices.shape[0]
        return f"FrameData(index={self.index}, vertices={n})"


class MotionSequence:
    """A trial to draw: SMPL parameters and/or ASF joint positions, frames made on demand.

    smpl_motion : :class:`smplmocap.smpl_motion.SMPLMotion` (pose (F,24,3), trans (F,3)) or None
        for a skeleton-only trial.
    model : the body model the motion was retargeted to (None: the bundled stand-in body).
    skeleton_positions : (F, B, 3) metres, ASF bone far ends from ``forward_kinematics``, or None.
    skeleton_parents : (B,) int, parent bone of each, -1 for the root.
    fps : frame rate; default the motion's own (120 Hz for CMU).
    cache_size : at most this many posed frames are kept (least recently used dropped).
    """

    def __init__(
        self,
        smpl_motion: Any = None,
        model: Any = None,
        *,
        skeleton_positions: Any = None,
        skeleton_parents: Any = None,
        fps: float | None = None,
        cache_size: int = 8,
    ) -> None:
        self.smpl_motion = smpl_motion
        self.poser: BodyPoser | None = None
        self.model = None
        if smpl_motion is not None:
            if model is None:
                from .smpl_model import SMPLModel

                model = SMPLModel.load()
            self.model = model
            self.poser = BodyPoser(model, smpl_motion.betas)
            self.pose = np.asarray(smpl_motion.pose, np.float32).reshape(
                smpl_motion.pose.shape[0], -1, 3
            )  # (F, 24, 3)
            self.trans = np.asarray(smpl_motion.trans, np.float32)  # (F, 3)
        self.skeleton_positions = (
            None if skeleton_positions is None else np.asarray(skeleton_positions, np.float32)
        )
        self.skeleton_parents = (
            None if skeleton_parents is None else np.asarray(skeleton_parents, np.int64)
        )
        if self.poser is None and self.skeleton_positions is None:
            raise ValueError("MotionSequence needs an SMPL motion or skeleton positions")
        counts = []
        if self.poser is not None:
            counts.append(self.pose.shape[0])
        if self.skeleton_positions is not None:
            counts.append(self.skeleton_positions.shape[0])
        self.num_frames = int(min(counts))
        if fps is None:
            fps = float(getattr(smpl_motion, "fps", 120.0) or 120.0)
        self.fps = float(fps)
        self.cache_size = max(1, int(cache_size))
        self._cache: OrderedDict[int, FrameData] = OrderedDict()
        self._bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._floor: float | None = None

    # -- info -----------------------------------------------------------------------------
    @property
    def has_body(self) -> bool:
        return self.poser is not None

    @property
    def is_standin(self) -> bool:
        return bool(getattr(self.model, "is_standin", False))

    @property
    def faces(self) -> NDArray[np.uint32] | None:
        return None if self.poser is None else self.poser.faces

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps

    def __len__(self) -> int:
        return self.num_frames

    def __repr__(self) -> str:
        what = "body" if self.has_body else "skeleton only"
        return f"MotionSequence({self.num_frames} frames @ {self.fps:g} Hz, {what})"

    # -- frames ---------------------------------------------------------------------------
    def frame(self, i: int) -> FrameData:
        """Frame ``i`` (clamped to the valid range), from the cache or posed now."""
        i = int(min(max(int(i), 0), self.num_frames - 1))
        hit = self._cache.get(i)
        if hit is not None:
            self._cache.move_to_end(i)
            return hit
        verts = nrm = joints = None
        if self.poser is not None:
            verts, joints = self.poser.pose(self.pose[i], self.trans[i])
            nrm = self.poser.normals(verts)
        skel = None if self.skeleton_positions is None else self.skeleton_positions[i]
        fd = FrameData(i, verts, nrm, joints, skel)
        self._cache[i] = fd
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return fd

    def root_positions(self) -> NDArray[np.float32]:
        """(F, 3) metres: the pelvis (body) or ASF root (skeleton) trajectory."""
        if self.poser is not None:
            return self.trans + self.poser.rest_joints[0]
        assert self.skeleton_positions is not None
        return self.skeleton_positions[:, 0]

    def _sample_indices(self, count: int = 40) -> NDArray[np.int64]:
        return np.unique(np.linspace(0, self.num_frames - 1, min(count, self.num_frames)).astype(int))

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned box (lo (3,), hi (3,)) holding the whole motion (sampled frames + path)."""
        if self._bounds is None:
            pts = []
            if self.poser is not None:
                for i in self._sample_indices():
                    v, _ = self.poser.pose(self.pose[i], self.trans[i])
                    pts.append(np.stack([v.min(0), v.max(0)]))
                pts = [np.concatenate(pts)]
                lo_s, hi_s = pts[0].min(0), pts[0].max(0)
                half = np.array([0.35, 0.0, 0.35])
                root = self.root_positions()
                pts.append(np.concatenate([root - half, root + half]))
                pts.append(np.array([[lo_s[0], lo_s[1], lo_s[2]], [hi_s[0], hi_s[1], hi_s[2]]]))
            if self.skeleton_positions is not None:
                sp = self.skeleton_positions.reshape(-1, 3)
                pts.append(np.stack([sp.min(0), sp.max(0)]))
            allp = np.concatenate(pts).astype(np.float64)
            self._bounds = (allp.min(0), allp.max(0))
        return self._bounds

    def floor_height(self) -> float:
        """Height (m) of the floor.

        The contact level is the 10th percentile over (sampled) frames of each frame's lowest
        vertex (or ASF bone end), so that a foot dipping below the floor in a few frames, or a
        jump, does not move it. Captures whose contact level is within 10 cm of y = 0 (CMU's
        floor) get the floor at exactly 0, so feet that sink or float show as they are;
        others (a different origin) get the floor at their contact level.
        """
        if self._floor is None:
            if self.poser is not None:
                lows = [
                    float(self.poser.pose(self.pose[i], self.trans[i])[0][:, 1].min())
                    for i in self._sample_indices(120)
                ]
            else:
                assert self.skeleton_positions is not None
                lows = self.skeleton_positions[..., 1].min(axis=1)  # (F,)
            level = float(np.percentile(lows, 10))
            self._floor = 0.0 if abs(level) <= 0.10 else level
            if abs(self._floor) > 0.05:
                log.info("floor drawn at y = %.3f m (lowest point of the motion)", self._floor)
        return self._floor

    def follow_targets(self, smooth_seconds: float = 0.5) -> NDArray[np.float64]:
        """(F, 3) camera targets for a follow camera: the root path, moving-average smoothed."""
        root = self.root_positions().astype(np.float64)  # (F, 3)
        w = max(1, round(smooth_seconds * self.fps))
        if w > 1 and root.shape[0] > 1:
            pad = np.pad(root, ((w, w), (0, 0)), mode="edge")  # (F + 2w, 3)
            c = np.cumsum(pad, axis=0)
            c = np.concatenate([np.zeros((1, 3)), c])
            root = (c[2 * w + 1 :] - c[: -2 * w - 1]) / (2 * w + 1)  # (F, 3)
        _, hi = self.bounds()
        root[:, 1] = 0.5 * (self.floor_height() + min(hi[1], self.floor_height() + 2.0))
        return root


# --------------------------------------------------------------------------------------------
# loading a trial for drawing
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class LoadedTrial:
    """What the viewer shows: the sequence plus names and a message for the HUD."""

    sequence: MotionSequence
    asf_name: str | None
    amc_name: str | None
    model_name: str
    message: str | None = None

    def __repr__(self) -> str:
        return f"LoadedTrial({self.asf_name}, {self.amc_name}, {self.model_name}, {self.sequence!r})"


def load_trial(
    asf: str | os.PathLike[str] | None = None,
    amc: str | os.PathLike[str] | None = None,
    model: Any = None,
    *,
    fps: float | None = None,
) -> LoadedTrial:
    """:func:`smplmocap.pipeline.load_trial`, wrapped for drawing."""
    from .pipeline import load_trial as _load

    t = _load(asf, amc, model, fps=fps)
    seq = MotionSequence(
        t.smpl, t.model if t.smpl is not None else None, skeleton_positions=t.skeleton_positions,
        skeleton_parents=t.skeleton.parents, fps=t.fps,
    )  # fmt: skip
    return LoadedTrial(seq, t.asf_name, t.amc_name, t.model_name, t.message)


# --------------------------------------------------------------------------------------------
# camera
# --------------------------------------------------------------------------------------------


@dataclass
class Camera:
    """An orbit camera: looks at ``target`` from ``distance`` metres, ``yaw``/``pitch`` radians.

    yaw = 0 puts the camera on +Z looking towards -Z; pitch > 0 looks down from above.
    """

    target: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    distance: float = 4.0
    yaw: float = 0.0
    pitch: float = math.radians(15.0)
    fovy: float = 40.0

    def copy(self) -> Camera:
        return Camera(self.target.copy(), self.distance, self.yaw, self.pitch, self.fovy)

    def basis(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(right, up, back) unit vectors; back points from the target towards the camera."""
        cp = math.cos(self.pitch)
        back = np.array([cp * math.sin(self.yaw), math.sin(self.pitch), cp * math.cos(self.yaw)])
        right = np.array([math.cos(self.yaw), 0.0, -math.sin(self.yaw)])
        up = np.cross(back, right)
        return right, up, back

    def eye(self) -> NDArray[np.float64]:
        return np.asarray(self.target, np.float64) + self.distance * self.basis()[2]

    def view(self) -> NDArray[np.float32]:
        return look_at(self.eye(), self.target)

    def projection(self, aspect: float) -> NDArray[np.float32]:
        near = max(0.01, self.distance * 0.02)
        return perspective(self.fovy, aspect, near, self.distance * 20.0 + 50.0)

    def orbit(self, dyaw: float, dpitch: float) -> None:
        self.yaw = (self.yaw + dyaw) % (2 * math.pi)
        self.pitch = float(np.clip(self.pitch + dpitch, math.radians(-85), math.radians(85)))

    def pan(self, dx: float, dy: float) -> None:
        """Move the target in the view plane by (dx, dy) fractions of the view height."""
        right, up, _ = self.basis()
        h = 2.0 * self.distance * math.tan(math.radians(self.fovy) / 2.0)
        self.target = np.asarray(self.target, np.float64) + h * (-dx * right + dy * up)

    def zoom(self, factor: float) -> None:
        self.distance = float(np.clip(self.distance * factor, 0.2, 500.0))


def fit_camera(
    lo: Any,
    hi: Any,
    aspect: float,
    *,
    yaw: float,
    pitch: float = math.radians(15.0),
    fovy: float = 40.0,
    margin: float = 1.08,
) -> Camera:
    """The camera at ``yaw``/``pitch`` nearest to the box centre that sees all 8 box corners.

    For each corner c (relative to the centre) in camera axes (x right, y up, z back), the depth
    is d - z, and the corner is inside the frustum when |x| <= tan(fovx/2) (d - z) and likewise
    for y, so d = max over corners of z + max(|x| / tan(fovx/2), |y| / tan(fovy/2)).
    """
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    cam = Camera(target=0.5 * (lo + hi), distance=1.0, yaw=yaw, pitch=pitch, fovy=fovy)
    right, up, back = cam.basis()
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    ) - cam.target  # (8, 3)
    ty = math.tan(math.radians(fovy) / 2.0) / margin
    tx = ty * aspect
    x, y, z = corners @ right, corners @ up, corners @ back  # (8,) each
    cam.distance = float(max(0.5, np.max(z + np.maximum(np.abs(x) / tx, np.abs(y) / ty))))
    return cam


def default_yaw(seq: MotionSequence) -> float:
    """A three-quarter view: 55 deg off the main direction of travel, or 35 deg off the body's
    front for motions in place."""
    root = seq.root_positions().astype(np.float64)
    xz = root[:, [0, 2]] - root[:, [0, 2]].mean(0)
    extent = np.ptp(root[:, [0, 2]], axis=0) if root.shape[0] > 1 else np.zeros(2)
    if float(np.max(extent)) > 0.5:
        _, _, vt = np.linalg.svd(xz, full_matrices=False)
        d = vt[0]  # main horizontal direction (x, z)
        travel = root[-1, [0, 2]] - root[0, [0, 2]]
        if float(d @ travel) < 0:
            d = -d
        # the camera 55 deg off the direction of travel: the body walks towards it, seen from
        # the side, and stays in view from start to end
        return math.atan2(d[0], d[1]) + math.radians(55.0)
    yaw = 0.0
    if seq.has_body:  # face the body: SMPL faces +Z at rest
        fwd = batch_rodrigues(seq.pose[0, 0]) @ np.array([0.0, 0.0, 1.0], np.float32)
        yaw = math.atan2(float(fwd[0]), float(fwd[2]))
    return yaw + math.radians(35.0)


def whole_motion_camera(seq: MotionSequence, aspect: float, *, yaw: float | None = None) -> Camera:
    """A fixed camera framing the whole motion."""
    lo, hi = seq.bounds()
    lo = lo.copy()
    lo[1] = min(lo[1], seq.floor_height())
    return fit_camera(lo, hi, aspect, yaw=default_yaw(seq) if yaw is None else yaw)


def follow_camera_distance(seq: MotionSequence, aspect: float, yaw: float) -> float:
    """Distance that keeps a 1.4 m x 1.9 m x 1.4 m box around the body in view."""
    floor = seq.floor_height()
    lo = np.array([-0.7, floor, -0.7])
    hi = np.array([0.7, floor + 1.9, 0.7])
    return fit_camera(lo, hi, aspect, yaw=yaw).distance


# --------------------------------------------------------------------------------------------
# GL side
# --------------------------------------------------------------------------------------------


def import_gl():
    """Import PyOpenGL's GL module, or raise MissingDependencyError saying what to install."""
    try:
        from OpenGL import GL
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            f"PyOpenGL is needed for drawing ({exc}); install it with pip install 'smplmocap[viewer]'"
            " or 'smplmocap[render]'"
        ) from exc
    return GL


_LIT_VS = """
#version 120
attribute vec3 a_pos;
attribute vec3 a_nrm;
uniform mat4 u_mvp;
varying vec3 v_nrm;
varying vec3 v_pos;
void main() { v_nrm = a_nrm; v_pos = a_pos; gl_Position = u_mvp * vec4(a_pos, 1.0); }
"""
_LIT_FS = """
#version 120
varying vec3 v_nrm;
varying vec3 v_pos;
uniform vec3 u_color;
uniform vec3 u_eye;
uniform vec3 u_light0;
uniform vec3 u_light1;
void main() {
  vec3 n = normalize(v_nrm);
  vec3 v = normalize(u_eye - v_pos);
  if (dot(n, v) < 0.0) n = -n;
  float d0 = max(dot(n, u_light0), 0.0);
  float d1 = max(dot(n, u_light1), 0.0);
  float hemi = 0.5 + 0.5 * n.y;
  vec3 h = normalize(u_light0 + v);
  float spec = pow(max(dot(n, h), 0.0), 24.0) * 0.12;
  float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.10;
  vec3 c = u_color * (0.22 + 0.18 * hemi + 0.62 * d0 + 0.22 * d1) + vec3(spec + rim);
  gl_FragColor = vec4(c, 1.0);
}
"""
_FLAT_VS = """
#version 120
attribute vec3 a_pos;
attribute vec4 a_col;
uniform mat4 u_mvp;
varying vec4 v_col;
void main() { v_col = a_col; gl_Position = u_mvp * vec4(a_pos, 1.0); }
"""
_FLAT_FS = """
#version 120
varying vec4 v_col;
void main() { gl_FragColor = v_col; }
"""
_FLOOR_VS = """
#version 120
attribute vec3 a_pos;
uniform mat4 u_mvp;
varying vec3 v_pos;
void main() { v_pos = a_pos; gl_Position = u_mvp * vec4(a_pos, 1.0); }
"""
_FLOOR_FS = """
#version 120
varying vec3 v_pos;
uniform vec3 u_center;
uniform float u_radius;
uniform vec3 u_bg;
uniform vec3 u_floor;
float gridline(vec2 p, float spacing) {
  vec2 q = p / spacing;
  vec2 w = fwidth(q);
  vec2 g = abs(fract(q - 0.5) - 0.5) / max(w, vec2(1e-4));
  return 1.0 - min(min(g.x, g.y), 1.0);
}
void main() {
  vec2 p = v_pos.xz;
  float fine = gridline(p, 0.25) * 0.35;
  float major = gridline(p, 1.0) * 0.8;
  vec3 c = mix(u_floor, vec3(0.50, 0.52, 0.55), max(fine, major));
  float r = length(v_pos.xz - u_center.xz) / u_radius;
  gl_FragColor = vec4(mix(c, u_bg, smoothstep(0.55, 1.0, r)), 1.0);
}
"""
_TEX_VS = """
#version 120
attribute vec3 a_pos;
attribute vec4 a_col;
uniform mat4 u_mvp;
varying vec2 v_uv;
void main() { v_uv = a_col.xy; gl_Position = u_mvp * vec4(a_pos, 1.0); }
"""
_TEX_FS = """
#version 120
varying vec2 v_uv;
uniform sampler2D u_tex;
void main() { gl_FragColor = texture2D(u_tex, v_uv); }
"""

#: world-fixed fill light (the key light follows the camera, from its upper left)
LIGHT1 = np.array([-0.6, 0.35, -0.5]) / np.linalg.norm([-0.6, 0.35, -0.5])
#: the shadow's light: nearly overhead so that the shadow sits under the feet as a contact cue
SHADOW_LIGHT = np.array([0.25, 1.0, 0.18]) / np.linalg.norm([0.25, 1.0, 0.18])


def _cleanup_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that GL clean-up may raise once a context is gone (logged, not raised)."""
    from OpenGL import error as gl_error

    return (gl_error.Error, ctypes.ArgumentError, RuntimeError, ValueError, TypeError)


def _compile(GL, vs: str, fs: str, attribs: Sequence[str]) -> int:
    def shader(src: str, kind: int) -> int:
        s = GL.glCreateShader(kind)
        GL.glShaderSource(s, src)
        GL.glCompileShader(s)
        if not GL.glGetShaderiv(s, GL.GL_COMPILE_STATUS):
            msg = GL.glGetShaderInfoLog(s)
            raise DisplayUnavailableError(f"OpenGL shader did not compile: {msg!r}")
        return s

    prog = GL.glCreateProgram()
    shaders = [shader(vs, GL.GL_VERTEX_SHADER), shader(fs, GL.GL_FRAGMENT_SHADER)]
    for s in shaders:
        GL.glAttachShader(prog, s)
    for loc, name in enumerate(attribs):
        GL.glBindAttribLocation(prog, loc, name)
    GL.glLinkProgram(prog)
    if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
        raise DisplayUnavailableError(f"OpenGL program did not link: {GL.glGetProgramInfoLog(prog)!r}")
    for s in shaders:
        GL.glDeleteShader(s)
    return prog


class _Buffer:
    """A GL buffer object that grows as needed and is refilled with glBufferSubData."""

    def __init__(self, GL, target: int) -> None:
        self.GL = GL
        self.target = target
        self.id = int(GL.glGenBuffers(1))
        self.capacity = 0

    def upload(self, data: NDArray) -> None:
        GL = self.GL
        data = np.ascontiguousarray(data)
        GL.glBindBuffer(self.target, self.id)
        if data.nbytes > self.capacity:
            self.capacity = max(data.nbytes, 2 * self.capacity)
            GL.glBufferData(self.target, self.capacity, None, GL.GL_DYNAMIC_DRAW)
        GL.glBufferSubData(self.target, 0, data.nbytes, data)

    def delete(self) -> None:
        try:
            self.GL.glDeleteBuffers(1, [self.id])
        except _cleanup_errors() as exc:  # context already gone
            log.debug("glDeleteBuffers failed: %s", exc)


@dataclass
class DrawOptions:
    """What to draw. Colours are 0..1 RGB."""

    show_mesh: bool = True
    show_skeleton: bool = False
    show_joints: bool = False
    show_floor: bool = True
    show_shadow: bool = True
    body_color: tuple[float, float, float] = BODY_COLOR
    skeleton_color: tuple[float, float, float] = SKELETON_COLOR
    joint_color: tuple[float, float, float] = JOINT_COLOR
    background: tuple[float, float, float] = BACKGROUND_COLOR


def _icosphere() -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    t = (1.0 + 5**0.5) / 2.0
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], np.float64
    )  # fmt: skip
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], np.uint32
    )  # fmt: skip
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32), f


class Scene:
    """GL resources and drawing for one context (window or offscreen). Make the context current
    before creating it, and call :meth:`release` before the context goes away.

    faces : (M, 3) body faces, or None for skeleton-only trials; num_vertices : N.
    """

    def __init__(self, faces: Any = None, num_vertices: int = 0) -> None:
        GL = self.GL = import_gl()
        from OpenGL.raw.GL.VERSION.GL_2_0 import glVertexAttribPointer

        self._raw_attrib_pointer = glVertexAttribPointer
        try:
            self.lit = _compile(GL, _LIT_VS, _LIT_FS, ["a_pos", "a_nrm"])
            self.flat = _compile(GL, _FLAT_VS, _FLAT_FS, ["a_pos", "a_col"])
            self.floorprog = _compile(GL, _FLOOR_VS, _FLOOR_FS, ["a_pos"])
            self.texprog = _compile(GL, _TEX_VS, _TEX_FS, ["a_pos", "a_col"])
        except DisplayUnavailableError:
            raise
        except Exception as exc:
            raise DisplayUnavailableError(f"OpenGL 2.1 shaders are not available: {exc}") from exc
        self._uniforms: dict[tuple[int, str], int] = {}
        self.body_vbo = _Buffer(GL, GL.GL_ARRAY_BUFFER)
        self.body_ebo = _Buffer(GL, GL.GL_ELEMENT_ARRAY_BUFFER)
        self.dyn_vbo = _Buffer(GL, GL.GL_ARRAY_BUFFER)
        self.dyn_ebo = _Buffer(GL, GL.GL_ELEMENT_ARRAY_BUFFER)
        self.num_vertices = int(num_vertices)
        self.num_indices = 0
        if faces is not None:
            f = np.ascontiguousarray(np.asarray(faces, np.uint32))
            self.body_ebo.upload(f)
            self.num_indices = int(f.size)
            self.body_vbo.upload(np.zeros((2, self.num_vertices, 3), np.float32))
        self.sphere_v, self.sphere_f = _icosphere()
        self.floor_y = 0.0
        self.floor_center = np.zeros(3)
        self.floor_radius = 10.0
        self._has_body_data = False

    # -- helpers -------------------------------------------------------------------------
    def _u(self, prog: int, name: str) -> int:
        key = (prog, name)
        loc = self._uniforms.get(key)
        if loc is None:
            loc = self._uniforms[key] = int(self.GL.glGetUniformLocation(prog, name))
        return loc

    def _mat(self, prog: int, name: str, m: NDArray) -> None:
        self.GL.glUniformMatrix4fv(self._u(prog, name), 1, True, np.ascontiguousarray(m, np.float32))

    def _vec3(self, prog: int, name: str, v: Any) -> None:
        self.GL.glUniform3f(self._u(prog, name), *(float(c) for c in v))

    def _attrib(self, loc: int, size: int, stride: int = 0, offset: int = 0) -> None:
        GL = self.GL
        GL.glEnableVertexAttribArray(loc)
        # the raw entry point: PyOpenGL's wrapper keeps the pointer in per-context data, which
        # fails when the context was made by another window system than PyOpenGL's platform
        # (a GLX pygame window under PYOPENGL_PLATFORM=egl, or our EGL context under GLX)
        self._raw_attrib_pointer(loc, size, GL.GL_FLOAT, False, stride, ctypes.c_void_p(offset))

    def draw_flat(
        self,
        mode: int,
        positions: NDArray,
        colors: Any,
        mvp: NDArray,
        indices: NDArray | None = None,
    ) -> None:
        """Unlit primitives. positions (K, 3); colors (K, 4) per vertex or one (4,) RGBA."""
        GL = self.GL
        pos = np.ascontiguousarray(positions, np.float32).reshape(-1, 3)
        if pos.shape[0] == 0:
            return
        col = np.asarray(colors, np.float32)
        GL.glUseProgram(self.flat)
        self._mat(self.flat, "u_mvp", mvp)
        if col.ndim == 2:
            data = np.concatenate([pos, col], axis=1)  # (K, 7)
            self.dyn_vbo.upload(data)
            self._attrib(0, 3, 28, 0)
            self._attrib(1, 4, 28, 12)
        else:
            self.dyn_vbo.upload(pos)
            self._attrib(0, 3)
            GL.glDisableVertexAttribArray(1)
            GL.glVertexAttrib4f(1, *(float(c) for c in col))
        if indices is not None:
            idx = np.ascontiguousarray(indices, np.uint32)
            self.dyn_ebo.upload(idx)
            GL.glDrawElements(mode, idx.size, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))
        else:
            GL.glDrawArrays(mode, 0, pos.shape[0])
        GL.glDisableVertexAttribArray(1)

    def draw_texture(self, tex: int, x: float, y: float, w: float, h: float, mvp: NDArray) -> None:
        """A textured quad (pixel coordinates under ``mvp``; y down, texture row 0 at the top)."""
        GL = self.GL
        data = np.array(
            [[x, y, 0, 0, 0, 0, 0], [x + w, y, 0, 1, 0, 0, 0], [x + w, y + h, 0, 1, 1, 0, 0],
             [x, y + h, 0, 0, 1, 0, 0]], np.float32
        )  # fmt: skip
        GL.glUseProgram(self.texprog)
        self._mat(self.texprog, "u_mvp", mvp)
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glUniform1i(self._u(self.texprog, "u_tex"), 0)
        self.dyn_vbo.upload(data)
        self._attrib(0, 3, 28, 0)
        self._attrib(1, 4, 28, 12)
        GL.glDrawArrays(GL.GL_TRIANGLE_FAN, 0, 4)
        GL.glDisableVertexAttribArray(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)

    # -- scene state ---------------------------------------------------------------------
    def set_floor(self, y: float, center: Any, radius: float) -> None:
        self.floor_y = float(y)
        self.floor_center = np.asarray(center, np.float64)
        self.floor_radius = float(radius)

    def update_body(self, vertices: NDArray[np.float32], normals: NDArray[np.float32]) -> None:
        """Upload one frame's (N, 3) vertices and normals into the body VBO (glBufferSubData)."""
        data = np.empty((2, self.num_vertices, 3), np.float32)  # (2, N, 3): positions, normals
        data[0] = vertices
        data[1] = normals
        self.body_vbo.upload(data)
        self._has_body_data = True

    # -- drawing -------------------------------------------------------------------------
    def draw(
        self,
        camera: Camera,
        width: int,
        height: int,
        frame: FrameData | None,
        options: DrawOptions | None = None,
        *,
        skeleton_parents: Any = None,
        joint_parents: Any = None,
    ) -> None:
        """Draw the 3-D scene into the current framebuffer (viewport 0, 0, width, height)."""
        GL = self.GL
        opt = options or DrawOptions()
        GL.glViewport(0, 0, int(width), int(height))
        GL.glClearColor(*opt.background, 1.0)
        GL.glClearStencil(0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT | GL.GL_STENCIL_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LEQUAL)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glEnable(GL.GL_BLEND)
        GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)
        vp = camera.projection(width / max(height, 1)) @ camera.view()  # (4, 4)
        eye = camera.eye()
        if opt.show_floor:
            self._draw_floor(vp, opt)
        has_body = frame is not None and frame.vertices is not None and self.num_indices > 0
        if has_body and opt.show_mesh and opt.show_shadow:
            assert frame is not None
            self._draw_shadow(vp, frame)
        if has_body and opt.show_mesh:
            GL.glUseProgram(self.lit)
            self._mat(self.lit, "u_mvp", vp)
            self._vec3(self.lit, "u_color", opt.body_color)
            self._vec3(self.lit, "u_eye", eye)
            right, up, back = camera.basis()
            key = -0.45 * right + 0.8 * up + 0.55 * back  # camera-relative key light, upper left
            self._vec3(self.lit, "u_light0", key / np.linalg.norm(key))
            self._vec3(self.lit, "u_light1", LIGHT1)
            self._draw_body_arrays()
        # overlays on top of the body so that retargeting quality is visible at a glance
        GL.glDisable(GL.GL_DEPTH_TEST)
        if frame is not None and opt.show_joints and frame.joints is not None:
            self._draw_stick(vp, frame.joints, joint_parents, opt.joint_color, 0.022, 2.0)
        if frame is not None and opt.show_skeleton and frame.skeleton is not None:
            self._draw_stick(vp, frame.skeleton, skeleton_parents, opt.skeleton_color, 0.018, 3.0)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(0)

    def _draw_body_arrays(self) -> None:
        GL = self.GL
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.body_vbo.id)
        self._attrib(0, 3, 0, 0)
        self._attrib(1, 3, 0, self.num_vertices * 12)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.body_ebo.id)
        GL.glDrawElements(GL.GL_TRIANGLES, self.num_indices, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))
        GL.glDisableVertexAttribArray(1)

    def _draw_floor(self, vp: NDArray, opt: DrawOptions) -> None:
        GL = self.GL
        c, r, y = self.floor_center, self.floor_radius, self.floor_y
        quad = np.array(
            [[c[0] - r, y, c[2] - r], [c[0] + r, y, c[2] - r], [c[0] + r, y, c[2] + r],
             [c[0] - r, y, c[2] + r]], np.float32
        )  # fmt: skip
        GL.glUseProgram(self.floorprog)
        self._mat(self.floorprog, "u_mvp", vp)
        self._vec3(self.floorprog, "u_center", c)
        GL.glUniform1f(self._u(self.floorprog, "u_radius"), r)
        self._vec3(self.floorprog, "u_bg", opt.background)
        self._vec3(self.floorprog, "u_floor", FLOOR_COLOR)
        self.dyn_vbo.upload(quad)
        self._attrib(0, 3)
        GL.glDisableVertexAttribArray(1)
        GL.glDrawArrays(GL.GL_TRIANGLE_FAN, 0, 4)

    def _draw_shadow(self, vp: NDArray, frame: FrameData) -> None:
        """A soft contact blob under the body plus the body flattened onto the floor (stencil
        keeps overlapping triangles from darkening twice)."""
        GL = self.GL
        y = self.floor_y + 0.002
        GL.glDepthMask(False)
        # soft blob: concentric rings fading out, centred under the body's lower half
        v = frame.vertices
        assert v is not None
        low = v[v[:, 1] < (v[:, 1].min() + 0.5)]
        if low.shape[0] == 0:
            low = v
        cx, cz = float(low[:, 0].mean()), float(low[:, 2].mean())
        rx = max(0.25, 0.5 * float(np.ptp(low[:, 0])) + 0.18)
        rz = max(0.25, 0.5 * float(np.ptp(low[:, 2])) + 0.18)
        height = float(v[:, 1].min()) - self.floor_y
        strength = 0.28 * float(np.clip(1.0 - height / 0.6, 0.0, 1.0))
        ang = np.linspace(0, 2 * np.pi, 33)[:-1]
        radii = np.array([0.0, 0.35, 0.7, 1.0])
        alphas = strength * np.exp(-3.0 * radii**2) * (radii < 1.0)
        ring = np.stack([np.cos(ang), np.sin(ang)], -1)  # (32, 2)
        pos = np.zeros((len(radii), 32, 3), np.float32)
        pos[..., 0] = cx + rx * radii[:, None] * ring[:, 0]
        pos[..., 1] = y
        pos[..., 2] = cz + rz * radii[:, None] * ring[:, 1]
        col = np.zeros((len(radii), 32, 4), np.float32)
        col[..., 3] = alphas[:, None]
        idx = []
        for k in range(len(radii) - 1):
            a = k * 32 + np.arange(32)
            b = (k + 1) * 32 + np.arange(32)
            a2, b2 = np.roll(a, -1), np.roll(b, -1)
            idx.append(np.stack([a, b, b2, a, b2, a2], -1).reshape(-1))
        self.draw_flat(GL.GL_TRIANGLES, pos.reshape(-1, 3), col.reshape(-1, 4), vp, np.concatenate(idx))
        # planar projected shadow, each pixel darkened once
        GL.glEnable(GL.GL_STENCIL_TEST)
        GL.glStencilFunc(GL.GL_EQUAL, 0, 0xFF)
        GL.glStencilOp(GL.GL_KEEP, GL.GL_KEEP, GL.GL_INCR)
        GL.glUseProgram(self.flat)
        self._mat(self.flat, "u_mvp", vp @ shadow_matrix(SHADOW_LIGHT, y))
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.body_vbo.id)
        self._attrib(0, 3, 0, 0)
        GL.glDisableVertexAttribArray(1)
        GL.glVertexAttrib4f(1, 0.0, 0.0, 0.0, 0.22 * float(np.clip(1.0 - height / 1.0, 0.0, 1.0)))
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.body_ebo.id)
        GL.glDrawElements(GL.GL_TRIANGLES, self.num_indices, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))
        GL.glDisable(GL.GL_STENCIL_TEST)
        GL.glDepthMask(True)

    def _draw_stick(
        self, vp: NDArray, points: NDArray, parents: Any, color: Any, radius: float, width: float
    ) -> None:
        """Lines from each point to its parent, and a small sphere on every point (unlit)."""
        GL = self.GL
        pts = np.asarray(points, np.float32)  # (K, 3)
        rgba = (*color, 1.0)
        if parents is not None:
            par = np.asarray(parents)
            child = np.nonzero(par >= 0)[0]
            seg = np.stack([pts[par[child]], pts[child]], 1).reshape(-1, 3)  # (2S, 3)
            GL.glLineWidth(width)
            self.draw_flat(GL.GL_LINES, seg, rgba, vp)
            GL.glLineWidth(1.0)
        sv, sf = self.sphere_v, self.sphere_f
        verts = (pts[:, None, :] + radius * sv[None]).reshape(-1, 3)  # (K * 12, 3)
        idx = (sf[None] + (np.arange(pts.shape[0], dtype=np.uint32) * sv.shape[0])[:, None, None])
        self.draw_flat(GL.GL_TRIANGLES, verts, rgba, vp, idx.reshape(-1))

    def read_pixels(self, width: int, height: int) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 of the current read framebuffer, top row first."""
        GL = self.GL
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        raw = GL.glReadPixels(0, 0, int(width), int(height), GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        img = np.frombuffer(raw, np.uint8).reshape(int(height), int(width), 3)
        return np.ascontiguousarray(img[::-1])

    def release(self) -> None:
        GL = self.GL
        for b in (self.body_vbo, self.body_ebo, self.dyn_vbo, self.dyn_ebo):
            b.delete()
        for p in (self.lit, self.flat, self.floorprog, self.texprog):
            try:
                GL.glDeleteProgram(p)
            except _cleanup_errors() as exc:
                log.debug("glDeleteProgram failed: %s", exc)


def prepare_scene(scene: Scene, seq: MotionSequence) -> None:
    """Floor height and size for a sequence."""
    lo, hi = seq.bounds()
    center = 0.5 * (lo + hi)
    radius = 0.5 * float(max(hi[0] - lo[0], hi[2] - lo[2])) + 4.0
    scene.set_floor(seq.floor_height(), center, radius)


# --------------------------------------------------------------------------------------------
# offscreen EGL context
# --------------------------------------------------------------------------------------------


def _prefer_egl_platform() -> None:
    """Ask PyOpenGL for its EGL platform, if OpenGL has not been imported yet in this process."""
    if "OpenGL" not in sys.modules and "PYOPENGL_PLATFORM" not in os.environ:
        os.environ["PYOPENGL_PLATFORM"] = "egl"
        try:  # PyOpenGL reads the variable once, at import; do not leak it to child processes
            import OpenGL.platform  # noqa: F401
        except ImportError:
            pass
        finally:
            os.environ.pop("PYOPENGL_PLATFORM", None)


class OffscreenContext:
    """A surfaceless EGL OpenGL context with a multisampled framebuffer of ``width x height``.

    Works with Mesa (llvmpipe) and no display, and with GPU drivers that ship EGL. Raises
    :class:`DisplayUnavailableError` with a plain explanation when no context can be made.
    EGL is called through ctypes so that this works whichever platform PyOpenGL picked.
    Use as a context manager, or call :meth:`close`. ``SMPLMOCAP_EGL_LIBRARY`` names the EGL
    library to load instead of the system's ``libEGL``.
    """

    _EGL_PLATFORM_SURFACELESS_MESA = 0x31DD
    _EGL_PLATFORM_DEVICE_EXT = 0x313F

    def __init__(self, width: int, height: int, *, samples: int = 4) -> None:
        _prefer_egl_platform()
        self.width, self.height = int(width), int(height)
        self._egl: Any = None
        self._display = None
        self._context = None
        try:
            self._make_context()
        except DisplayUnavailableError:
            raise
        except Exception as exc:  # any ctypes / driver failure
            raise DisplayUnavailableError(
                f"cannot create an offscreen OpenGL context through EGL ({exc}); headless rendering"
                " needs EGL with Mesa (Debian/Ubuntu: apt install libegl1 libegl-mesa0 "
                "libgl1-mesa-dri) or a GPU driver with EGL"
            ) from exc
        try:
            self.GL = import_gl()
            self._make_framebuffer(samples)
        except (DisplayUnavailableError, MissingDependencyError):
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise DisplayUnavailableError(f"OpenGL offscreen framebuffer failed: {exc}") from exc

    def _make_context(self) -> None:
        import ctypes.util

        override = os.environ.get("SMPLMOCAP_EGL_LIBRARY")
        names = [override] if override else [ctypes.util.find_library("EGL"), "libEGL.so.1"]
        egl = None
        for name in names:
            if not name:
                continue
            try:
                egl = ctypes.CDLL(name)
                break
            except OSError:
                continue
        if egl is None:
            raise DisplayUnavailableError(
                f"no EGL library found ({', '.join(n for n in names if n)}); headless rendering "
                "needs EGL (Debian/Ubuntu: apt install libegl1 libegl-mesa0 libgl1-mesa-dri) or a "
                "GPU driver with EGL"
            )
        vp, ci = ctypes.c_void_p, ctypes.c_int
        egl.eglGetProcAddress.restype = vp
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        egl.eglGetDisplay.restype = vp
        egl.eglGetDisplay.argtypes = [vp]
        egl.eglInitialize.argtypes = [vp, ctypes.POINTER(ci), ctypes.POINTER(ci)]
        egl.eglChooseConfig.argtypes = [vp, vp, ctypes.POINTER(vp), ci, ctypes.POINTER(ci)]
        egl.eglBindAPI.argtypes = [ctypes.c_uint]
        egl.eglCreateContext.restype = vp
        egl.eglCreateContext.argtypes = [vp, vp, vp, vp]
        egl.eglMakeCurrent.argtypes = [vp, vp, vp, vp]
        egl.eglDestroyContext.argtypes = [vp, vp]
        egl.eglTerminate.argtypes = [vp]
        egl.eglGetError.restype = ci
        self._egl = egl

        displays = []
        addr = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
        if addr:
            gpd = ctypes.CFUNCTYPE(vp, ctypes.c_uint, vp, vp)(addr)
            d = gpd(self._EGL_PLATFORM_SURFACELESS_MESA, None, None)
            if d:
                displays.append(d)
        d = egl.eglGetDisplay(None)
        if d:
            displays.append(d)
        major, minor = ci(), ci()
        display = None
        for d in displays:
            if egl.eglInitialize(d, ctypes.byref(major), ctypes.byref(minor)):
                display = d
                break
        if display is None:
            raise DisplayUnavailableError(
                f"EGL could not initialise a display (EGL error 0x{egl.eglGetError():x}); headless "
                "rendering needs Mesa's surfaceless EGL or a GPU driver with EGL"
            )
        self._display = display
        EGL_NONE, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT = 0x3038, 0x3033, 0x0001
        EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_OPENGL_API = 0x3040, 0x0008, 0x30A2
        cfg, n = vp(), ci()
        for attrs in (
            (EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE),
            (EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE),
        ):
            arr = (ci * len(attrs))(*attrs)
            if egl.eglChooseConfig(display, arr, ctypes.byref(cfg), 1, ctypes.byref(n)) and n.value:
                break
        else:
            cfg = vp(None)  # EGL_KHR_no_config_context / EGL_MESA_configless_context
        if not egl.eglBindAPI(EGL_OPENGL_API):
            raise DisplayUnavailableError("EGL has no desktop OpenGL API on this machine")
        ctx = egl.eglCreateContext(display, cfg, None, None)
        if not ctx:
            raise DisplayUnavailableError(
                f"EGL could not create an OpenGL context (EGL error 0x{egl.eglGetError():x})"
            )
        self._context = ctx
        if not egl.eglMakeCurrent(display, None, None, ctx):
            raise DisplayUnavailableError(
                f"EGL could not make a surfaceless context current (0x{egl.eglGetError():x})"
            )

    def _make_framebuffer(self, samples: int) -> None:
        GL = self.GL
        w, h = self.width, self.height
        max_samples = int(GL.glGetIntegerv(GL.GL_MAX_SAMPLES))
        self.samples = int(min(samples, max_samples)) if samples > 1 else 0
        self._rbs: list[int] = []

        def rb(fmt: int, n: int) -> int:
            r = int(GL.glGenRenderbuffers(1))
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r)
            if n:
                GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, n, fmt, w, h)
            else:
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, w, h)
            self._rbs.append(r)
            return r

        self.fbo = int(GL.glGenFramebuffers(1))
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, rb(GL.GL_RGBA8, self.samples)
        )
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER,
            GL.GL_DEPTH_STENCIL_ATTACHMENT,
            GL.GL_RENDERBUFFER,
            rb(GL.GL_DEPTH24_STENCIL8, self.samples),
        )
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise DisplayUnavailableError("OpenGL offscreen framebuffer is incomplete")
        self.resolve_fbo = self.fbo
        if self.samples:
            self.resolve_fbo = int(GL.glGenFramebuffers(1))
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.resolve_fbo)
            GL.glFramebufferRenderbuffer(
                GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, rb(GL.GL_RGBA8, 0)
            )
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)

    def begin(self) -> None:
        """Bind the (multisampled) framebuffer for drawing."""
        self.GL.glBindFramebuffer(self.GL.GL_FRAMEBUFFER, self.fbo)

    def read(self, scene: Scene) -> NDArray[np.uint8]:
        """Resolve the multisampled image and read it: (H, W, 3) uint8, top row first."""
        GL = self.GL
        if self.resolve_fbo != self.fbo:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.fbo)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self.resolve_fbo)
            w, h = self.width, self.height
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.resolve_fbo)
        img = scene.read_pixels(self.width, self.height)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        return img

    def close(self) -> None:
        egl = self._egl
        if egl is None:
            return
        try:
            if self._context is not None and hasattr(self, "GL"):
                GL = self.GL
                GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
                for f in {getattr(self, "fbo", 0), getattr(self, "resolve_fbo", 0)} - {0}:
                    GL.glDeleteFramebuffers(1, [f])
                if getattr(self, "_rbs", None):
                    GL.glDeleteRenderbuffers(len(self._rbs), self._rbs)
        except _cleanup_errors() as exc:
            log.debug("offscreen framebuffer cleanup failed: %s", exc)
        if self._display:
            egl.eglMakeCurrent(self._display, None, None, None)
            if self._context:
                egl.eglDestroyContext(self._display, self._context)
        self._egl = None
        self._context = None

    def __enter__(self) -> OffscreenContext:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# headless rendering
# --------------------------------------------------------------------------------------------


def parse_frames(spec: str | None) -> slice:
    """``"START:STOP[:STEP]"`` (capture frames, Python slice rules, parts may be empty) -> slice.

    The exporters' parser (:func:`smplmocap.export.parse_frames`); errors are
    :class:`~smplmocap.export.ExportError` (a ``ValueError``) naming ``--frames``.
    """
    from ._export_util import parse_frames as parse

    return parse(spec, name="--frames")


def output_frame_indices(
    num_frames: int, capture_fps: float, out_fps: float | None, frames: slice | None = None
) -> NDArray[np.int64]:
    """Capture frame index of every output frame.

    Without a STEP in ``frames``, capture time is resampled to ``out_fps``: output frame k shows
    time t_k = t_start + k / out_fps, i.e. capture frame start + round(k * capture_fps / out_fps),
    for every t_k before the stop frame. With a STEP, every STEP-th capture frame is taken.
    """
    sl = frames if frames is not None else slice(None)
    start, stop, step = sl.indices(num_frames)
    if sl.step is not None or out_fps is None:
        return np.arange(start, stop, step, dtype=np.int64)
    if stop <= start:
        return np.zeros(0, np.int64)
    ratio = capture_fps / float(out_fps)
    count = math.ceil((stop - start) / ratio - 1e-9)
    idx = start + np.round(np.arange(count) * ratio).astype(np.int64)
    return idx[idx < stop]


def _caption(images: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    """Burn ``text`` into the bottom-left corner of an (H, W, 3) image (PIL, comes with imageio)."""
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:  # pragma: no cover
        return images
    h = images.shape[0]
    size = max(12, h // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # old Pillow
        font = ImageFont.load_default()
    im = Image.fromarray(images)
    d = ImageDraw.Draw(im)
    x, y = size // 2, h - size - size // 2
    d.text((x, y), text, fill=(40, 40, 40), font=font)
    return np.asarray(im)


def iter_frames(
    smpl_motion: Any = None,
    model: Any = None,
    *,
    size: tuple[int, int] = (640, 480),
    fps: float | None = 30.0,
    frames: slice | str | None = None,
    camera: str = "orbit",
    skeleton: bool = False,
    skeleton_positions: Any = None,
    skeleton_parents: Any = None,
    joints: bool = False,
    caption: str | None = None,
    sequence: MotionSequence | None = None,
    samples: int = 4,
) -> Iterator[NDArray[np.uint8]]:
    """Render offscreen, one (H, W, 3) uint8 image at a time (for long trials).

    smpl_motion : :class:`~smplmocap.smpl_motion.SMPLMotion` (or None with skeleton positions).
    model : body model it was retargeted to; None = the bundled stand-in body.
    size : (width, height) pixels. fps : output frame rate; capture time is resampled to it
    (None: every capture frame). frames : capture-frame slice or ``"START:STOP[:STEP]"``.
    camera : ``"orbit"`` (turns around the whole motion), ``"follow"`` (tracks the body) or
    ``"fixed"`` (whole motion, still). skeleton / joints : draw the ASF skeleton / SMPL joints
    (skeleton needs ``skeleton_positions`` (F, B, 3) m and ``skeleton_parents`` (B,)).
    caption : text burned into every frame; default "stand-in body (not SMPL)" for the bundled
    body and nothing otherwise.
    """
    if camera not in ("orbit", "follow", "fixed"):
        raise ValueError(f"camera must be 'orbit', 'follow' or 'fixed', not {camera!r}")
    seq = sequence or MotionSequence(
        smpl_motion, model, skeleton_positions=skeleton_positions, skeleton_parents=skeleton_parents
    )
    if skeleton and seq.skeleton_positions is None:
        raise ValueError(
            "skeleton=True needs skeleton_positions (F, B, 3) and skeleton_parents (B,), e.g. from "
            "smplmocap.forward_kinematics, or sequence=load_trial(asf, amc).sequence"
        )
    if isinstance(frames, str):
        frames = parse_frames(frames)
    idx = output_frame_indices(seq.num_frames, seq.fps, fps, frames)
    if caption is None and seq.has_body and seq.is_standin:
        caption = STANDIN_CAPTION
    w, h = int(size[0]), int(size[1])
    if w < 16 or h < 16:
        raise ValueError(f"size {w}x{h} is too small")
    aspect = w / h
    yaw0 = default_yaw(seq)
    fixed = whole_motion_camera(seq, aspect, yaw=yaw0)
    if camera == "orbit":  # the whole motion must stay in view from every angle
        dist = max(whole_motion_camera(seq, aspect, yaw=yaw0 + a).distance
                   for a in np.linspace(0, 2 * np.pi, 16, endpoint=False))  # fmt: skip
        fixed.distance = dist
    targets = seq.follow_targets() if camera == "follow" else None
    follow_dist = follow_camera_distance(seq, aspect, yaw0) if camera == "follow" else 0.0
    opts = DrawOptions(show_skeleton=skeleton, show_joints=joints)
    out_fps = fps or seq.fps
    with OffscreenContext(w, h, samples=samples) as ctx:
        scene = Scene(seq.faces, seq.poser.num_vertices if seq.poser else 0)
        prepare_scene(scene, seq)
        try:
            for k, i in enumerate(idx):
                cam = fixed.copy()
                if camera == "orbit":
                    cam.yaw = yaw0 + 2 * math.pi * (k / out_fps) / 12.0  # one turn per 12 s
                elif camera == "follow":
                    cam.target = targets[i].copy()  # type: ignore[index]
                    cam.distance = follow_dist
                fd = seq.frame(int(i))
                if fd.vertices is not None and fd.normals is not None:
                    scene.update_body(fd.vertices, fd.normals)
                ctx.begin()
                scene.draw(cam, w, h, fd, opts, skeleton_parents=seq.skeleton_parents,
                           joint_parents=seq.poser.parents if seq.poser else None)  # fmt: skip
                img = ctx.read(scene)
                if caption:
                    img = _caption(img, caption)
                yield img
        finally:
            scene.release()


def render_frames(
    smpl_motion: Any = None, model: Any = None, *, lazy: bool = False, **kwargs: Any
) -> NDArray[np.uint8] | Iterator[NDArray[np.uint8]]:
    """Render a motion offscreen: (F, H, W, 3) uint8 images (or an iterator with ``lazy=True``).

    For notebooks::

        frames = smplmocap.render_frames(smpl, size=(480, 360), fps=30, frames="0:240")

    Keyword arguments are those of :func:`iter_frames` (size, fps, frames, camera, skeleton,
    skeleton_positions, skeleton_parents, joints, caption). Long trials: pass ``lazy=True`` to
    get one frame at a time instead of holding F x H x W x 3 bytes.
    """
    it = iter_frames(smpl_motion, model, **kwargs)
    if lazy:
        return it
    imgs = list(it)
    if not imgs:
        w, h = kwargs.get("size", (640, 480))
        return np.zeros((0, int(h), int(w), 3), np.uint8)
    return np.stack(imgs)
