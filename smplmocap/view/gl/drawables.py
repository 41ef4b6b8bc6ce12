"""Things drawn in the 3-D scene, each owning its GPU buffers.

Lifecycle (the same for every drawable): construct with plain data (no GL);
``make_renderable(GL, programs)`` once a context is current; ``update(...)`` with new data any
time, which only marks the drawable ``dirty``; ``render(view)`` uploads what is dirty and draws;
``release()`` before the context goes away.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..scene import FLOOR_COLOR, Camera, shadow_matrix
from .buffers import Buffer, FlatGeometry, vertex_attrib
from .shaders import Program

__all__ = ["LIGHT1", "SHADOW_LIGHT", "BodyMesh", "ContactMarks", "Drawable", "Floor", "Shadow", "StickFigure",
           "View", "contact_disc"]

#: world-fixed fill light (the key light follows the camera, from its upper left)
LIGHT1 = np.array([-0.6, 0.35, -0.5]) / np.linalg.norm([-0.6, 0.35, -0.5])
#: the shadow's light: nearly overhead so that the shadow sits under the feet as a contact cue
SHADOW_LIGHT = np.array([0.25, 1.0, 0.18]) / np.linalg.norm([0.25, 1.0, 0.18])


@dataclass(frozen=True, repr=False)
class View:
    """One draw's camera: vp (4, 4) = projection @ view, and the camera it came from."""

    camera: Camera
    vp: NDArray[np.float32]
    width: int
    height: int

    @classmethod
    def of(cls, camera: Camera, width: int, height: int) -> View:
        vp = camera.projection(width / max(height, 1)) @ camera.view()
        return cls(camera, vp, int(width), int(height))

    def __repr__(self) -> str:
        return f"View({self.width}x{self.height})"


class Drawable:
    """Base: ``GL`` and ``programs`` are set by :meth:`make_renderable`."""

    def __init__(self) -> None:
        self.GL: Any = None
        self.programs: dict[str, Program] = {}
        self.dirty = True

    @property
    def is_renderable(self) -> bool:
        return self.GL is not None

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        self.GL, self.programs = GL, programs
        self.dirty = True

    def render(self, view: View) -> None:
        raise NotImplementedError

    def release(self) -> None:
        self.GL = None


class BodyMesh(Drawable):
    """The lit body: (M, 3) faces uploaded once, one frame's vertices and normals per update.

    The vertex buffer holds (2, N, 3) float32: N positions, then N normals.
    """

    def __init__(self, faces: NDArray, num_vertices: int, color: Any) -> None:
        super().__init__()
        self.faces = np.ascontiguousarray(np.asarray(faces, np.uint32))
        self.num_vertices = int(num_vertices)
        self.num_indices = int(self.faces.size)
        self.color = tuple(color)
        self._data = np.zeros((2, self.num_vertices, 3), np.float32)
        self.key: Any = None

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.vbo = Buffer(GL, GL.GL_ARRAY_BUFFER)
        self.ebo = Buffer(GL, GL.GL_ELEMENT_ARRAY_BUFFER)
        self.ebo.upload(self.faces)
        self.key = None

    def update(self, vertices: NDArray, normals: NDArray, key: Any = None) -> None:
        """New (N, 3) vertices and normals. ``key`` (e.g. the FrameData they came from): the
        same object as last time skips the copy and the upload."""
        if key is not None and key is self.key:
            return
        self._data[0] = vertices
        self._data[1] = normals
        self.key = key
        self.dirty = True

    def upload(self) -> None:
        """Send the staged frame to the GPU now (glBufferSubData), if it changed."""
        if self.dirty:
            self.vbo.upload(self._data)
            self.dirty = False

    def render(self, view: View) -> None:
        self.upload()
        lit = self.programs["lit"]
        lit.use()
        lit.set_mat4("u_mvp", view.vp)
        lit.set_vec3("u_color", self.color)
        lit.set_vec3("u_eye", view.camera.eye())
        right, up, back = view.camera.basis()
        key = -0.45 * right + 0.8 * up + 0.55 * back  # camera-relative key light, upper left
        lit.set_vec3("u_light0", key / np.linalg.norm(key))
        lit.set_vec3("u_light1", LIGHT1)
        GL = self.GL
        self.vbo.bind()
        vertex_attrib(GL, 0, 3, 0, 0)
        vertex_attrib(GL, 1, 3, 0, self.num_vertices * 12)
        self.draw_triangles()
        GL.glDisableVertexAttribArray(1)

    def bind_positions(self) -> None:
        """Attribute 0 = the body's positions (for programs that only need those)."""
        self.upload()
        self.vbo.bind()
        vertex_attrib(self.GL, 0, 3, 0, 0)

    def draw_triangles(self) -> None:
        GL = self.GL
        self.ebo.bind()
        GL.glDrawElements(GL.GL_TRIANGLES, self.num_indices, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))

    def release(self) -> None:
        if self.is_renderable:
            self.vbo.release()
            self.ebo.release()
        super().release()


class Floor(Drawable):
    """A square grid floor at height ``y`` around ``center``, fading into the background."""

    def __init__(self, y: float, center: Any, radius: float, background: Any) -> None:
        super().__init__()
        self.y, self.center, self.radius = float(y), np.asarray(center, np.float64), float(radius)
        self.background = tuple(background)

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.vbo = Buffer(GL, GL.GL_ARRAY_BUFFER)

    def update(self, y: float, center: Any, radius: float) -> None:
        self.y, self.center, self.radius = float(y), np.asarray(center, np.float64), float(radius)
        self.dirty = True

    def render(self, view: View) -> None:
        GL = self.GL
        c, r, y = self.center, self.radius, self.y
        if self.dirty:
            quad = np.array(
                [[c[0] - r, y, c[2] - r], [c[0] + r, y, c[2] - r], [c[0] + r, y, c[2] + r],
                 [c[0] - r, y, c[2] + r]], np.float32
            )  # fmt: skip
            self.vbo.upload(quad)
            self.dirty = False
        prog = self.programs["floor"]
        prog.use()
        prog.set_mat4("u_mvp", view.vp)
        prog.set_vec3("u_center", c)
        prog.set_float("u_radius", r)
        prog.set_vec3("u_bg", self.background)
        prog.set_vec3("u_floor", FLOOR_COLOR)
        self.vbo.bind()
        vertex_attrib(GL, 0, 3)
        GL.glDisableVertexAttribArray(1)
        GL.glDrawArrays(GL.GL_TRIANGLE_FAN, 0, 4)

    def release(self) -> None:
        if self.is_renderable:
            self.vbo.release()
        super().release()


def contact_blob(
    vertices: NDArray, y: float, floor_y: float
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]:
    """A soft shadow blob under the body's lower half: concentric rings fading out.

    Returns positions (4 * 32, 3), RGBA (4 * 32, 4) and triangle indices; darker the nearer the
    lowest vertex is to the floor.
    """
    v = vertices
    low = v[v[:, 1] < (v[:, 1].min() + 0.5)]
    if low.shape[0] == 0:
        low = v
    cx, cz = float(low[:, 0].mean()), float(low[:, 2].mean())
    rx = max(0.25, 0.5 * float(np.ptp(low[:, 0])) + 0.18)
    rz = max(0.25, 0.5 * float(np.ptp(low[:, 2])) + 0.18)
    height = float(v[:, 1].min()) - floor_y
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
    return pos.reshape(-1, 3), col.reshape(-1, 4), np.concatenate(idx)


class Shadow(Drawable):
    """The body's shadow on the floor: a soft contact blob plus the body flattened along
    :data:`SHADOW_LIGHT` (the stencil keeps overlapping triangles from darkening twice).
    Draws from the :class:`BodyMesh`'s buffers; ``update`` takes the same frame's vertices."""

    def __init__(self, body: BodyMesh, floor: Floor) -> None:
        super().__init__()
        self.body, self.floor = body, floor
        self.vertices: NDArray | None = None

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.blob = FlatGeometry(GL)

    def update(self, vertices: NDArray) -> None:
        self.vertices = vertices
        self.dirty = True

    def render(self, view: View) -> None:
        if self.vertices is None:
            return
        GL = self.GL
        flat = self.programs["flat"]
        y = self.floor.y + 0.002
        GL.glDepthMask(False)
        pos, col, idx = contact_blob(self.vertices, y, self.floor.y)
        self.blob.draw(flat, GL.GL_TRIANGLES, pos, col, view.vp, idx)
        height = float(self.vertices[:, 1].min()) - self.floor.y
        GL.glEnable(GL.GL_STENCIL_TEST)
        GL.glStencilFunc(GL.GL_EQUAL, 0, 0xFF)
        GL.glStencilOp(GL.GL_KEEP, GL.GL_KEEP, GL.GL_INCR)
        flat.use()
        flat.set_mat4("u_mvp", view.vp @ shadow_matrix(SHADOW_LIGHT, y))
        self.body.bind_positions()
        GL.glDisableVertexAttribArray(1)
        GL.glVertexAttrib4f(1, 0.0, 0.0, 0.0, 0.22 * float(np.clip(1.0 - height / 1.0, 0.0, 1.0)))
        self.body.draw_triangles()
        GL.glDisable(GL.GL_STENCIL_TEST)
        GL.glDepthMask(True)
        self.dirty = False

    def release(self) -> None:
        if self.is_renderable:
            self.blob.release()
        super().release()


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


class StickFigure(Drawable):
    """Joints as small unlit spheres, with lines from each joint to its parent (unlit, so their
    pixels have exactly ``color``).

    parents : (K,) int, -1 for a root, or None for joints only. ``update`` takes (K, 3) points.
    """

    _SPHERE = _icosphere()

    def __init__(self, parents: Any, color: Any, radius: float, width: float) -> None:
        super().__init__()
        self.parents = None if parents is None else np.asarray(parents)
        self.color, self.radius, self.width = tuple(color), float(radius), float(width)
        self.points: NDArray[np.float32] | None = None

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.geometry = FlatGeometry(GL)

    def update(self, points: NDArray) -> None:
        self.points = np.asarray(points, np.float32)  # (K, 3)
        self.dirty = True

    def render(self, view: View) -> None:
        if self.points is None:
            return
        GL = self.GL
        flat = self.programs["flat"]
        pts = self.points
        rgba = (*self.color, 1.0)
        if self.parents is not None:
            par = self.parents
            child = np.nonzero(par >= 0)[0]
            seg = np.stack([pts[par[child]], pts[child]], 1).reshape(-1, 3)  # (2S, 3)
            GL.glLineWidth(self.width)
            self.geometry.draw(flat, GL.GL_LINES, seg, rgba, view.vp)
            GL.glLineWidth(1.0)
        sv, sf = self._SPHERE
        verts = (pts[:, None, :] + self.radius * sv[None]).reshape(-1, 3)  # (K * 12, 3)
        idx = sf[None] + (np.arange(pts.shape[0], dtype=np.uint32) * sv.shape[0])[:, None, None]
        self.geometry.draw(flat, GL.GL_TRIANGLES, verts, rgba, view.vp, idx.reshape(-1))
        self.dirty = False

    def release(self) -> None:
        if self.is_renderable:
            self.geometry.release()
        super().release()


#: colours of the contact marks (left foot blue, right foot violet): apart from the body, the
#: skeleton's green and the joints' magenta
CONTACT_COLORS = ((0.15, 0.45, 0.95), (0.50, 0.20, 0.80))


def contact_disc(centre: Any, y: float, radius: float, segments: int = 32) -> NDArray[np.float32]:
    """(segments + 2, 3) a triangle fan of a flat disc at height ``y`` under ``centre`` (x, z)."""
    ang = np.linspace(0, 2 * np.pi, segments + 1)
    c = np.asarray(centre, np.float64)
    pts = np.zeros((segments + 2, 3), np.float32)
    pts[0] = (c[0], y, c[2])
    pts[1:, 0] = c[0] + radius * np.cos(ang)
    pts[1:, 1] = y
    pts[1:, 2] = c[2] + radius * np.sin(ang)
    return pts


class ContactMarks(Drawable):
    """A disc on the floor under each foot in contact (left blue, right violet; see
    :data:`CONTACT_COLORS`). ``update(centres, contact, floor_y)``: (2, 3) foot centres and
    (2,) bool, this frame."""

    def __init__(self, radius: float = 0.15) -> None:
        super().__init__()
        self.radius = float(radius)
        self.marks: list[tuple[NDArray[np.float32], tuple[float, ...]]] = []

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.geometry = FlatGeometry(GL)

    def update(self, centres: Any, contact: Any, floor_y: float) -> None:
        y = float(floor_y) + 0.003  # just above the floor, below any sole
        self.marks = [(contact_disc(c, y, self.radius), (*CONTACT_COLORS[i], 0.75))
                      for i, (c, on) in enumerate(zip(centres, contact)) if on]  # fmt: skip
        self.dirty = True

    def render(self, view: View) -> None:
        GL = self.GL
        for pts, rgba in self.marks:
            self.geometry.draw(self.programs["flat"], GL.GL_TRIANGLE_FAN, pts, rgba, view.vp)
        self.dirty = False

    def release(self) -> None:
        if self.is_renderable:
            self.geometry.release()
        super().release()
