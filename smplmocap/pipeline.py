"""From files to SMPL parameters: the one read-then-retarget path.

Data flows one way: files -> a reader (:mod:`smplmocap.asf_amc`, :mod:`smplmocap.formats.bvh`) -> a
:class:`~smplmocap.capture.mocap.Capture` -> the imitator -> an ``SMPLMotion`` -> scene / exporters.
Nothing here knows which format a capture came from once it is read: what a capture says about
itself (its rest is a T-pose, its joints have axes, it is an SMPL body's own skeleton) is in the
``Capture``. The window, the offscreen renderer and every command call :func:`load_trial`;
``smplmocap.load`` (:func:`load`) and ``smplmocap.retarget`` (:func:`retarget`) are its two
halves. Nothing here draws.

- :func:`input_kind`     which input a file is: ``"asf"`` (ASF skeleton, + AMC), ``"bvh"`` or
  ``"npz"`` (an SMPL, SMPL+H or SMPL-X motion, ours or AMASS's): the one place that decides
- :func:`resolve_model`  ``None`` / a path / an ``SMPLModel`` -> ``SMPLModel``
- :func:`read_motion`    skeleton + motion files, or one BVH file -> ``Capture`` (``.rig``,
  ``.fps``, ``.source``: the reader's own view); one ``.npz`` -> its ``SMPLMotion`` as stored
- :func:`choose_joint_map`  the SMPL joint map for a rig (automatic, with overrides)
- :func:`retarget_motion`  ``Capture`` -> ``SMPLMotion`` at the capture rate (an ``SMPLMotion``
  is fitted to the model: :func:`smplmocap.body.body_match.match_motion`)
- :func:`load_trial`     files -> :class:`Trial`: source FK, ``SMPLMotion`` (or why there is none);
  an ``.npz`` -> its motion on the model, with notes of what differs
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

# the module, not `from . import asf_amc`: that would import the package's top, which sits above
# everything (it registers the notebook display)
import smplmocap.asf_amc as asf_amc  # noqa: PLR0402

from ._io import read_head
from .asf_amc import CMU_FPS  # re-exported: the capture rate when a file stores none
from .body.body_match import match_motion
from .body.families import HAND_JOINT_NAMES
from .body.smpl_motion import FACINGS, SMPLMotion, heading_deg, load_npz, yaw_matrix
from .capture.fk import forward_kinematics
from .capture.glitches import despike, find_glitches
from .capture.joint_map import CMU_JOINT_MAP, auto_joint_map, joint_positions, load_joint_map_file
from .capture.mocap import Capture, as_capture
from .errors import ModelFormatError, NoFramesError, RetargetError, UsageError
from .formats import bvh, fbx
from .imitator import Imitator
from .retargeting import feet
from .samples import sample_amc, sample_asf
from .smpl_model import SMPLModel

log = logging.getLogger(__name__)

__all__ = [
    "CMU_FPS",
    "Trial",
    "choose_joint_map",
    "face_trial",
    "input_kind",
    "load",
    "load_trial",
    "read_motion",
    "resolve_model",
    "retarget",
    "retarget_motion",
]

PathLike = str | os.PathLike[str]


def resolve_model(model: Any = None, *, for_motion: Any = None) -> Any:
    """``None`` -> the bundled stand-in body; a path -> the model in it (SMPL, SMPL+H or SMPL-X)
    with the file's own shape space (every shape component of an SMPL+H or SMPL-X file: AMASS's
    16, SMPL-X's 10 or 300; SMPL's first 10); a model -> itself.

    for_motion : a stored ``SMPLMotion`` to be played on the model: an SMPL-X file is then read
    with as many expression components as the motion has, when the file holds that many.
    """
    if model is None or isinstance(model, (str, os.PathLike)):
        expr = getattr(for_motion, "expression", None)
        if model is not None and expr is not None and int(np.shape(expr)[1]) > 10:
            try:
                return SMPLModel.load(model, num_betas=None, num_expression=int(np.shape(expr)[1]))
            except ModelFormatError as exc:  # the file holds fewer: its own count (noted later)
                if "asked for" not in str(exc):
                    raise
        return SMPLModel.load(model, num_betas=None)
    return model


#: the inputs :func:`input_kind` tells apart, with how the messages name them
INPUT_KINDS: dict[str, str] = {
    "asf": "ASF skeleton (+ AMC motion)",
    "bvh": "BVH motion",
    "fbx": "FBX motion",
    "npz": "SMPL-family motion .npz (SMPL, SMPL+H, SMPL-X; smplmocap's or AMASS's)",
}

_ZIP_MAGIC = b"PK\x03\x04"


def input_kind(path: PathLike) -> str:
    """``"npz"`` for an ``.npz`` name or a zip archive (what ``np.savez`` writes), ``"bvh"`` for a
    BVH (:func:`smplmocap.formats.bvh.is_bvh`), ``"fbx"`` for an FBX (:func:`smplmocap.formats.fbx.is_fbx`),
    else ``"asf"`` (the reader then says what is wrong).

    Looks at the name and the first bytes only; a missing file is ``"asf"`` unless its name
    says ``.npz`` / ``.bvh`` / ``.fbx``, so that the reader's message names the file.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        return "npz"
    if not p.is_file():  # missing, a folder, a device or a FIFO: never opened here
        return {".bvh": "bvh", ".fbx": "fbx"}.get(suffix, "asf")
    if read_head(p, 4) == _ZIP_MAGIC:
        return "npz"
    if fbx.is_fbx(p):
        return "fbx"
    return "bvh" if bvh.is_bvh(p) else "asf"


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
    take: str | None = None,
    rest_if_empty: bool = False,
) -> Any:
    """Read a skeleton and a motion into a :class:`~smplmocap.capture.mocap.Capture`; ``amc=None``
    gives one rest-pose frame. An ASF/AMC capture's ``source`` is its ``asf_amc.Motion`` (with
    the ``Skeleton``), a BVH's the ``bvh.BVH`` as turned upright.

    One ``.npz`` (:func:`input_kind` ``"npz"``) in place of ``asf``, with no ``amc``, is its
    :class:`~smplmocap.body.smpl_motion.SMPLMotion` as stored (``fps`` replaces its rate).

    A BVH file (``.bvh``, or text starting ``HIERARCHY``) in place of ``asf``, with no
    ``amc``, is read whole: the capture rate comes from its ``Frame Time:`` unless ``fps`` is
    given, the length unit is detected from the body's height unless ``scale`` is given
    (:func:`smplmocap.formats.bvh.detect_scale`), and its up axis is made Y (detected unless
    ``capture_up`` names it); the heading, path and floor stay the file's, the rest's facing and
    pose going into the joints' rest frames (:func:`smplmocap.formats.bvh.read_capture`).

    An FBX file (``.fbx``) in place of ``asf``, with no ``amc``, is one take of its armature
    (:func:`read_fbx_motion`; ``take`` names the animation stack when it has several).
    A BVH with ``Frames: 0`` (a rest pose only) gives a capture of no frames, which
    :func:`retarget_motion` refuses (:class:`NoFramesError`), or with ``rest_if_empty`` one
    frame of its rest pose (every channel zero), as an ASF without AMC.
    scale : metres per ASF length unit (default: the CMU convention, 0.0254 / units.length).
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none).
    Raises FileNotFoundError for a missing file, AcclaimParseError / BVHParseError for a
    malformed one.
    """
    kind = input_kind(asf) if asf is not None else "asf"
    log.info("%s: read as %s", asf, INPUT_KINDS[kind])
    if kind == "npz":
        if amc is not None:
            raise UsageError(f"{amc}: {asf} is an SMPL motion .npz already; give no AMC with it")
        return read_npz_motion(asf, fps=fps)
    if kind == "bvh":
        if amc is not None and Path(asf).is_file():  # not read as an ASF ("expected a ':' ...")
            raise UsageError(f"{amc}: {asf} is a BVH file, skeleton and motion in one; give no AMC with it")
        return read_bvh_motion(asf, scale=scale, fps=fps, capture_up=capture_up,
                               rest_if_empty=rest_if_empty)  # fmt: skip
    if kind == "fbx":
        if amc is not None:
            raise UsageError(f"{amc}: {asf} is an FBX file, skeleton and motion in one; give no AMC with it")
        return read_fbx_motion(asf, scale=scale, fps=fps, capture_up=capture_up, take=take)
    if take is not None:
        raise UsageError(f"{asf}: --take names an FBX animation stack; this is not an FBX file")
    rate = CMU_FPS if fps is None else float(fps)
    if scale is None:
        skeleton = _asf_with_plausible_scale(_check_file(asf, "ASF skeleton"))
    else:
        skeleton = asf_amc.read_asf(_check_file(asf, "ASF skeleton"), scale=scale)
    unit = "asf" if scale is None else "given"
    if amc is None:  # rest pose: one frame with every channel at zero, root at its rest position
        channels = np.zeros((1, skeleton.num_channels))
        return asf_amc.Motion(skeleton, None, np.array([1]), channels, fps=rate).to_capture(unit=unit)
    return asf_amc.read_amc(_check_file(amc, "AMC motion"), skeleton, fps=rate).to_capture(unit=unit)


#: metres per length unit tried for an ASF whose CMU-convention height is not a human's
#: (``length 0.01`` exporters writing metres, centimetres, inches, millimetres)
ASF_SCALES: tuple[float, ...] = (1.0, 0.01, 0.0254, 0.001)


def _asf_with_plausible_scale(path: Path) -> Any:
    """The ASF read at the CMU convention (``0.0254 / units.length``) when that gives a human
    height; otherwise at the first of :data:`ASF_SCALES` that does (logged), else as read, with
    the warning naming ``--scale``."""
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
            return dataclasses.replace(skeleton, length_scale=s, _index={})  # fmt: skip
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
    rest_if_empty: bool = False,
) -> Capture:
    """A BVH file as a :class:`~smplmocap.capture.mocap.Capture` (see :func:`read_motion` and
    :func:`smplmocap.formats.bvh.read_capture`): ``capture.source`` is the capture as retargeted (Y up,
    each joint's rest frame facing +z, the world the file's), ``capture.orientation`` what was
    read, ``capture.unit`` the length unit."""
    data = bvh.read_bvh(_check_file(path, "BVH motion"))
    return bvh.capture_of(data, scale=scale, fps=fps, up=capture_up, rest_if_empty=rest_if_empty)


def read_fbx_motion(
    path: PathLike,
    *,
    scale: float | None = None,
    fps: float | None = None,
    capture_up: str | None = None,
    take: str | None = None,
) -> Capture:
    """An FBX file's take as a :class:`~smplmocap.capture.mocap.Capture` (see :func:`read_motion`).

    ufbx reads it into a right-handed Y-up world in metres (:func:`smplmocap.formats.fbx.read_fbx`), so
    the up axis is ``+y`` and the unit metres unless ``capture_up`` / ``scale`` (metres per
    unit of the file's own declared unit) say otherwise. ``capture.fbx`` is the
    :class:`~smplmocap.formats.fbx.FBX` read (its take, versions, the file's own unit and axes).
    """
    data = fbx.read_fbx(_check_file(path, "FBX motion"), take=take)
    factor = float(scale) / data.file_unit_m if scale is not None else _fbx_plausible_scale(data, path)
    # its joint hierarchy (6 channels a joint, metres) goes the BVH joints' way into the capture
    capture = bvh.capture_of(data.to_bvh(), scale=factor, fps=fps, up=capture_up or "+y")
    object.__setattr__(capture, "fbx", data)
    return capture


def _fbx_plausible_scale(data: Any, path: PathLike) -> float:
    """1 (the file's own unit, converted to metres) when that gives a human height; otherwise
    the factor that does, logged: an armature imported into Blender from a centimetre BVH at
    Blender's default scale is exported as a body 170 m tall."""
    lo, hi = bvh.HUMAN_HEIGHT_RANGE
    rest = data.rest_positions
    height = float(np.ptp(rest, axis=0).max()) if len(rest) else 0.0
    if lo <= height <= hi or height <= 0:
        return 1.0
    factor, unit = bvh.detect_scale(data.to_bvh())
    if not lo <= height * factor <= hi:
        return 1.0  # no unit helps: the height warning names --scale
    log.info("%s: %.3g m tall in the file's unit; read as %s (%.3f m tall; --scale overrides)",
             path, height, unit, height * factor)  # fmt: skip
    return float(factor)


def read_npz_motion(path: PathLike, *, fps: float | None = None) -> Any:
    """An SMPL, SMPL+H or SMPL-X ``.npz`` (ours or AMASS's) as its ``SMPLMotion``, as stored
    (its own up axis and joints); ``fps`` replaces the file's rate."""
    motion = load_npz(_check_file(path, "SMPL motion .npz"))
    # the notes on what differs name the file the user gave, not the capture it was made from
    motion = replace(motion, extra=dict(motion.extra, path=Path(path).name))
    if motion.source_amc is None:  # names the file in what is shown (HUD, glTF)
        motion = replace(motion, source_amc=Path(path).name)
    return motion if fps is None else replace(motion, fps=float(fps))


def choose_joint_map(rig: Any, overrides: Any = None) -> dict[str, str]:
    """SMPL joint -> joint name for ``rig`` (a capture's :class:`~smplmocap.capture.mocap.Rig`, or the
    capture): :func:`smplmocap.capture.joint_map.auto_joint_map` with ``overrides`` (a mapping, or a
    JSON file path) applied.

    Raises RetargetError for a rig that cannot be mapped.
    """
    if isinstance(overrides, (str, os.PathLike)):
        overrides = load_joint_map_file(overrides)
    return auto_joint_map(rig, overrides).joint_map


def _split_finger_overrides(overrides: Any) -> tuple[Any, dict[str, str | None]]:
    """``(body overrides or None, finger overrides)`` of a joint map override (mapping or JSON
    path): SMPL+H finger joint names (``left_index1`` ...) apart."""
    if overrides is None:
        return None, {}
    if isinstance(overrides, (str, os.PathLike)):
        overrides = load_joint_map_file(overrides)
    fingers = set(HAND_JOINT_NAMES["left"] + HAND_JOINT_NAMES["right"])
    body = {k: v for k, v in overrides.items() if k not in fingers}
    return (body or None), {k: v for k, v in overrides.items() if k in fingers}


def _default_joint_map(rig: Any, overrides: Any) -> dict[str, str] | None:
    """The automatic map, except for a CMU skeleton (one with most of ``CMU_JOINT_MAP``'s
    bones): None, the imitator's CMU map as before, whose error names a bone it lacks."""
    names = set(rig.names)
    cmu = sum(b in names for b in CMU_JOINT_MAP.values()) >= len(CMU_JOINT_MAP) - 4
    if overrides is None and cmu:
        return None
    return choose_joint_map(rig, overrides)


def retarget_motion(
    motion: Any,
    model: Any = None,
    *,
    scale: float | None = None,
    fit_shape: bool = True,
    fk: Any = None,
    hands: str = "auto",
    ground: bool = True,
    fix_feet: bool = False,
    face: str | None = None,
    **imitator_options: Any,
) -> SMPLMotion:
    """A :class:`~smplmocap.capture.mocap.Capture` (any reader's; an ``asf_amc.Motion`` is taken too)
    -> ``SMPLMotion`` at the capture rate.

    The pose has the body's joints: 24 (SMPL), 52 (SMPL+H) or 55 (SMPL-X); the 22 body joints
    follow the capture, the fingers of SMPL+H and SMPL-X take ``hands`` (``"auto"``: the
    captured fingers where the capture has a chain of two or more joints per finger, else the
    mean hand; ``"capture"``: every captured finger, CMU's one-bone hands included; ``"mean"``:
    the model's mean hand, ``"flat"``: zero; see :mod:`smplmocap.retargeting.fingers`), jaw and eyes stay
    neutral; ``extra["hands"]`` says which the hands got.
    model : see :func:`resolve_model`; fk : the capture's ``FKResult`` if already computed;
    ground : one vertical offset so that the body's feet at the capture's contacts sit on the
    floor (:func:`smplmocap.retargeting.feet.ground`); fix_feet : also pin every contact by leg IK
    (:func:`smplmocap.retargeting.feet.fix_feet`);
    face : None (default) keeps the capture's world: its heading and path as in the file, only
    turned upright; ``"+z"``, ``"-z"``, ``"+x"`` or ``"-x"`` turns the whole trial about the
    vertical through its first-frame pelvis so that the body faces that way in frame 0
    (:func:`face_trial`; ``extra["face_turn_deg"]`` and ``extra["face_about"]`` say how);
    imitator_options : passed to :class:`~smplmocap.imitator.Imitator` (``joint_map=`` ...);
    without ``joint_map`` (or with None) the map is chosen by :func:`choose_joint_map`, with
    ``joint_map_overrides`` (mapping or JSON path) applied. How the capture's own facts (its
    rest, its axes, an SMPL body's own skeleton) shape the retargeting is the imitator's.
    Raises RetargetError when the rig cannot be mapped onto the body.
    An ``SMPLMotion`` (a stored motion) is not retargeted but fitted to the model's joints,
    betas and the Y-up axis (:func:`smplmocap.body.body_match.match_motion`, which logs what differs).
    """
    if isinstance(motion, SMPLMotion):
        _note_stored_feet(fix_feet)
        matched = match_motion(motion, resolve_model(model)).motion
        return matched if face is None else face_trial(matched, face)
    capture = as_capture(motion)
    if capture.num_frames == 0:
        raise NoFramesError(_no_frames(capture))
    overrides = imitator_options.pop("joint_map_overrides", None)
    # CAPTURED FINGERS: the finger joints of a --joint-map (left_index1 ...) go to the finger
    # detection (smplmocap.retargeting.fingers), the rest to the body's joint map as before
    overrides, finger_map = _split_finger_overrides(overrides)
    if finger_map:
        imitator_options.setdefault("finger_map", finger_map)
    if imitator_options.get("joint_map") is None:
        imitator_options.pop("joint_map", None)
        jm = _default_joint_map(capture.rig, overrides)
        if jm is not None:
            imitator_options["joint_map"] = jm
            imitator_options.setdefault("joint_positions", joint_positions(capture.rig, jm))
    body = resolve_model(model)
    imitator = Imitator(capture, body, scale=scale, hands=hands, **imitator_options)
    capture = imitator.capture
    if hands == "capture" and imitator.finger_chains:
        # CAPTURED FINGERS: CMU's thumbs and fingers turn ~180 degrees for a few frames where
        # markers swap; the finger joints (only they: the body is untouched) are despiked
        repaired = _despike_fingers(capture, imitator)
        if repaired is not capture:
            capture, fk = repaired, None
    if fk is None or abs(float(fk.scale) - imitator.scale) > 1e-12:
        fk = imitator.forward_kinematics(capture)  # computed once for the body and the feet
    smpl = imitator.retarget(capture, fit_shape=fit_shape, fk=fk)
    if ground or fix_feet:
        smpl = _place_feet(imitator, smpl, fk, ground, fix_feet)
    if face is not None:
        smpl = face_trial(smpl, face)
    return smpl


def _despike_fingers(capture: Any, imitator: Imitator) -> Any:
    """``capture`` with the glitches of the finger joints the imitator poses the hands from
    replaced (:func:`smplmocap.capture.glitches.despike`); every other joint as it was."""
    joints = {n for c in imitator.finger_chains.values() for n in c.names[: len(c.joints)]}
    found = tuple(g for g in find_glitches(capture) if g.bone in joints)
    if not found:
        return capture
    log.info("finger glitches repaired: %s", ", ".join(f"{g.bone} {g.first}-{g.last}" for g in found))
    return despike(capture, found)[0]


def _no_frames(capture: Any) -> str:
    """The one line for a capture of no frames: what it is, and what can show it."""
    path = getattr(capture, "path", None)
    where = path or "the motion"
    frames = ", 'Frames: 0'" if isinstance(getattr(capture, "source", None), bvh.BVH) else ""
    view = f"`smplmocap view {path}`" if path else "`smplmocap view`"
    return (f"{where}: has no frames (rest pose only{frames}): nothing to retarget; "
            f"{view} shows the rest pose")  # fmt: skip


def face_trial(smpl: Any, face: str) -> Any:
    """``smpl`` (Y-up) turned about the vertical through its frame-0 pelvis so that the body
    faces ``face`` (``"+z"``, ``"-z"``, ``"+x"``, ``"-x"``) in frame 0. The turn (degrees) and
    the point it was made about are recorded in ``extra["face_turn_deg"]`` / ``["face_about"]``
    (so a capture's skeleton can be turned with it: :func:`turn_points`)."""
    if face not in FACINGS:
        raise UsageError(f"--face must be one of {', '.join(FACINGS)}, got {face!r}")
    turn = float(heading_deg(np.asarray(FACINGS[face]))) - smpl.heading(0)
    turn = (turn + 180.0) % 360.0 - 180.0
    about = smpl.pelvis_positions()[0].copy()
    about[1] = 0.0
    out = smpl.turned(turn, about)
    return replace(out, extra=dict(out.extra, face_turn_deg=turn, face_about=about))


def turn_points(points: Any, smpl: Any) -> Any:
    """(..., 3) points turned as :func:`face_trial` turned ``smpl`` (unchanged if it was not)."""
    if points is None or "face_turn_deg" not in smpl.extra:
        return points
    Q = yaw_matrix(smpl.extra["face_turn_deg"])
    c = np.asarray(smpl.extra["face_about"], np.float64)
    return (np.asarray(points, np.float64) - c) @ Q.T + c


def _place_feet(imitator: Imitator, smpl: SMPLMotion, fk: Any, ground: bool, fix: bool) -> SMPLMotion:
    """``smpl`` grounded (and with ``fix`` its contacts pinned) on the capture's foot contacts;
    as retargeted when the joint map has no feet."""
    try:
        contacts = feet.capture_contacts(imitator.rig, fk.positions, smpl.fps, imitator.joint_map)
    except KeyError as exc:
        log.info("feet not grounded: %s", exc)
        return smpl
    return feet.place_feet(smpl, imitator.model, contacts, ground_feet=ground, fix=fix)


def _name(path: PathLike | None) -> str | None:
    return Path(path).name if path else None


@dataclass(frozen=True, repr=False)
class Trial:
    """A capture read and retargeted.

    motion : the source :class:`~smplmocap.capture.mocap.Capture` (``.rig``, also ``.skeleton``: its tree)
    skeleton_positions : (F, B, 3) float64, metres, Y-up; where each source segment ends
    smpl : the ``SMPLMotion``, or None when the skeleton could not be retargeted (``message``)
    model : the body model ``smpl`` is for
    kind : the input, as :func:`input_kind` names it ("asf", "bvh", "npz"); an ``.npz`` has no
        source skeleton (``motion`` and ``skeleton_positions`` are None)
    notes : what differs between a stored motion and what is shown (another family's model,
        betas cut or padded, ...), one line each, for the HUD and the command line
    """

    motion: Any
    skeleton_positions: NDArray[np.float64]
    smpl: Any
    model: Any
    fps: float
    asf_name: str | None
    amc_name: str | None
    message: str | None = None
    kind: str = "asf"
    notes: tuple[str, ...] = ()

    @property
    def skeleton(self) -> Any:
        return None if self.motion is None else self.motion.skeleton

    @property
    def model_name(self) -> str:
        return str(getattr(self.model, "name", "SMPL"))

    def __repr__(self) -> str:
        body = "no body" if self.smpl is None else self.model_name
        frames = len(self.skeleton_positions) if self.skeleton_positions is not None else self.smpl.num_frames
        return f"Trial({self.asf_name}, {self.amc_name}, frames={frames}, {body})"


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
    hands: str = "auto",
    ground: bool = True,
    fix_feet: bool = False,
    face: str | None = None,
    take: str | None = None,
    rest_if_empty: bool = False,
) -> Trial:
    """Read, forward-kinematics and retarget a trial.

    asf, amc : paths; both None = the bundled CMU 07_05 walk; amc None = the rest pose.
    model : body model path, an SMPLModel, or None for the bundled stand-in body.
    fps : the capture rate (default :data:`CMU_FPS`; AMC files store none; a BVH's own rate).
    joint_map : overrides of the automatic joint map (mapping or JSON path), see
    :func:`choose_joint_map`. ``asf`` may be a BVH file (then ``amc`` is None).
    hands : the fingers of an SMPL+H or SMPL-X body, ``"auto"``, ``"capture"``, ``"mean"`` or
    ``"flat"`` (see :func:`retarget_motion`).
    ground, fix_feet, face : see :func:`retarget_motion` (``face`` turns the capture's
    skeleton with the body). take : an FBX file's animation stack (:func:`read_motion`).
    rest_if_empty : a BVH with no frames (``Frames: 0``) becomes one frame of its rest pose (what
    ``view`` plays); otherwise it raises NoFramesError.
    A skeleton the joint map cannot retarget (:class:`RetargetError`) gives a trial with no
    body whose ``message`` says why. ``asf`` may be an SMPL-family ``.npz`` (then ``amc`` is
    None): its motion on ``model`` (:func:`smplmocap.body.body_match.match_motion`), ``notes``
    saying what differs.
    """
    if asf is None and amc is None:
        asf, amc = sample_asf(), sample_amc()
    if asf is None:
        raise ValueError("an AMC motion needs its ASF skeleton")
    motion = read_motion(asf, amc, scale=scale, fps=fps, capture_up=capture_up, take=take,
                         rest_if_empty=rest_if_empty)  # fmt: skip
    if not isinstance(motion, SMPLMotion) and motion.num_frames == 0:  # before the FK
        raise NoFramesError(_no_frames(motion))
    if isinstance(motion, SMPLMotion):
        _note_stored_feet(fix_feet)
        return _npz_trial(motion, resolve_model(model, for_motion=motion), Path(asf).name)
    fk = forward_kinematics(motion)
    model = resolve_model(model)
    message = None
    smpl = None
    try:
        smpl = retarget_motion(
            motion, model, scale=scale, fit_shape=fit_shape, fk=fk, joint_map_overrides=joint_map,
            hands=hands, ground=ground, fix_feet=fix_feet, face=face,
        )  # fmt: skip
    except RetargetError as exc:
        message = f"no body: {exc}"
        log.info("%s", message)  # the caller shows it (HUD, command-line warning)
    asf_name, amc_name = Path(asf).name, _name(amc)
    positions = fk.positions if smpl is None else turn_points(fk.positions, smpl)
    return Trial(motion, positions, smpl, model, motion.fps, asf_name, amc_name, message)


def _note_stored_feet(fix_feet: bool) -> None:
    """Say that ``fix_feet`` does nothing to a stored motion: contacts come from a capture."""
    if fix_feet:
        log.warning("--fix-feet works on captures (ASF/AMC, BVH); a stored .npz motion plays "
                    "as stored: convert its capture with --fix-feet instead")  # fmt: skip


def _npz_trial(motion: Any, model: Any, name: str) -> Trial:
    """A stored motion's :class:`Trial`: the motion on ``model``, and the notes on what differs."""
    matched = match_motion(motion, model, label=name)
    return Trial(None, None, matched.motion, model, matched.motion.fps, None, name, None,
                 kind="npz", notes=matched.notes)  # fmt: skip


# --------------------------------------------------------------------------------------------
# The Python API's two halves
# --------------------------------------------------------------------------------------------


def load(
    asf: PathLike,
    amc: PathLike | None = None,
    *,
    scale: float | None = None,
    fps: float | None = None,
    take: str | None = None,
) -> Any:
    """Read a capture: ``smplmocap.load("07.asf", "07_05.amc") -> Capture``, or one BVH or FBX
    file: ``smplmocap.load("walk.bvh")``, ``smplmocap.load("walk.fbx")`` (``take``: the FBX
    animation stack, by name; an ASF alone: its rest pose; an ``.npz``: its stored
    ``SMPLMotion``).

    The :class:`~smplmocap.capture.mocap.Capture` carries its rig ``.rig`` (also ``.skeleton``), its
    capture rate ``.fps`` (default CMU's 120), ``.channels`` as in the file and ``.source``, the
    reader's own view (an ``asf_amc.Motion`` with its ``.skeleton``; a ``bvh.BVH``). See
    :func:`read_motion`.
    """
    return read_motion(asf, amc, scale=scale, fps=fps, take=take)


def retarget(
    motion: Any,
    model: Any = None,
    *,
    joint_map: Mapping[str, str] | None = None,
    fps: float | None = None,
    fit_shape: bool = True,
    scale: float | None = None,
    hands: str = "auto",
    ground: bool = True,
    fix_feet: bool = False,
) -> SMPLMotion:
    """``smplmocap.retarget(capture)``: SMPL parameters for a loaded capture (an
    ``asf_amc.Motion`` is taken too).

    model : an ``SMPLModel`` (SMPL, SMPL+H or SMPL-X), a path to a model file, or None for the
        bundled stand-in body. hands : SMPL+H / SMPL-X fingers, ``"auto"`` (default),
        ``"capture"``, ``"mean"`` or ``"flat"`` (see :data:`smplmocap.imitator.HAND_POSES`).
    joint_map : SMPL joint -> joint name; None: chosen automatically
        (:func:`smplmocap.capture.joint_map.auto_joint_map`; on CMU skeletons :data:`CMU_JOINT_MAP`).
    fps : the capture rate (default: ``motion.fps``, CMU's 120 for an AMC).
    ground : feet at the capture's contacts on the floor (one vertical offset);
    fix_feet : also pin each contact by leg IK (:mod:`smplmocap.retargeting.feet`).
    See :func:`retarget_motion` and :meth:`smplmocap.imitator.Imitator.retarget`.
    """
    if fps is not None:
        motion = motion.with_fps(fps)
    return retarget_motion(motion, model, joint_map=joint_map, scale=scale, fit_shape=fit_shape,
                           hands=hands, ground=ground, fix_feet=fix_feet)  # fmt: skip
