"""Model pickles written by chumpy itself load without chumpy, and drive every command.

The fixtures in ``tests/data/official_pickles`` were made by ``make_pickles.py`` there: real
``chumpy.ch.Ch`` objects and real ``scipy.sparse`` matrices pickled with protocol 2, once by
Python 2.7 with the original chumpy 0.70, NumPy 1.16 and SciPy 1.2 (``py2_*``: the toolchain of
the official SMPL files) and once by Python 3 with chumpy-fork and current NumPy/SciPy
(``py3_*``). Beside each is ``NAME.expected.npz``: every array as chumpy and SciPy reported it
when the file was written (``Ch.r``, ``toarray()``). No test here needs chumpy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_module

from smplmocap.errors import ModelFormatError
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPL_PARENTS, SMPLModel

FIXTURES = ROOT / "tests" / "data" / "official_pickles"
#: fixture -> shape components it holds
SMPL_FILES = {
    f"{tool}_{layout}": betas
    for tool in ("py2", "py3")
    for layout, betas in (("smpl10", 10), ("smpl11", 300), ("smplify_neutral", 10), ("all_ch", 10))
}
SMPL_FILES["py2_posed_extras"] = 10  # saved from a chumpy session: betas/pose/trans, expressions
#: the layouts users hold most: SMPL 1.0 (10 betas) and SMPL 1.1 (300 betas)
MAIN_FILES = ("py2_smpl10", "py2_smpl11", "py3_smpl11")


def pkl(name: str) -> Path:
    return FIXTURES / f"{name}.pkl"


def npz_copy(name: str) -> Path:
    return FIXTURES / f"{name}.expected.npz"


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT))


# A process in which chumpy cannot be imported (neither the original nor the fork): it loads each
# fixture and saves what it read, as plain arrays, for the test to compare.
NO_CHUMPY_LOADER = r"""
import json, sys
for name in ("chumpy", "chumpy.ch", "chumpy_fork", "chumpy_fork.ch"):
    sys.modules[name] = None  # import -> ImportError
try:
    import chumpy  # noqa: F401
    raise SystemExit("chumpy importable")
except ImportError:
    pass
from pathlib import Path
import numpy as np
import scipy.sparse as sp
from smplmocap.body.model_files import read_model_dict
from smplmocap.smpl_model import SMPLModel

src, out = Path(sys.argv[1]), Path(sys.argv[2])
info = {}
for arg in sys.argv[3:]:
    name, betas = arg.split(":")
    d = read_model_dict(src / (name + ".pkl"))
    arrays = {}
    for k, v in d.items():
        if sp.issparse(v):
            arrays[k] = v.toarray()
        elif isinstance(v, (np.ndarray, str)):
            arrays[k] = np.asarray(v)
    m = SMPLModel.load(src / (name + ".pkl"), num_betas=int(betas), dtype=np.float64)
    for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "parents", "faces"):
        arrays["model_" + k] = getattr(m, k)
    np.savez(out / (name + ".loaded.npz"), **arrays)
    info[name] = {"keys": sorted(d), "num_betas": m.num_betas,
                  "training_info": repr(d.get("pose_training_info"))}
info["chumpy_loaded"] = sorted(k for k, v in sys.modules.items() if "chumpy" in k and v is not None)
print(json.dumps(info))
"""


def test_chumpy_pickles_load_without_chumpy_and_equal_chumpys_values(tmp_path):
    args = [f"{name}:{betas}" for name, betas in SMPL_FILES.items()]
    r = subprocess.run([sys.executable, "-c", NO_CHUMPY_LOADER, str(FIXTURES), str(tmp_path), *args],
                       capture_output=True, text=True, env=_env(), timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info.pop("chumpy_loaded") == []
    for name, betas in SMPL_FILES.items():
        with np.load(npz_copy(name)) as exp, np.load(tmp_path / f"{name}.loaded.npz") as got:
            assert set(exp.files) <= set(got.files), name
            for k in exp.files:  # every array exactly as chumpy / SciPy reported it
                if exp[k].dtype.kind in "SU":  # Python 2 byte strings come back as text
                    assert str(got[k]) == exp[k].astype(str).item(), (name, k)
                else:
                    np.testing.assert_array_equal(got[k], exp[k], err_msg=f"{name}: {k}")
            np.testing.assert_array_equal(got["model_v_template"], exp["v_template"])
            np.testing.assert_array_equal(got["model_shapedirs"], exp["shapedirs"])
            np.testing.assert_array_equal(got["model_posedirs"], exp["posedirs"])
            np.testing.assert_array_equal(got["model_J_regressor"], exp["J_regressor"])
            np.testing.assert_array_equal(got["model_weights"], exp["weights"])
            np.testing.assert_array_equal(got["model_faces"], exp["f"].astype(np.int32))
            np.testing.assert_array_equal(got["model_parents"], SMPL_PARENTS)
            assert int(exp["kintree_table"][0, 0]) == 4294967295  # the root parent as stored
        assert info[name]["num_betas"] == betas
    # the extra keys official files hold come through too (and are not needed by the body)
    for name in ("py2_smpl10", "py3_smpl11"):
        keys = set(info[name]["keys"])
        assert {"pose_training_info", "vert_sym_idxs", "weights_prior", "J_regressor_prior",
                "bs_style", "bs_type", "J"} <= keys  # fmt: skip
        assert "frozenset({1, 2})" in info[name]["training_info"]
        assert "'s1'" in info[name]["training_info"]


@pytest.mark.parametrize("name", sorted(SMPL_FILES))
def test_forward_from_pickle_equals_forward_from_its_npz_copy(name):
    betas = SMPL_FILES[name]
    a = SMPLModel.load(pkl(name), num_betas=betas, dtype=np.float64)
    b = SMPLModel.load(npz_copy(name), num_betas=betas, dtype=np.float64)
    rng = np.random.default_rng(1)
    pose = rng.normal(scale=0.6, size=(5, 72))
    beta = rng.normal(size=(5, betas))
    trans = rng.normal(size=(5, 3))
    oa, ob = a.forward(pose, beta, trans), b.forward(pose, beta, trans)
    np.testing.assert_array_equal(oa.vertices, ob.vertices)
    np.testing.assert_array_equal(oa.joints, ob.joints)
    assert np.abs(oa.vertices - a.v_template).max() > 0.1  # the pose moved the body


@pytest.mark.parametrize("name", MAIN_FILES)
def test_forward_matches_smplx(name):
    """smplx (PyTorch), given the values chumpy reported, poses the body as the pickle loads."""
    torch = require_module("torch", "pip install torch==2.13.0 (the CPU build)")
    smplx = require_module("smplx")
    betas = SMPL_FILES[name]
    ours = SMPLModel.load(pkl(name), num_betas=betas, dtype=np.float64)
    frames = 6
    rng = np.random.default_rng(3)
    pose = rng.normal(scale=0.6, size=(frames, 72))
    beta = rng.normal(size=(frames, betas))
    trans = rng.normal(size=(frames, 3))
    # smplx adds landmark joints at SMPL's own vertex ids; this 8-vertex body has none of those
    from smplx.utils import Struct
    from smplx.vertex_ids import vertex_ids

    ids = {k: 0 for k in vertex_ids["smplh"]}
    with np.load(npz_copy(name)) as z:
        data = Struct(**{k: z[k] for k in z.files})
    ref = smplx.SMPL(model_path=str(npz_copy(name)), data_struct=data, num_betas=betas,
                     batch_size=frames, vertex_ids=ids, dtype=torch.float64)  # fmt: skip
    with torch.no_grad():
        out = ref(betas=torch.from_numpy(beta), global_orient=torch.from_numpy(pose[:, :3]),
                  body_pose=torch.from_numpy(pose[:, 3:]), transl=torch.from_numpy(trans))  # fmt: skip
    mine = ours.forward(pose, beta, trans)
    np.testing.assert_allclose(mine.vertices, out.vertices.numpy(), atol=2e-5)
    np.testing.assert_allclose(mine.joints, out.joints.numpy()[:, :24], atol=2e-5)


# ---- the whole path: convert, render, export, view ------------------------------------------


@pytest.mark.parametrize("name", MAIN_FILES)
def test_convert_with_a_chumpy_pickle(tmp_path, capsys, name):
    from smplmocap import load_npz
    from smplmocap.cli import main

    outs = {}
    for tag, model in (("pkl", pkl(name)), ("npz", npz_copy(name))):
        out = tmp_path / f"{tag}.npz"
        rc = main(["convert", str(sample_asf()), str(sample_amc()), "-m", str(model), "-o", str(out)])
        assert rc == 0, capsys.readouterr().err
        outs[tag] = load_npz(out)
    a, b = outs["pkl"], outs["npz"]
    assert a.num_frames == 517 and a.pose.shape == (517, 24, 3) and a.betas.shape == (10,)
    assert np.all(np.isfinite(a.pose)) and np.all(np.isfinite(a.trans))
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-6)
    np.testing.assert_allclose(a.trans, b.trans, atol=1e-6)
    np.testing.assert_allclose(a.betas, b.betas, atol=1e-6)
    assert np.abs(a.betas).max() > 0  # the shape was fitted in this model's shape space


def _cli(*args: str, timeout: float = 300, env: dict[str, str] | None = None):
    return subprocess.run([sys.executable, "-m", "smplmocap", *args], capture_output=True, text=True,
                          env=env or _env(), cwd=ROOT, timeout=timeout, check=False)  # fmt: skip


@pytest.mark.parametrize("name", ["py2_smpl10", "py2_smpl11"])
def test_export_with_a_chumpy_pickle(tmp_path, name):
    pygltflib = require_module("pygltflib", "pip install 'smplmocap[export]'")
    glb = tmp_path / "walk.glb"
    r = _cli("export", str(sample_asf()), str(sample_amc()), "-m", str(pkl(name)), "-o", str(glb))
    assert r.returncode == 0, r.stderr
    g = pygltflib.GLTF2().load(str(glb))
    assert len(g.skins) == 1 and len(g.skins[0].joints) == 24
    assert g.accessors[g.meshes[0].primitives[0].attributes.POSITION].count == 8
    bvh = tmp_path / "walk.bvh"
    r = _cli("export", str(sample_asf()), str(sample_amc()), "-m", str(pkl(name)), "-o", str(bvh))
    assert r.returncode == 0, r.stderr
    from smplmocap.export import read_bvh

    assert read_bvh(bvh).num_frames == 517


@pytest.mark.parametrize("name", ["py2_smpl10", "py2_smpl11"])
def test_render_with_a_chumpy_pickle(tmp_path, name):
    out = tmp_path / "frames"
    r = _cli("render", str(sample_asf()), str(sample_amc()), "-m", str(pkl(name)), "-o", f"{out}/",
             "--frames", "0:360:120", "--size", "160x120", "--no-progress")  # fmt: skip
    if r.returncode != 0 and "EGL" in r.stderr:
        from conftest import missing_tool

        missing_tool(f"no EGL here: {r.stderr.strip()[-300:]}")
    assert r.returncode == 0, r.stderr
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 3
    import imageio.v3 as iio

    img = iio.imread(pngs[1])
    assert img.shape[:2] == (120, 160) and img.std() > 5  # something drawn, not a blank frame


@pytest.mark.display
@pytest.mark.parametrize("name", ["py2_smpl10", "py3_smpl11"])
def test_viewer_window_with_a_chumpy_pickle(tmp_path, xvfb, name):
    shot = tmp_path / "shot.png"
    env = dict(_env(), DISPLAY=xvfb, SDL_VIDEODRIVER="x11", SDL_AUDIODRIVER="dummy")
    r = subprocess.run([sys.executable, "-m", "smplmocap.viewer", str(sample_asf()), str(sample_amc()),
                        str(pkl(name)), "--frame", "120", "--size", "320x240", "--screenshot", str(shot)],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr
    import imageio.v3 as iio

    img = iio.imread(shot)
    assert img.shape[:2] == (240, 320) and img.std() > 5


# ---- refusals stay precise -------------------------------------------------------------------


def test_a_chumpy_expression_where_values_belong_is_named():
    with pytest.raises(ModelFormatError, match=r"'v_template' is a chumpy expression \(chumpy\.ch_ops"
                       r"\.multiply\)") as info:  # fmt: skip
        SMPLModel.load(pkl("py2_expression_template"))
    assert str(pkl("py2_expression_template")) in str(info.value)


@pytest.mark.parametrize("name, what", [("py2_mano_smplh", "an SMPL-H model"),
                                        ("py2_mano_right", "a MANO hand model")])  # fmt: skip
def test_chumpy_smplh_and_mano_files_get_their_own_message(name, what):
    with pytest.raises(ModelFormatError, match=f"this is {what}") as info:
        SMPLModel.load(pkl(name), families=("smpl",))
    assert str(pkl(name)) in str(info.value)


@pytest.mark.parametrize("name", ["py2_smpl10", "py3_smpl10"])
def test_truncated_or_corrupt_chumpy_pickles_give_one_line_errors(tmp_path, name):
    data = pkl(name).read_bytes()
    rng = np.random.default_rng(0)
    cases = {f"cut{n}": data[:n] for n in (2, 100, len(data) // 3, len(data) - 1)}
    for i in range(20):  # flipped bytes in the opcode stream
        b = bytearray(data)
        for at in rng.integers(2, len(b), size=4):
            b[at] ^= 0xFF
        cases[f"flip{i}"] = bytes(b)
    for tag, blob in cases.items():
        p = tmp_path / f"{tag}.pkl"
        p.write_bytes(blob)
        try:
            SMPLModel.load(p)
        except ModelFormatError as exc:
            msg = str(exc)
            assert "\n" not in msg and str(p) in msg, (tag, msg)
        # a flip inside array data can leave a valid file: that must load as a model
