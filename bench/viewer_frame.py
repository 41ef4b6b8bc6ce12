"""Viewer frame cost: CPU time to prepare one frame (skinning, normals, VBO upload) and render fps.

    python bench/viewer_frame.py [--frames 200] [--runs 3] [--seconds 2]

Bodies: the bundled stand-in body, and a synthetic SMPL-sized model (6890 vertices, 13776
faces, dense pose blend shapes, <= 4 skinning joints per vertex, like SMPL;
``smplmocap._synthetic.synthetic_model``), both driven by the retargeted CMU 07_05 walk.

Columns:
- prep ms: ``MotionSequence.frame(i)`` (per-frame BodyPoser skinning + vectorised normals) plus
  the body mesh's upload (``BodyMesh.update`` + ``upload``: glBufferSubData), median over
  frames, median of runs.
- naive ms: what one would write with the library's batch API: ``SMPLModel.forward`` of the
  one frame, normals accumulated with ``np.add.at``, and the same upload.
- render fps: ``Viewer.tick()`` (events, playback, upload, draw with HUD, swap) in a real
  window under Xvfb with Mesa llvmpipe (the viewer turns multisampling off on software GL),
  median of runs. Drawing, not the CPU preparation, is what limits it there.
- immediate fps: the same body drawn with glBegin/glNormal/glVertex (the fixed-function
  immediate mode a quick PyOpenGL viewer would use), floor and HUD included.

Starts its own Xvfb when DISPLAY is unset. Target: prep <= 4 ms at 6890 vertices.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

def start_xvfb() -> subprocess.Popen | None:
    if os.environ.get("DISPLAY"):
        return None
    exe = shutil.which("Xvfb")
    if exe is None:
        sys.exit("bench/viewer_frame.py needs a display or Xvfb (apt install xvfb)")
    for n in range(120, 400):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            break
    proc = subprocess.Popen([exe, f":{n}", "-screen", "0", "1280x1024x24", "-nolisten", "tcp", "-noreset"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    for _ in range(100):
        if Path(f"/tmp/.X11-unix/X{n}").exists():
            break
        time.sleep(0.05)
    os.environ["DISPLAY"] = f":{n}"
    return proc


def naive_normals(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-20)


def prep_times(viewer, frames: np.ndarray, naive: bool) -> float:
    """Median ms per frame of prepare + upload for the given (uncached) frames."""
    seq, scene = viewer.seq, viewer.scene
    model = seq.model
    ts = []
    for i in frames:
        t0 = time.perf_counter()
        if naive:
            out = model.forward(seq.pose[i], seq.poser.betas, seq.trans[i])
            v = out.vertices[0]
            nrm = naive_normals(v, model.faces)
        else:
            seq._cache.clear()  # force the work: no cache hits
            fd = seq.frame(int(i))
            v, nrm = fd.vertices, fd.normals
        scene.body.update(v, nrm)
        scene.body.upload()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def render_fps(viewer, seconds: float) -> float:
    viewer.state.playing = True
    viewer.tick()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        viewer.tick()
        n += 1
    return n / (time.perf_counter() - t0)


def immediate_fps(viewer, seconds: float) -> float:
    """Draw floor + body in immediate mode (glBegin/glEnd), then the HUD, and swap."""
    from OpenGL import GL

    seq = viewer.seq
    faces = seq.faces.astype(np.int64)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or n < 2:
        viewer.step(1 / 60)
        fd = seq.frame(viewer.state.frame)
        w, h = viewer.size
        view = viewer.scene.draw(viewer.camera, w, h, fd, _opts(mesh=False))
        GL.glUseProgram(0)
        GL.glMatrixMode(GL.GL_PROJECTION)
        GL.glLoadMatrixf(viewer.camera.projection(w / h).T)
        GL.glMatrixMode(GL.GL_MODELVIEW)
        GL.glLoadMatrixf(viewer.camera.view().T)
        GL.glEnable(GL.GL_LIGHTING)
        GL.glEnable(GL.GL_LIGHT0)
        GL.glEnable(GL.GL_COLOR_MATERIAL)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glColor3f(0.8, 0.56, 0.42)
        v, nrm = fd.vertices, fd.normals
        GL.glBegin(GL.GL_TRIANGLES)
        for tri in faces:
            for k in tri:
                GL.glNormal3fv(nrm[k])
                GL.glVertex3fv(v[k])
        GL.glEnd()
        GL.glDisable(GL.GL_LIGHTING)
        viewer.draw_hud(view)
        viewer.pygame.display.flip()
        n += 1
    return n / (time.perf_counter() - t0)


def _opts(mesh: bool):
    from smplmocap.view.scene import DrawOptions

    return DrawOptions(show_mesh=mesh, show_shadow=mesh)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200, help="frames timed per run")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds per render-fps run")
    args = ap.parse_args(argv)
    xvfb = start_xvfb()
    try:
        from dataclasses import replace

        from smplmocap._synthetic import synthetic_model
        from smplmocap.body.smpl_motion import SMPLMotion
        from smplmocap.pipeline import load_trial
        from smplmocap.viewer import Viewer

        trial = load_trial()  # bundled 07_05 on the bundled stand-in body
        sm = trial.smpl
        synth = synthetic_model()
        sm6890 = SMPLMotion(pose=sm.pose, trans=sm.trans, betas=np.zeros(10, np.float32), fps=sm.fps)
        bodies = [
            ("stand-in (bundled)", trial),
            ("synthetic SMPL-size", replace(trial, smpl=sm6890, model=synth)),
        ]
        rng = np.random.default_rng(0)
        rows = []
        for name, tr in bodies:
            viewer = Viewer(tr, size=(1280, 720))
            try:
                nf = viewer.seq.num_frames
                prep, naive, fps, imm = [], [], [], []
                for _ in range(args.runs):
                    frames = rng.integers(0, nf, args.frames)
                    prep.append(prep_times(viewer, frames, naive=False))
                    naive.append(prep_times(viewer, frames[: max(20, args.frames // 4)], naive=True))
                    fps.append(render_fps(viewer, args.seconds))
                    imm.append(immediate_fps(viewer, args.seconds / 2))
                rows.append((name, viewer.seq.poser.num_vertices, float(np.median(prep)),
                             float(np.median(naive)), float(np.median(fps)), float(np.median(imm))))  # fmt: skip
            finally:
                viewer.close()
        print(f"viewer frame cost, 1280x720 window, {args.runs} runs, median of medians "
              f"({os.cpu_count()} cores; DISPLAY={os.environ.get('DISPLAY')})")  # fmt: skip
        print()
        print("| body | vertices | prep ms (ours) | naive ms (forward + np.add.at) | naive/ours "
              "| render fps (VBO) | immediate-mode fps | VBO/immediate |")  # fmt: skip
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for name, n, p, q, f, i in rows:
            print(f"| {name} | {n} | {p:.2f} | {q:.2f} | {q / p:.1f}x | {f:.1f} | {i:.2f} | {f / i:.1f}x |")
        print()
        synth_prep = rows[-1][2]
        verdict = "meets" if synth_prep <= 4.0 else "MISSES"
        print(f"target: prep <= 4 ms at 6890 vertices: {synth_prep:.2f} ms ({verdict} it); "
              f"120 Hz playback needs <= 8.33 ms per frame of CPU work")  # fmt: skip
    finally:
        if xvfb is not None:
            xvfb.terminate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
