"""Benchmark: what captured fingers cost (smplmocap.retargeting.fingers, ``--hands auto``).

    python bench/fingers.py [--runs 7]

Two retargets onto a synthetic SMPL+H body (AMASS ``model.npz`` layout, tests/family_models.py),
the model read once:
- the 65-bone Mixamo samba BVH (595 frames, every finger moving): ``hands="auto"`` (the
  captured fingers) against ``hands="mean"``, what a user gets without this feature (the same
  retarget with the mean hand written into the fingers): the fingers' cost and the ratio;
- the bundled CMU trial 07_05 (no finger chains: the mean hand either way): ``auto`` against
  ``mean``, the A/B for captures without fingers (target: within 5 %).
Prints the CPU and the load average, medians and ratios.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from _common import cpu_name, median_time
from family_models import write_smplh_amass_npz

import smplmocap
from smplmocap.body.families import SMPLH
from smplmocap.pipeline import resolve_model
from smplmocap.samples import sample_amc, sample_asf

SAMBA = ROOT.parent / "shared" / "data" / "bvh" / "blender_mixamo_samba.bvh"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    from test_retarget_families import _rewrite_npz

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "smplh" / "model.npz"
        path.parent.mkdir()
        write_smplh_amass_npz(path, n=6890, seed=21)
        _rewrite_npz(path, SMPLH)
        model = resolve_model(path)
    print(f"CPU: {cpu_name()}; load average {os.getloadavg()[0]:.2f}; medians of {args.runs}")
    cases = [("CMU 07_05 (no fingers)", smplmocap.load(sample_asf(), sample_amc()))]
    if SAMBA.is_file():
        cases.insert(0, ("Mixamo samba BVH, 65 bones", smplmocap.load(SAMBA)))
    else:
        print(f"(no {SAMBA}: the Mixamo case is skipped)")
    for label, motion in cases:
        t = {}
        for hands in ("mean", "auto", "mean", "auto"):  # interleaved, the second pair counts
            t[hands] = median_time(
                lambda m=motion, h=hands: smplmocap.retarget(m, model, hands=h), args.runs
            )
        got = smplmocap.retarget(motion, model).extra["hands"]
        print(f"{label}, {motion.num_frames} frames: hands=auto ({got}) {t['auto'] * 1000:.1f} ms, "
              f"hands=mean {t['mean'] * 1000:.1f} ms, ratio {t['auto'] / t['mean']:.3f} "
              f"(+{(t['auto'] - t['mean']) * 1000:.1f} ms)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
