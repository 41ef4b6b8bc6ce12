"""Tests of the shared pieces: rotation conventions, atomic output, the CLI dispatcher, imports."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import transforms3d.axangles as t3d_axangles
import transforms3d.euler as t3d_euler

from smplmocap import rotations
from smplmocap._io import atomic_open, atomic_path
from smplmocap.errors import AcclaimParseError, OutputExistsError, SmplmocapError

# ---------------------------------------------------------------- rotations

@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_matches_transforms3d_static_frame(order):
    rng = np.random.default_rng(0)
    angles = rng.uniform(-np.pi, np.pi, size=(20, 3))
    got = rotations.euler_to_rotmats(angles, order)
    for a, m in zip(angles, got):
        # transforms3d 's' = static (fixed) axes, first axis applied first
        want = t3d_euler.euler2mat(*a, axes="s" + order.lower())
        np.testing.assert_allclose(m, want, atol=1e-12)


def test_euler_hand_computed_x_then_z():
    # 90 deg about X then 90 deg about Z: +Y -> +Z (X turn) -> +Z (Z turn keeps Z)
    R = rotations.euler_to_rotmats([90.0, 90.0], "XZ", degrees=True)
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    # +X -> +X (X turn) -> +Y (Z turn)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_euler_shape_errors_and_empty_order():
    with pytest.raises(ValueError):
        rotations.euler_to_rotmats(np.zeros((4, 2)), "XYZ")
    eye = rotations.euler_to_rotmats(np.zeros((4, 0)), "")
    np.testing.assert_array_equal(eye, np.broadcast_to(np.eye(3), (4, 3, 3)))


def test_rotvec_roundtrip_against_transforms3d():
    rng = np.random.default_rng(1)
    rv = rng.normal(size=(50, 3))
    rv *= (rng.uniform(0, np.pi - 1e-3, 50) / np.linalg.norm(rv, axis=1))[:, None]
    mats = rotations.rotvecs_to_rotmats(rv)
    for v, m in zip(rv, mats):
        want = t3d_axangles.axangle2mat(v / np.linalg.norm(v), np.linalg.norm(v))
        np.testing.assert_allclose(m, want, atol=1e-12)
    np.testing.assert_allclose(rotations.rotmats_to_rotvecs(mats), rv, atol=1e-9)
    np.testing.assert_allclose(rotations.rotvecs_to_rotmats(np.zeros(3)), np.eye(3))


def test_continuous_rotvecs_removes_flips_and_keeps_rotations():
    # a rotation about Z sweeping past pi: the principal rotvec flips sign there
    angles = np.linspace(0.0, 3.0 * np.pi, 200)
    rv_true = np.stack([np.zeros_like(angles), np.zeros_like(angles), angles], axis=1)
    principal = rotations.rotmats_to_rotvecs(rotations.rotvecs_to_rotmats(rv_true))
    assert np.max(np.linalg.norm(np.diff(principal, axis=0), axis=1)) > 1.0  # flips present
    fixed = rotations.continuous_rotvecs(principal[:, None, :])[:, 0]
    assert np.max(np.linalg.norm(np.diff(fixed, axis=0), axis=1)) < 0.1
    np.testing.assert_allclose(
        rotations.rotvecs_to_rotmats(fixed), rotations.rotvecs_to_rotmats(principal), atol=1e-9
    )


def test_rotation_between_including_antiparallel():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(30, 3))
    b = rng.normal(size=(30, 3))
    R = rotations.rotation_between(a, b)
    ua = a / np.linalg.norm(a, axis=1, keepdims=True)
    ub = b / np.linalg.norm(b, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, ua), ub, atol=1e-12)
    Ranti = rotations.rotation_between([0, 1.0, 0], [0, -2.0, 0])
    np.testing.assert_allclose(Ranti @ [0, 1.0, 0], [0, -1.0, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Ranti), 1.0)


# ---------------------------------------------------------------- atomic output

def test_atomic_open_writes_and_refuses_overwrite(tmp_path):
    out = tmp_path / "a.txt"
    with atomic_open(out, "w") as fh:
        fh.write("one")
    assert out.read_text() == "one"
    with pytest.raises(OutputExistsError), atomic_open(out, "w") as fh:
        fh.write("two")
    assert out.read_text() == "one"
    with atomic_open(out, "w", overwrite=True) as fh:
        fh.write("three")
    assert out.read_text() == "three"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_atomic_path_failure_leaves_nothing(tmp_path):
    out = tmp_path / "b.bin"
    with pytest.raises(RuntimeError), atomic_path(out) as tmp:
        tmp.write_bytes(b"partial")
        assert tmp.suffix == ".bin" and tmp.parent == tmp_path
        raise RuntimeError("writer died")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- errors and CLI

def test_acclaim_parse_error_names_file_and_line():
    err = AcclaimParseError("expected a number", path="x.amc", line=12)
    assert isinstance(err, ValueError) and isinstance(err, SmplmocapError)
    assert str(err).startswith("x.amc:12:") and err.line == 12


def test_cli_version_and_no_command(capsys):
    from smplmocap.cli import main

    assert main(["--version"]) == 0
    assert "smplmocap" in capsys.readouterr().out
    assert main([]) == 2


def test_import_core_without_gui_libraries():
    # The core must import with NumPy and SciPy alone: block the GUI and optional libraries.
    code = (
        "import sys\n"
        "for m in ['pygame','OpenGL','imageio','pygltflib','tqdm','torch','trimesh','numba']:\n"
        "    sys.modules[m] = None\n"
        "import smplmocap\n"
        "from smplmocap import asf_amc, smpl_model, imitator, smpl_motion, rotations, cli\n"
        "cli.build_parser()\n"
        "m = smpl_model.SMPLModel.load()\n"
        "m.forward([[0.1] * 72] * 3); m.pose_frame([0.1] * 72)\n"  # the NumPy backend, no Numba
        "print('ok', smpl_model.backend())\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok numpy"


def test_atomic_output_gets_umask_permissions(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        out = tmp_path / "perm.bin"
        with atomic_open(out) as fh:
            fh.write(b"x")
        assert (out.stat().st_mode & 0o777) == 0o644
    finally:
        os.umask(old)


def test_public_names_resolve():
    import smplmocap

    assert set(smplmocap.__all__) == {"__version__", *smplmocap._LAZY}
    for name in smplmocap._LAZY:
        if name == "render_frames":
            continue  # needs OpenGL; covered by tests/test_render.py
        assert getattr(smplmocap, name) is not None
