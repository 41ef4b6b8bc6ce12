"""glTF (.glb) export: structure read back with pygltflib, skinning against reference LBS, the
Khronos validator, and the measured difference from full SMPL (pose blend shapes) on a real trial."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import missing_tool, require_module
from test_export_support import REF_NAMES, REF_PARENTS, TinyModel, real_motion, tiny_motion

from smplmocap.errors import OutputExistsError, SmplmocapError
from smplmocap.export import ExportError, export_glb, gltf_skinned_vertices
from smplmocap.export.gltf import top_weights, vertex_normals

pygltflib = require_module("pygltflib", "pip install 'smplmocap[export]'")
ROOT = Path(__file__).resolve().parents[1]

_VALIDATE_JS = r"""
const fs = require('fs');
const validator = require(process.argv[1]);
validator.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])), {maxIssues: 100})
  .then((r) => { console.log(JSON.stringify(r.issues)); })
  .catch((e) => { console.error(String(e)); process.exit(3); });
"""


def validator_module() -> Path | None:
    """The gltf-validator package dir: $SMPLMOCAP_GLTF_VALIDATOR_DIR/node_modules/gltf-validator
    (what .ci/run installs), else the repo's .ci/node; None if neither exists."""
    candidates = []
    if os.environ.get("SMPLMOCAP_GLTF_VALIDATOR_DIR"):
        candidates.append(Path(os.environ["SMPLMOCAP_GLTF_VALIDATOR_DIR"]))
    candidates.append(ROOT / ".ci" / "node")
    for c in candidates:
        mod = c / "node_modules" / "gltf-validator"
        if (mod / "package.json").is_file():
            return mod
    return None


def validate(path: Path) -> dict:
    mod = validator_module()
    if mod is None or shutil.which("node") is None:
        missing_tool(
            "Khronos glTF validator not found: run `npm install --prefix .ci/node gltf-validator` and set "
            "SMPLMOCAP_GLTF_VALIDATOR_DIR=<repo>/.ci/node (needs node on PATH)"
        )
    r = subprocess.run(
        ["node", "-e", _VALIDATE_JS, str(mod), str(path)],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _accessor(g, blob, i):
    from smplmocap.export.gltf import _accessor_array

    return _accessor_array(g, blob, i)


# ---- pure pieces -------------------------------------------------------------------------------


def test_top_weights_matches_per_vertex_sort():
    rng = np.random.default_rng(3)
    w = np.zeros((200, 24))
    for i in range(200):  # 1..7 influences per vertex
        ids = rng.choice(24, rng.integers(1, 8), replace=False)
        w[i, ids] = rng.uniform(0.01, 1, ids.size)
    w /= w.sum(1, keepdims=True)
    joints, weights = top_weights(w)
    assert joints.dtype == np.uint8 and weights.dtype == np.float32
    for i in range(200):  # slow obvious reference: sort each row, keep 4, renormalise
        ids = sorted(range(24), key=lambda j: -w[i, j])[:4]
        ids = [j for j in ids if w[i, j] > 0]
        ref = {j: w[i, j] / sum(w[i, k] for k in ids) for j in ids}
        got = {int(j): float(x) for j, x in zip(joints[i], weights[i]) if x > 0}
        assert got.keys() == ref.keys()
        for j, value in ref.items():
            assert got[j] == pytest.approx(value, abs=1e-6)
        assert all(int(j) == 0 for j, x in zip(joints[i], weights[i]) if x == 0)
    assert np.all(np.abs(weights.sum(1, dtype=np.float64) - 1) < 2e-7)


def test_top_weights_vertex_without_weight_goes_to_root():
    joints, weights = top_weights(np.zeros((2, 24)))
    assert joints.tolist() == [[0, 0, 0, 0]] * 2
    assert weights[:, 0].tolist() == [1.0, 1.0]


def test_vertex_normals_of_a_cube_point_outwards():
    m = TinyModel()
    v = m.v_template[:8]
    n = vertex_normals(v, m.faces[:12])
    outward = (v - v.mean(0)) / np.linalg.norm(v - v.mean(0), axis=1, keepdims=True)
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
    assert np.all(np.sum(n * outward, axis=1) > 0.8)


def test_vertex_normals_flat_square_and_unused_vertex():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5]], float)
    n = vertex_normals(v, np.array([[0, 1, 2], [0, 2, 3]]))  # counter-clockwise seen from +Z
    assert np.allclose(n[:4], [0, 0, 1])
    assert np.allclose(n[4], [0, 1, 0])  # unused vertex: a valid unit normal, +Y


# ---- tiny synthetic model: exact checks ---------------------------------------------------------


@pytest.fixture(scope="module")
def tiny():
    return TinyModel(), tiny_motion(12)


def test_glb_skinning_reproduces_reference_lbs(tmp_path, tiny):
    """Without pose correctives glTF skinning (re-read from the file) is SMPL's LBS exactly."""
    model, motion = tiny
    p = export_glb(motion, model, tmp_path / "t.glb")
    verts, joints = gltf_skinned_vertices(p)
    ref = model.forward(motion.pose, motion.betas, motion.trans)
    assert verts.shape == ref.vertices.shape
    assert np.abs(verts - ref.vertices).max() < 2e-6
    assert np.abs(joints - ref.joints).max() < 2e-6


def test_glb_structure_read_back(tmp_path, tiny):
    model, motion = tiny
    p = export_glb(motion, model, tmp_path / "t.glb")
    g = pygltflib.GLTF2.load(str(p))
    blob = g.binary_blob()
    assert g.asset.version == "2.0"
    (skin,) = g.skins
    assert len(skin.joints) == 24
    assert [g.nodes[j].name for j in skin.joints] == list(REF_NAMES)
    for j in range(1, 24):  # hierarchy is SMPL's tree
        assert skin.joints[j] in g.nodes[skin.joints[REF_PARENTS[j]]].children
    rest = model.rest_joints(motion.betas)
    ibm = _accessor(g, blob, skin.inverseBindMatrices).reshape(24, 4, 4).transpose(0, 2, 1)
    assert np.allclose(ibm[:, :3, :3], np.eye(3)) and np.allclose(ibm[:, :3, 3], -rest, atol=1e-6)
    (anim,) = g.animations
    assert len(anim.channels) == 25
    times = _accessor(g, blob, anim.samplers[0].input)
    assert times.shape == (12,)
    assert times[-1] == pytest.approx(11 / 120)
    prim = g.meshes[0].primitives[0]
    w = _accessor(g, blob, prim.attributes.WEIGHTS_0).astype(np.float64)
    assert np.all(np.abs(w.sum(1) - 1) < 1e-6)
    pos = _accessor(g, blob, prim.attributes.POSITION)
    assert np.allclose(pos, model._shaped(motion.betas), atol=1e-6)  # shape blend shapes baked
    for ch in anim.channels:
        out = _accessor(g, blob, anim.samplers[ch.sampler].output)
        if ch.target.path == "rotation":
            assert np.allclose(np.linalg.norm(out, axis=1), 1, atol=1e-6)


def test_glb_up_z_rotates_the_scene(tmp_path, tiny):
    model, motion = tiny
    p = export_glb(motion, model, tmp_path / "z.glb", up="z")
    verts, _ = gltf_skinned_vertices(p)
    ref = model.forward(motion.pose, motion.betas, motion.trans).vertices
    # Y-up -> Z-up: (x, y, z) -> (x, -z, y)
    assert np.abs(verts - np.stack([ref[..., 0], -ref[..., 2], ref[..., 1]], -1)).max() < 2e-6


def test_glb_frame_selection_keeps_capture_times(tmp_path, tiny):
    model, motion = tiny
    p = export_glb(motion, model, tmp_path / "s.glb", frames="2:11:4", interpolation="STEP")
    g = pygltflib.GLTF2.load(str(p))
    times = _accessor(g, g.binary_blob(), g.animations[0].samplers[0].input)
    assert np.allclose(times, [0, 4 / 120, 8 / 120])
    assert {s.interpolation for s in g.animations[0].samplers} == {"STEP"}
    verts, _ = gltf_skinned_vertices(p)
    ref = model.forward(motion.pose[[2, 6, 10]], motion.betas, motion.trans[[2, 6, 10]]).vertices
    assert np.abs(verts - ref).max() < 2e-6


def test_glb_tiny_passes_validator(tmp_path, tiny):
    model, motion = tiny
    issues = validate(export_glb(motion, model, tmp_path / "t.glb", up="z"))
    assert issues["numErrors"] == 0, issues["messages"]
    assert issues["numWarnings"] == 0, issues["messages"]


def test_glb_pose_correctives_are_the_only_difference(tmp_path):
    """With pose blend shapes the file differs from SMPL by exactly the correctives' skinned effect."""
    model = TinyModel(pose_correctives=True)
    motion = tiny_motion(6)
    verts, _ = gltf_skinned_vertices(export_glb(motion, model, tmp_path / "c.glb"))
    full = model.forward(motion.pose, motion.betas, motion.trans).vertices
    model.posedirs[:] = 0
    no_correctives = model.forward(motion.pose, motion.betas, motion.trans).vertices
    assert np.abs(verts - no_correctives).max() < 2e-6
    assert np.abs(verts - full).max() > 1e-4


def test_glb_pose_corrective_morph_targets_reproduce_full_smpl(tmp_path):
    model = TinyModel(pose_correctives=True)
    motion = tiny_motion(9)
    p = export_glb(motion, model, tmp_path / "pc.glb", pose_correctives=True, frames="1:9:2")
    g = pygltflib.GLTF2.load(str(p))
    prim = g.meshes[0].primitives[0]
    assert len(prim.targets) == 207 and g.meshes[0].weights == [0.0] * 207
    verts, _ = gltf_skinned_vertices(p)
    full = model.forward(motion.pose[1:9:2], motion.betas, motion.trans[1:9:2]).vertices
    assert np.abs(verts - full).max() < 2e-6


def test_glb_pose_corrective_morph_targets_pass_validator(tmp_path):
    p = export_glb(
        tiny_motion(5), TinyModel(pose_correctives=True), tmp_path / "pc.glb", pose_correctives=True
    )
    issues = validate(p)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


def test_glb_pose_correctives_skipped_for_a_model_without_them(tmp_path, tiny):
    model, motion = tiny  # posedirs all zero
    p = export_glb(motion, model, tmp_path / "n.glb", pose_correctives=True)
    g = pygltflib.GLTF2.load(str(p))
    assert not g.meshes[0].primitives[0].targets
    assert {c.target.path for c in g.animations[0].channels} == {"rotation", "translation"}


# ---- errors and file handling -------------------------------------------------------------------


def test_glb_refuses_overwrite_and_is_atomic(tmp_path, tiny, monkeypatch):
    model, motion = tiny
    p = tmp_path / "t.glb"
    p.write_bytes(b"keep")
    with pytest.raises(OutputExistsError, match="already exists"):
        export_glb(motion, model, p)
    assert p.read_bytes() == b"keep"
    export_glb(motion, model, p, overwrite=True)
    assert p.read_bytes()[:4] == b"glTF"

    def boom(self, path):
        Path(path).write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(pygltflib.GLTF2, "save_binary", boom)
    q = tmp_path / "new.glb"
    with pytest.raises(OSError, match="disk full"):
        export_glb(motion, model, q)
    assert not q.exists()
    assert [x.name for x in tmp_path.iterdir()] == ["t.glb"]  # no temporary left behind


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"path": "x.gltf"}, "must end in .glb"),
        ({"up": "x"}, "up axis"),
        ({"frames": "5:5"}, "select no frame"),
        ({"frames": "a:b"}, "integers"),
        ({"interpolation": "CUBIC"}, "LINEAR or STEP"),
    ],
)
def test_glb_bad_arguments(tmp_path, tiny, kwargs, match):
    model, motion = tiny
    kwargs.setdefault("path", "x.glb")
    kwargs["path"] = tmp_path / kwargs["path"]
    with pytest.raises(ExportError, match=match):
        export_glb(motion, model, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_glb_bad_motion(tmp_path, tiny):
    model, motion = tiny
    from dataclasses import replace

    bad = replace(motion, pose=motion.pose[:, :20])
    with pytest.raises(SmplmocapError, match=r"expected \(F, 24, 3\)"):
        export_glb(bad, model, tmp_path / "b.glb")
    nan = replace(motion, trans=np.full_like(motion.trans, np.nan))
    with pytest.raises(ExportError, match="NaN"):
        export_glb(nan, model, tmp_path / "b.glb")


# ---- real trial -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real():
    return real_motion("07_05", 300)


@pytest.fixture(scope="module")
def real_glb(tmp_path_factory, real):
    motion, model = real
    return export_glb(motion, model, tmp_path_factory.mktemp("glb") / "07_05.glb")


def test_real_glb_passes_khronos_validator(real_glb):
    issues = validate(real_glb)
    assert issues["numErrors"] == 0, issues["messages"]
    print(f"\nvalidator on 07_05.glb: {issues['numErrors']} errors, {issues['numWarnings']} warnings, "
          f"{issues['numInfos']} infos, {issues['numHints']} hints")  # fmt: skip


def test_real_glb_read_back(real_glb, real):
    motion, model = real
    g = pygltflib.GLTF2.load(str(real_glb))
    blob = g.binary_blob()
    assert len(g.skins[0].joints) == 24
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    assert [g.nodes[j].name for j in g.skins[0].joints] == list(SMPL_JOINT_NAMES)
    times = _accessor(g, blob, g.animations[0].samplers[0].input)
    assert times.shape == (motion.num_frames,) == (300,)
    assert times[-1] == pytest.approx((motion.num_frames - 1) / motion.fps, rel=1e-6)
    prim = g.meshes[0].primitives[0]
    w = _accessor(g, blob, prim.attributes.WEIGHTS_0).astype(np.float64)
    assert w.shape == (model.v_template.shape[0], 4)
    assert np.all(np.abs(w.sum(1) - 1) < 1e-6)
    assert np.all(w >= 0)


def test_real_glb_vertex_difference_from_full_smpl(real_glb, real):
    """What glTF loses (pose blend shapes, weights past the 4th), measured on the real trial."""
    motion, model = real
    keys = np.arange(0, motion.num_frames, 10)
    verts, joints = gltf_skinned_vertices(real_glb, keys)
    out = model.forward(motion.pose[keys], motion.betas, motion.trans[keys])
    d = np.linalg.norm(verts - np.asarray(out.vertices, np.float64), axis=-1)  # (K, N)
    print(f"\nglTF skinning vs SMPLModel.forward on 07_05 ({keys.size} frames): "
          f"mean {d.mean() * 1000:.2f} mm, p99 {np.percentile(d, 99) * 1000:.2f} mm, max {d.max() * 1000:.2f} mm")  # fmt: skip
    # the skeleton itself is exact: only the surface differs
    assert np.abs(joints - np.asarray(out.joints, np.float64)).max() < 1e-5
    assert d.mean() < 0.01 and d.max() < 0.08
