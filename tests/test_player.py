"""The player's payload, without a browser: what the HTML document carries and how large it is.

The embedded ``.glb`` is re-read and skinned the glTF way (``gltf_skinned_vertices``) and
compared with the body model's own forward pass at the same capture frames; the skeleton
overlay with the capture's forward kinematics. The browser tests (test_player_browser.py,
test_notebook.py) check what is drawn.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import require_module

import smplmocap
from smplmocap.asf_amc import forward_kinematics
from smplmocap.cli import main
from smplmocap.errors import OutputExistsError, UsageError
from smplmocap.pipeline import load_trial
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.view.player import (
    DISPLAYED_TYPES,
    THREE_VERSION,
    Player,
    library_blob,
    player_data,
    repr_html,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def trial():
    require_module("pygltflib", "the export extra")
    return load_trial()


def _payload(document: str) -> dict:
    m = re.search(r'<script type="application/octet-stream" id="smplmocap-data">([^<]*)</script>', document)
    assert m, "no data block"
    return json.loads(gzip.decompress(base64.b64decode(m.group(1))))


def _library(document: str) -> list:
    m = re.search(r'<script type="application/octet-stream" id="smplmocap-lib">([^<]*)</script>', document)
    assert m, "no library block"
    return json.loads(gzip.decompress(base64.b64decode(m.group(1))))


def test_glb_payload_is_the_motion_at_30_fps(trial, tmp_path):
    """The body in the payload, skinned as glTF does, is the model's body at capture frames
    0, 4, 8, ... (30 fps from 120 Hz)."""
    from smplmocap.export.gltf import gltf_skinned_vertices

    data = player_data(trial)
    assert data.fps == 30 and data.num_frames == 130  # (517 - 1) / 4 + 1
    glb = tmp_path / "payload.glb"
    glb.write_bytes(data.glb)
    keys = np.array([0, 33, 129])
    verts, _ = gltf_skinned_vertices(glb, keys)
    out = trial.model.forward(trial.smpl.pose[4 * keys], trial.smpl.betas, trial.smpl.trans[4 * keys])
    err = np.linalg.norm(verts - np.asarray(out.vertices, np.float64), axis=-1)
    # glTF keeps each vertex's 4 largest weights; the stand-in body has no pose blend shapes
    assert err.max() < 0.01, err.max()
    import pygltflib

    g = pygltflib.GLTF2.load(str(glb))
    times = np.frombuffer(g.binary_blob(), np.float32, count=130,
                          offset=g.bufferViews[g.accessors[g.animations[0].samplers[0].input].bufferView].byteOffset)  # fmt: skip
    assert np.allclose(np.diff(times), 1 / 30, atol=1e-6)


def test_skeleton_overlay_is_the_capture(trial):
    """Player frame k's skeleton points are the capture's bone ends at capture frame 4k, to the
    millimetre the payload keeps; parents are the skeleton's."""
    doc = Player(trial).html()
    pay = _payload(doc)
    s = pay["skeleton"]
    f, b = pay["num_frames"], s["bones"]
    root = np.frombuffer(base64.b64decode(s["root"]), "<f4").reshape(f, 3)
    rel = np.frombuffer(base64.b64decode(s["rel_mm"]), "<i2").reshape(f, b, 3) / 1000.0
    pts = root[:, None] + rel
    fk = forward_kinematics(trial.skeleton, trial.motion).positions  # (517, B, 3)
    assert np.abs(pts - fk[::4][:f]).max() < 0.0006
    assert s["parents"] == [int(p) for p in trial.skeleton.parents]
    assert pay["body"] == "stand-in body (not SMPL)" and pay["title"] == "07_05.amc | 07.asf"


def test_capture_alone_is_its_skeleton():
    capture = smplmocap.load(sample_asf(), sample_amc())
    data = player_data(capture, fps=None)
    assert data.glb is None and data.body == "skeleton only"
    assert data.num_frames == 517 and data.fps == 120
    thinned = player_data(capture, frames="0:400:4")  # every 4th frame: 30 Hz, nothing to resample
    assert thinned.num_frames == 100 and thinned.fps == 30
    assert np.allclose(thinned.skeleton, data.skeleton[0:400:4], atol=1e-6)
    fk = forward_kinematics(capture.skeleton, capture).positions
    assert np.allclose(data.skeleton, fk, atol=1e-6)
    rest = smplmocap.load(sample_asf())  # an ASF alone: its rest pose, one frame
    assert player_data(rest).num_frames == 1
    assert player_data(load_trial(sample_asf()), fps=30).num_frames == 1  # a body at rest too


def test_trial_without_body_shows_why(trial):
    bare = replace(trial, smpl=None, message="no body: the joint map found no bone for left_hip")
    pay = _payload(Player(bare).html())
    assert pay["glb"] is None and pay["skeleton"] is not None
    assert "no body: the joint map found no bone for left_hip" in pay["notes"]


def test_library_is_the_pinned_three_and_offline():
    mods = dict(_library(f'<script type="application/octet-stream" id="smplmocap-lib">{library_blob()}</script>'))
    assert list(mods) == ["three.core", "three", "BufferGeometryUtils", "SkeletonUtils",
                          "GLTFLoader", "OrbitControls", "player"]  # fmt: skip
    assert f'const t="{THREE_VERSION.split(".")[1]}"' in mods["three.core"][:200]  # REVISION
    for name, src in mods.items():
        # every import of a shipped module points at another shipped module
        code = "\n".join(x for x in src.splitlines() if not x.lstrip().startswith(("*", "//", "/*")))
        specs = re.findall(r"""\bfrom\s*["']([^"']+)["']\s*[;,]""", code)
        for spec in specs:
            assert spec.startswith("smplmocap:") and spec[10:] in mods, (name, spec)
        assert specs or name == "three.core", name
        assert "from'three'" not in src.replace(" ", "") and 'from"./three.core.min.js"' not in src


def _iframe_payload(frag: str) -> dict:
    return _payload(html.unescape(re.search(r'srcdoc="([^"]*)"', frag).group(1)))


def test_rich_display_and_show(trial):
    frag = repr_html(trial.smpl)
    assert frag.startswith('<iframe class="smplmocap-player" srcdoc="')
    inner = html.unescape(re.search(r'srcdoc="([^"]*)"', frag).group(1))
    assert inner.startswith("<!DOCTYPE html>") and _payload(inner)["glb"]
    assert "smplmocap-data" in repr_html(trial)
    capture = smplmocap.load(sample_asf(), sample_amc())
    assert _iframe_payload(repr_html(capture))["glb"] is None
    p = smplmocap.show(trial.smpl, height=300)  # no IPython kernel here: the player comes back
    assert isinstance(p, Player) and p.data.options["height"] == 300
    with pytest.raises(UsageError, match="cannot play a str"):
        smplmocap.show("walk.npz")
    with pytest.raises(UsageError, match="fps"):
        Player(trial, fps=0)
    with pytest.raises(UsageError, match="height"):
        Player(trial, height=5)
    # a motion that cannot be drawn displays as its text and one line why, not a traceback
    bad = trial.smpl.pose.copy()
    bad[3, 4, 0] = np.nan
    frag = repr_html(replace(trial.smpl, pose=bad))
    assert frag.startswith("<pre>SMPLMotion(") and "NaN" in frag and "iframe" not in frag


def test_data_classes_know_nothing_of_the_player():
    """The display hooks are the player's formatters, not methods of the data (data flows one
    way: the player reads the motion, the motion never imports the player)."""
    for cls in DISPLAYED_TYPES:
        assert not hasattr(cls, "_repr_html_") and not hasattr(cls, "to_html"), cls


def test_an_ipython_shell_displays_every_motion_as_a_player():
    """``import smplmocap`` in a running IPython shell registers the player's formatters; a
    plain interpreter imports neither IPython nor the player."""
    require_module("IPython", "the notebook extra's kernel (test extra)")
    code = (
        "from IPython.core.interactiveshell import InteractiveShell\n"
        "shell = InteractiveShell.instance()\n"
        "import smplmocap\n"
        "from smplmocap.samples import sample_amc, sample_asf\n"
        "capture = smplmocap.load(sample_asf(), sample_amc())\n"
        "data, _ = shell.display_formatter.format(capture)\n"
        "print(data['text/html'][:41])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith('<iframe class="smplmocap-player" srcdoc="'), r.stdout
    plain = "import sys, smplmocap; print(sorted(m for m in sys.modules if m.startswith(('IPython', 'smplmocap.'))))"
    r = subprocess.run([sys.executable, "-c", plain], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "['smplmocap._moved', 'smplmocap._version']", r.stdout


def test_to_html_atomic_and_no_overwrite(trial, tmp_path):
    out = tmp_path / "walk.html"
    assert smplmocap.to_html(trial.smpl, out, frames="0:40") == out
    first = out.read_bytes()
    assert first.startswith(b"<!DOCTYPE html>")
    with pytest.raises(OutputExistsError):
        smplmocap.to_html(trial.smpl, out)
    assert out.read_bytes() == first
    smplmocap.to_html(trial, out, overwrite=True, frames="0:80")
    assert out.read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.html"]  # no temporary left
    with pytest.raises(UsageError, match=r"\.html"):
        smplmocap.to_html(trial, tmp_path / "walk.txt")


def test_cli_refuses_existing_html(tmp_path, capsys):
    out = tmp_path / "w.html"
    out.write_text("keep")
    assert main(["export", str(sample_asf()), str(sample_amc()), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "already exists" in err and "Traceback" not in err and out.read_text() == "keep"
    assert main(["export", str(sample_asf()), "-o", str(tmp_path / "rest.html")]) == 1
    assert "need the motion file too" in capsys.readouterr().err


def test_one_minute_trial_size(trial, capsys):
    """A one-minute SMPL trial (the walk repeated to 60 s at 120 Hz) played at 30 fps: the
    document stays a few megabytes (the glTF animation, not images)."""
    reps = 14  # 14 x 517 frames > 60 s at 120 Hz
    smpl = trial.smpl
    minute = replace(smpl, pose=np.tile(smpl.pose, (reps, 1, 1))[:7200],
                     trans=np.tile(smpl.trans, (reps, 1))[:7200])  # fmt: skip
    short = Player(minute, frames="0:4").html()
    doc = Player(minute).html()
    data = player_data(minute)
    assert data.num_frames == 1800
    per_frame = (len(doc) - len(short)) / (1800 - 1)
    lib = len(library_blob())
    print(f"one-minute SMPL trial at 30 fps: document {len(doc) / 1e6:.2f} MB "
          f"(three.js + player {lib / 1e6:.2f} MB, glb {len(data.glb) / 1e6:.2f} MB raw), "
          f"{per_frame:.0f} bytes per frame in the document")  # fmt: skip
    assert 300 < len(data.glb) / 1800 < 1000 or len(data.glb) < 2e6
    assert len(doc) < 3.0e6
