"""From files to SMPL parameters: the one read-then-retarget path.

The window, the offscreen renderer and every command call :func:`load_trial`; the Python API's
``smplmocap.load`` / ``smplmocap.retarget`` are its two halves. Nothing here draws.

- :func:`resolve_model`  ``None`` / a path / an ``SMPLModel`` -> ``SMPLModel``
- :func:`read_motion`    skeleton + motion files -> ``Motion`` (with ``.skeleton`` and ``.fps``)
- :func:`retarget_motion`  ``Motion`` -> ``SMPLMotion`` at the motion's capture rate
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

from .asf_amc import CMU_FPS  # re-exported: the capture rate when a file stores none
from .errors import RetargetError

log = logging.getLogger(__name__)

__all__ = ["CMU_FPS", "Trial", "load_trial", "read_motion", "resolve_model", "retarget_motion"]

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
        if path.exists():  # a device such as /dev/zero, a FIFO: would be read without end
            raise FileNotFoundError(f"{p}: not a regular file, expected the {what} file")
        raise FileNotFoundError(f"{p}: {what} file not found")
    return path


def read_motion(
    asf: PathLike, amc: PathLike | None, *, scale: float | None = None, fps: float | None = None
) -> Any:
    """Read a skeleton and a motion; ``amc=None`` gives one rest-pose frame.

    scale : metres per ASF length unit (default: the CMU convention, 0.0254 / units.length).
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none).
    Raises FileNotFoundError for a missing file, AcclaimParseError for a malformed one.
    """
    from . import asf_amc

    rate = CMU_FPS if fps is None else float(fps)
    skeleton = asf_amc.read_asf(_check_file(asf, "ASF skeleton"), scale=scale)
    if amc is None:  # rest pose: one frame with every channel at zero, root at its rest position
        channels = np.zeros((1, skeleton.num_channels))
        return asf_amc.Motion(skeleton, None, np.array([1]), channels, fps=rate)
    return asf_amc.read_amc(_check_file(amc, "AMC motion"), skeleton, fps=rate)


def retarget_motion(
    motion: Any,
    model: Any = None,
    *,
    scale: float | None = None,
    fit_shape: bool = True,
    fk: Any = None,
    **imitator_options: Any,
) -> Any:
    """``Motion`` (with ``.skeleton``) -> ``SMPLMotion`` at the motion's capture rate.

    model : see :func:`resolve_model`; fk : the motion's ``FKResult`` if already computed;
    imitator_options : passed to :class:`~smplmocap.imitator.Imitator` (``joint_map=`` ...).
    Raises RetargetError when the skeleton cannot be mapped onto the body.
    """
    from .imitator import Imitator

    imitator = Imitator(motion.skeleton, resolve_model(model), scale=scale, **imitator_options)
    return imitator.retarget(motion, fit_shape=fit_shape, fk=fk)


def _name(path: PathLike | None) -> str | None:
    return Path(path).name if path else None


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
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none).
    A skeleton the joint map cannot retarget (:class:`RetargetError`) gives a trial with no
    body whose ``message`` says why.
    """
    from . import asf_amc

    if asf is None and amc is None:
        from .samples import sample_amc, sample_asf

        asf, amc = sample_asf(), sample_amc()
    if asf is None:
        raise ValueError("an AMC motion needs its ASF skeleton")
    motion = read_motion(asf, amc, scale=scale, fps=fps)
    fk = asf_amc.forward_kinematics(motion.skeleton, motion)
    model = resolve_model(model)
    message = None
    smpl = None
    try:
        smpl = retarget_motion(motion, model, scale=scale, fit_shape=fit_shape, fk=fk)
    except RetargetError as exc:
        message = f"no body: {exc}"
        log.info("%s", message)  # the caller shows it (HUD, command-line warning)
    asf_name, amc_name = Path(asf).name, _name(amc)
    return Trial(motion, fk.positions, smpl, model, motion.fps, asf_name, amc_name, message)
