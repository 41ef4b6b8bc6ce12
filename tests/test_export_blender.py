"""Blender (headless) imports our .glb and .bvh with its own importers: 24 bones, an action over
every frame, and the left knee where our SMPL forward pass puts it (to 1 mm).

Runs whenever ``blender`` is on PATH (Debian package ``blender`` ships both importers); skips with
the reason otherwise. One Blender process handles both files; a few dozen frames keep it ~2 s.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_export_support import real_motion

from smplmocap.export import export_bvh, export_glb

SCRIPT = Path(__file__).with_name("blender_export_check.py")
FRAMES = 40  # exported frames; sampled at a few of them
SAMPLE = [0, 17, 39]


def _yup_to_blender(p: np.ndarray) -> np.ndarray:
    """Both importers (default axes) turn +Y up into Blender's +Z up: (x, y, z) -> (x, -z, y)."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def _numpy_shim(tmp: Path) -> dict[str, str]:
    """Blender's glTF importer needs numpy in Blender's Python. Debian's blender recommends
    python3-numpy; if it is absent, expose this interpreter's numpy (same Python minor only)."""
    import numpy

    shim = tmp / "blender_site"
    shim.mkdir(exist_ok=True)
    site = Path(numpy.__file__).resolve().parents[1]
    for name in ("numpy", "numpy.libs"):
        if (site / name).exists() and not (shim / name).exists():
            (shim / name).symlink_to(site / name)
    return {"PYTHONPATH": str(shim)}


def run_blender(args: dict, tmp: Path) -> dict:
    import os

    cmd = [
        "blender",
        "-b",
        "--factory-startup",
        "--python-exit-code",
        "1",
        "--python",
        str(SCRIPT),
        "--",
        json.dumps(args),
    ]
    r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    if r.returncode != 0 and "No module named 'numpy'" in r.stdout + r.stderr:
        env = dict(os.environ, **_numpy_shim(tmp))
        r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, (r.stdout[-3000:], r.stderr[-3000:])
    return json.loads(Path(args["out"]).read_text())


@pytest.mark.skipif(
    shutil.which("blender") is None, reason="blender not on PATH (apt-get install blender)"
)
def test_blender_imports_glb_and_bvh(tmp_path):
    motion, model = real_motion("07_05", 300)
    from dataclasses import replace

    motion = replace(motion, pose=motion.pose[:FRAMES], trans=motion.trans[:FRAMES])
    glb = export_glb(motion, model, tmp_path / "07_05.glb")
    bvh = export_bvh(motion, model, tmp_path / "07_05.bvh", units="m")
    t0 = time.perf_counter()
    res = run_blender(
        {"glb": str(glb), "bvh": str(bvh), "fps": 120, "frames": SAMPLE, "bones": ["left_knee", "pelvis"],
         "out": str(tmp_path / "blender.json")},
        tmp_path,
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    print(f"\nBlender {res['blender']}: imported .glb and .bvh in {elapsed:.1f} s", file=sys.stderr)
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    ours = np.asarray(
        model.forward(motion.pose, motion.betas, motion.trans).joints, np.float64
    )  # (F, 24, 3)
    knee = SMPL_JOINT_NAMES.index("left_knee")
    for kind in ("glb", "bvh"):
        r = res[kind]
        assert len(r["bones"]) == 24 and set(r["bones"]) == set(SMPL_JOINT_NAMES), kind
        act = r["action"]
        assert act["num_keys"] == FRAMES, (kind, act)
        assert act["last"] - act["first"] == FRAMES - 1, (kind, act)
        worst = 0.0
        for k in SAMPLE:
            got = np.array(r["heads"][str(k)]["left_knee"])
            want = _yup_to_blender(ours[k, knee])
            worst = max(worst, float(np.abs(got - want).max()))
            assert np.abs(got - want).max() < 1e-3, (kind, k, got, want)
        print(
            f"  {kind}: 24 bones, {act['num_keys']} keys, left knee max error {worst * 1000:.3f} mm",
            file=sys.stderr,
        )
    assert res["bvh"]["scene_fps"] == pytest.approx(120, rel=1e-5)
    assert res["glb"]["meshes"] == 1


@pytest.mark.skipif(
    shutil.which("blender") is None, reason="blender not on PATH (apt-get install blender)"
)
def test_blender_plays_pose_corrective_morph_targets(tmp_path):
    """With pose_correctives=True the mesh Blender evaluates (skin + animated shape keys) is the
    full SMPL body of the reference formulas, which plain skinning misses by centimetres here.

    Blender 3.4's importer clamps shape-key weights to the range seen at the first keyframe (an
    importer bug); the script widens the ranges after import, as a Blender user has to."""
    from scipy.spatial import cKDTree
    from test_export_support import TinyModel, tiny_motion

    model = TinyModel(pose_correctives=True)
    motion = tiny_motion(8)
    glb = export_glb(motion, model, tmp_path / "pc.glb", pose_correctives=True)
    frames = [0, 5]
    res = run_blender(
        {"glb": str(glb), "fps": 120, "frames": frames, "bones": ["left_knee"], "mesh_frames": frames,
         "widen_shape_keys": True, "out": str(tmp_path / "pc.json")},
        tmp_path,
    )["glb"]  # fmt: skip
    assert res["shape_keys"] == 207 + 1  # the basis plus one key per pose feature
    full = _yup_to_blender(model.forward(motion.pose, motion.betas, motion.trans).vertices)
    model.posedirs[:] = 0
    skin_only = _yup_to_blender(model.forward(motion.pose, motion.betas, motion.trans).vertices)
    used = np.unique(model.faces)  # the importer drops vertices no face uses (the joint markers)
    full, skin_only = full[:, used], skin_only[:, used]
    for k in frames:
        got = np.array(res["vertices"][str(k)])
        assert got.shape == full[k].shape
        # the importer may reorder vertices: compare as point sets (nearest neighbour both ways)
        d_full = max(cKDTree(got).query(full[k])[0].max(), cKDTree(full[k]).query(got)[0].max())
        d_skin = cKDTree(got).query(skin_only[k])[0].max()
        assert d_full < 1e-3, (k, d_full)
        assert d_skin > 5e-3, (k, d_skin)  # the correctives are really there


@pytest.mark.skipif(
    shutil.which("blender") is None, reason="blender not on PATH (apt-get install blender)"
)
def test_blender_imports_z_up_glb_and_centimetre_bvh(tmp_path):
    """--up z adds a rotated scene root above the skeleton; --bvh-units cm scales the offsets."""
    motion, model = real_motion("07_05", 300)
    frames = "100:130"
    glb = export_glb(motion, model, tmp_path / "z.glb", up="z", frames=frames)
    bvh = export_bvh(motion, model, tmp_path / "cm.bvh", units="cm", frames=frames)
    res = run_blender(
        {"glb": str(glb), "bvh": str(bvh), "bvh_scale": 0.01, "fps": 120, "frames": [0, 29],
         "bones": ["left_knee"], "out": str(tmp_path / "zcm.json")},
        tmp_path,
    )  # fmt: skip
    ours = np.asarray(
        model.forward(motion.pose[100:130], motion.betas, motion.trans[100:130]).joints, np.float64
    )
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    knee = SMPL_JOINT_NAMES.index("left_knee")
    for k in (0, 29):
        p = ours[k, knee]
        # file frame (x, -z, y) [Z-up root node], then the importer's Y-up -> Z-up: (x, -y, -z)
        got = np.array(res["glb"]["heads"][str(k)]["left_knee"])
        assert np.abs(got - [p[0], -p[1], -p[2]]).max() < 1e-3, (k, got, p)
        got = np.array(res["bvh"]["heads"][str(k)]["left_knee"])
        assert np.abs(got - _yup_to_blender(p)).max() < 1e-3, (k, got, p)
    assert len(res["glb"]["bones"]) == 24 and res["glb"]["action"]["num_keys"] == 30
    assert len(res["bvh"]["bones"]) == 24 and res["bvh"]["action"]["num_keys"] == 30
