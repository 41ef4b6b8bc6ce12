"""BVH parse + forward kinematics: smplmocap against bvhio (PyPI), same files, same run.

Usage: PYTHONPATH=. python bench/bvh_parse_fk.py [FILES...] (default: ../shared/data/bvh/*.bvh)
Prints the CPU, then per file the median of 7 runs of (parse, parse + world positions of every
joint in every frame) for both libraries and the ratio.
"""

from __future__ import annotations

import glob
import platform
import sys
from pathlib import Path

from _common import cpu_name, median_time


def ours(path: str, fk: bool) -> None:
    from smplmocap.capture.fk import forward_kinematics
    from smplmocap.formats.bvh import read_bvh

    b = read_bvh(path)
    if fk:
        forward_kinematics(b.to_capture(1.0))


def theirs(path: str, fk: bool) -> None:
    import bvhio

    if not fk:
        bvhio.readAsBvh(path)
        return
    root = bvhio.readAsHierarchy(path)
    joints = root.layout()
    for f in range(len(root.Keyframes)):
        root.loadPose(f)
        for j, _, _ in joints:
            _ = j.PositionWorld


def main(argv: list[str]) -> int:
    files = argv or sorted(
        glob.glob(str(Path(__file__).resolve().parents[2] / "shared/data/bvh/*.bvh"))
    )
    print(f"CPU: {cpu_name()}; Python {platform.python_version()}")
    print(
        f"{'file':<28}{'ours parse':>11}{'bvhio parse':>12}{'ratio':>7}{'ours +FK':>10}{'bvhio +FK':>11}{'ratio':>8}"
    )
    for f in files:
        o_p = median_time(lambda f=f: ours(f, False))
        t_p = median_time(lambda f=f: theirs(f, False))
        o_f = median_time(lambda f=f: ours(f, True))
        t_f = median_time(lambda f=f: theirs(f, True), 3)
        print(f"{Path(f).name:<28}{o_p*1e3:9.1f}ms{t_p*1e3:10.1f}ms{t_p/o_p:6.1f}x"
              f"{o_f*1e3:8.1f}ms{t_f*1e3:9.1f}ms{t_f/o_f:7.1f}x")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
