"""Frame selection and resampling used by every exporter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_export_support import tiny_motion

from smplmocap.export import ExportError, frame_indices, parse_frames, resample_motion


@pytest.mark.parametrize(
    "spec, expected",
    [(None, list(range(10))), ("", list(range(10))), ("3:", list(range(3, 10))), (":4", [0, 1, 2, 3]),
     ("1:9:3", [1, 4, 7]), ("::5", [0, 5]), ("-2:", [8, 9]), ("7", [7]), ("-1", [9]), (slice(2, 4), [2, 3])],
)  # fmt: skip
def test_frame_indices_follow_python_slices(spec, expected):
    assert frame_indices(spec, 10).tolist() == expected


@pytest.mark.parametrize("spec", ["1:2:3:4", "a:b", "1.5:3", "0:5:0", "0:5:-1"])
def test_bad_frame_specs(spec):
    with pytest.raises(ExportError, match="frames"):
        parse_frames(spec)


def test_empty_selection():
    with pytest.raises(ExportError, match="select no frame of the 10"):
        frame_indices("20:30", 10)


def _angle_between(a, b):
    return np.linalg.norm(
        (
            Rotation.from_rotvec(a.reshape(-1, 3)).inv() * Rotation.from_rotvec(b.reshape(-1, 3))
        ).as_rotvec(),
        axis=-1,
    )


def _smpl_motion(frames):
    """tiny_motion as the SMPLMotion resample_motion takes."""
    from smplmocap.body.smpl_motion import SMPLMotion

    m = tiny_motion(frames)
    return SMPLMotion(pose=m.pose, trans=m.trans, betas=m.betas, fps=m.fps)


def test_resample_down_hits_the_original_keys():
    m = _smpl_motion(13)
    r = resample_motion(m, 60.0)
    assert r.fps == 60.0 and r.pose.shape == (7, 24, 3)
    assert _angle_between(r.pose, m.pose[::2]).max() < 1e-5
    assert np.allclose(r.trans, m.trans[::2], atol=1e-6)
    assert resample_motion(m, 120.0) is m


def test_resample_up_puts_midpoints_halfway():
    m = _smpl_motion(5)
    r = resample_motion(m, 240.0)
    assert r.pose.shape[0] == 9
    mid, a, b = r.pose[1::2], m.pose[:-1], m.pose[1:]
    # a slerp midpoint is equally far (in angle) from both ends, half the total
    assert np.allclose(_angle_between(a, mid), _angle_between(mid, b), atol=1e-5)
    assert np.allclose(_angle_between(a, mid) * 2, _angle_between(a, b), atol=1e-5)
    assert np.allclose(r.trans[1::2], 0.5 * (m.trans[:-1] + m.trans[1:]), atol=1e-6)


def test_resample_rejects_bad_fps():
    with pytest.raises(ExportError, match="fps must be positive"):
        resample_motion(_smpl_motion(3), 0)
