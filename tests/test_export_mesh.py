"""Mesh sequences: OBJ/PLY per frame re-read with trimesh, the .npz layout, names, atomicity."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require_module
from test_export_support import TinyModel, real_motion, tiny_motion

from smplmocap.errors import OutputExistsError
from smplmocap.export import ExportError, export_mesh_sequence, obj_bytes, ply_bytes

trimesh = require_module("trimesh")


@pytest.fixture(scope="module")
def tiny():
    return TinyModel(pose_correctives=True), tiny_motion(12)


def _load(path):
    return trimesh.load(str(path), process=False, maintain_order=True)


def test_obj_and_ply_bytes_of_one_triangle():
    v = np.array([[0, 0, 0], [1.5, 0, 0], [0, -2.25, 1e-7]])
    f = np.array([[0, 1, 2]])
    assert obj_bytes(v, f).decode() == (
        "v 0.000000 0.000000 0.000000\nv 1.500000 0.000000 0.000000\n"
        "v 0.000000 -2.250000 0.000000\nf 1 2 3\n"
    )
    ply = ply_bytes(v, f)
    head, _, data = ply.partition(b"end_header\n")
    assert b"format binary_little_endian 1.0" in head and b"element vertex 3" in head
    assert np.array_equal(np.frombuffer(data[:36], "<f4").reshape(3, 3), v.astype(np.float32))
    assert data[36] == 3 and np.frombuffer(data[37:49], "<i4").tolist() == [0, 1, 2]


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_files_reread_give_our_vertices(tmp_path, tiny, fmt):
    model, motion = tiny
    out = export_mesh_sequence(motion, model, tmp_path / "seq", format=fmt, frames="1:12:5")
    names = sorted(x.name for x in out.iterdir())
    assert names == [f"frame_{k:04d}.{fmt}" for k in (1, 6, 11)]
    ref = model.forward(motion.pose, motion.betas, motion.trans).vertices  # full SMPL formulas
    for k in (1, 6, 11):
        mesh = _load(out / f"frame_{k:04d}.{fmt}")
        assert mesh.vertices.shape == ref[k].shape
        assert np.abs(mesh.vertices - ref[k]).max() < 1e-5
        assert np.array_equal(mesh.faces, model.faces)


def test_npz_layout_and_up_z(tmp_path, tiny):
    model, motion = tiny
    p = export_mesh_sequence(motion, model, tmp_path / "v.npz", format="npz", up="z")
    d = np.load(p)
    ref = model.forward(motion.pose, motion.betas, motion.trans)
    assert d["vertices"].dtype == np.float32 and d["vertices"].shape == ref.vertices.shape
    rot = np.stack([ref.vertices[..., 0], -ref.vertices[..., 2], ref.vertices[..., 1]], -1)
    assert np.abs(d["vertices"] - rot).max() < 1e-5
    assert np.array_equal(d["faces"], model.faces) and d["faces"].dtype == np.int32
    assert d["frame_indices"].tolist() == list(range(12)) and float(d["fps"]) == 120.0
    assert d["joints"].shape == (12, 24, 3)
    # a folder as the target gets vertices.npz
    q = export_mesh_sequence(motion, model, tmp_path / "dir", format="npz", frames="::4")
    assert q == tmp_path / "dir" / "vertices.npz" and np.load(q)["vertices"].shape[0] == 3


def test_padding_widens_for_long_motions(tmp_path):
    model = TinyModel()
    motion = tiny_motion(3)
    from dataclasses import replace

    long = replace(
        motion,
        pose=np.repeat(motion.pose, 4000, 0)[:12001],
        trans=np.repeat(motion.trans, 4000, 0)[:12001],
    )
    out = export_mesh_sequence(long, model, tmp_path / "p", format="ply", frames="9998:12001:1000")
    assert sorted(x.name for x in out.iterdir()) == [
        "frame_09998.ply",
        "frame_10998.ply",
        "frame_11998.ply",
    ]


def test_existing_folder_refused_then_overwritten(tmp_path, tiny):
    model, motion = tiny
    out = tmp_path / "seq"
    out.mkdir()
    (out / "frame_0003.obj").write_text("keep")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="frame_0003.obj"):
        export_mesh_sequence(motion, model, out, frames="0:6")
    assert sorted(x.name for x in out.iterdir()) == [
        "frame_0003.obj",
        "notes.txt",
    ]  # nothing written
    export_mesh_sequence(motion, model, out, frames="0:6", overwrite=True)
    assert len(list(out.glob("frame_*.obj"))) == 6 and (out / "notes.txt").read_text() == "mine"
    assert _load(out / "frame_0003.obj").vertices.shape[0] == model.v_template.shape[0]


def test_failure_midway_leaves_nothing(tmp_path, tiny, monkeypatch):
    model, motion = tiny
    import smplmocap.export.mesh as em

    calls = {"n": 0}
    real = em.obj_bytes

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise OSError("disk full")
        return real(*a, **k)

    monkeypatch.setattr(em, "obj_bytes", flaky)
    with pytest.raises(OSError, match="disk full"):
        export_mesh_sequence(motion, model, tmp_path / "new", frames="0:8")
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a hidden temporary
    existing = tmp_path / "old"
    existing.mkdir()
    calls["n"] = 0
    with pytest.raises(OSError, match="disk full"):
        export_mesh_sequence(motion, model, existing, frames="0:8")
    assert list(existing.iterdir()) == []  # the 3 finished files were removed again


@pytest.mark.parametrize(
    "kwargs, match",
    [({"format": "stl"}, "one of obj, ply, npz"), ({"frames": "0:4:0"}, "STEP must be positive"),
     ({"frames": "50:60"}, "select no frame"), ({"up": "x"}, "up axis")],
)  # fmt: skip
def test_bad_arguments(tmp_path, tiny, kwargs, match):
    model, motion = tiny
    with pytest.raises(ExportError, match=match):
        export_mesh_sequence(motion, model, tmp_path / "o", **kwargs)
    assert not (tmp_path / "o").exists()


def test_output_is_a_file(tmp_path, tiny):
    model, motion = tiny
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ExportError, match="not a directory"):
        export_mesh_sequence(motion, model, f)


def test_real_trial_frames_against_smpl_forward(tmp_path):
    motion, model = real_motion("07_05", 300)
    out = export_mesh_sequence(motion, model, tmp_path / "real", format="obj", frames="100:300:100")
    ours = np.asarray(
        model.forward(motion.pose[[100, 200]], motion.betas, motion.trans[[100, 200]]).vertices
    )
    for i, k in enumerate((100, 200)):
        mesh = _load(out / f"frame_{k:04d}.obj")
        assert np.abs(mesh.vertices - ours[i]).max() < 1e-5
    p = export_mesh_sequence(motion, model, tmp_path / "real_ply", format="ply", frames="200:201")
    assert np.abs(_load(p / "frame_0200.ply").vertices - ours[1]).max() < 1e-5


def test_progress_bar_is_shown(tmp_path, tiny, capsys):
    require_module("tqdm")
    model, motion = tiny
    export_mesh_sequence(motion, model, tmp_path / "bar", format="ply", progress=True)
    err = capsys.readouterr().err
    assert "export bar" in err and "/12 " in err
