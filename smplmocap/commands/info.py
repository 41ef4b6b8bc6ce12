"""``smplmocap info FILE.asf [FILE.amc]``: summarise a skeleton and, optionally, a motion."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from ..cli import add_fps_argument, add_scale_argument, check_positive


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("asf", help="ASF skeleton file")
    parser.add_argument("amc", nargs="?", help="AMC motion file (optional)")
    add_fps_argument(parser)
    add_scale_argument(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def summarise(
    asf: str, amc: str | None = None, *, fps: float | None = None, scale: float | None = None
) -> dict[str, Any]:
    """The summary as a JSON-ready dict (also used by ``run``); ``fps`` is the capture rate
    (default CMU's 120), which sets the duration."""
    from ..pipeline import read_motion

    motion = read_motion(asf, amc, scale=scale, fps=fps)  # no AMC: the rest pose
    skel = motion.skeleton
    rot = sum(1 for b in skel.bones for d in b.dof if d.startswith("r"))
    info: dict[str, Any] = {
        "asf": str(asf),
        "skeleton": skel.name,
        "version": skel.version,
        "bones": len(skel.bones),
        "bones_with_dof": sum(1 for b in skel.bones[1:] if b.dof),
        "dof": skel.num_channels,
        "rotational_dof": rot,
        "units": dict(skel.units),
        "scale_m_per_unit": skel.scale,
        "rest_height_m": round(skel.rest_height(), 6),
        "root_order": " ".join(skel.root_order),
        "root_axis": skel.root_axis,
        "bone_names": list(skel.bone_names),
    }
    if amc is not None:
        info.update(
            amc=str(amc),
            frames=motion.num_frames,
            first_frame=int(motion.frame_numbers[0]),
            last_frame=int(motion.frame_numbers[-1]),
            angle_unit=motion.angle_unit,
            fps=motion.fps,
            duration_s=round(motion.duration(), 6),
        )
    return info


def _json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinite float as None: JSON has no such numbers, and
    ``json.dumps`` would print ``NaN``/``Infinity``, which JSON readers refuse."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def run(args: argparse.Namespace) -> int:
    check_positive(args, "fps", "scale")
    info = summarise(args.asf, args.amc, fps=args.fps, scale=args.scale)
    if args.json:
        print(json.dumps(_json_safe(info), indent=2, allow_nan=False))
        return 0
    u = info["units"]
    lines = [
        f"skeleton      {info['skeleton']}  ({info['asf']})",
        f"bones         {info['bones']} (root included; {info['bones_with_dof']} bones with dof)",
        (
            f"dof           {info['dof']} channels ({info['rotational_dof']} rotational), root order "
            f"{info['root_order']}, axis {info['root_axis']}"
        ),
        (
            f"units         mass {u.get('mass')}, length {u.get('length')}, angle {u.get('angle')}"
            f"  ->  {info['scale_m_per_unit']:.6g} m per length unit"
        ),
        f"rest height   {info['rest_height_m']:.3f} m",
    ]
    if "frames" in info:
        lines += [
            f"motion        {info['amc']}",
            (
                f"frames        {info['frames']} (numbered {info['first_frame']}..{info['last_frame']}), "
                f"angles in {info['angle_unit']}"
            ),
            f"duration      {info['duration_s']:.3f} s at {info['fps']:g} fps",
        ]
    print("\n".join(lines))
    return 0
