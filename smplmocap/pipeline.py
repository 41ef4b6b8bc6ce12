"""From files to SMPL parameters: the one read-then-retarget path.

The window, the offscreen renderer and every command call :func:`load_trial`; the Python API's
``smplmocap.load`` / ``smplmocap.retarget`` are its two halves. Nothing here draws.

- :func:`resolve_model`  ``None`` / a path / an ``SMPLModel`` -> ``SMPLModel``
- :func:`read_motion`    skeleton + motion files -> ``Motion`` (with ``.skeleton``)
- :func:`load_trial`     files -> :class:`Trial`: source FK, ``SMPLMotion`` (or why there is none)
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import RetargetError

log = logging.getLogger(__name__)

__all__ = ["Trial", "load_trial", "read_motion", "resolve_model"]

#: CMU's capture rate; the AMC file does not store one.
CMU_FPS = 120.0

PathLike = str | os.PathLike[str]


def resolve_model(model: Any = None) -> Any:
    """``None`` -> the bundled stand-in body; a path -> ``SMPLModel.load(path)``; a model -> itself."""
    if model is None or isinstance(model, (str, os.PathLike)):
        from .smpl_model import SMPLModel

        return SMPLModel.load(model)
    return model


def _check_file(p: PathLike, what: str) -> Path:
    path = Path(p)
    if not path.is_file():
        if path.is_dir():
            raise IsADirectoryError(f"{p}: is a folder, expected the {what} file")
        raise FileNotFoundError(f"{p}: {what} file not found")
    return path


def read_motion(asf: PathLike, amc: PathLike | None, *, scale: float | None = None) -> Any:
    """Read a skeleton and a motion; ``amc=None`` gives one rest-pose frame.

    scale : metres per ASF length unit (default: the CMU convention, 0.0254 / units.length).
    Raises FileNotFoundError for a missing file, AcclaimParseError for a malformed one.
    """
    from . import asf_amc

    asf_p = _check_file(asf, "ASF skeleton")
    skeleton = asf_amc.read_asf(asf_p, scale=scale) if scale is not None else asf_amc.read_asf(asf_p)
    if amc is None:  # rest pose: one frame with every channel at zero, root at its rest position
        channels = np.zeros((1, skeleton.num_channels))
        return asf_amc.Motion(skeleton, None, np.array([1]), channels)
    return asf_amc.read_amc(_check_file(amc, "AMC motion"), skeleton)


@dataclass(frozen=True, repr=False)
class Trial:
    """A capture read and retargeted.

    motion : the source ``Motion`` (``.skeleton`` is its skeleton)
    skeleton_positions : (F, B, 3) float64, metres, Y-up; the far end of each source bone
    smpl : the ``SMPLMotion``, or None when the skeleton could not be retargeted (``message``)
    model : the body model ``smpl`` is for
    """

    motion: Any
    skeleton_positions: NDArray[np.float64]
    smpl: Any
    model: Any
    fps: float
    asf_name: str | None
    amc_name: str | None
    message: str | None = None

    @property
    def skeleton(self) -> Any:
        return self.motion.skeleton

    @property
    def model_name(self) -> str:
        return str(getattr(self.model, "name", "SMPL"))

    def __repr__(self) -> str:
        body = "no body" if self.smpl is None else self.model_name
        return f"Trial({self.asf_name}, {self.amc_name}, frames={len(self.skeleton_positions)}, {body})"


def load_trial(
    asf: PathLike | None = None,
    amc: PathLike | None = None,
    model: Any = None,
    *,
    fps: float | None = None,
    scale: float | None = None,
    fit_shape: bool = True,
) -> Trial:
    """Read, forward-kinematics and retarget a trial.

    asf, amc : paths; both None = the bundled CMU 07_05 walk; amc None = the rest pose.
    model : body model path, an SMPLModel, or None for the bundled stand-in body.
    fps : the capture rate (default 120, CMU's).
    A skeleton the joint map cannot retarget (:class:`RetargetError`) gives a trial with no
    body whose ``message`` says why.
    """
    from . import asf_amc

    if asf is None and amc is None:
        from .samples import sample_amc, sample_asf

        asf, amc = sample_asf(), sample_amc()
    if asf is None:
        raise ValueError("an AMC motion needs its ASF skeleton")
    motion = read_motion(asf, amc, scale=scale)
    skeleton = motion.skeleton
    fk = asf_amc.forward_kinematics(skeleton, motion)
    model = resolve_model(model)
    capture_fps = float(fps or CMU_FPS)
    asf_name = Path(asf).name
    amc_name = Path(amc).name if amc is not None else None
    message = None
    smpl = None
    try:
        from .imitator import Imitator

        smpl = Imitator(skeleton, model, scale=scale).retarget_fk(
            fk, fps=capture_fps, fit_shape=fit_shape, source_asf=asf_name, source_amc=amc_name
        )
    except RetargetError as exc:
        message = f"no body: {exc}"
        log.info("%s", message)  # the caller shows it (HUD, command-line warning)
    return Trial(motion, fk.positions, smpl, model, capture_fps, asf_name, amc_name, message)
