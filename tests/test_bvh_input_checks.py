"""BVH input that used to get through (issue 19): a rest pose only (``Frames: 0``), a frame time
beyond the frame-rate limit, two joints of one name.

The BVH files are this package's own BVH export of an SMPL motion (a humanoid any command can
retarget), edited as a user's file would be; the real Mixamo file in ``../shared/data`` adds a
third-party rig where present.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SHARED_DATA

from smplmocap.cli import main
from smplmocap.errors import NoFramesError
from smplmocap.formats.bvh import BVHParseError, read_bvh
from smplmocap.limits import MAX_FPS


def _bvh_text(frames: int = 3) -> str:
    """A humanoid BVH (SMPL's joints, metres) with ``frames`` frames, from this package's writer."""
    from smplmocap.body.smpl_motion import SMPLMotion
    from smplmocap.export.bvh import bvh_text

    rng = np.random.default_rng(3)
    motion = SMPLMotion(pose=rng.normal(size=(frames, 24, 3)) * 0.1,
                        trans=rng.normal(size=(frames, 3)) * 0.1, betas=np.zeros(10))  # fmt: skip
    return bvh_text(motion, None)


def _motion_lines(text: str) -> tuple[list[str], int]:
    """The file's lines and the index of its ``MOTION`` line."""
    lines = text.splitlines()
    return lines, next(i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION")


def _rest_only(text: str) -> str:
    """``text`` with its frames removed: ``Frames: 0``, the frame time kept."""
    lines, m = _motion_lines(text)
    assert lines[m + 1].startswith("Frames:") and lines[m + 2].startswith("Frame Time:")
    return "\n".join(lines[: m + 1] + ["Frames: 0", lines[m + 2]]) + "\n"


def _zero_frame(text: str) -> str:
    """``text`` with one frame of every channel at zero: the rest pose, written out."""
    bvh = read_bvh(text)
    lines, m = _motion_lines(text)
    zeros = " ".join(["0"] * bvh.values.shape[1])
    return "\n".join(lines[: m + 1] + ["Frames: 1", lines[m + 2], zeros]) + "\n"


def _with_frame_time(text: str, value: str) -> tuple[str, int]:
    """``text`` with ``Frame Time: value``, and that line's (1-based) number."""
    lines, m = _motion_lines(text)
    lines[m + 2] = f"Frame Time: {value}"
    return "\n".join(lines) + "\n", m + 3


def _cli(capsys, argv: list) -> tuple[int, list[str]]:
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, [ln for ln in err.splitlines() if ln.strip()]


def _one_line(capsys, argv: list) -> str:
    rc, lines = _cli(capsys, argv)
    assert rc == 1 and len(lines) == 1, lines
    assert lines[0].startswith(f"smplmocap {argv[0]}: error: "), lines
    return lines[0]


@pytest.fixture
def rest_bvh(tmp_path) -> Path:
    p = tmp_path / "rest.bvh"
    p.write_text(_rest_only(_bvh_text()))
    return p


# --------------------------------------------------------------------------------------------
# Frames: 0
# --------------------------------------------------------------------------------------------


def test_rest_only_bvh_is_read_with_no_frames(rest_bvh, capsys):
    bvh = read_bvh(rest_bvh)
    assert bvh.num_frames == 0 and bvh.values.shape == (0, sum(len(c) for c in bvh.channels))
    rc, lines = _cli(capsys, ["info", rest_bvh])
    assert rc == 0 and not lines


def test_info_says_rest_pose_only(rest_bvh, capsys):
    capsys.readouterr()
    assert main(["info", str(rest_bvh)]) == 0
    frames = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("frames")]
    assert frames and "frames        0 (rest pose only" in frames[0], frames


@pytest.mark.parametrize(
    "cmd, out",
    [("convert", "o.npz"), ("export", "o.glb"), ("export", "o.bvh"), ("render", "o.gif"),
     ("fidelity", None), ("fidelity", "o.png")],
)  # fmt: skip
def test_commands_that_need_frames_refuse_a_rest_pose_in_one_line(rest_bvh, tmp_path, capsys, cmd, out):
    argv = [cmd, rest_bvh] + (["-o", tmp_path / out] if out else [])
    msg = _one_line(capsys, argv)
    assert f"error: {rest_bvh}: has no frames (rest pose only, 'Frames: 0')" in msg, msg
    assert f"smplmocap view {rest_bvh}" in msg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rest.bvh"]  # nothing written


def test_library_refuses_a_rest_pose_with_a_typed_error(rest_bvh):
    import smplmocap
    from smplmocap.pipeline import load_trial

    motion = smplmocap.load(rest_bvh)
    assert motion.num_frames == 0
    with pytest.raises(NoFramesError, match="has no frames"):
        smplmocap.retarget(motion)
    with pytest.raises(NoFramesError, match="has no frames"):
        load_trial(rest_bvh)


def test_view_plays_the_rest_pose_as_one_frame(rest_bvh, tmp_path):
    """What ``view`` shows (its trial and scene, no window): one frame, the same as the file with
    that frame written out as zeros (the BVH rest pose: every channel 0)."""
    from smplmocap.pipeline import load_trial
    from smplmocap.view.scene import MotionSequence

    trial = load_trial(rest_bvh, rest_if_empty=True)
    seq = MotionSequence.from_trial(trial)
    assert seq.num_frames == 1 and seq.has_body and trial.message is None
    zero = tmp_path / "zero.bvh"
    zero.write_text(_zero_frame(_bvh_text()))
    ref = load_trial(zero)
    assert ref.smpl.num_frames == 1
    np.testing.assert_allclose(trial.skeleton_positions, ref.skeleton_positions, atol=1e-9)
    np.testing.assert_allclose(trial.smpl.pose, ref.smpl.pose, atol=1e-6)
    np.testing.assert_allclose(trial.smpl.trans, ref.smpl.trans, atol=1e-6)
    frame = seq.frame(0)
    ref_frame = MotionSequence.from_trial(ref).frame(0)
    np.testing.assert_allclose(frame.vertices, ref_frame.vertices, atol=1e-5)
    # the rest pose of this file is SMPL's: arms out to the sides, the hands level with the neck
    names = list(trial.skeleton.names)
    pos = trial.skeleton_positions[0]
    hands = pos[[names.index("left_wrist"), names.index("right_wrist")]]
    assert abs(hands[0, 0] - hands[1, 0]) > 1.0 and np.ptp(hands[:, 1]) < 0.05


@pytest.mark.display
def test_view_window_shows_the_rest_pose(xvfb, rest_bvh, tmp_path):
    """The real command in a real window (Xvfb): exit 0, a screenshot with the body in it."""
    import imageio.v3 as iio

    png = tmp_path / "rest.png"
    r = subprocess.run([sys.executable, "-m", "smplmocap.viewer", str(rest_bvh), "--size",
                        "320x240", "--screenshot", str(png)], check=False, capture_output=True,
                       text=True, cwd=ROOT, timeout=180)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and f"screenshot saved: {png}" in r.stderr
    img = iio.imread(png)[..., :3].astype(int)
    body = (img[..., 0] - img[..., 2] > 40) & (img[..., 0] - img[..., 1] > 20)  # skin, not floor
    assert body.sum() > 300, body.sum()


def test_rest_only_real_mixamo_file(tmp_path, capsys):
    src = SHARED_DATA / "bvh" / "mixamo_test_freebvh.bvh"
    if not src.is_file():
        pytest.skip(f"shared BVH data not found at {src}")
    p = tmp_path / "mixamo_rest.bvh"
    p.write_text(_rest_only(src.read_text()))
    msg = _one_line(capsys, ["convert", p, "-o", tmp_path / "o.npz"])
    assert "has no frames (rest pose only" in msg
    from smplmocap.pipeline import load_trial

    trial = load_trial(p, rest_if_empty=True)
    assert trial.smpl is not None and trial.smpl.num_frames == 1


# --------------------------------------------------------------------------------------------
# Frame Time: the frame-rate limit
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["1e-300", "5e-324", "0.0000999", "1e-5"])
def test_frame_time_above_the_rate_limit_is_refused(tmp_path, capsys, value):
    text, line = _with_frame_time(_bvh_text(), value)
    with pytest.raises(BVHParseError) as e:
        read_bvh(text)
    assert e.value.line == line and f"'Frame Time: {value}'" in str(e.value)
    assert f"{MAX_FPS:,.0f}" in str(e.value)
    p = tmp_path / "fast.bvh"
    p.write_text(text)
    for cmd in (["info", p], ["convert", p, "-o", tmp_path / "o.npz"]):
        msg = _one_line(capsys, cmd)
        assert f"error: {p}:{line}: 'Frame Time: {value}'" in msg and "10,000" in msg, msg
        assert "overflow" not in msg


def test_frame_time_at_the_limit_is_read(tmp_path):
    text, _ = _with_frame_time(_bvh_text(), "0.0001")
    bvh = read_bvh(text)
    assert bvh.fps == pytest.approx(MAX_FPS)


@pytest.mark.parametrize("value", ["0", "-0.01", "nan", "inf", "fast"])
def test_frame_time_not_positive_is_still_refused(value):
    text, line = _with_frame_time(_bvh_text(), value)
    with pytest.raises(BVHParseError, match="must be a positive number of seconds") as e:
        read_bvh(text)
    assert e.value.line == line


# --------------------------------------------------------------------------------------------
# two joints of one name
# --------------------------------------------------------------------------------------------


def _line_of(text: str, needle: str, start: int = 0) -> int:
    """1-based number of the first line from index ``start`` that contains ``needle``."""
    lines = text.splitlines()
    return next(i for i in range(start, len(lines)) if needle in lines[i]) + 1


def test_duplicate_joint_name_is_refused_at_the_second():
    text = _bvh_text()
    dup = text.replace("JOINT right_shoulder", "JOINT left_shoulder")
    first = _line_of(dup, "JOINT left_shoulder")
    second = _line_of(dup, "JOINT left_shoulder", first)
    with pytest.raises(BVHParseError) as e:
        read_bvh(dup)
    assert e.value.line == second > first
    assert "'left_shoulder'" in str(e.value) and f"line {first}" in str(e.value)
    # the root's name too, and names that differ only in case are two names
    root = text.replace("JOINT left_hip", "JOINT pelvis")
    with pytest.raises(BVHParseError, match="'pelvis' is used twice"):
        read_bvh(root)
    assert read_bvh(text.replace("JOINT left_hip", "JOINT Pelvis")).names[1] == "Pelvis"


def test_duplicate_mixamo_name_real_file(tmp_path, capsys):
    src = SHARED_DATA / "bvh" / "mixamo_test_freebvh.bvh"
    if not src.is_file():
        pytest.skip(f"shared BVH data not found at {src}")
    dup = src.read_text().replace("JOINT mixamorig:LeftArm", "JOINT mixamorig:RightArm", 1)
    first = _line_of(dup, "JOINT mixamorig:RightArm")
    second = _line_of(dup, "JOINT mixamorig:RightArm", first)
    p = tmp_path / "dup.bvh"
    p.write_text(dup)
    for cmd in (["info", p], ["convert", p, "-o", tmp_path / "o.npz"]):
        msg = _one_line(capsys, cmd)
        assert f"error: {p}:{second}: joint name 'mixamorig:RightArm' is used twice" in msg, msg
        assert f"line {first}" in msg


# --------------------------------------------------------------------------------------------
# numbers: the README's limit for ASF/AMC/BVH (ASCII, finite, magnitude at most 1e9)
# --------------------------------------------------------------------------------------------


def _first_frame_value(text: str, value: str, column: int = 0) -> tuple[str, int]:
    """``text`` with value ``column`` of its first frame line replaced, and that line's number."""
    lines, m = _motion_lines(text)
    toks = lines[m + 3].split()
    toks[column] = value
    lines[m + 3] = " ".join(toks)
    return "\n".join(lines) + "\n", m + 4


@pytest.mark.parametrize("value", ["1e300", "-2e9", "1_000", "\u0661\u0662", "\uff11"])
@pytest.mark.parametrize("column", [0, 5])  # the root's Xposition, a rotation
def test_frame_values_beyond_the_number_limit(tmp_path, capsys, value, column):
    text, line = _first_frame_value(_bvh_text(), value, column)
    with pytest.raises(BVHParseError) as e:
        read_bvh(text)
    assert e.value.line == line
    p = tmp_path / "big.bvh"
    p.write_text(text, encoding="utf-8")
    msg = _one_line(capsys, ["convert", p, "-o", tmp_path / "o.npz"])
    assert msg.startswith(f"smplmocap convert: error: {p}:{line}: ")
    assert not (tmp_path / "o.npz").exists()


def test_frame_value_at_the_limit_is_read():
    text, _ = _first_frame_value(_bvh_text(), "-1e9", 5)
    assert read_bvh(text).values[0, 5] == -1e9


@pytest.mark.parametrize("value", ["1e300", "1_0", "\u0661"])
def test_offsets_beyond_the_number_limit(value):
    text = _bvh_text()
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().startswith("OFFSET") and i > 3)
    toks = lines[k].split()
    lines[k] = "\t" + " ".join(["OFFSET", value] + toks[2:])
    with pytest.raises(BVHParseError) as e:
        read_bvh("\n".join(lines) + "\n")
    assert e.value.line == k + 1


@pytest.mark.parametrize("value, words", [("2000000", "more than the 1,000,000"),
                                          ("1_0", "bad 'Frames:'"), ("\u0661", "bad 'Frames:'")])  # fmt: skip
def test_frames_count_limits(value, words):
    lines, m = _motion_lines(_bvh_text())
    lines[m + 1] = f"Frames: {value}"
    with pytest.raises(BVHParseError, match=words) as e:
        read_bvh("\n".join(lines) + "\n")
    assert e.value.line == m + 2
