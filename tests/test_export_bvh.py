"""BVH export and reader: hand-computed files, round trips against reference forward kinematics,
the real trial against SMPLModel.forward, parse errors with file and line."""

from __future__ import annotations

import numpy as np
import pytest
from test_export_support import REF_NAMES, REF_PARENTS, TinyModel, real_motion, tiny_motion

from smplmocap.errors import OutputExistsError
from smplmocap.export import (
    BVHParseError,
    ExportError,
    bvh_joint_positions,
    bvh_text,
    export_bvh,
    read_bvh,
)

U_Z = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)

HAND = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT a
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT b
    {
      OFFSET 0 1 0
      CHANNELS 3 Xrotation Zrotation Yrotation
      End Site
      {
        OFFSET 0 0 2
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 90 90 0 0 0 0
"""


def test_reader_hand_computed_positions():
    """Frame 1: root at (1,2,3) turned 90 deg about Z; joint a has R = Rz(90) Rx(90) (left to right)."""
    bvh = read_bvh(HAND)
    assert bvh.names == ("hips", "a", "b")
    assert bvh.parents.tolist() == [-1, 0, 1]
    assert bvh.frame_time == 0.5 and bvh.num_frames == 2
    assert np.allclose(bvh.end_sites[2], [0, 0, 2]) and np.isnan(bvh.end_sites[0, 0])
    pos = bvh_joint_positions(bvh)
    assert np.allclose(pos[0], [[1, 2, 3], [2, 2, 3], [2, 3, 3]])
    # frame 1: a = root + Rz(90)(1,0,0) = (1,3,3); b = a + Rz(90) Rz(90) Rx(90) (0,1,0)
    #   Rx(90)(0,1,0) = (0,0,1); Rz(90)(0,0,1) = (0,0,1); Rz(90)(0,0,1) = (0,0,1) -> b = (1,3,4)
    assert np.allclose(pos[1], [[1, 2, 3], [1, 3, 3], [1, 3, 4]], atol=1e-12)


def test_reader_respects_channel_order():
    """Same angles, X listed before Z: R = Rx(90) Rz(90) sends (0,1,0) to (-1,0,0) instead."""
    text = HAND.replace("1 2 3 90 0 0 90 90 0 0 0 0", "0 0 0 0 0 0 90 90 0 0 0 0").replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Xrotation Zrotation Yrotation", 1
    )
    pos = bvh_joint_positions(read_bvh(text))
    # a at (1,0,0), R_a = Rx(90) Rz(90); b = a + R_a (0,1,0) = (1,0,0) + (-1,0,0)
    assert np.allclose(pos[1, 2], [0, 0, 0], atol=1e-12)
    # and the ZX order of HAND gives a + Rz(90) Rx(90) (0,1,0) = (1,0,0) + (0,0,1)
    pos_zx = bvh_joint_positions(
        read_bvh(HAND.replace("1 2 3 90 0 0 90 90 0 0 0 0", "0 0 0 0 0 0 90 90 0 0 0 0"))
    )
    assert np.allclose(pos_zx[1, 2], [1, 0, 1], atol=1e-12)


@pytest.fixture(scope="module")
def tiny():
    return TinyModel(), tiny_motion(15)


@pytest.mark.parametrize("units, scale", [("m", 1.0), ("cm", 100.0)])
@pytest.mark.parametrize("up", ["y", "z"])
def test_round_trip_tiny(tmp_path, tiny, units, scale, up):
    model, motion = tiny
    p = export_bvh(motion, model, tmp_path / "t.bvh", units=units, up=up)
    bvh = read_bvh(p)
    assert set(bvh.names) == set(REF_NAMES)
    order = [bvh.index(n) for n in REF_NAMES]
    assert [bvh.parents[i] for i in order[1:]] == [order[p] for p in REF_PARENTS[1:]]
    ref = model.forward(motion.pose, motion.betas, motion.trans).joints  # (F, 24, 3) metres Y-up
    if up == "z":
        ref = ref @ U_Z.T
    got = bvh_joint_positions(bvh)[:, order] / scale
    assert np.abs(got - ref).max() < 1e-4
    # offsets are the rest bones for the motion's betas, in the requested unit
    rest = model.rest_joints(motion.betas) @ (U_Z.T if up == "z" else np.eye(3))
    for j in range(1, 24):
        assert np.allclose(bvh.offsets[order[j]] / scale, rest[j] - rest[REF_PARENTS[j]], atol=2e-6)


def test_header_states_order_units_and_frame_time(tiny):
    model, motion = tiny
    text = bvh_text(motion, model, frames="3:12:2")
    lines = text.splitlines()
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT pelvis"
    assert (
        lines[4].strip() == "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    )
    assert sum(ln.strip() == "CHANNELS 3 Zrotation Xrotation Yrotation" for ln in lines) == 23
    assert "Frames: 5" in lines
    # every 2nd frame of a 120 Hz motion: the frames are 2/120 s apart, so the file plays in time
    assert "Frame Time: 0.0166666667" in lines
    assert sum("End Site" in ln for ln in lines) == 5  # feet, head, hands
    bvh = read_bvh(text)
    assert bvh.values.shape == (5, 6 + 23 * 3)
    assert bvh.fps == pytest.approx(60, rel=1e-8)
    assert "Frame Time: 0.0083333333" in bvh_text(motion, model, frames="3:12").splitlines()


def test_frames_selection_round_trip(tiny):
    model, motion = tiny
    bvh = read_bvh(bvh_text(motion, model, frames="3:12:2"))
    order = [bvh.index(n) for n in REF_NAMES]
    ref = model.forward(motion.pose[3:12:2], motion.betas, motion.trans[3:12:2]).joints
    assert np.abs(bvh_joint_positions(bvh)[:, order] - ref).max() < 1e-4


def test_gimbal_lock_frames_round_trip():
    """x = +-90 degrees in ZXY is the singular case; the written angles must still compose to R."""
    model = TinyModel()
    motion = tiny_motion(4)
    from dataclasses import replace

    pose = np.zeros_like(motion.pose)
    pose[:, :, 0] = np.pi / 2  # every joint +90 deg about X
    pose[1, :, 0] = -np.pi / 2
    pose[2, :, 1] = 0.3
    m2 = replace(motion, pose=pose)
    bvh = read_bvh(bvh_text(m2, model))
    order = [bvh.index(n) for n in REF_NAMES]
    ref = model.forward(pose, m2.betas, m2.trans).joints
    assert np.abs(bvh_joint_positions(bvh)[:, order] - ref).max() < 1e-4


def test_real_trial_round_trip_against_smpl_forward(tmp_path):
    motion, model = real_motion("07_05", 300)
    p = export_bvh(motion, model, tmp_path / "07_05.bvh", units="cm")
    bvh = read_bvh(p)
    from smplmocap.smpl_model import SMPL_JOINT_NAMES

    order = [bvh.index(n) for n in SMPL_JOINT_NAMES]
    ours = np.asarray(model.forward(motion.pose, motion.betas, motion.trans).joints, np.float64)
    got = bvh_joint_positions(bvh)[:, order] / 100.0
    assert got.shape == ours.shape == (300, 24, 3)
    err = np.abs(got - ours).max()
    assert err < 1e-4, err


def test_export_refuses_overwrite_and_bad_args(tmp_path, tiny):
    model, motion = tiny
    p = tmp_path / "t.bvh"
    p.write_text("keep")
    with pytest.raises(OutputExistsError):
        export_bvh(motion, model, p)
    assert p.read_text() == "keep"
    export_bvh(motion, model, p, overwrite=True)
    assert read_bvh(p).num_frames == 15
    with pytest.raises(ExportError, match="'m' or 'cm'"):
        export_bvh(motion, model, tmp_path / "u.bvh", units="mm")
    with pytest.raises(ExportError, match="end in .bvh"):
        export_bvh(motion, model, tmp_path / "u.txt")
    (tmp_path / "d.bvh").mkdir()
    with pytest.raises(ExportError, match="directory"):
        export_bvh(motion, model, tmp_path / "d.bvh", overwrite=True)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.bvh", "t.bvh"]


@pytest.mark.parametrize(
    "edit, line, match",
    [
        (("OFFSET 1 0 0", "OFFSET 1 0"), 8, "expected 3 numbers"),
        (("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Wrotation Yrotation"), 9, "unknown channel"),
        (("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 4 Xrotation Zrotation Yrotation"), 13, "lists 3"),
        (("1 2 3 90 0 0 90 90 0 0 0 0", "1 2 3 90 0 0 90 90 0 0 0"), 25, "has 11 values"),
        (("Frames: 2", "Frames: 3"), 25, "only 2 frame lines"),
        (("HIERARCHY", "HIERARCH"), 1, "HIERARCHY"),
        (("1 2 3 0 0", "1 2 x 0 0"), 24, "non-numeric"),
    ],
)  # fmt: skip
def test_parse_errors_name_file_and_line(tmp_path, edit, line, match):
    p = tmp_path / "bad.bvh"
    p.write_text(HAND.replace(*edit, 1))
    with pytest.raises(BVHParseError, match=match) as ei:
        read_bvh(p)
    assert str(ei.value).startswith(f"{p}:{line}:"), str(ei.value)


def test_unbalanced_hierarchy(tmp_path):
    p = tmp_path / "cut.bvh"
    p.write_text(HAND.split("MOTION")[0].rsplit("}", 1)[0])
    with pytest.raises(BVHParseError, match="missing '}'"):
        read_bvh(p)
