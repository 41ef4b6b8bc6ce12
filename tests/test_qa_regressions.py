"""Regressions found by using the command line as a new user would (one test per fix)."""

from __future__ import annotations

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
