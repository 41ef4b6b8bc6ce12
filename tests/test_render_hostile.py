"""Hostile conditions for drawing (issue 15's rendering/viewing items), each from its reproduction:
a full disk for ``render`` to MP4, GIF and PNG frames (a 100 kB tmpfs), frame rates that are not
finite and positive or that would make unbounded output, SIGTERM/SIGHUP in the middle of a render,
an error after a progress bar, and motions holding NaN. Every user mistake is one line, a non-zero
exit code and no traceback; no broken output and no temporary file is ever left.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, missing_tool
from test_render import egl  # noqa: F401  (fixture)

from smplmocap import cli
from smplmocap.errors import RenderError
from smplmocap.pipeline import load_trial
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.view import _media, render, scene

ASF, AMC, FRAMES = str(sample_asf()), str(sample_amc()), 517  # the bundled CMU 07_05 walk


def _cli(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "smplmocap", *map(str, args)], check=False, capture_output=True,
                          text=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                          timeout=timeout)  # fmt: skip


def _one_line_error(r, *needles: str) -> str:
    """The run failed with one error line (after any progress bar), naming every needle."""
    assert r.returncode != 0, r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    # tqdm redraws with "\r"; a line is what ends in "\n"
    lines = [ln for ln in r.stderr.split("\n") if ln.strip()]
    errors = [ln for ln in lines if "error" in ln or "terminated" in ln]
    assert len(errors) == 1, r.stderr
    assert lines[-1] == errors[0] and lines[-1].startswith("smplmocap"), r.stderr
    for n in needles:
        assert n in lines[-1], r.stderr
    return lines[-1]


def _arg(path: Path, name: str) -> str:
    """``-o`` for ``path``: a trailing slash asks for a folder of PNG frames."""
    return f"{path}/" if name.endswith("/") else str(path)


def _leftovers(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob(".*"))


# ------------------------------------------------------------------------------------ full disk


@pytest.fixture
def full_disk(tmp_path):
    """A 100 kB tmpfs (the issue's reproduction), unmounted after the test."""
    d = tmp_path / "small"
    d.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        missing_tool("mounting a tmpfs needs root and mount(8)")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=100k", "tmpfs", str(d)], check=False,
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        missing_tool(f"cannot mount a 100 kB tmpfs: {r.stderr.strip()}")
    try:
        yield d
    finally:
        if subprocess.run(["umount", str(d)], check=False, capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(d)], check=False, capture_output=True)


BIG = ("--size", "320x240", "--frames", "0:240")  # 60 frames: far more than 100 kB in any format


@pytest.mark.display
@pytest.mark.parametrize("name", ["x.mp4", "x.gif", "frames/"])
def test_full_disk_is_one_line_and_leaves_nothing(full_disk, egl, name):  # noqa: F811
    out = full_disk / name
    # with the progress bar on: the error starts on a line of its own, not on the bar's
    r = _cli("render", ASF, AMC, "-o", _arg(out, name), *BIG)
    _one_line_error(r, "No space left on device", str(out))
    assert not out.exists()
    assert list(full_disk.iterdir()) == []  # no partial file, no temporary, no empty folder


@pytest.mark.display
def test_full_disk_never_replaces_a_good_file(full_disk, egl):  # noqa: F811
    out = full_disk / "walk.mp4"
    r = _cli("render", ASF, AMC, "-o", out, "--size", "64x48", "--frames", "0:16", "--no-progress")
    assert r.returncode == 0, r.stderr
    good = out.read_bytes()
    import imageio.v3 as iio

    assert iio.imread(out).shape[0] == 4  # readable: a good video
    r = _cli("render", ASF, AMC, "-o", out, *BIG, "--overwrite", "--no-progress")
    _one_line_error(r, "No space left on device")
    assert out.read_bytes() == good
    assert _leftovers(full_disk) == []
    # PNG frames: the earlier frames stay as they were, none is half replaced
    folder = full_disk / "frames"
    r = _cli("render", ASF, AMC, "-o", f"{folder}/", "--size", "64x48", "--frames", "0:8", "--no-progress")
    assert r.returncode == 0, r.stderr
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert sorted(before) == ["frame_00000.png", "frame_00001.png"]
    r = _cli("render", ASF, AMC, "-o", f"{folder}/", *BIG, "--overwrite", "--no-progress")
    _one_line_error(r, "No space left on device")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert _leftovers(full_disk) == []


@pytest.mark.display
def test_an_error_after_the_progress_bar_starts_on_its_own_line(tmp_path, egl, monkeypatch, capsys):  # noqa: F811
    def failing_writer(out, images, *args, **kwargs):
        frames = iter(images)  # still referenced (by the traceback) when the error is printed
        next(frames), next(frames)
        raise RenderError(f"{out}: could not write it: No space left on device")

    import smplmocap.commands.render

    monkeypatch.setattr(smplmocap.commands.render, "write_mp4", failing_writer)  # where it is looked up
    out = tmp_path / "x.mp4"
    rc = cli.main(["render", ASF, AMC, "-o", str(out), "--size", "64x48", "--frames", "0:40"])
    err = capsys.readouterr().err
    assert rc == 1 and "frame/s]" in err  # the bar was drawn
    lines = err.split("\n")  # the bar redraws with "\r": a line is what ends in "\n"
    assert lines[-1] == "" and lines[-2].startswith("smplmocap render: error: "), err


# ------------------------------------------------------------------------ MP4 verification


def _frames(n=12, w=64, h=48):
    rng = np.random.default_rng(7)
    return [(rng.random((h, w, 3)) * 255).astype(np.uint8) for _ in range(n)]


@pytest.fixture(scope="module")
def good_mp4(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mp4") / "good.mp4"
    _media.write_mp4(out, _frames(), (64, 48), 30.0)
    return out


def test_written_mp4_is_readable_and_truncations_are_refused(good_mp4, tmp_path):
    import imageio.v3 as iio

    assert iio.imread(good_mp4).shape == (12, 48, 64, 3)  # a peer reader: the video is good
    _media.check_mp4(good_mp4)
    data = good_mp4.read_bytes()
    for cut in (len(data) - 1, len(data) - 40, len(data) // 2, 100, 7):
        bad = tmp_path / f"cut{cut}.mp4"
        bad.write_bytes(data[:cut])
        with pytest.raises(RenderError, match="incomplete"):
            _media.check_mp4(bad)
        if cut <= len(data) // 2:  # no moov at all: the peer reader agrees that it is broken
            with pytest.raises(Exception):  # noqa: B017
                iio.imread(bad)
    padded = tmp_path / "padded.mp4"
    padded.write_bytes(data + b"\0" * 3)  # trailing bytes that are no box
    with pytest.raises(RenderError, match="incomplete"):
        _media.check_mp4(padded)


def _fake_ffmpeg(tmp_path: Path, monkeypatch, copy: bytes, rc: int) -> None:
    """An "encoder" that reads its input, writes ``copy`` to its last argument and exits ``rc``."""
    src = tmp_path / "payload.mp4"
    src.write_bytes(copy)
    exe = tmp_path / "ffmpeg"
    exe.write_text(f'#!/bin/sh\nfor a; do last="$a"; done\ncat > /dev/null\ncp {src} "$last"\nexit {rc}\n')
    exe.chmod(0o755)
    import imageio_ffmpeg

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: str(exe))


@pytest.mark.parametrize("case", ["exit code", "no moov"])
def test_mp4_needs_the_encoders_exit_code_and_a_moov(good_mp4, tmp_path, monkeypatch, case):
    data = good_mp4.read_bytes()
    if case == "exit code":  # a complete-looking file, but the encoder said it failed
        _fake_ffmpeg(tmp_path, monkeypatch, data, 1)
    else:  # exit code 0 and a cut-off file
        _fake_ffmpeg(tmp_path, monkeypatch, data[: len(data) // 2], 0)
    out = tmp_path / "out" / "walk.mp4"
    out.parent.mkdir()
    out.write_bytes(b"the previous good video")
    with pytest.raises(RenderError, match="exit code 1" if case == "exit code" else "incomplete"):
        _media.write_mp4(out, _frames(), (64, 48), 30.0, overwrite=True)
    assert out.read_bytes() == b"the previous good video"
    assert list(out.parent.iterdir()) == [out]


# ------------------------------------------------------------------------------ frame rates


@pytest.mark.parametrize(("flag", "value"), [
    ("--out-fps", "0"), ("--out-fps", "inf"), ("--out-fps", "nan"), ("--out-fps", "-1"),
    ("--out-fps", "1e-9"), ("--fps", "nan"), ("--fps", "0"), ("--fps", "inf"), ("--fps", "-1"),
    ("--capture-fps", "nan"), ("--fps", "1_000"), ("--fps", "\u0661\u0662\u0660"),
])  # fmt: skip
def test_render_refuses_bad_rates_before_any_work(tmp_path, capsys, flag, value):
    # not a number: the command line does not parse (2); a number out of range: refused (1)
    out = tmp_path / "x.mp4"
    number = value.isascii() and "_" not in value
    assert cli.main(["render", ASF, AMC, "-o", str(out), flag, value]) == (1 if number else 2)
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    if number:
        name = "--fps" if flag == "--capture-fps" else flag
        assert err.startswith(f"smplmocap render: error: {name}"), err
    else:
        assert err.startswith(f"smplmocap render: error: argument {flag}") and repr(value) in err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_a_dangling_symlink_at_the_output_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "x.mp4"
    out.symlink_to(tmp_path / "nowhere.mp4")
    assert cli.main(["render", ASF, AMC, "-o", str(out), "--frames", "0:8", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [f"smplmocap render: error: {out}: already exists (pass --overwrite to replace it)"]
    assert out.is_symlink() and os.readlink(out) == str(tmp_path / "nowhere.mp4")


@pytest.mark.parametrize("value", ["nan", "0", "inf", "-1", "1_000"])
def test_view_refuses_bad_rates_before_any_window(capsys, value):
    number = "_" not in value
    assert cli.main(["view", "--fps", value]) == (1 if number else 2)  # before any window or trial
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("smplmocap view: error: " + ("--fps" if number else "argument --fps")), err


@pytest.mark.parametrize(("flag", "value", "why"), [
    ("--out-fps", "1e9", ("above the 10000 frames/s",)),  # every command's rate limit
    ("--out-fps", "9000", ("output frames", f"{render.MAX_OUTPUT_FRAMES:,}")),  # 4.3 s x 9000 x 3
    ("--fps", "1e-9", ("output frames", f"{render.MAX_OUTPUT_FRAMES:,}")),
])  # fmt: skip
def test_unbounded_output_is_refused_before_drawing(tmp_path, flag, value, why):
    out = tmp_path / "x.mp4"
    t0 = time.perf_counter()
    args = ("--fps", "40") if value == "9000" else ()  # 517 frames at 40 Hz: 12.9 s of video
    r = _cli("render", ASF, AMC, "-o", out, flag, value, *args)
    line = _one_line_error(r, *why)
    assert time.perf_counter() - t0 < 120  # refused, not grown
    assert f"{float(value):g}" in line and not out.exists() and _leftovers(tmp_path) == []


def test_a_gif_too_big_for_memory_is_refused_before_drawing(tmp_path, capsys):
    out = tmp_path / "walk.gif"
    # the whole trial at 120 fps and 1280x720: 517 frames x 2.76 MB = 1.43 GB held by the GIF writer
    assert cli.main(["render", ASF, AMC, "-o", str(out), "--out-fps", "120", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("smplmocap render: error: a GIF of 517 frames at 1280x720"), err
    assert not out.exists() and _leftovers(tmp_path) == []
    # by hand: the limit is frames x width x height x 3 bytes
    n = _media.MAX_GIF_BYTES // (64 * 48 * 3)
    _media.check_gif_size(n, (64, 48))
    with pytest.raises(RenderError, match="GiB"):
        _media.check_gif_size(n + 1, (64, 48))


def test_output_frame_indices_checks_rates_and_the_limit():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(RenderError, match="finite and above 0"):
            render.output_frame_indices(100, bad, 30.0)
        with pytest.raises(RenderError, match="finite and above 0"):
            render.output_frame_indices(100, 120.0, bad)
        with pytest.raises(RenderError, match="finite and above 0"):  # also with a STEP
            render.output_frame_indices(100, 120.0, bad, slice(0, 10, 2))
    # the limit, counted by hand: n capture frames at rate c make n * o / c output frames at o
    n = render.MAX_OUTPUT_FRAMES
    assert render.output_frame_indices(n, 30.0, 30.0).size == n
    with pytest.raises(RenderError, match="100,000"):
        render.output_frame_indices(n + 1, 30.0, 30.0)
    with pytest.raises(RenderError, match="100,000"):
        render.output_frame_indices(n + 1, 30.0, None)  # every capture frame
    with pytest.raises(RenderError, match="output frames"):  # refused, never allocated
        render.output_frame_indices(10**12, 1e-300, 1e300)
    # a selection never comes out empty however slow the output: its first instant is shown
    assert render.output_frame_indices(10, 120.0, 1e-9).tolist() == [0]


# --------------------------------------------------------------------------- signals


def _encoders_writing_into(folder: Path) -> list[int]:
    """Pids of live processes whose command line names ``folder`` (an orphaned ffmpeg)."""
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit() and p.name != str(os.getpid()):
            try:
                cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if str(folder) in cmd and "pytest" not in cmd:
                pids.append(int(p.name))
    return pids


@pytest.mark.display
@pytest.mark.parametrize(("target", "signum"), [
    ("walk.mp4", signal.SIGTERM), ("walk.mp4", signal.SIGHUP), ("frames/", signal.SIGTERM),
])  # fmt: skip
def test_signal_mid_render_cleans_up(tmp_path, egl, target, signum):  # noqa: F811
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / target
    previous = None
    if target.endswith(".mp4"):
        out.write_bytes(b"previous video")  # --overwrite must not have touched it yet
        previous = out.read_bytes()
    cmd = [sys.executable, "-m", "smplmocap", "render", ASF, AMC, "-o", _arg(out, target), "--size", "320x240",
           "--out-fps", "60", "--no-progress", "--overwrite"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not _leftovers(out_dir) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)  # the temporary output appears once drawing has started
        assert proc.poll() is None, proc.communicate()[1]
        assert _leftovers(out_dir), "no temporary output appeared"
        time.sleep(0.5)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signum, err
    r = subprocess.CompletedProcess(cmd, proc.returncode, "", err)
    _one_line_error(r, f"terminated by {signal.Signals(signum).name}")
    assert _leftovers(out_dir) == []  # no .*.part.* left
    if previous is not None:
        assert out.read_bytes() == previous
    else:
        assert not out.exists() or not any(out.iterdir())
    time.sleep(0.2)
    assert _encoders_writing_into(out_dir) == []  # the encoder was stopped too


# --------------------------------------------------------------------------- NaN motions


@pytest.fixture(scope="module")
def walk():
    return load_trial()  # the bundled trial, retargeted to the stand-in body


@pytest.mark.parametrize("where", ["pose", "trans", "betas"])
def test_nan_motion_is_a_typed_error_before_any_gl(walk, where):
    smpl = walk.smpl
    values = np.array(getattr(smpl, where), dtype=np.float64)
    if where == "betas":
        values[0] = np.nan
    else:
        values[3, 2] = np.nan if where == "pose" else np.inf
    bad = dataclasses.replace(smpl, **{where: values})
    with pytest.raises(RenderError, match=f"{where}.*NaN or infinite"):
        render.render_frames(bad, walk.model, size=(32, 32), frames="0:8", lazy=True)
    with pytest.raises(RenderError):  # the viewer draws the same sequence
        scene.MotionSequence(bad, walk.model)
    if where != "betas":
        with pytest.raises(RenderError, match="frame 3"):
            scene.MotionSequence(bad, walk.model)


def test_nan_skeleton_or_rate_is_a_typed_error(walk):
    pts = np.array(walk.skeleton_positions, dtype=np.float32)
    pts[10, 4, 1] = np.nan
    with pytest.raises(RenderError, match="skeleton positions.*frame 10"):
        scene.MotionSequence(skeleton_positions=pts, skeleton_parents=walk.skeleton.parents)
    for fps in (0.0, math.nan, -5.0, math.inf):
        with pytest.raises(RenderError, match="finite and above 0"):
            scene.MotionSequence(walk.smpl, walk.model, fps=fps)
