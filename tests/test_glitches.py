"""Capture glitches (smplmocap.capture.glitches): synthetic glitches inserted into the bundled 07_05 walk
are found exactly where they were put, listed by fidelity() and ``smplmocap info``, and repaired by
``convert --despike``; the shared trials add real glitches (CMU thumbs) for breadth."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import TRIALS, require_module, trial_paths
from scipy.spatial.transform import Rotation

import smplmocap
from smplmocap.asf_amc import write_amc
from smplmocap.capture.fk import forward_kinematics
from smplmocap.capture.glitches import by_bone, despike, find_glitches, limit_per_frame
from smplmocap.cli import main

t3d_quat = require_module("transforms3d.quaternions", "pip install transforms3d (test extra)")


def walk():
    asf, amc, _ = trial_paths("07_05")
    return smplmocap.load(asf, amc)


def with_glitches(motion, spans):
    """A copy of ``motion`` with, per (bone, first, last, degrees), that bone's first rotation
    channel turned by ``degrees`` on frames first..last (a marker swap, as a solver shows it)."""
    ch = motion.channels.copy()
    rig = motion.rig
    for bone, first, last, deg in spans:
        b = rig.index(bone)
        col = rig.channel_slices[b].start + [c.startswith("r") for c in rig.channels[b]].index(True)
        ch[first : last + 1, col] += deg
    return motion.with_channels(ch)


SPANS = [("lhand", 200, 202, 150.0), ("rfemur", 300, 300, 150.0), ("lradius", 100, 100, 120.0)]


def _rel_quats(motion, bone):
    """(F, 4) w x y z of the bone's rotation relative to its parent, through transforms3d."""
    rig = motion.rig
    W = forward_kinematics(motion).glob_rotmats
    b = rig.index(bone)
    rel = np.einsum("fji,fjk->fik", W[:, rig.parents[b]], W[:, b])
    return np.array([t3d_quat.mat2quat(m) for m in rel])


def _angle_deg(qa, qb):
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=-1)), 0, 1)))


def test_the_bundled_walk_is_clean_and_inserted_glitches_are_found_where_they_are():
    motion = walk()
    assert find_glitches(motion) == ()
    bad = with_glitches(motion, SPANS)
    found = find_glitches(bad)
    got = sorted((g.bone, g.first, g.last) for g in found)
    assert got == sorted((b, f, la) for b, f, la, _ in SPANS)
    for g in found:
        assert 100.0 <= g.peak <= 180.0


def test_the_limit_is_a_speed_scaled_by_the_capture_rate():
    assert limit_per_frame(120.0) == pytest.approx(90.0)
    assert limit_per_frame(240.0) == pytest.approx(45.0)
    motion = walk()
    bad = with_glitches(motion, [("lhand", 200, 200, 60.0)])  # 60 deg per frame
    assert find_glitches(bad) == ()  # at 120 Hz within the limit
    fast = replace(bad, fps=240.0)  # the same frames, twice as fast: 14,400 deg/s
    assert [(g.bone, g.first) for g in find_glitches(fast)] == [("lhand", 200)]


def test_despike_replaces_only_the_glitch_frames_and_brings_back_the_motion():
    motion = walk()
    bad = with_glitches(motion, SPANS)
    fixed, repaired = despike(bad)
    assert sorted((g.bone, g.first, g.last) for g in repaired) == sorted(
        (b, f, la) for b, f, la, _ in SPANS
    )
    assert find_glitches(fixed) == ()
    changed = np.flatnonzero(np.any(fixed.channels != bad.channels, axis=1))
    assert set(changed) <= {f for _, a, b, _ in SPANS for f in range(a, b + 1)}
    for bone, first, last, _ in SPANS:
        q_true, q_fixed = _rel_quats(motion, bone), _rel_quats(fixed, bone)
        err = _angle_deg(q_true[first : last + 1], q_fixed[first : last + 1])
        assert err.max() < 3.0, (bone, err)  # a walk is smooth over a few frames
    # a bone with three rotation channels gets the slerp of its clean neighbours, exactly
    q = _rel_quats(fixed, "rfemur")
    qa, qb = q[299], q[301]
    qb = qb if np.dot(qa, qb) >= 0 else -qb
    half = (qa + qb) / np.linalg.norm(qa + qb)  # slerp at t = 1/2, by hand
    assert _angle_deg(q[300], half) < 1e-6


def test_despike_keeps_what_a_bvh_reader_attached():
    bad = with_glitches(walk(), SPANS[:1])
    bad = replace(bad, unit="cm", rest_is_t_pose=False)  # what a reader found out
    fixed, repaired = despike(bad)
    assert fixed.unit == "cm" and not fixed.rest_is_t_pose and len(repaired) == 1


def test_fidelity_lists_the_glitches_per_bone():
    motion = walk()
    bad = with_glitches(motion, SPANS)
    rep = smplmocap.fidelity(bad, smplmocap.retarget(bad), smplmocap.SMPLModel.load())
    per_bone = by_bone(rep.glitches)
    assert {b: [(g.first, g.last) for g in gs] for b, gs in per_bone.items()} == {
        "lhand": [(200, 202)], "rfemur": [(300, 300)], "lradius": [(100, 100)]
    }
    assert "glitches=3" in repr(rep)
    clean = smplmocap.fidelity(motion, smplmocap.retarget(motion),
                               smplmocap.SMPLModel.load())  # fmt: skip
    assert clean.glitches == ()


def _glitched_files(tmp_path):
    asf, _, _ = trial_paths("07_05")
    bad = with_glitches(walk(), SPANS)
    amc = write_amc(tmp_path / "bad.amc", bad.skeleton, bad)
    return asf, amc


def test_info_lists_glitches_per_bone_with_file_frame_numbers(tmp_path, capsys):
    asf, amc = _glitched_files(tmp_path)
    assert main(["info", str(asf), str(amc)]) == 0
    out = capsys.readouterr().out
    assert "glitches      3 span(s), 5 frame(s)" in out
    # AMC frames are numbered from 1: index 200 is frame 201
    assert "  lhand: 201-203 (" in out and "  rfemur: 301 (" in out and "  lradius: 101 (" in out
    assert main(["info", "--json", str(asf), str(amc)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {(g["bone"], g["first_frame"], g["last_frame"]) for g in info["glitches"]} == {
        ("lhand", 201, 203), ("rfemur", 301, 301), ("lradius", 101, 101)
    }
    asf, amc, _ = trial_paths("07_05")
    assert main(["info", str(asf), str(amc)]) == 0
    assert "glitches      none" in capsys.readouterr().out


def test_convert_despike_is_off_by_default_and_reports_what_it_changed(tmp_path, capsys):
    asf, amc = _glitched_files(tmp_path)
    plain, fixed = tmp_path / "plain.npz", tmp_path / "fixed.npz"
    assert main(["convert", str(asf), str(amc), "-o", str(plain)]) == 0
    assert "replaced" not in capsys.readouterr().err
    assert main(["convert", str(asf), str(amc), "-o", str(fixed), "--despike"]) == 0
    err = capsys.readouterr().err
    assert "--despike replaced 5 frame(s) in 3 glitch(es)" in err
    assert "lhand: 201-203" in err and "5 frame(s) despiked" in err
    with np.load(plain) as a, np.load(fixed) as b:
        pa, pb = a["poses"].reshape(-1, 24, 3), b["poses"].reshape(-1, 24, 3)
    differ = np.flatnonzero(np.abs(pa - pb).max(axis=(1, 2)) > 1e-6)
    assert set(differ) <= {100, 200, 201, 202, 300}  # the glitch frames, nothing else
    assert len(differ) >= 3
    # the despiked SMPL pose follows the clean walk there
    clean = tmp_path / "clean.npz"
    assert main(["convert", *map(str, trial_paths("07_05")[:2]), "-o", str(clean)]) == 0
    with np.load(clean) as c:
        pc = c["poses"].reshape(-1, 24, 3)
    for f in differ:
        ra = Rotation.from_rotvec(pb[f]) * Rotation.from_rotvec(pc[f]).inv()
        rb = Rotation.from_rotvec(pa[f]) * Rotation.from_rotvec(pc[f]).inv()
        assert np.degrees(ra.magnitude()).max() < np.degrees(rb.magnitude()).max()


def test_batch_convert_counts_the_despiked_frames(tmp_path, capsys):
    asf, amc = _glitched_files(tmp_path)
    src = tmp_path / "in" / "07"
    src.mkdir(parents=True)
    (src / "07.asf").write_bytes(asf.read_bytes())
    (src / "07_01.amc").write_bytes(amc.read_bytes())
    out = tmp_path / "out"
    assert main(["convert", "--batch", str(tmp_path / "in"), "-o", str(out), "--despike",
                 "--no-progress"]) == 0  # fmt: skip
    assert "--despike replaced 5 frame(s) in 1 trial(s)" in capsys.readouterr().err


# ------------------------------------------------------------------------------ shared data


@pytest.mark.parametrize("name", sorted(TRIALS))
def test_shared_trials_real_and_inserted_glitches(name):
    asf, amc, _ = trial_paths(name)
    motion = smplmocap.load(asf, amc)
    real = find_glitches(motion)
    if name == "131_04":  # its right thumb flips by ~180 degrees for a few frames, three times
        assert {g.bone for g in real} == {"rthumb"} and len(real) == 3
    mid = motion.num_frames // 2
    bad = with_glitches(motion, [("lhumerus", mid, mid + 1, 150.0)])
    found = find_glitches(bad)
    assert ("lhumerus", mid, mid + 1) in {(g.bone, g.first, g.last) for g in found}
    fixed, repaired = despike(bad)
    assert len(repaired) == len(real) + 1
    assert find_glitches(fixed) == ()
    q_true, q_fixed = _rel_quats(motion, "lhumerus"), _rel_quats(fixed, "lhumerus")
    assert _angle_deg(q_true[mid : mid + 2], q_fixed[mid : mid + 2]).max() < 10.0


def test_a_bvh_capture_real_and_inserted_glitches(shared_data, tmp_path, capsys):
    from smplmocap.pipeline import read_motion

    path = shared_data / "bvh" / "cmu_cgspeed_example.bvh"
    motion = read_motion(path, None)
    real = find_glitches(motion)
    assert [g.bone for g in real] == ["RThumb"]  # the right thumb flips for a fifth of a second
    bad = with_glitches(motion, [("LeftForeArm", 100, 101, 150.0)])
    assert ("LeftForeArm", 100, 101) in {(g.bone, g.first, g.last) for g in find_glitches(bad)}
    fixed, repaired = despike(bad)
    assert len(repaired) == 2 and find_glitches(fixed) == ()
    assert despike(motion)[0].source is motion.source  # what the reader found is kept
    q_true, q_fixed = _rel_quats(motion, "LeftForeArm"), _rel_quats(fixed, "LeftForeArm")
    assert _angle_deg(q_true[100:102], q_fixed[100:102]).max() < 10.0
    out = tmp_path / "cg.npz"
    assert main(["convert", str(path), "-o", str(out), "--despike"]) == 0
    assert "RThumb: " in capsys.readouterr().err
