"""`smplmocap export` end to end on a real trial, plus Python exports of in-memory motions."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import trial_paths
from test_export_support import real_motion

from smplmocap.cli import main
from smplmocap.export import (
    bvh_joint_positions,
    export_bvh,
    export_glb,
    gltf_skinned_vertices,
    read_bvh,
)


@pytest.fixture(scope="module")
def trial():
    asf, amc, _ = trial_paths("07_05")  # the bundled trial, 517 frames
    return str(asf), str(amc)


def test_cli_glb_bvh_and_refusal(tmp_path, trial, capsys):
    asf, amc = trial
    out = tmp_path / "run.glb"
    assert main(["export", asf, amc, "-o", str(out), "--frames", "0:60"]) == 0
    captured = capsys.readouterr()
    assert "60 frames" in captured.err and captured.out == ""  # status on stderr, no data
    verts, _ = gltf_skinned_vertices(out)
    assert verts.shape[0] == 60
    before = out.read_bytes()
    assert main(["export", asf, amc, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "already exists" in err and str(out) in err and "Traceback" not in err
    assert out.read_bytes() == before
    assert (
        main(
            [
                "export",
                asf,
                amc,
                "-o",
                str(out),
                "--overwrite",
                "--up",
                "z",
                "--interpolation",
                "step",
            ]
        )
        == 0
    )
    assert gltf_skinned_vertices(out)[0].shape[0] == 517

    m, cm = tmp_path / "m.bvh", tmp_path / "cm.bvh"
    assert main(["export", asf, amc, "-o", str(m), "--frames", "10:20"]) == 0
    assert main(["export", asf, amc, "-o", str(cm), "--frames", "10:20", "--bvh-units", "cm"]) == 0
    pm, pcm = bvh_joint_positions(read_bvh(m)), bvh_joint_positions(read_bvh(cm))
    assert pm.shape == (10, 24, 3)
    assert np.abs(pcm / 100 - pm).max() < 1e-5
    assert list(tmp_path.glob(".*")) == []  # no temporaries left


def test_cli_mesh_folder_and_npz_and_fps(tmp_path, trial, capsys):
    asf, amc = trial
    d = tmp_path / "objs"
    assert main(["export", asf, amc, "-o", str(d) + "/", "--frames", "0:30:10"]) == 0
    assert sorted(x.name for x in d.iterdir()) == [
        "frame_0000.obj",
        "frame_0010.obj",
        "frame_0020.obj",
    ]
    d2 = tmp_path / "plys"
    assert main(["export", asf, amc, "-o", str(d2), "--format", "ply", "--frames", "5:6"]) == 0
    assert [x.name for x in d2.iterdir()] == ["frame_0005.ply"]
    npz = tmp_path / "v.npz"
    assert main(["export", asf, amc, "-o", str(npz), "--out-fps", "30"]) == 0
    data = np.load(npz)
    assert float(data["fps"]) == 30.0
    # 517 frames at 120 Hz span 516/120 s = 4.3 s -> 130 frames at 30 Hz
    assert data["vertices"].shape[0] == 130
    assert data["vertices"].dtype == np.float32


@pytest.mark.parametrize(
    "extra, match",
    [
        (["-o", "x.gltf"], "cannot write .gltf"),
        (["-o", "x.obj", "--format", "obj"], "must be a folder"),
        (["-o", "x.glb", "--format", "bvh"], "ending in .bvh"),
        (["-o", "x.glb", "--frames", "1:2:3:4"], "START:STOP"),
        (["-o", "x.glb", "--frames", "900:1000"], "select no frame"),
    ],
)
def test_cli_bad_arguments(tmp_path, trial, capsys, extra, match, monkeypatch):
    asf, amc = trial
    monkeypatch.chdir(tmp_path)
    assert main(["export", asf, amc, *extra]) == 1
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_missing_inputs(tmp_path, capsys):
    assert (
        main(
            [
                "export",
                str(tmp_path / "nope.asf"),
                str(tmp_path / "nope.amc"),
                "-o",
                str(tmp_path / "a.glb"),
            ]
        )
        == 1
    )
    assert "nope.asf" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "only.asf"), "-o", str(tmp_path / "a.glb")]) == 1
    assert "need the motion file" in capsys.readouterr().err


def test_cli_reads_a_converted_npz(tmp_path, capsys):
    motion, _ = real_motion("07_05", 300)
    src = tmp_path / "walk.npz"
    motion.save(src)
    out = tmp_path / "walk.bvh"
    assert main(["export", str(src), "-o", str(out)]) == 0
    bvh = read_bvh(out)
    assert bvh.num_frames == 300


def test_z_up_motion_exports_like_its_y_up_original(tmp_path):
    """An AMASS-style Z-up SMPLMotion is turned back to Y-up before export: same file contents."""
    motion, model = real_motion("07_05", 300)
    z = motion.to_up("z", model=model)
    a = gltf_skinned_vertices(export_glb(motion, model, tmp_path / "y.glb", frames="0:50"))[0]
    b = gltf_skinned_vertices(export_glb(z, model, tmp_path / "z.glb", frames="0:50"))[0]
    assert np.abs(a - b).max() < 1e-4
    pa = bvh_joint_positions(read_bvh(export_bvh(motion, model, tmp_path / "y.bvh", frames="0:50")))
    pb = bvh_joint_positions(read_bvh(export_bvh(z, model, tmp_path / "z.bvh", frames="0:50")))
    assert np.abs(pa - pb).max() < 1e-4


def test_core_export_imports_no_optional_dependency():
    import subprocess
    import sys

    code = (
        "import sys, smplmocap.export\n"
        "bad = [m for m in ('pygltflib', 'tqdm', 'pygame', 'OpenGL', 'trimesh') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_missing_pygltflib_is_a_clear_error(tmp_path, monkeypatch):
    import sys

    from smplmocap.errors import MissingDependencyError

    motion, model = real_motion("07_05", 300)
    monkeypatch.setitem(sys.modules, "pygltflib", None)  # import now raises ImportError
    with pytest.raises(MissingDependencyError, match=r"smplmocap\[export\]"):
        export_glb(motion, model, tmp_path / "x.glb")
    assert list(tmp_path.iterdir()) == []
    # BVH and mesh sequences do not need it
    export_bvh(motion, model, tmp_path / "x.bvh", frames="0:3")
