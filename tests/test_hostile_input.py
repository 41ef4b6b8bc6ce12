"""Hostile and broken input (issue 15): each reproduction gives a one-line error naming the
place (``path:line:`` for text, the key for ``.npz``), a non-zero exit code and no traceback;
valid but unusual input still reads."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from npz_support import forge_shape

from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.cli import main
from smplmocap.errors import AcclaimParseError
from smplmocap.samples import sample_amc, sample_asf

A, M = sample_asf(), sample_amc()


def _lines(p: Path) -> list[str]:
    return p.read_text().splitlines()


def _write(tmp_path: Path, name: str, lines: list[str]) -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def _root_line(lines: list[str], frame: int = 1) -> int:
    """Index of the root line of frame ``frame`` (frames are numbered from 1 in the trial)."""
    k = lines.index(str(frame))
    assert lines[k + 1].startswith("root ")
    return k + 1


def _with_root(tmp_path: Path, value: str, column: int = 1) -> tuple[Path, int]:
    """The bundled AMC with one root value of frame 2 replaced; (path, 1-based line)."""
    lines = _lines(M)
    k = _root_line(lines, 2)
    toks = lines[k].split()
    toks[column] = value
    lines[k] = " ".join(toks)
    return _write(tmp_path, "bad.amc", lines), k + 1


def cli_error(capsys, argv: list[str]) -> str:
    """Run the CLI, expect exit code 1 and one line on stderr without a traceback; the line."""
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"smplmocap {argv[0]}: error: "), err
    return lines[0]


# --------------------------------------------------------------------------------------------
# 1. non-finite numbers
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf", "1e308", "1e400", "-1e10"])
def test_amc_root_value_not_finite(tmp_path, value):
    skel = read_asf(A)
    p, line = _with_root(tmp_path, value)
    with pytest.raises(AcclaimParseError) as ei:
        read_amc(p, skel)
    assert ei.value.line == line and f"{p}:{line}:" in str(ei.value)
    assert "root" in str(ei.value)


@pytest.mark.parametrize("column", [1, 4])  # a translation, a rotation (SVD would fail)
def test_amc_nan_cli(tmp_path, capsys, column):
    p, line = _with_root(tmp_path, "nan", column)
    for argv in (
        ["info", A, p],
        ["convert", A, p, "-o", tmp_path / "o.npz"],
        ["export", A, p, "-o", tmp_path / "o.bvh"],
    ):
        msg = cli_error(capsys, argv)
        assert f"{p}:{line}:" in msg
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.bvh").exists()


def test_amc_bone_value_not_finite(tmp_path):
    lines = _lines(M)
    k = _root_line(lines, 3) + 1  # a bone line of frame 3
    name = lines[k].split()[0]
    lines[k] = f"{name} " + " ".join(["nan"] * (len(lines[k].split()) - 1))
    p = _write(tmp_path, "bad.amc", lines)
    with pytest.raises(AcclaimParseError, match=rf"{p}:{k + 1}: bone '{name}' value: 'nan'"):
        read_amc(p, read_asf(A))


@pytest.mark.parametrize(
    "old, new",
    [
        ("axis 0 0 20  XYZ", "axis nan 0 20  XYZ"),
        ("position 0 0 0", "position nan 0 0"),
        ("orientation 0 0 0", "orientation 0 inf 0"),
        ("length 6.92462", "length nan"),
        ("length 6.92462", "length 1e308"),
        ("direction 0.34202 -0.939693 0", "direction 0.34202 -inf 0"),
        ("length 0.45", "length inf"),
        ("length 0.45", "length nan"),
        ("length 0.45", "length 1e-400"),  # underflows to 0: not positive
        ("mass 1.0", "mass nan"),
    ],
)
def test_asf_not_finite(tmp_path, capsys, old, new):
    text = A.read_text()
    assert old in text, old
    i = text.index(old)
    line = text[:i].count("\n") + 1
    p = tmp_path / "bad.asf"
    p.write_text(text[:i] + new + text[i + len(old) :])
    with pytest.raises(AcclaimParseError) as ei:
        read_asf(p)
    assert ei.value.line == line, str(ei.value)
    msg = cli_error(capsys, ["info", p])
    assert f"{p}:{line}:" in msg


def test_asf_limits_may_be_infinite_but_not_nan(tmp_path):
    text = A.read_text()
    i = text.index("limits (-160.0 20.0)")
    p = tmp_path / "x.asf"
    p.write_text(text[:i] + "limits (-inf inf)" + text[i + len("limits (-160.0 20.0)") :])
    assert read_asf(p).bone("lfemur").limits[0] == (-np.inf, np.inf)
    p.write_text(text[:i] + "limits (nan 20.0)" + text[i + len("limits (-160.0 20.0)") :])
    with pytest.raises(AcclaimParseError, match="limits"):
        read_asf(p)


# --------------------------------------------------------------------------------------------
# 2. integer overflow
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("digits", [20, 5000])
def test_huge_frame_number(tmp_path, capsys, digits):
    lines = _lines(M)
    k = lines.index("3")
    lines[k] = "9" * digits
    p = _write(tmp_path, "big.amc", lines)
    with pytest.raises(AcclaimParseError, match="more than 15 digits") as ei:
        read_amc(p, read_asf(A))
    assert ei.value.line == k + 1
    for argv in (["info", A, p], ["convert", A, p, "-o", tmp_path / "o.npz"]):
        assert f"{p}:{k + 1}:" in cli_error(capsys, argv)
        assert len(cli_error(capsys, argv)) < 300  # the 5000 digits are not echoed


def test_large_but_valid_frame_numbers_read(tmp_path):
    lines = _lines(M)
    off = 10**14
    lines = [str(int(s) + off) if s.isdigit() else s for s in lines]
    m = read_amc(_write(tmp_path, "x.amc", lines), read_asf(A))
    assert m.frame_numbers[0] == off + 1 and m.frame_numbers.dtype == np.int64


@pytest.mark.parametrize("value", ["1e400", "nan", "1.5", "99999999999999999999"])
def test_asf_bone_id_overflow(tmp_path, capsys, value):
    text = A.read_text()
    i = text.index("id 1 \n")
    p = tmp_path / "bad.asf"
    p.write_text(text[:i] + f"id {value}\n" + text[i + 6 :])
    line = text[:i].count("\n") + 1
    with pytest.raises(AcclaimParseError, match="bone id") as ei:
        read_asf(p)
    assert ei.value.line == line
    cli_error(capsys, ["info", p])


# --------------------------------------------------------------------------------------------
# 3. a deep bone chain is read in linear time
# --------------------------------------------------------------------------------------------


def _chain_asf(n: int) -> str:
    head = ":units\n length 0.45\n:root\n order TX TY TZ RX RY RZ\n axis XYZ\n position 0 0 0\n orientation 0 0 0\n:bonedata\n"
    bones = "".join(
        f"begin\nname b{i}\ndirection 0 1 0\nlength 0.001\nend\n" for i in range(1, n + 1)
    )
    hier = (
        ":hierarchy\nbegin\nroot b1\n" + "".join(f"b{i} b{i + 1}\n" for i in range(1, n)) + "end\n"
    )
    return head + bones + hier


def test_deep_bone_chain_is_linear():
    # the quadratic reader took 14.5 s for 10,000 bones and did not finish 100,000 in 15 minutes
    t0 = time.perf_counter()
    skel = read_asf(_chain_asf(100_000))
    assert time.perf_counter() - t0 < 30
    assert len(skel.bones) == 100_001
    np.testing.assert_array_equal(skel.parents, np.arange(-1, 100_000))


def test_reversed_hierarchy_keeps_parent_first_order():
    # the hierarchy listed bottom-up, bones in file order b1..bN: parents still come first
    n = 2000
    text = _chain_asf(n)
    head, _, _ = text.partition(":hierarchy")
    hier = (
        ":hierarchy\nbegin\n"
        + "".join(f"b{i} b{i + 1}\n" for i in range(n - 1, 0, -1))
        + "root b1\nend\n"
    )
    skel = read_asf(head + hier)
    assert skel.bone_names[1:4] == ("b1", "b2", "b3")
    assert (skel.parents[1:] < np.arange(1, n + 1)).all()


def test_long_cycle_found(tmp_path):
    n = 5000
    head, _, _ = _chain_asf(n).partition(":hierarchy")
    hier = (
        ":hierarchy\nbegin\n" + "".join(f"b{i} b{i + 1}\n" for i in range(1, n)) + f"b{n} b1\nend\n"
    )
    with pytest.raises(AcclaimParseError, match="cycle") as ei:
        read_asf(head + hier)
    assert ei.value.line == (head + hier).count("\n") - 1


# --------------------------------------------------------------------------------------------
# 11. smaller problems in the text readers
# --------------------------------------------------------------------------------------------


def test_utf8_bom_accepted(tmp_path):
    skel = read_asf(A)
    ref = read_amc(M, skel)
    a = tmp_path / "bom.asf"
    a.write_bytes(b"\xef\xbb\xbf" + A.read_bytes())
    m = tmp_path / "bom.amc"
    m.write_bytes(b"\xef\xbb\xbf" + M.read_bytes())
    skel2 = read_asf(a)
    assert skel2.bone_names == skel.bone_names
    np.testing.assert_array_equal(read_amc(m, skel2).channels, ref.channels)


@pytest.mark.parametrize("kind", ["duplicate", "out_of_order"])
def test_frame_numbers_must_increase(tmp_path, capsys, kind):
    lines = _lines(M)
    k3, k4 = lines.index("3"), lines.index("4")
    frame3 = lines[k3:k4]
    if kind == "duplicate":
        lines[k4:k4] = frame3  # frame 3 twice
        bad_line = k4 + 1
    else:
        lines[k3] = "5"
        bad_line = lines.index("5", k3 + 1) + 1
        lines[bad_line - 1] = "6"
        bad_line = k4 + 1  # "4" follows "5"
    p = _write(tmp_path, "x.amc", lines)
    with pytest.raises(AcclaimParseError, match="frame numbers must increase") as ei:
        read_amc(p, read_asf(A))
    assert ei.value.line == bad_line
    assert f"{p}:{bad_line}:" in cli_error(capsys, ["info", A, p])


@pytest.mark.parametrize("value", ["1_000", "\u0661\u0662", "\uff11", "0x10", "1e5_0"])
def test_float_syntax_is_strict(tmp_path, value):
    p, line = _with_root(tmp_path, value)
    with pytest.raises(AcclaimParseError, match="not a number") as ei:
        read_amc(p, read_asf(A))
    assert ei.value.line == line
    text = A.read_text().replace("length 0.45", f"length {value}")
    with pytest.raises(AcclaimParseError, match="not a number"):
        read_asf(text)


def test_info_of_a_device_is_refused(capsys):
    msg = cli_error(capsys, ["info", "/dev/zero"])
    assert "not a regular file" in msg
    msg = cli_error(capsys, ["info", A, "/dev/zero"])
    assert "not a regular file" in msg


# --------------------------------------------------------------------------------------------
# issue 12 item 5: ASF/AMC variants
# --------------------------------------------------------------------------------------------


def test_force_all_joints_be_3dof(tmp_path):
    """With the header, every bone line holds rx ry rz; the bone's dofs are picked from them."""
    skel = read_asf(A)
    ref = read_amc(M, skel)
    out = [":FORCE-ALL-JOINTS-BE-3DOF"]
    for s in _lines(M):
        toks = s.split()
        if toks and not s.startswith((":", "#")) and not s.isdigit() and toks[0] != "root":
            b = skel.bone(toks[0])
            xyz = {"rx": "0", "ry": "0", "rz": "0"}
            xyz.update(zip(b.dof, toks[1:]))
            s = " ".join([toks[0], xyz["rx"], xyz["ry"], xyz["rz"]])
        out.append(s)
    got = read_amc(_write(tmp_path, "f3.amc", out), skel)
    np.testing.assert_array_equal(got.channels, ref.channels)
    # and files with the header but the usual per-dof lines still read
    plain = [":FORCE-ALL-JOINTS-BE-3DOF", *_lines(M)]
    np.testing.assert_array_equal(
        read_amc(_write(tmp_path, "p.amc", plain), skel).channels, ref.channels
    )


TRANSLATING_ASF = """\
:units
  length 1.0
  angle deg
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    name a
    direction 1 0 0
    length 2
    axis 0 0 90 XYZ
    dof tx ty l rz
    limits (-inf inf) (-inf inf) (-inf inf) (-180 180)
  end
  begin
    name b
    direction 0 1 0
    length 1
    axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root a
    a b
  end
"""


def test_translation_and_length_dofs_on_a_bone():
    """Hand-computed: bone a (axis rotated 90 deg about Z) with tx ty l rz channels."""
    from smplmocap.asf_amc import forward_kinematics

    skel = read_asf(TRANSLATING_ASF, scale=1.0)
    amc = "1\nroot 0 0 0 0 0 0\na 0.5 0.25 1 90\n"
    m = read_amc(amc, skel)
    fk = forward_kinematics(skel, m, scale=1.0)
    # C = Rz(90); start of a = C (0.5, 0.25, 0) = (-0.25, 0.5, 0); a is rotated by
    # C Rz(90) C^-1 = Rz(90): its far end = start + Rz(90) (2 + 1) (1, 0, 0) = start + (0, 3, 0)
    np.testing.assert_allclose(fk.positions[0, 1], [-0.25, 3.5, 0.0], atol=1e-12)
    # b: far end = a's far end + Rz(90) (0, 1, 0) = + (-1, 0, 0)
    np.testing.assert_allclose(fk.positions[0, 2], [-1.25, 3.5, 0.0], atol=1e-12)


# --------------------------------------------------------------------------------------------
# 5 and 7. motion .npz files
# --------------------------------------------------------------------------------------------


def _good_motion_arrays(frames: int = 4) -> dict:
    rng = np.random.default_rng(0)
    return {
        "poses": (rng.normal(size=(frames, 72)) * 0.1).astype(np.float32),
        "trans": rng.normal(size=(frames, 3)).astype(np.float32),
        "betas": np.zeros(10, np.float32),
        "gender": np.array("neutral"),
        "mocap_framerate": np.array(120.0),
        "up": np.array("y"),
        "rest_pelvis": np.zeros(3, np.float32),
    }


def _npz(tmp_path: Path, **changes) -> Path:
    d = _good_motion_arrays()
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    p = tmp_path / "m.npz"
    np.savez(p, **d)
    return p


def test_motion_npz_forged_poses_header(tmp_path, capsys):
    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.errors import ModelFormatError

    p = _npz(tmp_path)
    forge_shape(p, "poses.npy", (10**11, 72))
    with pytest.raises(ModelFormatError, match="'poses'"):
        load_npz(p)
    msg = cli_error(capsys, ["export", p, "-o", tmp_path / "o.bvh"])
    assert "poses" in msg and str(p) in msg


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("betas", np.zeros((4, 10), np.float32), "'betas' has shape"),
        ("betas", np.full(10, np.nan, np.float32), "'betas' holds NaN"),
        ("mocap_framerate", np.array("fast"), "'mocap_framerate'"),
        ("mocap_framerate", np.array([120.0, 60.0]), "'mocap_framerate'"),
        ("mocap_framerate", np.array(np.inf), "'mocap_framerate'"),
        ("mocap_framerate", np.array(0.0), "'mocap_framerate'"),
        ("poses", np.array([["a"] * 72] * 4), "'poses' holds"),
        ("poses", np.array([[1e39] * 72] * 4), "'poses' holds"),
        ("trans", np.full((4, 3), np.nan), "'trans' holds NaN"),
        ("trans", np.zeros((5, 3)), "'trans' has shape"),
        ("rest_pelvis", np.zeros(5, np.float32), "'rest_pelvis'"),
        ("gender", np.array([1, 2]), "'gender'"),
        ("up", np.array("x"), "'up'"),
    ],
)
def test_bad_motion_npz_export(tmp_path, capsys, key, value, words):
    p = _npz(tmp_path, **{key: value})
    msg = cli_error(capsys, ["export", p, "-o", tmp_path / "o.bvh"])
    assert words in msg
    assert not (tmp_path / "o.bvh").exists()


def test_object_poses_refused_without_unpickling(tmp_path, capsys):
    p = tmp_path / "m.npz"
    d = _good_motion_arrays()
    d["poses"] = np.array([object()] * 4, dtype=object)
    np.savez(p, **d)  # allow_pickle is the writer's default
    msg = cli_error(capsys, ["export", p, "-o", tmp_path / "o.bvh"])
    assert "'poses'" in msg and "pickled" in msg


def test_amass_layouts_still_load(tmp_path):
    from smplmocap.body.smpl_motion import load_npz

    d = _good_motion_arrays()
    d.pop("up")
    d.pop("rest_pelvis")
    d["mocap_frame_rate"] = np.array(60.0)
    d.pop("mocap_framerate")
    d["gender"] = np.array(b"female")
    d["betas"] = np.zeros(16, np.float64)
    d["poses"] = np.zeros((4, 156), np.float64)
    d["dmpls"] = np.zeros((4, 8))  # not read
    p = tmp_path / "amass.npz"
    np.savez(p, **d)
    m = load_npz(p)
    assert m.fps == 60.0 and m.gender == "female" and m.up == "z" and m.betas.shape == (16,)


def test_too_many_frames_refused(tmp_path, monkeypatch, capsys):
    """A motion longer than limits.MAX_FRAMES (a 2 M-frame motion made an 0.8 GB GLB)."""
    from smplmocap.body import smpl_motion

    monkeypatch.setattr(smpl_motion, "MAX_FRAMES", 3)  # where the .npz reader looks it up
    p = _npz(tmp_path)
    msg = cli_error(capsys, ["export", p, "-o", tmp_path / "o.glb"])
    assert "4 frames, more than the 3 allowed" in msg


def test_large_export_warns(tmp_path, monkeypatch, caplog):
    from smplmocap.commands import export

    monkeypatch.setattr(export, "WARN_OUTPUT_BYTES", 1000)  # where the command looks it up
    rc = main(["export", str(_npz(tmp_path)), "-o", str(tmp_path / "o.bvh")])
    assert rc == 0
    assert "4 frames make an output of about" in caplog.text


# --------------------------------------------------------------------------------------------
# 8. frame-rate options
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--out-fps", "inf", "must be a positive number"),
        ("--out-fps", "1e7", "above the 10000 frames/s"),
        ("--out-fps", "nan", "must be a positive number"),
        ("--fps", "inf", "must be a positive number"),
        ("--fps", "1e7", "above the 10000 frames/s"),
        ("--capture-fps", "inf", "--fps must be a positive number"),
        ("--fps", "0", "must be a positive number, got 0"),
        ("--capture-fps", "0", "must be a positive number, got 0"),
        ("--fps", "-1", "must be a positive number, got -1"),
    ],
)
def test_export_rate_options(tmp_path, capsys, option, value, words):
    msg = cli_error(capsys, ["export", A, M, "-o", tmp_path / "o.bvh", option, value])
    assert words in msg


@pytest.mark.parametrize("cmd", ["convert", "info"])
@pytest.mark.parametrize("value", ["inf", "nan", "0", "-1", "1e7"])
def test_capture_rate_options(tmp_path, capsys, cmd, value):
    argv = [cmd, A, M, "--fps", value] + (["-o", tmp_path / "o.npz"] if cmd == "convert" else [])
    msg = cli_error(capsys, argv)
    assert "--fps" in msg and "no frames" not in msg


def test_resample_output_frames_bounded(tmp_path, capsys):
    # 517 frames at 1 Hz capture, written at 10,000 Hz: 5 M frames
    msg = cli_error(
        capsys, ["export", A, M, "-o", tmp_path / "o.bvh", "--fps", "1", "--out-fps", "10000"]
    )
    assert "more than the 1,000,000 allowed" in msg


def test_info_json_is_always_valid_json(tmp_path, capsys, monkeypatch):
    import json

    from smplmocap.commands import info

    real = info.summarise

    def with_non_finite(*a, **k):
        d = real(*a, **k)
        d.update(
            rest_height_m=float("nan"), scale_m_per_unit=float("inf"), units={"mass": -float("inf")}
        )
        return d

    monkeypatch.setattr(info, "summarise", with_non_finite)
    assert main(["info", str(A), str(M), "--json"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))
    assert d["rest_height_m"] is None and d["units"]["mass"] is None and d["frames"] == 517


# --------------------------------------------------------------------------------------------
# non-finite results from finite input: the scale
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["1e300", "1e-300", "inf", "0", "5000"])
def test_scale_option_bounded(tmp_path, capsys, value):
    # --scale 1e300 made the body's positions overflow: "SVD did not converge" traceback
    for argv in (["convert", A, M, "-o", tmp_path / "o.npz"], ["info", A, M]):
        msg = cli_error(capsys, [*argv, "--scale", value])
        assert "--scale" in msg
    with pytest.raises(ValueError, match="metres per length unit"):
        read_asf(A, scale=float(value))


@pytest.mark.parametrize("length", ["1e-9", "1e9"])
def test_units_length_bounded(tmp_path, capsys, length):
    text = A.read_text()
    p = tmp_path / "u.asf"
    p.write_text(text.replace("length 0.45", f"length {length}"))
    line = text[: text.index("length 0.45")].count("\n") + 1
    assert f"{p}:{line}: units: length {length} gives" in cli_error(capsys, ["info", p])
    read_asf(p, scale=0.01)  # with an explicit scale the unit does not matter


def test_numerical_failures_are_one_line(tmp_path, capsys, monkeypatch):
    import smplmocap.batch.local  # where convert looks retarget_motion up

    def broken(*a, **k):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(smplmocap.batch.local, "retarget_motion", broken)
    msg = cli_error(capsys, ["convert", A, M, "-o", tmp_path / "o.npz"])
    assert "did not converge" in msg

    def no_memory(*a, **k):
        raise MemoryError()

    monkeypatch.setattr(smplmocap.batch.local, "retarget_motion", no_memory)
    assert "out of memory" in cli_error(capsys, ["convert", A, M, "-o", tmp_path / "o.npz"])
