"""``smplmocap info``: text and JSON summaries, options and errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import trial_paths

from smplmocap.cli import main


def _dof_count_from_text(asf_text: str) -> int:
    """Channels counted straight from the ASF text: the root's order plus every dof line."""
    n = 0
    for line in asf_text.splitlines():
        toks = line.split()
        if toks and toks[0].lower() == "order":
            n += len(toks) - 1
        if toks and toks[0].lower() == "dof":
            n += len(toks) - 1
    return n


def test_info_text(capsys):
    asf, amc, n = trial_paths("07_05")
    assert main(["info", str(asf), str(amc)]) == 0
    out = capsys.readouterr().out
    assert "VICON" in out
    assert "31 (root included" in out
    assert f"{_dof_count_from_text(asf.read_text())} channels" in out
    assert "length 0.45" in out and "angle deg" in out
    assert f"frames        {n} " in out
    assert f"{n / 120:.3f} s at 120 fps" in out
    assert "rest height" in out and " m" in out


def test_info_json_and_fps(capsys):
    asf, amc, n = trial_paths("07_05")
    assert main(["info", str(asf), str(amc), "--json", "--fps", "60"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == n == 517 and info["fps"] == 60.0
    assert info["duration_s"] == pytest.approx(n / 60, abs=1e-6)
    assert info["bones"] == 31 and info["dof"] == _dof_count_from_text(asf.read_text()) == 62
    assert info["units"] == {"mass": 1.0, "length": 0.45, "angle": "deg"}
    assert info["scale_m_per_unit"] == pytest.approx(0.0254 / 0.45)
    assert 1.0 < info["rest_height_m"] < 2.3
    assert info["first_frame"] == 1 and info["last_frame"] == n
    assert info["bone_names"][0] == "root"


def test_info_skeleton_only_and_scale(capsys, caplog):
    asf, _, _ = trial_paths("07_05")
    assert main(["info", str(asf), "--json"]) == 0
    base = json.loads(capsys.readouterr().out)
    assert "frames" not in base
    assert main(["info", str(asf), "--json", "--scale", "0.01"]) == 0
    captured = capsys.readouterr()
    scaled = json.loads(captured.out)
    assert scaled["scale_m_per_unit"] == 0.01
    # heights scale linearly with the length unit
    assert scaled["rest_height_m"] == pytest.approx(
        base["rest_height_m"] * 0.01 / base["scale_m_per_unit"], abs=1e-5
    )
    # the CLI's logging goes to stderr; under pytest the records are captured by caplog
    assert "outside the human range" in captured.err + caplog.text


def test_info_errors_are_one_line(tmp_path, capsys):
    asf, amc, _ = trial_paths("07_05")
    lines = amc.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split()[0], "nosuchbone", 1)
    bad = tmp_path / "bad.amc"
    bad.write_text("\n".join(lines))
    assert main(["info", str(asf), str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{bad}:11:" in err and "nosuchbone" in err
    assert main(["info", str(tmp_path / "missing.asf")]) == 1
    assert "missing.asf" in capsys.readouterr().err
    assert main(["info", str(asf), "--fps", "0"]) == 1
    assert "--fps" in capsys.readouterr().err
    assert main(["info"]) == 2  # usage error from argparse


def test_python_dash_m_runs():
    asf, amc, n = trial_paths("07_05")
    out = subprocess.run(
        [sys.executable, "-m", "smplmocap", "info", str(asf), str(amc), "--json"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    assert json.loads(out.stdout)["frames"] == n
