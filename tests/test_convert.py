"""``smplmocap convert`` and the ``.npz`` layout: round trips, Z-up, batch, interruption."""

from __future__ import annotations

import functools
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, trial_paths

import smplmocap
from smplmocap.body.smpl_motion import Y_TO_Z, SMPLMotion, load_npz
from smplmocap.cli import main
from smplmocap.errors import ModelFormatError
from smplmocap.imitator import Imitator, smpl_joints
from smplmocap.smpl_model import SMPLModel


@functools.lru_cache(maxsize=1)
def body() -> SMPLModel:
    return SMPLModel.load()


def _convert(*argv) -> int:
    return main(["convert", *map(str, argv)])


# --------------------------------------------------------------------------------------------
# Single trial
# --------------------------------------------------------------------------------------------


def test_convert_writes_amass_layout_and_round_trips(tmp_path):
    asf, amc, n = trial_paths("07_05")
    out = tmp_path / "07_05.npz"
    assert _convert(asf, amc, "-o", out) == 0
    with np.load(out) as d:
        assert d["poses"].shape == (n, 72) and d["poses"].dtype == np.float32
        assert d["trans"].shape == (n, 3) and d["trans"].dtype == np.float32
        assert d["betas"].shape == (10,)
        assert float(d["mocap_framerate"]) == 120.0
        assert str(d["gender"]) == "neutral"
        assert str(d["source_asf"]) == asf.name and str(d["source_amc"]) == amc.name
        assert str(d["smplmocap_version"]) == smplmocap.__version__
    # load_npz -> SMPL forward gives the same joints as the in-memory result
    motion = smplmocap.load(asf, amc)
    mem = smplmocap.retarget(motion, body())  # grounded, as convert does by default
    raw = Imitator(motion.skeleton, body()).retarget(motion)
    # grounding moves the whole trial by one vertical offset and changes nothing else
    np.testing.assert_array_equal(mem.pose, raw.pose)
    shift = np.asarray(mem.trans, np.float64) - raw.trans
    np.testing.assert_allclose(shift, [[0.0, mem.extra["ground_offset"], 0.0]] * n, atol=1e-6)
    assert 0 < abs(mem.extra["ground_offset"]) < 0.05
    back = load_npz(out)
    assert back.up == "y" and back.fps == 120.0 and back.num_frames == n
    frames = np.arange(0, n, 10)
    ref = body().forward(mem.pose[frames], mem.betas, mem.trans[frames]).joints
    got = body().forward(back.pose[frames], back.betas, back.trans[frames]).joints
    np.testing.assert_allclose(got, ref, atol=1e-6)
    # and the whole trial through the cheap joint chain
    np.testing.assert_allclose(
        smpl_joints(body(), back.pose, back.betas, back.trans),
        smpl_joints(body(), mem.pose, mem.betas, mem.trans),
        atol=1e-6,
    )


def test_up_z_rotated_back_gives_the_same_joints(tmp_path):
    asf, amc, n = trial_paths("07_05")
    y, z = tmp_path / "y.npz", tmp_path / "z.npz"
    assert _convert(asf, amc, "-o", y) == 0
    assert _convert(asf, amc, "-o", z, "--up", "z") == 0
    my, mz = load_npz(y), load_npz(z)
    assert mz.up == "z"
    np.testing.assert_array_equal(mz.pose[:, 1:], my.pose[:, 1:])  # only the root changes
    frames = np.arange(0, n, 12)
    jy = body().forward(my.pose[frames], my.betas, my.trans[frames]).joints.astype(np.float64)
    jz = body().forward(mz.pose[frames], mz.betas, mz.trans[frames]).joints.astype(np.float64)
    # Z-up body = the Y-up body turned by +90 degrees about X: (x, y, z) -> (x, -z, y)
    np.testing.assert_allclose(jz, jy @ Y_TO_Z.T, atol=2e-5)
    assert np.median(jz[..., 2]) > 0.5 and abs(np.median(jz[..., 1])) < 2.0  # standing up in z
    # rotated back by the loader
    back = load_npz(z, up="y")
    jb = body().forward(back.pose[frames], back.betas, back.trans[frames]).joints
    np.testing.assert_allclose(jb, jy, atol=2e-5)


def test_frame_rate_key_variants_and_smplh_poses(tmp_path):
    F = 4
    rng = np.random.default_rng(0)
    p = tmp_path / "amass.npz"
    np.savez(p, poses=rng.normal(0, 0.2, (F, 156)).astype(np.float32), trans=np.zeros((F, 3)),
             betas=np.zeros(16), gender=np.array("female"), mocap_frame_rate=np.array(60.0))  # fmt: skip
    m = load_npz(p)
    assert m.fps == 60.0 and m.gender == "female" and m.up == "z"  # AMASS files are Z-up
    # the whole SMPL+H pose is kept (52 joints), as AMASS stores it
    assert m.layout == "smplh" and m.family.name == "smplh" and m.pose.shape == (F, 52, 3)
    np.testing.assert_array_equal(m.poses, np.load(p)["poses"])
    p2 = tmp_path / "old.npz"
    np.savez(p2, poses=np.zeros((F, 72)), trans=np.zeros((F, 3)), mocap_framerate=np.array(30.0))
    assert load_npz(p2).fps == 30.0
    bad = tmp_path / "bad.npz"
    np.savez(bad, trans=np.zeros((F, 3)))
    with pytest.raises(ModelFormatError, match="poses"):
        load_npz(bad)
    with pytest.raises(FileNotFoundError):
        load_npz(tmp_path / "none.npz")


def test_smpl_motion_to_up_needs_the_pelvis():
    m = SMPLMotion(pose=np.zeros((2, 24, 3)), trans=np.zeros((2, 3)), betas=np.zeros(10))
    with pytest.raises(ValueError, match="pelvis"):
        m.to_up("z")
    z = m.to_up("z", model=body())
    assert z.up == "z" and z.to_up("y").up == "y"


@pytest.mark.parametrize("joints,family", [(24, "smpl"), (52, "smplh"), (55, "smplx")])
def test_smpl_motion_holds_every_family(joints, family):
    rng = np.random.default_rng(joints)
    pose = rng.normal(size=(3, joints, 3))
    m = SMPLMotion(pose=pose.reshape(3, -1), trans=np.zeros((3, 3)), betas=np.zeros(16))
    assert m.family.name == family and m.num_joints == joints
    np.testing.assert_array_equal(m.poses, pose.reshape(3, 3 * joints).astype(np.float32))
    assert repr(m).startswith(f"SMPLMotion({m.family.label}, 3 frames")


def test_smpl_motion_refuses_other_joint_counts_and_stray_expression():
    with pytest.raises(ValueError, match="J = 24"):
        SMPLMotion(pose=np.zeros((2, 23, 3)), trans=np.zeros((2, 3)), betas=np.zeros(10))
    with pytest.raises(ValueError, match="SMPL-X"):
        SMPLMotion(pose=np.zeros((2, 24, 3)), trans=np.zeros((2, 3)), betas=np.zeros(10),
                   expression=np.zeros((2, 10)))
    with pytest.raises(ValueError, match=r"\(2, E\)"):
        SMPLMotion(pose=np.zeros((2, 55, 3)), trans=np.zeros((2, 3)), betas=np.zeros(10),
                   expression=np.zeros((3, 10)))


def test_convert_refuses_to_overwrite_and_options(tmp_path, capsys):
    asf, amc, _n = trial_paths("07_05")
    out = tmp_path / "o.npz"
    assert _convert(asf, amc, "-o", out, "--no-fit-shape", "--fps", "60") == 0
    d = load_npz(out)
    assert not d.betas.any() and d.fps == 60.0
    before = out.read_bytes()
    assert _convert(asf, amc, "-o", out) == 1
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert _convert(asf, amc, "-o", out, "--overwrite") == 0
    assert load_npz(out).betas.any()
    # --scale: translation is in metres of the given scale
    s2 = tmp_path / "s2.npz"
    scale = 2 * 0.0254 / 0.45
    # (--no-ground: grounding adds one world-vertical offset, which a rigid offset in the root's
    # frame cannot describe; this test is about the translation's scale)
    assert _convert(asf, amc, "-o", s2, "--scale", scale, "--no-fit-shape", "--no-ground") == 0
    motion = smplmocap.load(asf, amc)
    root = smplmocap.forward_kinematics(motion.skeleton, motion, scale=scale).root_position
    t = load_npz(s2)
    pelvis = t.trans + t.rest_pelvis
    # the pelvis follows the (doubled) root up to a small constant offset in the root's frame
    assert (
        np.abs(
            np.linalg.norm(pelvis - root, axis=-1) - np.linalg.norm(pelvis - root, axis=-1).mean()
        ).max()
        < 1e-3
    )
    assert np.ptp(root[:, 2]) > 8.0  # a doubled walk covers twice the ground (4.2 m)
    assert abs(np.ptp(pelvis[:, 2]) - np.ptp(root[:, 2])) < 0.1
    assert _convert(asf, amc, "-o", tmp_path / "x.npz", "--scale", "-1") == 1  # a refused value
    assert not list(tmp_path.glob(".*"))  # no temporaries left


def test_convert_errors_are_readable(tmp_path, capsys):
    asf, amc, _ = trial_paths("07_05")
    assert _convert(tmp_path / "missing.asf", amc, "-o", tmp_path / "o.npz") == 1
    err = capsys.readouterr().err
    assert "missing.asf" in err and "Traceback" not in err
    renamed = tmp_path / "renamed.asf"
    renamed.write_text(
        asf.read_text()
        .replace("name lhand\n", "name lpaw\n")
        .replace(" lhand ", " lpaw ")
        .replace(" lhand\n", " lpaw\n")
    )
    fixed_amc = tmp_path / "m.amc"
    fixed_amc.write_text(amc.read_text().replace("\nlhand ", "\nlpaw "))
    assert _convert(renamed, fixed_amc, "-o", tmp_path / "o.npz") == 1
    err = capsys.readouterr().err
    assert "lhand" in err and "joint_map" in err and "Traceback" not in err
    assert not (tmp_path / "o.npz").exists()


# --------------------------------------------------------------------------------------------
# Batch
# --------------------------------------------------------------------------------------------


def _tree(root: Path) -> Path:
    """A CMU-layout tree of copies of the bundled trial: 07/07.asf + 07_05.amc, 09/09.asf +
    09_06.amc, 131 with the names the shared data uses (131-dance.asf beside 131_04-dance.amc),
    a broken AMC and an AMC without an ASF."""
    src = root / "in"
    asf, amc, _ = trial_paths("07_05")
    for subject, asf_name, amc_name in (
        ("07", "07.asf", "07_05.amc"),
        ("09", "09.asf", "09_06.amc"),
        ("131", "131-dance.asf", "131_04-dance.amc"),
    ):
        d = src / subject
        d.mkdir(parents=True, exist_ok=True)
        shutil.copy(asf, d / asf_name)
        shutil.copy(amc, d / amc_name)
    lines = (src / "07" / "07_05.amc").read_text().splitlines()
    (src / "07" / "07_99.amc").write_text(
        "\n".join(lines[:200] + ["lfemur 1.0 banana 3.0"] + lines[200:400]) + "\n"
    )
    (src / "99").mkdir()
    shutil.copy(src / "07" / "07_05.amc", src / "99" / "99_01.amc")
    return src


def test_batch_converts_good_trials_reports_bad_and_exits_nonzero(tmp_path, capsys):
    src = _tree(tmp_path)
    out = tmp_path / "out"
    assert _convert("--batch", src, "-o", out, "-j", "2") == 1
    err = capsys.readouterr().err
    good = [out / "07" / "07_05.npz", out / "09" / "09_06.npz", out / "131" / "131_04-dance.npz"]
    for p in good:
        assert load_npz(p).num_frames > 100
    assert not (out / "07" / "07_99.npz").exists() and not (out / "99" / "99_01.npz").exists()
    assert "3 converted" in err and "2 failed" in err
    assert "07_99.amc" in err and "banana" in err  # the parse error, with the file
    assert "99_01.amc" in err and "no ASF" in err
    # the same trial in memory gives the same numbers
    asf, amc, _ = trial_paths("07_05")
    motion = smplmocap.load(asf, amc)
    mem = Imitator(motion.skeleton, body()).retarget(motion)
    np.testing.assert_array_equal(load_npz(good[1]).pose, mem.pose)
    # a rerun skips what exists (and still reports the bad ones)
    mtimes = [p.stat().st_mtime_ns for p in good]
    assert _convert("--batch", src, "-o", out, "--no-progress") == 1
    err = capsys.readouterr().err
    assert "0 converted, 3 skipped" in err
    assert [p.stat().st_mtime_ns for p in good] == mtimes
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]


def test_batch_all_good_exits_zero_with_one_job(tmp_path, capsys):
    src = _tree(tmp_path)
    (src / "07" / "07_99.amc").unlink()
    shutil.rmtree(src / "99")
    out = tmp_path / "out"
    assert _convert("--batch", src, "-o", out, "-j", "1", "--up", "z") == 0
    assert "3 converted" in capsys.readouterr().err
    assert all(load_npz(p).up == "z" for p in out.rglob("*.npz"))


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _valid_outputs(out: Path) -> list[Path]:
    files = sorted(p for p in out.rglob("*") if p.is_file())
    for p in files:
        assert not p.name.startswith("."), f"partial file left: {p}"
        assert load_npz(p).num_frames > 0  # complete and readable
    return files


def _big_tree(root: Path, copies: int) -> Path:
    asf, amc, _ = trial_paths("135_06")
    d = root / "in" / "135"
    d.mkdir(parents=True)
    shutil.copy(asf, d / "135.asf")
    for i in range(copies):
        shutil.copy(amc, d / f"135_{i:02d}.amc")
    return root / "in"


def _popen_batch(src: Path, out: Path, jobs: int = 2) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "smplmocap", "convert", "--batch", str(src), "-o", str(out), "-j", str(jobs), "--no-progress"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip


@pytest.mark.slow
def test_killing_a_worker_leaves_no_partial_file(tmp_path):
    if not Path("/proc/self/task").is_dir():
        pytest.skip("needs /proc to find the worker processes")
    src = _big_tree(tmp_path, 8)
    out = tmp_path / "out"
    proc = _popen_batch(src, out)
    try:
        deadline = time.time() + 60
        workers: list[int] = []
        while time.time() < deadline and len(workers) < 2:
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert workers, "no worker processes appeared"
        while time.time() < deadline and not list(out.rglob("*.npz")):
            time.sleep(0.02)
        time.sleep(0.1)  # the workers are inside their next trials now
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    done = _valid_outputs(out)
    # the killed worker's trials were retried in a fresh pool: the batch still finished
    assert "worker process died" in err.decode()
    assert len(done) == 8, err.decode()
    assert proc.returncode == 0, err.decode()


@pytest.mark.slow
def test_interrupted_batch_leaves_no_partial_file_and_a_rerun_finishes(tmp_path):
    src = _big_tree(tmp_path, 8)
    out = tmp_path / "out"
    proc = _popen_batch(src, out)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list(out.rglob("*.npz")):
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)  # the whole batch dies at once, mid-write
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    partial = [p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")]
    for p in partial:
        assert load_npz(p).num_frames == 3261
    assert len(partial) < 8
    # a rerun removes leftover temporaries and finishes the rest
    assert main(["convert", "--batch", str(src), "-o", str(out), "-j", "2", "--no-progress"]) == 0
    assert len(_valid_outputs(out)) == 8


@pytest.mark.slow
def test_ctrl_c_stops_the_batch_cleanly(tmp_path):
    src = _big_tree(tmp_path, 8)
    out = tmp_path / "out"
    proc = _popen_batch(src, out)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list(out.rglob("*.npz")):
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err.decode()
    assert "Traceback" not in err.decode()
    assert len(_valid_outputs(out)) < 8


def test_find_asf_naming_rules(tmp_path):
    from smplmocap.commands.convert import discover, find_asf

    def touch(*names):
        for n in names:
            (tmp_path / n).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / n).write_text("")
        return [tmp_path / n for n in names]

    (amc,) = touch("07/07_05.amc")[:1]
    touch("07/07.asf", "07/07-old.asf")
    assert find_asf(amc) == tmp_path / "07" / "07.asf"  # CMU layout wins
    (amc2,) = touch("b/07_05-walk.amc")
    touch("b/07-walk.asf", "b/09-run.asf")
    assert find_asf(amc2) == tmp_path / "b" / "07-walk.asf"  # the subject's prefix
    (amc3,) = touch("c/02_01.amc")
    touch("c/walk.asf")
    assert find_asf(amc3) == tmp_path / "c" / "walk.asf"  # the only ASF beside it
    (amc4,) = touch("d/05_01.amc")
    touch("d/x.asf", "d/y.asf")
    assert find_asf(amc4) is None  # ambiguous: reported, not guessed
    trials = discover(tmp_path, tmp_path / "out")
    assert [t.out.relative_to(tmp_path / "out").as_posix() for t in trials] == [
        "07/07_05.npz", "b/07_05-walk.npz", "c/02_01.npz", "d/05_01.npz",
    ]  # fmt: skip
    with pytest.raises(FileNotFoundError):
        discover(tmp_path / "nowhere", tmp_path / "out")
