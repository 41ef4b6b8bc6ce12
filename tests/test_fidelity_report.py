"""``smplmocap fidelity``: the text report, the picture (.png / .html) checked byte by byte with
a PNG reader written here, refusal to overwrite, and the one-line error without matplotlib."""

from __future__ import annotations

import base64
import re
import struct
import sys
import zlib

import numpy as np
from conftest import require_module, trial_paths

from smplmocap.cli import main

require_module("matplotlib", "pip install 'smplmocap[plot]'")


def png_info(data: bytes) -> tuple[int, int, list[bytes]]:
    """(width, height, chunk types) of a PNG, every chunk's CRC checked (PNG spec, section 5)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG signature"
    pos, kinds, size = 8, [], None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])
        assert zlib.crc32(kind + body) == crc, kind
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        kinds.append(kind)
        pos += 12 + n
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    return size[0], size[1], kinds


def red_pixels(path) -> int:
    """Pixels of the pure red the glitch bars are drawn in."""
    from PIL import Image

    rgb = np.asarray(Image.open(path).convert("RGB")).astype(int)
    return int(np.count_nonzero((rgb[..., 0] > 230) & (rgb[..., 1] < 30) & (rgb[..., 2] < 30)))


def _glitched(tmp_path):
    from test_glitches import SPANS, walk, with_glitches

    from smplmocap.asf_amc import write_amc

    bad = with_glitches(walk(), SPANS)
    return trial_paths("07_05")[0], write_amc(tmp_path / "bad.amc", bad.skeleton, bad)


def test_text_report_without_output_lists_figures_and_glitches(tmp_path, capsys):
    asf, amc = _glitched(tmp_path)
    assert main(["fidelity", str(asf), str(amc)]) == 0
    out = capsys.readouterr().out
    assert "limb dirs     mean" in out and "left_knee" in out
    assert "glitches      3 span(s)" in out and "  lhand: 201-203 (" in out


def test_png_is_a_valid_image_of_the_expected_size_with_the_glitches_drawn(tmp_path, capsys):
    from smplmocap.commands.fidelity import SIZE

    asf, amc = _glitched(tmp_path)
    out = tmp_path / "report.png"
    assert main(["fidelity", str(asf), str(amc), "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().err
    w, h, _ = png_info(out.read_bytes())
    assert (w, h) == SIZE
    assert red_pixels(out) > 200  # three glitch spans, drawn as red bars
    clean = tmp_path / "clean.png"
    asf, amc, _ = trial_paths("07_05")
    assert main(["fidelity", str(asf), str(amc), "-o", str(clean)]) == 0
    assert png_info(clean.read_bytes())[:2] == SIZE
    assert red_pixels(clean) == 0  # no glitches, no red
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_html_embeds_the_picture_and_the_text(tmp_path):
    asf, amc = _glitched(tmp_path)
    out = tmp_path / "report.html"
    assert main(["fidelity", str(asf), str(amc), "-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "lhand: 201-203" in text
    m = re.search(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", text)
    assert m is not None
    png_info(base64.b64decode(m.group(1)))


def test_refuses_to_overwrite_and_bad_names(tmp_path, capsys):
    asf, amc, _ = trial_paths("07_05")
    out = tmp_path / "r.png"
    out.write_bytes(b"mine")
    assert main(["fidelity", str(asf), str(amc), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "exists" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == b"mine"
    assert main(["fidelity", str(asf), str(amc), "-o", str(out), "--overwrite"]) == 0
    png_info(out.read_bytes())
    assert main(["fidelity", str(asf), str(amc), "-o", str(tmp_path / "r.jpg")]) == 1
    assert ".png or .html" in capsys.readouterr().err
    assert main(["fidelity", str(asf)]) == 1  # an ASF alone has no motion
    assert "need the motion" in capsys.readouterr().err


def test_missing_matplotlib_is_one_line_naming_the_extra(tmp_path, capsys, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    asf, amc, _ = trial_paths("07_05")
    out = tmp_path / "r.png"
    assert main(["fidelity", str(asf), str(amc), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "smplmocap[plot]" in err and "matplotlib" in err
    assert not out.exists()
    assert main(["fidelity", str(asf), str(amc)]) == 0  # the text report needs no matplotlib


def test_a_bvh_motion(shared_data, tmp_path):
    from smplmocap.commands.fidelity import SIZE

    out = tmp_path / "jj.png"
    assert main(["fidelity", str(shared_data / "bvh" / "cmu_jumping_jacks.bvh"), "-o", str(out)]) == 0
    assert png_info(out.read_bytes())[:2] == SIZE
