"""Outputs under hostile conditions (issue 15): a full disk, a forbidden folder, a dangling
symlink, SIGTERM and kill -9, two batches on one folder, -j beyond the cores. Each ends in one
line and a non-zero exit code; no partial or temporary file is left and an existing good file
is never replaced."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, missing_tool
from test_hostile_input import cli_error

from smplmocap.samples import sample_amc, sample_asf

A, M = sample_asf(), sample_amc()


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*") if ".part" in p.name)


@contextlib.contextmanager
def _tmpfs(d: Path, options: str):
    """``d`` as a 100 kB tmpfs mounted with ``options`` (needs root and mount(8))."""
    d.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        missing_tool("mounting a tmpfs needs root and mount(8)")
    cmd = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)]
    r = subprocess.run(cmd, capture_output=True, check=False)
    if r.returncode:
        missing_tool(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


@pytest.fixture
def full_disk(tmp_path):
    """A 100 kB tmpfs (the reproduction)."""
    with _tmpfs(tmp_path / "small", "size=100k") as d:
        yield d


@pytest.mark.parametrize(
    "argv, name",
    [
        (["convert", A, M, "-o"], "o.npz"),
        (["export", A, M, "-o"], "o.bvh"),
        (["export", A, M, "-o"], "o.glb"),
        (["export", A, M, "--frames", "0:40", "-o"], "o.npz"),
        (["export", A, M, "--frames", "0:40", "--format", "obj", "-o"], "objs"),
    ],
)
def test_disk_full(full_disk, capsys, argv, name):
    if name.endswith(".glb"):
        pytest.importorskip("pygltflib")
    out = full_disk / name
    msg = cli_error(capsys, [*argv, out])
    assert f"{out}: cannot write: disk full" in msg
    assert not out.exists() and _leftovers(full_disk) == []


def test_disk_full_keeps_the_good_file(full_disk, capsys):
    good = full_disk / "o.npz"
    good.write_bytes(b"good" * 10_000)  # 40 kB: the new output does not fit beside it
    msg = cli_error(capsys, ["convert", A, M, "-o", good, "--overwrite"])
    assert "disk full" in msg
    assert good.read_bytes() == b"good" * 10_000
    assert _leftovers(full_disk) == []


def test_short_write_detected(tmp_path):
    from smplmocap._io import atomic_open
    from smplmocap.errors import OutputWriteError

    out = tmp_path / "x.txt"
    with pytest.raises(OutputWriteError, match="short write"), atomic_open(out, "wb") as fh:
        fh.write(b"0123456789")
        fh.flush()
        os.truncate(fh.fileno(), 4)  # what a full or failing device leaves
    assert not out.exists() and _leftovers(tmp_path) == []


def test_dangling_symlink_not_replaced(tmp_path, capsys):
    for name in ("o.npz", "o.bvh"):
        out = tmp_path / name
        out.symlink_to(tmp_path / f"nowhere-{name}")
        cmd = ["convert", A, M, "-o", out] if name.endswith(".npz") else ["export", A, M, "-o", out]
        assert "already exists" in cli_error(capsys, cmd)
        assert out.is_symlink() and not out.exists()


def test_forbidden_folder_named_before_the_work(tmp_path, capsys, monkeypatch):
    """The error names the output, not the hidden temporary file, and comes before the
    conversion. (Root may write anywhere, so the refusal is simulated where the temporary file
    is made; test_readonly_folder below is a real refusal.)"""
    import tempfile

    import smplmocap.batch.local
    import smplmocap.commands.export

    def refuse(*args, dir=None, prefix="", suffix="", **kw):
        raise PermissionError(13, "Permission denied", f"{dir}/{prefix}xyz{suffix}")

    def no_work(*a, **k):
        raise AssertionError("the conversion ran before the output was checked")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    for where in (smplmocap.batch.local, smplmocap.commands.export):  # where each looks it up
        monkeypatch.setattr(where, "read_motion", no_work)
    out = tmp_path / "o.npz"
    for argv in (["convert", A, M, "-o", out], ["export", A, M, "-o", out.with_suffix(".bvh")]):
        msg = cli_error(capsys, argv)
        assert msg.endswith(": cannot write: Permission denied; nothing was written")
        assert f"error: {argv[-1]}: cannot write" in msg and ".part" not in msg


def test_readonly_folder(tmp_path, capsys):
    with _tmpfs(tmp_path / "ro", "ro,size=100k") as d:
        msg = cli_error(capsys, ["convert", A, M, "-o", d / "o.npz"])
        assert f"{d / 'o.npz'}: cannot write: Read-only file system" in msg


_SLOW_WRITER = """
import sys, time, numpy as np
import smplmocap.body.smpl_motion as sm
from smplmocap.cli import main
real = np.savez
def slow(fh, **kw):
    real(fh, **kw)
    open(sys.argv[1] + '.ready', 'w').close()
    time.sleep(60)
sm.np = type(sys)('np_proxy'); sm.np.__dict__.update(np.__dict__); sm.np.savez = slow
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_removes_the_temporary_file(tmp_path, sig):
    out = tmp_path / "o.npz"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(tmp_path / "w"), "convert", str(A), str(M),
                             "-o", str(out)], env=env, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.time() + 120
        while not (tmp_path / "w.ready").exists():
            assert proc.poll() is None and time.time() < deadline, (
                proc.stderr.read() if proc.poll() else "slow"
            )
            time.sleep(0.05)
        assert _leftovers(tmp_path)  # the temporary file is there while writing
        proc.send_signal(sig)
        rc = proc.wait(timeout=30)
    finally:
        proc.kill()
    assert rc == 128 + sig
    assert "terminated" in proc.stderr.read()
    assert not out.exists() and _leftovers(tmp_path) == []


def _batch_tree(tmp_path: Path, n: int) -> Path:
    src = tmp_path / "in" / "07"
    src.mkdir(parents=True)
    shutil.copy(A, src / "07.asf")
    for k in range(n):
        shutil.copy(M, src / f"07_{k:02d}.amc")
    return tmp_path / "in"


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_batch_parent_ends_its_workers(tmp_path, sig):
    if not Path("/proc/self/stat").exists():
        missing_tool("needs /proc (Linux)")
    src = _batch_tree(tmp_path, 60)  # long enough to be killed while converting
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "smplmocap", "convert", "--batch", str(src), "-o", str(out),
                             "-j", "2", "--no-progress"], env=env, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.time() + 120
        workers: list[int] = []
        while len(workers) < 2:
            assert proc.poll() is None and time.time() < deadline
            time.sleep(0.1)
            workers = _children(proc.pid)
        time.sleep(1.0)  # the workers are converting
        assert proc.poll() is None, "the batch ended before it could be killed"
        os.kill(proc.pid, sig)
        proc.wait(timeout=60)
        deadline = time.time() + 10
        alive = workers
        while alive and time.time() < deadline:
            time.sleep(0.1)
            alive = [
                w
                for w in alive
                if Path(f"/proc/{w}").exists()
                and "Z" not in (Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[:1])
            ]
        assert not alive, f"workers {alive} outlived their parent"
    finally:
        proc.kill()
    if sig == signal.SIGTERM:
        assert proc.returncode == 143
        assert _leftovers(out) == [] if out.exists() else True


def test_second_batch_keeps_the_first_batchs_temporaries(tmp_path):
    from smplmocap.batch.local import clean_stale_temps as _clean_stale_temps

    out = tmp_path / "out"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait()
        live_tmp = out / f".a.npz.{sleeper.pid}.abc_12xy.part.npz"
        dead_tmp = out / f".b.npz.{dead.pid}.abc_12xy.part.npz"
        old_tmp = out / ".c.npz.k2j4h_1x.part.npz"  # from before pids were recorded
        for p in (live_tmp, dead_tmp, old_tmp):
            p.write_bytes(b"partial")
        assert _clean_stale_temps(out) == 2
        assert live_tmp.exists() and not dead_tmp.exists() and not old_tmp.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_jobs_capped_at_the_cores(tmp_path, capsys):
    from smplmocap.commands import convert

    cores = convert._cores()
    assert convert._jobs(200) == cores and convert._jobs(1) == 1 and convert._jobs(0) == 1
    assert f"-j 200 capped at {cores}" in capsys.readouterr().err
    src = _batch_tree(tmp_path, 1)
    rc = convert.run(convert_args(src, tmp_path / "out", 200))
    assert rc == 0
    assert "capped" in capsys.readouterr().err


def convert_args(src: Path, out: Path, jobs: int):
    from smplmocap.cli import build_parser

    return build_parser().parse_args(
        ["convert", "--batch", str(src), "-o", str(out), "-j", str(jobs), "--no-progress"]
    )


def test_a_killed_writer_not_yet_reaped_counts_as_gone():
    """A zombie (killed, not reaped: in a container nothing may ever reap it) writes nothing, so
    its temporaries are stale; before this, a batch rerun kept them forever."""
    import subprocess as sp
    import time as _time

    from smplmocap._io import pid_alive

    child = sp.Popen(["sleep", "30"])
    try:
        assert pid_alive(child.pid)
        child.kill()
        for _ in range(100):  # until the kernel has made it a zombie
            if not pid_alive(child.pid):
                break
            _time.sleep(0.01)
        assert not pid_alive(child.pid)
    finally:
        child.kill()
        child.wait()
