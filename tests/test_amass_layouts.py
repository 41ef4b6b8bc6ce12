"""AMASS layouts in and out: SMPL / SMPL+H G / SMPL-X G files written, read back, posed by smplx
from the file alone, and resampled to another frame rate.

References are independent of the code under test: the layouts' keys and shapes are spelled out
here from the AMASS releases, joints are placed by smplx's own joint names, smplx poses the
written files the way SMPL-X / SMPL+H consumers do (``np.load`` and the documented keys), and
slerp is computed from the quaternion formula.
"""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest
from conftest import require_module, trial_paths
from family_models import smplx_dict, write_smplh_amass_npz
from npz_support import forge_shape

from smplmocap.body.resample import resample_motion
from smplmocap.body.smpl_motion import SMPLMotion, load_npz
from smplmocap.cli import main
from smplmocap.errors import ModelFormatError, UsageError
from smplmocap.smpl_model import SMPLModel

RNG = np.random.default_rng(1313)
TOL = 2e-5  # metres: the bound for smplx against smplmocap

#: (F = frames) the keys AMASS's releases hold, with their shapes and dtypes
SMPLH_G = {"poses": ("F", 156), "trans": ("F", 3), "betas": (16,), "dmpls": ("F", 8),
           "gender": (), "mocap_framerate": ()}  # fmt: skip
SMPLX_G = {"poses": ("F", 165), "root_orient": ("F", 3), "pose_body": ("F", 63),
           "pose_hand": ("F", 90), "pose_jaw": ("F", 3), "pose_eye": ("F", 6), "trans": ("F", 3),
           "betas": ("B",), "num_betas": (), "gender": (), "surface_model_type": (),
           "mocap_frame_rate": (), "mocap_time_length": ()}  # fmt: skip
PROVENANCE = ("up", "source_asf", "source_amc", "model_name", "smplmocap_version", "rest_pelvis")
#: SMPL-X's joint order as smplx names it (smplx.joint_names.JOINT_NAMES[:55])
SMPLX_JAW, SMPLX_EYES, SMPLX_HANDS = 22, (23, 24), slice(25, 55)
SMPLH_HANDS = slice(22, 52)


def _motion(joints: int, frames: int = 6, betas: int = 10, expression: int | None = None, **kw) -> SMPLMotion:
    return SMPLMotion(
        pose=RNG.normal(scale=0.4, size=(frames, joints, 3)), trans=RNG.normal(size=(frames, 3)),
        betas=RNG.normal(size=betas), fps=kw.pop("fps", 60.0), gender=kw.pop("gender", "female"),
        source_asf="07.asf", source_amc="07_05.amc", model_name="synthetic",
        rest_pelvis=RNG.normal(scale=0.1, size=3),
        expression=None if expression is None else RNG.normal(size=(frames, expression)), **kw,
    )  # fmt: skip


def _shape(spec, frames, nb):
    return tuple(frames if s == "F" else nb if s == "B" else s for s in spec)


# ---- writing and reading back -----------------------------------------------------------------


@pytest.mark.parametrize("layout, joints", [("smpl", 24), ("smplh", 52), ("smplx", 55)])
def test_each_layout_has_the_amass_keys_and_round_trips(tmp_path, layout, joints):
    m = _motion(joints, expression=10 if layout == "smplx" else None)
    p = m.save(tmp_path / f"{layout}.npz", layout=layout)
    with np.load(p) as z:  # allow_pickle=False: what every consumer can read
        spec = {"smpl": {"poses": ("F", 72), "trans": ("F", 3), "betas": ("B",), "gender": (),
                         "mocap_framerate": ()}, "smplh": SMPLH_G, "smplx": SMPLX_G}[layout]  # fmt: skip
        for key, shape in spec.items():
            assert z[key].shape == _shape(shape, 6, 10), key
        for key in PROVENANCE:
            assert key in z.files, key
        if layout != "smpl":
            assert z["poses"].dtype == np.float64 and z["trans"].dtype == np.float64
        assert str(z["gender"]) == "female" and str(z["source_amc"]) == "07_05.amc"
        rate = "mocap_frame_rate" if layout == "smplx" else "mocap_framerate"
        assert float(z[rate]) == 60.0 and "capture_framerate" not in z.files
        if layout == "smplx":
            assert str(z["surface_model_type"]) == "smplx" and int(z["num_betas"]) == 10
            assert float(z["mocap_time_length"]) == pytest.approx(6 / 60.0)
            np.testing.assert_allclose(z["expression"], m.expression, atol=1e-6)
            # the parts are the columns of poses, in SMPL-X's order (smplx's full_pose)
            parts = np.concatenate([z[k] for k in ("root_orient", "pose_body", "pose_jaw", "pose_eye",
                                                   "pose_hand")], axis=1)  # fmt: skip
            np.testing.assert_array_equal(parts, z["poses"])
        if layout == "smplh":
            assert not z["dmpls"].any() and not z["betas"][10:].any()
    back = load_npz(p)
    assert (back.layout, back.family.name, back.num_joints) == (layout, layout, joints)
    np.testing.assert_allclose(back.pose, m.pose, atol=1e-6)
    np.testing.assert_allclose(back.trans, m.trans, atol=1e-6)
    np.testing.assert_allclose(back.betas[:10], m.betas, atol=1e-6)
    np.testing.assert_allclose(back.rest_pelvis, m.rest_pelvis, atol=1e-7)
    assert (back.fps, back.gender, back.up, back.source_asf, back.model_name) == (
        60.0, "female", "y", "07.asf", "synthetic")  # fmt: skip
    assert (back.expression is None) == (layout != "smplx")


def _by_name(pose, family_name):
    from smplmocap.body.families import FAMILIES

    return dict(zip(FAMILIES[family_name].joint_names, pose.transpose(1, 0, 2), strict=True))


@pytest.mark.parametrize("src, dst", [(24, "smplh"), (24, "smplx"), (52, "smplx"), (55, "smplh"),
                                      (55, "smpl"), (52, "smpl")])  # fmt: skip
def test_other_families_keep_the_joints_both_have(tmp_path, src, dst):
    require_module("smplx")
    from smplx.joint_names import JOINT_NAMES

    m = _motion(src, expression=10 if src == 55 else None)
    back = load_npz(m.save(tmp_path / "o.npz", layout=dst))
    assert back.family.name == dst
    # smplx's own names: SMPL-X's 55 first joints; SMPL+H's are those less the jaw and eyes
    names = {55: tuple(JOINT_NAMES[:55])}
    names[52] = tuple(n for n in names[55] if n not in ("jaw", "left_eye_smplhf", "right_eye_smplhf"))
    names[24] = names[55][:22] + ("left_hand", "right_hand")
    have = dict(zip(names[src], m.pose.transpose(1, 0, 2), strict=True))
    got = dict(zip(names[back.num_joints], back.pose.transpose(1, 0, 2), strict=True))
    for name, rotvecs in got.items():
        if name in have and name not in ("left_hand", "right_hand"):  # SMPL's hand joints
            np.testing.assert_allclose(rotvecs, have[name], atol=1e-6, err_msg=name)
        else:
            assert not rotvecs.any(), name  # the flat / neutral pose
    assert (back.expression is not None) == (src == 55 and dst == "smplx")


def test_smplh_layout_refuses_betas_it_cannot_hold(tmp_path):
    with pytest.raises(UsageError, match="16"):
        _motion(55, betas=300).save(tmp_path / "o.npz", layout="smplh")
    assert not (tmp_path / "o.npz").exists()
    # zeros beyond the 16th are no shape: cut
    m = _motion(55, betas=300)
    m = SMPLMotion(pose=m.pose, trans=m.trans, betas=np.r_[m.betas[:16], np.zeros(284)])
    assert load_npz(m.save(tmp_path / "o.npz", layout="smplh")).betas.shape == (16,)
    assert load_npz(m.save(tmp_path / "x.npz", layout="smplx")).betas.shape == (300,)


# ---- smplx poses the written files alone --------------------------------------------------------


def _t(torch, a):
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


def _y_to_z(points):
    """AMASS's Z-up from the library's Y-up: +90 degrees about X, (x, y, z) -> (x, -z, y)."""
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1)


def test_smplx_poses_a_written_smplx_file_like_smplmocap(tmp_path):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")

    model_path = tmp_path / "SMPLX_FEMALE.npz"
    # smplx picks extra joints and landmarks at SMPL-X's own vertex ids: a body that size
    d = smplx_dict(n=10475, shape_cols=20, seed=21, dtype=np.float32)
    # as in SMPL-X's files, the face's expressions leave the pelvis where it is (the Z-up turn
    # uses one pelvis rest joint for the whole motion)
    d["shapedirs"][d["J_regressor"][0] > 0, :, 10:] = 0
    np.savez(model_path, **d)
    model = SMPLModel.load(model_path, num_betas=10, num_expression=10)
    # no rest_pelvis: the Z-up turn takes the pelvis of this body
    motion = replace(_motion(55, frames=5, betas=10, expression=10, fps=30.0), rest_pelvis=None)
    mine = _y_to_z(model.forward(motion.pose, motion.betas, motion.trans, expression=motion.expression).vertices)
    path = motion.save(tmp_path / "motion.npz", layout="smplx", up="z", model=model)

    # what an SMPL-X consumer does: np.load and the documented keys, nothing of smplmocap
    z = np.load(path)
    assert str(z["gender"]) == "female" and float(z["mocap_frame_rate"]) == 30.0
    frames, nb = z["trans"].shape[0], int(z["num_betas"])
    ref = smplx.SMPLX(model_path=str(model_path), ext="npz", gender=str(z["gender"]), num_betas=nb,
                      num_expression_coeffs=z["expression"].shape[1], use_pca=False,
                      flat_hand_mean=True, batch_size=frames, dtype=torch.float64)  # fmt: skip
    hand, eye = z["pose_hand"], z["pose_eye"]
    with torch.no_grad():
        out = ref(global_orient=_t(torch, z["root_orient"]), body_pose=_t(torch, z["pose_body"]),
                  jaw_pose=_t(torch, z["pose_jaw"]), leye_pose=_t(torch, eye[:, :3]),
                  reye_pose=_t(torch, eye[:, 3:]), left_hand_pose=_t(torch, hand[:, :45]),
                  right_hand_pose=_t(torch, hand[:, 45:]),
                  betas=_t(torch, np.tile(z["betas"][:nb], (frames, 1))),
                  expression=_t(torch, z["expression"]), transl=_t(torch, z["trans"]))  # fmt: skip
    assert np.abs(out.vertices.numpy() - mine).max() <= TOL
    assert np.abs(mine - model.v_template).max() > 0.1  # the pose did something


def test_smplx_poses_a_written_smplh_file_like_smplmocap(tmp_path):
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    from smplx.vertex_ids import vertex_ids

    model_path = tmp_path / "model.npz"
    write_smplh_amass_npz(model_path, n=300, seed=22)
    model = SMPLModel.load(model_path, num_betas=16)
    # smplx keeps 10 of an SMPL+H file's shape components: a motion of 10 betas, 16 in the file
    motion = replace(_motion(52, frames=4, betas=10, fps=120.0), rest_pelvis=None)
    mine = _y_to_z(model.forward(motion.pose, motion.betas, motion.trans).vertices)
    path = motion.save(tmp_path / "motion.npz", layout="smplh", up="z", model=model)

    z = np.load(path)
    poses, frames = z["poses"], z["poses"].shape[0]
    assert z["betas"].shape == (16,) and float(z["mocap_framerate"]) == 120.0
    ref = smplx.SMPLH(model_path=str(model_path), ext="npz", num_betas=16, use_pca=False,
                      flat_hand_mean=True, batch_size=frames, dtype=torch.float64,
                      vertex_ids={k: 0 for k in vertex_ids["smplh"]})  # fmt: skip
    with torch.no_grad():
        out = ref(global_orient=_t(torch, poses[:, :3]), body_pose=_t(torch, poses[:, 3:66]),
                  left_hand_pose=_t(torch, poses[:, 66:111]), right_hand_pose=_t(torch, poses[:, 111:156]),
                  betas=_t(torch, np.tile(z["betas"][:10], (frames, 1))), transl=_t(torch, z["trans"]))  # fmt: skip
    assert np.abs(out.vertices.numpy() - mine).max() <= TOL


# ---- reading AMASS's own files ------------------------------------------------------------------


def _amass_smplx(frames=5, **over):
    d = {"gender": np.array(b"male"), "surface_model_type": np.array("smplx"),
         "mocap_frame_rate": np.array(120.0), "mocap_time_length": np.array(frames / 120.0),
         "markers_latent": RNG.normal(size=(53, 3)), "latent_labels": np.array(["C7", "CLAV"] * 26 + ["X"]),
         "markers_latent_vids": np.array({"C7": 3}, dtype=object),
         "trans": RNG.normal(size=(frames, 3)), "poses": RNG.normal(size=(frames, 165)),
         "betas": RNG.normal(size=16), "num_betas": np.array(16)}  # fmt: skip
    p = d["poses"]
    d.update(root_orient=p[:, :3], pose_body=p[:, 3:66], pose_jaw=p[:, 66:69], pose_eye=p[:, 69:75],
             pose_hand=p[:, 75:])  # fmt: skip
    d.update(over)
    return {k: v for k, v in d.items() if v is not None}


def test_reads_amass_smplx_g_as_amass_writes_it(tmp_path):
    d = _amass_smplx()
    p = tmp_path / "Jog_1_stageii.npz"
    np.savez(p, **d)  # an object array among the keys nobody reads, as in AMASS
    m = load_npz(p)
    assert (m.layout, m.num_joints, m.fps, m.gender, m.up) == ("smplx", 55, 120.0, "male", "z")
    np.testing.assert_allclose(m.poses, d["poses"], atol=1e-6)
    assert m.betas.shape == (16,) and m.expression is None and m.capture_fps is None
    # the per-part arrays alone (no poses), each in its joints
    d = _amass_smplx(poses=None, num_betas=np.array(10), expression=RNG.normal(size=(5, 10)))
    np.savez(p, **d)
    m = load_npz(p)
    assert m.layout == "smplx" and m.betas.shape == (10,) and m.expression.shape == (5, 10)
    np.testing.assert_allclose(m.pose[:, 0], d["root_orient"], atol=1e-6)
    np.testing.assert_allclose(m.pose[:, 1:22].reshape(5, -1), d["pose_body"], atol=1e-6)
    np.testing.assert_allclose(m.pose[:, SMPLX_JAW], d["pose_jaw"], atol=1e-6)
    np.testing.assert_allclose(m.pose[:, SMPLX_EYES, :].reshape(5, 6), d["pose_eye"], atol=1e-6)
    np.testing.assert_allclose(m.pose[:, SMPLX_HANDS].reshape(5, 90), d["pose_hand"], atol=1e-6)
    # only the body parts: an SMPL-X body, neutral face and flat hands
    np.savez(p, **_amass_smplx(poses=None, pose_hand=None, pose_jaw=None, pose_eye=None))
    m = load_npz(p)
    assert m.layout == "smplx" and not m.pose[:, 22:].any()


@pytest.mark.parametrize("gender", [np.array(b"female"), np.array("female"), np.array([b"female"]),
                                    np.array(" Female ")])  # fmt: skip
def test_reads_amass_smplh_g_with_either_text_type(tmp_path, gender):
    frames = 7
    poses = RNG.normal(size=(frames, 156))
    p = tmp_path / "B1_stageii_poses.npz"
    np.savez(p, poses=poses, trans=np.zeros((frames, 3)), betas=RNG.normal(size=16),
             dmpls=np.zeros((frames, 8)), gender=gender, mocap_framerate=np.array(100.0))  # fmt: skip
    m = load_npz(p)
    assert (m.layout, m.family.name, m.gender, m.fps, m.up) == ("smplh", "smplh", "female", 100.0, "z")
    np.testing.assert_allclose(m.pose[:, SMPLH_HANDS].reshape(frames, 90), poses[:, 66:], atol=1e-6)


@pytest.mark.parametrize(
    "over, words",
    [
        ({"poses": np.zeros((5, 100))}, "'poses' has shape (5, 100), expected (F, 72) (SMPL), (F, 156)"),
        ({"poses": np.zeros(165)}, "'poses' has shape (165,)"),
        ({"poses": np.zeros((5, 156))}, "'surface_model_type' is 'smplx' but 'poses' has 156 columns"),
        ({"surface_model_type": np.array("mano")}, "'surface_model_type' is 'mano', expected"),
        ({"poses": None, "pose_hand": np.zeros((5, 45))}, "'pose_hand' has shape (5, 45), expected (5, 90)"),
        ({"poses": None, "pose_body": np.zeros((4, 63))}, "'pose_body' has shape (4, 63), expected (5, 63)"),
        ({"poses": None, "root_orient": None}, "missing array 'poses'"),
        ({"trans": np.zeros((6, 3))}, "'trans' has shape (6, 3), expected (5, 3)"),
        ({"num_betas": np.array(20)}, "'num_betas'"),
        ({"num_betas": np.array(2.5)}, "'num_betas'"),
        ({"num_betas": np.array(np.nan)}, "'num_betas' is nan"),
        ({"num_betas": np.array(np.inf)}, "'num_betas' is inf"),
        ({"num_betas": np.array("16")}, "'num_betas' is <U2 ()"),
        ({"expression": np.zeros((6, 10))}, "'expression' has shape (6, 10)"),
        ({"expression": np.zeros((5, 10), dtype="U1")}, "'expression' holds"),
        ({"mocap_frame_rate": np.array(b"120")}, "'mocap_frame_rate'"),
        ({"gender": np.array([1.0])}, "'gender'"),
    ],
)
def test_hostile_amass_files_refused_in_one_line(tmp_path, capsys, over, words):
    p = tmp_path / "bad.npz"
    np.savez(p, **_amass_smplx(**over))
    with pytest.raises(ModelFormatError) as exc:
        load_npz(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and words in msg and "\n" not in msg
    assert main(["export", str(p), "-o", str(tmp_path / "o.bvh")]) == 1
    assert words in capsys.readouterr().err and not (tmp_path / "o.bvh").exists()


@pytest.mark.parametrize("member, shape", [("poses.npy", (10**12, 165)), ("pose_body.npy", (5, 10**12)),
                                           ("expression.npy", (10**6, 10**6))])  # fmt: skip
def test_huge_headers_refused_before_allocation(tmp_path, member, shape):
    d = _amass_smplx(expression=np.zeros((5, 10)))
    if member != "poses.npy":
        d.pop("poses")
    p = tmp_path / "huge.npz"
    np.savez(p, **d)
    forge_shape(p, member, shape)
    with pytest.raises(ModelFormatError, match=f"'{member[:-4]}'.*header claims"):
        load_npz(p)


def test_reader_leaves_unread_members_compressed_and_unpickled(tmp_path):
    buf = io.BytesIO()
    np.savez_compressed(buf, **_amass_smplx(), dmpls=np.zeros((5, 8)),
                        markers_obs=np.zeros((10**4, 100, 3)))  # fmt: skip
    p = tmp_path / "big_extra.npz"
    p.write_bytes(buf.getvalue())
    assert load_npz(p).num_frames == 5  # reading the object array would have been refused


# ---- resampling ---------------------------------------------------------------------------------


def _quat(rotvecs):
    """(..., 4) unit quaternions (w, x, y, z) of axis-angle vectors, by the half-angle formula."""
    angle = np.linalg.norm(rotvecs, axis=-1, keepdims=True)
    axis = np.divide(rotvecs, angle, out=np.zeros_like(rotvecs), where=angle > 0)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def _slerp(q0, q1, t):
    """sin((1-t)θ)/sinθ q0 + sin(tθ)/sinθ q1 on the shorter arc (q1 flipped into q0's hemisphere)."""
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    theta = np.arccos(np.clip(np.abs(dot), -1, 1))
    s = np.sin(theta)
    small = s < 1e-9
    a = np.where(small, 1 - t, np.sin((1 - t) * theta) / np.where(small, 1, s))
    b = np.where(small, t, np.sin(t * theta) / np.where(small, 1, s))
    return a * q0 + b * q1


def test_resampling_is_slerp_per_joint_and_linear_translation():
    m = _motion(55, frames=25, expression=10, fps=120.0)
    m = SMPLMotion(pose=m.pose * 4, trans=m.trans, betas=m.betas, fps=120.0,  # turns past 180 degrees
                   expression=m.expression)  # fmt: skip
    r = resample_motion(m, 50.0)
    # output frame k at k / 50 s: capture frame 2.4 k; the last capture frame (24) is at 0.2 s
    assert (r.fps, r.capture_fps, r.num_frames, r.num_joints) == (50.0, 120.0, 11, 55)
    for k in range(11):
        u = k * 2.4
        i = min(int(np.floor(u)), 23)
        t = u - i
        want = _slerp(_quat(m.pose[i].astype(np.float64)), _quat(m.pose[i + 1].astype(np.float64)), t)
        got = _quat(r.pose[k].astype(np.float64))
        same = np.minimum(np.abs(got - want).max(-1), np.abs(got + want).max(-1))  # q and -q agree
        assert same.max() < 2e-6, k
        np.testing.assert_allclose(r.trans[k], (1 - t) * m.trans[i] + t * m.trans[i + 1], atol=1e-6)
        np.testing.assert_allclose(r.expression[k], (1 - t) * m.expression[i] + t * m.expression[i + 1], atol=1e-6)
    # resampling again keeps the rate of the capture; the rate it already has changes nothing
    assert resample_motion(r, 25.0).capture_fps == 120.0
    assert resample_motion(r, 50.0) is r


def test_resampled_file_keeps_the_capture_rate(tmp_path):
    r = resample_motion(_motion(52, frames=13, fps=120.0), 30.0)
    for layout, key in (("smplh", "mocap_framerate"), ("smplx", "mocap_frame_rate"), ("smpl", "mocap_framerate")):
        p = r.save(tmp_path / f"{layout}.npz", layout=layout)
        with np.load(p) as z:
            assert float(z[key]) == 30.0 and float(z["capture_framerate"]) == 120.0
        back = load_npz(p)
        assert (back.fps, back.capture_fps, back.num_frames) == (30.0, 120.0, 4)


@pytest.mark.parametrize("family", ["smpl", "smplh", "smplx"])
def test_convert_layout_follows_the_model_and_the_up_axis_the_layout(family):
    from types import SimpleNamespace

    from smplmocap.commands.convert import ConvertOptions, output_layout

    model = SimpleNamespace(family=family)
    assert output_layout(ConvertOptions(), model) == (family, "y" if family == "smpl" else "z")
    assert output_layout(ConvertOptions(layout="smplh", up="y"), model) == ("smplh", "y")
    assert output_layout(ConvertOptions(layout="smpl", up="z"), model) == ("smpl", "z")


def test_convert_out_fps_and_layout_on_the_bundled_trial(tmp_path, capsys, caplog):
    asf, amc, n = trial_paths("07_05")
    full, low = tmp_path / "full.npz", tmp_path / "low.npz"
    assert main(["convert", str(asf), str(amc), "-o", str(full), "--layout", "smplx", "--up", "y"]) == 0
    assert main(["convert", str(asf), str(amc), "-o", str(low), "--layout", "smplx", "--out-fps", "30"]) == 0
    assert "layout smplx, up=z" in capsys.readouterr().err  # the AMASS layouts are Z-up by default
    assert "the betas are the smpl body's" in caplog.text  # the stand-in is an SMPL body
    a, b = load_npz(full), load_npz(low, up="y")
    # 120 -> 30 Hz: every fourth capture frame exactly
    assert (b.num_frames, b.fps, b.capture_fps, a.capture_fps) == ((n - 1) // 4 + 1, 30.0, 120.0, None)
    qa, qb = _quat(a.pose[::4].astype(np.float64)), _quat(b.pose.astype(np.float64))
    assert np.minimum(np.abs(qa - qb).max(-1), np.abs(qa + qb).max(-1)).max() < 1e-5
    np.testing.assert_allclose(b.trans, a.trans[::4], atol=1e-5)
    # the stand-in is an SMPL body: the default layout is SMPL's, Y-up as always
    dflt = tmp_path / "dflt.npz"
    assert main(["convert", str(asf), str(amc), "-o", str(dflt)]) == 0
    with np.load(dflt) as z:
        assert z["poses"].shape == (n, 72) and str(z["up"]) == "y"


def test_export_out_fps_of_an_amass_file(tmp_path):
    m = _motion(55, frames=25, fps=120.0)  # 10 betas, as the stand-in has
    src = m.save(tmp_path / "m.npz", layout="smplx", up="z")
    out = tmp_path / "o.bvh"
    assert main(["export", str(src), "-o", str(out), "--out-fps", "60"]) == 0
    lines = out.read_text().splitlines()
    assert "Frames: 13" in lines and float(lines[lines.index("Frames: 13") + 1].split(":")[1]) == pytest.approx(1 / 60)
