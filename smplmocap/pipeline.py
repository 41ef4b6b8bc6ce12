"""From files to SMPL parameters: the one read-then-retarget path.

The window, the offscreen renderer and every command call :func:`load_trial`; the Python API's
``smplmocap.load`` / ``smplmocap.retarget`` are its two halves. Nothing here draws.

- :func:`resolve_model`  ``None`` / a path / an ``SMPLModel`` -> ``SMPLModel``
- :func:`read_motion`    skeleton + motion files, or one BVH file -> ``Motion`` (with
  ``.skeleton`` and ``.fps``; a BVH comes as its Acclaim view, :meth:`smplmocap.bvh.BVH.to_acclaim`)
- :func:`choose_joint_map`  the SMPL joint map for a skeleton (automatic, with overrides)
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

__all__ = [
    "CMU_FPS",
    "Trial",
    "choose_joint_map",
    "load_trial",
    "read_motion",
    "resolve_model",
    "retarget_motion",
]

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
    asf: PathLike,
    amc: PathLike | None,
    *,
    scale: float | None = None,
    fps: float | None = None,
    capture_up: str | None = None,
) -> Any:
    """Read a skeleton and a motion; ``amc=None`` gives one rest-pose frame.

    A BVH file (``.bvh``, or text starting ``HIERARCHY``) in place of ``asf``, with no
    ``amc``, is read whole: the capture rate comes from its ``Frame Time:`` unless ``fps`` is
    given, the length unit is detected from the body's height unless ``scale`` is given
    (:func:`smplmocap.bvh.detect_scale`), and its up axis, facing and rest pose are made the
    imitator's (Y up, facing +z, a T-pose rest: :func:`smplmocap.bvh.standardise`) unless
    ``capture_up`` names the up axis.
    scale : metres per ASF length unit (default: the CMU convention, 0.0254 / units.length).
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none).
    Raises FileNotFoundError for a missing file, AcclaimParseError / BVHParseError for a
    malformed one.
    """
    from . import asf_amc

    if amc is None and asf is not None:
        from . import bvh

        if bvh.is_bvh(asf):
            return read_bvh_motion(asf, scale=scale, fps=fps, capture_up=capture_up)
    rate = CMU_FPS if fps is None else float(fps)
    if scale is None:
        skeleton = _asf_with_plausible_scale(_check_file(asf, "ASF skeleton"))
    else:
        skeleton = asf_amc.read_asf(_check_file(asf, "ASF skeleton"), scale=scale)
    if amc is None:  # rest pose: one frame with every channel at zero, root at its rest position
        channels = np.zeros((1, skeleton.num_channels))
        return asf_amc.Motion(skeleton, None, np.array([1]), channels, fps=rate)
    return asf_amc.read_amc(_check_file(amc, "AMC motion"), skeleton, fps=rate)


#: metres per length unit tried for an ASF whose CMU-convention height is not a human's
#: (``length 0.01`` exporters writing metres, centimetres, inches, millimetres)
ASF_SCALES: tuple[float, ...] = (1.0, 0.01, 0.0254, 0.001)


def _asf_with_plausible_scale(path: Path) -> Any:
    """The ASF read at the CMU convention (``0.0254 / units.length``) when that gives a human
    height; otherwise at the first of :data:`ASF_SCALES` that does (logged), else as read, with
    the warning naming ``--scale``."""
    import dataclasses

    from . import asf_amc

    asf_log = logging.getLogger(asf_amc.__name__)
    level = asf_log.level
    asf_log.setLevel(logging.ERROR)  # the height warning is decided here
    try:
        skeleton = asf_amc.read_asf(path)
    finally:
        asf_log.setLevel(level)
    lo, hi = asf_amc.HUMAN_HEIGHT_RANGE
    height = skeleton.rest_height()
    if lo <= height <= hi:
        return skeleton
    for s in ASF_SCALES:
        h = skeleton.rest_height(scale=s)
        if lo <= h <= hi:
            log.info(
                "%s: %.3g m tall at CMU's %.5g m per length unit; reading it at %g m per unit "
                "(%.3f m tall; --scale overrides)", path, height, skeleton.scale, s, h,
            )  # fmt: skip
            return dataclasses.replace(skeleton, length_scale=s, _index={})
    log.warning(
        "%s: rest height is %.3f m at %.5g m per length unit, outside the human range "
        "%.1f-%.1f m; pass --scale if the length unit is not CMU's",
        path, height, skeleton.scale, lo, hi,
    )  # fmt: skip
    return skeleton


def read_bvh_motion(
    path: PathLike,
    *,
    scale: float | None = None,
    fps: float | None = None,
    capture_up: str | None = None,
) -> Any:
    """A BVH file as an Acclaim ``Motion`` (see :func:`read_motion`).

    ``motion.bvh`` is the capture as retargeted (Y up, facing +z), ``motion.bvh_orientation``
    what was turned (:class:`smplmocap.bvh.Orientation`), ``motion.bvh_unit`` the length unit.
    Logs a warning naming ``--scale`` when the body's height is not a human's.
    """
    from . import bvh

    data = bvh.read_bvh(_check_file(path, "BVH motion"))
    data, orientation = bvh.standardise(data, up=capture_up)
    unit = "given"
    if scale is None:
        scale, unit = bvh.detect_scale(data)
        log.info("%s: length unit %s (%.5g m per unit), from the body's height", path, unit, scale)
    rest = data.rest_positions(float(scale))
    height = float(np.ptp(rest[:, 1])) if len(rest) else 0.0
    lo, hi = bvh.HUMAN_HEIGHT_RANGE
    if not lo <= height <= hi:
        log.warning(
            "%s: rest height is %.3f m at %.5g m per unit, outside the human range %.1f-%.1f m; "
            "pass --scale (metres per file unit) if the length unit is not %s",
            path, height, scale, lo, hi, unit,
        )  # fmt: skip
    _, motion = data.to_acclaim(float(scale))
    motion = motion.with_fps(fps)
    for key, value in (("bvh", data), ("bvh_orientation", orientation), ("bvh_unit", unit)):
        object.__setattr__(motion, key, value)  # for callers that show how it was read
    return motion


def choose_joint_map(skeleton: Any, overrides: Any = None) -> dict[str, str]:
    """SMPL joint -> bone name for ``skeleton``: :func:`smplmocap.joint_map.auto_joint_map`
    with ``overrides`` (a mapping, or a JSON file path) applied.

    Raises RetargetError for a skeleton that cannot be mapped.
    """
    from .joint_map import auto_joint_map, load_joint_map_file

    if isinstance(overrides, (str, os.PathLike)):
        overrides = load_joint_map_file(overrides)
    return auto_joint_map(skeleton, overrides).joint_map


def _default_joint_map(skeleton: Any, overrides: Any) -> dict[str, str] | None:
    """The automatic map, except for a CMU skeleton (one with most of ``CMU_JOINT_MAP``'s
    bones): None, the imitator's CMU map as before, whose error names a bone it lacks."""
    from .imitator import CMU_JOINT_MAP

    names = {b.name for b in skeleton.bones}
    cmu = sum(b in names for b in CMU_JOINT_MAP.values()) >= len(CMU_JOINT_MAP) - 4
    if overrides is None and cmu:
        return None
    return choose_joint_map(skeleton, overrides)


def retarget_motion(
    motion: Any,
    model: Any = None,
    *,
    scale: float | None = None,
    fit_shape: bool = True,
    fk: Any = None,
    ground: bool = True,
    fix_feet: bool = False,
    **imitator_options: Any,
) -> Any:
    """``Motion`` (with ``.skeleton``) -> ``SMPLMotion`` at the motion's capture rate.

    model : see :func:`resolve_model`; fk : the motion's ``FKResult`` if already computed;
    ground : one vertical offset so that the body's feet at the capture's contacts sit on the
    floor (:func:`smplmocap.feet.ground`); fix_feet : also pin every contact by leg IK
    (:func:`smplmocap.feet.fix_feet`);
    imitator_options : passed to :class:`~smplmocap.imitator.Imitator` (``joint_map=`` ...);
    without ``joint_map`` (or with None) the map is chosen by :func:`choose_joint_map`, with
    ``joint_map_overrides`` (mapping or JSON path) applied.
    Raises RetargetError when the skeleton cannot be mapped onto the body.
    """
    from .imitator import Imitator

    overrides = imitator_options.pop("joint_map_overrides", None)
    if imitator_options.get("joint_map") is None:
        imitator_options.pop("joint_map", None)
        jm = _default_joint_map(motion.skeleton, overrides)
        if jm is not None:
            from .joint_map import joint_positions

            imitator_options["joint_map"] = jm
            imitator_options.setdefault("joint_positions", joint_positions(motion.skeleton, jm))
    if getattr(motion, "bvh", None) is not None:
        # a BVH joint has no axes: its flexion axes are measured from the motion, except on
        # SMPL's own skeleton (this package's export), whose rest frame is SMPL's
        jm = imitator_options.get("joint_map") or {}
        own = bool(jm) and all(k == v for k, v in jm.items())
        imitator_options.setdefault("hinge_frame", "world" if own else "motion")
        imitator_options.setdefault("rest_is_t_pose", motion.bvh_orientation.t_pose)
        if own:  # the rotations are SMPL's already: no alignment whatever the fitted shape
            imitator_options["joint_positions"] = {k: (v, 0.0) for k, v in jm.items()}
            imitator_options.setdefault("orient", tuple(jm))
            imitator_options.setdefault("aim", ())
            imitator_options.setdefault("inherit", ())
    imitator = Imitator(motion.skeleton, resolve_model(model), scale=scale, **imitator_options)
    if fk is None and (ground or fix_feet):  # computed once for both
        from .asf_amc import forward_kinematics

        fk = forward_kinematics(imitator.skeleton, motion, scale=imitator.scale)
    smpl = imitator.retarget(motion, fit_shape=fit_shape, fk=fk)
    if ground or fix_feet:
        smpl = _place_feet(imitator, motion, smpl, fk, ground, fix_feet)
    return smpl


def _place_feet(imitator: Any, motion: Any, smpl: Any, fk: Any, ground: bool, fix: bool) -> Any:
    """``smpl`` grounded (and with ``fix`` its contacts pinned) on the capture's foot contacts;
    as retargeted when the joint map has no feet."""
    from . import feet
    from .asf_amc import forward_kinematics

    if fk is None or abs(float(getattr(fk, "scale", imitator.scale)) - imitator.scale) > 1e-12:
        fk = forward_kinematics(imitator.skeleton, motion, scale=imitator.scale)
    try:
        contacts = feet.capture_contacts(imitator.skeleton, fk.positions, smpl.fps, imitator.joint_map)
    except KeyError as exc:
        log.info("feet not grounded: %s", exc)
        return smpl
    return feet.place_feet(smpl, imitator.model, contacts, ground_feet=ground, fix=fix)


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
    joint_map: Any = None,
    capture_up: str | None = None,
    ground: bool = True,
    fix_feet: bool = False,
) -> Trial:
    """Read, forward-kinematics and retarget a trial.

    asf, amc : paths; both None = the bundled CMU 07_05 walk; amc None = the rest pose.
    model : body model path, an SMPLModel, or None for the bundled stand-in body.
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none; a BVH's own rate).
    joint_map : overrides of the automatic joint map (mapping or JSON path), see
    :func:`choose_joint_map`. ``asf`` may be a BVH file (then ``amc`` is None).
    ground, fix_feet : see :func:`retarget_motion`.
    A skeleton the joint map cannot retarget (:class:`RetargetError`) gives a trial with no
    body whose ``message`` says why.
    """
    from . import asf_amc

    if asf is None and amc is None:
        from .samples import sample_amc, sample_asf

        asf, amc = sample_asf(), sample_amc()
    if asf is None:
        raise ValueError("an AMC motion needs its ASF skeleton")
    motion = read_motion(asf, amc, scale=scale, fps=fps, capture_up=capture_up)
    fk = asf_amc.forward_kinematics(motion.skeleton, motion)
    model = resolve_model(model)
    message = None
    smpl = None
    try:
        smpl = retarget_motion(
            motion, model, scale=scale, fit_shape=fit_shape, fk=fk, joint_map_overrides=joint_map,
            ground=ground, fix_feet=fix_feet,
        )  # fmt: skip
    except RetargetError as exc:
        message = f"no body: {exc}"
        log.info("%s", message)  # the caller shows it (HUD, command-line warning)
    asf_name, amc_name = Path(asf).name, _name(amc)
    return Trial(motion, fk.positions, smpl, model, motion.fps, asf_name, amc_name, message)
