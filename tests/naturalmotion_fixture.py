"""A NaturalMotion (endorphin) ASF/AMC pair, written here from the Acclaim ASF/AMC definition.

The real exports are not available to the suite, so this module writes one with endorphin's
layout: its bone names and hierarchy (``*_dum`` helper bones without dofs between a parent and
the real joint, a zero-length ``UpperSpineJoint`` whose rigid ``LowerNeckJoint_dum`` and
``*ClavicleJoint_dum`` children carry the chest, ``UpperNeckJoint`` as the head segment, a
``*ForearmTwistJoint`` in each forearm), its local ``axis`` angles (the left limbs' frames
turned 180 degrees about y, so their ``rx`` axis points to -x), ``rx ry rz`` dofs with
``(-inf inf)`` limits, ``:units length 0.01`` and bone lengths in metres (a 1.83 m person).

Motion: the bundled CMU 07_05 walk, bone for bone. Every endorphin bone moves as the CMU bone
playing its part (``NM_FROM_CMU``; a ``_dum`` bone has no dof and turns with its parent): its
rest frame (the bone's direction and, for a hinge, its flexion axis in the T-pose,
:data:`FLEXION`) is carried onto the CMU bone's rest frame (direction and Acclaim ``rx`` axis,
CMU's flexion axis) and from there by the CMU bone's world rotation, ``W_nm = W_cmu F_cmu
F_nm^T``. So an endorphin knee bends about its own flexion axis, as a real endorphin knee does,
not about CMU's. The AMC values are each bone's rotation relative to its parent, in the bone's
own axes (``M = C^-1 L C``), as ``rx ry rz`` Euler angles (x applied first: ``M = Rz Ry Rx``).
The capture is known independently of the reader: every limb of the endorphin skeleton points
and bends as CMU's does (``nm_world_rotations``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: (name, parent, direction, length in metres, axis angles XYZ in degrees, has dofs)
_SPINE = [
    ("LowerSpineJoint_dum", "root", (0, 1, 0), 0.0845399, (0, 0, 0), False),
    ("LowerSpineJoint", "LowerSpineJoint_dum", (0, 1, 0), 0.11, (-90, 0, 90), True),
    ("MiddleSpineJoint", "LowerSpineJoint", (0, 1, 0), 0.155, (-90, 0, 90), True),
    ("UpperSpineJoint", "MiddleSpineJoint", (1, 0, 0), 0.0, (-90, 0, 90), True),
    ("LowerNeckJoint_dum", "UpperSpineJoint", (0, 0.98474, -0.174034), 0.264029, (-90, 0, 90), False),
    ("LowerNeckJoint", "LowerNeckJoint_dum", (0, 1, 0), 0.09, (-90, 0, 90), True),
    ("UpperNeckJoint", "LowerNeckJoint", (0, 1, 0), 0.2, (-90, 0, 90), True),
]  # fmt: skip


def _arm(side: str) -> list:
    s = 1.0 if side == "Left" else -1.0
    ax = (180, 0, 180) if side == "Left" else (0, 0, 0)
    return [
        (f"{side}ClavicleJoint_dum", "UpperSpineJoint", (0.129217 * s, 0.96913, -0.209978), 0.247645, (-90, 0, 90), False),
        (f"{side}ClavicleJoint", f"{side}ClavicleJoint_dum", (0.967597 * s, -0.244961, 0.0612403), 0.163291, ax, True),
        (f"{side}ShoulderJoint", f"{side}ClavicleJoint", (0.99998 * s, 0, 0.00629909), 0.317506, ax, True),
        (f"{side}ElbowJoint", f"{side}ShoulderJoint", (s, 0, 0), 0.1325, ax, True),
        (f"{side}ForearmTwistJoint", f"{side}ElbowJoint", (s, 0, 0), 0.135, ax, True),
        (f"{side}WristJoint", f"{side}ForearmTwistJoint", (0.992278 * s, -0.124035, 0), 0.0806226, ax, True),
        (f"{side}FingersJoint", f"{side}WristJoint", (s, 0, 0), 0.08, (-90, -90 * s, 0), True),
    ]  # fmt: skip


def _leg(side: str) -> list:
    s = 1.0 if side == "Left" else -1.0
    ax = (180, 0, 180) if side == "Left" else (0, 0, 0)
    foot = (180, -90, 0) if side == "Left" else (-180, -90, 0)
    return [
        (f"{side}HipJoint_dum", "root", (0.99873 * s, 0.05038, 0), 0.0901144, (0, 0, 0), False),
        (f"{side}HipJoint", f"{side}HipJoint_dum", (0.0114409 * s, -0.999935, 0), 0.437029, (-90, 0, -90), True),
        (f"{side}KneeJoint", f"{side}HipJoint", (0, -0.999959, -0.00904741), 0.453169, ax, True),
        (f"{side}AnkleJoint", f"{side}KneeJoint", (0, -0.527973, 0.849261), 0.0754774, ax, True),
        (f"{side}MidFootJoint", f"{side}AnkleJoint", (0, 0, 1), 0.068, foot, True),
        (f"{side}ToesJoint", f"{side}MidFootJoint", (0, 0, 1), 0.06, foot, True),
    ]  # fmt: skip


#: endorphin's bone order: spine and head, right arm, left arm, right leg, left leg
BONES = _SPINE + _arm("Right") + _arm("Left") + _leg("Right") + _leg("Left")

#: endorphin bone -> the CMU bone whose world rotation it takes (``_dum`` bones: none)
NM_FROM_CMU: dict[str, str] = {
    "LowerSpineJoint": "lowerback",
    "MiddleSpineJoint": "upperback",
    "UpperSpineJoint": "thorax",
    "LowerNeckJoint": "lowerneck",
    "UpperNeckJoint": "head",
}
for _side, _s in (("Left", "l"), ("Right", "r")):
    NM_FROM_CMU.update({
        f"{_side}ClavicleJoint": f"{_s}clavicle", f"{_side}ShoulderJoint": f"{_s}humerus",
        f"{_side}ElbowJoint": f"{_s}radius", f"{_side}ForearmTwistJoint": f"{_s}wrist",
        f"{_side}WristJoint": f"{_s}hand", f"{_side}FingersJoint": f"{_s}fingers",
        f"{_side}HipJoint": f"{_s}femur", f"{_side}KneeJoint": f"{_s}tibia",
        f"{_side}AnkleJoint": f"{_s}foot", f"{_side}MidFootJoint": f"{_s}foot",
        f"{_side}ToesJoint": f"{_s}toes",
    })  # fmt: skip

#: what each SMPL joint should be driven by (the bone that starts at that joint)
EXPECTED_MAP: dict[str, str] = {
    "pelvis": "root",
    "spine1": "LowerSpineJoint",
    "spine2": "MiddleSpineJoint",
    "spine3": "UpperSpineJoint",
    "neck": "LowerNeckJoint",
    "head": "UpperNeckJoint",
}
for _side in ("Left", "Right"):
    _p = _side.lower() + "_"
    EXPECTED_MAP.update({
        _p + "hip": f"{_side}HipJoint", _p + "knee": f"{_side}KneeJoint",
        _p + "ankle": f"{_side}AnkleJoint", _p + "foot": f"{_side}ToesJoint",
        _p + "collar": f"{_side}ClavicleJoint", _p + "shoulder": f"{_side}ShoulderJoint",
        _p + "elbow": f"{_side}ElbowJoint", _p + "wrist": f"{_side}WristJoint",
        _p + "hand": f"{_side}FingersJoint",
    })  # fmt: skip


def _fmt(x: float) -> str:
    return f"{float(x):.6g}"


def _axis_matrix(angles_deg) -> np.ndarray:
    """C of an ``axis a b c XYZ`` line: x applied first, about fixed axes (Rz Ry Rx)."""
    return Rotation.from_euler("xyz", angles_deg, degrees=True).as_matrix()


def write_asf(unit: str = "m") -> str:
    """The ASF text. unit ``"m"``: lengths in metres as endorphin writes them; ``"cm"``:
    the same skeleton in centimetres (both with ``length 0.01``)."""
    k = 100.0 if unit == "cm" else 1.0
    out = [
        "# Acclaim Skeleton File, written from the ASF definition (endorphin's layout)",
        ":version 1.10",
        ":name character01ASF",
        ":units",
        "  length 0.01",
        "  mass   1",
        "  angle  deg",
        ":documentation",
        "  NaturalMotion Export",
        ":root",
        "  axis XYZ",
        "  order tx ty tz rx ry rz ",
        "  position    0 0 0",
        "  orientation 0 0 0",
        ":bonedata",
    ]
    for i, (name, _parent, d, length, axis, dof) in enumerate(BONES, start=1):
        out += [
            "  begin",
            f"    id {i}",
            f"    name {name}",
            f"    direction {' '.join(_fmt(v) for v in d)}",
            f"    length {_fmt(length * k)}",
            f"    axis {' '.join(_fmt(v) for v in axis)} XYZ",
        ]
        if dof:
            out += ["    dof rx ry rz ", "    limits (-inf inf)", "           (-inf inf)",
                    "           (-inf inf)"]  # fmt: skip
        out.append("  end")
    children: dict[str, list[str]] = {}
    for name, parent, *_ in BONES:
        children.setdefault(parent, []).append(name)
    out += [":hierarchy", "  begin"]
    for parent in ["root"] + [b[0] for b in BONES]:
        if parent in children:
            out.append(f"    {parent} {' '.join(children[parent])}")
    out += ["  end", ""]
    return "\n".join(out)


def cmu_world_rotations(frames: slice = slice(0, 120)):
    """(CMU skeleton, FKResult) of the bundled 07_05 walk, ``frames`` of it."""
    from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf
    from smplmocap.samples import sample_amc, sample_asf

    skel = read_asf(sample_asf())
    motion = read_amc(sample_amc(), skel).crop(frames.start or 0, frames.stop, frames.step or 1)
    return skel, motion, forward_kinematics(skel, motion)


#: flexion axes of the endorphin hinges in the T-pose (world: +x the body's left, +z forward):
#: hips, knees and ankles about x, the arms (swinging forward) about the vertical
FLEXION: dict[str, tuple[float, float, float]] = {}
for _side, _s in (("Left", -1.0), ("Right", 1.0)):
    FLEXION.update({f"{_side}{j}Joint": (1.0, 0.0, 0.0) for j in ("Hip", "Knee", "Ankle")})
    FLEXION.update({f"{_side}{j}Joint": (0.0, _s, 0.0) for j in ("Shoulder", "Elbow")})


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def _frame(d, u) -> np.ndarray:
    """[d, u, d x u] with u made perpendicular to d (columns)."""
    d = _unit(d)
    u = _unit(np.asarray(u, np.float64) - np.dot(u, d) * d)
    return np.stack([d, u, np.cross(d, u)], axis=1)


def _turn(a, b) -> np.ndarray:
    """The smallest rotation taking direction a onto direction b (Rodrigues)."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def _foot_vector(ankle: str) -> np.ndarray:
    """Rest vector from the ankle to the ball (the start of the toes): the ankle and mid-foot
    bones together, the segment CMU's foot bone spans."""
    side = ankle[: -len("AnkleJoint")]
    bones = {b[0]: b for b in BONES}
    return sum(
        np.asarray(bones[n][2], float) * bones[n][3]
        for n in (f"{side}AnkleJoint", f"{side}MidFootJoint")
    )


def rest_offsets(cmu_skel) -> dict[str, np.ndarray]:
    """endorphin bone -> (3, 3) O with ``W_nm = W_cmu O``: its rest frame onto its CMU bone's.
    Hinges match direction and flexion axis (CMU's: the bone's ``rx`` axis; the ankle's
    direction is the whole foot's, ankle to ball, as CMU's foot bone runs); other bones carry
    their parent's offset, turned the least that puts their direction on the CMU bone's (a
    zero-length bone: not turned)."""
    out = {"root": np.eye(3)}
    for name, parent, d, _l, _a, _dof in BONES:
        cmu = NM_FROM_CMU.get(name)
        if cmu is None:
            out[name] = out[parent]
            continue
        bone = cmu_skel.bone(cmu)
        if name in FLEXION:
            if name.endswith("AnkleJoint"):  # the foot as a whole: ankle to ball, as CMU's foot
                d = _foot_vector(name)
            out[name] = _frame(bone.direction, bone.C[:, 0]) @ _frame(d, FLEXION[name]).T
        elif _l == 0:  # a zero-length bone's direction means nothing
            out[name] = out[parent]
        else:
            carried = out[parent]
            out[name] = _turn(carried @ np.asarray(d, float), bone.direction) @ carried
    return out


def nm_world_rotations(cmu_skel, cmu_fk) -> dict[str, np.ndarray]:
    """endorphin bone -> (F, 3, 3) world rotation ``W_cmu O`` (see :func:`rest_offsets`); a
    ``_dum`` bone turns with its parent."""
    names = list(cmu_skel.bone_names)
    W = np.asarray(cmu_fk.glob_rotmats)
    O = rest_offsets(cmu_skel)
    out = {"root": W[:, names.index("root")]}
    for name, parent, *_ in BONES:
        cmu = NM_FROM_CMU.get(name)
        out[name] = W[:, names.index(cmu)] @ O[name] if cmu else out[parent]
    return out


def write_amc(unit: str = "m", frames: slice = slice(0, 120)) -> str:
    """The AMC text of the walk on the endorphin skeleton (see the module docstring)."""
    from smplmocap.asf_amc import rest_positions

    k = 100.0 if unit == "cm" else 1.0
    cmu_skel, _, fk = cmu_world_rotations(frames)
    W = nm_world_rotations(cmu_skel, fk)
    nframes = W["root"].shape[0]
    # the root: CMU's pelvis path, its height scaled to the longer endorphin legs
    nm_leg = 0.437029 + 0.453169 + 0.0754774 * 0.527973 - 0.0901144 * 0.05038
    cmu_rest = rest_positions(cmu_skel)
    cmu_leg = cmu_rest[0, 1] - cmu_rest[cmu_skel.bone_index("lfoot"), 1]
    root_t = np.asarray(fk.root_position) * (nm_leg / cmu_leg)
    root_e = Rotation.from_matrix(W["root"]).as_euler("xyz", degrees=True)  # (F, 3)
    values: dict[str, np.ndarray] = {}
    for name, parent, _d, _l, axis, dof in BONES:
        if not dof:
            continue
        C = _axis_matrix(axis)
        L = np.swapaxes(W[parent], -1, -2) @ W[name]  # (F, 3, 3) relative, world-aligned axes
        M = C.T @ L @ C
        values[name] = Rotation.from_matrix(M).as_euler("xyz", degrees=True)
    out = [":FULLY-SPECIFIED", ":DEGREES"]
    for f in range(nframes):
        out.append(str(f + 1))
        out.append("root " + " ".join(_fmt(v) for v in (*(root_t[f] * k), *root_e[f])))
        for name in sorted(values):  # endorphin writes the bones alphabetically
            out.append(f"{name} " + " ".join(_fmt(v) for v in values[name][f]))
    return "\n".join(out) + "\n"


def write_pair(folder, unit: str = "m", frames: slice = slice(0, 120)):
    """(asf path, amc path) written into ``folder``."""
    from pathlib import Path

    folder = Path(folder)
    asf, amc = folder / f"endorphin_{unit}.asf", folder / f"endorphin_{unit}.amc"
    asf.write_text(write_asf(unit))
    amc.write_text(write_amc(unit, frames))
    return asf, amc
