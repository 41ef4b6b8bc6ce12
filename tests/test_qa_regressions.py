"""Regressions found by using the command line as a new user would (one test per fix)."""

from __future__ import annotations

import numpy as np
from conftest import require_module

import smplmocap
from smplmocap.cli import main
from smplmocap.samples import sample_amc, sample_asf
from smplmocap.smpl_model import SMPLModel


def test_notes_on_a_stored_motion_name_the_npz_not_its_capture(tmp_path, caplog):
    """A note about a stored motion names the .npz given, not the AMC it was converted from."""
    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 20), SMPLModel.load())
    p = tmp_path / "stored.npz"
    smpl.save(p, up="z", layout="smplh")  # a 52-joint file: the stand-in plays its body joints
    assert main(["export", str(p), "-o", str(tmp_path / "o.bvh")]) == 0
    notes = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert notes and all(n.startswith("stored.npz:") for n in notes), notes
    assert not any("07_05.amc" in n for n in notes), notes


def test_info_of_an_npz_converted_from_a_bvh_names_the_bvh_once(tmp_path, capsys):
    """A BVH is skeleton and motion in one file: `info` says `source walk.bvh`, not `walk.bvh + walk.bvh`."""
    from smplmocap.export import export_bvh

    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 20), SMPLModel.load())
    bvh = export_bvh(smpl, SMPLModel.load(), tmp_path / "walk.bvh") or tmp_path / "walk.bvh"
    out = tmp_path / "walk.npz"
    assert main(["convert", str(bvh), "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    source = [line for line in capsys.readouterr().out.splitlines() if line.startswith("source")]
    assert source == ["source        walk.bvh"], source


def test_export_to_an_unknown_suffix_is_refused_not_a_folder_of_obj(tmp_path, capsys):
    """`export -o walk.glbb` (a typo) was a folder of 517 OBJ files; now one line, exit 1."""
    out = tmp_path / "walk.glbb"
    assert main(["export", str(sample_asf()), str(sample_amc()), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert not out.exists()
    assert err.count("\n") == 1 and "walk.glbb: cannot write .glbb" in err, err
    folder = tmp_path / "walk.v2"  # a folder with a dot: say so with a trailing slash
    assert main(["export", str(sample_asf()), str(sample_amc()), "--frames", "0:2",
                 "-o", f"{folder}/"]) == 0  # fmt: skip
    assert sorted(p.name for p in folder.iterdir()) == ["frame_0000.obj", "frame_0001.obj"]


def test_view_render_export_take_the_capture_options_convert_takes(tmp_path, caplog):
    """`--scale`, `--joint-map`, `--capture-up` work in every command that reads a capture
    (view and render refused them as unrecognised arguments, export refused --scale)."""
    from smplmocap.cli import build_parser

    parser = build_parser()
    for cmd in ("view", "render", "export", "convert", "fidelity"):
        extra = ["-o", "x"] if cmd != "view" else []
        args = parser.parse_args([cmd, "walk.bvh", *extra, "--scale", "0.01", "--joint-map", "m.json",
                                  "--capture-up", "z"])  # fmt: skip
        assert (args.scale, args.joint_map, args.capture_up) == (0.01, "m.json", "z"), cmd
    # the options reach the reading and the retargeting
    bad = tmp_path / "map.json"
    bad.write_text('{"left_hip": "NoSuchBone"}')
    assert main(["render", str(sample_asf()), str(sample_amc()), "--joint-map", str(bad), "--frames", "0:1",
                 "--size", "64x48", "-o", str(tmp_path / "r") + "/", "--no-progress"]) == 0  # fmt: skip
    assert "NoSuchBone" in caplog.text  # skeleton only, and why
    outs = []
    for scale in ("0.05", "0.06"):
        out = tmp_path / f"s{scale}.bvh"
        assert main(["export", str(sample_asf()), str(sample_amc()), "--frames", "0:1", "--scale", scale,
                     "--no-ground", "-o", str(out)]) == 0  # fmt: skip
        outs.append(out.read_text().splitlines()[-1])
    assert outs[0] != outs[1]  # the root translation follows the length unit


def test_help_names_the_inputs_and_bodies_the_commands_take():
    """The command list said info and convert take ASF/AMC only, and -m an SMPL model."""
    from smplmocap.cli import build_parser

    parser = build_parser()
    text = " ".join(parser.format_help().split())
    assert "info summarise a skeleton and motion (ASF/AMC, BVH) or a stored SMPL .npz" in text
    assert "convert retarget ASF/AMC or BVH to SMPL, SMPL+H or SMPL-X" in text
    sub = parser._subparsers._group_actions[0].choices["convert"]
    assert "SMPL, SMPL+H or SMPL-X" in " ".join(sub.format_help().split())


def test_a_missing_joint_map_file_is_one_line_naming_it(tmp_path, capsys):
    """`--joint-map nope.json` printed `[Errno 2] No such file or directory: 'nope.json'`."""
    for path, what in ((tmp_path / "nope.json", "joint map file not found (expected a JSON file)"),
                       (tmp_path, "is a folder, expected the joint map JSON file")):  # fmt: skip
        assert main(["convert", str(sample_asf()), str(sample_amc()), "--joint-map", str(path),
                     "-o", str(tmp_path / "o.npz")]) == 1  # fmt: skip
        assert capsys.readouterr().err == f"smplmocap convert: error: {path}: {what}\n"
    binary = tmp_path / "map.json"
    binary.write_bytes(b"\xff\xfe\x00")
    assert main(["info", str(sample_asf()), "--joint-map", str(binary)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"smplmocap info: error: {binary}: not a UTF-8") and err.count("\n") == 1


def test_a_bvh_given_with_an_amc_says_the_bvh_holds_the_motion(tmp_path, capsys):
    """`info walk.bvh 07_05.amc` read the BVH as an ASF: `walk.bvh:1: expected a ':' section keyword`."""
    bvh = tmp_path / "walk.bvh"
    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 5), SMPLModel.load())
    from smplmocap.export import export_bvh

    export_bvh(smpl, SMPLModel.load(), bvh)
    for cmd in (["info"], ["convert", "-o", str(tmp_path / "o.npz")], ["export", "-o", str(tmp_path / "o.glb")]):
        assert main([*cmd, str(bvh), str(sample_amc())]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "walk.bvh is a BVH file, skeleton and motion in one; give no AMC" in err
    assert main(["info", str(tmp_path / "nope.bvh"), str(sample_amc())]) == 1
    assert "nope.bvh" in capsys.readouterr().err  # a missing file is still said to be missing


def test_info_of_a_resampled_npz_states_the_capture_rate(tmp_path, capsys):
    """`convert --out-fps 30` keeps the capture's 120 Hz in the file; `info` now says so."""
    out = tmp_path / "walk30.npz"
    assert main(["convert", str(sample_asf()), str(sample_amc()), "--out-fps", "30", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "at 30 fps (resampled; captured at 120 fps)" in text, text
    assert main(["info", str(out), "--json"]) == 0
    import json

    assert json.loads(capsys.readouterr().out)["capture_fps"] == 120.0


def test_render_states_what_it_wrote_as_the_other_commands_do(tmp_path, capsys):
    """Every command's status line starts `smplmocap COMMAND:`; render's was a bare `wrote ...`."""
    out = tmp_path / "f"
    assert main(["render", str(sample_asf()), str(sample_amc()), "--frames", "0:1", "--size", "64x48",
                 "--no-progress", "-o", f"{out}/"]) == 0  # fmt: skip
    assert capsys.readouterr().err.splitlines()[-1].startswith(f"smplmocap render: wrote {out}")


def test_view_screenshot_never_replaces_a_file_without_overwrite(tmp_path, capsys):
    """`view --screenshot shot.png` replaced an existing shot.png silently."""
    require_module("pygame", "the viewer needs it")
    shot = tmp_path / "shot.png"
    shot.write_bytes(b"mine")
    assert main(["view", str(sample_asf()), str(sample_amc()), "--screenshot", str(shot)]) == 1
    err = capsys.readouterr().err
    assert err == f"smplmocap view: error: {shot}: already exists (pass overwrite=True / --overwrite to replace it)\n"
    assert shot.read_bytes() == b"mine"


def test_a_bvh_height_warning_with_scale_given_says_check_it(tmp_path, caplog):
    """With `--scale` given, the warning said `pass --scale ... if the length unit is not given`."""
    from smplmocap.export import export_bvh

    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 5), SMPLModel.load())
    bvh = tmp_path / "walk.bvh"
    export_bvh(smpl, SMPLModel.load(), bvh, units="cm")
    assert main(["info", str(bvh), "--scale", "0.05"]) == 0
    assert "outside the human range 1.0-2.3 m; check the --scale given (metres per file unit)" in caplog.text
    assert "not given" not in caplog.text


def test_a_model_in_amass_gender_folders_takes_the_folder_gender(tmp_path):
    """AMASS ships SMPL+H as smplh/{female,male,neutral}/model.npz; without a `gender` key in the
    file the gender was "unknown", and `convert` wrote gender "unknown" into the AMASS file."""
    from family_models import write_smplh_amass_npz

    for g in ("female", "male", "neutral"):
        p = tmp_path / "smplh" / g / "model.npz"
        p.parent.mkdir(parents=True)
        write_smplh_amass_npz(p, n=60)
        d = dict(np.load(p))
        del d["gender"]
        np.savez(p, **d)
        assert SMPLModel.load(p).gender == g
    other = tmp_path / "body" / "model.npz"
    other.parent.mkdir()
    np.savez(other, **d)
    assert SMPLModel.load(other).gender == "unknown"  # nothing tells: not guessed


def test_info_into_a_pipe_closed_early_is_no_traceback(tmp_path):
    """`smplmocap info ... | head -1` ended in a BrokenPipeError traceback."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    code = "import sys; from smplmocap.cli import main; sys.exit(main(sys.argv[1:]))"
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has left before anything is written, as `head -1` leaves
    try:
        r = subprocess.run([sys.executable, "-c", code, "info", str(sample_asf()), str(sample_amc())],
                           stdout=write_end, stderr=subprocess.PIPE, env=env, timeout=120, check=False)  # fmt: skip
    finally:
        os.close(write_end)
    assert r.returncode == 141 and r.stderr == b"", r.stderr.decode()


def test_convert_of_a_stored_npz_says_it_is_converted_already(tmp_path, capsys):
    """`convert walk.npz -o x.npz` said `need SUBJECT.asf MOTION.amc, or MOTION.bvh`."""
    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 5), SMPLModel.load())
    p = tmp_path / "walk.npz"
    smpl.save(p)
    assert main(["convert", str(p), "-o", str(tmp_path / "x.npz")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{p}: an SMPL motion .npz is converted already" in err, err


def test_a_motion_of_unknown_gender_gets_no_gender_note(tmp_path, caplog):
    """A motion whose gender is "unknown" (a model file that names none) on a female body said
    "the motion is for a unknown body, the model is female"; a real difference is still said."""
    from dataclasses import replace

    from smplmocap.body.body_match import match_motion

    smpl = smplmocap.retarget(smplmocap.load(sample_asf(), sample_amc()).crop(0, 3), SMPLModel.load())
    model = SMPLModel.load()
    object.__setattr__(model, "gender", "female")
    object.__setattr__(model, "is_standin", False)
    assert not any("gender" in n or "body, the model is" in n
                   for n in match_motion(replace(smpl, gender="unknown"), model).notes)  # fmt: skip
    assert any("for a male body, the model is female" in n
               for n in match_motion(replace(smpl, gender="male"), model).notes)  # fmt: skip


def test_view_frame_outside_the_trial_is_refused(capsys):
    """`view --frame 9999` (or -5) on a 517-frame trial opened at a clamped frame, silently."""
    require_module("pygame", "the viewer needs it")
    for frame in ("9999", "-5", "517"):
        assert main(["view", str(sample_asf()), str(sample_amc()), "--frame", frame]) == 1
        assert capsys.readouterr().err == (
            f"smplmocap view: error: --frame {frame}: the trial has 517 frame(s), expected 0..516\n"
        )
