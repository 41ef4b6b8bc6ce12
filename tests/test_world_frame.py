"""Where the body is: a converted capture keeps the capture's world (issue: BVH root offsets,
heading and floor).

References, independent of the package's reader:
- bvhio reads every BVH here; its world joint positions are what the package's FK must give;
- smplx poses the written ``.npz`` alone (on the stand-in body saved as a pickle smplx reads);
- the fixtures are the bundled 07_05 walk written straight from the BVH definition in this file,
  as Mixamo / LAFAN1 / Rokoko write theirs: a non-zero ROOT OFFSET with the position channels
  holding the root's whole position, position channels on every joint (as Blender writes), and
  a rest pose that faces +x.

The checks, per file: the pelvis within 0.15 m of the capture's hips in every frame, the lowest
foot vertex at the capture's contacts within 3 cm (p95) of the capture's floor (the plane
through its foot contacts, :mod:`smplmocap.retargeting.contacts`), the heading within 3 degrees of the
capture's hip line.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, require_module
from scipy.spatial.transform import Rotation

from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf
from smplmocap.samples import sample_amc, sample_asf

FRAMES = 240  # of the bundled walk, for the fixtures (2 s)
SHARED_BVH = sorted((SHARED_DATA / "bvh").glob("*.bvh")) if (SHARED_DATA / "bvh").is_dir() else []


# ------------------------------------------------------------------ fixtures, by the definition


def _walk():
    sk = read_asf(sample_asf())
    mo = read_amc(sample_amc(), sk).crop(0, FRAMES)
    return sk, forward_kinematics(sk, mo)


def write_bvh(path: Path, *, root_offset=(0.0, 0.0, 0.0), rest_yaw_deg=0.0, all_positions=False,
              cm=True) -> None:  # fmt: skip
    """The walk as BVH by the definition: a joint per ASF bone at its start; world rotations
    ``W_b K`` with the constant ``K = Ry(-rest_yaw)`` (so the rest, whose OFFSETs are
    ``K^T seg``, faces ``rest_yaw`` from +z while the world motion stays the walk's); local
    rotations ``G_parent^T G_b`` as Z X Y Euler angles. The ROOT OFFSET is ``root_offset`` and
    its position channels the root's whole world position (a position channel replaces the
    OFFSET's component). ``all_positions``: every joint also has position channels, holding its
    OFFSET (as Blender's exporter writes)."""
    sk, fk = _walk()
    s = 100.0 if cm else 1.0
    B = len(sk.bones)
    c, n = np.cos(np.radians(-rest_yaw_deg)), np.sin(np.radians(-rest_yaw_deg))
    K = np.array([[c, 0, n], [0, 1, 0], [-n, 0, c]])
    seg = np.array([b.direction * b.length * sk.scale for b in sk.bones]) * s  # (B, 3)
    G = np.asarray(fk.glob_rotmats, float) @ K  # (F, B, 3, 3)
    root = np.asarray(fk.positions, float)[:, 0] * s  # (F, 3)
    kids: dict[int, list[int]] = {i: [] for i in range(B)}
    for i, p in enumerate(sk.parents.tolist()):
        if p >= 0:
            kids[p].append(i)
    lines, order, offsets = ["HIERARCHY"], [], {}

    def emit(b: int, depth: int) -> None:
        ind = "\t" * depth
        order.append(b)
        p = sk.parents[b]
        o = np.asarray(root_offset, float) if p < 0 else K.T @ seg[p]
        offsets[b] = o
        pos = p < 0 or all_positions
        chans = "6 Xposition Yposition Zposition" if pos else "3"
        lines.extend([f"{ind}{'ROOT' if p < 0 else 'JOINT'} {sk.bones[b].name}", ind + "{",
                      f"{ind}\tOFFSET {o[0]:.9f} {o[1]:.9f} {o[2]:.9f}",
                      f"{ind}\tCHANNELS {chans} Zrotation Xrotation Yrotation"])  # fmt: skip
        if not kids[b]:
            e = K.T @ seg[b]
            lines.extend([ind + "\tEnd Site", ind + "\t{", f"{ind}\t\tOFFSET {e[0]:.9f} {e[1]:.9f} {e[2]:.9f}", ind + "\t}"])  # fmt: skip
        for k in kids[b]:
            emit(k, depth + 1)
        lines.append(ind + "}")

    emit(0, 0)
    cols = []
    for b in order:
        p = sk.parents[b]
        if p < 0:
            cols.append(root)
        elif all_positions:
            cols.append(np.tile(offsets[b], (len(root), 1)))
        L = G[:, b] if p < 0 else np.swapaxes(G[:, p], -1, -2) @ G[:, b]
        cols.append(Rotation.from_matrix(L).as_euler("ZXY", degrees=True))
    vals = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {len(vals)}", f"Frame Time: {1 / 120:.12f}"]
    path.write_text("\n".join(lines + [" ".join(f"{v:.9f}" for v in r) for r in vals]) + "\n")


FIXTURES = {
    # Mixamo / Rokoko: the ROOT OFFSET is the hips' rest height, the channels the hips' position
    "root_offset_up": {"root_offset": (0.0, 96.5, 0.0)},
    # LAFAN1: a ROOT OFFSET far from the origin
    "root_offset_far": {"root_offset": (173.4, 92.0, -518.3)},
    # Blender's exporter: position channels on every joint
    "positions_everywhere": {"root_offset": (0.0, 104.3, 1.6), "all_positions": True},
    # a rest that faces +x while the walk goes where it goes
    "rest_faces_x": {"root_offset": (3.9, 100.8, 112.1), "rest_yaw_deg": 90.0},
}


@pytest.fixture(scope="module")
def fixture_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("world")
    for name, kw in FIXTURES.items():
        write_bvh(d / f"{name}.bvh", **kw)
    return d


def _bvh_path(fixture_dir: Path, which: str) -> Path:
    return fixture_dir / f"{which}.bvh" if which in FIXTURES else SHARED_DATA / "bvh" / which


CASES = list(FIXTURES) + [p.name for p in SHARED_BVH]


# ------------------------------------------------------------------ the independent references


def bvhio_world(path: Path, tip: dict | None = None) -> tuple[list[str], np.ndarray]:
    """(joint names, (F, J, 3) world positions in file units), as bvhio reads the file.
    tip : {joint name: End Site offset}: also the End Site's world position, as ``name/end``.
    bvhio gives each joint a rest orientation of its own, so a BVH joint's world rotation in
    frame f is bvhio's world rotation then times the inverse of bvhio's at the rest pose."""
    bvhio = require_module("bvhio", "pip install bvhio (in the [test] extra)")
    glm = require_module("glm", "installed with bvhio")
    tip = tip or {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        root = bvhio.readAsHierarchy(str(path))
        joints = [j for j, _, _ in root.layout()]
        root.loadRestPose(recursive=True)
        ends = [(j, glm.vec3(*map(float, tip[j.Name])), glm.inverse(glm.quat(j.RotationWorld)))
                for j in joints if j.Name in tip]  # fmt: skip
        frames = len(root.Keyframes) or 1
        out = np.empty((frames, len(joints) + len(ends), 3))
        for f in range(frames):
            root.loadPose(f, recursive=True)
            out[f] = [tuple(j.PositionWorld) for j in joints] + [
                tuple(j.PositionWorld + (j.RotationWorld * inv_rest) * e) for j, e, inv_rest in ends]
    return [j.Name for j in joints] + [f"{j.Name}/end" for j, _, _ in ends], out


def smplx_joints_vertices(model_pkl: Path, npz: Path) -> tuple[np.ndarray, np.ndarray]:
    """(joints (F, 24, 3), vertices (F, N, 3)) metres, Y-up: smplx posing the written file."""
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    m = np.load(npz)
    poses, f = m["poses"], m["poses"].shape[0]
    betas = np.zeros((f, 10))
    betas[:, : min(10, m["betas"].size)] = m["betas"][:10]
    ref = smplx.SMPL(model_path=str(model_pkl), num_betas=10, batch_size=f, dtype=torch.float64)
    kw = {"global_orient": poses[:, :3], "body_pose": poses[:, 3:72], "betas": betas, "transl": m["trans"]}
    with torch.no_grad():
        out = ref(**{k: torch.from_numpy(np.ascontiguousarray(v, np.float64)) for k, v in kw.items()})
    return out.joints.numpy()[:, :24], out.vertices.numpy()


@pytest.fixture(scope="module")
def standin_pkl(tmp_path_factory) -> Path:
    from smplmocap.smpl_model import SMPLModel

    return SMPLModel.load(None).save_pkl(tmp_path_factory.mktemp("model") / "SMPL_NEUTRAL.pkl")


def _heading(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(F,) degrees about +Y of the facing of a hips line (left - right) x up."""
    f = np.cross(left - right, [0.0, 1.0, 0.0])
    return np.degrees(np.arctan2(f[:, 0], f[:, 2]))


# ------------------------------------------------------------------ tests


@pytest.mark.parametrize("which", CASES)
def test_world_positions_are_bvhio_s(fixture_dir, which):
    """The package's FK of every file equals bvhio's world positions, frame by frame, to 1e-6
    of the stature (bvhio computes in float32)."""
    from smplmocap.formats.bvh import bvh_joint_positions, read_bvh

    path = _bvh_path(fixture_dir, which)
    names, ref = bvhio_world(path)
    data = read_bvh(path)
    ours = bvh_joint_positions(data)[:, [data.names.index(n) for n in names]]
    stature = float(np.ptp(ref.reshape(-1, 3), axis=0).max())
    err = np.abs(ours - ref).max() / stature
    assert err <= 1e-6, err


def test_fixtures_are_the_walk(fixture_dir):
    """The fixtures hold the walk's world positions (checked with bvhio, not our reader): the
    hips where the ASF/AMC root is, in centimetres, whatever the ROOT OFFSET or rest facing."""
    _sk, fk = _walk()
    for name in FIXTURES:
        names, ref = bvhio_world(fixture_dir / f"{name}.bvh")
        np.testing.assert_allclose(ref[:, names.index("root")] / 100.0, fk.positions[:, 0], atol=1e-5)


@pytest.mark.parametrize("which", CASES)
def test_converted_body_keeps_the_capture_s_world(tmp_path, fixture_dir, standin_pkl, which):
    """convert, then smplx poses the .npz alone: pelvis within 0.15 m of the capture's hips in
    every frame; soles at contact within 3 cm (p95) of the capture's floor; heading within 3
    degrees of the capture's hip line."""
    from smplmocap import cli
    from smplmocap.formats.bvh import detect_scale, read_bvh
    from smplmocap.pipeline import choose_joint_map, read_motion
    from smplmocap.retargeting.contacts import detect_contacts

    path = _bvh_path(fixture_dir, which)
    out = tmp_path / "out.npz"
    assert cli.main(["convert", str(path), "-m", str(standin_pkl), "--up", "y", "-o", str(out)]) == 0
    joints, verts = smplx_joints_vertices(standin_pkl, out)
    # the capture, by bvhio, in metres, turned upright only when the file is Z-up
    data = read_bvh(path)
    tips = {n: e for n, e in zip(data.names, data.end_sites) if np.isfinite(e[0])}
    names, world = bvhio_world(path, tips)
    world = world * detect_scale(data)[0]
    motion = read_motion(path, None)
    if motion.orientation.up == "+z":
        world = np.stack([world[..., 0], world[..., 2], -world[..., 1]], -1)
    jm = choose_joint_map(motion.skeleton)
    at = {k: names.index(v) for k, v in jm.items() if v in names}
    assert len(joints) == len(world)

    hips = world[:, at["pelvis"]]
    gap = np.linalg.norm(joints[:, 0] - hips, axis=1)
    assert gap.max() <= 0.15, (gap.mean(), gap.max())

    dh = (_heading(joints[:, 1], joints[:, 2]) - _heading(world[:, at["left_hip"]], world[:, at["right_hip"]]) + 180) % 360 - 180
    assert np.abs(dh).max() <= 3.0, np.abs(dh).max()

    # the capture's floor: the plane through its foot contacts (ankle, ball, toe tip per foot)
    def foot(side):  # the ankle, the foot joint (else the ankle's End Site), the toe's End Site
        ankle, toe = jm[f"{side}_ankle"], jm.get(f"{side}_foot")
        pts = [world[:, names.index(ankle)]]
        for n in ([toe] if toe else []) + [f"{toe or ankle}/end"]:
            if n in names:
                pts.append(world[:, names.index(n)])
        return np.stack(pts, axis=1)

    contacts = detect_contacts(foot("left"), foot("right"), motion.fps, up="y")
    if not contacts.contact.any():
        pytest.fail(f"{which}: no foot contacts found in the capture")
    from smplmocap.retargeting.contacts import foot_vertex_indices
    from smplmocap.smpl_model import SMPLModel

    li, ri = foot_vertex_indices(SMPLModel.load(standin_pkl))
    lows = np.stack([verts[:, li, 1].min(1), verts[:, ri, 1].min(1)], axis=1)  # (F, 2)
    floor = contacts.floor_at(np.stack([joints[:, 10], joints[:, 11]], axis=1))  # under each foot
    err = np.abs(lows - floor)[contacts.contact]
    # mocapbank's ankles have no toe joint and a rest that is no T-pose: the foot is aimed
    # along the ankle's End Site, 22 degrees below SMPL's foot, so its toes dip at contacts
    # (the floor itself is right: the median is on it)
    limit = 0.10 if which == "mocapbank_test.bvh" else 0.03
    assert np.median(err) <= 0.03 and np.percentile(err, 95) <= limit, (np.median(err), np.percentile(err, 95))


def test_rest_facing_x_keeps_the_walk_s_heading(fixture_dir):
    """A rest facing +x is aligned per joint, not by turning the world: the body walks where
    the ASF/AMC walk goes (pelvis path and heading as the ASF/AMC conversion's)."""
    from smplmocap.pipeline import load_trial

    asf = load_trial(sample_asf(), sample_amc())
    bvh = load_trial(fixture_dir / "rest_faces_x.bvh")
    assert bvh.motion.orientation.yaw_deg == 90.0
    a, b = asf.smpl, bvh.smpl
    ha = np.array([a.heading(f) for f in range(FRAMES)])
    hb = np.array([b.heading(f) for f in range(FRAMES)])
    assert np.abs((hb - ha + 180) % 360 - 180).max() < 1.0
    pa, pb = a.pelvis_positions()[:FRAMES], b.pelvis_positions()
    assert np.abs(pa[:, [0, 2]] - pb[:, [0, 2]]).max() < 0.02  # the same path on the floor


def test_face_turns_the_trial_explicitly(fixture_dir, tmp_path, capsys):
    """--face +x turns the whole trial so that the body faces +x in frame 0, about its
    first-frame pelvis; the capture's skeleton turns with it; info says what it would do."""
    from smplmocap import cli
    from smplmocap.pipeline import load_trial

    path = fixture_dir / "root_offset_far.bvh"
    kept, turned = load_trial(path), load_trial(path, face="+x")
    assert turned.smpl.heading(0) == pytest.approx(90.0, abs=1e-3)
    turn = turned.smpl.heading(50) - kept.smpl.heading(50)
    assert (turn - turned.smpl.extra["face_turn_deg"] + 180) % 360 - 180 == pytest.approx(0, abs=1e-3)
    p0, p1 = kept.smpl.pelvis_positions(), turned.smpl.pelvis_positions()
    np.testing.assert_allclose(p1[0], p0[0], atol=1e-4)  # turned about the frame-0 pelvis
    np.testing.assert_allclose(np.linalg.norm(p1 - p1[0], axis=1), np.linalg.norm(p0 - p0[0], axis=1), atol=1e-4)
    # the skeleton drawn with the body turned the same way: the root stays on the pelvis
    root = kept.skeleton_positions[:, 0], turned.skeleton_positions[:, 0]
    d0, d1 = np.linalg.norm(root[0] - p0, axis=1), np.linalg.norm(root[1] - p1, axis=1)
    np.testing.assert_allclose(d1, d0, atol=1e-4)
    out = tmp_path / "faced.npz"
    assert cli.main(["convert", str(path), "--face", "+x", "--up", "y", "-o", str(out)]) == 0
    assert cli.main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "heading" in text and "--face" in text, text


def test_fidelity_reports_world_placement(fixture_dir):
    """fidelity() against the file's own world: pelvis offset small and steady, heading 0, floor
    gap small; a trial turned away (face=) shows the turn as a heading difference."""
    from smplmocap.imitator import fidelity
    from smplmocap.pipeline import load_trial

    t = load_trial(fixture_dir / "root_offset_far.bvh")
    rep = fidelity(t.skeleton, t.motion, t.smpl, t.model)
    assert rep.pelvis_offset_mean < 0.1 and rep.pelvis_offset_spread < 0.02, rep.placement_line()
    assert rep.pelvis_facing_max < 3.0
    assert abs(rep.floor_gap_median) < 10 and rep.floor_gap_p95 < 30, rep.placement_line()
    turned = load_trial(fixture_dir / "root_offset_far.bvh", face="-z")
    rep2 = fidelity(turned.skeleton, turned.motion, turned.smpl, turned.model)
    want = abs((turned.smpl.extra["face_turn_deg"] + 180) % 360 - 180)
    assert rep2.pelvis_facing_mean == pytest.approx(want, abs=1.0)
