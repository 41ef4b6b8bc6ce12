"""``smplmocap info FILE.asf [FILE.amc]`` or ``smplmocap info MOTION.bvh|.fbx``: summarise a skeleton
and, optionally, a motion; ``--joint-map`` adds the SMPL joint map chosen for it.
``smplmocap info MOTION.npz``: a stored SMPL, SMPL+H or SMPL-X motion (smplmocap's or AMASS's):
its family, frames, rate, betas, gender and up axis."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..asf_amc import Motion
from ..body.smpl_motion import heading_deg
from ..capture.fk import forward_kinematics
from ..capture.glitches import Glitch, find_glitches, glitch_table, limit_per_frame
from ..capture.joint_map import auto_joint_map, load_joint_map_file
from ..errors import UsageError
from ..formats.bvh import BVH, UNIT_SCALES
from ..imitator import rig_fingers
from ..pipeline import _split_finger_overrides, input_kind, read_motion
from ._args import add_capture_up_argument, add_fps_argument, add_scale_argument, check_positive


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("asf", help="ASF skeleton file, or one motion .bvh, .fbx or .npz")
    parser.add_argument("amc", nargs="?", help="AMC motion file (optional)")
    add_fps_argument(parser)
    add_scale_argument(parser)
    add_capture_up_argument(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--joint-map", nargs="?", const=True, default=None, metavar="FILE.json",
        help="print the SMPL joint map chosen for the skeleton, with per-joint confidence "
        "(optionally with the overrides in FILE.json applied)",
    )  # fmt: skip


def summarise(
    asf: str,
    amc: str | None = None,
    *,
    fps: float | None = None,
    scale: float | None = None,
    joint_map: Any = None,
    capture_up: str | None = None,
    take: str | None = None,
) -> dict[str, Any]:
    """The summary as a JSON-ready dict (also used by ``run``); ``fps`` is the capture rate
    (default CMU's 120, a BVH's own), which sets the duration. ``joint_map`` True (or a JSON
    overrides path) adds ``joint_map``: SMPL joint -> {bone, confidence, how}, and ``finger_map``:
    SMPL+H finger joint (``left_index1`` ...) -> the same, for the finger chains found."""
    if input_kind(asf) == "npz":
        if joint_map is not None and joint_map is not False:
            raise UsageError(f"{asf}: --joint-map is for captures; a stored SMPL motion has SMPL's joints")
        return summarise_npz(asf, amc, fps=fps)
    motion = read_motion(asf, amc, scale=scale, fps=fps, capture_up=capture_up, take=take)  # no AMC: rest
    rig = motion.rig
    bvh = motion.source if isinstance(motion.source, BVH) else None
    info: dict[str, Any] = {"asf": str(asf), **_skeleton_summary(motion)}
    if bvh is not None:
        unit = next((k for k, v in UNIT_SCALES.items() if v == rig.length_scale), None)
        info.update(
            format="bvh",
            orientation=str(motion.orientation),
            joints=len(bvh.names),
            bone_names=list(bvh.names),
            length_unit=unit or "given by --scale",
            scale_from="--scale" if scale is not None else "detected from the body's height",
        )
        fbx = getattr(motion, "fbx", None)
        if fbx is not None:  # read into metres, Y-up (smplmocap.formats.fbx)
            info.update(
                format="fbx",
                fbx_version=fbx.version,
                fbx_ascii=fbx.ascii,
                take=fbx.take,
                animated_takes=list(fbx.takes),
                file_up_axis=fbx.file_up,
                file_unit_m=fbx.file_unit_m,
                length_unit="m (converted from the file's unit)" if scale is None else "given by --scale",
                scale_from="--scale" if scale is not None else "the file's unit scale",
            )
    if amc is not None or bvh is not None:
        info.update(
            amc=str(amc if amc is not None else asf),
            frames=motion.num_frames,
            first_frame=int(motion.frame_numbers[0]) if motion.num_frames else 0,
            last_frame=int(motion.frame_numbers[-1]) if motion.num_frames else 0,
            angle_unit=motion.angle_unit,
            fps=motion.fps,
            duration_s=round(motion.duration(), 6),
        )
        info["glitches"] = _glitches(motion)
        if motion.num_frames:
            info["heading_deg"] = round(_heading(motion), 3)
    if joint_map is not None and joint_map is not False:
        overrides = None if joint_map is True else load_joint_map_file(joint_map)
        overrides, finger_map = _split_finger_overrides(overrides)
        m = auto_joint_map(rig, overrides)
        info["joint_map"] = {
            k: {"bone": v, "confidence": round(m.confidence[k], 2), "how": m.how[k]}
            for k, v in m.joint_map.items()
        }
        table = m.table()
        # the finger joints of SMPL+H / SMPL-X (smplmocap.retargeting.fingers), as the imitator finds them
        rows = rig_fingers(rig, m.joint_map, finger_map).joint_rows()
        info["finger_map"] = {}  # SMPL+H finger joint -> {bone, confidence, how}
        for joint, bone, conf, how in rows:
            info["finger_map"][joint] = {"bone": bone, "confidence": round(conf, 2), "how": how}
            table += f"\n{joint:<16}{bone:<28}{conf:>10.2f}  {how}"
        if not rows:
            table += "\n(no finger bones: SMPL+H / SMPL-X hands take the model's mean hand)"
        info["joint_map_table"] = table
    return info


def _skeleton_summary(capture) -> dict[str, Any]:
    """What the skeleton is: an ASF's own header and bones (its Acclaim view), any other rig's
    joints (a BVH's segment rig: its joints and the branches between them)."""
    src = capture.source
    if isinstance(src, Motion):
        skel = src.skeleton
        return {
            "skeleton": skel.name,
            "version": skel.version,
            "bones": len(skel.bones),
            "bones_with_dof": sum(1 for b in skel.bones[1:] if b.dof),
            "dof": skel.num_channels,
            "rotational_dof": sum(1 for b in skel.bones for d in b.dof if d.startswith("r")),
            "units": dict(skel.units),
            "scale_m_per_unit": skel.scale,
            "rest_height_m": round(skel.rest_height(), 6),
            "root_order": " ".join(skel.root_order),
            "root_axis": skel.root_axis,
            "bone_names": list(skel.bone_names),
        }
    rig = capture.rig
    return {
        "skeleton": rig.name,
        "version": "",
        "bones": len(rig.names),
        "bones_with_dof": sum(1 for c in rig.channels[1:] if c),
        "dof": rig.num_channels,
        "rotational_dof": sum(1 for cs in rig.channels for c in cs if c.startswith("r")),
        "units": {"mass": 1.0, "length": 1.0, "angle": rig.angle_unit},
        "scale_m_per_unit": rig.length_scale,
        "rest_height_m": round(rig.rest_height(), 6),
        "root_order": " ".join(c.upper() for c in rig.channels[0]) if rig.channels else "",
        "root_axis": "XYZ",
        "bone_names": list(rig.names),
    }


def summarise_npz(path: str, amc: str | None = None, *, fps: float | None = None) -> dict[str, Any]:
    """The summary of a stored motion (:func:`smplmocap.pipeline.read_npz_motion`)."""
    m = read_motion(path, amc, fps=fps)  # refuses an AMC beside an .npz
    info: dict[str, Any] = {
        "format": "npz",
        "npz": str(path),
        "family": m.family.name,
        "body": m.family.label,
        "layout": m.layout,
        "joints": m.num_joints,
        "frames": m.num_frames,
        "fps": m.fps,
        "capture_fps": m.capture_fps,  # the rate it was captured at, when resampled (--out-fps)
        "duration_s": round(m.duration, 6),
        "betas": int(m.betas.size),
        "gender": m.gender,
        "up": m.up,
        "expression": 0 if m.expression is None else int(m.expression.shape[1]),
        "model_name": m.model_name,
        "source_asf": m.source_asf,
        # a BVH is skeleton and motion in one: its name is stored as both
        "source_amc": m.source_amc if m.source_amc not in (Path(path).name, m.source_asf) else None,
    }
    return info


def _npz_lines(info: dict[str, Any]) -> list[str]:
    src = " + ".join(x for x in (info["source_asf"], info["source_amc"]) if x)
    expr = f", expression {info['expression']} coefficients" if info["expression"] else ""
    lines = [
        f"motion        {info['npz']}  ({info['body']}, {info['joints']} joints{expr})",
        f"frames        {info['frames']}",
        f"duration      {info['duration_s']:.3f} s at {info['fps']:g} fps"
        + (f" (resampled; captured at {info['capture_fps']:g} fps)" if info["capture_fps"] else ""),
        f"shape         {info['betas']} betas, gender {info['gender']}",
        f"up axis       {info['up']}",
    ]
    if info["model_name"]:
        lines.append(f"made for      {info['model_name']}")
    if src:
        lines.append(f"source        {src}")
    return lines


def _heading(motion) -> float:
    """Degrees about the up axis from +z that the capture faces in its first frame: its root's
    world rotation applied to the rest's facing (+z once read: see ``bvh.standardise``)."""
    fk = forward_kinematics(motion.crop(0, 1))
    return float(heading_deg(np.asarray(fk.glob_rotmats[0, 0], np.float64)[:, 2]))


def _glitches(motion) -> list[dict[str, Any]]:
    """Source frames where a bone turns faster than a body can, as file frame numbers."""
    nums = motion.frame_numbers
    return [
        {"bone": g.bone, "first_frame": int(nums[g.first]), "last_frame": int(nums[g.last]),
         "frames": g.frames, "peak_deg": round(g.peak, 1)}
        for g in find_glitches(motion)
    ]  # fmt: skip


def _glitch_lines(glitches: list[dict[str, Any]], fps: float) -> list[str]:
    limit = f"faster than {limit_per_frame(fps):.0f} deg per frame"
    if limit_per_frame(fps) >= 180.0:
        return [f"glitches      not detectable at {fps:g} fps (a bone may turn 180 deg per frame)"]
    if not glitches:
        return [f"glitches      none (no bone turns {limit})"]
    gs = [Glitch(g["bone"], g["first_frame"], g["last_frame"], g["peak_deg"]) for g in glitches]
    n = sum(g.frames for g in gs)
    head = f"glitches      {len(gs)} span(s), {n} frame(s), bones turning {limit} (convert --despike repairs them):"
    return [head] + [f"  {line}" for line in glitch_table(gs)]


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
    info = summarise(args.asf, args.amc, fps=args.fps, scale=args.scale, joint_map=args.joint_map,
                     capture_up=args.capture_up, take=args.take)  # fmt: skip
    if args.json:
        info.pop("joint_map_table", None)
        print(json.dumps(_json_safe(info), indent=2, allow_nan=False))
        return 0
    if info.get("format") == "npz":
        print("\n".join(_npz_lines(info)))
        return 0
    u = info["units"]
    if info.get("format") == "bvh":
        lines = [
            f"skeleton      {info['skeleton']}  ({info['asf']}, BVH)",
            f"joints        {info['joints']} ({info['dof']} channels, {info['rotational_dof']} rotational)",
            (
                f"units         {info['length_unit']}: {info['scale_m_per_unit']:.6g} m per unit "
                f"({info['scale_from']}; override with --scale)"
            ),
            f"orientation   {info['orientation']} (override with --capture-up)",
        ]
    elif info.get("format") == "fbx":
        ver = info["fbx_version"]
        lines = [
            (
                f"skeleton      {info['skeleton']}  ({info['asf']}, FBX {ver // 1000}."
                f"{ver % 1000 // 100}{' ASCII' if info['fbx_ascii'] else ''})"
            ),
            f"joints        {info['joints']} bones ({info['dof']} channels)",
            (
                f"take          {info['take']} (animated takes: "
                f"{', '.join(info['animated_takes']) or 'none'}; choose with --take NAME)"
            ),
            f"units         file unit {info['file_unit_m']:g} m, up {info['file_up_axis']}; read as metres, Y up",
        ]
    else:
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
        ]
    lines.append(f"rest height   {info['rest_height_m']:.3f} m")
    if "frames" in info:
        numbered = (f"numbered {info['first_frame']}..{info['last_frame']}" if info["frames"]
                    else "rest pose only: `view` shows it")  # fmt: skip
        lines += [
            f"motion        {info['amc']}",
            f"frames        {info['frames']} ({numbered}), angles in {info['angle_unit']}",
            f"duration      {info['duration_s']:.3f} s at {info['fps']:g} fps",
        ]
        if "heading_deg" in info:
            h = info["heading_deg"]
            lines.append(f"heading       frame 0 faces {h:.1f} deg from +z, kept as in the file; "
                         f"--face +z would turn the trial {-h:.1f} deg about its first-frame pelvis")  # fmt: skip
        lines += _glitch_lines(info["glitches"], info["fps"])
    if "joint_map_table" in info:
        lines += ["", "joint map (SMPL joint <- bone)", info["joint_map_table"]]
    print("\n".join(lines))
    return 0
