"""Captured fingers onto the hands of SMPL+H and SMPL-X, on plain arrays (format-neutral).

A capture is seen here as *points*: ``names`` (B,), ``parents`` (B,) and positions (B, 3) or
(F, B, 3) in metres, one per joint, each joint's segment running from its point to its
child's (a BVH joint and its End Site; an Acclaim bone's start and far end). The segment of a
point turns with that point's world rotation (F, B, 3, 3): ``seg(t) = W(t) r`` with ``r`` fixed
in the point's own frame. Nothing here knows a file format.

1. :func:`detect_fingers` finds, for each hand and each of index, middle, ring, pinky and
   thumb, up to three capture joints that drive the finger's three model joints, and the tip
   that ends the last segment: by name (Mixamo ``LeftHandIndex1..4``, Rokoko/Neuron with their
   ``LeftInHandIndex`` metacarpal helpers, Xsens ``LeftSecondPP/MP/DP``, cgspeed ``LThumb``,
   DAZ ``lIndex1``, MotionBuilder, NaturalMotion ``...Joint``; helper and end bones ``*_End``,
   ``*4``, ``*_end`` skipped), else by topology (the unbranched chains below the wrist, the
   thumb the one furthest off the hand's axis, the others in order away from it). CMU's
   two-bone hands (``lfingers``, ``lthumb``) give a one-joint ``fingers`` chain that can drive
   the four fingers together, and a one-joint thumb.
2. :func:`finger_rotvecs` is the world-rotation transfer, as for the body: each model finger
   joint ``k`` driven by capture joint ``c`` gets ``G_k(t) = W_c(t) A_k``, where the rest
   alignment ``A_k`` takes the model's rest segment onto the capture segment (in the capture
   joint's frame) *and* the model's flexion axis onto the capture's bending axis, measured from
   the motion (the axis nearest the normals of the bends at both ends of the segment, as for
   knees and elbows); where the motion shows no bend, the model's axis as the posed wrist
   carries it. Then ``R_k = G_parent^T G_k`` and continuous axis-angle
   (:func:`smplmocap.geometry.rotations.continuous_rotvecs_from_rotmats`, the principal-branch contract).
   So every finger segment points exactly where its captured segment points.
3. :func:`finger_direction_errors` measures that, per finger, from posed model joints.

Public: :data:`FINGERS`, :class:`FingerChain`, :class:`HandChains`, :func:`detect_fingers`,
:func:`finger_rotvecs`, :func:`finger_direction_errors`, :func:`model_finger_joints`.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry.rotations import continuous_rotvecs_from_rotmats

__all__ = [
    "FINGERS",
    "MIN_BEND_DEG",
    "FingerChain",
    "HandChains",
    "detect_fingers",
    "finger_direction_errors",
    "finger_rotvecs",
    "model_finger_joints",
]

#: the fingers in the order reports list them
FINGERS: tuple[str, ...] = ("index", "middle", "ring", "pinky", "thumb")
SIDES: tuple[str, ...] = ("left", "right")
#: a capture whose finger bends less than this over the whole motion shows no bending axis
MIN_BEND_DEG = 10.0
#: the model's palm faces this way in its rest pose (SMPL+H / SMPL-X: T-pose, palms down, Y-up)
PALM_NORMAL = np.array([0.0, -1.0, 0.0])

_FINGER_WORDS = {
    "thumb": "thumb", "index": "index", "middle": "middle", "mid": "middle", "ring": "ring",
    "pinky": "pinky", "pinkie": "pinky", "little": "pinky", "fingers": "fingers",
    # Xsens MVN (gloves): First..Fifth with MC / PP / MP / DP segments
    "first": "thumb", "second": "index", "third": "middle", "fourth": "ring", "fifth": "pinky",
}  # fmt: skip
_NAME = re.compile(
    r"^(?P<pre>inhand|hand|finger|)(?P<finger>" + "|".join(sorted(_FINGER_WORDS, key=len, reverse=True))
    + r")(?P<rest>.*)$"
)
_XSENS = {"mc": 0, "pp": 1, "mp": 2, "dp": 3}
_END = re.compile(r"(end|nub|tip|site|top)$")


def _normalise(name: str) -> str:
    n = name.rsplit(":", 1)[-1]
    n = re.sub(r"^(character|char|bip|biped|skel|rig)\d*[_ ]+", "", n, flags=re.IGNORECASE)
    return re.sub(r"[^a-z0-9]", "", n.lower())


def parse_finger_name(name: str) -> tuple[str, str, int | None, str] | None:
    """``(side, finger, number, role)`` of a finger bone's name, or None for any other bone.

    side "left" / "right"; finger one of :data:`FINGERS` or ``"fingers"`` (CMU's four together);
    number the joint's place along the finger (None: unnumbered, 0: a metacarpal); role
    ``"joint"``, ``"meta"`` (metacarpal helpers: Neuron's ``InHand``, Xsens ``MC``) or ``"end"``.
    """
    raw = name.rsplit(":", 1)[-1]
    n = _normalise(name)
    side = None
    for word in SIDES:
        if n.startswith(word):
            side, n = word, n[len(word) :]
            break
    if side is None:
        m = re.search(r"[_. ]([LRlr])$", raw)
        if m:
            side, n = ("left" if m.group(1) in "Ll" else "right"), n[:-1]
        elif m := re.search(r"(left|right)$", n):
            side, n = m.group(1), n[: m.start()]
        elif n[:1] in ("l", "r") and _NAME.match(n[1:]):
            side, n = ("left" if n[0] == "l" else "right"), n[1:]
    if side is None:
        return None
    n = re.sub(r"joint$", "", n)  # NaturalMotion's ``LeftHandIndex1Joint``
    m = _NAME.match(n)
    if not m:
        return None
    finger = _FINGER_WORDS[m.group("finger")]
    rest = m.group("rest")
    role = "meta" if m.group("pre") == "inhand" else "joint"
    number: int | None = None
    if _END.search(rest):
        role = "end"
    elif rest in _XSENS and m.group("finger") in ("first", "second", "third", "fourth", "fifth"):
        number = _XSENS[rest] + (1 if finger == "thumb" else 0)  # Xsens thumb: MC PP DP
        if number == 0:
            role = "meta"
    elif rest in ("meta", "metacarpal", "carpal", "mc"):
        role = "meta"
    elif re.fullmatch(r"\d+", rest):
        number = int(rest)
    elif rest:
        return None
    if finger == "fingers" and rest and role != "end":
        return None
    return side, finger, number, role


@dataclass(frozen=True)
class FingerChain:
    """The capture joints that drive one finger.

    joints : capture point indices driving the finger's model joints 1, 2, 3 in order (1 to 3
    of them; model joints beyond keep no rotation of their own); tip : the point ending the last
    segment, or None (then the last joint has no direction of its own and is dropped).
    how : "name", "topology", "override" or "shared" (CMU's one ``fingers`` bone for all four).
    """

    side: str
    finger: str
    joints: tuple[int, ...]
    tip: int | None
    confidence: float
    how: str
    names: tuple[str, ...]

    def __repr__(self) -> str:
        return f"FingerChain({self.side} {self.finger}: {', '.join(self.names)}, {self.how} {self.confidence:.2f})"


@dataclass(frozen=True)
class HandChains:
    """Every finger chain found: ``chains[(side, finger)]``; ``shared`` the CMU-style
    one-bone ``fingers`` chains, by side (used for the four fingers only on request)."""

    chains: Mapping[tuple[str, str], FingerChain]
    shared: Mapping[str, FingerChain]

    def usable(self, min_joints: int = 2, *, use_shared: bool = False) -> dict[tuple[str, str], FingerChain]:
        """The chains with at least ``min_joints`` joints (``use_shared``: CMU's shared fingers
        bone and one-bone thumbs count too)."""
        out = {}
        for side in SIDES:
            for finger in FINGERS:
                c = self.chains.get((side, finger))
                if c is None and use_shared and finger != "thumb":
                    c = self.shared.get(side)
                if c is not None and (len(c.joints) >= min_joints or use_shared):
                    out[(side, finger)] = c
        return out

    def joint_rows(self) -> list[tuple[str, str, float, str]]:
        """``(model joint, capture joint, confidence, how)`` for every mapped finger joint."""
        rows = []
        for side in SIDES:
            for finger in FINGERS:
                c = self.chains.get((side, finger))
                if c is None and finger != "thumb":
                    c = self.shared.get(side)
                if c is None:
                    continue
                # a one-joint chain (CMU's two-bone hands) drives the hand on request only
                how = c.how if len(c.joints) >= 2 else f"{c.how}, with --hands capture"
                for k, name in enumerate(c.names[: len(c.joints)], start=1):
                    rows.append((f"{side}_{finger}{k}", name, c.confidence, how))
        return rows

    def __repr__(self) -> str:
        return f"HandChains({len(self.chains)} fingers, {len(self.shared)} shared)"


def _children(parents: NDArray[np.int64]) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[int(p)].append(j)
    return kids


def _descends(j: int, a: int, parents: NDArray[np.int64]) -> bool:
    for _ in range(len(parents) + 1):  # bounded: a tree given with a cycle ends too
        if j < 0:
            return False
        if j == a:
            return True
        j = int(parents[j])
    return False


def _next_point(j: int, kids: list[list[int]], want: set[int]) -> int | None:
    """The child of ``j`` that continues its finger: one of ``want``, else its only child."""
    for c in kids[j]:
        if c in want:
            return c
    return kids[j][0] if len(kids[j]) == 1 else (kids[j][0] if kids[j] else None)


def _chain_from(
    pts: list[int], kids: list[list[int]], parse: Sequence, names, side, finger, how, conf
) -> FingerChain | None:
    if not pts:
        return None
    tip = _next_point(pts[-1], kids, set())
    if tip is None and len(pts) > 1:
        pts, tip = pts[:-1], pts[-1]
    if tip is None:
        return None
    return FingerChain(side, finger, tuple(pts), tip, conf, how,
                       tuple(names[j] for j in pts) + (names[tip],))  # fmt: skip


def _by_name(names, parents, kids, side: str, finger: str, parsed, wrist) -> FingerChain | None:
    cand = [j for j, p in enumerate(parsed) if p is not None and p[0] == side and p[1] == finger
            and (wrist is None or _descends(j, wrist, parents))]  # fmt: skip
    if not cand:
        return None
    depth = {j: sum(1 for _ in _ancestors(j, parents)) for j in cand}
    cand.sort(key=lambda j: depth[j])
    joints = [j for j in cand if parsed[j][3] == "joint"]
    numbered = [j for j in joints if parsed[j][2] is not None]
    if len(joints) > 3 and numbered:
        joints = [j for j in joints if parsed[j][2] != 0]
    ends = [j for j in cand if parsed[j][3] == "end"]
    tip = None
    if len(joints) > 3:
        tip, joints = joints[3], joints[:3]
    elif joints:
        tip = _next_point(joints[-1], kids, set(cand))
    if tip is None and ends:
        tip = ends[0]
    if not joints:
        return None
    if tip is None and len(joints) > 1:
        joints, tip = joints[:-1], joints[-1]
    if tip is None:
        return None
    chained = all(parents[b] == a for a, b in pairwise(joints))
    nums = [parsed[j][2] for j in joints]
    conf = 0.95 if chained and (nums == list(range(nums[0] or 1, (nums[0] or 1) + len(nums))) or finger == "fingers" or len(joints) == 1) else 0.8
    how = "shared" if finger == "fingers" else "name"
    return FingerChain(side, finger, tuple(joints), tip, conf, how,
                       tuple(names[j] for j in joints) + (names[tip],))  # fmt: skip


def _ancestors(j: int, parents):
    for _ in range(len(parents)):
        if parents[j] < 0:
            return
        j = int(parents[j])
        yield j


def _topology(names, parents, kids, rest, wrist: int, side: str) -> dict[str, FingerChain]:
    """Fingers of one hand from the shape of the tree below its wrist (names unknown)."""
    chains: list[list[int]] = []

    def walk(j: int, path: list[int]) -> None:
        ks = kids[j]
        if not ks:
            chains.append(path + [j])
        elif len(ks) == 1:
            walk(ks[0], path + [j])
        else:
            for c in ks:
                walk(c, [])

    for c in kids[wrist]:
        walk(c, [])
    chains = [c for c in chains if len(c) >= 2]
    if not 2 <= len(chains) <= 5:
        return {}
    w = rest[wrist]
    base = np.array([rest[c[0]] - w for c in chains])  # (n, 3)
    reach = np.array([rest[c[-1]] - w for c in chains])
    axis = reach.mean(axis=0)
    if np.linalg.norm(axis) < 1e-9:
        return {}
    axis /= np.linalg.norm(axis)
    ang = [np.arccos(np.clip(r @ axis / max(np.linalg.norm(r), 1e-12), -1, 1)) for r in reach]
    thumb = int(np.argmax(ang))
    side_axis = base[thumb] - (base[thumb] @ axis) * axis
    if np.linalg.norm(side_axis) < 1e-9:
        side_axis = reach[thumb] - (reach[thumb] @ axis) * axis
    order = sorted((i for i in range(len(chains)) if i != thumb),
                   key=lambda i: -float(base[i] @ side_axis))  # fmt: skip
    fingers = ["thumb"] + (["fingers"] if len(order) == 1 else list(FINGERS[: len(order)]))
    out = {}
    for finger, i in zip(fingers, [thumb] + order):
        pts = chains[i]
        if len(pts) > 4 and finger != "thumb":
            # a metacarpal before the finger (starting at the wrist, as Neuron's InHand bones
            # do) or an end bone after it (Mixamo's ``4``); a thumb's first bone is its own
            seg = np.linalg.norm(rest[pts[1]] - rest[pts[0]])
            pts = pts[1:] if np.linalg.norm(rest[pts[0]] - w) < 0.5 * seg else pts
        joints, tip = pts[:3] if len(pts) > 3 else pts[:-1], pts[3] if len(pts) > 3 else pts[-1]
        out[finger] = FingerChain(side, finger, tuple(joints), tip, 0.5, "topology",
                                  tuple(names[j] for j in joints) + (names[tip],))  # fmt: skip
    return out


def detect_fingers(
    names: Sequence[str],
    parents: ArrayLike,
    rest: ArrayLike,
    *,
    wrists: Mapping[str, int] | None = None,
    overrides: Mapping[str, str | None] | None = None,
) -> HandChains:
    """Find the finger chains of a capture.

    names : (B,) point names; parents : (B,) int, -1 for the root; rest : (B, 3) metres;
    wrists : side -> the wrist point (the point the hand's segment starts at), which bounds the
    search and lets the topology find unnamed fingers; overrides : model finger joint name
    (``left_index1`` ...) -> capture point name, or None to leave that finger uncaptured.
    """
    names = tuple(names)
    par = np.asarray(parents, np.int64)
    rest = np.asarray(rest, np.float64)
    kids = _children(par)
    parsed = [parse_finger_name(n) for n in names]
    chains: dict[tuple[str, str], FingerChain] = {}
    shared: dict[str, FingerChain] = {}
    for side in SIDES:
        wrist = None if wrists is None else wrists.get(side)
        # the fingers by name below the wrist's parent (CMU's thumb hangs from lwrist, beside lhand)
        bound = None if wrist is None else (int(par[wrist]) if par[wrist] >= 0 else wrist)
        for finger in FINGERS + ("fingers",):
            c = _by_name(names, par, kids, side, finger, parsed, bound)
            if c is None:
                continue
            if finger == "fingers":
                shared[side] = c
            else:
                chains[(side, finger)] = c
        if wrist is not None and not any(s == side for s, _ in chains) and side not in shared:
            for finger, c in _topology(names, par, kids, rest, wrist, side).items():
                if finger == "fingers":
                    shared[side] = c
                else:
                    chains[(side, finger)] = c
    for key, value in (overrides or {}).items():
        m = re.fullmatch(r"(left|right)_(index|middle|ring|pinky|thumb)([123])", key)
        if not m:
            continue
        side, finger, k = m.group(1), m.group(2), int(m.group(3))
        if value is None:
            chains.pop((side, finger), None)
            continue
        j = names.index(value)
        old = chains.get((side, finger))
        pts = list(old.joints) if old is not None else []
        pts = (pts + [None] * 3)[:3]
        pts[k - 1] = j
        # joints after an overridden one follow it down the tree unless overridden as well
        for i in range(k, 3):
            if pts[i] is None or not _descends(pts[i], pts[i - 1], par) or pts[i] == pts[i - 1]:
                nxt = _next_point(pts[i - 1], kids, set())
                pts[i] = nxt
        pts = [p for p in pts if p is not None]
        c = _chain_from(pts[:3], kids, parsed, names, side, finger, "override", 1.0)
        if c is not None:
            chains[(side, finger)] = c
    return HandChains(chains, shared)


# ---------------------------------------------------------------------------------- transfer


def model_finger_joints(joint_names: Sequence[str]) -> dict[tuple[str, str], tuple[int, int, int]]:
    """(side, finger) -> the model's three joint indices of that finger (SMPL+H / SMPL-X names)."""
    names = list(joint_names)
    return {(s, f): tuple(names.index(f"{s}_{f}{k}") for k in (1, 2, 3)) for s in SIDES for f in FINGERS}


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def _frame(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) orthonormal columns: a, b made perpendicular to a, a x b."""
    a = _unit(a)
    b = _unit(b - (b @ a) * a)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def _bend_axis(pairs: list[tuple[NDArray, NDArray]], W: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The axis (in the frame of ``W`` (F, 3, 3)) nearest the normals of the bends between the
    segment pairs (u, v) (F, 3), signed so that the bends turn positively about it; None when
    no pair bends by :data:`MIN_BEND_DEG`."""
    normals = []
    for u, v in pairs:
        b = np.cross(_unit(u), _unit(v))  # (F, 3) |b| = sin(bend)
        normals.append(np.einsum("fji,fj->fi", W, b))  # W^T b
    if not normals:
        return None
    n = np.concatenate(normals)
    if np.linalg.norm(n, axis=1).max() < np.sin(np.radians(MIN_BEND_DEG)):
        return None
    _, vecs = np.linalg.eigh(n.T @ n)
    e = vecs[:, -1]
    return e if (n @ e).sum() >= 0 else -e


def finger_rotvecs(
    chains: Mapping[tuple[str, str], FingerChain],
    positions: ArrayLike,
    rotations: ArrayLike,
    wrist_glob: ArrayLike,
    model_rest: ArrayLike,
    model_parents: ArrayLike,
    joint_names: Sequence[str],
    *,
    own: Collection[tuple[str, str]] = (),
) -> tuple[NDArray[np.float64], NDArray[np.bool_], dict[str, NDArray[np.float64]]]:
    """The finger joints' parent-relative axis-angle from the capture's finger chains.

    chains : (side, finger) -> :class:`FingerChain` (e.g. ``HandChains.usable()``);
    positions : (F, B, 3) the capture's world point positions, metres;
    rotations : (F, B, 3, 3) the capture's world point rotations (each point's segment turns with it);
    wrist_glob : (F, 2, 3, 3) the body's posed left and right wrist global rotations;
    model_rest : (J, 3) the model's rest joints; model_parents : (J,); joint_names : (J,)
    (SMPL+H: 52, SMPL-X: 55). own : the fingers whose capture joints are the model's own (a
    capture of this body, e.g. its BVH export: joints named as the model's, rest frames the
    model's): no alignment, their rotations carry over as they are (``A_k = I``).
    Returns ``(rotvecs (F, 30, 3), captured (30,) bool, axes)``: the 30 finger joints in the
    model's own order (SMPL+H joints 22-51, SMPL-X 25-54), which of them the capture drove,
    and model joint name -> the capture's bending axis used (in its capture point's frame).
    """
    P = np.asarray(positions, np.float64)
    W = np.asarray(rotations, np.float64)
    Gw = np.asarray(wrist_glob, np.float64)
    J = np.asarray(model_rest, np.float64)
    parents = np.asarray(model_parents, np.int64)
    names = list(joint_names)
    F = P.shape[0]
    first = names.index("left_index1")
    fj = model_finger_joints(names)
    out = np.zeros((F, 30, 3))
    rel = np.broadcast_to(np.eye(3), (F, 30, 3, 3)).copy()  # (F, 30, 3, 3) R_k = G_parent^T G_k
    captured = np.zeros(30, dtype=bool)
    axes: dict[str, NDArray[np.float64]] = {}
    for (side, finger), chain in chains.items():
        m = fj[(side, finger)]
        wrist = Gw[:, SIDES.index(side)]
        pts = list(chain.joints) + [chain.tip]
        seg = [P[:, pts[i + 1]] - P[:, pts[i]] for i in range(len(chain.joints))]  # (F, 3) each
        glob = np.empty((F, 3, 3, 3))
        for i in range(3):
            k = m[i]
            d = J[m[i + 1]] - J[k] if i < 2 else J[k] - J[m[i - 1]]  # model rest segment
            h = np.cross(_unit(d), PALM_NORMAL)  # model flexion axis: curls toward the palm
            if i >= len(chain.joints):
                glob[:, i] = glob[:, i - 1]  # beyond the capture's chain: no rotation of its own
                continue
            c = chain.joints[i]
            Wc = W[:, c]
            if (side, finger) in own:
                glob[:, i] = Wc
                continue
            r = _unit(np.einsum("fji,fj->fi", Wc, _unit(seg[i])).mean(axis=0))  # segment, own frame
            pairs = []
            if i > 0:
                pairs.append((seg[i - 1], seg[i]))
            if i + 1 < len(seg):
                pairs.append((seg[i], seg[i + 1]))
            a = _bend_axis(pairs, Wc)
            if a is None:  # the model's axis as the posed wrist carries it
                a = _unit(np.einsum("fji,fjk,k->fi", Wc, wrist, _unit(h)).mean(axis=0))
            if abs(a @ r) > 0.99:
                a = _unit(np.einsum("fji,fjk,k->fi", Wc, wrist, _unit(h)).mean(axis=0))
            axes[names[k]] = a
            A = _frame(r, a) @ _frame(d, h).T  # model rest frame -> capture point frame
            glob[:, i] = Wc @ A
        at = [k - first for k in m]
        rel[:, at[0]] = np.swapaxes(wrist, -1, -2) @ glob[:, 0]
        rel[:, at[1:]] = np.swapaxes(glob[:, :-1], -1, -2) @ glob[:, 1:]
        captured[at] = True  # beyond the chain: straight on the captured joint
        if parents[m[0]] != names.index(f"{side}_wrist"):
            raise ValueError(f"{names[m[0]]} does not hang from {side}_wrist in this model's tree")
    if captured.any():  # one call: continuity per joint over frames, principal branches
        out[:, captured] = continuous_rotvecs_from_rotmats(rel[:, captured])
    return out, captured, axes


def finger_direction_errors(
    chains: Mapping[tuple[str, str], FingerChain],
    positions: ArrayLike,
    joints: ArrayLike,
    joint_names: Sequence[str],
) -> dict[str, NDArray[np.float64]]:
    """``"left_index"`` ... -> (F * n,) degrees between each posed model finger segment (joint k
    to joint k+1, from the posed joints (F, J, 3)) and its captured segment (positions (F, B, 3))."""
    P = np.asarray(positions, np.float64)
    Jt = np.asarray(joints, np.float64)
    fj = model_finger_joints(joint_names)
    out = {}
    for (side, finger), chain in chains.items():
        m = fj[(side, finger)]
        pts = list(chain.joints) + [chain.tip]
        errs = []
        for i in range(min(2, len(chain.joints))):
            cap = P[:, pts[i + 1]] - P[:, pts[i]]
            mod = Jt[:, m[i + 1]] - Jt[:, m[i]]
            cos = np.sum(_unit(cap) * _unit(mod), axis=-1)
            errs.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        if errs:
            out[f"{side}_{finger}"] = np.concatenate(errs)
    return out
