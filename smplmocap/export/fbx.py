"""Animated FBX (``.fbx``) through Blender's FBX exporter: the .glb export, re-written as FBX.

ufbx (the FBX reader) cannot write, and FBX has no open writer library in Python; Blender's
exporter is the maintained one. So :func:`export_fbx` writes the skinned, animated ``.glb``
(:func:`smplmocap.export.gltf.export_glb`: the body in the subject's shape, skinned to the
model's joints under their own names, one animation at the motion's rate) to a temporary
folder and runs ``blender --background --factory-startup --python smplmocap/blender/
fbx_export.py -- in.glb out.fbx --up y|z`` on it, which imports the glTF and exports FBX with
the take baked on every frame (no curve simplification, no leaf bones).

The file is Y-up (default) or Z-up, in centimetres: its unit is 1 cm and its values are
centimetres with no scaled node, as Unity and Unreal import FBX. The same frames, joints and
joint world positions as the ``.glb`` (to 1e-4 m; ``tests/test_fbx.py`` reads it back with ufbx
and Blender). Blender is found as ``blender`` on PATH, or the program named by
``SMPLMOCAP_BLENDER``; without it the export fails with one line saying how to install it.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from .._io import atomic_path
from ..errors import MissingDependencyError
from ._util import ExportError, default_name, frame_indices, output_file
from .gltf import export_glb

log = logging.getLogger(__name__)

__all__ = ["BLENDER_SCRIPT", "blender_env", "blender_program", "export_fbx"]

#: the Blender-side script (package data)
BLENDER_SCRIPT = Path(__file__).with_name("blender") / "fbx_export.py"

#: seconds Blender may take per exported frame, on top of a minute to start and import
_SECONDS_PER_FRAME = 0.5


def blender_program() -> str:
    """The Blender program to run: ``$SMPLMOCAP_BLENDER``, else ``blender`` on PATH.

    Raises MissingDependencyError (one line saying how to install it) when there is none.
    """
    given = os.environ.get("SMPLMOCAP_BLENDER")
    exe = shutil.which(given) if given else shutil.which("blender")
    if exe is None:
        where = f"SMPLMOCAP_BLENDER={given!r} is not a program" if given else "blender is not on PATH"
        raise MissingDependencyError(
            f"FBX export runs Blender's FBX exporter and {where}: install Blender "
            "(apt-get install blender, or blender.org) or set SMPLMOCAP_BLENDER"
        )
    return exe


def blender_env() -> dict[str, str]:
    """The environment for Blender: this one without PYTHONPATH / PYTHONHOME and without this
    interpreter's folders on PATH. A Blender linked against the system's Python (Debian's)
    takes its Python home from the first ``python3`` on PATH, and one from a virtual
    environment or pyenv would give it another standard library and hide its NumPy."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    mine = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    mine -= {"/usr", "/usr/local", "/"}
    here = os.path.realpath(os.path.dirname(sys.executable))

    def foreign(entry: str) -> bool:
        real = os.path.realpath(entry) if entry else ""
        if real == here and real not in ("/usr/bin", "/usr/local/bin", "/bin"):
            return False
        return not any(real == m or real.startswith(m + os.sep) for m in mine)

    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if foreign(p))
    return env


def export_fbx(
    motion: Any,
    model: Any = None,
    path: str | os.PathLike[str] = "motion.fbx",
    *,
    up: str = "y",
    frames: str | slice | None = None,
    overwrite: bool = False,
    name: str | None = None,
) -> Path:
    """Write ``motion`` as an animated, skinned FBX (binary FBX 7.4); returns the path.

    up : ``"y"`` (default) or ``"z"``, the file's up axis; frames : a frame selection as for the
    .glb (``"0:240:2"``); the rate is the motion's divided by the step. Atomic (temporary file
    + rename); refuses an existing ``path`` unless ``overwrite``. Raises MissingDependencyError
    without Blender, ExportError when Blender fails (its last message in the error).
    """
    if up not in ("y", "z"):
        raise ExportError(f"up axis must be 'y' or 'z', got {up!r}")
    p = output_file(path, ".fbx", "FBX", overwrite=overwrite)
    exe = blender_program()
    idx = frame_indices(frames, motion.num_frames)
    step = abs(int(idx[1] - idx[0])) if idx.size > 1 else 1
    fps = float(motion.fps) / step
    take = name or default_name(motion)
    with tempfile.TemporaryDirectory(prefix="smplmocap-fbx-") as tmp:
        glb = Path(tmp) / "motion.glb"
        export_glb(motion, model, glb, up="y", frames=frames, name=name)
        with atomic_path(p, overwrite=overwrite) as out:
            cmd = [
                exe, "--background", "--factory-startup", "--python-exit-code", "1",
                "--python", str(BLENDER_SCRIPT), "--",
                str(glb), str(out), "--up", up, "--fps", repr(fps), "--frames", str(idx.size),
                "--name", take,
            ]  # fmt: skip
            timeout = 60.0 + _SECONDS_PER_FRAME * idx.size
            log.info("running %s", " ".join(cmd))
            try:
                r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                   stdin=subprocess.DEVNULL, check=False, env=blender_env())  # fmt: skip
            except subprocess.TimeoutExpired:
                raise ExportError(f"{p}: Blender did not finish the FBX export in {timeout:.0f} s") from None
            except OSError as exc:
                raise ExportError(f"{p}: could not run Blender ({exc})") from None
            if r.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
                raise ExportError(f"{p}: Blender's FBX export failed: {_last_error(r.stdout + r.stderr)}")
    log.info("wrote %s", p)
    return p


def _last_error(text: str) -> str:
    """The most telling line of Blender's output (the last error or traceback line)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if "Error" in ln or "error" in ln:
            return ln[:300]
    return lines[-1][:300] if lines else "no output"
