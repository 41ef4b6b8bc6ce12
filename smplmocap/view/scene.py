"""What is drawn, frame by frame, with no GL: the data layer of the window and the renderer.

- :class:`MotionSequence` holds a trial's parameters (pose, trans, optional source-skeleton
  joint positions) and makes frame ``i`` (:class:`FrameData`) on demand with a small bounded
  cache; nothing F x N is ever stored. :meth:`MotionSequence.from_trial` takes a
  :class:`smplmocap.pipeline.Trial`.
- :class:`BodyPoser` poses one frame of an SMPL body fast for fixed betas.
- :class:`Camera` (an orbit camera), :func:`fit_camera`, the default cameras
  (:func:`whole_motion_camera`, :func:`follow_camera_distance`, :func:`render_cameras`) and the
  floor (:func:`floor_layout`).
- :class:`DrawOptions`: what to draw and in which colours.

Coordinates: Y-up, metres. Matrices are NumPy (4, 4) float32, row-major, column vectors
(``p_clip = P @ V @ p``); GL code uploads them with ``transpose=True``.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..body.body_match import match_motion
from ..errors import RenderError
from ..smpl_model import (
    SMPLModel,
    batch_rodrigues,
    face_vertex_matrix,
    single_threaded_blas,
    vertex_normals,
)

log = logging.getLogger(__name__)

__all__ = [
    "BACKGROUND_COLOR",
    "BODY_COLOR",
    "FLOOR_COLOR",
    "JOINT_COLOR",
    "SKELETON_COLOR",
    "STANDIN_CAPTION",
    "BodyPoser",
    "Camera",
    "DrawOptions",
    "FrameData",
    "MotionSequence",
    "check_rate",
    "default_yaw",
    "fit_camera",
    "floor_layout",
    "follow_camera_distance",
    "look_at",
    "ortho",
    "perspective",
    "render_cameras",
    "shadow_matrix",
    "vertex_normals",
    "whole_motion_camera",
]

STANDIN_CAPTION = "stand-in body (not SMPL)"


#: colours, linear 0..1 RGB. The overlays are drawn unlit so their pixels have exactly this colour.
BODY_COLOR = (0.80, 0.56, 0.42)
SKELETON_COLOR = (0.05, 0.80, 0.20)
JOINT_COLOR = (0.90, 0.10, 0.60)
BACKGROUND_COLOR = (0.86, 0.89, 0.93)
FLOOR_COLOR = (0.80, 0.80, 0.78)


# --------------------------------------------------------------------------------------------
# matrices (pure functions)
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
# posing one frame fast, and a sequence with a bounded cache
# --------------------------------------------------------------------------------------------


class BodyPoser:
    """Poses single frames of one :class:`~smplmocap.smpl_model.SMPLModel` for fixed betas (the
    viewer's hot path); results equal ``model.forward(pose, betas, trans)``.

    The math is :meth:`SMPLModel.pose_frame <smplmocap.smpl_model.SMPLModel.pose_frame>` (it
    caches the shaped template and rest joints for the betas) and
    :func:`smplmocap.smpl_model.vertex_normals`. This class adds what a viewer needs around
    them: the betas fixed once (truncated / zero-padded to the model's B), the faces as uint32
    for GL, the vertex-face incidence matrix built once, float32 output, and OpenBLAS held
    single-threaded during the frame: on a busy machine with few cores, waking its thread pool
    for the two small products costs several times more than the products themselves.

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
        self.rest_joints = np.asarray(model.rest_joints(b), np.float32)  # (J, 3) metres
        self.num_vertices = int(model.num_vertices)
        self.parents = np.array(model.parents, np.int64)  # (J,)
        self.num_joints = self.parents.shape[0]
        self.faces = np.ascontiguousarray(np.asarray(model.faces, np.uint32))  # (M, 3)
        self.incidence = face_vertex_matrix(self.faces, self.num_vertices, dtype=np.float32)  # (N, M)

    def pose(
        self, rotvecs: Any, trans: Any = None, expression: Any = None
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """One frame. rotvecs : (J, 3) radians, the model's J joints (24, 52 or 55); trans : (3,)
        metres; expression : (E,) SMPL-X expression coefficients or None.

        Returns vertices (N, 3) float32 and joints (J, 3) float32 (posed, translated).
        """
        with single_threaded_blas():
            verts, joints = self.model.pose_frame(rotvecs, self.betas, trans, expression=expression)
        return verts.astype(np.float32, copy=False), joints.astype(np.float32, copy=False)

    def normals(self, vertices: NDArray[np.float32]) -> NDArray[np.float32]:
        """(N, 3) unit vertex normals of posed vertices."""
        v = np.asarray(vertices, np.float32)
        return vertex_normals(v, self.faces, incidence=self.incidence)


@dataclass(frozen=True, repr=False)
class FrameData:
    """Everything drawn for one frame (all metres, Y-up).

    vertices, normals : (N, 3) float32 or None (no body); joints : (J, 3) float32 body-model
    joints or None; skeleton : (B, 3) float32 ASF bone end points or None.
    """

    index: int
    vertices: NDArray[np.float32] | None
    normals: NDArray[np.float32] | None
    joints: NDArray[np.float32] | None
    skeleton: NDArray[np.float32] | None

    def __repr__(self) -> str:
        n = 0 if self.vertices is None else self.vertices.shape[0]
        return f"FrameData(index={self.index}, vertices={n})"


def check_rate(value: Any, name: str = "frame rate") -> float:
    """``value`` as a float frame rate, or :class:`RenderError` unless it is finite and above 0."""
    try:
        rate = float(value)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise RenderError(f"{name} must be finite and above 0 (got {value!r})")
    return rate


def _check_finite(values: NDArray[Any], what: str) -> None:
    """:class:`RenderError` naming the first frame (axis 0) of ``values`` that holds NaN or inf.

    Drawing a non-finite pose would fail deep inside the posing (or draw garbage); it is refused
    when the sequence is made, before any window, context or output file exists.
    """
    bad = ~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)
    if bad.any():
        raise RenderError(
            f"{what} holds NaN or infinite values ({int(bad.sum())} frames, the first is frame "
            f"{int(np.argmax(bad))})"
        )


class MotionSequence:
    """A trial to draw: SMPL parameters and/or ASF joint positions, frames made on demand.

    smpl_motion : :class:`smplmocap.body.smpl_motion.SMPLMotion` (pose (F, J, 3) for the model's J
        joints, trans (F, 3), Y-up; an SMPL-X expression (F, E) is posed with it) or None for a
        skeleton-only trial. A stored motion of another family or up axis is first fitted to the
        model (:func:`smplmocap.body.body_match.match_motion`; ``notes`` then says what differs).
    model : the body model the motion is for (None: the bundled stand-in body).
    skeleton_positions : (F, B, 3) metres, ASF bone far ends from ``forward_kinematics``, or None.
    skeleton_parents : (B,) int, parent bone of each, -1 for the root.
    fps : frame rate; default the motion's own (120 Hz for CMU).
    cache_size : at most this many posed frames are kept (least recently used dropped).
    floor : metres, the height of the floor the motion stands on; None: a grounded capture's
        own (the plane of its foot contacts, ``smpl_motion.extra["floor"]``), else found from the
        motion (:meth:`floor_height`).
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
        floor: float | None = None,
    ) -> None:
        self.smpl_motion = smpl_motion
        self.poser: BodyPoser | None = None
        self.model = None
        self.expression: NDArray[np.float32] | None = None  # (F, E) SMPL-X only
        #: what differs between a stored motion and what is drawn (see match_motion)
        self.notes: tuple[str, ...] = ()
        if smpl_motion is not None:
            if model is None:
                model = SMPLModel.load(None, num_betas=None)  # the bundled stand-in body
            self.model = model
            shape = np.shape(smpl_motion.pose)
            if shape[1:] != (model.num_joints, 3) or getattr(smpl_motion, "up", "y") != "y":
                # a stored motion of another layout; imported here: scene loads no reader at
                # import (body_match -> smpl_motion -> asf_amc; tests/test_render.py)
                matched = match_motion(smpl_motion, model)
                smpl_motion, self.notes = matched.motion, matched.notes
            self.smpl_motion = smpl_motion
            self.pose = np.asarray(smpl_motion.pose, np.float32).reshape(
                smpl_motion.pose.shape[0], -1, 3
            )  # (F, J, 3)
            self.trans = np.asarray(smpl_motion.trans, np.float32)  # (F, 3)
            _check_finite(self.pose, "SMPL motion: pose")
            _check_finite(self.trans, "SMPL motion: trans")
            expr = getattr(smpl_motion, "expression", None)
            self.expression = None if expr is None or model.expr_dirs is None else np.asarray(expr, np.float32)
            if self.expression is not None:
                _check_finite(self.expression, "SMPL motion: expression")
            betas = np.asarray(smpl_motion.betas, np.float64)
            if not np.isfinite(betas).all():
                raise RenderError("SMPL motion: betas hold NaN or infinite values")
            self.poser = BodyPoser(model, smpl_motion.betas)
        self.skeleton_positions = (
            None if skeleton_positions is None else np.asarray(skeleton_positions, np.float32)
        )
        if self.skeleton_positions is not None:
            _check_finite(self.skeleton_positions, "skeleton positions")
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
            fps = getattr(smpl_motion, "fps", None)
        self.fps = check_rate(120.0 if fps is None else fps, "frame rate")
        self.cache_size = max(1, int(cache_size))
        self._cache: OrderedDict[int, FrameData] = OrderedDict()
        self._bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        if floor is None and smpl_motion is not None:  # a grounded capture knows its floor
            floor = getattr(smpl_motion, "extra", {}).get("floor")
        self._floor: float | None = None if floor is None else float(floor)

    @classmethod
    def from_trial(cls, trial: Any, *, cache_size: int = 8) -> MotionSequence:
        """The sequence of a :class:`smplmocap.pipeline.Trial`: its body (if it was retargeted),
        its source skeleton's joint positions and its capture rate."""
        capture = trial.motion  # the source Capture; None for a stored motion (.npz)
        floor = None
        if trial.smpl is not None and capture is not None:  # a capture: its own floor
            floor = trial.smpl.extra.get("floor")
        return cls(
            trial.smpl, trial.model if trial.smpl is not None else None,
            skeleton_positions=trial.skeleton_positions,
            skeleton_parents=None if capture is None else capture.rig.parents,
            fps=trial.fps, cache_size=cache_size, floor=floor,
        )  # fmt: skip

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
            verts, joints = self._posed(i)
            nrm = self.poser.normals(verts)
        skel = None if self.skeleton_positions is None else self.skeleton_positions[i]
        fd = FrameData(i, verts, nrm, joints, skel)
        self._cache[i] = fd
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return fd

    def _posed(self, i: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Vertices (N, 3) and joints (J, 3) of frame ``i`` (with its expression, if any)."""
        assert self.poser is not None
        expr = None if self.expression is None else self.expression[i]
        return self.poser.pose(self.pose[i], self.trans[i], expr)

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
                    v, _ = self._posed(i)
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

        Given (``floor=``, a capture's own floor): that. Otherwise the contact level is the 10th percentile over (sampled) frames of each frame's lowest
        vertex (or ASF bone end), so that a foot dipping below the floor in a few frames, or a
        jump, does not move it. Captures whose contact level is within 10 cm of y = 0 (CMU's
        floor) get the floor at exactly 0, so feet that sink or float show as they are;
        others (a different origin) get the floor at their contact level.
        """
        if self._floor is None:
            if self.poser is not None:
                lows = [
                    float(self._posed(i)[0][:, 1].min())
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
# cameras, floor, options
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


def floor_layout(seq: MotionSequence) -> tuple[float, NDArray[np.float64], float]:
    """(height m, centre (3,), half size m) of the square floor drawn under the whole motion."""
    lo, hi = seq.bounds()
    center = 0.5 * (lo + hi)
    radius = 0.5 * float(max(hi[0] - lo[0], hi[2] - lo[2])) + 4.0
    return seq.floor_height(), center, radius


def render_cameras(
    seq: MotionSequence, frames: NDArray[np.int64], aspect: float, mode: str, out_fps: float
) -> list[Camera]:
    """The camera of each output frame showing capture frame ``frames[k]``.

    mode : ``"orbit"`` (one turn around the whole motion per 12 s of output, far enough to keep
    it in view from every angle), ``"follow"`` (tracks the smoothed root path) or ``"fixed"``.
    """
    if mode not in ("orbit", "follow", "fixed"):
        raise ValueError(f"camera must be 'orbit', 'follow' or 'fixed', not {mode!r}")
    yaw0 = default_yaw(seq)
    fixed = whole_motion_camera(seq, aspect, yaw=yaw0)
    if mode == "orbit":  # the whole motion must stay in view from every angle
        fixed.distance = max(whole_motion_camera(seq, aspect, yaw=yaw0 + a).distance
                             for a in np.linspace(0, 2 * np.pi, 16, endpoint=False))  # fmt: skip
    targets = seq.follow_targets() if mode == "follow" else None
    follow_dist = follow_camera_distance(seq, aspect, yaw0) if mode == "follow" else 0.0
    cams = []
    for k, i in enumerate(frames):
        cam = fixed.copy()
        if mode == "orbit":
            cam.yaw = yaw0 + 2 * math.pi * (k / out_fps) / 12.0
        elif targets is not None:
            cam.target = targets[i].copy()
            cam.distance = follow_dist
        cams.append(cam)
    return cams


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


