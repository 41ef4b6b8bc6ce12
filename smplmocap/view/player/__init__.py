"""A motion player for notebooks and browsers: three.js, offline, in one HTML document.

::

    smplmocap.show(smpl)                 # in a notebook cell: the body moving, with a slider
    smpl                                 # the same, as the rich display of an SMPLMotion
    smplmocap.to_html(smpl, "walk.html") # one self-contained file that opens from disk

What is shown: the skinned body of the project's own ``.glb`` export
(:func:`smplmocap.export.gltf.build_gltf`) played by three.js's ``AnimationMixer`` at the
capture's rate (the pose math is the glTF animation's; nothing is re-posed in JavaScript), the
floor grid, the capture's skeleton as an overlay (per-frame bone end points computed here), and
the HUD's facts (files, body, frame, time, notes) as a text overlay. A capture with no body
(``smplmocap.load(...)``, a trial the joint map cannot retarget) shows its skeleton alone.

The document carries everything: three.js r185 (``static/three/``, MIT, see its LICENSE), the
player (``static/player.js``) and the data, each gzip-compressed and base64-encoded in inert
``<script type="application/octet-stream">`` tags. A small classic script inflates them with
the browser's ``DecompressionStream`` and imports the ES modules from ``blob:`` URLs (their
``import ... from 'three'`` specifiers are rewritten here, so no import map is needed), so
nothing is fetched from a network at display time. In a notebook the document is the
``srcdoc`` of an ``<iframe>``: isolated from the notebook page's own scripts and styles, the
same in classic Jupyter, JupyterLab, VS Code and an exported HTML notebook.

Size: the library is about 300 KB of base64 per player; the data is the ``.glb`` (the rest body,
about 0.3 MB for the stand-in body, then about 400 bytes a frame for SMPL's 24 joints, 0.9 KB
for SMPL-X's 55) and the skeleton overlay (6 bytes per bone and frame), exported at 30 frames a
second by default (``fps=``), gzip-compressed and base64-encoded.
"""

from __future__ import annotations

import base64
import functools
import gzip
import html
import json
import logging
import math
import os
import re
import sys
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._io import atomic_open
from ..._optional import require
from ...asf_amc import Motion
from ...body.resample import resample_motion, resample_times
from ...body.smpl_motion import SMPLMotion
from ...capture.fk import forward_kinematics
from ...capture.mocap import Capture, as_capture
from ...errors import SmplmocapError, UsageError
from ...export._util import frame_indices, output_file, select_motion
from ...export.gltf import build_gltf
from ...pipeline import Trial
from ..scene import (
    BACKGROUND_COLOR,
    BODY_COLOR,
    FLOOR_COLOR,
    SKELETON_COLOR,
    MotionSequence,
    floor_layout,
    whole_motion_camera,
)

log = logging.getLogger(__name__)

__all__ = [
    "THREE_VERSION",
    "Player",
    "PlayerData",
    "player_data",
    "register_formatters",
    "repr_html",
    "show",
    "to_html",
]

#: the three.js release shipped in ``static/three`` (npm package ``three``)
THREE_VERSION = "0.185.1"

#: the ES modules of the document, in import order: name -> file under ``static/``
_MODULES: dict[str, str] = {
    "three.core": "three/three.core.min.js",
    "three": "three/three.module.min.js",
    "BufferGeometryUtils": "three/BufferGeometryUtils.js",
    "SkeletonUtils": "three/SkeletonUtils.js",
    "GLTFLoader": "three/GLTFLoader.js",
    "OrbitControls": "three/OrbitControls.js",
    "player": "player.js",
}

#: import specifier as written in the files -> module name above
_SPECIFIERS: dict[str, str] = {
    "./three.core.min.js": "three.core",
    "three": "three",
    "../utils/BufferGeometryUtils.js": "BufferGeometryUtils",
    "../utils/SkeletonUtils.js": "SkeletonUtils",
}

#: ``from 'SPEC'`` of an import or export statement (comments name other specifiers; only
#: the shipped ones are rewritten, and a module left with another fails to load in the test)
_IMPORT = re.compile(r"""(\bfrom\s*)(["'])(""" + "|".join(map(re.escape, _SPECIFIERS)) + r")\2")

#: default playback data rate: the motion is resampled to it (smplmocap.body.resample)
DEFAULT_FPS = 30.0
DEFAULT_HEIGHT = 420
#: the aspect the default camera is fitted for when the player fills the output's width
DEFAULT_ASPECT = 16 / 9


def _static(name: str) -> str:
    return (resources.files(__name__) / "static" / name).read_text(encoding="utf-8")


def _rewrite_imports(source: str, name: str) -> str:
    """Every shipped import specifier of ``source`` replaced by ``"smplmocap:MODULE"``, which
    the loader replaces by the module's blob URL."""

    def sub(m: re.Match[str]) -> str:
        return f'{m.group(1)}"smplmocap:{_SPECIFIERS[m.group(3)]}"'

    return _IMPORT.sub(sub, source)


@functools.lru_cache(maxsize=1)
def library_blob() -> str:
    """base64(gzip(JSON [[name, source], ...])): three.js, its loaders and the player."""
    mods = []
    for name, file in _MODULES.items():
        mods.append([name, _rewrite_imports(_static(file), name)])
    raw = json.dumps(mods, separators=(",", ":")).encode("utf-8")
    return base64.b64encode(gzip.compress(raw, 9, mtime=0)).decode("ascii")


def _b64(array: NDArray[Any]) -> str:
    return base64.b64encode(np.ascontiguousarray(array).tobytes()).decode("ascii")


@dataclass(frozen=True, repr=False)
class PlayerData:
    """What a player shows, ready to embed.

    glb : the body's animated binary glTF (bytes) or None (skeleton only).
    fps : frames per second of the data played (the glTF keys, the skeleton frames).
    num_frames : frames played. skeleton : (F, B, 3) float32 metres, Y-up, bone far ends, or
    None; parents : (B,) int, -1 for a root. camera : position (3,), target (3,), vertical
    field of view (degrees), near, far. floor : (height m, centre (3,), half size m).
    title, notes : the HUD's text. capture_fps : the rate the capture was made at.
    """

    glb: bytes | None
    fps: float
    num_frames: int
    skeleton: NDArray[np.float32] | None
    parents: NDArray[np.int64] | None
    camera: dict[str, Any]
    floor: tuple[float, NDArray[np.float64], float]
    title: str
    body: str
    notes: tuple[str, ...] = ()
    capture_fps: float | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        what = "body" if self.glb is not None else "skeleton only"
        glb = 0 if self.glb is None else len(self.glb)
        return f"PlayerData({self.num_frames} frames @ {self.fps:g} Hz, {what}, glb={glb:,} bytes)"

    def to_json(self) -> dict[str, Any]:
        skel = None
        if self.skeleton is not None:
            assert self.parents is not None
            pos = np.asarray(self.skeleton, np.float32)  # (F, B, 3)
            root = pos[:, 0]  # (F, 3)
            rel = np.rint((pos - root[:, None]) * 1000.0)  # (F, B, 3) mm from the root
            if np.abs(rel).max(initial=0.0) < 32767:  # int16 millimetres: 6 bytes a point
                skel = {"root": _b64(root.astype("<f4")), "rel_mm": _b64(rel.astype("<i2"))}
            else:  # a skeleton over 32 m across (a wrong unit): float32 as it is
                skel = {"root": _b64(root.astype("<f4")), "rel": _b64((pos - root[:, None]).astype("<f4"))}
            skel["parents"] = [int(p) for p in self.parents]
            skel["bones"] = int(pos.shape[1])
        y, center, half = self.floor
        return {
            "format": "smplmocap-player/1",
            "fps": float(self.fps),
            "num_frames": int(self.num_frames),
            "capture_fps": None if self.capture_fps is None else float(self.capture_fps),
            "glb": None if self.glb is None else base64.b64encode(self.glb).decode("ascii"),
            "skeleton": skel,
            "camera": self.camera,
            "floor": {"y": float(y), "center": [float(c) for c in center], "half": float(half)},
            "colors": {
                "body": BODY_COLOR,
                "skeleton": SKELETON_COLOR,
                "background": BACKGROUND_COLOR,
                "floor": FLOOR_COLOR,
            },
            "title": self.title,
            "body": self.body,
            "notes": list(self.notes),
            "options": self.options,
        }


def _camera_json(cam: Any) -> dict[str, Any]:
    """A :class:`smplmocap.view.scene.Camera` as the player takes it (the same projection)."""
    return {
        "position": [float(x) for x in cam.eye()],
        "target": [float(x) for x in cam.target],
        "fov": float(cam.fovy),
        "near": float(max(0.01, cam.distance * 0.02)),
        "far": float(cam.distance * 20.0 + 50.0),
    }


def _resample_points(points: NDArray[Any], src_fps: float, fps: float) -> NDArray[np.float32]:
    """(F, B, 3) positions at ``fps`` (linear between the capture frames around each time)."""
    index, weight = resample_times(points.shape[0], src_fps, fps)
    nxt = np.minimum(index + 1, points.shape[0] - 1)
    w = weight[:, None, None]
    return ((1 - w) * points[index] + w * points[nxt]).astype(np.float32)


def _what(obj: Any) -> str:
    return type(obj).__name__


def player_data(
    obj: Any,
    model: Any = None,
    *,
    fps: float | None = DEFAULT_FPS,
    frames: str | slice | None = None,
    skeleton_positions: Any = None,
    skeleton_parents: Any = None,
    camera: Any = None,
    aspect: float | None = None,
    title: str | None = None,
    notes: tuple[str, ...] | list[str] = (),
    options: dict[str, Any] | None = None,
) -> PlayerData:
    """The data a player shows for ``obj``.

    obj : an :class:`~smplmocap.body.smpl_motion.SMPLMotion` (played on ``model``, None: the stand-in
        body), a :class:`~smplmocap.pipeline.Trial` (its body and its capture's skeleton), or a
        loaded capture (``smplmocap.load(...)``: a ``mocap.Capture``, or an Acclaim ``Motion``: its
        skeleton alone).
    fps : the rate the motion is resampled to for playing (``None``: every capture frame).
    frames : "START:STOP[:STEP]" capture frames to play (before resampling).
    skeleton_positions, skeleton_parents : (F, B, 3) metres and (B,): a skeleton overlay for a
        bare SMPLMotion (a Trial and a capture carry their own).
    camera : a :class:`smplmocap.view.scene.Camera` (default: the whole motion in view, as
        ``render_frames(camera="fixed")`` frames it) or a dict with position, target, fov.
    aspect : width / height the default camera is fitted for.
    """
    smpl, body_model, parents = None, model, skeleton_parents
    positions = None if skeleton_positions is None else np.asarray(skeleton_positions, np.float64)
    names: list[str] = []
    notes = list(notes)
    src_fps: float
    if isinstance(obj, Trial):
        smpl, body_model = obj.smpl, (obj.model if obj.smpl is not None else None)
        if obj.skeleton_positions is not None:
            positions = np.asarray(obj.skeleton_positions, np.float64)
            parents = obj.skeleton.parents
        names = [x for x in (obj.amc_name, obj.asf_name) if x]
        notes += list(obj.notes) + ([obj.message] if obj.message else [])
        src_fps = float(obj.fps)
    elif isinstance(obj, SMPLMotion):
        smpl = obj
        names = [x for x in (obj.source_amc, obj.source_asf) if x]
        src_fps = float(obj.fps)
    elif isinstance(obj, (Capture, Motion)):
        capture = as_capture(obj)
        positions = forward_kinematics(capture).positions
        parents = capture.rig.parents
        names = [Path(x).name for x in (capture.path, capture.rig.path) if x]
        src_fps = float(capture.fps)
    else:
        raise UsageError(
            f"cannot play a {_what(obj)}: pass an SMPLMotion, a Trial (smplmocap.pipeline.load_trial) "
            "or a loaded capture (smplmocap.load)"
        )
    if positions is not None and parents is None:
        raise UsageError("skeleton_positions need skeleton_parents (B,) too")
    if smpl is None and positions is None:
        raise UsageError(f"this {_what(obj)} has neither a body nor a skeleton to play")
    seq = MotionSequence(
        smpl, body_model, skeleton_positions=positions,
        skeleton_parents=None if parents is None else np.asarray(parents), fps=src_fps,
    )  # fmt: skip
    notes += [n for n in seq.notes if n not in notes]
    sel = _frames(frames, seq.num_frames)
    step = int(sel[1] - sel[0]) if sel.size > 1 else 1  # "START:STOP:STEP" thins the frames
    sel_fps = src_fps / step  # the rate of the frames selected
    # the data played: the motion the sequence draws (fitted to the model), at ``fps``
    played = None
    if seq.has_body:
        played, _ = select_motion(seq.smpl_motion, frames)
        played = replace(played, fps=sel_fps)
    pts = None if seq.skeleton_positions is None else seq.skeleton_positions[sel]
    out_fps = sel_fps if fps is None else float(fps)
    if fps is not None and not (math.isfinite(out_fps) and out_fps > 0):
        raise UsageError(f"fps must be finite and above 0 (got {fps!r})")
    if played is not None and abs(out_fps - sel_fps) > 1e-9:
        played = resample_motion(played, out_fps)
    if pts is not None and abs(out_fps - sel_fps) > 1e-9:
        pts = _resample_points(pts, sel_fps, out_fps)
    count = [x for x in (None if played is None else played.num_frames,
                         None if pts is None else pts.shape[0]) if x is not None]  # fmt: skip
    num = int(min(count))
    glb = None
    if played is not None:
        glb = _glb_bytes(build_gltf(played, seq.model, name=title or (names[0] if names else None)))
    if camera is None:
        camera = whole_motion_camera(seq, aspect or DEFAULT_ASPECT)
    cam = camera if isinstance(camera, dict) else _camera_json(camera)
    body = "skeleton only"
    if seq.has_body:
        body = str(getattr(seq.model, "name", "") or "SMPL")
    return PlayerData(
        glb=glb, fps=out_fps, num_frames=num, skeleton=None if pts is None else pts[:num],
        parents=None if parents is None else np.asarray(parents, np.int64), camera=cam,
        floor=floor_layout(seq), title=title or " | ".join(names) or _what(obj), body=body,
        notes=tuple(notes), capture_fps=src_fps, options=dict(options or {}),
    )  # fmt: skip


def _frames(spec: str | slice | None, n: int) -> NDArray[np.int64]:
    return frame_indices(spec, n)


def _glb_bytes(g: Any) -> bytes:
    data = g.save_to_bytes()
    return b"".join(data) if isinstance(data, (list, tuple)) else bytes(data)


# --------------------------------------------------------------------------------------------
# the document
# --------------------------------------------------------------------------------------------

_LOADER = r"""
(async () => {
  const root = document.getElementById("smplmocap-player");
  const fail = (e) => {
    console.error("smplmocap player:", e);
    root.dataset.state = "error";
    const box = root.querySelector(".smp-hud");
    if (box) box.textContent = "smplmocap player: " + (e && e.message ? e.message : e);
  };
  try {
    const inflate = async (id) => {
      const bin = Uint8Array.from(atob(document.getElementById(id).textContent.trim()), (c) => c.charCodeAt(0));
      const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("gzip"));
      return new Response(stream).text();
    };
    const urls = {};
    for (const [name, src] of JSON.parse(await inflate("smplmocap-lib"))) {
      const code = src.replace(/"smplmocap:([A-Za-z.]+)"/g, (m, dep) => JSON.stringify(urls[dep]));
      urls[name] = URL.createObjectURL(new Blob([code], { type: "text/javascript" }));
    }
    const data = JSON.parse(await inflate("smplmocap-data"));
    const mod = await import(urls.player);
    await mod.start(root, data);
  } catch (e) {
    fail(e);
  }
})();
"""

_STYLE = """
html, body { margin: 0; padding: 0; background: transparent; }
#smplmocap-player { position: relative; font: 12px/1.35 system-ui, -apple-system, "Segoe UI",
  sans-serif; color: #222; user-select: none; }
#smplmocap-player .smp-view { position: relative; width: 100%; overflow: hidden; }
#smplmocap-player canvas { display: block; }
#smplmocap-player .smp-hud { position: absolute; left: 8px; top: 6px; white-space: pre;
  font: 12px/1.35 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; color: #1d232b;
  text-shadow: 0 0 3px rgba(255,255,255,0.8); pointer-events: none; }
#smplmocap-player .smp-bar { display: flex; align-items: center; gap: 8px; padding: 4px 4px;
  background: #eef0f3; color: #222; }
#smplmocap-player .smp-bar input[type=range] { flex: 1; min-width: 80px; }
#smplmocap-player .smp-bar button { min-width: 64px; }
#smplmocap-player .smp-bar label { white-space: nowrap; }
#smplmocap-player .smp-frame { font-variant-numeric: tabular-nums; min-width: 92px; }
"""


def document(data: PlayerData) -> str:
    """The player as one self-contained HTML document (no network at display time)."""
    payload = json.dumps(data.to_json(), separators=(",", ":")).encode("utf-8")
    blob = base64.b64encode(gzip.compress(payload, 6, mtime=0)).decode("ascii")
    opts = data.options
    width = opts.get("width")
    height = int(opts.get("height") or DEFAULT_HEIGHT)
    style = f"height:{height}px;"
    box = f' style="width:{int(width)}px"' if width else ""
    title = html.escape(data.title)
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
        f"<title>{title} - smplmocap</title>"
        f"<style>{_STYLE}</style></head><body>\n"
        f"<div id=\"smplmocap-player\" data-state=\"loading\"{box}>"
        f"<div class=\"smp-view\" style=\"{style}\"><div class=\"smp-hud\">loading {title}...</div></div>"
        "</div>\n"
        "<!-- three.js r185 (MIT licence, https://threejs.org), its glTF loader and orbit controls, "
        "and the smplmocap player: gzip + base64 -->\n"
        f"<script type=\"application/octet-stream\" id=\"smplmocap-lib\">{library_blob()}</script>\n"
        f"<script type=\"application/octet-stream\" id=\"smplmocap-data\">{blob}</script>\n"
        f"<script>{_LOADER}</script>\n"
        "</body></html>\n"
    )


class Player:
    """A motion player: the rich display of a notebook cell, or an HTML file.

    ``Player(obj, model, **options)`` takes what :func:`player_data` takes, plus
    ``width`` (pixels; default: the output's width), ``height`` (pixels, default 420),
    ``autoplay`` (default True), ``loop`` (default True), ``speed`` (default 1),
    ``skeleton`` (show the capture's skeleton overlay; default: only when there is no body).
    """

    _OPTIONS = ("width", "height", "autoplay", "loop", "speed", "skeleton", "body")

    def __init__(self, obj: Any, model: Any = None, **options: Any) -> None:
        view = {k: options.pop(k) for k in self._OPTIONS if k in options}
        for k in ("width", "height"):
            if view.get(k) is not None and not (isinstance(view[k], (int, float)) and 16 <= view[k] <= 8192):
                raise UsageError(f"{k} must be a number of pixels from 16 to 8192 (got {view[k]!r})")
        if view.get("width") and "aspect" not in options:
            options["aspect"] = float(view["width"]) / float(view.get("height") or DEFAULT_HEIGHT)
        self.data = player_data(obj, model, options=view, **options)

    def __repr__(self) -> str:
        return f"Player({self.data!r})"

    def html(self) -> str:
        """The player as a standalone HTML document."""
        return document(self.data)

    def _repr_html_(self) -> str:
        return iframe(self.html(), int(self.data.options.get("height") or DEFAULT_HEIGHT))

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the standalone document to ``path`` (``.html``), atomically; refuses an
        existing file unless ``overwrite``."""
        p = Path(path)
        if p.suffix.lower() not in (".html", ".htm"):
            raise UsageError(f"{p}: a player file name must end in .html")
        output_file(p, p.suffix.lower(), "HTML player", overwrite=overwrite)
        text = self.html()
        with atomic_open(p, "w", encoding="utf-8", overwrite=overwrite) as fh:
            fh.write(text)
        log.info("wrote %s (%s bytes)", p, f"{len(text.encode('utf-8')):,}")
        return p


def iframe(document_html: str, height: int) -> str:
    """``document_html`` in an ``<iframe srcdoc>``: its scripts and styles apart from the page's."""
    bar = 34  # the control bar under the view
    return (
        f'<iframe class="smplmocap-player" srcdoc="{html.escape(document_html, quote=True)}" '
        f'style="width:100%;height:{height + bar + 4}px;border:0;overflow:hidden" '
        'sandbox="allow-scripts" loading="eager" title="smplmocap player"></iframe>'
    )


def show(obj: Any, model: Any = None, **options: Any) -> Player | None:
    """Play ``obj`` (an SMPLMotion, a Trial or a loaded capture) in the notebook cell's output.

    In an IPython kernel the player is displayed and None returned; elsewhere (a script) the
    :class:`Player` is returned, to ``.save("walk.html")``. Options: see :class:`Player`.
    """
    p = Player(obj, model, **options)
    ipython = sys.modules.get("IPython")  # a kernel has imported it; nothing else needs it
    get_ipython = getattr(ipython, "get_ipython", None)
    if get_ipython is None or get_ipython() is None:
        return p
    require("IPython.display", "notebook", why="showing a player", package="ipython").display(p)
    return None


def to_html(
    obj: Any, path: str | os.PathLike[str], model: Any = None, *, overwrite: bool = False,
    **options: Any,
) -> Path:
    """Write the player of ``obj`` as one self-contained HTML file; see :class:`Player`."""
    return Player(obj, model, **options).save(path, overwrite=overwrite)


#: what a notebook shows as a player: every motion, trial and capture the library hands out
DISPLAYED_TYPES: tuple[type, ...] = (SMPLMotion, Trial, Capture, Motion)


def register_formatters(ip: Any) -> None:
    """Show :data:`DISPLAYED_TYPES` as players in the IPython shell ``ip`` (its ``text/html``
    formatter, through :func:`repr_html`). The data classes know nothing of the player: the
    package calls this on import when an IPython shell is running, and a shell started later
    can call it itself."""
    formatter = ip.display_formatter.formatters["text/html"]
    for cls in DISPLAYED_TYPES:
        formatter.for_type(cls, repr_html)


def repr_html(obj: Any) -> str | None:
    """The rich display of a motion, a trial or a capture (registered by
    :func:`register_formatters`): the player,
    or the object's text and one line saying why there is none (a missing optional dependency,
    a motion that cannot be drawn), not a traceback in the notebook."""
    try:
        return Player(obj)._repr_html_()
    except SmplmocapError as exc:
        return f"<pre>{html.escape(repr(obj))}\n(no player: {html.escape(str(exc))})</pre>"
