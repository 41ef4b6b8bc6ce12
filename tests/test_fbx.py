"""FBX in (smplmocap.formats.fbx, through ufbx) and out (smplmocap.export.fbx, through Blender).

The second, independent FBX reader is Blender 3.4's importer run as a subprocess
(tests/blender_fbx.py): it reads the same files and dumps every bone's head world position per
frame, which our reading and the converted bodies are checked against. Blender also writes the
fixtures no real file here has: the FBX of a BVH, an FBX with no armature, a non-human armature
with two takes. Blender runs are shared by the module's tests (module-scoped fixtures); under
CI=true a missing Blender or ufbx fails.

Core behaviour (the export round trip, bad input) runs on the bundled CMU trial and on files
made here; the real Mixamo exports in ../shared/data/fbx add the reading and the placement.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, require_module, require_program
from scipy.spatial.transform import Rotation

SCRIPT = Path(__file__).with_name("blender_fbx.py")
FBX_DIR = SHARED_DATA / "fbx"
SAMBA = FBX_DIR / "mixamo_samba_dancing.fbx"
TURN = FBX_DIR / "mixamo_character.fbx"
SAMBA_BVH = SHARED_DATA / "bvh" / "blender_mixamo_samba.bvh"
EXPORT_FRAMES = 60

#: SMPL limb (from joint, to joint) and the Mixamo bones at its ends
LIMBS = [
    ("left_hip", "left_knee", "LeftUpLeg", "LeftLeg"),
    ("left_knee", "left_ankle", "LeftLeg", "LeftFoot"),
    ("right_hip", "right_knee", "RightUpLeg", "RightLeg"),
    ("right_knee", "right_ankle", "RightLeg", "RightFoot"),
    ("left_shoulder", "left_elbow", "LeftArm", "LeftForeArm"),
    ("left_elbow", "left_wrist", "LeftForeArm", "LeftHand"),
    ("right_shoulder", "right_elbow", "RightArm", "RightForeArm"),
    ("right_elbow", "right_wrist", "RightForeArm", "RightHand"),
]


def _ufbx():
    return require_module("ufbx", "pip install 'smplmocap[fbx]'")


def _shared():
    if not FBX_DIR.is_dir():
        pytest.skip(f"shared FBX files not found at {FBX_DIR}")


def run_blender(jobs: list[dict]) -> None:
    from smplmocap.export.fbx import blender_env

    exe = require_program("blender", "apt-get install blender")
    cmd = [exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPT),
           "--", json.dumps(jobs)]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=blender_env(),
                       stdin=subprocess.DEVNULL, check=False)  # fmt: skip
    assert r.returncode == 0, (r.stdout[-3000:], r.stderr[-3000:])


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One Blender run: its reading of the two Mixamo files, and the fixtures it writes."""
    _ufbx()
    tmp = tmp_path_factory.mktemp("fbx_blender")
    jobs: list[dict] = [
        {"op": "no_armature", "fbx": str(tmp / "cube.fbx")},
        {"op": "chain", "fbx": str(tmp / "chain.fbx")},
    ]
    if FBX_DIR.is_dir():
        jobs += [
            {"op": "dump", "fbx": str(SAMBA), "out": str(tmp / "samba.npz")},
            {"op": "dump", "fbx": str(TURN), "out": str(tmp / "turn.npz")},
            {"op": "bvh_to_fbx", "bvh": str(SAMBA_BVH), "fbx": str(tmp / "samba_from_bvh.fbx")},
        ]
    run_blender(jobs)
    return tmp


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The bundled walk's first frames exported as .glb and as Y-up and Z-up .fbx (the command
    line, which runs Blender), and Blender's reading of both FBX files."""
    _ufbx()
    require_program("blender", "apt-get install blender")
    from smplmocap import cli
    from smplmocap.samples import sample_amc, sample_asf

    tmp = tmp_path_factory.mktemp("fbx_export")
    src = [str(sample_asf()), str(sample_amc())]
    frames = ["--frames", f"0:{EXPORT_FRAMES}"]
    assert cli.main(["export", *src, "-o", str(tmp / "walk.glb"), *frames]) == 0
    assert cli.main(["export", *src, "-o", str(tmp / "walk.fbx"), *frames]) == 0
    assert cli.main(["export", *src, "-o", str(tmp / "walk_z.fbx"), "--up", "z", *frames]) == 0
    run_blender([
        {"op": "dump", "fbx": str(tmp / "walk.fbx"), "out": str(tmp / "walk_blender.npz")},
        {"op": "dump", "fbx": str(tmp / "walk_z.fbx"), "out": str(tmp / "walk_z_blender.npz")},
    ])  # fmt: skip
    return tmp


def _glb_joints(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(joint names, world positions (K, J, 3), world rotations (K, J, 3, 3)) of a .glb's skin
    at each keyframe, composed here from the file's node TRS with pygltflib."""
    from smplmocap.export.gltf import gltf_skinned_vertices

    pygltflib = require_module("pygltflib")
    g = pygltflib.GLTF2.load(str(path))
    joints = list(g.skins[0].joints)
    names = [g.nodes[i].name for i in joints]
    _, pos = gltf_skinned_vertices(path)
    # world rotations: the product of the animated local rotations down the tree
    from smplmocap.export.gltf import _accessor_array

    blob = g.binary_blob()
    anim = g.animations[0]
    k = pos.shape[0]
    local = {i: np.broadcast_to(np.eye(3), (k, 3, 3)) for i in range(len(g.nodes))}
    for i, node in enumerate(g.nodes):
        if node.rotation is not None:
            local[i] = np.broadcast_to(Rotation.from_quat(node.rotation).as_matrix(), (k, 3, 3))
    for ch in anim.channels:
        if ch.target.path == "rotation":
            q = _accessor_array(g, blob, anim.samplers[ch.sampler].output).astype(float)
            local[ch.target.node] = Rotation.from_quat(q.reshape(-1, 4)).as_matrix()
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}

    def world(i):
        return local[i] if i not in parent else world(parent[i]) @ local[i]

    rots = np.stack([world(i) for i in joints], axis=1)
    return names, pos, rots


def _heading(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(F,) degrees about +Y of the facing of a hips line (left - right) x up."""
    f = np.cross(left - right, [0.0, 1.0, 0.0])
    return np.degrees(np.arctan2(f[:, 0], f[:, 2]))


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


# ----------------------------------------------------------------------------------- reading


@pytest.mark.parametrize("name", ["samba", "turn"])
def test_reads_mixamo_as_blender_does(made, name):
    """Bone tree, frame count, rate and every bone's world position per frame as Blender's
    importer reads the file (to 0.1 mm); takes without curves ignored; units and axes. The
    Mixamo bones carry pre-rotations (up to 150 degrees), so the transform chain is tested."""
    _shared()
    from smplmocap.formats.fbx import read_fbx

    path = {"samba": SAMBA, "turn": TURN}[name]
    fbx = read_fbx(path)
    ref = np.load(made / f"{name}.npz")
    names = [str(n) for n in ref["names"]]
    assert sorted(fbx.names) == sorted(names) and len(names) == 65
    assert fbx.names[0] == "mixamorig:Hips" and fbx.parents[0] == -1
    assert fbx.take == "mixamo.com" and fbx.takes == ("mixamo.com",)  # "Take 001" is empty
    assert fbx.fps == 30.0 == float(ref["fps"])
    assert fbx.num_frames == ref["heads"].shape[0] == {"samba": 595, "turn": 506}[name]
    assert fbx.file_up == "+y" and fbx.file_unit_m == pytest.approx(0.01)
    at = [fbx.names.index(n) for n in names]
    err = np.abs(fbx.positions[:, at] - ref["heads"]).max()
    assert err < 1e-4, err
    # world rotations relative to the rest agree too (Blender's bone axes differ by a constant)
    g_ours = fbx.rotmats[:, at] @ np.swapaxes(fbx.rotmats[:1, at], -1, -2)
    g_ref = ref["rotmats"] @ np.swapaxes(ref["rotmats"][:1], -1, -2)
    ang = np.degrees(Rotation.from_matrix((np.swapaxes(g_ours, -1, -2) @ g_ref).reshape(-1, 3, 3)).magnitude())
    assert ang.max() < 0.01, ang.max()


def test_bvh_and_capture_views_keep_the_world(made):
    """to_bvh (6 channels, ZXY) and to_capture pose to the file's bone positions."""
    _shared()
    from smplmocap.capture.mocap import forward_kinematics
    from smplmocap.formats.bvh import bvh_joint_positions
    from smplmocap.formats.fbx import BVH_CHANNELS, read_fbx

    fbx = read_fbx(SAMBA)
    b = fbx.to_bvh()
    assert b.channels == (BVH_CHANNELS,) * 65 and b.frame_time == pytest.approx(1 / 30)
    assert np.abs(bvh_joint_positions(b) - fbx.positions).max() < 1e-9
    cap = fbx.to_capture()  # a segment rig: the bones, and fixed branch joints between them
    _, starts, _ = forward_kinematics(cap)
    at = [cap.rig.names.index(n) for n in fbx.names]
    assert np.abs(starts[:, at] - fbx.positions).max() < 1e-9
    assert np.allclose(b.rest_positions(), fbx.rest_positions)


@pytest.mark.parametrize("name", ["samba", "turn"])
def test_converted_body_follows_the_fbx(made, name):
    """The SMPL body from the FBX (load_trial, the stand-in body): every limb within 2 degrees
    of Blender's bone positions in every frame, the heading (hips line) within 3 degrees through
    the whole take (the 360-degree turn included), the pelvis on the hips, the feet on the floor."""
    _shared()
    from smplmocap.pipeline import load_trial

    trial = load_trial({"samba": SAMBA, "turn": TURN}[name])
    smpl, model = trial.smpl, trial.model
    assert smpl is not None, trial.message
    out = model.forward(smpl.pose, smpl.betas, smpl.trans)
    joints = np.asarray(out.joints, np.float64)
    verts = np.asarray(out.vertices, np.float64)
    jn = list(model.joint_names)
    ref = np.load(made / f"{name}.npz")
    names = [str(n) for n in ref["names"]]
    heads = ref["heads"]
    assert joints.shape[0] == heads.shape[0]

    def bone(b):
        return heads[:, names.index("mixamorig:" + b)]

    worst = {}
    for a, b, ra, rb in LIMBS:
        ang = _angles(joints[:, jn.index(b)] - joints[:, jn.index(a)], bone(rb) - bone(ra))
        worst[f"{a}->{b}"] = float(ang.max())
    assert max(worst.values()) <= 2.0, worst
    ref_heading = _heading(bone("LeftUpLeg"), bone("RightUpLeg"))
    dh = (_heading(joints[:, 1], joints[:, 2]) - ref_heading + 180) % 360 - 180
    assert np.abs(dh).max() <= 3.0, np.abs(dh).max()
    if name == "turn":  # the take really turns once round
        unwrapped = np.degrees(np.unwrap(np.radians(ref_heading)))
        assert np.ptp(unwrapped) >= 360.0
    gap = np.linalg.norm(joints[:, 0] - bone("Hips"), axis=1)
    assert gap.max() <= 0.05, gap.max()  # SMPL's pelvis sits a little off Mixamo's hips joint
    # the capture's floor is y = 0 (its toes touch it); the body's lowest point stays on it
    toes = min(bone("LeftToe_End")[:, 1].min(), bone("RightToe_End")[:, 1].min())
    assert abs(toes) < 0.01
    low = verts[..., 1].min(axis=1)
    assert abs(np.median(low)) <= 0.02 and low.min() >= -0.03, (np.median(low), low.min())


def test_bvh_and_blender_fbx_of_it_give_the_same_body(made):
    """The Blender-written samba BVH and the FBX Blender writes from it (imported at Blender's
    default scale, so the FBX says 1 unit = 1 cm but holds a 174 m body: the unit is then taken
    from the body's height) convert to the same SMPL motion within 1 degree per joint."""
    _shared()
    from smplmocap.pipeline import load_trial

    a = load_trial(SAMBA_BVH).smpl
    b = load_trial(made / "samba_from_bvh.fbx").smpl
    assert a.num_frames == b.num_frames == 595
    assert b.fps == pytest.approx(a.fps, rel=1e-5)
    n, j = a.num_frames, 22
    ra = Rotation.from_rotvec(a.pose[:, :j].reshape(-1, 3))
    rb = Rotation.from_rotvec(b.pose[:, :j].reshape(-1, 3))
    ang = np.degrees((ra.inv() * rb).magnitude()).reshape(n, j)
    assert ang.max() <= 1.0, ang.max(axis=0)
    assert np.abs(a.trans - b.trans).max() <= 0.01
    assert np.abs(a.betas - b.betas).max() <= 1e-3


def test_takes_by_name(made):
    """--take picks a stack by its FBX name (the empty Take 001 too: the rest, 101 frames);
    several animated takes without --take, or an unknown name, is a one-line error."""
    from smplmocap.formats.fbx import FBXReadError, read_fbx

    chain = made / "chain.fbx"
    with pytest.raises(FBXReadError, match=r"2 animated takes .*--take NAME"):
        read_fbx(chain)
    wag = read_fbx(chain, take="Armature|wag")
    curl = read_fbx(chain, take="Armature|curl")
    assert wag.names == curl.names and len(wag.names) == 4
    assert not np.allclose(wag.rotmats, curl.rotmats)
    with pytest.raises(FBXReadError, match=r"no take named 'walk' \(takes: "):
        read_fbx(chain, take="walk")
    if FBX_DIR.is_dir():
        rest = read_fbx(TURN, take="Take 001")
        assert rest.take == "Take 001" and rest.num_frames == 101


def test_ascii_fbx(tmp_path):
    """An ASCII FBX 7.5 (written by assimp, the third party that writes them, from the Mixamo
    turn): the same 65 bones, tree and rest (the skin's bind pose) as the binary original, to
    0.1 mm. (assimp re-times the take on the way, 24 fps and its own key times, so the frames
    are not compared.)"""
    _shared()
    from smplmocap.formats.fbx import read_fbx

    exe = require_program("assimp", "apt-get install assimp-utils")
    path = tmp_path / "turn_ascii.fbx"
    r = subprocess.run([exe, "export", str(TURN), str(path), "-ffbxa"], capture_output=True,
                       text=True, timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert path.read_bytes().startswith(b"; FBX 7.")
    a, orig = read_fbx(path), read_fbx(TURN)
    assert a.ascii and not orig.ascii and a.version >= 7000
    assert sorted(a.names) == sorted(orig.names) and a.take == "mixamo.com"
    at = [a.names.index(n) for n in orig.names]
    assert [orig.names[p] if p >= 0 else None for p in orig.parents] == [
        a.names[p] if p >= 0 else None for p in a.parents[at]
    ]
    assert np.abs(orig.rest_positions - a.rest_positions[at]).max() < 1e-4
    assert a.num_frames > 300 and a.file_unit_m == pytest.approx(0.01)


# ---------------------------------------------------------------------------------- commands


def test_commands_take_fbx(made, tmp_path, capsys):
    """info, convert (and --batch finding .fbx), fidelity and smplmocap.load on an FBX."""
    _shared()
    import smplmocap
    from smplmocap import cli

    assert cli.main(["info", str(TURN), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "fbx" and info["take"] == "mixamo.com" and info["frames"] == 506
    assert info["joints"] == 65 and info["file_up_axis"] == "+y"
    out = tmp_path / "turn.npz"
    assert cli.main(["convert", str(TURN), "-o", str(out)]) == 0
    assert np.load(out)["poses"].shape[0] == 506
    batch = tmp_path / "in"
    (batch / "sub").mkdir(parents=True)
    (batch / "sub" / "turn.fbx").symlink_to(TURN)
    assert cli.main(["convert", "--batch", str(batch), "-o", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "sub" / "turn.npz").is_file()
    motion = smplmocap.load(str(TURN))
    assert motion.num_frames == 506 and motion.fbx.take == "mixamo.com"
    report = tmp_path / "fidelity.png"
    assert cli.main(["fidelity", str(SAMBA), "-o", str(report)]) == 0 and report.is_file()


# ------------------------------------------------------------------------------------ export


def test_export_reads_back_in_ufbx(exported):
    """The exported .fbx, read back with ufbx: the .glb's joints (smplx names), frame count and
    rate, world positions within 1e-4 m and world rotations within 0.01 degrees of the .glb's;
    the file is in centimetres with Y up (and Z up on request)."""
    from smplmocap.formats.fbx import read_fbx

    names, pos, rots = _glb_joints(exported / "walk.glb")
    assert pos.shape[0] == EXPORT_FRAMES
    for fname, up in (("walk.fbx", "+y"), ("walk_z.fbx", "+z")):
        fbx = read_fbx(exported / fname)
        assert sorted(fbx.names) == sorted(names) and fbx.names[0] == "pelvis"
        assert fbx.num_frames == EXPORT_FRAMES and fbx.fps == pytest.approx(120.0)
        assert fbx.file_up == up and fbx.file_unit_m == pytest.approx(0.01)
        at = [fbx.names.index(n) for n in names]
        assert np.abs(fbx.positions[:, at] - pos).max() < 1e-4
        g = fbx.rotmats[:, at] @ np.swapaxes(fbx.rest_rotmats[at], -1, -2)[None]
        ang = np.degrees(Rotation.from_matrix((np.swapaxes(g, -1, -2) @ rots).reshape(-1, 3, 3)).magnitude())
        assert ang.max() < 0.01, ang.max()


def test_export_reads_back_in_blender(exported):
    """Blender's FBX importer reads both exported files with the .glb's bones, frames and joint
    world positions (within 1e-4 m)."""
    names, pos, _ = _glb_joints(exported / "walk.glb")
    for dump in ("walk_blender.npz", "walk_z_blender.npz"):
        ref = np.load(exported / dump)
        bl = [str(n) for n in ref["names"]]
        assert sorted(bl) == sorted(names)
        assert ref["heads"].shape[0] == EXPORT_FRAMES
        at = [bl.index(n) for n in names]
        assert np.abs(ref["heads"][:, at] - pos).max() < 1e-4, dump


def test_exported_fbx_converts_back_to_the_same_body(exported):
    """The exported Y-up and Z-up files read as the same capture, and retargeted onto the same
    body they give back the motion that was exported: every body joint within 0.01 degree,
    the path the same up to one vertical offset (the feet are grounded on the clip alone)."""
    from smplmocap.pipeline import load_trial
    from smplmocap.samples import sample_amc, sample_asf

    orig = load_trial(sample_asf(), sample_amc()).smpl
    a = load_trial(exported / "walk.fbx").smpl
    b = load_trial(exported / "walk_z.fbx").smpl
    n, j = EXPORT_FRAMES, 22
    assert a.num_frames == b.num_frames == n

    def worst(x, y):
        rx = Rotation.from_rotvec(x.pose[:n, :j].reshape(-1, 3))
        ry = Rotation.from_rotvec(y.pose[:n, :j].reshape(-1, 3))
        return float(np.degrees((rx.inv() * ry).magnitude()).max())

    assert worst(a, b) < 1e-3 and np.abs(a.trans - b.trans).max() < 1e-5
    assert worst(orig, a) < 0.01
    d = np.asarray(a.trans, float) - np.asarray(orig.trans[:n], float)
    assert np.abs(d - d.mean(axis=0)).max() < 1e-3 and np.abs(d[:, [0, 2]]).max() < 1e-3, d.mean(axis=0)


def test_export_without_blender_says_how_to_install(tmp_path, monkeypatch, capsys):
    from smplmocap import cli
    from smplmocap.samples import sample_amc, sample_asf

    monkeypatch.setenv("SMPLMOCAP_BLENDER", str(tmp_path / "no-blender"))
    out = tmp_path / "walk.fbx"
    assert cli.main(["export", str(sample_asf()), str(sample_amc()), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Blender" in err[0] and "apt-get install blender" in err[0], err
    assert not out.exists()


# --------------------------------------------------------------------------------- bad input


def _bad_files(made: Path, tmp: Path) -> dict[str, Path]:
    files = {"no armature": made / "cube.fbx"}
    good = (made / "chain.fbx").read_bytes()
    files["truncated"] = tmp / "truncated.fbx"
    files["truncated"].write_bytes(good[: len(good) // 2])
    rng = np.random.default_rng(0)
    corrupt = bytearray(good)
    corrupt[200:] = bytes(rng.integers(0, 256, len(good) - 200, dtype=np.uint8))
    files["corrupt"] = tmp / "corrupt.fbx"
    files["corrupt"].write_bytes(bytes(corrupt))
    files["obj renamed"] = tmp / "cube_obj.fbx"
    files["obj renamed"].write_text("# Blender OBJ\no Cube\nv 1 1 1\nv 1 -1 1\nv -1 1 1\nf 1 2 3\n")
    files["empty"] = tmp / "empty.fbx"
    files["empty"].write_bytes(b"")
    return files


def test_bad_fbx_is_one_line_and_exit_1(made, tmp_path):
    """Truncated, corrupt, no armature, a renamed .obj, empty, a non-human armature: one line on
    stderr, exit 1, no traceback, no crash, within a bounded time (a subprocess each)."""
    files = _bad_files(made, tmp_path)
    cases = [(k, ["info", str(p)]) for k, p in files.items()]
    cases.append(("not human", ["convert", str(made / "chain.fbx"), "--take", "Armature|wag",
                                "-o", str(tmp_path / "chain.npz")]))  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    for what, argv in cases:
        r = subprocess.run([sys.executable, "-m", "smplmocap.cli", *argv], capture_output=True,
                           text=True, timeout=120, env=env, check=False)  # fmt: skip
        lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
        assert r.returncode == 1, (what, r.returncode, r.stderr)
        assert len(lines) == 1 and "Traceback" not in r.stderr, (what, r.stderr)
        assert str(argv[1]) in lines[0], (what, lines)
    assert not (tmp_path / "chain.npz").exists()


def test_reading_is_bounded(made, monkeypatch):
    """The file size and the bone samples a take may need are limited (smplmocap.limits)."""
    from smplmocap import limits
    from smplmocap.formats.fbx import FBXReadError, read_fbx

    chain = made / "chain.fbx"
    monkeypatch.setattr(limits, "MAX_FBX_FILE_BYTES", 1000)
    with pytest.raises(FBXReadError, match="over the 1000 accepted"):
        read_fbx(chain, take="Armature|wag")
    monkeypatch.setattr(limits, "MAX_FBX_FILE_BYTES", 1 << 30)
    monkeypatch.setattr(limits, "MAX_FBX_SAMPLES", 50)
    with pytest.raises(FBXReadError, match="bone samples accepted"):
        read_fbx(chain, take="Armature|wag")
    monkeypatch.setattr(limits, "MAX_BONES", 3)
    with pytest.raises(FBXReadError, match="4 bones, over the 3"):
        read_fbx(chain, take="Armature|wag")


def _fresh_python(code: str, args: list[str], timeout: float) -> subprocess.CompletedProcess:
    """``code`` run by a new interpreter on this tree with ``args`` as its arguments: a crash in
    the native reader shows as its exit code, not as this test process dying."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=timeout, env=env, check=False)  # fmt: skip


def test_many_reads_in_one_process(made, tmp_path):
    """ufbx's Python objects never outlive their scene: good and bad files read over and over
    in one process, with garbage collections between, and a clean exit."""
    files = [str(made / "chain.fbx"), str(made / "cube.fbx")]
    files += [str(p) for p in _bad_files(made, tmp_path).values()]
    code = (
        "import gc, sys\n"
        "from smplmocap.formats.fbx import read_fbx\n"
        "from smplmocap.errors import SmplmocapError\n"
        "for k in range(4):\n"
        "    for f in sys.argv[1:]:\n"
        "        try:\n"
        "            read_fbx(f, take='Armature|curl' if f.endswith('chain.fbx') else None)\n"
        "        except SmplmocapError:\n"
        "            pass\n"
        "        gc.collect()\n"
        "print('ok')\n"
    )
    r = _fresh_python(code, files, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stderr[-2000:])


def test_input_kind_and_missing_ufbx(tmp_path, monkeypatch):
    from smplmocap.errors import MissingDependencyError
    from smplmocap.formats.fbx import FBX_MAGIC, read_fbx
    from smplmocap.pipeline import input_kind

    assert input_kind(tmp_path / "missing.fbx") == "fbx"
    named = tmp_path / "capture.bin"
    named.write_bytes(FBX_MAGIC + b"\x1a\x00" + bytes(30))
    assert input_kind(named) == "fbx"
    ascii_fbx = tmp_path / "capture.txt"
    ascii_fbx.write_text("; FBX 7.4.0 project file\n")
    assert input_kind(ascii_fbx) == "fbx"
    monkeypatch.setitem(sys.modules, "ufbx", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'smplmocap\[fbx\]'"):
        read_fbx(named)


def test_mutated_fbx_never_crashes(made, tmp_path):
    """200 mutations of a real (Blender-written) FBX, byte flips, zeroed runs, cuts and
    duplicated blocks (seeded): every one is read or refused with FBXReadError, in one process
    (a subprocess: a crash in the native reader would show as its exit code), within bounds."""
    good = (made / "chain.fbx").read_bytes()
    rng = np.random.default_rng(21)
    paths = []
    for k in range(200):
        data = bytearray(good)
        kind = k % 4
        if kind == 0:  # flip bytes
            for at in rng.integers(0, len(data), int(rng.integers(1, 40))):
                data[at] ^= int(rng.integers(1, 256))
        elif kind == 1:  # zero a run (counts, offsets, array lengths)
            at, n = int(rng.integers(0, len(data) - 64)), int(rng.integers(4, 64))
            data[at : at + n] = bytes(n)
        elif kind == 2:  # cut
            data = data[: int(rng.integers(27, len(data)))]
        else:  # a block repeated
            at, n = int(rng.integers(0, len(data) - 256)), int(rng.integers(8, 256))
            data[at:at] = data[at : at + n]
        p = tmp_path / f"m{k:03d}.fbx"
        p.write_bytes(bytes(data))
        paths.append(str(p))
    code = (
        "import sys\n"
        "from smplmocap.formats.fbx import FBXReadError, read_fbx\n"
        "bad = []\n"
        "for f in sys.argv[1:]:\n"
        "    try:\n"
        "        read_fbx(f, take='Armature|wag')\n"
        "    except FBXReadError as e:\n"
        "        assert '\\n' not in str(e) and str(e).startswith(f), e\n"
        "    except Exception as e:\n"
        "        bad.append(f'{f}: {type(e).__name__}: {e}')\n"
        "print('\\n'.join(bad) or 'ok')\n"
    )
    r = _fresh_python(code, paths, timeout=600)
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
