"""Tests of the shared pieces: rotation conventions, atomic output, the CLI dispatcher, imports."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import transforms3d.axangles as t3d_axangles
import transforms3d.euler as t3d_euler

from smplmocap._io import atomic_open, atomic_path
from smplmocap.errors import AcclaimParseError, OutputExistsError, SmplmocapError
from smplmocap.geometry import rotations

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
    # a rotation about Z sweeping just past pi: the principal rotvec flips sign there
    angles = np.linspace(0.0, np.pi + 0.25, 200)
    rv_true = np.stack([np.zeros_like(angles), np.zeros_like(angles), angles], axis=1)
    principal = rotations.rotmats_to_rotvecs(rotations.rotvecs_to_rotmats(rv_true))
    assert np.max(np.linalg.norm(np.diff(principal, axis=0), axis=1)) > 1.0  # flips present
    fixed = rotations.continuous_rotvecs(principal[:, None, :], roots=())[:, 0]
    assert np.max(np.linalg.norm(np.diff(fixed, axis=0), axis=1)) < 0.1
    np.testing.assert_allclose(fixed, rv_true, atol=1e-9)  # here the true path is the answer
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
        "from smplmocap import asf_amc, smpl_model, imitator, pipeline, fidelity_report, cli\n"
        "from smplmocap.body import smpl_motion\n"
        "from smplmocap.capture import fk, mocap\n"
        "from smplmocap.formats import bvh\n"
        "from smplmocap.geometry import rotations\n"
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


# ---------------------------------------------------------------- the command-line convention


def _sample_args() -> list[str]:
    from smplmocap.samples import sample_amc, sample_asf

    return [str(sample_asf()), str(sample_amc())]


@pytest.mark.parametrize(
    "command, extra, option",
    [
        ("info", [], "--fps"),
        ("info", [], "--scale"),
        ("convert", ["-o", "x.npz"], "--fps"),
        ("convert", ["-o", "x.npz"], "--scale"),
        ("export", ["-o", "x.bvh"], "--fps"),
        ("export", ["-o", "x.bvh"], "--out-fps"),
    ],
)
def test_a_refused_value_is_one_line_on_stderr_and_exit_1(
    command, extra, option, tmp_path, monkeypatch, capsys
):
    """Every command refuses a bad value the same way: exit 1, one line on stderr, no stdout."""
    from smplmocap.cli import main

    monkeypatch.chdir(tmp_path)
    assert main([command, *_sample_args(), *extra, option, "0"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [
        f"smplmocap {command}: error: {option} must be a positive number, got 0"
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["info", "convert", "export", "render", "view"])
@pytest.mark.parametrize("value", ["fast", "1_000", "\u0661\u0662\u0660"])  # not plain ASCII numbers
def test_an_unparsable_command_line_exits_2(command, value, capsys):
    from smplmocap.cli import main

    assert main([command, *_sample_args(), "-o", "x", "--fps", value]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith(f"smplmocap {command}: error: argument --fps: expected a number") and repr(value) in err


def test_convert_usage_mistakes_take_the_same_path(tmp_path, capsys):
    from smplmocap.cli import main

    asf, amc = _sample_args()
    cases = {
        ("convert", asf, "-o", str(tmp_path / "x.npz")): "need SUBJECT.asf MOTION.amc",
        ("convert", asf, amc, "--batch", str(tmp_path), "-o", str(tmp_path)): "not both",
        ("convert", asf, amc, "-o", str(tmp_path / "x.txt")): "must be a .npz file",
    }
    for argv, message in cases.items():
        assert main(list(argv)) == 1, argv
        out, err = capsys.readouterr()
        assert out == "" and err.startswith("smplmocap convert: error: ") and message in err
        assert len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_status_goes_to_stderr_and_data_to_stdout(tmp_path, capsys):
    import json

    from smplmocap.cli import main

    asf, amc = _sample_args()
    assert main(["convert", asf, amc, "-o", str(tmp_path / "a.npz"), "--no-fit-shape"]) == 0
    out, err = capsys.readouterr()
    assert out == "" and "wrote" in err
    assert main(["export", asf, amc, "-o", str(tmp_path / "a.bvh"), "--frames", "0:4"]) == 0
    out, err = capsys.readouterr()
    assert out == "" and "wrote" in err
    assert main(["info", asf, amc, "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["frames"] == 517 and err == ""


def test_fps_is_the_capture_rate_in_every_command(tmp_path, capsys):
    """--fps sets the capture rate (AMC stores none); export's output rate is --out-fps, and
    its old name for the capture rate, --capture-fps, still works."""
    import json

    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.cli import main

    asf, amc = _sample_args()
    assert main(["info", asf, amc, "--json", "--fps", "60"]) == 0
    assert json.loads(capsys.readouterr().out)["duration_s"] == pytest.approx(517 / 60)
    out = tmp_path / "c.npz"
    assert main(["convert", asf, amc, "-o", str(out), "--fps", "60", "--no-fit-shape"]) == 0
    assert load_npz(out).fps == 60.0
    for flag in ("--fps", "--capture-fps"):
        v = tmp_path / f"v{flag}.npz"
        assert main(["export", asf, amc, "-o", str(v), flag, "60", "--frames", "0:2"]) == 0
        with np.load(v) as d:
            assert float(d["fps"]) == 60.0 and d["vertices"].shape[0] == 2
    # capture at 60 Hz resampled to 30 Hz: 517 frames span 516/60 s -> 259 output frames
    v = tmp_path / "v30.npz"
    assert main(["export", asf, amc, "-o", str(v), "--fps", "60", "--out-fps", "30", "--frames", "0:3"]) == 0  # fmt: skip
    with np.load(v) as d:
        assert float(d["fps"]) == 30.0 and d["vertices"].shape[0] == 3
    capsys.readouterr()
    assert main(["export", asf, amc, "-o", str(tmp_path / "w.npz"), "--fps", "60", "--out-fps", "30", "--frames", "258:300"]) == 0  # fmt: skip
    assert "1 frames @ 30 Hz" in capsys.readouterr().err  # frame 258 is the last of 259


# ---------------------------------------------------------------- optional dependencies


def test_require_names_the_extra_to_install(monkeypatch):
    from smplmocap._optional import optional, require
    from smplmocap.errors import MissingDependencyError

    monkeypatch.setitem(sys.modules, "pygltflib", None)  # import now raises ImportError
    with pytest.raises(MissingDependencyError) as err:
        require("pygltflib", "export", why="glTF export")
    assert str(err.value) == "glTF export needs pygltflib: pip install 'smplmocap[export]'"
    assert isinstance(err.value, ImportError) and isinstance(err.value, SmplmocapError)
    monkeypatch.setitem(sys.modules, "OpenGL", None)
    monkeypatch.setitem(sys.modules, "OpenGL.GL", None)  # even after another test imported it
    with pytest.raises(MissingDependencyError, match=r"PyOpenGL.*smplmocap\[viewer\]"):
        require("OpenGL.GL", "viewer", package="PyOpenGL")
    assert optional("pygltflib") is None
    assert optional("json") is sys.modules["json"]
    assert require("json", "none") is sys.modules["json"]


@pytest.mark.parametrize("blocked, output, extra", [("imageio", "walk.mp4", "render"),
                                                    ("imageio_ffmpeg", "walk.mp4", "render")])  # fmt: skip
def test_render_without_its_extra_says_what_to_install(monkeypatch, capsys, tmp_path, blocked, output, extra):
    from smplmocap.cli import main

    monkeypatch.setitem(sys.modules, blocked, None)
    if blocked == "imageio":
        monkeypatch.setitem(sys.modules, "imageio.v2", None)
    from smplmocap.samples import sample_amc, sample_asf

    rc = main(["render", str(sample_asf()), str(sample_amc()), "-o", str(tmp_path / output)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and f"pip install 'smplmocap[{extra}]'" in err and "\n" not in err, err
    assert not any(tmp_path.iterdir())
