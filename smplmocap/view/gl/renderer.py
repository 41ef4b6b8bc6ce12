"""One frame of a :class:`~smplmocap.view.scene.MotionSequence` drawn into the current framebuffer.

:class:`SceneRenderer` composes the drawables: the floor, the shadow, the lit body, and on top
of the body (depth test off, so that retargeting quality is visible at a glance) the SMPL joints
and the source skeleton.
"""

from __future__ import annotations

import logging
from typing import Any

from ..scene import DrawOptions, FrameData, MotionSequence, floor_layout
from . import import_gl, read_pixels
from .drawables import BodyMesh, Drawable, Floor, Shadow, StickFigure, View
from .shaders import Program, make_programs

log = logging.getLogger(__name__)

__all__ = ["SceneRenderer"]


class SceneRenderer:
    """The drawables of one sequence, and their programs, in one context (window or offscreen).

    Construct with no context; :meth:`make_renderable` once the context is current (compiles
    the shaders, makes the buffers; DisplayUnavailableError if GL 2.1 shaders are missing);
    :meth:`draw` per frame; :meth:`release` before the context goes away.
    """

    def __init__(self, seq: MotionSequence) -> None:
        opt = DrawOptions()
        self.floor = Floor(*floor_layout(seq), opt.background)
        self.body: BodyMesh | None = None
        self.shadow: Shadow | None = None
        if seq.poser is not None:
            self.body = BodyMesh(seq.poser.faces, seq.poser.num_vertices, opt.body_color)
            self.shadow = Shadow(self.body, self.floor)
        self.joints = StickFigure(None if seq.poser is None else seq.poser.parents,
                                  opt.joint_color, 0.022, 2.0)  # fmt: skip
        self.skeleton = StickFigure(seq.skeleton_parents, opt.skeleton_color, 0.018, 3.0)
        self.GL: Any = None
        self.programs: dict[str, Program] = {}

    @property
    def drawables(self) -> list[Drawable]:
        return [d for d in (self.floor, self.shadow, self.body, self.joints, self.skeleton) if d is not None]

    def make_renderable(self) -> SceneRenderer:
        self.GL = import_gl()
        self.programs = make_programs(self.GL)
        for d in self.drawables:
            d.make_renderable(self.GL, self.programs)
        return self

    def draw(
        self, camera: Any, width: int, height: int, frame: FrameData | None, options: DrawOptions | None = None
    ) -> View:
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
        view = View.of(camera, width, height)
        body, shadow = self.body, self.shadow
        has_body = body is not None and frame is not None and frame.vertices is not None
        if has_body:
            assert body is not None and frame is not None and frame.vertices is not None
            if frame.normals is not None:
                body.update(frame.vertices, frame.normals, key=frame)
            body.color = opt.body_color
        if opt.show_floor:
            self.floor.background = opt.background
            self.floor.render(view)
        if has_body and opt.show_mesh and opt.show_shadow:
            assert shadow is not None and frame is not None and frame.vertices is not None
            shadow.update(frame.vertices)
            shadow.render(view)
        if has_body and opt.show_mesh:
            assert body is not None
            body.render(view)
        GL.glDisable(GL.GL_DEPTH_TEST)
        if frame is not None and opt.show_joints and frame.joints is not None:
            self.joints.color = opt.joint_color
            self.joints.update(frame.joints)
            self.joints.render(view)
        if frame is not None and opt.show_skeleton and frame.skeleton is not None:
            self.skeleton.color = opt.skeleton_color
            self.skeleton.update(frame.skeleton)
            self.skeleton.render(view)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(0)
        return view

    def read_pixels(self, width: int, height: int):
        """(H, W, 3) uint8 of the current read framebuffer, top row first."""
        return read_pixels(self.GL, width, height)

    def release(self) -> None:
        for d in self.drawables:
            d.release()
        for p in self.programs.values():
            p.release()
        self.programs = {}
