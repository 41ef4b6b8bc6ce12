"""Tests of smplmocap.view.controls with no window: the playback clock and the HUD text."""

from __future__ import annotations

import numpy as np

from smplmocap.view.controls import Playback, ViewerState, hud_lines
from smplmocap.view.scene import MotionSequence


def test_playback_real_time_and_frame_skipping():
    pb = Playback(517, 120.0)
    assert pb.frame == 0
    pb.advance(0.5, 1.0, loop=True)  # half a second of wall time = 60 capture frames
    assert pb.frame == 60
    pb.advance(1 / 30, 1.0, loop=True)  # a slow 30 fps draw skips 4 frames, not slower motion
    assert pb.frame == 64
    pb.advance(0.25, 0.125, loop=True)  # x0.125
    assert pb.frame == 67  # 64 + floor(0.25 * 0.125 * 120 = 3.75)
    pb.seek(500)
    pb.advance(0.5, 1.0, loop=True)  # wraps around: 500 + 60 - 517 = 43
    assert pb.frame == 43
    pb.seek(500)
    assert pb.advance(0.5, 8.0, loop=False) is False  # stops at the end without loop
    assert pb.frame == 516
    assert pb.seek(-5) == 0 and pb.seek(10_000) == 516


def test_hud_lines_name_files_body_frame_and_flags():
    pts = np.zeros((240, 2, 3), np.float32)
    pts[:, 1, 1] = 1.0
    seq = MotionSequence(skeleton_positions=pts, skeleton_parents=[-1, 0], fps=120.0)
    st = ViewerState(frame=119, playing=False, speed=0.5, loop=False, follow=True)
    lines = hud_lines(st, seq, asf_name="a.asf", amc_name="b.amc", model_name="SMPL",
                      message="no body: " + "bone x is missing; " * 40, render_fps=59.94)  # fmt: skip
    assert lines[0] == "b.amc | a.asf | skeleton only"
    assert lines[1].startswith("frame 120/240     0.99 s / 2.00 s   speed x0.5    59.9 fps   paused follow")
    assert lines[2].startswith("no body: ") and lines[-1] == "..." and len(lines) == 2 + 4 + 1
    assert max(len(x) for x in lines[2:]) <= 110
