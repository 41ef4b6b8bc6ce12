"""Automatic joint maps: which bone of any humanoid skeleton drives each SMPL joint.

:func:`auto_joint_map` works on a capture's :class:`~smplmocap.capture.mocap.Rig` (any reader's: an
ASF's bones, a BVH's segment rig, whose joint ``j`` runs from BVH joint ``j`` to its primary
child, :meth:`~smplmocap.formats.bvh.BVH.to_capture`; a capture or an ``asf_amc.Skeleton`` are taken
too). It decides in three steps:

1. **Names.** Every bone name is normalised (prefixes such as ``mixamorig:``, ``mixamorig7:``
   and ``Character1_`` dropped, case and punctuation ignored) and split into a side (``Left``,
   ``l``, ``_L`` ...) and a base. Each SMPL limb joint has a list of bases in order of
   preference (``upleg`` before ``hip``, so CMU BVH's ``LHipJoint`` pelvis bone loses to
   ``LeftUpLeg``, while NaturalMotion's ``LeftHipJoint`` is taken when nothing better exists).
   A skeleton that carries a whole naming scheme (:data:`NAME_SCHEMES`: NaturalMotion's
   ``LeftHipJoint`` ... ``LeftFingersJoint``, each bone named after the joint it starts at)
   gets confidence 1 for those names. Helper bones (``*_RIGMESH``, ``*_dum``, twist, roll,
   end and nub bones, the BVH rig's ``a->b`` branches) are never chosen; a ``_dum`` offset
   between a parent and its joint is skipped without breaking the chain. The head is the bone
   named ``Head`` (:data:`HEAD_NAMES`; NaturalMotion's ``UpperNeckJoint``, its head segment,
   when nothing of length is above it), else the top of the chain that leaves the bone both
   arms hang from upwards.
2. **Topology.** The spine is the chain from the root to the head: SMPL spine1 is its first
   bone, spine3 the bone the arms hang from, spine2 the middle one, neck the first bone above
   the arms (further neck bones are folded into the head, as :data:`~smplmocap.imitator.CMU_JOINT_MAP`
   does for CMU's ``upperneck``). A limb joint without a name match is taken from its limb's
   chain (thigh -> shin -> foot, collar -> upper arm -> forearm -> hand), found from the root
   and from the spine; sides without names are told apart by which side of the body they are on.
3. **Check.** A joint chosen by name must lie on its limb's chain (the knee below the hip ...).
   A skeleton whose legs do not run against its spine (a quadruped), or that lacks a joint of
   :data:`REQUIRED`, is refused with one :class:`~smplmocap.errors.RetargetError` naming the SMPL
   joints that found no match.

On a CMU ASF skeleton the result is exactly ``CMU_JOINT_MAP``. ``load_joint_map_file`` reads the
``--joint-map FILE.json`` overrides (``{"left_hip": "Thigh_L", "left_foot": null}``).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..body.families import BODY_JOINT_NAMES, HAND_JOINT_NAMES, SMPL
from ..errors import RetargetError
from .mocap import Capture, Rig

__all__ = [
    "REQUIRED",
    "JointMapping",
    "auto_joint_map",
    "capture_points",
    "for_family",
    "load_joint_map_file",
    "normalise_name",
]

#: SMPL joints every humanoid must provide (the others are mapped when found).
REQUIRED: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "spine1", "spine3", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)  # fmt: skip

#: limb joints (without side) -> name bases, most preferred first
LIMB_BASES: dict[str, tuple[str, ...]] = {
    "hip": ("upleg", "thigh", "femur", "upperleg", "thighbend", "hip", "hipjoint", "leg"),
    "knee": ("leg", "shin", "tibia", "knee", "lowerleg", "calf", "shinbend", "kneejoint"),
    "ankle": ("foot", "ankle", "talus", "anklejoint", "footjoint"),
    "foot": ("toebase", "toes", "toe", "ball", "toe0", "toejoint", "toesjoint", "forefoot"),
    "collar": ("collar", "clavicle", "shoulder", "clavicle0", "collarjoint", "claviclejoint"),
    "shoulder": (
        "upperarm", "arm", "humerus", "shldr", "shldrbend", "shoulder", "shoulderjoint", "uparm",
    ),
    "elbow": ("forearm", "lowerarm", "radius", "elbow", "forearmbend", "elbowjoint", "forearmjoint"),
    "wrist": ("hand", "wrist", "wristjoint", "handjoint"),
    "hand": ("fingers", "fingerbase", "handmiddle1", "middle1", "mid1", "hand1", "fingersjoint"),
}  # fmt: skip

#: naming schemes whose names are less preferred bases above, but which are unambiguous when
#: a skeleton carries the whole scheme (limb joint without side -> base): every limb joint of
#: both sides found by exactly these names, on its chain, gets confidence 1. NaturalMotion's
#: endorphin names each bone after the joint it starts at (``LeftKneeJoint`` is the shin);
#: alone, a ``LHipJoint`` is CMU BVH's pelvis bone, not a thigh.
NAME_SCHEMES: dict[str, dict[str, str]] = {
    "NaturalMotion": {
        "hip": "hipjoint", "knee": "kneejoint", "ankle": "anklejoint", "foot": "toesjoint",
        "collar": "claviclejoint", "shoulder": "shoulderjoint", "elbow": "elbowjoint",
        "wrist": "wristjoint", "hand": "fingersjoint",
    },
}  # fmt: skip

#: limb chains from the body outwards: (SMPL joint without side, ...)
LEG = ("hip", "knee", "ankle", "foot")
ARM = ("collar", "shoulder", "elbow", "wrist", "hand")

#: head bone names (normalised), most preferred first. NaturalMotion's endorphin has no head
#: bone: its ``UpperNeckJoint`` runs from the top of the neck to the top of the head.
HEAD_NAMES: tuple[str, ...] = ("head", "headjoint", "upperneckjoint")

# ``_dum``: NaturalMotion's dof-less offset bones between a parent and the real joint
# (``LeftHipJoint_dum``), also numbered or sided (``_dum1``, ``_dum_L``)
_HELPER = re.compile(
    r"(rigmesh|_dum(?![a-z])|dummy|twist|roll|nub|_end$|end$|site$|helper|^ik|_ik|pole|effector"
    r"|->)",
    re.IGNORECASE,
)
_SIDES = (("left", "L"), ("right", "R"))


def normalise_name(name: str) -> str:
    """Lower-case letters and digits of the name after any ``prefix:`` and ``Character1_``-style prefix."""
    n = name.rsplit(":", 1)[-1]
    n = re.sub(r"^(character|char|bip|biped|skel|rig)\d*[_ ]+", "", n, flags=re.IGNORECASE)
    n = re.sub(r"^bip\d*\s*", "", n, flags=re.IGNORECASE)
    return re.sub(r"[^a-z0-9]", "", n.lower())


def _known_bases() -> frozenset[str]:
    return frozenset(b for bases in LIMB_BASES.values() for b in bases)


def split_side(name: str) -> tuple[str | None, str]:
    """(``"L"``/``"R"``/None, base) of a bone name (``LeftUpLeg`` -> L, upleg; ``lfemur`` ->
    L, femur; ``Thigh_R`` -> R, thigh; ``LHipJoint`` -> L, hipjoint)."""
    raw = name.rsplit(":", 1)[-1]
    n = normalise_name(name)
    known = _known_bases()
    for word, side in _SIDES:
        if n.startswith(word):
            return side, n[len(word) :]
        if n.endswith(word):
            return side, n[: -len(word)]
    if len(n) > 1 and n[0] in "lr" and n[1:] in known:
        return n[0].upper(), n[1:]
    m = re.search(r"[_. ]([LRlr])$", raw)
    if m and n[:-1] in known:
        return m.group(1).upper(), n[:-1]
    if len(n) > 1 and n[-1] in "lr" and n[:-1] in known:
        return n[-1].upper(), n[:-1]
    return None, n


@dataclass(frozen=True, repr=False)
class JointMapping:
    """The map chosen for a skeleton.

    joint_map : SMPL joint -> bone name (as :class:`~smplmocap.imitator.Imitator` takes it).
    confidence : SMPL joint -> 0..1 (1: preferred name on its chain or an override; lower:
        a less preferred name, or found by topology alone).
    how : SMPL joint -> ``"name"``, ``"topology"`` or ``"override"``.
    """

    joint_map: dict[str, str]
    confidence: dict[str, float] = field(default_factory=dict)
    how: dict[str, str] = field(default_factory=dict)

    def table(self) -> str:

        rows = [f"{'SMPL joint':<16}{'bone':<28}{'confidence':>10}  how"]
        for k in SMPL.joint_names:
            if k in self.joint_map:
                rows.append(
                    f"{k:<16}{self.joint_map[k]:<28}{self.confidence.get(k, 1.0):>10.2f}  {self.how.get(k, '')}"
                )
            else:
                rows.append(f"{k:<16}{'-':<28}{'':>10}  unmapped (no relative rotation)")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return f"JointMapping({len(self.joint_map)}/24 mapped)"


# --------------------------------------------------------------------------------------------
# CMU's map and the figures every stage shares (below the imitator, the shape fit and fidelity)
# --------------------------------------------------------------------------------------------

#: SMPL joint -> the CMU ASF bone whose world rotation drives it.
#: Spine: SMPL spine1/2/3 <- lowerback/upperback/thorax, neck <- lowerneck, head <- head
#: (upperneck folded into the head's relative rotation); hands: wrist <- lhand, hand <-
#: lfingers (thumbs and the lwrist forearm-twist bone are not separate SMPL joints; the forearm
#: twist shows at the SMPL wrist). Measured in bench/convert.py section 3 over the five shared
#: trials: of the candidates this map puts the head nearest its capture point (85 mm; with
#: neck <- upperneck 92 mm) with the head facing where the captured head faces (head <-
#: upperneck: 5.6 degrees off), and keeps the shoulders on the capture (17 mm; a
#: shifted spine map: 33 mm); wrist <- lwrist instead would put the palm 22.7 degrees off
#: (4.3 here).
CMU_JOINT_MAP: dict[str, str] = {
    "pelvis": "root",
    "left_hip": "lfemur",
    "right_hip": "rfemur",
    "spine1": "lowerback",
    "left_knee": "ltibia",
    "right_knee": "rtibia",
    "spine2": "upperback",
    "left_ankle": "lfoot",
    "right_ankle": "rfoot",
    "spine3": "thorax",
    "left_foot": "ltoes",
    "right_foot": "rtoes",
    "neck": "lowerneck",
    "left_collar": "lclavicle",
    "right_collar": "rclavicle",
    "head": "head",
    "left_shoulder": "lhumerus",
    "right_shoulder": "rhumerus",
    "left_elbow": "lradius",
    "right_elbow": "rradius",
    "left_wrist": "lhand",
    "right_wrist": "rhand",
    "left_hand": "lfingers",
    "right_hand": "rfingers",
}

#: SMPL joint -> (ASF bone, fraction along it): where on the capture each SMPL joint sits. Used
#: by the shape fit (segment lengths), the pelvis offset and :func:`fidelity` (position errors);
#: independent of which bone drives the joint's rotation, so rotation maps can be compared.
#: Most SMPL joints sit where their bone starts; SMPL's spine3, neck, head and collars sit
#: partway along the ASF thorax, upperneck, head and clavicle (rest heights: SMPL spine3 ~0.30 m
#: above the pelvis, ASF thorax spans 0.25-0.375 m; SMPL collars sit ~8 cm off the midline,
#: half way along the clavicle).
CMU_JOINT_POSITIONS: dict[str, tuple[str, float]] = {
    "pelvis": ("root", 0.0),
    "left_hip": ("lfemur", 0.0),
    "right_hip": ("rfemur", 0.0),
    "spine1": ("upperback", 0.0),
    "left_knee": ("ltibia", 0.0),
    "right_knee": ("rtibia", 0.0),
    "spine2": ("thorax", 0.0),
    "left_ankle": ("lfoot", 0.0),
    "right_ankle": ("rfoot", 0.0),
    "spine3": ("thorax", 0.5),
    "left_foot": ("ltoes", 0.0),
    "right_foot": ("rtoes", 0.0),
    "neck": ("upperneck", 0.5),
    "left_collar": ("lclavicle", 0.5),
    "right_collar": ("rclavicle", 0.5),
    "head": ("head", 0.5),
    "left_shoulder": ("lhumerus", 0.0),
    "right_shoulder": ("rhumerus", 0.0),
    "left_elbow": ("lradius", 0.0),
    "right_elbow": ("rradius", 0.0),
    "left_wrist": ("lhand", 0.0),
    "right_wrist": ("rhand", 0.0),
    "left_hand": ("lfingers", 0.0),
    "right_hand": ("rfingers", 0.0),
}

#: SMPL bones (joint names) whose direction errors make the limb figure of :class:`FidelityReport`.
LIMB_JOINTS: tuple[str, ...] = (
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
)  # fmt: skip

#: Largest |beta| the shape fit may use.
BETA_LIMIT = 3.0


# --------------------------------------------------------------------------------------------


def _rig(source: Any) -> Rig:
    """The :class:`~smplmocap.capture.mocap.Rig` of a rig, a capture, or a reader's skeleton
    (``to_rig()``, an ``asf_amc.Skeleton``)."""
    if isinstance(source, Rig):
        return source
    if isinstance(source, Capture):
        return source.rig
    return source.to_rig()


class _Tree:
    """Bone names, parents, children and rest geometry of a skeleton, helpers marked."""

    def __init__(self, rig: Any) -> None:
        rig = _rig(rig)
        self.names = list(rig.names)
        self.parents = np.asarray(rig.parents, dtype=np.int64)
        self.length = rig.lengths  # (B,) metres
        self.ends = rig.rest_ends()  # (B, 3) metres
        self.starts = np.array(
            [self.ends[p] if p >= 0 else self.ends[i] for i, p in enumerate(self.parents)]
        )
        self.children: list[list[int]] = [[] for _ in self.names]
        for i, p in enumerate(self.parents.tolist()):
            if p >= 0:
                self.children[p].append(i)
        self.helper = [bool(_HELPER.search(n)) for n in self.names]
        self.sides = [split_side(n) for n in self.names]
        self.height = float(np.ptp(self.ends, axis=0).max()) or 1.0

    def is_ancestor(self, a: int, b: int) -> bool:
        """a is b or one of its ancestors."""
        while b >= 0:
            if b == a:
                return True
            b = int(self.parents[b])
        return False

    def real_parent(self, b: int) -> int:
        """Nearest ancestor that is not a helper or a zero-length bone (the root counts)."""
        p = int(self.parents[b])
        while p > 0 and (self.helper[p] or self.length[p] <= 0):
            p = int(self.parents[p])
        return p

    def subtree(self, b: int) -> list[int]:
        out, stack = [], [b]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(self.children[x])
        return out

    def path(self, a: int, b: int) -> list[int]:
        """Bones from a (excluded) down to b (included); [] unless a is an ancestor of b."""
        out = []
        while b >= 0 and b != a:
            out.append(b)
            b = int(self.parents[b])
        return out[::-1] if b == a else []

    def usable(self, b: int) -> bool:
        return b > 0 and not self.helper[b]


def _by_name(tree: _Tree, joint: str, side: str, taken: set[int]) -> tuple[int, float] | None:
    """Best bone for limb joint ``joint`` on ``side`` by name: (bone, confidence)."""
    bases = LIMB_BASES[joint]
    best: tuple[int, int] | None = None
    for b, (s, base) in enumerate(tree.sides):
        if b in taken or not tree.usable(b) or s != side or base not in bases:
            continue
        rank = bases.index(base)
        if best is None or rank < best[1]:
            best = (b, rank)
    if best is None:
        return None
    return best[0], 1.0 if best[1] == 0 else max(0.6, 0.95 - 0.05 * best[1])


def _head(tree: _Tree) -> tuple[int, float] | None:
    """(bone, confidence) of the head by name (:data:`HEAD_NAMES`). A name of the last rank
    (``UpperNeckJoint``) counts only on the top bone of its chain: nothing of length above it."""
    for rank, want in enumerate(HEAD_NAMES):
        for b, n in enumerate(tree.names):
            if not tree.usable(b) or normalise_name(n) != want:
                continue
            if rank == len(HEAD_NAMES) - 1 and any(
                tree.length[c] > 0 and tree.usable(c) for c in tree.subtree(b)[1:]
            ):
                continue
            return b, 1.0 if rank < 2 else 0.9
    return None


def _head_by_topology(tree: _Tree, found: Mapping[str, tuple[int, float, str]]) -> int | None:
    """The head of a skeleton without a head name: the top of the chain that leaves the bone
    both arms hang from (their nearest common ancestor) upwards, without the arms. The chain
    ends where it ends or branches (a head with jaw or eye bones); its last bone of non-zero
    length is the head. None without both arms or without a chain going up."""
    tops = []
    for p in ("left_", "right_"):
        j = next((p + j for j in ("collar", "shoulder") if p + j in found), None)
        if j is None:
            return None
        tops.append(found[j][0])
    branch = tops[0]
    while branch > 0 and not tree.is_ancestor(branch, tops[1]):
        branch = int(tree.parents[branch])
    if branch <= 0:
        return None
    up = _unit_vec(tree.ends[branch] - tree.ends[0])
    best: list[int] = []
    for c in tree.children[branch]:
        if any(tree.is_ancestor(c, t) for t in tops):
            continue
        chain: list[int] = []
        b: int | None = c
        while b is not None:
            if tree.usable(b) and tree.length[b] > 0:
                chain.append(b)
            kids = [k for k in tree.children[b] if tree.usable(k)] or tree.children[b]
            b = kids[0] if len(kids) == 1 else None
        if chain and (tree.ends[chain[-1]] - tree.ends[branch]) @ up > 0 and len(chain) > len(best):
            best = chain
    return best[-1] if best else None


def _whole_schemes(tree: _Tree, found: dict[str, tuple[int, float, str]]) -> None:
    """Confidence 1 for the limb joints of a naming scheme (:data:`NAME_SCHEMES`) the skeleton
    carries whole: every joint of both sides found by that scheme's name."""
    for scheme in NAME_SCHEMES.values():
        keys = [(p + j, base) for p in ("left_", "right_") for j, base in scheme.items()]
        if all(k in found and found[k][2] == "name" and tree.sides[found[k][0]][1] == base
               for k, base in keys):  # fmt: skip
            for k, _ in keys:
                found[k] = (found[k][0], 1.0, "name")


def _chain_bones(tree: _Tree, bones: list[int]) -> list[int]:
    return [b for b in bones if tree.usable(b) and tree.length[b] > 0]


def _limb(
    tree: _Tree, joints: tuple[str, ...], side: str, top: int, taken: set[int]
) -> dict[str, tuple[int, float, str]]:
    """Map one limb: by name, then the chain below the first named joint (topology)."""
    out: dict[str, tuple[int, float, str]] = {}
    for j in joints:
        hit = _by_name(tree, j, side, taken)
        if hit is not None and tree.is_ancestor(top, hit[0]):
            out[j] = (hit[0], hit[1], "name")
            taken.add(hit[0])
    # keep only joints in chain order (each below the previous one)
    last = None
    for j in joints:
        if j not in out:
            continue
        b = out[j][0]
        if last is not None and not tree.is_ancestor(last, b):
            taken.discard(b)
            del out[j]
            continue
        last = b
    return out


def _chain_from(tree: _Tree, start: int) -> list[int]:
    """Usable bones of non-zero length from ``start`` outwards along the largest subtrees."""
    out: list[int] = []
    b: int | None = start
    while b is not None:
        if tree.usable(b) and tree.length[b] > 0:
            out.append(b)
        kids = tree.children[b]
        b = max(kids, key=lambda c: len(tree.subtree(c))) if kids else None
    return out


def _topology_limbs(tree: _Tree, found: dict, taken: set[int], head: int | None) -> None:
    """Legs and arms the names did not give: legs are the chains off the root with a bone
    pointing down, arms the longest chains off the spine; the side is the side of the body
    (+x left, the imitator's rest faces +z). A first arm bone much shorter than the next is
    the collar."""
    up = (
        _unit_vec(tree.ends[head] - tree.ends[0]) if head is not None else np.array([0.0, 1.0, 0.0])
    )
    root_x = tree.ends[0][0]
    spine = set(tree.path(0, head)) | {0} if head is not None else {0}
    for prefix, want in (("left_", 1.0), ("right_", -1.0)):
        if prefix + "hip" not in found:
            best = None
            for c in range(1, len(tree.names)):
                if c in taken or c in spine or tree.real_parent(c) != 0 or not tree.usable(c):
                    continue
                chain = [b for b in _chain_from(tree, c) if b not in taken]
                down = [
                    i
                    for i, b in enumerate(chain)
                    if _unit_vec(tree.ends[b] - tree.starts[b]) @ up < -0.7
                ]
                if not down or len(chain) - down[0] < 2:
                    continue
                legs = chain[down[0] :]
                if np.sign(tree.starts[legs[0]][0] - root_x) != want:
                    continue
                if best is None or len(legs) > len(best):
                    best = legs
            if best is not None:
                for joint, b in zip(LEG, best):
                    found[prefix + joint] = (b, 0.6, "topology")
                    taken.add(b)
        if prefix + "shoulder" not in found and head is not None:
            best = None
            for c in range(1, len(tree.names)):
                if c in taken or c in spine or tree.parents[c] < 0:
                    continue
                if int(tree.parents[c]) not in spine or tree.real_parent(c) == 0:
                    continue
                chain = [b for b in _chain_from(tree, c) if b not in taken]
                if len(chain) < 3:
                    continue
                if np.sign(tree.ends[chain[-1]][0] - root_x) != want:
                    continue
                if best is None or len(chain) > len(best):
                    best = chain
            if best is not None:
                has_collar = len(best) >= 4 and tree.length[best[0]] < 0.75 * tree.length[best[1]]
                joints = ARM if has_collar else ARM[1:]
                for joint, b in zip(joints, best):
                    if prefix + joint not in found:
                        found[prefix + joint] = (b, 0.6, "topology")
                        taken.add(b)


def _unit_vec(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def auto_joint_map(
    skeleton: Any, overrides: Mapping[str, str | None] | None = None
) -> JointMapping:
    """The :class:`JointMapping` for ``skeleton`` (see the module docstring).

    overrides : SMPL joint -> bone name (None: leave the joint unmapped), applied last.
    Raises :class:`RetargetError` for a skeleton that is not a humanoid, naming the SMPL
    joints that found no match.
    """
    skeleton = _rig(skeleton)
    tree = _Tree(skeleton)

    if set(BODY_JOINT_NAMES) <= set(tree.names):
        # a skeleton of the SMPL family (this package's BVH export of SMPL, SMPL+H or SMPL-X)
        found_smpl = {
            k: (tree.names.index(k), 1.0, "name") for k in SMPL.joint_names if k in tree.names
        }
        return _finish(skeleton, tree, found_smpl, overrides, [])
    found: dict[str, tuple[int, float, str]] = {"pelvis": (0, 1.0, "topology")}
    taken: set[int] = {0}
    for side, prefix in (("L", "left_"), ("R", "right_")):
        for joints in (LEG, ARM):
            got = _limb(tree, joints, side, 0, taken)
            found.update({prefix + k: v for k, v in got.items()})
    _whole_schemes(tree, found)
    # the head: by name, else the top of the chain above the arms (NaturalMotion)
    named_head = _head(tree)
    head, head_conf, head_how = (*named_head, "name") if named_head else (None, 0.0, "")
    if head is None:
        head = _head_by_topology(tree, found)
        head_conf, head_how = 0.8, "topology"
    # limbs without names: by topology and the side of the body
    _topology_limbs(tree, found, taken, head)
    # spine: the chain from the root to the head; arms hang from spine3
    if head is not None:
        # zero-length bones stay: a BVH joint placed on its child (cgspeed's Spine1) still
        # turns everything above it
        chain = [b for b in tree.path(0, head) if tree.usable(b)]
        arm_tops = [
            found[p + j][0] for p in ("left_", "right_") for j in ("collar", "shoulder")
            if p + j in found
        ]  # fmt: skip
        branch = [
            i
            for i, b in enumerate(chain)
            if any(tree.is_ancestor(b, a) and a != b for a in arm_tops)
        ]
        cut = branch[-1] if branch else len(chain) - 2
        spine, above = chain[: cut + 1], chain[cut + 1 :]
        if above and above[-1] == head:
            above = above[:-1]
        if spine and spine[-1] == head:
            spine = spine[:-1]
        if spine:
            n = len(spine)
            found["spine1"] = (spine[0], 1.0, "topology")
            found["spine2"] = (spine[n // 2] if n >= 3 else spine[0], 0.9, "topology")
            found["spine3"] = (spine[-1], 1.0, "topology")
        if above:
            named = "neck" in normalise_name(tree.names[above[0]])
            found["neck"] = (above[0], 1.0 if named else 0.8, "topology")
        found["head"] = (head, head_conf, head_how)
    # humanoid check: the legs run against the spine
    reasons = []
    if head is not None:
        spine_dir = tree.ends[head] - tree.ends[0]
        for p in ("left_", "right_"):
            if p + "hip" in found and p + "ankle" in found:
                leg = tree.ends[found[p + "ankle"][0]] - tree.starts[found[p + "hip"][0]]
                cos = float(leg @ spine_dir) / (
                    np.linalg.norm(leg) * np.linalg.norm(spine_dir) + 1e-12
                )
                if cos > -0.5:
                    reasons.append(f"its {p}leg does not run against its spine (cos {cos:.2f})")
                    found.pop(p + "hip", None)
    return _finish(skeleton, tree, found, overrides, reasons)


def _finish(
    skeleton: Any,
    tree: _Tree,
    found: dict[str, tuple[int, float, str]],
    overrides: Mapping[str, str | None] | None,
    reasons: list[str],
) -> JointMapping:
    """Apply the overrides, check the required joints, order by SMPL joint."""
    joint_map = {k: tree.names[v[0]] for k, v in found.items()}
    confidence = {k: v[1] for k, v in found.items()}
    how = {k: v[2] for k, v in found.items()}
    if overrides:
        for k, v in overrides.items():
            if v is None:
                for d in (joint_map, confidence, how):
                    d.pop(k, None)
            else:
                if v not in tree.names:
                    raise RetargetError(
                        f"joint map override {k} -> {v!r}: the skeleton has no bone {v!r}"
                    )
                joint_map[k], confidence[k], how[k] = v, 1.0, "override"
    missing = [k for k in REQUIRED if k not in joint_map]
    if missing:
        where = getattr(skeleton, "path", None) or getattr(skeleton, "name", "skeleton")
        why = f" ({'; '.join(reasons)})" if reasons else ""
        raise RetargetError(
            f"{where}: not a humanoid skeleton the joint mapper understands{why}: no bone found "
            f"for SMPL {', '.join(missing)}. Pass a joint map (--joint-map FILE.json, "
            f'{{"SMPL joint": "bone name"}}) to map it by hand.'
        )
    order = {k: i for i, k in enumerate(SMPL.joint_names)}
    keys = sorted(joint_map, key=lambda k: order.get(k, 99))
    return JointMapping(
        {k: joint_map[k] for k in keys},
        {k: confidence[k] for k in keys},
        {k: how[k] for k in keys},
    )


def joint_positions(skeleton: Any, joint_map: Mapping[str, str]) -> dict[str, tuple[str, float]]:
    """SMPL joint -> (bone, fraction along it): where on ``skeleton`` each mapped SMPL joint
    sits, by the rule :data:`~smplmocap.imitator.CMU_JOINT_POSITIONS` follows on CMU bones:
    spine1 and spine2 at the far ends of their bones, spine3, the collars and the head half way
    along theirs, the neck half way along the bone above it (the head bone's parent chain),
    every other joint where its bone starts. On a CMU skeleton with ``CMU_JOINT_MAP`` this is
    ``CMU_JOINT_POSITIONS`` (as points)."""
    rig = _rig(skeleton)
    names = list(rig.names)
    parents = np.asarray(rig.parents)
    out: dict[str, tuple[str, float]] = {k: (v, 0.0) for k, v in joint_map.items()}
    for k in ("spine1", "spine2"):
        if k in joint_map:
            out[k] = (joint_map[k], 1.0)
    for k in ("spine3", "left_collar", "right_collar", "head"):
        if k in joint_map:
            out[k] = (joint_map[k], 0.5)
    if "neck" in joint_map and "head" in joint_map and joint_map["head"] in names:
        neck, b = names.index(joint_map["neck"]), names.index(joint_map["head"])
        above = None
        while b >= 0 and int(parents[b]) >= 0:  # the bone on the path just above the neck's
            p = int(parents[b])
            if p == neck:
                above = b
                break
            b = p
        if above is not None and above != names.index(joint_map["head"]):
            out["neck"] = (names[above], 0.5)
    return out


def load_joint_map_file(path: str | os.PathLike[str]) -> dict[str, str | None]:
    """Read a ``--joint-map`` JSON file: an object SMPL joint -> bone name (or null)."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise RetargetError(f"{path}: not valid JSON ({exc})") from None
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: joint map file not found (expected a JSON file)") from None
    except IsADirectoryError:
        raise IsADirectoryError(f"{path}: is a folder, expected the joint map JSON file") from None
    except UnicodeDecodeError as exc:
        raise RetargetError(f"{path}: not a UTF-8 text file ({exc.reason}), expected JSON") from None
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and (v is None or isinstance(v, str)) for k, v in data.items()
    ):
        raise RetargetError(f'{path}: expected a JSON object {{"SMPL joint": "bone name" or null}}')
    unknown = sorted(set(data) - set(SMPL.joint_names) - set(sum(HAND_JOINT_NAMES.values(), ())))
    if unknown:
        raise RetargetError(f"{path}: unknown SMPL joints {', '.join(unknown)}")
    return data


def for_family(joint_map: Mapping[str, str], joint_names: Sequence[str]) -> dict[str, str]:
    """``joint_map`` (SMPL joint names) onto a body of the SMPL family with ``joint_names``.

    The 22 body joints have the same names in SMPL, SMPL+H and SMPL-X, so they carry over by
    name; SMPL's ``left_hand`` / ``right_hand`` drop on SMPL+H and SMPL-X, whose hands are
    finger chains the imitator poses itself. Raises :class:`RetargetError` for a name that is
    no joint of SMPL's nor of the body's.
    """
    names = set(joint_names)
    unknown = sorted(set(joint_map) - names - set(SMPL.joint_names))
    if unknown:
        raise RetargetError(f"joint_map names SMPL joints that do not exist: {', '.join(unknown)}")
    return {k: v for k, v in joint_map.items() if k in names}


def capture_points(
    point_of: Mapping[int, tuple[int, float]], parents: ArrayLike, ends: ArrayLike, num_joints: int
) -> NDArray[np.float64]:
    """(..., num_joints, 3) where each mapped SMPL joint sits on the capture, from the segment
    ends (..., B, 3): joint k at ``start + fraction * (end - start)`` of its capture segment
    (``point_of[k] = (segment, fraction)``, as :func:`joint_positions` and
    :data:`CMU_JOINT_POSITIONS` name them), a segment starting at its parent's end; unmapped
    joints NaN. parents : (B,) the rig's."""
    ends = np.asarray(ends, np.float64)
    sp = np.asarray(parents)
    out = np.full(ends.shape[:-2] + (num_joints, 3), np.nan)
    for k, (b, frac) in point_of.items():
        end = ends[..., b, :]
        start = end if b == 0 else ends[..., sp[b], :]
        out[..., k, :] = start + frac * (end - start)
    return out
