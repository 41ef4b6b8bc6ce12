"""Playing stored motions: ``view``, ``render``, ``export`` and ``info`` of SMPL, SMPL+H G and
SMPL-X G ``.npz`` files (AMASS's layouts, Z-up), on the matching model, on another family's, and
on none (the stand-in body).

The motion files are written here with ``np.savez`` in AMASS's layouts (the body joints of the
bundled 07_05 walk, random hands, jaw, eyes and expression); the SMPL+H and SMPL-X model files by
``tests/family_models.py``; the SMPL one is the stand-in body with random pose blend shapes,
saved as a pickle that smplx reads. The reference is smplx posing the file's own arrays (read
with ``np.load``) in the file's Z-up frame, turned to Y-up here by hand: (x, y, z) -> (x, z, -y).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_module
from family_models import write_smplh_amass_npz, write_smplx_npz

import smplmocap
from smplmocap.cli import main
from smplmocap.pipeline import input_kind, load_trial
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPLModel
from smplmocap.view import scene

FRAMES = 6
TOL = 5e-5  # metres: float32 posing of the file against smplx in float64
RNG = np.random.default_rng(1313)


def _y_up(p: np.ndarray) -> np.ndarray:
    """Z-up (AMASS) points as Y-up: (x, y, z) -> (x, z, -y)."""
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


# ------------------------------------------------------------------------------ files


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """AMASS-layout motion files and body model files, by name."""
    d = tmp_path_factory.mktemp("play_npz")
    standin = SMPLModel.load()
    walk = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()), standin)
    z = walk.to_up("z", model=standin)
    pick = np.arange(FRAMES) * 40 + 40  # a stride of the walk
    body = z.poses[pick, :66].astype(np.float64)  # (F, 66) root + 21 body joints, Z-up
    trans = z.trans[pick].astype(np.float64)  # (F, 3)
    hands = RNG.normal(scale=0.3, size=(FRAMES, 90))
    jaw, eyes = RNG.normal(scale=0.2, size=(FRAMES, 3)), RNG.normal(scale=0.2, size=(FRAMES, 6))
    out = {}
    # AMASS SMPL (F, 72); 10 betas
    out["smpl"] = d / "smpl_poses.npz"
    np.savez(out["smpl"], poses=np.concatenate([body, RNG.normal(scale=0.2, size=(FRAMES, 6))], 1),
             trans=trans, betas=RNG.normal(size=10), gender=np.array("neutral"),
             mocap_framerate=np.array(120.0))  # fmt: skip
    # AMASS SMPL+H G: 16 betas (the last 6 zero: smplx's SMPLH keeps 10), dmpls, bytes gender
    betas16 = np.concatenate([RNG.normal(size=10), np.zeros(6)])
    out["smplh"] = d / "smplh_poses.npz"
    np.savez(out["smplh"], poses=np.concatenate([body, hands], 1), trans=trans, betas=betas16,
             dmpls=np.zeros((FRAMES, 8)), gender=np.array(b"female"), mocap_framerate=np.array(120.0))  # fmt: skip
    # AMASS SMPL-X G, with and without an expression
    for name, expr in (("smplx", True), ("smplx_noexpr", False)):
        out[name] = d / f"{name}_stageii.npz"
        extra = {"expression": RNG.normal(size=(FRAMES, 10))} if expr else {}
        np.savez(out[name], poses=np.concatenate([body, jaw, eyes, hands], 1), root_orient=body[:, :3],
                 pose_body=body[:, 3:], pose_hand=hands, pose_jaw=jaw, pose_eye=eyes, trans=trans,
                 betas=RNG.normal(size=10), num_betas=np.array(10), gender=np.array("neutral"),
                 surface_model_type=np.array("smplx"), mocap_frame_rate=np.array(120.0),
                 mocap_time_length=np.array(FRAMES / 120.0), markers_latent=np.zeros((3, 3)), **extra)  # fmt: skip
    # models: SMPL (the stand-in's body with pose blend shapes, as a pickle smplx reads), SMPL+H, SMPL-X
    smpl = SMPLModel(v_template=standin.v_template, shapedirs=standin.shapedirs, J_regressor=standin.J_regressor,
                     posedirs=RNG.normal(scale=0.01, size=standin.posedirs.shape), weights=standin.weights,
                     parents=standin.parents, faces=standin.faces, gender="neutral", dtype=np.float64)  # fmt: skip
    out["SMPL"] = smpl.save_pkl(d / "SMPL_NEUTRAL.pkl")
    out["STANDIN"] = SMPLModel(v_template=standin.v_template, shapedirs=standin.shapedirs,
                               J_regressor=standin.J_regressor, posedirs=standin.posedirs,
                               weights=standin.weights, parents=standin.parents, faces=standin.faces,
                               dtype=np.float64).save_pkl(d / "standin" / "SMPL_NEUTRAL.pkl")  # fmt: skip
    out["SMPLH"] = d / "smplh" / "female" / "model.npz"
    out["SMPLH"].parent.mkdir(parents=True)
    write_smplh_amass_npz(out["SMPLH"], n=300, seed=5)
    out["SMPLX"] = d / "SMPLX_NEUTRAL.npz"
    write_smplx_npz(out["SMPLX"], n=10475, shape_cols=20, seed=3, dtype=np.float32)
    return out


def _t(torch, a):
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


def smplx_posed(model_file: Path, motion_file: Path, *, body_only: bool = False, expression: bool = True,
                betas: bool = True, flat_hands: bool = True) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(vertices (F, N, 3), joints (F, J, 3)), Y-up: smplx posing the motion file's arrays on
    the model file's family. body_only: the file's 22 body joints only (the rest zero); betas:
    the file's first 10 (smplx's SMPLH keeps 10), else zero."""
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    from smplx.vertex_ids import vertex_ids

    m = np.load(motion_file)
    poses, f = m["poses"], m["poses"].shape[0]
    b = np.zeros((f, 10))
    if betas:
        b[:, : min(10, m["betas"].size)] = m["betas"][:10]
    kw = {"global_orient": poses[:, :3], "body_pose": poses[:, 3:66], "betas": b, "transl": m["trans"]}
    if poses.shape[1] == 165 and not body_only:  # SMPL-X G: the hands after jaw and eyes
        hands = m["pose_hand"]
    elif poses.shape[1] == 156 and not body_only:
        hands = poses[:, 66:]
    else:
        hands = np.zeros((f, 90))
    common = {"batch_size": f, "dtype": torch.float64}
    if "SMPLX" in model_file.name:
        ref = smplx.SMPLX(model_path=str(model_file), ext="npz", num_betas=10, num_expression_coeffs=10,
                          use_pca=False, flat_hand_mean=flat_hands, **common)  # fmt: skip
        kw.update(left_hand_pose=hands[:, :45], right_hand_pose=hands[:, 45:])
        if poses.shape[1] == 165 and not body_only:
            kw.update(jaw_pose=m["pose_jaw"], leye_pose=m["pose_eye"][:, :3], reye_pose=m["pose_eye"][:, 3:])
            if expression and "expression" in m:
                kw["expression"] = m["expression"]
        nj = 55
    elif model_file.name == "model.npz":
        ref = smplx.SMPLH(model_path=str(model_file), ext="npz", num_betas=16, use_pca=False,
                          flat_hand_mean=flat_hands, vertex_ids={k: 0 for k in vertex_ids["smplh"]}, **common)  # fmt: skip
        kw.update(left_hand_pose=hands[:, :45], right_hand_pose=hands[:, 45:])
        nj = 52
    else:
        ref = smplx.SMPL(model_path=str(model_file), num_betas=10, **common)
        if poses.shape[1] == 72 and not body_only:
            kw["body_pose"] = poses[:, 3:72]
        else:
            kw["body_pose"] = np.concatenate([poses[:, 3:66], np.zeros((f, 6))], 1)
        nj = 24
    with torch.no_grad():
        out = ref(**{k: _t(torch, v) for k, v in kw.items()})
    return _y_up(out.vertices.numpy()), _y_up(out.joints.numpy()[:, :nj])


def _drawn(trial) -> tuple[np.ndarray, np.ndarray]:
    """What the window and the renderer draw: (vertices (F, N, 3), joints (F, J, 3))."""
    seq = scene.MotionSequence.from_trial(trial)
    frames = [seq.frame(i) for i in range(seq.num_frames)]
    return np.stack([fd.vertices for fd in frames]), np.stack([fd.joints for fd in frames])


# ------------------------------------------------------------------ what is drawn, against smplx


@pytest.mark.parametrize("motion, model", [("smpl", "SMPL"), ("smplh", "SMPLH"), ("smplx", "SMPLX")])
def test_matching_model_draws_what_smplx_poses(files, motion, model):
    """The file on its own family's model: every joint, the betas, the expression, stood up."""
    trial = load_trial(files[motion], model=files[model])
    assert trial.kind == "npz" and trial.notes == () and trial.skeleton is None
    assert trial.model.family == trial.smpl.family.name and trial.smpl.up == "y"
    verts, joints = _drawn(trial)
    want_v, want_j = smplx_posed(files[model], files[motion])
    assert np.abs(verts - want_v).max() <= TOL
    assert np.abs(joints - want_j).max() <= TOL
    assert np.ptp(want_v[0], axis=0)[1] > 0.3  # something was posed, upright (Y the tallest axis)
    if motion == "smplx":  # the expression was posed: without it the face differs
        no_expr, _ = smplx_posed(files[model], files[motion], expression=False)
        assert np.abs(verts - no_expr).max() > 100 * TOL


@pytest.mark.parametrize("motion, model, hands", [
    ("smplh", "SMPL", "none"),   # SMPL+H on SMPL: the body joints
    ("smplx", "SMPLH", "file"),  # SMPL-X on SMPL+H: the body and both hands; no jaw, eyes, face
    ("smpl", "SMPLX", "mean"),   # SMPL on SMPL-X: the body; the fingers at the model's mean hand
])  # fmt: skip
def test_other_family_plays_the_shared_joints_and_says_so(files, motion, model, hands):
    trial = load_trial(files[motion], model=files[model])
    assert trial.model.family == model.lower()
    text = " ".join(trial.notes)
    assert "playing the 22 body joints" in text, trial.notes
    assert ("both hands" in text) == (hands == "file")
    assert ("mean hand" in text) == (hands == "mean")
    verts, joints = _drawn(trial)
    want_v, want_j = smplx_posed(files[model], files[motion], body_only=hands != "file", expression=False,
                                 flat_hands=hands != "mean")  # fmt: skip
    assert np.abs(verts - want_v).max() <= TOL
    assert np.abs(joints - want_j).max() <= TOL


def test_no_model_the_standin_plays_the_body_joints_labelled(files):
    """The stand-in body plays an SMPL+H file's body joints at its own mean shape (AMASS betas
    are another shape space), says so, and stands up."""
    trial = load_trial(files["smplh"])
    assert trial.model.is_standin and trial.smpl.num_joints == 24
    text = " ".join(trial.notes)
    assert "stand-in body" in text and "22 body joints" in text and "betas" in text
    verts, joints = _drawn(trial)
    file_betas = np.load(files["smplh"])["betas"]
    np.testing.assert_array_equal(trial.smpl.betas, 0)  # not the file's
    assert np.any(file_betas)
    # the stand-in's own arrays posed by smplx: the body joints, the mean shape
    want_v, want_j = smplx_posed(files["STANDIN"], files["smplh"], body_only=True, betas=False)
    assert np.abs(verts - want_v).max() <= TOL and np.abs(joints - want_j).max() <= TOL
    height = np.ptp(verts[0], axis=0)
    assert height[1] > 1.4 and height[1] > 1.5 * max(height[0], height[2])  # standing, not lying


def test_a_motion_converted_on_the_standin_keeps_its_betas(files, tmp_path):
    motion = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()))
    p = motion.save(tmp_path / "walk.npz", up="z")
    trial = load_trial(p)
    assert trial.notes == ()
    np.testing.assert_allclose(trial.smpl.betas, motion.betas)
    # and it is the original Y-up motion, stood back up
    assert np.abs(_drawn(trial)[1][:3] - SMPLModel.load().forward(motion.pose[:3], motion.betas,
                                                                 motion.trans[:3]).joints).max() < 1e-4


def test_betas_counts_that_differ_are_padded_or_cut_with_a_note(files, tmp_path):
    d = dict(np.load(files["smplh"]))
    d["betas"] = np.concatenate([d["betas"][:10], np.ones(6)])  # 16 betas, all used
    p = tmp_path / "sixteen.npz"
    np.savez(p, **d)
    model = SMPLModel.load(files["SMPLH"])  # 10 of the file's 16 components
    trial = load_trial(p, model=model)
    assert trial.smpl.betas.size == 10 and any("using the first 10" in n for n in trial.notes)
    few = tmp_path / "four.npz"
    np.savez(few, **{**d, "betas": d["betas"][:4]})
    trial = load_trial(few, model=files["SMPLH"])  # the file's own 16 components
    assert trial.model.num_betas == 16 and not any("betas" in n for n in trial.notes)
    np.testing.assert_array_equal(trial.smpl.betas[:4], d["betas"][:4].astype(np.float32))
    np.testing.assert_array_equal(trial.smpl.betas[4:], 0)  # padding is exact: no note
    # a model file with enough components is read with the motion's 16 (AMASS SMPL+H)
    assert load_trial(p, model=files["SMPLH"]).model.num_betas == 16


def test_more_betas_than_the_body_export_with_a_note(files, tmp_path, capsys, caplog):
    """A 300-beta motion on a 10-beta body was refused; it now plays the first 10 and says so."""
    d = dict(np.load(files["smpl"]))
    p = tmp_path / "many.npz"
    np.savez(p, **{**d, "betas": RNG.normal(size=300)})
    assert main(["export", str(p), "-m", str(files["SMPL"]), "-o", str(tmp_path / "o.bvh")]) == 0
    assert "300 betas, the model has 10: using the first 10" in caplog.text
    assert "Traceback" not in capsys.readouterr().err


def test_fix_feet_on_a_stored_motion_says_it_does_nothing(files, tmp_path, caplog):
    """Contacts come from a capture: a stored motion plays as stored, and --fix-feet says so."""
    out = tmp_path / "o.bvh"
    assert main(["export", str(files["smpl"]), "-m", str(files["SMPL"]), "-o", str(out)]) == 0
    assert "--fix-feet" not in caplog.text
    out.unlink()
    assert main(["export", str(files["smpl"]), "-m", str(files["SMPL"]), "--fix-feet",
                 "-o", str(out)]) == 0  # fmt: skip
    assert "--fix-feet works on captures" in caplog.text and out.exists()


def test_motions_built_in_memory_are_fitted_by_the_sequence(files):
    """A 52- or 55-joint SMPLMotion handed to MotionSequence with a model of another family is
    fitted, with notes (nothing is mis-posed silently)."""
    from smplmocap.body.smpl_motion import SMPLMotion

    pose = RNG.normal(scale=0.2, size=(3, 55, 3))
    m = SMPLMotion(pose=pose, trans=np.zeros((3, 3)), betas=np.zeros(10), up="y",
                   expression=RNG.normal(size=(3, 10)))  # fmt: skip
    model = SMPLModel.load(files["SMPLH"])
    seq = scene.MotionSequence(m, model)
    assert seq.pose.shape == (3, 52, 3) and any("both hands" in n for n in seq.notes)
    assert any("expression is not shown" in n for n in seq.notes)
    np.testing.assert_allclose(seq.pose[:, :22], pose[:, :22].astype(np.float32))
    np.testing.assert_allclose(seq.pose[:, 22:], pose[:, 25:].astype(np.float32))  # the hands
    v = seq.frame(1).vertices
    ref = model.forward(seq.pose[1], np.zeros(10), np.zeros(3)).vertices[0]
    assert np.abs(v - ref).max() < 1e-5


# ------------------------------------------------------------------------------- the window


@pytest.fixture
def shots(xvfb, tmp_path):
    from smplmocap.viewer import Viewer

    opened = []

    def shot(trial, name, frame=3):
        v = Viewer(trial, size=(480, 360))
        opened.append(v)
        v.state.playing = False
        v.seek(frame)
        v.tick(0.0)
        import imageio.v3 as iio

        img = iio.imread(v.screenshot(tmp_path / name, hud=False))[..., :3]
        return v, img

    yield shot
    for v in opened:
        v.close()


def _body(img):
    i = img.astype(int)
    return (i[..., 0] - i[..., 2] > 40) & (i[..., 0] - i[..., 1] > 20)


@pytest.mark.display
@pytest.mark.parametrize("motion, model", [("smplh", None), ("smplh", "SMPLH"), ("smplx", "SMPLH"),
                                           ("smplx", "SMPLX"), ("smpl", "SMPLX")])  # fmt: skip
def test_view_draws_the_body_and_says_what_differs(files, shots, motion, model):
    trial = load_trial(files[motion], model=None if model is None else files[model])
    v, img = shots(trial, f"{motion}-{model}.png")
    body = _body(img)
    assert body.sum() > 300, "the body is drawn"
    hud = " ".join(v.hud_lines())
    assert files[motion].name in hud
    for note in trial.notes:  # every note is in the HUD (as far as it fits)
        assert note[:60] in hud
    if model is None:
        assert scene.STANDIN_CAPTION in hud
        ys, xs = np.nonzero(body)
        assert np.ptp(ys) > 1.5 * np.ptp(xs), "the stand-in stands up"
    else:
        assert scene.STANDIN_CAPTION not in hud


def _cli(*args, module=("smplmocap",), timeout=240):
    return subprocess.run([sys.executable, "-m", *module, *map(str, args)], check=False,
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout)  # fmt: skip


@pytest.mark.display
def test_view_and_python_m_viewer_take_an_npz(files, xvfb, tmp_path):
    import imageio.v3 as iio

    png = tmp_path / "v.png"
    r = _cli(files["smplh"], "--frame", "2", "--size", "320x240", "--screenshot", png,
             module=("smplmocap.viewer",))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and "22 body joints" in r.stderr  # said on stderr too
    assert _body(iio.imread(png)[..., :3]).sum() > 100
    # `smplmocap view MOTION.npz -m MODEL` and `view MOTION.npz MODEL` are the same window
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    r = _cli("view", files["smplx"], "-m", files["SMPLX"], "--frame", "2", "--size", "320x240", "--screenshot", a)
    assert r.returncode == 0 and "WARNING" not in r.stderr, r.stderr  # the matching model: nothing to say
    r = _cli("view", files["smplx"], files["SMPLX"], "--frame", "2", "--size", "320x240", "--screenshot", b)
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(iio.imread(a), iio.imread(b))


# -------------------------------------------------------------------------------- render


@pytest.mark.display
@pytest.mark.parametrize("motion, model", [("smplh", None), ("smplx", "SMPLX"), ("smplh", "SMPLX")])
def test_render_png_frames_of_an_npz(files, tmp_path, motion, model):
    import imageio.v3 as iio
    from test_render import _warm_mask

    from smplmocap.view.gl.offscreen import OffscreenContext

    try:
        with OffscreenContext(16, 16):
            pass
    except smplmocap.errors.DisplayUnavailableError as exc:
        from conftest import missing_tool

        missing_tool(f"no EGL here: {exc}")
    out = tmp_path / "frames"
    extra = [] if model is None else ["-m", files[model]]
    r = _cli("render", files[motion], *extra, "-o", f"{out}/", "--size", "160x120", "--frames", "0:6:2",
             "--camera", "fixed", "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert ("22 body joints" in r.stderr) == (model != "SMPLX" or motion != "smplx")
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == 3
    imgs = [iio.imread(p)[..., :3] for p in pngs]
    assert all(_warm_mask(i).sum() > 50 for i in imgs)
    assert np.abs(imgs[0].astype(int) - imgs[2]).sum() > 0  # it moves


# -------------------------------------------------------------------------------- export


def _names_map(names, model_names):
    return [list(names).index(n) for n in model_names]


@pytest.mark.parametrize("motion, model", [("smpl", "SMPL"), ("smplh", "SMPLH"), ("smplx_noexpr", "SMPLX"),
                                           ("smplh", "SMPL"), ("smplh", None)])  # fmt: skip
def test_export_glb_and_bvh_of_an_npz(files, tmp_path, capsys, caplog, motion, model):
    """The skeleton animated in the .glb and the .bvh is smplx's posing of the file (Y-up); the
    .glb passes the Khronos validator; another family's model is a warning, not a traceback."""
    pygltflib = require_module("pygltflib", "pip install 'smplmocap[export]'")
    from test_export_gltf import validate

    from smplmocap.export import gltf_skinned_vertices, read_bvh
    from smplmocap.export.bvh import bvh_joint_positions

    extra = [] if model is None else ["-m", str(files[model])]
    glb, bvh = tmp_path / "x.glb", tmp_path / "x.bvh"
    assert main(["export", str(files[motion]), *extra, "-o", str(glb)]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "wrote" in err
    matching = model is not None and (model.lower() == motion.split("_")[0])
    assert ("22 body joints" in caplog.text) == (not matching)  # a logged warning (stderr in a shell)
    assert main(["export", str(files[motion]), *extra, "-o", str(bvh)]) == 0
    capsys.readouterr()
    model_obj = load_trial(files[motion], model=None if model is None else files[model]).model
    names = model_obj.joint_names
    ref_file = files["STANDIN"] if model is None else files[model]
    _, want_j = smplx_posed(ref_file, files[motion], body_only=not matching, betas=model is not None)
    g = pygltflib.GLTF2.load(str(glb))
    assert [g.nodes[j].name for j in g.skins[0].joints] == list(names)
    assert len(g.skins[0].joints) == model_obj.num_joints
    _, gj = gltf_skinned_vertices(glb)
    assert gj.shape == (FRAMES, len(names), 3)
    assert np.abs(gj - want_j).max() < 1e-4
    issues = validate(glb)
    assert issues["numErrors"] == 0, issues["messages"][:5]
    b = read_bvh(bvh)
    pos = bvh_joint_positions(b)[:, _names_map(b.names, names)]  # metres, Y-up
    assert b.num_frames == FRAMES and np.abs(pos - want_j).max() < 1e-4


def test_export_glb_writes_the_smplx_expression_as_morph_targets(files, tmp_path):
    pygltflib = require_module("pygltflib", "pip install 'smplmocap[export]'")
    from test_export_gltf import validate

    from smplmocap.export.gltf import _accessor_array

    glb = tmp_path / "face.glb"
    assert main(["export", str(files["smplx"]), "-m", str(files["SMPLX"]), "-o", str(glb)]) == 0
    g = pygltflib.GLTF2.load(str(glb))
    prim = g.meshes[0].primitives[0]
    model = SMPLModel.load(files["SMPLX"])
    assert len(prim.targets) == model.num_expression == 10
    blob = g.binary_blob()
    delta = _accessor_array(g, blob, prim.targets[3]["POSITION"])
    np.testing.assert_allclose(delta, model.expr_dirs[:, :, 3], atol=1e-7)
    weights = next(_accessor_array(g, blob, g.animations[0].samplers[c.sampler].output)
                   for c in g.animations[0].channels if c.target.path == "weights")  # fmt: skip
    np.testing.assert_allclose(weights.reshape(FRAMES, 10), np.load(files["smplx"])["expression"], atol=1e-6)
    assert validate(glb)["numErrors"] == 0
    # resampled (--out-fps) and selected (--frames) with the pose: 120 -> 60 Hz keeps frames 0, 2, 4
    half = tmp_path / "half.glb"
    assert main(["export", str(files["smplx"]), "-m", str(files["SMPLX"]), "-o", str(half), "--out-fps", "60",
                 "--frames", "1:"]) == 0  # fmt: skip
    g = pygltflib.GLTF2.load(str(half))
    weights = next(_accessor_array(g, g.binary_blob(), g.animations[0].samplers[c.sampler].output)
                   for c in g.animations[0].channels if c.target.path == "weights")  # fmt: skip
    np.testing.assert_allclose(weights.reshape(2, 10), np.load(files["smplx"])["expression"][[2, 4]], atol=1e-6)
    # and the mesh export poses the expression: its vertices are smplx's
    out = tmp_path / "v.npz"
    assert main(["export", str(files["smplx"]), "-m", str(files["SMPLX"]), "-o", str(out)]) == 0
    want_v, _ = smplx_posed(files["SMPLX"], files["smplx"])
    assert np.abs(np.load(out)["vertices"] - want_v).max() <= TOL


def test_python_api_load_then_export(files, tmp_path):
    """``smplmocap.load("motion.npz")`` is the stored motion; the exporters take it with any model."""
    from smplmocap.export import export_bvh, read_bvh

    motion = smplmocap.load(files["smplh"])
    assert motion.num_joints == 52 and motion.up == "z"
    p = export_bvh(motion, SMPLModel.load(files["SMPL"]), tmp_path / "a.bvh")
    assert read_bvh(p).num_frames == FRAMES and len(read_bvh(p).names) == 24
    fitted = smplmocap.retarget(motion, model=files["SMPLX"])
    assert fitted.num_joints == 55 and fitted.up == "y"


# ---------------------------------------------------------------------------------- info


def test_info_summarises_an_npz(files, capsys):
    assert main(["info", str(files["smplh"])]) == 0
    out = capsys.readouterr().out
    assert "SMPL+H, 52 joints" in out and f"frames        {FRAMES}" in out and "16 betas, gender female" in out
    assert main(["info", str(files["smplx"]), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["family"] == info["layout"] == "smplx" and info["expression"] == 10 and info["up"] == "z"
    assert info["fps"] == 120.0 and info["frames"] == FRAMES


def test_input_kind_is_decided_in_one_place(files, tmp_path):
    assert input_kind(files["smplh"]) == "npz"
    renamed = tmp_path / "motion.data"
    renamed.write_bytes(files["smplh"].read_bytes())
    assert input_kind(renamed) == "npz"  # a zip archive whatever its name
    assert input_kind(sample_asf()) == "asf"
    trial = load_trial(renamed, fps=60)
    assert trial.smpl.num_frames == FRAMES and trial.fps == 60.0  # --fps is the capture rate here too


# ------------------------------------------------------------------------------- hostile


def _hostile(tmp_path: Path, good: Path) -> dict[str, Path]:
    d = dict(np.load(good))
    f = d["poses"].shape[0]
    cases = {
        "poses_columns": {**d, "poses": np.zeros((f, 100))},
        "trans_frames": {**d, "trans": np.zeros((f + 1, 3))},
        "betas_2d": {**d, "betas": np.zeros((3, 10))},
        "nan_pose": {**d, "poses": np.full_like(d["poses"], np.nan)},
        "layout_disagrees": {**d, "surface_model_type": np.array("smplx")},
        "gender_number": {**d, "gender": np.array(3)},
        "zero_rate": {**d, "mocap_framerate": np.array(0.0)},
        "no_trans": {k: v for k, v in d.items() if k != "trans"},
    }
    out = {}
    for name, arrays in cases.items():
        out[name] = tmp_path / f"{name}.npz"
        np.savez(out[name], **arrays)
    out["pickled"] = tmp_path / "pickled.npz"
    np.savez(out["pickled"], **{**d, "poses": np.array([{"a": 1}], dtype=object)})
    out["garbage"] = tmp_path / "garbage.npz"
    out["garbage"].write_bytes(b"\x00\x01not a zip at all" * 10)
    out["smplx_part"] = tmp_path / "part.npz"
    np.savez(out["smplx_part"], root_orient=np.zeros((f, 3)), pose_body=np.zeros((f, 60)), trans=np.zeros((f, 3)))
    return out


def test_hostile_npz_is_one_line_exit_1_in_every_command(files, tmp_path, capsys):
    bad = _hostile(tmp_path, files["smplh"])
    for name, p in bad.items():
        for argv in (["info", str(p)], ["export", str(p), "-o", str(tmp_path / "o.glb")],
                     ["view", str(p)], ["render", str(p), "-o", str(tmp_path / "r") + "/"]):  # fmt: skip
            code = main(argv)
            err = capsys.readouterr().err
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert code == 1, (name, argv[0], err)
            assert len(lines) == 1 and "Traceback" not in err, (name, argv[0], err)
            assert p.name in lines[0] and "error" in lines[0], (name, lines[0])
    assert not (tmp_path / "o.glb").exists()
    # an AMC beside an .npz is refused too
    assert main(["export", str(files["smplh"]), str(sample_amc()), "-o", str(tmp_path / "o.glb")]) == 1
    assert "already" in capsys.readouterr().err
