"""Foot contacts: when each foot stands on the floor, where the floor is, and how well feet keep it.

- :func:`detect_contacts`  foot points (F, K, 3) per side -> :class:`FootContacts`: contact
  frames per foot (left, right), the floor estimated from those contacts (a plane: capture
  floors are often tilted by a degree), and the lowest foot point's height above it. A foot is
  in contact in a frame when one of its points is both low (within ``height_tol`` of the
  lowest that point gets around that frame) and slow (moving at most ``speed_tol``); short
  runs are dropped and short gaps filled; a foot held still in the air is told from a contact
  by its height above the fitted floor. A capture whose floor is not at 0 is measured against
  its own floor.
- :func:`skeleton_foot_points`  a capture's foot points (ankle, ball, toe tip per side) from
  its bone ends (:class:`~smplmocap.asf_amc.FKResult` positions) and the SMPL joint map.
- :func:`foot_vertex_indices` / :func:`body_foot_points`  a body model's foot vertices (skin
  weight of ankle + foot joints above one half) and their posed positions.
- :func:`foot_figures`  penetration and float of the lowest foot point at contact, and skate,
  against a floor: :class:`FootFigures`.
- :func:`ground_offset`  the vertical offset putting the lowest foot point at contact on a floor.

Conventions: metres, frames first; ``up`` is the up axis ("y" for the library's frame, "z" for
AMASS files). NumPy and SciPy only.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import minimum_filter1d

from ..body._parallel import single_threaded_blas
from ..body.lbs import batch_rodrigues, pose_blend, pose_feature, rigid_chain, skin
from ..capture.joint_map import CMU_JOINT_MAP, _rig
from ..smpl_model import SMPL_JOINT_NAMES

__all__ = [
    "FOOT_JOINTS",
    "FootContacts",
    "FootFigures",
    "body_foot_points",
    "detect_contacts",
    "foot_figures",
    "foot_vertex_indices",
    "ground_offset",
    "posed_feet",
    "skeleton_foot_points",
]

#: SMPL joints of each foot (left, right): ankle, then the ball (SMPL "foot" = toe base)
FOOT_JOINTS: tuple[tuple[str, str], tuple[str, str]] = (
    ("left_ankle", "left_foot"),
    ("right_ankle", "right_foot"),
)

#: default thresholds of :func:`detect_contacts`: a point is "low" within HEIGHT_TOL metres of
#: its lowest within LOCAL_WINDOW_S and "slow" at SPEED_TOL m/s or less (a walking stance
#: foot's ball moves well under that; a swinging foot several m/s)
HEIGHT_TOL = 0.03
SPEED_TOL = 0.3
#: a run of contact frames whose lowest point stays this far above the floor is a foot held up
LIFT_TOL = 0.06
#: seconds around a frame in which a point's resting level is its lowest height
LOCAL_WINDOW_S = 0.5
#: contacts spanning less than this (metres, horizontally) give a level floor (no slope fit)
FLAT_EXTENT = 0.5
#: steepest floor slope fitted (rise per metre): a capture floor is level to a few degrees
MAX_SLOPE = 0.1
#: contact runs shorter than this (seconds) are noise; gaps shorter than MAX_GAP_S are filled
MIN_CONTACT_S = 0.05
MAX_GAP_S = 0.03
#: without contacts the floor is this percentile of the lowest foot point's height
LEVEL_PERCENTILE = 2.0


def _axis(up: str | int) -> int:
    if isinstance(up, (int, np.integer)):
        if not 0 <= int(up) <= 2:
            raise ValueError(f"up axis index must be 0, 1 or 2, got {up}")
        return int(up)
    key = str(up).lstrip("+").lower()
    if key not in ("x", "y", "z"):
        raise ValueError(f"up axis must be 'x', 'y' or 'z', got {up!r}")
    return "xyz".index(key)


@dataclass(frozen=True, repr=False)
class FootContacts:
    """Foot contacts of a trial, and the floor they stand on.

    contact : (F, 2) bool, foot (left, right) on the floor in frame f
    floor : metres, height of the floor (along the up axis) under ``centre``, estimated from the
        contacts
    heights : (F, 2) float64, metres, lowest point of each foot above the floor under it
    slope : (2,) rise of the floor per metre along the two horizontal axes (in axis order: x, z
        for Y-up); a capture floor is often tilted by a degree, which a single height cannot say
    centre : (2,) metres, horizontal centre of the contacts (where ``floor`` is measured)
    fps : frames per second; up : the up axis index (0 x, 1 y, 2 z)
    """

    contact: NDArray[np.bool_]
    floor: float
    heights: NDArray[np.float64]
    slope: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    centre: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    fps: float = 120.0
    up: int = 1

    @property
    def frames(self) -> int:
        return int(self.contact.shape[0])

    @property
    def tilt_deg(self) -> float:
        """Degrees between the floor and the horizontal plane."""
        return float(np.degrees(np.arctan(np.linalg.norm(self.slope))))

    def floor_at(self, points: ArrayLike) -> NDArray[np.float64]:
        """(...,) metres, the floor's height under points (..., 3)."""
        p = np.asarray(points, np.float64)
        horiz = [a for a in range(3) if a != self.up]
        return self.floor + (p[..., horiz] - self.centre) @ self.slope

    def runs(self, side: int) -> list[tuple[int, int]]:
        """Contact runs of foot ``side`` (0 left, 1 right) as (first, last + 1) frame pairs."""
        return _runs(self.contact[:, side])

    def __repr__(self) -> str:
        share = self.contact.mean(axis=0) * 100 if self.frames else np.zeros(2)
        return (
            f"FootContacts({self.frames} frames, floor {self.floor * 1000:.1f} mm tilted "
            f"{self.tilt_deg:.2f} deg, left {share[0]:.0f}% / right {share[1]:.0f}% in contact, "
            f"{len(self.runs(0))}+{len(self.runs(1))} steps)"
        )


@dataclass(frozen=True)
class FootFigures:
    """How the lowest foot point keeps the floor during contacts (millimetres).

    penetration_mean / _p95 : depth below the floor (0 where above), over contact frames
    float_mean / _p95 : height above the floor (0 where below), over contact frames
    abs_p95 : 95th percentile of |height|, over contact frames
    skate_mean / _p95 : mm per frame, horizontal motion of the lowest foot point (tracked one
        frame on) while the foot stays in contact
    contact_frames : foot-frames in contact (both feet counted)
    """

    penetration_mean: float
    penetration_p95: float
    float_mean: float
    float_p95: float
    abs_p95: float
    skate_mean: float
    skate_p95: float
    contact_frames: int

    def line(self) -> str:
        """One line for a HUD or a log."""
        return (
            f"feet: sink {self.penetration_mean:.0f}/{self.penetration_p95:.0f} mm, "
            f"float {self.float_mean:.0f}/{self.float_p95:.0f} mm (mean/p95), "
            f"skate {self.skate_mean:.1f} mm/frame"
        )


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _clean(mask: NDArray[np.bool_], min_frames: int, max_gap: int) -> NDArray[np.bool_]:
    """Fill gaps shorter than ``max_gap`` frames between runs, then drop runs shorter than
    ``min_frames``."""
    out = np.asarray(mask, bool).copy()
    runs = _runs(out)
    for (_, b), (c, _) in itertools.pairwise(runs):
        if c - b < max_gap:
            out[b:c] = True
    for a, b in _runs(out):
        if b - a < min_frames:
            out[a:b] = False
    return out


def _stack_sides(left: ArrayLike, right: ArrayLike) -> list[NDArray[np.float64]]:
    sides = [np.asarray(left, np.float64), np.asarray(right, np.float64)]
    for name, s in zip(("left", "right"), sides):
        if s.ndim == 2:
            raise ValueError(f"{name} foot points must be (F, K, 3), got {s.shape}")
        if s.ndim != 3 or s.shape[-1] != 3 or s.shape[1] < 1:
            raise ValueError(f"{name} foot points must be (F, K, 3) with K >= 1, got {s.shape}")
    if sides[0].shape[0] != sides[1].shape[0]:
        raise ValueError(f"left and right foot points differ in frames: {sides[0].shape[0]} vs {sides[1].shape[0]}")
    return sides


def _speeds(points: NDArray[np.float64], fps: float) -> NDArray[np.float64]:
    """(F, K) m/s, central differences (one-sided at the ends); zeros for a single frame."""
    if points.shape[0] < 2:
        return np.zeros(points.shape[:2])
    v = np.gradient(points, axis=0) * fps  # (F, K, 3)
    return np.linalg.norm(v, axis=-1)


def _fit_floor(
    points: NDArray[np.float64], u: int, min_extent: float = FLAT_EXTENT
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """(height at centre, (2,) slope, (2,) centre) of the plane through points (P, 3) by least
    squares, refitted once without points more than 3 robust deviations off. The slope is
    fitted only along horizontal directions the points span by ``min_extent`` metres or more
    (a straight walk says nothing about the floor's sideways tilt): level across the others."""
    horiz = [a for a in range(3) if a != u]
    xy, h = points[:, horiz], points[:, u]
    centre = np.median(xy, axis=0)
    d = xy - centre
    axes = np.linalg.svd(d, full_matrices=False)[2] if len(h) >= 2 else np.eye(2)  # (2, 2) rows
    proj = d @ axes.T  # (P, 2) along the principal directions
    use = [j for j in range(2) if np.ptp(proj[:, j]) >= min_extent]
    if not use or len(h) < 6:
        return float(np.median(h)), np.zeros(2), centre
    keep = np.ones(len(h), bool)
    coef = np.zeros(1 + len(use))
    for _ in range(2):
        A = np.column_stack([np.ones(keep.sum()), proj[keep][:, use]])
        coef = np.linalg.lstsq(A, h[keep], rcond=None)[0]
        res = h - (coef[0] + proj[:, use] @ coef[1:])
        mad = float(np.median(np.abs(res - np.median(res)))) * 1.4826
        keep = np.abs(res) <= max(3 * mad, 1e-3)
        if keep.sum() < 6:
            break
    along = np.zeros(2)
    along[use] = coef[1:]
    slope = axes.T @ along  # back to the horizontal axes
    n = float(np.linalg.norm(slope))
    if n > MAX_SLOPE:
        slope = slope * (MAX_SLOPE / n)
    return float(coef[0]), slope, centre


def detect_contacts(
    left: ArrayLike,
    right: ArrayLike,
    fps: float,
    *,
    up: str | int = "y",
    height_tol: float = HEIGHT_TOL,
    speed_tol: float = SPEED_TOL,
    lift_tol: float = LIFT_TOL,
    min_contact_s: float = MIN_CONTACT_S,
    max_gap_s: float = MAX_GAP_S,
) -> FootContacts:
    """Foot contacts from foot points: left, right : (F, K, 3) metres (K points per foot, e.g.
    ankle, ball, toe tip); fps : frames per second; up : the up axis.

    1. A point is *planted* in a frame when its speed is at most ``speed_tol`` m/s and its
       height within ``height_tol`` of the lowest it gets within :data:`LOCAL_WINDOW_S` around
       that frame (its own resting level: the ankle rests higher than the toe, and a capture
       floor may be tilted); a foot is in contact when any of its points is planted (heel
       strike: the ankle; toe-off: the toe), cleaned of runs shorter than ``min_contact_s`` and
       gaps shorter than ``max_gap_s``.
    2. The floor: the plane through the lowest foot point of every contact frame (least
       squares, robust; level when the contacts span less than :data:`FLAT_EXTENT`).
    3. Contact runs whose lowest point stays (median) more than ``lift_tol`` above that floor
       are a foot held still in the air, not a contact: dropped, and the floor refitted. When
       one foot's contacts lie (median) that far above the other's, that foot was held up
       (and may have pulled the plane up to it): its runs above the other's level go instead.
    Without any contact the floor is level at the lowest foot point's low level.
    """

    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps}")
    u = _axis(up)
    sides = _stack_sides(left, right)
    F = sides[0].shape[0]
    lows = np.stack([s[..., u].min(axis=1) for s in sides], axis=1)  # (F, 2)
    contact = np.zeros((F, 2), bool)
    if F == 0:
        return FootContacts(contact, 0.0, np.zeros((0, 2)), fps=float(fps), up=u)
    min_frames = max(1, round(min_contact_s * fps))
    max_gap = max(0, round(max_gap_s * fps))
    window = 2 * max(1, round(LOCAL_WINDOW_S * fps / 2)) + 1
    for i, pts in enumerate(sides):
        h = pts[..., u]  # (F, K)
        local = minimum_filter1d(h, size=window, axis=0, mode="nearest")  # (F, K)
        planted = (h <= local + height_tol) & (_speeds(pts, fps) <= speed_tol)  # (F, K)
        contact[:, i] = _clean(planted.any(axis=1), min_frames, max_gap)
    lowest = _lowest_points(sides, u)  # (F, 2, 3)
    if not contact.any():
        level = float(np.percentile(lows, LEVEL_PERCENTILE))
        return FootContacts(contact, level, lows - level, fps=float(fps), up=u)
    for attempt in range(5):
        floor, slope, centre = _fit_floor(lowest[contact], u)
        fc = FootContacts(contact, floor, lows, slope, centre, float(fps), u)
        heights = lows - fc.floor_at(lowest)  # (F, 2)
        if attempt == 4:
            break
        runs = [(i, a, b, float(np.median(heights[a:b, i]))) for i in range(2) for a, b in fc.runs(i)]
        levels = [float(np.median(heights[contact[:, i], i])) if contact[:, i].any() else np.nan
                  for i in range(2)]  # fmt: skip
        if np.all(np.isfinite(levels)) and abs(levels[0] - levels[1]) > lift_tol:
            # one foot's contacts lie well above the other's: a foot held still in the air,
            # which may even have pulled the plane up to it; its runs above the other foot's
            # level go, and the floor is fitted again
            high, low = (0, 1) if levels[0] > levels[1] else (1, 0)
            drop = [(i, a, b) for i, a, b, m in runs if i == high and m > levels[low] + lift_tol]
        else:
            drop = [(i, a, b) for i, a, b, m in runs if m > lift_tol]
        if not drop or len(drop) == len(runs):
            break
        for i, a, b in drop:
            contact[a:b, i] = False
    return FootContacts(contact, floor, heights, slope, centre, float(fps), u)


def _lowest_points(sides: list[NDArray[np.float64]], u: int) -> NDArray[np.float64]:
    """(F, 2, 3) the lowest point of each foot in each frame."""
    out = []
    for pts in sides:
        k = np.argmin(pts[..., u], axis=1)
        out.append(pts[np.arange(pts.shape[0]), k])
    return np.stack(out, axis=1)


def foot_figures(
    left: ArrayLike,
    right: ArrayLike,
    contact: ArrayLike,
    *,
    floor: float | FootContacts = 0.0,
    up: str | int = "y",
) -> FootFigures:
    """Penetration, float and skate of foot points (left, right : (F, K, 3) metres) during the
    ``contact`` (F, 2) frames, against the level plane ``up = floor`` or, given the
    :class:`FootContacts` of these points, their own (possibly tilted) floor.

    Heights are those of each foot's lowest point. Skate: for each frame t with the foot in
    contact at t and t + 1, the horizontal distance that frame t's lowest point travels to t + 1
    (the same point tracked, so a foot rolling from heel to toe does not count as sliding).
    """
    u = _axis(up)
    sides = _stack_sides(left, right)
    c = np.asarray(contact, bool)
    F = sides[0].shape[0]
    if c.shape != (F, 2):
        raise ValueError(f"contact must be ({F}, 2), got {c.shape}")
    horiz = [a for a in range(3) if a != u]
    under = _floor_under(_lowest_points(sides, u), floor)  # (F, 2)
    heights, skates = [], []
    for i, pts in enumerate(sides):
        h = pts[..., u]  # (F, K)
        k = np.argmin(h, axis=1)  # (F,) lowest point
        heights.append((h[np.arange(F), k] - under[:, i])[c[:, i]])
        both = c[:-1, i] & c[1:, i]  # (F - 1,)
        t = np.flatnonzero(both)
        if t.size:
            step = pts[t + 1, k[t]][:, horiz] - pts[t, k[t]][:, horiz]  # (T, 2)
            skates.append(np.linalg.norm(step, axis=-1))
    d = np.concatenate(heights) * 1000.0 if heights else np.zeros(0)
    s = np.concatenate(skates) * 1000.0 if skates else np.zeros(0)

    def stat(x: NDArray[np.float64], q: float | None = None) -> float:
        if x.size == 0:
            return float("nan")
        return float(np.mean(x)) if q is None else float(np.percentile(x, q))

    sink, rise = np.maximum(-d, 0.0), np.maximum(d, 0.0)
    return FootFigures(
        penetration_mean=stat(sink),
        penetration_p95=stat(sink, 95),
        float_mean=stat(rise),
        float_p95=stat(rise, 95),
        abs_p95=stat(np.abs(d), 95),
        skate_mean=stat(s),
        skate_p95=stat(s, 95),
        contact_frames=int(d.size),
    )


def ground_offset(
    left: ArrayLike,
    right: ArrayLike,
    contact: ArrayLike,
    *,
    floor: float | FootContacts = 0.0,
    up: str | int = "y",
) -> float:
    """Metres to add along the up axis so that the lowest foot point sits on ``floor`` (a level
    height or a :class:`FootContacts`' plane) at contact: minus the median height above the
    floor of the lowest point of each foot in contact, over contact frames (0 without contacts).
    The median keeps half the contact frames above the floor and half below, whatever glitch
    frames do."""
    u = _axis(up)
    sides = _stack_sides(left, right)
    c = np.asarray(contact, bool)
    lowest = _lowest_points(sides, u)  # (F, 2, 3)
    if not c.any():
        return 0.0
    return float(-np.median((lowest[..., u] - _floor_under(lowest, floor))[c]))


def _floor_under(points: NDArray[np.float64], floor: float | FootContacts) -> NDArray[np.float64]:
    """(...,) floor height under points (..., 3): a level height, or a FootContacts' plane."""
    if isinstance(floor, FootContacts):
        return floor.floor_at(points)
    return np.full(points.shape[:-1], float(floor))


# --------------------------------------------------------------------------------------------
# Where the foot points come from
# --------------------------------------------------------------------------------------------


def skeleton_foot_points(
    skeleton,
    positions: ArrayLike,
    joint_map: Mapping[str, str] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(left, right) capture foot points, each (F, 3, 3) metres: ankle (start of the bone that
    drives the SMPL ankle), ball (its far end) and toe tip (far end of the bone that drives the
    SMPL foot; the ball again when the skeleton has no toe bone).

    positions : (F, B, 3) far end of each bone (``FKResult.positions``); joint_map : SMPL joint
    -> joint name (default :data:`smplmocap.capture.joint_map.CMU_JOINT_MAP`).
    skeleton : the capture's :class:`~smplmocap.capture.mocap.Rig` (a capture, or an
    ``asf_amc.Skeleton``, are taken too).
    Raises KeyError naming a foot joint the map or skeleton lacks.
    """
    rig = _rig(skeleton)
    jm = dict(joint_map or CMU_JOINT_MAP)
    P = np.asarray(positions, np.float64)
    names = list(rig.names)
    parents = np.asarray(rig.parents)
    out = []
    for ankle, foot in FOOT_JOINTS:
        if ankle not in jm or jm[ankle] not in names:
            raise KeyError(f"the joint map has no bone for {ankle}")
        b = names.index(jm[ankle])
        start = P[:, parents[b]] if parents[b] >= 0 else P[:, b]
        tip = P[:, names.index(jm[foot])] if jm.get(foot) in names else P[:, b]
        out.append(np.stack([start, P[:, b], tip], axis=1))
    return out[0], out[1]


def foot_vertex_indices(model, *, threshold: float = 0.5) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(left, right) indices of the vertices skinned mostly to each foot: summed skin weight of
    the ankle and foot joints (:data:`FOOT_JOINTS`) above ``threshold``."""

    names = list(getattr(model, "joint_names", SMPL_JOINT_NAMES))
    W = np.asarray(model.weights, np.float64)  # (N, J)
    out = []
    for side in FOOT_JOINTS:
        w = W[:, [names.index(j) for j in side]].sum(axis=1)
        idx = np.flatnonzero(w > threshold)
        if idx.size == 0:  # a body without a distinct foot: its vertices nearest the ankle joint
            idx = np.argsort(-w)[:16]
        out.append(idx)
    return out[0], out[1]


def posed_feet(
    model, pose: ArrayLike, betas: ArrayLike | None = None, trans: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The posed body's feet: (left (F, Kl, 3), right (F, Kr, 3)) foot vertices
    (:func:`foot_vertex_indices`), joints (F, J, 3) and joint world rotations (F, J, 3, 3),
    metres, float64. pose : (F, J, 3) axis-angle; betas : (B,); trans : (F, 3) or None.

    The forward pass composed from :mod:`smplmocap.body.lbs`'s functions (as :func:`lbs.lbs`
    composes them) on the foot vertices only: a long trial needs no (F, N, 3) array, and the
    whole-body skinning, most of a forward pass, is skipped.
    """

    li, ri = foot_vertex_indices(model)
    idx = np.concatenate([li, ri])
    p = np.asarray(pose, np.float64)
    F = p.shape[0]
    # small products: BLAS threads only contend (several times slower on a busy machine)
    with single_threaded_blas():
        rotmats = batch_rodrigues(p.reshape(F, -1, 3))  # (F, J, 3, 3)
        shaped = np.asarray(model.shaped_vertices(betas), np.float64)[idx]  # (K, 3)
        rest = np.asarray(model.rest_joints(betas), np.float64)  # (J, 3)
        posedirs = np.asarray(model.posedirs, np.float64)[idx]  # (K, 3, P)
        v_posed = pose_blend(shaped, posedirs, pose_feature(rotmats))  # (F, K, 3)
        glob, rel = rigid_chain(rotmats, rest, np.asarray(model.parents))
        verts = skin(np.asarray(model.weights, np.float64)[idx], rel, v_posed)  # (F, K, 3)
    joints = glob[..., :3, 3].copy()
    if trans is not None:
        t = np.broadcast_to(np.asarray(trans, np.float64), (F, 3))
        verts += t[:, None]
        joints += t[:, None]
    return verts[:, : li.size], verts[:, li.size :], joints, glob[..., :3, :3]


def body_foot_points(
    model, pose: ArrayLike, betas: ArrayLike | None = None, trans: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(left, right) posed foot vertices of ``model``, each (F, K, 3) metres (see
    :func:`foot_vertex_indices`); pose, betas, trans as :meth:`SMPLModel.forward` takes them."""
    left, right, _, _ = posed_feet(model, pose, betas, trans)
    return left, right
